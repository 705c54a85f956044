"""The compiled controller sets used alone: :class:`NativeControllerSet` is an
:class:`arc.Controller` (initialise / step on :class:`arc.Measurement`, signals) that runs the
C++ port of :class:`arc.ControllerSet` (``exodyn._native.ControllerSet``), so that a plant of
the user's own or hardware in the loop can use the compiled controller.

It steps identically (to rounding, 1e-9 of each signal's peak, tests/test_native_controller.py)
to the Python set it is built from; its failures raise the exceptions the Python set raises,
with the same messages. :func:`controller_config` is the set's description read by the
extension (native/controller_config.hpp), also used by the native step loop.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from exodyn.errors import NonFiniteError, ParameterError
from exodyn.hydraulics import HydraulicParams
from exodyn.interface import InterfaceParams
from exodyn.leg import StanceLeg
from exodyn.native_config import (
    cylinder_config,
    float_array,
    hydraulics_config,
    leg_config,
    load_native,
)

from .base import Measurement
from .controller_set import ControllerSet, parse_controller_name
from .gains import ControllerGains

__all__ = [
    "NativeControllerSet",
    "controller_config",
    "controller_failure",
    "native_controller",
]

_f = float_array


def controller_config(ctrl: ControllerSet) -> dict:
    """The description of a controller set that the extension builds its C++ port from:
    gains, observer matrices, projection bounds and rates, the nominal hydraulics and
    cylinders of L1 (every value as the Python set holds it)."""
    _high, middle, _low = parse_controller_name(ctrl.name)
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
        "hydraulics": hydraulics_config(low.hp),
        "cylinders": [cylinder_config(c) for c in low.cylinders],
        "K4": _f(low.K4),
        "lower": _f(low.proj.lower),
        "upper": _f(low.proj.upper),
        "rate": _f(low.proj.rate),
        "alpha": float(low.alpha),
        "beta_min": float(low.beta_min),
    }
    return cfg


def controller_failure(report: Mapping, name: str) -> Exception | None:
    """The exception :class:`arc.ControllerSet` ``name`` raises for the failure the compiled
    set reported (``exodyn._native.StepFailure.args[0]``), with the Python set's message; None
    if the report is not a controller's (a plant's state or kinematics)."""
    kind = report["kind"]
    values = np.asarray(report["values"], dtype=float)
    t = float(report["t"])
    if kind == "measurement":
        field = report["name"]
        if field == "t":
            return NonFiniteError(f"measurement t = {t} s is not finite")
        if field == "tau_ez":
            return NonFiniteError(f"measurement tau_ez = {values[0]} at t = {t} s is not finite")
        return NonFiniteError(f"measurement {field} = {values.tolist()} at t = {t} s is not finite")
    if kind == "observer":
        return NonFiniteError(f"x must be finite (no NaN or inf), got {values.tolist()}")
    if kind == "tau":
        return NonFiniteError(
            f"tau[{report['index']}] = {values[0]} must be finite (no NaN or inf)"
        )
    if kind == "command":
        return NonFiniteError(
            f"controller {name} produced a non-finite valve command {values.tolist()} at t = {t} s"
        )
    if kind == "parameter":
        return ParameterError(report["message"])
    return None


class NativeControllerSet:
    """A controller set run by the extension, with the :class:`arc.Controller` protocol.

    Built from a Python :class:`arc.ControllerSet` (its nominal leg, hydraulics, gains and
    sampling time); ``initialise``/``step`` take an :class:`arc.Measurement`, ``step`` returns
    u = [u_knee, u_hip] (V), ``signals`` the same names and shapes as the Python set."""

    def __init__(self, controller_set: ControllerSet) -> None:
        self._native = load_native()
        self.name = controller_set.name
        self.dt = controller_set.dt
        self._impl = self._native.ControllerSet(
            {
                "nominal_leg": leg_config(controller_set.leg),
                "dt": float(controller_set.dt),
                "controller": controller_config(controller_set),
            }
        )
        self._initialised = False

    def _raise(self, exc: Exception) -> None:
        err = controller_failure(exc.args[0], self.name)
        if err is None:  # pragma: no cover - a controller reports only controller failures
            raise RuntimeError(exc.args[0]["message"]) from exc
        raise err from None

    def initialise(self, measurement: Measurement) -> None:
        """Start every level from the first measurement (ControllerSet.initialise)."""
        try:
            self._impl.initialise(*measurement)
        except self._native.StepFailure as exc:
            self._raise(exc)
        self._initialised = True

    def step(self, measurement: Measurement) -> np.ndarray:
        """One sample: measurement -> valve voltages u = [u_knee, u_hip] (V)."""
        if not self._initialised:
            raise ParameterError(
                f"controller {self.name}: call initialise(measurement) before step(measurement)"
            )
        try:
            return self._impl.step(*measurement)
        except self._native.StepFailure as exc:
            self._raise(exc)
            raise  # pragma: no cover - _raise always raises

    def signals(self) -> dict[str, np.ndarray]:
        """Internal signals for logging (ControllerSet.signals: the same names and shapes)."""
        return self._impl.signals()


def native_controller(
    name: str,
    leg: StanceLeg,
    hydraulics: HydraulicParams,
    interface: InterfaceParams,
    gains: ControllerGains | None = None,
    dt: float = 1e-3,
) -> NativeControllerSet:
    """The compiled controller set ``name`` (e.g. ``"farc-c2-l1"``) on the nominal model
    ``leg``, ``hydraulics``, ``interface`` with ``gains`` (default: the rule's, Eq. 34) and
    sampling time ``dt`` (s): the arguments of :class:`arc.ControllerSet`."""
    return NativeControllerSet(ControllerSet(name, leg, hydraulics, interface, gains, dt))
