"""Tests of exodyn.hydraulics: orifice law, cylinder geometry and chamber dynamics (Eq. 1, 12-13).

Oracles, none of which calls the function it checks:

* the orifice law re-stated as port physics (docs/design.md §3): the valve connects each chamber
  to a port (u > 0: chamber 1 to supply, chamber 2 to tank; u < 0 the other way round) and the
  flow into the chamber is kq |u| s(p_port - p_chamber), s the signed root;
* the cylinder length from the mount points as vectors, the moment arm by finite differences;
* a chamber-mass invariant of the pressure ODE integrated by scipy: with the linear
  compressibility law dP/dt = beta/V (Q - dV/dt),
  d/dt [V exp((P - P0)/beta)] = Q exp((P - P0)/beta), so Delta[V exp((P - P0)/beta)] must equal
  the integral of Q exp((P - P0)/beta) (fluid mass with rho proportional to exp(P/beta));
* the controller's force model dF_L/dt = beta (Q_L - q_v dl/dt) against the two chamber ODEs.

Run with ``pytest -s`` to see the measured worst errors.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exodyn.errors import ParameterError
from exodyn.hydraulics import (
    Cylinder,
    HydraulicParams,
    load_hydraulic_params,
    orifice_flows,
    signed_root,
)

# docs/design.md §3
PS, PR = 10.0e6, 0.1e6
BETA = 7.0e8
KQ = 2.0e-9
DP0 = 1.0e5  # laminar zone |dp| < 0.1 MPa
STROKE, V_DEAD = 0.10, 2.0e-6
A1, A2 = math.pi * 0.020**2 / 4.0, math.pi * (0.020**2 - 0.010**2) / 4.0


def s_oracle(dp: float) -> float:
    """Signed root with a linear zone: sign(dp) sqrt|dp| outside, dp / sqrt(dp0) inside."""
    if abs(dp) >= DP0:
        return math.copysign(math.sqrt(abs(dp)), dp)
    return dp / math.sqrt(DP0)


def flows_oracle(u: float, p1: float, p2: float) -> tuple[float, float]:
    """Flow into each chamber from the port the valve connects it to."""
    port1, port2 = (PS, PR) if u > 0 else (PR, PS)
    return KQ * abs(u) * s_oracle(port1 - p1), KQ * abs(u) * s_oracle(port2 - p2)


def volumes_oracle(x: float) -> tuple[float, float]:
    return V_DEAD + A1 * x, V_DEAD + A2 * (STROKE - x)


def ddt(f, x: float, h: float) -> float:
    return (f(x - 2 * h) - 8 * f(x - h) + 8 * f(x + h) - f(x + 2 * h)) / (12 * h)


@pytest.fixture(scope="module")
def params() -> HydraulicParams:
    return load_hydraulic_params()


@pytest.fixture(scope="module", params=["knee", "hip"])
def cylinder(request, params) -> Cylinder:
    return Cylinder(getattr(params, request.param), params, request.param)


def test_packaged_parameters_are_design_section_3(params):
    assert (params.supply_pressure, params.tank_pressure) == (PS, PR)
    assert (params.bulk_modulus, params.flow_gain, params.laminar_pressure_drop) == (BETA, KQ, DP0)
    assert params.cap_area == pytest.approx(3.1416e-4, abs=5e-9)
    assert params.rod_side_area == pytest.approx(2.3562e-4, abs=5e-9)


# ============================================================================ orifices
def test_orifice_flow_directions_and_values(params):
    """u > 0 fills chamber 1 from supply and drains chamber 2 to tank; u < 0 the opposite."""
    rng = np.random.default_rng(20)
    worst = 0.0
    for _ in range(500):
        p1, p2 = rng.uniform(PR + DP0, PS - DP0, 2)
        u = rng.uniform(0.01, 10.0)
        q1, q2 = orifice_flows(u, p1, p2, params)
        assert q1 > 0.0 and q2 < 0.0
        r1, r2 = orifice_flows(-u, p1, p2, params)
        assert r1 < 0.0 and r2 > 0.0
        for got, want in zip(
            (q1, q2, r1, r2), (*flows_oracle(u, p1, p2), *flows_oracle(-u, p1, p2)), strict=True
        ):
            worst = max(worst, abs(got - want) / abs(want))
    print(f"\n[orifice vs port law] worst rel {worst:.1e}")
    assert worst < 1e-14


@pytest.mark.parametrize(
    ("u", "p1", "p2", "reversed_chamber"),
    [
        (2.0, PS + 1.0e6, 5.0e6, 0),  # chamber 1 above supply: flows back to supply
        (2.0, 5.0e6, PR - 0.5e6, 1),  # chamber 2 below tank: sucks from tank
        (-2.0, PR - 0.5e6, 5.0e6, 0),  # chamber 1 below tank: sucks from tank
        (-2.0, 5.0e6, PS + 1.0e6, 1),  # chamber 2 above supply: flows back to supply
    ],
)
def test_reversed_pressure_drop_reverses_the_flow(params, u, p1, p2, reversed_chamber):
    q = orifice_flows(u, p1, p2, params)
    normal_sign = [math.copysign(1.0, u), -math.copysign(1.0, u)]
    normal_sign[reversed_chamber] *= -1.0
    assert np.sign(q).tolist() == normal_sign
    np.testing.assert_allclose(q, flows_oracle(u, p1, p2), rtol=1e-14)


def test_signed_root_against_oracle_and_odd(params):
    rng = np.random.default_rng(21)
    dp = np.concatenate([rng.uniform(-2e7, 2e7, 300), rng.uniform(-DP0, DP0, 300)])
    got = signed_root(dp, DP0)
    want = np.array([s_oracle(v) for v in dp])
    np.testing.assert_allclose(got, want, rtol=1e-15)
    np.testing.assert_array_equal(signed_root(-dp, DP0), -got)
    assert signed_root(0.0, DP0) == 0.0
    assert isinstance(signed_root(3.0e5, DP0), float)


@pytest.mark.parametrize("edge", [DP0, -DP0])
def test_signed_root_is_continuous_at_the_laminar_edges(edge):
    """Left and right limits at |dp| = dp0 agree to 1e-12 relative."""
    left = signed_root(edge * (1.0 - 1e-13), DP0)  # inside the linear zone
    right = signed_root(edge * (1.0 + 1e-13), DP0)  # on the square root
    at = signed_root(edge, DP0)
    assert abs(left - right) <= 1e-12 * abs(at)
    assert at == pytest.approx(math.copysign(math.sqrt(DP0), edge), rel=1e-15)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_orifice_flows_continuous_at_the_laminar_edges(params, sign):
    """Chamber pressure crossing dp = dp0 from the metering port: flows continuous (1e-12 rel)."""
    u = 3.0 * sign
    port1, port2 = (PS, PR) if sign > 0 else (PR, PS)
    for k in (0, 1):
        base = [5.0e6, 5.0e6]
        lo, hi = list(base), list(base)
        port = (port1, port2)[k]
        # |port - p| = dp0 (1 -/+ 1e-13)
        lo[k] = port - math.copysign(DP0 * (1.0 - 1e-13), port - 5.0e6)
        hi[k] = port - math.copysign(DP0 * (1.0 + 1e-13), port - 5.0e6)
        a = orifice_flows(u, *lo, params)[k]
        b = orifice_flows(u, *hi, params)[k]
        assert abs(a - b) <= 1e-12 * abs(KQ * u * math.sqrt(DP0))


def test_orifice_flows_continuous_at_zero_command(params):
    """Both chambers' flows go to zero from either side of u = 0 (the port switch is harmless)."""
    p1, p2 = 3.0e6, 7.0e6
    assert orifice_flows(0.0, p1, p2, params) == (0.0, 0.0)
    bound_per_volt = KQ * math.sqrt(PS)
    for eps in (1e-6, 1e-9, 1e-12):
        for u in (eps, -eps):
            q1, q2 = orifice_flows(u, p1, p2, params)
            assert abs(q1) <= bound_per_volt * eps and abs(q2) <= bound_per_volt * eps
            assert (q1, q2) == pytest.approx(flows_oracle(u, p1, p2), rel=1e-14)


