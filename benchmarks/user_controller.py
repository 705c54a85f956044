"""``python -m benchmarks.user_controller [--quick] [--out DIR]``: the cost of a controller of
the user's own (docs/extending.md), measured side by side in one process.

1. **Native plant + Python controller against the all-Python reference**: Set 1 with the
   paper's FARC+C2+L1 given as an object (``controller=setup.controller_set()``, the Python
   code the name runs), with the default integrator (``rk45``, error-controlled
   Dormand-Prince inside each control period; the scenario's ``substeps`` is recorded but only
   ``rk4`` uses it): the plant in C++
   (``exodyn._native.PlantStepper``) with the Python controller called once per period,
   against the Python reference loop (``sim.loop.run_python``) on the same setup, and the
   all-native loop of the name for context. The native runs are repeated around the Python run
   (half before, half after); the ratio is Python / median native. The agreement (worst
   max|difference| / peak over x_e, q, P1, P2, F_hm, u) is printed beside it.
2. **Step latency of the compiled controller sets used alone**: ``NativeControllerSet.step``
   (``arc.native_controller``) called from Python on the recorded measurements of a 0.3 s run,
   each call timed with ``time.perf_counter_ns``: median and 99th percentile, for the paper's
   three sets, beside the same statistics of the Python ``ControllerSet.step``.

Writes ``DIR/user_controller.md`` and ``DIR/user_controller.json`` (default
``$TMPDIR/exodyn-benchmarks``, outside the source tree). Speed is measured here, never asserted
in tests.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from arc.base import Measurement
from arc.controller_set import PAPER_CONTROLLERS
from arc.native_controller import NativeControllerSet
from benchmarks.output import default_out
from sim import backends
from sim.api import run
from sim.loop import run_python
from sim.model.scenario import load_scenario
from sim.model.setup import build_setup

__all__ = ["main", "measure_latency", "measure_runs"]

DEFAULT_OUT = default_out()  # outside the source tree (benchmarks/output.py)
SET = "set1"
#: The full runs: the adaptive C2 set (the regressor makes its Python step the costliest) and
#: the PID C1 set (the cheapest Python step).
RUN_CONTROLLERS = ("farc-c2-l1", "farc-c1-l1")


def _say(msg: str) -> None:
    print(msg, flush=True)


def _agreement(ref, other) -> float:
    worst = 0.0
    for name in ("x_e", "q", "P1", "P2", "F_hm", "u"):
        a, b = ref.signals[name], other.signals[name]
        worst = max(worst, float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300)))
    return worst


def measure_runs(controller: str, duration: float, repeats: int) -> dict:
    """Loop wall times (result.meta["wall_time"]) of the three ways to run Set 1 with the
    controller set ``controller``."""
    sc = load_scenario(SET).with_duration(duration)
    named = build_setup(sc, controller)
    obj = build_setup(sc, named.controller_set())
    plant_runs, native_runs = [], []
    before = repeats - repeats // 2

    def native_pair() -> object:
        r = run(obj, backend="native")
        plant_runs.append(float(r.meta["wall_time"]))
        n = run(named, backend="native")
        native_runs.append(float(n.meta["wall_time"]))
        _say(
            f"  native plant + Python controller {plant_runs[-1]:.3f} s, all native "
            f"{native_runs[-1]:.3f} s"
        )
        return r

    res_plant = None
    for _ in range(before):
        res_plant = native_pair()
    _say(f"  Python reference, {duration:g} s simulated (this takes a while) ...")
    ref = run_python(named)
    py = float(ref.meta["wall_time"])
    _say(f"  Python reference {py:.2f} s")
    for _ in range(before, repeats):
        res_plant = native_pair()
    med_plant = statistics.median(plant_runs)
    med_native = statistics.median(native_runs)
    return {
        "scenario": SET,
        "controller": controller,
        "duration": duration,
        "substeps": sc.substeps,
        "python_loop": py,
        "native_plant_python_controller_loop": plant_runs,
        "all_native_loop": native_runs,
        "ratio_python_over_native_plant": py / med_plant,
        "ratio_python_over_all_native": py / med_native,
        "per_period_native_plant_python_controller": med_plant / (round(duration / sc.dt) + 1),
        "agreement_native_plant_vs_python": _agreement(ref, res_plant),
    }


def _measurements(name: str) -> tuple[object, list[Measurement]]:
    setup = build_setup(load_scenario(SET).with_duration(0.3), name)
    s = backends.run_native(setup).signals
    ms = [
        Measurement(
            float(s["t"][k]),
            s["F_hm"][k].copy(),
            float(s["tau_ez"][k]),
            s["q"][k].copy(),
            s["dq"][k].copy(),
            s["P1"][k].copy(),
            s["P2"][k].copy(),
        )
        for k in range(len(s["t"]))
    ]
    return setup, ms


def _step_times(ctrl, ms: list[Measurement], passes: int) -> np.ndarray:
    times = []
    clock = time.perf_counter_ns
    for _ in range(passes):
        ctrl.initialise(ms[0])
        for m in ms[1:]:
            t0 = clock()
            ctrl.step(m)
            times.append(clock() - t0)
    return np.asarray(times, dtype=float) * 1e-9


def measure_latency(passes: int) -> dict:
    """Per-call step latency from Python, compiled and Python controller sets."""
    out = {}
    for name in PAPER_CONTROLLERS:
        setup, ms = _measurements(name)
        nat = NativeControllerSet(setup.controller_set())
        py = setup.controller_set()
        _step_times(nat, ms, 1)  # warm-up
        t_nat = _step_times(nat, ms, passes)
        t_py = _step_times(py, ms, max(1, passes // 5))
        out[name] = {
            side: {
                "median": float(np.median(t)),
                "p99": float(np.percentile(t, 99)),
                "max": float(np.max(t)),
                "calls": int(t.size),
            }
            for side, t in (("native", t_nat), ("python", t_py))
        }
        n, p = out[name]["native"], out[name]["python"]
        _say(
            f"  {name}: native median {n['median'] * 1e6:.2f} us, p99 {n['p99'] * 1e6:.2f} us; "
            f"python median {p['median'] * 1e6:.1f} us, p99 {p['p99'] * 1e6:.1f} us"
        )
    return out


def markdown(results: dict) -> str:
    first = next(iter(results["runs"].values()))
    lines = [
        "# A controller of the user's own: measured cost",
        "",
        f"{first['scenario']}, the controller set given as an object "
        f"(controller=setup.controller_set()), {first['duration']:g} s simulated, "
        f"{first['substeps']} RK4 substeps; loop wall time (result.meta['wall_time']); native "
        f"runs repeated {len(first['all_native_loop'])} times around one Python run (median).",
        "",
        "| set | Python reference (s) | native plant + Python controller (s) | ratio | "
        "all native, the name (s) | ratio | agreement |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results["runs"].items():
        lines.append(
            f"| {name} | {r['python_loop']:.2f} | "
            f"{statistics.median(r['native_plant_python_controller_loop']):.3f} | "
            f"{r['ratio_python_over_native_plant']:.1f}x | "
            f"{statistics.median(r['all_native_loop']):.3f} | "
            f"{r['ratio_python_over_all_native']:.0f}x | "
            f"{r['agreement_native_plant_vs_python']:.1e} |"
        )
    lines += [
        "",
        "ratio: Python reference / that run; agreement: worst max|difference| / peak of the "
        "native plant + Python controller run against the reference (x_e, q, P1, P2, F_hm, u).",
        "",
        "Step latency of one controller set called from Python on recorded measurements "
        "(time.perf_counter_ns per call):",
        "",
        "| set | compiled median (us) | compiled p99 (us) | Python median (us) | Python p99 (us) |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, v in results["latency"].items():
        n, p = v["native"], v["python"]
        lines.append(
            f"| {name} | {n['median'] * 1e6:.2f} | {n['p99'] * 1e6:.2f} | "
            f"{p['median'] * 1e6:.1f} | {p['p99'] * 1e6:.1f} |"
        )
    env = results["environment"]
    lines += [
        "",
        f"Load average at start {env['load_start']:.2f}, end {env['load_end']:.2f}; "
        f"{env['cpus']} CPUs.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.user_controller",
        description="Native plant + Python controller against the Python reference, and the "
        "step latency of the compiled controller sets (docs/benchmarks.md).",
    )
    ap.add_argument("--quick", action="store_true", help="0.5 s runs, fewer repeats")
    ap.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})"
    )
    args = ap.parse_args(argv)
    backends.load_native()
    load0 = os.getloadavg()[0]
    duration, repeats, passes = (0.5, 3, 5) if args.quick else (2.0, 5, 20)
    results: dict = {"runs": {}}
    for name in RUN_CONTROLLERS:
        _say(f"native plant + Python controller vs the Python reference, {name} ...")
        results["runs"][name] = measure_runs(name, duration, repeats)
    _say("step latency of the compiled controller sets ...")
    results["latency"] = measure_latency(passes)
    results["environment"] = {
        "load_start": load0,
        "load_end": os.getloadavg()[0],
        "cpus": os.cpu_count(),
        "quick": args.quick,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "user_controller.json").write_text(json.dumps(results, indent=1))
    md = markdown(results)
    (args.out / "user_controller.md").write_text(md)
    _say(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
