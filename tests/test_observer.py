"""Tests of the output differential observer (arc/observer.py, Sec. 3.2, docs/design.md §5)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from arc.observer import DifferentialObserver
from exodyn.errors import NonFiniteError, ParameterError, ShapeError

W = 300.0
DT = 1e-3
SETTLE = 0.2  # s; the slowest transient mode decays like t^2 exp(-W t): exp(-60) here


def foh_allowance(omega: float) -> float:
    """Relative bound on |H_foh - H(j omega)| / omega^k for each output k.

    (omega dt)^2 / 8 is the peak error of linearly interpolating a sinusoid; (W dt)^4 / 100
    covers the image of that interpolation error in the fast derivative channels (the
    second-derivative channel shows (W dt)^4 / 240 even at low frequency).
    """
    return (omega * DT) ** 2 / 8 + (W * DT) ** 4 / 100


def continuous_rhs(xi: np.ndarray, x: float, w: float = W) -> np.ndarray:
    """The observer's continuous dynamics written out from docs/design.md §5 (one channel)."""
    e = x - xi[0]
    return np.array([xi[1] + 3.0 * w * e, xi[2] + 3.0 * w**2 * e, w**3 * e])


def run(observer: DifferentialObserver, samples: np.ndarray) -> np.ndarray:
    """Feed samples (n, dim); return the outputs, shape (n, 3, dim)."""
    return np.array([np.stack(observer.update(x)) for x in samples])


def fit_phasor(t: np.ndarray, y: np.ndarray, omega: float) -> complex:
    """Least-squares H with y = Re(H e^{j omega t}) = Re(H) cos - Im(H) sin."""
    basis = np.column_stack([np.cos(omega * t), -np.sin(omega * t)])
    (re, im), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(re, im)


def sinusoid_response(hold: str, omega: float, amplitude: float = 0.01):
    observer = DifferentialObserver(bandwidth=W, dim=1, dt=DT, hold=hold)
    t = np.arange(0.0, SETTLE + 4 * 2 * np.pi / omega, DT)
    x = amplitude * np.cos(omega * t)
    observer.reset([x[0]])
    out = run(observer, x[1:, None])[:, :, 0]
    t = t[1:]
    keep = t >= SETTLE
    return observer, t[keep], out[keep]


@pytest.mark.parametrize("hold", ["zoh", "foh"])
@pytest.mark.parametrize("omega", [2 * np.pi * 2, 50.0])
def test_sinusoid_steady_state_is_the_exact_discrete_frequency_response(hold, omega):
    amplitude = 0.01
    observer, t, out = sinusoid_response(hold, omega, amplitude)
    predicted = observer.frequency_response(omega)
    for k in range(3):
        measured = fit_phasor(t, out[:, k], omega) / amplitude
        assert measured == pytest.approx(predicted[k], rel=1e-8)
        residual = out[:, k] - amplitude * np.real(predicted[k] * np.exp(1j * omega * t))
        assert np.max(np.abs(residual)) < 1e-8 * amplitude * omega**k


@pytest.mark.parametrize("omega", [2 * np.pi * 2, 50.0])
def test_foh_derivatives_converge_within_the_transfer_function_error(omega):
    """Amplitude and phase errors of dx_hat and ddx_hat are those of H(j omega)."""
    amplitude = 0.01
    observer, t, out = sinusoid_response("foh", omega, amplitude)
    s = 1j * omega
    h = observer.transfer_function(s)
    discretisation = foh_allowance(omega)
    for k, true in (
        (1, -amplitude * omega * np.sin(omega * t)),
        (2, -amplitude * omega**2 * np.cos(omega * t)),
    ):
        ideal = s**k
        gain = fit_phasor(t, out[:, k], omega) / amplitude
        # predicted amplitude ratio and phase error from the transfer function
        assert abs(gain) / abs(ideal) == pytest.approx(abs(h[k]) / abs(ideal), abs=discretisation)
        assert np.angle(gain / ideal) == pytest.approx(np.angle(h[k] / ideal), abs=discretisation)
        # and the error signal itself: amplitude |H - s^k| A
        predicted_error = abs(h[k] - ideal) * amplitude
        max_error = np.max(np.abs(out[:, k] - true))
        allowance = discretisation * abs(ideal) * amplitude
        assert predicted_error - allowance - 1e-3 * predicted_error <= max_error
        assert max_error <= predicted_error + allowance
    # the errors are not trivially small: the test would notice a wrong transfer function
    assert abs(h[2] / s**2 - 1) > 0.1