# ============================================================================ geometry
def test_length_from_mount_points_and_mid_stroke(cylinder):
    """l = |p_a - p_b| with p_a = a [1, 0], p_b = b [cos(q + phi0), sin(q + phi0)]; x_L(q_mid) is
    mid-stroke (docs/design.md §3: knee 0.78 rad, hip -0.43 rad)."""
    m = cylinder.mount
    for q in np.linspace(-2.5, 2.5, 41):
        pa = np.array([m.a, 0.0])
        pb = m.b * np.array([math.cos(q + m.phi0), math.sin(q + m.phi0)])
        assert cylinder.length(q) == pytest.approx(float(np.linalg.norm(pa - pb)), rel=1e-14)
    assert m.q_mid == {"knee": 0.78, "hip": -0.43}[cylinder.name]
    assert cylinder.piston_position(m.q_mid) == pytest.approx(STROKE / 2.0, abs=1e-15)
    assert cylinder.in_stroke(m.q_mid)


def test_moment_arm_is_the_derivative_of_length(cylinder):
    worst = 0.0
    for q in np.linspace(-1.5, 2.0, 36):
        fd = ddt(cylinder.length, q, 1e-3)
        worst = max(worst, abs(cylinder.moment_arm(q) - fd))
    print(f"\n[{cylinder.name} moment arm vs d l/dq] worst {worst:.1e} m/rad")
    assert worst < 1e-11


