"""Tests of the constrained-dynamics regressor, Property 3 / Eq. (8) and Eq. (18) (arc/regressor.py).

Oracle: the constrained Cartesian form of Eq. (7) computed by ``exodyn.leg`` (Pinocchio's CRBA,
Coriolis matrix and gravity, mapped by J^-1), evaluated on legs whose back body has been given
different dynamic parameters. Since M, C and G are linear in a body's dynamic parameters, the
change of ``M_ea ddx_r + C_ea dx_r + G_ea`` when the back body's parameters move by ``dbeta``
must be exactly ``Y dbeta``, whatever the size of the move, and the parameters outside beta
(the out-of-plane ones) must leave it unchanged.

States are seeded random back poses in and around the scenarios' workspace with random joint
velocities (the posture's velocity included) and random reference signals dx_r, ddx_r.
"""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest

from arc.regressor import BETA_INDICES, BETA_NAMES, ConstrainedRegressor
from exodyn.leg import StanceLeg, load_leg

RTOL = 1e-10  # relative to the size of the expression (forces of a few hundred N)
N_STATES = 12
BACK_LENGTH = 0.30  # m, hip to back contact (docs/design.md §2), where the payload sits


@pytest.fixture(scope="module")
def leg() -> StanceLeg:
    return load_leg()


@pytest.fixture(scope="module")
def regressor(leg: StanceLeg) -> ConstrainedRegressor:
    return ConstrainedRegressor(leg)


def _states(leg: StanceLeg, n: int = N_STATES, seed: int = 20210531):
    """(q, dq, dx_r, ddx_r): random poses around Set 1-4's workspace, random velocities."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x_e = np.array(
            [
                rng.uniform(-0.15, 0.05),
                rng.uniform(1.00, 1.12),
                rng.uniform(-1.9, -1.3),
            ]
        )
        q = leg.inverse_kinematics(x_e)
        dq = rng.uniform(-1.5, 1.5, 3)
        dx_r = rng.uniform(-0.5, 0.5, 2)
        ddx_r = rng.uniform(-5.0, 5.0, 2)
        out.append((q, dq, dx_r, ddx_r))
    return out


def _expression(leg: StanceLeg, q, dq, dx_r, ddx_r) -> np.ndarray:
    """The left side of Eq. (8) from exodyn's constrained dynamics (Eq. 7)."""
    cd = leg.constrained_dynamics(q, dq)
    return cd.M_ea @ ddx_r + cd.C_ea @ dx_r + cd.G_ea


def _leg_with_back_change(leg: StanceLeg, dpi: np.ndarray) -> StanceLeg:
    """A copy of ``leg`` whose back body (the hip joint's body, payload merged) has its ten
    dynamic parameters pi = [m, mc, I] moved by ``dpi`` (Pinocchio's order)."""
    new = copy.copy(leg)
    model = pin.Model(leg.model)
    body = model.getJointId("hip")
    pi = np.asarray(model.inertias[body].toDynamicParameters()) + dpi
    model.inertias[body] = pin.Inertia.FromDynamicParameters(pi)
    new.model = model
    new.data = model.createData()
    return new


def _assert_close(actual, expected, scale, what):
    err = np.max(np.abs(np.asarray(actual) - np.asarray(expected)))
    assert err <= RTOL * max(1.0, scale), f"{what}: error {err:.3e} (scale {scale:.3e})"


def test_property3_f0_plus_Y_beta_is_the_constrained_expression(leg, regressor):
    """Eq. (8): f0 + Y beta = M_ea ddx_r + C_ea dx_r + G_ea at the nominal beta."""
    beta = regressor.beta_nominal
    for q, dq, dx_r, ddx_r in _states(leg):
        f0, Y, _ = regressor.evaluate(q, dq, dx_r, ddx_r)
        expected = _expression(leg, q, dq, dx_r, ddx_r)
        assert Y.shape == (2, 4) and f0.shape == (2,)
        _assert_close(f0 + Y @ beta, expected, np.max(np.abs(expected)), "f0 + Y beta")


