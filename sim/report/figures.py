"""Figures 5-7 analogue: the interaction force of each controller set of one paper set."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from exodyn.errors import ParameterError
from sim.report.paper_numbers import AXES, controller_label
from sim.report.tables import marked_label

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sim.results.result import SimulationResult

__all__ = [
    "plot_set_figure",
]


def plot_set_figure(
    results: Mapping[str, SimulationResult],
    path: str | os.PathLike[str] | None = None,
    *,
    extra: str | None = None,
    title: str | None = None,
) -> Figure:
    """Per-controller interaction force, as the paper's Figures 5-7 (a)-(c) show it.

    One panel per controller with F_hm on x and y (N) against t (s), titled with the controller
    (marked ``[diverged]`` or ``[interrupted]`` when the run did not complete), and optionally a
    last panel:
    ``extra="theta_q"`` the change of the middle-level estimates of the adaptive (C2) runs
    (Figure 5d), ``extra="tau_ez"`` the wearer's torque of every run, N m (Figure 6d).

    Args:
        results: Runs by controller name, in panel order.
        path: If given, save the figure there (PNG by default).
        extra: None, ``"theta_q"`` or ``"tau_ez"``.
        title: Figure title.

    Returns:
        The figure (a standalone matplotlib Figure, no pyplot state).
    """
    from matplotlib.figure import Figure

    if not isinstance(results, Mapping) or not results:
        raise ParameterError("results must be a non-empty dict of controller -> SimulationResult")
    if extra not in (None, "theta_q", "tau_ez"):
        raise ParameterError(f"extra must be None, 'theta_q' or 'tau_ez', got {extra!r}")
    rows = len(results) + (extra is not None)
    fig = Figure(figsize=(10.0, 2.6 * rows), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    letters = "abcdefghij"
    for i, (controller, result) in enumerate(results.items()):
        ax = axes[i]
        force = result["F_hm"]
        for j, axis in enumerate(AXES):
            ax.plot(result.time, force[:, j], label=f"$F_{{hm,{axis}}}$")
        ax.set_title(f"({letters[i]}) interaction force, {marked_label(controller, result.status)}")
        ax.set_ylabel("N")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if extra is not None:
        ax = axes[-1]
        letter = letters[len(results)]
        if extra == "tau_ez":
            for k, (controller, result) in enumerate(results.items()):
                if "tau_ez" in result:
                    tau = np.asarray(result["tau_ez"]).reshape(result.time.size, -1)[:, 0]
                    label = marked_label(controller, result.status)
                    ax.plot(result.time, tau, color=f"C{k}", label=label)
            ax.set_title(f"({letter}) torque provided by the wearer $\\tau_{{ez}}$")
            ax.set_ylabel("N m")
        else:
            _plot_theta_q(ax, results)
            ax.set_title(f"({letter}) middle-level estimates $\\theta_q - \\theta_q(0)$ (C2)")
            ax.set_ylabel("parameter unit")
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t (s)")
    if title:
        fig.suptitle(title)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def _plot_theta_q(ax: Any, results: Mapping[str, SimulationResult]) -> None:
    """Plot the adapted entries of theta_q (those that change) of the runs with C2."""
    try:
        from arc.middle_level import THETA_Q_NAMES
    except ImportError:  # pragma: no cover - arc is part of the project
        THETA_Q_NAMES = ()
    for controller, result in results.items():
        if "-c2-" not in controller or "theta_q" not in result:
            continue
        theta = result["theta_q"]
        if theta.ndim != 2 or theta.shape[1] == 0:
            continue
        change = theta - theta[0]
        names: Iterable[str] = (
            THETA_Q_NAMES
            if len(THETA_Q_NAMES) == theta.shape[1]
            else [str(j + 1) for j in range(theta.shape[1])]
        )
        for j, name in enumerate(names):
            if np.any(change[:, j] != 0.0):
                ax.plot(result.time, change[:, j], label=f"{name} ({controller_label(controller)})")
    if not ax.lines:
        ax.text(
            0.5, 0.5, "no adapted entry changed", ha="center", va="center", transform=ax.transAxes
        )
