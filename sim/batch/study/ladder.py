"""The layer study's ladder of plant conditions and its runs: the rungs, one run of a controller
set on a rung and the record of what came of it (:mod:`sim.batch.study`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from exodyn.errors import ExodynError
from exodyn.hydraulics import HydraulicParams, load_hydraulic_params
from sim.analysis.closed_forms import AXES, closed_form_prediction
from sim.batch.tasks import SATURATION_FRACTION, RunRecord, RunTask, execute
from sim.model.sensors import SensorSuite, load_sensors
from sim.runtime.shutdown import interrupted_by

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
    "as_record",
    "execute_study",
    "findings_minimum_duration",
    "is_clean",
    "ladder",
    "run_word",
    "study_entry",
    "study_extra",
    "study_task",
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


#: The study integrates with fixed-step RK4 (20 substeps per period) on every rung, the same
#: integrator on every rung whether the spool is modelled or not; its reported numbers were
#: obtained with it. (rk45 with the 600 Hz spool takes about 20 steps per 1 ms period, 1.5x the
#: plant evaluations of RK4-20, docs/design.md §6.)
STUDY_INTEGRATOR = "rk4"


def study_task(
    condition: Condition,
    controller: str,
    scenario: str,
    interface: str,
    duration: float | None = None,
    backend: str | None = None,
) -> RunTask:
    """The run of ``controller`` on the rung ``condition``: the rung's hydraulics and sensors
    (the scenario's ``[noise]``/``[sensors]`` replaced), :data:`STUDY_INTEGRATOR`; run it with
    :func:`execute_study`."""
    return RunTask(
        scenario,
        controller,
        interface,
        duration,
        backend,
        STUDY_INTEGRATOR,
        hydraulics=condition.hydraulics,
        sensors=condition.sensors,
        label=f"{condition.name} {controller}",
    )


def execute_study(task: RunTask) -> RunRecord:
    """:func:`sim.batch.tasks.execute` of a study run, then :func:`study_extra` of its result
    (where it ran), kept as the record's ``extra`` without the result. A Ctrl-C or SIGTERM that
    comes while the extra is computed (after the run) ends the study after this run: the record
    says ``interrupted`` and keeps the run's metrics, its message what was not computed."""
    record = execute(replace(task, extra=None, keep_result=True))
    try:
        extra = study_extra(record.result) if record.result is not None else {}
    except KeyboardInterrupt:
        return replace(
            record,
            status="interrupted",
            message=f"interrupted by {interrupted_by()} after the run ({record.status}), before "
            f"its closed form and metrics were computed",
            result=None,
        )
    return replace(record, extra=extra, result=None)


def study_extra(result: Any) -> dict[str, Any]:
    """What the study keeps of a run besides the record (computed where it ran): the force
    metrics per axis ``{"x": {"max", "final", "l2", "u_max"}, "y": ...}`` (N, N, N, V; of the
    part computed for a diverged run), the hydraulic metrics, and the force the high level alone
    predicts with x_e = x_m (docs/design.md §6, :func:`sim.analysis.closed_forms.closed_form_prediction`) over
    the same samples; None for what cannot be computed."""
    try:
        closed = closed_form_prediction(result)
    except ExodynError:
        closed = None
    try:
        d = result.metrics(valve_limit=result.meta.get("valve_limit")).as_dict()
    except ExodynError:
        return {"metrics": None, "hydraulics": None, "closed_form": closed}
    return {
        "metrics": {axis: d[axis] for axis in AXES},
        "hydraulics": d.get("hydraulics"),
        "closed_form": closed,
    }


def study_entry(record: RunRecord) -> dict[str, Any]:
    """One run's entry of ``metrics.json``: ``{"status", "message", "saturated",
    "saturation_fraction", "x", "y", "hydraulics", "closed_form", "duration", "wall_time"}``
    (``status`` one of :data:`sim.batch.tasks.STATUSES`; ``x``/``y`` None without metrics)."""
    extra = record.extra or {}
    m = extra.get("metrics") or {}
    frac = record.saturation_fraction
    message = record.message
    if record.saturated and record.status == "complete" and not message:
        message = (
            f"a valve sits at its limit {100 * frac:.1f} % of the time (more than "
            f"{100 * SATURATION_FRACTION:g} %)"
        )
    return {
        "status": record.status,
        "message": message,
        "saturated": bool(record.saturated),
        "saturation_fraction": float(frac) if math.isfinite(frac) else None,
        "x": m.get("x"),
        "y": m.get("y"),
        "hydraulics": extra.get("hydraulics"),
        "closed_form": extra.get("closed_form"),
        "duration": record.duration,
        "wall_time": record.wall_time,
    }


def is_clean(entry: Mapping[str, Any] | None) -> bool:
    """A ``metrics.json`` entry of a clean run: complete and not saturated (docs/design.md §7:
    a limit cycle is not a success)."""
    return bool(entry) and entry.get("status") == "complete" and not entry.get("saturated")


def run_word(entry: Mapping[str, Any] | None) -> str:
    """What the tables and the report call a run: its status, or ``saturated`` for a complete
    run at the valve limit."""
    if not entry:
        return "missing"
    status = str(entry.get("status"))
    return "saturated" if status == "complete" and entry.get("saturated") else status


def as_record(result: Any) -> RunRecord:
    """An engine result as a record: a :class:`~sim.batch.engine.TaskFailure` (a lost worker)
    is an ``error``."""
    if isinstance(result, RunRecord):
        return result
    return RunRecord("error", message=str(getattr(result, "message", result)))
