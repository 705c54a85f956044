"""Tests of exodyn.leg: the stance leg from the URDF through Pinocchio to Eq. (3) and Eq. (7).

Every quantity is checked against an oracle that does not go through the code under test:

* M, C, G: a closed-form Lagrangian of the planar three-link chain written here from the
  numbers of each packaged leg (docs/design.md §2 for the default leg, the header of
  urdf/tall_leg.urdf for the tall one; typed in, not read from the URDF), C from its
  Christoffel symbols. Every physics check runs on both legs (fixture ``spec``/``leg``), so
  nothing in the model may be hard-wired to the default leg's lengths or masses.
* back_pose: yourdfpy's forward kinematics of the same URDF; J and dJ/dt: finite differences
  and the closed-form planar Jacobian.
* Properties 1 and 2 of Eq. (7): eigenvalues, and dM/dt from finite differences along a path.
* The constrained form (Eq. 7) against 3-DOF forward dynamics by Pinocchio's ABA (a different
  algorithm from the CRBA behind M), with the wearer's torque tau_ez applied through J^T; and a
  deliberately broken term must make that comparison fail.
* Singular poses, bad inputs and bad URDF files: tests/test_leg_model.py.

Run with ``pytest -s`` to see the measured worst errors.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from exodyn.errors import KinematicsError, ModelError
from exodyn.leg import StanceLeg, load_leg


# --- the numbers of each leg, typed in here so that the oracle does not depend on the URDF ----
@dataclass(frozen=True)
class LegNumbers:
    """A planar three-link leg with a point payload at the back contact (SI units)."""

    name: str  # packaged leg name (urdf/NAME.urdf)
    lengths: tuple[float, float, float]  # shank, thigh, back frame (hip to back contact), m
    masses: tuple[float, float, float]  # kg
    com: tuple[float, float, float]  # centre of mass from the proximal joint, m
    izz: tuple[float, float, float]  # about the COM, kg m^2
    payload: float  # kg, point mass at the back contact
    pose: tuple[float, float, float]  # a reference back pose of its scenario (m, m, rad)

    @property
    def lumped(self) -> tuple[np.ndarray, np.ndarray]:
        """Mass-length products of the chain in absolute angles.

        Kinetic energy T = 1/2 dth^T [H_ij cos(th_i - th_j)] dth, potential V = g sum_i h_i
        sin th_i, from the COM velocities of the three links and of the payload.
        """
        (l1, l2, l3), (m1, m2, m3), (c1, c2, c3), (i1, i2, i3) = (
            self.lengths,
            self.masses,
            self.com,
            self.izz,
        )
        mp = self.payload
        H = np.empty((3, 3))
        H[0, 0] = m1 * c1**2 + (m2 + m3 + mp) * l1**2 + i1
        H[1, 1] = m2 * c2**2 + (m3 + mp) * l2**2 + i2
        H[2, 2] = m3 * c3**2 + mp * l3**2 + i3
        H[0, 1] = H[1, 0] = (m2 * c2 + (m3 + mp) * l2) * l1
        H[0, 2] = H[2, 0] = (m3 * c3 + mp * l3) * l1
        H[1, 2] = H[2, 1] = (m3 * c3 + mp * l3) * l2
        h = np.array([m1 * c1 + (m2 + m3 + mp) * l1, m2 * c2 + (m3 + mp) * l2, m3 * c3 + mp * l3])
        return H, h


LEGS = {
    # docs/design.md §2 (the default leg); pose: Set 1 at t = 2 s ... its offset
    "stance_leg": LegNumbers(
        name="stance_leg",
        lengths=(0.43, 0.43, 0.30),
        masses=(2.5, 3.5, 8.0),
        com=(0.215, 0.215, 0.15),
        izz=(2.5 * 0.43**2 / 12.0, 3.5 * 0.43**2 / 12.0, 0.06),
        payload=20.0,
        pose=(-0.0499, 1.0869, -1.759),
    ),
    # urdf/tall_leg.urdf's header; pose: the offset of sim/data/scenarios/tall_set1.toml
    "tall_leg": LegNumbers(
        name="tall_leg",
        lengths=(0.50, 0.48, 0.35),
        masses=(3.0, 4.2, 12.0),
        com=(0.25, 0.24, 0.175),
        izz=(3.0 * 0.50**2 / 12.0, 4.2 * 0.48**2 / 12.0, 12.0 * 0.35**2 / 12.0),
        payload=20.0,
        pose=(-0.0480, 1.2475, -1.759),
    ),
}
DEFAULT = LEGS["stance_leg"]
GRAVITY = 9.81  # m/s^2 along -y
DAMPING = np.diag([0.5, 1.0, 1.0])  # N m s/rad, both legs (exodyn/params/leg.toml)
SUM = np.tril(np.ones((3, 3)))  # absolute link angles th = SUM q (docs/design.md §1)


# ============================================================================ closed-form oracle
def mass_matrix(spec: LegNumbers, q: np.ndarray) -> np.ndarray:
    """Closed-form M(q) = SUM^T [H_ij cos(th_i - th_j)] SUM (works for complex q too)."""
    H, _ = spec.lumped
    th = SUM @ q
    return SUM.T @ (H * np.cos(th[:, None] - th[None, :])) @ SUM


def mass_matrix_gradient(spec: LegNumbers, q: np.ndarray) -> np.ndarray:
    """D[k] = dM/dq_k, by hand: d(H_ij cos(th_i - th_j))/dth_n = -H_ij sin(th_i - th_j)(d_in - d_jn)."""
    H, _ = spec.lumped
    th = SUM @ q
    S = -H * np.sin(th[:, None] - th[None, :])
    D = np.zeros((3, 3, 3))
    for k in range(3):
        d_abs = np.zeros((3, 3))
        for n in range(k, 3):  # th_n depends on q_k for n >= k
            d_abs[n, :] += S[n, :]
            d_abs[:, n] -= S[:, n]
        D[k] = SUM.T @ d_abs @ SUM
    return D


def coriolis_matrix(spec: LegNumbers, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Christoffel C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k."""
    D = mass_matrix_gradient(spec, q)  # D[k, i, j] = dM_ij / dq_k
    return 0.5 * (
        np.einsum("kij,k->ij", D, dq)
        + np.einsum("jik,k->ij", D, dq)
        - np.einsum("ijk,k->ij", D, dq)
    )


