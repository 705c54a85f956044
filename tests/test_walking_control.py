"""The walking controller sets (arc.walking, docs/design.md §10.3) on the Python reference:
the task models against the KKT dynamics, the regressor's linearity, the allocation against an
independent constrained least-squares solve and the plant's ground forces, the high level's
moving start, the gain rule's closed forms and bumpless switching."""

from __future__ import annotations

import copy

import numpy as np
import pinocchio as pin
import pytest

from arc.high_level import ForceIntentController, HighLevelGains
from arc.observer import DifferentialObserver
from arc.walking import (
    WALKING_SETS,
    PhaseBounds,
    WalkingRuleInputs,
    WalkingTaskModel,
    allocate_double_support,
    walking_gains,
    weighted_least_norm,
)
from exodyn.walking import (
    Anchors,
    HeldAngles,
    WalkingModel,
    phase_dynamics,
)

Q9 = np.array([0.0, 0.95, -np.pi / 2 - 0.1, 0.3, -0.6, 0.2, -0.2, -0.5, 0.3])
SWING = {1: "right", 2: "left"}


@pytest.fixture(scope="module")
def model() -> WalkingModel:
    return WalkingModel()


def _consistent(tasks: WalkingTaskModel, mode: int, rng: np.random.Generator):
    """A task model at Q9 with a velocity that satisfies the welds (random held and task
    rates), and the held angles' references that make the state consistent."""
    tm = tasks.evaluate(Q9, np.zeros(9), mode)
    m_c = len(tm.names)
    nw = 6 if mode == 0 else 3
    xi = np.zeros(9)
    xi[nw:m_c] = 0.2 * rng.normal(size=m_c - nw)
    xi[m_c:] = 0.3 * rng.normal(size=tm.size)
    v = tm.Kinv @ xi
    model = tasks.model
    v9 = np.concatenate([model.back_rate(tm.q, v), v[3:]])
    tm = tasks.evaluate(Q9, v9, mode)
    back = model.frame_pose(tm.q, "back_contact")[2]
    foot = [0.0, 0.0, 0.0]
    if mode:
        foot = [model.frame_pose(tm.q, f"{SWING[mode]}_sole")[2], xi[nw + 1], 0.0]
    return tm, HeldAngles(back=[back, xi[nw], 0.0], foot=foot)


def _task_acceleration(model: WalkingModel, tm, a: np.ndarray) -> np.ndarray:
    terms = model.terms(tm.q, tm.v)
    frames = ["back_contact"] + ([f"{SWING[tm.mode]}_ankle"] if tm.mode else [])
    J = np.vstack([terms.J[f][:2] for f in frames])
    drift = np.concatenate([terms.drift[f][:2] for f in frames])
    return J @ a + drift


@pytest.mark.parametrize("mode", [0, 1, 2])
def test_task_model_equals_the_kkt_dynamics(model, mode):
    """M_X ddX + n_X = B_X tau and the multipliers, with ddX from the KKT solution of the
    plant's constraint set (phase_dynamics) at a consistent state: two formulations."""
    rng = np.random.default_rng(mode)
    tasks = WalkingTaskModel(model)
    tm, held = _consistent(tasks, mode, rng)
    tau4 = 60.0 * rng.normal(size=4)
    S = np.zeros((9, 4))
    for k, j in enumerate([4, 3, 7, 6]):
        S[j, k] = 1.0
    pd = phase_dynamics(
        model,
        tm.q,
        tm.v,
        S @ tau4 - model.damping * tm.v,
        mode,
        Anchors.at(model, tm.q),
        held,
        baumgarte=0.0,
    )
    ddX = _task_acceleration(model, tm, pd.a)
    scale = np.abs(tm.B @ tau4).max() + np.abs(tm.rest).max()
    assert np.abs(tm.M @ ddX + tm.rest - tm.B @ tau4).max() < 1e-12 * scale
    assert np.abs(tm.multipliers(ddX, tau4) - pd.multipliers).max() < 1e-12 * scale
    assert np.abs(tm.acceleration(ddX) - pd.a).max() < 1e-10
    assert np.all(np.linalg.eigvalsh(tm.M) > 0.0)


