"""The native backend for the plant families other than the stance leg
(:mod:`exodyn.family`): the family's compiled plant (``exodyn._native.CylinderMassPlant``, ...)
advanced one control period per call, with the controller stepped in Python once per period,
as the stance leg's native plant path (:mod:`sim.backends.native`) does for the stance leg. The family supplies
its initial state, measurement, logged sample and state check (:class:`NativeFamily`); a family
without a compiled plant raises :class:`~exodyn.errors.BackendUnavailableError` naming it.
docs/native_backend.md."""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import numpy as np

from arc.base import Controller, check_command, initialise_controller
from arc.walking import WALKING_SETS
from exodyn.errors import (
    BackendUnavailableError,
    KinematicsError,
    NonFiniteError,
    ParameterError,
    SimulationError,
)
from exodyn.native_config import load_native
from sim.backends.native_steps import (
    ControllerRaised,
    controller_step,
    divergence,
    finish_result,
    native_stats,
)
from sim.loop import controller_signals
from sim.loop.controller_log import ControllerLog
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.results.result import SimulationResult
from sim.runtime.shutdown import forget_last_signal, interrupted_by

__all__ = [
    "COMPILED_FAMILIES",
    "HYBRID_FAMILIES",
    "FamilyRunner",
    "NativeFamily",
    "family_runner",
    "native_family_loop",
    "run_native_family",
    "run_native_hybrid",
    "run_native_walk_pd",
    "run_native_walking",
]

#: The plant families with a compiled plant: family name -> class of ``exodyn._native``.
COMPILED_FAMILIES: Mapping[str, str] = {"cylinder_mass": "CylinderMassPlant"}
#: The hybrid plant families (contacts and events, their own stepper) with a compiled stepper:
#: family name -> class of ``exodyn._native``; run by :func:`run_native_hybrid`.
HYBRID_FAMILIES: Mapping[str, str] = {"walking": "WalkingPlant"}


class NativeFamily(Protocol):
    """What :func:`run_native_family` needs of a plant family (docs/native_backend.md)."""

    name: str
    command_size: int  # entries of the valve command u (V)

    def initial_state(self, setup: Any) -> np.ndarray: ...
    def native_plant(self, setup: Any, integrator: str) -> Any:
        """The compiled plant (``derivatives``, ``period(t, x, u, dt)``, ``integrator_stats``)
        or None when the family has none."""

    def measure(self, setup: Any, t: float, x: np.ndarray) -> object: ...
    def log_sample(self, setup: Any, t: float, x: np.ndarray, u: np.ndarray) -> dict: ...
    def check_state(self, setup: Any, t: float, x: np.ndarray) -> None: ...


class FamilyRunner:
    """A :class:`NativeFamily` for a setup whose ``plant`` has the family interface of the
    reference loop (``initial_state(t0)``, ``measure(t, x)``, ``log_sample(t, x, u)``,
    ``check_state(t, x, margin)``, ``native_config(integrator, substeps, dt)``) and whose
    ``family`` has a ``name``; its compiled plant is :data:`COMPILED_FAMILIES`' class."""

    def __init__(self, name: str, command_size: int = 1) -> None:
        self.name = name
        self.command_size = command_size

    def initial_state(self, setup: Any) -> np.ndarray:
        return np.array(setup.plant.initial_state(0.0), dtype=float)

    def native_plant(self, setup: Any, integrator: str) -> Any:
        cls = COMPILED_FAMILIES.get(self.name)
        if cls is None:
            return None
        sc = setup.scenario
        return getattr(load_native(), cls)(
            setup.plant.native_config(integrator, int(sc.substeps), float(sc.dt))
        )

    def measure(self, setup: Any, t: float, x: np.ndarray) -> object:
        return setup.plant.measure(t, x)

    def log_sample(self, setup: Any, t: float, x: np.ndarray, u: np.ndarray) -> dict:
        return setup.plant.log_sample(t, x, u)

    def check_state(self, setup: Any, t: float, x: np.ndarray) -> None:
        setup.plant.check_state(t, x, setup.pressure_margin)


def family_runner(setup: Any) -> FamilyRunner:
    """The :class:`FamilyRunner` of a setup of a family other than the stance leg."""
    return FamilyRunner(setup.family.name)