def test_volumes_force_and_torque(cylinder):
    """V1, V2 (docs/design.md §3), F_L = A1 P1 - A2 P2, and tau = F_L dl/dq by virtual work:
    the cylinder's power F_L dl/dt equals tau dq/dt, with dl/dt from finite differences."""
    for x in (0.0, 0.03, STROKE):
        assert cylinder.volumes(x) == pytest.approx(volumes_oracle(x), rel=1e-14)
    rng = np.random.default_rng(22)
    for _ in range(50):
        p1, p2 = rng.uniform(PR, PS, 2)
        F = cylinder.force(p1, p2)
        assert F == pytest.approx(A1 * p1 - A2 * p2, rel=1e-13, abs=1e-9)
        q, dq = rng.uniform(-1.0, 1.5), rng.uniform(-2.0, 2.0)
        dl_dt = ddt(lambda t, q=q, dq=dq: cylinder.length(q + t * dq), 0.0, 1e-3)
        tau = F * cylinder.moment_arm(q)
        assert tau * dq == pytest.approx(F * dl_dt, rel=1e-9, abs=1e-9)


# ============================================================================ chamber dynamics
def test_chamber_mass_balance_over_a_driven_run(cylinder):
    """Integrate one cylinder's pressure ODE (the code's pressure_rates) with a prescribed piston
    motion and valve command, and check the fluid-mass invariant of the linear compressibility
    law against the integral of the oracle's flows (both signs of u, both chambers)."""
    x_l = lambda t: 0.05 + 0.001 * math.sin(2 * math.pi * t)  # noqa: E731
    dx_l = lambda t: 0.002 * math.pi * math.cos(2 * math.pi * t)  # noqa: E731
    u_of = lambda t: 0.8 * math.cos(2 * math.pi * t) + 0.3 * math.sin(6 * math.pi * t)  # noqa: E731
    p0 = np.array([5.0e6, 5.0e6])

    def rhs(t, y):
        p1, p2 = y[0], y[1]
        u = u_of(t)
        dp1, dp2 = cylinder.pressure_rates(x_l(t), dx_l(t), p1, p2, u)
        q1, q2 = flows_oracle(u, p1, p2)
        w1, w2 = math.exp((p1 - p0[0]) / BETA), math.exp((p2 - p0[1]) / BETA)
        return [dp1, dp2, q1 * w1, q2 * w2, q1, q2]

    T = 1.0
    atol = [1e-6, 1e-6, 1e-22, 1e-22, 1e-22, 1e-22]
    sol = solve_ivp(rhs, (0.0, T), [*p0, 0, 0, 0, 0], method="DOP853", rtol=1e-12, atol=atol)
    assert sol.status == 0
    pT, mass_flow, vol_flow = sol.y[:2, -1], sol.y[2:4, -1], sol.y[4:6, -1]
    v0, vT = np.array(volumes_oracle(x_l(0.0))), np.array(volumes_oracle(x_l(T)))
    invariant = vT * np.exp((pT - p0) / BETA) - v0
    rel = np.abs(invariant - mass_flow) / np.abs(mass_flow)
    p = sol.y[:2]
    print(
        f"\n[{cylinder.name} chamber mass] rel {rel.max():.1e}; Delta[V e^(P/beta)] = {invariant}, "
        f"P in [{p.min():.3g}, {p.max():.3g}] Pa"
    )
    assert np.all(np.abs(mass_flow) > 1e-9)  # the run pumps a real amount of fluid
    assert np.all(p > PR) and np.all(p < PS)  # in the physical range throughout
    assert rel.max() < 1e-9
    # simpler: fluid volume change vs integrated flow, within compressibility:
    # int Q dt - Delta V = int V/beta dP, bounded by V_max TV(P) / beta
    total_variation = np.abs(np.diff(p, axis=1)).sum(axis=1)
    v_max = V_DEAD + np.array([A1, A2]) * STROKE
    assert np.all(np.abs(vol_flow - (vT - v0)) <= v_max * total_variation / BETA)


