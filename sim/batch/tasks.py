"""One run as a picklable task, and what came of it: :class:`RunTask`, :func:`execute`,
:class:`RunRecord` (docs/design.md §9).

A sweep point, a study case, a ``compare``/``paper`` run and a candidate of the gain
optimiser are each one :class:`RunTask`: plain data (names, file paths, a scenario's TOML
definition, parameter dataclasses), never a Pinocchio object, so it goes to a worker process
or a Dask worker as is and the worker rebuilds the model from it. :func:`execute` runs it and
never raises: whatever happens is a :class:`RunRecord` whose ``status`` is one of
:data:`STATUSES`:

- ``complete``: the run reached its end (``saturated`` may still be set: a valve at its limit
  for more than :data:`SATURATION_FRACTION` of the run, docs/design.md §7);
- ``diverged``: the simulation failed (a :class:`~exodyn.errors.SimulationError`: non-finite
  state, solver failure); the metrics are those of the part computed, when there is one;
- ``interrupted``: Ctrl-C or SIGTERM during the run (the partial result is kept); the executor
  (:class:`sim.batch.engine.Engine`) stops after it;
- ``error``: the run could not be set up or failed otherwise (a bad parameter, an unavailable
  backend, an exception); ``message`` says why.

Warnings raised during a run (numpy overflow, a gain-rule warning) never reach the terminal:
they are appended to the record's ``message``.

Usage (in process or on the engine)::

    from sim.batch import Engine, RunTask, execute
    tasks = [RunTask("set1", c, duration=2.0) for c in ("farc-c2-l1", "fsmc-c3-l1")]
    with Engine(workers=2) as engine:
        records = engine.run(execute, tasks)          # in the order of tasks
    records[0].status, records[0].metrics["l2_x"]

The metrics of a record are the columns :data:`METRIC_COLUMNS` (per axis: interaction force L2,
peak, final value in N, valve peak in V, tracking error L2 and peak in m), over
``t >= metrics_from``; ``saturation_fraction`` is over the whole run. ``keep_result=True``
returns the :class:`~sim.results.result.SimulationResult` too (its signals travel back from a
worker); ``extra``, a picklable module-level function ``extra(result) -> dict``, computes
anything else from the result in the worker (its dict is the record's ``extra``).
"""

from __future__ import annotations

import copy
import functools
import json
import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from exodyn.errors import (
    BackendUnavailableError,
    ExodynError,
    NonFiniteError,
    ParameterError,
    SimulationError,
)
from sim.batch.overrides import apply_gain_overrides, design_with_overrides, set_path
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.results.metrics import SATURATION_FRACTION

__all__ = [
    "METRIC_COLUMNS",
    "SATURATION_FRACTION",
    "STATUSES",
    "RunRecord",
    "RunTask",
    "execute",
    "MAX_CORE_SECONDS",
    "MAX_MEMORY",
    "MAX_RUNS",
    "check_batch_size",
    "estimate_run_seconds",
    "execute_all",
    "rule_gains",
    "run_metrics",
    "save_into",
    "task_gains",
    "task_scenario",
]

#: The status of a run, the one vocabulary of every batch (module docstring).
STATUSES: tuple[str, ...] = ("complete", "diverged", "interrupted", "error")

#: Metric columns, per axis x and y: interaction force L2, peak and final value (N), the peak
#: valve voltage the paper pairs with the axis (V), tracking error x_h - x_e L2 and peak (m).
METRIC_COLUMNS: tuple[str, ...] = (
    "l2_x",
    "l2_y",
    "max_x",
    "max_y",
    "final_x",
    "final_y",
    "u_max_x",
    "u_max_y",
    "e_l2_x",
    "e_l2_y",
    "e_max_x",
    "e_max_y",
)


#: Rough wall time of one run per simulated second, s, per backend (a 2 GHz core); a backend
#: not listed counts as 1 s per simulated second.
RUN_COST: dict[str, float] = {"native": 0.1, "python": 15.0}
#: Setup of one run (model, gain rule when not cached, metrics), s.
RUN_OVERHEAD: float = 0.05
#: Most runs one batch (a sweep, an optimisation) may ask for.
MAX_RUNS: int = 1_000_000
#: Most core time one batch may be estimated to take, s (30 days of one core).
MAX_CORE_SECONDS: float = 30 * 86400.0
#: Most memory a batch may be estimated to hold (its points and table), bytes.
MAX_MEMORY: float = 2.0 * 2**30


def estimate_run_seconds(duration: float, backend: str | None) -> float:
    """Estimated wall time of one run of ``duration`` simulated seconds on ``backend``, s
    (:data:`RUN_COST`, :data:`RUN_OVERHEAD`)."""
    return RUN_OVERHEAD + float(duration) * RUN_COST.get(str(backend), 1.0)


