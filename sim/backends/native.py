"""The ``native`` backend: the compiled step loop of ``exodyn._native`` (C++/Pinocchio).

It takes the same :class:`~sim.loop.Setup` as the reference (:mod:`sim.backends.python`) and
returns the same :class:`~sim.result.SimulationResult` (same signal names and shapes, same
scenario and parameters, same status and messages); only ``result.backend`` and the wall time
differ. The native loop mirrors the Python reference operation by operation;
``tests/test_native.py`` checks every logged signal against the reference and
docs/native_backend.md states the bounds.

Python stays the orchestrator: it builds the plant, the gains and the initial state, draws the
sensor noise (one ``standard_normal(12)`` per sample, precomputed here with the same generator),
and passes them to ``exodyn._native.Simulator`` as one config dict (:func:`native_config`),
built from the public description of each object (their parameters and read-only properties).
"""

from __future__ import annotations

import importlib
import time as _time
from collections.abc import Callable

import numpy as np

from arc.controller_set import ControllerSet, parse_controller_name
from exodyn.errors import (
    BackendUnavailableError,
    KinematicsError,
    NonFiniteError,
    ParameterError,
    SimulationError,
)
from exodyn.hydraulics import Cylinder, HydraulicParams
from exodyn.leg import StanceLeg
from exodyn.trajectory import SampledTrajectory, SinusoidTrajectory, Trajectory

from ..loop import SIGNAL_NAMES, Setup, make_result, measure
from ..result import SimulationResult
from ..scenario import Scenario

__all__ = [
    "PROGRESS_CHUNK",
    "failure_exception",
    "load_native",
    "native_available",
    "native_config",
    "noise_samples",
    "run_native",
]

#: Loop iterations per call into the native loop when a progress callback is given (0.25 s of
#: simulated time at t_s = 1 ms); without one the whole run is one call (Ctrl-C is still
#: honoured: the native loop polls for signals every 64 iterations).
PROGRESS_CHUNK = 250

_BUILD_HINT = (
    "build it with `pip install .` (a regular install compiles it), or for development "
    "`pip install --no-build-isolation -e .` in an environment that has the build requirements "
    "(scikit-build-core, nanobind, pin==4.1.0, cmeel-eigen, cmeel-urdfdom-headers, a C++17 "
    "compiler); see docs/native_build.md"
)


def load_native():
    """Import ``exodyn._native`` or raise :class:`BackendUnavailableError` saying why and how
    to build it."""
    try:
        import pinocchio  # noqa: F401  (loads libpinocchio_default.so first)

        native = importlib.import_module("exodyn._native")
    except ImportError as exc:
        raise BackendUnavailableError(
            f"the native backend is not available: importing exodyn._native failed ({exc}); "
            + _BUILD_HINT
        ) from exc
    if not hasattr(native, "Simulator"):
        raise BackendUnavailableError(
            "the native backend is not available: exodyn._native was built from older sources "
            "(it has no Simulator, only the stage-1 functions); rebuild it: " + _BUILD_HINT
        )
    return native


def native_available() -> tuple[bool, str]:
    """``(True, "")`` if the native backend can be used, else ``(False, reason)``."""
    try:
        load_native()
    except BackendUnavailableError as exc:
        return False, str(exc)
    return True, ""


# ------------------------------------------------------------------------------ config
def _f(a: object) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=float))


def _leg_config(leg: StanceLeg) -> dict:
    p = leg.params
    return {
        "urdf": str(leg.urdf_path),
        "gravity": float(p.gravity),
        "damping": _f(p.damping),
        "added_payload_mass": float(p.added_payload_mass),
        "link_lengths": _f(leg.link_lengths),
    }


def _hydraulics_config(hp: HydraulicParams) -> dict:
    return {
        "supply_pressure": hp.supply_pressure,
        "tank_pressure": hp.tank_pressure,
        "bulk_modulus": hp.bulk_modulus,
        "stroke": hp.stroke,
        "dead_volume": hp.dead_volume,
        "flow_gain": hp.flow_gain,
        "laminar_pressure_drop": hp.laminar_pressure_drop,
        "valve_limit": hp.valve_limit,
    }


