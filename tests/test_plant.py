"""Tests of exodyn.plant: the assembled plant of Eq. (1), (7) and (12) (state order: module doc).

Oracles:

* the derivative assembled by hand from its parts (interface spring, cylinder force times the
  finite-difference moment arm, the chamber ODEs of docs/design.md §3, the constrained form of Eq. 7);
* a power balance of the passive plant (valves closed) over 1 s: the change of kinetic,
  gravitational, interface-spring and fluid-compression energy equals minus the damping
  dissipation plus the wearer's work, both integrated as extra states;
* a closed chamber's pressure against the isothermal law P0 - beta ln(V/V0);
* fixed-step RK4 at the default 5e-5 s (docs/design.md §6) against scipy's Radau at rtol 1e-10.

Run with ``pytest -s`` to see the measured figures.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from conftest import assert_backends_equivalent
from plant_helpers import (
    DAMPING,
    GROUPS,
    LEG_CASES,
    SET1_POSTURE,
    SET3_POSTURE,
    X_H0,
    chamber_volumes,
    ddt,
    displaced_start,
    energies,
    make_plant,
)
from scipy.integrate import solve_ivp

from exodyn.errors import NonFiniteError, ParameterError, ShapeError, SimulationError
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


# ============================================================================ assembly
def test_initial_state_is_static_equilibrium(leg, x_h0, hydraulics):
    """At rest at x_e = [x_h, x_ezd], zero force, P2 = Ps/2: every derivative vanishes."""
    for posture in (SET1_POSTURE, SET3_POSTURE):
        plant = make_plant(leg, hydraulics, "paper", posture, x_h0=x_h0)
        x0 = plant.initial_state()
        np.testing.assert_array_equal(x0[2:4], x_h0)
        np.testing.assert_array_equal(x0[8:10], hydraulics.supply_pressure / 2.0)
        d = plant.derivatives(0.0, x0, np.zeros(2))
        np.testing.assert_allclose(d[:6], 0.0, atol=1e-12)
        np.testing.assert_allclose(d[6:], 0.0, atol=1e-6)  # Pa/s, of pressures ~5e6 Pa


def test_derivatives_assemble_eq12_from_their_parts(leg, x_h0, hydraulics):
    """d(state)/dt against a hand assembly: F = K (x_h - x_e) + B_hm (dx_h - dx_e), torque
    F_L dl/dq with dl/dq by finite differences, the chamber ODEs of docs/design.md §3 and the
    constrained acceleration of Eq. (7)."""
    human = SinusoidTrajectory(
        offset=x_h0, amplitude=((0.01, 0.01),), omega=(math.pi / 2,), phase=(-math.pi / 2,)
    )
    plant = make_plant(leg, hydraulics, "cuff", SET3_POSTURE, human)
    K = np.array(plant.interface.stiffness)
    beta = hydraulics.bulk_modulus
    rng = np.random.default_rng(30)
    worst = 0.0
    for _ in range(20):
        t = rng.uniform(0.0, 4.0)
        xz, dxz, ddxz = SET3_POSTURE.evaluate(t)
        xh, dxh, _ = human.evaluate(t)
        state = plant.initial_state()
        state[0:2] = rng.normal(size=2)
        state[2:4] = xh + rng.uniform(-0.01, 0.01, 2)
        state[4:6] = rng.uniform(-0.2, 0.2, 2)
        state[6:10] = rng.uniform(1e6, 9e6, 4)
        u = rng.uniform(-10.0, 10.0, 2)
        d = plant.derivatives(t, state, u)

        x_e = np.array([state[2], state[3], xz[0]])
        dx_e = np.array([state[4], state[5], dxz[0]])
        q = leg.inverse_kinematics(x_e)
        dq = np.linalg.solve(leg.jacobian(q), dx_e)
        F = K * (xh - x_e[:2])  # preset cuff has B_hm = 0
        tau, dP = np.empty(2), np.empty(4)
        for i, cyl in enumerate(plant.cylinders):
            arm = ddt(cyl.length, q[i + 1], 1e-3)
            p1, p2 = state[6 + i], state[8 + i]
            tau[i] = (cyl.A1 * p1 - cyl.A2 * p2) * arm
            x_l = cyl.length(q[i + 1]) - cyl.l_retracted
            v1 = hydraulics.dead_volume + cyl.A1 * x_l
            v2 = hydraulics.dead_volume + cyl.A2 * (hydraulics.stroke - x_l)
            q1, q2 = orifice_flows(u[i], p1, p2, hydraulics)
            dP[i] = beta / v1 * (-cyl.A1 * arm * dq[i + 1] + q1)
            dP[2 + i] = beta / v2 * (cyl.A2 * arm * dq[i + 1] + q2)
        ddx_ea, _ = leg.constrained_acceleration(q, dq, tau, F, float(ddxz[0]))
        want = np.concatenate([F, state[4:6], ddx_ea, dP])
        worst = max(worst, float(np.max(np.abs(d - want) / np.maximum(np.abs(want), 1e-6))))
    print(f"\n[derivatives vs hand assembly] worst rel {worst:.1e}")
    assert worst < 1e-9


# ============================================================================ power balance
@pytest.mark.parametrize(
    ("case", "preset", "posture"),
    [
        # a stiff strap so that the spring term is not negligible; the wearer does no work
        ("constant posture, cuff", "cuff", SET1_POSTURE),
        # the wearer swings the back (Set 3) and does work; K = 1 N/m keeps the pressures
        # physical with the valves closed (with the cuff they would leave [0, Ps])
        ("moving posture (Set 3), paper", "paper", SET3_POSTURE),
    ],
)
def test_power_balance_of_the_passive_plant(leg, x_h0, hydraulics, case, preset, posture):
    """Valves closed (u = 0), human target fixed: over T = 0.5 s,
    Delta(T + V_g + 1/2 K |x_h - x_e|^2 + E_fluid) = -int dq^T B dq dt + int tau_ez dx_ez dt,
    to 1e-6 relative of the sum of the magnitudes of the terms."""
    plant = make_plant(leg, hydraulics, preset, posture, x_h0=x_h0)
    x0 = displaced_start(plant)
    u = np.zeros(2)

    def rhs(t, y):
        s = y[:STATE_SIZE]
        o = plant.outputs(t, s, u)
        return np.concatenate(
            [plant.derivatives(t, s, u), [o.dq @ DAMPING @ o.dq, o.tau_ez * o.dx_e[2]]]
        )

    atol = np.array([1e-12] * 2 + [1e-13] * 2 + [1e-12] * 2 + [1e-3] * 4 + [1e-13] * 2)
    T = 0.5
    sol = solve_ivp(rhs, (0.0, T), np.r_[x0, 0.0, 0.0], method="DOP853", rtol=1e-11, atol=atol)
    assert sol.status == 0
    for t, y in zip(sol.t, sol.y.T, strict=True):
        plant.check_state(t, y[:STATE_SIZE])  # physical all along (pistons, pressures)
    yT = sol.y[:, -1]
    ref = (x0[6:10], chamber_volumes(plant, 0.0, x0))
    dE = energies(plant, T, yT[:STATE_SIZE], ref) - energies(plant, 0.0, x0, ref)
    dissipated, wearer = yT[STATE_SIZE], yT[STATE_SIZE + 1]
    residual = dE.sum() - (-dissipated + wearer)
    scale = np.abs(dE).sum() + abs(dissipated) + abs(wearer)
    print(
        f"\n[power balance, {case}] dT {dE[0]:.4g}, dV_g {dE[1]:.4g}, dV_spring {dE[2]:.4g}, "
        f"dE_fluid {dE[3]:.4g}, dissipated {dissipated:.4g}, wearer {wearer:.4g} J; "
        f"residual/scale {abs(residual) / scale:.1e}"
    )
    assert abs(residual) <= 1e-6 * scale
    assert dissipated > 0.0
    assert np.all(np.abs(dE) > 1e-5 * scale)  # every energy term takes part
    if posture is SET1_POSTURE:
        assert wearer == 0.0
    else:
        assert abs(wearer) > 0.1 * scale

    # closed chambers: the state's pressures follow the isothermal law of the linear model
    vT = chamber_volumes(plant, T, yT[:STATE_SIZE])
    expected = x0[6:10] - hydraulics.bulk_modulus * np.log(vT / ref[1])
    np.testing.assert_allclose(yT[6:10], expected, rtol=1e-9)


# ============================================================================ RK4 vs Radau
def _rk4(f, x0: np.ndarray, dt: float, n: int) -> np.ndarray:
    ys = [x0.copy()]
    y = x0.copy()
    for k in range(n):
        t = k * dt
        k1 = f(t, y)
        k2 = f(t + dt / 2, y + dt / 2 * k1)
        k3 = f(t + dt / 2, y + dt / 2 * k2)
        k4 = f(t + dt, y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ys.append(y)
    return np.array(ys)


# Measured on this plant (passive, u = 0, start 2 mm off equilibrium, T = 0.1 s, checkpoints
# every 0.025 s): worst |RK4 - Radau| relative to the group's peak |value| / to its peak
# excursion from the start (stance leg),
#   Set 1: x1a 1.2e-12/1.2e-12, x_ea 3.1e-15/6.2e-11, dx_ea 1.1e-10/1.1e-10,
#          P1 3.3e-13/3.4e-11, P2 3.4e-13/6.3e-11
#   Set 3: x1a 5.3e-13/5.3e-13, x_ea 1.4e-15/9.6e-13, dx_ea 1.6e-12/1.6e-12,
#          P1 2.8e-13/1.6e-12, P2 2.7e-13/2.8e-12
# Asserted: 1e-9 relative to the peak excursion (9x the worst figure).
@pytest.mark.slow
@pytest.mark.parametrize(("case", "posture"), [("Set 1", SET1_POSTURE), ("Set 3", SET3_POSTURE)])
def test_rk4_agrees_with_radau(leg, x_h0, hydraulics, case, posture):
    plant = make_plant(leg, hydraulics, "paper", posture, x_h0=x_h0)
    x0 = displaced_start(plant)
    u = np.zeros(2)

    def f(t, y):
        return plant.derivatives(t, y, u)

    T, dt, n_checks = 0.1, 5e-5, 4
    steps = round(T / dt)
    y_rk4 = _rk4(f, x0, dt, steps)[:: steps // n_checks]
    # Radau restarted at each checkpoint so that its step end points (not its interpolant) are
    # compared; atol scaled per state to the sizes of their excursions
    atol = np.array([1e-15] * 2 + [1e-14] * 2 + [1e-13] * 2 + [1e-5] * 4)
    y = x0.copy()
    y_radau = [y]
    checks = np.linspace(0.0, T, n_checks + 1)
    for a, b in zip(checks[:-1], checks[1:], strict=True):
        sol = solve_ivp(f, (a, b), y, method="Radau", rtol=1e-10, atol=atol)
        assert sol.status == 0
        y = sol.y[:, -1]
        y_radau.append(y)
    y_radau = np.array(y_radau)
    figures = []
    worst_excursion = 0.0
    for name, sl in GROUPS.items():
        diff = np.abs(y_rk4[:, sl] - y_radau[:, sl]).max()
        peak = np.abs(y_radau[:, sl]).max()
        excursion = np.abs(y_radau[:, sl] - x0[sl]).max()
        figures.append(f"{name} {diff / peak:.1e}/{diff / excursion:.1e}")
        worst_excursion = max(worst_excursion, diff / excursion)
    print(f"\n[RK4 5e-5 s vs Radau, {case}, rel to peak/excursion] " + ", ".join(figures))
    assert worst_excursion < 1e-9


# ============================================================================ bad input
@pytest.fixture(scope="module")
def plant(default_leg, hydraulics) -> Plant:
    return make_plant(default_leg, hydraulics, "paper", SET1_POSTURE)


def test_derivatives_reject_bad_shapes_and_non_finite(plant):
    x0 = plant.initial_state()
    with pytest.raises(ShapeError, match=r"state must have shape \(10,\), got shape \(9,\)"):
        plant.derivatives(0.0, x0[:9], np.zeros(2))
    with pytest.raises(ShapeError, match=r"u must have shape \(2,\), got shape \(3,\)"):
        plant.derivatives(0.0, x0, np.zeros(3))
    with pytest.raises(
        NonFiniteError, match=r"u must be finite \(no NaN or inf\), got \[0\.0, nan\]"
    ):
        plant.derivatives(0.0, x0, np.array([0.0, np.nan]))
    bad = x0.copy()
    bad[7] = np.inf
    with pytest.raises(NonFiniteError, match=r"state must be finite"):
        plant.outputs(0.0, bad)


def test_check_state_pressure_above_supply(plant):
    x = plant.initial_state()
    x[7] = 12.0e6  # P1 of the hip, above Ps + 1 MPa
    with pytest.raises(
        SimulationError,
        match=r"t = 0\.250000 s: pressure P1_hip = 1\.2e\+07 Pa outside \[0, 1\.1e\+07\] Pa",
    ):
        plant.check_state(0.25, x)
    x[7] = 10.5e6  # above supply but within the default 1 MPa margin: accepted
    plant.check_state(0.25, x)
    with pytest.raises(SimulationError, match=r"P1_hip = 1\.05e\+07 Pa outside \[0, 1e\+07\] Pa"):
        plant.check_state(0.25, x, pressure_margin=0.0)


def test_check_state_piston_outside_stroke(plant, default_leg):
    leg = default_leg
    th3 = -1.759 + math.pi  # x_ez of Set 1 plus pi
    q = np.array([0.8, 2.1, th3 - 0.8 - 2.1])  # knee far past its retracted end
    knee = plant.cylinders[0]
    assert knee.piston_position(q[1]) < 0.0
    x = plant.initial_state()
    x[2:4] = leg.back_pose(q)[:2]
    with pytest.raises(
        SimulationError,
        match=r"t = 1\.500000 s: knee piston at x_L = -[0-9.e-]+ m is past its end stop \(stroke \[0, 0\.1\] m\)",
    ):
        plant.check_state(1.5, x)


def test_check_state_non_finite_and_unreachable(plant):
    x = plant.initial_state()
    x[3] = np.nan
    with pytest.raises(SimulationError, match=r"t = 0\.100000 s: non-finite state \['x_ey'\]"):
        plant.check_state(0.1, x)
    x[3] = 2.0  # back contact 2 m up: out of reach
    with pytest.raises(
        SimulationError, match=r"t = 0\.100000 s: back pose left the workspace: .*unreachable"
    ):
        plant.check_state(0.1, x)


@pytest.mark.parametrize("rod_pressure", [10.5e6, 20.0e6, 0.05e6, -1.0e6, math.nan])
def test_initial_state_rejects_rod_pressure_outside_tank_to_supply(plant, rod_pressure):
    value = "nan" if math.isnan(rod_pressure) else re.escape(f"{rod_pressure:.6g}")
    with pytest.raises(
        ParameterError,
        match=rf"rod_pressure = {value} Pa is out of range; allowed \[100000, 1e\+07\] Pa",
    ):
        plant.initial_state(rod_pressure=rod_pressure)


def test_plant_rejects_trajectories_of_the_wrong_dimension(default_leg, hydraulics):
    leg = default_leg
    itf = load_interface_params("paper")
    with pytest.raises(
        ParameterError, match=r"human trajectory must be 2-dimensional \(x, y\), got 1"
    ):
        Plant(leg, hydraulics, itf, SET1_POSTURE, SET1_POSTURE)
    with pytest.raises(ParameterError, match=r"posture trajectory must be 1-dimensional, got 2"):
        Plant(
            leg, hydraulics, itf, SinusoidTrajectory(offset=X_H0), SinusoidTrajectory(offset=X_H0)
        )


# ============================================================================ a leg of one's own
@pytest.mark.slow
def test_tall_leg_from_a_users_file_runs_alike_on_both_backends(tmp_path):
    """sim.simulate(..., leg=PATH) with a URDF of one's own (a copy of the tall leg outside the
    package) and its scenario, 1 s (2 RK4 substeps per period, as tests/test_native.py): the
    native loop builds its model from that file and equals the Python reference to 1e-9 of
    each signal's peak (the rule of tests/conftest.py). A native side that fell back to the default leg would differ by ~10 %
    (the two legs' inertias differ by that much, tests/test_leg.py)."""
    import dataclasses

    from exodyn.leg import leg_urdf_path
    from sim.api import simulate
    from sim.backends import native_available
    from sim.model.scenario import load_scenario, scenario_path

    if not native_available()[0]:
        pytest.skip(native_available()[1])
    own = tmp_path / "my_tall_leg.urdf"
    own.write_text(leg_urdf_path("tall_leg").read_text())
    path = scenario_path("tall_set1")
    sc = dataclasses.replace(load_scenario(path), substeps=2)
    runs = {b: simulate(sc, duration=1.0, backend=b, leg=own) for b in ("python", "native")}
    ref, nat = runs["python"], runs["native"]
    assert ref.meta["status"] == nat.meta["status"] == "complete"
    assert ref.parameters == nat.parameters
    assert ref.parameters["plant"]["urdf"] == str(own)
    assert_backends_equivalent(ref, nat)  # the rule of tests/conftest.py
    # the run used the tall leg: the back stayed at its own Set 1 (out of the default's box)
    assert np.all(ref.signals["x_e"][:, 1] > 1.2)
