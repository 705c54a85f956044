"""``exodyn compare``: the paper's three controller sets on one scenario.

Table 1 layout on screen, and with ``--out DIR``: ``metrics.json``, ``table.md``, ``table.csv``,
``figure.png`` (Figure 4 analogue), ``run.json`` and one saved run per controller in
``DIR/<name>/``.

On a walking scenario (``family = "walking"``) it compares the walking controller sets
(default :data:`sim.report.walking.WALKING_CONTROLLERS`; :mod:`sim.cli.compare_walking`): the
per-phase force table, the follow-up paper's figure over one single support and each set's
status.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from arc.controller_set import PAPER_CONTROLLERS
from exodyn.errors import ExodynError
from sim import report
from sim.cli.errors import UsageError
from sim.cli.options import (
    add_jobs_options,
    add_model_options,
    add_run_options,
    add_scenario_option,
    add_sensors_option,
    check_duration,
    controller_arg,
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

__all__ = ["add_parser", "compare_command", "compare_controllers_arg"]


def compare_controllers_arg(text: str) -> tuple[str, ...]:
    """A comma-separated list of controller sets without repeats: the stance leg's
    (``farc-c2-l1``, checked and spelled by :func:`sim.cli.options.controller_arg`) or the
    walking ones (``walk-pd``, ``walk-farc-c2``, ...); that they drive the scenario's plant is
    checked once the scenario is known."""
    from sim.batch.sweep.walking import walking_controller_names

    walking = walking_controller_names()
    names: list[str] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        try:
            name = part if part in walking else controller_arg(part)
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(
                f"{exc}; on a walking scenario: {', '.join(walking)}"
            ) from None
        if name not in names:
            names.append(name)
    return tuple(names) if names else controller_list_arg(text)


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command to the subparsers ``sub``."""
    from sim.report.walking import WALKING_CONTROLLERS

    p = sub.add_parser(
        "compare",
        help="run the paper's three controller sets on one scenario (Table 1, Figure 4)",
        description="Run several controller sets (default: the paper's three) on one scenario, "
        "print a table shaped like the paper's Table 1 and, with --out, write metrics.json, "
        "table.md, table.csv, figure.png and each run. On a walking scenario: the walking "
        "sets, their forces per phase, statuses and the back and swing-foot forces over one "
        "single support.",
    )
    add_scenario_option(p)
    p.add_argument(
        "--controllers",
        type=compare_controllers_arg,
        default=None,
        metavar="A,B,C",
        help=f"controller sets to compare (default: {','.join(PAPER_CONTROLLERS)}; on a walking "
        f"scenario {','.join(WALKING_CONTROLLERS)})",
    )
    add_run_options(p)
    add_model_options(p)
    add_sensors_option(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="write the comparison there")
    add_jobs_options(p)
    p.set_defaults(handler=compare_command)


def _check_stance_names(names: Sequence[str], scenario: str) -> None:
    """Every name a stance-leg set (a walking controller on a stance scenario is a usage
    error naming the valid sets)."""
    from arc.controller_set import CONTROLLER_NAMES

    wrong = [n for n in names if n not in CONTROLLER_NAMES]
    if wrong:
        raise UsageError(
            f"argument --controllers: {', '.join(wrong)} drive(s) the walking plant, not "
            f"scenario {scenario} (the stance leg); valid names: {', '.join(CONTROLLER_NAMES)}"
        )


def _labelled(outcomes: Sequence[RunOutcome]) -> dict[str, SimulationResult]:
    """The runs with a result, by the paper's controller label (marked when not complete)."""
    return {
        report.marked_label(o.spec.controller, o.status): o.result
        for o in outcomes
        if o.result is not None
    }


def compare_command(args: argparse.Namespace) -> int:
    """``exodyn compare``: run the controller sets on one scenario, print and write the table."""
    if _scenario_family(args.scenario) == "walking":
        return _walking_compare(args)
    prog = "exodyn compare"
    if args.controllers is None:
        args.controllers = PAPER_CONTROLLERS
    _check_stance_names(args.controllers, args.scenario)
    check_duration(args.scenario, args.duration, args.backend)
    if args.out is not None:
        check_output_folder(args.out, args.force, _compare_layout(()))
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
            sensors=args.sensors,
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


# --------------------------------------------------------------------------------------------
# The walking comparison (docs/design.md §10.4, docs/walking_studies.md)
# --------------------------------------------------------------------------------------------


def closed_form_lines(entries: dict) -> list[str]:
    """Per set: the back and swing-foot forces' RMS over the single supports, measured over
    the high level's closed form (sim.analysis.walking_closed_form)."""
    lines = ["Single support, measured / closed form (x_e = x_m, docs/design.md §6; RMS of |F|):"]
    for name, entry in entries.items():
        cf = entry.get("closed_form") or {}
        parts = []
        for which, label in (("back", "back"), ("foot", "swing foot")):
            c = cf.get(which)
            if c:
                ratio = c["ratio"]
                text = f"{ratio:.4f}" if ratio == ratio else "n/a (nothing predicted)"
                parts.append(f"{label} {c['measured']:.4g} N / {c['predicted']:.4g} N = {text}")
        lines.append(f"  {name}: " + ("; ".join(parts) if parts else "- (no single support)"))
    return lines


