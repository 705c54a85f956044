"""``exodyn study layers``: which control layer sets the interaction force (sim/batch/study/).

Every controller set under the ladder of plant conditions (ideal; + valve dynamics; + friction;
+ leakage; + entrained air; + realistic sensors; all together), then the slowest clean spool of
each set by bisection on ``valve_bandwidth``, beside the linear estimate from the L1 loop. With
``--out DIR``: ``metrics.json`` ({condition: {controller: {"status", "x", "y", ...}}}),
``table.md``, ``figure.png`` (L2[F], log scale), ``report.md``, ``bandwidth.json``,
``linear.json`` and ``run.json``. The runs go on the batch engine (``--jobs N`` local
workers, ``--scheduler ADDRESS`` a Dask scheduler's); Ctrl-C or SIGTERM keeps the runs that had
finished: the folder is written with them (the table and report headed "Interrupted", no
finding drawn) and the exit code is 130 (143).
"""

from __future__ import annotations

import argparse
import sys
from datetime import UTC, datetime
from pathlib import Path

from exodyn.interface import INTERFACE_PRESETS
from sim.batch import study
from sim.batch.study import report as layers
from sim.cli.errors import EXIT_FAILED, EXIT_OK, note
from sim.cli.options import (
    BACKENDS,
    add_jobs_options,
    add_scenario_option,
    check_duration,
    controller_list_arg,
    duration_arg,
)
from sim.cli.output import RUN_MARKER, STUDY_LAYOUT, StagedFolder, check_output_folder, write_json
from sim.results.result import software_versions
from sim.runtime.shutdown import Terminated, deferred_signals

