r"""The summary and the figures of a sweep on a walking scenario (docs/walking_studies.md).

``summary.md`` says, per controller set, how the interaction forces grow with each numeric
grid parameter (``walking_speed`` above all): the L2 of the back force F_b per phase (double,
left, right support) and of the swing foot's strap force F_f per single support, against the
parameter p, with the least-squares line through the complete runs

.. math::
    L_2 \approx a + b\,p, \qquad
    b = \frac{\sum_i (p_i - \bar p)(L_{2,i} - \bar L_2)}{\sum_i (p_i - \bar p)^2}

(b in N per unit of p: N per m/s for the walking speed); where each set stops (the smallest p
whose run's status is not ``complete``, with the status and the message) and where it first
saturates (a valve at its limit more than 5 % of the run); and the values of p the gait
refuses (every set's run an ``error`` naming the gait). Then, per set, the figures at each
value of p and the median and 5th/95th percentiles of every walking column over the complete
runs.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim.batch.sweep.spec import SweepSpec
from sim.batch.sweep.summary_lines import (
    file_stem,
    median_lines,
    numeric_values,
    sampling_lines,
    statistics_lines,
)
from sim.batch.sweep.walking import REACHED, WALKING_SPEED
from sim.report.walking import L2_COLUMNS, WALKING_COLUMNS

__all__ = [
    "console_lines",
    "draw_figures",
    "fit_line",
    "growth_report",
    "summary_markdown",
]

#: The L2 columns' names in the summary.
_L2_NAMES = {
    "double_back_l2": "double F_b",
    "left_back_l2": "left F_b",
    "right_back_l2": "right F_b",
    "left_foot_l2": "left F_f",
    "right_foot_l2": "right F_f",
}
#: The panels of a grid figure.
_FIGURE_COLUMNS = (*L2_COLUMNS, "landing_error", "energy_per_stride", "u_max")


def _fmt(v: Any, spec: str = ".4g") -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return "-"
    return format(x, spec) if math.isfinite(x) else "-"


#: The label a sweep puts in front of a point's message (sim.batch.sweep.points.point_label).
_POINT_LABEL = re.compile(r"^.*?: point \d+ \(.*?\): ")


def _reason(message: Any, width: int = 240) -> str:
    """A run's message without the point's label (the table names the point), shortened."""
    text = _POINT_LABEL.sub("", str(message), count=1)
    return text if len(text) <= width else text[: width - 3] + "..."


def _value(v: Any) -> str:
    try:
        return f"{float(v):.6g}"
    except (TypeError, ValueError):
        return str(v)


def _unit(parameter: str) -> str:
    return "m/s" if parameter == WALKING_SPEED else f"unit of {parameter}"


def fit_line(x: Sequence[float], y: Sequence[float]) -> tuple[float, float] | None:
    """Least-squares line y = a + b x through the finite pairs: (b, a); None with fewer than
    two distinct x."""
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(xs) & np.isfinite(ys)
    xs, ys = xs[ok], ys[ok]
    if np.unique(xs).size < 2:
        return None
    dx = xs - xs.mean()
    slope = float(np.sum(dx * (ys - ys.mean())) / np.sum(dx * dx))
    return slope, float(ys.mean() - slope * xs.mean())


def _numeric_parameters(spec: SweepSpec) -> list[str]:
    """The grid paths with two or more numeric values (``walking_speed`` first)."""
    out = []
    for path, values in spec.grid.items():
        nums = numeric_values(values)
        if np.isfinite(nums).sum() >= 2:
            out.append(path)
    return sorted(out, key=lambda p: p != WALKING_SPEED)


def growth_report(table: Any, spec: SweepSpec, parameter: str) -> dict[str, dict[str, Any]]:
    """Per controller: the fitted slope and intercept of every L2 column against
    ``parameter`` (over its complete runs), the number of runs fitted, the first value where
    the run is not complete (``stops``: value, status, message) and the first where it is
    saturated (``saturates``)."""
    report: dict[str, dict[str, Any]] = {}
    for c in spec.controllers:
        sub = table[table["controller"] == c]
        x = numeric_values(sub[parameter])
        order = np.argsort(x, kind="stable")
        sub, x = sub.iloc[order], x[order]
        complete = (sub["status"] == "complete").to_numpy()
        fits = {}
        for column in L2_COLUMNS:
            line = fit_line(x[complete], sub[column].to_numpy(dtype=float)[complete])
            fits[column] = None if line is None else {"slope": line[0], "intercept": line[1]}
        stops = saturates = None
        for k in range(len(sub)):
            row = sub.iloc[k]
            if stops is None and row["status"] != "complete":
                stops = {"value": float(x[k]), "status": row["status"], "message": row["message"]}
            if saturates is None and bool(row["saturated"]):
                saturates = {"value": float(x[k]), "fraction": float(row["saturation_fraction"])}
        report[c] = {
            "fits": fits,
            "fitted": int(complete.sum()),
            "range": (float(np.nanmin(x)), float(np.nanmax(x))) if np.isfinite(x).any() else None,
            "stops": stops,
            "saturates": saturates,
        }
    return report


def _gait_refusals(table: Any, parameter: str) -> tuple[list[float], str]:
    """The values of ``parameter`` at which every run is an error naming the gait, and the
    first such message."""
    values, first = [], ""
    for value, group in table.groupby(parameter, sort=True):
        refused = (group["status"] == "error") & group["message"].str.contains(
            "[gait]", regex=False
        )
        if len(group) and bool(refused.all()):
            values.append(float(value))
            first = first or str(group["message"].iloc[0])
    return values, first


def _growth_lines(table: Any, spec: SweepSpec, parameter: str) -> list[str]:
    unit = _unit(parameter)
    rep = growth_report(table, spec, parameter)
    lines = [
        "",
        f"## Growth with {parameter}",
        "",
        f"Least-squares slope of each L2 against {parameter} over the complete runs, N per "
        f"{unit} (F_b the back force per phase, F_f the swing foot's strap force per single "
        f"support):",
        "",
        "| controller | " + " | ".join(_L2_NAMES[c] for c in L2_COLUMNS) + " | runs fitted |",
        "|---|" + "---|" * (len(L2_COLUMNS) + 1),
    ]
    for c, r in rep.items():
        cells = [_fmt(f["slope"], ".3g") if f else "-" for f in r["fits"].values()]
        lines.append(f"| {c} | " + " | ".join(cells) + f" | {r['fitted']} |")
    lines += ["", f"Where each set stops or saturates along {parameter}:", ""]
    for c, r in rep.items():
        stop = r["stops"]
        sat = r["saturates"]
        stop_text = (
            f"first not complete at {parameter} = {stop['value']:.6g} ({stop['status']}: "
            f"{_reason(stop['message'])})"
            if stop
            else "complete at every value"
        )
        sat_text = (
            f"saturated from {parameter} = {sat['value']:.6g} (a valve at its limit "
            f"{100 * sat['fraction']:.3g} % of the run)"
            if sat
            else "never saturated"
        )
        lines.append(f"- {c}: {stop_text}; {sat_text}.")
    refused, message = _gait_refusals(table, parameter)
    if refused:
        lines += [
            "",
            f"The gait refuses {parameter} = {', '.join(f'{v:.6g}' for v in refused)} (every "
            f"set's run is an error): {_reason(message)}",
        ]
    return lines


def _per_value_lines(table: Any, spec: SweepSpec, parameter: str) -> list[str]:
    head = [parameter, "status", "reached (s)", "saturated", *(_L2_NAMES[c] for c in L2_COLUMNS)]
    head += ["landing error (m)", "energy per stride (J)"]
    lines = []
    for c in spec.controllers:
        sub = table[table["controller"] == c]
        sub = sub.iloc[np.argsort(numeric_values(sub[parameter]), kind="stable")]
        lines += [
            "",
            f"### {c}: figures against {parameter} (N unless stated)",
            "",
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
        ]
        for _, row in sub.iterrows():
            cells = [_value(row[parameter]), row["status"], _fmt(row[REACHED], ".4g")]
            cells.append("yes" if row["saturated"] else "no")
            cells += [_fmt(row[col]) for col in L2_COLUMNS]
            cells += [_fmt(row["landing_error"], ".3g"), _fmt(row["energy_per_stride"])]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def _statistics_lines(table: Any, spec: SweepSpec) -> list[str]:
    statuses = list(dict.fromkeys(["complete", "diverged", "error", *table["status"].unique()]))
    return statistics_lines(table, spec.controllers, statuses, {**WALKING_COLUMNS, REACHED: "s"})


def summary_markdown(table: Any, spec: SweepSpec, complete: bool = True) -> str:
    """A walking sweep's ``summary.md`` (module docstring)."""
    lines = [
        f"# Sweep summary: {spec.source}",
        "",
        f"Base scenario {spec.base_source} (walking), {spec.n_points} point(s) x "
        f"{len(spec.controllers)} controller set(s) ({', '.join(spec.controllers)}); metrics "
        f"over t >= {spec.metrics_from:g} s; presets {spec.presets or 'none'}.",
    ]
    lines.extend(sampling_lines(spec, len(table), complete))
    if len(table):
        for parameter in _numeric_parameters(spec):
            lines += _growth_lines(table, spec, parameter)
            lines += _per_value_lines(table, spec, parameter)
    lines += _statistics_lines(table, spec)
    return "\n".join(lines) + "\n"


