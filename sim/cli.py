"""Command line of exodyn: ``exodyn simulate | compare | paper | tune``.

==========  ====================================================================================
simulate    one run (default: Set 1, FARC + C2 + L1, the paper's interface); prints the metrics
            table; ``--out DIR`` saves the result (see :mod:`sim.result`), ``--plot`` draws it
compare     the paper's three controller sets on one scenario: Table 1 layout on screen, and with
            ``--out DIR``: ``metrics.json``, ``table.md``, ``table.csv``, ``figure.png``
            (Figure 4 analogue), ``run.json`` and one saved run per controller in ``DIR/<name>/``
paper       Sets 1-4 x the three controller sets into one folder: ``report.md`` (the paper's
            numbers beside ours, ratios, rankings, closed forms), ``table1..4.md/.csv``,
            ``figure4..7.png``, ``metrics.json``, ``predictions.json``, ``paper_tables.json``,
            ``run.json`` and the runs in ``DIR/<set>/<controller>/``
tune        the gain rule of Eq. (34) (:func:`arc.tuning.tune_command`)
==========  ====================================================================================

Exit codes: 0 success; 1 a run diverged (its partial result is saved with ``--out``); 2 a usage
error (bad name, bad value, output folder in the way; one line on stderr, no traceback); 130
interrupted with Ctrl-C (what was computed is saved with ``--out``).

An output folder is never overwritten without ``--force``, and even with it only a folder that
holds earlier exodyn output is replaced. Folders are written next to their destination and
renamed into place at the end, so a crash leaves the previous folder (or none), never a
half-written one.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import multiprocessing
import os
import shutil
import signal
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed, wait
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import exodyn
from arc.controller_set import CONTROLLER_NAMES, PAPER_CONTROLLERS, parse_controller_name
from exodyn.errors import (
    BackendUnavailableError,
    ExodynError,
    NonFiniteError,
    ParameterError,
    SimulationError,
)
from exodyn.interface import INTERFACE_PRESETS

from . import report
from .loop import simulate
from .progress import DISPLAY_DELAY, progress_bar
from .result import SimulationResult, software_versions
from .scenario import SCENARIO_NAMES, load_scenario

__all__ = [
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_USAGE",
    "EXIT_INTERRUPTED",
    "BACKENDS",
    "INTEGRATORS",
    "RUN_MARKER",
    "RunSpec",
    "RunOutcome",
    "UsageError",
    "build_parser",
    "check_output_folder",
    "main",
    "run_one",
]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130

BACKENDS: tuple[str, ...] = ("python", "native")
INTEGRATORS: tuple[str, ...] = ("rk4", "radau")

#: File that marks a folder written by ``exodyn compare`` or ``exodyn paper`` (so that
#: ``--force`` replaces only such a folder); it records the command, settings and run statuses.
RUN_MARKER = "run.json"

#: Where ``simulate --plot`` draws when no ``--out`` folder is given.
DEFAULT_PLOT_FILE = "exodyn_result.png"


class UsageError(ExodynError):
    """A problem with the command line or the file system that the user can fix (exit code 2)."""


# --------------------------------------------------------------------------------------------
# Argument types (argparse turns ArgumentTypeError into "argument --x: message", exit 2)
# --------------------------------------------------------------------------------------------


def duration_arg(text: str) -> float:
    """A simulated duration in s: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid duration {text!r}: expected a number of seconds > 0"
        ) from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(
            f"invalid duration {text!r}: expected a finite number of seconds > 0"
        )
    return value


def controller_arg(text: str) -> str:
    """A controller-set name (``farc-c2-l1``); an unknown one lists the valid names."""
    try:
        return "-".join(parse_controller_name(text))
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def controller_list_arg(text: str) -> tuple[str, ...]:
    """A comma-separated list of controller-set names, without repeats."""
    names: list[str] = []
    for part in text.split(","):
        if not part.strip():
            continue
        name = controller_arg(part.strip())
        if name not in names:
            names.append(name)
    if not names:
        raise argparse.ArgumentTypeError(
            f"expected one or more controller names separated by commas; valid names: "
            f"{', '.join(CONTROLLER_NAMES)}"
        )
    return tuple(names)