def native_family_loop(
    setup: Any,
    family: NativeFamily,
    plant: Any,
    controller: Controller,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict, str, str, SimulationError | None]:
    """The loop of :func:`sim.loop.run_python` for a family: the controller stepped in Python
    once per control period on the compiled ``plant`` (one ``period`` call per period, the
    command held), the family's measurement, log and state check. Returns (logs, status,
    message, error): the logs one list per signal; an error with the time (a divergence, a
    non-finite command, an exception of the controller) and status ``diverged``, or status
    ``interrupted`` on Ctrl-C, keep the samples logged so far."""
    sc = setup.scenario
    dt = float(sc.dt)
    n_steps = int(round(sc.duration / dt))
    name = setup.controller_name
    limit = setup.nominal_hydraulics.valve_limit
    logs: dict[str, list] = {}
    ctrl_log: ControllerLog | None = None
    status, message, error = "complete", "", None
    t = 0.0
    forget_last_signal()  # this run's interruption is named by what happens during it
    x = family.initial_state(setup)
    try:
        m = family.measure(setup, 0.0, x)
        initialise_controller(controller, m, dt)
        for k in range(n_steps + 1):
            t = k * dt
            if k > 0:
                m = family.measure(setup, t, x)
            u_cmd = check_command(
                controller_step(controller, m, name, t), name, t, family.command_size
            )
            u = np.clip(u_cmd, -limit, limit)  # the valve saturates
            sample = family.log_sample(setup, t, x, u)
            if ctrl_log is None:
                ctrl_log = ControllerLog(name, sample)
                logs = {key: [] for key in sample}
            ctrl_log.append(controller_signals(controller, u_cmd), t)
            for key, value in sample.items():
                logs[key].append(value)
            if k == n_steps:
                break
            x = np.asarray(plant.period(t, x, u, dt))
            family.check_state(setup, t + dt, x)
            if progress is not None:
                progress(k + 1, n_steps)
    except (SimulationError, NonFiniteError, KinematicsError, ControllerRaised) as exc:
        status, message, error = "diverged", *divergence(exc, t)
    except KeyboardInterrupt:
        n = len(logs.get("t", ()))
        status, message = "interrupted", f"interrupted by {interrupted_by()} at t = {n * dt:.3f} s"
    n = min((len(v) for v in logs.values()), default=0)
    if ctrl_log is not None:
        logs = {**logs, **ctrl_log.arrays(n)}
    return logs, status, message, error


def run_native_family(
    setup: Any,
    family: NativeFamily,
    progress: Callable[[int, int], None] | None = None,
    controller: Controller | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
) -> SimulationResult:
    """Run a setup of a plant family other than the stance leg on the native backend: its
    compiled plant (``family.native_plant``) with the controller in Python
    (:func:`native_family_loop`). A family without a compiled plant raises
    :class:`BackendUnavailableError` naming it."""
    if integrator not in ("rk45", "rk4"):
        raise ParameterError(
            f"the native plant integrates with 'rk45' or 'rk4', got integrator={integrator!r}; "
            "use backend='python' for integrator='radau'"
        )
    if family.name in HYBRID_FAMILIES and controller is None:
        return run_native_hybrid(setup, progress, integrator)
    plant = family.native_plant(setup, integrator)
    if plant is None:
        raise BackendUnavailableError(
            f"the native backend has no compiled plant for the plant family {family.name!r} "
            f"(compiled: {', '.join((*COMPILED_FAMILIES, *HYBRID_FAMILIES))}); use "
            "backend='python'"
        )
    ctrl = setup.make_controller() if controller is None else controller
    wall0 = _time.perf_counter()
    logs, status, message, error = native_family_loop(setup, family, plant, ctrl, progress)
    wall = _time.perf_counter() - wall0
    stats = native_stats(plant.integrator_stats(), integrator)
    return finish_result(setup, logs, status, message, error, wall, integrator, None, stats)


def run_native_hybrid(
    setup: Any,
    progress: Callable[[int, int], None] | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
) -> SimulationResult:
    """Run a setup of a hybrid family (:data:`HYBRID_FAMILIES`, e.g. walking) on the native
    backend, ``backend="native"``, the plant advanced by its compiled stepper
    (:class:`exodyn.walking.native.NativeStepper`: RK4 with the scenario's substeps and the
    contact events inside each step). A controller given by name that is compiled
    (:data:`COMPILED_WALKING`: ``walk-pd``, native/walk_pd.hpp, and the walking sets
    ``walk-farc-c1``, ``walk-farc-c2``, ``walk-fsmc-c3``, native/walking_arc.hpp) runs
    compiled (:func:`run_native_walking`) with exact sensors; a controller object of the
    user's own, and a compiled set when the scenario's sensors are not exact (the compiled
    controllers measure inside C++, without the sensors of docs/design.md §8), run in Python
    in the reference loop (:func:`sim.loop.run_loop`) with the measurement and the logged
    sample from the compiled plant (:class:`exodyn.walking.native.CompiledMeasurementPlant`),
    the measurement through the reference loop's sensor chain (the same draws and operations
    as on the Python backend). The integrator is the stepper's RK4 whatever ``integrator``
    says (as on the Python backend)."""
    from dataclasses import replace

    from exodyn.walking.native import CompiledMeasurementPlant, NativeStepper
    from sim.loop import run_loop

    sc = setup.scenario
    stepper = NativeStepper(setup.plant, float(sc.dt), int(sc.substeps))
    if setup.controller in COMPILED_WALKING and setup.sensor_chain() is None:
        return run_native_walking(setup, stepper, progress)
    measured = replace(setup, plant=CompiledMeasurementPlant(setup.plant, stepper))
    result = run_loop(measured, integrator, progress, stepper=stepper, backend="native")
    return result


