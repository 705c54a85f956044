r"""The high level's closed forms of the interaction force (docs/design.md §6): its time
response for a run, its steady amplitudes, and where two controllers' force curves cross.

With ideal sensors and fast inner loops the back follows the inferred intent,
:math:`x_e = x_m`, and the high level alone sets the force.
The high level integrates the force, :math:`\dot x_m = K_1 F + \Gamma_1 \int F\,dt` (FARC,
with the adapted offset rate :math:`\Gamma_1`) or :math:`\dot x_m = K_1 F` (FSMC), so with the
interface :math:`F = (K + B s)(x_h - x_e)` per axis

.. math::

    F_\mathrm{FARC} = \frac{(K + B s) s^2}{(1 + B K_1) s^2 + (K K_1 + B \Gamma_1) s
        + K \Gamma_1} x_h, \qquad
    F_\mathrm{FSMC} = \frac{(K + B s) s}{(1 + B K_1) s + K K_1} x_h,

which for :math:`B = 0` (Sets 1-3) are the closed forms of docs/design.md §6,
:math:`K s^2 x_h / (s^2 + K K_1 s + K\Gamma_1)` and :math:`K s x_h / (s + K K_1)`; the damper
of Set 4 enters through :math:`B`. :func:`closed_form_force` simulates them for a run's motion,
:func:`closed_form_prediction` gives the force statistics the tables use.

**Steady amplitudes and the crossover** (:math:`B = 0`). For the wearer's motion
:math:`x_h = A \sin(\omega t + \varphi)`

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
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from exodyn.errors import ParameterError
from sim.results.metrics import signal_statistics

if TYPE_CHECKING:
    from sim.results.result import SimulationResult

__all__ = [
    "AXES",
    "high_level_gains",
    "closed_form_force",
    "closed_form_statistics",
    "closed_form_prediction",
    "steady_amplitude",
    "closed_form_crossover",
    "grid_crossovers",
]

#: The two axes of the interaction force, in the order of the metrics dicts and the tables.
AXES: tuple[str, str] = ("x", "y")


def high_level_gains(gains: Mapping[str, Any], controller: str) -> tuple[np.ndarray, np.ndarray]:
    """The high-level gains a controller set uses, from ``result.parameters["gains"]``.

    C1 sets use ``gains["high_c1"]``, the others ``gains["high"]`` (as
    :class:`arc.controller_set.ControllerSet` does).

    Returns:
        ``(K1, Gamma1)`` per axis, shape (2,) each: K1 in m/(N s) and the offset adaptation
        rates ``Gamma1[2:4]`` in m/(N s²) (0 for an FSMC high level, which does not adapt).
    """
    parts = str(controller).lower().split("-")
    if len(parts) != 3:
        raise ParameterError(f"controller must look like 'farc-c2-l1', got {controller!r}")
    high, middle, _ = parts
    key = "high_c1" if middle == "c1" else "high"
    try:
        table = gains[key]
        k1 = np.asarray(table["K1"], dtype=float).reshape(2)
        gamma1 = np.asarray(table["Gamma1"], dtype=float).reshape(4)[2:4]
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(
            f"gains must hold {key}.K1 (2 values) and {key}.Gamma1 (4 values): {exc}"
        ) from exc
    return k1, (gamma1 if high == "farc" else np.zeros(2))


def closed_form_force(
    t: np.ndarray,
    x_h: np.ndarray,
    *,
    stiffness: Sequence[float],
    K1: Sequence[float],
    Gamma1: Sequence[float],
    adaptive: bool,
    damping: Sequence[float] = (0.0, 0.0),
    dx_h: np.ndarray | None = None,
) -> np.ndarray:
    """Interaction force predicted by the high level alone (module docstring), per axis.

    The input is the wearer's motion from rest, :math:`x_h(t) - x_h(t_0)` (the run starts with
    :math:`x_e = x_h` and zero force), simulated with :func:`scipy.signal.lsim` from a zero
    state. The damper's part uses :math:`\\dot x_h` as a separate input so that every transfer
    function stays proper.

    Args:
        t: Sample times, shape (N,), s, uniform (as lsim needs).
        x_h: Wearer's position, shape (N, 2), m.
        stiffness: Interface stiffness K per axis, N/m.
        K1: High-level gain per axis, m/(N s).
        Gamma1: Offset adaptation rate per axis, m/(N s²) (ignored when not ``adaptive``).
        adaptive: FARC (True) or FSMC (False).
        damping: Interface damping B per axis, N s/m.
        dx_h: Wearer's velocity, shape (N, 2), m/s; by default :func:`numpy.gradient` of x_h.

    Returns:
        The force, shape (N, 2), N.
    """
    from scipy import signal

    time = np.asarray(t, dtype=float)
    xh = np.asarray(x_h, dtype=float)
    if time.ndim != 1 or time.size < 2 or xh.shape != (time.size, 2):
        raise ParameterError(
            f"t must have shape (N,) with N >= 2 and x_h shape (N, 2), got {time.shape} and "
            f"{xh.shape}"
        )
    velocity = np.gradient(xh, time, axis=0) if dx_h is None else np.asarray(dx_h, dtype=float)
    motion = xh - xh[0]
    force = np.zeros_like(motion)
    for j in range(2):
        k, b, k1 = float(stiffness[j]), float(damping[j]), float(K1[j])
        if adaptive:
            g1 = float(Gamma1[j])
            den = [1.0 + b * k1, k * k1 + b * g1, k * g1]
            numerator = [1.0, 0.0, 0.0]
        else:
            den = [1.0 + b * k1, k * k1]
            numerator = [1.0, 0.0]
        _, spring, _ = signal.lsim((numerator, den), motion[:, j], time)
        force[:, j] = k * spring
        if b != 0.0:
            _, damper, _ = signal.lsim((numerator, den), velocity[:, j], time)
            force[:, j] += b * damper
    return force


def closed_form_statistics(t: np.ndarray, force: np.ndarray) -> dict[str, dict[str, float]]:
    """``{axis: {"max", "final", "l2"}}`` of a force of shape (N, 2), as the tables define them."""
    force = np.asarray(force, dtype=float)
    return {axis: signal_statistics(t, force[:, j]).as_dict() for j, axis in enumerate(AXES)}


def closed_form_prediction(result: SimulationResult) -> dict[str, dict[str, float]]:
    """Closed-form force statistics for one run, from its logged ``x_h``, the plant's interface
    (``parameters["plant"]["interface"]``) and the gains it used (``parameters["gains"]``)."""
    params = result.parameters
    try:
        interface = params["plant"]["interface"]
        stiffness = interface["stiffness"]
        damping = interface.get("damping", (0.0, 0.0))
        gains = params["gains"]
    except (KeyError, TypeError) as exc:
        raise ParameterError(
            f"the result's parameters lack the interface or the gains needed for the closed "
            f"form: {exc}"
        ) from exc
    k1, gamma1 = high_level_gains(gains, result.controller)
    force = closed_form_force(
        result.time,
        result["x_h"],
        stiffness=stiffness,
        damping=damping,
        K1=k1,
        Gamma1=gamma1,
        adaptive=result.controller.lower().startswith("farc"),
    )
    return closed_form_statistics(result.time, force)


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
