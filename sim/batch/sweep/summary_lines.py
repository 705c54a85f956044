"""What both sweep summaries share (the stance leg's, :mod:`sim.batch.sweep.summary`, and the
walking exoskeleton's, :mod:`sim.batch.sweep.walking_summary`): the lines on how the points
were drawn and, per controller set, its statuses and the percentiles of each metric; a grid
column read as numbers; a figure's file stem; the median line of a metric against a
parameter."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sim.batch.sweep.spec import SweepSpec

__all__ = ["file_stem", "median_lines", "numeric_values", "sampling_lines", "statistics_lines"]


def numeric_values(series: Any) -> np.ndarray:
    """The values of a grid column as floats: a number, the first entry of a JSON list, else
    NaN (a preset's name)."""
    out = []
    for v in series:
        try:
            out.append(float(v))
        except (TypeError, ValueError):
            try:
                val = json.loads(v)
                out.append(float(np.ravel(val)[0]))
            except (TypeError, ValueError, IndexError):
                out.append(math.nan)
    return np.asarray(out, dtype=float)


def file_stem(path: str) -> str:
    """A grid path as a file name's stem (``grid_<stem>.png``)."""
    return "".join(ch if ch.isalnum() or ch in "._-" else "_" for ch in path)


def median_lines(
    ax: Any, complete: Any, controllers: Sequence[str], parameter: str, metric: str
) -> None:
    """On ``ax``, per controller set, the median of ``metric`` over its ``complete`` runs at
    each value of ``parameter`` (a line), and every run a dot; a set without a numeric value
    of the parameter is left out."""
    for c in controllers:
        sub = complete[complete["controller"] == c]
        x = numeric_values(sub[parameter])
        y = sub[metric].to_numpy(dtype=float)
        if not np.isfinite(x).any():
            continue
        ux = np.unique(x[np.isfinite(x)])
        med = [np.median(y[x == u]) for u in ux]
        (line,) = ax.plot(ux, med, "-", label=c)
        ax.plot(x, y, ".", color=line.get_color(), alpha=0.3, markersize=3)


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
