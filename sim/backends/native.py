"""The ``native`` backend: the compiled step loop of ``exodyn._native`` (C++/Pinocchio).

It takes the same :class:`~sim.loop.Setup` as the reference (:mod:`sim.backends.python`) and
returns the same :class:`~sim.results.result.SimulationResult` (same signal names and shapes, same
scenario and parameters, same status and messages); only ``result.backend`` and the wall time
differ. The native loop mirrors the Python reference operation by operation;
``tests/test_native.py`` checks every logged signal against the reference and
docs/native_backend.md states the bounds.

Python stays the orchestrator: it builds the plant, the gains and the initial state, draws the
sensor noise (one ``standard_normal(12)`` per sample, 13 with torque noise, precomputed here
with the same generator; bias, quantisation and delay are applied in C++, native/sensors.hpp),
and passes them to ``exodyn._native.Simulator`` as one config dict (:func:`native_config`),
built from the public description of each object (their parameters and read-only properties).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable

import numpy as np

from arc.base import Controller, Measurement, check_command, initialise_controller
from arc.native_controller import controller_config, controller_failure
from exodyn.errors import (
    KinematicsError,
    NonFiniteError,
    ParameterError,
    SimulationError,
)
from exodyn.native_config import (
    cylinder_config,
    float_array,
    hydraulics_config,
    leg_config,
    load_native,
    native_available,
)
from exodyn.trajectory import SampledTrajectory, SinusoidTrajectory, Trajectory
from sim.backends.native_family import family_runner, run_native_family
from sim.backends.native_steps import (
    ControllerRaised,
    controller_step,
    divergence,
    finish_result,
    native_stats,
)
from sim.loop import (
    OPTIONAL_SIGNALS,
    PLANT_SIGNALS,
    controller_signals,
    measure,
    sensor_rng,
    signal_names,
)
from sim.loop.controller_log import ControllerLog
from sim.loop.integrator import DEFAULT_INTEGRATOR, DEFAULT_TOLERANCES, INTEGRATORS
from sim.model.scenario import Scenario
from sim.model.sensors import SENSOR_QUANTITIES, noise_width
from sim.model.setup import Setup, available_memory, check_run_size, run_size_message
from sim.results.result import SimulationResult
from sim.runtime.shutdown import forget_last_signal, interrupted_by

__all__ = [
    "PROGRESS_CHUNK",
    "ControllerRaised",
    "controller_step",
    "divergence",
    "failure_exception",
    "finish_result",
    "native_stats",
    "load_native",
    "native_available",
    "native_config",
    "noise_samples",
    "run_native",
    "run_native_plant",
]

#: Loop iterations per call into the native loop when a progress callback is given (0.25 s of
#: simulated time at t_s = 1 ms); without one the whole run is one call (Ctrl-C is still
#: honoured: the native loop polls for signals every 64 iterations).
PROGRESS_CHUNK = 250

# ------------------------------------------------------------------------------ config
_f = float_array
_leg_config = leg_config


def _trajectory_config(traj: Trajectory, what: str) -> dict:
    if isinstance(traj, SinusoidTrajectory):
        off, amp, om, ph = traj.arrays
        return {
            "kind": "sinusoids",
            "offset": _f(off),
            "amplitude": _f(amp).reshape(om.size, off.size),
            "omega": _f(om),
            "phase": _f(ph),
        }
    if isinstance(traj, SampledTrajectory):
        # scipy's PPoly of the natural cubic spline and of its derivatives: breakpoints x and
        # coefficients c (k, m, dim), flattened to (k, m * dim)
        sp, d1, d2 = traj.splines
        return {
            "kind": "ppoly",
            "breaks": _f(sp.x),
            "c0": _f(sp.c).reshape(sp.c.shape[0], -1),
            "c1": _f(d1.c).reshape(d1.c.shape[0], -1),
            "c2": _f(d2.c).reshape(d2.c.shape[0], -1),
            "first": _f(traj.values[0]),
            "last": _f(traj.values[-1]),
        }
    raise ParameterError(
        f"the native backend runs sinusoid and sampled (CSV) trajectories; the {what} "
        f"trajectory is a {type(traj).__name__}: use backend='python'"
    )


def noise_samples(scenario: Scenario, n_steps: int) -> np.ndarray | None:
    """The sensor noise of a run: row k is the ``rng.standard_normal(w)`` draw that
    :func:`sim.loop.run_python` makes for sample k ([F (2), q (3), dq (3), P1 (2), P2 (2)],
    then tau_ez when it has noise: w = 12 or 13, :func:`sim.model.sensors.noise_width`); shape
    (n_steps + 1, w), or None without noise. One (n + 1, w) draw of the same ``Generator``
    gives the same numbers as n + 1 draws of w."""
    suite = scenario.sensor_suite
    rng = sensor_rng(scenario)
    if rng is None:
        return None
    return rng.standard_normal((n_steps + 1, noise_width(suite)))


def _sensors_config(scenario: Scenario, n_steps: int) -> dict:
    # sim/model/sensors.py: each quantity's noise, bias, resolution, delay, and the noise draws
    suite = scenario.sensor_suite
    noise = noise_samples(scenario, n_steps)
    cfg: dict = {
        q: {
            "noise": float(suite.spec(q).noise),
            "bias": float(suite.spec(q).bias),
            "resolution": float(suite.spec(q).resolution),
            "delay": int(suite.spec(q).delay),
        }
        for q in SENSOR_QUANTITIES
    }
    cfg["noise_active"] = noise is not None
    cfg["samples"] = noise if noise is not None else np.zeros((0, 12))
    return cfg


def native_config(
    setup: Setup, x0: np.ndarray | None = None, integrator: str = DEFAULT_INTEGRATOR
) -> dict:
    """The config dict of ``exodyn._native.Simulator`` for a :class:`~sim.loop.Setup`: the
    same legs (URDF + parameters), hydraulics, interface, trajectories, gains, initial state
    and noise that :func:`sim.loop.run_python` uses. ``x0`` defaults to
    ``setup.plant.initial_state(0.0)``. For a setup that runs a controller object (not a
    controller-set name) the dict has no ``controller`` entry: it builds only the plant
    (``exodyn._native.PlantStepper``)."""
    sc = setup.scenario
    plant = setup.plant
    dt = sc.dt
    n_steps = int(round(sc.duration / dt))
    if x0 is None:
        x0 = plant.initial_state(0.0)
    controller = {}
    if isinstance(setup.controller, str):
        ctrl = setup.controller_set()
        # What run_python does before its loop, so that a bad start (an initial estimate
        # outside its bounds, ...) raises the reference's own error here.
        rng = sensor_rng(sc)
        ctrl.initialise(measure(plant, 0.0, np.asarray(x0, dtype=float), rng, sc)[0])
        controller = {"controller": controller_config(ctrl)}
    return {
        "nominal_leg": _leg_config(setup.nominal_leg),
        "plant_leg": _leg_config(plant.leg),
        "payload_changes": [
            {"time": float(t), "leg": _leg_config(leg)} for t, leg in setup.payload_legs
        ],
        "plant_hydraulics": hydraulics_config(plant.hydraulics),
        "plant_cylinders": [cylinder_config(c) for c in plant.cylinders],
        "interface": {
            "stiffness": _f(plant.interface.stiffness),
            "damping": _f(plant.interface.damping),
        },
        "human": _trajectory_config(plant.human, "human"),
        "posture": _trajectory_config(plant.posture, "posture"),
        "dt": float(dt),
        "substeps": int(sc.substeps),
        "integrator": integrator,
        "tolerances": DEFAULT_TOLERANCES.as_dict(),
        # the error norm's full scales (sim/loop/integrator.py, docs/design.md §6); [] = none
        "scale_floor": np.zeros(0) if (floor := plant.error_scale_floor) is None else _f(floor),
        "n_steps": n_steps,
        "pressure_margin": float(setup.pressure_margin),
        "x0": _f(x0),
        "sensors": _sensors_config(sc, n_steps),
        **controller,
    }


# ------------------------------------------------------------------------------ running
def failure_exception(setup: Setup, report: dict) -> Exception:
    """The exception the Python reference raises for the failure the native loop reported.

    The reference check is re-run on the reported values so that the message is identical;
    the C++ message is the fallback should the two disagree at a boundary."""
    kind = report["kind"]
    values = np.asarray(report["values"], dtype=float)
    t = float(report["t"])
    if kind == "state":
        try:
            setup.plant.check_state(t, values, setup.pressure_margin)
        except SimulationError as exc:
            return exc
        return SimulationError(report["message"])
    if kind == "kinematics":
        try:
            setup.plant.leg.inverse_kinematics_unchecked(values)
        except KinematicsError as exc:
            return exc
        return KinematicsError(report["message"])
    cause = controller_failure(report, setup.controller_name)
    if cause is not None:
        return cause
    return SimulationError(report["message"])  # pragma: no cover - no other kinds


def _out_of_memory(sc: Scenario) -> ParameterError:
    """The error of a native allocation failure: the same as :func:`sim.loop.check_run_size`'s."""
    available = available_memory()
    have = "" if available is None else f", more than the {available / 1e9:.3g} GB available"
    return ParameterError(
        f"run refused: {run_size_message(sc, 'native')}{have} (the native loop could not "
        f"allocate it); shorten the duration or raise dt"
    )


