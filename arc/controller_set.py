"""Three-level controller sets named as in the paper: ``farc-c2-l1``, ``farc-c1-l1``, ``fsmc-c3-l1``.

A name is ``<high>-<middle>-<low>`` with high in {farc, fsmc}, middle in {c1, c2, c3} and low
``l1``. One sample (Section 3.1, Figure 2): the high level turns the measured force into the
inferred intent x_m (Eq. 14), the observer gives x_m and its derivatives, the middle level the
desired torques tau_actd (Eq. 19 or 35), and the low level the valve voltages (Eq. 23, 26).
"""

from __future__ import annotations

import numpy as np

from exodyn.errors import NonFiniteError, ParameterError
from exodyn.hydraulics import HydraulicParams
from exodyn.interface import InterfaceParams
from exodyn.leg import StanceLeg

from .base import Measurement, check_measurement
from .gains import ControllerGains, default_gains
from .high_level import ForceIntentController
from .low_level import ForceTrackingController
from .middle_level import ARCMotionController, PIDMotionController
from .observer import DifferentialObserver

__all__ = ["ControllerSet", "CONTROLLER_NAMES", "PAPER_CONTROLLERS", "parse_controller_name"]

HIGH_LEVELS = ("farc", "fsmc")
MIDDLE_LEVELS = ("c1", "c2", "c3")
LOW_LEVELS = ("l1",)
CONTROLLER_NAMES = tuple(
    f"{h}-{m}-{lo}" for h in HIGH_LEVELS for m in MIDDLE_LEVELS for lo in LOW_LEVELS
)
PAPER_CONTROLLERS = ("farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1")


def parse_controller_name(name: str) -> tuple[str, str, str]:
    """Split and check a controller-set name; an unknown one lists the valid names."""
    parts = str(name).strip().lower().split("-")
    if (
        len(parts) != 3
        or parts[0] not in HIGH_LEVELS
        or parts[1] not in MIDDLE_LEVELS
        or parts[2] not in LOW_LEVELS
    ):
        raise ParameterError(
            f"unknown controller '{name}'; valid names: {', '.join(CONTROLLER_NAMES)}"
        )
    return parts[0], parts[1], parts[2]


class ControllerSet:
    """A high, a middle and a low level with the observer, stepped at t_s (zero-order hold)."""

    def __init__(
        self,
        name: str,
        leg: StanceLeg,
        hydraulics: HydraulicParams,
        interface: InterfaceParams,
        gains: ControllerGains | None = None,
        dt: float = 1e-3,
    ) -> None:
        high, middle, _low = parse_controller_name(name)
        if not (np.isfinite(dt) and dt > 0):
            raise ParameterError(f"sampling time dt = {dt} s must be > 0")
        self.name = "-".join((high, middle, _low))
        self.dt = float(dt)
        self.leg = leg
        self.gains = gains if gains is not None else default_gains(leg, interface)
        g = self.gains
        stiffness = np.asarray(interface.stiffness, dtype=float)
        high_gains = g.high_c1 if middle == "c1" else g.high
        self.high = ForceIntentController(high_gains, stiffness, dt, adaptive=(high == "farc"))
        self.observer = DifferentialObserver(
            bandwidth=g.observer_bandwidth, dim=2, dt=dt, hold="foh"
        )
        if middle == "c1":
            self.middle: ARCMotionController | PIDMotionController = PIDMotionController(
                leg, g.pid, dt
            )
        else:
            self.middle = ARCMotionController(leg, g.arc, dt, adaptive=(middle == "c2"))
        self.low = ForceTrackingController(hydraulics, g.low, dt)
        self.x_m = np.zeros(2)
        self.xm_hat = (np.zeros(2), np.zeros(2), np.zeros(2))
        self.tau_actd = np.zeros(2)

    def initialise(self, m: Measurement) -> None:
        """Start every level from the first measurement (the leg at rest, held)."""
        check_measurement(m)
        x_e = self.leg.back_pose(m.q)
        self.x_m = self.high.initialise(m.force_xy, x_e[:2])
        self.observer.reset(self.x_m)
        self.xm_hat = (self.x_m.copy(), np.zeros(2), np.zeros(2))
        self.middle.initialise(m.q, m.dq)
        tau0, _ = self.middle.step(m.q, m.dq, *self.xm_hat, commit=False)
        self.low.initialise(tau0, m.q)
        self.tau_actd = tau0

    def step(self, m: Measurement) -> np.ndarray:
        """One sample: measurement -> valve voltages u = [u_knee, u_hip] (V)."""
        check_measurement(m)
        self.x_m = self.high.step(m.force_xy)
        self.xm_hat = self.observer.update(self.x_m)
        self.tau_actd, _ = self.middle.step(m.q, m.dq, *self.xm_hat)
        u = self.low.step(self.tau_actd, m.q, m.dq, m.p1, m.p2)
        if not np.all(np.isfinite(u)):
            raise NonFiniteError(
                f"controller {self.name} produced a non-finite valve command {u.tolist()} at t = {m.t} s"
            )
        return u

    def signals(self) -> dict[str, np.ndarray]:
        """Internal signals for logging (estimates, errors of the three loops, x_m, F_Ld)."""
        return {
            "x_m": self.x_m.copy(),
            "dx_m": self.xm_hat[1].copy(),
            "z1a": self.high.z1a.copy(),
            "z2": self.middle.z2.copy(),
            "z3": self.middle.z3.copy(),
            "z4": self.low.z4.copy(),
            "tau_actd": self.tau_actd.copy(),
            "F_Ld": self.low.F_Ld.copy(),
            "u_cmd": self.low.u_cmd.copy(),
            "theta_F": self.high.theta.copy(),
            "theta_q": np.asarray(self.middle.theta, dtype=float).copy(),
            "theta_u": self.low.theta.copy(),
        }