#: Periods per call of the compiled plant's ``cycles`` (the Python loop's overhead shared by
#: them; a Ctrl-C waits for at most one chunk, a few milliseconds).
CYCLE_CHUNK = 64
#: The controller set walk-pd (arc.walk_pd.WALK_PD), compiled for the walking family.
WALK_PD_NAME = "walk-pd"
#: The controller sets compiled for the walking family: walk-pd and the walking sets.
COMPILED_WALKING: tuple[str, ...] = (WALK_PD_NAME, *WALKING_SETS)


def compiled_walking_controller(setup: Any) -> Any:
    """The compiled twin (``exodyn._native.WalkPD`` or ``WalkingARC``) of the setup's named
    walking controller (:data:`COMPILED_WALKING`), built from the Python controller's
    ``native_config``."""
    from exodyn.walking.native import native_walk_pd, native_walking_arc

    ctrl = setup.make_controller()
    if setup.controller == WALK_PD_NAME:
        return native_walk_pd(ctrl.native_config())
    if setup.controller in WALKING_SETS:
        return native_walking_arc(ctrl.native_config(float(setup.scenario.dt)))
    raise BackendUnavailableError(
        f"controller {setup.controller!r} is not compiled for the walking family (compiled: "
        f"{', '.join(COMPILED_WALKING)})"
    )


def run_native_walking(
    setup: Any, stepper: Any, progress: Callable[[int, int], None] | None = None
) -> SimulationResult:
    """The reference loop of :func:`sim.loop.run_loop` with a compiled walking controller
    (:func:`compiled_walking_controller`): up to :data:`CYCLE_CHUNK` periods per call of
    ``stepper.cycles``, each the compiled plant's measurement, the controller's step, the
    command saturated at +-u_max, the sample logged in C++, the period and the state check
    (the Python plant's unless the state is clearly within its ranges), a call ending early
    at a contact event; the last sample by ``stepper.cycle``; the log read once at the end, the controller's
    signals in its own order (``signal_names()``, that of the Python controller's
    ``signals()``). Statuses, errors (with the partial result attached), events and the
    flag as the reference loop's."""
    from sim.loop.reference import make_result
    from sim.model.setup import check_progress, check_run_size

    check_progress(progress)
    sc = setup.scenario
    check_run_size(sc, "native")
    dt = float(sc.dt)
    n_steps = int(round(sc.duration / dt))
    ctrl = compiled_walking_controller(setup)
    ctrl.reserve(n_steps + 1)  # the log's room for every sample
    base = setup.plant
    status, message, error = "complete", "", None
    forget_last_signal()  # this run's interruption is named by what happens during it
    wall0 = _time.perf_counter()
    t = 0.0
    x = base.initial_state(0.0)
    k = 0
    try:
        while k < n_steps:
            # up to CYCLE_CHUNK periods per call, the state check (the Python plant's
            # check_state) inside; a chunk ends early at an event or a state to check
            n = min(CYCLE_CHUNK, n_steps - k)
            x, done = stepper.cycles(k, x, ctrl, k == 0, n, setup.pressure_margin)
            k += done
            if progress is not None:
                progress(k, n_steps)
        t = n_steps * dt  # the last sample, logged without a period
        x = stepper.cycle(t, x, ctrl, n_steps == 0, False, setup.pressure_margin)
    except SimulationError as exc:
        status, message, error = getattr(exc, "status", "diverged"), str(exc), exc
    except (NonFiniteError, KinematicsError) as exc:
        t = stepper.last_time if k < n_steps else t
        error = SimulationError(f"t = {t:.6f} s: {type(exc).__name__}: {exc}")
        error.__cause__ = exc
        status, message = "diverged", str(error)
    except KeyboardInterrupt:
        t = k * dt if k < n_steps else t
        status, message = "interrupted", f"interrupted by {interrupted_by()} at t = {t:.3f} s"
    wall = _time.perf_counter() - wall0
    if status == "complete" and stepper.flag is not None:
        status, message = stepper.flag
    logs = dict(ctrl.logs())
    if not ctrl.rows:
        if error is not None:
            error.result = None  # type: ignore[attr-defined]
            raise error
        raise KeyboardInterrupt  # pragma: no cover - interrupted before the first sample
    names = setup.family.logged(base)
    ordered = {k: logs[k] for k in names}
    ordered.update({k: logs[k] for k in ctrl.signal_names()})
    result = make_result(
        setup,
        ordered,
        "native",
        status,
        message,
        wall,
        "rk4",
        None,
        {"substeps": int(sc.substeps)},
        {"events": [dict(e) for e in stepper.events]},
    )
    if error is not None:
        error.result = result  # type: ignore[attr-defined]
        raise error
    return result


#: The former name of :func:`run_native_walking` (walk-pd was its only compiled set).
run_native_walk_pd = run_native_walking
