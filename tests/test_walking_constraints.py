"""Walking phases as constraint sets (exodyn.walking.constraints) against independent oracles.

docs/design.md §10.5:

* Reduction: single support with the swing leg's joints locked equals exodyn.leg.StanceLeg
  whose back link carries the locked swing leg as a composite rigid body (added with Pinocchio
  to the stance model's back link): M_x, the velocity terms C_x dx_e, G_x, B_x of Eq. (3), and
  the accelerations and tau_ez of Eq. (7).
* KKT against null-space elimination (all modes, any state); KKT on the weld rows against
  Pinocchio's own constraintDynamics (6-D welds) and impulseDynamics.
* Statics and momentum: the ground forces balance the weight, the wearer's forces and m a_com.
* Impact: the new sole stops, M dv = J^T Lambda, the loss is 1/2 dv^T M dv = KE- - KE+.

Run with ``pytest -s`` to see the measured worst errors.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from exodyn.errors import ModelError, ParameterError, ShapeError
from exodyn.leg import StanceLeg
from exodyn.walking.constraints import (
    DEFAULT_BAUMGARTE,
    DOUBLE,
    LEFT,
    RIGHT,
    Anchors,
    HeldAngles,
    constraint_set,
    friction_ratio,
    impact,
    kkt_solve,
    phase_dynamics,
    phase_dynamics_elimination,
    swing_foot,
    welded_feet,
)
from exodyn.walking.model import WalkingModel

G = 9.81
MODES = (DOUBLE, LEFT, RIGHT)


@pytest.fixture(scope="module")
def model() -> WalkingModel:
    return WalkingModel()


def pose_state(model, mode, rng, swing_height=None, tilt=0.0):
    """q with both soles placed by inverse kinematics (welded soles at angle ``tilt``), the
    anchors there and held angles at the current angles (random rates and accelerations)."""
    back = [rng.uniform(-0.1, 0.1), rng.uniform(1.0, 1.1), -math.pi / 2 + rng.uniform(-0.3, 0.2)]
    soles = {
        "left": np.array([rng.uniform(-0.2, -0.05), 0.0, tilt]),
        "right": np.array([rng.uniform(0.05, 0.2), 0.0, tilt]),
    }
    swing = swing_foot(mode)
    if swing is not None:
        h = rng.uniform(0.02, 0.08) if swing_height is None else swing_height
        soles[swing] = soles[swing] + [0.0, h, rng.uniform(-0.3, 0.3)]
    q = model.inverse_kinematics(back, soles["left"], soles["right"])
    anchors = Anchors.at(model, q)
    angle = model.frame_pose(q, f"{swing}_sole")[2] if swing else 0.0
    held = HeldAngles(
        back=[model.back_pose(q)[2], rng.normal(0, 0.5), rng.normal(0, 2.0)],
        foot=[angle, rng.normal(0, 1.0), rng.normal(0, 5.0)],
    )
    return q, anchors, held


def consistent_state(model, mode, rng, swing_height=None):
    """(q, v, anchors, held) with phi = phi_ref and J v = v_ref."""
    q, anchors, held = pose_state(model, mode, rng, swing_height)
    cs = constraint_set(model, (q, np.zeros(9)), mode, anchors, held)
    U, S, Vt = np.linalg.svd(cs.J)
    m = cs.size
    v = Vt[:m].T @ ((U.T @ cs.velocity_reference) / S) + Vt[m:].T @ rng.normal(0, 0.7, 9 - m)
    return q, v, anchors, held


def held_rates(mode, held):
    """v_ref of a mode's rows: 0 for the welds, the held angles' rates."""
    welds = [0.0] * 3 * len(welded_feet(mode))
    return np.array(welds + [held.back[1]] + ([held.foot[1]] if swing_foot(mode) else []))


def external_tau(model, q, rng):
    """Random actuator torques and interface forces at the back and both straps: (tau, forces)."""
    tau = model.actuation_matrix() @ rng.normal(0, 30.0, 4)
    forces = {f: rng.normal(0, 20.0, 2) for f in ("back_contact", "left_ankle", "right_ankle")}
    for frame, F in forces.items():
        tau += model.frame_jacobian(q, frame)[:2].T @ F
    return tau, forces


def rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / max(1.0, np.abs(b).max())


# ------------------------------------------------------------------ rows
def test_modes_name_their_feet():
    assert welded_feet(DOUBLE) == ("left", "right") and swing_foot(DOUBLE) is None
    assert welded_feet(LEFT) == ("left",) and swing_foot(LEFT) == "right"
    assert welded_feet(RIGHT) == ("right",) and swing_foot(RIGHT) == "left"
    for bad in (3, -1, True):
        with pytest.raises(ParameterError, match=f"contact mode = {bad!r}; allowed 0"):
            welded_feet(bad)
    with pytest.raises(ShapeError, match="HeldAngles.back must have shape"):
        HeldAngles(back=[0.0, 1.0])


def test_rows_are_the_frame_jacobians_and_residuals_measure_the_error(model):
    rng = np.random.default_rng(1)
    names = {
        DOUBLE: (
            "left_x",
            "left_y",
            "left_angle",
            "right_x",
            "right_y",
            "right_angle",
            "back_angle",
        ),
        LEFT: ("left_x", "left_y", "left_angle", "back_angle", "foot_angle"),
        RIGHT: ("right_x", "right_y", "right_angle", "back_angle", "foot_angle"),
    }
    for mode in MODES:
        q, v, anchors, held = consistent_state(model, mode, rng)
        cs = constraint_set(model, model.terms(q, v), mode, anchors, held)
        assert cs.names == names[mode] and cs.J.shape == (len(names[mode]), 9)
        frames = [f"{f}_sole" for f in welded_feet(mode)]
        expect = [model.frame_jacobian(q, f) for f in frames]
        expect.append(model.frame_jacobian(q, "back_contact")[2:])
        if swing_foot(mode):
            expect.append(model.frame_jacobian(q, f"{swing_foot(mode)}_sole")[2:])
        assert np.allclose(cs.J, np.vstack(expect), rtol=0, atol=1e-14)
        assert np.abs(cs.position_residual).max() < 1e-12
        assert np.abs(cs.velocity_residual).max() < 1e-12
        # an anchor moved by d gives a residual -d; a held angle off by e gives e
        moved = Anchors(anchors.left + [0.01, -0.02, 0.03], anchors.right)
        off = HeldAngles(held.back - [0.05, 0.0, 0.0], held.foot)
        cs2 = constraint_set(model, (q, v), mode, moved, off)
        assert cs2.position_residual[cs2.names.index("back_angle")] == pytest.approx(0.05)
        if "left" in welded_feet(mode):
            assert np.allclose(cs2.position_residual[:3], [-0.01, 0.02, -0.03], atol=1e-14)
    with pytest.raises(ModelError, match=r"lack frame\(s\) \['right_sole'\]"):
        constraint_set(
            model, model.terms(q, v, ("left_sole", "back_contact")), DOUBLE, anchors, held
        )


# ------------------------------------------------------------------ two formulations
def test_kkt_equals_null_space_elimination_in_every_mode(model):
    rng = np.random.default_rng(2)
    worst_a, worst_lam, worst_row = 0.0, 0.0, 0.0
    for mode in MODES:
        for trial in range(6):
            q, v, anchors, held = consistent_state(model, mode, rng)
            if trial % 2:  # off the constraint manifold: the drift correction acts
                v = v + rng.normal(0, 0.2, 9)
                anchors = Anchors(anchors.left + rng.normal(0, 0.01, 3), anchors.right)
            tau, _ = external_tau(model, q, rng)
            tau -= model.damping * v
            w = (0.0, DEFAULT_BAUMGARTE)[trial % 2]
            terms = model.terms(q, v)
            kkt = phase_dynamics(model, q, v, tau, mode, anchors, held, baumgarte=w)
            eli = phase_dynamics_elimination(model, q, v, tau, mode, anchors, held, w, terms=terms)
            worst_a = max(worst_a, rel(kkt.a, eli.a))
            worst_lam = max(worst_lam, rel(kkt.multipliers, eli.multipliers))
            cs = kkt.constraints
            worst_row = max(worst_row, rel(cs.J @ kkt.a, cs.gamma(w)))
            # M a + h = tau + J^T lambda
            M, h = terms.M, terms.h
            assert rel(M @ kkt.a + h, tau + cs.J.T @ kkt.multipliers) < 1e-12
            for k, foot in enumerate(welded_feet(mode)):
                assert np.array_equal(kkt.weld_force[foot], kkt.multipliers[3 * k : 3 * k + 3])
            back = cs.names.index("back_angle")
            assert kkt.wearer_torque[0] == kkt.multipliers[back]
            assert kkt.wearer_torque[1] == (kkt.multipliers[-1] if mode != DOUBLE else 0.0)
    print(f"\n[KKT vs elimination] a {worst_a:.1e}, lambda {worst_lam:.1e}, rows {worst_row:.1e}")
    assert worst_a < 1e-9 and worst_lam < 1e-9 and worst_row < 1e-11


def _pinocchio_welds(model, q, feet):
    m, d = model.model, model.model.createData()
    pin.framesForwardKinematics(m, d, q)
    cms = pin.StdVec_RigidConstraintModel()
    rot = []
    for foot in feet:
        fid = m.getFrameId(f"{foot}_sole")
        frame = m.frames[fid]
        cms.append(
            pin.RigidConstraintModel(
                pin.ContactType.CONTACT_6D,
                m,
                frame.parentJoint,
                frame.placement,
                0,
                d.oMf[fid],
                pin.ReferenceFrame.LOCAL,
            )
        )
        rot.append(d.oMf[fid].rotation.copy())
    cds = pin.StdVec_RigidConstraintData()
    for cm in cms:
        cds.append(cm.createData())
    pin.initConstraintDynamics(m, d, cms, cds)
    return m, d, cms, cds, rot


def test_weld_rows_equal_pinocchio_constraint_and_impulse_dynamics(model):
    """6-D RigidConstraintModel welds; at J v = 0 the spatial and classical accelerations of
    the sole coincide (docs/design.md §10.1)."""
    rng = np.random.default_rng(3)
    prox = pin.ProximalSettings(1e-14, 1e-10, 100)
    prox_impulse = pin.ProximalSettings(1e-14, 1e-12, 100)
    worst_a, worst_f, worst_v = 0.0, 0.0, 0.0
    for mode in (DOUBLE, LEFT, RIGHT):
        feet = welded_feet(mode)
        for _ in range(3):
            # tilted welds, so that the soles' LOCAL axes differ from the world's
            q, _, _ = pose_state(model, mode, rng, tilt=rng.uniform(-0.3, 0.3))
            t0 = model.terms(q, np.zeros(9))
            Jw = np.vstack([t0.J[f"{f}_sole"] for f in feet])
            Vt = np.linalg.svd(Jw)[2]
            v = Vt[Jw.shape[0] :].T @ rng.normal(0, 0.7, 9 - Jw.shape[0])
            tau, _ = external_tau(model, q, rng)
            t = model.terms(q, v)
            drift = np.concatenate([t.drift[f"{f}_sole"] for f in feet])
            a, lam = kkt_solve(t.M, tau - t.h, Jw, -drift)
            m, d, cms, cds, rot = _pinocchio_welds(model, q, feet)
            a_pin = pin.constraintDynamics(m, d, q, v, tau, cms, cds, prox)
            worst_a = max(worst_a, rel(a, a_pin))
            for k, R in enumerate(rot):
                f_world = R @ cds[k].contact_force.linear
                m_world = R @ cds[k].contact_force.angular
                expect = np.array([f_world[0], f_world[1], m_world[2]])
                worst_f = max(worst_f, rel(lam[3 * k : 3 * k + 3], expect))
            # plastic impact into the welds from a velocity that violates them
            v_minus = rng.normal(0, 0.5, 9)
            v_plus, _ = kkt_solve(t.M, t.M @ v_minus, Jw, np.zeros(len(Jw)))
            m, d, cms, cds, _ = _pinocchio_welds(model, q, feet)
            # its error scales with the proximal mu: 6e-10 at mu = 1e-10, 6e-12 at 1e-12
            v_pin = pin.impulseDynamics(m, d, q, v_minus, cms, cds, 0.0, prox_impulse)
            worst_v = max(worst_v, rel(v_plus, v_pin))
    print(
        f"\n[KKT vs pin.constraintDynamics] a {worst_a:.1e}, force {worst_f:.1e}; "
        f"[vs pin.impulseDynamics] v+ {worst_v:.1e}"
    )
    assert worst_a < 1e-9 and worst_f < 1e-9 and worst_v < 1e-9


# ------------------------------------------------------------------ statics and momentum
@pytest.mark.parametrize("mode", MODES)
def test_statics_ground_carries_the_weight_minus_the_wearer_forces(model, mode):
    rng = np.random.default_rng(4 + mode)
    weight = model.total_mass() * G
    worst = 0.0
    for _ in range(4):
        q, anchors, held = pose_state(model, mode, rng)
        held = HeldAngles([held.back[0], 0.0, 0.0], [held.foot[0], 0.0, 0.0])
        _, forces = external_tau(model, q, rng)
        cs = constraint_set(model, (q, np.zeros(9)), mode, anchors, held)
        # actuator torques that hold the exoskeleton still: g - tau_ext = J^T lambda + S tau_act
        S = model.actuation_matrix()
        tau_ext = sum(model.frame_jacobian(q, f)[:2].T @ F for f, F in forces.items())
        sol = np.linalg.lstsq(
            np.hstack((cs.J.T, S)), model.gravity_torques(q) - tau_ext, rcond=None
        )
        tau = tau_ext + S @ sol[0][cs.size :]
        res = phase_dynamics(model, q, np.zeros(9), tau, mode, anchors, held)
        assert np.abs(res.a).max() < 1e-9
        Fy = sum(F[1] for F in forces.values())
        Fx = sum(F[0] for F in forces.values())
        normal = sum(f[1] for f in res.weld_force.values())
        tangential = sum(f[0] for f in res.weld_force.values())
        worst = max(worst, abs(normal - (weight - Fy)) / weight, abs(tangential + Fx) / weight)
        if mode != DOUBLE:
            assert set(res.weld_force) == set(welded_feet(mode))  # one leg carries it all
    print(f"\n[statics, mode {mode}] worst {worst:.1e} of the weight")
    assert worst < 1e-9


def test_ground_forces_balance_the_centre_of_mass_acceleration(model):
    """sum lambda + sum F_wearer - m g e_y = m a_com in any state (joint torques are internal,
    the wearer's held-angle torques are pure torques)."""
    rng = np.random.default_rng(7)
    m_tot = model.total_mass()
    data = model.model.createData()
    worst = 0.0
    for mode in MODES:
        for _ in range(4):
            q, v, anchors, held = consistent_state(model, mode, rng)
            tau, forces = external_tau(model, q, rng)
            tau -= model.damping * v
            res = phase_dynamics(model, q, v, tau, mode, anchors, held)
            pin.centerOfMass(model.model, data, q, v, res.a)
            acom = data.acom[0][:2]
            total = sum(res.weld_force.values())[:2] + sum(forces.values()) - [0.0, m_tot * G]
            worst = max(worst, rel(total, m_tot * acom))
    print(f"\n[momentum] worst {worst:.1e}")
    assert worst < 1e-9


# ------------------------------------------------------------------ motion in a phase
def rk4_step(model, q, v, dt, accel, world=True):
    """One RK4 step of (dq/dt, dv/dt) = (v, a(q, v)): on the world coordinates p of
    WalkingModel.coordinates (world=True), or with q moved by pin.integrate (world=False)."""
    if not world:
        a1 = accel(q, v)
        v2 = v + 0.5 * dt * a1
        a2 = accel(model.integrate(q, v, 0.5 * dt), v2)
        v3 = v + 0.5 * dt * a2
        a3 = accel(model.integrate(q, v2, 0.5 * dt), v3)
        v4 = v + dt * a3
        a4 = accel(model.integrate(q, v3, dt), v4)
        q_next = model.integrate(q, (v + 2.0 * v2 + 2.0 * v3 + v4) / 6.0, dt)
        return q_next, v + dt * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0

    def f(p, u):
        qs = model.configuration(p[:3], p[3:])
        vs = model.velocity(qs, u[:3], u[3:])
        return model.coordinate_acceleration(qs, vs, accel(qs, vs))

    p, u = model.coordinates(q), model.coordinate_rates(q, v)
    k1 = f(p, u)
    u2 = u + 0.5 * dt * k1
    k2 = f(p + 0.5 * dt * u, u2)
    u3 = u + 0.5 * dt * k2
    k3 = f(p + 0.5 * dt * u2, u3)
    u4 = u + dt * k3
    k4 = f(p + dt * u3, u4)
    p = p + dt * (u + 2.0 * u2 + 2.0 * u3 + u4) / 6.0
    u = u + dt * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    q_next = model.configuration(p[:3], p[3:])
    return q_next, model.velocity(q_next, u[:3], u[3:])


@pytest.mark.parametrize("mode", (DOUBLE, LEFT))
def test_energy_is_conserved_and_the_drift_correction_decays_as_designed(model, mode):
    """No damping, held angles constant: the welds and holds do no work, KE + V is constant.
    Off the manifold, every row's error obeys e'' + 2 w e' + w^2 e = 0: from e(0) = e0,
    e'(0) = 0 it is e0 (1 + w t) exp(-w t)."""
    rng = np.random.default_rng(12 + mode)
    q, anchors, held = pose_state(model, mode, rng)
    held = HeldAngles([held.back[0], 0.0, 0.0], [held.foot[0], 0.0, 0.0])
    cs = constraint_set(model, (q, np.zeros(9)), mode, anchors, held)
    v = np.linalg.svd(cs.J)[2][cs.size :].T @ rng.normal(0, 0.5, 9 - cs.size)
    dt, zero = 1e-3, np.zeros(9)

    def free(q, v):
        return phase_dynamics(model, q, v, zero, mode, anchors, held).a

    energy0 = model.kinetic_energy(q, v) + model.potential_energy(q)
    qq, vv = q, v
    for _ in range(200):
        qq, vv = rk4_step(model, qq, vv, dt, free)
    drift = model.kinetic_energy(qq, vv) + model.potential_energy(qq) - energy0
    # the error dynamics: anchors and held angles off the current pose, J v = 0 still
    off = Anchors(anchors.left + [0.002, -0.001, 0.01], anchors.right + [0.001, 0.002, -0.01])
    held_off = HeldAngles(held.back + [0.02, 0.0, 0.0], held.foot + [-0.02, 0.0, 0.0])
    e0 = constraint_set(model, (q, v), mode, off, held_off).position_residual

    def damped(q, v):
        return phase_dynamics(model, q, v, -model.damping * v, mode, off, held_off).a

    e_t = e0 * (1.0 + DEFAULT_BAUMGARTE * 0.1) * math.exp(-DEFAULT_BAUMGARTE * 0.1)
    gaps = []
    for world, step in ((True, 1e-3), (True, 5e-4), (False, 1e-3), (False, 5e-4)):
        qq, vv = q, v
        for _ in range(round(0.1 / step)):
            qq, vv = rk4_step(model, qq, vv, step, damped, world)
        e1 = constraint_set(model, (qq, vv), mode, off, held_off).position_residual
        gaps.append(np.abs(e1 - e_t).max() / np.abs(e0).max())
    ke = model.kinetic_energy(q, v)
    print(
        f"\n[mode {mode}] energy drift {abs(drift) / ke:.1e} of KE over 0.2 s; Baumgarte law "
        f"at t = 0.1 s, dt = 1e-3, 5e-4: world RK4 {gaps[0]:.1e}, {gaps[1]:.1e}; "
        f"pin.integrate RK4 {gaps[2]:.1e}, {gaps[3]:.1e}"
    )
    assert gaps[0] < 5e-9 and gaps[0] / gaps[1] > 10.0  # 4th order
    assert 2.5 < gaps[2] / gaps[3] < 6.0  # 2nd order: stages combined on SE(2) by pin.integrate
    assert abs(drift) < 1e-7 * ke


# ------------------------------------------------------------------ impact
@pytest.mark.parametrize("before", (LEFT, RIGHT))
def test_touch_down_is_a_plastic_impact(model, before):
    rng = np.random.default_rng(8 + before)
    worst_v, worst_p, worst_e = 0.0, 0.0, 0.0
    lander = swing_foot(before)
    for trial in range(4):
        q, v_minus, anchors, held = consistent_state(model, before, rng, swing_height=0.0)
        # the lander comes down at 0.3 (trial + 1) m/s; the support's rows stay satisfied
        rows = constraint_set(model, (q, v_minus), before, anchors, held).J
        N = np.linalg.svd(rows)[2][rows.shape[0] :].T
        J_y = model.frame_jacobian(q, f"{lander}_sole")[1:2]
        down = -0.3 * (trial + 1) - J_y @ v_minus
        v_minus = v_minus + N @ np.linalg.lstsq(J_y @ N, down, rcond=None)[0]
        assert model.frame_velocity(q, v_minus, f"{lander}_sole")[1] == pytest.approx(
            -0.3 * (trial + 1), rel=1e-12
        )
        assert np.abs(rows @ v_minus - held_rates(mode=before, held=held)).max() < 1e-12
        rate = 0.0 if trial < 2 else rng.normal(0, 0.5)
        held_after = HeldAngles([held.back[0], rate, 0.0])
        anchors = Anchors.at(model, q)
        imp = impact(model, q, v_minus, DOUBLE, anchors, held_after)
        for foot in ("left", "right"):
            worst_v = max(
                worst_v, np.abs(model.frame_velocity(q, imp.v_plus, f"{foot}_sole")).max()
            )
        assert model.back_rate(q, imp.v_plus)[2] == pytest.approx(rate, abs=1e-12)
        M = model.mass_matrix(q)
        dv = imp.v_plus - v_minus
        cs = constraint_set(model, (q, v_minus), DOUBLE, anchors, held_after)
        worst_p = max(worst_p, rel(M @ dv, cs.J.T @ imp.impulse))
        assert imp.energy_loss == pytest.approx(0.5 * dv @ M @ dv, rel=1e-12)
        assert np.array_equal(imp.impulse_on_sole["left"], imp.impulse[:3])
        if rate == 0.0:
            drop = model.kinetic_energy(q, v_minus) - model.kinetic_energy(q, imp.v_plus)
            worst_e = max(worst_e, abs(drop - imp.energy_loss) / drop)
        assert imp.energy_loss > 0.0
    print(f"\n[impact] sole v+ {worst_v:.1e}, momentum {worst_p:.1e}, energy {worst_e:.1e}")
    assert worst_v < 1e-12 and worst_p < 1e-12 and worst_e < 1e-10


def test_friction_ratio():
    assert friction_ratio([3.0, 10.0, 0.5]) == pytest.approx(0.3)
    assert friction_ratio([-4.0, 5.0, 0.0]) == pytest.approx(0.8)
    assert friction_ratio([1.0, 0.0, 0.0]) == math.inf
    assert friction_ratio([0.0, -1.0, 0.0]) == math.inf


# ------------------------------------------------------------------ reduction (Eq. 7)
def test_locked_swing_leg_reduces_to_the_stance_leg_with_a_composite_back(model):
    rng = np.random.default_rng(9)
    mdl = model.model
    worst = dict.fromkeys(("M_x", "C_x dx", "G_x", "B_x", "ddx_ea", "tau_ez"), 0.0)
    for _ in range(6):
        qs = rng.uniform([1.0, 0.4, -1.2], [1.6, 1.4, -0.2])
        dqs = rng.normal(0, 1.0, 3)
        right = rng.uniform([-0.8, 0.3, 0.5], [0.5, 1.5, 2.0])
        stance = StanceLeg()
        x_e, dx_e = stance.back_pose(qs), stance.jacobian(qs) @ dqs
        q = model.configuration(x_e, [*qs[::-1], *right])
        v = model.velocity(q, dx_e, [*dqs[::-1], 0.0, 0.0, 0.0])
        # the stance model's back link carries the locked right leg (composite rigid body)
        data = mdl.createData()
        pin.forwardKinematics(mdl, data, q)
        composite = pin.Inertia.Zero()
        for name in ("right_hip", "right_knee", "right_ankle"):
            j = mdl.getJointId(name)
            composite += data.oMi[1].actInv(data.oMi[j]).act(mdl.inertias[j])
        root_M_hip = pin.SE3(pin.utils.rotate("z", math.pi), np.array([0.30, 0.0, 0.0]))
        hip = stance.model.getJointId("hip")
        stance.model.inertias[hip] = stance.model.inertias[hip] + root_M_hip.actInv(composite)
        stance.data = stance.model.createData()
        cart = stance.cartesian_dynamics(qs, dqs)
        bare = StanceLeg().cartesian_dynamics(qs, dqs)  # without the swing leg: must differ
        # walking: left weld, back angle, right joints locked; reduced coordinates x_e
        t = model.terms(q, v)
        lock = np.zeros((3, 9))
        lock[:, 6:] = np.eye(3)
        A = np.vstack((t.J["left_sole"], lock, t.J["back_contact"]))
        T = np.linalg.inv(A)[:, 6:]  # v = T dx_e
        a0 = np.linalg.solve(
            A, -np.concatenate((t.drift["left_sole"], np.zeros(3), t.drift["back_contact"]))
        )
        g = model.gravity_torques(q)
        worst["M_x"] = max(worst["M_x"], rel(T.T @ t.M @ T, cart.M_x))
        assert rel(T.T @ t.M @ T, bare.M_x) > 1e-2 and rel(T.T @ g, bare.G_x) > 1e-2
        worst["G_x"] = max(worst["G_x"], rel(T.T @ g, cart.G_x))
        worst["C_x dx"] = max(worst["C_x dx"], rel(T.T @ (t.M @ a0 + t.h - g), cart.C_x @ dx_e))
        worst["B_x"] = max(worst["B_x"], rel(T.T @ np.diag(model.damping) @ T, cart.B_x))
        # Eq. (7): accelerations and the wearer's torque against the KKT with the locks
        tau_kh, F, ddx_ez = rng.normal(0, 40.0, 2), rng.normal(0, 30.0, 2), rng.normal(0, 2.0)
        ddx_ea, tau_ez = stance.constrained_acceleration(qs, dqs, tau_kh, F, ddx_ez)
        held = HeldAngles([x_e[2], dx_e[2], ddx_ez])
        cs = constraint_set(model, t, LEFT, Anchors.at(model, q), held)
        J = np.vstack((cs.J[:4], lock))
        gamma = np.concatenate((cs.gamma(0.0)[:4], np.zeros(3)))
        tau = -model.damping * v + t.J["back_contact"][:2].T @ F
        tau[3], tau[4] = tau[3] + tau_kh[1], tau[4] + tau_kh[0]  # hip, knee
        a, lam = kkt_solve(t.M, tau - t.h, J, gamma)
        acc = t.J["back_contact"] @ a + t.drift["back_contact"]
        assert acc[2] == pytest.approx(ddx_ez, abs=1e-12)
        worst["ddx_ea"] = max(worst["ddx_ea"], rel(acc[:2], ddx_ea))
        worst["tau_ez"] = max(worst["tau_ez"], rel(lam[3], tau_ez))
    print("\n[reduction] " + ", ".join(f"{k} {val:.1e}" for k, val in worst.items()))
    assert max(worst.values()) < 1e-9
