"""A compiled controller set used alone (arc.native_controller / NativeControllerSet) against
its Python reference (arc.ControllerSet), on recorded measurements: the same inputs, no plant
in the loop, so the two must step identically up to Eigen-vs-NumPy rounding.

Bound: u and every signal to 1e-9 of its peak (the loop errors z2, z3, z4 on the scale of
their operands x_m, dx_m, F_Ld, u_cmd on the valve's full scale: the rule of tests/conftest.py).
The failures raise the Python set's exceptions with its messages.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import CONTROLLER_OPERANDS, signal_differences

import arc
from arc.base import Measurement
from arc.controller_set import PAPER_CONTROLLERS
from exodyn.errors import NonFiniteError, ParameterError, SimulationError
from sim import backends
from sim.api import simulate
from sim.model.scenario import load_scenario
from sim.model.setup import build_setup

if not backends.native_available()[0]:
    pytest.skip(backends.native_available()[1], allow_module_level=True)

TOL = 1e-9


def recorded(set_name: str, duration: float) -> list[Measurement]:
    """The measurements of a recorded run (no noise: the logged outputs are what was
    measured)."""
    sc = dataclasses.replace(load_scenario(set_name).with_duration(duration), substeps=2)
    r = simulate(sc, "farc-c2-l1", backend="native")
    s = r.signals
    return [
        Measurement(
            s["t"][k], s["F_hm"][k], s["tau_ez"][k], s["q"][k], s["dq"][k], s["P1"][k], s["P2"][k]
        )
        for k in range(len(s["t"]))
    ]


def stepped(ctrl, measurements):
    ctrl.initialise(measurements[0])
    us, sigs = [], []
    for m in measurements:
        us.append(np.array(ctrl.step(m)))
        sigs.append({k: np.array(v) for k, v in ctrl.signals().items()})
    return np.array(us), {k: np.array([s[k] for s in sigs]) for k in sigs[0]}


@pytest.mark.parametrize("name", PAPER_CONTROLLERS)
def test_compiled_set_steps_as_the_python_set(name):
    ms = recorded("set3", 0.5)
    setup = build_setup(load_scenario("set3"), name)
    py = setup.controller_set()
    nat = arc.NativeControllerSet(setup.controller_set())
    assert isinstance(nat, arc.Controller) and nat.name == name and nat.dt == 1e-3
    u_py, s_py = stepped(py, ms)
    u_nat, s_nat = stepped(nat, ms)
    assert u_nat.shape == u_py.shape == (len(ms), 2)
    assert np.max(np.abs(u_nat - u_py)) <= TOL * 10.0
    assert set(s_nat) == set(s_py)
    # the rule of tests/conftest.py on the controller's own signals
    diff = signal_differences(
        s_py, s_nat, setup.nominal_hydraulics.valve_limit, CONTROLLER_OPERANDS
    )
    assert max(diff.values()) <= TOL, diff
    worst = max(diff.values())
    # the set actually works on these inputs: commands and adaptation move
    assert np.ptp(u_py, axis=0).min() > 1e-3
    print(f"{name}: worst relative difference {worst:.1e}")


def test_native_controller_function_is_the_set_with_these_arguments():
    ms = recorded("set1", 0.05)
    setup = build_setup(load_scenario("set1"), "fsmc-c3-l1")
    ctrl = arc.native_controller(
        "fsmc-c3-l1", setup.nominal_leg, setup.nominal_hydraulics, setup.interface, setup.gains
    )
    u_a, _ = stepped(ctrl, ms)
    u_b, _ = stepped(arc.NativeControllerSet(setup.controller_set()), ms)
    np.testing.assert_array_equal(u_a, u_b)
    u_c, _ = stepped(ctrl, ms)  # initialise resets it: run twice, same commands
    np.testing.assert_array_equal(u_a, u_c)


def test_failures_raise_the_python_sets_errors():
    ms = recorded("set1", 0.01)
    setup = build_setup(load_scenario("set1"), "farc-c2-l1")
    py, nat = setup.controller_set(), arc.NativeControllerSet(setup.controller_set())
    for c in (py, nat):
        c.initialise(ms[0])
    bad = ms[1]._replace(force_xy=np.array([np.nan, 1.0]))
    with pytest.raises(NonFiniteError) as ref:
        py.step(bad)
    with pytest.raises(NonFiniteError, match="measurement force_xy") as got:
        nat.step(bad)
    assert str(got.value) == str(ref.value)
    bad = ms[1]._replace(tau_ez=float("inf"))
    with pytest.raises(NonFiniteError) as ref:
        py.step(bad)
    with pytest.raises(NonFiniteError) as got:
        nat.step(bad)
    assert str(got.value) == str(ref.value)
    fresh = arc.NativeControllerSet(setup.controller_set())
    with pytest.raises(ParameterError, match="call initialise"):
        fresh.step(ms[0])


# ------------------------------------------------------------------------------ reliability
class Failing:
    """A user controller that holds the valves closed, then at ``at`` (s) returns NaN or
    raises RuntimeError."""

    name = "failing"

    def __init__(self, at: float, how: str) -> None:
        self.at, self.how, self.k = at, how, 0

    def initialise(self, m):
        self.k = 0

    def step(self, m):
        if m.t >= self.at - 1e-12:
            if self.how == "nan":
                return np.array([np.nan, 0.0])
            raise RuntimeError("lost the valve driver")
        self.k += 1
        return np.zeros(2)

    def signals(self):
        return {"k": float(self.k)}


def test_non_finite_first_command_is_the_same_error_as_later():
    # t = 0: no sample was completed, so no partial result; the error is that of a later step
    with pytest.raises(SimulationError) as first:
        simulate("set1", Failing(0.0, "nan"), duration=0.01, backend="native")
    with pytest.raises(SimulationError) as later:
        simulate("set1", Failing(0.005, "nan"), duration=0.01, backend="native")
    assert type(first.value) is type(later.value) is SimulationError
    assert str(first.value).startswith("t = 0.000000 s: NonFiniteError: controller failing")
    assert str(later.value).startswith("t = 0.005000 s: NonFiniteError: controller failing")
    assert first.value.result is None
    assert later.value.result.status == "diverged"
    assert len(later.value.result.signals["t"]) == 5


def test_controller_exception_keeps_the_partial_result_and_the_time():
    with pytest.raises(SimulationError) as info:
        simulate("set1", Failing(0.05, "raise"), duration=0.1, backend="native")
    err = info.value
    assert (
        str(err) == "t = 0.050000 s: controller failing raised RuntimeError: lost the valve driver"
    )
    assert isinstance(err.__cause__, RuntimeError)
    r = err.result
    assert r.status == "diverged" and r.meta["message"] == str(err)
    assert len(r.signals["t"]) == 50 and r.signals["t"][-1] == pytest.approx(0.049)
    assert np.array_equal(r.signals["k"], np.arange(1.0, 51.0))
