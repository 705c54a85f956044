"""Friction-compatible single support (arc.walking.friction, docs/walking_control.md) on the
Python reference: the predicted ground force against the plant's KKT dynamics, the cone held
with the limit active, and the projection's optimality in the task-inertia metric."""

from __future__ import annotations

import numpy as np
import pytest

from arc.walking import WalkingTaskModel, friction_compatible_force
from exodyn.walking import Anchors, HeldAngles, WalkingModel, phase_dynamics

Q9 = np.array([0.0, 0.95, -np.pi / 2 - 0.1, 0.3, -0.6, 0.2, -0.2, -0.5, 0.3])
SWING = {1: "right", 2: "left"}
STANCE = {1: "left", 2: "right"}
CYLINDER_V = [4, 3, 7, 6]


@pytest.fixture(scope="module")
def model() -> WalkingModel:
    return WalkingModel()


def _state(tasks: WalkingTaskModel, mode: int, rng: np.random.Generator):
    """A task model at Q9 with a weld-consistent velocity and the held angles' references
    (zero held accelerations: the controller's model)."""
    tm = tasks.evaluate(Q9, np.zeros(9), mode)
    m_c = len(tm.names)
    xi = np.zeros(9)
    xi[3:m_c] = 0.2 * rng.normal(size=m_c - 3)
    xi[m_c:] = 0.3 * rng.normal(size=4)
    v = tm.Kinv @ xi
    m = tasks.model
    tm = tasks.evaluate(Q9, np.concatenate([m.back_rate(tm.q, v), v[3:]]), mode)
    back = m.frame_pose(tm.q, "back_contact")[2]
    foot = [m.frame_pose(tm.q, f"{SWING[mode]}_sole")[2], xi[4], 0.0]
    return tm, HeldAngles(back=[back, xi[3], 0.0], foot=foot)


def _plant_ground_force(model, tm, held, tau, interaction):
    """The stance sole's (tangential, normal) ground force of the KKT dynamics with the
    torques tau and the interaction forces applied at the back point and the swing ankle."""
    terms = model.terms(tm.q, tm.v)
    Jx = np.vstack([terms.J["back_contact"][:2], terms.J[f"{SWING[tm.mode]}_ankle"][:2]])
    S = np.zeros((9, 4))
    for k, j in enumerate(CYLINDER_V):
        S[j, k] = 1.0
    tau_gen = S @ tau + Jx.T @ interaction - model.damping * tm.v
    pd = phase_dynamics(
        model, tm.q, tm.v, tau_gen, tm.mode, Anchors.at(model, tm.q), held, baumgarte=0.0
    )
    return np.asarray(pd.weld_force[STANCE[tm.mode]][:2])


@pytest.mark.parametrize("mode", [1, 2])
@pytest.mark.parametrize("foot_acceleration", [0.0, 150.0, -150.0])
def test_limited_force_keeps_the_plants_ground_force_in_the_cone(model, mode, foot_acceleration):
    """The limit's prediction equals the plant's ground force (a second formulation: the KKT
    dynamics with the interaction forces as generalised forces); with the limit active the
    plant's friction ratio is the limit, otherwise the force is unchanged."""
    rng = np.random.default_rng(mode)
    tasks = WalkingTaskModel(model)
    tm, held = _state(tasks, mode, rng)
    interaction = np.array([5.0, -8.0, 40.0, 25.0])
    ddX = np.array([0.5, -0.3, foot_acceleration, 4.0])
    asked = tm.M @ ddX + tm.rest - interaction
    mu = 0.35
    lim = friction_compatible_force(tm, asked, interaction, STANCE[mode], mu, 30.0)
    lam_asked = _plant_ground_force(model, tm, held, np.linalg.solve(tm.B, asked), interaction)
    lam = _plant_ground_force(model, tm, held, np.linalg.solve(tm.B, lim.force), interaction)
    assert lim.ratio_asked == pytest.approx(abs(lam_asked[0]) / lam_asked[1], rel=1e-9)
    assert lim.normal == pytest.approx(lam[1], rel=1e-9)
    ratio = abs(lam[0]) / lam[1]
    assert lam[1] >= 30.0 - 1e-9 and ratio <= mu + 1e-9
    if lim.ratio_asked > mu:
        assert lim.active >= 1 and ratio == pytest.approx(mu, rel=1e-9)
    else:
        assert lim.active == 0 and np.array_equal(lim.force, asked)
    if foot_acceleration:
        assert lim.active >= 1  # the chosen cases do press the cone


def test_projection_is_the_least_weighted_change(model):
    """Among forces on the cone's boundary near the answer, none is closer to the asked force
    in the metric ||dF||^2_{M_X}, and the change is -M_X^-1 A^T nu with nu >= 0 (KKT)."""
    rng = np.random.default_rng(5)
    tasks = WalkingTaskModel(model)
    tm, _ = _state(tasks, 2, rng)
    interaction = np.zeros(4)
    asked = tm.M @ np.array([0.0, 0.0, 80.0, 0.0]) + tm.rest
    mu = 0.3
    lim = friction_compatible_force(tm, asked, interaction, "right", mu, 0.0)
    assert lim.active == 1
    Minv = np.linalg.inv(tm.M)

    def cost(F):
        d = F - asked
        return d @ tm.M @ d

    def lam(F):
        r = [tm.row("right_x"), tm.row("right_y")]
        ddX = Minv @ (F + interaction - tm.rest)
        return tm.multipliers(ddX, np.linalg.solve(tm.B, F))[r]

    # the change is along M_X^-1 a, a the active row's normal (P^T c): a multiple of it
    d = lim.force - asked
    g = tm.M @ d  # = -nu a
    eps = 1e-4
    a = (
        np.array(
            [
                (abs(lam(lim.force + eps * e)[0]) - mu * lam(lim.force + eps * e)[1])
                - (abs(lam(lim.force)[0]) - mu * lam(lim.force)[1])
                for e in np.eye(4)
            ]
        )
        / eps
    )
    cos = -g @ a / (np.linalg.norm(g) * np.linalg.norm(a))
    assert cos == pytest.approx(1.0, abs=1e-6)  # nu >= 0 and parallel
    # feasible neighbours on the boundary cost more
    for _ in range(20):
        step = rng.normal(size=4) * 5.0
        step -= (step @ a) / (a @ a) * a  # along the boundary (to first order)
        F = lim.force + step
        lt, ln = lam(F)
        if abs(lt) <= mu * ln:
            assert cost(F) > cost(lim.force)
