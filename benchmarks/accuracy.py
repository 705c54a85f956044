"""Accuracy of the default ``rk45`` integrator against fixed-step RK4 with 20 substeps.

``python -m benchmarks.accuracy [--duration T] [--out FILE]`` runs every packaged scenario
(set1-4) with every paper controller set (farc-c1-l1, farc-c2-l1, fsmc-c3-l1) and both interface
presets (paper, cuff) on the native backend, once with ``rk4`` and once with ``rk45``, and reports
for each case: the largest deviation of any logged signal divided by that signal's peak (per
column), the largest relative deviation of any number of ``metrics.json``, the plant
evaluations per simulated second of both, and the loop wall times side by side. The target
(docs/benchmarks.md): both deviations at most 1e-6.

The loop errors z2 = x_2a - x_m, z3 = x_3a - dx_r and z4 = F_L - F_Ld are differences of nearly
equal quantities: they are measured on the peak of their operands (x_e, dx_m, F_L), as in
tests/test_native.py, and their deviation on their own peak is reported beside
(``own_peak``). ``--floor`` adds, per case, fixed-step RK4 with 40 substeps against 20: the
closed loop's own sensitivity to the integration (what any two accurate integrators differ by).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

__all__ = ["signal_deviation", "metric_deviation", "flat_metrics", "compare", "main"]

SCENARIOS = ("set1", "set2", "set3", "set4")
CONTROLLERS = ("farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1")
INTERFACES = ("paper", "cuff")


#: The loop errors and the quantities they are the difference of.
OPERANDS = {"z2": ("x_e", slice(0, 2)), "z3": ("dx_m", slice(None)), "z4": ("F_L", slice(None))}


def signal_deviation(ref: dict, other: dict, own_peak: bool = False) -> tuple[float, str]:
    """max over signals and columns of max_k |other - ref| / max_k |ref| (a column that is zero
    throughout uses 1), and the signal where it occurs; z2, z3 and z4 on the peak of their
    operands (:data:`OPERANDS`, per column) unless ``own_peak``."""
    worst, where = 0.0, ""
    for name, a in ref.items():
        a = np.asarray(a, dtype=float)
        b = np.asarray(other[name], dtype=float)
        if a.size == 0:
            continue
        peak = np.max(np.abs(a), axis=0)
        if name in OPERANDS and not own_peak:
            op, cols = OPERANDS[name]
            peak = np.maximum(peak, np.max(np.abs(np.asarray(ref[op])[:, cols]), axis=0))
        peak = np.where(peak > 0.0, peak, 1.0)
        d = float(np.max(np.max(np.abs(b - a), axis=0) / peak))
        if d > worst:
            worst, where = d, name
    return worst, where


def flat_metrics(metrics: object, prefix: str = "") -> dict[str, float | None]:
    """The numbers of a metrics dict (``Metrics.as_dict()``, nested), keyed by their path."""
    out: dict[str, float | None] = {}
    if isinstance(metrics, dict):
        for k, v in metrics.items():
            out.update(flat_metrics(v, f"{prefix}{k}."))
    elif isinstance(metrics, (list, tuple)):
        for i, v in enumerate(metrics):
            out.update(flat_metrics(v, f"{prefix}{i}."))
    elif isinstance(metrics, (int, float)) and not isinstance(metrics, bool):
        out[prefix.rstrip(".")] = float(metrics)
    elif metrics is None:
        out[prefix.rstrip(".")] = None
    return out


def metric_deviation(ref: dict, other: dict) -> tuple[float, str]:
    """max over the numbers of two metrics dicts of |other - ref| / |ref| (0 when equal, inf
    when only one is None or ref is 0 and other is not), and the key where it occurs."""
    fa, fb = flat_metrics(ref), flat_metrics(other)
    worst, where = 0.0, ""
    for k, a in fa.items():
        b = fb.get(k)
        if a == b:
            continue
        if a is None or b is None or a == 0.0:
            d = math.inf
        else:
            d = abs(b - a) / abs(a)
        if d > worst:
            worst, where = d, k
    return worst, where


def compare(
    scenario: str,
    controller: str,
    interface: str,
    duration: float,
    floor: bool = False,
    hydraulics: str = "ideal",
) -> dict:
    """One case: rk4 and rk45 on the native backend, side by side (and rk4 with 40 substeps
    with ``floor``); ``hydraulics``: the true plant's preset or file (docs/design.md §7)."""
    import dataclasses

    from sim.api import simulate
    from sim.model.scenario import load_scenario

    sc = load_scenario(scenario).with_duration(duration)
    runs = {}
    for integ in ("rk4", "rk45"):
        runs[integ] = simulate(
            sc, controller, interface, backend="native", integrator=integ, hydraulics=hydraulics
        )
    a, b = runs["rk4"], runs["rk45"]
    sd, sw = signal_deviation(a.signals, b.signals)
    own = {k: a.signals[k] for k in OPERANDS}
    od, ow = signal_deviation(own, {k: b.signals[k] for k in OPERANDS}, own_peak=True)
    md, mw = metric_deviation(a.metrics().as_dict(), b.metrics().as_dict())
    extra = {}
    if floor:
        c = simulate(
            dataclasses.replace(sc, substeps=2 * sc.substeps),
            controller,
            interface,
            backend="native",
            integrator="rk4",
            hydraulics=hydraulics,
        )
        extra["floor_signal_deviation"] = signal_deviation(a.signals, c.signals)[0]
        extra["floor_own_peak"] = signal_deviation(
            own, {k: c.signals[k] for k in OPERANDS}, own_peak=True
        )[0]
        extra["floor_metric_deviation"] = metric_deviation(
            a.metrics().as_dict(), c.metrics().as_dict()
        )[0]
    return {
        **extra,
        "own_peak": od,
        "own_peak_signal": ow,
        "scenario": scenario,
        "controller": controller,
        "interface": interface,
        "hydraulics": hydraulics,
        "duration": duration,
        "status": [a.meta["status"], b.meta["status"]],
        "signal_deviation": sd,
        "signal": sw,
        "metric_deviation": md,
        "metric": mw,
        "evaluations_per_s": {
            k: r.meta["integrator_stats"]["evaluations"] / duration for k, r in runs.items()
        },
        "rk45_steps": {
            k: b.meta["integrator_stats"][k] for k in ("accepted", "rejected", "forced")
        },
        "wall": {k: r.meta["wall_time"] for k, r in runs.items()},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.accuracy", description=__doc__)
    p.add_argument("--duration", type=float, default=10.0, help="s (default 10)")
    p.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    p.add_argument("--controllers", nargs="*", default=list(CONTROLLERS))
    p.add_argument("--interfaces", nargs="*", default=list(INTERFACES))
    p.add_argument("--hydraulics", default="ideal", help="preset or TOML file (default ideal)")
    p.add_argument("--floor", action="store_true", help="also rk4 with 2x the substeps")
    p.add_argument("--out", type=Path, help="write the cases as JSON there")
    args = p.parse_args(argv)
    rows = []
    print(
        "| scenario | controller | interface | signal dev. | (signal) | metric dev. | (metric) "
        "| z own peak | evals/s rk4 | evals/s rk45 | wall rk4 (s) | wall rk45 (s) | rejected "
        "| forced |" + (" floor: signal, z own peak, metric |" if args.floor else "")
    )
    print("|---" * (15 if args.floor else 14) + "|")
    for s in args.scenarios:
        for c in args.controllers:
            for i in args.interfaces:
                r = compare(s, c, i, args.duration, args.floor, args.hydraulics)
                rows.append(r)
                fl = (
                    f" {r['floor_signal_deviation']:.1e}, {r['floor_own_peak']:.1e}, "
                    f"{r['floor_metric_deviation']:.1e} |"
                    if args.floor
                    else ""
                )
                print(
                    f"| {s} | {c} | {i} | {r['signal_deviation']:.2e} | {r['signal']} | "
                    f"{r['metric_deviation']:.2e} | {r['metric']} | {r['own_peak']:.1e} | "
                    f"{r['evaluations_per_s']['rk4']:.0f} | {r['evaluations_per_s']['rk45']:.0f} | "
                    f"{r['wall']['rk4']:.3f} | {r['wall']['rk45']:.3f} | "
                    f"{r['rk45_steps']['rejected']} | {r['rk45_steps']['forced']} |{fl}",
                    flush=True,
                )
    worst_s = max(r["signal_deviation"] for r in rows)
    worst_m = max(r["metric_deviation"] for r in rows)
    print(f"\nworst signal deviation {worst_s:.2e}, worst metric deviation {worst_m:.2e}")
    if args.out is not None:
        args.out.write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
