"""The summary and the figures of a sweep (see :mod:`sim.batch.sweep`).

:func:`summary_markdown`: per controller, the median and the 5th/95th percentiles of every
metric over the complete runs, and the counts by status (and of saturated runs); with a
``[summary.crossover]`` table, where the two controllers' metric curves cross in the grid, beside
the closed form of docs/design.md §6 (:mod:`sim.analysis.closed_forms`) when the parameter is the wearer's
motion frequency ``human.omega``. A walking scenario's summary and figures are
:mod:`sim.batch.sweep.walking_summary`'s. :func:`crossover_report` gives the same numbers as a dict.
:func:`draw_figures`: each metric against each grid parameter per controller (median line over
the other parameters, every run as a dot), and histograms of the metrics for random draws.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sim.analysis.closed_forms import closed_form_crossover, grid_crossovers, steady_amplitude
from sim.batch.sweep.spec import SweepSpec
from sim.batch.sweep.summary_lines import (
    file_stem,
    median_lines,
    numeric_values,
    sampling_lines,
    statistics_lines,
)
from sim.batch.tasks import METRIC_COLUMNS, STATUSES

__all__ = [
    "summary_markdown",
    "crossover_report",
    "crossover_lines",
    "draw_figures",
    "METRIC_UNITS",
]

METRIC_UNITS = {
    "l2_x": "N",
    "l2_y": "N",
    "max_x": "N",
    "max_y": "N",
    "final_x": "N",
    "final_y": "N",
    "u_max_x": "V",
    "u_max_y": "V",
    "e_l2_x": "m",
    "e_l2_y": "m",
    "e_max_x": "m",
    "e_max_y": "m",
}


def _fmt(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4g}"


def _closed_form_inputs(spec: SweepSpec, pair: list[str]) -> dict | None:
    """K, K1, Gamma1 per axis and the motion amplitude per axis, when the closed form applies."""
    highs = [c.split("-")[0] for c in pair]
    if sorted(highs) != ["farc", "fsmc"] or any(
        p.startswith(("gains.", "design.", "human.amplitude", "human.offset")) for p in spec.paths
    ):
        return None
    human = spec.base_definition.get("human", {})
    amp = human.get("amplitude")
    if not (isinstance(amp, list) and len(amp) == 1 and isinstance(amp[0], list)):
        return None
    from arc.gains import default_gains
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg
    from sim.report import high_level_gains

    itf = load_interface_params(spec.interface)
    gains = default_gains(load_leg(), itf).as_dict()
    farc = pair[highs.index("farc")]
    fsmc = pair[highs.index("fsmc")]
    k1a, g1a = high_level_gains(gains, farc)
    k1b, _ = high_level_gains(gains, fsmc)
    return {
        "farc": farc,
        "fsmc": fsmc,
        "stiffness": [float(k) for k in itf.stiffness],
        "K1_farc": [float(v) for v in k1a],
        "Gamma1": [float(v) for v in g1a],
        "K1_fsmc": [float(v) for v in k1b],
        "amplitude": [float(a) for a in amp[0]],
    }


def crossover_report(table: Any, spec: SweepSpec) -> dict | None:
    """The crossover of ``spec.crossover`` in the table, with the closed form's beside it.

    Returns ``{"parameter", "controllers", "metrics": {metric: {"simulated": [values],
    "closed_form": value or None, "closed_form_formula": sqrt(K Gamma1 / 2) or None}},
    "closed_form_inputs": {...} or None, "curves": {...}}``; None without ``spec.crossover``."""
    cx = spec.crossover
    if cx is None:
        return None
    par, pair = cx["parameter"], cx["controllers"]
    ok = table[table["status"] == "complete"]
    inputs = _closed_form_inputs(spec, pair) if par == "human.omega" else None
    out: dict[str, Any] = {
        "parameter": par,
        "controllers": pair,
        "metrics": {},
        "closed_form_inputs": inputs,
        "curves": {},
    }
    for metric in cx["metric"]:
        curves = {}
        for c in pair:
            sub = ok[ok["controller"] == c]
            x = numeric_values(sub[par])
            med = {xv: float(np.median(sub[metric].to_numpy()[x == xv])) for xv in np.unique(x)}
            curves[c] = med
        xs = sorted(set(curves[pair[0]]) & set(curves[pair[1]]))
        a = [curves[pair[0]][v] for v in xs]
        b = [curves[pair[1]][v] for v in xs]
        positive = all(v > 0 for v in xs)
        sim = grid_crossovers(xs, a, b, log_x=positive)
        entry: dict[str, Any] = {"simulated": sim, "closed_form": None, "closed_form_formula": None}
        if inputs is not None and metric[-1] in "xy" and metric.split("_")[0] in ("max", "l2"):
            j = 0 if metric.endswith("_x") else 1
            entry["closed_form"] = closed_form_crossover(
                stiffness=inputs["stiffness"][j],
                K1_farc=inputs["K1_farc"][j],
                Gamma1=inputs["Gamma1"][j],
                K1_fsmc=inputs["K1_fsmc"][j],
            )
            entry["closed_form_formula"] = math.sqrt(
                inputs["stiffness"][j] * inputs["Gamma1"][j] / 2
            )
        out["metrics"][metric] = entry
        out["curves"][metric] = {"x": xs, pair[0]: a, pair[1]: b}
    return out


def _crossover_lines(rep: dict) -> list[str]:
    par, pair = rep["parameter"], rep["controllers"]
    hz = par == "human.omega"

    def f(w: float | None) -> str:
        if w is None:
            return "-"
        return f"{w:.4g} rad/s ({w / (2 * math.pi):.4g} Hz)" if hz else f"{w:.6g}"

    lines = [
        "",
        f"## Crossover: {pair[0]} against {pair[1]} over {par}",
        "",
        f"Where the median of each metric of {pair[0]} crosses that of {pair[1]} (log-linear "
        "interpolation between neighbouring grid values).",
    ]
    inputs = rep["closed_form_inputs"]
    if inputs is not None:
        lines.append(
            "Closed form (docs/design.md §6): steady amplitudes of "
            "F = K s² x_h / (s² + K K1 s + K Γ1) (FARC) and F = K s x_h / (s + K K1) (FSMC), "
            f"crossing where ω² = K Γ1 / 2 (K = {inputs['stiffness']} N/m, "
            f"K1 = {inputs['K1_farc']} m/(N s), Γ1 = {inputs['Gamma1']} m/(N s²)). It is the "
            "crossing of the steady amplitudes, the closed form of `max_*`; `l2_*` over a window "
            "that is not a whole number of periods of the motion may cross elsewhere."
        )
    lines += [
        "",
        "| metric | simulated crossover | closed form | sqrt(K Γ1 / 2) | simulated / closed form |",
        "|---|---|---|---|---|",
    ]
    for metric, e in rep["metrics"].items():
        sim = e["simulated"]
        cf = e["closed_form"]
        ratio = f"{sim[0] / cf:.4f}" if sim and cf else "-"
        sim_text = ", ".join(f(v) for v in sim) if sim else "no crossing in the grid"
        lines.append(
            f"| {metric} | {sim_text} | {f(cf)} | {f(e['closed_form_formula'])} | {ratio} |"
        )
    if inputs is not None and hz:
        metric = next((m for m in rep["metrics"] if m.startswith("max_")), None)
        if metric is not None:
            j = 0 if metric.endswith("_x") else 1
            cur = rep["curves"][metric]
            lines += [
                "",
                f"{metric} (N) against the closed-form steady amplitude (the runs' metrics are "
                "taken after `metrics_from`, once the start transient has died out):",
                "",
                f"| ω (rad/s) | f (Hz) | {inputs['farc']} | closed form | {inputs['fsmc']} | closed form |",
                "|---|---|---|---|---|---|",
            ]
            for k, w in enumerate(cur["x"]):
                ca = steady_amplitude(
                    w,
                    stiffness=inputs["stiffness"][j],
                    K1=inputs["K1_farc"][j],
                    Gamma1=inputs["Gamma1"][j],
                    adaptive=True,
                    amplitude=inputs["amplitude"][j],
                )
                cb = steady_amplitude(
                    w,
                    stiffness=inputs["stiffness"][j],
                    K1=inputs["K1_fsmc"][j],
                    Gamma1=0.0,
                    adaptive=False,
                    amplitude=inputs["amplitude"][j],
                )
                va = cur[pair[0]][k] if pair[0] == inputs["farc"] else cur[pair[1]][k]
                vb = cur[pair[1]][k] if pair[1] == inputs["fsmc"] else cur[pair[0]][k]
                lines.append(
                    f"| {w:.4g} | {w / (2 * math.pi):.4g} | {_fmt(va)} | {_fmt(ca)} | "
                    f"{_fmt(vb)} | {_fmt(cb)} |"
                )
    return lines


def summary_markdown(table: Any, spec: SweepSpec, complete: bool = True) -> str:
    """The sweep's ``summary.md`` (module docstring; a walking scenario's:
    :func:`sim.batch.sweep.walking_summary.summary_markdown`)."""
    if spec.family == "walking":
        from sim.batch.sweep import walking_summary

        return walking_summary.summary_markdown(table, spec, complete)
    lines = [
        f"# Sweep summary: {spec.source}",
        "",
        f"Base scenario {spec.base_source}, interface {spec.interface}, "
        f"{spec.n_points} point(s) x {len(spec.controllers)} controller set(s); "
        f"metrics over t >= {spec.metrics_from:g} s.",
    ]
    lines.extend(sampling_lines(spec, len(table), complete))
    lines += statistics_lines(
        table, spec.controllers, STATUSES, {m: METRIC_UNITS[m] for m in METRIC_COLUMNS}
    )
    rep = crossover_report(table, spec)
    if rep is not None:
        lines += _crossover_lines(rep)
    return "\n".join(lines) + "\n"


def draw_figures(table: Any, spec: SweepSpec, folder: Path) -> list[Path]:
    """Write the figures into ``folder``; returns their paths (a walking scenario's:
    :func:`sim.batch.sweep.walking_summary.draw_figures`)."""
    from matplotlib.figure import Figure

    if spec.family == "walking":
        from sim.batch.sweep import walking_summary

        return walking_summary.draw_figures(table, spec, folder)

    written = []
    ok = table[table["status"] == "complete"]
    ncol = 4
    nrow = math.ceil(len(METRIC_COLUMNS) / ncol)
    for par, values in spec.grid.items():
        if len(values) < 2:
            continue
        fig = Figure(figsize=(4.0 * ncol, 3.0 * nrow), layout="constrained")
        axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
        for ax, m in zip(axes, METRIC_COLUMNS, strict=False):
            median_lines(ax, ok, spec.controllers, par, m)
            ax.set_xlabel(par)
            ax.set_ylabel(f"{m} ({METRIC_UNITS[m]})")
            xs = numeric_values(ok[par])
            if np.all(xs[np.isfinite(xs)] > 0) and len(values) > 2:
                ax.set_xscale("log")
            finite = ok[m].to_numpy(dtype=float)
            if np.all(finite[np.isfinite(finite)] > 0) and np.isfinite(finite).any():
                ax.set_yscale("log")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].legend(fontsize="small")
        for ax in axes[len(METRIC_COLUMNS) :]:
            ax.set_visible(False)
        path = folder / f"grid_{file_stem(par)}.png"
        fig.savefig(path, dpi=90)
        written.append(path)
    if spec.random:
        fig = Figure(figsize=(4.0 * ncol, 3.0 * nrow), layout="constrained")
        axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
        for ax, m in zip(axes, METRIC_COLUMNS, strict=False):
            for c in spec.controllers:
                y = ok[ok["controller"] == c][m].to_numpy(dtype=float)
                y = y[np.isfinite(y)]
                if y.size:
                    ax.hist(y, bins=min(30, max(5, y.size // 3)), alpha=0.5, label=c)
            ax.set_xlabel(f"{m} ({METRIC_UNITS[m]})")
            ax.set_ylabel("runs")
        axes[0].legend(fontsize="small")
        for ax in axes[len(METRIC_COLUMNS) :]:
            ax.set_visible(False)
        path = folder / "random_histograms.png"
        fig.savefig(path, dpi=90)
        written.append(path)
        fig = Figure(figsize=(4.0 * len(spec.random), 3.0), layout="constrained")
        axes = fig.subplots(1, len(spec.random), squeeze=False).ravel()
        first = table[table["controller"] == spec.controllers[0]]
        for ax, par in zip(axes, spec.random, strict=True):
            ax.hist(numeric_values(first[par]), bins=min(30, max(5, len(first) // 3)))
            ax.set_xlabel(par)
            ax.set_ylabel("draws")
        path = folder / "random_parameters.png"
        fig.savefig(path, dpi=90)
        written.append(path)
    return written


def crossover_lines(table: Any, spec: SweepSpec) -> list[str]:
    """One line per crossover metric for the console: simulated crossing and closed form."""
    rep = crossover_report(table, spec)
    if rep is None:
        return []
    hz = rep["parameter"] == "human.omega"

    def f(w: float | None) -> str:
        if w is None:
            return "-"
        return f"{w:.4g} rad/s ({w / (2 * math.pi):.4g} Hz)" if hz else f"{w:.6g}"

    a, b = rep["controllers"]
    out = []
    for metric, e in rep["metrics"].items():
        sim = ", ".join(f(v) for v in e["simulated"]) or "none in the grid"
        cf = f" ; closed form {f(e['closed_form'])}" if e["closed_form"] is not None else ""
        out.append(f"crossover of {metric}, {a} against {b} over {rep['parameter']}: {sim}{cf}")
    return out
