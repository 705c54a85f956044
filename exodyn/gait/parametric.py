"""The wearer's parametric gait: back pose, feet and joint angles over time (docs/design.md §10.2).

Sagittal plane, x forward, y up, ground at y = 0, angles from +x counter-clockwise (rad).
Schedule (T the stride period, d the duty factor, L the step length): t = 0 is the right foot's
touch-down (start of a double support, right leading); the left foot lifts off at (d - 1/2) T and
touches down at T/2; the right lifts off at d T and touches down at T. A foot on the ground is
flat (angle 0) and fixed; the right foot's k-th stance is at x = 2 L k, the left's at
x = 2 L k - L (before T/2) and 2 L k + L (after). A swing sole moves 2 L forward on the
minimum-jerk curve (s = swing time fraction)

.. math::
    x = x_{lo} + 2 L (10 s^3 - 15 s^4 + 6 s^5), \\quad y = c \\, 64 s^3 (1 - s)^3,

flat throughout, so its velocity and acceleration are zero at lift-off and touch-down. The hip
H moves at the constant speed v = 2 L / T, horizontally at the feet's midpoint at
mid-double-support (hence exactly above the stance ankle at mid-single-support), at the height

.. math::
    y_H = h_a + h - a (1 - \\cos(4 \\pi (t - t_m) / T)), \\quad t_m = d T / 2,

(h the hip height above the ankles at mid-stance, a the back oscillation, lowest in double
support). The back angle is theta = theta_0 + a_theta cos(4 pi (t - t_m) / T) and the back
contact point B = H - l_b (cos theta, sin theta). The joint angles follow by closed-form
inverse kinematics, knee in front of the ankle-hip line (q2 > 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..config import from_mapping, param, read_toml, validate_instance
from ..errors import ParameterError

__all__ = [
    "GaitError",
    "GaitParams",
    "GaitSample",
    "GaitBase",
    "Gait",
    "load_gait",
    "leg_inverse_kinematics",
    "ankle_from_sole",
    "FEET",
    "JOINTS",
    "MIN_KNEE_ANGLE",
    "DEFAULT_GAIT_FILE",
]

#: The feet, in the order of every per-foot dict.
FEET = ("left", "right")
#: The joints of a leg, in the order of :meth:`GaitBase.joint_angles` (hip q3, knee q2, ankle q1).
JOINTS = ("hip", "knee", "ankle")
#: A knee straighter than this (rad, 10 degrees) is refused (det J = l1 l2 sin q2 -> 0).
MIN_KNEE_ANGLE = math.radians(10.0)
#: The packaged defaults (a ``[gait]`` table).
DEFAULT_GAIT_FILE = Path(__file__).resolve().parent.parent / "params" / "gait.toml"


class GaitError(ParameterError):
    """A gait leaves the leg's reach or straightens a knee below 10 degrees."""


@dataclass(frozen=True)
class GaitParams:
    """Parameters of the parametric gait (docs/design.md §10.2; SI units, angles in rad).

    The hip height ``hip_height`` (hip above the stance ankle at mid-stance) is the primary
    vertical parameter; the back height follows from it and the back angle.
    """

    stride_period: float = param(1.2, lo=0.2, hi=10.0, unit="s")
    duty_factor: float = param(0.6, lo=0.0, hi=0.95, lo_open=True)
    step_length: float = param(0.45, lo=0.0, hi=1.5, lo_open=True, unit="m")
    clearance: float = param(0.05, lo=0.0, hi=0.3, lo_open=True, unit="m")
    hip_height: float = param(0.80, lo=0.05, hi=2.0, unit="m")
    back_oscillation: float = param(0.015, lo=0.0, hi=0.2, unit="m")
    back_angle: float = param(-math.pi / 2 - 0.1, lo=-math.pi, hi=0.0, unit="rad")
    back_angle_amplitude: float = param(0.0, lo=0.0, hi=0.5, unit="rad")
    back_length: float = param(0.30, lo=0.0, hi=2.0, lo_open=True, unit="m")
    thigh_length: float = param(0.43, lo=0.0, hi=2.0, lo_open=True, unit="m")
    shank_length: float = param(0.43, lo=0.0, hi=2.0, lo_open=True, unit="m")
    ankle_height: float = param(0.08, lo=0.0, hi=0.5, lo_open=True, unit="m")
    heel_length: float = param(0.05, lo=0.0, hi=0.5, unit="m")
    toe_length: float = param(0.17, lo=0.0, hi=0.5, unit="m")

    def __post_init__(self) -> None:
        validate_instance(self, "GaitParams")
        if self.duty_factor <= 0.5:
            raise ParameterError(
                f"key 'duty_factor' = {self.duty_factor!r} must be > 0.5: a duty factor <= 0.5 "
                "leaves no double support; allowed (0.5, 0.95]"
            )


