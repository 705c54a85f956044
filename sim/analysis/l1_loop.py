r"""The linear L1 loop of one cylinder (docs/realistic_plant.md): its poles, margins and the
spool it needs.

Linearised with the nominal model inverted exactly, the low level of Eq. (23) is a proportional
gain :math:`K_4 \beta_e/\beta_{e,min}` (1/s) plus the :math:`\Delta_{4an}` adaptation
:math:`\Gamma_3` (1/s²) as an integral updated after its use, acting on the force integrator
with zero-order hold at the control period :math:`t_s`, behind the spool's second-order lag
(:math:`\omega_v, \zeta_v`; none for an ideal valve):

.. math::

    L(z) = \Big(K_4 \frac{\beta_e}{\beta_{e,min}} + \frac{\Gamma_{3,\Delta} t_s}{z - 1}\Big)
        P(z), \qquad P(z) = \mathcal{Z}\Big\{\frac{1 - e^{-s t_s}}{s}
        \frac{\omega_v^2}{s (s^2 + 2\zeta_v\omega_v s + \omega_v^2)}\Big\}

(:math:`P(z) = t_s / (z - 1)` without the spool). :class:`L1Loop` holds the loop's parameters
once; the study (:mod:`sim.batch.study`) and ``exodyn tune --hydraulics``
(:mod:`sim.analysis.rule_hydraulics`) ask it for the closed-loop pole radius, the crossover and
phase margin, the slowest stable spool and the gain factor a given spool needs. The two roots
(where the pole radius crosses 1, as a continuous function of the spool bandwidth or of the
gain factor, and where :math:`|L| = 1`) are found with Brent's method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from exodyn.errors import ParameterError

__all__ = ["L1Loop", "LoopMargins"]

#: Relative tolerance of the roots in log space (Brent's method).
_XTOL = 1e-14


@dataclass(frozen=True)
class LoopMargins:
    """Crossover frequency (rad/s) and phase margin (rad) of the linear L1 loop."""

    crossover: float
    phase_margin: float

    @property
    def phase_margin_deg(self) -> float:
        """The phase margin in degrees."""
        return math.degrees(self.phase_margin)


@dataclass(frozen=True)
class L1Loop:
    """The linear L1 loop of one cylinder (module docstring).

    Attributes:
        K4: Low-level force-loop gain of Eq. (23), 1/s.
        beta_ratio: beta_e / beta_emin (Eq. 25), dimensionless.
        Gamma3: Adaptation rate of Delta_4an (Eq. 23), 1/s².
        dt: Control period t_s, s.
        valve_bandwidth: Spool bandwidth omega_v, rad/s; None or 0 for an ideal valve.
        valve_damping: Spool damping ratio zeta_v.
    """

    K4: float
    beta_ratio: float
    Gamma3: float
    dt: float
    valve_bandwidth: float | None = None
    valve_damping: float = 0.7

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ParameterError(f"dt = {self.dt!r} s must be > 0 and finite")

    @property
    def has_spool(self) -> bool:
        """A spool lag is modelled (``valve_bandwidth`` > 0)."""
        return self.valve_bandwidth is not None and self.valve_bandwidth > 0.0

    def with_valve(self, valve_bandwidth: float | None) -> L1Loop:
        """The same loop behind a spool of ``valve_bandwidth`` rad/s (None: ideal valve)."""
        return replace(self, valve_bandwidth=valve_bandwidth)

    def scaled(self, factor: float, scale_gamma: bool = True) -> L1Loop:
        """The loop with K4 times ``factor`` and Gamma3 times ``factor``² (its bandwidth scaled
        by ``factor``, the same shape) when ``scale_gamma``; else Gamma3 alone times
        ``factor``."""
        if scale_gamma:
            return replace(self, K4=self.K4 * factor, Gamma3=self.Gamma3 * factor * factor)
        return replace(self, Gamma3=self.Gamma3 * factor)

    def polynomials(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator (in z, highest power first) of L(z) = C(z) P(z)."""
        dt = self.dt
        if not self.has_spool:
            num_p, den_p = np.array([dt]), np.array([1.0, -1.0])
        else:
            from scipy.signal import cont2discrete

            w, zeta = float(self.valve_bandwidth), float(self.valve_damping)  # type: ignore[arg-type]
            numd, den_p, _ = cont2discrete(
                ([w * w], [1.0, 2.0 * zeta * w, w * w, 0.0]), dt, method="zoh"
            )
            num_p = np.trim_zeros(np.atleast_1d(np.squeeze(numd)), "f")
        # C(z) = K4 beta_ratio + Gamma3 dt / (z - 1) = (kp z - kp + Gamma3 dt) / (z - 1)
        kp = self.K4 * self.beta_ratio
        num_c, den_c = np.array([kp, self.Gamma3 * dt - kp]), np.array([1.0, -1.0])
        return np.polymul(num_c, num_p), np.polymul(den_c, den_p)

    def response(self, omega: np.ndarray | float) -> np.ndarray:
        """L(e^{j omega t_s}) at the frequencies ``omega`` (rad/s), shape (N,)."""
        num, den = self.polynomials()
        z = np.exp(1j * np.atleast_1d(np.asarray(omega, dtype=float)) * self.dt)
        return np.polyval(num, z) / np.polyval(den, z)

    def pole_radius(self) -> float:
        """Largest |z| of the closed loop's poles (roots of den + num of L): < 1 is stable."""
        num, den = self.polynomials()
        return float(np.max(np.abs(np.roots(np.polyadd(den, num)))))

    @property
    def stable(self) -> bool:
        """The closed loop's poles lie inside the unit circle."""
        return self.pole_radius() < 1.0

    def margins(self) -> LoopMargins:
        """Crossover (the first |L| = 1 from low frequency below the Nyquist frequency pi/t_s,
        bracketed on a grid and refined by Brent's method on log|L|) and phase margin
        pi + arg L there (arg unwrapped from low frequency, where L is a double integrator:
        arg = -pi)."""
        from scipy.optimize import brentq

        nyq = math.pi / self.dt
        grid = np.geomspace(nyq * 1e-4, nyq * 0.999, 4000)
        resp = self.response(grid)
        below = np.nonzero(np.abs(resp) < 1.0)[0]
        if below.size == 0 or below[0] == 0:
            raise ParameterError("the L1 loop has no gain crossover below the Nyquist frequency")
        i = int(below[0])

        def log_gain(log_w: float) -> float:
            return float(np.log(np.abs(self.response(math.exp(log_w))[0])))

        wc = math.exp(brentq(log_gain, math.log(grid[i - 1]), math.log(grid[i]), xtol=_XTOL))
        phase = np.unwrap(np.angle(np.append(resp[:i], self.response(wc))))
        return LoopMargins(wc, math.pi + float(phase[-1]))

    def slowest_stable_valve(self, bounds: tuple[float, float] = (1.0, 1e6)) -> float:
        """The spool bandwidth omega_v (rad/s) below which this loop (its gains, its
        ``valve_damping``) is unstable: where the largest closed-loop pole radius, continuous in
        omega_v, crosses 1 (the phase margin vanishes), by Brent's method in log(omega_v);
        ``bounds[0]`` when even that spool is stable."""
        from scipy.optimize import brentq

        lo, hi = math.log(bounds[0]), math.log(bounds[1])

        def excess(log_w: float) -> float:
            return self.with_valve(math.exp(log_w)).pole_radius() - 1.0

        if excess(hi) >= 0.0:
            raise ParameterError("the L1 loop is unstable even with the fastest spool")
        if excess(lo) < 0.0:
            return bounds[0]
        return math.exp(brentq(excess, lo, hi, xtol=_XTOL))

    def gain_factor_for_valve(
        self, valve_bandwidth: float | None, scale_gamma: bool = True
    ) -> float | None:
        """The largest factor f <= 1 that keeps the loop stable behind a spool of
        ``valve_bandwidth``: on K4 (equivalently on beta_e/beta_emin, which enters as a
        product with it) with Gamma3 scaled by f² when ``scale_gamma``, else on Gamma3 alone
        (:meth:`scaled`); 1 when the loop is stable as it is, None when no f in [1e-6, 1] is.
        The boundary is the root of the pole radius minus 1 in log f (Brent's method)."""
        from scipy.optimize import brentq

        loop = self.with_valve(valve_bandwidth)

        def excess(log_f: float) -> float:
            return loop.scaled(math.exp(log_f), scale_gamma).pole_radius() - 1.0

        if excess(0.0) < 0.0:
            return 1.0
        lo = math.log(1e-6)
        if excess(lo) >= 0.0:
            return None
        return math.exp(brentq(excess, lo, 0.0, xtol=_XTOL))