def check_batch_size(
    n_runs: int, duration: float, backend: str | None, what: str, memory: float = 0.0
) -> None:
    """Refuse a batch of ``n_runs`` runs of ``duration`` s before anything is built, naming the
    estimate: more than :data:`MAX_RUNS` runs, more than :data:`MAX_CORE_SECONDS` of core time,
    or ``memory`` (bytes, the caller's estimate of what it holds) above :data:`MAX_MEMORY`."""
    seconds = n_runs * estimate_run_seconds(duration, backend)
    estimate = (
        f"{n_runs:.4g} run(s) of {duration:g} s on {backend}: about {seconds / 3600:.3g} "
        f"core-hour(s)" + (f" and {memory / 2**30:.3g} GiB to hold them" if memory > 0 else "")
    )
    if n_runs > MAX_RUNS:
        raise ParameterError(f"{what}: {estimate}; at most {MAX_RUNS:.0e} runs are allowed")
    if seconds > MAX_CORE_SECONDS:
        raise ParameterError(
            f"{what}: {estimate}; at most {MAX_CORE_SECONDS / 3600:g} core-hours are allowed"
        )
    if memory > MAX_MEMORY:
        raise ParameterError(f"{what}: {estimate}; at most {MAX_MEMORY / 2**30:g} GiB are allowed")


@dataclass(frozen=True)
class RunTask:
    """Everything one run needs, as plain picklable data.

    Attributes:
        scenario: A packaged scenario name, a scenario file, or a scenario's TOML definition
            (a mapping, loaded by :func:`sim.model.scenario.load_scenario` with ``label`` as its
            source and ``scenario_dir`` for its relative files).
        controller: Controller-set name (``farc-c2-l1``).
        interface: Interface preset (``paper``, ``cuff``).
        duration: Simulated time, s (None: the scenario's).
        backend: Simulation backend (None: :func:`sim.backends.default_backend`).
        integrator: Plant integrator (``rk45``, ``rk4``, ``radau``).
        hydraulics: The true plant's hydraulics: a preset, a file or a
            :class:`~exodyn.hydraulics.HydraulicParams` (None: the ideal preset).
        sensors: A sensor preset, file or :class:`~sim.model.sensors.SensorSuite` replacing
            the scenario's (None: the scenario's).
        leg: A leg (packaged name or URDF) for the plant and the nominal model (None: the
            scenario's).
        gains: A gains file, the design inputs of the rule of Eq. (34) (None: the scenario's).
        design_inputs: Design inputs in memory (they replace the gains file's).
        design: ``design.`` overrides (``rule.bandwidth[0]`` -> value) of those inputs.
        gain_overrides: ``gains.`` overrides (``high.K1`` -> value) of the rule's gains.
        metrics_from: Metrics over t >= this, s.
        label: Names the run in messages (and a mapping scenario's source).
        scenario_dir: Folder of a mapping scenario's relative files.
        keep_result: Return the :class:`SimulationResult` in the record.
        extra: ``extra(result) -> dict``, a module-level function run on the result in the
            worker; its dict is the record's ``extra``.
    """

    scenario: str | Mapping[str, Any]
    controller: str
    interface: str = "paper"
    duration: float | None = None
    backend: str | None = None
    integrator: str = DEFAULT_INTEGRATOR
    hydraulics: Any = None
    sensors: Any = None
    leg: str | None = None
    gains: str | None = None
    design_inputs: Mapping[str, Any] | None = None
    design: Mapping[str, Any] = field(default_factory=dict)
    gain_overrides: Mapping[str, Any] = field(default_factory=dict)
    metrics_from: float = 0.0
    label: str = ""
    scenario_dir: str | None = None
    keep_result: bool = False
    extra: Callable[[Any], Mapping[str, Any]] | None = None

    @property
    def name(self) -> str:
        """What messages call the run: its label, or ``scenario controller``."""
        if self.label:
            return self.label
        sc = self.scenario if isinstance(self.scenario, str) else "<scenario>"
        return f"{sc} {self.controller}"


