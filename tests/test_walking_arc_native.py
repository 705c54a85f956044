"""The compiled walking sets (exodyn._native.WalkingARC, native/walking_arc.hpp) against the
Python reference (arc.walking.WalkingARC): walk-farc-c1, walk-farc-c2, walk-fsmc-c3.

* the task model of each mode (M_X, n_X, G_X, B_X, the constraint rows' terms, K^-1, a_0),
  C2's regressor (f0, Y), the double support's allocation (torques, share, ground forces,
  internal force), L1's pressure torques and tau_avail at perturbed states of the gait:
  within 1e-12 of each quantity's scale (the two sides differ by the summation order of
  their matrix products only);
* per set, a closed-loop run on the native backend until the set stops (none of the three
  completes a stride, docs/walking_control.md): the Python controller on the compiled plant
  against the compiled controller (``WalkingPlant.cycle``): the same status and stop time,
  the same events to 1e-9 s, every logged signal within 1e-9 of its peak (tests/conftest.py's
  rule; z2 = X - x_m_hat, a difference of poses, on the scale of x_m, the drift on that of q,
  a foot strap's force K_f (x_h - x_a) on that of K_f x_h).

Run with ``pytest -s`` to see the measured worst differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import EQUIVALENCE_TOL, signal_differences

from exodyn.native_config import load_native, native_available

ok, reason = native_available()
if ok and not hasattr(load_native(), "WalkingARC"):
    ok, reason = False, "exodyn._native was built without WalkingARC: rebuild it"
pytestmark = pytest.mark.skipif(not ok, reason=reason)

if ok:
    from arc.walking import WALKING_SETS
    from arc.walking.allocation import allocate_double_support
    from exodyn.walking.native import native_walking_arc
    from sim.api import run
    from sim.model.setup import as_scenario, build_setup

#: (scenario, set, duration s, status, stop time s): each run stops early (the stance foot
#: slips, or a chamber's pressure leaves its range), walk_slow's runs later than walk's
RUNS = (
    ("walk", "walk-farc-c1", 0.3, "slip", 0.199),
    ("walk", "walk-farc-c2", 0.6, "diverged", 0.443),
    ("walk", "walk-fsmc-c3", 0.1, "slip", 0.002),
    ("walk_slow", "walk-farc-c1", 1.0, "slip", 0.988),
    ("walk_slow", "walk-farc-c2", 0.8, "slip", 0.668),
)
#: (gait time s, mode) of the sampled states: double, right and left support
STATES = ((0.05, 0), (0.3, 2), (0.8, 1))
UNIT_TOL = 1e-12


def _setup(scenario: str, name: str, duration: float = 0.3):
    return build_setup(as_scenario(scenario).with_duration(duration), name)


def _close(got, ref, label: str) -> float:
    ref, got = np.asarray(ref, dtype=float), np.asarray(got, dtype=float)
    assert got.shape == ref.shape, (label, got.shape, ref.shape)
    scale = max(float(np.max(np.abs(ref))), 1.0) if ref.size else 1.0
    err = float(np.max(np.abs(got - ref))) / scale if ref.size else 0.0
    assert err <= UNIT_TOL, (label, err)
    return err


def _states(setup, rng):
    """Measurements at perturbed states of the gait (q +-1 mrad / mm, v +-0.05), per mode."""
    plant = setup.plant
    for t, mode in STATES:
        x = plant.initial_state(t)
        x[:9] += rng.uniform(-1e-3, 1e-3, 9)
        x[9:18] += rng.uniform(-0.05, 0.05, 9)
        yield mode, plant.measure(t, x)


@pytest.mark.parametrize("name", sorted(WALKING_SETS))
def test_task_model_regressor_allocation_equal_the_reference(name):
    setup = _setup("walk", name)
    ctrl = setup.make_controller()
    compiled = native_walking_arc(ctrl.native_config(setup.scenario.dt))
    tasks = ctrl.tasks
    rng = np.random.default_rng(7)
    worst = 0.0
    for mode, m in _states(setup, rng):
        for gravity in (True, False):
            tm = tasks.evaluate(m.q, m.v, mode, gravity=gravity)
            got = compiled.task_model(m.q, m.v, mode, gravity)
            assert (got["gravity"] is None) == (not gravity)
            for key in ("X", "dX", "M", "rest", "B", "constraint_rest", "constraint_M_x"):
                worst = max(worst, _close(got[key], getattr(tm, key), f"{key} mode {mode}"))
            for key in ("constraint_B", "Kinv", "a0"):
                worst = max(worst, _close(got[key], getattr(tm, key), f"{key} mode {mode}"))
            if gravity:
                worst = max(worst, _close(got["gravity"], tm.gravity, f"gravity mode {mode}"))
        ddX = rng.uniform(-5.0, 5.0, tm.size)
        f0, Y = tasks.regressor(tm, ddX)
        f0_c, Y_c = compiled.regressor(m.q, m.v, mode, ddX)
        worst = max(worst, _close(f0_c, f0, "f0"), _close(Y_c, Y, "Y"))
        # the regressor's identity f0 + Y beta0 = M_X ddX_r + n_X holds in C++ too
        _close(f0_c + Y_c @ tasks.beta_nominal, tm.M @ ddX + tm.rest, "identity")
        _close(compiled.pressure_torques(m.q, m.p1, m.p2), ctrl_torques(ctrl, m), "torques")
        if mode == 0:
            available = compiled.available(m.q)
            force = rng.uniform(-200.0, 200.0, 2)
            for share, leading in ((0.3, "left"), (0.95, "right"), (1.4, "left")):
                ref = allocate_double_support(tm, force, ddX, share, leading, available)
                got = compiled.allocate(m.q, m.v, force, ddX, share, leading)
                assert got["share"] == ref.share == min(share, 1.0)
                worst = max(worst, _close(got["torques"], ref.torques, "alloc torques"))
                for key in ("normal", "tangential"):
                    d = getattr(ref, key)
                    worst = max(worst, _close(got[key], [d["left"], d["right"]], key))
                _close(got["internal_force"], ref.internal_force, "internal force")
                # the allocation's rows hold: B_X tau = F and the leading foot's share s
                lam = tm.multipliers(ddX, got["torques"])
                _close(tm.B @ got["torques"], force, "B tau = F")
                lead, trail = (1, 4) if leading == "left" else (4, 1)
                s = ref.share
                _close((1 - s) * lam[lead] - s * lam[trail], 0.0, "share row")
    print(f"{name}: task model, regressor, allocation worst difference / scale {worst:.1e}")


def ctrl_torques(ctrl, m):
    """The Python WalkingL1's pressure torques of a freshly initialised controller."""
    ctrl.initialise(m, 1e-3)
    return ctrl._l1.pressure_torques(m.q, m.p1, m.p2)


