"""The Python reference step loop: controller at t_s with zero-order hold, plant integrated over
each period.

The plant integrator (:mod:`sim.loop.integrator`): ``"rk45"`` (the default, error-controlled
Dormand-Prince 5(4) inside each period), ``"rk4"`` (fixed-step RK4, the scenario's ``substeps``
per period) or ``"radau"`` (scipy's solve_ivp, Radau, tight tolerances, to bound the
discretisation error).

A run that leaves the physical range (NaN, a piston past its end stop, a pressure outside
[0, Ps + margin]) stops with a :class:`~exodyn.errors.SimulationError` naming the time and
the signal, attached to a result holding everything computed so far (``error.result``); Ctrl-C
gives a valid partial result with status ``interrupted``.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Mapping

import numpy as np

import exodyn
from arc.base import Controller, Measurement, check_command
from exodyn.errors import KinematicsError, NonFiniteError, ParameterError, SimulationError
from exodyn.leg import StanceLeg
from exodyn.plant import Plant
from sim.loop.controller_log import ControllerLog
from sim.loop.integrator import DEFAULT_INTEGRATOR, DEFAULT_TOLERANCES, INTEGRATORS, Rk45
from sim.model.scenario import Scenario
from sim.model.sensors import SensorChain, noise_width
from sim.model.setup import Setup, check_progress, check_run_size
from sim.model.signals import PLANT_SIGNALS, SIGNAL_NAMES, signal_names
from sim.results.result import SimulationResult
from sim.runtime.shutdown import forget_last_signal, interrupted_by

__all__ = ["controller_signals", "make_result", "measure", "run_python", "sensor_rng"]


def measure(
    plant: Plant,
    t: float,
    x: np.ndarray,
    rng: np.random.Generator | None,
    sc: Scenario,
    sensors: SensorChain | None = None,
) -> tuple[Measurement, object]:
    """The controller's measurement of the plant at (t, x) and the plant's outputs.

    The true outputs pass through the scenario's sensors (docs/design.md §8,
    :mod:`sim.model.sensors`): bias, noise (with ``rng``: one draw of
    :func:`~sim.model.sensors.noise_width` standard normals per sample, [F (2), q (3), dq (3),
    P1 (2), P2 (2)] and tau_ez last when it has noise), quantisation, then the delay lines of
    ``sensors``, the run's :class:`~sim.model.sensors.SensorChain` fed every sample in order (None:
    a fresh chain, for a single first sample)."""
    out = plant.outputs(t, x)
    suite = sc.sensor_suite
    if suite.is_exact:
        return Measurement(t, out.force_xy, out.tau_ez, out.q, out.dq, out.p1, out.p2), out
    w = rng.standard_normal(noise_width(suite)) if rng is not None else None
    chain = sensors if sensors is not None else SensorChain(suite)
    F, tau, q, dq, p1, p2 = chain.apply(out.force_xy, out.tau_ez, out.q, out.dq, out.p1, out.p2, w)
    return Measurement(t, F, tau, q, dq, p1, p2), out


def sensor_rng(sc: Scenario) -> np.random.Generator | None:
    """The noise generator of a run of ``sc``: seeded with its sensors' seed, None without
    noise."""
    suite = sc.sensor_suite
    return np.random.default_rng(suite.seed) if suite.noise_active else None


def run_python(
    setup: Setup,
    integrator: str = DEFAULT_INTEGRATOR,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Run the closed loop in Python (the reference backend)."""
    if integrator not in INTEGRATORS:
        raise ParameterError(
            f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}, got {integrator!r}"
        )
    check_progress(progress)
    sc = setup.scenario
    check_run_size(sc, "python")
    plant = setup.plant
    dt, sub = sc.dt, sc.substeps
    n_steps = int(round(sc.duration / dt))
    ctrl = setup.make_controller()
    name = setup.controller_name
    limit = setup.nominal_hydraulics.valve_limit
    rng = sensor_rng(sc)
    chain = SensorChain(sc.sensor_suite)
    x = plant.initial_state(0.0)
    m, out = measure(plant, 0.0, x, rng, sc, chain)
    ctrl.initialise(m)
    names = PLANT_SIGNALS + signal_names(plant)[len(SIGNAL_NAMES) :]  # + F_f, x_v (§7)
    logs: dict[str, list] = {k: [] for k in names}
    ctrl_log = ControllerLog(name, names)
    status, message, error = "complete", "", None
    forget_last_signal()  # this run's interruption is named by what happens during it
    wall0 = _time.perf_counter()
    changes = list(setup.payload_legs)
    h = dt / sub
    rk45 = Rk45(DEFAULT_TOLERANCES, plant.error_scale_floor)  # docs/design.md §6
    n_eval = 0
    try:
        for k in range(n_steps + 1):
            t = k * dt
            while changes and t >= changes[0][0] - 1e-12:
                plant = plant.with_leg(changes.pop(0)[1])
            if k > 0:
                m, out = measure(plant, t, x, rng, sc, chain)
            u_cmd = check_command(ctrl.step(m), name, t)
            u = np.clip(u_cmd, -limit, limit)  # the valves saturate (L1 does so already)
            if k == 0 and plant.hydraulics.has_spool:
                # the spool starts at rest at the first command (docs/design.md §7)
                x[10:12] = u
                x[12:14] = 0.0
                out = out._replace(valve_position=x[10:12].copy())
            _log(logs, t, out, u)
            ctrl_log.append(controller_signals(ctrl, u_cmd), t)
            if k == n_steps:
                break
            if integrator == "rk45":
                x = rk45.period(
                    lambda tt, xx, u=u, plant=plant: plant.derivatives_unchecked(tt, xx, u),
                    t,
                    x,
                    dt,
                )
            elif integrator == "rk4":
                for j in range(sub):
                    x = plant.rk4_step(t + j * h, x, u, h)
                n_eval += 4 * sub
            else:
                from scipy.integrate import solve_ivp

                scale = np.array(
                    [1e-6] * 6 + [1.0] * 4 + [1e-3, 1e-3, 1.0, 1.0][: plant.state_size - 10]
                )
                sol = solve_ivp(
                    lambda tt, xx, u=u, plant=plant: plant.derivatives_unchecked(tt, xx, u),
                    (t, t + dt),
                    x,
                    method="Radau",
                    rtol=1e-10,
                    atol=1e-10 * scale * 1e3,
                )
                x = sol.y[:, -1]
                n_eval += int(sol.nfev)
            plant.check_state(t + dt, x, setup.pressure_margin)
            if progress is not None:
                progress(k + 1, n_steps)
    except SimulationError as exc:
        status, message, error = "diverged", str(exc), exc
    except (NonFiniteError, KinematicsError) as exc:
        # a non-finite signal or a pose out of reach inside the loop is a divergence too: keep
        # what was computed (the exception's class and message are kept as the cause)
        error = SimulationError(f"t = {t:.6f} s: {type(exc).__name__}: {exc}")
        error.__cause__ = exc
        status, message = "diverged", str(error)
    except KeyboardInterrupt:
        status, message = (
            "interrupted",
            f"interrupted by {interrupted_by()} at t = {len(logs['t']) * dt:.3f} s",
        )
    wall = _time.perf_counter() - wall0
    logs = {**logs, **ctrl_log.arrays(len(logs["t"]))}
    if integrator == "rk45":
        stats = {**rk45.stats.as_dict(), "tolerances": DEFAULT_TOLERANCES.as_dict()}
    else:
        stats = {"evaluations": n_eval}
    result = make_result(setup, logs, "python", status, message, wall, integrator, plant.leg, stats)
    if error is not None:
        error.result = result  # type: ignore[attr-defined]
        raise error
    return result


