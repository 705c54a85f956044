r"""Projection-type adaptation law, the operator "Proj" of Eq. (14).

Every adapted parameter of the three controller levels (theta_F of Eq. (14), theta_q of
Eq. (19), theta_u of Eq. (23)) is updated by

.. math::

    \dot{\hat\theta} = \operatorname{Proj}(\Gamma \tau),
    \qquad
    \operatorname{Proj}_i(\bullet_i) =
    \begin{cases}
        0 & \hat\theta_i = \theta_{\max,i} \text{ and } \bullet_i > 0 \\
        0 & \hat\theta_i = \theta_{\min,i} \text{ and } \bullet_i < 0 \\
        \bullet_i & \text{otherwise,}
    \end{cases}

with a diagonal rate matrix :math:`\Gamma = \operatorname{diag}(\text{rate})` and an
"adaptation function" :math:`\tau` (``-Y_thetaF^T z_1a`` in Eq. (14), ``phi_3 z_3`` in
Eq. (19), ``phi_4 z_4`` in Eq. (23)). The units of ``theta_hat``, ``lower`` and ``upper`` are
those of the parameter; ``rate * tau`` is in parameter units per second.

:func:`proj` is the continuous-time operator; :class:`Projection` holds the bounds and rates of
one parameter vector and advances the estimate by one controller sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Real

import numpy as np
from numpy.typing import ArrayLike

from exodyn.errors import NonFiniteError, ParameterError, ShapeError

__all__ = ["Projection", "proj"]


def _as_finite_vector(value: ArrayLike, name: str, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a 1-D float array; name the first non-finite entry if any."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric vector, got {value!r}") from exc
    if arr.ndim != 1:
        raise ShapeError(f"{name} must be a 1-D vector, got shape {arr.shape}")
    if size is not None and arr.shape != (size,):
        raise ShapeError(f"{name} must have shape ({size},), got shape {arr.shape}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise NonFiniteError(f"{name}[{i}] = {arr[i]} must be finite (no NaN or inf)")
    return arr


def _check_within(theta_hat: np.ndarray, lower: np.ndarray, upper: np.ndarray, name: str) -> None:
    """Raise ParameterError naming the first entry of ``theta_hat`` outside [lower, upper]."""
    outside = np.flatnonzero((theta_hat < lower) | (theta_hat > upper))
    if outside.size:
        i = int(outside[0])
        raise ParameterError(
            f"{name}[{i}] = {theta_hat[i]} lies outside its bounds "
            f"[{lower[i]}, {upper[i]}]; start every estimate inside [lower, upper]"
        )


def proj(theta_hat: ArrayLike, tau: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> np.ndarray:
    r"""Continuous-time projection operator of Eq. (14), applied entry by entry.

    .. math::

        \operatorname{Proj}_i(\tau_i) = 0 \text{ if } (\hat\theta_i \ge \theta_{\max,i}
        \wedge \tau_i > 0) \text{ or } (\hat\theta_i \le \theta_{\min,i}
        \wedge \tau_i < 0), \quad \tau_i \text{ otherwise.}

    The paper writes ``theta_hat_i = theta_max_i``; ``>=``/``<=`` is used here so that an
    estimate that sits on (or, by rounding, just beyond) a bound is never pushed further out.

    Args:
        theta_hat: current estimate, shape (n,), parameter units.
        tau: the update direction, already multiplied by the rate (``Gamma tau`` of Eq. (14)),
            shape (n,), parameter units per second.
        lower: lower bounds theta_min, shape (n,), parameter units.
        upper: upper bounds theta_max, shape (n,), parameter units.

    Returns:
        ``Proj(tau)``, shape (n,), parameter units per second.

    Raises:
        ShapeError: if the four vectors do not have one common shape (n,).
        NonFiniteError: if an entry is NaN or inf (the message names it).
        ParameterError: if ``lower[i] > upper[i]`` for some i.
    """
    theta = _as_finite_vector(theta_hat, "theta_hat")
    n = theta.shape[0]
    direction = _as_finite_vector(tau, "tau", n)
    lo = _as_finite_vector(lower, "lower", n)
    hi = _as_finite_vector(upper, "upper", n)
    _check_bounds_order(lo, hi)
    blocked = ((theta >= hi) & (direction > 0.0)) | ((theta <= lo) & (direction < 0.0))
    return np.where(blocked, 0.0, direction)


def _check_bounds_order(lower: np.ndarray, upper: np.ndarray) -> None:
    crossed = np.flatnonzero(lower > upper)
    if crossed.size:
        i = int(crossed[0])
        raise ParameterError(
            f"lower[{i}] = {lower[i]} > upper[{i}] = {upper[i]}; "
            "each lower bound must be <= its upper bound"
        )


@dataclass(frozen=True, eq=False)
class Projection:
    """Bounds and adaptation rates of one parameter vector, and its discrete update.

    Implements the adaptation law ``d theta_hat/dt = Proj(Gamma tau)`` of Eq. (14) (also used
    by Eq. (19) and Eq. (23)) with ``Gamma = diag(rate)``.

    Attributes:
        lower: lower bounds theta_min, shape (n,), parameter units (finite).
        upper: upper bounds theta_max, shape (n,), parameter units (finite, >= lower).
        rate: adaptation rates, the diagonal of Gamma, shape (n,) (a scalar is broadcast),
            each >= 0; a rate of 0 means the entry is not adapted and stays at its initial
            value. Units: parameter units per second per unit of tau.

    The arrays are stored as read-only copies.
    """

    lower: np.ndarray
    upper: np.ndarray
    rate: np.ndarray

    def __post_init__(self) -> None:
        lower = _as_finite_vector(self.lower, "lower")
        n = lower.shape[0]
        upper = _as_finite_vector(self.upper, "upper", n)
        rate_in = np.asarray(self.rate, dtype=float)
        if rate_in.ndim == 0:
            rate_in = np.full(n, float(rate_in))
        rate = _as_finite_vector(rate_in, "rate", n)
        _check_bounds_order(lower, upper)
        negative = np.flatnonzero(rate < 0.0)
        if negative.size:
            i = int(negative[0])
            raise ParameterError(
                f"rate[{i}] = {rate[i]} must be >= 0 (0 means the entry is not adapted)"
            )
        for name, arr in (("lower", lower), ("upper", upper), ("rate", rate)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def size(self) -> int:
        """Number of parameters n."""
        return int(self.lower.shape[0])

    @property
    def adapted(self) -> np.ndarray:
        """Boolean mask of the entries with a positive rate, shape (n,)."""
        return self.rate > 0.0

    def check_estimate(self, theta_hat: ArrayLike, name: str = "theta_hat") -> np.ndarray:
        """Return ``theta_hat`` as a float vector after checking shape, finiteness and bounds.

        Use it on the initial estimate: Eq. (14) assumes ``theta_min <= theta_hat(0) <=
        theta_max``.

        Raises:
            ShapeError: if ``theta_hat`` is not of shape (n,).
            NonFiniteError: if an entry is NaN or inf.
            ParameterError: if an entry lies outside [lower, upper] (the message names the
                index, the value and the bounds).
        """
        theta = _as_finite_vector(theta_hat, name, self.size)
        _check_within(theta, self.lower, self.upper, name)
        return theta

    def derivative(self, theta_hat: ArrayLike, tau: ArrayLike) -> np.ndarray:
        """Continuous-time adaptation law ``Proj(diag(rate) tau)`` of Eq. (14).

        Args:
            theta_hat: current estimate, shape (n,), parameter units.
            tau: adaptation function, shape (n,).

        Returns:
            ``d theta_hat/dt``, shape (n,), parameter units per second.
        """
        theta = self.check_estimate(theta_hat)
        direction = _as_finite_vector(tau, "tau", self.size)
        with np.errstate(over="ignore"):
            scaled = self.rate * direction
        return proj(theta, np.nan_to_num(scaled), self.lower, self.upper)

    def step(self, theta_hat: ArrayLike, tau: ArrayLike, dt: float) -> np.ndarray:
        r"""Advance the estimate by one sample: discrete (forward-Euler) form of Eq. (14).

        .. math::

            \hat\theta_{k+1} = \operatorname{clip}\big(\hat\theta_k + \Delta t\,
            \operatorname{Proj}(\Gamma \tau_k),\ \theta_{\min},\ \theta_{\max}\big)

        Inside the bounds this is plain forward Euler, ``theta_hat + dt * rate * tau``. A
        component that sits on a bound and is pushed outward is frozen, as in the continuous
        Proj. A component that would step across a bound within one sample **saturates at the
        bound**: the final clamp is the discrete analogue of Proj, so the estimate never leaves
        [lower, upper], whatever the size of ``tau`` or ``dt``. Entries with rate 0 never move.

        Args:
            theta_hat: current estimate, shape (n,), parameter units; must lie in the bounds.
            tau: adaptation function at this sample, shape (n,).
            dt: sampling period, s (> 0).

        Returns:
            The new estimate, shape (n,), a fresh array inside [lower, upper].

        Raises:
            ShapeError, NonFiniteError: for a wrongly shaped or non-finite ``theta_hat`` or
                ``tau`` (the message names the entry).
            ParameterError: if ``theta_hat`` is outside the bounds or ``dt`` is not > 0.
        """
        if not isinstance(dt, Real) or isinstance(dt, bool):
            raise ParameterError(f"dt must be a number of seconds > 0, got {dt!r}")
        if not np.isfinite(dt):
            raise NonFiniteError(f"dt = {dt} must be finite")
        if dt <= 0.0:
            raise ParameterError(f"dt = {dt} must be > 0 (seconds)")
        theta_dot = self.derivative(theta_hat, tau)
        theta = np.asarray(theta_hat, dtype=float)
        with np.errstate(over="ignore"):
            candidate = theta + float(dt) * theta_dot
        # theta_dot is finite, so candidate is finite or +-inf (never NaN); clip handles both.
        return np.clip(candidate, self.lower, self.upper)
