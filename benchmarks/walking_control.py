"""``python -m benchmarks.walking_control [--quick] [--out DIR]``: the walking controller sets'
cost (docs/walking_control.md), measured side by side in one process.

For each of ``walk-farc-c1``, ``walk-farc-c2``, ``walk-fsmc-c3`` and, for context, the compiled
``walk-pd``'s Python twin (``arc.walk_pd.WalkPD``): the `walk` scenario on the compiled plant
(``exodyn.walking.native.NativeStepper``), the controller's ``step`` timed with
``time.perf_counter_ns`` on every period until the run stops or ``--duration`` ends; median
and 90th percentile of the step, the plant's period beside it, and the real-time factor the
pair would give (one control period, 1 ms, over their sum). The walking sets run in Python
(they are not compiled): their step is what bounds a run.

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

__all__ = ["main", "measure"]

SETS = ("walk-farc-c1", "walk-farc-c2", "walk-fsmc-c3", "walk-pd")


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


def markdown(results: dict) -> str:
    """The results as a Markdown table."""
    env = results["environment"]
    lines = [
        "# Walking controller sets: step latency (Python) on the compiled plant",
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
    results = {"sets": {name: measure(name, duration) for name in SETS}}
    results["environment"] = {
        "duration": duration,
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
