"""The step loop: controller at t_s with zero-order hold, plant integrated over each period.

``simulate(...)`` builds the plant and the controller set from a scenario, runs it with the
chosen backend and returns a :class:`~sim.result.SimulationResult`. The Python backend below is
the reference. The plant integrator (:mod:`sim.integrator`): ``"rk45"`` (the default,
error-controlled Dormand-Prince 5(4) inside each period), ``"rk4"`` (fixed-step RK4, the
scenario's ``substeps`` per period) or ``"radau"`` (scipy's solve_ivp, Radau, tight tolerances,
to bound the discretisation error).

A run that leaves the physical range (NaN, a piston past its end stop, a pressure outside
[0, Ps + margin]) stops with a :class:`~exodyn.errors.SimulationError` naming the time and
the signal, attached to a result holding everything computed so far (``error.result``); Ctrl-C
gives a valid partial result with status ``interrupted``.
"""

from __future__ import annotations

import os
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import exodyn
from arc.base import Controller, Measurement, check_command, check_controller, controller_name
from arc.controller_set import ControllerSet, parse_controller_name
from arc.gains import ControllerGains, default_gains, gain_workspace
from exodyn.config import as_plain_dict
from exodyn.errors import KinematicsError, NonFiniteError, ParameterError, SimulationError
from exodyn.hydraulics import HydraulicParams, load_hydraulic_params
from exodyn.interface import InterfaceParams, load_interface_params
from exodyn.leg import StanceLeg, load_leg
from exodyn.plant import Plant

from .controller_log import ControllerLog
from .integrator import DEFAULT_INTEGRATOR, DEFAULT_TOLERANCES, INTEGRATORS, Rk45
from .result import SimulationResult
from .scenario import HYDRAULIC_OVERRIDES, MAX_DURATION, Scenario, load_scenario
from .sensors import SensorChain, SensorSuite, load_sensors, noise_width
from .shutdown import forget_last_signal, interrupted_by

__all__ = [
    "INTEGRATORS",
    "MAX_PLANT_STEPS",
    "SIGNAL_NAMES",
    "Setup",
    "available_memory",
    "build_setup",
    "check_run_size",
    "make_result",
    "measure",
    "run",
    "run_python",
    "sensor_rng",
    "PLANT_SIGNALS",
    "OPTIONAL_SIGNALS",
    "run_size_message",
    "signal_names",
    "simulate",
]

#: Plant integrators of :func:`run_python` (the native backend: rk4 only).

#: Most RK4 plant steps (control periods x substeps) one run may take: a scenario file's
#: longest duration (1e5 s) at the default sampling (t_s = 1 ms, 20 substeps). More is refused
#: before the run starts (hours of computing at best).
MAX_PLANT_STEPS: int = int(MAX_DURATION / 1e-3) * 20

#: Memory a run holds per logged sample, by backend, bytes: the 62 logged float64 values
#: (496 B) in the native loop's growing vectors (up to 3x while one grows), copied once to
#: NumPy, plus the 12 noise draws held twice (1680 B); the Python reference keeps one small
#: array per signal per sample until the end (about 3.7 kB measured, 4 kB taken).
LOG_BYTES_PER_SAMPLE: dict[str, int] = {"native": 8 * (62 * 3 + 12 * 2), "python": 4000}


