"""Tests of the projection-type adaptation law, Eq. (14) (arc/projection.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from arc.projection import Projection, proj
from exodyn.errors import NonFiniteError, ParameterError, ShapeError

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
moderate = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


@st.composite
def projection_case(draw, tau_values=finite, dt_values=None):
    """A projection with random bounds/rates, an estimate inside, and any tau and dt."""
    n = draw(st.integers(min_value=1, max_value=6))
    a = np.array(draw(st.lists(moderate, min_size=n, max_size=n)))
    b = np.array(draw(st.lists(moderate, min_size=n, max_size=n)))
    lower, upper = np.minimum(a, b), np.maximum(a, b)
    rate = np.array(
        draw(
            st.lists(
                st.one_of(st.just(0.0), st.floats(min_value=0.0, max_value=1e300)),
                min_size=n,
                max_size=n,
            )
        )
    )
    frac = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    theta = np.clip(lower + frac * (upper - lower), lower, upper)
    tau = np.array(draw(st.lists(tau_values, min_size=n, max_size=n)))
    if dt_values is None:
        dt_values = st.floats(min_value=1e-300, max_value=1e300)
    dt = draw(dt_values)
    return Projection(lower=lower, upper=upper, rate=rate), theta, tau, dt


@settings(max_examples=400, deadline=None)
@given(projection_case())
def test_estimate_never_leaves_bounds(case):
    projection, theta, tau, dt = case
    for _ in range(3):
        theta = projection.step(theta, tau, dt)
        assert theta.shape == (projection.size,)
        assert np.all(np.isfinite(theta))
        assert np.all(theta >= projection.lower)
        assert np.all(theta <= projection.upper)


@settings(max_examples=200, deadline=None)
@given(projection_case())
def test_rate_zero_freezes_the_entry(case):
    projection, theta, tau, dt = case
    frozen = ~projection.adapted
    new = projection.step(theta, tau, dt)
    np.testing.assert_array_equal(new[frozen], theta[frozen])


@settings(max_examples=200, deadline=None)
@given(projection_case(tau_values=moderate, dt_values=st.floats(1e-6, 1e-2)))
def test_inside_the_bounds_it_is_plain_forward_euler(case):
    projection, theta, tau, dt = case
    euler = theta + dt * (projection.rate * tau)
    inside = (euler > projection.lower) & (euler < projection.upper)
    new = projection.step(theta, tau, dt)
    np.testing.assert_array_equal(new[inside], euler[inside])


def test_plain_euler_example():
    projection = Projection(lower=[-1.0, 0.0], upper=[1.0, 10.0], rate=[2.0, 0.5])
    new = projection.step([0.0, 5.0], [3.0, -4.0], 1e-3)
    np.testing.assert_allclose(new, [6e-3, 5.0 - 2e-3], rtol=0, atol=1e-15)


def test_saturates_at_the_bound_within_one_step():
    projection = Projection(lower=[0.0, 0.0], upper=[1.0, 1.0], rate=[1.0, 1.0])
    new = projection.step([0.9, 0.1], [1e3, -1e3], 1e-3)
    np.testing.assert_array_equal(new, [1.0, 0.0])


def test_at_the_bound_pushing_outward_is_frozen_and_inward_moves():
    projection = Projection(lower=[0.0, 0.0], upper=[1.0, 1.0], rate=1.0)
    np.testing.assert_array_equal(projection.step([1.0, 0.0], [5.0, -5.0], 0.1), [1.0, 0.0])
    np.testing.assert_allclose(projection.step([1.0, 0.0], [-5.0, 5.0], 0.1), [0.5, 0.5])


def test_continuous_operator_cases_of_eq14():
    lower = np.array([0.0, 0.0, 0.0, 0.0, 0.0])
    upper = np.array([1.0, 1.0, 1.0, 1.0, 1.0])
    theta = np.array([1.0, 1.0, 0.0, 0.0, 0.5])
    tau = np.array([2.0, -2.0, -3.0, 3.0, -7.0])
    np.testing.assert_array_equal(proj(theta, tau, lower, upper), [0.0, -2.0, 0.0, 3.0, -7.0])


def test_derivative_is_proj_of_rate_times_tau():
    projection = Projection(lower=[0.0, 0.0], upper=[1.0, 1.0], rate=[10.0, 0.0])
    np.testing.assert_array_equal(projection.derivative([0.5, 0.5], [2.0, 2.0]), [20.0, 0.0])
    np.testing.assert_array_equal(projection.derivative([1.0, 0.5], [2.0, 2.0]), [0.0, 0.0])


def test_scalar_rate_is_broadcast_and_arrays_are_read_only():
    projection = Projection(lower=[0.0, 0.0, 0.0], upper=[1.0, 1.0, 1.0], rate=5.0)
    np.testing.assert_array_equal(projection.rate, [5.0, 5.0, 5.0])
    with pytest.raises(ValueError, match="read-only"):
        projection.lower[0] = -1.0


def test_lower_above_upper_is_rejected_with_index_and_values():
    with pytest.raises(ParameterError, match=r"lower\[1\] = 3\.0 > upper\[1\] = 2\.0"):
        Projection(lower=[0.0, 3.0], upper=[1.0, 2.0], rate=1.0)
    with pytest.raises(ParameterError, match=r"lower\[0\] = 2\.0 > upper\[0\] = 1\.0"):
        proj([1.0], [1.0], [2.0], [1.0])


def test_negative_rate_is_rejected_with_index_and_value():
    with pytest.raises(ParameterError, match=r"rate\[2\] = -0\.5 must be >= 0"):
        Projection(lower=[0.0] * 3, upper=[1.0] * 3, rate=[1.0, 0.0, -0.5])


def test_estimate_outside_bounds_is_rejected():
    projection = Projection(lower=[0.0, 0.0], upper=[1.0, 1.0], rate=1.0)
    with pytest.raises(
        ParameterError, match=r"theta_hat\[1\] = 1\.5 lies outside its bounds \[0\.0, 1\.0\]"
    ):
        projection.step([0.5, 1.5], [0.0, 0.0], 1e-3)
    with pytest.raises(ParameterError, match=r"theta0\[0\] = -1\.0 lies outside"):
        projection.check_estimate([-1.0, 0.5], name="theta0")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lower": [0.0, np.nan], "upper": [1.0, 1.0], "rate": 1.0}, r"lower\[1\] = nan"),
        ({"lower": [0.0, 0.0], "upper": [np.inf, 1.0], "rate": 1.0}, r"upper\[0\] = inf"),
        ({"lower": [0.0, 0.0], "upper": [1.0, 1.0], "rate": [1.0, np.nan]}, r"rate\[1\] = nan"),
    ],
)
def test_non_finite_construction_is_rejected(kwargs, message):
    with pytest.raises(NonFiniteError, match=message + " must be finite"):
        Projection(**kwargs)


def test_non_finite_step_inputs_are_rejected():
    projection = Projection(lower=[0.0, 0.0], upper=[1.0, 1.0], rate=1.0)
    with pytest.raises(NonFiniteError, match=r"theta_hat\[0\] = nan must be finite"):
        projection.step([np.nan, 0.5], [0.0, 0.0], 1e-3)
    with pytest.raises(NonFiniteError, match=r"tau\[1\] = -inf must be finite"):
        projection.step([0.5, 0.5], [0.0, -np.inf], 1e-3)
    with pytest.raises(NonFiniteError, match="dt = nan must be finite"):
        projection.step([0.5, 0.5], [0.0, 0.0], float("nan"))


@pytest.mark.parametrize(("dt", "shown"), [(0.0, "0.0"), (-1e-3, "-0.001")])
def test_non_positive_dt_is_rejected(dt, shown):
    projection = Projection(lower=[0.0], upper=[1.0], rate=1.0)
    with pytest.raises(ParameterError, match=f"dt = {shown} must be > 0"):
        projection.step([0.5], [1.0], dt)


def test_shape_mismatch_is_rejected():
    projection = Projection(lower=[0.0, 0.0], upper=[1.0, 1.0], rate=1.0)
    with pytest.raises(ShapeError, match=r"tau must have shape \(2,\), got shape \(3,\)"):
        projection.step([0.5, 0.5], [0.0, 0.0, 0.0], 1e-3)
    with pytest.raises(ShapeError, match=r"upper must have shape \(2,\)"):
        Projection(lower=[0.0, 0.0], upper=[1.0], rate=1.0)