def _cylinder_config(cyl: Cylinder) -> dict:
    # the derived constants exactly as the Python object holds them
    return {
        "name": cyl.name,
        "A1": cyl.A1,
        "A2": cyl.A2,
        "A1sq": cyl.A1**2,
        "A2sq": cyl.A2**2,
        "ab": cyl.ab,
        "a2b2": cyl.a2b2,
        "phi0": cyl.mount.phi0,
        "l_retracted": cyl.l_retracted,
    }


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
    """The sensor noise of a run: row k is the ``rng.standard_normal(12)`` draw that
    :func:`sim.loop.run_python` makes for sample k ([F (2), q (3), dq (3), P1 (2), P2 (2)]);
    shape (n_steps + 1, 12), or None without noise. One (n + 1, 12) draw of the same
    ``Generator`` gives the same numbers as n + 1 draws of 12."""
    if not scenario.noise.active:
        return None
    rng = np.random.default_rng(scenario.noise.seed)
    return rng.standard_normal((n_steps + 1, 12))


def _controller_config(ctrl: ControllerSet) -> dict:
    high, middle, _low = parse_controller_name(ctrl.name)
    hg = ctrl.high.gains
    obs = ctrl.observer
    if obs.hold != "foh" or obs.dim != 2:
        raise ParameterError("the native backend implements the observer with hold='foh', dim=2")
    cfg: dict = {
        "name": ctrl.name,
        "middle": middle,
        "high": {
            "K1": _f(ctrl.high.K1),
            "kf0": _f(ctrl.high.kf0),
            "delta_range": float(hg.delta_range),
            "compliance_bounds": _f(hg.compliance_bounds),
            "rate": _f(hg.Gamma1) if ctrl.high.adaptive else np.zeros(4),
        },
        "observer": {
            "transition": _f(obs.transition),
            "input_gain": _f(obs.input_gain),
            "slope_gain": _f(obs.slope_gain),
        },
    }
    mid = ctrl.middle
    if middle == "c1":
        cfg["pid"] = {"Kp": _f(mid.Kp), "Ki": _f(mid.Ki), "Kd": _f(mid.Kd), "Vf": _f(mid.Vf)}
    else:
        theta0 = np.concatenate([mid.regressor.beta_nominal, mid.leg.damping, np.zeros(2)])
        cfg["arc"] = {
            "K2": _f(mid.K2),
            "K3": _f(mid.K3),
            "lower": _f(mid.proj.lower),
            "upper": _f(mid.proj.upper),
            "rate": _f(mid.proj.rate),
            "theta0": _f(theta0),
        }
    low = ctrl.low
    cfg["low"] = {
        "hydraulics": _hydraulics_config(low.hp),
        "cylinders": [_cylinder_config(c) for c in low.cylinders],
        "K4": _f(low.K4),
        "lower": _f(low.proj.lower),
        "upper": _f(low.proj.upper),
        "rate": _f(low.proj.rate),
        "alpha": float(low.alpha),
        "beta_min": float(low.beta_min),
    }
    return cfg