def test_foh_frequency_response_is_close_to_the_continuous_one():
    observer = DifferentialObserver(bandwidth=W, dim=1, dt=DT, hold="foh")
    for omega in (0.1, 1.0, 10.0, 100.0, 300.0):
        discrete = observer.frequency_response(omega)
        continuous = observer.transfer_function(1j * omega)
        ideal = (1j * omega) ** np.arange(3)
        assert np.all(np.abs(discrete - continuous) / np.abs(ideal) < foh_allowance(omega))


def test_cubic_polynomial_errors_converge_to_the_final_value_theorem_prediction():
    """x = c0 + c1 t + c2 t^2 + c3 t^3: errors -> c3 (6/w^3, 18/w^2, 18/w), from s^3 zeros."""
    c0, c1, c2, c3 = 0.3, -0.2, 0.5, 0.8
    observer = DifferentialObserver(bandwidth=W, dim=1, dt=DT, hold="foh")
    t = np.arange(0.0, 0.4 + DT / 2, DT)
    x = c0 + c1 * t + c2 * t**2 + c3 * t**3
    dx = c1 + 2 * c2 * t + 3 * c3 * t**2
    ddx = 2 * c2 + 6 * c3 * t
    observer.reset([x[0]])
    out = run(observer, x[1:, None])[:, :, 0]
    late = t[1:] >= 0.25
    err_dx = dx[1:][late] - out[late, 1]
    err_ddx = ddx[1:][late] - out[late, 2]
    np.testing.assert_allclose(err_dx, 18 * c3 / W**2, rtol=0.02)
    np.testing.assert_allclose(err_ddx, 18 * c3 / W, rtol=0.02)


def test_foh_ramp_has_zero_lag_and_exact_slope_after_transients():
    slope = np.array([0.7, -1.3])
    observer = DifferentialObserver(bandwidth=W, dim=2, dt=DT, hold="foh")
    observer.reset([0.0, 0.0])
    t = np.arange(1, 401) * DT
    out = run(observer, t[:, None] * slope)
    x_hat, dx_hat, ddx_hat = out[-1]
    np.testing.assert_allclose(x_hat, t[-1] * slope, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dx_hat, slope, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ddx_hat, 0.0, rtol=0, atol=1e-6)


def test_zoh_ramp_biases_are_the_documented_ones():
    """The held staircase is not a ramp: dx_hat -> a(1 - (w dt)^2/4), ddx_hat -> -a w^3 dt^2/12."""
    slope = 1.0
    observer = DifferentialObserver(bandwidth=W, dim=1, dt=DT, hold="zoh")
    observer.reset([0.0])
    t = np.arange(0, 400) * DT
    out = run(observer, slope * t[:, None])[:, :, 0]
    lead = (out[-1, 0] - slope * t[-1]) / (slope * DT)
    assert lead == pytest.approx(0.43, abs=0.01)
    assert out[-1, 1] == pytest.approx(slope * (1 - (W * DT) ** 2 / 4), rel=1e-3)
    assert out[-1, 2] == pytest.approx(-slope * W**3 * DT**2 / 12, rel=0.02)


