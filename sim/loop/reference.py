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
from typing import Any

import numpy as np

import exodyn
from arc.base import Controller, Measurement, check_command, initialise_controller
from exodyn.errors import (
    ExodynError,
    KinematicsError,
    NonFiniteError,
    ParameterError,
    SimulationError,
)
from exodyn.leg import StanceLeg
from exodyn.plant import Plant
from sim.loop.controller_log import ControllerLog
from sim.loop.integrator import DEFAULT_INTEGRATOR, DEFAULT_TOLERANCES, INTEGRATORS, Rk45
from sim.model.scenario import Scenario
from sim.model.sensors import SensorChain, noise_width
from sim.model.setup import Setup, check_progress, check_run_size
from sim.results.result import SimulationResult
from sim.runtime.shutdown import forget_last_signal, interrupted_by

__all__ = ["controller_signals", "make_result", "measure", "run_loop", "run_python", "sensor_rng"]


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


class _StanceLoop:
    """What the loop does specially for the stance leg: its sensors, payload changes, the
    spool started at the first command, and the plant outputs it logs (docs/design.md §7-8)."""

    def __init__(self, setup: Setup, names: tuple[str, ...]) -> None:
        self.setup = setup
        self.sc = setup.scenario
        self.plant = setup.plant
        self.rng = sensor_rng(self.sc)
        self.chain = SensorChain(self.sc.sensor_suite)
        self.changes = list(setup.payload_legs)
        self.names = names

    def initial(self) -> tuple[np.ndarray, Measurement, object]:
        x = self.plant.initial_state(0.0)
        m, out = measure(self.plant, 0.0, x, self.rng, self.sc, self.chain)
        return x, m, out

    def begin(self, t: float) -> None:
        while self.changes and t >= self.changes[0][0] - 1e-12:
            self.plant = self.plant.with_leg(self.changes.pop(0)[1])

    def measure(self, t: float, x: np.ndarray) -> tuple[Measurement, object]:
        return measure(self.plant, t, x, self.rng, self.sc, self.chain)

    def first_command(self, x: np.ndarray, u: np.ndarray, out: object) -> object:
        if self.plant.hydraulics.has_spool:
            # the spool starts at rest at the first command (docs/design.md §7)
            x[10:12] = u
            x[12:14] = 0.0
            out = out._replace(valve_position=x[10:12].copy())  # type: ignore[attr-defined]
        return out

    def sample(self, t: float, out: object, u: np.ndarray) -> dict[str, object]:
        """The logged values of one sample, by schema name (docs/design.md §8)."""
        values = {
            "t": t,
            "x_h": out.x_h,
            "x_e": out.x_e,
            "F_hm": out.force_xy,
            "tau_ez": out.tau_ez,
            "q": out.q,
            "dq": out.dq,
            "P1": out.p1,
            "P2": out.p2,
            "F_L": out.cylinder_force,
            "x_L": out.piston_position,
            "u": u.copy(),
            "F_f": out.friction_force,
            "x_v": out.valve_position,
        }  # type: ignore[attr-defined]
        return {k: values[k] for k in self.names}

    def stepper(self, dt: float, substeps: int) -> None:
        return None

    def radau_scale(self) -> np.ndarray:
        return np.array(
            [1e-6] * 6 + [1.0] * 4 + [1e-3, 1e-3, 1.0, 1.0][: self.plant.state_size - 10]
        )

    @property
    def leg(self) -> StanceLeg:
        return self.plant.leg