def _run_chunk(sim, n: int, sc: Scenario) -> dict:
    """``sim.run(n)``, a native allocation failure (std::bad_alloc) made a clear error."""
    try:
        return sim.run(n)
    except MemoryError as exc:
        raise _out_of_memory(sc) from exc


def run_native(
    setup: Setup,
    progress: Callable[[int, int], None] | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
) -> SimulationResult:
    """Run the closed loop in C++ (``exodyn._native.Simulator``); same result as
    :func:`sim.loop.run_python` (``backend="native"``)."""
    if integrator not in INTEGRATORS:
        raise ParameterError(
            f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}, got {integrator!r}"
        )
    if integrator not in ("rk45", "rk4"):
        raise ParameterError(
            f"the native backend integrates with 'rk45' or 'rk4', got integrator="
            f"{integrator!r}; use backend='python' for integrator='radau'"
        )
    if progress is not None and not callable(progress):
        raise ParameterError(
            f"progress must be None or a callable progress(k, n), got {progress!r}"
        )
    native = load_native()
    if not isinstance(setup, Setup):  # a plant family other than the stance leg
        return run_native_family(setup, family_runner(setup), progress, integrator=integrator)
    if not isinstance(setup.controller, str):
        return run_native_plant(setup, progress=progress, integrator=integrator)
    sc = setup.scenario
    dt = sc.dt
    check_run_size(sc, "native")
    try:
        sim = native.Simulator(native_config(setup, integrator=integrator))
    except MemoryError as exc:
        raise _out_of_memory(sc) from exc
    n_steps = sim.n_steps
    status, message, error = "complete", "", None
    forget_last_signal()  # this run's interruption is named by what happens during it
    wall0 = _time.perf_counter()
    report: dict = {"status": "running"}
    reported = 0
    try:
        if progress is None:
            report = _run_chunk(sim, n_steps + 1, sc)
        else:
            while report["status"] == "running":
                report = _run_chunk(sim, PROGRESS_CHUNK, sc)
                if report["periods"] > reported:
                    reported = int(report["periods"])
                    progress(reported, n_steps)
        if report["status"] == "interrupted":
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        status = "interrupted"
    wall = _time.perf_counter() - wall0
    final = sim.run(0)
    applied = int(final["changes_applied"])
    # the result records the plant leg the run ended with, as the reference does (the setup
    # itself is not changed)
    final_leg = setup.payload_legs[applied - 1][1] if applied else setup.plant.leg
    logs = sim.logs()
    n_logged = len(logs["t"])
    if status == "interrupted":
        message = f"interrupted by {interrupted_by()} at t = {n_logged * dt:.3f} s"
    elif report["status"] == "diverged":
        error = failure_exception(setup, report)
        status, message = "diverged", str(error)
    elif report["status"] == "error":
        cause = failure_exception(setup, report)
        if isinstance(cause, ParameterError):
            raise cause
        # as run_python: a non-finite signal or an unreachable pose inside the loop is a
        # divergence that keeps the partial result
        error = SimulationError(f"t = {float(report['t']):.6f} s: {type(cause).__name__}: {cause}")
        error.__cause__ = cause
        status, message = "diverged", str(error)
    logs = {k: logs[k] for k in signal_names(setup.plant)}
    stats = native_stats(final, integrator)
    return finish_result(setup, logs, status, message, error, wall, integrator, final_leg, stats)


