"""The rk45 integrator (sim/loop/integrator.py, native/integrator.hpp): the Dormand-Prince method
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
from sim.api import simulate
from sim.loop import run_python
from sim.loop.integrator import (
    DEFAULT_INTEGRATOR,
    DEFAULT_TOLERANCES,
    INTEGRATORS,
    AdaptiveTolerances,
    Rk45,
)
from sim.model.scenario import load_scenario
from sim.model.setup import build_setup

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


def _spool(omega: float, zeta: float, u: float):
    """x = [x_v, dx_v/dt]: x_v'' + 2 zeta omega x_v' + omega^2 x_v = omega^2 u (docs/design.md §7)."""

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return np.array([x[1], omega * omega * (u - x[0]) - 2.0 * zeta * omega * x[1]])

    return f


def _spool_exact(omega: float, zeta: float, u: float, x0: float, t: float) -> float:
    """Closed-form x_v(t) of :func:`_spool` from rest at x0 (underdamped, zeta < 1)."""
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    decay = math.exp(-zeta * omega * t)
    return u + (x0 - u) * decay * (math.cos(wd * t) + zeta * omega / wd * math.sin(wd * t))


def test_a_zero_scale_floor_changes_nothing() -> None:
    # max(|x|, |x5|, 0) = max(|x|, |x5|): the same steps and the same bits as no floor; the
    # ideal plant has none (its runs, the paper's tables among them, are unchanged)
    assert build_setup("set1").plant.error_scale_floor is None
    omega, zeta, dt = 3769.9, 0.7, 1e-3
    runs = []
    for floor in (None, np.zeros(2)):
        rk, x = Rk45(DEFAULT_TOLERANCES, floor), np.array([0.0, 0.0])
        for k, u in enumerate((1.0, 1.001, 0.999, 1.0)):
            x = rk.period(_spool(omega, zeta, u), k * dt, x, dt)
        runs.append((x.tobytes(), rk.stats.as_dict()))
    assert runs[0] == runs[1]


def test_the_spool_on_its_full_scale_meets_the_closed_form_in_fewer_steps() -> None:
    # small command changes around 1 V on a 10 V valve: measured against its own magnitude
    # the spool velocity (which returns to 0 every period) asks for far more steps than
    # against the valve's full scale, omega u_max; both stay within rtol of the full scale
    omega, zeta, dt, u_max = 3769.9, 0.7, 1e-3, 10.0
    commands = 1.0 + 1e-3 * np.sin(np.arange(40))
    results = {}
    for name, floor in (("own", None), ("full scale", np.array([u_max, omega * u_max]))):
        rk, x = Rk45(DEFAULT_TOLERANCES, floor), np.array([1.0, 0.0])
        worst = 0.0
        for k, u in enumerate(commands):
            x0 = float(x[0])
            assert x[1] == pytest.approx(0.0, abs=1e-3 * omega)  # nearly at rest
            x = rk.period(_spool(omega, zeta, float(u)), k * dt, np.array([x0, 0.0]), dt)
            worst = max(worst, abs(x[0] - _spool_exact(omega, zeta, float(u), x0, dt)))
        results[name] = (worst, rk.stats.accepted)
    assert results["full scale"][0] <= 1e-9 * u_max, results
    assert results["own"][0] <= 1e-9 * u_max, results
    assert results["full scale"][1] * 2 < results["own"][1], results


def test_the_scale_floor_is_validated() -> None:
    with pytest.raises(ParameterError, match="scale_floor"):
        Rk45(DEFAULT_TOLERANCES, np.array([1.0, -1.0]))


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


@needs_native
@pytest.mark.parametrize("controller", ["farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1"])
def test_rk45_with_the_spool_matches_rk4_with_20_substeps(controller: str):
    """The realistic preset (600 Hz spool, friction, leakage, air), cuff, 0.5 s: every signal
    within 1e-6 of its peak of RK4-20, with fewer than twice its plant evaluations (the spool's
    entries measured on the valve's full scale, docs/design.md §6; about 10x without)."""
    sc = load_scenario("set1").with_duration(0.5)
    runs = [
        simulate(sc, controller, "cuff", backend="native", integrator=i, hydraulics="realistic")
        for i in ("rk4", "rk45")
    ]
    a, b = runs
    assert a.status == b.status == "complete"
    sd, sw = signal_deviation(a.signals, b.signals)
    assert sd <= 1e-6, (sw, sd)
    evaluations = [r.meta["integrator_stats"]["evaluations"] for r in runs]
    assert evaluations[1] < 2 * evaluations[0], evaluations
