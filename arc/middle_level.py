"""Middle level: motion tracking of x_m, giving the desired joint torques tau_actd.

C2 (Eq. 17-21), the adaptive robust controller:

    z2 = x_2a - x_m_hat,  dx_r = dx_m_hat - K2 z2,  z3 = x_3a - dx_r              (Eq. 17)
    tau_actd = B_ea^-1 (f0 + Y beta_hat + Y_B B_hat - Delta_3an_hat - K3 z3)        (Eq. 19)
    d theta_q_hat/dt = Proj(Gamma2 phi3 z3),  phi3 = [-Y, -Y_B, I]^T                 (Eq. 19)

with theta_q = [beta (m, m cx, m cy, Izz of the back body), B_theta (3 joint dampings),
Delta_3an (2)]. The nonlinear robust term is realised by the linear gain K3. C3 is C2 with the
adaptation off.

C1 (Eq. 35), the Cartesian PID with velocity feed-forward:

    F_c = -Kp z2 - Ki int z2 dt - Kd dz2/dt + Vf dx_m_hat,   tau_actd = B_ea^-1 F_c

whose integral term starts at G_ea(q0) so the leg does not drop at t = 0 (docs/design.md §5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exodyn.config import param, validate_instance
from exodyn.leg import StanceLeg

from .projection import Projection
from .regressor import BETA_NAMES, ConstrainedRegressor

__all__ = [
    "MotionARCGains",
    "PIDGains",
    "ARCMotionController",
    "PIDMotionController",
    "THETA_Q_NAMES",
]

THETA_Q_NAMES = (*BETA_NAMES, "B_ankle", "B_knee", "B_hip", "Delta_3anx", "Delta_3any")


@dataclass(frozen=True)
class MotionARCGains:
    """Gains of C2/C3: K2 (1/s), K3 (N s/m), Gamma2 (9 rates), bounds of theta_q.

    ``beta_scale``: beta_hat stays in [beta0 / s, beta0 * s] entrywise around the nominal
    (entries with nominal 0 get +-``beta_abs``); ``damping_max`` (N m s/rad) bounds B_hat;
    ``delta_max`` (N) bounds |Delta_3an_hat|.
    """

    K2: tuple[float, float] = param(lo=0.0, lo_open=True, size=2, unit="1/s")
    K3: tuple[float, float] = param(lo=0.0, lo_open=True, size=2, unit="N s/m")
    Gamma2: tuple[float, ...] = param(
        lo=0.0, size=len(THETA_Q_NAMES), doc="rates of " + ", ".join(THETA_Q_NAMES)
    )
    beta_scale: float = param(2.0, lo=1.0)
    beta_abs: float = param(5.0, lo=0.0, lo_open=True)
    damping_max: float = param(20.0, lo=0.0, lo_open=True, unit="N m s/rad")
    delta_max: float = param(500.0, lo=0.0, lo_open=True, unit="N")

    def __post_init__(self) -> None:
        validate_instance(self, "MotionARCGains")


@dataclass(frozen=True)
class PIDGains:
    """Gains of C1, Eq. (35): Kp (N/m), Ki (N/(m s)), Kd (N s/m), Vf (N s/m), per axis."""

    Kp: tuple[float, float] = param(lo=0.0, lo_open=True, size=2, unit="N/m")
    Ki: tuple[float, float] = param(lo=0.0, size=2, unit="N/(m s)")
    Kd: tuple[float, float] = param(lo=0.0, size=2, unit="N s/m")
    Vf: tuple[float, float] = param(lo=0.0, size=2, unit="N s/m")

    def __post_init__(self) -> None:
        validate_instance(self, "PIDGains")


class ARCMotionController:
    """C2 (``adaptive=True``) or C3 (``adaptive=False``), Eq. (17)-(21)."""

    def __init__(
        self, leg: StanceLeg, gains: MotionARCGains, dt: float, adaptive: bool = True
    ) -> None:
        self.leg = leg
        self.gains = gains
        self.dt = float(dt)
        self.adaptive = adaptive
        self.regressor = ConstrainedRegressor(leg)
        self.K2 = np.asarray(gains.K2, dtype=float)
        self.K3 = np.asarray(gains.K3, dtype=float)
        b0 = self.regressor.beta_nominal
        s = gains.beta_scale
        blo = np.where(b0 > 0, b0 / s, np.where(b0 < 0, b0 * s, -gains.beta_abs))
        bhi = np.where(b0 > 0, b0 * s, np.where(b0 < 0, b0 / s, gains.beta_abs))
        lo = np.concatenate([blo, np.zeros(3), [-gains.delta_max] * 2])
        hi = np.concatenate([bhi, [gains.damping_max] * 3, [gains.delta_max] * 2])
        rate = np.asarray(gains.Gamma2, dtype=float) if adaptive else np.zeros(len(THETA_Q_NAMES))
        self.proj = Projection(lower=lo, upper=hi, rate=rate)
        self.theta = np.concatenate([b0, leg.damping, np.zeros(2)])
        self.proj.check_estimate(self.theta, "theta_q")
        self.z2 = np.zeros(2)
        self.z3 = np.zeros(2)

    def initialise(self, q: np.ndarray, dq: np.ndarray) -> None:
        self.theta = np.concatenate([self.regressor.beta_nominal, self.leg.damping, np.zeros(2)])

    def step(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        x_m: np.ndarray,
        dx_m: np.ndarray,
        ddx_m: np.ndarray,
        commit: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return (tau_actd (N m), B_ea) from the measured joint state and the observer output.

        With ``commit=False`` the internal state (estimates, logged errors) is left unchanged."""
        leg = self.leg
        J, dJ = leg.jacobian_and_rate_unchecked(q, dq)
        pose = leg.back_pose(q)
        x2a = pose[:2]
        x3a = (J @ dq)[:2]
        z2 = x2a - x_m  # Eq. (17)
        dz2 = x3a - dx_m
        dx_r = dx_m - self.K2 * z2
        ddx_r = ddx_m - self.K2 * dz2
        z3 = x3a - dx_r
        f0, Y, Y_B = self.regressor.evaluate(q, dq, dx_r, ddx_r, J, dJ)
        B_ea = np.linalg.inv(J).T[:2, 1:3]
        beta, Bth, d3 = self.theta[:4], self.theta[4:7], self.theta[7:9]
        F_c = f0 + Y @ beta + Y_B @ Bth - d3 - self.K3 * z3  # Eq. (19)
        tau = np.linalg.solve(B_ea, F_c)
        if commit:
            phi3 = np.vstack([-Y.T, -Y_B.T, np.eye(2)])  # (9, 2)
            self.theta = self.proj.step(self.theta, phi3 @ z3, self.dt)
            self.z2, self.z3 = z2, z3
        return tau, B_ea


