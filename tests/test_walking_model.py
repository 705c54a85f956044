"""The walking model (exodyn.walking.model, docs/design.md §10.1) against independent oracles.

* The URDF's numbers read back (lengths, masses, damping) and the file passes exodyn.urdf's
  standard-library checks (parse, joints and links, physical masses and inertias).
* yourdfpy's forward kinematics of the same file (a second URDF reader) gives every frame.
* The stance convention: a walking configuration with a flat foot whose ankle is at the origin
  reproduces exodyn.leg.StanceLeg's back pose for the same (q1, q2, q3).
* Pinocchio's planar velocity convention: back_rate against finite differences of back_pose.
* frame_jacobian and frame_drift against finite differences; M symmetric positive definite;
  dM/dt - 2C skew symmetric (v^T (h - g) = 1/2 v^T dM/dt v); g = dV/dq; V = m g y_com.
* The payload override against a URDF file edited by hand; the inverse kinematics inverts
  frame_pose; errors name the value.

Run with ``pytest -s`` to see the measured worst errors.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from exodyn import urdf as urdf_checks
from exodyn.errors import KinematicsError, ModelError, ParameterError, ShapeError
from exodyn.leg import StanceLeg
from exodyn.walking.model import FRAMES, JOINTS, WalkingModel, walking_urdf_path, wrap_angle

G = 9.81
#: The numbers of docs/design.md §10.1, typed in here (the oracle does not read the URDF).
MASSES = {"back": 8.0, "payload": 20.0, "thigh": 3.5, "shank": 2.5, "foot": 0.8}
TOTAL_MASS = 8.0 + 20.0 + 2 * (3.5 + 2.5 + 0.8)


@pytest.fixture(scope="module")
def model() -> WalkingModel:
    return WalkingModel()


def random_q(model: WalkingModel, rng: np.random.Generator) -> np.ndarray:
    back = [rng.uniform(-0.5, 0.5), rng.uniform(0.6, 1.2), -math.pi / 2 + rng.uniform(-0.6, 0.6)]
    joints = rng.uniform([-1.5, 0.2, 0.4] * 2, [0.8, 2.0, 2.4] * 2)
    return model.configuration(back, joints)


def angle_gap(a: float, b: float) -> float:
    return abs(wrap_angle(a - b))


# ------------------------------------------------------------------ the file
def test_urdf_numbers_read_back(model):
    g = model.geometry
    assert (g.back_length, g.thigh_length, g.shank_length) == pytest.approx(
        (0.30, 0.43, 0.43), abs=1e-15
    )
    assert (g.ankle_height, g.heel, g.toe) == pytest.approx((0.08, -0.05, 0.17), abs=1e-15)
    assert g.foot_length == pytest.approx(0.22, abs=1e-15)
    assert model.nq == 10 and model.nv == 9
    assert list(model.model.names)[2:] == list(JOINTS)
    assert model.total_mass() == pytest.approx(TOTAL_MASS, rel=1e-14)
    assert model.damping.tolist() == [0.0, 0.0, 0.0, 1.0, 1.0, 0.5, 1.0, 1.0, 0.5]
    assert walking_urdf_path().name == "walking_exo.urdf"


def test_urdf_passes_the_standard_library_checks():
    path = walking_urdf_path()
    joints, links = urdf_checks.check_urdf(path)
    assert set(JOINTS) <= set(joints)
    assert {"back_contact", "hip", "left_sole", "right_sole"} <= links
    assert all(joints[j] == "revolute" for j in JOINTS)
    # a stance-leg file it is not: the stance validator must refuse it (no ankle/knee/hip)
    with pytest.raises(ModelError, match="missing joint 'ankle'"):
        urdf_checks.validate_leg_urdf(path)


def test_frames_equal_yourdfpy_forward_kinematics(model):
    robot = yourdfpy.URDF.load(str(walking_urdf_path()), load_meshes=False)
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(20):
        q = random_q(model, rng)
        robot.update_cfg(dict(zip(JOINTS, model.joints(q), strict=True)))
        x, y, th = model.back_pose(q)
        root = np.eye(4)
        root[:2, :2] = [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]
        root[:2, 3] = [x, y]
        for frame in FRAMES:
            link = {"left_ankle": "left_foot", "right_ankle": "right_foot"}.get(frame, frame)
            T = root @ robot.get_transform(frame_to=link, frame_from="back")
            pose = model.frame_pose(q, frame)
            worst = max(worst, np.abs(pose[:2] - T[:2, 3]).max())
            worst = max(worst, angle_gap(pose[2], math.atan2(T[1, 0], T[0, 0])))
            assert abs(T[2, 3]) < 1e-15  # planar
    print(f"\n[frames vs yourdfpy] worst {worst:.1e}")
    assert worst < 1e-12


def test_flat_foot_reproduces_the_stance_leg_back_pose(model):
    """hip = q3, knee = q2, ankle = q1: the stance convention (docs/design.md §1)."""
    leg = StanceLeg()
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(30):
        q = rng.uniform([0.4, 0.1, -1.8], [2.2, 2.4, 0.8])
        x_e = leg.back_pose(q)
        for side in (0, 1):
            joints = rng.uniform(-1.0, 1.0, 6)
            joints[3 * side : 3 * side + 3] = q[::-1]
            qw = model.configuration(x_e, joints)
            foot = "left" if side == 0 else "right"
            ankle = model.frame_pose(qw, f"{foot}_ankle")
            sole = model.frame_pose(qw, f"{foot}_sole")
            worst = max(worst, np.abs(ankle).max(), np.abs(sole - [0.0, -0.08, 0.0]).max())
            # and back: the pose of the back read from the walking configuration
            worst = max(worst, np.abs(model.back_pose(qw) - x_e).max())
            worst = max(worst, np.abs(model.frame_pose(qw, "back_contact") - x_e).max())
            hip = model.frame_pose(qw, "hip")
            th3 = q.sum()  # the stance hip -> back angle; the hip is 0.30 m from the contact
            hip_stance = x_e[:2] - 0.30 * np.array([math.cos(th3), math.sin(th3)])
            worst = max(worst, np.abs(hip[:2] - hip_stance).max())
    print(f"\n[stance convention] worst {worst:.1e}")
    assert worst < 1e-12


# ------------------------------------------------------------------ velocities and derivatives
def test_planar_velocity_is_local_and_back_rate_converts_it(model):
    rng = np.random.default_rng(3)
    eps, worst = 1e-6, 0.0
    for _ in range(10):
        q, v = random_q(model, rng), rng.standard_normal(9)
        fd = model.back_pose(model.integrate(q, v, eps)) - model.back_pose(
            model.integrate(q, v, -eps)
        )
        rate = model.back_rate(q, v)
        worst = max(worst, np.abs(fd / (2 * eps) - rate).max())
        assert np.allclose(model.velocity(q, rate, v[3:]), v, rtol=0, atol=1e-14)
        assert np.allclose(model.frame_velocity(q, v, "back_contact"), rate, rtol=0, atol=1e-14)
        # Pinocchio's local linear velocity differs from the world rate once the back turns
        th = model.back_pose(q)[2]
        assert np.allclose(
            rate[:2], [[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]] @ v[:2]
        )
    print(f"\n[back rate vs FD] worst {worst:.1e}")
    assert worst < 1e-8


def test_world_coordinates_and_their_derivatives(model):
    """p = [x, y, th, joints]: dp/dt is the back contact's J v, d^2p/dt^2 its J a + dJ/dt v."""
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(10):
        q, v, a = random_q(model, rng), rng.standard_normal(9), rng.standard_normal(9)
        p = model.coordinates(q)
        assert np.allclose(model.configuration(p[:3], p[3:]), q, rtol=0, atol=1e-15)
        J = model.frame_jacobian(q, "back_contact")
        rates = model.coordinate_rates(q, v)
        acc = model.coordinate_acceleration(q, v, a)
        worst = max(worst, np.abs(rates[:3] - J @ v).max())
        worst = max(worst, np.abs(acc[:3] - J @ a - model.frame_drift(q, v, "back_contact")).max())
        assert np.array_equal(rates[3:], v[3:]) and np.array_equal(acc[3:], a[3:])
    print(f"\n[world coordinates] worst {worst:.1e}")
    assert worst < 1e-13


