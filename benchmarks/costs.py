"""Two costs outside the step loop: ``python -m benchmarks.costs [--quick] [--out DIR]``.

1. **Setup build time** (``sim.build_setup("set1")``): the first build in the process (it
   computes the gain rule's leg bounds, 686 constrained-dynamics evaluations, and the
   scenario's box of poses, 2 x 20001 trajectory samples) and the builds after it (both cached
   by value in :mod:`arc.gains`), minimum and median of ``--repeats``. Target: 10 ms or less
   after the first.
2. **The frequency sweep's core use on 2 workers** (``sim/data/sweeps/frequency.toml``;
   ``--quick``: 8 runs of 1 s): ``sim.batch.sweep.run_sweep`` with ``workers=2`` (the engine starts and closes its own local cluster, its start-up included)
   over a grid of the wearer's frequency (Set 1, FARC+C2+L1 and FSMC+C3+L1, native backend),
   core use = sum of the runs' wall times (the table's ``wall_time``) / (2 x the sweep's wall
   time). 1 would be both cores busy with runs from the call to the return.

Writes ``DIR/costs.json`` and ``DIR/costs.md`` (default ``$TMPDIR/exodyn-benchmarks``, outside
the source tree) and prints the table. Measured, never asserted in tests (a shared machine).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks.output import default_out, json_default

__all__ = ["measure_setup", "measure_sweep_core_use", "markdown", "main"]

DEFAULT_OUT = default_out()


def measure_setup(repeats: int = 20) -> dict:
    """Wall time (s) of ``build_setup("set1")``: the first in this process and the next ones."""
    from sim.model.setup import build_setup

    t = time.perf_counter()
    build_setup("set1")
    first = time.perf_counter() - t
    after = []
    for _ in range(repeats):
        t = time.perf_counter()
        build_setup("set1")
        after.append(time.perf_counter() - t)
    return {
        "first": first,
        "after_min": min(after),
        "after_median": statistics.median(after),
        "repeats": repeats,
        "target_after": 0.010,
    }


def measure_sweep_core_use(quick: bool = False) -> dict:
    """The packaged frequency sweep (``sim/data/sweeps/frequency.toml``: 25 frequencies x 2
    controller sets, 11 s runs) with ``workers=2``, or with ``quick`` a sweep of 8 runs of 1 s
    (4 frequencies); its core use (module docstring)."""
    from sim.batch import sweep

    if quick:
        spec = sweep.load_spec(
            {
                "scenario": "set1",
                "controllers": ["farc-c2-l1", "fsmc-c3-l1"],
                "interface": "paper",
                "duration": 1.0,
                "backend": "native",
                "grid": {"human.omega": {"geomspace": [2.0, 12.0, 4]}},
            }
        )
    else:
        spec = sweep.load_spec(sweep.spec_path("frequency"))
    tmp = Path(tempfile.mkdtemp(prefix="exodyn-costs-"))
    try:
        t = time.perf_counter()
        outcome = sweep.run_sweep(spec, tmp / "sweep", workers=2, quiet=True, figures=False)
        wall = time.perf_counter() - t
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    runs = [float(w) for w in outcome.table["wall_time"]]
    return {
        "runs": len(runs),
        "duration": spec.run_duration,
        "workers": 2,
        "sum_run_wall": sum(runs),
        "sweep_wall": wall,
        "core_use": sum(runs) / (2 * wall),
        "engine": outcome.engine,
        "failed": outcome.failed,
    }


def markdown(results: dict) -> str:
    s, w = results["setup"], results["sweep"]
    load = results["load_average"]
    return "\n".join(
        [
            f"# Costs outside the step loop ({results['cpus']} CPUs, load average "
            f"{load[0]:.2f} at the start, {load[1]:.2f} at the end)",
            "",
            "| figure | value |",
            "| --- | --- |",
            f'| `build_setup("set1")`, first in the process | {1e3 * s["first"]:.1f} ms |',
            f'| `build_setup("set1")` after the first, min / median of {s["repeats"]} | '
            f"{1e3 * s['after_min']:.2f} / {1e3 * s['after_median']:.2f} ms (target <= "
            f"{1e3 * s['target_after']:.0f} ms) |",
            f"| frequency sweep, {w['runs']} runs of {w['duration']:g} s on 2 workers: sum of "
            f"run wall times / (2 x sweep wall, cluster start included) | "
            f"{w['sum_run_wall']:.2f} s / (2 x {w['sweep_wall']:.2f} s) = "
            f"**{w['core_use']:.2f}** |",
            "",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.costs", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--quick", action="store_true", help="a sweep of 8 runs of 1 s")
    ap.add_argument("--repeats", type=int, default=20, help="setup builds after the first")
    ap.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})"
    )
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    results: dict = {"setup": measure_setup(args.repeats)}
    results["sweep"] = measure_sweep_core_use(args.quick)
    results["load_average"] = [load0, os.getloadavg()[0]]
    results["cpus"] = os.cpu_count()
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "costs.json").write_text(json.dumps(results, indent=1, default=json_default))
    md = markdown(results)
    (args.out / "costs.md").write_text(md)
    print(md)
    print(f"wrote {args.out / 'costs.md'} and {args.out / 'costs.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
