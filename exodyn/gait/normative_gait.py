"""A gait from the normative joint angles, made consistent with the flat-foot walking model
(docs/design.md §10.2, docs/gait.md "The normative gait").

A flat foot fixed on the ground cannot follow the data's stance (its trailing heel rises 55°
before toe-off: held flat that leg would need 0.936 m of reach against 0.855 m), so the
adjustment keeps the parametric gait's stance (:class:`~exodyn.gait.parametric.Gait`: flat
feet, the back moving at 2L/T) and takes the *swing* from the data: the swing ankle's path
relative to the hip, by forward kinematics of the data's thigh and shank angles with the
model's segment lengths over the data's swing (from the duty factor to 100 % of its stride),
normalised and warped so that the sole leaves and lands flat with zero velocity and
acceleration:

    sigma_x(s) = (a_x(s) - a_x(0)) / (a_x(1) - a_x(0)),    x_S = x_lift + 2 L sigma_x(m(s))

with m(s) = 10s³ - 15s⁴ + 6s⁵; the sole's height keeps the parametric clearance bump (the
data's ankle height relative to its ends dips below the ground with these segments: the
sole would pass 4.8 cm under it), the foot flat.

(a the data's ankle relative to the hip, s in [0, 1] over the swing, m the minimum-jerk
warp: m' = m'' = 0 at both ends, so x_S is C2 at lift-off and touch-down). The size of
the adjustment is :attr:`NormativeGait.adjustment`: over a stride, the largest difference
between the gait's joint angles and the data's, per joint (rad), which a run reports.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline

from .normative import NormativeAngles
from .parametric import FEET, Gait, GaitParams

__all__ = ["NormativeGait"]


def _warp(s: float) -> tuple[float, float, float]:
    """m(s) = 10s³ - 15s⁴ + 6s⁵ with its first and second derivatives."""
    return (
        s**3 * (10.0 - 15.0 * s + 6.0 * s * s),
        30.0 * s * s * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


class NormativeGait(Gait):
    """The parametric gait's stance and back with the swing of the normative data (module
    docstring). ``path``: the CSV (default the packaged one)."""

    source = "normative"

    def __init__(
        self, params: GaitParams | None = None, *, path: str | None = None, check: bool = True
    ) -> None:
        super().__init__(params, check=False)
        p = self.params
        self.data = NormativeAngles(self.period, path)
        d = p.duty_factor
        s = np.linspace(0.0, 1.0, 201)
        rel = np.array([self._data_ankle(self.period * (d + si * (1.0 - d))) for si in s])
        ax = rel[:, 0]
        self._sigma = CubicSpline(s, (ax - ax[0]) / (ax[-1] - ax[0]))
        self.adjustment = self._adjustment()
        if check:
            self.check()

    def _data_ankle(self, t: float) -> np.ndarray:
        """The right ankle relative to the hip at the data's time t (m): thigh and shank from
        the data's absolute angles (stance convention, theta_2 from the knee to the hip)."""
        p = self.params
        th1, th2, _ = self.data.segment_angles(t)["right"]
        knee = -p.thigh_length * np.array([math.cos(th2), math.sin(th2)])
        return knee - p.shank_length * np.array([math.cos(th1), math.sin(th1)])

    def _sole(self, foot: str, t: float) -> tuple[np.ndarray, bool]:
        out, on = super()._sole(foot, t)
        if on:
            return out, on
        p = self.params
        T, d, L = self.period, p.duty_factor, p.step_length
        tau = t - math.floor(t / T) * T
        lift = d * T if foot == "right" else (d - 0.5) * T
        dur = (1.0 - d) * T
        s = (tau - lift) / dur
        m, dm, ddm = _warp(s)
        x0 = out[0, 0] - 2.0 * L * m  # the lift-off point (the parametric path is x0 + 2 L m)
        sx = self._sigma
        f, f1, f2 = float(sx(m)), float(sx(m, 1)), float(sx(m, 2))
        out[0, 0] = x0 + 2.0 * L * f
        out[1, 0] = 2.0 * L * f1 * dm / dur
        out[2, 0] = 2.0 * L * (f2 * dm * dm + f1 * ddm) / dur**2
        return out, on

    def _adjustment(self, step: float = 2e-3) -> dict[str, float]:
        """max over a stride of |q_gait - q_data| per joint, both legs (rad)."""
        worst = {"hip": 0.0, "knee": 0.0, "ankle": 0.0}
        for t in np.arange(0.0, self.period, step):
            gait = self.joint_angles(float(t))
            data = self.data.joint_angles(float(t))
            for foot in FEET:
                for k, name in enumerate(("hip", "knee", "ankle")):
                    worst[name] = max(worst[name], abs(float(gait[foot][k] - data[foot][k])))
        return worst