def test_a_bad_config_or_argument_is_refused():
    setup = _setup("walk", "walk-farc-c2")
    config = setup.make_controller().native_config(setup.scenario.dt)
    with pytest.raises(ValueError, match="no key 'gains'"):
        native_walking_arc({k: v for k, v in config.items() if k != "gains"})
    with pytest.raises(ValueError, match="farc\\|fsmc"):
        native_walking_arc({**config, "middle": "c4"})
    compiled = native_walking_arc(config)
    q = setup.plant.initial_state(0.0)[:9]
    with pytest.raises(ValueError, match="mode = 3"):
        compiled.task_model(q, np.zeros(9), 3)
    with pytest.raises(ValueError, match="leading = 'both'"):
        compiled.allocate(q, np.zeros(9), np.zeros(2), np.zeros(2), 0.5, "both")


def _stopped(setup):
    """The result of a run that stops early (the partial result its error carries)."""
    from exodyn.errors import SimulationError

    try:
        return run(setup, backend="native")
    except SimulationError as exc:
        assert exc.result is not None, exc  # type: ignore[attr-defined]
        return exc.result  # type: ignore[attr-defined]


def _differences(ref, other, foot_stiffness: float) -> dict[str, float]:
    # differences of nearly equal quantities on the scale of their operands (conftest's rule):
    # the drift and z2 = X - x_m_hat of poses, a foot strap's force K_f (x_h - x_a) of the
    # wearer's ankle (on a stance foot both ankles stand still: the force is ~1e-8 N, its
    # rounding ~1e-11 N)
    operands = {"drift": lambda s: s["q"], "z2": lambda s: s["x_m"]}
    for f in ("left", "right"):
        operands[f"F_foot_{f}"] = lambda s, f=f: foot_stiffness * s[f"x_h_foot_{f}"]
    return signal_differences(ref.signals, other.signals, float(ref.meta["valve_limit"]), operands)


@pytest.mark.parametrize("scenario, name, duration, status, t_stop", RUNS)
def test_closed_loop_compiled_set_equals_the_python_set(scenario, name, duration, status, t_stop):
    setup = _setup(scenario, name, duration)
    nat = _stopped(setup)  # the compiled set (WalkingPlant.cycle)
    obj = build_setup(setup.scenario, setup.make_controller())  # the Python set, an object
    ref = _stopped(obj)
    assert nat.controller == name and ref.backend == nat.backend == "native"
    assert (ref.status, nat.status) == (status, status), (ref.message, nat.message)
    t_ref, t_nat = ref.signals["t"], nat.signals["t"]
    assert abs(t_ref[-1] - t_stop) < 1.5e-3 and t_nat[-1] == t_ref[-1]
    assert nat.meta["message"] == ref.meta["message"]
    ev_ref, ev = ref.meta["events"], nat.meta["events"]
    assert [(e["kind"], e["foot"], e.get("flag")) for e in ev] == [
        (e["kind"], e["foot"], e.get("flag")) for e in ev_ref
    ]
    for a, b in zip(ev_ref, ev, strict=True):
        assert abs(a["time"] - b["time"]) <= 1e-9
    assert list(nat.signals) == list(ref.signals)
    diff = _differences(ref, nat, float(max(setup.plant.foot_interface.stiffness)))
    bad = {k: v for k, v in diff.items() if not v <= EQUIVALENCE_TOL}
    assert not bad, bad
    worst = max(diff, key=diff.get)
    print(
        f"{scenario} {name} ({status} at {t_ref[-1]:.3f} s): worst signal difference / scale "
        f"{diff[worst]:.2e} ({worst})"
    )


def test_compiled_signal_names_are_the_python_sets():
    setup = _setup("walk", "walk-farc-c2", 0.003)
    ctrl = setup.make_controller()
    compiled = native_walking_arc(ctrl.native_config(setup.scenario.dt))
    m = setup.plant.measure(0.0, setup.plant.initial_state(0.0))
    ctrl.initialise(m, setup.scenario.dt)
    ctrl.step(m)
    assert compiled.signal_names() == list(ctrl.signals())
    assert compiled.name == "walk-farc-c2" and compiled.rows == 0
