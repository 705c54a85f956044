"""The rk45 integrator (sim/integrator.py, native/integrator.hpp): the Dormand-Prince method
against closed forms, its step control, and its accuracy in the closed loop against fixed-step
RK4 with 20 substeps (native backend, 2 s; the 10 s and 20 s figures are in
docs/benchmarks.md, from ``python -m benchmarks.accuracy``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.accuracy import OPERANDS, metric_deviation, signal_deviation
from exodyn.errors import ParameterError
from sim import backends
from sim.integrator import (
    DEFAULT_INTEGRATOR,
    DEFAULT_TOLERANCES,
    INTEGRATORS,
    AdaptiveTolerances,
    Rk45,
)
from sim.loop import build_setup, run_python, simulate
from sim.scenario import load_scenario

native_ok = backends.native_available()[0]
needs_native = pytest.mark.skipif(not native_ok, reason="native backend not built")


def dp5_stability(z: complex) -> complex:
    """Stability function of Dormand-Prince 5(4) (the 5th-order solution): the degree-5 Taylor
    polynomial of exp(z) plus z^6 / 600 (Hairer, Norsett & Wanner, Solving ODE I, II.4)."""
    return sum(z**k / math.factorial(k) for k in range(6)) + z**6 / 600.0


def test_one_step_is_the_dp5_stability_polynomial() -> None:
    # loose tolerances: one step over the whole period; x' = lam x gives x1 = R(lam dt) x0
    lam, dt = -3.0, 0.2
    rk = Rk45(AdaptiveTolerances(rtol=0.5, atol=0.5, max_level=4))
    x = rk.period(lambda t, x: lam * x, 0.0, np.array([1.0, -2.0]), dt)
    r = dp5_stability(lam * dt).real
    np.testing.assert_allclose(x, [r, -2.0 * r], rtol=1e-15)
    assert rk.stats.accepted == 1 and rk.stats.evaluations == 7


def test_fifth_order_on_a_time_dependent_problem() -> None:
    # x' = cos(t) x, x(t) = exp(sin t): one step per period, global error falls as h^5
    def run(n: int) -> float:
        rk = Rk45(AdaptiveTolerances(rtol=0.9, atol=0.9, max_level=0))
        x = np.array([1.0])
        h = 2.0 / n
        for k in range(n):
            x = rk.period(lambda t, x: math.cos(t) * x, k * h, x, h)
        return abs(x[0] - math.exp(math.sin(2.0)))

    e1, e2 = run(20), run(40)
    assert 4.6 < math.log2(e1 / e2) < 5.4


def test_error_control_meets_the_tolerance_and_lands_on_the_period_end() -> None:
    # fast linear decay: the steps shrink; the result stays within a few tol of exp(lam dt)
    lam, dt = -2.0e4, 1e-3
    tol = AdaptiveTolerances(rtol=1e-10, atol=1e-14, max_level=10)
    rk = Rk45(tol)
    times = []

    def f(t: float, x: np.ndarray) -> np.ndarray:
        times.append(t)
        return lam * x

    x = rk.period(f, 0.5, np.array([1.0]), dt)
    exact = math.exp(lam * dt)  # 2e-9: ~400 steps, each within rtol of |x|
    assert abs(x[0] / exact - 1.0) < 1e-6
    assert rk.stats.accepted > 1 and rk.stats.rejected >= 1
    assert rk.stats.evaluations == 1 + 6 * (rk.stats.accepted + rk.stats.rejected)
    assert max(times) == 0.5 + dt  # the last stage is evaluated at the period's end
    # the step size carried to the next period is the one that worked
    assert rk.level > 0


def test_max_level_forces_acceptance() -> None:
    # a tolerance no step can meet: accepted at max_level and counted
    rk = Rk45(AdaptiveTolerances(rtol=1e-16, atol=1e-300, max_level=2))
    rk.period(lambda t, x: np.exp(50.0 * t) * x, 0.0, np.array([1.0]), 0.1)
    assert rk.level == 2 and rk.stats.forced == 4 and rk.stats.accepted == 4


def test_tolerances_are_validated() -> None:
    with pytest.raises(ParameterError, match="rtol"):
        AdaptiveTolerances(rtol=0.0)
    with pytest.raises(ParameterError, match="atol"):
        AdaptiveTolerances(atol=-1.0)
    with pytest.raises(ParameterError, match="max_level"):
        AdaptiveTolerances(max_level=31)


def test_default_is_rk45_and_unknown_names_are_refused() -> None:
    assert DEFAULT_INTEGRATOR == "rk45" and set(INTEGRATORS) == {"rk45", "rk4", "radau"}
    sc = load_scenario("set1").with_duration(0.005)
    with pytest.raises(ParameterError, match="integrator must be one of"):
        run_python(build_setup(sc, "farc-c2-l1"), integrator="euler")


def test_meta_records_integrator_tolerances_and_evaluations_python() -> None:
    sc = load_scenario("set1").with_duration(0.01)
    r = simulate(sc, "farc-c2-l1", backend="python")
    assert r.meta["integrator"] == "rk45"
    st = r.meta["integrator_stats"]
    assert st["tolerances"] == DEFAULT_TOLERANCES.as_dict()
    assert st["evaluations"] == 10 + 6 * (st["accepted"] + st["rejected"])
    q = simulate(sc, "farc-c2-l1", backend="python", integrator="rk4")
    assert q.meta["integrator_stats"] == {"evaluations": 10 * 4 * sc.substeps}


@needs_native
def test_meta_records_integrator_tolerances_and_evaluations_native() -> None:
    sc = load_scenario("set1").with_duration(0.01)
    r = simulate(sc, "farc-c2-l1", backend="native")
    p = simulate(sc, "farc-c2-l1", backend="python")
    assert r.meta["integrator"] == "rk45"
    assert r.meta["integrator_stats"] == p.meta["integrator_stats"]
    q = simulate(sc, "farc-c2-l1", backend="native", integrator="rk4")
    assert q.meta["integrator_stats"] == {"evaluations": 10 * 4 * sc.substeps}


# ------------------------------------------------------------------ closed-loop accuracy
@needs_native
@pytest.mark.parametrize("interface", ["paper", "cuff"])
@pytest.mark.parametrize("controller", ["farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1"])
@pytest.mark.parametrize("set_name", ["set1", "set2", "set3", "set4"])
def test_rk45_matches_rk4_with_20_substeps(set_name: str, controller: str, interface: str):
    """Every logged signal within 1e-6 of its peak, every metric within 1e-6 relative, with
    several times fewer plant evaluations. The loop errors z2, z3, z4 (differences of nearly
    equal quantities) on the peak of their operands, and within 1e-5 of their own peak: RK4
    with 40 substeps differs from 20 by 3e-6 of z4's own peak (C1), a floor of the loop."""
    sc = load_scenario(set_name).with_duration(2.0)
    assert sc.substeps == 20
    a = simulate(sc, controller, interface, backend="native", integrator="rk4")
    b = simulate(sc, controller, interface, backend="native", integrator="rk45")
    assert a.status == b.status == "complete"
    sd, sw = signal_deviation(a.signals, b.signals)
    md, mw = metric_deviation(a.metrics().as_dict(), b.metrics().as_dict())
    assert sd <= 1e-6, (sw, sd)
    own, ow = signal_deviation(
        {k: a.signals[k] for k in OPERANDS}, {k: b.signals[k] for k in OPERANDS}, own_peak=True
    )
    assert own <= 1e-5, (ow, own)
    assert md <= 1e-6, (mw, md)
    assert b.meta["integrator_stats"]["evaluations"] * 4 < a.meta["integrator_stats"]["evaluations"]