class GaitSample(NamedTuple):
    """The gait at one time, world frame, SI. ``back``: rows (pose, rate, acceleration) of
    (x_B, y_B, theta); ``sole``: per foot, rows of (x_S, y_S, angle); ``ankle``: per foot, rows
    of the ankle (strap) point (x_A, y_A); ``mode``: 0 double support, 1 left support, 2 right
    support."""

    t: float
    back: np.ndarray
    sole: dict[str, np.ndarray]
    ankle: dict[str, np.ndarray]
    on_ground: dict[str, bool]
    mode: int


# --- helpers -------------------------------------------------------------------------------


def minimum_jerk(s: float) -> tuple[float, float, float]:
    """m(s) = 10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives in s (m(0)=0, m(1)=1)."""
    return (
        s**3 * (10.0 - 15.0 * s + 6.0 * s * s),
        30.0 * s * s * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


def bump(s: float) -> tuple[float, float, float]:
    """b(s) = 64 s^3 (1 - s)^3 (b(1/2) = 1) and its first two derivatives in s."""
    u = 1.0 - s
    return (
        64.0 * s**3 * u**3,
        192.0 * s * s * u * u * (u - s),
        384.0 * s * u * (u * u - 3.0 * s * u + s * s),
    )


def ankle_from_sole(sole: np.ndarray, ankle_height: float) -> np.ndarray:
    """Ankle point A = S + R(phi) (0, h_a) with its rate and acceleration, (3, 2), from the sole
    rows (pose, rate, acc) of (x_S, y_S, phi) (m, rad; docs/design.md §10.1 foot frame).

    .. math::
        \\dot A = \\dot S + \\dot\\phi \\, E R a, \\quad
        \\ddot A = \\ddot S + \\ddot\\phi \\, E R a - \\dot\\phi^2 R a,

    E the 90-degree rotation, a = (0, h_a)."""
    phi, dphi, ddphi = sole[0, 2], sole[1, 2], sole[2, 2]
    ra = ankle_height * np.array([-math.sin(phi), math.cos(phi)])  # R(phi) (0, h_a)
    era = np.array([-ra[1], ra[0]])
    out = np.empty((3, 2))
    out[0] = sole[0, :2] + ra
    out[1] = sole[1, :2] + dphi * era
    out[2] = sole[2, :2] + ddphi * era - dphi * dphi * ra
    return out


def _pose_text(hip: np.ndarray, ankle: np.ndarray) -> str:
    return (
        f"hip ({hip[0]:.4f}, {hip[1]:.4f}) m, ankle ({ankle[0]:.4f}, {ankle[1]:.4f}) m, "
        f"distance {float(np.hypot(*(hip - ankle))):.4f} m"
    )


def leg_inverse_kinematics(
    hip: np.ndarray,
    ankle: np.ndarray,
    shank_length: float,
    thigh_length: float,
    t: float = math.nan,
    foot: str = "",
) -> tuple[float, float]:
    """Shank absolute angle th1 (ankle -> knee) and knee q2 = th2 - th1 > 0 (rad) of a leg
    from its hip and ankle positions (m), knee in front of the ankle-hip line:

    .. math::
        q_2 = \\arccos\\frac{d^2 - l_1^2 - l_2^2}{2 l_1 l_2}, \\quad
        \\theta_1 = \\operatorname{atan2}(D_y, D_x) - \\operatorname{atan2}(l_2 \\sin q_2,
        l_1 + l_2 \\cos q_2),

    D = H - A, d = |D|. Raises :class:`GaitError` (naming the time, the leg and the pose) when
    d leaves [|l1 - l2|, l1 + l2]."""
    l1, l2 = shank_length, thigh_length
    dx, dy = float(hip[0] - ankle[0]), float(hip[1] - ankle[1])
    d = math.hypot(dx, dy)
    if d > l1 + l2 or d < abs(l1 - l2):
        raise GaitError(
            f"t = {t:.4f} s, {foot} leg: out of reach ({_pose_text(hip, ankle)}; reach "
            f"[{abs(l1 - l2):.4f}, {l1 + l2:.4f}] m)"
        )
    c = (d * d - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q2 = math.acos(min(1.0, max(-1.0, c)))
    th1 = math.atan2(dy, dx) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return th1, q2


def _wrap(a: float) -> float:
    """An angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


# --- the interface shared by the parametric and the normative gait ------------------------


class GaitBase:
    """What every gait offers from its :meth:`sample` and its schedule (docs/design.md §10.2):
    events, joint angles and rates, the reach / straight-knee check, the joint range.

    Subclasses set ``params`` (a :class:`GaitParams`, for the schedule and segment lengths),
    ``period`` (s), ``speed`` (m/s) and implement :meth:`sample`."""

    params: GaitParams
    period: float
    speed: float

    def sample(self, t: float) -> GaitSample:  # pragma: no cover - abstract
        raise NotImplementedError

    # schedule ------------------------------------------------------------------------------
    def _stance_windows(self) -> dict[str, tuple[float, float]]:
        """Each foot's stance [touch-down, lift-off) in stride time, the lift-off possibly past T."""
        T, d = self.period, self.params.duty_factor
        return {"right": (0.0, d * T), "left": (0.5 * T, 0.5 * T + d * T)}

    def on_ground(self, t: float) -> dict[str, bool]:
        """Per foot, on the ground at t by the schedule (stance = [touch-down, lift-off))."""
        T = self.period
        out = {}
        for foot, (a, b) in self._stance_windows().items():
            tau = (t - a) % T
            out[foot] = bool(tau < b - a)
        return out

    @staticmethod
    def _mode(on: Mapping[str, bool]) -> int:
        if on["left"] and on["right"]:
            return 0
        return 1 if on["left"] else 2

    def events(self, t_end: float) -> list[tuple[float, str, str]]:
        """(time, "touch-down" | "lift-off", foot) of every event in [0, t_end], in time order
        (t = 0 is the right foot's touch-down)."""
        T = self.period
        out = []
        k = -1  # a lift-off of the stride before t = 0 may fall in the first stride
        while k * T <= t_end + 1e-12:
            for foot, (a, b) in self._stance_windows().items():
                for tt, kind in ((a, "touch-down"), (b, "lift-off")):
                    time = k * T + tt
                    if -1e-12 <= time <= t_end + 1e-12:
                        out.append((max(time, 0.0), kind, foot))
            k += 1
        return sorted(out)

    # kinematics ----------------------------------------------------------------------------
    def _hip_from_back(self, back: np.ndarray) -> np.ndarray:
        """Hip H = B + l_b (cos theta, sin theta) with rate and acceleration, (3, 2)."""
        lb = self.params.back_length
        th, dth, ddth = back[:, 2]
        c = np.array([math.cos(th), math.sin(th)])
        e = np.array([-c[1], c[0]])
        return np.array(
            [
                back[0, :2] + lb * c,
                back[1, :2] + lb * dth * e,
                back[2, :2] + lb * (ddth * e - dth * dth * c),
            ]
        )

    def hip(self, t: float) -> np.ndarray:
        """Hip point, rows (pose, rate, acceleration) of (x_H, y_H), (3, 2)."""
        return self._hip_from_back(self.sample(t).back)

    def joint_angles_and_rates(self, t: float) -> dict[str, np.ndarray]:
        """Per foot, (2, 3): rows (angles, rates) of [hip q3, knee q2, ankle q1] (rad, rad/s),
        the rates analytic: from D = H - A, dD/dt = l1 E e1 dth1 + l2 E e2 dth2 (a 2x2 solve),
        dq2 = dth2 - dth1, dq3 = dtheta - dth2, dq1 = dth1 - dphi."""
        p = self.params
        l1, l2 = p.shank_length, p.thigh_length
        s = self.sample(t)
        hip = self._hip_from_back(s.back)
        out = {}
        for foot in FEET:
            ankle = s.ankle[foot]
            th1, q2 = leg_inverse_kinematics(hip[0], ankle[0], l1, l2, t, foot)
            th2 = th1 + q2
            th3 = s.back[0, 2] + math.pi
            m = np.array(
                [
                    [-l1 * math.sin(th1), -l2 * math.sin(th2)],
                    [l1 * math.cos(th1), l2 * math.cos(th2)],
                ]
            )
            dth1, dth2 = np.linalg.solve(m, hip[1] - ankle[1])
            phi, dphi = s.sole[foot][0, 2], s.sole[foot][1, 2]
            out[foot] = np.array(
                [
                    [_wrap(th3 - th2), q2, _wrap(th1 - phi)],
                    [s.back[1, 2] - dth2, dth2 - dth1, dth1 - dphi],
                ]
            )
        return out

    def joint_angles(self, t: float) -> dict[str, np.ndarray]:
        """Per foot, [hip q3, knee q2, ankle q1] (rad) by inverse kinematics of the sampled hip
        and ankle: th1 and q2 from :func:`leg_inverse_kinematics`, th2 = th1 + q2,
        th3 = theta + pi, q3 = th3 - th2, q1 = th1 - phi (phi the foot angle)."""
        return {k: v[0] for k, v in self.joint_angles_and_rates(t).items()}

    def joint_rates(self, t: float) -> dict[str, np.ndarray]:
        """Per foot, d/dt [q3, q2, q1] (rad/s), analytic (see :meth:`joint_angles_and_rates`)."""
        return {k: v[1] for k, v in self.joint_angles_and_rates(t).items()}

    def _times(self, t_end: float | None, step: float) -> np.ndarray:
        if not (math.isfinite(step) and step > 0.0):
            raise ParameterError(f"step = {step!r} s must be a positive number")
        end = self.period if t_end is None else float(t_end)
        if not (math.isfinite(end) and end >= 0.0):
            raise ParameterError(f"t_end = {t_end!r} s must be a finite number >= 0")
        n = int(math.ceil(end / step - 1e-9))
        return np.append(np.arange(n) * step, end)

    def check(self, t_end: float | None = None, step: float = 1e-3) -> None:
        """Refuse the gait (:class:`GaitError`, naming the time, the leg and the pose) if at any
        sampled time in [0, t_end] (default one stride) a leg leaves its reach or a knee is
        straighter than 10 degrees (q2 < :data:`MIN_KNEE_ANGLE`)."""
        p = self.params
        for t in self._times(t_end, step):
            s = self.sample(float(t))
            hip = self._hip_from_back(s.back)[0]
            for foot in FEET:
                ankle = s.ankle[foot][0]
                _, q2 = leg_inverse_kinematics(
                    hip, ankle, p.shank_length, p.thigh_length, float(t), foot
                )
                if q2 < MIN_KNEE_ANGLE:
                    raise GaitError(
                        f"t = {t:.4f} s, {foot} leg: knee too straight, q2 = "
                        f"{math.degrees(q2):.2f} deg < {math.degrees(MIN_KNEE_ANGLE):.0f} deg "
                        f"({_pose_text(hip, ankle)})"
                    )

    def joint_range(self, step: float = 1e-3) -> dict[str, tuple[float, float]]:
        """(min, max) in rad of each leg's joints over one stride, keys "left.hip",
        "left.knee", "left.ankle", "right.hip", ... (the plant checks its strokes against it)."""
        qs = {f: [] for f in FEET}
        for t in self._times(None, step):
            for foot, q in self.joint_angles(float(t)).items():
                qs[foot].append(q)
        out = {}
        for foot in FEET:
            a = np.array(qs[foot])
            for j, name in enumerate(JOINTS):
                out[f"{foot}.{name}"] = (float(a[:, j].min()), float(a[:, j].max()))
        return out


# --- the parametric gait ------------------------------------------------------------------


class Gait(GaitBase):
    """The parametric gait of :class:`GaitParams` (module docstring, docs/design.md §10.2).

    ``check=True`` (default) refuses, on construction, a gait that leaves the reach or
    straightens a knee over one stride (:meth:`GaitBase.check`)."""

    def __init__(self, params: GaitParams | None = None, *, check: bool = True) -> None:
        self.params = params if params is not None else GaitParams()
        p = self.params
        self.period = p.stride_period
        self.speed = 2.0 * p.step_length / p.stride_period
        if check:
            self.check()

    def _sole(self, foot: str, t: float) -> tuple[np.ndarray, bool]:
        """Sole rows (pose, rate, acc) of (x_S, y_S, angle) and whether the foot is on the
        ground, from the schedule (module docstring)."""
        p = self.params
        T, d, L = self.period, p.duty_factor, p.step_length
        k = math.floor(t / T)
        tau = t - k * T
        out = np.zeros((3, 3))
        if foot == "right":
            lift, land, x0 = d * T, T, 2.0 * L * k
        else:
            lift, land, x0 = (d - 0.5) * T, 0.5 * T, 2.0 * L * k - L
            if tau >= land:
                out[0, 0] = x0 + 2.0 * L
                return out, True
        if tau < lift:
            out[0, 0] = x0
            return out, True
        dur = land - lift
        s = (tau - lift) / dur
        m = minimum_jerk(s)
        b = bump(s)
        out[:, 0] = (x0 + 2.0 * L * m[0], 2.0 * L * m[1] / dur, 2.0 * L * m[2] / dur**2)
        c = p.clearance
        out[:, 1] = (c * b[0], c * b[1] / dur, c * b[2] / dur**2)
        return out, False

    def sample(self, t: float) -> GaitSample:
        """The gait at time t (s; periodic in T with x advancing 2 L per stride)."""
        t = float(t)
        if not math.isfinite(t):
            raise ParameterError(f"t = {t!r} s must be a finite number")
        p = self.params
        T, d, L = self.period, p.duty_factor, p.step_length
        w = 4.0 * math.pi / T
        tm = 0.5 * d * T
        t_ds = 0.5 * (d - 0.5) * T
        ph = w * (t - tm)
        c, s_ = math.cos(ph), math.sin(ph)
        a = p.back_oscillation
        hip = np.array(
            [
                [-0.5 * L + self.speed * (t - t_ds), p.ankle_height + p.hip_height - a * (1 - c)],
                [self.speed, -a * w * s_],
                [0.0, -a * w * w * c],
            ]
        )
        at = p.back_angle_amplitude
        theta = np.array([p.back_angle + at * c, -at * w * s_, -at * w * w * c])
        lb = p.back_length
        ct = np.array([math.cos(theta[0]), math.sin(theta[0])])
        et = np.array([-ct[1], ct[0]])
        back = np.empty((3, 3))
        back[0, :2] = hip[0] - lb * ct
        back[1, :2] = hip[1] - lb * theta[1] * et
        back[2, :2] = hip[2] - lb * (theta[2] * et - theta[1] ** 2 * ct)
        back[:, 2] = theta
        sole, ankle, on = {}, {}, {}
        for foot in FEET:
            sole[foot], on[foot] = self._sole(foot, t)
            ankle[foot] = ankle_from_sole(sole[foot], p.ankle_height)
        return GaitSample(t, back, sole, ankle, on, self._mode(on))


def load_gait(
    path: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
    *,
    check: bool = True,
) -> Gait:
    """A :class:`Gait` from the ``[gait]`` table of a TOML file (default the packaged
    ``exodyn/params/gait.toml``), with ``overrides`` (keys of :class:`GaitParams`) applied on
    top; an error names the file, the key, the value and the allowed range."""
    p = Path(path) if path is not None else DEFAULT_GAIT_FILE
    data = read_toml(p)
    if "gait" not in data:
        raise ParameterError(f"{p}: no [gait] table")
    table = dict(data["gait"])
    source = str(p)
    if overrides:
        table.update(overrides)
        source = f"{p} (with overrides {', '.join(sorted(overrides))})"
    return Gait(from_mapping(GaitParams, table, source, "gait"), check=check)