def gravity_vector(spec: LegNumbers, q: np.ndarray) -> np.ndarray:
    """G = dV/dq = SUM^T g h_i cos th_i."""
    return SUM.T @ (GRAVITY * spec.lumped[1] * np.cos(SUM @ q))


def potential(spec: LegNumbers, q: np.ndarray) -> float:
    return float(GRAVITY * spec.lumped[1] @ np.sin(SUM @ q))


def planar_jacobian(spec: LegNumbers, q: np.ndarray) -> np.ndarray:
    """J[:, k] = [-sum_{i>=k} l_i sin th_i, sum_{i>=k} l_i cos th_i, 1]."""
    th = SUM @ q
    ls, lc = np.multiply(spec.lengths, np.sin(th)), np.multiply(spec.lengths, np.cos(th))
    tail = SUM.T  # tail[k, i] = 1 for i >= k
    return np.vstack([-(tail @ ls), tail @ lc, np.ones(3)])


def planar_jacobian_dot(spec: LegNumbers, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    th, dth = SUM @ q, SUM @ dq
    lc = np.multiply(spec.lengths, np.cos(th)) * dth
    ls = np.multiply(spec.lengths, np.sin(th)) * dth
    return np.vstack([-(SUM.T @ lc), -(SUM.T @ ls), np.zeros(3)])


def ddt(f, h: float):
    """Fourth-order central difference of t -> f(t) at t = 0 (error ~ h^4 f^(5) / 30)."""
    return (f(-2 * h) - 8 * f(-h) + 8 * f(h) - f(2 * h)) / (12 * h)


def skew_defect(A: np.ndarray, scale: np.ndarray) -> float:
    """|A + A^T| / |scale|: zero iff A is skew-symmetric."""
    return float(np.abs(A + A.T).max() / np.abs(scale).max())


def random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A stance configuration (joint limits of both URDFs, knee well away from straight)."""
    q = np.array([rng.uniform(0.2, 2.9), rng.uniform(0.3, 2.4), rng.uniform(-2.6, 1.2)])
    return q, rng.uniform(-2.0, 2.0, 3)


@pytest.fixture(scope="module", params=list(LEGS), ids=list(LEGS))
def spec(request) -> LegNumbers:
    return LEGS[request.param]


@pytest.fixture(scope="module")
def leg(spec) -> StanceLeg:
    """The packaged leg of ``spec``, loaded by its name through the public entry point."""
    return load_leg(spec.name)


@pytest.fixture(scope="module")
def default_leg() -> StanceLeg:
    return StanceLeg()


# ============================================================================ the oracle itself
def test_oracle_gradient_matches_complex_step(spec):
    """The hand-derived dM/dq (behind the Christoffel C) equals the complex-step derivative of the
    closed-form M, which is exact to rounding (no subtraction)."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(20):
        q = rng.uniform(-3.0, 3.0, 3)
        D = mass_matrix_gradient(spec, q)
        for k in range(3):
            step = np.zeros(3, dtype=complex)
            step[k] = 1e-30j
            cs = mass_matrix(spec, q + step).imag / 1e-30
            worst = max(worst, np.abs(D[k] - cs).max())
    print(f"\n[oracle, {spec.name}] hand dM/dq vs complex step: {worst:.2e}")
    assert worst < 1e-13


# ============================================================================ M, C, G
def test_joint_dynamics_equals_closed_form_lagrangian(spec, leg):
    rng = np.random.default_rng(2)
    worst = {"M": 0.0, "C": 0.0, "Cdq": 0.0, "G": 0.0, "T": 0.0, "V": 0.0}
    for _ in range(50):
        q, dq = rng.uniform(-3.0, 3.0, 3), rng.uniform(-3.0, 3.0, 3)
        M, C, G = leg.joint_dynamics(q, dq)
        Mo, Co, Go = (
            mass_matrix(spec, q),
            coriolis_matrix(spec, q, dq),
            gravity_vector(spec, q),
        )
        worst["M"] = max(worst["M"], np.abs(M - Mo).max() / np.abs(Mo).max())
        # Pinocchio's C is the Christoffel one: equal entry by entry, not only C dq
        worst["C"] = max(worst["C"], np.abs(C - Co).max() / max(np.abs(Co).max(), 1.0))
        worst["Cdq"] = max(
            worst["Cdq"], np.abs(C @ dq - Co @ dq).max() / max(np.abs(Co @ dq).max(), 1.0)
        )
        worst["G"] = max(worst["G"], np.abs(G - Go).max() / np.abs(Go).max())
        T = leg.kinetic_energy(q, dq)
        worst["T"] = max(worst["T"], abs(T - 0.5 * dq @ Mo @ dq) / T)
        worst["V"] = max(worst["V"], abs(leg.potential_energy(q) - potential(spec, q)) / GRAVITY)
    print(
        f"\n[M,C,G vs Lagrangian, {spec.name}] "
        + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())
    )
    assert max(worst.values()) < 1e-10