@dataclass(frozen=True)
class RunRecord:
    """What came of one :class:`RunTask` (module docstring).

    Attributes:
        status: One of :data:`STATUSES`.
        saturated: A valve at its limit for more than :data:`SATURATION_FRACTION` of the run.
        message: Why, for a status other than ``complete``; warnings raised during the run.
        wall_time: s, setup included.
        metrics: :data:`METRIC_COLUMNS` -> value (NaN without metrics).
        saturation_fraction: Largest fraction of the run a valve spent at its limit (NaN
            without metrics).
        duration: Simulated time reached, s.
        result: The (possibly partial) result with ``keep_result``, else None.
        extra: What the task's ``extra`` function returned (empty without one).
    """

    status: str
    saturated: bool = False
    message: str = ""
    wall_time: float = 0.0
    metrics: Mapping[str, float] = field(default_factory=lambda: nan_metrics())
    saturation_fraction: float = math.nan
    duration: float = 0.0
    result: Any = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    @property
    def clean(self) -> bool:
        """Complete and not saturated (a limit cycle is not a success)."""
        return self.status == "complete" and not self.saturated


def nan_metrics() -> dict[str, float]:
    """Every metric column NaN (a run without metrics)."""
    return {k: math.nan for k in METRIC_COLUMNS}


def _window(signals: Mapping[str, np.ndarray], start: float) -> dict[str, np.ndarray]:
    t = signals["t"]
    keep = t >= start - 1e-9
    return {k: v[keep] for k, v in signals.items() if hasattr(v, "shape") and len(v) == len(t)}


def run_metrics(result: Any, metrics_from: float = 0.0) -> tuple[dict[str, float], float]:
    """The metric columns of one result (over t >= ``metrics_from``, docs/design.md §10) and
    the largest fraction of the whole run that a valve spent saturated (§7)."""
    from sim.results.metrics import compute_metrics

    limit = result.meta.get("valve_limit")
    full = compute_metrics(result.signals, valve_limit=limit)
    sat = [s for s in full.saturation_time if s is not None]
    fraction = max(sat) / full.duration if sat and full.duration > 0 else 0.0
    m = (
        full
        if metrics_from <= 0
        else compute_metrics(_window(result.signals, metrics_from), valve_limit=limit)
    )
    row = {
        "l2_x": m.x.l2,
        "l2_y": m.y.l2,
        "max_x": m.x.max,
        "max_y": m.y.max,
        "final_x": m.x.final,
        "final_y": m.y.final,
        "u_max_x": m.x.u_max,
        "u_max_y": m.y.u_max,
        "e_l2_x": m.tracking_x.l2,
        "e_l2_y": m.tracking_y.l2,
        "e_max_x": m.tracking_x.max,
        "e_max_y": m.tracking_y.max,
    }
    return row, float(fraction)


def task_scenario(task: RunTask) -> Any:
    """The task's :class:`~sim.model.scenario.Scenario`, with its duration (validated by the
    scenario loader)."""
    from sim.model.scenario import load_scenario

    if isinstance(task.scenario, Mapping):
        sc = load_scenario(task.scenario, task.label or "<scenario>", task.scenario_dir)
    else:
        sc = load_scenario(task.scenario)
    if task.duration is not None:
        sc = sc.with_duration(task.duration)
    return sc


@functools.lru_cache(maxsize=64)
def rule_gains(
    leg: str | None,
    interface: str,
    workspace: Any,
    design_json: str | None,
    design_file: str | None = None,
) -> Any:
    """The rule's gains (Eq. 34) for a nominal leg (packaged name or URDF, None for the default
    leg), an interface preset and a workspace, from the gains file ``design_file`` (None: the
    packaged) or the design inputs ``design_json``: computed once per worker process and key
    (sup lambda_max(M_ea) over the workspace is the costly part), exactly as
    :func:`sim.model.setup.build_setup` computes them for every run."""
    from arc.gains import default_gains
    from arc.gains_file import gains_from_design
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg

    nominal = load_leg(leg)
    itf = load_interface_params(interface)
    if design_json is None:
        return default_gains(nominal, itf, workspace, design_path=design_file)
    return gains_from_design(json.loads(design_json), nominal, itf, workspace)


def task_gains(task: RunTask, scenario: Any) -> Any:
    """The gains of a task's run: the rule of Eq. (34) over the scenario's workspace with the
    design inputs (in memory, else the task's gains file, else the scenario's) and their
    ``design.`` overrides, then the ``gains.`` overrides."""
    from arc.gains import gain_workspace

    design_file = task.gains if task.gains is not None else scenario.gains
    design_json = None
    if task.design or task.design_inputs is not None:
        if task.design_inputs is not None:
            design = copy.deepcopy(dict(task.design_inputs))
            for path, value in task.design.items():
                set_path(design, path, copy.deepcopy(value))
        else:
            design = design_with_overrides(task.design, task.name, design_file)
        design_json = json.dumps(design, sort_keys=True)
    leg = task.leg if task.leg is not None else scenario.leg
    base = rule_gains(leg, task.interface, gain_workspace(scenario), design_json, design_file)
    return apply_gain_overrides(base, task.gain_overrides)