def test_frame_jacobian_equals_finite_differences(model):
    rng = np.random.default_rng(4)
    eps, worst = 1e-6, 0.0
    for _ in range(5):
        q = random_q(model, rng)
        for frame in (*FRAMES, "left_toe"):
            J = model.frame_jacobian(q, frame)
            fd = np.zeros((3, 9))
            for i in range(9):
                e = np.zeros(9)
                e[i] = eps
                p1 = model.frame_pose(model.integrate(q, e), frame)
                p0 = model.frame_pose(model.integrate(q, -e), frame)
                d = p1 - p0
                d[2] = wrap_angle(d[2])
                fd[:, i] = d / (2 * eps)
            worst = max(worst, np.abs(J - fd).max())
    print(f"\n[J vs FD] worst {worst:.1e}")
    assert worst < 1e-8


def test_frame_drift_equals_the_time_derivative_of_J_times_v(model):
    rng = np.random.default_rng(5)
    eps, worst = 1e-6, 0.0
    for _ in range(5):
        q, v = random_q(model, rng), rng.standard_normal(9)
        terms = model.terms(q, v, FRAMES)
        for frame in FRAMES:
            Jp = model.frame_jacobian(model.integrate(q, v, eps), frame)
            Jm = model.frame_jacobian(model.integrate(q, v, -eps), frame)
            fd = (Jp - Jm) @ v / (2 * eps)
            drift = model.frame_drift(q, v, frame)
            worst = max(worst, np.abs(drift - fd).max() / max(1.0, np.abs(fd).max()))
            # the bulk pass gives the same numbers as the one-frame functions
            assert np.allclose(terms.drift[frame], drift, rtol=0, atol=1e-13)
            assert np.allclose(terms.J[frame], model.frame_jacobian(q, frame), rtol=0, atol=1e-14)
            assert np.allclose(terms.poses[frame], model.frame_pose(q, frame), rtol=0, atol=1e-14)
        assert np.allclose(terms.M, model.mass_matrix(q), rtol=0, atol=1e-13)
        assert np.allclose(terms.h, model.nonlinear_effects(q, v), rtol=0, atol=1e-12)
    print(f"\n[drift vs FD] worst {worst:.1e}")
    assert worst < 1e-7


