"""Runs of the command line: what one run needs (:class:`RunSpec`), what came of it
(:class:`RunOutcome`), :func:`run_one` (``simulate``), and several runs on the batch engine
(:func:`run_all`, ``compare`` and ``paper``: the one run task :class:`sim.batch.tasks.RunTask`,
in this process or on local or Dask workers).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable, Sequence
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
from sim.batch.tasks import RunRecord, RunTask, execute
from sim.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_TERMINATED, UsageError
from sim.cli.options import check_duration
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.results.result import SimulationResult
from sim.runtime.progress import DISPLAY_DELAY
from sim.runtime.shutdown import last_signal

__all__ = [
    "RunOutcome",
    "RunSpec",
    "exit_code",
    "metrics_dict",
    "outcome_of",
    "run_all",
    "run_one",
    "summary",
]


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

    def task(self) -> RunTask:
        """The run as the batch's one run task (:class:`sim.batch.tasks.RunTask`), keeping its
        result."""
        return RunTask(
            self.scenario,
            self.controller,
            self.interface,
            self.duration,
            self.backend,
            self.integrator,
            hydraulics=self.hydraulics,
            sensors=self.sensors,
            leg=self.leg,
            gains=self.gains,
            label=f"{self.scenario} {self.controller}",
            keep_result=True,
        )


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


def outcome_of(spec: RunSpec, result: Any) -> RunOutcome:
    """What came of ``spec`` from the engine's result: a :class:`~sim.batch.tasks.RunRecord`,
    or a :class:`~sim.batch.engine.TaskFailure` (a lost worker: status ``error``)."""
    if isinstance(result, RunRecord):
        return RunOutcome(spec, result.result, result.status, result.message)
    return RunOutcome(spec, None, "error", str(getattr(result, "message", result)))


def run_all(
    specs: Sequence[RunSpec],
    args: argparse.Namespace,
    prog: str,
    jobs: int = 1,
    scheduler: str | None = None,
) -> tuple[list[RunOutcome], bool]:
    """Run ``specs`` on the batch engine (:class:`sim.batch.engine.Engine`): in this process,
    in order, with ``jobs`` = 1; else on ``jobs`` local worker processes or on the Dask
    ``scheduler``'s workers. One bar over the runs and a line per finished run (only those that
    did not complete with ``--quiet``); stop at an interruption (Ctrl-C, SIGTERM) and at an
    error that would repeat (a bad parameter, an unavailable backend: :class:`UsageError`).

    Returns:
        The outcomes in the order of ``specs`` (runs that had not finished at an interruption
        are missing; in this process the interrupted run is kept with its partial result) and
        whether the run was interrupted.
    """
    from tqdm import tqdm

    from sim.batch.engine import Engine

    for spec in specs:
        check_duration(spec.scenario, spec.duration)
    workers = min(jobs, len(specs)) if scheduler is None and len(specs) > 1 else 1
    outcomes: dict[int, RunOutcome] = {}
    interrupted = False
    where = f" on {scheduler}" if scheduler else (f" ({workers} jobs)" if workers > 1 else "")
    bar = tqdm(
        total=len(specs),
        desc=f"{prog}{where}",
        unit="run",
        disable=args.quiet,
        delay=DISPLAY_DELAY,
    )
    try:
        with Engine(workers=workers, scheduler=scheduler) as engine:
            for i, result in engine.map(execute, [spec.task() for spec in specs]):
                outcome = outcome_of(specs[i], result)
                outcomes[i] = outcome
                bar.update(1)
                if outcome.status == "error" and engine.in_process:
                    break
                if not args.quiet or outcome.status != "complete":
                    bar.write(f"{prog}: {summary(outcome)}", file=sys.stderr)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    ordered = [outcomes[i] for i in sorted(outcomes)]
    errors = [o for o in ordered if o.status == "error"]
    if errors:
        raise UsageError(errors[0].message)
    return ordered, interrupted


def exit_code(outcomes: Sequence[RunOutcome], interrupted: bool = False) -> int:
    """130 if interrupted by Ctrl-C (143 by SIGTERM), 1 if a run did not complete, else 0."""
    statuses = {o.status for o in outcomes}
    if interrupted or "interrupted" in statuses:
        return EXIT_TERMINATED if last_signal() == signal.SIGTERM else EXIT_INTERRUPTED
    if statuses - {"complete"}:
        return EXIT_FAILED
    return EXIT_OK
