"""The walking comparison's figure (docs/design.md §10.4, as the follow-up paper's figure):
the back force and the swing-foot force over one single support, one line per controller set.

The window is chosen from the wearer's gait (:func:`single_support_window`), so it is the
same for every set: the human's single support (from the lift-off of its swing foot to that
foot's touch-down) whose middle is nearest the middle of the run (of the longest of the sets'
runs, when every set stopped early: ``exodyn compare``), widened by a quarter of its length on
each side (the exoskeleton's own events come some
10-50 ms after the human's, docs/walking.md). Each panel plots the magnitude
|F| = sqrt(F_x² + F_y²) (N), the quantity whose L2 and peak the table gives; the dashed
vertical lines are the human's lift-off and touch-down, the dotted line the desired force 0 N
(the exoskeleton should follow the wearer without pushing).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from exodyn.errors import ParameterError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from sim.results.result import SimulationResult

__all__ = ["SupportWindow", "plot_walking_comparison", "single_support_window"]

#: The window is the single support widened by this fraction of its length on each side.
WINDOW_MARGIN = 0.25


@dataclass(frozen=True)
class SupportWindow:
    """One single support of the wearer and the plotted window around it (s).

    Attributes:
        start, end: The plotted window, s (within the run).
        lift_off, touch_down: The human's lift-off and touch-down of the swing foot, s.
        swing: The swing foot (``left`` or ``right``); the stance foot is the other.
    """

    start: float
    end: float
    lift_off: float
    touch_down: float
    swing: str

    def __post_init__(self) -> None:
        if not (0.0 <= self.start < self.end and self.lift_off < self.touch_down):
            raise ParameterError(
                f"support window [{self.start}, {self.end}] s around [{self.lift_off}, "
                f"{self.touch_down}] s must be increasing and start at t >= 0"
            )
        if self.swing not in ("left", "right"):
            raise ParameterError(f"swing foot {self.swing!r} must be 'left' or 'right'")

    @property
    def phase(self) -> str:
        """The support phase's name: the stance foot (``left`` support when the right swings)."""
        return "left" if self.swing == "right" else "right"


def single_support_window(
    events: Sequence[tuple[float, str, str]], duration: float, margin: float = WINDOW_MARGIN
) -> SupportWindow | None:
    """The human's single support in the middle of a run of ``duration`` s, from the gait's
    events ``(time, "lift-off" | "touch-down", foot)`` (:meth:`exodyn.gait.Gait.events`, which
    may go on past ``duration``): of the single supports wholly inside the run, the one whose
    middle is nearest ``duration / 2``; the window widened by ``margin`` times its length on
    each side, cut to [0, duration]. A run too short for a whole one: the first single support
    that begins in it, the window from its lift-off (less the margin) to the end of the run.
    None when no single support begins in the run."""
    ordered = sorted(events)
    whole, partial = [], []
    for i, (t_lift, kind, foot) in enumerate(ordered):
        if kind != "lift-off" or t_lift >= duration:
            continue
        land = next((t for t, k, f in ordered[i + 1 :] if k == "touch-down" and f == foot), None)
        if land is None or land <= t_lift:
            continue
        if land <= duration + 1e-12:
            whole.append((abs(0.5 * (t_lift + land) - 0.5 * duration), t_lift, land, foot))
        else:
            partial.append((t_lift, t_lift, land, foot))
    if not whole and not partial:
        return None
    _, lift, land, foot = min(whole) if whole else min(partial)
    pad = margin * (land - lift)
    return SupportWindow(max(0.0, lift - pad), min(duration, land + pad), lift, land, foot)


def _magnitude(result: SimulationResult, name: str, keep: np.ndarray) -> np.ndarray:
    if name not in result:
        return np.zeros(int(np.sum(keep)))
    force = np.asarray(result[name], dtype=float).reshape(result.time.size, -1)
    return np.linalg.norm(force[keep], axis=1)


def plot_walking_comparison(
    results: Mapping[str, SimulationResult],
    window: SupportWindow | None,
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
) -> Figure:
    """Two panels over ``window``: (a) the back force |F_b| and (b) the swing foot's strap
    force |F_f| (N), one line per run (``results``: label -> result, e.g. ``"walk-pd"`` or
    ``"walk-farc-c2 [slip]"``), the human's lift-off and touch-down as dashed lines and the
    desired force 0 N dotted. A run with no sample in the window keeps its (empty) line and its
    legend entry. ``window`` None: the whole of the longest run, the right foot's strap.

    Returns:
        The figure (a standalone matplotlib Figure, no pyplot state); saved to ``path``.
    """
    from matplotlib.figure import Figure

    if not isinstance(results, Mapping) or not results:
        raise ParameterError("results must be a non-empty dict of label -> SimulationResult")
    if window is None:
        t0, t1 = 0.0, max(float(r.time[-1]) for r in results.values())
        swing, phase = "right", "the whole run"
    else:
        t0, t1, swing = window.start, window.end, window.swing
        phase = f"{window.phase} support"
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    panels = (
        ("F_back", "(a) back interaction force $|F_b|$"),
        (f"F_foot_{swing}", f"(b) swing-foot ({swing}) strap force $|F_f|$"),
    )
    for ax, (name, heading) in zip(axes, panels, strict=True):
        for k, (label, result) in enumerate(results.items()):
            t = result.time
            keep = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
            ax.plot(t[keep], _magnitude(result, name, keep), color=f"C{k}", label=label)
        ax.axhline(0.0, color="0.3", linestyle=":", linewidth=0.8, label="desired force (0 N)")
        if window is not None:
            for when, style, kind in (
                (window.lift_off, "--", "lift-off"),
                (window.touch_down, "-.", "touch-down"),
            ):
                ax.axvline(
                    when, color="k", linestyle=style, linewidth=0.8, label=f"human {kind} ({swing})"
                )
        ax.set_title(f"{heading}, {phase}")
        ax.set_ylabel("N")
        ax.set_xlim(t0, t1)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t (s)")
    if title:
        fig.suptitle(title)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig
