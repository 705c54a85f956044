"""The sensors of docs/design.md §8 on the walking measurement (sim/model/sensors.py
WalkingSensorChain, docs/walking.md "Sensors") and the stance leg's sensors unchanged:

* each walking quantity's bias, quantisation and delay on a ramp against the closed form
  y_k = r rint((v_k + b) / r), m_k = y_max(k - d, 0); the back's pose and rates pass exactly;
  the noise of each channel is sigma times its column of the sample's 30-wide draw;
* the stance leg: ``foot_force`` changes neither its draw (width 12 / 13, the same columns)
  nor its runs (a stance run with the realistic preset equals, bit for bit, the same run with
  the preset's foot force sensor removed, on both backends), and its record of exact foot
  sensors has no foot_force entry;
* scenarios: ``[sensors.foot_force]`` in a walking file, ``--sensors`` (build_setup) on a
  walking scenario, the refusals (a key that is not a sensor's, the cylinder_mass family);
* the two backends' paths: a controller object on the Python plant and on the compiled plant
  sees the same measurement noise (the independent draws of the seeded generator) to 1e-12
  of each channel's scale; walk-pd by name with non-exact sensors on the native backend runs
  in Python on the compiled plant and equals the Python backend's run (1e-9 of each signal's
  peak, tests/conftest.py's rule).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from conftest import EQUIVALENCE_TOL, LOOP_OPERANDS, signal_differences

from exodyn.errors import ParameterError
from exodyn.native_config import native_available
from exodyn.walking.plant import WalkingMeasurement
from sim.api import run
from sim.model.scenario import load_scenario
from sim.model.sensors import (
    NOISE_LAYOUT,
    WALKING_NOISE_LAYOUT,
    WALKING_NOISE_WIDTH,
    SensorSpec,
    SensorSuite,
    WalkingSensorChain,
    load_sensors,
    noise_width,
)
from sim.model.setup import as_scenario, build_setup

ok, reason = native_available()
native = pytest.mark.skipif(not ok, reason=reason)
# the packaged walk over 0.5 s (its gait is checked over the duration when the file loads)
WALK = Path(load_scenario("walk").source).read_text().replace("duration = 10.0", "duration = 0.5")


def _measurement(k: int) -> WalkingMeasurement:
    """A synthetic measurement of sample k: every channel a distinct ramp in k."""
    c = float(k)
    return WalkingMeasurement(
        t=1e-3 * k,
        q=0.01 * c + np.arange(9) * 0.1,
        v=-0.02 * c + np.arange(9),
        p1=1e5 * c + np.arange(4) * 1e6,
        p2=2e5 * c + np.arange(4) * 1e6,
        force_back=np.array([0.3 * c, -0.7 * c]),
        force_foot={"left": np.array([0.1 * c, 1.0]), "right": np.array([-0.2 * c, 2.0])},
        foot_force=np.array([3.1 * c, 400.0 - 3.1 * c]),
        tau_wearer=np.array([0.05 * c, -0.01 * c]),
    )


def _channels(m: WalkingMeasurement) -> dict[str, np.ndarray]:
    """The channels of each quantity, in WALKING_NOISE_LAYOUT's order."""
    return {
        "force": np.concatenate([m.force_back, m.force_foot["left"], m.force_foot["right"]]),
        "position": m.q[3:9],
        "velocity": m.v[3:9],
        "pressure": np.concatenate([m.p1, m.p2]),
        "torque": m.tau_wearer,
        "foot_force": m.foot_force,
    }


# ------------------------------------------------------------------------- the chain
SPECS = {
    "force": SensorSpec(bias=0.2, resolution=0.0625, delay=1),
    "position": SensorSpec(bias=1e-3, resolution=2e-3, delay=2),
    "velocity": SensorSpec(bias=-0.01, resolution=0.05, delay=0),
    "pressure": SensorSpec(bias=3e3, resolution=1e3, delay=3),
    "torque": SensorSpec(bias=0.1, resolution=0.004, delay=1),
    "foot_force": SensorSpec(bias=-1.0, resolution=0.5, delay=2),
}


@pytest.mark.parametrize("quantity", list(SPECS))
def test_bias_quantisation_and_delay_of_each_walking_quantity(quantity: str) -> None:
    spec = SPECS[quantity]
    chain = WalkingSensorChain(SensorSuite(**{quantity: spec}))
    assert chain.width == 0 and not chain.is_exact
    n = 12
    out = [chain.apply(_measurement(k), None) for k in range(n)]
    r, b, d = spec.resolution, spec.bias, spec.delay
    for k, m in enumerate(out):
        true = _channels(_measurement(max(k - d, 0)))[quantity]
        np.testing.assert_array_equal(_channels(m)[quantity], r * np.rint((true + b) / r))
        now = _measurement(k)
        for other, value in _channels(now).items():  # the other quantities are exact
            if other != quantity:
                np.testing.assert_array_equal(_channels(m)[other], value)
        # the back's pose and rates pass exactly (docs/walking.md "Sensors")
        np.testing.assert_array_equal(m.q[0:3], now.q[0:3])
        np.testing.assert_array_equal(m.v[0:3], now.v[0:3])
        assert m.t == now.t