def test_closed_valve_chamber_follows_the_isothermal_law(cylinder):
    """u = 0: each chamber is closed, so P(V) = P0 - beta ln(V/V0) exactly."""
    x_l = lambda t: 0.05 + 1e-4 * math.sin(3 * t)  # noqa: E731
    dx_l = lambda t: 3e-4 * math.cos(3 * t)  # noqa: E731
    p0 = [4.0e6, 6.0e6]
    sol = solve_ivp(
        lambda t, y: cylinder.pressure_rates(x_l(t), dx_l(t), y[0], y[1], 0.0),
        (0.0, 0.7),
        p0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-6,
    )
    v0, vT = np.array(volumes_oracle(x_l(0.0))), np.array(volumes_oracle(x_l(0.7)))
    assert np.all(sol.y > PR) and np.all(sol.y < PS)
    np.testing.assert_allclose(sol.y[:, -1], np.array(p0) - BETA * np.log(vT / v0), rtol=1e-10)


# ============================================================================ controller model
def _random_operating_points(rng, n):
    for _ in range(n):
        x = rng.uniform(0.0, STROKE)
        dx = rng.uniform(-0.2, 0.2)
        p1, p2 = rng.uniform(0.0, 1.1 * PS, 2)
        u = rng.uniform(-10.0, 10.0)
        yield x, dx, p1, p2, u


def test_force_rate_model_equals_chamber_odes(cylinder):
    """Eq. (12): dF_L/dt = beta (Q_L - q_v dl/dt) equals A1 dP1/dt - A2 dP2/dt; q_v from the
    oracle volumes."""
    rng = np.random.default_rng(23)
    worst = 0.0
    for x, dx, p1, p2, u in _random_operating_points(rng, 500):
        dp1, dp2 = cylinder.pressure_rates(x, dx, p1, p2, u)
        v1, v2 = volumes_oracle(x)
        qv = cylinder.velocity_coefficient(x)
        assert qv == pytest.approx(A1**2 / v1 + A2**2 / v2, rel=1e-14)
        ql = cylinder.load_flow(x, p1, p2, u)
        lhs = A1 * dp1 - A2 * dp2
        rhs = BETA * (ql - qv * dx)
        scale = BETA * (abs(ql) + abs(qv * dx))
        worst = max(worst, abs(lhs - rhs) / scale)
    print(f"\n[{cylinder.name} dF_L/dt model] worst rel {worst:.1e}")
    assert worst < 1e-12


