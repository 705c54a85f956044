"""The walking plant's compiled twin: ``exodyn._native.WalkingPlant`` (native/walking_plant.hpp)
described from a Python :class:`~exodyn.walking.plant.WalkingPlant`, and a stepper with the
interface of :class:`~exodyn.walking.events.HybridStepper` that advances it
(docs/design.md §10.1, docs/architecture.md "The native contract of a family").

The compiled plant repeats the reference's operations in the same order: the state rate of
:meth:`WalkingPlant.evaluate` (M a + h = tau + J_c^T lambda solved as one KKT system with the
mode's rows J_c a = gamma, the straps, the four cylinders) and the hybrid stepper (``substeps``
RK4 steps per period, touch-downs, lift-offs, pulls and slips located by bisection to 1e-13 s,
plastic impacts). Only the parametric gait (:class:`exodyn.gait.parametric.Gait`) is compiled.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import (
    BackendUnavailableError,
    KinematicsError,
    ModelError,
    NonFiniteError,
    SimulationError,
)
from ..gait.parametric import Gait
from ..native_config import cylinder_config, float_array, hydraulics_config, load_native
from .events import TOUCHDOWN_CLEARANCE, ContactError
from .plant import FEET, WalkingMeasurement, WalkingPlant

__all__ = [
    "GAIT_KEYS",
    "CompiledMeasurementPlant",
    "NativeStepper",
    "model_config",
    "native_config",
    "native_plant",
    "native_walk_pd",
    "native_walking_arc",
]

#: The gait parameters the compiled gait reads (:class:`exodyn.gait.parametric.GaitParams`).
GAIT_KEYS = (
    "stride_period",
    "duty_factor",
    "step_length",
    "clearance",
    "hip_height",
    "back_oscillation",
    "back_angle",
    "back_angle_amplitude",
    "back_length",
    "ankle_height",
)
_PAYLOAD_FRAME = "payload_mount"


def model_config(model: Any) -> dict:
    """The rigid-body model as the extension rebuilds it: the URDF path, the payload point mass
    (kg, the mass of the ``payload_mount`` frame; None without one), gravity (m/s^2) and the
    joint damping (N m s/rad) of a :class:`~exodyn.walking.model.WalkingModel`."""
    pmodel = model.model
    payload = None
    if pmodel.existFrame(_PAYLOAD_FRAME):
        payload = float(pmodel.frames[pmodel.getFrameId(_PAYLOAD_FRAME)].inertia.mass)
    return {
        "urdf": str(model.urdf_path),
        "payload_mass": payload,
        "gravity": float(-pmodel.gravity.linear[1]),
        "damping": float_array(model.damping),
    }


def native_config(plant: WalkingPlant, dt: float, substeps: int) -> dict:
    """The config dict of ``exodyn._native.WalkingPlant`` for ``plant`` with control period
    ``dt`` (s) and ``substeps`` RK4 steps per period: the URDF path, the payload point mass
    (kg, the mass the model's ``payload_mount`` frame carries), gravity (m/s^2), joint damping
    (N m s/rad), hydraulics and the four cylinders (:func:`exodyn.native_config.
    hydraulics_config`, :func:`~exodyn.native_config.cylinder_config`), the straps' stiffness K
    (N/m) and damping D (N s/m), the gait's parameters, the Baumgarte rate (1/s), mu and the
    touch-down clearance (m). A gait other than the parametric one raises
    :class:`BackendUnavailableError`."""
    if type(plant.gait) is not Gait:
        raise BackendUnavailableError(
            f"the native walking plant compiles only the parametric gait "
            f"(exodyn.gait.parametric.Gait), got {type(plant.gait).__name__}; use "
            "backend='python'"
        )
    gp = plant.gait.params
    return {
        **model_config(plant.model),
        "hydraulics": hydraulics_config(plant.hydraulics),
        "cylinders": [cylinder_config(c) for c in plant.actuators.cylinders],
        "back_stiffness": float_array(plant.back_interface.stiffness),
        "back_damping": float_array(plant.back_interface.damping),
        "foot_stiffness": float_array(plant.foot_interface.stiffness),
        "foot_damping": float_array(plant.foot_interface.damping),
        "gait": {k: float(getattr(gp, k)) for k in GAIT_KEYS},
        "baumgarte": float(plant.baumgarte),
        "friction_limit": float(plant.friction_limit),
        "clearance": float(TOUCHDOWN_CLEARANCE),
        "dt": float(dt),
        "substeps": int(substeps),
    }


def native_plant(plant: WalkingPlant, dt: float, substeps: int) -> Any:
    """The compiled ``exodyn._native.WalkingPlant`` of ``plant`` (:func:`native_config`)."""
    native = load_native()
    if not hasattr(native, "WalkingPlant"):
        raise BackendUnavailableError(
            "exodyn._native was built from older sources without WalkingPlant; rebuild it "
            "(docs/native_build.md)"
        )
    return native.WalkingPlant(native_config(plant, dt, substeps))


def _compiled_controller(name: str, config: dict) -> Any:
    """``exodyn._native.<name>(config)``, or BackendUnavailableError from an older build."""
    native = load_native()
    if not hasattr(native, name):
        raise BackendUnavailableError(
            f"exodyn._native was built from older sources without {name}; rebuild it "
            "(docs/native_build.md)"
        )
    return getattr(native, name)(config)


def native_walk_pd(config: dict) -> Any:
    """The compiled walk-pd ``exodyn._native.WalkPD`` of ``config``
    (:meth:`arc.walk_pd.WalkPD.native_config`): native/walk_pd.hpp, stepped with its plant
    by :meth:`NativeStepper.cycle`."""
    return _compiled_controller("WalkPD", config)


def native_walking_arc(config: dict) -> Any:
    """The compiled walking set ``exodyn._native.WalkingARC`` of ``config``
    (:meth:`arc.walking.WalkingARC.native_config`: walk-farc-c1, walk-farc-c2, walk-fsmc-c3;
    native/walking_arc.hpp), stepped with its plant by :meth:`NativeStepper.cycle`."""
    return _compiled_controller("WalkingARC", config)


def _translated(exc: RuntimeError) -> Exception:
    """The exodyn error of a compiled plant's RuntimeError ("contact:<status>:<message>",
    "simulation:<message>", "model:<message>", "kinematics:<message>" or
    "nonfinite:<message>"), else the error itself."""
    text = str(exc)
    if text.startswith("contact:"):
        _, status, message = text.split(":", 2)
        return ContactError(message, status)
    if text.startswith("simulation:"):
        return SimulationError(text[len("simulation:") :])
    for prefix, cls in (
        ("model:", ModelError),
        ("kinematics:", KinematicsError),
        ("nonfinite:", NonFiniteError),
    ):
        if text.startswith(prefix):
            return cls(text[len(prefix) :])
    return exc


class NativeStepper:
    """:class:`~exodyn.walking.events.HybridStepper`'s interface on the compiled plant:
    ``period(t, x, u)`` advances one control period of ``dt`` (s) with ``substeps`` RK4 steps,
    :attr:`events` (dicts time, kind, foot, impact_loss, landing_error?, flag?) and
    :attr:`flag` ((status, message) of the first pull, or None). A plant with a payload
    schedule (``plant_at(t)``) gets one compiled plant per distinct plant; the events of all
    are concatenated in time order."""

    def __init__(self, plant: WalkingPlant, dt: float, substeps: int) -> None:
        self.base = plant
        self.plant = plant
        self.dt = float(dt)
        self.last_time = 0.0  # the t of the last cycle begun by cycles()
        self.substeps = int(substeps)
        self.events: list[dict[str, Any]] = []
        self.flag: tuple[str, str] | None = None
        self._compiled: dict[int, tuple[WalkingPlant, Any]] = {}
        self.compiled(plant)  # fail early when the extension lacks the walking plant

    def compiled(self, plant: WalkingPlant) -> Any:
        """The compiled twin of ``plant`` (built once per distinct plant)."""
        entry = self._compiled.get(id(plant))
        if entry is None:
            entry = (plant, native_plant(plant, self.dt, self.substeps))
            self._compiled[id(plant)] = entry
        return entry[1]

    @property
    def evaluations(self) -> int:
        """Derivative evaluations of every compiled plant so far."""
        return sum(int(c.evaluations) for _, c in self._compiled.values())

    def cycle_times(self) -> dict[str, float]:
        """The wall time (s) of each part of the :meth:`cycle` calls so far, timed in C++ and
        summed over the compiled plants: ``measurement`` (one plant evaluation),
        ``controller`` (the compiled controller's step and the saturation), ``log``, ``period``
        (the RK4 steps and the contact events), ``check`` (the compiled state check); with
        ``cycles`` and ``period_evaluations`` (the derivative evaluations inside the
        periods)."""
        out: dict[str, float] = {}
        for _, c in self._compiled.values():
            for key, value in c.cycle_times().items():
                out[key] = out.get(key, 0) + value
        return out

    def period(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state one control period after (t, x) with u held (zero-order hold)."""
        at = getattr(self.base, "plant_at", None)
        self.plant = self.base if at is None else at(t)
        c = self.compiled(self.plant)
        try:
            out = c.period(float(t), float_array(x), float_array(u))
        except RuntimeError as exc:
            self._collect(c)
            raise _translated(exc) from None
        self._collect(c)
        return out

    def cycle(
        self,
        t: float,
        x: np.ndarray,
        controller: Any,
        first: bool,
        advance: bool,
        pressure_margin: float = 1.0e6,
    ) -> np.ndarray:
        """One control period with a compiled walking ``controller`` (walk-pd,
        :func:`native_walk_pd`, or a walking set, :func:`native_walking_arc`) on the compiled
        plant of t: the measurement at (t, x), the
        controller's step (initialised first when ``first``), the saturated command and the
        sample logged into the controller's log, then (``advance``) the period; the state at
        t + dt (x without ``advance``), checked by the Python plant's ``check_state(t + dt,
        x, pressure_margin)`` unless the compiled plant finds it clearly within its ranges."""
        at = getattr(self.base, "plant_at", None)
        self.plant = self.base if at is None else at(t)
        c = self.compiled(self.plant)
        try:
            out = c.cycle(
                float(t),
                float_array(x),
                controller,
                bool(first),
                bool(advance),
                float(pressure_margin),
            )
        except RuntimeError as exc:
            self._collect(c)
            raise _translated(exc) from None
        self._collect(c)
        if advance and not c.state_ok:
            self.plant.check_state(t + self.dt, out, pressure_margin)
        return out

    def cycles(
        self,
        k0: int,
        x: np.ndarray,
        controller: Any,
        first: bool,
        n: int,
        pressure_margin: float = 1.0e6,
    ) -> tuple[np.ndarray, int]:
        """Up to ``n`` advancing :meth:`cycle` calls from the period ``k0`` (t = k dt) in one
        call of the compiled plant, which stops early after a cycle with a contact event, a
        flag or a state not clearly within the check's ranges (then checked here, as
        :meth:`cycle` does): (the state, the cycles done). A chunk ends before a payload
        change (``payload_times``: the plant of each period is ``plant_at(t)``'s, as in
        :meth:`cycle`); ``last_time`` is the t of the last cycle begun."""
        t0 = k0 * self.dt
        at = getattr(self.base, "plant_at", None)
        self.plant = self.base if at is None else at(t0)
        for tc in getattr(self.base, "payload_times", ()):  # a chunk keeps one plant
            if tc - 1e-12 > t0:
                k = max(k0 + 1, math.ceil((tc - 1e-12) / self.dt) - 1)
                while k * self.dt < tc - 1e-12:  # the first period of the new plant
                    k += 1
                n = min(n, k - k0)
        c = self.compiled(self.plant)
        try:
            out, done = c.cycles(
                int(k0),
                float(self.dt),
                float_array(x),
                controller,
                bool(first),
                int(n),
                float(pressure_margin),
            )
        except RuntimeError as exc:
            self.last_time = float(c.last_cycle_time)
            self._collect(c)
            raise _translated(exc) from None
        self.last_time = float(c.last_cycle_time)
        self._collect(c)
        if not c.state_ok:
            self.plant.check_state(self.last_time + self.dt, out, pressure_margin)
        return out, int(done)

    def _collect(self, c: Any) -> None:
        events = c.events()
        if events:
            self.events.extend(events)
            flag = c.flag()
            if flag is not None and self.flag is None:
                self.flag = (str(flag[0]), str(flag[1]))
            c.reset()


class CompiledMeasurementPlant:
    """A :class:`WalkingPlant` whose :meth:`measure` and :meth:`log_sample` come from its
    compiled twin (``exodyn._native.WalkingPlant.sample``, one evaluation per sample, reused
    by the log of the same (t, x)); everything else is the Python plant's. For a controller of
    the user's own stepped in Python on the compiled plant (sim.backends.native_family)."""

    def __init__(self, plant: WalkingPlant, stepper: NativeStepper) -> None:
        self._plant = plant
        self._stepper = stepper
        self._views: dict[int, CompiledMeasurementPlant] = {}
        self._last: tuple[float, np.ndarray, dict] | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._plant, name)

    def plant_at(self, t: float) -> CompiledMeasurementPlant:
        """The view of the Python plant's ``plant_at(t)`` (one per distinct plant)."""
        plant = self._plant.plant_at(t)
        if plant is self._plant:
            return self
        view = self._views.get(id(plant))
        if view is None:
            view = self._views[id(plant)] = CompiledMeasurementPlant(plant, self._stepper)
        return view

    def _sample(self, t: float, x: np.ndarray) -> dict:
        last = self._last
        if last is not None and last[0] == t and np.array_equal(last[1], x):
            return last[2]
        c = self._stepper.compiled(self._plant)
        s = c.sample(float(t), float_array(x), np.zeros(4))
        self._last = (t, np.array(x), s)
        return s

    def measure(self, t: float, x: np.ndarray) -> WalkingMeasurement:
        """:meth:`WalkingPlant.measure` from the compiled plant."""
        s = self._sample(t, x)
        return WalkingMeasurement(
            float(t),
            np.array(x[0:9]),
            np.array(x[9:18]),
            np.array(x[18:22]),
            np.array(x[22:26]),
            s["F_back"],
            {f: s[f"F_foot_{f}"] for f in FEET},
            s["foot_force"],
            s["tau_wearer"],
        )

    def log_sample(self, t: float, x: np.ndarray, u: np.ndarray) -> dict[str, Any]:
        """:meth:`WalkingPlant.log_sample` from the compiled plant (the forces do not depend on
        u: the command moves the pressures' rates only)."""
        s = dict(self._sample(t, x))
        s.pop("foot_force")
        s["t"] = t
        s["u"] = np.array(u, dtype=float)
        if not self._plant.spool:
            s["x_v"] = np.array(u, dtype=float)
        return s
