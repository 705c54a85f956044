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
from sim.batch.study.bandwidth import bandwidth_search, linear_summary
from sim.batch.study.ladder import (
    BANDWIDTH_RANGE,
    BANDWIDTH_STEPS,
    StudyCase,
    findings_minimum_duration,
    ladder,
    run_cases,
)
from sim.batch.study.report import study_report, study_table

__all__ = ["StudyResult", "run_study"]


@dataclass(frozen=True)
class StudyResult:
    """Everything the study computed.

    Attributes:
        metrics: ``{condition: {controller: RunRecord.as_dict()}}`` (the shape of metrics.json).
        bandwidths: One :meth:`BandwidthSearch.as_dict` per controller set (empty if skipped).
        linear: The linear estimate (:func:`linear_summary`).
        settings: Scenario, interface, duration, backend, bisection range and steps.
    """

    metrics: dict[str, dict[str, dict[str, Any]]]
    bandwidths: list[dict[str, Any]]
    linear: dict[str, Any]
    settings: dict[str, Any]

    def report(self) -> str:
        """The report (:func:`study_report`)."""
        return study_report(self.metrics, self.bandwidths, self.linear, self.settings)

    def table(self) -> str:
        """The L2[F] tables (:func:`study_table`)."""
        return study_table(self.metrics)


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
) -> StudyResult:
    """Run the ladder for every controller set, then (with ``bandwidth``) the spool-bandwidth
    bisection, and the linear estimate. ``progress(stage, done, total)`` after each run
    (stage ``"ladder"``) and each finished bisection (stage ``"bandwidth"``)."""
    from arc.gains import default_gains
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg
    from sim.model.scenario import load_scenario

    sc = load_scenario(scenario)
    rungs = ladder()
    cases = [
        StudyCase(r.name, c, scenario, interface, r.hydraulics, r.sensors, duration, backend)
        for r in rungs
        for c in controllers
    ]
    ladder_progress = None if progress is None else (lambda k, n: progress("ladder", k, n))
    records = run_cases(cases, jobs, ladder_progress)
    metrics: dict[str, dict[str, dict[str, Any]]] = {r.name: {} for r in rungs}
    for case, rec in zip(cases, records, strict=True):
        metrics[case.condition][case.controller] = rec.as_dict()
    realistic = load_hydraulic_params("realistic")
    searches: list[dict[str, Any]] = []
    if bandwidth:
        valve_h = replace(load_hydraulic_params("ideal"), valve_damping=realistic.valve_damping)
        bw_progress = None if progress is None else (lambda k, n: progress("bandwidth", k, n))
        found = bandwidth_search(
            controllers, scenario, interface, valve_h, duration, backend, bounds, steps, jobs,
            bw_progress,
        )  # fmt: skip
        searches = [b.as_dict() for b in found]
    low = default_gains(load_leg(), load_interface_params(interface)).low
    loop = L1Loop(low.K4[0], low.beta_ratio, low.Gamma3[2], sc.dt, None, realistic.valve_damping)
    linear = linear_summary(loop, searches)
    settings = {
        "scenario": scenario,
        "interface": interface,
        "duration": duration if duration is not None else sc.duration,
        "backend": backend,
        "bandwidth_range_hz": [round(b / (2 * math.pi), 6) for b in bounds] if bandwidth else None,
        "bisection_steps": steps if bandwidth else None,
        "findings_minimum_duration": findings_minimum_duration(sc),
    }
    return StudyResult(metrics, searches, linear, settings)
