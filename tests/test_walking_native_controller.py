"""The compiled walk-pd (exodyn._native.WalkPD, native/walk_pd.hpp) and the compiled measurement
and log (exodyn._native.WalkingPlant.sample / cycle) against the Python reference
(arc.walk_pd.WalkPD, exodyn.walking.plant.WalkingPlant.measure / log_sample).

* the support's balance (A, b) of WalkPD.support in every contact: the same A^+ b and A^+ A
  (independent of the null-space basis, which numpy's and Eigen's SVDs may choose
  differently) within 1e-12 of their scale;
* one sample's logged plant signals and measurement from one compiled evaluation equal the
  Python plant's;
* a closed-loop 0.65 s walk (one lift-off, one touch-down): the Python backend against the
  native one with the compiled walk-pd: events at the same times (1e-9 s) and of the same
  kinds, every signal (plant and controller: u_cmd, tau_d, tau_g, F_Ld, mode_estimate) within
  1e-9 of its peak (tests/conftest.py's rule, the drift's scale that of q as in
  tests/test_walking_native.py);
* a controller object of the user's own runs in Python on the compiled plant (measurement
  and log compiled) with the same result as on the Python backend.

Run with ``pytest -s`` to see the measured worst differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EQUIVALENCE_TOL, LOOP_OPERANDS, signal_differences

from exodyn.native_config import load_native, native_available

ok, reason = native_available()
if ok and not hasattr(load_native(), "WalkPD"):
    ok, reason = False, "exodyn._native was built without WalkPD: rebuild it"
pytestmark = pytest.mark.skipif(not ok, reason=reason)

if ok:
    from arc.walk_pd import WalkPD
    from exodyn.walking.native import CompiledMeasurementPlant, NativeStepper, native_walk_pd
    from sim.api import run
    from sim.model.setup import as_scenario, build_setup

RUN_DURATION = 0.65  # s: one lift-off (left, ~0.1 s) and one touch-down (left, ~0.5 s)
#: (time, feet) of the sampled supports: double, right and left support
SUPPORTS = ((0.05, ("left", "right")), (0.3, ("right",)), (0.8, ("left",)))


@pytest.fixture(scope="module")
def setup():
    return build_setup(as_scenario("walk").with_duration(RUN_DURATION), "walk-pd")


@pytest.fixture(scope="module")
def reference(setup):
    """The Python backend's run (~15 s: shared by the module)."""
    return run(setup, backend="python")


def _differences(ref, other) -> dict[str, float]:
    operands = {**LOOP_OPERANDS, "drift": lambda s: s["q"]}
    return signal_differences(ref.signals, other.signals, float(ref.meta["valve_limit"]), operands)


def _assert_equivalent(ref, other, label: str) -> None:
    assert other.backend == "native" and ref.backend == "python"
    assert other.status == ref.status
    ev_ref, ev = ref.meta["events"], other.meta["events"]
    kinds = [(e["kind"], e["foot"]) for e in ev_ref]
    assert ("lift-off", "left") in kinds and ("touch-down", "left") in kinds
    assert [(e["kind"], e["foot"], e.get("flag")) for e in ev] == [
        (e["kind"], e["foot"], e.get("flag")) for e in ev_ref
    ]
    for a, b in zip(ev_ref, ev, strict=True):
        assert abs(a["time"] - b["time"]) <= 1e-9
    assert list(other.signals) == list(ref.signals)
    np.testing.assert_array_equal(other.signals["t"], ref.signals["t"])
    diff = _differences(ref, other)
    bad = {k: v for k, v in diff.items() if not v <= EQUIVALENCE_TOL}
    assert not bad, bad
    worst = max(diff, key=diff.get)
    print(f"{label}: worst signal difference / scale = {diff[worst]:.2e} ({worst})")


def test_support_allocation_equals_reference(setup):
    ctrl = setup.make_controller()
    compiled = native_walk_pd(ctrl.native_config())
    plant = setup.plant
    for t, feet in SUPPORTS:
        x = plant.initial_state(t)
        m = plant.measure(t, x)
        name = "both" if len(feet) == 2 else feet[0]
        for dynamic in (True, False):
            A, b = ctrl.support(m, feet, dynamic=dynamic)
            Ac, bc = compiled.support(t, m.q, m.v, name, dynamic)
            assert Ac.shape == A.shape and bc.shape == b.shape
            # basis-independent: the least-norm torques and the projector onto A's row space
            P, Pc = np.linalg.pinv(A), np.linalg.pinv(Ac)
            tau, tau_c = P @ b, Pc @ bc
            np.testing.assert_allclose(tau_c, tau, rtol=0, atol=1e-12 * np.max(np.abs(tau)))
            np.testing.assert_allclose(Pc @ Ac, P @ A, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="feet = 'none'"):
        compiled.support(0.05, m.q, m.v, "none", True)


