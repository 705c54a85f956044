r"""Output differential observer of the high level (Sec. 3.2, after Eq. (16); docs/design.md §5).

The inferred human motion intent :math:`x_m` (m) of Eq. (14) is passed through a third-order
linear tracking differentiator so that the middle level (Eq. (17)-(19)) receives
:math:`\hat x_m`, :math:`\dot{\hat x}_m` (m/s) and :math:`\ddot{\hat x}_m` (m/s²). Per channel,

.. math::

    \dot\xi_1 = \xi_2 + 3\omega_o (x - \xi_1), \qquad
    \dot\xi_2 = \xi_3 + 3\omega_o^2 (x - \xi_1), \qquad
    \dot\xi_3 = \omega_o^3 (x - \xi_1),

whose characteristic polynomial is :math:`(s + \omega_o)^3` (a triple pole at
:math:`-\omega_o`, rad/s). The transfer functions from :math:`x` to the three outputs are

.. math::

    \frac{\xi_1}{x} = \frac{3\omega_o s^2 + 3\omega_o^2 s + \omega_o^3}{(s+\omega_o)^3}, \qquad
    \frac{\xi_2}{x} = \frac{3\omega_o^2 s^2 + \omega_o^3 s}{(s+\omega_o)^3}, \qquad
    \frac{\xi_3}{x} = \frac{\omega_o^3 s^2}{(s+\omega_o)^3},

so that the errors are

.. math::

    1 - \frac{\xi_1}{x} = \frac{s^3}{(s+\omega_o)^3}, \quad
    s - \frac{\xi_2}{x} = \frac{s^3 (s + 3\omega_o)}{(s+\omega_o)^3}, \quad
    s^2 - \frac{\xi_3}{x} = \frac{s^3 (s^2 + 3\omega_o s + 3\omega_o^2)}{(s+\omega_o)^3}.

Every error has a triple zero at s = 0 (a type-3 loop): a constant, a ramp or a parabola is
tracked with zero steady-state error in all three outputs; for :math:`x = c\,t^3` the
steady-state errors (true minus estimate) are :math:`c\,(6/\omega_o^3,\ 18/\omega_o^2,\
18/\omega_o)`.
"""

from __future__ import annotations

from numbers import Integral, Real
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import expm

from exodyn.checks import as_vector
from exodyn.errors import NonFiniteError, ParameterError

__all__ = ["DifferentialObserver"]

Hold = Literal["zoh", "foh"]


def _positive(value: object, name: str) -> float:
    if not isinstance(value, Real) or isinstance(value, bool):
        raise ParameterError(f"{name} must be a number > 0, got {value!r}")
    number = float(value)
    if not np.isfinite(number):
        raise NonFiniteError(f"{name} = {number} must be finite")
    if number <= 0.0:
        raise ParameterError(f"{name} = {number} must be > 0")
    return number


