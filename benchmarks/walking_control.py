"""``python -m benchmarks.walking_control [--quick] [--out DIR]``: the walking controller sets'
cost (docs/walking_control.md, docs/native_backend.md), measured side by side in one process.

1. **The Python step**: for each of ``walk-farc-c1``, ``walk-farc-c2``, ``walk-fsmc-c3`` and,
   for context, walk-pd's Python twin (``arc.walk_pd.WalkPD``): the `walk` scenario on the
   compiled plant (``exodyn.walking.native.NativeStepper``), the Python controller's ``step``
   timed with ``time.perf_counter_ns`` on every period until the run stops or ``--duration``
   ends; median and 90th percentile of the step, the plant's period beside it, and the
   real-time factor the pair would give (one control period, 1 ms, over their sum).
2. **The compiled step and the compiled run**: the same sets compiled (``exodyn._native.
   WalkingARC``, ``WalkPD``) on the native backend (``sim.backends.native_family.
   run_native_walking``: one ``WalkingPlant.cycle`` per period) on `walk` and `walk_slow`
   until the run stops (none of the three sets walks a whole stride): per control period the
   run's own C++ timing of each part (``WalkingPlant.cycle_times``: the measurement, the
   controller's step, the log, the plant's period, the state check), the real-time factor
   (simulated s per wall s) over the simulated time the run covers, by wall and by CPU time,
   the best of ``REPEATS`` runs. No set walks 10 s: the longest run (and its factor) is named.

Writes ``DIR/walking_control.md`` and ``.json`` (default ``$TMPDIR/exodyn-benchmarks``, outside
the source tree). Speed is measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from benchmarks.output import default_out

__all__ = ["main", "measure", "measure_compiled"]

SETS = ("walk-farc-c1", "walk-farc-c2", "walk-fsmc-c3", "walk-pd")
#: The scenarios of the compiled runs (walk_slow: the sets walk longer there).
SCENARIOS = ("walk", "walk_slow")
#: The parts of a cycle timed in C++ (``WalkingPlant.cycle_times``), in the order of a cycle.
PARTS = ("measurement", "controller", "log", "period", "check")
REPEATS = 5


def measure(name: str, duration: float) -> dict:
    """Per-period step and plant times (s) of controller set ``name`` on ``walk``."""
    from exodyn.walking.native import NativeStepper
    from sim.model.setup import build_setup

    setup = build_setup("walk", controller=name)
    plant, ctrl = setup.plant, setup.make_controller()
    dt = float(setup.scenario.dt)
    stepper = NativeStepper(plant, dt, int(setup.scenario.substeps))
    x = plant.initial_state(0.0)
    ctrl.initialise(plant.measure(0.0, x), dt=dt)
    steps, periods, stop = [], [], ""
    for k in range(int(round(duration / dt))):
        t = k * dt
        m = plant.measure(t, x)
        t0 = time.perf_counter_ns()
        u = ctrl.step(m)
        t1 = time.perf_counter_ns()
        try:
            x = stepper.period(t, x, u)
        except Exception as exc:  # a stop: the samples so far are the measurement
            stop = f"{type(exc).__name__} at t = {t:.3f} s"
            break
        t2 = time.perf_counter_ns()
        steps.append(t1 - t0)
        periods.append(t2 - t1)
    s, p = np.array(steps) * 1e-9, np.array(periods) * 1e-9
    return {
        "periods": int(s.size),
        "step_median": float(np.median(s)),
        "step_p90": float(np.percentile(s, 90)),
        "plant_median": float(np.median(p)),
        "real_time_factor": float(dt / (np.median(s) + np.median(p))),
        "stop": stop,
    }


def measure_compiled(name: str, scenario: str, duration: float, repeats: int = REPEATS) -> dict:
    """The compiled set ``name`` on the native backend over ``scenario`` (up to ``duration``
    s or its stop): the best of ``repeats`` runs by wall time, its per-period C++ timings (s)
    and real-time factors over the simulated time covered."""
    from exodyn.errors import SimulationError
    from exodyn.walking.native import NativeStepper
    from sim.backends.native_family import run_native_walking
    from sim.model.setup import as_scenario, build_setup

    sc = as_scenario(scenario).with_duration(duration)
    setup = build_setup(sc, name)
    best: dict | None = None
    for _ in range(repeats):
        stepper = NativeStepper(setup.plant, sc.dt, sc.substeps)
        cpu0 = time.process_time()
        try:
            res = run_native_walking(setup, stepper)
        except SimulationError as exc:  # a stop: the partial result
            res = exc.result  # type: ignore[attr-defined]
        cpu = time.process_time() - cpu0
        wall = float(res.meta["wall_time"])
        if best is None or wall < best["wall_time"]:
            parts = stepper.cycle_times()
            n = int(parts["cycles"])
            covered = float(res.signals["t"][-1])
            best = {
                "scenario": scenario,
                "status": res.status,
                "covered": covered,
                "periods": n,
                "wall_time": wall,
                "cpu_time": cpu,
                "real_time_factor": covered / wall,
                "cpu_real_time_factor": covered / cpu,
                "per_period": {k: parts[k] / n for k in PARTS},
                "derivatives_per_period": parts["period_evaluations"] / n,
            }
    assert best is not None
    return best


def markdown(results: dict) -> str:
    """The results as a Markdown table."""
    env = results["environment"]
    lines = [
        "# Walking controller sets: step latency on the compiled plant",
        "",
        "## The sets in Python (arc.walking.WalkingARC, arc.walk_pd.WalkPD)",
        "",
        f"`walk`, up to {env['duration']} s or the run's stop; load {env['load_start']:.2f} -> "
        f"{env['load_end']:.2f}, {env['cpus']} CPUs.",
        "",
        "| set | periods | step median (us) | step p90 (us) | plant period (us) | "
        "real-time factor | stop |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for name, r in results["sets"].items():
        lines.append(
            f"| {name} | {r['periods']} | {r['step_median'] * 1e6:.0f} | "
            f"{r['step_p90'] * 1e6:.0f} | {r['plant_median'] * 1e6:.0f} | "
            f"{r['real_time_factor']:.2f} | {r['stop'] or '-'} |"
        )
    compiled = results.get("compiled", {})
    if compiled:
        lines += [
            "",
            "## The sets compiled (exodyn._native.WalkingARC / WalkPD) on the native backend",
            "",
            f"Each run until its stop (or {env['compiled_duration']} s), the best of "
            f"{env['repeats']} by wall time; us per control period from the run's own C++ "
            "timing (`WalkingPlant.cycle_times`); the real-time factor over the simulated "
            "time the run covers.",
            "",
            "| scenario | set | status | covered (s) | controller step (us) | measurement (us) | "
            "plant period (us) | wall / period (us) | real-time factor (wall) | (CPU) |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for key, r in compiled.items():
            pp = r["per_period"]
            lines.append(
                f"| {r['scenario']} | {key.split('/')[1]} | {r['status']} | {r['covered']:.3f} | "
                f"{pp['controller'] * 1e6:.1f} | {pp['measurement'] * 1e6:.1f} | "
                f"{pp['period'] * 1e6:.1f} | {r['wall_time'] / r['periods'] * 1e6:.1f} | "
                f"{r['real_time_factor']:.2f} | {r['cpu_real_time_factor']:.2f} |"
            )
        sets = {k: r for k, r in compiled.items() if not k.endswith("/walk-pd")}
        longest = max(sets, key=lambda k: sets[k]["covered"])
        r = sets[longest]
        lines += [
            "",
            f"No walking set walks 10 s: the longest run is {longest.replace('/', ' with ')}, "
            f"{r['covered']:.3f} s ({r['status']}), at a real-time factor of "
            f"{r['real_time_factor']:.2f} (wall; {r['cpu_real_time_factor']:.2f} by CPU time) "
            "over the time it covers.",
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Entry point (module docstring)."""
    default = default_out()
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.walking_control",
        description="The walking controller sets' step latency on the compiled plant "
        "(docs/benchmarks.md).",
    )
    ap.add_argument("--quick", action="store_true", help="0.1 s of walking per set")
    ap.add_argument("--out", type=Path, default=default, help=f"output folder ({default})")
    args = ap.parse_args(argv)
    duration = 0.1 if args.quick else 0.5
    load0 = os.getloadavg()[0]
    results: dict = {"sets": {name: measure(name, duration) for name in SETS}}
    compiled_duration = 0.2 if args.quick else 1.0
    repeats = 1 if args.quick else REPEATS
    results["compiled"] = {
        f"{scenario}/{name}": measure_compiled(name, scenario, compiled_duration, repeats)
        for scenario in SCENARIOS
        for name in SETS
    }
    results["environment"] = {
        "duration": duration,
        "compiled_duration": compiled_duration,
        "repeats": repeats,
        "load_start": load0,
        "load_end": os.getloadavg()[0],
        "cpus": os.cpu_count(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "walking_control.json").write_text(json.dumps(results, indent=1))
    md = markdown(results)
    (args.out / "walking_control.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