def test_the_two_legs_differ(spec):
    """The parametrised checks compare two different legs: their closed-form inertias differ by
    far more than any tolerance used here (a leg silently loaded as the default would fail)."""
    q = np.array(spec.pose)  # any configuration
    other = LEGS["tall_leg" if spec.name == "stance_leg" else "stance_leg"]
    rel = (
        np.abs(mass_matrix(spec, q) - mass_matrix(other, q)).max()
        / np.abs(mass_matrix(spec, q)).max()
    )
    assert rel > 0.1


def test_joint_space_mdot_minus_2c_is_skew(leg):
    """dM/dt (finite differences along q + t dq) - 2 C is skew-symmetric, and dM/dt = C + C^T."""
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(20):
        q, dq = random_state(rng)
        dM = ddt(lambda t, q=q, dq=dq: leg.joint_dynamics(q + t * dq, dq)[0], 1e-3)
        _, C, _ = leg.joint_dynamics(q, dq)
        worst = max(worst, skew_defect(dM - 2.0 * C, dM))
        np.testing.assert_allclose(C + C.T, dM, atol=1e-8 * np.abs(dM).max())
    print(f"\n[joint Mdot-2C] worst |S+S^T|/|Mdot| = {worst:.1e}")
    assert worst < 1e-9


# ============================================================================ kinematics
def test_back_pose_equals_yourdfpy_forward_kinematics(leg):
    robot = yourdfpy.URDF.load(str(leg.urdf_path), load_meshes=False)
    rng = np.random.default_rng(4)
    worst_pos, worst_ang = 0.0, 0.0
    for _ in range(50):
        q = rng.uniform(-3.0, 3.0, 3)
        robot.update_cfg(dict(zip(("ankle", "knee", "hip"), q, strict=True)))
        T = robot.get_transform(frame_to="back_contact")
        x_e = leg.back_pose(q)
        worst_pos = max(worst_pos, np.abs(x_e[:2] - T[:2, 3]).max())
        # x_ez = th3 - pi (docs/design.md §1), th3 the angle of the back link's x axis, mod 2 pi
        diff = x_e[2] - (math.atan2(T[1, 0], T[0, 0]) - math.pi)
        worst_ang = max(worst_ang, abs(math.remainder(diff, 2.0 * math.pi)))
        assert x_e[2] == pytest.approx(q.sum() - math.pi, abs=1e-14)  # continuous, not wrapped
    print(f"\n[FK vs yourdfpy] position {worst_pos:.1e} m, angle {worst_ang:.1e} rad")
    assert worst_pos < 1e-12
    assert worst_ang < 1e-12


