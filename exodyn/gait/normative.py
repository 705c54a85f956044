r"""Normative sagittal joint angles over a stride, mapped to the model's joints (docs/gait.md).

The packaged CSV (``data/opensim_normal_gait.csv``, its source and licence in its header) holds
the right leg's angles over a normalised stride in OpenSim's conventions (degrees): pelvis tilt,
hip flexion f (flexion +), knee angle k (flexion -), ankle angle a (dorsiflexion +). Every
rotation is about the lateral axis, so with the back segment along the pelvis the stance
convention's joints are

.. math::
    q_3 = -f, \quad q_2 = -k, \quad q_1 = \pi/2 - a,

and the segments' absolute angles (from +x, counter-clockwise) theta_2 = pi/2 + tilt + f (knee
to hip), theta_1 = theta_2 - q_2 (ankle to knee), foot angle phi = theta_1 - q_1. The left leg
is the right one delayed by half a stride (a symmetric gait). The angles are interpolated by a
periodic cubic spline (C2; the 100 % row, within 1.2 deg of the 0 % row, is replaced by it).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import ParameterError
from .parametric import FEET

__all__ = ["NormativeAngles", "load_normative_angles", "DEFAULT_NORMATIVE_FILE"]

#: The packaged normative angles (source and licence in the file's header).
DEFAULT_NORMATIVE_FILE = Path(__file__).resolve().parent / "data" / "opensim_normal_gait.csv"
_COLUMNS = ("percent", "pelvis_tilt", "hip_flexion", "knee_angle", "ankle_angle")


def load_normative_angles(path: str | Path | None = None) -> dict[str, np.ndarray]:
    """The CSV's columns (``percent`` in %, the angles in degrees as written; ``#`` lines are
    comments). The percent column must rise from 0 to 100."""
    p = Path(path) if path is not None else DEFAULT_NORMATIVE_FILE
    if not p.is_file():
        raise ParameterError(f"normative gait file not found: {p}")
    lines = [ln for ln in p.read_text(encoding="utf-8").splitlines() if ln and ln[0] != "#"]
    head = [h.strip() for h in lines[0].split(",")]
    if tuple(head) != _COLUMNS:
        raise ParameterError(f"{p}: columns {head}, expected {list(_COLUMNS)}")
    try:
        rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    except ValueError as exc:
        raise ParameterError(f"{p}: a value is not a number ({exc})") from exc
    pc = rows[:, 0]
    if rows.shape[0] < 8 or pc[0] != 0.0 or pc[-1] != 100.0 or np.any(np.diff(pc) <= 0):
        raise ParameterError(f"{p}: percent must rise from 0 to 100 over at least 8 rows")
    return {c: rows[:, i] for i, c in enumerate(_COLUMNS)}


class NormativeAngles:
    """The normative joint angles of both legs as functions of time over a stride of period
    ``period`` (s), t = 0 at the right heel strike (module docstring)."""

    def __init__(self, period: float = 1.2, path: str | Path | None = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ParameterError(f"period = {period!r} s must be a positive number")
        self.period = float(period)
        data = load_normative_angles(path)
        self.source = str(path if path is not None else DEFAULT_NORMATIVE_FILE)
        deg = math.pi / 180.0
        tau = data["percent"] / 100.0 * self.period
        th2 = math.pi / 2 + (data["pelvis_tilt"] + data["hip_flexion"]) * deg

        def spline(y: np.ndarray) -> CubicSpline:
            y = np.array(y, dtype=float)
            y[-1] = y[0]  # the 100 % row is the next stride's 0 %: periodic
            return CubicSpline(tau, y, bc_type="periodic")

        self._q = (
            spline(-data["hip_flexion"] * deg),
            spline(-data["knee_angle"] * deg),
            spline(math.pi / 2 - data["ankle_angle"] * deg),
        )
        self._th2 = spline(th2)

    def _x(self, foot: str, t: float) -> float:
        if foot not in FEET:
            raise ParameterError(f"foot = {foot!r}; expected one of {', '.join(FEET)}")
        return (float(t) - (0.5 * self.period if foot == "left" else 0.0)) % self.period

    def joint_angles(self, t: float, derivative: int = 0) -> dict[str, np.ndarray]:
        """Per foot, [hip q3, knee q2, ankle q1] (rad) at t (s), or their ``derivative``-th
        time derivative (0, 1 or 2; rad/s, rad/s^2)."""
        if derivative not in (0, 1, 2):
            raise ParameterError(f"derivative = {derivative!r}; expected 0, 1 or 2")
        return {f: np.array([float(q(self._x(f, t), derivative)) for q in self._q]) for f in FEET}

    def segment_angles(self, t: float) -> dict[str, np.ndarray]:
        """Per foot, the absolute angles [theta_1 shank, theta_2 thigh, phi foot] (rad) at t."""
        out = {}
        for f in FEET:
            x = self._x(f, t)
            th2 = float(self._th2(x))
            q3, q2, q1 = (float(q(x)) for q in self._q)
            th1 = th2 - q2
            out[f] = np.array([th1, th2, th1 - q1])
        return out