def test_sample_equals_measure_and_log_sample(setup):
    plant = setup.plant
    stepper = NativeStepper(plant, setup.scenario.dt, setup.scenario.substeps)
    view = CompiledMeasurementPlant(plant, stepper)
    u = np.array([0.3, -0.2, 0.1, 0.25])
    for t, _ in SUPPORTS:
        x = plant.initial_state(t)
        x[9:18] += 0.01  # not at rest
        ref_m, got_m = plant.measure(t, x), view.measure(t, x)
        for a, b in zip(ref_m, got_m, strict=True):
            if isinstance(a, dict):
                for f in a:
                    np.testing.assert_allclose(b[f], a[f], rtol=1e-12, atol=1e-9)
            else:
                np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-9)
        ref_s, got_s = plant.log_sample(t, x, u), view.log_sample(t, x, u)
        assert list(got_s) == list(ref_s)
        for k, a in ref_s.items():
            assert np.shape(got_s[k]) == np.shape(a), k
            scale = max(float(np.max(np.abs(a))), 1.0)
            assert np.max(np.abs(np.asarray(got_s[k]) - a)) <= 1e-9 * scale, k


def test_closed_loop_walk_with_compiled_walk_pd(setup, reference):
    nat = run(setup, backend="native")
    assert nat.controller == reference.controller == "walk-pd"
    _assert_equivalent(reference, nat, f"walk {RUN_DURATION} s, compiled walk-pd")
    # the controller's own signals are among those compared
    for name in ("u_cmd", "tau_d", "tau_g", "F_Ld", "mode_estimate"):
        assert nat.signals[name].shape == reference.signals[name].shape


def test_users_controller_runs_in_python_on_the_compiled_plant(setup, reference):
    class MyWalkPD(WalkPD):  # an object of the user's own: not the compiled set
        pass

    base = setup.make_controller()
    mine = MyWalkPD(base.model, base.gait, base.hydraulics, base.gains)
    own = build_setup(setup.scenario, mine)
    nat = run(own, backend="native")
    assert nat.controller != "walk-pd"
    _assert_equivalent(reference, nat, f"walk {RUN_DURATION} s, a Python controller")


def test_a_state_out_of_range_is_named_by_the_python_check(setup):
    # a NaN weld time (read by no derivative): the compiled plant does not pass the state it
    # returns, the Python check_state names the entry with the time
    from exodyn.errors import SimulationError

    plant, sc = setup.plant, setup.scenario
    stepper = NativeStepper(plant, sc.dt, sc.substeps)
    ctrl = native_walk_pd(setup.make_controller().native_config())
    x = plant.initial_state(0.0)
    good = stepper.cycle(0.0, x, ctrl, True, True, setup.pressure_margin)
    assert stepper.compiled(plant).state_ok and ctrl.rows == 1
    bad = good.copy()
    bad[plant.i_weld_time] = np.nan
    match = r"t = 0\.002000 s: non-finite state \['weld_time_left'\]"
    with pytest.raises(SimulationError, match=match):
        stepper.cycle(sc.dt, bad, ctrl, False, True, setup.pressure_margin)
    assert not stepper.compiled(plant).state_ok and ctrl.rows == 2


def test_chunked_cycles_equal_one_period_per_call(setup, monkeypatch):
    """The native run with up to 64 periods per call of the compiled plant
    (WalkingPlant.cycles) is bit for bit the run with one period per call, events included
    (the chunks end at each contact event), across a payload change, and a stop is named at
    the same time."""
    import sim.backends.native_family as nf

    chunked = run(setup, backend="native")
    monkeypatch.setattr(nf, "CYCLE_CHUNK", 1)
    single = run(setup, backend="native")
    assert chunked.meta["events"] == single.meta["events"] and len(single.meta["events"]) >= 2
    for name, values in single.signals.items():
        assert np.array_equal(chunked.signals[name], values), name
    # a set that stops: the same status, message and last sample either way
    # a payload change (walk_loaded, 10 kg at 3.3 s): a chunk never spans it
    loaded = build_setup(as_scenario("walk_loaded").with_duration(3.4), "walk-pd")
    monkeypatch.setattr(nf, "CYCLE_CHUNK", 64)
    a = run(loaded, backend="native")
    monkeypatch.setattr(nf, "CYCLE_CHUNK", 1)
    b = run(loaded, backend="native")
    assert a.meta["events"] == b.meta["events"]
    for name, values in b.signals.items():
        assert np.array_equal(a.signals[name], values), name
    from exodyn.errors import SimulationError

    stopping = build_setup(as_scenario("walk").with_duration(0.3), "walk-farc-c1")
    stops = []
    for chunk in (64, 1):
        monkeypatch.setattr(nf, "CYCLE_CHUNK", chunk)
        with pytest.raises(SimulationError) as info:
            run(stopping, backend="native")
        stops.append((str(info.value), info.value.result))
    (msg_a, a), (msg_b, b) = stops
    assert msg_a == msg_b and a.status == b.status == "slip"
    for name, values in b.signals.items():
        assert np.array_equal(a.signals[name], values), name
