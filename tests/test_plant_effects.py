"""Tests of the plant's effects of docs/design.md §7 (valve spool, Stribeck friction, leakage,
entrained air) and of a scenario's [plant] table.

Oracles: a frozen copy of the ideal plant's derivative (the code before §7, operation by
operation) for the bit-for-bit check; the closed-form step response of an underdamped second
order system for the spool; the passive plant's power balance with the friction work
int F_f v dt, F_f from the Stribeck formula written out here; a 1 Hz, 2 cm human motion that
takes an ideal chamber below 0 Pa, against the same run with entrained air.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from plant_helpers import (
    DAMPING,
    LEG_CASES,
    SET1_POSTURE,
    SET3_POSTURE,
    chamber_volumes,
    displaced_start,
    energies,
    make_plant,
)
from scipy.integrate import solve_ivp

from exodyn.errors import ParameterError, ShapeError, SimulationError
from exodyn.hydraulics import load_hydraulic_params, orifice_flows
from exodyn.interface import load_interface_params
from exodyn.leg import StanceLeg, load_leg
from exodyn.plant import STATE_SIZE, Plant
from exodyn.trajectory import SinusoidTrajectory


@pytest.fixture(scope="module", params=list(LEG_CASES), ids=list(LEG_CASES))
def leg_case(request) -> tuple[StanceLeg, tuple[float, float]]:
    return load_leg(request.param), LEG_CASES[request.param]


@pytest.fixture(scope="module")
def leg(leg_case) -> StanceLeg:
    return leg_case[0]


@pytest.fixture(scope="module")
def x_h0(leg_case) -> tuple[float, float]:
    return leg_case[1]


@pytest.fixture(scope="module")
def default_leg() -> StanceLeg:
    return StanceLeg()


@pytest.fixture(scope="module")
def hydraulics():
    return load_hydraulic_params()


def _effects(hydraulics, **kw):
    from dataclasses import replace

    return replace(hydraulics, **kw)


def today_evaluate(plant: Plant, t: float, x: np.ndarray, u: np.ndarray):
    """The ideal plant's derivative as it was before docs/design.md §7 (public API only)."""
    leg = plant.leg
    xz, dxz, ddxz = plant.posture.evaluate(t)
    xh, dxh, _ = plant.human.evaluate(t)
    x_e = np.array([x[2], x[3], xz[0]])
    dx_e = np.array([x[4], x[5], dxz[0]])
    q = leg.inverse_kinematics(x_e)
    J = leg.jacobian(q)
    dq = np.linalg.solve(J, dx_e)
    K = np.asarray(plant.interface.stiffness, dtype=float)
    B = np.asarray(plant.interface.damping, dtype=float)
    F = K * (xh - x_e[:2]) + B * (dxh - dx_e[:2])
    dstate = np.empty(10)
    tau = np.empty(2)
    for i, cyl in enumerate(plant.cylinders):
        qi, dqi = q[i + 1], dq[i + 1]
        arm = cyl.moment_arm(qi)
        xl = cyl.length(qi) - cyl.l_retracted
        dxl = arm * dqi
        p1, p2 = x[6 + i], x[8 + i]
        v1, v2 = cyl.volumes(xl)
        q1, q2 = orifice_flows(float(u[i]), p1, p2, plant.hydraulics)
        be = plant.hydraulics.bulk_modulus
        dstate[6 + i] = be / v1 * (-cyl.A1 * dxl + q1)
        dstate[8 + i] = be / v2 * (cyl.A2 * dxl + q2)
        tau[i] = (cyl.A1 * p1 - cyl.A2 * p2) * arm
    ddx_ea, _ = leg.constrained_acceleration(q, dq, tau, F, float(ddxz[0]))
    dstate[0:2] = F
    dstate[2:4] = x[4:6]
    dstate[4:6] = ddx_ea
    return dstate


