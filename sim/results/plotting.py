"""Figures of simulation results (matplotlib).

Figures are built as plain :class:`matplotlib.figure.Figure` objects, which render through Agg
and need no display and no pyplot state; pyplot is used only when ``show=True`` is asked for,
and then the Agg backend is selected first if there is no display to show on.

- :func:`plot_result`: one run, every quantity of interest on its own panel.
- :func:`plot_comparison`: several runs on the same axes, the analogue of the paper's Figure 4.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from exodyn.errors import ParameterError

if TYPE_CHECKING:
    from sim.results.result import SimulationResult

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


def plot_result(
    result: SimulationResult,
    path: str | os.PathLike[str] | None = None,
    *,
    show: bool = False,
) -> Figure:
    """Plot one run on a 4 x 2 grid of panels sharing the time axis (s).

    Panels: interaction force F_hm (N); tracking error x_h - x_e (m); valve voltages u (V,
    commanded u_cmd dashed); cylinder pressures P1, P2 (MPa); wearer torque tau_ez (N m);
    high-level estimates of 1/K (m/N) and of Delta_1an (m) from theta_F; change of the
    middle-level estimates theta_q from their initial values. A signal that was not logged
    leaves its panel with a note.

    Args:
        result: The run.
        path: If given, save the figure there (PNG by default).
        show: Show the figure with pyplot (blocks in a script).

    Returns:
        The figure.
    """
    fig = _new_figure(show, (13.0, 12.0))
    axes = fig.subplots(4, 2, sharex=True)
    t = result.time

    _lines(axes[0, 0], t, result["F_hm"], ["x", "y"], "Interaction force $F_{hm}$", "N")
    error = result["x_h"] - result["x_e"][:, :2]
    _lines(axes[0, 1], t, error, ["x", "y"], "Tracking error $x_h - x_e$", "m")

    ax = axes[1, 0]
    _lines(ax, t, result["u"], ["u knee", "u hip"], "Valve voltage", "V")
    if "u_cmd" in result:
        ax.set_prop_cycle(None)
        for j, label in enumerate(_VALVES):
            ax.plot(t, result["u_cmd"][:, j], "--", lw=0.8, label=f"u_cmd {label}")
        ax.legend(loc="best", fontsize="small")

    ax = axes[1, 1]
    if "P1" in result and "P2" in result:
        pressures = np.column_stack([result["P1"], result["P2"]]) * 1e-6
        labels = [f"{c} {v}" for c in ("P1", "P2") for v in _VALVES]
        _lines(ax, t, pressures, labels, "Cylinder pressures", "MPa")
    else:
        _not_logged(ax, "P1, P2")
        ax.set_title("Cylinder pressures")

    ax = axes[2, 0]
    if "tau_ez" in result:
        tau = np.asarray(result["tau_ez"]).reshape(t.size, -1)
        _lines(ax, t, tau, ["$\\tau_{ez}$"], "Wearer torque $\\tau_{ez}$", "N m")
    else:
        _not_logged(ax, "tau_ez")
        ax.set_title("Wearer torque $\\tau_{ez}$")

    if "theta_F" in result:
        theta = result["theta_F"]
        _lines(axes[2, 1], t, theta[:, 0:2], ["1/Kx", "1/Ky"], "Estimates of 1/K", "m/N")
        _lines(
            axes[3, 0],
            t,
            theta[:, 2:4],
            ["$\\Delta_{1an,x}$", "$\\Delta_{1an,y}$"],
            "Estimates of $\\Delta_{1an}$",
            "m",
        )
    else:
        for ax in (axes[2, 1], axes[3, 0]):
            _not_logged(ax, "theta_F")
        axes[2, 1].set_title("Estimates of 1/K")
        axes[3, 0].set_title("Estimates of $\\Delta_{1an}$")

    ax = axes[3, 1]
    title = "Middle-level estimates $\\theta_q - \\theta_q(0)$"
    theta_q = result.signals.get("theta_q")
    if theta_q is None:
        _not_logged(ax, "theta_q")
        ax.set_title(title)
    elif theta_q.ndim != 2 or theta_q.shape[1] == 0:
        ax.text(
            0.5,
            0.5,
            "no middle-level adaptation (theta_q has 0 columns)",
            ha="center",
            va="center",
            transform=ax.transAxes,
        )
        ax.set_title(title)
    else:
        change = theta_q - theta_q[0]
        labels = [f"$\\theta_{{q,{j + 1}}}$" for j in range(theta_q.shape[1])]
        _lines(ax, t, change, labels, title, "parameter unit")

    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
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
