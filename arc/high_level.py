"""High level: human motion intent inference, FARC and FSMC (Eq. 14-16; docs/design.md §5).

The integral of the interaction force x_1a = int F_hm,xy dt is driven to x_1ad = 0 with the back
position x_2a as virtual input. The control law of Eq. (14):

    x_m  = x_ma + x_ms,  x_ma = -Y_thetaF theta_F_hat  (= Delta_1an_hat since dx_1ad = 0),
    x_ms = K1 z_1a,      d theta_F_hat/dt = Proj(-Gamma1 Y_thetaF^T z_1a),

with theta_F = [1/Kx, 1/Ky, Delta_1anx, Delta_1any] and Y_thetaF = [diag(dx_1ad), -I]. The
nonlinear robust term is realised by the linear gain (x_msn = 0). FSMC is FARC with the
adaptation off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exodyn.checks import as_vector
from exodyn.config import param, validate_instance
from exodyn.errors import ParameterError

from .projection import Projection

__all__ = ["HighLevelGains", "ForceIntentController"]


@dataclass(frozen=True)
class HighLevelGains:
    """Gains of Eq. (14): K1 = diag(K1x, K1y) (m/(N s)), Gamma1 (4 rates), estimate bounds.

    ``delta_range`` (m): Delta_1an_hat is kept within +-delta_range of its initial value, the
    measured x_e(0). ``compliance_bounds`` (m/N): [min, max] of the 1/K estimates.
    """

    K1: tuple[float, float] = param(lo=0.0, lo_open=True, size=2, unit="m/(N s)")
    Gamma1: tuple[float, float, float, float] = param(lo=0.0, size=4)
    delta_range: float = param(0.2, lo=0.0, lo_open=True, unit="m")
    compliance_bounds: tuple[float, float] = param(
        (1e-6, 1e3), lo=0.0, lo_open=True, size=2, unit="m/N"
    )

    def __post_init__(self) -> None:
        validate_instance(self, "HighLevelGains")
        lo, hi = self.compliance_bounds
        if not lo <= hi:
            raise ParameterError(
                f"compliance_bounds = {self.compliance_bounds}: need 0 < min <= max"
            )


class ForceIntentController:
    """FARC (adaptive) or FSMC (``adaptive=False``), discrete at t_s (Eq. 14)."""

    def __init__(
        self, gains: HighLevelGains, stiffness_nominal: np.ndarray, dt: float, adaptive: bool = True
    ) -> None:
        self.gains = gains
        self.dt = float(dt)
        self.adaptive = adaptive
        self.K1 = np.asarray(gains.K1, dtype=float)
        self.kf0 = 1.0 / as_vector(stiffness_nominal, 2, "stiffness_nominal")
        self.x1a = np.zeros(2)
        self.theta = np.zeros(4)
        self.proj: Projection | None = None
        self.x_m = np.zeros(2)
        self.z1a = np.zeros(2)
        self._F_prev = np.zeros(2)

    def initialise(
        self, force_xy: np.ndarray, x_ea: np.ndarray, velocity: np.ndarray | None = None
    ) -> np.ndarray:
        """Start with x_1a = 0 and Delta_1an_hat = measured x_e(0); return x_m(0).

        ``velocity`` (m/s, FARC only): start instead in the law's steady state for a point moving
        at that velocity (a walking exoskeleton started mid-stride, docs/design.md §10.3):
        d Delta_1an_hat/dt = Gamma1 z_1a = velocity, so z_1a(0) = velocity / Gamma1 and
        Delta_1an_hat(0) = x_e(0) - K1 z_1a(0), which keeps x_m(0) = x_e(0)."""
        g = self.gains
        self.theta = np.array([self.kf0[0], self.kf0[1], x_ea[0], x_ea[1]], dtype=float)
        lo = np.array(
            [g.compliance_bounds[0]] * 2 + [x_ea[0] - g.delta_range, x_ea[1] - g.delta_range]
        )
        hi = np.array(
            [g.compliance_bounds[1]] * 2 + [x_ea[0] + g.delta_range, x_ea[1] + g.delta_range]
        )
        rate = np.asarray(g.Gamma1, dtype=float) if self.adaptive else np.zeros(4)
        self.proj = Projection(lower=lo, upper=hi, rate=rate)
        self.proj.check_estimate(self.theta, "theta_F")
        self.x1a = np.zeros(2)
        rates = np.asarray(g.Gamma1, dtype=float)[2:]
        if velocity is not None and self.adaptive and np.all(rates > 0.0):
            self.x1a = np.asarray(velocity, dtype=float) / rates
            self.theta[2:4] = np.asarray(x_ea, dtype=float) - self.K1 * self.x1a
        self._F_prev = np.asarray(force_xy, dtype=float).copy()
        self.z1a = self.x1a.copy()
        self.x_m = self._law()
        return self.x_m

    def _law(self) -> np.ndarray:
        # Eq. (14): x_m = -Y_thetaF theta_hat + K1 z_1a with Y_thetaF = [diag(dx_1ad) = 0, -I]
        return self.theta[2:4] + self.K1 * self.z1a

    def step(self, force_xy: np.ndarray) -> np.ndarray:
        """Integrate the measured force (trapezoid), apply Eq. (14), adapt; return x_m (m)."""
        F = np.asarray(force_xy, dtype=float)
        self.x1a = self.x1a + 0.5 * self.dt * (F + self._F_prev)
        self._F_prev = F.copy()
        self.z1a = self.x1a.copy()  # x_1ad = 0
        self.x_m = self._law()
        # d theta/dt = Proj(-Gamma1 Y^T z1a), Y^T z1a = [0, 0, -z1a]
        tau = np.concatenate([np.zeros(2), self.z1a])
        assert self.proj is not None
        self.theta = self.proj.step(self.theta, tau, self.dt)
        return self.x_m