class _FamilyLoop:
    """The loop's view of a family's plant (docs/architecture.md): its initial state, its
    measurement, the samples it logs by schema name. A family with sensors
    (``setup.sensor_chain()``, e.g. the walking family's
    :class:`~sim.model.sensors.WalkingSensorChain`) measures through them: per sample one
    ``rng.standard_normal(chain.width)`` draw of the generator seeded with the sensors' seed
    (docs/design.md §8), then the chain; else exactly."""

    def __init__(self, setup: object, names: tuple[str, ...]) -> None:
        self.base = setup.plant  # type: ignore[attr-defined]
        self.plant = self.base
        self.names = names
        make = getattr(setup, "sensor_chain", None)
        self.chain = make() if make is not None else None
        self.rng = None
        if self.chain is not None and self.chain.width:
            self.rng = np.random.default_rng(self.chain.suite.seed)

    def _sensed(self, m: object) -> object:
        if self.chain is None:
            return m
        w = self.rng.standard_normal(self.chain.width) if self.rng is not None else None
        return self.chain.apply(m, w)

    def initial(self) -> tuple[np.ndarray, object, np.ndarray]:
        x = self.plant.initial_state(0.0)
        return x, self._sensed(self.plant.measure(0.0, x)), x

    def begin(self, t: float) -> None:
        # a plant with a schedule (e.g. a payload change) gives the plant of each period
        at = getattr(self.base, "plant_at", None)
        if at is not None:
            self.plant = at(t)

    def measure(self, t: float, x: np.ndarray) -> tuple[object, np.ndarray]:
        return self._sensed(self.plant.measure(t, x)), x

    def first_command(self, x: np.ndarray, u: np.ndarray, out: object) -> object:
        return out

    def sample(self, t: float, out: np.ndarray, u: np.ndarray) -> dict[str, object]:
        values = self.plant.log_sample(t, out, u)
        return {k: values[k] for k in self.names}

    def stepper(self, dt: float, substeps: int) -> object | None:
        """The run's own integrator of a hybrid plant (``plant.stepper(dt, substeps)``:
        ``period(t, x, u)`` and ``events``), None for a plant integrated by the loop."""
        make = getattr(self.plant, "stepper", None)
        return None if make is None else make(dt, substeps)

    def radau_scale(self) -> np.ndarray:
        return np.ones(self.plant.state_size)

    leg = None


def run_python(
    setup: Setup,
    integrator: str = DEFAULT_INTEGRATOR,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Run the closed loop in Python (the reference backend), for the setup's plant family:
    the signals logged are the family's schema (:mod:`exodyn.family`), those with a condition
    when it holds, and the controller's own."""
    return run_loop(setup, integrator, progress)


def run_loop(
    setup: Setup,
    integrator: str = DEFAULT_INTEGRATOR,
    progress: Callable[[int, int], None] | None = None,
    *,
    period: Callable[[float, np.ndarray, np.ndarray], np.ndarray] | None = None,
    backend: str = "python",
    stepper: Any = None,
) -> SimulationResult:
    """The step loop of :func:`run_python`; with ``period(t, x, u) -> x(t + dt)`` (e.g. a
    compiled plant's one control period with ``integrator``, docs/architecture.md) the plant
    is advanced by it instead of the Python integrators, and the result is ``backend``'s;
    the measurement, logging, state checks and errors are the reference loop's. A hybrid
    plant (``plant.stepper(dt, substeps)``, docs/architecture.md) is advanced by its stepper
    (``period(t, x, u)``, ``events``, ``flag``): the plant's own, or ``stepper`` (e.g. its
    compiled twin)."""
    if integrator not in INTEGRATORS:
        raise ParameterError(
            f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}, got {integrator!r}"
        )
    check_progress(progress)
    sc = setup.scenario
    check_run_size(sc, "python")
    family = setup.family
    names = family.logged(setup.plant)
    loop = _StanceLoop(setup, names) if isinstance(setup, Setup) else _FamilyLoop(setup, names)
    dt, sub = sc.dt, sc.substeps
    n_steps = int(round(sc.duration / dt))
    ctrl = setup.make_controller()
    name = setup.controller_name
    limit = setup.nominal_hydraulics.valve_limit
    size = family.command_size
    x, m, out = loop.initial()
    initialise_controller(ctrl, m, dt)
    logs: dict[str, list] = {k: [] for k in names}
    ctrl_log = ControllerLog(name, names)
    status, message, error = "complete", "", None
    forget_last_signal()  # this run's interruption is named by what happens during it
    wall0 = _time.perf_counter()
    h = dt / sub
    rk45 = Rk45(DEFAULT_TOLERANCES, loop.plant.error_scale_floor)  # docs/design.md §6
    if stepper is None:
        stepper = loop.stepper(dt, sub)
    if stepper is not None and period is None:
        # a hybrid plant (contacts and events, docs/architecture.md) integrates its own
        # periods: RK4 with the scenario's substeps and the events located inside each step
        period, integrator = stepper.period, "rk4"
    n_eval = 0
    t = 0.0
    try:
        for k in range(n_steps + 1):
            t = k * dt
            loop.begin(t)
            plant = loop.plant
            if k > 0:
                m, out = loop.measure(t, x)
            command = _controller_call(ctrl.step, (m,), name, "step", t)
            u_cmd = check_command(command, name, t, size)
            u = np.clip(u_cmd, -limit, limit)  # the valves saturate (L1 does so already)
            if k == 0:
                out = loop.first_command(x, u, out)
            for key, value in loop.sample(t, out, u).items():
                logs[key].append(value)
            s = _controller_call(controller_signals, (ctrl, u_cmd), name, "signals", t)
            ctrl_log.append(s, t)
            if k == n_steps:
                break
            if period is not None:
                x = np.array(period(t, x, u), dtype=float)
            elif integrator == "rk45":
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

                scale = loop.radau_scale()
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
        # a plant may name another status for its stop (e.g. a contact's "pull" or "slip")
        status, message, error = getattr(exc, "status", "diverged"), str(exc), exc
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
    flag = getattr(stepper, "flag", None)
    if status == "complete" and flag is not None:
        status, message = flag  # a hybrid plant's flagged event (e.g. a contact's "pull")
    logs = {**logs, **ctrl_log.arrays(len(logs["t"]))}
    if stepper is not None:
        stats = {"substeps": sub}
    elif period is not None:
        stats = {}
    elif integrator == "rk45":
        stats = {**rk45.stats.as_dict(), "tolerances": DEFAULT_TOLERANCES.as_dict()}
    else:
        stats = {"evaluations": n_eval}
    if not logs["t"]:
        # nothing was logged (the first command failed): no result to attach
        if error is not None:
            error.result = None  # type: ignore[attr-defined]
            raise error
        raise KeyboardInterrupt  # pragma: no cover - interrupted before the first sample
    extra = {}
    if stepper is not None:
        extra["events"] = [
            e.as_dict() if hasattr(e, "as_dict") else dict(e) for e in stepper.events
        ]
    result = make_result(
        setup, logs, backend, status, message, wall, integrator, loop.leg, stats, extra
    )
    if error is not None:
        error.result = result  # type: ignore[attr-defined]
        raise error
    return result


