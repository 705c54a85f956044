"""``exodyn compare``: the paper's three controller sets on one scenario.

Table 1 layout on screen, and with ``--out DIR``: ``metrics.json``, ``table.md``, ``table.csv``,
``figure.png`` (Figure 4 analogue), ``run.json`` and one saved run per controller in
``DIR/<name>/``.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from arc.controller_set import PAPER_CONTROLLERS
from sim import report
from sim.cli.options import (
    add_jobs_options,
    add_model_options,
    add_run_options,
    add_scenario_option,
    check_duration,
    controller_list_arg,
)
from sim.cli.output import (
    COMPARE_LAYOUT,
    RUN_MARKER,
    StagedFolder,
    check_output_folder,
    run_entries,
    run_record,
    save_runs,
    write_json,
)
from sim.cli.runs import RunOutcome, RunSpec, exit_code, run_all
from sim.model.scenario import load_scenario
from sim.results.result import SimulationResult
from sim.runtime.shutdown import deferred_signals

__all__ = ["add_parser", "compare_command"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command to the subparsers ``sub``."""
    p = sub.add_parser(
        "compare",
        help="run the paper's three controller sets on one scenario (Table 1, Figure 4)",
        description="Run several controller sets (default: the paper's three) on one scenario, "
        "print a table shaped like the paper's Table 1 and, with --out, write metrics.json, "
        "table.md, table.csv, figure.png and each run.",
    )
    add_scenario_option(p)
    p.add_argument(
        "--controllers",
        type=controller_list_arg,
        default=PAPER_CONTROLLERS,
        metavar="A,B,C",
        help=f"controller sets to compare (default: {','.join(PAPER_CONTROLLERS)})",
    )
    add_run_options(p)
    add_model_options(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="write the comparison there")
    add_jobs_options(p)
    p.set_defaults(handler=compare_command)


def _labelled(outcomes: Sequence[RunOutcome]) -> dict[str, SimulationResult]:
    """The runs with a result, by the paper's controller label (marked when not complete)."""
    return {
        report.marked_label(o.spec.controller, o.status): o.result
        for o in outcomes
        if o.result is not None
    }


def compare_command(args: argparse.Namespace) -> int:
    """``exodyn compare``: run the controller sets on one scenario, print and write the table."""
    prog = "exodyn compare"
    check_duration(args.scenario, args.duration, args.backend)
    if args.out is not None:
        check_output_folder(args.out, args.force, COMPARE_LAYOUT)
    specs = [
        RunSpec(
            args.scenario,
            name,
            args.interface,
            args.duration,
            args.backend,
            args.integrator,
            leg=args.leg,
            hydraulics=args.hydraulics,
            gains=args.gains,
        )
        for name in args.controllers
    ]
    outcomes, interrupted = run_all(specs, args, prog, args.jobs, args.scheduler)
    metrics = run_entries(outcomes)
    name = load_scenario(args.scenario).name
    print(report.format_text_table(metrics, title=f"{name}, interface {args.interface}"))
    if args.out is not None:
        with deferred_signals():  # a Ctrl-C now: the output is finished first
            staged = StagedFolder(args.out)
            try:
                out = staged.path
                # The paper's numbers go beside ours only for its own sets and interface.
                paper = (
                    report.PAPER_TABLE_TEXT.get(args.scenario)
                    if args.interface == "paper"
                    else None
                )
                markdown = report.format_markdown_table(metrics, paper_text=paper)
                if paper is not None:
                    markdown += (
                        f"\n\n'paper': Table {report.TABLE_NUMBERS[args.scenario]} of the paper "
                        f"(T = 10 s, K = 1 N/m).\n"
                    )
                (out / "table.md").write_text(markdown.rstrip("\n") + "\n", encoding="utf-8")
                (out / "table.csv").write_text(report.format_csv_table(metrics), encoding="utf-8")
                write_json(out / "metrics.json", metrics)
                save_runs(outcomes, out)
                results = _labelled(outcomes)
                if results:
                    from sim.results.plotting import plot_comparison

                    plot_comparison(results, out / "figure.png")
                write_json(out / RUN_MARKER, run_record("compare", args, outcomes))
                staged.publish()
            except BaseException:
                staged.discard()
                raise
        print(f"written to {args.out}")
    return exit_code(outcomes, interrupted)