def controller_signals(ctrl: Controller, u_cmd: np.ndarray) -> dict:
    """What the loop logs of a controller after a step: its ``signals()``, with ``u_cmd``
    (the command before the valves saturate) added when the controller does not log it."""
    s = ctrl.signals()
    if not isinstance(s, Mapping) or "u_cmd" in s:
        return s  # (not a mapping: ControllerLog.append names the error)
    return {"u_cmd": u_cmd, **s}


def _log(logs: dict[str, list], t: float, out: object, u: np.ndarray) -> None:
    logs["t"].append(t)
    logs["x_h"].append(out.x_h)
    logs["x_e"].append(out.x_e)
    logs["F_hm"].append(out.force_xy)
    logs["tau_ez"].append(out.tau_ez)
    logs["q"].append(out.q)
    logs["dq"].append(out.dq)
    logs["P1"].append(out.p1)
    logs["P2"].append(out.p2)
    logs["F_L"].append(out.cylinder_force)
    logs["x_L"].append(out.piston_position)
    logs["u"].append(u.copy())
    if "F_f" in logs:
        logs["F_f"].append(out.friction_force)
    if "x_v" in logs:
        logs["x_v"].append(out.valve_position)


def make_result(
    setup: Setup,
    logs: dict,
    backend: str,
    status: str,
    message: str,
    wall: float,
    integrator: str,
    plant_leg: StanceLeg | None = None,
    stats: dict | None = None,
) -> SimulationResult:
    """The result of a run from its logs (one list per signal name, one entry per sample),
    for every backend; ``plant_leg`` is the plant leg the run ended with (its parameters are
    recorded, see :meth:`Setup.parameters`)."""
    # every signal cut to the samples all of them hold (Ctrl-C may stop the loop mid-log);
    # the loop's own signals first, in the order of SIGNAL_NAMES, then the controller's
    n = min(len(v) for v in logs.values())
    order = [k for k in SIGNAL_NAMES if k in logs] + [k for k in logs if k not in SIGNAL_NAMES]
    signals = {}
    for k in order:
        arr = np.asarray(logs[k][:n], dtype=float)
        if arr.ndim == 1 and n and k in SIGNAL_NAMES and k not in ("t", "tau_ez"):
            arr = arr.reshape(n, -1)
        signals[k] = arr
    if "theta_q" in signals and signals["theta_q"].size == 0:
        signals["theta_q"] = np.zeros((n, 0))
    sc = setup.scenario
    meta = {
        "status": status,
        "message": message,
        "wall_time": wall,
        "exodyn_version": exodyn.__version__,
        "integrator": integrator,
        "integrator_stats": {} if stats is None else stats,
        "valve_limit": setup.nominal_hydraulics.valve_limit,
    }
    return SimulationResult(
        signals=signals,
        scenario={**sc.definition, "name": sc.name, "duration": sc.duration, "source": sc.source},
        parameters=setup.parameters(plant_leg),
        controller=setup.controller_name,
        backend=backend,
        meta=meta,
    )