def test_load_flow_is_gain_times_command(cylinder):
    """Q_L = g(sign u) u (Eq. 13/26), Q_L = A1/V1 Q1 - A2/V2 Q2 with the oracle's flows."""
    rng = np.random.default_rng(24)
    worst = 0.0
    for x, _, p1, p2, u in _random_operating_points(rng, 500):
        ql = cylinder.load_flow(x, p1, p2, u)
        q1, q2 = flows_oracle(u, p1, p2)
        v1, v2 = volumes_oracle(x)
        want = A1 / v1 * q1 - A2 / v2 * q2
        gain = cylinder.load_flow_gain(x, p1, p2, math.copysign(1.0, u))
        worst = max(worst, abs(ql - want) / abs(want), abs(gain * u - ql) / abs(ql))
    print(f"\n[{cylinder.name} load flow] worst rel {worst:.1e}")
    assert worst < 1e-12


# ============================================================================ parameters
def test_inconsistent_hydraulic_parameters_are_rejected():
    with pytest.raises(
        ParameterError, match=r"rod_diameter = 0\.03 m must be smaller than bore_diameter = 0\.02 m"
    ):
        HydraulicParams(rod_diameter=0.03)
    with pytest.raises(
        ParameterError,
        match=r"tank_pressure = 12000000\.0 Pa must be below supply_pressure = 10000000\.0 Pa",
    ):
        HydraulicParams(tank_pressure=12.0e6)
    with pytest.raises(
        ParameterError, match=r"key 'bulk_modulus' = -1 is out of range; allowed \(0, 1e\+11\] Pa"
    ):
        HydraulicParams(bulk_modulus=-1)


# ============================================================================ docs/design.md §7
# Oracles: the realistic values of docs/design.md §7; Armstrong-Helouvry's Stribeck curve
# evaluated from its pieces; the mixture bulk modulus of oil with entrained air re-derived as a
# compliance sum; the fluid mass V rho(P) with d rho/dP = rho / beta(P), rho by quadrature; the
# steady pressures of a locked piston between two orifices and the leakage, solved by brentq.
REALISTIC = {
    "valve_bandwidth": 2 * math.pi * 600,
    "valve_damping": 0.7,
    "coulomb_friction": 20.0,
    "static_friction": 30.0,
    "stribeck_velocity": 0.01,
    "friction_smoothing_velocity": 1e-3,
    "viscous_friction": 500.0,
    "internal_leakage": 2e-13,
    "air_fraction": 1e-3,
}


def test_presets_ideal_and_realistic(params, tmp_path):
    """``ideal`` is the default with every effect off; ``realistic`` is the §7 table with the
    ideal plant's cylinders and valve; a file path loads the same."""
    ideal = load_hydraulic_params("ideal")
    assert ideal == params and ideal.is_ideal and not ideal.has_spool
    real = load_hydraulic_params("realistic")
    for key, value in REALISTIC.items():
        assert getattr(real, key) == pytest.approx(value, rel=1e-15), key
    assert not real.is_ideal and real.has_spool and real.has_friction
    assert real.ideal() == ideal  # only the §7 effects differ
    from exodyn.hydraulics import HYDRAULIC_PRESETS

    path = tmp_path / "mine.toml"
    src = (Path(exodyn_params_dir()) / HYDRAULIC_PRESETS["realistic"]).read_text()
    path.write_text(src.replace("air_fraction = 1.0e-3", "air_fraction = 2.0e-3"))
    mine = load_hydraulic_params(path)
    assert mine.air_fraction == 2e-3 and mine.valve_bandwidth == real.valve_bandwidth
    assert load_hydraulic_params(str(path)) == mine
    with pytest.raises(ParameterError, match=r"parameter file not found: .*nor a hydraulic preset"):
        load_hydraulic_params("realistik")