def _scenario_family(scenario: str) -> str:
    """The family of a scenario from its file alone (``family``, default ``stance``)."""
    from sim.batch.sweep.spec import scenario_definition

    try:
        definition, _, _ = scenario_definition(scenario)
    except ExodynError:
        return "stance"  # the loader's own message comes with the stance compare's checks
    return str(definition.get("family", "stance"))


def _walking_scenario(args: argparse.Namespace) -> Any:
    """The walking scenario of the run with its duration (the gait checked over the run), the
    stance leg's options refused, the run's size checked."""
    from sim.backends import default_backend
    from sim.batch.sweep.spec import scenario_definition
    from sim.model.setup import check_run_size

    given = [
        opt for opt, value in (("--leg", args.leg), ("--gains", args.gains)) if value is not None
    ]
    if args.interface != "paper":
        given.append("--interface")
    if given:
        raise UsageError(
            f"argument {given[0]}: the stance leg's option; walking scenario {args.scenario} has "
            f"its own model, its straps in [walking] interface / foot_interface and its gains in "
            f"[walking.gains]"
        )
    try:
        definition, source, folder = scenario_definition(args.scenario)
        if args.duration is not None:
            definition = {**definition, "duration": args.duration}
        sc = load_scenario(definition, source, folder)
        check_run_size(sc, args.backend or default_backend())
    except ExodynError as exc:
        option = "--duration" if args.duration is not None else "--scenario"
        raise UsageError(f"argument {option}: {exc}") from None
    return sc


def _walking_names(args: argparse.Namespace) -> tuple[str, ...]:
    from sim.batch.sweep.walking import walking_controller_names
    from sim.report.walking import WALKING_CONTROLLERS

    names = WALKING_CONTROLLERS if args.controllers is None else tuple(args.controllers)
    valid = walking_controller_names()
    wrong = [n for n in names if n not in valid]
    if wrong:
        raise UsageError(
            f"argument --controllers: {', '.join(wrong)} drive(s) the stance leg, not walking "
            f"scenario {args.scenario}; valid names: {', '.join(valid)}"
        )
    return names


def _in_process(task: Any, quiet: bool) -> Any:
    """One walking run in this process, with a bar of its control periods."""
    from sim.backends import default_backend
    from sim.batch.sweep.walking import execute_walking
    from sim.runtime.progress import progress_bar

    backend = task.backend or default_backend()
    with progress_bar(
        task.name, duration=task.duration, backend=backend, quiet=quiet, leave=False
    ) as bar:
        return execute_walking(task, bar)


def _run_walking(tasks: Sequence[Any], args: argparse.Namespace, prog: str) -> tuple[dict, bool]:
    """Run the walking tasks on the batch engine (:class:`sim.batch.engine.Engine`: in this
    process with ``--jobs 1``, else on local or Dask workers), one bar over the runs and a
    line per finished run; returns the records by task index and whether it was interrupted."""
    import functools
    import sys

    from tqdm import tqdm

    from sim.batch.engine import Engine, TaskFailure
    from sim.batch.sweep.walking import execute_walking
    from sim.batch.tasks import RunRecord
    from sim.runtime.progress import DISPLAY_DELAY

    workers = min(args.jobs, len(tasks)) if args.scheduler is None and len(tasks) > 1 else 1
    where = (
        f" on {args.scheduler}" if args.scheduler else (f" ({workers} jobs)" if workers > 1 else "")
    )
    records: dict[int, Any] = {}
    interrupted = False
    bar = tqdm(
        total=len(tasks), desc=f"{prog}{where}", unit="run", disable=args.quiet, delay=DISPLAY_DELAY
    )
    try:
        with Engine(workers=workers, scheduler=args.scheduler) as engine:
            fn = (
                functools.partial(_in_process, quiet=args.quiet)
                if engine.in_process
                else execute_walking
            )
            for i, record in engine.map(fn, tasks):
                if isinstance(record, TaskFailure):
                    record = RunRecord(status="error", message=record.message)
                records[i] = record
                bar.update(1)
                if not args.quiet or record.status != "complete":
                    text = f"{tasks[i].name}: {record.status}"
                    if record.status != "complete" and record.message:
                        text += f" ({record.message})"  # one "error:" line: the usage error's
                    bar.write(f"{prog}: {text}", file=sys.stderr)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    return records, interrupted