def test_mass_matrix_energy_and_gravity(model):
    rng = np.random.default_rng(6)
    eps = 1e-6
    worst_skew, worst_g = 0.0, 0.0
    for _ in range(5):
        q, v = random_q(model, rng), rng.standard_normal(9)
        M = model.mass_matrix(q)
        assert np.array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 1e-4
        assert model.kinetic_energy(q, v) == pytest.approx(0.5 * v @ M @ v, rel=1e-12)
        # dM/dt - 2C skew: v^T (C v) = 1/2 v^T dM/dt v
        dM = (
            model.mass_matrix(model.integrate(q, v, eps))
            - model.mass_matrix(model.integrate(q, v, -eps))
        ) / (2 * eps)
        cv = model.nonlinear_effects(q, v) - model.gravity_torques(q)
        worst_skew = max(worst_skew, abs(v @ cv - 0.5 * v @ dM @ v) / max(1.0, abs(v @ cv)))
        # g = dV/dq along every tangent direction; V = m g y_com
        fd = np.array(
            [
                (
                    model.potential_energy(model.integrate(q, e * eps))
                    - model.potential_energy(model.integrate(q, -e * eps))
                )
                / (2 * eps)
                for e in np.eye(9)
            ]
        )
        worst_g = max(worst_g, np.abs(fd - model.gravity_torques(q)).max())
        y_com = model.center_of_mass(q)[1]
        assert model.potential_energy(q) == pytest.approx(TOTAL_MASS * G * y_com, rel=1e-12)
    print(f"\n[skew] {worst_skew:.1e}  [g vs dV/dq] {worst_g:.1e}")
    assert worst_skew < 1e-7
    assert worst_g < 1e-6