# shapes of the effects set while their magnitudes stay zero: still the ideal plant
ZERO_MAGNITUDES = {
    "valve_damping": 0.3,
    "stribeck_velocity": 0.02,
    "friction_smoothing_velocity": 2e-3,
}


@pytest.mark.parametrize("shapes", [{}, ZERO_MAGNITUDES], ids=["defaults", "shapes set"])
def test_every_effect_zero_is_bit_for_bit_the_ideal_plant(leg, x_h0, hydraulics, shapes):
    hp = _effects(hydraulics, **shapes)
    assert hp.is_ideal and not hp.has_spool and not hp.has_friction
    human = SinusoidTrajectory(
        offset=x_h0, amplitude=((0.01, 0.01),), omega=(math.pi / 2,), phase=(-math.pi / 2,)
    )
    plant = Plant(leg, hp, load_interface_params("cuff"), human, SET3_POSTURE)
    assert plant.state_size == STATE_SIZE
    rng = np.random.default_rng(71)
    for _ in range(30):
        t = rng.uniform(0.0, 4.0)
        state = plant.initial_state()
        state[0:2] = rng.normal(size=2)
        state[2:4] = human.evaluate(t)[0] + rng.uniform(-0.01, 0.01, 2)
        state[4:6] = rng.uniform(-0.2, 0.2, 2)
        state[6:10] = rng.uniform(-1e5, 1.1e7, 4)  # both signs of every pressure drop
        u = rng.uniform(-10.0, 10.0, 2)
        np.testing.assert_array_equal(
            plant.derivatives(t, state, u), today_evaluate(plant, t, state, u)
        )
        out = plant.outputs(t, state, u)
        np.testing.assert_array_equal(out.friction_force, 0.0)
        np.testing.assert_array_equal(out.valve_position, u)


def test_every_effect_zero_gives_todays_closed_loop_run():
    """A 0.05 s closed-loop run (Python reference, Set 3, cuff, FARC+C2+L1) with the §7 shapes
    set and every magnitude zero equals, signal for signal and bit for bit, the run whose plant
    evaluates the frozen pre-§7 derivative."""
    from sim.loop import SIGNAL_NAMES, run_python
    from sim.model.setup import build_setup

    hp = _effects(load_hydraulic_params(), **ZERO_MAGNITUDES)
    new = build_setup("set3", "farc-c2-l1", "cuff", hydraulics=hp).scenario.with_duration(0.05)
    a = run_python(build_setup(new, "farc-c2-l1", "cuff", hydraulics=hp))
    old = build_setup(new, "farc-c2-l1", "cuff")
    frozen = old.plant
    calls = []

    def frozen_evaluate(t, x, u):
        calls.append(t)
        return today_evaluate(frozen, t, x, u), Plant._evaluate(frozen, t, x, u)[1]

    frozen._evaluate = frozen_evaluate  # type: ignore[method-assign]
    b = run_python(old)
    assert tuple(a.signals) == tuple(b.signals) == SIGNAL_NAMES  # no F_f, no x_v
    for name in SIGNAL_NAMES:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    # the second run did go through the frozen derivative: at least the 4 RK4 stages of each
    # of its 50 periods (the comparison is not of a run with itself)
    assert len(calls) >= 4 * 50, len(calls)
    assert a.metrics().x.l2 > 0.0


def spool_step_oracle(t: np.ndarray, step: float, w: float, zeta: float):
    """x_v and dx_v/dt of d²x/dt² = w² (step - x) - 2 zeta w dx/dt from rest at 0, zeta < 1."""
    wd = w * math.sqrt(1.0 - zeta**2)
    decay = np.exp(-zeta * w * t)
    x = step * (1.0 - decay * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))
    dx = step * w / math.sqrt(1.0 - zeta**2) * decay * np.sin(wd * t)
    return x, dx


