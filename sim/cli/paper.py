"""``exodyn paper``: Sets 1-4 x the three controller sets into one folder.

Writes ``report.md`` (the paper's numbers beside ours, ratios, rankings, closed forms),
``table1..4.md/.csv``, ``figure4..7.png``, ``metrics.json``, ``predictions.json``,
``paper_tables.json``, ``run.json`` and the runs in ``DIR/<set>/<controller>/``.
"""

from __future__ import annotations

import argparse
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import exodyn
from exodyn.errors import ExodynError
from sim import report
from sim.cli.options import add_jobs_options, add_run_options, check_duration, set_list_arg
from sim.cli.output import (
    PAPER_LAYOUT,
    RUN_MARKER,
    StagedFolder,
    check_output_folder,
    run_entries,
    run_record,
    save_runs,
    write_json,
)
from sim.cli.runs import RunOutcome, RunSpec, exit_code, run_all
from sim.runtime.shutdown import deferred_signals

__all__ = ["add_parser", "paper_command"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``paper`` command to the subparsers ``sub``."""
    p = sub.add_parser(
        "paper",
        help="reproduce the paper's Tables 1-4 and Figures 4-7 with a report",
        description="Run Sets 1-4 with the paper's three controller sets and write the tables, "
        "the figures and report.md (the paper's numbers beside ours) into one folder.",
    )
    p.add_argument("--out", type=Path, metavar="DIR", required=True, help="output folder")
    p.add_argument(
        "--sets",
        type=set_list_arg,
        default=report.PAPER_SETS,
        metavar="A,B",
        help=f"the sets to run (default: {','.join(report.PAPER_SETS)})",
    )
    add_jobs_options(p)
    add_run_options(p)
    p.set_defaults(handler=paper_command)


def paper_command(args: argparse.Namespace) -> int:
    """``exodyn paper``: Sets 1-4 x the paper's controller sets into one folder with report.md."""
    prog = "exodyn paper"
    check_output_folder(args.out, args.force, PAPER_LAYOUT)
    specs = [
        RunSpec(s, c, args.interface, args.duration, args.backend, args.integrator)
        for s in args.sets
        for c in report.PAPER_CONTROLLER_ORDER
    ]
    durations = {s: check_duration(s, args.duration, args.backend) for s in args.sets}
    wall0 = time.perf_counter()
    outcomes, interrupted = run_all(specs, args, prog, args.jobs, args.scheduler)
    wall = time.perf_counter() - wall0

    by_set: dict[str, list[RunOutcome]] = {}
    for o in outcomes:
        by_set.setdefault(o.spec.scenario, []).append(o)
    ours: dict[str, dict[str, Any]] = {}
    predictions: dict[str, dict[str, Any]] = {}
    statuses: dict[str, dict[str, str]] = {}
    for s, runs in by_set.items():
        ours[s] = run_entries(runs)
        predictions[s] = {}
        for o in runs:
            if o.result is not None and o.result.time.size >= 2:
                try:
                    predictions[s][o.spec.controller] = report.closed_form_prediction(o.result)
                except (ExodynError, ValueError):
                    pass
        statuses[s] = {
            o.spec.controller: o.status + (f": {o.message}" if o.status != "complete" else "")
            for o in runs
        }
        number = report.TABLE_NUMBERS[s]
        print(report.format_text_table(ours[s], title=f"Table {number} ({s})"))
        print()

    with deferred_signals():  # a Ctrl-C now: the output is finished first
        staged = StagedFolder(args.out)
        try:
            out = staged.path
            figures: dict[str, str] = {}
            tables: dict[str, str] = {}
            for s, runs in by_set.items():
                number = report.TABLE_NUMBERS[s]
                (out / f"table{number}.md").write_text(
                    report.format_markdown_table(
                        ours[s],
                        paper_text=report.PAPER_TABLE_TEXT[s],
                        predictions=predictions[s],
                    )
                    + "\n",
                    encoding="utf-8",
                )
                tables[s] = f"table{number}.csv"
                (out / tables[s]).write_text(report.format_csv_table(ours[s]), encoding="utf-8")
                save_runs(runs, out / s)
                results = {o.spec.controller: o.result for o in runs if o.result is not None}
                if results:
                    figure = f"figure{report.FIGURE_NUMBERS[s]}.png"
                    if s == "set1":
                        from sim.results.plotting import plot_comparison

                        plot_comparison(
                            {report.marked_label(c, r.status): r for c, r in results.items()},
                            out / figure,
                        )
                    else:
                        report.plot_set_figure(
                            results,
                            out / figure,
                            extra={"set2": "theta_q", "set3": "tau_ez"}.get(s),
                            title=f"{s}: interaction force per controller "
                            f"(analogue of the paper's Figure {report.FIGURE_NUMBERS[s]})",
                        )
                    figures[s] = figure
            write_json(out / "metrics.json", ours)
            write_json(out / "predictions.json", predictions)
            write_json(
                out / "paper_tables.json",
                {
                    s: {c: {a: dict(v) for a, v in by_axis.items()} for c, by_axis in table.items()}
                    for s, table in report.PAPER_TABLES.items()
                },
            )
            distinct = sorted(set(durations.values()))
            info = {
                "duration": distinct[0] if len(distinct) == 1 else ", ".join(map(str, distinct)),
                "interface": args.interface,
                "backend": args.backend,
                "integrator": args.integrator,
                "jobs": args.jobs,
                "wall time (s)": round(wall, 1),
                "exodyn": exodyn.__version__,
                "created": datetime.now(UTC).isoformat(timespec="seconds"),
            }
            text = report.paper_report(
                ours,
                predictions=predictions,
                info=info,
                statuses=statuses,
                figures=figures,
                tables=tables,
            )
            (out / "report.md").write_text(text, encoding="utf-8")
            write_json(out / RUN_MARKER, run_record("paper", args, outcomes))
            staged.publish()
        except BaseException:
            staged.discard()
            raise
    print(f"report: {args.out / 'report.md'}")
    return exit_code(outcomes, interrupted)
