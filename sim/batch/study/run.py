"""The whole layer study: the ladder for every controller set, the spool-bandwidth bisection and
the linear estimate (:mod:`sim.batch.study`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

from arc.controller_set import CONTROLLER_NAMES
from exodyn.hydraulics import load_hydraulic_params
from sim.analysis.l1_loop import L1Loop
from sim.batch.engine import Engine
from sim.batch.study.bandwidth import (
    BandwidthSearch,
    linear_summary,
    search_bandwidth,
    search_jobs,
)
from sim.batch.study.ladder import (
    BANDWIDTH_RANGE,
    BANDWIDTH_STEPS,
    as_record,
    execute_study,
    findings_minimum_duration,
    ladder,
    study_entry,
    study_task,
)
from sim.runtime.shutdown import Terminated

__all__ = ["StudyResult", "run_study"]


@dataclass(frozen=True)
class StudyResult:
    """Everything the study computed.

    Attributes:
        metrics: ``{condition: {controller: entry}}`` (:func:`study_entry`, the shape of
            metrics.json); after an interruption, the runs that had finished.
        bandwidths: One :meth:`BandwidthSearch.as_dict` per controller set searched (empty if
            skipped or interrupted before).
        linear: The linear estimate (:func:`linear_summary`).
        settings: Scenario, interface, duration, backend, bisection range and steps.
        interrupted: None, or who interrupted the study (``"the user"``, ``"SIGTERM"``).
        planned: The number of ladder runs the study was to make.
    """

    metrics: dict[str, dict[str, dict[str, Any]]]
    bandwidths: list[dict[str, Any]]
    linear: dict[str, Any]
    settings: dict[str, Any]
    interrupted: str | None = None
    planned: int = 0

    def interruption_note(self) -> str:
        """``""``, or what an interruption left: the runs that finished out of those planned."""
        if self.interrupted is None:
            return ""
        done = sum(len(v) for v in self.metrics.values())
        return (
            f"Interrupted by {self.interrupted}: {done} of {self.planned} ladder runs finished "
            f"(an interrupted run is kept with status interrupted), "
            f"{len(self.bandwidths)} spool searches."
        )


def _collect(
    engine: Engine,
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    progress: Callable[[int, int], None] | None,
) -> tuple[dict[int, Any], str | None]:
    """``{index: fn(task)}`` of the tasks that finished on ``engine``, and who interrupted
    (None: nobody; the finished ones are kept)."""
    out: dict[int, Any] = {}
    try:
        for i, result in engine.map(fn, tasks):
            out[i] = result
            if progress is not None:
                progress(len(out), len(tasks))
    except KeyboardInterrupt as exc:
        return out, "SIGTERM" if isinstance(exc, Terminated) else "the user"
    return out, None


def run_study(
    scenario: str = "set1",
    interface: str = "cuff",
    duration: float | None = None,
    backend: str | None = None,
    controllers: Sequence[str] = CONTROLLER_NAMES,
    jobs: int = 1,
    bandwidth: bool = True,
    bounds: tuple[float, float] = BANDWIDTH_RANGE,
    steps: int = BANDWIDTH_STEPS,
    progress: Callable[[str, int, int], None] | None = None,
    scheduler: str | None = None,
) -> StudyResult:
    """Run the ladder for every controller set, then (with ``bandwidth``) the spool-bandwidth
    bisection, and the linear estimate, on one :class:`~sim.batch.engine.Engine` (``jobs``
    local workers, or the Dask ``scheduler``'s). ``progress(stage, done, total)`` after each run
    (stage ``"ladder"``) and each finished bisection (stage ``"bandwidth"``). Ctrl-C or SIGTERM
    stops it: the result holds what had finished, ``interrupted`` says by whom."""
    from arc.gains import default_gains
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg
    from sim.model.scenario import load_scenario

    sc = load_scenario(scenario)
    rungs = ladder()
    keys = [(r.name, c) for r in rungs for c in controllers]
    tasks = [
        study_task(r, c, scenario, interface, duration, backend) for r in rungs for c in controllers
    ]
    realistic = load_hydraulic_params("realistic")
    searches: list[dict[str, Any]] = []
    with Engine(workers=jobs, scheduler=scheduler) as engine:
        stage = None if progress is None else (lambda k, n: progress("ladder", k, n))
        done, interrupted = _collect(engine, execute_study, tasks, stage)
        metrics: dict[str, dict[str, dict[str, Any]]] = {r.name: {} for r in rungs}
        for i, (cond, ctrl) in enumerate(keys):
            if i in done:
                metrics[cond][ctrl] = study_entry(as_record(done[i]))
        if bandwidth and interrupted is None:
            valve_h = replace(load_hydraulic_params("ideal"), valve_damping=realistic.valve_damping)
            jobs_ = search_jobs(controllers, scenario, interface, valve_h, duration, backend, bounds, steps)  # fmt: skip
            stage = None if progress is None else (lambda k, n: progress("bandwidth", k, n))
            found, interrupted = _collect(engine, search_bandwidth, jobs_, stage)
            searches = [
                found[i].as_dict() for i in sorted(found) if isinstance(found[i], BandwidthSearch)
            ]
    if interrupted is not None:
        metrics = {cond: recs for cond, recs in metrics.items() if recs}
    low = default_gains(load_leg(), load_interface_params(interface)).low
    loop = L1Loop(low.K4[0], low.beta_ratio, low.Gamma3[2], sc.dt, None, realistic.valve_damping)
    linear = linear_summary(loop, [b for b in searches if b.get("status") == "complete"])
    settings = {
        "scenario": scenario,
        "interface": interface,
        "duration": duration if duration is not None else sc.duration,
        "backend": backend,
        "bandwidth_range_hz": [round(b / (2 * math.pi), 6) for b in bounds] if bandwidth else None,
        "bisection_steps": steps if bandwidth else None,
        "findings_minimum_duration": findings_minimum_duration(sc),
    }
    return StudyResult(metrics, searches, linear, settings, interrupted, len(tasks))
