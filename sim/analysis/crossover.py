r"""Where two controllers' force curves cross: closed forms and interpolation in a sweep grid.

With ideal sensors and fast inner loops the back follows the inferred intent and the high level
alone sets the interaction force (docs/design.md §6): per axis, for the wearer's motion
:math:`x_h = A \sin(\omega t + \varphi)` and an interface spring :math:`K`,

.. math::

    F_\mathrm{FARC} = \frac{K s^2}{s^2 + K K_1 s + K \Gamma_1} x_h, \qquad
    F_\mathrm{FSMC} = \frac{K s}{s + K K_1} x_h,

so the steady amplitudes are

.. math::

    |F_\mathrm{FARC}| = \frac{K \omega^2 A}{\sqrt{(K \Gamma_1 - \omega^2)^2 + (K K_1 \omega)^2}},
    \qquad
    |F_\mathrm{FSMC}| = \frac{K \omega A}{\sqrt{\omega^2 + (K K_1)^2}}.

FARC's extra zero makes its force the larger one at high frequency. With the same :math:`K_1`
in both (the rule's gains), equating the squares gives
:math:`\omega^2 (\omega^2 + K^2 K_1^2) = (K\Gamma_1 - \omega^2)^2 + K^2 K_1^2 \omega^2`, i.e. the
crossover :math:`\omega_c^2 = K \Gamma_1 / 2` exactly, whatever :math:`K_1`.
:func:`closed_form_crossover` finds the crossing of the two amplitudes by root finding (so
different :math:`K_1` are allowed too); :func:`grid_crossovers` interpolates the crossing of two
sampled curves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from exodyn.errors import ParameterError

__all__ = ["steady_amplitude", "closed_form_crossover", "grid_crossovers"]


def steady_amplitude(
    omega: float | np.ndarray,
    *,
    stiffness: float,
    K1: float,
    Gamma1: float,
    adaptive: bool,
    amplitude: float = 1.0,
) -> float | np.ndarray:
    """Steady amplitude of the interaction force (module docstring), N.

    Args:
        omega: The wearer's motion frequency, rad/s.
        stiffness: Interface stiffness K, N/m.
        K1: High-level gain, m/(N s).
        Gamma1: Offset adaptation rate, m/(N s²) (FARC only).
        adaptive: FARC (True) or FSMC (False).
        amplitude: Amplitude A of the wearer's motion, m.
    """
    w = np.asarray(omega, dtype=float)
    k = float(stiffness)
    if adaptive:
        out = k * w**2 * amplitude / np.sqrt((k * Gamma1 - w**2) ** 2 + (k * K1 * w) ** 2)
    else:
        out = k * w * amplitude / np.sqrt(w**2 + (k * K1) ** 2)
    return float(out) if np.ndim(out) == 0 else out


def closed_form_crossover(
    *, stiffness: float, K1_farc: float, Gamma1: float, K1_fsmc: float
) -> float:
    """The frequency (rad/s) at which FARC's and FSMC's steady amplitudes are equal.

    Below it FSMC's force is the larger, above it FARC's. With ``K1_farc == K1_fsmc`` the root
    is :math:`\\sqrt{K \\Gamma_1 / 2}` (module docstring); here it is found by Brent's method on
    the log ratio of the amplitudes to machine precision, so the two K1 may differ."""
    from scipy.optimize import brentq

    if not (stiffness > 0 and Gamma1 > 0 and K1_farc > 0 and K1_fsmc > 0):
        raise ParameterError(
            f"the crossover needs K, Gamma1 and K1 > 0; got K = {stiffness}, Gamma1 = {Gamma1}, "
            f"K1 = {K1_farc}, {K1_fsmc}"
        )

    def g(log_w: float) -> float:
        w = math.exp(log_w)
        a = steady_amplitude(w, stiffness=stiffness, K1=K1_farc, Gamma1=Gamma1, adaptive=True)
        b = steady_amplitude(w, stiffness=stiffness, K1=K1_fsmc, Gamma1=0.0, adaptive=False)
        return math.log(a) - math.log(b)

    guess = math.sqrt(stiffness * Gamma1 / 2.0)
    lo, hi = math.log(guess) - 1.0, math.log(guess) + 1.0
    for _ in range(60):
        if g(lo) < 0 < g(hi):
            break
        lo, hi = lo - 1.0, hi + 1.0
    else:
        raise ParameterError("the closed-form amplitudes do not cross")
    return math.exp(brentq(g, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps))


def grid_crossovers(
    x: Sequence[float], a: Sequence[float], b: Sequence[float], log_x: bool = True
) -> list[float]:
    """Where the curve ``a(x)`` crosses ``b(x)``: the zeros of log(a/b), linearly interpolated
    between neighbouring grid values (in log x when ``log_x``). ``x`` is sorted here; points
    where a or b is not a positive finite number are skipped."""
    xs = np.asarray(x, dtype=float)
    ra = np.asarray(a, dtype=float)
    rb = np.asarray(b, dtype=float)
    ok = np.isfinite(xs) & np.isfinite(ra) & np.isfinite(rb) & (ra > 0) & (rb > 0)
    if log_x:
        ok &= xs > 0
    order = np.argsort(xs[ok])
    xs, d = xs[ok][order], (np.log(ra[ok]) - np.log(rb[ok]))[order]
    u = np.log(xs) if log_x else xs
    out = []
    for i in range(len(xs) - 1):
        if d[i] == 0.0:
            out.append(float(xs[i]))
        elif d[i] * d[i + 1] < 0:
            ui = u[i] - d[i] * (u[i + 1] - u[i]) / (d[i + 1] - d[i])
            out.append(float(math.exp(ui) if log_x else ui))
    if len(d) and d[-1] == 0.0:
        out.append(float(xs[-1]))
    return out