def test_beta_nominal_is_the_back_body_planar_parameters(leg, regressor):
    """beta = [m, m cx, m cy, Izz] of the back link with the 20 kg payload merged in."""
    m_link, c_link, izz_link, m_pay = 8.0, 0.15, 0.06, 20.0  # docs/design.md §2
    expected = [
        m_link + m_pay,
        m_link * c_link + m_pay * BACK_LENGTH,
        0.0,
        izz_link + m_link * c_link**2 + m_pay * BACK_LENGTH**2,  # about the hip joint
    ]
    assert BETA_NAMES == ("m_back", "mcx_back", "mcy_back", "Izz_back")
    np.testing.assert_allclose(regressor.beta_nominal, expected, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("k", range(4), ids=BETA_NAMES)
@pytest.mark.parametrize("alpha", [0.37, -2.5, 11.0])
def test_each_column_is_the_response_to_its_parameter(leg, regressor, k, alpha):
    """Raising beta_k by alpha changes M_ea ddx_r + C_ea dx_r + G_ea by exactly alpha Y[:, k]."""
    dpi = np.zeros(10)
    dpi[BETA_INDICES[k]] = alpha
    changed = _leg_with_back_change(leg, dpi)
    for q, dq, dx_r, ddx_r in _states(leg, n=6):
        _, Y, _ = regressor.evaluate(q, dq, dx_r, ddx_r)
        diff = _expression(changed, q, dq, dx_r, ddx_r) - _expression(leg, q, dq, dx_r, ddx_r)
        scale = np.max(np.abs(_expression(leg, q, dq, dx_r, ddx_r)))
        _assert_close(diff, alpha * Y[:, k], scale, f"column {BETA_NAMES[k]}")


def test_combined_change_is_Y_dbeta(leg, regressor):
    """All four planar parameters moved at once: the change is Y dbeta (superposition)."""
    dbeta = np.array([3.1, -0.4, 0.25, 0.8])
    dpi = np.zeros(10)
    dpi[list(BETA_INDICES)] = dbeta
    changed = _leg_with_back_change(leg, dpi)
    for q, dq, dx_r, ddx_r in _states(leg):
        _, Y, _ = regressor.evaluate(q, dq, dx_r, ddx_r)
        base = _expression(leg, q, dq, dx_r, ddx_r)
        diff = _expression(changed, q, dq, dx_r, ddx_r) - base
        _assert_close(diff, Y @ dbeta, np.max(np.abs(base)), "Y dbeta")


def test_out_of_plane_parameters_do_not_enter(leg):
    """m cz, Ixx, Ixy, Iyy, Ixz, Iyz of the back body leave the planar dynamics unchanged, so
    the four entries of beta are all of the back body's parameters that matter."""
    others = [i for i in range(10) if i not in BETA_INDICES]
    dpi = np.zeros(10)
    dpi[others] = [0.7, 0.3, 0.05, 0.4, -0.02, 0.03]
    changed = _leg_with_back_change(leg, dpi)
    for q, dq, dx_r, ddx_r in _states(leg):
        base = _expression(leg, q, dq, dx_r, ddx_r)
        _assert_close(
            _expression(changed, q, dq, dx_r, ddx_r), base, np.max(np.abs(base)), "off-plane"
        )


def test_Y_does_not_depend_on_the_parameters(leg, regressor):
    """Y(q, dq, dx_r, ddx_r) is a function of the motion only: a regressor built on a leg with a
    different back body gives the same Y (and its own beta_nominal)."""
    dbeta = np.array([-4.0, 0.6, -0.1, 0.5])
    dpi = np.zeros(10)
    dpi[list(BETA_INDICES)] = dbeta
    other = ConstrainedRegressor(_leg_with_back_change(leg, dpi))
    np.testing.assert_allclose(
        other.beta_nominal, regressor.beta_nominal + dbeta, rtol=0, atol=1e-12
    )
    for q, dq, dx_r, ddx_r in _states(leg, n=6):
        _, Y, _ = regressor.evaluate(q, dq, dx_r, ddx_r)
        _, Y2, _ = other.evaluate(q, dq, dx_r, ddx_r)
        _assert_close(Y2, Y, np.max(np.abs(Y)), "Y on another leg")


@pytest.mark.parametrize("dm", [2.72, 0.5, 15.0])
def test_payload_change_is_Y_times_its_beta_change(leg, regressor, dm):
    """A point mass dm at the back contact (0.30 m along the back link's x) moves beta by
    dm [1, 0.30, 0, 0.09] (Set 2 adds 2.72 kg); the dynamics change by Y dbeta."""
    loaded = leg.with_params(added_payload_mass=dm)
    dbeta = dm * np.array([1.0, BACK_LENGTH, 0.0, BACK_LENGTH**2])
    np.testing.assert_allclose(
        ConstrainedRegressor(loaded).beta_nominal,
        regressor.beta_nominal + dbeta,
        rtol=0,
        atol=1e-12 * max(1.0, dm),
    )
    for q, dq, dx_r, ddx_r in _states(leg):
        _, Y, _ = regressor.evaluate(q, dq, dx_r, ddx_r)
        base = _expression(leg, q, dq, dx_r, ddx_r)
        diff = _expression(loaded, q, dq, dx_r, ddx_r) - base
        _assert_close(diff, Y @ dbeta, np.max(np.abs(base)), f"payload {dm} kg")


def test_damping_regressor(leg, regressor):
    """Eq. (18): Y_B B_theta = (B_x dx_e)[a] with dx_e = J dq (the posture's velocity
    included), and Y_B is linear in the dampings: another leg's B_x dx_e is Y_B B_theta'."""
    other_damping = np.array([2.0, 0.3, 4.5])
    other = leg.with_params(damping=tuple(other_damping))
    for q, dq, dx_r, ddx_r in _states(leg):
        _, _, Y_B = regressor.evaluate(q, dq, dx_r, ddx_r)
        assert Y_B.shape == (2, 3)
        for lg, damping in ((leg, leg.damping), (other, other_damping)):
            cart = lg.cartesian_dynamics(q, dq)
            expected = (cart.B_x @ (cart.J @ dq))[:2]
            _assert_close(Y_B @ damping, expected, np.max(np.abs(expected)), f"Y_B B for {damping}")


def test_a_wrong_regressor_is_detected(leg, regressor):
    """The linearity check has teeth: swapping two columns of Y makes it fail."""
    dbeta = np.array([3.1, -0.4, 0.25, 0.8])
    dpi = np.zeros(10)
    dpi[list(BETA_INDICES)] = dbeta
    changed = _leg_with_back_change(leg, dpi)
    q, dq, dx_r, ddx_r = _states(leg, n=1)[0]
    _, Y, _ = regressor.evaluate(q, dq, dx_r, ddx_r)
    diff = _expression(changed, q, dq, dx_r, ddx_r) - _expression(leg, q, dq, dx_r, ddx_r)
    swapped = Y[:, [1, 0, 2, 3]]
    assert np.max(np.abs(diff - swapped @ dbeta)) > 1e-3
