"""Tests of the three-level controller sets (arc/controller_set.py) and their default gains.

* Names: ``<high>-<middle>-<low>``, high in {farc, fsmc}, middle in {c1, c2, c3}, low l1; an
  unknown name raises ParameterError listing the valid ones.
* Bad input: a non-positive gain, bounds with min > max, an initial estimate outside its bounds
  or a NaN in a measurement raise an error naming the quantity and its value; no command is NaN.
* The paper's three sets closed on the full plant (native backend, Set 1, 2 s): with ideal
  sensors and a fast inner loop the interaction force follows from the high level alone
  (docs/design.md §6), so the oracle is the high-level closed form F = K s² x_h / (s² + K K1 s +
  K Gamma1) (FARC) or K s x_h / (s + K K1) (FSMC) with each set's gains, integrated by
  scipy.signal.lsim over the same horizon. The ranking FARC+C2+L1 < FSMC+C3+L1 < FARC+C1+L1 in
  L2 force on both axes follows.
* Default gains: the rule of Eq. (34) with sup lambda_max(M_ea) over the scenarios' workspace,
  recomputed here with an independent algorithm (M_x = (J M^-1 J^T)^-1, Pinocchio's ABA-based
  M^-1 instead of the CRBA) and checked against the numbers of docs/design.md §§2, 5.

Run with ``pytest -s`` to see the measured numbers.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pinocchio as pin
import pytest
from scipy import signal

from arc.base import Measurement
from arc.controller_set import (
    CONTROLLER_NAMES,
    PAPER_CONTROLLERS,
    ControllerSet,
    parse_controller_name,
)
from arc.gains import default_gains
from arc.high_level import ForceIntentController, HighLevelGains
from arc.low_level import ForceTrackingGains
from arc.middle_level import ARCMotionController, MotionARCGains, PIDGains, PIDMotionController
from exodyn.errors import KinematicsError, NonFiniteError, ParameterError
from exodyn.hydraulics import load_hydraulic_params
from exodyn.interface import load_interface_params
from exodyn.leg import load_leg
from sim.api import simulate
from sim.model.setup import build_setup
from sim.results.metrics import l2_norm

EXPECTED_NAMES = {
    "farc-c1-l1",
    "farc-c2-l1",
    "farc-c3-l1",
    "fsmc-c1-l1",
    "fsmc-c2-l1",
    "fsmc-c3-l1",
}
DURATION = 2.0  # s of Set 1 on the full plant per controller set (native backend)


@pytest.fixture(scope="module")
def leg():
    return load_leg()


@pytest.fixture(scope="module")
def hydraulics():
    return load_hydraulic_params()


@pytest.fixture(scope="module")
def paper():
    return load_interface_params("paper")


@pytest.fixture(scope="module")
def gains(leg, paper):
    return default_gains(leg, paper)


@pytest.fixture(scope="module")
def first_measurement():
    """The Set 1 plant at rest at t = 0 (docs/design.md §6), as the sensors see it."""
    setup = build_setup("set1", "farc-c2-l1")
    plant = setup.plant
    out = plant.outputs(0.0, plant.initial_state(0.0))
    return Measurement(0.0, out.force_xy, out.tau_ez, out.q, out.dq, out.p1, out.p2)


# ============================================================================ names
def test_the_valid_names(leg, hydraulics, paper, gains):
    assert set(CONTROLLER_NAMES) == EXPECTED_NAMES
    assert set(PAPER_CONTROLLERS) == {"farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1"}
    for name in EXPECTED_NAMES:
        high, middle, low = name.split("-")
        assert parse_controller_name(name) == (high, middle, low)
        assert parse_controller_name(f"  {name.upper()} ") == (high, middle, low)
        cs = ControllerSet(name, leg, hydraulics, paper, gains)
        assert cs.name == name
        assert cs.high.adaptive is (high == "farc")
        assert cs.high.gains == (gains.high_c1 if middle == "c1" else gains.high)
        if middle == "c1":
            assert isinstance(cs.middle, PIDMotionController)
        else:
            assert isinstance(cs.middle, ARCMotionController)
            assert cs.middle.adaptive is (middle == "c2")


@pytest.mark.parametrize(
    "bad", ["farc-c4-l1", "pid", "farc-c2", "farc-c2-l2", "", "farc_c2_l1", "farc-c2-l1-x", "arc"]
)
def test_an_unknown_name_lists_the_valid_ones(leg, hydraulics, paper, gains, bad):
    with pytest.raises(ParameterError) as info:
        parse_controller_name(bad)
    message = str(info.value)
    assert f"unknown controller '{bad}'" in message
    for name in EXPECTED_NAMES:
        assert name in message
    with pytest.raises(ParameterError, match="unknown controller"):
        ControllerSet(bad, leg, hydraulics, paper, gains)


def test_simulate_refuses_an_unknown_name_before_running():
    with pytest.raises(ParameterError, match="valid names: farc-c1-l1"):
        simulate("set1", "farc-c9-l1", duration=0.01)


# ============================================================================ bad input
ARC_OK = {"K2": (60.0, 60.0), "K3": (6000.0, 6000.0), "Gamma2": (0.0,) * 9}
L1_OK = {"K4": (100.0, 100.0), "Gamma3": (0.0, 0.0, 2.5e5, 2.5e5)}
PID_OK = {"Kp": (1.0, 1.0), "Ki": (1.0, 1.0), "Kd": (1.0, 1.0), "Vf": (1.0, 1.0)}
HIGH_OK = {"K1": (20.0, 20.0), "Gamma1": (0.0, 0.0, 100.0, 100.0)}


@pytest.mark.parametrize(
    ("cls", "base", "change", "pattern"),
    [
        (
            HighLevelGains,
            HIGH_OK,
            {"K1": (0.0, 20.0)},
            r"key 'K1'\[0\] = 0.0 is out of range; allowed \(0, inf\)",
        ),
        (
            HighLevelGains,
            HIGH_OK,
            {"K1": (20.0, -3.0)},
            r"key 'K1'\[1\] = -3.0 is out of range; allowed \(0, inf\)",
        ),
        (
            HighLevelGains,
            HIGH_OK,
            {"K1": (math.nan, 20.0)},
            r"key 'K1'\[0\] = nan is out of range; allowed \(0, inf\)",
        ),
        (
            HighLevelGains,
            HIGH_OK,
            {"Gamma1": (0, 0, -5.0, 1)},
            r"key 'Gamma1'\[2\] = -5.0 is out of range; allowed \[0, inf\)",
        ),
        (
            HighLevelGains,
            HIGH_OK,
            {"delta_range": 0.0},
            r"key 'delta_range' = 0.0 is out of range; allowed \(0, inf\)",
        ),
        (
            HighLevelGains,
            HIGH_OK,
            {"compliance_bounds": (2.0, 1.0)},
            r"compliance_bounds = \(2.0, 1.0\): need 0 < min <= max",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"K2": (60.0, 0.0)},
            r"key 'K2'\[1\] = 0.0 is out of range; allowed \(0, inf\)",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"K3": (-1.0, 6000.0)},
            r"key 'K3'\[0\] = -1.0 is out of range; allowed \(0, inf\)",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"Gamma2": (0.0,) * 8 + (-2.0,)},
            r"key 'Gamma2'\[8\] = -2.0 is out of range; allowed \[0, inf\)",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"Gamma2": (1.0,) * 3},
            r"key 'Gamma2': expected a list of 9 numbers each in \[0, inf\) \(rates of m_back, .*, Delta_3any\), got \(1\.0, 1\.0, 1\.0\)",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"beta_scale": 0.5},
            r"key 'beta_scale' = 0.5 is out of range; allowed \[1, inf\)",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"delta_max": -1.0},
            r"key 'delta_max' = -1.0 is out of range; allowed \(0, inf\)",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"damping_max": 0.0},
            r"key 'damping_max' = 0.0 is out of range; allowed \(0, inf\)",
        ),
        (
            MotionARCGains,
            ARC_OK,
            {"beta_abs": math.nan},
            r"key 'beta_abs' = nan is out of range; allowed \(0, inf\)",
        ),
        (
            ForceTrackingGains,
            L1_OK,
            {"K4": (0.0, 100.0)},
            r"key 'K4'\[0\] = 0.0 is out of range; allowed \(0, inf\)",
        ),
        (
            ForceTrackingGains,
            L1_OK,
            {"K4": (100.0, -1.0)},
            r"key 'K4'\[1\] = -1.0 is out of range; allowed \(0, inf\)",
        ),
        (
            ForceTrackingGains,
            L1_OK,
            {"Gamma3": (0.0, -1.0, 0.0, 0.0)},
            r"key 'Gamma3'\[1\] = -1.0 is out of range; allowed \[0, inf\)",
        ),
        (
            ForceTrackingGains,
            L1_OK,
            {"beta_ratio": 0.5},
            r"key 'beta_ratio' = 0.5 is out of range; allowed \[1, inf\)",
        ),
        (
            ForceTrackingGains,
            L1_OK,
            {"delta_max": 0.0},
            r"key 'delta_max' = 0.0 is out of range; allowed \(0, inf\)",
        ),
        (
            ForceTrackingGains,
            L1_OK,
            {"derivative_bandwidth": -500.0},
            r"key 'derivative_bandwidth' = -500.0 is out of range; allowed \(0, inf\)",
        ),
        (
            PIDGains,
            PID_OK,
            {"Kp": (0.0, 1.0)},
            r"key 'Kp'\[0\] = 0.0 is out of range; allowed \(0, inf\)",
        ),
        (
            PIDGains,
            PID_OK,
            {"Ki": (1.0, -2.0)},
            r"key 'Ki'\[1\] = -2.0 is out of range; allowed \[0, inf\)",
        ),
        (
            PIDGains,
            PID_OK,
            {"Kd": (math.nan, 1.0)},
            r"key 'Kd'\[0\] = nan is out of range; allowed \[0, inf\)",
        ),
        (
            PIDGains,
            PID_OK,
            {"Vf": (-1.0, 1.0)},
            r"key 'Vf'\[0\] = -1.0 is out of range; allowed \[0, inf\)",
        ),
    ],
)
def test_a_bad_gain_names_itself_and_its_value(cls, base, change, pattern):
    with pytest.raises(ParameterError, match=pattern):
        cls(**{**base, **change})


def test_an_initial_compliance_estimate_outside_its_bounds(leg, hydraulics, paper, gains):
    """1/K = 1 m/N (paper interface) is outside compliance bounds [2, 3] m/N."""
    from dataclasses import replace

    high = HighLevelGains(**HIGH_OK, compliance_bounds=(2.0, 3.0))
    ctrl = ForceIntentController(high, np.array([1.0, 1.0]), 1e-3)
    with pytest.raises(ParameterError, match=r"theta_F\[0\] = 1.0 lies outside .*\[2.0, 3.0\]"):
        ctrl.initialise(np.zeros(2), np.array([-0.06, 1.08]))
    cs = ControllerSet("farc-c2-l1", leg, hydraulics, paper, replace(gains, high=high))
    m = Measurement(0.0, np.zeros(2), 0.0, leg.inverse_kinematics([-0.06, 1.08, -1.759]),
                    np.zeros(3), np.full(2, 5e6), np.full(2, 5e6))  # fmt: skip
    with pytest.raises(ParameterError, match=r"theta_F\[0\] = 1.0 lies outside"):
        cs.initialise(m)


def test_an_initial_damping_estimate_outside_its_bounds(leg):
    """The nominal knee damping 1.0 N m s/rad is above damping_max = 0.7."""
    g = MotionARCGains(**ARC_OK, damping_max=0.7)
    with pytest.raises(ParameterError, match=r"theta_q\[5\] = 1.0 lies outside .*\[0.0, 0.7\]"):
        ARCMotionController(leg, g, 1e-3)


@pytest.mark.parametrize("field", ["force_xy", "q", "dq", "p1", "p2", "tau_ez", "t"])
@pytest.mark.parametrize("name", sorted(PAPER_CONTROLLERS))
def test_a_nan_measurement_is_named(leg, hydraulics, paper, gains, first_measurement, name, field):
    cs = ControllerSet(name, leg, hydraulics, paper, gains)
    value = getattr(first_measurement, field)
    if np.ndim(value) == 0:
        bad = math.nan
    else:
        bad = np.array(value, dtype=float)
        bad[-1] = math.nan
    broken = first_measurement._replace(**{field: bad})
    with pytest.raises(NonFiniteError, match=rf"measurement {field} = .*nan.* is not finite"):
        cs.initialise(broken)
    cs.initialise(first_measurement)
    u = cs.step(first_measurement._replace(t=1e-3))
    assert np.all(np.isfinite(u))
    broken = broken._replace(t=2e-3) if field != "t" else broken
    with pytest.raises(NonFiniteError, match=rf"measurement {field} = .*nan.* is not finite"):
        cs.step(broken)


@pytest.mark.parametrize("name", sorted(PAPER_CONTROLLERS))
def test_huge_chamber_pressures_saturate_the_valves_towards_a_lower_load(
    leg, hydraulics, paper, gains, first_measurement, name
):
    """P1 = 1e300 Pa in both chambers 1: F_L = A1 P1 - A2 P2 is far above any desired load,
    so the force loop (L1, Eq. 28) commands a huge negative voltage, clipped at -u_lim."""
    cs = ControllerSet(name, leg, hydraulics, paper, gains)
    cs.initialise(first_measurement)
    with np.errstate(all="ignore"):
        u = cs.step(first_measurement._replace(t=1e-3, p1=np.array([1e300, 1e300])))
    assert np.array_equal(u, [-hydraulics.valve_limit] * 2)
    assert np.all(cs.signals()["u_cmd"] < -1e100)


@pytest.mark.parametrize("name", sorted(PAPER_CONTROLLERS))
def test_a_huge_negative_chamber_2_pressure_saturates_only_its_valve(
    leg, hydraulics, paper, gains, first_measurement, name
):
    """P2 = -1e300 Pa at the knee: its F_L is huge, its valve saturates at -u_lim; the hip
    (P2 = 0 instead of its rest value, a finite excess load) gets a finite negative command."""
    cs = ControllerSet(name, leg, hydraulics, paper, gains)
    cs.initialise(first_measurement)
    with np.errstate(all="ignore"):
        u = cs.step(first_measurement._replace(t=1e-3, p2=np.array([-1e300, 0.0])))
    assert u[0] == -hydraulics.valve_limit
    assert -hydraulics.valve_limit < u[1] < 0.0
    assert u[1] == cs.signals()["u_cmd"][1]  # not clipped


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"dq": np.array([1e200, -1e200, 1e200])}, r"^tau\[0\] = -?inf must be finite"),
        ({"force_xy": np.array([1e308, -1e308])}, r"^tau\[0\] = nan must be finite"),
    ],
    ids=["dq-huge", "force-huge"],
)
@pytest.mark.parametrize("name", sorted(PAPER_CONTROLLERS))
def test_overflowing_measurements_stop_at_the_first_adaptation_law(
    leg, hydraulics, paper, gains, first_measurement, name, change, pattern
):
    """Finite measurements whose products overflow (|dq| = 1e200 rad/s, |F| = 1e308 N) make
    the first adaptation law's input tau non-finite; the projection names it, no command."""
    cs = ControllerSet(name, leg, hydraulics, paper, gains)
    cs.initialise(first_measurement)
    with np.errstate(all="ignore"), pytest.raises(NonFiniteError, match=pattern):
        cs.step(first_measurement._replace(t=1e-3, **change))


