"""The walking exoskeleton's four cylinders (docs/design.md §3, §7 and §10.1).

Each leg has the stance leg's two cylinders: the knee cylinder on the knee joint, the hip
cylinder on the hip joint, with the mounts, chambers, orifices, friction, leakage, entrained
air and spool of :mod:`exodyn.hydraulics`. The walking model's joint coordinates equal the
stance convention's angles (the knee's q2, the hip's q3, docs/design.md §10.1), so each
cylinder's length l(q_i) = sqrt(a² + b² - 2ab cos(q_i + phi0)), its moment arm dl/dq_i and its
joint torque tau_i = (F_L - F_f) dl/dq_i are the stance leg's, applied to the walking
model's generalised force of that joint.

Cylinders in signal order: left knee, left hip, right knee, right hip (:data:`CYLINDERS`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..hydraulics import Cylinder, HydraulicParams

__all__ = ["CYLINDERS", "CYLINDER_JOINTS", "ActuatorState", "WalkingActuators"]

#: The four cylinders, in the order of the signals P1, P2, u, F_L, x_L.
CYLINDERS: tuple[str, ...] = ("left_knee", "left_hip", "right_knee", "right_hip")
#: The joint each cylinder drives (the walking model's joint names).
CYLINDER_JOINTS: tuple[str, ...] = CYLINDERS


class ActuatorState:
    """The four cylinders at one instant (SI): piston positions x_L (m) and velocities (m/s),
    forces F_L = A1 P1 - A2 P2 (N), friction F_f (N), joint torques tau (N m) and the
    pressure rates dP1/dt, dP2/dt (Pa/s)."""

    __slots__ = ("x_l", "dx_l", "force", "friction", "torque", "dp1", "dp2")

    def __init__(self) -> None:
        self.x_l = np.zeros(4)
        self.dx_l = np.zeros(4)
        self.force = np.zeros(4)
        self.friction = np.zeros(4)
        self.torque = np.zeros(4)
        self.dp1 = np.zeros(4)
        self.dp2 = np.zeros(4)


class WalkingActuators:
    """The four cylinders of the walking exoskeleton on their joints (docs/design.md §10.1).

    ``joint_index``: each cylinder's index in the model's joint vector (six joints: left hip,
    knee, ankle, right hip, knee, ankle, :data:`exodyn.walking.model.JOINTS`)."""

    def __init__(self, hydraulics: HydraulicParams, joint_index: tuple[int, ...]) -> None:
        self.hydraulics = hydraulics
        mounts = (hydraulics.knee, hydraulics.hip, hydraulics.knee, hydraulics.hip)
        self.cylinders = tuple(
            Cylinder(m, hydraulics, name) for m, name in zip(mounts, CYLINDERS, strict=True)
        )
        self.joint_index = tuple(int(i) for i in joint_index)
        self.friction = hydraulics.has_friction
        self.spool = hydraulics.has_spool

    def evaluate(
        self,
        joints: np.ndarray,
        joint_rates: np.ndarray,
        p1: np.ndarray,
        p2: np.ndarray,
        valve: np.ndarray,
    ) -> ActuatorState:
        """The cylinders at joint angles ``joints`` (6, rad) and rates (6, rad/s), chamber
        pressures p1, p2 (4, Pa) and spool positions ``valve`` (4, V; the command u without
        spool dynamics).

        Per cylinder (Eq. 1, docs/design.md §3, §7): x_L = l(q) - l_retracted,
        dx_L/dt = dl/dq dq/dt, dP1/dt = beta/V1 (-A1 dx_L/dt + Q1 - Q_li),
        dP2/dt = beta/V2 (A2 dx_L/dt + Q2 + Q_li), tau = (F_L - F_f) dl/dq."""
        s = ActuatorState()
        for i, (cyl, j) in enumerate(zip(self.cylinders, self.joint_index, strict=True)):
            q = float(joints[j])
            arm = cyl.moment_arm(q)
            xl = cyl.length(q) - cyl.l_retracted
            dxl = arm * float(joint_rates[j])
            dp1, dp2 = cyl.pressure_rates(xl, dxl, float(p1[i]), float(p2[i]), float(valve[i]))
            fl = cyl.A1 * float(p1[i]) - cyl.A2 * float(p2[i])
            ff = cyl.friction_force(dxl) if self.friction else 0.0
            s.x_l[i] = xl
            s.dx_l[i] = dxl
            s.force[i] = fl
            s.friction[i] = ff
            s.torque[i] = (fl - ff) * arm
            s.dp1[i] = dp1
            s.dp2[i] = dp2
        return s

    def joint_torques(self, state: ActuatorState) -> np.ndarray:
        """The cylinders' torques as a vector over the six joints (N m; 0 on the ankles)."""
        tau = np.zeros(6)
        for i, j in enumerate(self.joint_index):
            tau[j] += state.torque[i]
        return tau

    def spool_rates(self, u: np.ndarray, xv: np.ndarray, dxv: np.ndarray) -> np.ndarray:
        """d/dt [x_v, dx_v/dt] of the four spools (docs/design.md §7):
        d²x_v/dt² = omega_v² (u - x_v) - 2 zeta_v omega_v dx_v/dt."""
        hp = self.hydraulics
        w = hp.valve_bandwidth
        return np.concatenate([dxv, w * w * (u - xv) - 2.0 * hp.valve_damping * w * dxv])

    def holding_pressures(self, joints: np.ndarray, torques: np.ndarray) -> tuple:
        """Chamber pressures (P1, P2) (4 each, Pa) holding the joint torques ``torques`` (4, in
        cylinder order) at rest: P2 = Ps/2 and P1 = (tau / (dl/dq) + A2 P2) / A1
        (docs/design.md §6)."""
        p2 = np.full(4, self.hydraulics.supply_pressure / 2.0)
        p1 = np.empty(4)
        for i, (cyl, j) in enumerate(zip(self.cylinders, self.joint_index, strict=True)):
            force = float(torques[i]) / cyl.moment_arm(float(joints[j]))
            p1[i] = (force + cyl.A2 * p2[i]) / cyl.A1
        return p1, p2

    def steady_spools(
        self, joints: np.ndarray, joint_rates: np.ndarray, p1: np.ndarray, p2: np.ndarray
    ) -> np.ndarray:
        """The spool positions x_v (4, V) at which each cylinder's force F_L = A1 P1 - A2 P2 is
        steady at joint angles ``joints`` and rates ``joint_rates`` (6 each, rad, rad/s) and
        chamber pressures p1, p2 (4 each, Pa): A1 dP1/dt - A2 dP2/dt = 0 (Eq. 1 with the
        valve's flows; docs/walking.md "The start"), by Brent's method on [-u_max, u_max] (the
        end nearer a root where there is none). A spool started closed on moving pistons would
        let the chambers' pressures run by megapascals within a millisecond."""
        from scipy.optimize import brentq

        lim = float(self.hydraulics.valve_limit)
        out = np.zeros(4)
        for i, (cyl, j) in enumerate(zip(self.cylinders, self.joint_index, strict=True)):
            q, dq = float(joints[j]), float(joint_rates[j])
            xl, dxl = cyl.length(q) - cyl.l_retracted, cyl.moment_arm(q) * dq
            pa, pb = float(p1[i]), float(p2[i])

            def force_rate(u: float, cyl: Any = cyl, xl: float = xl, dxl: float = dxl,
                           pa: float = pa, pb: float = pb) -> float:  # fmt: skip
                dp1, dp2 = cyl.pressure_rates(xl, dxl, pa, pb, u)
                return cyl.A1 * dp1 - cyl.A2 * dp2

            lo, hi = force_rate(-lim), force_rate(lim)
            if lo * hi > 0.0:
                out[i] = -lim if abs(lo) < abs(hi) else lim
            else:
                out[i] = brentq(force_rate, -lim, lim, xtol=1e-12, rtol=1e-14)
        return out

    def piston_positions(self, joints: np.ndarray) -> np.ndarray:
        """x_L of the four pistons at joint angles ``joints`` (6, rad), m."""
        return np.array(
            [
                c.length(float(joints[j])) - c.l_retracted
                for c, j in zip(self.cylinders, self.joint_index, strict=True)
            ]
        )
