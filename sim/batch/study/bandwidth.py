"""The spool bandwidth each controller set needs: bisection over simulated runs, and the linear
L1 loop's estimate beside it (:mod:`sim.batch.study`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from exodyn.errors import ParameterError
from exodyn.hydraulics import HydraulicParams
from sim.analysis.l1_loop import L1Loop
from sim.batch.study.ladder import BANDWIDTH_RANGE, BANDWIDTH_STEPS, Condition, study_task
from sim.batch.tasks import RunRecord, execute
from sim.model.sensors import SensorSuite

__all__ = [
    "BandwidthSearch",
    "SearchJob",
    "bisect_bandwidth",
    "linear_summary",
    "search_bandwidth",
    "search_jobs",
]


@dataclass(frozen=True)
class BandwidthSearch:
    """The slowest clean spool of one controller set (rad/s).

    Attributes:
        controller: The controller set.
        lowest_clean: The slowest bandwidth found clean (None: not clean even at the top of the
            range).
        highest_failing: The fastest bandwidth found not clean (None: clean even at the bottom).
        evaluations: ``(bandwidth, status, saturated)`` of every run, in order.
        status: ``complete``, or ``interrupted`` when a run of the search was (the search
            stops there; the bracket is what it had reached).
    """

    controller: str
    lowest_clean: float | None
    highest_failing: float | None
    evaluations: tuple[tuple[float, str, bool], ...] = field(default_factory=tuple)
    status: str = "complete"

    def as_dict(self) -> dict[str, Any]:
        """Plain dict, bandwidths in rad/s and Hz."""
        hz = lambda w: None if w is None else w / (2 * math.pi)  # noqa: E731
        return {
            "controller": self.controller,
            "status": self.status,
            "lowest_clean": self.lowest_clean,
            "lowest_clean_hz": hz(self.lowest_clean),
            "highest_failing": self.highest_failing,
            "highest_failing_hz": hz(self.highest_failing),
            "evaluations": [[w, st, sat] for w, st, sat in self.evaluations],
        }


class _Interrupted(Exception):
    pass


def bisect_bandwidth(
    run_at: Callable[[float], RunRecord],
    controller: str = "",
    bounds: tuple[float, float] = BANDWIDTH_RANGE,
    steps: int = BANDWIDTH_STEPS,
) -> BandwidthSearch:
    """Bisection in log(omega_v) for the slowest bandwidth at which the run ``run_at(omega_v)``
    is clean (complete, not saturated), assuming clean above one boundary and not clean below
    it: a pass/fail search over runs, so a bisection.

    Both ends are tried first: clean at the bottom gives ``highest_failing = None``, not clean
    at the top ``lowest_clean = None``; else ``steps`` halvings of the bracket follow. A run
    ``interrupted`` ends the search with status ``interrupted``."""
    lo, hi = float(bounds[0]), float(bounds[1])
    if not (0.0 < lo < hi and math.isfinite(hi)):
        raise ParameterError(f"bandwidth bounds must satisfy 0 < lo < hi, got {bounds}")
    evals: list[tuple[float, str, bool]] = []

    def clean(w: float) -> bool:
        rec = run_at(w)
        evals.append((w, rec.status, bool(rec.saturated)))
        if rec.status == "interrupted":
            raise _Interrupted
        return rec.clean

    try:
        if not clean(hi):
            return BandwidthSearch(controller, None, hi, tuple(evals))
        if clean(lo):
            return BandwidthSearch(controller, lo, None, tuple(evals))
        for _ in range(int(steps)):
            mid = math.sqrt(lo * hi)
            if clean(mid):
                hi = mid
            else:
                lo = mid
    except _Interrupted:
        found = [w for w, st, sat in evals if st == "complete" and not sat]
        failed = [w for w, st, sat in evals if st != "interrupted" and (st != "complete" or sat)]
        return BandwidthSearch(
            controller,
            min(found) if found else None,
            max(failed) if failed else None,
            tuple(evals),
            "interrupted",
        )
    return BandwidthSearch(controller, hi, lo, tuple(evals))


@dataclass(frozen=True)
class SearchJob:
    """One controller set's spool search, picklable (one engine task: its runs follow each
    other, each bracket depends on the last run)."""

    controller: str
    scenario: str
    interface: str
    hydraulics: HydraulicParams
    duration: float | None
    backend: str | None
    bounds: tuple[float, float]
    steps: int


def search_bandwidth(job: SearchJob) -> BandwidthSearch:
    """:func:`bisect_bandwidth` on simulated runs (:func:`sim.batch.tasks.execute`) of
    ``job``: its hydraulics with ``valve_bandwidth`` set, ideal sensors."""
    condition = Condition("valve", "+ valve dynamics", job.hydraulics, SensorSuite())

    def run_at(w: float) -> RunRecord:
        rung = replace(condition, hydraulics=replace(job.hydraulics, valve_bandwidth=w))
        task = study_task(rung, job.controller, job.scenario, job.interface, job.duration, job.backend)  # fmt: skip
        return execute(replace(task, extra=None))

    return bisect_bandwidth(run_at, job.controller, job.bounds, job.steps)


def search_jobs(
    controllers: Sequence[str],
    scenario: str,
    interface: str,
    hydraulics: HydraulicParams,
    duration: float | None = None,
    backend: str | None = None,
    bounds: tuple[float, float] = BANDWIDTH_RANGE,
    steps: int = BANDWIDTH_STEPS,
) -> list[SearchJob]:
    """One :class:`SearchJob` per controller set: ``hydraulics`` (the ideal plant with the
    spool's damping) with ``valve_bandwidth`` searched in ``bounds``."""
    return [
        SearchJob(c, scenario, interface, hydraulics, duration, backend, bounds, steps)
        for c in controllers
    ]


def linear_summary(
    loop: L1Loop,
    simulated: Sequence[Mapping[str, Any]] = (),
    valves_hz: Sequence[float] = (100.0, 250.0),
) -> dict[str, Any]:
    """The linear L1 loop's numbers and a paragraph saying them: margins without a spool, the
    stability boundary omega_v, the factor on K4 (Gamma3 by its square) and on Gamma3 alone
    for each valve of ``valves_hz``, and, from the slowest clean spool of the simulation
    (``simulated``), the factor the same scaling would need there (f = omega_valve /
    omega_clean: the boundary scales with the loop's bandwidth). ``loop`` gives the gains, t_s
    and zeta_v; its own spool is ignored."""
    loop = loop.with_valve(None)
    K4, beta_ratio, Gamma3, dt = loop.K4, loop.beta_ratio, loop.Gamma3, loop.dt
    valve_damping = loop.valve_damping
    m0 = loop.margins()
    est = loop.slowest_stable_valve()
    approx = 2.0 * valve_damping * m0.crossover / m0.phase_margin
    factors = {}
    for hz in valves_hz:
        w = 2 * math.pi * hz
        factors[f"{hz:g}"] = {
            "K4": loop.gain_factor_for_valve(w, scale_gamma=True),
            "Gamma3_alone": loop.gain_factor_for_valve(w, scale_gamma=False),
        }
    slowest = [b["lowest_clean"] for b in simulated if b.get("lowest_clean") is not None]
    worst = max(slowest) if slowest else None
    text = [
        f"The L1 loop of one cylinder, linearised with the nominal model inverted exactly "
        f"(K4 = {K4:g} 1/s, beta_e/beta_emin = {beta_ratio:g}, Gamma3 = {Gamma3:g} 1/s² on "
        f"Delta_4an, t_s = {dt:g} s, zero-order hold), crosses over at "
        f"{m0.crossover:.0f} rad/s with {m0.phase_margin_deg:.1f}° of phase margin without a "
        f"spool. A spool with zeta_v = {valve_damping:g} adds about 2 zeta_v omega/omega_v of "
        f"lag there, so the margin vanishes near omega_v = 2 zeta_v omega_c / PM = "
        f"{approx:.0f} rad/s ({approx / (2 * math.pi):.0f} Hz); the closed loop's poles reach "
        f"the unit circle at omega_v = {est:.0f} rad/s ({est / (2 * math.pi):.0f} Hz), the "
        f"linear estimate.",
    ]
    if worst is not None:
        text.append(
            f"The simulation needs a faster spool than the linear loop: the slowest clean spool "
            f"of the most demanding controller set is {worst / (2 * math.pi):.0f} Hz, "
            f"{worst / est:.2f} times the linear estimate (the linear model leaves out the valve "
            f"limit, the flow law's square root and the load's motion)."
        )
    for hz, f in factors.items():
        k = f["K4"]
        g = f["Gamma3_alone"]
        line = f"For a {hz} Hz valve: "
        if k is not None and k >= 1.0:
            line += "the linear loop is stable with the rule's gains"
        elif k is not None:
            line += (
                f"K4 (or, the same in the loop, beta_e/beta_emin) times {k:.2f} with Gamma3 "
                f"times {k * k:.2f} puts the linear boundary there"
            )
        else:
            line += "no scaling of K4 makes the linear loop stable"
        if g is None:
            line += "; Gamma3 alone cannot (the proportional part is unstable by itself)"
        elif g < 1.0:
            line += f"; Gamma3 alone would need a factor {g:.2g}"
        if worst is not None:
            f_sim = min(1.0, 2 * math.pi * float(hz) / worst)
            line += (
                f"; scaling the loop's bandwidth with the simulation's boundary instead suggests "
                f"K4 times {f_sim:.2f} with Gamma3 times {f_sim * f_sim:.2f} (an extrapolation: "
                f"check it with a run)"
            )
        text.append(line + ".")
    return {
        "K4": K4,
        "beta_ratio": beta_ratio,
        "Gamma3": Gamma3,
        "dt": dt,
        "valve_damping": valve_damping,
        "crossover": m0.crossover,
        "phase_margin_deg": m0.phase_margin_deg,
        "boundary_approx": approx,
        "boundary": est,
        "boundary_hz": est / (2 * math.pi),
        "simulated_slowest_clean": worst,
        "factors": factors,
        "text": " ".join(text),
    }
