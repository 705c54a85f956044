"""The realistic plant (docs/design.md §7) on the native backend against the Python reference
(``sim.loop.run_python``): the comparison rule of tests/test_native.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sim.backends import native_available

_OK, _REASON = native_available()
if not _OK:
    pytest.skip(_REASON, allow_module_level=True)

from native_helpers import (  # noqa: E402
    DERIVATIVE_TOL,
    SETS,
    TOL,
    assert_equivalent,
    both,
    differences,
    scenario,
)

from arc.controller_set import PAPER_CONTROLLERS  # noqa: E402
from exodyn.errors import SimulationError  # noqa: E402
from sim import backends  # noqa: E402
from sim.loop import SIGNAL_NAMES, run_python  # noqa: E402
from sim.model.scenario import load_scenario  # noqa: E402
from sim.model.setup import build_setup  # noqa: E402

_native = backends.load_native()


# ------------------------------------------------------------------------------ docs/design.md §7
# The realistic plant (spool, friction, leakage, air: the state has 14 entries, F_f and x_v are
# logged) on both backends at 2 substeps: the paper's three controller sets on Set 1 with
# both interface presets, and Sets 2-4 once each with the cuff, one controller set each (the
# ideal preset is the "paper" runs above), 0.5 s each (500 periods: the start transient, the
# spool and the friction's stick-slip as the motion starts), Set 1 with farc-c1-l1 and the
# ideal interface over 2 s (the differences do not grow with time). x_v is compared on the
# command's full scale, as u. Measured worst over every set x controller x interface (2 s
# each): 1.9e-10 (tau_ez, F_f).
REALISTIC_CASES = [
    *[("set1", c, i) for c in PAPER_CONTROLLERS for i in ("paper", "cuff")],
    *[(s, PAPER_CONTROLLERS[k % len(PAPER_CONTROLLERS)], "cuff") for k, s in enumerate(SETS[1:])],
]
LONG_REALISTIC = ("set1", "farc-c1-l1", "paper")


@pytest.mark.parametrize(("set_name", "controller", "interface"), REALISTIC_CASES)
def test_realistic_plant_closed_loop_matches_python(set_name, controller, interface):
    duration = 2.0 if (set_name, controller, interface) == LONG_REALISTIC else 0.5
    ref, nat = both(
        scenario(set_name, duration), controller, interface=interface, hydraulics="realistic"
    )
    assert ref.status == "complete"
    assert tuple(ref.signals) == (*SIGNAL_NAMES, "F_f", "x_v")
    n = round(duration / 1e-3) + 1
    assert nat.signals["x_v"].shape == nat.signals["F_f"].shape == (n, 2)
    assert_equivalent(ref, nat)
    spool = float(np.max(np.abs(ref.signals["x_v"] - nat.signals["x_v"])))
    assert spool <= 1e-8 * float(np.max(np.abs(ref.signals["x_v"])))
    hyd_ref, hyd_nat = ref.metrics().hydraulics, nat.metrics().hydraulics
    assert hyd_nat.low_pressure_time == hyd_ref.low_pressure_time
    assert hyd_nat.friction_force_max == pytest.approx(hyd_ref.friction_force_max, rel=1e-8)
    assert hyd_nat.spool_lag_max == pytest.approx(hyd_ref.spool_lag_max, rel=1e-7)


def test_ideal_cuff_closed_loop_matches_python():
    ref, nat = both(scenario("set1", 0.5), "farc-c1-l1", interface="cuff")
    assert tuple(ref.signals) == SIGNAL_NAMES  # no optional signal in the ideal plant
    assert_equivalent(ref, nat)


@pytest.mark.parametrize(
    "effects",
    [
        {"valve_bandwidth": 2 * np.pi * 600, "valve_damping": 0.7},
        {
            "coulomb_friction": 20.0,
            "static_friction": 30.0,
            "stribeck_velocity": 0.01,
            "friction_smoothing_velocity": 1e-3,
            "viscous_friction": 500.0,
        },
        {"internal_leakage": 2e-13},
        {"air_fraction": 1e-3},
        "realistic",
    ],
    ids=["spool", "friction", "leakage", "air", "realistic"],
)
def test_plant_derivatives_with_each_effect(effects):
    """Simulator.derivatives with the variable state length against Plant.derivatives at random
    states, low chamber pressures included (where entrained air acts), per block of two."""
    from exodyn.hydraulics import load_hydraulic_params

    hp = (
        load_hydraulic_params(effects)
        if isinstance(effects, str)
        else dataclasses.replace(load_hydraulic_params(), **effects)
    )
    setup = build_setup(load_scenario("set3"), "farc-c2-l1", "cuff", hydraulics=hp)
    sim = _native.Simulator(backends.native_config(setup))
    plant = setup.plant
    n = plant.state_size
    assert n == (14 if hp.has_spool else 10)
    x0 = plant.initial_state(0.0)
    assert sim.state().shape == (n,)
    rng = np.random.default_rng(n + len(str(effects)))
    worst = np.zeros(n // 2)
    for _ in range(200):
        x = x0.copy()
        x[0:2] = rng.normal(scale=1e-3, size=2)
        x[2:4] += rng.normal(scale=0.01, size=2)
        x[4:6] = rng.normal(scale=0.1, size=2)
        x[6:10] = 10.0 ** rng.uniform(2.0, 7.0, 4)  # 100 Pa to 10 MPa
        if n == 14:
            x[10:12] = rng.uniform(-10.0, 10.0, 2)
            x[12:14] = rng.normal(scale=1e4, size=2)
        u = rng.uniform(-10.0, 10.0, 2)
        t = float(rng.uniform(0.0, 10.0))
        ref = plant.derivatives(t, x, u)
        nat = sim.derivatives(t, x, u)
        assert nat.shape == (n,)
        for j in range(n // 2):
            blk = slice(2 * j, 2 * j + 2)
            scale = np.max(np.abs(ref[blk]))
            worst[j] = max(worst[j], np.max(np.abs(ref[blk] - nat[blk])) / scale)
        out, nat_out = plant.outputs(t, x, u), sim.outputs(t, x, u)
        np.testing.assert_allclose(
            nat_out["friction_force"], out.friction_force, rtol=1e-12, atol=0
        )
        np.testing.assert_array_equal(nat_out["valve_position"], out.valve_position)
    assert np.all(worst <= DERIVATIVE_TOL), worst
    with pytest.raises(ValueError, match=rf"state has {n - 1} entries, expected {n}"):
        sim.derivatives(0.0, x0[:-1], np.zeros(2))


def test_entrained_air_keeps_the_pressure_positive_on_both_backends(tmp_path):
    """FARC+C1+L1, cuff, Set 1 with a 2 cm, 1 Hz human motion, 0.5 s: the ideal plant's hip cap
    chamber falls below 0 Pa (both backends stop at the same time with the same message); with
    entrained air only, both complete with every pressure positive and equal to 1e-9."""
    from exodyn.hydraulics import load_hydraulic_params
    from sim.model.scenario import scenario_path

    src = scenario_path("set1").read_text()
    src = src.replace("amplitude = [[0.01, 0.01]]", "amplitude = [[0.02, 0.02]]")
    src = src.replace("omega = [1.5707963267948966]", f"omega = [{2 * np.pi!r}]")
    path = tmp_path / "fast.toml"
    path.write_text(src)
    # 0.5 s: the motion later straightens the knee (a pose out of reach) with or without air
    sc = load_scenario(str(path)).with_duration(0.5)
    with pytest.raises(SimulationError) as info:
        backends.run_native(build_setup(sc, "farc-c1-l1", "cuff"))
    with pytest.raises(SimulationError) as ref_info:
        run_python(build_setup(sc, "farc-c1-l1", "cuff"))
    e_py = ref_info.value
    assert "pressure P1_hip = -" in str(e_py) and str(info.value) == str(e_py)
    air = dataclasses.replace(load_hydraulic_params(), air_fraction=1e-3)
    # with air, 2 RK4 substeps per period (the equivalence runs' setting; the file's 20 cost the
    # Python reference 10x more and cross the same near-gas interval)
    ref, nat = both(
        dataclasses.replace(sc, substeps=2), "farc-c1-l1", interface="cuff", hydraulics=air
    )
    assert ref.status == nat.status == "complete"
    assert ref.signals["P1"].min() > 0.0 and nat.signals["P1"].min() > 0.0
    # While the hip cap chamber sits at a few kPa (0.25-0.3 s; oil and air nearly a gas) the C1
    # loop amplifies the rounding floor: one ulp in the Python reference's initial P1_hip grows
    # from 3e-15 to 2.6e-10 of the peak. Before that interval the backends meet the 1e-9 of
    # the packaged sets; over the whole run their u differ by what the floating-point platform
    # rounds differently (measured: 1.2e-9 of the peak on one machine, 1.4e-8 on another, from
    # the same code; 3.6e-9 at 2 substeps), so the whole run is held to 1e-7 and the first
    # 0.25 s to 1e-9.
    early = ref.signals["t"] < 0.25
    head = differences(
        {k: v[early] for k, v in ref.signals.items()}, {k: v[early] for k, v in nat.signals.items()}
    )
    print(f"before the near-gas interval: worst {max(head.values()):.2e}")
    assert max(head.values()) <= TOL, head
    assert_equivalent(ref, nat, tol=1e-7, own_scale=10.0)
    low = nat.metrics().hydraulics.low_pressure_time
    print(f"ideal stops at {e_py.result.time[-1]:.3f} s; with air low_pressure_time {low}")
    assert low["P1_hip"] > 0.1 and low["P1_knee"] == 0.0


def test_realistic_plant_in_the_plant_stepper_matches_python():
    """The compiled plant with the Python controller (run_native_plant, PlantStepper) on the
    realistic preset: 14 states, F_f and x_v logged, equal to the reference to 1e-9."""
    sc = scenario("set1", 0.1)
    ref = run_python(build_setup(sc, "farc-c2-l1", "cuff", hydraulics="realistic"))
    nat = backends.native.run_native_plant(
        build_setup(sc, "farc-c2-l1", "cuff", hydraulics="realistic")
    )
    assert tuple(nat.signals) == tuple(ref.signals) == (*SIGNAL_NAMES, "F_f", "x_v")
    np.testing.assert_array_equal(nat.signals["x_v"][0], nat.signals["u"][0])
    assert_equivalent(ref, nat)