@pytest.mark.parametrize("zeta", [0.7, 0.25])
def test_spool_step_response_is_the_second_order_closed_form(leg, x_h0, hydraulics, zeta):
    """The plant's spool states under a held step command (RK4 of the plant, h = 1e-5 s) against
    the underdamped closed form; the first 10 entries keep their layout and the orifice law
    sees x_v: at t = 0 (x_v = 0) the pressures do not move although u = 0.05 V."""
    w = 2 * math.pi * 600
    hp = _effects(hydraulics, valve_bandwidth=w, valve_damping=zeta)
    plant = make_plant(leg, hp, "paper", SET1_POSTURE, x_h0=x_h0)
    assert plant.state_size == 14
    assert plant.state_names[10:] == ("x_v_knee", "x_v_hip", "dx_v_knee", "dx_v_hip")
    x = plant.initial_state()
    np.testing.assert_array_equal(x[10:], 0.0)
    ideal = make_plant(leg, hydraulics, "paper", SET1_POSTURE, x_h0=x_h0).initial_state()
    np.testing.assert_array_equal(x[:10], ideal)
    u = np.array([0.05, -0.03])
    d0 = plant.derivatives(0.0, x, u)
    np.testing.assert_allclose(d0[6:10], 0.0, atol=1e-6)  # valve still closed: x_v = 0
    np.testing.assert_array_equal(d0[12:], w * w * u)  # full acceleration at the start
    h, n = 1e-5, 500
    xs = [x]
    for k in range(n):
        x = plant.rk4_step(k * h, x, u, h)
        xs.append(x)
    xs = np.array(xs)
    t = np.arange(n + 1) * h
    worst = 0.0
    for i in range(2):
        xv, dxv = spool_step_oracle(t, u[i], w, zeta)
        worst = max(worst, np.abs(xs[:, 10 + i] - xv).max() / abs(u[i]))
        worst = max(worst, np.abs(xs[:, 12 + i] - dxv).max() / (abs(u[i]) * w))
    overshoot = xs[:, 10].max() / u[0] - 1.0
    print(f"\n[spool step, zeta {zeta}] worst rel {worst:.1e}, overshoot {overshoot:.4f}")
    # measured 1.2e-8 (zeta 0.7), 2.6e-8 (0.25): RK4's truncation at omega_v h = 0.038
    assert worst < 1e-7
    assert overshoot == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-4)
    assert np.abs(xs[-1, 6:10] - xs[0, 6:10]).max() > 1e3  # the valve opened: pressures moved


def test_spool_states_checked_and_started_at_the_first_command():
    """check_state names the spool entries; a closed-loop run starts the spool at rest at the
    first command (x_v(0) = u(0)); ``x_v`` is logged, with the lag metric of sim/metrics."""
    from sim.loop import run_python
    from sim.model.setup import build_setup

    hp = _effects(load_hydraulic_params(), valve_bandwidth=2 * math.pi * 600, valve_damping=0.7)
    setup = build_setup("set1", "farc-c2-l1", "cuff", hydraulics=hp)
    plant = setup.plant
    x = plant.initial_state(valve_command=np.array([0.5, -0.25]))
    np.testing.assert_array_equal(x[10:], [0.5, -0.25, 0.0, 0.0])
    x[13] = np.nan
    with pytest.raises(SimulationError, match=r"t = 0\.200000 s: non-finite state \['dx_v_hip'\]"):
        plant.check_state(0.2, x)
    with pytest.raises(ShapeError, match=r"state must have shape \(14,\), got shape \(10,\)"):
        plant.derivatives(0.0, x[:10], np.zeros(2))
    r = run_python(
        build_setup(setup.scenario.with_duration(0.03), "farc-c2-l1", "cuff", hydraulics=hp)
    )
    assert r["x_v"].shape == r["u"].shape == (31, 2) and "F_f" not in r.signals
    np.testing.assert_array_equal(r["x_v"][0], r["u"][0])
    lag = np.abs(r["u"] - r["x_v"]).max(axis=0)
    assert np.all(lag > 0.0)
    hm = r.metrics().hydraulics
    assert hm.spool_lag_max == {"knee": lag[0], "hip": lag[1]}
    assert hm.friction_force_max is None