def console_lines(table: Any, spec: SweepSpec) -> list[str]:
    """One line per set and numeric grid parameter for the console: the slopes of the single
    supports' L2 of F_b and F_f, and where the set stops."""
    out = []
    for parameter in _numeric_parameters(spec):
        unit = _unit(parameter)
        for c, r in growth_report(table, spec, parameter).items():
            fits = r["fits"]
            slopes = ", ".join(
                f"{_L2_NAMES[k]} {_fmt(fits[k]['slope'], '.3g')}"
                for k in ("left_back_l2", "left_foot_l2")
                if fits[k]
            )
            stop = r["stops"]
            where = f"; not complete from {stop['value']:.6g} ({stop['status']})" if stop else ""
            out.append(f"{c} over {parameter}: L2 slopes (N per {unit}) {slopes or '-'}{where}")
    return out


def draw_figures(table: Any, spec: SweepSpec, folder: Path) -> list[Path]:
    """``grid_<path>.png`` per numeric grid parameter: each L2, the landing error, the energy
    per stride and the valve peak against it, one line (the median over the other parameters)
    per set over its complete runs, every complete run a dot; returns the paths."""
    from matplotlib.figure import Figure

    written = []
    ok = table[table["status"] == "complete"]
    ncol = 4
    nrow = math.ceil(len(_FIGURE_COLUMNS) / ncol)
    for par in _numeric_parameters(spec):
        fig = Figure(figsize=(4.0 * ncol, 3.0 * nrow), layout="constrained")
        axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
        for ax, m in zip(axes, _FIGURE_COLUMNS, strict=False):
            median_lines(ax, ok, spec.controllers, par, m)
            ax.set_xlabel(f"{par} ({'m/s' if par == WALKING_SPEED else '-'})")
            ax.set_ylabel(f"{m} ({WALKING_COLUMNS[m]})")
            ax.grid(True, alpha=0.3)
        axes[0].legend(fontsize="small")
        for ax in axes[len(_FIGURE_COLUMNS) :]:
            ax.set_visible(False)
        path = folder / f"grid_{file_stem(par)}.png"
        fig.savefig(path, dpi=90)
        written.append(path)
    return written
