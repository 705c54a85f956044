"""Low level L1: adaptive robust cylinder force tracking (Eq. 22-26; docs/design.md §5).

Per cylinder, with z4 = F_L - F_Ld and F_Ld = h^-1 tau_actd:

    dz4/dt = beta_e (Q_L - q_v dl/dt) + Delta_4an + Delta_4a - dF_Ld/dt                  (Eq. 22)
    Q_Ld  = Q_Lda + Q_Lds
    Q_Lda = q_v dl/dt + (dF_Ld/dt - Delta_4an_hat) / beta_e_hat                          (Eq. 23)
    Q_Lds = -K4 z4 / beta_emin
    phi4  = [Q_Lda - q_v dl/dt, 1]^T,  d theta_u_hat/dt = Proj(Gamma3 phi4 z4)

with theta_u = [beta_e, Delta_4an]. With this choice phi4^T theta_u_hat = dF_Ld/dt, so that
dz4/dt = -(beta_e/beta_emin) K4 z4 - phi4^T (theta_u_hat - theta_u) + Delta_4a (Eq. 25), and
V = z4²/2 + theta_tilde^T Gamma3^-1 theta_tilde / 2 gives dV/dt <= -(beta_e/beta_emin) K4 z4²
(Eq. 28-30). The derivation is in docs/low_level_adaptation.md. The valve voltage follows from
Eq. (26), u = Q_Ld / (kq (A1/V1 s(dP1) + A2/V2 s(dP2))), with the pressure drops chosen by the
sign of Q_Ld and the denominator floored at its laminar-zone value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from exodyn.config import param, validate_instance
from exodyn.hydraulics import Cylinder, HydraulicParams

from .projection import Projection

__all__ = ["ForceTrackingGains", "ForceTrackingController", "THETA_U_NAMES"]

THETA_U_NAMES = ("beta_e_knee", "beta_e_hip", "Delta_4an_knee", "Delta_4an_hip")


@dataclass(frozen=True)
class ForceTrackingGains:
    """Gains of L1: K4 (1/s, per cylinder), Gamma3 = rates of [beta_e (2), Delta_4an (2)].

    beta_ratio = beta_e_nominal / beta_emin (the paper's 10); beta_e_hat stays within
    [beta_emin, beta_ratio * beta_e_nominal]; |Delta_4an_hat| <= delta_max (N/s).
    derivative_bandwidth (rad/s): first-order filter of the difference of F_Ld.
    """

    K4: tuple[float, float] = param(lo=0.0, lo_open=True, size=2, unit="1/s")
    Gamma3: tuple[float, float, float, float] = param(lo=0.0, size=4)
    beta_ratio: float = param(10.0, lo=1.0)
    delta_max: float = param(1.0e6, lo=0.0, lo_open=True, unit="N/s")
    derivative_bandwidth: float = param(500.0, lo=0.0, lo_open=True, unit="rad/s")

    def __post_init__(self) -> None:
        validate_instance(self, "ForceTrackingGains")


class ForceTrackingController:
    """L1 for both cylinders, discrete at t_s; gives valve voltages (V)."""

    def __init__(self, hydraulics: HydraulicParams, gains: ForceTrackingGains, dt: float) -> None:
        self.hp = hydraulics
        self.gains = gains
        self.dt = float(dt)
        self.cylinders = (
            Cylinder(hydraulics.knee, hydraulics, "knee"),
            Cylinder(hydraulics.hip, hydraulics, "hip"),
        )
        self.K4 = np.asarray(gains.K4, dtype=float)
        b = hydraulics.bulk_modulus
        self.beta_min = b / gains.beta_ratio
        lo = np.array([self.beta_min, self.beta_min, -gains.delta_max, -gains.delta_max])
        hi = np.array([b * gains.beta_ratio] * 2 + [gains.delta_max] * 2)
        self.proj = Projection(lower=lo, upper=hi, rate=np.asarray(gains.Gamma3, dtype=float))
        self.theta = np.array([b, b, 0.0, 0.0])
        self._alpha = math.exp(-gains.derivative_bandwidth * self.dt)
        self._F_Ld_prev = np.zeros(2)
        self.dF_Ld = np.zeros(2)
        self.F_Ld = np.zeros(2)
        self.F_L = np.zeros(2)
        self.z4 = np.zeros(2)
        self.u_cmd = np.zeros(2)
        self.u = np.zeros(2)

    @property
    def alpha(self) -> float:
        """Pole of the filtered derivative of F_Ld, exp(-omega_f t_s) (dimensionless)."""
        return self._alpha

    def initialise(self, tau_actd: np.ndarray, q: np.ndarray) -> None:
        arms = np.array([c.moment_arm(q[i + 1]) for i, c in enumerate(self.cylinders)])
        self._F_Ld_prev = tau_actd / arms
        self.dF_Ld = np.zeros(2)
        self.theta = np.array([self.hp.bulk_modulus] * 2 + [0.0, 0.0])

    def step(
        self, tau_actd: np.ndarray, q: np.ndarray, dq: np.ndarray, p1: np.ndarray, p2: np.ndarray
    ) -> np.ndarray:
        """Valve voltages u (V, saturated at +-valve_limit) for the desired torques tau_actd."""
        hp = self.hp
        u_cmd = np.empty(2)
        phi_beta = np.empty(2)
        F_Ld = np.empty(2)
        F_L = np.empty(2)
        for i, cyl in enumerate(self.cylinders):
            qi, dqi = q[i + 1], dq[i + 1]
            arm = cyl.moment_arm(qi)
            F_Ld[i] = tau_actd[i] / arm  # F_Ld = h^-1 tau_actd
        # dF_Ld/dt: first-order filtered difference
        diff = (F_Ld - self._F_Ld_prev) / self.dt
        self.dF_Ld = self._alpha * self.dF_Ld + (1.0 - self._alpha) * diff
        self._F_Ld_prev = F_Ld.copy()
        beta_hat, d4_hat = self.theta[:2], self.theta[2:]
        z4 = np.empty(2)
        for i, cyl in enumerate(self.cylinders):
            qi, dqi = q[i + 1], dq[i + 1]
            arm = cyl.moment_arm(qi)
            x_l = cyl.length(qi) - cyl.l_retracted
            dl = arm * dqi  # dl/dt from the measured joint velocity
            F_L[i] = cyl.A1 * p1[i] - cyl.A2 * p2[i]
            z4[i] = F_L[i] - F_Ld[i]
            qv = cyl.velocity_coefficient(x_l)
            Q_Lda = qv * dl + (self.dF_Ld[i] - d4_hat[i]) / beta_hat[i]  # Eq. (23)
            Q_Lds = -self.K4[i] * z4[i] / self.beta_min
            Q_Ld = Q_Lda + Q_Lds
            phi_beta[i] = Q_Lda - qv * dl
            g = cyl.load_flow_gain(x_l, p1[i], p2[i], 1.0 if Q_Ld >= 0 else -1.0)  # Eq. (26)
            v1, v2 = cyl.volumes(x_l)
            g_min = hp.flow_gain * (cyl.A1 / v1 + cyl.A2 / v2) * math.sqrt(hp.laminar_pressure_drop)
            u_cmd[i] = Q_Ld / max(g, g_min)
        # d theta_u/dt = Proj(Gamma3 phi4 z4), phi4 = [Q_Lda - q_v dl/dt, 1]
        tau = np.concatenate([phi_beta * z4, z4])
        self.theta = self.proj.step(self.theta, tau, self.dt)
        lim = hp.valve_limit
        self.u_cmd = u_cmd
        self.u = np.clip(u_cmd, -lim, lim)
        self.F_Ld, self.F_L, self.z4 = F_Ld, F_L, z4
        return self.u