def exodyn_params_dir() -> str:
    import exodyn.hydraulics as h

    return str(Path(h.__file__).parent / "params")


@pytest.mark.parametrize(
    ("line", "message"),
    [
        (
            "valve_bandwidth = -1.0",
            r"key 'hydraulics\.valve_bandwidth' = -1\.0 is out of range; allowed \[0, 1e\+06\] rad/s",
        ),
        (
            "air_fraction = 0.9",
            r"key 'hydraulics\.air_fraction' = 0\.9 is out of range; allowed \[0, 0\.5\]",
        ),
        (
            "internal_leakage = -2e-13",
            r"key 'hydraulics\.internal_leakage' = -2e-13 is out of range",
        ),
        (
            "valve_damping = 11.0",
            r"key 'hydraulics\.valve_damping' = 11\.0 is out of range; allowed \[0, 10\]",
        ),
        (
            "coulomb_friction = 40.0",
            r"static_friction = 30\.0 N must be >= coulomb_friction = 40\.0 N",
        ),
        (
            "stribeck_velocity = 0.0",
            r"stribeck_velocity = 0\.0 m/s must be > 0 when static_friction = 30\.0 N > coulomb_friction = 20\.0 N",
        ),
        (
            "friction_smoothing_velocity = 0.0",
            r"friction_smoothing_velocity = 0\.0 m/s must be > 0",
        ),
        ("viscous_friction = true", r"key 'hydraulics\.viscous_friction': expected a number"),
    ],
)
def test_effect_parameters_are_validated_with_file_and_key(tmp_path, line, message):
    src = (Path(exodyn_params_dir()) / "hydraulics_realistic.toml").read_text()
    key = line.split(" = ")[0]
    lines = [line if ln.startswith(key + " ") else ln for ln in src.splitlines()]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines))
    with pytest.raises(ParameterError, match=re.escape(str(path)) + r": .*" + message):
        load_hydraulic_params(path)


def stribeck_oracle(v: float) -> float:
    """F_f(v) of §7 from the realistic values, assembled from its three pieces."""
    p = REALISTIC
    coulomb = p["coulomb_friction"] * math.tanh(v / p["friction_smoothing_velocity"])
    excess = p["static_friction"] - p["coulomb_friction"]
    stribeck = excess * math.exp(-((v / p["stribeck_velocity"]) ** 2))
    stribeck *= math.tanh(v / p["friction_smoothing_velocity"])
    return coulomb + stribeck + p["viscous_friction"] * v


def test_friction_force_is_the_stribeck_curve():
    """Odd in v; zero at rest; near F_s just past the smoothing zone (breakaway); F_c + b_v v
    far beyond v_s; the formula everywhere; zero when friction is off."""
    from exodyn.hydraulics import friction_force

    real = load_hydraulic_params("realistic")
    vs = np.r_[np.linspace(-0.2, 0.2, 401), np.geomspace(1e-6, 1.0, 60)]
    worst = max(
        abs(friction_force(v, real) - stribeck_oracle(v)) / max(abs(stribeck_oracle(v)), 1e-9)
        for v in vs
    )
    assert worst < 1e-14
    for v in vs:
        assert friction_force(-v, real) == -friction_force(v, real)
    assert friction_force(0.0, real) == 0.0
    assert friction_force(5e-3, real) == pytest.approx(
        (20 + 10 * math.exp(-0.25)) * math.tanh(5.0) + 2.5, rel=1e-14
    )
    assert friction_force(0.1, real) == pytest.approx(20.0 + 50.0, rel=1e-12)  # exp(-100) ~ 0
    # the breakaway peak sits between v_t and v_s and approaches F_s + b_v v
    peak = max(friction_force(v, real) for v in np.linspace(1e-4, 0.01, 2000))
    assert 29.0 < peak < 30.0 + 500.0 * 0.01
    assert friction_force(0.05, load_hydraulic_params()) == 0.0