__all__ = ["add_parser", "layers_command"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``study`` command (with its ``layers`` study) to the subparsers ``sub``."""
    p = sub.add_parser(
        "study",
        help="studies over many runs: layers (which control layer sets the force)",
        description="Studies over many runs.",
    )
    studies = p.add_subparsers(dest="study", metavar="STUDY")
    lay = studies.add_parser(
        "layers",
        help="every controller set under the ladder ideal -> realistic plant and sensors",
        description="Run every controller set (FARC/FSMC x C1/C2/C3 x L1) under the ladder "
        "ideal; + valve dynamics; + friction; + leakage; + entrained air; + realistic sensors; "
        "all together, then find each set's slowest clean spool bandwidth by bisection, beside "
        "the linear estimate from the L1 loop. Writes metrics.json, table.md, figure.png and "
        "report.md to --out.",
    )
    add_scenario_option(lay)
    lay.add_argument(
        "--interface",
        choices=INTERFACE_PRESETS,
        default="cuff",
        help="interface stiffness preset (default: cuff, K = 1e4 N/m: with the paper's K = 1 N/m "
        "realistic force sensing swamps the force)",
    )
    lay.add_argument(
        "--controllers",
        type=controller_list_arg,
        default=study.CONTROLLER_NAMES,
        metavar="A,B,...",
        help="controller sets (default: all six, FARC/FSMC x C1/C2/C3 x L1)",
    )
    lay.add_argument(
        "--duration",
        type=duration_arg,
        metavar="S",
        help="simulated duration of every run in s (default: the scenario's)",
    )
    lay.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="simulation backend (default: native when it is built, else python)",
    )
    lay.add_argument("--out", type=Path, required=True, metavar="DIR", help="write the study there")
    add_jobs_options(lay)
    lay.add_argument(
        "--steps",
        type=int,
        default=study.BANDWIDTH_STEPS,
        metavar="N",
        help=f"bisection steps on the spool bandwidth (default: {study.BANDWIDTH_STEPS})",
    )
    lay.add_argument(
        "--no-bandwidth", action="store_true", help="skip the spool-bandwidth bisection"
    )
    lay.add_argument(
        "--force",
        action="store_true",
        help="replace an existing output folder (only one that holds earlier exodyn output)",
    )
    lay.add_argument("--quiet", action="store_true", help="no progress bar")
    lay.set_defaults(handler=layers_command, integrator="rk4")
    p.set_defaults(handler=_no_study, parser=p)


def _no_study(args: argparse.Namespace) -> int:
    args.parser.print_usage(sys.stderr)
    note("exodyn study", "choose a study: layers")
    return 2


def layers_command(args: argparse.Namespace) -> int:
    """``exodyn study layers``: run the study, write the folder, print the report."""
    from tqdm import tqdm

    prog = "exodyn study layers"
    duration = check_duration(args.scenario, args.duration)
    check_output_folder(args.out, args.force, STUDY_LAYOUT)
    if args.steps < 1 or args.steps > 30:
        from sim.cli.errors import UsageError

        raise UsageError(f"argument --steps: {args.steps} must be an integer in [1, 30]")
    n_ctrl = len(args.controllers)
    bars: dict[str, tqdm] = {}

    def progress(stage: str, done: int, total: int) -> None:
        if args.quiet:
            return
        if stage not in bars:
            desc = "ladder runs" if stage == "ladder" else "bandwidth searches"
            bars[stage] = tqdm(total=total, desc=f"{prog}: {desc}", unit="run" if stage == "ladder" else "set")  # fmt: skip
        bar = bars[stage]
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    if not args.quiet:
        note(
            prog,
            f"{args.scenario}, interface {args.interface}, T = {duration:g} s, backend "
            f"{args.backend}: {len(study.CONDITIONS)} conditions x {n_ctrl} controller sets"
            + ("" if args.no_bandwidth else f", then {n_ctrl} bandwidth bisections")
            + (f", on {args.scheduler}" if args.scheduler else ""),
        )
    from sim.model.scenario import load_scenario

    minimum = study.findings_minimum_duration(load_scenario(args.scenario))
    short = layers.too_short_for_findings(
        {"duration": duration, "findings_minimum_duration": minimum}
    )
    if short:
        note(prog, f"no findings: {short}")
    try:
        result = study.run_study(
            args.scenario,
            args.interface,
            args.duration,
            args.backend,
            controllers=args.controllers,
            jobs=args.jobs,
            bandwidth=not args.no_bandwidth,
            steps=args.steps,
            progress=progress,
            scheduler=args.scheduler,
        )
    finally:
        for bar in bars.values():  # before any line about an interruption
            bar.close()
    with deferred_signals():  # a Ctrl-C now: the output is finished first
        staged = StagedFolder(args.out)
        try:
            out = staged.path
            write_json(out / "metrics.json", result.metrics)
            write_json(out / "bandwidth.json", result.bandwidths)
            write_json(out / "linear.json", result.linear)
            (out / "table.md").write_text(layers.layers_table(result), encoding="utf-8")
            report_text = layers.layers_report(result)
            (out / "report.md").write_text(report_text, encoding="utf-8")
            layers.plot_study(result.metrics, out / "figure.png")
            write_json(
                out / RUN_MARKER,
                {
                    "format": "exodyn-study-layers",
                    "format_version": 2,
                    "command": ["exodyn", *getattr(args, "argv", ["study", "layers"])],
                    "settings": result.settings,
                    "interrupted": result.interrupted,
                    "created": datetime.now(UTC).isoformat(timespec="seconds"),
                    "saved_with": software_versions(),
                    "runs": [
                        {
                            "condition": cond,
                            "controller": ctrl,
                            "status": rec["status"],
                            "saturated": rec["saturated"],
                        }
                        for cond, recs in result.metrics.items()
                        for ctrl, rec in recs.items()
                    ],
                },
            )
            staged.publish()
        except BaseException:
            staged.discard()
            raise
    if result.interrupted is not None:
        note(prog, f"{result.interruption_note()} Written to {args.out}.")
        raise Terminated() if result.interrupted == "SIGTERM" else KeyboardInterrupt()
    print(report_text)
    print(f"written to {args.out}")
    errors = [
        rec["message"]
        for recs in result.metrics.values()
        for rec in recs.values()
        if rec["status"] == "error"
    ]
    return EXIT_FAILED if errors else EXIT_OK