def _controller_call(fn: Callable[..., Any], args: tuple, name: str, what: str, t: float) -> Any:
    """``fn(*args)``: an exception of the controller's own (not an exodyn error, nor Ctrl-C)
    is the run's divergence at t, as the plant's are, with the partial result kept."""
    try:
        return fn(*args)
    except (ExodynError, KeyboardInterrupt):
        raise
    except Exception as exc:
        where = name if what == "step" else f"{name}.{what}()"  # as the native loop's message
        error = SimulationError(
            f"t = {t:.6f} s: controller {where} raised {type(exc).__name__}: {exc}"
        )
        raise error from exc


def controller_signals(ctrl: Controller, u_cmd: np.ndarray) -> dict:
    """What the loop logs of a controller after a step: its ``signals()``, with ``u_cmd``
    (the command before the valves saturate) added when the controller does not log it."""
    s = ctrl.signals()
    if not isinstance(s, Mapping) or "u_cmd" in s:
        return s  # (not a mapping: ControllerLog.append names the error)
    return {"u_cmd": u_cmd, **s}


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
    extra_meta: Mapping[str, Any] | None = None,
) -> SimulationResult:
    """The result of a run from its logs (one list per signal name, one entry per sample),
    for every backend; ``plant_leg`` is the plant leg the run ended with (its parameters are
    recorded, see :meth:`Setup.parameters`); ``extra_meta``: further entries of the result's
    ``meta`` (a hybrid plant's ``events``)."""
    # every signal cut to the samples all of them hold (Ctrl-C may stop the loop mid-log);
    # the schema's signals logged in every run first, in its order, then the others
    # (conditional and the controller's own) in the order logged; a schema signal with
    # non-scalar samples is stored as (N, k) even when logged as scalars
    family = setup.family
    always = [s.name for s in family.schema if not s.condition]
    n = min(len(v) for v in logs.values())
    order = [k for k in always if k in logs] + [k for k in logs if k not in always]
    signals = {}
    for k in order:
        arr = np.asarray(logs[k][:n], dtype=float)
        spec = family.signal(k) if k in always else None
        if spec is not None and spec.shape != () and n:
            if arr.ndim == 1:
                arr = arr.reshape(n, -1)
            elif arr.size == 0 and spec.shape is None:
                arr = np.zeros((n, 0))
        signals[k] = arr
    sc = setup.scenario
    meta = {
        "status": status,
        "message": message,
        "wall_time": wall,
        "exodyn_version": exodyn.__version__,
        "integrator": integrator,
        "integrator_stats": {} if stats is None else stats,
        "valve_limit": setup.nominal_hydraulics.valve_limit,
        **(extra_meta or {}),
    }
    return SimulationResult(
        signals=signals,
        scenario={**sc.definition, "name": sc.name, "duration": sc.duration, "source": sc.source},
        parameters=setup.parameters(plant_leg),
        controller=setup.controller_name,
        backend=backend,
        meta=meta,
    )
