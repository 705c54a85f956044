"""Tests of sim.results.metrics against hand-computed and closed-form values."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from exodyn.errors import NonFiniteError, ParameterError, ShapeError
from sim.results.metrics import (
    AxisMetrics,
    Metrics,
    compute_metrics,
    final_value,
    l2_norm,
    peak,
    saturation_time,
    signal_statistics,
)


def make_signals(t: np.ndarray, **overrides: np.ndarray) -> dict[str, np.ndarray]:
    """Minimal valid signals (all zero) on the sample times ``t``, with ``overrides``."""
    n = t.size
    signals = {
        "t": t,
        "F_hm": np.zeros((n, 2)),
        "u": np.zeros((n, 2)),
        "x_h": np.zeros((n, 2)),
        "x_e": np.zeros((n, 3)),
    }
    signals.update(overrides)
    return signals


# ---------------------------------------------------------------------------------------------
# Elementary statistics on synthetic signals
# ---------------------------------------------------------------------------------------------


def test_constant_signal_on_nonuniform_grid():
    t = np.array([0.0, 0.1, 0.15, 0.7, 2.0])
    f = np.full(t.size, -3.5)
    stats = signal_statistics(t, f)
    assert stats.max == 3.5
    assert stats.final == 3.5
    assert stats.l2 == pytest.approx(3.5, rel=1e-15)


def test_linear_ramp_closed_form_and_exact_trapezoid():
    # F = a t on [0, T]: L2 = |a| T / sqrt(3). The trapezoidal rule over N uniform samples
    # integrates t^2 to T^3/3 + T h^2/6 exactly, which gives the discrete value to rounding.
    a, duration, n = -0.25, 10.0, 10001
    t = np.linspace(0.0, duration, n)
    h = duration / (n - 1)
    f = a * t
    closed_form = abs(a) * duration / math.sqrt(3.0)
    trapezoid = abs(a) * math.sqrt((duration**3 / 3.0 + duration * h**2 / 6.0) / duration)
    assert l2_norm(t, f) == pytest.approx(trapezoid, rel=1e-12)
    assert l2_norm(t, f) == pytest.approx(closed_form, rel=1e-8)
    assert peak(f) == pytest.approx(abs(a) * duration, rel=1e-15)
    assert final_value(f) == pytest.approx(abs(a) * duration, rel=1e-15)


@pytest.mark.parametrize("phase", [0.0, 0.3, -math.pi / 2])
@pytest.mark.parametrize("periods", [1, 5])
def test_sinusoid_over_whole_periods(phase: float, periods: int):
    amplitude, period = 0.01, 4.0
    t = np.linspace(0.0, periods * period, periods * 400 + 1)
    f = amplitude * np.sin(2.0 * math.pi * t / period + phase)
    assert l2_norm(t, f) == pytest.approx(amplitude / math.sqrt(2.0), rel=1e-12)


def test_nonuniform_sampling_hand_computed():
    # F^2 = [1, 4, 0]; trapezoid = (1 + 4)/2 * 1 + (4 + 0)/2 * 2 = 6.5; T = 3.
    t = np.array([0.0, 1.0, 3.0])
    f = np.array([1.0, -2.0, 0.0])
    stats = signal_statistics(t, f)
    assert stats.l2 == pytest.approx(math.sqrt(6.5 / 3.0), rel=1e-15)
    assert stats.max == 2.0
    assert stats.final == 0.0


def test_nonuniform_sampling_exact_when_square_is_linear():
    # F = sqrt(t): F^2 = t is integrated exactly by the trapezoidal rule on any grid, so
    # L2^2 = (t1^2 - t0^2) / (2 (t1 - t0)) = (t0 + t1) / 2.
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0.5, 9.0, size=300))
    f = np.sqrt(t)
    assert l2_norm(t, f) == pytest.approx(math.sqrt((t[0] + t[-1]) / 2.0), rel=1e-12)


def test_column_wise_statistics():
    t = np.array([0.0, 1.0, 3.0])
    values = np.array([[1.0, 5.0], [-2.0, 5.0], [0.0, -5.0]])
    np.testing.assert_allclose(peak(values), [2.0, 5.0])
    np.testing.assert_allclose(final_value(values), [0.0, 5.0])
    np.testing.assert_allclose(l2_norm(t, values), [math.sqrt(6.5 / 3.0), 5.0], rtol=1e-15)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.integers(-(10**6), 10**6), min_size=2, max_size=40),
    st.floats(1e-3, 10.0),
    st.floats(-100.0, 100.0),
)
def test_l2_is_a_weighted_rms(values: list[int], step: float, shift: float):
    # The trapezoidal mean of F^2 is a convex combination of the samples' F^2.
    # (Magnitudes from 1e-3 to 1e3: squares below about 1e-154 would underflow.)
    f = 1e-3 * np.array(values, dtype=float)
    t = shift + step * np.cumsum(np.linspace(1.0, 2.0, f.size))
    result = l2_norm(t, f)
    assert np.min(np.abs(f)) * (1 - 1e-12) <= result <= np.max(np.abs(f)) * (1 + 1e-12)
    assert l2_norm(t, 3.0 * f) == pytest.approx(3.0 * result, rel=1e-12, abs=1e-300)


# ---------------------------------------------------------------------------------------------
# Paper Table 1 from the closed-form loop of docs/design.md §6
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("num", "den", "paper_max", "paper_l2"),
    [
        ([1.0, 0.0, 0.0], [1.0, 20.0, 100.0], 2.41e-4, 1.66e-4),  # FARC + C2 + L1
        ([1.0, 0.0], [1.0, 20.0], 7.83e-4, 5.54e-4),  # FSMC + C3 + L1
    ],
)
def test_closed_form_loop_reproduces_paper_table_1(num, den, paper_max, paper_l2):
    # With x_e = x_m and K = 1 N/m, F = K s^2 x_h / (s^2 + K K1 s + K Gamma1) (FARC) or
    # F = K s x_h / (s + K K1) (FSMC), K1 = 20, Gamma1 = 100; Set 1 x_h, T = 10 s, t_s = 1 ms.
    t = np.arange(10001) * 1e-3
    x_h = -0.0499 + 0.01 * np.sin(math.pi * t / 2 - math.pi / 2)
    _, force, _ = signal.lsim((num, den), x_h - x_h[0], t)
    forces = np.column_stack([force, force])
    metrics = compute_metrics(make_signals(t, F_hm=forces))
    for axis in (metrics.x, metrics.y):
        assert axis.max == pytest.approx(paper_max, rel=5e-3)  # the paper prints 3 digits
        assert axis.l2 == pytest.approx(paper_l2, rel=5e-3)


# ---------------------------------------------------------------------------------------------
# Saturation
# ---------------------------------------------------------------------------------------------

T_SAT = np.array([0.0, 0.5, 1.5, 2.0])
U_CMD = np.array([12.0, 5.0, -12.0, 12.0])
U_APPLIED = np.clip(U_CMD, -10.0, 10.0)


def test_saturation_time_zero_order_hold_nonuniform():
    # Samples 0, 2 and 3 are saturated; each holds until the next sample: 0.5 + 0.5 + 0 s.
    assert saturation_time(T_SAT, U_APPLIED, U_CMD) == pytest.approx(1.0, rel=1e-15)
    assert saturation_time(T_SAT, U_APPLIED, U_CMD, limit=10.0) == pytest.approx(1.0)
    assert saturation_time(T_SAT, U_APPLIED, limit=10.0) == pytest.approx(1.0)
    # A higher limit than the one applied: the command never exceeds it.
    assert saturation_time(T_SAT, U_APPLIED, U_CMD, limit=20.0) == 0.0


def test_saturation_time_per_column_and_rounding_tolerance():
    u_cmd = np.column_stack([U_CMD, U_CMD * 0.1])
    u = np.column_stack([U_APPLIED, U_CMD * 0.1 * (1 - 1e-13)])  # rounding, not saturation
    np.testing.assert_allclose(saturation_time(T_SAT, u, u_cmd), [1.0, 0.0])


def test_saturation_time_needs_command_or_limit():
    with pytest.raises(ParameterError, match="commanded voltage, a saturation limit"):
        saturation_time(T_SAT, U_APPLIED)
    with pytest.raises(ParameterError, match="limit must be a finite positive voltage"):
        saturation_time(T_SAT, U_APPLIED, limit=-1.0)
    with pytest.raises(ShapeError, match="commanded must have the shape of applied"):
        saturation_time(T_SAT, np.column_stack([U_APPLIED, U_APPLIED]), U_CMD)


# ---------------------------------------------------------------------------------------------
# compute_metrics on a whole run
# ---------------------------------------------------------------------------------------------


def run_signals() -> dict[str, np.ndarray]:
    t = np.array([0.0, 1.0, 3.0])
    return make_signals(
        t,
        F_hm=np.array([[1.0, 0.5], [-2.0, 0.5], [0.0, -0.5]]),
        u=np.array([[3.0, -10.0], [-4.0, 1.0], [1.0, 2.0]]),
        u_cmd=np.array([[3.0, -25.0], [-4.0, 1.0], [1.0, 2.0]]),
        x_h=np.array([[0.1, 1.0], [0.1, 1.0], [0.1, 1.0]]),
        x_e=np.array([[0.1, 1.0, -1.7], [0.2, 1.0, -1.7], [0.1, 0.7, 9.9]]),
        tau_ez=np.array([-14.7, -14.7, -14.7]),
        theta_q=np.zeros((3, 0)),
        anything_else=np.ones((3, 5)),
    )


def test_compute_metrics_hand_computed():
    m = compute_metrics(run_signals())
    assert isinstance(m, Metrics)
    assert m.x == AxisMetrics(max=2.0, final=0.0, l2=pytest.approx(math.sqrt(6.5 / 3.0)), u_max=4.0)
    assert m.y.max == 0.5 and m.y.final == 0.5 and m.y.l2 == pytest.approx(0.5)
    # The paper pairs the x-axis row with the knee valve and the y-axis row with the hip valve.
    assert m.x.u_max == 4.0
    assert m.y.u_max == 10.0
    # Tracking error x_h - x_e[:, :2]: x = [0, -0.1, 0], y = [0, 0, 0.3]; the angle is ignored.
    assert m.tracking_x.max == pytest.approx(0.1)
    assert m.tracking_x.final == pytest.approx(0.0)
    assert m.tracking_x.l2 == pytest.approx(math.sqrt((0.01 / 2 + 0.01 * 2 / 2) / 3.0))
    assert m.tracking_y.final == pytest.approx(0.3)
    assert m.tracking_y.l2 == pytest.approx(math.sqrt((0.09 * 2 / 2) / 3.0))
    assert m.knee_valve.command_max == 4.0
    assert m.hip_valve.command_max == 25.0
    assert m.saturation_time == (0.0, 1.0)
    assert m.command_max == (4.0, 25.0)
    assert m.wearer_torque is not None and m.wearer_torque.l2 == pytest.approx(14.7)
    assert m.duration == 3.0 and m.samples == 3


def test_as_dict_contract_is_json_serialisable():
    d = compute_metrics(run_signals()).as_dict()
    assert set(d["x"]) == {"max", "final", "l2", "u_max"}
    assert set(d["y"]) == {"max", "final", "l2", "u_max"}
    assert set(d["tracking"]) == {"x", "y"}
    assert set(d["tracking"]["x"]) == {"max", "final", "l2"}
    assert d["x"]["u_max"] == 4.0 and d["y"]["u_max"] == 10.0
    assert d["valves"]["hip"]["saturation_time"] == 1.0
    assert json.loads(json.dumps(d)) == d


def test_optional_signals_absent():
    signals = run_signals()
    del signals["u_cmd"], signals["tau_ez"]
    m = compute_metrics(signals)
    assert m.saturation_time == (None, None)
    assert m.knee_valve.command_max is None
    assert m.wearer_torque is None
    assert compute_metrics(signals, valve_limit=10.0).saturation_time == (0.0, 1.0)
    assert "u_M (V)" in m.table()


# ---------------------------------------------------------------------------------------------
# Input validation
# ---------------------------------------------------------------------------------------------


def test_missing_signal():
    signals = run_signals()
    del signals["x_h"]
    with pytest.raises(ParameterError, match=r"missing \['x_h'\]"):
        compute_metrics(signals)


def test_mismatched_lengths():
    signals = run_signals()
    signals["F_hm"] = signals["F_hm"][:2]
    with pytest.raises(ShapeError, match=r"F_hm must have shape \(3, 2\).*got shape \(2, 2\)"):
        compute_metrics(signals)
    with pytest.raises(ShapeError, match="values must have shape"):
        l2_norm([0.0, 1.0, 2.0], [1.0, 2.0])


def test_wrong_column_count():
    signals = run_signals()
    signals["x_e"] = signals["x_e"][:, :2]
    with pytest.raises(ShapeError, match=r"x_e must have shape \(3, 3\)"):
        compute_metrics(signals)


def test_nan_is_reported_with_its_index():
    signals = run_signals()
    signals["F_hm"] = signals["F_hm"].copy()
    signals["F_hm"][1, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"F_hm\[1, 1\] = nan"):
        compute_metrics(signals)
    with pytest.raises(NonFiniteError, match=r"t\[2\] = inf"):
        l2_norm([0.0, 1.0, np.inf], [1.0, 2.0, 3.0])


def test_too_few_samples():
    with pytest.raises(ShapeError, match="at least 2 samples"):
        compute_metrics(make_signals(np.array([0.0])))
    with pytest.raises(ShapeError, match="at least 2 samples"):
        l2_norm([0.0], [1.0])
    with pytest.raises(ShapeError, match="N >= 1"):
        peak(np.zeros(0))


def test_time_must_increase():
    with pytest.raises(ParameterError, match=r"strictly increasing, but t\[2\] = 1.0 s"):
        l2_norm([0.0, 1.0, 1.0], [1.0, 2.0, 3.0])
    with pytest.raises(ShapeError, match=r"shape \(N,\)"):
        l2_norm(np.zeros((3, 1)), [1.0, 2.0, 3.0])


def test_non_numeric_input():
    with pytest.raises(ShapeError, match="numeric"):
        peak(["a", "b"])