def test_inverse_kinematics_inverts_forward_kinematics(spec, leg):
    rng = np.random.default_rng(5)
    worst, n = 0.0, 0
    l1, l2, _ = spec.lengths
    while n < 200:
        q = np.array([rng.uniform(0.2, 2.9), rng.uniform(0.1, 2.5), rng.uniform(-2.6, 1.2)])
        # the IK measures the ankle-to-hip direction with atan2, i.e. in (-pi, pi]: for the hip
        # above the ankle (a standing leg) that is the continuous angle q1 + angle(knee triangle)
        hip_dir = q[0] + math.atan2(l2 * math.sin(q[1]), l1 + l2 * math.cos(q[1]))
        if not 0.0 < hip_dir < math.pi:
            continue
        n += 1
        worst = max(worst, np.abs(leg.inverse_kinematics(leg.back_pose(q)) - q).max())
    print(f"\n[IK(FK(q)) - q] worst {worst:.1e} rad over {n} configurations")
    assert worst < 1e-12


def test_inverse_kinematics_below_the_ankle_returns_the_same_pose(leg):
    """With the hip direction past pi, atan2 wraps: IK gives q1 - 2 pi, q3 + 2 pi, the same pose."""
    q = np.array([2.8, 2.0, -0.5])  # hip direction 2.8 + 1.0 > pi for both legs
    q_ik = leg.inverse_kinematics(leg.back_pose(q))
    np.testing.assert_allclose(q_ik, q + [-2.0 * math.pi, 0.0, 2.0 * math.pi], atol=1e-12)
    np.testing.assert_allclose(leg.back_pose(q_ik), leg.back_pose(q), atol=1e-12)


def _numbers_after(prefix: str, message: str) -> np.ndarray:
    m = re.search(re.escape(prefix) + r"\s*\[([^\]]*)\]", message)
    assert m is not None, message
    return np.array([float(v) for v in m.group(1).split()])