def beta_oracle(p: float, eps: float) -> float:
    """Oil with entrained air as a compliance sum (per unit liquid volume at P): liquid
    1/beta_e, free air of volume fraction a(P) = eps (p0/P)^(1/n) with polytropic compliance
    a/(n P), less the air's share of the liquid term; beta(P) = 1 / (1/beta_e + a/(n P) - a/beta_e)."""
    if p <= 0.0:
        return 0.0
    a = eps * (1.0e5 / p) ** (1 / 1.4)
    return 1.0 / (1.0 / BETA + a / (1.4 * p) - a / BETA)


def test_effective_bulk_modulus_against_its_formula():
    from exodyn.hydraulics import effective_bulk_modulus

    real = load_hydraulic_params("realistic")
    ps = np.r_[-1e5, 0.0, np.geomspace(1.0, 2e7, 200)]
    for p in ps:
        assert effective_bulk_modulus(p, real) == pytest.approx(beta_oracle(p, 1e-3), rel=1e-12)
    # the air's effect: beta at the tank pressure is a sixth of beta_e, at 5 MPa 0.6 % below it
    assert effective_bulk_modulus(1e5, real) == pytest.approx(
        BETA / (1 + 1e-3 * (5000 - 1)), rel=1e-14
    )
    assert 0.99 < effective_bulk_modulus(5e6, real) / BETA < 0.995
    b = [effective_bulk_modulus(p, real) for p in np.geomspace(1.0, 2e7, 200)]
    assert np.all(np.diff(b) > 0.0)  # stiffer as the air is compressed; beta -> 0 as P -> 0
    assert effective_bulk_modulus(1.0, real) < 1.0  # as soft as a gas: ~ n P / (eps (p0/P)^(1/n))
    ideal = load_hydraulic_params()
    assert effective_bulk_modulus(-5.0, ideal) == BETA  # no air: beta_e, whatever P


def _effects(**kw) -> HydraulicParams:
    from dataclasses import replace

    return replace(load_hydraulic_params(), **kw)


