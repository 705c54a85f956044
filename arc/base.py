"""Common interface of the discrete-time controllers (sampling time t_s, zero-order hold).

Every controller is initialised from a first measurement and then stepped once per sample from
a measurement to a command; internal signals (estimates, errors) are exposed for logging.
:class:`Controller` is that interface as a protocol: :class:`arc.ControllerSet` is one
implementation, :func:`arc.native_controller` another, and a controller of the user's own is a
third (docs/extending.md).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from exodyn.errors import NonFiniteError, ParameterError, ShapeError

__all__ = [
    "ARM_SIGNS",
    "CONTROLLER_METHODS",
    "Controller",
    "Measurement",
    "check_command",
    "check_controller",
    "check_measurement",
    "controller_name",
    "initialise_controller",
    "takes_sampling_time",
]

#: The methods of the :class:`Controller` protocol.
CONTROLLER_METHODS = ("initialise", "step", "signals")

#: Sign of the moment arm dl/dq of the [knee, hip] cylinder of the packaged legs (Eq. 1;
#: :meth:`exodyn.hydraulics.Cylinder.moment_arm`): a positive valve voltage extends the piston,
#: which turns the knee towards negative and the hip towards positive joint angles. A joint
#: controller of the valves applies u_i = s_i (...) with s_i of this sign (docs/extending.md).
ARM_SIGNS: tuple[float, float] = (-1.0, 1.0)


class Measurement(NamedTuple):
    """What the sensors give the controller at one sample (docs/design.md §5), SI units.

    force_xy: F_hm,xy from the back F/T sensor (N); tau_ez: wearer torque (N m);
    q, dq: joint encoders (rad, rad/s); p1, p2: chamber pressures [knee, hip] (Pa).
    """

    t: float
    force_xy: np.ndarray
    tau_ez: float
    q: np.ndarray
    dq: np.ndarray
    p1: np.ndarray
    p2: np.ndarray


def check_measurement(m: Measurement) -> None:
    """Raise :class:`NonFiniteError` naming the first non-finite measured quantity."""
    if not np.isfinite(m.t):
        raise NonFiniteError(f"measurement t = {m.t} s is not finite")
    for name in ("force_xy", "q", "dq", "p1", "p2"):
        arr = np.asarray(getattr(m, name), dtype=float)
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(
                f"measurement {name} = {arr.tolist()} at t = {m.t} s is not finite"
            )
    if not np.isfinite(m.tau_ez):
        raise NonFiniteError(f"measurement tau_ez = {m.tau_ez} at t = {m.t} s is not finite")


@runtime_checkable
class Controller(Protocol):
    """A discrete-time controller of the two valves, stepped at t_s with zero-order hold.

    The loop calls ``initialise`` once with the first measurement (t = 0) (and the sampling
    time as ``dt=`` when it takes that keyword: :func:`initialise_controller`), then ``step`` once
    per control period k with the measurement at t_k = k t_s; the command it returns is held
    over [t_k, t_k + t_s] (saturated at +-valve_limit by the loop, as the valves do).
    ``signals`` is called after each ``step`` and its entries are logged under their own
    names, one sample per period. ``initialise`` must reset every internal state, so that the
    same object run twice gives the same result. An optional ``name`` attribute names the
    controller in results (default: the class name).
    """

    def initialise(self, measurement: Measurement) -> None:
        """Start from the first measurement (the leg at rest, held).

        A controller that declares a keyword parameter ``dt`` (``initialise(self, m, dt)``,
        or ``**kwargs``) is given the sampling time t_s (s) there
        (:func:`initialise_controller`); ``initialise(self, m)`` keeps working."""

    def step(self, measurement: Measurement) -> np.ndarray:
        """One sample: measurement -> valve voltages u = [u_knee, u_hip] (V), shape (2,)."""

    def signals(self) -> Mapping[str, np.ndarray]:
        """Internal signals to log after this step: name -> array of a fixed shape."""


def controller_name(controller: object) -> str:
    """The name of a controller object in results: its ``name`` attribute if it is a
    non-empty string, else its class name."""
    name = getattr(controller, "name", None)
    return name if isinstance(name, str) and name else type(controller).__name__


def check_controller(controller: object) -> None:
    """Raise :class:`ParameterError` naming every method of :class:`Controller` that
    ``controller`` lacks (or has but cannot call)."""
    missing = [m for m in CONTROLLER_METHODS if not callable(getattr(controller, m, None))]
    if missing:
        raise ParameterError(
            f"controller {controller_name(controller)!s} ({type(controller).__name__}) is not an "
            f"arc.Controller: it has no method {', '.join(repr(m) for m in missing)} (a "
            f"controller needs initialise(measurement), step(measurement) -> u (2,) and "
            f"signals() -> mapping of arrays); or give a controller-set name"
        )


def takes_sampling_time(controller: object) -> bool:
    """Whether ``controller.initialise`` accepts the keyword ``dt`` (a parameter named
    ``dt`` or ``**kwargs``)."""
    try:
        params = inspect.signature(controller.initialise).parameters  # type: ignore[attr-defined]
    except (TypeError, ValueError, AttributeError):
        return False
    return "dt" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def initialise_controller(controller: Controller, measurement: object, dt: float) -> None:
    """Call ``controller.initialise(measurement)``, with ``dt=`` the sampling time t_s (s)
    when it takes that keyword (:func:`takes_sampling_time`)."""
    if takes_sampling_time(controller):
        controller.initialise(measurement, dt=dt)  # type: ignore[call-arg]
    else:
        controller.initialise(measurement)


def check_command(u: object, name: str, t: float, size: int = 2) -> np.ndarray:
    """The valve command ``u`` returned by controller ``name`` at time t as a float array of
    shape (size,) (the stance leg's (2,) [u_knee, u_hip]): :class:`ShapeError` for another
    shape or a non-numeric value, :class:`NonFiniteError` (the message of the built-in sets)
    for NaN or inf."""
    what = "(2,) [u_knee, u_hip]" if size == 2 else f"({size},)"
    try:
        arr = np.asarray(u, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"controller {name}.step returned {u!r} at t = {t} s; a valve command is an "
            f"array of shape {what} in V"
        ) from exc
    if arr.shape != (size,):
        raise ShapeError(
            f"controller {name}.step returned an array of shape {arr.shape} at t = {t} s; a "
            f"valve command has shape {what} in V"
        )
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(
            f"controller {name} produced a non-finite valve command {arr.tolist()} at t = {t} s"
        )
    return arr
