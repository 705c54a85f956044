"""Figures of simulation results (matplotlib).

Figures are built as plain :class:`matplotlib.figure.Figure` objects, which render through Agg
and need no display and no pyplot state; pyplot is used only when ``show=True`` is asked for,
and then the Agg backend is selected first if there is no display to show on.

- :func:`plot_result`: one run, every quantity of interest on its own panel.
- :func:`plot_comparison`: several runs on the same axes, the analogue of the paper's Figure 4.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from exodyn.errors import ParameterError


class SimulationResult(Protocol):
    """What the plots read of a :class:`sim.results.result.SimulationResult` (the result module
    imports this one, so the type is stated here by its attributes)."""

    signals: Mapping[str, np.ndarray]
    scenario: Mapping[str, Any]
    controller: str
    backend: str
    meta: Mapping[str, Any]

    @property
    def time(self) -> np.ndarray: ...

    @property
    def status(self) -> str: ...

    @property
    def family(self) -> Any: ...


__all__ = ["plot_result", "plot_comparison"]

_AXES = ("x", "y")
_VALVES = ("knee", "hip")


def _has_display() -> bool:
    """Whether a GUI window could be opened (always assumed on Windows and macOS)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _new_figure(show: bool, figsize: tuple[float, float]) -> Figure:
    """A pyplot-managed figure when it is to be shown, a standalone one otherwise."""
    if not show:
        return Figure(figsize=figsize, layout="constrained")
    if "matplotlib.pyplot" not in sys.modules and not _has_display():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.figure(figsize=figsize, layout="constrained")


def _finish(fig: Figure, path: str | os.PathLike[str] | None, show: bool) -> Figure:
    """Save ``fig`` to ``path`` (PNG unless the suffix says otherwise) and show it if asked."""
    if path is not None:
        fig.savefig(path, dpi=120)
    if show:
        import matplotlib.pyplot as plt

        plt.show()
    return fig


def _not_logged(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"{what} not logged", ha="center", va="center", transform=ax.transAxes)


def _lines(
    ax: Axes,
    t: np.ndarray,
    values: np.ndarray,
    labels: Sequence[str],
    title: str,
    unit: str,
    **style: object,
) -> None:
    """Plot the columns of ``values`` against ``t`` with ``labels``, a title and a y unit."""
    for j, label in enumerate(labels):
        ax.plot(t, values[:, j], label=label, **style)
    ax.set_title(title)
    ax.set_ylabel(unit)
    ax.grid(True, alpha=0.3)
    if labels:
        ax.legend(loc="best", fontsize="small")


def _title(result: SimulationResult) -> str:
    name = result.scenario.get("name", "")
    parts = [result.controller or "controller ?", str(name) if name else None, result.backend]
    text = " | ".join(p for p in parts if p)
    if result.status != "complete":
        text += f" [{result.status}: {result.meta.get('message', '')}]"
    return text


def _panels(result: SimulationResult) -> list[tuple[str, str, np.ndarray, list[str], dict]]:
    """What :func:`plot_result` draws: (title, unit, values (N, k), labels, dashed) per panel:
    the family's panels whose signals the result holds, then one per signal of the
    controller's own (outside the family's schema); none without a column to draw."""
    family = result.family
    signals = result.signals
    n = result.time.size
    out = []
    for panel in family.panels:
        if not all(name in signals for name in panel.signals):
            continue
        if panel.values is not None:
            values = np.asarray(panel.values(signals), dtype=float).reshape(n, -1)
        else:
            values = np.asarray(signals[panel.signals[0]], dtype=float).reshape(n, -1)
            values = values * panel.scale
        if values.shape[1] == 0:
            continue
        labels = list(panel.labels) if len(panel.labels) == values.shape[1] else []
        if not labels:
            labels = _labels(family, panel.signals[0], values.shape[1])
        dashed = {
            name: np.asarray(signals[name], dtype=float).reshape(n, -1)
            for name in panel.dashed
            if name in signals and np.asarray(signals[name]).size == values.size
        }
        out.append((panel.title, panel.unit, values, labels, dashed))
    for name, arr in signals.items():
        if name in family.names:
            continue
        values = np.asarray(arr, dtype=float).reshape(n, -1)
        if values.shape[1] == 0:
            continue
        out.append((f"{name} (controller)", "", values, _labels(family, name, values.shape[1]), {}))
    return out


def _labels(family: object, name: str, k: int) -> list[str]:
    spec = family.signal(name)  # type: ignore[attr-defined]
    if spec is not None and len(spec.columns) == k:
        return [f"{name} {c}" for c in spec.columns]
    return [name] if k == 1 else [f"{name}_{j + 1}" for j in range(k)]