def rk4_reference(x0: float, intervals: list[tuple[float, float]], substeps: int = 200):
    """Integrate the continuous observer with fine RK4, from rest at x0, over periods on which
    the input goes linearly from start to end; return the state at the end of each period."""
    h = DT / substeps
    xi = np.array([x0, 0.0, 0.0])
    states = []
    for start, end in intervals:

        def u(tau, start=start, end=end):
            return start + (end - start) * tau / DT

        for i in range(substeps):
            tau = i * h
            k1 = continuous_rhs(xi, u(tau))
            k2 = continuous_rhs(xi + h / 2 * k1, u(tau + h / 2))
            k3 = continuous_rhs(xi + h / 2 * k2, u(tau + h / 2))
            k4 = continuous_rhs(xi + h * k3, u(tau + h))
            xi = xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        states.append(xi)
    return np.array(states)


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_exact_discretisation_agrees_with_fine_rk4(hold):
    rng = np.random.default_rng(7)
    samples = np.cumsum(rng.normal(scale=0.01, size=40)) + 1.0
    observer = DifferentialObserver(bandwidth=W, dim=1, dt=DT, hold=hold)
    observer.reset([samples[0]])
    if hold == "zoh":
        # update(x_k) holds x_k over [t_k, t_k+1] and returns the state at t_k+1
        fed = samples[:-1]
        intervals = [(x, x) for x in fed]
    else:
        # update(x_k+1) interpolates from x_k to x_k+1 and returns the state at t_k+1
        fed = samples[1:]
        intervals = list(zip(samples[:-1], samples[1:], strict=True))
    out = run(observer, fed[:, None])[:, :, 0]
    reference = rk4_reference(samples[0], intervals)
    scale = np.max(np.abs(reference), axis=0)
    np.testing.assert_allclose(out / scale, reference / scale, rtol=0, atol=1e-9)


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_frequency_response_matches_scipy_discretisation(hold):
    a = np.array([[-3 * W, 1, 0], [-3 * W**2, 0, 1], [-(W**3), 0, 0]])
    b = np.array([[3 * W], [3 * W**2], [W**3]])
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, np.eye(3), np.zeros((3, 1))), DT, hold)
    if hold == "zoh":  # the observer returns xi_{k+1} = Ad xi_k + Bd x_k
        cd, dd = ad, bd
    observer = DifferentialObserver(bandwidth=W, dim=1, dt=DT, hold=hold)
    for omega in (0.5, 20.0, 700.0):
        z = np.exp(1j * omega * DT)
        expected = (cd @ np.linalg.solve(z * np.eye(3) - ad, bd) + dd)[:, 0]
        np.testing.assert_allclose(observer.frequency_response(omega), expected, rtol=1e-7)


def test_characteristic_polynomial_is_triple_pole():
    observer = DifferentialObserver(bandwidth=W, dim=1, dt=DT)
    poles = np.linalg.eigvals(observer._transition)
    np.testing.assert_allclose(np.abs(poles), np.exp(-W * DT), rtol=1e-4)
    h = observer.transfer_function(np.array([0.0, 1e-3j]))
    np.testing.assert_allclose(h[:, 0], [1.0, 0.0, 0.0])


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_reset_is_an_equilibrium_and_update_returns_copies(hold):
    observer = DifferentialObserver(dim=2, hold=hold)
    observer.reset([0.1, 1.2])
    for _ in range(5):
        x_hat, dx_hat, ddx_hat = observer.update([0.1, 1.2])
    np.testing.assert_allclose(x_hat, [0.1, 1.2], rtol=1e-12)
    np.testing.assert_allclose(dx_hat, 0.0, atol=1e-9)
    np.testing.assert_allclose(ddx_hat, 0.0, atol=1e-6)
    x_hat[0] = 99.0
    assert observer.state[0, 0] == pytest.approx(0.1)


def test_channels_are_independent():
    observer = DifferentialObserver(dim=2)
    observer.reset([0.0, 0.0])
    single = DifferentialObserver(dim=1)
    single.reset([0.0])
    for k in range(20):
        both = observer.update([np.sin(k / 3), 0.0])
        one = single.update([np.sin(k / 3)])
    np.testing.assert_allclose(np.stack(both)[:, 0], np.stack(one)[:, 0])
    np.testing.assert_array_equal(np.stack(both)[:, 1], 0.0)


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({"bandwidth": -1.0}, ParameterError, "bandwidth = -1.0 must be > 0"),
        ({"bandwidth": float("nan")}, NonFiniteError, "bandwidth = nan must be finite"),
        ({"dt": 0.0}, ParameterError, "dt = 0.0 must be > 0"),
        ({"dim": 0}, ParameterError, "dim must be an integer >= 1, got 0"),
        ({"hold": "tustin"}, ParameterError, "hold must be 'zoh' or 'foh', got 'tustin'"),
    ],
)
def test_bad_construction_is_rejected(kwargs, error, message):
    with pytest.raises(error, match=message):
        DifferentialObserver(**kwargs)


def test_bad_samples_are_rejected():
    observer = DifferentialObserver(dim=2)
    with pytest.raises(ShapeError, match=r"x must have shape \(2,\)"):
        observer.update([1.0, 2.0, 3.0])
    with pytest.raises(NonFiniteError, match="x must be finite"):
        observer.update([1.0, np.nan])
    with pytest.raises(ShapeError, match=r"x0 must have shape \(2,\)"):
        observer.reset([1.0])


def test_configuration_is_read_only():
    observer = DifferentialObserver(bandwidth=250.0, dim=3, dt=2e-3, hold="foh")
    assert (observer.bandwidth, observer.dim, observer.dt, observer.hold) == (250.0, 3, 2e-3, "foh")
    with pytest.raises(AttributeError):
        observer.dt = 1e-3  # type: ignore[misc]