def friction_oracle(v: float, hp) -> float:
    s = math.tanh(v / hp.friction_smoothing_velocity)
    level = hp.coulomb_friction + (hp.static_friction - hp.coulomb_friction) * math.exp(
        -((v / hp.stribeck_velocity) ** 2)
    )
    return level * s + hp.viscous_friction * v


@pytest.mark.slow
def test_friction_work_in_the_passive_power_balance(leg, x_h0, hydraulics):
    """Valves closed, friction on (realistic values, no other effect): over 0.25 s,
    Delta(T + V_g + 1/2 K |x_h - x_e|^2 + E_fluid) = -int dq^T B dq dt - int sum F_f v dt,
    v = dl/dq dq/dt the piston velocity, F_f the Stribeck formula (oracle), to 1e-6 of the
    terms; the friction takes a real share of the energy."""
    real = load_hydraulic_params("realistic")
    hp = _effects(
        hydraulics,
        **{
            k: getattr(real, k)
            for k in ("coulomb_friction", "static_friction", "stribeck_velocity")
        },
        friction_smoothing_velocity=real.friction_smoothing_velocity,
        viscous_friction=real.viscous_friction,
    )
    assert hp.has_friction and not hp.has_spool
    plant = make_plant(leg, hp, "cuff", SET1_POSTURE, x_h0=x_h0)
    x0 = displaced_start(plant)
    u = np.zeros(2)

    def rhs(t, y):
        s = y[:STATE_SIZE]
        o = plant.outputs(t, s, u)
        v = [plant.cylinders[i].moment_arm(o.q[i + 1]) * o.dq[i + 1] for i in range(2)]
        work = sum(friction_oracle(v[i], hp) * v[i] for i in range(2))
        np.testing.assert_allclose(
            o.friction_force, [friction_oracle(vi, hp) for vi in v], rtol=1e-13, atol=1e-13
        )
        return np.concatenate([plant.derivatives(t, s, u), [o.dq @ DAMPING @ o.dq, work]])

    atol = np.array([1e-12] * 2 + [1e-13] * 2 + [1e-12] * 2 + [1e-3] * 4 + [1e-13] * 2)
    T = 0.25
    sol = solve_ivp(rhs, (0.0, T), np.r_[x0, 0.0, 0.0], method="Radau", rtol=1e-11, atol=atol)
    assert sol.status == 0
    yT = sol.y[:, -1]
    ref = (x0[6:10], chamber_volumes(plant, 0.0, x0))
    dE = energies(plant, T, yT[:STATE_SIZE], ref) - energies(plant, 0.0, x0, ref)
    damped, friction = yT[STATE_SIZE], yT[STATE_SIZE + 1]
    residual = dE.sum() + damped + friction
    scale = np.abs(dE).sum() + abs(damped) + abs(friction)
    print(
        f"\n[power balance with friction] dE {dE.sum():.4g}, damping {damped:.4g}, "
        f"friction {friction:.4g} J; residual/scale {abs(residual) / scale:.1e}"
    )
    assert abs(residual) <= 1e-6 * scale
    assert friction > 0.05 * scale  # friction dissipates a real share
    # the same balance without the friction term fails by far: the test sees the friction
    assert abs(dE.sum() + damped) > 1e3 * abs(residual)


@pytest.fixture(scope="module")
def fast_motion(tmp_path_factory):
    """Set 1 with a fast human motion: 2 cm at 1 Hz (omega = 2 pi)."""
    from sim.model.scenario import scenario_path

    src = scenario_path("set1").read_text()
    src = re.sub(r"amplitude = .*", "amplitude = [[0.02, 0.02]]", src)
    src = re.sub(r"omega = .*", f"omega = [{2 * math.pi!r}]", src)
    path = tmp_path_factory.mktemp("fast") / "fast.toml"
    path.write_text(src)
    return str(path)