def test_unreachable_pose_raises_with_pose_and_reach(spec, leg):
    # hip at 1.5 - l3 m above the ankle (1.2 m default, 1.15 m tall), beyond l1 + l2
    x_e = np.array([0.05, 1.5, -math.pi / 2])
    l1, l2, _ = spec.lengths
    reach = rf"reach is \[{abs(l1 - l2):.6f}, {l1 + l2:.6f}\] m"
    with pytest.raises(KinematicsError, match=r"unreachable.*" + reach) as ei:
        leg.inverse_kinematics(x_e)
    np.testing.assert_allclose(_numbers_after("x_e =", str(ei.value)), x_e, atol=1e-6)


def test_straight_knee_raises_with_pose(leg):
    x_e = leg.back_pose(np.array([1.2, 1e-7, -0.4]))
    with pytest.raises(KinematicsError, match=r"straight .*knee.*singular") as ei:
        leg.inverse_kinematics(x_e)
    np.testing.assert_allclose(_numbers_after("x_e =", str(ei.value)), x_e, atol=1e-6)


def test_jacobian_against_finite_differences_and_closed_form(spec, leg):
    rng = np.random.default_rng(6)
    worst_fd, worst_cf = 0.0, 0.0
    for _ in range(30):
        q, _ = random_state(rng)
        J = leg.jacobian(q)
        J_fd = np.column_stack(
            [ddt(lambda t, e=e, q=q: leg.back_pose(q + t * e), 1e-3) for e in np.eye(3)]
        )
        worst_fd = max(worst_fd, np.abs(J - J_fd).max())
        worst_cf = max(worst_cf, np.abs(J - planar_jacobian(spec, q)).max())
        np.testing.assert_array_equal(J[2], [1.0, 1.0, 1.0])
        assert np.linalg.det(J) == pytest.approx(
            spec.lengths[0] * spec.lengths[1] * math.sin(q[1]), abs=1e-14
        )
    print(f"\n[J] vs finite differences {worst_fd:.1e}, vs closed form {worst_cf:.1e}")
    assert worst_fd < 1e-10
    assert worst_cf < 1e-14


def test_jacobian_dot_against_finite_differences(spec, leg):
    """dJ/dt = d/dt J(q + t dq) at t = 0; the checked pair of jacobians() is the same."""
    rng = np.random.default_rng(7)
    worst_fd, worst_cf = 0.0, 0.0
    for _ in range(30):
        q, dq = random_state(rng)
        dJ = leg.jacobian_dot(q, dq)
        dJ_fd = ddt(lambda t, q=q, dq=dq: leg.jacobian(q + t * dq), 1e-3)
        worst_fd = max(worst_fd, np.abs(dJ - dJ_fd).max())
        worst_cf = max(worst_cf, np.abs(dJ - planar_jacobian_dot(spec, q, dq)).max())
        J2, dJ2 = leg.jacobians(q, dq)
        np.testing.assert_array_equal(J2, leg.jacobian(q))
        np.testing.assert_array_equal(dJ2, dJ)
    print(f"\n[dJ/dt] vs finite differences {worst_fd:.1e}, vs closed form {worst_cf:.1e}")
    assert worst_fd < 1e-9
    assert worst_cf < 1e-13


# ============================================================================ Property 1
def test_property1_m_ea_symmetric_positive_definite(spec, leg):
    """M_ea (and M_x) symmetric positive definite; M_x^-1 = J M^-1 J^T (operational-space inertia)
    from the closed-form M."""
    rng = np.random.default_rng(8)
    worst_sym, worst_inv, min_eig = 0.0, 0.0, math.inf
    for _ in range(100):
        q, dq = random_state(rng)
        cd = leg.constrained_dynamics(q, dq)
        M_x, M_ea = cd.cart.M_x, cd.M_ea
        worst_sym = max(worst_sym, np.abs(M_ea - M_ea.T).max() / np.abs(M_ea).max())
        J = planar_jacobian(spec, q)
        Lambda_inv = J @ np.linalg.solve(mass_matrix(spec, q), J.T)
        worst_inv = max(worst_inv, np.abs(M_x @ Lambda_inv - np.eye(3)).max())
        np.linalg.cholesky(M_ea)  # raises unless positive definite
        min_eig = min(min_eig, np.linalg.eigvalsh(M_ea).min())
    print(
        f"\n[Property 1, {spec.name}] asym {worst_sym:.1e}, M_x J M^-1 J^T - I {worst_inv:.1e}, "
        f"min eig {min_eig:.3f} kg"
    )
    assert worst_sym < 1e-12
    assert worst_inv < 1e-10
    assert min_eig > 0.0


