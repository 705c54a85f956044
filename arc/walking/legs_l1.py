"""The low level L1 of the walking exoskeleton's four cylinders (Eq. 22-26; docs/design.md
§10.3): one :class:`arc.low_level.ForceTrackingController` per leg (its knee and hip), fed with
that leg's [ankle, knee, hip] angles and rates taken from the walking coordinates q, v (9: back
x, y, angle, then left hip, knee, ankle, right hip, knee, ankle). Torques, commands and forces
are in the cylinder order left knee, left hip, right knee, right hip. Shared by ``walk-pd``
(:mod:`arc.walk_pd`) and the walking sets (:mod:`arc.walking.controller`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from exodyn.hydraulics import HydraulicParams

from ..low_level import ForceTrackingController, ForceTrackingGains

__all__ = ["WalkingL1", "leg_angles", "leg_rates"]


def leg_angles(q: np.ndarray, leg: int) -> np.ndarray:
    """[ankle, knee, hip] (rad) of leg 0 (left) or 1 (right): the order L1 indexes."""
    j = 3 + 3 * leg
    return np.array([q[j + 2], q[j + 1], q[j]])


def leg_rates(v: np.ndarray, leg: int) -> np.ndarray:
    """[ankle, knee, hip] rates (rad/s) of a leg."""
    return leg_angles(v, leg)


class WalkingL1:
    """L1 of the four cylinders, two per leg, with K4 (1/s) and Delta_4an's rate Gamma3 (the
    bulk modulus not adapted), sampled at ``dt`` (s)."""

    def __init__(self, hydraulics: HydraulicParams, K4: float, Gamma3: float, dt: float) -> None:
        low = ForceTrackingGains(K4=(K4, K4), Gamma3=(0.0, 0.0, Gamma3, Gamma3))
        self.legs = tuple(ForceTrackingController(hydraulics, low, dt) for _ in range(2))
        self.u_cmd = np.zeros(4)
        self.F_Ld = np.zeros(4)

    def initialise(self, tau: np.ndarray, q: np.ndarray) -> None:
        """Start each leg's derivative filter on the desired torques tau (4, N m) at q."""
        for leg, l1 in enumerate(self.legs):
            l1.initialise(tau[2 * leg : 2 * leg + 2], leg_angles(q, leg))

    def step(self, tau: np.ndarray, m: Any) -> np.ndarray:
        """Valve commands u (4, V, saturated) for the desired torques tau (4, N m) from the
        measurement ``m`` (q, v, p1, p2); :attr:`u_cmd` and :attr:`F_Ld` hold the unsaturated
        commands (V) and the desired cylinder forces (N)."""
        u = np.empty(4)
        for leg, l1 in enumerate(self.legs):
            k = slice(2 * leg, 2 * leg + 2)
            u[k] = l1.step(tau[k], leg_angles(m.q, leg), leg_rates(m.v, leg), m.p1[k], m.p2[k])
            self.u_cmd[k] = l1.u_cmd
            self.F_Ld[k] = l1.F_Ld
        return u

    def native_config(self) -> dict[str, Any]:
        """The ``low`` dict of the compiled walking controllers (native/walking_config.hpp
        ``parse_low``): one leg's L1 constants (both legs' are equal): the nominal
        hydraulics, the leg's cylinders, K4 (1/s), the projection's bounds and rates, the
        derivative filter's bandwidth (rad/s) and beta_emin (Pa)."""
        from exodyn.native_config import cylinder_config, float_array, hydraulics_config

        l1 = self.legs[0]
        return {
            "hydraulics": hydraulics_config(l1.hp),
            "cylinders": [cylinder_config(c) for c in l1.cylinders],
            "K4": float_array(l1.K4),
            "lower": float_array(l1.proj.lower),
            "upper": float_array(l1.proj.upper),
            "rate": float_array(l1.proj.rate),
            "derivative_bandwidth": float(l1.gains.derivative_bandwidth),
            "beta_min": float(l1.beta_min),
        }

    def moment_arms(self, q: np.ndarray) -> np.ndarray:
        """dl/dq (4, m/rad) of each cylinder at q (Eq. 1)."""
        out = np.empty(4)
        for leg, l1 in enumerate(self.legs):
            qa = leg_angles(q, leg)
            for i, cyl in enumerate(l1.cylinders):
                out[2 * leg + i] = cyl.moment_arm(qa[i + 1])
        return out

    def pressure_torques(self, q: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
        """The cylinder torques h_i(q) (A_1 P_1 - A_2 P_2) of the pressures (4, N m)."""
        areas = [(c.A1, c.A2) for l1 in self.legs for c in l1.cylinders]
        force = np.array([a1 * p1[k] - a2 * p2[k] for k, (a1, a2) in enumerate(areas)])
        return self.moment_arms(q) * force
