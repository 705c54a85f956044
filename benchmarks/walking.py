"""``python -m benchmarks.walking [--quick] [--out DIR]``: the cost of the walking plant on the
native backend (docs/benchmarks.md, docs/design.md §10).

1. **One derivative in C++ against its Pinocchio floor**: ``exodyn._native.WalkingPlant.
   time_pieces`` (timed in C++, std::chrono) at a double-support and a single-support state of
   the ``walk`` scenario: ``floor`` (``pinocchio::computeAllTerms`` +
   ``updateFramePlacements``, the Pinocchio calls every derivative makes), ``terms`` (with the
   five frames' LOCAL_WORLD_ALIGNED Jacobians and classical accelerations) and ``derivative``
   (the whole state rate: straps, cylinders, constraint rows, the KKT solve). The Python
   reference's ``WalkingPlant.derivatives_unchecked`` is timed beside it (time.perf_counter).
2. **A walk with walk-pd on the native backend**: the ``walk`` scenario (10 s, 0.5 s with
   ``--quick``) through ``sim.api.run(setup, backend="native")`` (the reference loop with the
   compiled stepper, exodyn.walking.native.NativeStepper): the loop's wall time, the real-time
   factor (simulated s per wall s) and the share spent in the compiled stepper (the rest is
   the Python loop: walk-pd, the plant's measurement and logged sample); the Python backend on
   a 0.3 s run for the ratio.

Writes ``DIR/walking.md`` and ``DIR/walking.json`` (default ``$TMPDIR/exodyn-benchmarks``).
Speed is measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from benchmarks.output import default_out
from exodyn.walking.native import NativeStepper, native_plant
from sim import backends
from sim.api import run
from sim.loop import run_loop
from sim.model.setup import as_scenario, build_setup

__all__ = ["main", "measure_derivative", "measure_walk"]

DEFAULT_OUT = default_out()
SCENARIO = "walk"
CONTROLLER = "walk-pd"
#: (label, time) of the sampled states: double support, right support
STATES = (("double support", 0.05), ("single support", 0.3))


def _say(msg: str) -> None:
    print(msg, flush=True)


class _TimedStepper(NativeStepper):
    """The compiled stepper with the wall time spent in its periods."""

    seconds = 0.0

    def period(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        try:
            return super().period(t, x, u)
        finally:
            self.seconds += time.perf_counter() - t0


def measure_derivative(n: int) -> dict:
    """Seconds per call of the pieces of one derivative (C++) and of the Python derivative."""
    setup = build_setup(SCENARIO, CONTROLLER)
    plant, sc = setup.plant, setup.scenario
    compiled = native_plant(plant, sc.dt, sc.substeps)
    u = np.array([0.2, -0.1, 0.15, -0.05])
    out = {}
    for label, t in STATES:
        x = plant.initial_state(t)
        pieces = compiled.time_pieces(t, x, u, n)
        m = max(50, n // 200)
        t0 = time.perf_counter()
        for _ in range(m):
            plant.derivatives_unchecked(t, x, u)
        python = (time.perf_counter() - t0) / m
        out[label] = {
            "floor": pieces["floor"],
            "terms": pieces["terms"],
            "derivative": pieces["derivative"],
            "python_derivative": python,
        }
    return out


def measure_walk(duration: float, python_duration: float) -> dict:
    """Wall time and real-time factor of the walk on the native backend (and the Python one
    on a shorter run)."""
    sc = as_scenario(SCENARIO).with_duration(duration)
    setup = build_setup(sc, CONTROLLER)
    stepper = _TimedStepper(setup.plant, sc.dt, sc.substeps)
    res = run_loop(setup, progress=None, stepper=stepper, backend="native")
    wall = float(res.meta["wall_time"])
    native = {
        "duration": duration,
        "status": res.status,
        "wall_time": wall,
        "real_time_factor": duration / wall,
        "stepper_time": stepper.seconds,
        "stepper_share": stepper.seconds / wall,
        "evaluations": stepper.evaluations,
        "events": len(res.meta.get("events", ())),
    }
    short = build_setup(as_scenario(SCENARIO).with_duration(python_duration), CONTROLLER)
    ref = run(short, backend="python")
    nat = run(short, backend="native")
    pw, nw = float(ref.meta["wall_time"]), float(nat.meta["wall_time"])
    python = {
        "duration": python_duration,
        "python_wall_time": pw,
        "python_real_time_factor": python_duration / pw,
        "native_wall_time": nw,
        "ratio": pw / nw,
    }
    return {"native": native, "python": python}


def markdown(results: dict) -> str:
    us = 1e6
    lines = [
        "## Walking plant on the native backend",
        "",
        "One derivative (us per call; C++ timed in C++, Python with time.perf_counter):",
        "",
        "| state | Pinocchio floor | + frames | C++ derivative | Python derivative |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for label, d in results["derivative"].items():
        lines.append(
            f"| {label} | {d['floor'] * us:.2f} | {d['terms'] * us:.2f} | "
            f"{d['derivative'] * us:.2f} | {d['python_derivative'] * us:.0f} |"
        )
    w, p = results["walk"]["native"], results["walk"]["python"]
    lines += [
        "",
        f"`{SCENARIO}` with `{CONTROLLER}`, {w['duration']:g} s on the native backend: wall "
        f"{w['wall_time']:.2f} s, real-time factor {w['real_time_factor']:.3f} (status "
        f"{w['status']}, {w['events']} events, {w['evaluations']} derivative evaluations); "
        f"{100 * w['stepper_share']:.0f} % of the wall time in the compiled stepper, the rest "
        "in the Python loop (controller, measurement, logged sample).",
        "",
        f"{p['duration']:g} s: Python backend {p['python_wall_time']:.2f} s (real-time factor "
        f"{p['python_real_time_factor']:.4f}), native {p['native_wall_time']:.2f} s: "
        f"{p['ratio']:.1f}x.",
        "",
        f"Load average {results['environment']['load_start']:.1f} -> "
        f"{results['environment']['load_end']:.1f}, {results['environment']['cpus']} CPUs.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.walking",
        description="The walking plant's compiled derivative against its Pinocchio floor, and "
        "the walk scenario's real-time factor on the native backend (docs/benchmarks.md).",
    )
    ap.add_argument("--quick", action="store_true", help="a 0.5 s walk, fewer calls")
    ap.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})"
    )
    args = ap.parse_args(argv)
    backends.load_native()
    load0 = os.getloadavg()[0]
    n, duration, py_duration = (2000, 0.5, 0.1) if args.quick else (20000, 10.0, 0.3)
    _say("one walking derivative: C++ pieces and the Python reference ...")
    results: dict = {"derivative": measure_derivative(n)}
    _say(f"the {SCENARIO} scenario with {CONTROLLER}, {duration:g} s on the native backend ...")
    results["walk"] = measure_walk(duration, py_duration)
    results["environment"] = {
        "load_start": load0,
        "load_end": os.getloadavg()[0],
        "cpus": os.cpu_count(),
        "quick": args.quick,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "walking.json").write_text(json.dumps(results, indent=1))
    md = markdown(results)
    (args.out / "walking.md").write_text(md)
    _say(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