def test_payload_mass_equals_an_edited_urdf(model, tmp_path: Path):
    text = walking_urdf_path().read_text()
    marker = '<mass value="20.0"/>'
    assert text.count(marker) == 1
    edited = tmp_path / "walking_heavy.urdf"
    edited.write_text(text.replace(marker, '<mass value="22.72"/>'))
    ref = WalkingModel(edited)
    heavy = WalkingModel(payload_mass=22.72)
    assert heavy.total_mass() == pytest.approx(TOTAL_MASS + 2.72, rel=1e-14)
    q, v = random_q(model, np.random.default_rng(7)), np.random.default_rng(8).standard_normal(9)
    assert np.allclose(heavy.mass_matrix(q), ref.mass_matrix(q), rtol=0, atol=1e-12)
    assert np.allclose(
        heavy.nonlinear_effects(q, v), ref.nonlinear_effects(q, v), rtol=0, atol=1e-11
    )
    assert not np.allclose(heavy.mass_matrix(q), model.mass_matrix(q), rtol=0, atol=1e-3)
    light = WalkingModel(payload_mass=0.0)
    assert light.total_mass() == pytest.approx(TOTAL_MASS - 20.0, rel=1e-14)
    assert np.linalg.eigvalsh(light.mass_matrix(q)).min() > 0.0
    with pytest.raises(ParameterError, match=r"payload_mass = -1.0 kg"):
        WalkingModel(payload_mass=-1.0)


# ------------------------------------------------------------------ inverse kinematics
def test_leg_inverse_kinematics_inverts_frame_pose(model):
    rng = np.random.default_rng(9)
    worst = 0.0
    for _ in range(40):
        q = random_q(model, rng)
        back = model.back_pose(q)
        left, right = model.frame_pose(q, "left_sole"), model.frame_pose(q, "right_sole")
        q_ik = model.inverse_kinematics(back, left, right)
        joints = model.joints(q)
        worst = max(
            worst, max(angle_gap(a, b) for a, b in zip(model.joints(q_ik), joints, strict=True))
        )
        for frame, pose in (("left_sole", left), ("right_sole", right)):
            p = model.frame_pose(q_ik, frame)
            worst = max(worst, np.abs(p[:2] - pose[:2]).max(), angle_gap(p[2], pose[2]))
        assert np.allclose(model.leg_inverse_kinematics(back, left, "left"), model.joints(q_ik)[:3])
        assert model.joints(q_ik)[1] > 0.0 and model.joints(q_ik)[4] > 0.0  # knee in front
    print(f"\n[IK inverts FK] worst {worst:.1e}")
    assert worst < 1e-12


def test_out_of_reach_names_the_pose_and_the_reach(model):
    # hip 1.3 - 0.30 = 1.0 m up, ankle 0.08 m up: 0.92 m apart, reach l_s + l_t = 0.86 m
    back = np.array([0.0, 1.3, -math.pi / 2])
    with pytest.raises(
        KinematicsError,
        match=r"left leg: back pose \[ 0. +1.3 .*unreachable: the hip would be 0.920000 m from "
        r"the ankle, reach is \[0.000000, 0.860000\] m",
    ):
        model.leg_inverse_kinematics(back, [0.0, 0.0, 0.0], "left")
    # at the reach: a straight knee, still solved
    q = model.leg_inverse_kinematics([0.0, 0.86 + 0.30 + 0.08, -math.pi / 2], [0, 0, 0], "right")
    assert q[1] == pytest.approx(0.0, abs=1e-7)


def test_bad_arguments_are_named(model):
    q = random_q(model, np.random.default_rng(10))
    with pytest.raises(ModelError, match="unknown frame 'nose'"):
        model.frame_pose(q, "nose")
    with pytest.raises(ParameterError, match="leg = 'middle'"):
        model.leg_inverse_kinematics([0, 1, -1.5], [0, 0, 0], "middle")
    with pytest.raises(ShapeError, match=r"q must have shape \(10,\)"):
        model.mass_matrix(q[:9])
    with pytest.raises(ModelError, match="not found"):
        WalkingModel("/nonexistent/walking.urdf")
    with pytest.raises(ModelError, match="needs two feet"):
        WalkingModel(StanceLeg().urdf_path)


def test_a_file_that_breaks_the_joint_conventions_is_refused(tmp_path: Path):
    text = walking_urdf_path().read_text()
    for name, edited in (
        ("axis", text.replace('<axis xyz="0 0 -1"/>', '<axis xyz="0 0 1"/>', 1)),
        ("ankle", text.replace('rpy="0 0 3.141592653589793"', 'rpy="0 0 0"', 1)),
    ):
        path = tmp_path / f"{name}.urdf"
        path.write_text(edited)
        with pytest.raises(ModelError, match="left leg does not follow the walking model's joint"):
            WalkingModel(path)
