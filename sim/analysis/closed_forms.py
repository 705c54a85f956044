r"""High-level closed forms of the interaction force (docs/design.md §6).

With ideal sensors and fast inner loops the back follows the inferred intent,
:math:`x_e = x_m`, and the high level alone sets the force.
The high level integrates the force, :math:`\dot x_m = K_1 F + \Gamma_1 \int F\,dt` (FARC,
with the adapted offset rate :math:`\Gamma_1`) or :math:`\dot x_m = K_1 F` (FSMC), so with the
interface :math:`F = (K + B s)(x_h - x_e)` per axis

.. math::

    F_\mathrm{FARC} = \frac{(K + B s) s^2}{(1 + B K_1) s^2 + (K K_1 + B \Gamma_1) s
        + K \Gamma_1} x_h, \qquad
    F_\mathrm{FSMC} = \frac{(K + B s) s}{(1 + B K_1) s + K K_1} x_h,

which for :math:`B = 0` (Sets 1-3) are the closed forms of docs/design.md §6, :math:`K s^2 x_h / (s^2 + K K_1 s + K\Gamma_1)`
and :math:`K s x_h / (s + K K_1)`; the damper of Set 4 enters through :math:`B`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from exodyn.errors import ParameterError
from sim.report.paper_numbers import AXES
from sim.results.metrics import signal_statistics

if TYPE_CHECKING:
    from sim.results.result import SimulationResult

__all__ = [
    "high_level_gains",
    "closed_form_force",
    "closed_form_statistics",
    "closed_form_prediction",
]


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
