"""The compiled walking plant (exodyn._native.WalkingPlant, native/walking_plant.hpp) against its
Python reference (exodyn.walking.plant.WalkingPlant and exodyn.walking.events.HybridStepper).

* derivatives at random states in double, left and right support (each entry within 1e-9 of
  its scale over the samples), the weld forces, the payload mass (the total mass) and the
  lift-off schedule (lift_allowed) equal to the reference's;
* one period and a few hundred periods with fixed valve commands from the initial state: the
  same states and the same events;
* a closed-loop run of the walk scenario with walk-pd (one lift-off and one touch-down) on
  both backends: the events at the same times (1e-9 s) and of the same kinds, every signal
  within 1e-9 of its peak (tests/conftest.py's equivalence rule).

Run with ``pytest -s`` to see the measured worst differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EQUIVALENCE_TOL, LOOP_OPERANDS, signal_differences

from exodyn.native_config import load_native, native_available

ok, reason = native_available()
if ok and not hasattr(load_native(), "WalkingPlant"):
    ok, reason = False, "exodyn._native was built without WalkingPlant: rebuild it"
pytestmark = pytest.mark.skipif(not ok, reason=reason)

if ok:
    from exodyn.walking.events import ContactError, HybridStepper
    from exodyn.walking.native import NativeStepper, native_config, native_plant
    from sim.api import run
    from sim.model.setup import as_scenario, build_setup

#: (time, contact mode) of the sampled states: double support, right support, left support
TIMES = ((0.05, 0), (0.3, 2), (0.55, 0), (0.8, 1))
RUN_DURATION = 0.65  # s: one lift-off (left, ~0.1 s) and one touch-down (left, ~0.5 s)


@pytest.fixture(scope="module")
def setup():
    return build_setup(as_scenario("walk").with_duration(RUN_DURATION), "walk-pd")


@pytest.fixture(scope="module")
def plant(setup):
    return setup.plant


@pytest.fixture(scope="module")
def compiled(setup, plant):
    sc = setup.scenario
    return native_plant(plant, sc.dt, sc.substeps)


@pytest.fixture(scope="module")
def runs(setup):
    """The closed-loop run on both backends (the Python one takes ~15 s: shared)."""
    return run(setup, backend="python"), run(setup, backend="native")


def _random_states(plant, rng, n_per_time: int = 4):
    """Perturbed initial states of each time of TIMES (q, v, pressures, anchors perturbed)."""
    out = []
    for t, mode in TIMES:
        x0 = plant.initial_state(t)
        assert plant.mode(x0) == mode
        for _ in range(n_per_time):
            x = x0.copy()
            x[0:9] += rng.normal(0.0, 2e-3, 9)
            x[9:18] += rng.normal(0.0, 0.05, 9)
            x[18:26] *= 1.0 + rng.normal(0.0, 0.05, 8)
            a = plant.i_anchor
            x[a : a + 6] += rng.normal(0.0, 1e-3, 6)
            u = rng.uniform(-1.0, 1.0, 4)
            out.append((t + rng.uniform(-0.02, 0.02), x, u))
    return out


def test_derivatives_equal_reference_in_every_mode(plant, compiled):
    rng = np.random.default_rng(7)
    samples = _random_states(plant, rng)
    ref = np.array([plant.derivatives_unchecked(t, x, u) for t, x, u in samples])
    got = np.array([compiled.derivatives(t, x, u) for t, x, u in samples])
    assert got.shape == ref.shape == (len(samples), plant.state_size)
    scale = np.max(np.abs(ref), axis=0)
    diff = np.max(np.abs(got - ref), axis=0)
    worst = np.max(diff / np.where(scale > 0.0, scale, 1.0))
    print(f"derivatives: worst |native - python| / scale = {worst:.2e}")
    # the discrete entries have zero rate on both sides
    assert np.all(diff[scale == 0.0] == 0.0)
    assert np.all(diff <= 1e-9 * scale), np.flatnonzero(diff > 1e-9 * scale)
    # a wrong size is refused with the size named
    with pytest.raises(ValueError, match="entries, expected 37"):
        compiled.derivatives(0.0, np.zeros(5), np.zeros(4))


def test_weld_forces_and_outputs_equal_reference(plant, compiled):
    rng = np.random.default_rng(3)
    for t, x, u in _random_states(plant, rng, 2):
        o = plant.evaluate(t, x, u)
        weld = compiled.weld_forces(t, x, u)
        assert sorted(weld) == sorted(o.weld_force)
        for foot, wf in o.weld_force.items():
            np.testing.assert_allclose(weld[foot], wf, rtol=0, atol=1e-9 * max(1.0, abs(wf[1])))
        out = compiled.outputs(t, x, u)
        np.testing.assert_allclose(out["force_back"], o.force_back, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(out["torque"], o.actuators.torque, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(out["tau_wearer"], o.tau_wearer, rtol=1e-9, atol=1e-7)
        assert out["drift"] == pytest.approx(o.drift, rel=1e-9, abs=1e-15)


def test_payload_mass_and_lift_schedule(setup, plant, compiled):
    # the payload override: the compiled model's total mass equals the Python model's
    heavy = plant.with_payload(35.0)
    c_heavy = native_plant(heavy, setup.scenario.dt, setup.scenario.substeps)
    assert compiled.total_mass == pytest.approx(plant.model.total_mass(), rel=1e-14)
    assert c_heavy.total_mass == pytest.approx(heavy.model.total_mass(), rel=1e-14)
    assert c_heavy.total_mass - compiled.total_mass == pytest.approx(
        35.0 - native_config(plant, 1e-3, 1)["payload_mass"], rel=1e-12
    )
    d_py = heavy.derivatives_unchecked(0.05, heavy.initial_state(0.05), np.zeros(4))
    d_c = c_heavy.derivatives(0.05, heavy.initial_state(0.05), np.zeros(4))
    np.testing.assert_allclose(d_c, d_py, rtol=0, atol=1e-9 * np.max(np.abs(d_py)))
    # the wearer's schedule: lift_allowed over a grid of times and weld times
    x = plant.initial_state(0.0)
    i = plant.i_weld_time
    for t in np.linspace(0.0, 2.5, 101):
        for since in (-1.0, 0.05, 0.5, 0.61, 1.2):
            for k, foot in enumerate(("left", "right")):
                x[i + k] = since
                assert compiled.lift_allowed(t, x, foot) == plant.lift_allowed(t, x, foot), (
                    t,
                    since,
                    foot,
                )


def _state_scale(ref: np.ndarray) -> np.ndarray:
    """Each state entry's scale: its peak over the rows of ``ref``, at least the peak of its
    kind (coordinates, rates, pressures: the back's held angle rate is ~1e-18 otherwise), at
    least 1 for the discrete entries (mode, anchors, armed flags, weld times)."""
    peak = np.max(np.abs(ref), axis=0)
    out = np.maximum(peak, 1.0)
    for block in (slice(0, 9), slice(9, 18), slice(18, 26)):
        out[block] = np.maximum(peak[block], peak[block].max())
    return out


def _periods(stepper, x, commands, dt, n):
    states = []
    for k in range(n):
        x = stepper.period(k * dt, x, commands[k])
        states.append(np.array(x))
    return np.array(states)


def test_periods_with_fixed_commands_equal_reference(setup, plant, runs):
    sc = setup.scenario
    dt, sub = sc.dt, sc.substeps
    x0 = plant.initial_state(0.0)
    # one period with a fixed command
    u = np.array([0.3, -0.2, 0.1, 0.25])
    one_py = HybridStepper(plant, dt, sub).period(0.0, x0, u)
    one_nat = NativeStepper(plant, dt, sub).period(0.0, x0, u)
    assert np.max(np.abs(one_nat - one_py) / np.maximum(np.abs(one_py), 1.0)) <= 1e-12
    # open loop the exoskeleton slips within 10 ms: a few hundred periods replay the closed
    # loop's commands (each held over its period), across the left foot's lift-off
    commands = runs[0].signals["u"]
    n = 200
    py, nat = HybridStepper(plant, dt, sub), NativeStepper(plant, dt, sub)
    ref = _periods(py, x0, commands, dt, n)
    got = _periods(nat, x0, commands, dt, n)
    err = np.max(np.abs(got - ref), axis=0) / _state_scale(ref)
    print(f"{n} periods, replayed u: worst |native - python| / scale = {err.max():.2e}")
    assert err.max() <= 1e-9
    assert (
        [(e["kind"], e["foot"]) for e in nat.events]
        == [(e.kind, e.foot) for e in py.events]
        == [("lift-off", "left")]
    )
    assert abs(nat.events[0]["time"] - py.events[0].time) <= 1e-12
    assert nat.evaluations > 4 * sub * n


def test_contact_error_is_translated(setup, plant):
    # valves wide open on the stance legs: the feet are pulled or slip; both steppers stop at
    # the same time with the same status
    sc = setup.scenario
    x0 = plant.initial_state(0.2)
    u = np.array([-10.0, 10.0, -10.0, 10.0])
    errors = []
    for stepper in (HybridStepper(plant, sc.dt, sc.substeps), NativeStepper(plant, sc.dt, 5)):
        x = x0
        with pytest.raises(ContactError) as info:
            for k in range(400):
                x = stepper.period(0.2 + k * sc.dt, x, u)
        errors.append(info.value)
    assert errors[1].status == errors[0].status
    assert str(errors[1]).split(" s:")[0] == str(errors[0]).split(" s:")[0]


def test_closed_loop_walk_equal_on_both_backends(runs):
    ref, nat = runs
    assert ref.backend == "python" and nat.backend == "native"
    ev_ref, ev_nat = ref.meta["events"], nat.meta["events"]
    kinds = [(e["kind"], e["foot"]) for e in ev_ref]
    assert ("lift-off", "left") in kinds and ("touch-down", "left") in kinds
    assert [(e["kind"], e["foot"], e.get("flag")) for e in ev_nat] == [
        (e["kind"], e["foot"], e.get("flag")) for e in ev_ref
    ]
    for a, b in zip(ev_ref, ev_nat, strict=True):
        assert abs(a["time"] - b["time"]) <= 1e-9
        assert b["impact_loss"] == pytest.approx(a["impact_loss"], rel=1e-7, abs=1e-12)
    # tests/conftest.py's rule; the constraint drift max|phi - phi_ref| (~1e-12 m) is a
    # difference of poses (~1 m, rad) set by their rounding: its scale is at least theirs
    assert nat.status == ref.status
    np.testing.assert_array_equal(nat.signals["t"], ref.signals["t"])
    operands = {**LOOP_OPERANDS, "drift": lambda s: s["q"]}
    limit = float(ref.meta["valve_limit"])
    diff = signal_differences(ref.signals, nat.signals, limit, operands)
    bad = {k: v for k, v in diff.items() if not v <= EQUIVALENCE_TOL}
    assert not bad, bad
    worst = max(diff, key=diff.get)
    print(f"walk {RUN_DURATION} s: worst signal difference / scale = {diff[worst]:.2e} ({worst})")


def test_payload_schedule_gets_one_compiled_plant_per_payload():
    # walk_loaded: 10 kg more from t = 3.3 s on (in right support)
    base = build_setup("walk_loaded", "walk-pd").plant
    sc = build_setup("walk_loaded", "walk-pd").scenario
    u = np.array([0.1, -0.1, 0.05, 0.0])
    nat = NativeStepper(base, sc.dt, sc.substeps)
    for t in (0.05, 3.35):
        x = base.initial_state(t)
        ref = HybridStepper(base, sc.dt, sc.substeps).period(t, x, u)
        got = nat.period(t, x, u)
        assert nat.plant is base.plant_at(t)
        np.testing.assert_array_less(np.abs(got - ref), 1e-9 * np.maximum(np.abs(ref), 1.0))
    assert len(nat._compiled) == 2
    masses = sorted(c.total_mass for _, c in nat._compiled.values())
    assert masses[1] - masses[0] == pytest.approx(10.0, rel=1e-12)


def test_compiled_errors_are_translated_to_exodyn_errors():
    from exodyn.errors import ModelError, SimulationError
    from exodyn.walking.native import _translated

    e = _translated(RuntimeError("contact:slip:t = 0.1 s: the left foot slips: a:b"))
    assert isinstance(e, ContactError) and e.status == "slip"
    assert str(e) == "t = 0.1 s: the left foot slips: a:b"
    e = _translated(RuntimeError("model:the constraint rows are singular: rank 6 of 7 rows"))
    assert type(e) is ModelError and str(e).startswith("the constraint rows")
    e = _translated(RuntimeError("simulation:t = 0.2 s: more than 8 contact events"))
    assert type(e) is SimulationError and str(e).startswith("t = 0.2 s")
    other = RuntimeError("something else")
    assert _translated(other) is other


def test_derivatives_with_realistic_hydraulics():
    # the spool (eight more states), friction, leakage and entrained air (docs/design.md §7)
    real = build_setup("walk", "walk-pd", hydraulics="realistic")
    plant = real.plant
    assert plant.state_size == 45 and plant.hydraulics.has_spool
    compiled = native_plant(plant, real.scenario.dt, real.scenario.substeps)
    rng = np.random.default_rng(11)
    samples = _random_states(plant, rng, 2)
    for _, x, _ in samples:
        x[26:34] = rng.normal(0.0, 0.3, 8)  # spool positions (V) and rates
    ref = np.array([plant.derivatives_unchecked(t, x, u) for t, x, u in samples])
    got = np.array([compiled.derivatives(t, x, u) for t, x, u in samples])
    err = np.max(np.abs(got - ref), axis=0) / _state_scale(ref)
    print(f"realistic hydraulics: worst |native - python| / scale = {err.max():.2e}")
    assert err.max() <= 1e-9


def test_fixed_commands_pull_flag_and_stop_equal_reference(plant):
    # with mu = 10 and the valves closed the left foot is pulled off (a lift-off flagged
    # "pull", the run's flag) and then the right foot, the only support, would pull: both
    # steppers record the same event and flag and stop at the same time with "pull"
    from exodyn.walking.plant import WalkingPlant

    sticky = WalkingPlant(
        plant.model,
        plant.gait,
        plant.hydraulics,
        plant.back_interface,
        plant.foot_interface,
        plant.baumgarte,
        friction_limit=10.0,
    )
    x0, u = sticky.initial_state(0.0), np.zeros(4)
    outcomes = []
    for stepper in (HybridStepper(sticky, 1e-3, 5), NativeStepper(sticky, 1e-3, 5)):
        x = x0
        with pytest.raises(ContactError) as info:
            for k in range(50):
                x = stepper.period(k * 1e-3, x, u)
        events = [e.as_dict() if hasattr(e, "as_dict") else e for e in stepper.events]
        outcomes.append((info.value, events, stepper.flag))
    (e_py, ev_py, flag_py), (e_nat, ev_nat, flag_nat) = outcomes
    assert e_nat.status == e_py.status == "pull"
    assert str(e_nat).split(" s:")[0] == str(e_py).split(" s:")[0]
    assert (
        [(e["kind"], e["foot"], e.get("flag")) for e in ev_nat]
        == [(e["kind"], e["foot"], e.get("flag")) for e in ev_py]
        == [("lift-off", "left", "pull")]
    )
    assert abs(ev_nat[0]["time"] - ev_py[0]["time"]) <= 1e-12
    assert flag_nat == flag_py and flag_py[0] == "pull"


def test_a_gait_other_than_the_parametric_one_is_refused(plant):
    from exodyn.errors import BackendUnavailableError
    from exodyn.gait.parametric import Gait
    from exodyn.walking.plant import WalkingPlant

    class OwnGait(Gait):  # a gait of the user's own: its sample() is not compiled
        pass

    other = WalkingPlant(
        plant.model,
        OwnGait(plant.gait.params),
        plant.hydraulics,
        plant.back_interface,
        plant.foot_interface,
    )
    with pytest.raises(BackendUnavailableError, match="only the parametric gait.*OwnGait"):
        NativeStepper(other, 1e-3, 5)