def test_noise_is_sigma_times_its_columns_of_the_walking_draw() -> None:
    sigma = {q: 10.0 ** (-i) for i, q in enumerate(WALKING_NOISE_LAYOUT)}
    suite = SensorSuite(**{q: SensorSpec(noise=s) for q, s in sigma.items()}, seed=9)
    chain = WalkingSensorChain(suite)
    assert chain.width == WALKING_NOISE_WIDTH == 30
    cols = sorted(WALKING_NOISE_LAYOUT.values())
    assert cols[0][0] == 0 and cols[-1][1] == 30
    assert all(a[1] == b[0] for a, b in zip(cols, cols[1:], strict=False))  # no gap, no overlap
    w = np.random.default_rng(9).standard_normal((5, 30))
    for k in range(5):
        m = chain.apply(_measurement(k), w[k])
        true = _channels(_measurement(k))
        for q, (lo, hi) in WALKING_NOISE_LAYOUT.items():
            np.testing.assert_array_equal(_channels(m)[q], true[q] + sigma[q] * w[k, lo:hi])


def test_exact_walking_sensors_return_the_measurement_itself() -> None:
    m = _measurement(3)
    chain = WalkingSensorChain(load_sensors("ideal"))
    assert chain.is_exact and chain.apply(m, None) is m


# ------------------------------------------------------------------------- the stance leg
def test_the_stance_draw_and_flags_ignore_the_foot_force_sensor() -> None:
    real = load_sensors("realistic")
    assert real.foot_force == SensorSpec(noise=2.0, resolution=0.5, delay=1)
    assert noise_width(real) == 13 and NOISE_LAYOUT["torque"] == (12, 13)
    feet_only = SensorSuite(foot_force=SensorSpec(noise=2.0, delay=3))
    assert feet_only.is_exact and not feet_only.noise_active and noise_width(feet_only) == 0
    assert "foot_force" not in load_sensors("ideal").as_dict()
    assert real.as_dict()["foot_force"] == {
        "noise": 2.0,
        "bias": 0.0,
        "resolution": 0.5,
        "delay": 1,
    }


@pytest.mark.parametrize("backend", ["python", pytest.param("native", marks=native)])
def test_stance_runs_are_unchanged_by_the_foot_force_sensor(backend: str) -> None:
    real = load_sensors("realistic")
    without = dataclasses.replace(real, foot_force=SensorSpec())
    sc = dataclasses.replace(load_scenario("set1").with_duration(0.03), substeps=2)
    runs = [
        run(build_setup(sc, "farc-c2-l1", "cuff", sensors=s), backend=backend, integrator="rk4")
        for s in (real, without)
    ]
    a, b = (r.signals for r in runs)
    assert list(a) == list(b)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# ------------------------------------------------------------------------- scenarios
def test_a_walking_scenario_reads_its_sensors_table(tmp_path: Path) -> None:
    p = tmp_path / "w.toml"
    p.write_text(WALK + "\n[sensors]\nseed = 7\n[sensors.foot_force]\nnoise = 3.0\ndelay = 2\n")
    sc = load_scenario(p)
    assert sc.sensor_suite == SensorSuite(foot_force=SensorSpec(noise=3.0, delay=2), seed=7)
    chain = build_setup(sc).sensor_chain()
    assert isinstance(chain, WalkingSensorChain) and chain.width == 30
    plain = tmp_path / "plain.toml"
    plain.write_text(WALK)
    assert build_setup(str(plain)).sensor_chain() is None  # exact: no chain
    real = build_setup(str(plain), sensors="realistic")
    assert real.scenario.sensor_suite == load_sensors("realistic")
    assert real.scenario.definition["sensors"]["foot_force"]["noise"] == 2.0
    again = load_scenario(real.scenario.definition, "record")  # the record reloads
    assert again.sensor_suite == load_sensors("realistic")


def test_sensor_refusals_name_the_file_and_the_key(tmp_path: Path) -> None:
    p = tmp_path / "w.toml"
    p.write_text(WALK + "\n[sensors.foot_forse]\nnoise = 3.0\n")
    with pytest.raises(ParameterError, match=r"w\.toml: unknown key 'sensors\.foot_forse'"):
        load_scenario(p)
    p.write_text(WALK + "\n[sensors.foot_force]\nnoise = -3.0\n")
    with pytest.raises(ParameterError, match=r"sensors\.foot_force\.noise' = -3"):
        load_scenario(p)
    p.write_text(WALK + "\n[noise]\nforce = 1.0\n")
    with pytest.raises(ParameterError, match=r"key\(s\) noise are not read by the walking"):
        load_scenario(p)
    with pytest.raises(ParameterError, match=r"sensors: stance-leg option\(s\), not used by the "):
        build_setup("cylinder_mass", sensors="realistic")