@pytest.mark.parametrize("name", sorted(PAPER_CONTROLLERS))
def test_a_straight_knee_measurement_is_a_kinematics_error(
    leg, hydraulics, paper, gains, first_measurement, name
):
    """q = (1, 0, -0.5) rad: the knee straight, J singular; an exodyn error names the pose."""
    cs = ControllerSet(name, leg, hydraulics, paper, gains)
    cs.initialise(first_measurement)
    with pytest.raises(KinematicsError, match="singular|straight"):
        cs.step(first_measurement._replace(t=1e-3, q=np.array([1.0, 0.0, -0.5])))


# ============================================================================ full plant
def _closed_form_force(K1: float, Gamma1: float, adaptive: bool, t: np.ndarray) -> np.ndarray:
    """F of the high level alone with x_e = x_m, K = 1 N/m, for Set 1's x_h - x_h(0)."""
    w = math.pi / 2
    x_h = 0.01 * (1.0 - np.cos(w * t))  # 0.01 sin(w t - pi/2) + 0.01, per axis
    system = ([1.0, 0.0, 0.0], [1.0, K1, Gamma1]) if adaptive else ([1.0, 0.0], [1.0, K1])
    return signal.lsim(system, x_h, t)[1]


@pytest.fixture(scope="module")
def full_runs():
    """Set 1 for DURATION s with each of the paper's sets (native backend, RK4, 20 substeps)."""
    return {
        name: simulate("set1", name, duration=DURATION, backend="native")
        for name in PAPER_CONTROLLERS
    }


