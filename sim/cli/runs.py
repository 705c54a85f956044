"""Runs of the command line: what one run needs (:class:`RunSpec`), what came of it
(:class:`RunOutcome`), :func:`run_one`, and several runs one after the other or in worker
processes (``compare``, ``paper``).
"""

from __future__ import annotations

import argparse
import multiprocessing
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed, wait
from dataclasses import dataclass
from typing import Any

from exodyn.errors import (
    BackendUnavailableError,
    ExodynError,
    NonFiniteError,
    SimulationError,
)
from sim import report
from sim.api import simulate
from sim.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_TERMINATED, UsageError, note
from sim.cli.options import check_duration
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.results.result import SimulationResult
from sim.runtime.progress import DISPLAY_DELAY, progress_bar
from sim.runtime.shutdown import deferred_signals, ignore_sigint, last_signal, workers_start_deaf

__all__ = [
    "add_scheduler_option",
    "scheduler_arg",
    "RunOutcome",
    "RunSpec",
    "exit_code",
    "metrics_dict",
    "run_all",
    "run_one",
    "summary",
]


def scheduler_arg(text: str) -> str:
    """``--scheduler ADDRESS``: a Dask scheduler address (:func:`sim.batch.engine.check_scheduler_address`)."""
    from sim.batch.engine import check_scheduler_address

    try:
        return check_scheduler_address(text)
    except ExodynError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_scheduler_option(parser: argparse.ArgumentParser) -> None:
    """``--scheduler ADDRESS``: run on an existing Dask scheduler's workers instead of
    ``--jobs`` local ones."""
    parser.add_argument(
        "--scheduler",
        type=scheduler_arg,
        default=None,
        metavar="ADDRESS",
        help="run on the workers of an existing Dask scheduler, e.g. tcp://host:8786 (instead "
        "of --jobs local worker processes)",
    )


@dataclass(frozen=True)
class RunSpec:
    """What one run needs; picklable, so it can go to a worker process."""

    scenario: str
    controller: str
    interface: str = "paper"
    duration: float | None = None
    backend: str = "python"
    integrator: str = DEFAULT_INTEGRATOR
    leg: str | None = None
    hydraulics: str | None = None
    gains: str | None = None
    sensors: str | None = None

    def model(self) -> dict[str, Any]:
        """The ``leg``, ``hydraulics`` and ``gains`` arguments of :func:`sim.simulate` for
        the files (or names) given, only those given: a gains file's design inputs give the
        gains by the rule of Eq. (34) with this leg and interface
        (:func:`arc.gains_file.load_gains`)."""
        from arc.gains import gain_workspace
        from arc.gains_file import load_gains
        from exodyn.hydraulics import load_hydraulic_params
        from exodyn.leg import load_leg
        from sim.model.scenario import load_scenario

        kwargs: dict[str, Any] = {}
        if self.leg is not None:
            kwargs["leg"] = load_leg(self.leg)
        if self.hydraulics is not None:
            kwargs["hydraulics"] = load_hydraulic_params(self.hydraulics)
        if self.gains is not None:
            # the leg and the workspace build_setup would take the rule's bounds over
            sc = load_scenario(self.scenario)
            if self.duration is not None:
                sc = sc.with_duration(self.duration)
            leg = kwargs.get("leg") or load_leg(sc.leg)
            kwargs["gains"] = load_gains(self.gains, leg, self.interface, gain_workspace(sc))
        return kwargs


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
            **spec.model(),
            sensors=spec.sensors,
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


#: In a worker process: set by the main process when the user interrupts (Ctrl-C, SIGTERM).
_STOP: Any = None

#: Message of a run that a Ctrl-C stopped before it began.
NOT_STARTED = "not started: interrupted before this run began"


def _init_worker(stop: Any) -> None:
    """Worker initialiser: ignore Ctrl-C outside a run (it is handled inside :func:`run_one`),
    and keep the main process's stop event."""
    global _STOP
    _STOP = stop
    ignore_sigint()  # and drop a Ctrl-C that came while this worker was starting