def run_native_plant(
    setup: Setup,
    progress: Callable[[int, int], None] | None = None,
    controller: Controller | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
) -> SimulationResult:
    """Run the plant in C++ (``exodyn._native.PlantStepper``) and the controller in Python,
    called once per control period: the loop of :func:`sim.loop.run_python` with its plant
    calls (payload changes, measurement, integration, state check) compiled. ``controller``
    defaults to :meth:`Setup.make_controller` (the setup's object, or a fresh Python
    controller set for a name). The valve limit, the divergence checks, the result's signals
    and Ctrl-C are those of the reference loop."""
    native = load_native()
    sc = setup.scenario
    dt = sc.dt
    if integrator not in ("rk45", "rk4"):
        raise ParameterError(
            f"the native plant integrates with 'rk45' or 'rk4', got integrator={integrator!r}; "
            "use backend='python' for integrator='radau'"
        )
    stepper = native.PlantStepper(native_config(setup, integrator=integrator))
    n_steps = stepper.n_steps
    ctrl = setup.make_controller() if controller is None else controller
    name = setup.controller_name
    limit = setup.nominal_hydraulics.valve_limit
    ctrl_log = ControllerLog(name, PLANT_SIGNALS + OPTIONAL_SIGNALS)
    status, message, error = "complete", "", None
    t = 0.0
    forget_last_signal()  # this run's interruption is named by what happens during it
    wall0 = _time.perf_counter()
    try:
        try:
            m = Measurement(*stepper.measure())
            initialise_controller(ctrl, m, dt)
            running = True
            while running:
                t = stepper.time
                if stepper.period > 0:
                    m = Measurement(*stepper.measure())
                u_cmd = check_command(controller_step(ctrl, m, name, t), name, t)
                u = np.clip(u_cmd, -limit, limit)  # the valves saturate (L1 does so already)
                ctrl_log.append(controller_signals(ctrl, u_cmd), t)
                running = stepper.advance(u)
                if running and progress is not None:
                    progress(stepper.period, n_steps)
        except native.StepFailure as exc:
            raise failure_exception(setup, exc.args[0]) from None
    except (SimulationError, NonFiniteError, KinematicsError, ControllerRaised) as exc:
        status, message, error = "diverged", *divergence(exc, t)
    except KeyboardInterrupt:
        status = "interrupted"
    wall = _time.perf_counter() - wall0
    applied = int(stepper.changes_applied)
    final_leg = setup.payload_legs[applied - 1][1] if applied else setup.plant.leg
    logs = stepper.logs()
    if status == "interrupted":
        message = f"interrupted by {interrupted_by()} at t = {len(logs['t']) * dt:.3f} s"
    logs = {**logs, **ctrl_log.arrays(len(logs["t"]))}
    stats = native_stats(stepper.integrator_stats(), integrator)
    return finish_result(setup, logs, status, message, error, wall, integrator, final_leg, stats)
