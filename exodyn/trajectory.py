"""Prescribed trajectories: the human's back target x_h(t) and the wearer's posture x_ezd(t).

Each trajectory gives position, velocity and acceleration at a time t (s), analytically, so
that the plant and the closed-form oracles see the same signal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ParameterError

__all__ = ["Trajectory", "SinusoidTrajectory", "SampledTrajectory"]


class Trajectory:
    """Base class: ``evaluate(t) -> (position, velocity, acceleration)``, each of shape (dim,)."""

    dim: int

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    def describe(self) -> dict:  # pragma: no cover
        raise NotImplementedError


@dataclass(frozen=True)
class SinusoidTrajectory(Trajectory):
    """x(t) = offset + sum_k amplitude_k sin(omega_k t + phase_k), per component.

    ``offset`` (dim,), and for each of n terms ``amplitude`` (n, dim), ``omega`` (n,) rad/s and
    ``phase`` (n,) rad.
    """

    offset: tuple[float, ...]
    amplitude: tuple[tuple[float, ...], ...] = ()
    omega: tuple[float, ...] = ()
    phase: tuple[float, ...] = ()
    _arr: tuple = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        off = np.atleast_1d(np.asarray(self.offset, dtype=float))
        amp = (
            np.asarray(self.amplitude, dtype=float).reshape(-1, off.size)
            if len(self.amplitude)
            else np.zeros((0, off.size))
        )
        om = np.asarray(self.omega, dtype=float).reshape(-1)
        ph = np.asarray(self.phase, dtype=float).reshape(-1)
        if not (amp.shape[0] == om.size == ph.size):
            raise ParameterError(
                f"sinusoid trajectory: amplitude has {amp.shape[0]} terms, omega {om.size}, "
                f"phase {ph.size}; they must agree"
            )
        for name, arr in (("offset", off), ("amplitude", amp), ("omega", om), ("phase", ph)):
            if not np.all(np.isfinite(arr)):
                raise ParameterError(
                    f"sinusoid trajectory: {name} must be finite, got {arr.tolist()}"
                )
        object.__setattr__(self, "_arr", (off, amp, om, ph))
        object.__setattr__(self, "dim", off.size)

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(offset (dim,), amplitude (n, dim), omega (n,) rad/s, phase (n,) rad) as float
        arrays, the form :meth:`evaluate` computes with."""
        return self._arr

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        off, amp, om, ph = self._arr
        if om.size == 0:
            z = np.zeros_like(off)
            return off.copy(), z, z.copy()
        arg = om * t + ph
        s, c = np.sin(arg), np.cos(arg)
        pos = off + s @ amp
        vel = (om * c) @ amp
        acc = -(om * om * s) @ amp
        return pos, vel, acc

    def describe(self) -> dict:
        off, amp, om, ph = self._arr
        return {
            "kind": "sinusoids",
            "offset": off.tolist(),
            "amplitude": amp.tolist(),
            "omega": om.tolist(),
            "phase": ph.tolist(),
        }


class SampledTrajectory(Trajectory):
    """A trajectory from samples (e.g. a CSV file), interpolated by a C2 cubic spline.

    Outside the sample range the trajectory is held at its end values with zero derivatives.
    """

    def __init__(self, times: np.ndarray, values: np.ndarray, source: str = "<samples>") -> None:
        from scipy.interpolate import CubicSpline

        t = np.asarray(times, dtype=float)
        v = np.asarray(values, dtype=float)
        if v.ndim == 1:
            v = v[:, None]
        if t.ndim != 1 or t.size < 4 or v.shape[0] != t.size:
            raise ParameterError(
                f"{source}: need at least 4 samples with one time per row, got times {t.shape} "
                f"and values {v.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ParameterError(f"{source}: samples must be finite (no NaN or inf)")
        if np.any(np.diff(t) <= 0):
            raise ParameterError(f"{source}: sample times must be strictly increasing")
        self.source = source
        self.dim = v.shape[1]
        self._t = t
        self._v = v
        self._spline = CubicSpline(t, v, axis=0, bc_type="natural")
        self._d1 = self._spline.derivative(1)
        self._d2 = self._spline.derivative(2)

    @classmethod
    def from_csv(cls, path: str | Path, columns: list[str]) -> SampledTrajectory:
        """Read a CSV with a header; column ``t`` (s) and the named value columns."""
        p = Path(path)
        if not p.is_file():
            raise ParameterError(f"trajectory CSV not found: {p}")
        try:
            data = np.genfromtxt(p, delimiter=",", names=True)
        except Exception as exc:
            raise ParameterError(f"{p}: could not read CSV: {exc}") from exc
        names = data.dtype.names or ()
        for col in ["t", *columns]:
            if col not in names:
                raise ParameterError(f"{p}: missing column '{col}'; found {list(names)}")
        return cls(data["t"], np.column_stack([data[c] for c in columns]), source=str(p))

    @property
    def times(self) -> np.ndarray:
        """Sample times (s), shape (n,)."""
        return self._t

    @property
    def values(self) -> np.ndarray:
        """Sample values, shape (n, dim)."""
        return self._v

    @property
    def splines(self) -> tuple[object, object, object]:
        """The natural cubic spline of the samples and its first and second derivatives
        (scipy piecewise polynomials: breakpoints ``x``, coefficients ``c``)."""
        return self._spline, self._d1, self._d2

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if t <= self._t[0] or t >= self._t[-1]:
            end = self._v[0] if t <= self._t[0] else self._v[-1]
            z = np.zeros(self.dim)
            return end.copy(), z, z.copy()
        return self._spline(t), self._d1(t), self._d2(t)

    def describe(self) -> dict:
        return {
            "kind": "samples",
            "source": self.source,
            "t": self._t.tolist(),
            "values": self._v.tolist(),
        }