def test_default_leg_design_numbers(default_leg):
    """docs/design.md §2: the Set 1 pose, eig(M_ea) there and sup lambda_max over Set 3."""
    leg = default_leg
    q1 = leg.inverse_kinematics(np.array([-0.0499, 1.0869, -1.759]))
    np.testing.assert_allclose(q1, [1.3258, 0.7562, -0.6993], atol=1e-4)
    eig = np.linalg.eigvalsh(leg.constrained_dynamics(q1, np.zeros(3)).M_ea)
    np.testing.assert_allclose(eig, [29.1, 34.7], atol=0.05)
    t = np.linspace(0.0, 4.0, 401)
    lam = []
    for s in np.sin(np.pi * t / 2 - np.pi / 2):
        x_e = np.array([-0.0499 + 0.01 * s, 1.0869 + 0.01 * s, -1.559 + 0.2 * s])
        q = leg.inverse_kinematics(x_e)
        lam.append(np.linalg.eigvalsh(leg.constrained_dynamics(q, np.zeros(3)).M_ea).max())
    # docs/design.md quotes sup lambda_max ~ 35.2 kg over Set 3 (used by the gain rules as an
    # upper bound). Along the Set 3 path (x_h and x_ez in phase) the sup is 34.94 kg at t = 2 s;
    # 35.24 needs x_h at +0.01 m while x_ez = -1.759. So 35.2 is a valid, slightly conservative
    # bound.
    print(f"[Set 3] sup lambda_max(M_ea) = {max(lam):.4f} kg")
    assert 34.0 < max(lam) <= 35.2


# ============================================================================ Property 2
def _cartesian_path_case(leg, x0, v):
    """Along x_e(t) = x0 + v t: q(t) = IK(x_e(t)), dq = J^-1 v; return (M_x'(0), cd(0))."""

    def state(t):
        q = leg.inverse_kinematics(x0 + t * v)
        return q, np.linalg.solve(leg.jacobian(q), v)

    def M_x(t):
        return leg.cartesian_dynamics(*state(t)).M_x

    dM_x = ddt(M_x, 1e-4)
    q, dq = state(0.0)
    return dM_x, leg.constrained_dynamics(q, dq), q, dq


def test_property2_cartesian_and_constrained_skew_symmetry(leg):
    """Property 2 along Cartesian paths with all three components of x_e moving.

    What is mathematically true: with M_x = J^-T M J^-1 and C_x = J^-T (C - M J^-1 dJ/dt) J^-1,
    dM_x/dt - 2 C_x = J^-T (dM/dt - 2C) J^-1 + (A - A^T), A = J^-T M J^-1 dJ/dt J^-1, is skew for
    the full 3x3 form. Its upper-left 2x2 block, dM_ea/dt - 2 C_ea, is then skew too, provided
    C_ea is the block of C_x evaluated at the *full* velocity (x_ez's motion included) -- as the
    code does. A C_ea evaluated with dx_ez dropped is *not* skew-compatible when x_ez moves: the
    symmetric part of dM_ea/dt - 2 C_ea(dx_ez = 0) equals that of 2 C_ea(dx_ez only) =
    d/dt M_ea along x_ez, which is non-zero. Both statements are checked.
    """
    rng = np.random.default_rng(9)
    worst_full, worst_block, least_wrong = 0.0, 0.0, math.inf
    for _ in range(20):
        q0, _ = random_state(rng)
        x0 = leg.back_pose(q0)
        v = rng.uniform(-1.0, 1.0, 3)
        v[2] = math.copysign(max(abs(v[2]), 0.3), v[2])  # x_ez surely moving
        dM_x, cd, q, dq = _cartesian_path_case(leg, x0, v)
        worst_full = max(worst_full, skew_defect(dM_x - 2.0 * cd.cart.C_x, dM_x))
        dM_ea = dM_x[:2, :2]  # d/dt of the block = block of d/dt
        worst_block = max(worst_block, skew_defect(dM_ea - 2.0 * cd.C_ea, dM_ea))
        dq_no_z = np.linalg.solve(cd.cart.J, [v[0], v[1], 0.0])
        C_ea_no_z = leg.constrained_dynamics(q, dq_no_z).C_ea
        least_wrong = min(least_wrong, skew_defect(dM_ea - 2.0 * C_ea_no_z, dM_ea))
    print(
        f"\n[Property 2] 3x3 {worst_full:.1e}, 2x2 block {worst_block:.1e}, "
        f"2x2 with dx_ez dropped >= {least_wrong:.2f}"
    )
    assert worst_full < 1e-8
    assert worst_block < 1e-8
    assert least_wrong > 1e-2


