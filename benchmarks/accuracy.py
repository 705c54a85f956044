"""Accuracy of the default ``rk45`` integrator against fixed-step RK4 with 20 substeps.

``python -m benchmarks.accuracy [--duration T] [--out FILE]`` runs every packaged scenario
(set1-4) with every paper controller set (farc-c1-l1, farc-c2-l1, fsmc-c3-l1) and both interface
presets (paper, cuff) on the native backend, once with ``rk4`` and once with ``rk45``, and reports
for each case: the largest deviation of any logged signal divided by that signal's peak (per
column), the largest relative deviation of any number of ``metrics.json``, the plant
evaluations per simulated second of both, and the loop wall times side by side. The target
(docs/benchmarks.md): both deviations at most 1e-6.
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


def signal_deviation(ref: dict, other: dict) -> tuple[float, str]:
    """max over signals and columns of max_k |other - ref| / max_k |ref| (a column that is zero
    throughout uses 1), and the signal where it occurs."""
    worst, where = 0.0, ""
    for name, a in ref.items():
        a = np.asarray(a, dtype=float)
        b = np.asarray(other[name], dtype=float)
        if a.size == 0:
            continue
        peak = np.max(np.abs(a), axis=0)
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


def compare(scenario: str, controller: str, interface: str, duration: float) -> dict:
    """One case: rk4 and rk45 on the native backend, side by side."""
    from sim.loop import simulate

    runs = {}
    for integ in ("rk4", "rk45"):
        runs[integ] = simulate(
            scenario, controller, interface, duration=duration, backend="native", integrator=integ
        )
    a, b = runs["rk4"], runs["rk45"]
    sd, sw = signal_deviation(a.signals, b.signals)
    md, mw = metric_deviation(a.metrics().as_dict(), b.metrics().as_dict())
    return {
        "scenario": scenario,
        "controller": controller,
        "interface": interface,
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
    p.add_argument("--out", type=Path, help="write the cases as JSON there")
    args = p.parse_args(argv)
    rows = []
    print(
        "| scenario | controller | interface | signal dev. | (signal) | metric dev. | (metric) "
        "| evals/s rk4 | evals/s rk45 | wall rk4 (s) | wall rk45 (s) | rejected | forced |"
    )
    print("|---" * 13 + "|")
    for s in args.scenarios:
        for c in args.controllers:
            for i in args.interfaces:
                r = compare(s, c, i, args.duration)
                rows.append(r)
                print(
                    f"| {s} | {c} | {i} | {r['signal_deviation']:.2e} | {r['signal']} | "
                    f"{r['metric_deviation']:.2e} | {r['metric']} | "
                    f"{r['evaluations_per_s']['rk4']:.0f} | {r['evaluations_per_s']['rk45']:.0f} | "
                    f"{r['wall']['rk4']:.3f} | {r['wall']['rk45']:.3f} | "
                    f"{r['rk45_steps']['rejected']} | {r['rk45_steps']['forced']} |",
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