@pytest.mark.parametrize("mode", [0, 1])
def test_regressor_is_linear_in_the_back_bodys_parameters(model, mode):
    """f0 + Y beta reproduces M_X ddX_r + n_X of a model whose back body's m, m c_x, m c_y,
    I_zz are changed (a second model built with other inertia): Property 3."""
    rng = np.random.default_rng(10 + mode)
    tasks = WalkingTaskModel(model)
    tm, _ = _consistent(tasks, mode, rng)
    ddX = rng.normal(size=tm.size)
    f0, Y = tasks.regressor(tm, ddX)
    other = WalkingModel()
    pi0 = np.asarray(model.model.inertias[1].toDynamicParameters())
    pi1 = pi0.copy()
    pi1[0] += 7.0  # m
    pi1[1] += 0.4  # m c_x
    pi1[9] += 0.7  # I_zz
    other.model.inertias[1] = pin.Inertia.FromDynamicParameters(pi1)
    other.data = other.model.createData()
    t2 = WalkingTaskModel(other)
    tm2 = t2.evaluate(Q9, np.concatenate([model.back_rate(tm.q, tm.v), tm.v[3:]]), mode)
    beta1 = np.asarray(other.model.inertias[1].toDynamicParameters())[[0, 1, 2, 9]]
    expected = tm2.M @ ddX + tm2.rest
    assert np.abs(f0 + Y @ beta1 - expected).max() < 1e-9 * np.abs(expected).max()
    assert np.abs(Y @ (beta1 - tasks.beta_nominal)).max() > 1.0  # the change is felt (N)


def test_weighted_least_norm_against_the_kkt_of_the_qp():
    """x = W A^T (A W A^T)^-1 b equals the solution of [W^-1 A^T; A 0] [x; mu] = [0; b]."""
    rng = np.random.default_rng(3)
    A, b, w = rng.normal(size=(3, 4)), rng.normal(size=3), rng.uniform(0.5, 3.0, size=4)
    x = weighted_least_norm(A, b, w)
    K = np.block([[np.diag(1.0 / w), A.T], [A, np.zeros((3, 3))]])
    sol = np.linalg.solve(K, np.concatenate([np.zeros(4), b]))
    assert np.allclose(x, sol[:4], rtol=0, atol=1e-12)
    # any other solution of A x = b costs more
    null = np.linalg.svd(A)[2][-1]
    for eps in (1e-3, -0.1, 1.0):
        y = x + eps * null
        assert y @ (y / w) > x @ (x / w)


@pytest.mark.parametrize("friction_row", [True, False])
@pytest.mark.parametrize("share", [0.0, 0.35, 0.9])
def test_allocation_gives_the_force_and_the_share_the_plant_sees(model, share, friction_row):
    """With the allocated torques the KKT dynamics give the commanded task acceleration, and
    the plant's own ground forces carry the asked share of the normal load (and, with the
    friction row, of the tangential load)."""
    rng = np.random.default_rng(7)
    tasks = WalkingTaskModel(model)
    tm, held = _consistent(tasks, 0, rng)
    ddX = np.array([0.3, -0.5])
    force = tm.M @ ddX + tm.rest
    alloc = allocate_double_support(
        tm, force, ddX, share, "left", np.array([300.0] * 4), friction_row=friction_row
    )
    S = np.zeros((9, 4))
    for k, j in enumerate([4, 3, 7, 6]):
        S[j, k] = 1.0
    pd = phase_dynamics(
        model,
        tm.q,
        tm.v,
        S @ alloc.torques - model.damping * tm.v,
        0,
        Anchors.at(model, tm.q),
        held,
        baumgarte=0.0,
    )
    assert np.abs(_task_acceleration(model, tm, pd.a) - ddX).max() < 1e-9
    n_left, n_right = pd.weld_force["left"][1], pd.weld_force["right"][1]
    assert abs(n_left / (n_left + n_right) - share) < 1e-9
    assert abs(alloc.normal["left"] - n_left) < 1e-8 * abs(n_left + n_right)
    t_left, t_right = pd.weld_force["left"][0], pd.weld_force["right"][0]
    if friction_row:
        assert abs(t_left - share * (t_left + t_right)) < 1e-9 * abs(n_left + n_right)
    assert alloc.internal_force == pytest.approx(
        0.5 * (pd.weld_force["left"][0] - pd.weld_force["right"][0]), abs=1e-8
    )


def test_farc_moving_start_is_the_steady_state_of_a_ramp():
    """Started with a velocity v, the FARC law with zero force keeps x_m on x_e(0) + v t
    (d Delta/dt = Gamma1 z_1a = v) and x_m(0) = x_e(0)."""
    g = HighLevelGains(K1=(8e-3, 8e-3), Gamma1=(0.0, 0.0, 0.16, 0.16), delta_range=100.0)
    hl = ForceIntentController(g, np.array([1e4, 1e4]), 1e-3)
    x0, v = np.array([0.2, 1.1]), np.array([1.0, -0.1])
    assert np.allclose(hl.initialise(np.zeros(2), x0, v), x0, atol=1e-15)
    for k in range(1, 200):
        x_m = hl.step(np.zeros(2))
        assert np.allclose(x_m, x0 + v * (k - 1) * 1e-3, atol=1e-12)