# ------------------------------------------------------------------------- both backends
class _Recorder:
    """A controller object of the user's own: walk-pd (a fresh Python one) that records what
    it measures."""

    def __init__(self, inner: object) -> None:
        self.inner = inner
        self.seen: list[WalkingMeasurement] = []

    def initialise(self, measurement: WalkingMeasurement, dt: float = 1e-3) -> None:
        self.seen = []
        self.inner.initialise(measurement, dt)

    def step(self, measurement: WalkingMeasurement) -> np.ndarray:
        self.seen.append(measurement)
        return self.inner.step(measurement)

    def signals(self) -> dict:
        return {}


NOISY = SensorSuite(
    force=SensorSpec(noise=0.5, bias=0.1),
    position=SensorSpec(noise=1e-3),
    velocity=SensorSpec(noise=1e-2),
    pressure=SensorSpec(noise=5e3, bias=-2e3),
    torque=SensorSpec(noise=0.2),
    foot_force=SensorSpec(noise=2.0, delay=1),
    seed=4,
)


@native
def test_both_backends_paths_draw_the_same_noise() -> None:
    sc = as_scenario("walk").with_duration(0.03).with_sensors(NOISY)
    seen, logs = {}, {}
    for backend in ("python", "native"):
        rec = _Recorder(build_setup(sc, "walk-pd").make_controller())
        result = run(build_setup(sc, rec), backend=backend)
        assert result.status == "complete" and result.backend == backend
        seen[backend], logs[backend] = rec.seen, result.signals
    n = len(logs["python"]["t"])
    assert len(seen["python"]) == len(seen["native"]) == n == 31
    w = np.random.default_rng(4).standard_normal((n, 30))  # the independent draws
    worst = 0.0
    for backend in ("python", "native"):
        s = logs[backend]
        true = {
            "force": np.column_stack([s["F_back"], s["F_foot_left"], s["F_foot_right"]]),
            "position": s["q"][:, 3:9],
            "velocity": s["v"][:, 3:9],
            "pressure": np.column_stack([s["P1"], s["P2"]]),
            "torque": s["tau_wearer"],
            "foot_force": np.column_stack([s["grf_left"][:, 0], s["grf_right"][:, 0]]),
        }
        for q, (lo, hi) in WALKING_NOISE_LAYOUT.items():
            spec = NOISY.spec(q)
            got = np.array([_channels(m)[q] for m in seen[backend]])
            d = spec.delay
            src = np.r_[np.zeros(d, dtype=int), np.arange(n - d)]  # the sample each one shows
            want = true[q][src] + spec.bias + spec.noise * w[src, lo:hi]
            scale = max(1.0, float(np.max(np.abs(true[q]))))
            err = float(np.max(np.abs(got - want))) / scale
            worst = max(worst, err)
            assert err <= 1e-12, (backend, q, err)
            other = np.array([_channels(m)[q] for m in seen["python"]])
            assert float(np.max(np.abs(got - other))) / scale <= 1e-12, (backend, q)
        # the back's pose is exact on both
        np.testing.assert_array_equal(np.array([m.q[0:3] for m in seen[backend]]), s["q"][:, 0:3])
    print(f"worst noise difference / channel scale: {worst:.2e}")


@native
def test_walk_pd_with_sensors_runs_in_python_on_the_compiled_plant() -> None:
    # realistic but the pressure resolution: its quantiser makes the loop sensitive to the
    # backends' round-off (tests/test_sensors.py), the other quantisers absorb it
    real = load_sensors("realistic")
    suite = dataclasses.replace(real, pressure=dataclasses.replace(real.pressure, resolution=0.0))
    sc = as_scenario("walk").with_duration(0.12)
    setup = build_setup(sc, "walk-pd", sensors=suite)
    ref = run(setup, backend="python")
    nat = run(setup, backend="native")
    assert ref.status == nat.status == "complete"
    assert nat.backend == "native" and nat.controller == "walk-pd"
    assert list(nat.signals) == list(ref.signals)  # walk-pd's own signals too
    assert [e["kind"] for e in nat.meta["events"]] == [e["kind"] for e in ref.meta["events"]]
    diff = signal_differences(
        ref.signals,
        nat.signals,
        float(ref.meta["valve_limit"]),
        {**LOOP_OPERANDS, "drift": lambda s: s["q"]},
    )
    bad = {k: v for k, v in diff.items() if not v <= EQUIVALENCE_TOL}
    assert not bad, bad
    # the sensors act: the same run with exact sensors differs
    exact = run(build_setup(sc, "walk-pd"), backend="native")
    assert np.max(np.abs(exact.signals["u"] - nat.signals["u"])) > 1e-6
