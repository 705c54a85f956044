"""The phase estimate from the foot force sensors (arc/walking/phase.py, docs/design.md §10.3):

* the hysteresis property: from either state, a force that stays strictly between the
  thresholds never toggles a flag, whatever its path (seeded random sequences);
* noisy ramps: with noise of amplitude a < (F_on - F_off) / 2 on a slow ramp up and down, each
  flag switches exactly once each way, at a sample whose true force is within a of the
  threshold, where a single threshold at the middle chatters (the property can fail);
* the mode table (both -> 0, left -> 1, right -> 2, neither -> the previous one, counted),
  the first sample's single threshold halfway, and the parameters' checks;
* on the ground normal forces of a 3 s native walk with walk-pd (exact, then through the
  realistic foot sensor's noise, resolution and delay): exact, the estimate equals the plant's
  true mode at every sample; sensed, but within 3 ms after each true event, and it never
  chatters (at most one interval of disagreement per event).
"""

from __future__ import annotations

import numpy as np
import pytest

from arc.walking import PhaseEstimator, PhaseEstimatorParams
from exodyn.errors import ParameterError
from exodyn.native_config import native_available
from sim.model.sensors import load_sensors, quantise

ON, OFF = 30.0, 10.0


def _flags(estimator: PhaseEstimator, forces: np.ndarray) -> np.ndarray:
    """The (left, right) flags after each row of ``forces`` (N, shape (k, 2))."""
    out = []
    for f in forces:
        estimator.update(f)
        out.append(estimator.contacts)
    return np.array(out)


@pytest.mark.parametrize("start", [(5.0, 5.0), (50.0, 50.0), (50.0, 5.0), (5.0, 50.0)])
def test_a_force_between_the_thresholds_never_toggles(start: tuple[float, float]) -> None:
    rng = np.random.default_rng(3)
    est = PhaseEstimator(ON, OFF)
    est.reset(np.array(start))
    before = est.contacts
    # a random walk kept strictly inside (F_off, F_on), touching both edges closely
    path = np.clip(20.0 + np.cumsum(rng.normal(0.0, 3.0, size=(2000, 2)), axis=0), 10.001, 29.999)
    flags = _flags(est, path)
    assert np.all(flags == np.array(before))
    # and one sample past a threshold does toggle (the property above is not vacuous)
    est.update(np.array([ON + 1e-9, OFF - 1e-9]))
    assert est.contacts == (True, False)


def test_noisy_ramps_switch_once_each_way_where_a_single_threshold_chatters() -> None:
    rng = np.random.default_rng(11)
    a = 0.45 * (ON - OFF)  # the noise's amplitude, under half the band
    up = np.linspace(0.0, 60.0, 3001)
    true = np.concatenate([up, up[::-1]])
    noisy = true + rng.uniform(-a, a, size=true.size)
    est = PhaseEstimator(ON, OFF)
    est.reset(np.array([noisy[0], noisy[0]]))
    flags = _flags(est, np.column_stack([noisy, noisy]))[:, 0]
    changes = np.flatnonzero(np.diff(flags.astype(int))) + 1
    assert len(changes) == 2  # on once, off once
    k_on, k_off = changes
    assert flags[k_on] and not flags[k_off]
    assert noisy[k_on] > ON and abs(true[k_on] - ON) <= a
    assert noisy[k_off] < OFF and abs(true[k_off] - OFF) <= a
    # every sample before the switch read at most F_on (the flag turns on at the first above)
    assert np.all(noisy[:k_on] <= ON)
    single = noisy > 0.5 * (ON + OFF)
    assert np.count_nonzero(np.diff(single.astype(int))) > 10  # the comparator chatters


def test_the_mode_table_and_the_airborne_count() -> None:
    est = PhaseEstimator(ON, OFF)
    assert est.reset([100.0, 100.0]) == 0 and est.contacts == (True, True)
    assert est.update([100.0, 0.0]) == 1 and est.contacts == (True, False)  # left support
    assert est.update([0.0, 100.0]) == 2 and est.contacts == (False, True)  # right support
    assert est.update([0.0, 0.0]) == 2 and est.contacts == (False, False)  # kept
    assert est.update([5.0, 5.0]) == 2 and est.airborne_samples == 2
    assert est.update([31.0, 31.0]) == 0 and est.mode == 0
    assert est.update([100.0, 0.0]) == 1 and est.airborne_samples == 2


def test_the_first_sample_uses_one_threshold_halfway() -> None:
    half = 0.5 * (ON + OFF)
    est = PhaseEstimator(ON, OFF)
    assert est.reset([half + 1e-9, half - 1e-9]) == 1 and est.contacts == (True, False)
    assert est.reset([half - 1e-9, half + 1e-9]) == 2
    assert est.reset([0.0, 0.0]) == 0 and est.airborne_samples == 1  # no previous mode
    fresh = PhaseEstimator(ON, OFF)  # update before reset starts from that sample
    assert fresh.update([0.0, half + 1.0]) == 2


def test_the_parameters_are_checked() -> None:
    assert PhaseEstimator().params == PhaseEstimatorParams(30.0, 10.0)
    with pytest.raises(ParameterError, match=r"off_threshold = 40 N must not exceed"):
        PhaseEstimator(on_threshold=30.0, off_threshold=40.0)
    with pytest.raises(ParameterError, match=r"on_threshold"):
        PhaseEstimatorParams(on_threshold=-1.0)
    with pytest.raises(ParameterError, match=r"shape \(3,\)"):
        PhaseEstimator().update([1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match=r"finite"):
        PhaseEstimator().reset([np.nan, 1.0])


ok, reason = native_available()


@pytest.fixture(scope="module")
def walk():
    from sim.api import run
    from sim.model.setup import as_scenario, build_setup

    return run(build_setup(as_scenario("walk").with_duration(3.0), "walk-pd"), backend="native")


def _disagreement(estimate: np.ndarray, mode: np.ndarray, t: np.ndarray) -> list:
    """(start, end) times of the runs of samples where estimate != mode."""
    bad = np.append(estimate != mode, False)
    out, k = [], 0
    while k < len(mode):
        if bad[k]:
            j = k
            while bad[j]:
                j += 1
            out.append((t[k], t[j - 1]))
            k = j
        k += 1
    return out


@pytest.mark.skipif(not ok, reason=reason)
@pytest.mark.parametrize("sensed", [False, True])
def test_on_a_walk_the_estimate_follows_the_true_mode(walk, sensed: bool) -> None:
    s = walk.signals
    t, mode = s["t"], np.rint(s["mode"]).astype(int)
    normal = np.column_stack([s["grf_left"][:, 0], s["grf_right"][:, 0]])
    if sensed:  # the realistic foot sensor: noise, resolution, one sample of delay
        spec = load_sensors("realistic").foot_force
        rng = np.random.default_rng(0)
        y = quantise(normal + spec.noise * rng.standard_normal(normal.shape), spec.resolution)
        normal = np.vstack([y[:1].repeat(spec.delay, axis=0), y[: len(y) - spec.delay]])
    est = PhaseEstimator()
    estimate = [est.reset(normal[0])] + [est.update(f) for f in normal[1:]]
    events = np.array([e["time"] for e in walk.meta["events"]])
    runs = _disagreement(np.array(estimate), mode, t)
    assert len(events) >= 5 and len(runs) <= len(events)
    if not sensed:
        assert runs == []  # each event falls between samples: the next sample sees it
    for start, end in runs:
        before = events[events <= start + 1e-12]
        assert before.size and end - before[-1] <= 3e-3, (start, end)
    print(f"sensed={sensed}: {len(runs)} intervals of disagreement for {len(events)} events")