def available_memory() -> int | None:
    """Memory available to a new run, bytes (Linux ``MemAvailable``), or None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def run_size_message(sc: Scenario, backend: str) -> str:
    """The size of a run of ``sc``: periods, RK4 steps, log memory (for error messages)."""
    n = int(round(sc.duration / sc.dt)) + 1
    per = LOG_BYTES_PER_SAMPLE.get(backend, LOG_BYTES_PER_SAMPLE["python"])
    return (
        f"duration {sc.duration:g} s at dt = {sc.dt:g} s is {n:.4g} logged samples, "
        f"{(n - 1) * sc.substeps:.4g} RK4 steps ({sc.substeps} substeps), and its log needs "
        f"about {_gb(n * per)} of memory ({per} B per sample, {backend} backend)"
    )


def check_run_size(sc: Scenario, backend: str) -> None:
    """Refuse, before it starts, a run whose plant step count exceeds :data:`MAX_PLANT_STEPS`
    or whose log would not fit in the available memory.

    Raises:
        ParameterError: Naming the estimate (periods, RK4 steps, memory) and the limit.
    """
    n = int(round(sc.duration / sc.dt)) + 1
    if (n - 1) * sc.substeps > MAX_PLANT_STEPS:
        raise ParameterError(
            f"run refused: {run_size_message(sc, backend)}; more than {MAX_PLANT_STEPS:.4g} "
            f"RK4 steps (a {MAX_DURATION:g} s run at dt = 1 ms, 20 substeps); shorten the "
            f"duration, raise dt or lower the substeps"
        )
    available = available_memory()
    need = n * LOG_BYTES_PER_SAMPLE.get(backend, LOG_BYTES_PER_SAMPLE["python"])
    if available is not None and need > available:
        raise ParameterError(
            f"run refused: {run_size_message(sc, backend)}, more than the {_gb(available)} "
            f"available; shorten the duration or raise dt"
        )


#: Signals the controller set reports (ControllerSet.signals()), logged as they are.
CONTROLLER_SIGNALS = (
    "u_cmd",
    "theta_F",
    "theta_q",
    "theta_u",
    "z1a",
    "z2",
    "z3",
    "z4",
    "x_m",
    "dx_m",
    "tau_actd",
    "F_Ld",
)
SIGNAL_NAMES = (
    "t",
    "x_h",
    "x_e",
    "F_hm",
    "tau_ez",
    "q",
    "dq",
    "P1",
    "P2",
    "F_L",
    "u",
    *CONTROLLER_SIGNALS,
    "x_L",
)
#: The signals the loop logs whatever the controller: the plant's outputs and the applied
#: command u (a controller's own signals are logged beside them under their names).
PLANT_SIGNALS = tuple(k for k in SIGNAL_NAMES if k not in CONTROLLER_SIGNALS)
#: Signals logged only when their effect is on (docs/design.md §7): the cylinder friction force
#: F_f (N, knee and hip) with friction, the spool position x_v (V) with spool dynamics.
OPTIONAL_SIGNALS = ("F_f", "x_v")


def signal_names(plant: Plant) -> tuple[str, ...]:
    """The signals a run of ``plant`` logs: :data:`SIGNAL_NAMES`, then ``F_f`` with friction
    and ``x_v`` with the spool modelled."""
    hp = plant.hydraulics
    extra = (("F_f",) if hp.has_friction else ()) + (("x_v",) if hp.has_spool else ())
    return SIGNAL_NAMES + extra


@dataclass(frozen=True)
class Setup:
    """Everything one run needs: the true plant(s), the controllers' nominal model, gains.

    Running a setup never changes it (nor its plant): the payload changes are a schedule that
    each run applies to its own current plant (:meth:`~exodyn.plant.Plant.with_leg`), so the
    same setup run twice, with either backend, gives the same result.

    ``controller`` is a controller-set name (``"farc-c2-l1"``, ...: a fresh
    :class:`~arc.ControllerSet` per run) or an :class:`arc.Controller` object of the user's
    own (run as given; its ``initialise`` starts each run)."""

    scenario: Scenario
    controller: str | Controller
    plant: Plant
    nominal_leg: StanceLeg
    nominal_hydraulics: HydraulicParams
    interface: InterfaceParams
    gains: ControllerGains
    payload_legs: tuple[tuple[float, StanceLeg], ...]
    pressure_margin: float = 1.0e6

    @property
    def controller_name(self) -> str:
        """The controller's name in results: the set's name or the object's
        (:func:`arc.base.controller_name`)."""
        if isinstance(self.controller, str):
            return self.controller
        return controller_name(self.controller)

    def make_controller(self) -> Controller:
        """The controller of one run: a fresh controller set for a name, else the object."""
        if isinstance(self.controller, str):
            return self.controller_set()
        return self.controller

    def controller_set(self) -> ControllerSet:
        """A fresh controller set for this setup (nominal model, gains, sampling time)."""
        if not isinstance(self.controller, str):
            raise ParameterError(
                f"this setup runs the controller object {self.controller_name}; "
                f"controller_set() builds a named controller set only"
            )
        return ControllerSet(
            self.controller,
            self.nominal_leg,
            self.nominal_hydraulics,
            self.interface,
            self.gains,
            self.scenario.dt,
        )

    def parameters(self, plant_leg: StanceLeg | None = None) -> dict:
        """The parameters a result records; ``plant_leg`` is the plant leg the run ended with
        (after its payload changes; default the setup's own)."""
        p = self.plant
        leg = p.leg if plant_leg is None else plant_leg
        return {
            "plant": {
                "leg": as_plain_dict(leg.params),
                "urdf": str(leg.urdf_path),
                "hydraulics": as_plain_dict(p.hydraulics),
                "interface": as_plain_dict(p.interface),
            },
            "nominal": {
                "leg": as_plain_dict(self.nominal_leg.params),
                "hydraulics": as_plain_dict(self.nominal_hydraulics),
                "interface": as_plain_dict(self.interface),
            },
            "gains": self.gains.as_dict(),
            "dt": self.scenario.dt,
            "substeps": self.scenario.substeps,
        }


def build_setup(
    scenario: Scenario | str = "set1",
    controller: str | Controller = "farc-c2-l1",
    interface: str | InterfaceParams = "paper",
    leg: StanceLeg | str | Path | None = None,
    hydraulics: HydraulicParams | str | None = None,
    gains: ControllerGains | None = None,
    sensors: SensorSuite | str | None = None,
) -> Setup:
    """Build the plant and the nominal model for a scenario (scenario differences applied to the
    plant only).

    ``controller``: a controller-set name or an :class:`arc.Controller` object (checked here:
    :class:`ParameterError` naming a missing method).
    ``leg``: a :class:`StanceLeg`, a URDF path or a packaged leg name (loaded with the packaged
    leg.toml), or None for the scenario's ``leg`` (the default leg if it names none).
    ``gains``: None for the rule of Eq. (34) over the scenario's own workspace
    (:func:`arc.gains.gain_workspace`; the paper's box, hence the packaged gains, for a
    scenario inside it), with the design inputs of the scenario's gains file (its ``gains``
    key) or the packaged one.
    ``hydraulics``: the true plant's hydraulic parameters, a :class:`HydraulicParams`, a preset
    name (``"ideal"``, the default, or ``"realistic"``) or a TOML file (see
    :func:`exodyn.load_hydraulic_params`). The controllers' nominal model keeps the same
    cylinders and valve with every effect of docs/design.md §7 off (Eq. 12-13); the scenario's
    ``[plant]`` hydraulic keys change the true plant only.
    ``sensors``: a :class:`~sim.sensors.SensorSuite`, a preset name (``ideal``, ``realistic``)
    or a sensor file; it replaces the scenario's ``[noise]`` and ``[sensors]`` (None: keep
    them)."""
    sc = _scenario(scenario)
    if sensors is not None:
        sc = sc.with_sensors(load_sensors(sensors))
    if leg is None:
        leg = sc.leg
    nominal_leg = leg if isinstance(leg, StanceLeg) else load_leg(leg)
    if hydraulics is None or isinstance(hydraulics, str):
        true_h = load_hydraulic_params(hydraulics)
    else:
        true_h = hydraulics
    nominal_h = true_h.ideal()
    itf = load_interface_params(interface) if isinstance(interface, str) else interface
    plant_itf = itf.with_damping(sc.interface_damping)
    ov = sc.plant_overrides
    plant_leg = nominal_leg
    leg_changes = {k: ov[k] for k in ("added_payload_mass", "damping") if k in ov}
    if leg_changes:
        plant_leg = nominal_leg.with_params(**leg_changes)
    plant_h = true_h
    hyd_changes = {k: v for k, v in ov.items() if k in HYDRAULIC_OVERRIDES}
    if hyd_changes:
        from dataclasses import replace

        try:
            plant_h = replace(true_h, **hyd_changes)
        except ParameterError as exc:
            raise ParameterError(f"{sc.source}: [plant]: {exc}") from exc
    plant = Plant(plant_leg, plant_h, plant_itf, sc.human, sc.posture)
    payload_legs = tuple(
        (ch.time, plant_leg.with_params(added_payload_mass=ch.added_payload_mass))
        for ch in sc.payload_changes
    )
    g = (
        gains
        if gains is not None
        else default_gains(nominal_leg, itf, gain_workspace(sc), design_path=sc.gains)
    )
    if isinstance(controller, str):
        parse_controller_name(controller)
    else:
        check_controller(controller)
    return Setup(sc, controller, plant, nominal_leg, nominal_h, itf, g, payload_legs)


def _scenario(scenario: object) -> Scenario:
    """A :class:`Scenario`, loaded when given as a name or a file path."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | os.PathLike):
        return load_scenario(os.fspath(scenario))
    raise ParameterError(
        f"scenario must be a Scenario, a packaged scenario name or a file path, got "
        f"{type(scenario).__name__} {scenario!r}"
    )


def _check_progress(progress: object) -> None:
    if progress is not None and not callable(progress):
        raise ParameterError(
            f"progress must be None or a callable progress(k, n), got "
            f"{type(progress).__name__} {progress!r}"
        )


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
    :mod:`sim.sensors`): bias, noise (with ``rng``: one draw of
    :func:`~sim.sensors.noise_width` standard normals per sample, [F (2), q (3), dq (3),
    P1 (2), P2 (2)] and tau_ez last when it has noise), quantisation, then the delay lines of
    ``sensors``, the run's :class:`~sim.sensors.SensorChain` fed every sample in order (None:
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
    _check_progress(progress)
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


def simulate(
    scenario: Scenario | str | os.PathLike[str] = "set1",
    controller: str | Controller = "farc-c2-l1",
    interface: str | InterfaceParams = "paper",
    duration: float | None = None,
    backend: str | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
    progress: Callable[[int, int], None] | None = None,
    hydraulics: HydraulicParams | str | None = None,
    **setup_kwargs: object,
) -> SimulationResult:
    """Run one scenario with one controller and return the result.

    ``controller``: a controller-set name or an :class:`arc.Controller` object of the user's
    own (docs/extending.md); with ``backend="native"`` an object runs on the compiled plant,
    called once per control period.

    ``scenario``: a :class:`Scenario`, a packaged name (``set1``..``set4``) or a TOML file path
    (str or :class:`os.PathLike`). ``duration``: s, in (0, 1e5], a whole number of control
    periods (default: the scenario's). ``backend``: ``"python"`` (the reference), ``"native"``
    (the compiled loop, same result), another registered name (:mod:`sim.backends`) or None
    for :func:`sim.backends.default_backend` (native when it is built). ``integrator``: one of
    :data:`INTEGRATORS` (native: rk45 or rk4). ``progress``: None or a callable ``progress(k, n)``.
    ``hydraulics``: the true plant's hydraulics, a preset (``"ideal"``, the default, or
    ``"realistic"``), a TOML file or a :class:`~exodyn.hydraulics.HydraulicParams`
    (docs/design.md §7; the controllers keep the ideal model). ``setup_kwargs`` go to
    :func:`build_setup` (``leg``, ``gains``). A run too large to finish or to fit in memory is
    refused before it starts (:func:`check_run_size`)."""
    from .backends import default_backend

    _check_progress(progress)
    sc = _scenario(scenario)
    if backend is None:
        backend = default_backend()
    if duration is not None:
        sc = sc.with_duration(duration)
    check_run_size(sc, backend)
    setup = build_setup(
        sc,
        controller,
        interface,
        hydraulics=hydraulics,
        **setup_kwargs,  # type: ignore[arg-type]
    )
    return run(setup, backend=backend, integrator=integrator, progress=progress)


def run(
    setup: Setup,
    backend: str | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Run a built setup with the backend ``backend`` (a name registered in
    :mod:`sim.backends`, None for the default). The setup is not changed: running it again
    gives the same result."""
    from .backends import default_backend, run_backend

    name = default_backend() if backend is None else backend
    return run_backend(name, setup, progress=progress, integrator=integrator)