def test_full_plant_runs_are_bounded_and_follow_the_high_level(full_runs, gains):
    for name, result in full_runs.items():
        assert result.status == "complete", result.meta["message"]
        t, F = result["t"], result["F_hm"]
        assert t[-1] == pytest.approx(DURATION)
        high = gains.high_c1 if name == "farc-c1-l1" else gains.high
        adaptive = name.startswith("farc")
        for axis in (0, 1):
            oracle = _closed_form_force(high.K1[axis], high.Gamma1[2 + axis], adaptive, t)
            got, want = l2_norm(t, F[:, axis]), l2_norm(t, oracle)
            peak, want_peak = np.max(np.abs(F[:, axis])), np.max(np.abs(oracle))
            print(f"\n{name} axis {'xy'[axis]}: L2 {got:.5e} N (closed form {want:.5e}), "
                  f"peak {peak:.4e} N (closed form {want_peak:.4e})")  # fmt: skip
            assert got == pytest.approx(want, rel=0.01)
            assert peak == pytest.approx(want_peak, rel=0.02)
        assert np.all(np.abs(result["u"]) <= 10.0)
        if name != "farc-c1-l1":
            # docs/design.md §6: the ARC middle loop tracks x_m to below 1e-6 m
            assert np.max(np.abs(result["z2"])) < 1e-6