def plot_result(
    result: SimulationResult,
    path: str | os.PathLike[str] | None = None,
    *,
    show: bool = False,
) -> Figure:
    """Plot one run, one panel per quantity, two columns sharing the time axis (s).

    The panels are the run's plant family's (:attr:`exodyn.family.PlantFamily.panels`), each
    drawn when the result holds its signals; for the stance leg: interaction force F_hm (N);
    tracking error x_h - x_e (m); valve voltages u (V, commanded u_cmd dashed); cylinder
    pressures P1, P2 (MPa); wearer torque tau_ez (N m); the high-level estimates of 1/K
    (m/N) and of Delta_1an (m) from theta_F; the change of the middle-level estimates theta_q
    from their initial values. Every signal of the controller's own (one the family's schema
    does not declare) gets a panel of its own. No panel is left empty.

    Args:
        result: The run.
        path: If given, save the figure there (PNG by default).
        show: Show the figure with pyplot (blocks in a script).

    Returns:
        The figure.
    """
    panels = _panels(result)
    cols = 2
    rows = max(1, math.ceil(len(panels) / cols))
    fig = _new_figure(show, (13.0, 3.0 * rows))
    axes = np.atleast_2d(fig.subplots(rows, cols, sharex=True, squeeze=False))
    t = result.time
    flat = list(axes.flat)
    for ax, (title, unit, values, labels, dashed) in zip(flat, panels, strict=False):
        _lines(ax, t, values, labels, title, unit)
        if dashed:
            ax.set_prop_cycle(None)
            for name, v in dashed.items():
                for j in range(v.shape[1]):
                    suffix = f" {labels[j].split()[-1]}" if v.shape[1] > 1 else ""
                    ax.plot(t, v[:, j], "--", lw=0.8, label=f"{name}{suffix}")
            ax.legend(loc="best", fontsize="small")
    for ax in flat[len(panels) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    if len(panels) % cols and rows > 1:
        axes[-2, -1].xaxis.set_tick_params(labelbottom=True)
        axes[-2, -1].set_xlabel("t (s)")
    fig.suptitle(_title(result))
    return _finish(fig, path, show)


def plot_comparison(
    results: Mapping[str, SimulationResult],
    path: str | os.PathLike[str] | None = None,
    *,
    show: bool = False,
) -> Figure:
    """Compare runs as the paper's Figure 4 does, one line per run, time axis in s.

    Layout (left column: x axis / knee joint, right column: y axis / hip joint):

    - (a) interaction force F_hm, N;
    - (b) estimate of Delta_1an (``theta_F[:, 2:4]``), m;
    - (c), (d) the three loops' tracking errors: high level z1a (N s), middle level z2 (m),
      low level z4 (N), for the knee / x axis (c) and the hip / y axis (d).

    A run that did not log a signal has no line on its panels.

    Args:
        results: Runs by label, e.g. ``{"FARC + C2 + L1": result, ...}``.
        path: If given, save the figure there (PNG by default).
        show: Show the figure with pyplot (blocks in a script).

    Returns:
        The figure.
    """
    if not isinstance(results, Mapping) or not results:
        raise ParameterError("results must be a non-empty dict of label -> SimulationResult")
    fig = _new_figure(show, (13.0, 14.0))
    axes = fig.subplots(5, 2, sharex=True)
    rows = [
        ("F_hm", slice(0, 2), "(a) interaction force $F_{{hm,{a}}}$", "N"),
        ("theta_F", slice(2, 4), "(b) estimate of $\\Delta_{{1an,{a}}}$", "m"),
        ("z1a", slice(0, 2), "({p}) high-level error $z_{{1a,{a}}}$", "N s"),
        ("z2", slice(0, 2), "({p}) middle-level error $z_{{2,{a}}}$", "m"),
        ("z4", slice(0, 2), "({p}) low-level force error $z_4$, {v}", "N"),
    ]
    for i, (name, columns, title, unit) in enumerate(rows):
        for j in range(2):
            ax = axes[i, j]
            plotted = False
            for k, (label, result) in enumerate(results.items()):
                if name not in result or result[name].ndim != 2:
                    continue
                values = result[name][:, columns]
                if values.shape[1] != 2:
                    continue
                ax.plot(result.time, values[:, j], color=f"C{k}", label=label)
                plotted = True
            ax.set_title(title.format(a=_AXES[j], v=_VALVES[j], p="cd"[j]))
            ax.set_ylabel(unit)
            ax.grid(True, alpha=0.3)
            if not plotted:
                _not_logged(ax, name)
    axes[0, 0].legend(loc="best", fontsize="small")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    fig.suptitle("Comparison: " + ", ".join(results))
    return _finish(fig, path, show)