def scenario_arg(text: str) -> str:
    """A packaged scenario name (set1..set4) or a scenario TOML file, loaded to validate it."""
    try:
        load_scenario(text)
    except ExodynError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def set_list_arg(text: str) -> tuple[str, ...]:
    """A comma-separated list of the paper's sets (set1..set4), in table order."""
    names = {part.strip().lower() for part in text.split(",") if part.strip()}
    unknown = sorted(names - set(report.PAPER_SETS))
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown set(s) {', '.join(unknown) or repr(text)}; valid: "
            f"{', '.join(report.PAPER_SETS)}"
        )
    return tuple(s for s in report.PAPER_SETS if s in names)


def jobs_arg(text: str) -> int:
    """A number of worker processes: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(
            f"invalid number of jobs {text!r}: expected an integer >= 1"
        )
    return value


# --------------------------------------------------------------------------------------------
# Parser
# --------------------------------------------------------------------------------------------


def _add_run_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by simulate, compare and paper."""
    parser.add_argument(
        "--duration",
        type=duration_arg,
        metavar="S",
        help="simulated duration in s (default: the scenario's, 10 s for the paper's sets)",
    )
    parser.add_argument(
        "--interface",
        choices=INTERFACE_PRESETS,
        default="paper",
        help="interface stiffness preset: paper (K = 1 N/m, the paper's magnitudes) or cuff "
        "(K = 1e4 N/m) (default: paper)",
    )
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="simulation backend: native (the C++ step loop) or python (the reference) "
        "(default: native when it is built, else python; python with --integrator radau)",
    )
    parser.add_argument(
        "--integrator",
        choices=INTEGRATORS,
        default="rk4",
        help="plant integrator: fixed-step rk4, or radau (scipy solve_ivp, tight tolerances, "
        "slow) to bound the discretisation error (default: rk4)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace an existing output folder (only one that holds earlier exodyn output)",
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bar and no per-run messages"
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``exodyn`` (``tune`` is handed to :func:`arc.tuning.tune_command`)."""
    parser = argparse.ArgumentParser(
        prog="exodyn",
        description="Simulation and three-level adaptive robust interaction-force control of an "
        "underactuated hydraulic stance-leg exoskeleton.",
        epilog="Exit codes: 0 success, 1 a run diverged, 2 usage error, 130 interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"exodyn {exodyn.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "simulate",
        help="run one scenario with one controller set and print its metrics",
        description="Run one scenario with one controller set and print the paper's metrics "
        "table (default: Set 1 with FARC + C2 + L1).",
    )
    p.add_argument(
        "--scenario",
        type=scenario_arg,
        default="set1",
        metavar="NAME|FILE",
        help=f"packaged scenario ({', '.join(SCENARIO_NAMES)}) or a scenario TOML file "
        "(default: set1)",
    )
    p.add_argument(
        "--controller",
        type=controller_arg,
        default="farc-c2-l1",
        metavar="NAME",
        help=f"controller set, one of {', '.join(CONTROLLER_NAMES)} (default: farc-c2-l1)",
    )
    _add_run_options(p)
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
    p.set_defaults(handler=_simulate_command)

    p = sub.add_parser(
        "compare",
        help="run the paper's three controller sets on one scenario (Table 1, Figure 4)",
        description="Run several controller sets (default: the paper's three) on one scenario, "
        "print a table shaped like the paper's Table 1 and, with --out, write metrics.json, "
        "table.md, table.csv, figure.png and each run.",
    )
    p.add_argument(
        "--scenario",
        type=scenario_arg,
        default="set1",
        metavar="NAME|FILE",
        help=f"packaged scenario ({', '.join(SCENARIO_NAMES)}) or a scenario TOML file "
        "(default: set1)",
    )
    p.add_argument(
        "--controllers",
        type=controller_list_arg,
        default=PAPER_CONTROLLERS,
        metavar="A,B,C",
        help=f"controller sets to compare (default: {','.join(PAPER_CONTROLLERS)})",
    )
    _add_run_options(p)
    p.add_argument("--out", type=Path, metavar="DIR", help="write the comparison there")
    p.set_defaults(handler=_compare_command)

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
    p.add_argument(
        "--jobs",
        type=jobs_arg,
        default=1,
        metavar="N",
        help="run in N parallel processes (default: 1)",
    )
    _add_run_options(p)
    p.set_defaults(handler=_paper_command)

    sub.add_parser(
        "tune",
        help="print the gains of the rule of Eq. (34) (exodyn tune --help for its options)",
        add_help=False,
    )

    p = sub.add_parser(
        "view",
        help="show a saved result in 3-D: a live Meshcat scene, or a self-contained HTML replay",
        description="Replay a saved result (a folder written by --out) in 3-D: --html FILE "
        "writes one self-contained HTML file that plays offline; without it a Meshcat server "
        "on 127.0.0.1 plays the run live (open the printed URL).",
    )
    p.add_argument("result", type=Path, metavar="RESULT_DIR", help="a saved result folder")
    p.add_argument("--html", type=Path, metavar="FILE", default=None, help="write an HTML replay")
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="replay speed (default: 1, real time)"
    )
    p.add_argument("--open", action="store_true", help="open a browser on the live scene")
    p.add_argument("--force", action="store_true", help="replace an existing HTML file")
    p.set_defaults(handler=_view_command)
    return parser


def _view_command(args: argparse.Namespace) -> int:
    """``exodyn view RESULT_DIR [--html FILE]``: the 3-D view of a saved result."""
    view = _load_view()
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise UsageError(f"--speed must be > 0, got {args.speed}")
    if not (args.result / "meta.json").is_file():
        raise UsageError(f"{args.result} is not a saved exodyn result (no meta.json there)")
    result = SimulationResult.load(args.result)
    if args.html is not None:
        _check_output_file(args.html, args.force)
        view.write_html(result, args.html, speed=args.speed)
        print(f"3-D replay: {args.html}")
        return 0
    view.view_live(result, speed=args.speed, open_browser=args.open)
    if sys.stdin is not None and sys.stdin.isatty():
        try:
            input("exodyn view: press Enter to close the 3-D view ")
        except (EOFError, KeyboardInterrupt):
            print(file=sys.stderr)
    return 0


# --------------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSpec:
    """What one run needs; picklable, so it can go to a worker process."""

    scenario: str
    controller: str
    interface: str = "paper"
    duration: float | None = None
    backend: str = "python"
    integrator: str = "rk4"


@dataclass(frozen=True)
class RunOutcome:
    """What came of one run.

    Attributes:
        spec: The run.
        result: The (possibly partial) result; None when the run produced none.
        status: ``complete``, ``diverged``, ``interrupted`` or ``error`` (the run could not be
            set up: a bad parameter or an unavailable backend; ``message`` says why).
        message: The reason for a status other than ``complete``.
    """

    spec: RunSpec
    result: SimulationResult | None
    status: str
    message: str = ""


def run_one(spec: RunSpec, progress: Callable[[int, int], None] | None = None) -> RunOutcome:
    """Run ``spec`` and report what happened, never raising for a failed run.

    A :class:`~exodyn.errors.SimulationError` gives status ``diverged`` with the partial result
    it carries, a Ctrl-C status ``interrupted`` (with the loop's partial result, or none if it
    came before the loop started), any other exodyn error status ``error``.
    """
    try:
        result = simulate(
            spec.scenario,
            spec.controller,
            spec.interface,
            spec.duration,
            backend=spec.backend,
            integrator=spec.integrator,
            progress=progress,
        )
    except SimulationError as exc:
        return RunOutcome(spec, getattr(exc, "result", None), "diverged", str(exc))
    except NonFiniteError as exc:
        return RunOutcome(spec, None, "diverged", str(exc))
    except BackendUnavailableError as exc:
        return RunOutcome(spec, None, "error", str(exc))
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("sim.backends"):
            return RunOutcome(
                spec,
                None,
                "error",
                f"backend {spec.backend!r} is not available: this installation has no "
                f"backend module (sim.backends); use --backend python",
            )
        raise
    except ExodynError as exc:
        return RunOutcome(spec, None, "error", str(exc))
    except KeyboardInterrupt:
        return RunOutcome(spec, None, "interrupted", "interrupted by the user before the run")
    return RunOutcome(spec, result, result.status, str(result.meta.get("message", "")))


def _ignore_sigint() -> None:
    """Worker initialiser: ignore Ctrl-C outside a run (it is handled inside :func:`run_one`)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_in_worker(spec: RunSpec) -> RunOutcome:
    """:func:`run_one` in a worker process: Ctrl-C interrupts the run, as in the main process."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run_one(spec)
    except KeyboardInterrupt:
        return RunOutcome(spec, None, "interrupted", "interrupted by the user")
    finally:
        signal.signal(signal.SIGINT, previous)


def _metrics_dict(result: SimulationResult | None) -> dict[str, Any] | None:
    """The public part of the metrics, ``{"x": {...}, "y": {...}}``, or None if unavailable."""
    if result is None:
        return None
    try:
        metrics = result.metrics().as_dict()
    except ExodynError:
        return None
    return {axis: metrics[axis] for axis in report.AXES}


def _summary(outcome: RunOutcome, wall: float | None = None) -> str:
    """One line about a finished run."""
    spec = outcome.spec
    text = f"{spec.scenario} {spec.controller}: {outcome.status}"
    metrics = _metrics_dict(outcome.result)
    if metrics is not None:
        text += (
            f", L2[F] x {report.format_value(metrics['x']['l2'])} "
            f"y {report.format_value(metrics['y']['l2'])} N"
        )
    if outcome.result is not None:
        wall = outcome.result.meta.get("wall_time", wall)
    if isinstance(wall, int | float):
        text += f" ({wall:.1f} s)"
    if outcome.status not in ("complete",) and outcome.message:
        text += f": {outcome.message}"
    return text


# --------------------------------------------------------------------------------------------
# Output folders
# --------------------------------------------------------------------------------------------


def check_output_folder(folder: Path, force: bool, marker: str) -> None:
    """Raise :class:`UsageError` unless ``folder`` may be written.

    It may if it does not exist, is an empty folder, or (with ``force``) holds earlier exodyn
    output, recognised by the file ``marker`` in it (``meta.json`` for a saved run,
    :data:`RUN_MARKER` for compare and paper).
    """
    if not folder.exists():
        return
    if not folder.is_dir():
        raise UsageError(f"output {folder} exists and is a file, not a folder; choose another")
    if not any(folder.iterdir()):
        return
    if not force:
        raise UsageError(
            f"output folder {folder} exists and is not empty; pass --force to replace it, or "
            f"choose another folder"
        )
    if not (folder / marker).is_file():
        raise UsageError(
            f"output folder {folder} is not empty and holds no earlier exodyn output (no "
            f"{marker}), so it is not replaced even with --force; choose another folder"
        )


def _check_output_file(path: Path, force: bool) -> None:
    """Raise :class:`UsageError` unless the file ``path`` may be written."""
    if path.is_dir():
        raise UsageError(f"{path} is a folder; give a file name")
    if path.exists() and not force:
        raise UsageError(f"{path} exists; pass --force to replace it, or choose another file")


class _StagedFolder:
    """A hidden folder next to ``destination`` that :meth:`publish` renames into place."""

    def __init__(self, destination: Path) -> None:
        self.destination = destination
        destination.parent.mkdir(parents=True, exist_ok=True)
        self.path = destination.parent / f".{destination.name}.partial-{uuid.uuid4().hex[:12]}"
        self.path.mkdir()

    def publish(self) -> Path:
        """Replace ``destination`` by the staged folder (the previous one is removed)."""
        dest = self.destination
        if dest.exists():
            previous = dest.parent / f".{dest.name}.previous-{uuid.uuid4().hex[:12]}"
            dest.rename(previous)
            try:
                self.path.rename(dest)
            except BaseException:
                previous.rename(dest)
                raise
            shutil.rmtree(previous, ignore_errors=True)
        else:
            self.path.rename(dest)
        return dest

    def discard(self) -> None:
        """Remove the staged folder (after a failure)."""
        shutil.rmtree(self.path, ignore_errors=True)


def _write_json(path: Path, value: Any) -> None:
    """Write ``value`` as indented UTF-8 JSON."""
    path.write_text(json.dumps(value, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")


def _run_record(kind: str, args: argparse.Namespace, outcomes: Sequence[RunOutcome]) -> dict:
    """Content of :data:`RUN_MARKER`: what was run, how, with what outcome."""
    settings = {
        key: (str(value) if isinstance(value, Path) else value)
        for key, value in vars(args).items()
        if key not in ("handler", "command", "argv")
    }
    return {
        "format": f"exodyn-{kind}",
        "format_version": 1,
        "command": ["exodyn", *getattr(args, "argv", [kind])],
        "settings": settings,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "saved_with": software_versions(),
        "runs": [
            {
                "scenario": o.spec.scenario,
                "controller": o.spec.controller,
                "status": o.status,
                "message": o.message,
                "wall_time": None if o.result is None else o.result.meta.get("wall_time"),
            }
            for o in outcomes
        ],
    }


# --------------------------------------------------------------------------------------------
# Messages
# --------------------------------------------------------------------------------------------


def _error(prog: str, message: str) -> None:
    """Print ``prog: error: message`` on stderr (argparse's style)."""
    print(f"{prog}: error: {message}", file=sys.stderr)


def _note(prog: str, message: str) -> None:
    """Print ``prog: message`` on stderr."""
    print(f"{prog}: {message}", file=sys.stderr)


def _check_duration(scenario: str, duration: float | None) -> float:
    """The duration a run of ``scenario`` will have; at least one control period."""
    sc = load_scenario(scenario)
    value = sc.duration if duration is None else duration
    if int(round(value / sc.dt)) < 1:
        raise UsageError(
            f"argument --duration: {value:g} s is shorter than one control period "
            f"({sc.dt:g} s) of scenario {sc.name}; give at least {sc.dt:g} s"
        )
    return value


def _exit_code(outcomes: Sequence[RunOutcome], interrupted: bool = False) -> int:
    """130 if interrupted, 1 if a run did not complete, else 0."""
    statuses = {o.status for o in outcomes}
    if interrupted or "interrupted" in statuses:
        return EXIT_INTERRUPTED
    if statuses - {"complete"}:
        return EXIT_FAILED
    return EXIT_OK


# --------------------------------------------------------------------------------------------
# exodyn simulate
# --------------------------------------------------------------------------------------------


def _load_view() -> Any:
    """Import :mod:`sim.view` (written separately) or raise a clear :class:`UsageError`."""
    try:
        view = importlib.import_module(f"{__package__}.view")
    except ModuleNotFoundError as exc:
        if exc.name == f"{__package__}.view":
            raise UsageError(
                "--view and --html need the 3-D view (module sim.view), which this "
                "installation does not have"
            ) from None
        raise UsageError(
            f"--view and --html need the package {exc.name!r}, which is not installed ({exc})"
        ) from None
    return view


def _simulate_command(args: argparse.Namespace) -> int:
    """``exodyn simulate``: check every output first, run, print the table, save and draw."""
    prog = "exodyn simulate"
    duration = _check_duration(args.scenario, args.duration)
    if args.out is not None:
        check_output_folder(args.out, args.force, "meta.json")
    plot_path = None
    if args.plot:
        plot_path = args.out / "result.png" if args.out is not None else Path(DEFAULT_PLOT_FILE)
        if args.out is None:
            _check_output_file(plot_path, args.force)
    view = None
    if args.view or args.html is not None:
        view = _load_view()
        for name in ("view_live",) * args.view + ("write_html",) * (args.html is not None):
            if not hasattr(view, name):
                raise UsageError(f"the 3-D view module sim.view has no function {name}()")
        if args.html is not None:
            _check_output_file(args.html, args.force)

    spec = RunSpec(
        args.scenario, args.controller, args.interface, args.duration, args.backend, args.integrator
    )
    if not args.quiet:
        _note(
            prog,
            f"{args.scenario}, {report.controller_label(args.controller)}, interface "
            f"{args.interface}, T = {duration:g} s, backend {args.backend}",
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
            _note(prog, f"no metrics for this run: {exc}")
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
            if sys.stdin is not None and sys.stdin.isatty():
                # The scene is served by this process: keep it up until the user is done.
                try:
                    input("exodyn simulate: press Enter to close the 3-D view ")
                except (EOFError, KeyboardInterrupt):
                    print(file=sys.stderr)

    if outcome.status == "diverged":
        saved = " (partial result saved)" if result is not None and args.out else ""
        _error(prog, f"the run diverged: {outcome.message}{saved}")
    elif outcome.status == "interrupted":
        saved = " (partial result saved)" if result is not None and args.out else ""
        _note(prog, f"{outcome.message}{saved}")
    return _exit_code([outcome])


# --------------------------------------------------------------------------------------------
# Several runs (compare, paper)
# --------------------------------------------------------------------------------------------


def _run_sequentially(
    specs: Sequence[RunSpec], args: argparse.Namespace, prog: str
) -> tuple[list[RunOutcome], bool]:
    """Run ``specs`` one after the other, with a bar per run; stop at an interrupt or at an
    error that would repeat (a bad parameter, an unavailable backend: :class:`UsageError`).

    Returns:
        The outcomes so far and whether the user interrupted.
    """
    outcomes: list[RunOutcome] = []
    for i, spec in enumerate(specs):
        duration = _check_duration(spec.scenario, spec.duration)
        bar = progress_bar(
            f"{spec.scenario} {spec.controller} ({i + 1}/{len(specs)})",
            duration=duration,
            backend=spec.backend,
            quiet=args.quiet,
            leave=False,
        )
        with bar:
            outcome = run_one(spec, bar)
        outcomes.append(outcome)
        if outcome.status == "error":
            raise UsageError(outcome.message)
        if not args.quiet or outcome.status != "complete":
            _note(prog, _summary(outcome))
        if outcome.status == "interrupted":
            return outcomes, True
    return outcomes, False


def _run_in_parallel(
    specs: Sequence[RunSpec], args: argparse.Namespace, prog: str, jobs: int
) -> tuple[list[RunOutcome], bool]:
    """Run ``specs`` in ``jobs`` worker processes (spawned), with one bar over the runs.

    A Ctrl-C from the terminal reaches the workers too: each running simulation stops with a
    partial result, which is collected; runs not started are cancelled.

    Returns:
        The outcomes in the order of ``specs`` (runs cancelled by a Ctrl-C are missing) and
        whether the user interrupted.
    """
    from tqdm import tqdm

    outcomes: dict[RunSpec, RunOutcome] = {}
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_ignore_sigint)
    futures: dict[Future[RunOutcome], RunSpec] = {}
    interrupted = False
    bar = tqdm(
        total=len(specs),
        desc=f"{prog} ({jobs} jobs)",
        unit="run",
        disable=args.quiet,
        delay=DISPLAY_DELAY,
    )
    try:
        futures = {pool.submit(_run_in_worker, spec): spec for spec in specs}
        for future in as_completed(futures):
            outcome = future.result()
            outcomes[outcome.spec] = outcome
            bar.update(1)
            if not args.quiet or outcome.status != "complete":
                bar.write(f"{prog}: {_summary(outcome)}", file=sys.stderr)
    except KeyboardInterrupt:
        interrupted = True
        for future in futures:
            future.cancel()
        try:
            running = [f for f in futures if not f.cancelled()]
            wait(running)
            for future in running:
                if future.exception() is None:
                    outcome = future.result()
                    outcomes.setdefault(outcome.spec, outcome)
        except KeyboardInterrupt:
            pass
    finally:
        bar.close()
        pool.shutdown(wait=not interrupted, cancel_futures=True)
    ordered = [outcomes[spec] for spec in specs if spec in outcomes]
    errors = [o for o in ordered if o.status == "error"]
    if errors:
        raise UsageError(errors[0].message)
    return ordered, interrupted


def _run_all(
    specs: Sequence[RunSpec], args: argparse.Namespace, prog: str, jobs: int = 1
) -> tuple[list[RunOutcome], bool]:
    """Run ``specs``, in ``jobs`` processes when > 1; see :func:`_run_sequentially`."""
    if jobs > 1 and len(specs) > 1:
        for spec in specs:
            _check_duration(spec.scenario, spec.duration)
        return _run_in_parallel(specs, args, prog, min(jobs, len(specs)))
    return _run_sequentially(specs, args, prog)


def _save_runs(outcomes: Sequence[RunOutcome], folder: Path) -> None:
    """Save each run with a result into ``folder/<controller>/``."""
    folder.mkdir(parents=True, exist_ok=True)
    for outcome in outcomes:
        if outcome.result is not None:
            outcome.result.save(folder / outcome.spec.controller)


def _labelled(outcomes: Sequence[RunOutcome]) -> dict[str, SimulationResult]:
    """The runs with a result, by the paper's controller label."""
    return {
        report.controller_label(o.spec.controller): o.result
        for o in outcomes
        if o.result is not None
    }


def _compare_command(args: argparse.Namespace) -> int:
    """``exodyn compare``: run the controller sets on one scenario, print and write the table."""
    prog = "exodyn compare"
    _check_duration(args.scenario, args.duration)
    if args.out is not None:
        check_output_folder(args.out, args.force, RUN_MARKER)
    specs = [
        RunSpec(args.scenario, name, args.interface, args.duration, args.backend, args.integrator)
        for name in args.controllers
    ]
    outcomes, interrupted = _run_all(specs, args, prog)
    metrics = {o.spec.controller: m for o in outcomes if (m := _metrics_dict(o.result)) is not None}
    name = load_scenario(args.scenario).name
    print(report.format_text_table(metrics, title=f"{name}, interface {args.interface}"))
    if args.out is not None:
        staged = _StagedFolder(args.out)
        try:
            out = staged.path
            # The paper's numbers go beside ours only for its own sets and interface.
            paper = (
                report.PAPER_TABLE_TEXT.get(args.scenario) if args.interface == "paper" else None
            )
            markdown = report.format_markdown_table(metrics, paper_text=paper)
            if paper is not None:
                markdown += (
                    f"\n\n'paper': Table {report.TABLE_NUMBERS[args.scenario]} of the paper "
                    f"(T = 10 s, K = 1 N/m).\n"
                )
            (out / "table.md").write_text(markdown.rstrip("\n") + "\n", encoding="utf-8")
            (out / "table.csv").write_text(report.format_csv_table(metrics), encoding="utf-8")
            _write_json(out / "metrics.json", metrics)
            _save_runs(outcomes, out)
            results = _labelled(outcomes)
            if results:
                from .plotting import plot_comparison

                plot_comparison(results, out / "figure.png")
            _write_json(out / RUN_MARKER, _run_record("compare", args, outcomes))
            staged.publish()
        except BaseException:
            staged.discard()
            raise
        print(f"written to {args.out}")
    return _exit_code(outcomes, interrupted)


def _paper_command(args: argparse.Namespace) -> int:
    """``exodyn paper``: Sets 1-4 x the paper's controller sets into one folder with report.md."""
    prog = "exodyn paper"
    check_output_folder(args.out, args.force, RUN_MARKER)
    specs = [
        RunSpec(s, c, args.interface, args.duration, args.backend, args.integrator)
        for s in args.sets
        for c in report.PAPER_CONTROLLER_ORDER
    ]
    durations = {s: _check_duration(s, args.duration) for s in args.sets}
    wall0 = time.perf_counter()
    outcomes, interrupted = _run_all(specs, args, prog, args.jobs)
    wall = time.perf_counter() - wall0

    by_set: dict[str, list[RunOutcome]] = {}
    for o in outcomes:
        by_set.setdefault(o.spec.scenario, []).append(o)
    ours: dict[str, dict[str, Any]] = {}
    predictions: dict[str, dict[str, Any]] = {}
    statuses: dict[str, dict[str, str]] = {}
    for s, runs in by_set.items():
        ours[s] = {o.spec.controller: m for o in runs if (m := _metrics_dict(o.result)) is not None}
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

    staged = _StagedFolder(args.out)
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
            _save_runs(runs, out / s)
            results = {o.spec.controller: o.result for o in runs if o.result is not None}
            if results:
                figure = f"figure{report.FIGURE_NUMBERS[s]}.png"
                if s == "set1":
                    from .plotting import plot_comparison

                    plot_comparison(
                        {report.controller_label(c): r for c, r in results.items()}, out / figure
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
        _write_json(out / "metrics.json", ours)
        _write_json(out / "predictions.json", predictions)
        _write_json(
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
        _write_json(out / RUN_MARKER, _run_record("paper", args, outcomes))
        staged.publish()
    except BaseException:
        staged.discard()
        raise
    print(f"report: {args.out / 'report.md'}")
    return _exit_code(outcomes, interrupted)


# --------------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------------


def _system_exit_code(exc: SystemExit) -> int:
    """The exit code argparse asked for (``--help``/``--version``: 0, a bad option: 2)."""
    code = exc.code
    if code is None:
        return EXIT_OK
    return code if isinstance(code, int) else EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``exodyn`` command line with ``argv`` (``sys.argv[1:]`` when None).

    Returns:
        The exit code (see the module docstring); the ``exodyn`` script exits with it.
    """
    try:
        return _main(argv)
    except BrokenPipeError:
        # The reader went away (``exodyn ... | head``): stop quietly, as other tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED


def _tune_command(arguments: list[str]) -> int:
    """``exodyn tune [--leg [--scenario NAME|FILE] [--interface paper|cuff]] [rule options]``.

    Without ``--leg`` the defaults are the paper's worked example (Sec. 4.1); with it, the
    bounds come from this leg's model over the scenario's workspace (the second entry point of
    the rule, :func:`arc.gains.rule_inputs_for_leg`) and the interface preset's stiffness.
    """
    from arc.tuning import tune_command

    pre = argparse.ArgumentParser(prog="exodyn tune", add_help=False)
    pre.add_argument("--leg", action="store_true")
    pre.add_argument("--scenario", type=scenario_arg, default=None)
    pre.add_argument("--interface", choices=INTERFACE_PRESETS, default="paper")
    try:
        known, rest = pre.parse_known_args(arguments)
    except SystemExit as exc:
        return _system_exit_code(exc)
    defaults = None
    source = None
    if known.leg or known.scenario is not None:
        from arc.gains import PAPER_WORKSPACE, rule_inputs_for_leg, workspace_from_scenario
        from exodyn import load_interface_params, load_leg

        try:
            workspace = (
                workspace_from_scenario(load_scenario(known.scenario))
                if known.scenario is not None
                else PAPER_WORKSPACE
            )
            defaults = rule_inputs_for_leg(
                load_leg(), load_interface_params(known.interface), workspace
            )
        except ExodynError as exc:
            _error("exodyn tune", str(exc))
            return EXIT_USAGE
        where = f"scenario {known.scenario}" if known.scenario else "the paper's Sets 1-4"
        source = (
            f"this leg's sup lambda_max(M_ea) = {defaults['m_ea_max']:.4g} kg over the workspace "
            f"of {where}, K from the '{known.interface}' interface, design inputs from "
            "arc/params/gains.toml"
        )
    try:
        return tune_command(rest, defaults=defaults, defaults_source=source)
    except SystemExit as exc:
        return _system_exit_code(exc)


def _main(argv: Sequence[str] | None) -> int:
    """:func:`main` without the broken-pipe guard."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    if arguments and arguments[0] == "tune":
        return _tune_command(arguments[1:])
    parser = build_parser()
    try:
        args = parser.parse_args(arguments)
    except SystemExit as exc:
        return _system_exit_code(exc)
    if getattr(args, "backend", "unset") is None:
        from .backends import default_backend

        args.backend = "python" if args.integrator == "radau" else default_backend()
    if getattr(args, "handler", None) is None:
        parser.print_usage(sys.stderr)
        _error("exodyn", "choose a command: simulate, compare, paper or tune")
        return EXIT_USAGE
    args.argv = arguments
    prog = f"exodyn {args.command}"
    try:
        return args.handler(args)
    except KeyboardInterrupt:
        _note(prog, "interrupted by the user")
        return EXIT_INTERRUPTED
    except (ExodynError, FileExistsError) as exc:
        _error(prog, str(exc))
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
