"""Each controller level closed alone on an idealised plant (Theorems 1-3, Section 3.5).

* L1 (Eq. 22-26) on the two cylinders with the leg held still (dq = 0, fixed q): the chamber
  pressures are integrated with ``Cylinder.pressure_rates`` (RK4, 10 substeps) under the valve
  command held for t_s = 1 ms. Oracles: the Theorem 1 envelope exp(-(beta_e/beta_emin) K4 t);
  the exact sampled response to a step of F_Ld through the first-order derivative filter; and
  for a constant leakage flow Q_leak into chamber 1, i.e. a constant
  Delta_4 = beta_e (A1/V1) Q_leak, the static offset z4 = Delta_4 / ((beta_e/beta_emin) K4) of
  Eq. (25) without adaptation, and z4 -> 0 with it.
* C2/C3 (Eq. 17-21) with an ideal torque source (tau_act = tau_actd, held over t_s) on the
  constrained leg of Eq. (7), posture constant, RK4. Oracles: the linear error cascade
  z2' = -K2 z2 + z3, M_ea z3' = -K3 z3 (Eq. 17 and 21 with z4 = 0, Delta = 0), solved by expm;
  and for a constant external force d the static offset z2 = d / (K2 K3) of C3 (at rest
  z3 = K2 z2 and K3 z3 = d), which C2's Delta_3an adaptation removes.
* FARC/FSMC (Eq. 14-16) with an ideal position servo (x_e = x_m, held over t_s) and
  F = K (x_h - x_e): the closed forms of docs/design.md §6, F = K s² x_h / (s² + K K1 s + K Gamma1)
  (FARC) and F = K s x_h / (s + K K1) (FSMC), for a sinusoid, a ramp and a step of x_h.

Run with ``pytest -s`` to see the measured numbers.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from arc.gains import ControllerGains, default_gains
from arc.high_level import ForceIntentController
from arc.low_level import ForceTrackingController, ForceTrackingGains
from arc.middle_level import ARCMotionController
from exodyn.hydraulics import Cylinder, HydraulicParams, load_hydraulic_params
from exodyn.interface import load_interface_params
from exodyn.leg import StanceLeg, load_leg

DT = 1e-3  # s, controller sampling time (docs/design.md §5)
X_E0 = np.array([-0.0599, 1.0769, -1.759])  # Set 1 at t = 0: x_h(0), x_ez (docs/design.md §6)


@pytest.fixture(scope="module")
def leg() -> StanceLeg:
    return load_leg()


@pytest.fixture(scope="module")
def hydraulics() -> HydraulicParams:
    return load_hydraulic_params()


@pytest.fixture(scope="module")
def gains(leg) -> ControllerGains:
    return default_gains(leg, load_interface_params("paper"))


# ============================================================================ L1 (Theorem 1)
class ForceLoop:
    """Two cylinders on a leg held at q (dq = 0), valves driven by L1 at t_s (ZOH)."""

    def __init__(self, leg: StanceLeg, hp: HydraulicParams, gains: ForceTrackingGains):
        self.hp = hp
        self.gains = gains
        self.q = leg.inverse_kinematics(X_E0)
        self.cyl = (Cylinder(hp.knee, hp, "knee"), Cylinder(hp.hip, hp, "hip"))
        self.arm = np.array([c.moment_arm(self.q[i + 1]) for i, c in enumerate(self.cyl)])
        self.x_l = np.array([c.piston_position(self.q[i + 1]) for i, c in enumerate(self.cyl)])
        self.v1 = np.array([c.volumes(x)[0] for c, x in zip(self.cyl, self.x_l, strict=True)])
        self.rate = hp.bulk_modulus / (hp.bulk_modulus / gains.beta_ratio) * np.array(gains.K4)

    def delta4(self, leak: float) -> np.ndarray:
        """Delta_4 (N/s) of a leakage flow ``leak`` (m³/s) into chamber 1: beta_e A1/V1 Q."""
        return self.hp.bulk_modulus * self.cyl[0].A1 / self.v1 * leak

    def run(self, force_desired, T: float, initial_force=None, leak: float = 0.0, sub: int = 10):
        """Return (t, z4, theta_u) at the samples; F_Ld(t) (N, 2) is ``force_desired(t)``."""
        hp, arm = self.hp, self.arm
        ctrl = ForceTrackingController(hp, self.gains, DT)
        f0 = np.asarray(force_desired(0.0) if initial_force is None else initial_force, float)
        p2 = np.full(2, hp.supply_pressure / 2.0)
        p1 = (f0 + self.cyl[0].A2 * p2) / self.cyl[0].A1
        ctrl.initialise(force_desired(0.0) * arm, self.q)
        zero = np.zeros(3)
        extra = hp.bulk_modulus / self.v1 * leak  # dP1/dt of the leakage

        def rates(p1, p2, u):
            d1, d2 = np.empty(2), np.empty(2)
            for i, c in enumerate(self.cyl):
                d1[i], d2[i] = c.pressure_rates(self.x_l[i], 0.0, p1[i], p2[i], float(u[i]))
            return d1 + extra, d2

        n = int(round(T / DT))
        z4, theta = np.empty((n + 1, 2)), np.empty((n + 1, 4))
        h = DT / sub
        for k in range(n + 1):
            u = ctrl.step(force_desired(k * DT) * arm, self.q, zero, p1, p2)
            z4[k], theta[k] = ctrl.z4, ctrl.theta
            assert np.all(np.abs(ctrl.u_cmd) < hp.valve_limit), "valve saturated: not the test"
            for _ in range(sub):
                a1, b1 = rates(p1, p2, u)
                a2, b2 = rates(p1 + 0.5 * h * a1, p2 + 0.5 * h * b1, u)
                a3, b3 = rates(p1 + 0.5 * h * a2, p2 + 0.5 * h * b2, u)
                a4, b4 = rates(p1 + h * a3, p2 + h * b3, u)
                p1 = p1 + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
                p2 = p2 + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
        return np.arange(n + 1) * DT, z4, theta


def _no_adaptation(g: ForceTrackingGains) -> ForceTrackingGains:
    return replace(g, Gamma3=(0.0, 0.0, 0.0, 0.0))


F_HOLD = np.array([200.0, 150.0])  # N, desired cylinder forces held


def test_l1_initial_error_stays_inside_theorem1_envelope(leg, hydraulics, gains):
    """Theorem 1, Eq. (27) with no disturbance: |z4(t)| <= exp(-(beta_e/beta_emin) K4 t) |z4(0)|.

    The sampled loop, rate * t_s = 1000 1/s * 1 ms = 1, is nearly deadbeat; it must stay inside
    the continuous-time envelope at every sample."""
    loop = ForceLoop(leg, hydraulics, _no_adaptation(gains.low))
    np.testing.assert_allclose(loop.rate, [1000.0, 1000.0])  # (7e8 / 7e7) * 100
    e0 = np.array([50.0, -30.0])
    t, z4, _ = loop.run(lambda t: F_HOLD, 0.03, initial_force=F_HOLD + e0)
    np.testing.assert_allclose(z4[0], e0, atol=1e-9)
    envelope = np.abs(e0) * np.exp(-loop.rate * t[:, None])
    print(
        "\nL1 initial error |z4| at 1, 2, 3 ms:", np.abs(z4[1:4, 0]), "envelope", envelope[1:4, 0]
    )
    assert np.all(np.abs(z4) <= envelope + 1e-9)
    assert np.max(np.abs(z4[5:])) < 1e-9 * np.max(np.abs(e0))


def test_l1_step_in_desired_force_decays_fast(leg, hydraulics, gains):
    """A 100 N step of F_Ld at the knee (default L1, Delta_4an adapted): z4 falls by more than
    100 within 20 ms; the hip, held, is not disturbed."""
    loop = ForceLoop(leg, hydraulics, gains.low)
    step, t_step = np.array([100.0, 0.0]), 0.010
    t, z4, _ = loop.run(lambda t: F_HOLD + (step if t >= t_step - 1e-12 else 0.0), 0.05)
    k0 = int(round(t_step / DT))
    np.testing.assert_allclose(z4[k0, 0], -100.0, atol=1e-9)
    after = np.max(np.abs(z4[k0 + 20 :, 0]))
    print(f"\nL1 step: |z4| 20 ms after a 100 N step = {after:.3e} N (ratio {100.0 / after:.0f})")
    assert after < 1.0
    assert np.max(np.abs(z4[:, 1])) < 1e-9


def test_l1_step_response_is_the_derivative_filter_decay(leg, hydraulics, gains):
    """Without adaptation the deadbeat feedback leaves only the lag of the filtered dF_Ld: after
    a step S of F_Ld, z4 at the k-th sample is S (1 - a) a^(k-1), a = exp(-500 rad/s * t_s)."""
    g = _no_adaptation(gains.low)
    loop = ForceLoop(leg, hydraulics, g)
    S, t_step = 100.0, 0.010
    t, z4, _ = loop.run(lambda t: F_HOLD + (np.array([S, 0.0]) if t >= t_step - 1e-12 else 0), 0.04)
    k0 = int(round(t_step / DT))
    a = math.exp(-g.derivative_bandwidth * DT)
    k = np.arange(2, 15)
    predicted = S * (1.0 - a) * a ** (k - 1)
    print("\nL1 step without adaptation:", z4[k0 + k, 0][:4], "predicted", predicted[:4])
    np.testing.assert_allclose(z4[k0 + k, 0], predicted, rtol=0.01)


@pytest.mark.parametrize("leak", [1e-7, -1e-7])  # m³/s, about 6 ml/min
def test_l1_leakage_offset_and_its_removal_by_adaptation(leg, hydraulics, gains, leak):
    """Constant Delta_4: without adaptation z4 settles at Delta_4 / ((beta_e/beta_emin) K4)
    (Eq. 25); with Gamma3 > 0 on Delta_4an, z4 -> 0 and Delta_4an_hat -> Delta_4 (Theorem 1)."""
    fixed = ForceLoop(leg, hydraulics, _no_adaptation(gains.low))
    delta4 = fixed.delta4(leak)
    predicted = delta4 / fixed.rate
    _, z4, _ = fixed.run(lambda t: F_HOLD, 0.3, leak=leak)
    offset = z4[-50:].mean(axis=0)
    print(f"\nL1 leak {leak}: offset {offset} N, predicted {predicted} N")
    np.testing.assert_allclose(offset, predicted, rtol=0.01)
    assert np.all(np.abs(predicted) > 1.0)  # a visible offset, N

    adaptive = ForceLoop(leg, hydraulics, gains.low)
    assert gains.low.Gamma3[2] > 0
    _, z4a, theta = adaptive.run(lambda t: F_HOLD, 0.3, leak=leak)
    residual = np.max(np.abs(z4a[-50:]), axis=0)
    print(f"L1 leak {leak} adapted: |z4| {residual} N, Delta_4an_hat {theta[-1, 2:]}")
    assert np.all(residual < 1e-3 * np.abs(predicted))
    np.testing.assert_allclose(theta[-1, 2:], delta4, rtol=1e-3)


# ============================================================================ C2/C3 (Theorem 2)
class MotionLoop:
    """The constrained leg (Eq. 7) with x_ez held and an ideal torque source under C2/C3."""

    def __init__(self, leg: StanceLeg, gains: ControllerGains, adaptive: bool):
        self.leg = leg
        self.ctrl = ARCMotionController(leg, gains.arc, DT, adaptive=adaptive)

    def joint_state(self, x, v):
        q = self.leg.inverse_kinematics(np.array([x[0], x[1], X_E0[2]]))
        dq = np.linalg.solve(self.leg.jacobian(q), np.array([v[0], v[1], 0.0]))
        return q, dq

    def run(self, reference, x0, T: float, force=(0.0, 0.0), sub: int = 2):
        """Return (t, z2, z3, theta_q); ``reference(t)`` gives (x_m, dx_m, ddx_m)."""
        leg, ctrl = self.leg, self.ctrl
        x, v = np.array(x0, dtype=float), np.zeros(2)
        q, dq = self.joint_state(x, v)
        ctrl.initialise(q, dq)
        force = np.asarray(force, dtype=float)

        def acc(x, v, tau):
            q, dq = self.joint_state(x, v)
            return leg.constrained_acceleration(q, dq, tau, force, 0.0)[0]

        n = int(round(T / DT))
        z2, z3, theta = np.empty((n + 1, 2)), np.empty((n + 1, 2)), []
        h = DT / sub
        for k in range(n + 1):
            q, dq = self.joint_state(x, v)
            tau, _ = ctrl.step(q, dq, *reference(k * DT))
            z2[k], z3[k] = ctrl.z2, ctrl.z3
            theta.append(ctrl.theta.copy())
            for _ in range(sub):
                a1 = acc(x, v, tau)
                a2 = acc(x + 0.5 * h * v, v + 0.5 * h * a1, tau)
                a3 = acc(x + 0.5 * h * (v + 0.5 * h * a1), v + 0.5 * h * a2, tau)
                a4 = acc(x + h * (v + 0.5 * h * a2), v + h * a3, tau)
                x = x + h * v + h * h / 6.0 * (a1 + a2 + a3)
                v = v + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        return np.arange(n + 1) * DT, z2, z3, np.array(theta)


CENTRE = X_E0[:2]
AMPLITUDE, OMEGA = np.array([0.01, 0.01]), math.pi / 2  # the human's motion of Set 1


def sinusoid(t):
    s, c = math.sin(OMEGA * t), math.cos(OMEGA * t)
    return CENTRE + AMPLITUDE * s, AMPLITUDE * OMEGA * c, -AMPLITUDE * OMEGA**2 * s


def hold(t):
    return CENTRE.copy(), np.zeros(2), np.zeros(2)


def test_c3_tracking_error_follows_the_error_cascade(leg, gains):
    """Theorem 2 without disturbance: from an initial error, z2 follows the linear cascade
    z2' = -K2 z2 + z3, M_ea z3' = -K3 z3 (M_ea at the start pose), then stays below 1e-4 of
    its initial size while x_m keeps moving."""
    loop = MotionLoop(leg, gains, adaptive=False)
    e0 = np.array([2e-3, -1e-3])
    t, z2, z3, _ = loop.run(sinusoid, CENTRE + e0, 0.3)
    np.testing.assert_allclose(z2[0], e0, atol=1e-12)
    K2, K3 = gains.arc.K2[0], gains.arc.K3[0]
    q0, _ = loop.joint_state(CENTRE + e0, np.zeros(2))
    M0 = leg.constrained_dynamics(q0, np.zeros(3)).M_ea
    A = np.block([[-K2 * np.eye(2), np.eye(2)], [np.zeros((2, 2)), -K3 * np.linalg.inv(M0)]])
    z_init = np.concatenate([z2[0], z3[0]])
    early = t <= 0.15
    oracle = np.array([(expm(A * tk) @ z_init)[:2] for tk in t[early]])
    worst = np.max(np.abs(z2[early] - oracle)) / np.max(np.abs(e0))
    tail = np.max(np.abs(z2[t >= 0.2]))
    print(f"\nC3 cascade: worst deviation {worst:.3e} of |z2(0)|, tail |z2| {tail:.3e} m")
    assert worst < 0.03
    assert tail < 1e-4 * np.max(np.abs(e0))


def test_c3_keeps_the_static_offset_of_a_constant_force(leg, gains):
    """C3 under a constant external force d at rest: z3 = K2 z2 and K3 z3 = d give
    z2 = d / (K2 K3) entrywise (Eq. 17-19, no adaptation)."""
    d = np.array([5.0, -3.0])
    K2, K3 = np.array(gains.arc.K2), np.array(gains.arc.K3)
    predicted = d / (K2 * K3)
    t, z2, _, _ = MotionLoop(leg, gains, adaptive=False).run(hold, CENTRE, 0.3, force=d)
    print(f"\nC3 static offset {z2[-1]} m, predicted {predicted} m")
    np.testing.assert_allclose(z2[-1], predicted, rtol=1e-3)


def test_c2_adapts_away_a_constant_force(leg, gains):
    """C2 (Delta_3an adapted) under the same force: z2 -> 0 and Delta_3an_hat -> d."""
    d = np.array([5.0, -3.0])
    c3_offset = d / (np.array(gains.arc.K2) * np.array(gains.arc.K3))
    t, z2, _, theta = MotionLoop(leg, gains, adaptive=True).run(hold, CENTRE, 0.5, force=d)
    print(f"\nC2 |z2(T)| {np.abs(z2[-1])} m (C3 offset {c3_offset}), Delta_3an_hat {theta[-1, 7:]}")
    assert np.all(np.abs(z2[-1]) < 1e-3 * np.abs(c3_offset))
    np.testing.assert_allclose(theta[-1, 7:], d, rtol=1e-3)
    np.testing.assert_array_equal(theta[-1, :7], theta[0, :7])  # the other rates are zero


def test_c2_tracks_a_moving_target_under_a_constant_force(leg, gains):
    """With x_m moving and the force acting, C2's error ends far below C3's offset."""
    d = np.array([5.0, -3.0])
    c3_offset = d / (np.array(gains.arc.K2) * np.array(gains.arc.K3))
    t, z2, _, _ = MotionLoop(leg, gains, adaptive=True).run(sinusoid, CENTRE, 0.6, force=d)
    tail = np.max(np.abs(z2[t >= 0.5]), axis=0)
    print(f"\nC2 moving target tail |z2| {tail} m")
    assert np.all(tail < 0.01 * np.abs(c3_offset))


# ============================================================================ FARC/FSMC (Theorem 3)
K_PAPER = 1.0  # N/m, the `paper` interface


def _run_high(gains, adaptive: bool, human, T: float, K: float = K_PAPER):
    """Ideal servo: x_e(t_k) = x_m of the previous sample; F = K (x_h - x_e)."""
    ctrl = ForceIntentController(gains, np.array([K, K]), DT, adaptive=adaptive)
    x_m = ctrl.initialise(np.zeros(2), human(0.0))
    n = int(round(T / DT))
    F, z1a, theta = np.empty((n + 1, 2)), np.empty((n + 1, 2)), np.empty((n + 1, 4))
    for k in range(n + 1):
        F[k] = K * (human(k * DT) - x_m)
        x_m = ctrl.step(F[k])
        z1a[k], theta[k] = ctrl.z1a, ctrl.theta
    return np.arange(n + 1) * DT, F, z1a, theta


def _closed_form(adaptive: bool, K1: float, Gamma1: float, K: float, s: complex) -> complex:
    if adaptive:
        return K * s**2 / (s**2 + K * K1 * s + K * Gamma1)
    return K * s / (s + K * K1)


@pytest.mark.parametrize(
    ("adaptive", "design_amplitude"), [(True, 2.41e-4), (False, 7.83e-4)], ids=["FARC", "FSMC"]
)
def test_high_level_sinusoid_matches_the_closed_form(gains, adaptive, design_amplitude):
    """x_h = 0.01 sin(pi t/2 - pi/2): the steady force has the amplitude and phase of the
    closed form (docs/design.md §6; 2.41e-4 N for FARC, 7.83e-4 N for FSMC)."""
    K1, Gamma1 = gains.high.K1[0], gains.high.Gamma1[2]
    assert (K1, Gamma1) == (20.0, 100.0)
    A, w = 0.01, math.pi / 2
    human = lambda t: CENTRE + A * math.sin(w * t - w)  # noqa: E731
    t, F, _, _ = _run_high(gains.high, adaptive, human, 14.0)
    m = t >= 10.0  # transients (poles at -10 and -20 rad/s) long gone
    basis = np.column_stack([np.sin(w * t[m] - w), np.cos(w * t[m] - w), np.ones(m.sum())])
    coef, *_ = np.linalg.lstsq(basis, F[m, 0], rcond=None)
    amplitude, phase = math.hypot(coef[0], coef[1]), math.atan2(coef[1], coef[0])
    H = _closed_form(adaptive, K1, Gamma1, K_PAPER, 1j * w)
    print(f"\namplitude {amplitude:.5e} N, closed form {A * abs(H):.5e} N; phase {phase:.4f} rad")
    np.testing.assert_allclose(amplitude, A * abs(H), rtol=0.02)
    np.testing.assert_allclose(amplitude, design_amplitude, rtol=0.005)
    assert abs(phase - np.angle(H)) < 0.01
    np.testing.assert_allclose(F[m, 1], F[m, 0], rtol=0, atol=1e-12)  # same on both axes


def test_high_level_ramp_discriminates_farc_from_fsmc(gains):
    """x_h = x_h(0) + v t: FSMC's force settles at v/K1 (F = K s x_h/(s + K K1), final value),
    FARC's at 0 (double zero at s = 0) with z_1a -> v/Gamma1, held bounded (Theorem 3)."""
    K1, Gamma1 = gains.high.K1[0], gains.high.Gamma1[2]
    v = np.array([0.01, -0.02])  # m/s
    human = lambda t: CENTRE + v * t  # noqa: E731
    t, F_s, z_s, _ = _run_high(gains.high, False, human, 3.0)
    t, F_a, z_a, theta = _run_high(gains.high, True, human, 3.0)
    print(f"\nramp: FSMC F {F_s[-1]} N (v/K1 = {v / K1}), FARC F {F_a[-1]} N, z1a {z_a[-1]}")
    np.testing.assert_allclose(F_s[-1], v / K1, rtol=1e-9)
    assert np.all(np.abs(F_a[-1]) < 1e-9 * np.abs(v / K1))
    np.testing.assert_allclose(z_a[-1], v / Gamma1, rtol=1e-6)
    # FSMC's integral keeps growing with the force offset; FARC's estimate takes the ramp
    np.testing.assert_allclose(z_s[-1] - z_s[-1001], v / K1 * 1.0, rtol=1e-6)
    np.testing.assert_allclose(theta[-1, 2:] - theta[-1001, 2:], v * 1.0, rtol=1e-6)


def test_high_level_step_farc_integral_to_zero_fsmc_keeps_it(gains):
    """A step of x_h: both forces return to 0; FARC's z_1a -> 0 with Delta_1an_hat -> the new
    x_h (Theorem 3), FSMC's z_1a -> step / K1."""
    K1 = gains.high.K1[0]
    step = np.array([1e-3, -2e-3])
    human = lambda t: CENTRE + (step if t > 0 else 0.0)  # noqa: E731
    _, F_s, z_s, _ = _run_high(gains.high, False, human, 3.0)
    _, F_a, z_a, theta = _run_high(gains.high, True, human, 3.0)
    assert np.all(np.abs(F_s[-1]) < 1e-12) and np.all(np.abs(F_a[-1]) < 1e-12)
    np.testing.assert_allclose(z_s[-1], step / (K_PAPER * K1), rtol=1e-9)
    assert np.all(np.abs(z_a[-1]) < 1e-9 * np.abs(step / K1))
    np.testing.assert_allclose(theta[-1, 2:], CENTRE + step, rtol=0, atol=1e-12)
