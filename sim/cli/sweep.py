"""``exodyn sweep SPEC.toml --out DIR``: many runs from one spec (:mod:`sim.batch.sweep`).

``[--workers N | --scheduler ADDRESS] [--dashboard] [--resume] [--save-runs] [--quiet]``. The runs go on a
Dask ``LocalCluster`` of N worker processes (default: the machine's cores), on an existing
scheduler, or with ``--workers 1`` in this process, in order. Writes ``DIR/runs.csv``,
``DIR/runs.parquet``, ``DIR/spec.toml``, ``DIR/summary.md`` and figures; ``--resume`` continues
a killed sweep. Exit code 0 when the sweep ran (diverged runs are rows of the table, counted on
screen), 2 for a bad spec (nothing runs), 130 interrupted (the finished chunks are kept).
A packaged spec is named by its file's stem (``exodyn sweep frequency``, ``exodyn sweep
walking_speed``: the walking sets from 0.4 to 1.4 m/s, docs/walking_studies.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.cli.errors import EXIT_OK, note
from sim.cli.options import add_engine_options

__all__ = ["add_parser", "sweep_command"]

PROG = "exodyn sweep"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` command to the subparsers ``sub``."""
    p = sub.add_parser(
        "sweep",
        help="run a parameter sweep or Monte Carlo study from a spec (Dask distributed)",
        description="Run every point of a sweep spec (a [grid] of dotted parameter paths and/or "
        "[random] draws) with each controller set, on Dask distributed or in process, and write "
        "runs.csv, runs.parquet, spec.toml, summary.md and figures into DIR. "
        "Packaged specs (sim/data/sweeps/): frequency (the stance leg's wearer frequency), "
        "walking_speed (the walking sets against the walking speed).",
    )
    from sim.batch.sweep import packaged_specs

    p.add_argument(
        "spec",
        metavar="SPEC.toml",
        help=f"the sweep spec: a TOML file, or a packaged one by name "
        f"({', '.join(packaged_specs())})",
    )
    p.add_argument("--out", type=Path, metavar="DIR", required=True, help="output folder")
    add_engine_options(p)
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep saved in DIR (same spec): run only the missing points",
    )
    p.add_argument(
        "--save-runs", action="store_true", help="also save every run's signals in DIR/runs/"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=sweep_command)


def sweep_command(args: argparse.Namespace) -> int:
    """``exodyn sweep``: check the whole spec, run the missing points, print the counts."""
    from sim.batch.sweep import load_spec, run_sweep
    from sim.batch.sweep.summary import crossover_lines
    from sim.batch.sweep.walking_summary import console_lines

    spec = load_spec(args.spec)
    outcome = run_sweep(
        spec,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        quiet=args.quiet,
        save_runs=args.save_runs,
        dashboard=args.dashboard,
    )
    table = outcome.table
    from sim.batch.tasks import STATUSES

    # the batch's statuses, then any other a run reported (a walking run's pull, slip)
    statuses = [s for s in STATUSES if s != "interrupted"]
    statuses += [s for s in dict.fromkeys(table["status"]) if s not in statuses]
    counts = ", ".join(f"{s} {int((table['status'] == s).sum())}" for s in statuses)
    if not args.quiet:
        note(PROG, f"{outcome.engine}; {outcome.ran} run(s) in {outcome.wall_time:.1f} s")
    print(
        f"{len(table)} runs ({outcome.skipped} already in {args.out}): {counts}; saturated "
        f"{int(table['saturated'].sum())}"
    )
    for line in crossover_lines(table, spec):
        print(line)
    if spec.family == "walking":
        for line in console_lines(table, spec):
            print(line)
    print(f"written to {args.out} (summary.md, runs.csv, runs.parquet)")
    return EXIT_OK
