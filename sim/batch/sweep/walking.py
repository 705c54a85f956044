r"""Runs of the walking plant family in a batch (a sweep's points, ``exodyn compare``'s sets):
:class:`WalkingTask`, :func:`execute_walking`, and the walking keys of a sweep
(docs/walking_studies.md, docs/design.md §10).

A walking run is one :class:`WalkingTask` (plain picklable data, as
:class:`sim.batch.tasks.RunTask` for the stance leg, which carries the stance leg's gains):
:func:`execute_walking` runs it and never raises. Its :class:`~sim.batch.tasks.RunRecord`
keeps the walking run's own status: ``complete``, ``pull`` (a pull in double support: the
run went on to its end), ``slip`` or ``pull`` that stopped it, ``diverged``, ``interrupted``,
``error`` (the run could not be set up: a gait the leg cannot reach, an unknown controller;
``message`` says why). ``metrics`` holds the walking columns
(:data:`sim.report.walking.WALKING_COLUMNS`, over ``t >= metrics_from``; NaN for a run that
stopped before its end; ``reached``, the simulated time the run reached, s, for every run with
a result), ``extra["metrics"]`` the run's metrics dict (over ``t >=
metrics_from``; for a run that stopped, over the whole of its partial run), and ``saturation_fraction`` the largest fraction of the run a valve spent
saturated (:func:`sim.results.metrics.saturation_time`).

Sweep keys of a walking scenario: ``walking_speed`` (m/s) sets the step at the point's stride
period T (the scenario's ``gait.stride_period``, else the gait's default):

.. math::
    v = \frac{2 L}{T} \quad\Longrightarrow\quad L = \frac{v T}{2}

(the back advances 2 L per stride, exodyn.gait), refused outside (0, 3] m/s; a step the leg
cannot reach is the gait's own refusal, that point's runs' status ``error``.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exodyn.config import check_value, param
from exodyn.errors import ExodynError, NonFiniteError, ParameterError, SimulationError
from sim.batch.tasks import RunRecord
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.report.walking import WALKING_COLUMNS, WALKING_CONTROLLERS, walking_row

__all__ = [
    "REACHED",
    "WALKING_FAMILY",
    "WALKING_SPEED",
    "WalkingTask",
    "apply_walking_speed",
    "check_walking_controllers",
    "check_walking_speed",
    "execute_walking",
    "execute_walking_all",
    "is_gait_refusal",
    "nan_walking_metrics",
    "step_length_for_speed",
    "walking_controller_names",
    "walking_metrics_dict",
]

#: The family name of the walking scenarios (``family = "walking"``).
WALKING_FAMILY = "walking"
#: The sweep key of the walking speed, m/s (module docstring).
WALKING_SPEED = "walking_speed"
#: The column of the simulated time a walking run reached, s (its duration when complete).
REACHED = "reached"


@dataclass(frozen=True, kw_only=True)
class _WalkingSpeedKey:
    """The range of the ``walking_speed`` key."""

    walking_speed: float = param(lo=0.0, hi=3.0, lo_open=True, unit="m/s")


def check_walking_speed(value: Any, where: str) -> float:
    """``value`` as a walking speed in (0, 3] m/s, else :class:`ParameterError` naming
    ``where`` (the spec and the key), the value and the range."""
    return float(check_value(_WalkingSpeedKey, WALKING_SPEED, value, where))


def step_length_for_speed(definition: Mapping[str, Any], speed: float, where: str) -> float:
    """The step L = v T / 2 (m) of a walking speed v (m/s) at the stride period T (s) of a
    scenario definition's ``[gait]`` (the packaged gait's default when it gives none)."""
    from exodyn.gait import GaitParams, load_gait

    gait = definition.get("gait")
    period = gait.get("stride_period") if isinstance(gait, Mapping) else None
    if period is None:
        period = load_gait(check=False).params.stride_period
    period = float(
        check_value(GaitParams, "stride_period", period, f"{where}: [gait].stride_period")
    )
    return check_walking_speed(speed, where) * period / 2.0


def apply_walking_speed(definition: dict, speed: float, where: str) -> float:
    """Write the step of ``speed`` (:func:`step_length_for_speed`) into the definition's
    ``[gait] step_length``; returns it (m)."""
    step = step_length_for_speed(definition, speed, where)
    gait = definition.setdefault("gait", {})
    if not isinstance(gait, dict):
        raise ParameterError(f"{where}: [gait] must be a table to set the walking speed")
    gait["step_length"] = step
    return step


def is_gait_refusal(exc: BaseException) -> bool:
    """Whether an error is (caused by) the gait's refusal of a pose out of reach or a knee
    too straight (:class:`exodyn.gait.parametric.GaitError`)."""
    from exodyn.gait.parametric import GaitError

    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, GaitError):
            return True
        seen = seen.__cause__ or seen.__context__
    return False


def walking_controller_names() -> tuple[str, ...]:
    """The controllers a walking run may name: the walking family builder's
    (``walk-pd``, and the sets once registered) and :data:`WALKING_CONTROLLERS`."""
    from sim.model.families import family_builder

    names = list(family_builder(WALKING_FAMILY).controllers)
    return tuple(names + [n for n in WALKING_CONTROLLERS if n not in names])


def check_walking_controllers(names: Any, where: str) -> tuple[str, ...]:
    """The controller names of a walking batch, each one a walking controller
    (:func:`walking_controller_names`), none twice."""
    allowed = walking_controller_names()
    names = tuple(names)
    if not names:
        raise ParameterError(f"{where}: expected a non-empty list of controller names")
    if len(set(names)) != len(names):
        raise ParameterError(f"{where} lists a name twice: {list(names)}")
    for name in names:
        if name not in allowed:
            raise ParameterError(
                f"{where}: unknown walking controller {name!r}; valid names: {', '.join(allowed)}"
            )
    return names


@dataclass(frozen=True)
class WalkingTask:
    """One walking run as plain picklable data.

    Attributes:
        scenario: A packaged walking scenario, a file, or a scenario's TOML definition (a
            mapping, loaded with ``label`` as its source and ``scenario_dir`` for its files).
        controller: A walking controller name (``walk-pd``, ``walk-farc-c2``, ...).
        duration: Simulated time, s (None: the scenario's).
        backend, integrator: As :func:`sim.simulate`.
        hydraulics: The hydraulics preset or file (None: the ideal preset).
        sensors: A sensor preset or file (None: the scenario's sensors).
        metrics_from: The sweep columns over t >= this, s.
        label: Names the run in messages.
        scenario_dir: Folder of a mapping scenario's relative files.
        keep_result: Return the result in the record.
        save_to: Save the result into this folder in the worker.
    """

    scenario: str | Mapping[str, Any]
    controller: str
    duration: float | None = None
    backend: str | None = None
    integrator: str = DEFAULT_INTEGRATOR
    hydraulics: Any = None
    sensors: Any = None
    metrics_from: float = 0.0
    label: str = ""
    scenario_dir: str | None = None
    keep_result: bool = False
    save_to: str | None = None

    @property
    def name(self) -> str:
        """What messages call the run."""
        if self.label:
            return self.label
        sc = self.scenario if isinstance(self.scenario, str) else "<scenario>"
        return f"{sc} {self.controller}"


def nan_walking_metrics() -> dict[str, float]:
    """Every walking column (and :data:`REACHED`) NaN: a run without metrics."""
    return {k: math.nan for k in (*WALKING_COLUMNS, REACHED)}


def _window(result: Any, start: float) -> tuple[dict[str, np.ndarray], list]:
    t = np.asarray(result.signals["t"], dtype=float)
    keep = t >= start - 1e-9
    signals = {k: np.asarray(v)[keep] for k, v in result.signals.items() if len(v) == len(t)}
    events = [e for e in result.meta.get("events", []) if float(e["time"]) >= start - 1e-9]
    return signals, events


def walking_metrics_dict(result: Any, metrics_from: float = 0.0) -> dict[str, Any]:
    """The walking metrics of a result as a plain dict (metrics.json), over t >= metrics_from
    (the signals and the events from then on), by the family's own metrics function."""
    if metrics_from <= 0.0:
        return result.metrics().as_dict()
    signals, events = _window(result, metrics_from)
    limit = result.meta.get("valve_limit")
    return result.family.metrics(
        signals,
        valve_limit=float(limit) if isinstance(limit, int | float) else None,
        parameters=result.parameters,
        status=result.status,
        events=events,
    ).as_dict()


def _saturation_fraction(result: Any) -> float:
    """The largest fraction of the run a valve spent saturated (|u_cmd| > the valve limit)."""
    from sim.results.metrics import saturation_time

    t = np.asarray(result.signals["t"], dtype=float)
    limit = result.meta.get("valve_limit")
    if t.size < 2 or "u_cmd" not in result or not isinstance(limit, int | float):
        return math.nan
    held = np.atleast_1d(saturation_time(t, result["u"], result["u_cmd"], float(limit)))
    span = float(t[-1] - t[0])
    return float(np.max(held) / span) if span > 0 else 0.0


def _load(task: WalkingTask) -> Any:
    from sim.model.scenario import load_scenario

    if isinstance(task.scenario, Mapping):
        sc = load_scenario(task.scenario, task.label or "<scenario>", task.scenario_dir)
    elif task.duration is not None:
        # the definition with the run's duration: the gait is checked over the run only
        from exodyn.config import read_toml
        from sim.model.scenario import scenario_path

        path = scenario_path(task.scenario)
        definition = {"name": path.stem, **read_toml(path), "duration": task.duration}
        sc = load_scenario(definition, str(path), path.parent)
    else:
        sc = load_scenario(task.scenario)
    if sc.family != WALKING_FAMILY:
        raise ParameterError(f"{task.name}: scenario {sc.name} is of the {sc.family} family")
    return sc.with_duration(task.duration) if task.duration is not None else sc


def _run(task: WalkingTask, progress: Callable[[int, int], None] | None) -> tuple[Any, str, str]:
    """(result or None, status, message) of a task; the exceptions of a failed run caught."""
    from sim.api import simulate
    from sim.runtime.shutdown import interrupted_by

    try:
        sc = _load(task)
        kwargs: dict[str, Any] = {}
        if task.sensors is not None:
            kwargs["sensors"] = task.sensors
        result = simulate(
            sc,
            task.controller,
            backend=task.backend,
            integrator=task.integrator,
            progress=progress,
            hydraulics=task.hydraulics,
            **kwargs,
        )
        return result, result.status, str(result.meta.get("message", ""))
    except SimulationError as exc:  # a slip, a pull on the only support, a divergence
        result = getattr(exc, "result", None)
        status = getattr(exc, "status", None)
        if status is None and result is not None and result.status != "complete":
            status = result.status
        return result, status or "diverged", str(exc)
    except NonFiniteError as exc:
        return None, "diverged", str(exc)
    except ExodynError as exc:  # the gait's refusal, an unknown controller, a bad preset
        return None, "error", str(exc)
    except KeyboardInterrupt:
        return None, "interrupted", f"interrupted by {interrupted_by()} before the run"
    except Exception as exc:  # noqa: BLE001 - every failure is a record, never an exception
        return None, "error", f"{type(exc).__name__}: {exc}"


def execute_walking(
    task: WalkingTask, progress: Callable[[int, int], None] | None = None
) -> RunRecord:
    """Run ``task`` and say what came of it (module docstring); never raises."""
    wall0 = time.perf_counter()
    columns, fraction, extra = nan_walking_metrics(), math.nan, {}
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="warn"):
        warnings.simplefilter("always")
        result, status, message = _run(task, progress)
        reached = 0.0
        if result is not None:
            t = result.signals["t"]
            reached = float(t[-1] - t[0]) if len(t) else 0.0
            try:
                # a run that reached its end: the columns over t >= metrics_from; one that
                # stopped early: NaN columns, and its whole partial run's metrics in extra
                whole = reached >= float(result.scenario.get("duration", reached)) - 1e-6
                full = walking_metrics_dict(result, task.metrics_from if whole else 0.0)
                extra = {"metrics": full}
                if whole:
                    columns = {
                        k: (math.nan if v is None else v) for k, v in walking_row(full).items()
                    }
                columns[REACHED] = reached
                fraction = _saturation_fraction(result)
            except Exception as exc:  # noqa: BLE001 - a record, never an exception
                message = f"{message}; metrics: {type(exc).__name__}: {exc}".lstrip("; ")
            if task.save_to is not None:
                try:
                    result.save(Path(task.save_to), force=True)
                    extra["saved"] = str(task.save_to)
                except Exception as exc:  # noqa: BLE001
                    message = f"{message}; save: {type(exc).__name__}: {exc}".lstrip("; ")
        noted = "; ".join(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    if noted:
        message = f"{message}; warnings: {noted}".lstrip("; ")
    from sim.results.metrics import SATURATION_FRACTION

    return RunRecord(
        status=status,
        saturated=bool(math.isfinite(fraction) and fraction > SATURATION_FRACTION),
        message=message,
        wall_time=time.perf_counter() - wall0,
        metrics=columns,
        saturation_fraction=fraction,
        duration=reached,
        result=result if task.keep_result else None,
        extra=extra,
    )


def execute_walking_all(tasks: list[WalkingTask] | tuple[WalkingTask, ...]) -> list[RunRecord]:
    """The records of several walking tasks run one after the other (a sweep's chunk); stops
    after an interrupted one."""
    out = []
    for task in tasks:
        record = execute_walking(task)
        out.append(record)
        if record.status == "interrupted":
            break
    return out
