"""``exodyn simulate``: one run (default: Set 1, FARC + C2 + L1, the paper's interface).

Prints the metrics table; ``--out DIR`` saves the result (see :mod:`sim.results.result`), ``--plot`` draws
it, ``--view`` and ``--html FILE`` show it in 3-D.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from arc.controller_set import CONTROLLER_NAMES
from arc.cylinder_pd import CYLINDER_PD
from exodyn.errors import ExodynError
from sim import report
from sim.cli.errors import UsageError, error, note
from sim.cli.options import (
    add_model_options,
    add_run_options,
    add_scenario_option,
    add_sensors_option,
    check_duration,
    controller_arg,
)
from sim.cli.output import check_output_file, check_output_folder
from sim.cli.runs import RunSpec, exit_code, run_one
from sim.cli.view import check_replace_target, load_view, wait_for_interrupt
from sim.model.families import family_builder
from sim.model.scenario import load_scenario
from sim.results.result import PLOT_FILE, RESULT_LAYOUT
from sim.runtime.progress import progress_bar
from sim.runtime.shutdown import deferred_signals

__all__ = ["DEFAULT_PLOT_FILE", "add_parser", "simulate_command"]

#: Where ``simulate --plot`` draws when no ``--out`` folder is given.
DEFAULT_PLOT_FILE = "exodyn_result.png"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` command to the subparsers ``sub``."""
    p = sub.add_parser(
        "simulate",
        help="run one scenario with one controller set and print its metrics",
        description="Run one scenario with one controller set and print the paper's metrics "
        "table (default: Set 1 with FARC + C2 + L1).",
    )
    add_scenario_option(p)
    p.add_argument(
        "--controller",
        type=simulate_controller_arg,
        default=None,
        metavar="NAME",
        help=f"controller set, one of {', '.join(CONTROLLER_NAMES)} (default: farc-c2-l1), or "
        f"a controller of the scenario's plant family ({', '.join(FAMILY_CONTROLLERS)}; its "
        f"default for a scenario of that family)",
    )
    add_run_options(p)
    add_model_options(p)
    add_sensors_option(p)
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="save the result (signals, metrics.json, ...) there"
    )
    p.add_argument(
        "--plot",
        action="store_true",
        help=f"draw the run: DIR/result.png with --out, else ./{DEFAULT_PLOT_FILE}",
    )
    p.add_argument("--view", action="store_true", help="replay the run in the 3-D viewer")
    p.add_argument(
        "--html", type=Path, metavar="FILE", help="write a self-contained 3-D replay (HTML)"
    )
    p.set_defaults(handler=simulate_command)


#: Controller names of the plant families other than the stance leg (docs/design.md §11).
FAMILY_CONTROLLERS: tuple[str, ...] = (CYLINDER_PD,)


def simulate_controller_arg(text: str) -> str:
    """A controller-set name, or a controller name of another plant family."""
    if text in FAMILY_CONTROLLERS:
        return text
    return controller_arg(text)


def simulate_command(args: argparse.Namespace) -> int:
    """``exodyn simulate``: check every output first, run, print the table, save and draw."""
    prog = "exodyn simulate"
    duration = check_duration(args.scenario, args.duration, args.backend)
    family = load_scenario(args.scenario).family
    if args.controller is None:
        args.controller = (
            "farc-c2-l1" if family == "stance" else family_builder(family).controllers[0]
        )
    if args.out is not None:
        check_replace_target(args.out, args.force, "--out")
        check_output_folder(args.out, args.force, RESULT_LAYOUT)
    plot_path = None
    if args.plot:
        plot_path = args.out / PLOT_FILE if args.out is not None else Path(DEFAULT_PLOT_FILE)
        if args.out is None:
            check_replace_target(plot_path, args.force, "--plot")
            check_output_file(plot_path, args.force)
    view = None
    if args.view or args.html is not None:
        view = load_view()
        if args.html is not None:
            check_replace_target(args.html, args.force, "--html", args.out)
            check_output_file(args.html, args.force)

    spec = RunSpec(
        args.scenario,
        args.controller,
        args.interface,
        args.duration,
        args.backend,
        args.integrator,
        leg=args.leg,
        hydraulics=args.hydraulics,
        gains=args.gains,
        sensors=args.sensors,
    )
    if not args.quiet:
        note(
            prog,
            f"{args.scenario}, {report.controller_label(args.controller)}, "
            + (f"interface {args.interface}, " if family == "stance" else f"family {family}, ")
            + f"T = {duration:g} s, backend {args.backend}"
            + (f", sensors {args.sensors}" if args.sensors else ""),
        )
    bar = progress_bar(
        f"{args.scenario} {args.controller}",
        duration=duration,
        backend=args.backend,
        quiet=args.quiet,
    )
    with bar:
        outcome = run_one(spec, bar)
    if outcome.status == "error":
        raise UsageError(outcome.message)
    result = outcome.result

    if result is not None:
        try:
            print(result.metrics().table())
        except ExodynError as exc:
            note(prog, f"no metrics for this run: {exc}")
        with deferred_signals():  # a Ctrl-C or SIGTERM now: the outputs are finished first
            if args.out is not None:
                result.save(args.out, force=args.force)
                print(f"saved to {args.out}")
            if plot_path is not None:
                result.plot(plot_path)
                print(f"plot: {plot_path}")
            if view is not None and args.html is not None:
                view.write_html(result, args.html)
                print(f"3-D replay: {args.html}")
        if view is not None and args.view:
            view.view_live(result, open_browser=True)
            # The scene is served by this process: keep it up until Ctrl-C, as printed.
            wait_for_interrupt("exodyn simulate")

    if outcome.status == "diverged":
        saved = " (partial result saved)" if result is not None and args.out else ""
        error(prog, f"the run diverged: {outcome.message}{saved}")
    elif outcome.status == "interrupted":
        saved = " (partial result saved)" if result is not None and args.out else ""
        note(prog, f"{outcome.message}{saved}")
    return exit_code([outcome])