class DifferentialObserver:
    r"""Third-order linear tracking differentiator of ``dim`` channels, discretised exactly.

    Args:
        bandwidth: :math:`\omega_o`, rad/s (> 0); the triple pole sits at :math:`-\omega_o`.
        dim: number of channels (2 for :math:`x_m = [x, y]`).
        dt: sampling period, s (> 0).
        hold: how the input is assumed to behave between samples, which decides the exact
            discretisation (both computed once here with ``scipy.linalg.expm``):

            * ``"zoh"`` (default): the input is held constant over each period (zero-order
              hold). ``update(x_k)`` advances the state over one period with ``x_k`` held,
              :math:`\xi_{k+1} = e^{A\,dt}\xi_k + \int_0^{dt} e^{A\sigma}d\sigma\,B\,x_k`,
              and returns the new state :math:`\xi_{k+1}`.
            * ``"foh"``: the input is linear between consecutive samples (triangle hold,
              linear interpolation). ``update(x_k)`` integrates from the previous sample to
              ``x_k`` and returns :math:`\xi(t_k)`, exactly the continuous observer's state
              at the instant of the sample.

    Timing (the choice made here): the outputs are available **without a one-step delay**.
    ``update`` first advances the state with the new sample, then returns the advanced state,
    so the sample passed at step k already shapes the estimate returned at step k.
    With ``"zoh"`` that estimate is the continuous observer driven by the held staircase at
    the end of the period, i.e. about half a sample *ahead* of the smooth signal (0.43 dt for a
    ramp at 300 rad/s and 1 ms), and the staircase carries ripple that the derivative channels
    see: for a ramp of slope a (m/s) the steady-state :math:`\hat{\dot x}` is
    :math:`a\,(1 - (\omega_o dt)^2/4 + \dots)` and :math:`\hat{\ddot x}` is
    :math:`-a\,\omega_o^3 dt^2/12 + \dots` instead of 0 (0.978 a and -2.23 a s⁻¹ at 300 rad/s
    and 1 ms; for slow motion that bias can exceed the true acceleration).
    With ``"foh"`` a ramp or any piecewise-linear input is reproduced exactly, and a smooth
    input to :math:`O(dt^2)`; :meth:`frequency_response` gives the exact discrete response of
    either choice.

    Start the state with :meth:`reset` (otherwise it starts at zero, which for
    :math:`x_m \approx 1` m gives a large derivative transient).
    """

    def __init__(
        self, bandwidth: float = 300.0, dim: int = 2, dt: float = 1e-3, hold: Hold = "zoh"
    ) -> None:
        self._bandwidth = _positive(bandwidth, "bandwidth")
        if not isinstance(dim, Integral) or isinstance(dim, bool) or dim < 1:
            raise ParameterError(f"dim must be an integer >= 1, got {dim!r}")
        self._dim = int(dim)
        self._dt = _positive(dt, "dt")
        if hold not in ("zoh", "foh"):
            raise ParameterError(f"hold must be 'zoh' or 'foh', got {hold!r}")
        self._hold: Hold = hold

        w = self.bandwidth
        a = np.array([[-3.0 * w, 1.0, 0.0], [-3.0 * w**2, 0.0, 1.0], [-(w**3), 0.0, 0.0]])
        b = np.array([3.0 * w, 3.0 * w**2, w**3])
        # expm of [[A, B, 0], [0, 0, 1], [0, 0, 0]] dt gives, in its last two columns,
        # G0 = int_0^dt e^{A s} ds B and G1 = int_0^dt e^{A s} (dt - s) ds B.
        augmented = np.zeros((5, 5))
        augmented[:3, :3] = a
        augmented[:3, 3] = b
        augmented[3, 4] = 1.0
        phi = expm(augmented * self.dt)
        self._a = a
        self._b = b
        self._transition = phi[:3, :3]
        self._input_gain = phi[:3, 3].copy()  # G0: constant part of the input over a period
        self._slope_gain = phi[:3, 4] / self.dt  # G1/dt: multiplies x_k - x_{k-1} (foh)
        for arr in (self._a, self._b, self._transition, self._input_gain, self._slope_gain):
            arr.setflags(write=False)
        self._state = np.zeros((3, self.dim))
        self._last_input = np.zeros(self.dim)

    def __repr__(self) -> str:
        return (
            f"DifferentialObserver(bandwidth={self.bandwidth!r}, dim={self.dim!r}, "
            f"dt={self.dt!r}, hold={self.hold!r})"
        )

    # Read-only: the discretisation below is computed from these once, at construction.
    @property
    def bandwidth(self) -> float:
        """omega_o, rad/s."""
        return self._bandwidth

    @property
    def dim(self) -> int:
        """Number of channels."""
        return self._dim

    @property
    def dt(self) -> float:
        """Sampling period, s."""
        return self._dt

    @property
    def hold(self) -> Hold:
        """Input hold assumed by the discretisation: "zoh" or "foh"."""
        return self._hold

    @property
    def transition(self) -> np.ndarray:
        """Phi = e^{A t_s} (3x3, read-only): xi_{k+1} = Phi xi_k + input terms."""
        return self._transition

    @property
    def input_gain(self) -> np.ndarray:
        """G0 = int_0^ts e^{A s} ds B (3,, read-only): multiplies the input held over a period."""
        return self._input_gain

    @property
    def slope_gain(self) -> np.ndarray:
        """G1 / t_s (3,, read-only), G1 = int_0^ts e^{A s} (t_s - s) ds B: multiplies
        x_k - x_{k-1} with the first-order hold."""
        return self._slope_gain

    @property
    def state(self) -> np.ndarray:
        """Copy of the state, shape (3, dim): rows xi1 (m), xi2 (m/s), xi3 (m/s²)."""
        return self._state.copy()

    def reset(self, x0: ArrayLike) -> None:
        """Start at rest on ``x0``: xi1 = x0 (m), xi2 = xi3 = 0 (an equilibrium for x = x0)."""
        x = as_vector(x0, self.dim, "x0")
        self._state = np.zeros((3, self.dim))
        self._state[0] = x
        self._last_input = x.copy()

    def set_rate(self, rate: ArrayLike) -> None:
        """Set the rate estimate xi2 (m/s) and zero xi3: a loop started on a moving point
        (a swing foot at lift-off, docs/design.md §10.3) starts from its measured rate."""
        self._state[1] = as_vector(rate, self.dim, "rate")
        self._state[2] = 0.0

    def update(self, x: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Take the sample ``x`` (shape (dim,), m) and return the new estimates.

        Returns:
            ``(x_hat, dx_hat, ddx_hat)``, each a fresh array of shape (dim,), in m, m/s and
            m/s²; see the class docstring for their timing.

        Raises:
            ShapeError: if ``x`` is not of shape (dim,).
            NonFiniteError: if ``x`` holds NaN or inf.
        """
        sample = as_vector(x, self.dim, "x")
        new_state = self._transition @ self._state
        if self.hold == "zoh":
            new_state += np.outer(self._input_gain, sample)
        else:
            new_state += np.outer(self._input_gain, self._last_input)
            new_state += np.outer(self._slope_gain, sample - self._last_input)
        self._state = new_state
        self._last_input = sample
        return new_state[0].copy(), new_state[1].copy(), new_state[2].copy()

    def transfer_function(self, s: ArrayLike) -> np.ndarray:
        """Continuous-time transfer functions x -> (xi1, xi2, xi3) evaluated at ``s`` (rad/s).

        Returns an array of shape (3,) + shape(s): the three rational functions of the module
        docstring. Use ``s = 1j * omega`` for the frequency response.
        """
        s = np.asarray(s, dtype=complex)
        w = self.bandwidth
        den = (s + w) ** 3
        return np.stack(
            [
                (3.0 * w * s**2 + 3.0 * w**2 * s + w**3) / den,
                (3.0 * w**2 * s**2 + w**3 * s) / den,
                (w**3 * s**2) / den,
            ]
        )

    def frequency_response(self, omega: float) -> np.ndarray:
        """Exact steady-state response of :meth:`update` to a sampled sinusoid of ``omega``.

        For the input ``x_k = Re(e^{j omega k dt})`` the returned outputs at step k are
        ``Re(H e^{j omega k dt})``; returns ``H`` of shape (3,) (complex, for the outputs
        x_hat, dx_hat, ddx_hat). ``omega`` in rad/s, below the Nyquist rate pi/dt.
        """
        z = np.exp(1j * float(omega) * self.dt)
        resolvent = z * np.eye(3) - self._transition
        if self.hold == "zoh":
            return z * np.linalg.solve(resolvent, self._input_gain.astype(complex))
        drive = self._input_gain + self._slope_gain * (z - 1.0)
        return np.linalg.solve(resolvent, drive.astype(complex))