def test_full_plant_ranking_in_l2_force(full_runs):
    """FARC+C2+L1 < FSMC+C3+L1 < FARC+C1+L1 in L2[F_hm] on each axis (paper Table 1)."""
    l2 = {name: l2_norm(r["t"], r["F_hm"]) for name, r in full_runs.items()}
    print("\nL2[F_hm] over", DURATION, "s:", {k: v.tolist() for k, v in l2.items()})
    assert np.all(l2["farc-c2-l1"] < l2["fsmc-c3-l1"])
    assert np.all(l2["fsmc-c3-l1"] < l2["farc-c1-l1"])


# ============================================================================ default gains
def _m_ea_by_inverse_inertia(leg, q: np.ndarray) -> np.ndarray:
    """M_ea = [(J M^-1 J^T)^-1]_aa with M^-1 from Pinocchio's ABA-based computeMinverse."""
    data = leg.model.createData()
    Minv = pin.computeMinverse(leg.model, data, q)
    Minv = np.triu(Minv) + np.triu(Minv, 1).T
    J = leg.jacobian(q)
    return np.linalg.inv(J @ Minv @ J.T)[:2, :2]


def _sup_lambda_max(leg, poses) -> float:
    return max(
        np.linalg.eigvalsh(_m_ea_by_inverse_inertia(leg, leg.inverse_kinematics(p)))[-1]
        for p in poses
    )


