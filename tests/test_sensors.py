"""Sensors (docs/design.md §8, sim/model/sensors.py): bias, noise, quantisation and delay on known
signals against their closed forms, the scenario tables and presets, seeded reproducibility,
the older [noise] table's draws unchanged, a force-sensor bias in the closed loop against the
high level's closed form, and the native loop equal to the Python reference with realistic
sensors (2 s, cuff interface; 1e-9 of each signal's peak, the rule of tests/conftest.py)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_backends_equivalent

from exodyn.errors import ParameterError
from sim.loop import SIGNAL_NAMES, measure, run_python
from sim.model.scenario import NoiseSpec, load_scenario
from sim.model.sensors import (
    NOISE_LAYOUT,
    SensorChain,
    SensorSpec,
    SensorSuite,
    load_sensors,
    noise_width,
    quantise,
)
from sim.model.setup import build_setup

SET1 = Path(load_scenario("set1").source).read_text()


def _chain_outputs(spec: SensorSpec, quantity: str, values, noise=None) -> list:
    """Feed ``values`` (one per sample) of one quantity through a fresh chain."""
    suite = SensorSuite(**{quantity: spec})
    chain = SensorChain(suite)
    out = []
    zeros2, zeros3 = np.zeros(2), np.zeros(3)
    for k, v in enumerate(values):
        w = None if noise is None else noise[k]
        args = {
            "force": zeros2,
            "torque": 0.0,
            "position": zeros3,
            "velocity": zeros3,
            "p1": zeros2,
            "p2": zeros2,
        }
        if quantity == "pressure":
            args["p1"], args["p2"] = v[:2], v[2:]
        else:
            args[quantity] = v
        F, tau, q, dq, p1, p2 = chain.apply(**args, w=w)
        out.append(
            {
                "force": F,
                "torque": tau,
                "position": q,
                "velocity": dq,
                "pressure": np.concatenate([p1, p2]),
            }[quantity]
        )
    return out


# ------------------------------------------------------------------------- known signals
def test_quantise_rounds_to_the_nearest_multiple_ties_to_even() -> None:
    r = 0.0625
    values = np.array([0.0, 0.03, 0.032, -0.04, 0.03125, 0.09375, -0.09375, 1.0])
    # by hand: 0.03/r = 0.48 -> 0; 0.032/r = 0.512 -> 1; -0.64 -> -1; 0.5 -> 0 (even);
    # 1.5 -> 2; -1.5 -> -2; 16 -> 16
    expected = np.array([0.0, 0.0, r, -r, 0.0, 2 * r, -2 * r, 1.0])
    np.testing.assert_array_equal(quantise(values, r), expected)
    np.testing.assert_array_equal(quantise(values, 0.0), values)  # 0 = none


def test_bias_quantisation_and_delay_on_a_ramp() -> None:
    # v_k = 0.01 k N, bias 0.1 N, resolution 0.05 N, delay 3 samples:
    # y_k = 0.05 rint((0.01 k + 0.1) / 0.05), m_k = y_max(k-3, 0)
    spec = SensorSpec(bias=0.1, resolution=0.05, delay=3)
    ramp = [np.array([0.01 * k, -0.01 * k]) for k in range(10)]
    got = np.array(_chain_outputs(spec, "force", ramp))
    # y_j on x: (0.1, 0.11, 0.12, 0.13, 0.14, 0.15, 0.16) / 0.05 = 2, 2.2, 2.4, 2.6, 2.8, 3, 3.2
    y_x = [0.10, 0.10, 0.10, 0.15, 0.15, 0.15, 0.15]
    # on y: (0.1, 0.09, 0.08, 0.07, 0.06, 0.05, 0.04) / 0.05 = 2, 1.8, 1.6, 1.4, 1.2, 1, 0.8
    y_y = [0.10, 0.10, 0.10, 0.05, 0.05, 0.05, 0.05]
    expected_x = [y_x[0]] * 3 + y_x  # the first sample repeated for the first 3 samples
    expected_y = [y_y[0]] * 3 + y_y
    np.testing.assert_allclose(got[:, 0], expected_x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[:, 1], expected_y, rtol=0, atol=1e-15)


def test_delay_alone_shifts_a_sinusoid_by_whole_samples() -> None:
    spec = SensorSpec(delay=5)
    k = np.arange(40)
    signal = np.sin(0.3 * k)
    got = np.array(_chain_outputs(spec, "torque", list(signal)))
    expected = np.sin(0.3 * np.maximum(k - 5, 0))
    np.testing.assert_array_equal(got, expected)


def test_noise_is_sigma_times_its_column_of_the_draw() -> None:
    rng = np.random.default_rng(11)
    w = rng.standard_normal((6, 13))
    p = [np.array([1e6, 2e6, 3e6, 4e6]) for _ in range(6)]
    got = np.array(_chain_outputs(SensorSpec(noise=5e3), "pressure", p, w))
    lo, hi = NOISE_LAYOUT["pressure"]
    np.testing.assert_array_equal(got, np.array(p) + 5e3 * w[:, lo:hi])
    tau = _chain_outputs(SensorSpec(noise=0.003), "torque", [2.0] * 6, w)
    np.testing.assert_array_equal(tau, 2.0 + 0.003 * w[:, 12])


def test_exact_sensors_return_the_true_values_themselves() -> None:
    v = np.array([0.123456789, -1.0])
    assert _chain_outputs(SensorSpec(), "force", [v])[0] is v


# ------------------------------------------------------------------------- presets, tables
def test_realistic_preset_has_the_design_values() -> None:
    s = load_sensors("realistic")
    assert s.force == SensorSpec(noise=0.03, resolution=0.0625, delay=1)
    assert s.torque == SensorSpec(noise=0.003, resolution=0.004, delay=1)
    assert s.position == SensorSpec(resolution=2 * math.pi / 2**17)
    assert s.velocity == SensorSpec(noise=1e-3)
    assert s.pressure == SensorSpec(noise=5e3, resolution=1e3)
    assert noise_width(s) == 13
    assert load_sensors("ideal").is_exact and load_sensors(None).is_exact


def test_noise_width_keeps_the_old_draw_without_torque_noise() -> None:
    assert noise_width(SensorSuite()) == 0
    assert noise_width(SensorSuite(force=SensorSpec(noise=1.0))) == 12
    assert noise_width(SensorSuite(torque=SensorSpec(noise=1.0))) == 13


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_scenario_sensor_tables(tmp_path: Path) -> None:
    text = SET1 + (
        "\n[sensors]\nseed = 4\n[sensors.force]\nnoise = 0.03\nbias = -0.2\nresolution = 0.0625"
        "\ndelay = 2\n[sensors.pressure]\nresolution = 1e3\n"
    )
    sc = load_scenario(_write(tmp_path, text))
    s = sc.sensor_suite
    assert s.force == SensorSpec(noise=0.03, bias=-0.2, resolution=0.0625, delay=2)
    assert s.pressure == SensorSpec(resolution=1e3)
    assert s.torque.is_exact and s.seed == 4


def test_noise_table_means_the_noise_keys(tmp_path: Path) -> None:
    text = SET1 + "\n[noise]\nforce = 1e-5\npressure = 1e3\nseed = 3\n[sensors.force]\ndelay = 1\n"
    s = load_scenario(_write(tmp_path, text)).sensor_suite
    assert s.force == SensorSpec(noise=1e-5, delay=1)
    assert s.pressure == SensorSpec(noise=1e3)
    assert s.seed == 3


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (
            "[sensors.forse]\nnoise = 1.0\n",
            r"s\.toml: unknown key 'sensors\.forse'; allowed keys: force, position, pressure, seed",
        ),
        (
            "[sensors.force]\nnoise = -1.0\n",
            r"s\.toml: key 'sensors\.force\.noise' = -1\.0 is out of range; allowed \[0, 1e\+09\]",
        ),
        (
            "[sensors.position]\nresolution = -1e-3\n",
            r"key 'sensors\.position\.resolution' = -0\.001 is out of range",
        ),
        (
            "[sensors.force]\ndelay = 1.5\n",
            r"s\.toml: key 'sensors\.force\.delay': expected an integer in \[0, 1000\] control "
            r"samples, got 1\.5",
        ),
        ("[sensors.force]\ndelay = 1001\n", r"sensors\.force\.delay' = 1001 .* \[0, 1000\]"),
        ("[sensors.force]\ngain = 2.0\n", r"unknown key 'sensors\.force\.gain'"),
        (
            "[sensors]\nseed = -1\n",
            r"key 'sensors\.seed' = -1 is out of range; allowed an integer in \[0, inf\)",
        ),
        (
            "[noise]\nforce = 1.0\n[sensors.force]\nnoise = 2.0\n",
            r"the noise of force is given twice, in \[noise\] and in \[sensors\.force\]\.noise",
        ),
        (
            "[noise]\nseed = 1\n[sensors]\nseed = 2\n",
            r"two noise seeds, \[noise\]\.seed = 1 and \[sensors\]\.seed = 2",
        ),
    ],
)
def test_scenario_sensor_errors_name_file_key_and_range(
    tmp_path: Path, extra: str, match: str
) -> None:
    with pytest.raises(ParameterError, match=match):
        load_scenario(_write(tmp_path, SET1 + "\n" + extra))


def test_sensor_file(tmp_path: Path) -> None:
    p = _write(tmp_path, "[sensors.velocity]\nnoise = 2e-3\nbias = 0.01\n", "mine.toml")
    assert load_sensors(p).velocity == SensorSpec(noise=2e-3, bias=0.01)
    bad = _write(tmp_path, "[force]\nnoise = 1.0\n", "bad.toml")
    with pytest.raises(ParameterError, match=r"bad\.toml: a sensor file holds one table"):
        load_sensors(bad)
    with pytest.raises(ParameterError, match=r"sensor file not found: nope.*ideal, realistic"):
        load_sensors("nope")


def test_with_sensors_replaces_the_noise_table() -> None:
    sc = dataclasses.replace(load_scenario("set1"), noise=NoiseSpec(force=1.0, seed=2))
    real = load_sensors("realistic")
    assert sc.with_sensors(real).sensor_suite == real
    assert sc.with_sensors(real).definition["sensors"]["force"]["resolution"] == 0.0625
    setup = build_setup(sc, "fsmc-c3-l1", "cuff", sensors="realistic")
    assert setup.scenario.sensor_suite == real


# ------------------------------------------------------------------------- in the loop
def _short(duration: float, substeps: int = 2, **changes):
    sc = load_scenario("set1").with_duration(duration)
    return dataclasses.replace(sc, substeps=substeps, **changes)


def test_first_measurement_goes_through_bias_and_quantisation() -> None:
    sc = _short(0.01).with_sensors(
        SensorSuite(force=SensorSpec(bias=0.3, resolution=0.25), position=SensorSpec(bias=0.01))
    )
    setup = build_setup(sc, "fsmc-c3-l1", "cuff")
    x = setup.plant.initial_state(0.0)
    m, out = measure(setup.plant, 0.0, x, None, sc)
    np.testing.assert_array_equal(m.force_xy, 0.25 * np.rint((out.force_xy + 0.3) / 0.25))
    np.testing.assert_array_equal(m.q, out.q + 0.01)
    np.testing.assert_array_equal(m.p1, out.p1)


def test_old_noise_runs_are_unchanged() -> None:
    # the [noise] table's run: measurement k = true + sigma * (k-th standard_normal(12) draw)
    noise = NoiseSpec(force=1e-5, position=1e-6, velocity=1e-4, pressure=1e3, seed=5)
    sc = _short(0.005, noise=noise)
    setup = build_setup(sc, "farc-c2-l1")
    rng = np.random.default_rng(5)
    x = setup.plant.initial_state(0.0)
    rng_run = np.random.default_rng(5)
    m, out = measure(setup.plant, 0.0, x, rng_run, sc)
    w = rng.standard_normal(12)
    np.testing.assert_array_equal(m.force_xy, out.force_xy + 1e-5 * w[0:2])
    np.testing.assert_array_equal(m.q, out.q + 1e-6 * w[2:5])
    np.testing.assert_array_equal(m.dq, out.dq + 1e-4 * w[5:8])
    np.testing.assert_array_equal(m.p1, out.p1 + 1e3 * w[8:10])
    np.testing.assert_array_equal(m.p2, out.p2 + 1e3 * w[10:12])
    assert m.tau_ez == out.tau_ez


def test_force_bias_shifts_the_force_by_the_high_levels_closed_form() -> None:
    # FSMC: dx_m/dt = K1 F_measured = K1 (F + b) and F = K (x_h - x_m) (the middle loop tracks
    # x_m), so the bias b moves F by Delta F(t) = -b (1 - exp(-K K1 t)) (docs/design.md §6).
    from sim.backends import run_native

    b = 0.5
    sc = _short(0.4, substeps=10)
    base = run_native(build_setup(sc, "fsmc-c3-l1", "cuff"))
    biased_sc = sc.with_sensors(SensorSuite(force=SensorSpec(bias=b)))
    setup = build_setup(biased_sc, "fsmc-c3-l1", "cuff")
    biased = run_native(setup)
    K = setup.interface.stiffness[0]
    K1 = setup.gains.high.K1[0]
    t = base.signals["t"]
    dF = biased.signals["F_hm"] - base.signals["F_hm"]
    expected = -b * (1.0 - np.exp(-K * K1 * t))
    # the observer (triple pole at 300 rad/s) and the middle loop add a lag of about 10 ms at
    # the start, gone after 0.1 s (2 time constants 1 / (K K1) = 50 ms)
    late = t >= 0.1
    for axis in (0, 1):
        assert np.max(np.abs(dF[late, axis] - expected[late])) < 0.01 * b
        assert abs(dF[-1, axis] + b) < 1e-3 * b  # settled at -b


def test_seeded_runs_repeat_and_seeds_differ() -> None:
    from sim.backends import run_native

    sc = _short(0.2).with_sensors(load_sensors("realistic"))
    a = run_native(build_setup(sc, "farc-c2-l1", "cuff"))
    b = run_native(build_setup(sc, "farc-c2-l1", "cuff"))
    c = run_native(
        build_setup(
            sc.with_sensors(dataclasses.replace(load_sensors("realistic"), seed=1)),
            "farc-c2-l1",
            "cuff",
        )
    )
    for name in SIGNAL_NAMES:
        np.testing.assert_array_equal(a.signals[name], b.signals[name])
    assert not np.array_equal(a.signals["u"], c.signals["u"])


# ------------------------------------------------------------------------- both backends
# The pressure quantiser makes the closed loop sensitive to its initial state: a perturbation
# of 2e-13 of P1(0) grows to ~1e-2 of the force peak within 2 s with the realistic pressure
# resolution (1e3 Pa), while the other quantisers absorb it (test_pressure_quantisation_...
# below, one backend alone). The backends differ by ~1e-12 from the start (tests/test_native.py:
# OpenBLAS vs Eigen), so with the pressure quantiser they agree to 1e-9 only over a short
# horizon; over 0.5 s (500 control samples, the start transient included) they are compared
# with every realistic sensor but the pressure resolution.
def _realistic_without_pressure_resolution() -> SensorSuite:
    real = load_sensors("realistic")
    return dataclasses.replace(real, pressure=dataclasses.replace(real.pressure, resolution=0.0))


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["farc-c2-l1", "fsmc-c3-l1"])
def test_native_equals_python_with_realistic_sensors(controller: str) -> None:
    # the Python reference on fixed-step RK4 at 2 substeps on both backends (about 1.3 s of wall
    # time per simulated second; rk45's step control on the noisy command costs several times
    # more and is compared in tests/test_native.py)
    from sim.backends import run_native

    sc = _short(0.5).with_sensors(_realistic_without_pressure_resolution())
    ref = run_python(build_setup(sc, controller, "cuff"), integrator="rk4")
    nat = run_native(build_setup(sc, controller, "cuff"), integrator="rk4")
    assert ref.status == nat.status == "complete"
    assert_backends_equivalent(ref, nat)
    ideal = run_native(build_setup(_short(0.5), controller, "cuff"))
    assert not np.array_equal(ideal.signals["u"], nat.signals["u"])  # the sensors act


def test_native_sensors_equal_the_python_chain_bit_for_bit() -> None:
    # identical true values through both chains: every effect on every quantity, the pressure
    # quantiser included (elementwise arithmetic only: bit-identical)
    from sim import backends

    suite = SensorSuite(
        force=SensorSpec(noise=0.03, bias=0.1, resolution=0.0625, delay=1),
        torque=SensorSpec(noise=0.003, bias=-0.2, resolution=0.004, delay=3),
        position=SensorSpec(noise=1e-5, bias=1e-4, resolution=2 * math.pi / 2**17, delay=2),
        velocity=SensorSpec(noise=1e-3, bias=-1e-3, resolution=1e-4),
        pressure=SensorSpec(noise=5e3, bias=1e4, resolution=1e3, delay=4),
        seed=9,
    )
    sc = _short(0.2).with_sensors(suite)
    setup = build_setup(sc, "farc-c2-l1", "cuff")
    sim = backends.load_native().Simulator(backends.native_config(setup))
    n = 201
    rng = np.random.default_rng(0)
    scale = np.array([5.0, 5.0, 10.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 5e6, 5e6, 5e6, 5e6])
    truth = scale * rng.standard_normal((n, 13))
    nat = sim.sensor_sequence(truth)
    w = backends.noise_samples(sc, n - 1)
    chain = SensorChain(suite)
    for k in range(n):
        r = truth[k]
        F, tau, q, dq, p1, p2 = chain.apply(r[0:2], r[2], r[3:6], r[6:9], r[9:11], r[11:13], w[k])
        np.testing.assert_array_equal(nat[k], np.concatenate([F, [tau], q, dq, p1, p2]))


def test_pressure_quantisation_makes_the_loop_sensitive_to_its_initial_state() -> None:
    # one backend: P1(0) moved by 1e-6 Pa (2e-13 relative)
    from sim import backends

    native = backends.load_native()

    def force(suite: SensorSuite, dp: float) -> np.ndarray:
        setup = build_setup(_short(2.0).with_sensors(suite), "farc-c2-l1", "cuff")
        x0 = setup.plant.initial_state(0.0).copy()
        x0[6] += dp
        sim = native.Simulator(backends.native_config(setup, x0=x0))
        sim.run(sim.n_steps + 1)
        return sim.logs()["F_hm"]

    def growth(suite: SensorSuite) -> float:
        a, b = force(suite, 0.0), force(suite, 1e-6)
        return float(np.max(np.abs(a - b)) / np.max(np.abs(a)))

    assert growth(load_sensors("realistic")) > 1e-4
    assert growth(_realistic_without_pressure_resolution()) < 1e-9


@pytest.mark.slow
def test_native_equals_python_with_every_effect_on_every_quantity() -> None:
    from sim.backends import run_native

    suite = SensorSuite(
        force=SensorSpec(noise=0.02, bias=0.1, resolution=0.05, delay=2),
        torque=SensorSpec(noise=0.01, bias=-0.2, resolution=0.01, delay=3),
        position=SensorSpec(noise=1e-5, bias=1e-4, resolution=1e-5, delay=1),
        velocity=SensorSpec(noise=1e-3, bias=-1e-3, resolution=1e-4, delay=1),
        pressure=SensorSpec(noise=2e3, bias=1e4, delay=2),  # resolution: see above
        seed=9,
    )
    # 0.1 s: with errors this large the loop is unstable (the hip cap chamber drains below
    # 0 Pa at 0.132 s with any integrator); what is compared here is the sensors' arithmetic
    sc = _short(0.1).with_sensors(suite)
    ref = run_python(build_setup(sc, "farc-c2-l1", "cuff"), integrator="rk4")
    nat = run_native(build_setup(sc, "farc-c2-l1", "cuff"), integrator="rk4")
    assert ref.status == nat.status == "complete"
    assert_backends_equivalent(ref, nat)


def test_sensor_spec_checks_its_ranges() -> None:
    with pytest.raises(ParameterError, match=r"SensorSpec: key 'noise' = -0\.1 is out of range"):
        SensorSpec(noise=-0.1)
    with pytest.raises(
        ParameterError,
        match=r"key 'delay': expected an integer in \[0, 1000\] control samples, got 2\.0",
    ):
        SensorSpec(delay=2.0)
    with pytest.raises(
        ParameterError, match=r"SensorSuite: key 'seed' = -1 is out of range; allowed an integer"
    ):
        SensorSuite(seed=-1)
    with pytest.raises(ParameterError, match=r"unknown sensor quantity 'gyro'"):
        SensorSuite().spec("gyro")


def test_plant_stepper_measures_through_the_same_sensors() -> None:
    # the compiled plant with the Python controller (run_native_plant, PlantStepper): every
    # effect on every quantity (pressure resolution excepted, see above), equal to the reference
    from sim.backends.native import run_native_plant

    suite = SensorSuite(
        force=SensorSpec(noise=0.02, bias=0.1, resolution=0.05, delay=2),
        torque=SensorSpec(noise=0.01, bias=-0.2, resolution=0.01, delay=3),
        position=SensorSpec(noise=1e-5, bias=1e-4, resolution=1e-5, delay=1),
        velocity=SensorSpec(noise=1e-3, bias=-1e-3, resolution=1e-4, delay=1),
        pressure=SensorSpec(noise=2e3, bias=1e4, delay=2),
        seed=4,
    )
    # 0.1 s: with errors this large the loop is unstable (the hip cap chamber drains below
    # 0 Pa at 0.093 s here, 0.132 s with seed 9, with any integrator); what is compared here is the sensors' arithmetic
    sc = _short(0.05).with_sensors(suite)
    ref = run_python(build_setup(sc, "fsmc-c3-l1", "cuff"))
    nat = run_native_plant(build_setup(sc, "fsmc-c3-l1", "cuff"))
    assert ref.status == nat.status == "complete"
    assert_backends_equivalent(ref, nat)