def _compare_layout(names: Sequence[str]) -> Any:
    """The compare folder's layout (:data:`sim.cli.output.COMPARE_LAYOUT`) with a run folder
    per walking set too, so that ``--force`` replaces a walking comparison by a stance one and
    the reverse."""
    from sim.batch.sweep.walking import walking_controller_names
    from sim.results.result import RESULT_LAYOUT, FolderLayout

    folders = dict(COMPARE_LAYOUT.folders)
    folders.update({n: RESULT_LAYOUT for n in (*walking_controller_names(), *names)})
    return FolderLayout(COMPARE_LAYOUT.marker, COMPARE_LAYOUT.format, COMPARE_LAYOUT.files, folders)


def _window_span(outcomes: Sequence[RunOutcome], duration: float) -> float:
    """The span of the runs the figure's window is chosen in: the run's duration, or the
    longest of the sets' runs when every one stopped early (so that the window holds data)."""
    ends = [float(o.result.time[-1]) for o in outcomes if o.result is not None]
    return min(duration, max(ends)) if ends and max(ends) > 0.0 else duration


def _walking_compare(args: argparse.Namespace) -> int:
    """``exodyn compare`` on a walking scenario (module docstring)."""
    from sim.batch.sweep.walking import WalkingTask
    from sim.report.walking import (
        format_walking_csv,
        format_walking_markdown,
        format_walking_text,
        survival_lines,
        walking_label,
    )
    from sim.report.walking_figure import plot_walking_comparison, single_support_window

    prog = "exodyn compare"
    names = _walking_names(args)
    sc = _walking_scenario(args)
    layout = _compare_layout(names)
    if args.out is not None:
        check_output_folder(args.out, args.force, layout)
    # what a run is: the same for the tasks and the saved runs' specs
    run = {
        "duration": sc.duration,
        "backend": args.backend,
        "integrator": args.integrator,
        "hydraulics": args.hydraulics,
        "sensors": args.sensors,
    }
    tasks = [
        WalkingTask(args.scenario, name, label=f"{sc.name} {name}", keep_result=True, **run)
        for name in names
    ]
    records, interrupted = _run_walking(tasks, args, prog)
    done = [(tasks[i].controller, records[i]) for i in sorted(records)]
    if done and all(r.status == "error" for _, r in done):
        raise UsageError(done[0][1].message)  # a setup every run shares (a bad option)
    entries = {
        name: {"status": r.status, "message": r.message, "metrics": r.extra.get("metrics")}
        for name, r in done
    }
    from sim.analysis.walking_closed_form import walking_back_prediction, walking_foot_prediction

    for name, r in done:  # measured over the closed forms in single support (§6)
        if r.result is not None:
            entries[name]["closed_form"] = {
                "back": walking_back_prediction(r.result, sc),
                "foot": walking_foot_prediction(r.result, sc),
            }
    title = (
        f"{sc.name}: hydraulics {args.hydraulics or 'ideal'}, sensors "
        f"{args.sensors or 'of the scenario'}, T = {sc.duration:g} s"
    )
    print(format_walking_text(entries, title=title))
    print("\n".join(survival_lines(entries)))
    print("\n".join(closed_form_lines(entries)))
    from sim.analysis.walking_transparency import transparency_line

    demand = transparency_line(sc)
    print(demand)
    outcomes = [
        RunOutcome(RunSpec(args.scenario, name, **run), r.result, r.status, r.message)
        for name, r in done
    ]
    if args.out is not None:
        with deferred_signals():  # a Ctrl-C now: the output is finished first
            staged = StagedFolder(args.out)
            try:
                out = staged.path
                markdown = format_walking_markdown(entries, title=title)
                markdown += "\n\n" + "\n".join(survival_lines(entries))
                markdown += "\n\n" + "\n".join(closed_form_lines(entries))
                markdown += "\n\n" + demand
                span = _window_span(outcomes, sc.duration)
                window = single_support_window(sc.family_options.gait.events(sc.duration), span)
                if window is not None:
                    markdown += (
                        f"\n\nfigure.png: |F_b| and the {window.swing} foot's |F_f| over the "
                        f"human's {window.phase} support {window.lift_off:.3f}-"
                        f"{window.touch_down:.3f} s (window {window.start:.3f}-{window.end:.3f} s"
                        + (
                            f"; every set stopped before {sc.duration:g} s: the window is in "
                            f"the longest run, {span:.3f} s)."
                            if span < sc.duration
                            else ")."
                        )
                    )
                (out / "table.md").write_text(markdown.rstrip("\n") + "\n", encoding="utf-8")
                (out / "table.csv").write_text(format_walking_csv(entries), encoding="utf-8")
                write_json(out / "metrics.json", entries)
                save_runs(outcomes, out)
                results = {
                    walking_label(o.spec.controller, o.status): o.result
                    for o in outcomes
                    if o.result is not None
                }
                if results:
                    plot_walking_comparison(results, window, out / "figure.png", title=title)
                write_json(out / RUN_MARKER, run_record("compare", args, outcomes))
                staged.publish()
            except BaseException:
                staged.discard()
                raise
        print(f"written to {args.out}")
    return exit_code(outcomes, interrupted)