# docs/design.md §6: x_h = (-0.0499, 1.0869) + 0.01 sin(.) m; x_ez in [-1.759, -1.359] (Set 3)
X_RANGE, Y_RANGE, Z_RANGE = (-0.0599, -0.0399), (1.0769, 1.0969), (-1.759, -1.359)


def test_rule_bound_m_ea_max(gains, leg):
    """sup lambda_max(M_ea) over the scenarios' workspace box, by an independent algorithm, and
    at least the sup along Set 3's own trajectory; docs/design.md §2: about 35.2 kg."""
    box = itertools.product(
        np.linspace(*X_RANGE, 5), np.linspace(*Y_RANGE, 5), np.linspace(*Z_RANGE, 9)
    )
    sup_box = _sup_lambda_max(leg, [np.array(p) for p in box])
    s = np.sin(math.pi / 2 * np.linspace(0.0, 4.0, 81) - math.pi / 2)
    set3 = [np.array([-0.0499 + 0.01 * si, 1.0869 + 0.01 * si, -1.559 + 0.2 * si]) for si in s]
    sup_set3 = _sup_lambda_max(leg, set3)
    m = gains.rule["m_ea_max"]
    print(f"\nm_ea_max {m:.4f} kg; box sup {sup_box:.4f}, Set 3 trajectory sup {sup_set3:.4f}")
    assert m == pytest.approx(sup_box, rel=1e-9)
    assert m >= sup_set3
    assert m == pytest.approx(35.2, rel=0.01)


