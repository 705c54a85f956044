"""``python -m benchmarks.walking [--quick] [--out DIR]``: the cost of the walking plant on the
native backend (docs/benchmarks.md, docs/design.md §10).

1. **One derivative in C++ against its Pinocchio floor**: ``exodyn._native.WalkingPlant.
   time_pieces`` (timed in C++, std::chrono) at a double-support and a single-support state of
   the ``walk`` scenario: ``floor`` (``pinocchio::computeAllTerms`` +
   ``updateFramePlacements``, what the Python reference calls), ``terms`` (the derivative's own
   Pinocchio pass: computeAllTerms' recursion less the terms the plant does not read, with the
   five frames' LOCAL_WORLD_ALIGNED Jacobians and classical accelerations) and ``derivative``
   (the whole state rate: straps, cylinders, constraint rows, the KKT solve). The Python
   reference's ``WalkingPlant.derivatives_unchecked`` is timed beside it (time.perf_counter).
2. **A walk with walk-pd on the native backend**: the ``walk`` scenario (10 s, 0.5 s with
   ``--quick``) through ``sim.backends.native_family.run_native_walk_pd`` (what
   ``sim.api.run(setup, backend="native")`` runs for the named walk-pd: one compiled
   ``WalkingPlant.cycle`` per period, the measurement, the compiled walk-pd, the log and the
   period in C++, the state check in Python only when the compiled check is not clearly
   passed): the wall time, the real-time factor (simulated s per wall s, against
   :data:`TARGET_RTF`), the derivative evaluations and where the time goes per control
   period, from the run's own C++ timing of each part (``WalkingPlant.cycle_times``): the
   measurement (one evaluation), walk-pd's step, the log, the period (its derivatives at the
   cost of part 1, and the rest of it: the RK4 arithmetic, the event checks and the event
   location), the compiled state check, and the Python loop with the bindings (the wall time
   less the compiled parts). When the factor is below the target: the derivative cost that
   would reach it with the rest unchanged. The same walk with walk-pd as a Python object
   (the reference loop on the compiled plant, the measurement and log compiled) on a shorter
   run, and the Python backend on a 0.3 s run for the ratio.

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
from sim.backends.native_family import run_native_walk_pd
from sim.model.setup import as_scenario, build_setup

__all__ = ["main", "measure_derivative", "measure_walk", "per_period"]

DEFAULT_OUT = default_out()
SCENARIO = "walk"
CONTROLLER = "walk-pd"
#: (label, time) of the sampled states: double support, right support
STATES = (("double support", 0.05), ("single support", 0.3))
#: The real-time factor aimed at (simulated s per wall s, one core).
TARGET_RTF = 5.0


def _say(msg: str) -> None:
    print(msg, flush=True)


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


def measure_walk(duration: float, object_duration: float, python_duration: float) -> dict:
    """Wall time and real-time factor of the walk on the native backend with the compiled
    walk-pd, with walk-pd as a Python object on the compiled plant (``object_duration``), and
    the Python backend on a shorter run (``python_duration``)."""
    sc = as_scenario(SCENARIO).with_duration(duration)
    setup = build_setup(sc, CONTROLLER)
    stepper = NativeStepper(setup.plant, sc.dt, sc.substeps)
    cpu0 = time.process_time()
    res = run_native_walk_pd(setup, stepper)
    cpu = time.process_time() - cpu0
    wall = float(res.meta["wall_time"])
    parts = stepper.cycle_times()
    compiled = sum(parts[k] for k in PARTS)
    native = {
        "duration": duration,
        "status": res.status,
        "wall_time": wall,
        "real_time_factor": duration / wall,
        "cpu_time": cpu,
        "cpu_real_time_factor": duration / cpu,
        "compiled_time": compiled,
        "compiled_share": compiled / wall,
        "parts": parts,
        "evaluations": stepper.evaluations,
        "periods": int(round(duration / sc.dt)),
        "events": len(res.meta.get("events", ())),
    }
    osc = as_scenario(SCENARIO).with_duration(object_duration)
    base = build_setup(osc, CONTROLLER)
    obj = run(build_setup(osc, base.make_controller()), backend="native")
    ow = float(obj.meta["wall_time"])
    python_object = {
        "duration": object_duration,
        "wall_time": ow,
        "real_time_factor": object_duration / ow,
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
    return {"native": native, "python_object": python_object, "python": python}


#: The parts of a cycle timed in C++ (``WalkingPlant.cycle_times``), in the order of a cycle.
PARTS = ("measurement", "controller", "log", "period", "check")


def per_period(walk: dict, derivative: float) -> dict:
    """Seconds per control period of each part of the run: the C++ parts
    (:data:`PARTS`), the period's derivatives (its evaluations times ``derivative``, the cost
    of one derivative timed alone) and the rest of the period, and the Python loop with the
    bindings (wall time less the compiled parts); ``total`` = wall / periods."""
    p, n = walk["parts"], walk["periods"]
    cycles = max(int(p["cycles"]), 1)
    out = {k: p[k] / cycles for k in PARTS}
    evals = p["period_evaluations"] / cycles
    out["period_derivatives"] = evals * derivative
    out["period_rest"] = out["period"] - out["period_derivatives"]
    out["period_evaluations"] = evals
    out["python"] = (walk["wall_time"] - walk["compiled_time"]) / cycles
    out["total"] = walk["wall_time"] / n
    return out


def budget(walk: dict, derivative: float) -> dict:
    """What the derivative would have to cost (s) for :data:`TARGET_RTF` with everything else
    (the controller, the measurement, the log, the events' extra work, the Python loop)
    unchanged: (duration / target - (wall - evaluations * derivative)) / evaluations."""
    n = walk["evaluations"]
    rest = walk["wall_time"] - n * derivative
    allowed = walk["duration"] / TARGET_RTF - rest
    return {
        "derivative": derivative,
        "evaluations_per_period": n / walk["periods"],
        "rest": rest,
        "rest_per_period": rest / walk["periods"],
        "needed_derivative": allowed / n if allowed > 0 else 0.0,
    }


def markdown(results: dict) -> str:
    us = 1e6
    lines = [
        "## Walking plant on the native backend",
        "",
        "One derivative (us per call; C++ timed in C++, Python with time.perf_counter):",
        "",
        "| state | computeAllTerms floor | own terms + frames | C++ derivative | Python derivative |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for label, d in results["derivative"].items():
        lines.append(
            f"| {label} | {d['floor'] * us:.2f} | {d['terms'] * us:.2f} | "
            f"{d['derivative'] * us:.2f} | {d['python_derivative'] * us:.0f} |"
        )
    w, p = results["walk"]["native"], results["walk"]["python"]
    o, b = results["walk"]["python_object"], results["budget"]
    pp = results["per_period"]
    lines += [
        "",
        f"`{SCENARIO}` with `{CONTROLLER}` compiled, {w['duration']:g} s on the native backend: "
        f"wall {w['wall_time']:.2f} s, real-time factor {w['real_time_factor']:.2f} (target "
        f"{TARGET_RTF:g}; status {w['status']}, {w['events']} events, {w['evaluations']} "
        f"derivative evaluations, {b['evaluations_per_period']:.2f} per period); "
        f"{100 * w['compiled_share']:.0f} % of the wall time in the compiled calls. CPU time "
        f"{w['cpu_time']:.2f} s (real-time factor {w['cpu_real_time_factor']:.2f}; a wall time "
        "well above it is time the process waited for a core on a loaded machine).",
        "",
        "Where a control period's time goes (us per period; the run's own C++ timing of each "
        "part, `WalkingPlant.cycle_times`; the derivatives at the mean of the two states "
        f"above, {b['derivative'] * us:.2f} us):",
        "",
        "| part | us per period | share |",
        "| --- | ---: | ---: |",
    ]
    rows = (
        ("measurement (one plant evaluation)", pp["measurement"]),
        ("walk-pd step (compiled)", pp["controller"]),
        ("log (one sample)", pp["log"]),
        (
            f"period: {pp['period_evaluations']:.2f} derivatives",
            pp["period_derivatives"],
        ),
        ("period: the rest (RK4 arithmetic, event checks and location)", pp["period_rest"]),
        ("state check (compiled)", pp["check"]),
        ("Python loop and bindings", pp["python"]),
        ("total (wall / periods)", pp["total"]),
    )
    for label, sec in rows:
        lines.append(f"| {label} | {sec * us:.1f} | {100 * sec / pp['total']:.0f} % |")
    lines += [
        "",
        (
            f"Real-time factor {TARGET_RTF:g} reached."
            if w["real_time_factor"] >= TARGET_RTF
            else f"For {TARGET_RTF:g}x the derivative would need to cost "
            f"{b['needed_derivative'] * us:.2f} us (or the evaluations per period shrink)."
        ),
        "",
        f"walk-pd as a Python object on the compiled plant (measurement and log compiled), "
        f"{o['duration']:g} s: wall {o['wall_time']:.2f} s, real-time factor "
        f"{o['real_time_factor']:.2f}.",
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
    n, duration, obj_duration, py_duration = (
        (2000, 0.5, 0.2, 0.1) if args.quick else (20000, 10.0, 1.0, 0.3)
    )
    _say("one walking derivative: C++ pieces and the Python reference ...")
    results: dict = {"derivative": measure_derivative(n)}
    _say(f"the {SCENARIO} scenario with {CONTROLLER}, {duration:g} s on the native backend ...")
    results["walk"] = measure_walk(duration, obj_duration, py_duration)
    single = results["derivative"]["single support"]["derivative"]
    double = results["derivative"]["double support"]["derivative"]
    results["budget"] = budget(results["walk"]["native"], 0.5 * (single + double))
    results["per_period"] = per_period(results["walk"]["native"], 0.5 * (single + double))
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