@pytest.mark.slow
def test_entrained_air_keeps_the_pressure_positive(fast_motion):
    """FARC+C1+L1, cuff, 1 Hz 2 cm motion (Python reference, 0.3 s): the ideal plant's hip cap
    chamber reaches 0 Pa at about 0.22 s (the run stops: a pressure below 0 is not physical);
    with entrained air (air_fraction 1e-3, nothing else) beta(P) -> 0 as P -> 0 and the same run
    completes with every pressure positive, spending time below the tank pressure."""
    import sim

    with pytest.raises(
        SimulationError, match=r"pressure P1_hip = -[0-9.e+]+ Pa outside \[0, "
    ) as info:
        sim.simulate(fast_motion, "farc-c1-l1", "cuff", duration=0.3, backend="python")
    ideal = info.value.result
    assert ideal.status == "diverged" and 0.15 < ideal.time[-1] < 0.3
    hp = _effects(load_hydraulic_params(), air_fraction=1e-3)
    r = sim.simulate(
        fast_motion, "farc-c1-l1", "cuff", duration=0.3, backend="python", hydraulics=hp
    )
    assert r.status == "complete"
    assert r["P1"].min() > 0.0 and r["P2"].min() > 0.0
    print(
        f"\n[air] ideal stops at t = {ideal.time[-1]:.3f} s; with air min P1_hip = {r['P1'][:, 1].min():.4g} Pa"
    )
    assert r["P1"][:, 1].min() < 1e4  # it does go where the ideal plant failed
    low = r.metrics().hydraulics.low_pressure_time
    assert low["P1_hip"] > 0.05 and low["P1_knee"] == 0.0


def _scenario_with_plant(tmp_path, lines: str) -> str:
    from sim.model.scenario import scenario_path

    path = tmp_path / "mine.toml"
    path.write_text(scenario_path("set1").read_text() + "\n[plant]\n" + lines + "\n")
    return str(path)


def test_scenario_plant_table_overrides_hydraulics_of_the_true_plant_only(tmp_path):
    """[plant] changes any hydraulic scalar of the true plant (a valve 30 % slower, a flow gain
    20 % off, entrained air); the controllers' nominal model stays the ideal plant's."""
    from sim.model.setup import build_setup

    path = _scenario_with_plant(
        tmp_path, "valve_bandwidth = 2639.0\nflow_gain = 1.6e-9\nair_fraction = 1e-3"
    )
    setup = build_setup(path, "farc-c2-l1", "cuff", hydraulics="realistic")
    hp = setup.plant.hydraulics
    assert (hp.valve_bandwidth, hp.flow_gain, hp.air_fraction) == (2639.0, 1.6e-9, 1e-3)
    assert hp.coulomb_friction == 20.0  # the rest of the realistic preset
    assert setup.nominal_hydraulics == load_hydraulic_params("ideal")
    assert setup.plant.state_size == 14
    bad = _scenario_with_plant(tmp_path, "valve_bandwidth = -5.0")
    with pytest.raises(
        ParameterError,
        match=re.escape(bad)
        + r": key 'plant\.valve_bandwidth' = -5\.0 is out of range; allowed \[0, 1e\+06\] rad/s",
    ):
        build_setup(bad)
    unknown = _scenario_with_plant(tmp_path, "valve_bandwith = 100.0")
    with pytest.raises(
        ParameterError,
        match=r"unknown key 'plant\.valve_bandwith'; allowed keys: .*valve_bandwidth",
    ):
        build_setup(unknown)
    # consistent with the hydraulics it is applied to: F_c above the ideal plant's F_s = 0
    clash = _scenario_with_plant(tmp_path, "coulomb_friction = 40.0")
    with pytest.raises(
        ParameterError,
        match=re.escape(clash)
        + r": \[plant\]: static_friction = 0\.0 N must be >= coulomb_friction = 40\.0 N",
    ):
        build_setup(clash)
    with pytest.raises(ParameterError, match=r"static_friction = 30\.0 N must be >= coulomb"):
        build_setup(clash, hydraulics="realistic")  # 40 N is above the realistic F_s too