def test_chamber_mass_with_entrained_air_and_leakage(cylinder):
    """d(rho V)/dt = rho Q with d rho/dP = rho / beta(P): integrate the code's pressure ODE with
    air and leakage and a prescribed piston motion and command, and check
    Delta[V rho(P)] = int rho(P) (Q_valve -/+ Q_li) dt per chamber, rho(P) = exp(int_p0^P
    dp/beta(p)) by quadrature. The run takes P1 down to the low-pressure range where the air
    counts."""
    from scipy.integrate import quad

    hp = _effects(air_fraction=1e-3, internal_leakage=2e-13)
    cyl = Cylinder(getattr(hp, cylinder.name), hp, cylinder.name)
    x_l = lambda t: 0.05 + 0.004 * math.sin(2 * math.pi * t)  # noqa: E731
    dx_l = lambda t: 0.008 * math.pi * math.cos(2 * math.pi * t)  # noqa: E731
    u_of = lambda t: -1.0 + 0.5 * math.sin(6 * math.pi * t)  # noqa: E731
    p_start = np.array([1.0e6, 5.0e6])

    def log_rho(p: float) -> float:
        return quad(lambda s: 1.0 / beta_oracle(s, 1e-3), 1.0e6, p, epsabs=0, epsrel=1e-13)[0]

    def rhs(t, y):
        p1, p2 = y[0], y[1]
        u = u_of(t)
        dp1, dp2 = cyl.pressure_rates(x_l(t), dx_l(t), p1, p2, u)
        q1, q2 = flows_oracle(u, p1, p2)
        ql = 2e-13 * (p1 - p2)
        r1, r2 = math.exp(log_rho(p1)), math.exp(log_rho(p2))
        return [dp1, dp2, r1 * (q1 - ql), r2 * (q2 + ql)]

    sol = solve_ivp(
        rhs,
        (0.0, 0.5),
        [*p_start, 0, 0],
        method="DOP853",
        rtol=1e-13,
        atol=[1e-6, 1e-6, 1e-24, 1e-24],
    )
    assert sol.status == 0
    pT = sol.y[:2, -1]
    v0, vT = np.array(volumes_oracle(x_l(0.0))), np.array(volumes_oracle(x_l(0.5)))
    mass = vT * np.exp([log_rho(pT[0]), log_rho(pT[1])]) - v0 * np.exp(
        [log_rho(p_start[0]), log_rho(p_start[1])]
    )
    rel = np.abs(mass - sol.y[2:, -1]) / np.abs(sol.y[2:, -1])
    print(
        f"\n[{cyl.name} chamber mass with air] rel {rel.max():.1e}; P1 in "
        f"[{sol.y[0].min():.3g}, {sol.y[0].max():.3g}] Pa"
    )
    assert sol.y[0].min() < 3e5  # low pressures, where beta(P) << beta_e
    assert rel.max() < 1e-9
    # the same oracle with beta_e (no air) is off by far more: the test sees the air
    lin = vT * np.exp((pT - 1e6) / BETA) - v0 * np.exp((p_start - 1e6) / BETA)
    assert np.max(np.abs(lin - sol.y[2:, -1]) / np.abs(sol.y[2:, -1])) > 100 * rel.max()


def test_locked_piston_leakage_reaches_the_steady_flow(cylinder):
    """Piston locked, valve open at u > 0: supply -> cap chamber -> leakage across the piston ->
    rod chamber -> tank. At steady state the valve flow equals C_li (P1 - P2) in both chambers;
    with the orifices' square roots, P1 + P2 = Ps + Pr and kq u sqrt(Ps - P1) = C_li (2 P1 -
    Ps - Pr) (brentq). Without leakage both chambers go to the port pressures."""
    from scipy.optimize import brentq

    c_li, u = 2e-13, 0.5
    hp = _effects(internal_leakage=c_li)
    cyl = Cylinder(getattr(hp, cylinder.name), hp, cylinder.name)
    x = 0.03
    sol = solve_ivp(
        lambda t, y: cyl.pressure_rates(x, 0.0, y[0], y[1], u),
        (0.0, 3.0),
        [5e6, 5e6],
        method="Radau",
        rtol=1e-12,
        atol=1e-6,
    )
    p1, p2 = sol.y[:, -1]
    p1_star = brentq(
        lambda p: KQ * u * math.sqrt(PS - p) - c_li * (2 * p - PS - PR), PR, PS, xtol=1e-9
    )
    p2_star = PS + PR - p1_star
    q1, q2 = flows_oracle(u, p1, p2)
    print(f"\n[{cyl.name} locked piston] P1 {p1:.9g} (oracle {p1_star:.9g}), P2 {p2:.9g} Pa")
    assert p1 == pytest.approx(p1_star, rel=1e-9) and p2 == pytest.approx(p2_star, rel=1e-9)
    assert q1 == pytest.approx(c_li * (p1 - p2), rel=1e-7)
    assert -q2 == pytest.approx(c_li * (p1 - p2), rel=1e-7)
    assert cyl.leakage_flow(p1, p2) == c_li * (p1 - p2)
    dp1, dp2 = cyl.pressure_rates(x, 0.0, p1_star, p2_star, u)
    assert abs(dp1) < 1e-6 * PS and abs(dp2) < 1e-6 * PS  # the oracle's point is steady
    assert 3e6 < p1_star - p2_star < 9e6  # a real leak, not a closed piston