def test_rule_gains_for_the_paper_interface(gains):
    """Eq. (34) with omega_d = (10, 60, 500) rad/s, xi_d = (1, 1.414, 1), beta ratio 10, K = 1."""
    r = gains.rule
    m = r["m_ea_max"]
    assert r["kf_max"] == 1.0
    assert r["K1"] == pytest.approx(2 * 1.0 * 10.0 * 1.0)  # 20 m/(N s)
    assert r["Gamma1"] == pytest.approx(10.0**2 * 1.0 / 1.0)  # 100
    assert r["K2"] == pytest.approx(60.0)
    assert r["K3"] == pytest.approx(2 * 1.414 * 60.0 * m, rel=1e-12)
    assert r["Gamma2"] == pytest.approx(60.0**2 * m / 1.0, rel=1e-12)
    assert r["K4"] == pytest.approx(2 * 1.0 * 500.0 / 10.0)  # 100 1/s
    assert r["Gamma3"] == pytest.approx(500.0**2)
    assert r["K3"] == pytest.approx(5.97e3, rel=0.01)  # docs/design.md §5
    assert r["Gamma2"] == pytest.approx(1.27e5, rel=0.01)
    # ... and the controllers receive them
    assert gains.high.K1 == (20.0, 20.0) and gains.high.Gamma1 == (0.0, 0.0, 100.0, 100.0)
    assert gains.high_c1.K1 == (1.0, 5.0) and gains.high_c1.Gamma1 == (0.0, 0.0, 5.0, 15.0)
    assert gains.arc.K2 == (60.0, 60.0) and gains.arc.K3 == (r["K3"], r["K3"])
    assert gains.arc.Gamma2 == (0.0,) * 7 + (r["Gamma2"], r["Gamma2"])
    assert gains.low.K4 == (100.0, 100.0) and gains.low.Gamma3 == (0.0, 0.0, 2.5e5, 2.5e5)


def test_cuff_interface_scales_the_high_level_by_one_over_K(gains, leg):
    cuff = load_interface_params("cuff")
    K = min(cuff.stiffness)
    assert K == pytest.approx(1e4)
    g = default_gains(leg, cuff)
    assert g.rule["kf_max"] == pytest.approx(1.0 / K)
    np.testing.assert_allclose(g.high.K1, np.array(gains.high.K1) / K, rtol=1e-12)
    np.testing.assert_allclose(g.high.Gamma1, np.array(gains.high.Gamma1) / K, rtol=1e-12)
    np.testing.assert_allclose(g.high_c1.K1, np.array(gains.high_c1.K1) / K, rtol=1e-12)
    np.testing.assert_allclose(g.high_c1.Gamma1, np.array(gains.high_c1.Gamma1) / K, rtol=1e-12)
    # the loop gains K K1 and K Gamma1 (the closed forms' coefficients) are unchanged
    np.testing.assert_allclose(K * np.array(g.high.K1), [20.0, 20.0], rtol=1e-12)
    assert g.arc == gains.arc and g.low == gains.low and g.pid == gains.pid
    assert g.rule["m_ea_max"] == gains.rule["m_ea_max"]