# ============================================================================ Eq. (7) vs ABA
@pytest.fixture(scope="module")
def aba_model(leg):
    """A Pinocchio model built afresh from the leg's URDF, gravity -y, damping zero (by hand)."""
    model = pin.buildModelFromUrdf(str(leg.urdf_path))
    model.gravity.linear[:] = [0.0, -GRAVITY, 0.0]
    model.damping[:] = 0.0
    return model, model.createData()


def _aba_discrepancy(spec, leg, aba_model, seed: int = 10, n: int = 40) -> tuple[float, float]:
    """Worst relative |ddx_ea(Eq. 7) - ddx_ea(ABA)| and worst |ddx_ez(ABA) - prescribed|.

    tau_total = [0, tau_knee, tau_hip] + J^T [F_x, F_y, tau_ez] - B dq, ddq = ABA(q, dq, tau_total),
    ddx_e = J ddq + dJ/dt dq with the closed-form J, dJ/dt.
    """
    model, data = aba_model
    rng = np.random.default_rng(seed)
    worst_a, worst_z = 0.0, 0.0
    for _ in range(n):
        q, dq = random_state(rng)
        tau_act = rng.uniform(-150.0, 150.0, 2)
        force_xy = rng.uniform(-50.0, 50.0, 2)
        ddx_ez = rng.uniform(-3.0, 3.0)
        ddx_ea, tau_ez = leg.constrained_acceleration(q, dq, tau_act, force_xy, ddx_ez)
        J = planar_jacobian(spec, q)
        tau = np.r_[0.0, tau_act] + J.T @ np.r_[force_xy, tau_ez] - DAMPING @ dq
        ddq = pin.aba(model, data, q, dq, tau)
        ddx_e = J @ ddq + planar_jacobian_dot(spec, q, dq) @ dq
        worst_a = max(worst_a, np.abs(ddx_e[:2] - ddx_ea).max() / max(np.abs(ddx_e[:2]).max(), 1.0))
        worst_z = max(worst_z, abs(ddx_e[2] - ddx_ez))
    return worst_a, worst_z


def test_constrained_form_equals_three_dof_forward_dynamics(spec, leg, aba_model):
    worst_a, worst_z = _aba_discrepancy(spec, leg, aba_model)
    print(f"\n[Eq. 7 vs ABA, {spec.name}] ddx_ea rel {worst_a:.1e}, ddx_ez {worst_z:.1e} rad/s^2")
    assert worst_a < 1e-9
    assert worst_z < 1e-9