def test_observer_set_rate_tracks_a_ramp_exactly():
    obs = DifferentialObserver(300.0, 2, 1e-3, hold="foh")
    x0, v = np.array([0.0, 1.0]), np.array([1.0, -0.1])
    obs.reset(x0 - v * 1e-3)
    obs.set_rate(v)
    for k in range(50):
        x, dx, ddx = obs.update(x0 + v * k * 1e-3)
        assert np.allclose(x, x0 + v * k * 1e-3, atol=1e-12)
        assert np.allclose(dx, v, atol=1e-9) and np.allclose(ddx, 0.0, atol=1e-8)


def test_gain_rule_places_each_loop_at_its_bandwidth():
    """Eq. (34) per phase and block: the high level's force loop, whose characteristic
    polynomial is s^2 + K K1 s + K Gamma1 (the closed form of docs/design.md §6), has its
    roots at omega_d1 with damping xi_d1 for each strap (roots found numerically); the middle
    level's z3 loop M dz3/dt = -K3 z3 has its pole at 2 xi_d2 omega_d2 on each block's bound
    mass, and the swing foot's block takes its own bandwidths; L1's pole
    (beta_e / beta_emin) K4 is 2 xi_d3 omega_d3."""
    b = PhaseBounds(48.0, 1.6, 46.0, 36, 24)
    inp = WalkingRuleInputs(
        bandwidth=(40.0, 120.0, 500.0), damping=(0.7, 1.414, 1.0), foot_bandwidth=(30.0, 90.0)
    )
    g = walking_gains(b, 1e4, 2e4, 0.1, inp)
    for K, K1, G1, w in (
        (1e4, g.K1_back, g.Gamma1_back, 40.0),
        (2e4, g.K1_foot, g.Gamma1_foot, 30.0),
    ):
        roots = np.roots([1.0, K * K1, K * G1])
        assert np.allclose(np.abs(roots), w, rtol=1e-12)
        assert np.allclose(-roots.real / np.abs(roots), 0.7, rtol=1e-12)
    for block, M, w in (
        ("single_back", 48.0, 120.0),
        ("single_foot", 1.6, 90.0),
        ("double_back", 46.0, 120.0),
    ):
        assert getattr(g, f"K3_{block}") / M == pytest.approx(2 * 1.414 * w, rel=1e-12)
        assert getattr(g, f"Kp_{block}") / M == pytest.approx(w**2, rel=1e-12)
    assert g.K2 == 120.0 and g.K2_foot == 90.0
    assert 10.0 * g.K4 == pytest.approx(2 * 1.0 * 500.0) and g.Gamma3 == pytest.approx(500.0**2)
    assert g.double_support_time == 0.1


def test_the_sets_are_registered():
    from sim.model.families import family_builder

    builder = family_builder("walking")
    assert set(WALKING_SETS) <= set(builder.controllers)
    assert WALKING_SETS == {
        "walk-farc-c1": ("farc", "c1"),
        "walk-farc-c2": ("farc", "c2"),
        "walk-fsmc-c3": ("fsmc", "c3"),
    }


def test_switching_is_bumpless_at_lift_off():
    """At each change of the phase estimate (here the first lift-off of walk, native plant,
    walk-farc-c2), the command differs from the one the controller would give without the
    switch by less than one ordinary step's L1 change (the median |u_k - u_k-1| of the run)."""
    from exodyn.walking.native import NativeStepper
    from sim.model.setup import build_setup

    setup = build_setup("walk", controller="walk-farc-c2")
    plant, ctrl = setup.plant, setup.make_controller()
    stepper = NativeStepper(plant, 1e-3, 5)
    x = plant.initial_state(0.0)
    ctrl.initialise(plant.measure(0.0, x), dt=1e-3)
    us, bumps = [], []
    for k in range(130):
        t = k * 1e-3
        m = plant.measure(t, x)
        before, mode0 = copy.deepcopy(ctrl), ctrl.mode
        u = ctrl.step(m)
        if ctrl.mode != mode0:
            before.phase.update = lambda f, _m=mode0: _m  # the same step without the switch
            bumps.append(np.abs(u - before.step(m)).max())
        us.append(u)
        x = stepper.period(t, x, u)
    ordinary = np.median(np.abs(np.diff(us, axis=0)).max(axis=1))
    assert bumps, "no phase change in the first 0.13 s"
    assert max(bumps) < ordinary