def _warning_text(caught: list[warnings.WarningMessage]) -> str:
    seen: list[str] = []
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in seen:
            seen.append(text)
    return "; ".join(seen)


def execute(task: RunTask, progress: Callable[[int, int], None] | None = None) -> RunRecord:
    """Run ``task`` and say what came of it; never raises (module docstring). ``progress``:
    ``progress(k, n)`` from the loop (a progress bar in process; a callback that raises
    :class:`KeyboardInterrupt` stops the run with status ``interrupted``)."""
    from sim.runtime.shutdown import interrupted_by

    wall0 = time.perf_counter()
    status, message, result = "complete", "", None
    metrics, fraction = nan_metrics(), math.nan
    extra: Mapping[str, Any] = {}
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="warn"):
        warnings.simplefilter("always")
        try:
            result = _simulate(task, progress)
            if result.status == "interrupted":
                status = "interrupted"
                message = (
                    str(result.meta.get("message", "")) or f"interrupted by {interrupted_by()}"
                )
            elif result.status != "complete":
                status = "error"
                message = f"run {result.status}: {result.meta.get('message', '')}"
        except SimulationError as exc:
            status, message = "diverged", str(exc)
            result = getattr(exc, "result", None)
        except NonFiniteError as exc:  # a non-finite value met outside the loop's own check
            status, message = "diverged", str(exc)
        except BackendUnavailableError as exc:
            status, message = "error", str(exc)
        except ExodynError as exc:
            status, message = "error", str(exc)
        except KeyboardInterrupt:
            status, message = "interrupted", f"interrupted by {interrupted_by()} before the run"
        except Exception as exc:  # noqa: BLE001 - every failure is a record, never an exception
            status, message = "error", f"{type(exc).__name__}: {exc}"
        try:  # an interruption while the record is being made keeps the run (as interrupted)
            if result is not None:
                try:
                    start = task.metrics_from if status != "diverged" else 0.0
                    metrics, fraction = run_metrics(result, start)
                except ExodynError:
                    pass
                except Exception as exc:  # noqa: BLE001
                    message = _join(message, f"metrics: {type(exc).__name__}: {exc}")
                if task.extra is not None:
                    try:
                        extra = dict(task.extra(result))
                    except Exception as exc:  # noqa: BLE001
                        message = _join(message, f"extra: {type(exc).__name__}: {exc}")
        except KeyboardInterrupt:
            status = "interrupted"
            message = _join(message, f"interrupted by {interrupted_by()} after the run")
        noted = _warning_text(caught)
    if noted:
        message = _join(message, f"warnings: {noted}")
    saturated = bool(math.isfinite(fraction) and fraction > SATURATION_FRACTION)
    return RunRecord(
        status=status,
        saturated=saturated,
        message=message,
        wall_time=time.perf_counter() - wall0,
        metrics=metrics,
        saturation_fraction=fraction,
        duration=_reached(result),
        result=result if task.keep_result else None,
        extra=extra,
    )


def execute_all(tasks: list[RunTask] | tuple[RunTask, ...]) -> list[RunRecord]:
    """The records of several tasks run one after the other (one engine task that lasts well
    over 0.1 s, docs/design.md §9); stops after an interrupted one (the rest are missing)."""
    out = []
    for task in tasks:
        record = execute(task)
        out.append(record)
        if record.status == "interrupted":
            break
    return out


def _join(a: str, b: str) -> str:
    return f"{a}; {b}" if a else b


def _reached(result: Any) -> float:
    if result is None:
        return 0.0
    t = result.signals.get("t")
    return float(t[-1] - t[0]) if t is not None and len(t) else 0.0


def _simulate(task: RunTask, progress: Callable[[int, int], None] | None = None) -> Any:
    from sim.api import simulate

    sc = task_scenario(task)
    gains = task_gains(task, sc)
    kwargs: dict[str, Any] = {"gains": gains}
    if task.leg is not None:
        kwargs["leg"] = task.leg
    if task.sensors is not None:
        kwargs["sensors"] = task.sensors
    return simulate(
        sc,
        task.controller,
        task.interface,
        backend=task.backend,
        integrator=task.integrator,
        progress=progress,
        hydraulics=task.hydraulics,
        **kwargs,
    )


def save_into(folder: str, result: Any) -> dict[str, str]:
    """An ``extra`` for a task (``functools.partial(save_into, folder)``): save the run's
    result into ``folder`` in the worker; ``{"saved": folder}``."""
    result.save(Path(folder), force=True)
    return {"saved": str(folder)}