def _check_stop(k: int, n: int) -> None:
    """Progress callback in a worker: stop the run (as a Ctrl-C would) once the stop is set."""
    if _STOP is not None and _STOP.is_set():
        raise KeyboardInterrupt


def _run_in_worker(spec: RunSpec) -> RunOutcome:
    """:func:`run_one` in a worker process: Ctrl-C interrupts the run, as in the main process;
    a run that comes up after the user interrupted does not start, and a running one stops at
    its next progress report once the main process sets the stop event."""
    if _STOP is not None and _STOP.is_set():
        return RunOutcome(spec, None, "interrupted", NOT_STARTED)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return run_one(spec, _check_stop)
    except KeyboardInterrupt:
        return RunOutcome(spec, None, "interrupted", "interrupted by the user")
    finally:
        signal.signal(signal.SIGINT, previous)


def metrics_dict(result: SimulationResult | None) -> dict[str, Any] | None:
    """The public part of the metrics, ``{"x": {...}, "y": {...}}``, or None if unavailable."""
    if result is None:
        return None
    try:
        metrics = result.metrics().as_dict()
    except ExodynError:
        return None
    return {axis: metrics[axis] for axis in report.AXES}


def summary(outcome: RunOutcome, wall: float | None = None) -> str:
    """One line about a finished run."""
    spec = outcome.spec
    text = f"{spec.scenario} {spec.controller}: {outcome.status}"
    metrics = metrics_dict(outcome.result)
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
        duration = check_duration(spec.scenario, spec.duration)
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
            note(prog, summary(outcome))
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
    stop = context.Event()
    pool = ProcessPoolExecutor(
        max_workers=jobs, mp_context=context, initializer=_init_worker, initargs=(stop,)
    )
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
        # a Ctrl-C while the pool starts its processes and its manager thread would leave the
        # pool unable to shut down ("cannot join thread before it is started"): hold it until
        # every run is submitted, then handle it below
        # the workers start (one per submit) with Ctrl-C blocked; it reaches this process
        # when they are all submitted, and the workers only inside a run (_run_in_worker)
        with deferred_signals(), workers_start_deaf():
            futures = {pool.submit(_run_in_worker, spec): spec for spec in specs}
        for future in as_completed(futures):
            outcome = future.result()
            outcomes[outcome.spec] = outcome
            bar.update(1)
            if not args.quiet or outcome.status != "complete":
                bar.write(f"{prog}: {summary(outcome)}", file=sys.stderr)
    except KeyboardInterrupt:
        # no new run: queued ones return at once, running ones stop at their next progress
        # report (a SIGTERM reaches only this process, a Ctrl-C the workers too)
        interrupted = True
        stop.set()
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
        # the workers end promptly (queued runs return at once, running ones stop at their
        # next progress report): wait, so that none is left starting up after this process
        pool.shutdown(wait=True, cancel_futures=True)
    ordered = [
        outcomes[spec]
        for spec in specs
        if spec in outcomes and outcomes[spec].message != NOT_STARTED
    ]
    errors = [o for o in ordered if o.status == "error"]
    if errors:
        raise UsageError(errors[0].message)
    return ordered, interrupted


def run_all(
    specs: Sequence[RunSpec], args: argparse.Namespace, prog: str, jobs: int = 1
) -> tuple[list[RunOutcome], bool]:
    """Run ``specs``, in ``jobs`` processes when > 1; see :func:`_run_sequentially`."""
    if jobs > 1 and len(specs) > 1:
        for spec in specs:
            check_duration(spec.scenario, spec.duration)
        return _run_in_parallel(specs, args, prog, min(jobs, len(specs)))
    return _run_sequentially(specs, args, prog)


def exit_code(outcomes: Sequence[RunOutcome], interrupted: bool = False) -> int:
    """130 if interrupted by Ctrl-C (143 by SIGTERM), 1 if a run did not complete, else 0."""
    statuses = {o.status for o in outcomes}
    if interrupted or "interrupted" in statuses:
        return EXIT_TERMINATED if last_signal() == signal.SIGTERM else EXIT_INTERRUPTED
    if statuses - {"complete"}:
        return EXIT_FAILED
    return EXIT_OK
