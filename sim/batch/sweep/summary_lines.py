"""Lines both sweep summaries print (the stance leg's, :mod:`sim.batch.sweep.summary`, and
the walking exoskeleton's, :mod:`sim.batch.sweep.walking_summary`): how the points were drawn,
and per controller set its statuses and the percentiles of each metric."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sim.batch.sweep.spec import SweepSpec

__all__ = ["sampling_lines", "statistics_lines"]


def _fmt(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4g}"


def sampling_lines(spec: SweepSpec, saved: int, complete: bool) -> list[str]:
    """The summary's lines on how the points were drawn (grid, random draws) and, for an
    incomplete sweep, how many of its runs were saved (``saved``)."""
    lines = []
    if spec.grid:
        lines.append(
            "Grid: " + "; ".join(f"{p} ({len(v)} values)" for p, v in spec.grid.items()) + "."
        )
    if spec.random:
        lines.append(
            f"Random ({spec.random_n} draws, seed {spec.random_seed}): "
            + "; ".join(f"{p} ~ {d[0]}({d[1]:g}, {d[2]:g})" for p, d in spec.random.items())
            + "."
        )
    if not complete:
        lines.append(
            f"**Incomplete**: {saved} of {spec.n_points * len(spec.controllers)} runs saved "
            "(continue with resume)."
        )
    return lines


def statistics_lines(
    table: Any, controllers: Sequence[str], statuses: Sequence[str], units: Mapping[str, str]
) -> list[str]:
    """Per controller set: its runs' count per status and the saturated ones, then the median
    and the 5th and 95th percentiles of each metric in ``units`` (column -> unit) over its
    complete runs."""
    lines: list[str] = []
    for c in controllers:
        sub = table[table["controller"] == c]
        ok = sub[sub["status"] == "complete"]
        counts = ", ".join(f"{s} {int((sub['status'] == s).sum())}" for s in statuses)
        lines += [
            "",
            f"## {c}",
            "",
            f"{len(sub)} runs: {counts}; saturated (valve at its limit > 5 % of the time) "
            f"{int(sub['saturated'].sum())}.",
            "",
            "| metric | unit | median | 5th percentile | 95th percentile |",
            "|---|---|---|---|---|",
        ]
        for m, unit in units.items():
            v = ok[m].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            q = np.percentile(v, [50, 5, 95]) if v.size else [math.nan] * 3
            lines.append(f"| {m} | {unit} | {_fmt(q[0])} | {_fmt(q[1])} | {_fmt(q[2])} |")
    return lines