class PIDMotionController:
    """C1, Eq. (35): Cartesian PID with velocity feed-forward, mapped by B_ea^-1."""

    def __init__(self, leg: StanceLeg, gains: PIDGains, dt: float) -> None:
        self.leg = leg
        self.gains = gains
        self.dt = float(dt)
        self.Kp = np.asarray(gains.Kp, dtype=float)
        self.Ki = np.asarray(gains.Ki, dtype=float)
        self.Kd = np.asarray(gains.Kd, dtype=float)
        self.Vf = np.asarray(gains.Vf, dtype=float)
        self.integral_force = np.zeros(2)  # -Ki int z2 dt, N
        self.z2 = np.zeros(2)
        self.z3 = np.zeros(2)
        self.theta = np.zeros(0)

    def initialise(self, q: np.ndarray, dq: np.ndarray) -> None:
        """The integral term starts at G_ea(q0) so the leg is held at t = 0."""
        cd = self.leg.constrained_dynamics(q, np.zeros(3))
        self.integral_force = cd.G_ea.copy()

    def step(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        x_m: np.ndarray,
        dx_m: np.ndarray,
        ddx_m: np.ndarray,
        commit: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return (tau_actd (N m), B_ea); ``commit=False`` leaves the integral unchanged."""
        leg = self.leg
        leg.check_regular(q)  # a straight knee: the KinematicsError of the inverse kinematics
        J = leg.jacobian(q)
        x2a = leg.back_pose(q)[:2]
        x3a = (J @ dq)[:2]
        z2 = x2a - x_m
        dz2 = x3a - dx_m
        F_c = -self.Kp * z2 + self.integral_force - self.Kd * dz2 + self.Vf * dx_m  # Eq. (35)
        B_ea = np.linalg.inv(J).T[:2, 1:3]
        tau = np.linalg.solve(B_ea, F_c)
        if commit:
            self.integral_force = self.integral_force - self.Ki * z2 * self.dt
            self.z2 = z2
            self.z3 = dz2  # C1 has no z3; the velocity error is logged in its place
        return tau, B_ea