def test_static_wearer_torque_is_the_weight_moment_about_the_ankle(spec, leg):
    """At rest with the cylinders holding (B_ea tau = G_ea), the passive ankle's balance makes
    tau_ez = G_1 = g sum m_b x_b, the moment of the weights about the ankle (J's row 3 is [1,1,1]);
    at each leg's reference pose (docs/design.md §2: about -14.7 N m at Set 1 for the default)."""
    q = leg.inverse_kinematics(np.array(spec.pose))
    cd = leg.constrained_dynamics(q, np.zeros(3))
    tau_act = np.linalg.solve(cd.B_ea, cd.G_ea)
    ddx_ea, tau_ez = leg.constrained_acceleration(q, np.zeros(3), tau_act, np.zeros(2), 0.0)
    np.testing.assert_allclose(ddx_ea, 0.0, atol=1e-12)
    assert tau_ez == pytest.approx(gravity_vector(spec, q)[0], rel=1e-12)
    if spec is DEFAULT:
        assert tau_ez == pytest.approx(-14.7, abs=0.05)


def _drop_dJ(monkeypatch):
    orig = StanceLeg._kin

    def broken(self, q, dq):
        J, dJ = orig(self, q, dq)
        return J, np.zeros_like(dJ)

    monkeypatch.setattr(StanceLeg, "_kin", broken)


def _drop_coriolis(monkeypatch):
    orig = StanceLeg._joint_dynamics

    def broken(self, q, dq):
        M, C, G = orig(self, q, dq)
        return M, np.zeros_like(C), G

    monkeypatch.setattr(StanceLeg, "_joint_dynamics", broken)


def _drop_damping(monkeypatch, leg):
    monkeypatch.setattr(leg, "_B", np.zeros((3, 3)))


@pytest.mark.parametrize(
    "term",
    [
        # C_x = J^-T (C - M J^-1 dJ/dt) J^-1 loses -M J^-1 dJ/dt (dJ/dt := 0)
        "M J^-1 dJ/dt in C_x",
        # the joint-space Christoffel C (C := 0)
        "joint-space C in C_x",
        # B_x = J^-T B J^-1 (B := 0): the by-hand damping of the oracle must see it
        "B_x",
    ],
)
def test_aba_comparison_catches_a_broken_term(spec, leg, aba_model, monkeypatch, term):
    """The oracle test has teeth: drop one term of Eq. (3)/(7) and the ABA comparison fails."""
    broken_leg = StanceLeg(leg.urdf_path)
    if term.startswith("M J^-1"):
        _drop_dJ(monkeypatch)
    elif term.startswith("joint-space"):
        _drop_coriolis(monkeypatch)
    else:
        _drop_damping(monkeypatch, broken_leg)
    worst_a, _ = _aba_discrepancy(spec, broken_leg, aba_model)
    print(f"\n[broken: {term}, {spec.name}] ddx_ea rel discrepancy {worst_a:.2e}")
    assert worst_a > 1e-2


# ============================================================================ a leg of one's own
def test_a_users_urdf_loads_through_the_public_entry_point(tmp_path):
    """load_leg(urdf=PATH, params=...) takes any file: a copy of the tall leg elsewhere gives the
    same model as the packaged name, with the given parameters."""
    from exodyn.leg import LEG_NAMES, LegParams, leg_urdf_path

    assert LEG_NAMES == ("stance_leg", "tall_leg")
    own = tmp_path / "my_leg.urdf"
    own.write_text(leg_urdf_path("tall_leg").read_text())
    params = LegParams(damping=(0.2, 0.4, 0.6))
    mine = load_leg(urdf=own, params=params)
    packaged = load_leg("tall_leg")
    assert mine.urdf_path == own
    assert mine.params == params
    assert mine.link_lengths == packaged.link_lengths == LEGS["tall_leg"].lengths
    q, dq = np.array([1.3, 0.8, -0.7]), np.array([0.1, 0.2, -0.3])
    np.testing.assert_array_equal(mine.joint_dynamics(q, dq)[0], packaged.joint_dynamics(q, dq)[0])
    np.testing.assert_array_equal(mine.damping, [0.2, 0.4, 0.6])
    with pytest.raises(ModelError, match=r"unknown leg 'short_leg': not a packaged leg"):
        leg_urdf_path("short_leg")