def native_config(setup: Setup, x0: np.ndarray | None = None) -> dict:
    """The config dict of ``exodyn._native.Simulator`` for a :class:`~sim.loop.Setup`: the
    same legs (URDF + parameters), hydraulics, interface, trajectories, gains, initial state
    and noise that :func:`sim.loop.run_python` uses. ``x0`` defaults to
    ``setup.plant.initial_state(0.0)``."""
    sc = setup.scenario
    plant = setup.plant
    dt = sc.dt
    n_steps = int(round(sc.duration / dt))
    ctrl = setup.controller_set()
    if x0 is None:
        x0 = plant.initial_state(0.0)
    # What run_python does before its loop, so that a bad start (an initial estimate outside
    # its bounds, ...) raises the reference's own error here.
    rng = np.random.default_rng(sc.noise.seed) if sc.noise.active else None
    ctrl.initialise(measure(plant, 0.0, np.asarray(x0, dtype=float), rng, sc)[0])
    noise = noise_samples(sc, n_steps)
    n = sc.noise
    return {
        "nominal_leg": _leg_config(setup.nominal_leg),
        "plant_leg": _leg_config(plant.leg),
        "payload_changes": [
            {"time": float(t), "leg": _leg_config(leg)} for t, leg in setup.payload_legs
        ],
        "plant_hydraulics": _hydraulics_config(plant.hydraulics),
        "plant_cylinders": [_cylinder_config(c) for c in plant.cylinders],
        "interface": {
            "stiffness": _f(plant.interface.stiffness),
            "damping": _f(plant.interface.damping),
        },
        "human": _trajectory_config(plant.human, "human"),
        "posture": _trajectory_config(plant.posture, "posture"),
        "dt": float(dt),
        "substeps": int(sc.substeps),
        "n_steps": n_steps,
        "pressure_margin": float(setup.pressure_margin),
        "x0": _f(x0),
        "noise": {
            "active": noise is not None,
            "sigma": _f([n.force, n.position, n.velocity, n.pressure]),
            "samples": noise if noise is not None else np.zeros((0, 12)),
        },
        "controller": _controller_config(ctrl),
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
    if kind == "measurement":
        name = report["name"]
        if name == "t":
            return NonFiniteError(f"measurement t = {t} s is not finite")
        if name == "tau_ez":
            return NonFiniteError(f"measurement tau_ez = {values[0]} at t = {t} s is not finite")
        return NonFiniteError(f"measurement {name} = {values.tolist()} at t = {t} s is not finite")
    if kind == "observer":
        return NonFiniteError(f"x must be finite (no NaN or inf), got {values.tolist()}")
    if kind == "tau":
        return NonFiniteError(
            f"tau[{report['index']}] = {values[0]} must be finite (no NaN or inf)"
        )
    if kind == "command":
        name = "-".join(parse_controller_name(setup.controller))
        return NonFiniteError(
            f"controller {name} produced a non-finite valve command {values.tolist()} at t = {t} s"
        )
    if kind == "parameter":
        return ParameterError(report["message"])
    return SimulationError(report["message"])  # pragma: no cover - no other kinds


def run_native(
    setup: Setup,
    progress: Callable[[int, int], None] | None = None,
    integrator: str = "rk4",
) -> SimulationResult:
    """Run the closed loop in C++ (``exodyn._native.Simulator``); same result as
    :func:`sim.loop.run_python` (``backend="native"``)."""
    if integrator != "rk4":
        raise ParameterError(
            f"the native backend integrates with fixed-step RK4 only, got integrator="
            f"{integrator!r}; use backend='python' for integrator='radau'"
        )
    native = load_native()
    sc = setup.scenario
    dt = sc.dt
    sim = native.Simulator(native_config(setup))
    n_steps = sim.n_steps
    status, message, error = "complete", "", None
    wall0 = _time.perf_counter()
    report: dict = {"status": "running"}
    reported = 0
    try:
        if progress is None:
            report = sim.run(n_steps + 1)
        else:
            while report["status"] == "running":
                report = sim.run(PROGRESS_CHUNK)
                if report["periods"] > reported:
                    reported = int(report["periods"])
                    progress(reported, n_steps)
        if report["status"] == "interrupted":
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        status = "interrupted"
    wall = _time.perf_counter() - wall0
    applied = int(sim.run(0)["changes_applied"])
    # the result records the plant leg the run ended with, as the reference does (the setup
    # itself is not changed)
    final_leg = setup.payload_legs[applied - 1][1] if applied else setup.plant.leg
    logs = sim.logs()
    n_logged = len(logs["t"])
    if status == "interrupted":
        message = f"interrupted by the user at t = {n_logged * dt:.3f} s"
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
    logs = {k: logs[k] for k in SIGNAL_NAMES}
    result = make_result(setup, logs, "native", status, message, wall, "rk4", final_leg)
    if error is not None:
        error.result = result  # type: ignore[attr-defined]
        raise error
    return result
