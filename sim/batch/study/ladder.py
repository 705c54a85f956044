"""The layer study's ladder of plant conditions and its runs: the rungs, one run of a controller
set on a rung and the record of what came of it (:mod:`sim.batch.study`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

from exodyn.errors import ExodynError, SimulationError
from exodyn.hydraulics import HydraulicParams, load_hydraulic_params
from sim.analysis.closed_forms import AXES, closed_form_prediction
from sim.model.sensors import SensorSuite, load_sensors
from sim.runtime.shutdown import deferred_signals, interruptible_worker, workers_start_deaf

__all__ = [
    "BANDWIDTH_RANGE",
    "BANDWIDTH_STEPS",
    "CLOSED_FORM_TOLERANCE",
    "CONDITIONS",
    "CONDITION_LABELS",
    "EFFECT_FIELDS",
    "PAPER_RANKING",
    "SATURATION_FRACTION",
    "STUDY_INTEGRATOR",
    "Condition",
    "RunRecord",
    "StudyCase",
    "findings_minimum_duration",
    "ladder",
    "map_in_workers",
    "run_case",
    "run_cases",
    "run_record",
]

#: The paper's ranking in L2[F], smallest first (C2 < C3 < C1).
PAPER_RANKING: tuple[str, ...] = ("farc-c2-l1", "fsmc-c3-l1", "farc-c1-l1")
#: The rungs of the ladder, in order.
CONDITIONS: tuple[str, ...] = ("ideal", "valve", "friction", "leakage", "air", "sensors", "all")
CONDITION_LABELS: dict[str, str] = {
    "ideal": "ideal",
    "valve": "+ valve dynamics",
    "friction": "+ friction",
    "leakage": "+ leakage",
    "air": "+ entrained air",
    "sensors": "+ realistic sensors",
    "all": "all together",
}
#: The hydraulic parameters each single-effect rung takes from the ``realistic`` preset.
EFFECT_FIELDS: dict[str, tuple[str, ...]] = {
    "valve": ("valve_bandwidth", "valve_damping"),
    "friction": (
        "coulomb_friction",
        "static_friction",
        "stribeck_velocity",
        "friction_smoothing_velocity",
        "viscous_friction",
    ),
    "leakage": ("internal_leakage",),
    "air": ("air_fraction",),
}
#: A run whose valve sits at its limit for more than this fraction of its duration is
#: ``saturated`` (docs/design.md §7).
SATURATION_FRACTION = 0.05
#: A run whose L2[F] is within this fraction of the high level's closed form (x_e = x_m) has its
#: force set by the high level (docs/design.md §6).
CLOSED_FORM_TOLERANCE = 0.05
#: The spool bandwidths the bisection searches between, rad/s (2 pi 50 Hz, 2 pi 2 kHz).
BANDWIDTH_RANGE: tuple[float, float] = (2 * math.pi * 50.0, 2 * math.pi * 2000.0)
#: Bisection steps: the ratio of the final bracket is 40^(1/2^steps) (1.4 % for 8).
BANDWIDTH_STEPS = 8


@dataclass(frozen=True)
class Condition:
    """One rung: the true plant's hydraulics and the sensors (the controllers keep the nominal,
    ideal model)."""

    name: str
    label: str
    hydraulics: HydraulicParams
    sensors: SensorSuite


def ladder(
    realistic: HydraulicParams | None = None,
    sensors: SensorSuite | None = None,
    ideal: HydraulicParams | None = None,
) -> tuple[Condition, ...]:
    """The seven rungs of :data:`CONDITIONS` (module doc), from the ``realistic`` hydraulics,
    the ``realistic`` sensors and the ``ideal`` hydraulics (the packaged presets by default)."""
    real_h = realistic if realistic is not None else load_hydraulic_params("realistic")
    real_s = sensors if sensors is not None else load_sensors("realistic")
    ideal_h = ideal if ideal is not None else load_hydraulic_params("ideal")
    exact = SensorSuite()
    rungs = [Condition("ideal", CONDITION_LABELS["ideal"], ideal_h, exact)]
    for name, names in EFFECT_FIELDS.items():
        hp = replace(ideal_h, **{k: getattr(real_h, k) for k in names})
        rungs.append(Condition(name, CONDITION_LABELS[name], hp, exact))
    rungs.append(Condition("sensors", CONDITION_LABELS["sensors"], ideal_h, real_s))
    rungs.append(Condition("all", CONDITION_LABELS["all"], real_h, real_s))
    return tuple(rungs)


def findings_minimum_duration(scenario: Any) -> float | None:
    """The shortest run the study's findings need, s: one period of the wearer's slowest
    motion, 2 pi / min(omega_h) over the terms of a sinusoidal ``[human]`` (4 s for the
    packaged sets; :func:`sim.batch.study.report.too_short_for_findings` says why); None for a
    sampled motion or one without a period."""
    omegas = [float(w) for w in getattr(scenario.human, "omega", ()) if float(w) > 0.0]
    return 2.0 * math.pi / min(omegas) if omegas else None


@dataclass(frozen=True)
class StudyCase:
    """One run of the study; picklable, so it can go to a worker process."""

    condition: str
    controller: str
    scenario: str
    interface: str
    hydraulics: HydraulicParams
    sensors: SensorSuite
    duration: float | None = None
    backend: str | None = None


@dataclass(frozen=True)
class RunRecord:
    """What came of one run, without its signals.

    Attributes:
        status: ``complete``, ``saturated`` (completed, a valve at its limit more than
            :data:`SATURATION_FRACTION` of the time), ``diverged`` or ``error`` (could not run).
        message: Why, for a status other than ``complete``.
        saturation_fraction: Largest time at the limit of the two valves over the run's
            duration (None without metrics).
        metrics: ``{"x": {"max", "final", "l2", "u_max"}, "y": {...}}`` (N, N, N, V) of the run
            (of the part computed for a diverged run); None when none could be computed.
        hydraulics: The run's hydraulic metrics (``low_pressure_time``, ...) when reported.
        duration: Simulated time reached, s.
        wall_time: s.
        closed_form: ``{"x": {"max", "final", "l2"}, "y": ...}`` (N) of the force the high
            level alone predicts with x_e = x_m (docs/design.md §6,
            :func:`sim.report.closed_form_prediction`) over the same samples.
    """

    status: str
    message: str = ""
    saturation_fraction: float | None = None
    metrics: dict[str, dict[str, float]] | None = None
    hydraulics: dict[str, Any] | None = None
    duration: float = 0.0
    wall_time: float = 0.0
    closed_form: dict[str, dict[str, float]] | None = None

    @property
    def clean(self) -> bool:
        """Completed without sitting at the valve limit (a limit cycle is not a success)."""
        return self.status == "complete"

    def as_dict(self) -> dict[str, Any]:
        """``{"status", "message", "saturated", "saturation_fraction", "x", "y", "hydraulics",
        "duration", "wall_time"}`` (``x``/``y`` None without metrics)."""
        m = self.metrics or {}
        return {
            "status": self.status,
            "message": self.message,
            "saturated": self.saturation_fraction is not None
            and self.saturation_fraction > SATURATION_FRACTION,
            "saturation_fraction": self.saturation_fraction,
            "x": m.get("x"),
            "y": m.get("y"),
            "hydraulics": self.hydraulics,
            "closed_form": self.closed_form,
            "duration": self.duration,
            "wall_time": self.wall_time,
        }


def run_record(result: Any, status: str, message: str) -> RunRecord:
    """The record of a run that ended with ``status`` (``message`` says why): its metrics, the
    closed form and its saturation; a ``complete`` run whose valve sits at its limit more than
    :data:`SATURATION_FRACTION` of the time becomes ``saturated``."""
    metrics = hyd = frac = closed = None
    duration = 0.0
    if result is not None:
        try:
            closed = closed_form_prediction(result)
        except ExodynError:
            closed = None
        t = result.signals.get("t")
        duration = float(t[-1] - t[0]) if t is not None and len(t) else 0.0
        try:
            m = result.metrics(valve_limit=result.meta.get("valve_limit"))
        except ExodynError:
            m = None
        if m is not None:
            d = m.as_dict()
            metrics = {axis: d[axis] for axis in AXES}
            hyd = d.get("hydraulics")
            sat = [s for s in m.saturation_time if s is not None]
            if sat and m.duration > 0:
                frac = max(sat) / m.duration
    if status == "complete" and frac is not None and frac > SATURATION_FRACTION:
        status = "saturated"
        message = (
            f"a valve sits at its limit {100 * frac:.1f} % of the time (more than "
            f"{100 * SATURATION_FRACTION:g} %)"
        )
    wall = float(result.meta.get("wall_time", 0.0)) if result is not None else 0.0
    return RunRecord(status, message, frac, metrics, hyd, duration, wall, closed)


#: The study integrates with fixed-step RK4 (20 substeps per period) on every rung, the same
#: integrator on every rung whether the spool is modelled or not; its reported numbers were
#: obtained with it. (rk45 with the 600 Hz spool takes about 20 steps per 1 ms period, 1.5x the
#: plant evaluations of RK4-20, docs/design.md §6.)
STUDY_INTEGRATOR = "rk4"


def run_case(case: StudyCase) -> RunRecord:
    """Run one case and say what came of it; never raises for a run that fails."""
    from sim.api import simulate

    try:
        result = simulate(
            case.scenario,
            case.controller,
            case.interface,
            case.duration,
            backend=case.backend,
            hydraulics=case.hydraulics,
            sensors=case.sensors,
            integrator=STUDY_INTEGRATOR,
        )
    except SimulationError as exc:
        return run_record(getattr(exc, "result", None), "diverged", str(exc))
    except ExodynError as exc:
        return RunRecord("error", str(exc))
    return run_record(result, result.status, str(result.meta.get("message", "")))


def run_cases(
    cases: Sequence[StudyCase],
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
    runner: Callable[[StudyCase], RunRecord] = run_case,
) -> list[RunRecord]:
    """Run ``cases`` (in ``jobs`` worker processes when > 1), in order; ``progress(done, n)``
    after each."""
    return map_in_workers(runner, cases, jobs, progress)


def map_in_workers(
    fn: Callable, items: Sequence, jobs: int, progress: Callable | None = None
) -> list:
    """``[fn(item) for item in items]``, in ``jobs`` worker processes when > 1; ``progress(done,
    n)`` after each, in order."""
    n = len(items)
    out: list = []
    if jobs <= 1 or n <= 1:
        for i, item in enumerate(items):
            out.append(fn(item))
            if progress is not None:
                progress(i + 1, n)
        return out
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, n), mp_context=ctx, initializer=interruptible_worker
    )
    try:
        # the workers start with Ctrl-C blocked (sim.runtime.shutdown): none prints a traceback when a
        # terminal's Ctrl-C comes while it imports; a Ctrl-C during its run interrupts the run.
        # Here a Ctrl-C is held until every run is submitted (another thread may take it, and
        # one raised while a worker is being started leaves that worker without its data)
        with deferred_signals(), workers_start_deaf():
            futures = [pool.submit(fn, item) for item in items]
        for i, future in enumerate(futures):
            out.append(future.result())
            if progress is not None:
                progress(i + 1, n)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)  # no queued run starts after Ctrl-C
        raise
    pool.shutdown(wait=True)
    return out
