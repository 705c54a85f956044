"""A controller of the user's own (arc.Controller) in the step loop, on both backends.

Oracles:

* The same Python code given as an object: ``controller=setup.controller_set()`` on the Python
  backend must give exactly (bit for bit) the run of the name, on Sets 1-4 (0.5 s).
* A second implementation of the plant: the native plant (``exodyn._native.PlantStepper``)
  with the Python controller set must equal the named Python-reference run to 1e-9 of each
  signal's peak (the rule of tests/conftest.py: the loop errors z2, z3, z4 on the scale of
  their operands, u and u_cmd on the valve's full scale), on Sets 1-4 (0.5 s, one paper set each,
  2 RK4 substeps as in tests/test_native.py).
* Behaviour as for the built-in sets: the valve limit (a command beyond it is applied
  saturated, logged unsaturated, counted by the metrics' saturation time), the divergence
  checks (same error and time on both backends, partial result), Ctrl-C (partial result
  equal to the start of the full run), errors naming what is wrong in a bad object.
* The logged signals keep the controller's names and shapes through save/load, metrics,
  plots and the 3-D view.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import signal_differences

import arc
from arc.base import Measurement
from exodyn.errors import NonFiniteError, ParameterError, ShapeError, SimulationError
from sim import backends
from sim.api import run, simulate
from sim.loop import SIGNAL_NAMES, run_python
from sim.model.scenario import NoiseSpec, PayloadChange, load_scenario
from sim.model.setup import build_setup
from sim.results.result import SimulationResult

NATIVE = backends.native_available()[0]
needs_native = pytest.mark.skipif(not NATIVE, reason="the native extension is not built")

TOL = 1e-9
VALVE_LIMIT = 10.0
# Sets 1-4, each with one of the paper's controller sets
NAMED_HORIZON = 0.5  # s: 500 control periods, the start transient included
SET_CONTROLLERS = [
    ("set1", "farc-c2-l1"),
    ("set2", "farc-c2-l1"),
    ("set3", "farc-c1-l1"),
    ("set4", "fsmc-c3-l1"),
]


def scenario(name: str, duration: float, substeps: int = 2, **changes):
    sc = load_scenario(name).with_duration(duration)
    return dataclasses.replace(sc, substeps=substeps, **changes)


def relative_differences(ref: dict, other: dict) -> dict[str, float]:
    """max|other - ref| / scale per signal (the rule of tests/conftest.py)."""
    return signal_differences(ref, other, VALVE_LIMIT)


class HoldPD:
    """A PD on the joint angles to the valves (docs/extending.md), with signals of several
    shapes; ``nan_at``/``interrupt_at``/``gain``: misbehaviour for the tests."""

    name = "hold-pd"

    def __init__(self, gain=200.0, nan_at=None, interrupt_at=None, bias=(0.0, 0.0)):
        self.gain = gain
        self.nan_at = nan_at
        self.interrupt_at = interrupt_at
        self.bias = np.asarray(bias, dtype=float)
        self.calls = 0

    def initialise(self, m):
        self.q0 = np.array(m.q[1:], dtype=float)
        self.e = np.zeros(2)
        self.k = 0

    def step(self, m):
        self.k += 1
        self.calls += 1
        if self.interrupt_at is not None and m.t >= self.interrupt_at - 1e-12:
            raise KeyboardInterrupt
        self.e = m.q[1:] - self.q0
        u = -np.array([-1.0, 1.0]) * (self.gain * self.e + 5.0 * m.dq[1:]) + self.bias
        if self.nan_at is not None and m.t >= self.nan_at - 1e-12:
            u[:] = np.nan
        return u

    def signals(self):
        return {
            "joint_error": self.e.copy(),
            "steps": float(self.k),
            "outer": np.outer(self.e, [1.0, 2.0, 3.0]),
        }


# ------------------------------------------------------------------------------ protocol
def test_protocol_implementations():
    setup = build_setup(scenario("set1", 0.01), "farc-c2-l1")
    assert isinstance(setup.controller_set(), arc.Controller)
    assert isinstance(HoldPD(), arc.Controller)
    assert not isinstance(object(), arc.Controller)
    assert arc.controller_name(HoldPD()) == "hold-pd"
    assert arc.controller_name(object()) == "object"


@pytest.fixture(scope="module")
def named_runs():
    """The named Python-reference runs of Sets 1-4, 0.5 s (shared by the two tests below), on
    fixed-step RK4 (2 substeps: 8 derivatives per period; rk45 takes two steps per period here,
    13): the comparisons below run the same integrator on both sides."""
    return {
        s: run_python(build_setup(scenario(s, NAMED_HORIZON), name), integrator="rk4")
        for s, name in SET_CONTROLLERS
    }


def test_object_runs_exactly_as_the_name_python_backend_bit_identical(named_runs):
    for set_name, name in SET_CONTROLLERS:
        sc = scenario(set_name, NAMED_HORIZON)
        named = named_runs[set_name]
        setup = build_setup(sc, name)
        obj = run_python(build_setup(sc, setup.controller_set()), integrator="rk4")
        assert named.status == obj.status == "complete"
        assert obj.controller == named.controller == name
        assert list(obj.signals) == list(named.signals) == list(SIGNAL_NAMES)
        for k, a in named.signals.items():
            assert obj.signals[k].dtype == a.dtype and obj.signals[k].shape == a.shape, k
            np.testing.assert_array_equal(obj.signals[k], a, err_msg=f"{set_name} {k}")
        assert obj.parameters == named.parameters and obj.meta.keys() == named.meta.keys()


@needs_native
def test_native_plant_with_python_controller_matches_the_python_reference(named_runs):
    worst = {}
    for set_name, name in SET_CONTROLLERS:
        sc = scenario(set_name, NAMED_HORIZON)
        ref = named_runs[set_name]
        setup = build_setup(sc, name)
        nat = backends.run_native_plant(setup, controller=setup.controller_set(), integrator="rk4")
        assert nat.backend == "native" and nat.status == "complete"
        assert list(nat.signals) == list(ref.signals)
        assert nat.parameters == ref.parameters
        np.testing.assert_array_equal(nat.signals["t"], ref.signals["t"])
        diff = relative_differences(ref.signals, nat.signals)
        bad = {k: v for k, v in diff.items() if not v <= TOL}
        assert not bad, f"{set_name}: beyond {TOL:g}: {bad}"
        worst[set_name] = max(diff.values())
    print("worst relative difference per set:", {k: f"{v:.1e}" for k, v in worst.items()})


@needs_native
def test_native_plant_noise_and_payload_change_match_the_reference():
    noise = NoiseSpec(force=1e-5, position=1e-6, velocity=1e-4, pressure=1e3, seed=7)
    sc = scenario("set2", 0.3, noise=noise, payload_changes=(PayloadChange(0.1, 6.0),))
    ref = run_python(build_setup(sc, "farc-c2-l1"))
    setup = build_setup(sc, "farc-c2-l1")
    nat = run(build_setup(sc, setup.controller_set()), backend="native")
    diff = relative_differences(ref.signals, nat.signals)
    assert max(diff.values()) <= TOL, diff
    assert nat.parameters == ref.parameters  # the leg the run ended with (the payload)


@needs_native
def test_own_controller_both_backends_and_twice():
    pd = HoldPD()
    # Set 3 (moving back): the joints move, so that q - q(0) is not a rounding-level signal
    setup = build_setup(scenario("set3", 0.3), pd)
    ref = run(setup, backend="python")
    nat = run(setup, backend="native")
    again = run(setup, backend="native")
    assert ref.controller == nat.controller == "hold-pd"
    assert list(nat.signals) == [
        *[k for k in SIGNAL_NAMES if k in ref.signals],
        "joint_error",
        "steps",
        "outer",
    ]
    assert nat["outer"].shape == (301, 2, 3) and nat["steps"].shape == (301,)
    np.testing.assert_array_equal(nat["steps"], np.arange(1, 302))  # one step per period
    np.testing.assert_array_equal(nat["u_cmd"], nat["u"])  # within the limit: not saturated
    diff = relative_differences(ref.signals, nat.signals)
    assert max(v for k, v in diff.items() if k != "steps") <= TOL, diff
    for k, a in nat.signals.items():
        np.testing.assert_array_equal(again.signals[k], a)  # initialise resets the object


# ------------------------------------------------------------------------------ the loop's rules
@needs_native
@pytest.mark.parametrize("backend", ["python", "native"])
def test_valve_limit_as_for_the_built_in_sets(backend):
    pd = HoldPD(bias=(0.0, 30.0))  # hip valve asked 30 V: beyond the 10 V limit
    result = simulate(scenario("set1", 0.05), controller=pd, backend=backend)
    assert np.all(np.abs(result["u"]) <= VALVE_LIMIT)
    assert np.all(result["u"][:, 1] == VALVE_LIMIT)
    assert np.all(result["u_cmd"][:, 1] > 20.0)
    np.testing.assert_array_equal(result["u"][:, 1], np.clip(result["u_cmd"][:, 1], -10, 10))
    metrics = result.metrics()
    assert metrics.hip_valve.saturation_time == pytest.approx(0.05)
    assert metrics.knee_valve.saturation_time == 0.0
    assert metrics.hip_valve.command_max > 20.0


@needs_native
def test_non_finite_command_diverges_on_both_backends_with_the_same_error():
    errors = {}
    for backend in ("python", "native"):
        with pytest.raises(SimulationError, match="non-finite valve command") as info:
            simulate(scenario("set1", 0.2), controller=HoldPD(nan_at=0.1), backend=backend)
        errors[backend] = info.value
    e_py, e_nat = errors["python"], errors["native"]
    assert str(e_py) == str(e_nat)
    assert str(e_py).startswith("t = 0.100000 s: NonFiniteError: controller hold-pd produced")
    assert isinstance(e_py.__cause__, NonFiniteError)
    assert e_py.result.status == e_nat.result.status == "diverged"
    assert len(e_py.result["t"]) == len(e_nat.result["t"]) == 100  # samples before t = 0.1 s
    assert len(e_py.result["joint_error"]) == 100


@needs_native
def test_state_divergence_on_both_backends_same_time_and_signal():
    errors = {}
    for backend in ("python", "native"):
        # a hip valve held open drives the piston to its end stop
        # (fixed-step RK4, 2 substeps, on both: the backends' step decisions are the same by
        # construction; rk45 near the failure costs the Python side 6x more)
        with pytest.raises(SimulationError, match="end stop|pressure") as info:
            simulate(
                scenario("set1", 2.0),
                controller=HoldPD(gain=0.0, bias=(0.0, 10.0)),
                backend=backend,
                integrator="rk4",
            )
        errors[backend] = info.value
    assert str(errors["python"]) == str(errors["native"])
    r_py, r_nat = errors["python"].result, errors["native"].result
    assert r_py.status == r_nat.status == "diverged"
    assert len(r_py["t"]) == len(r_nat["t"]) > 10
    diff = relative_differences(r_py.signals, r_nat.signals)
    assert max(v for k, v in diff.items() if k != "steps") <= TOL


@needs_native
@pytest.mark.parametrize("backend", ["python", "native"])
def test_ctrl_c_gives_the_partial_result(backend):
    full = simulate(scenario("set1", 0.2), controller=HoldPD(), backend=backend)
    part = simulate(scenario("set1", 0.2), controller=HoldPD(interrupt_at=0.05), backend=backend)
    assert part.status == "interrupted"
    assert part.meta["message"] == "interrupted by the user at t = 0.050 s"
    assert set(part.signals) == set(full.signals)
    for k, a in part.signals.items():
        assert len(a) == 50
        np.testing.assert_array_equal(a, full.signals[k][:50])


# ------------------------------------------------------------------------------ bad objects
class NoSignals:
    def initialise(self, m):
        pass

    def step(self, m):
        return np.zeros(2)


class Returns:
    """A controller whose step returns ``value`` and whose signals are ``signals``."""

    def __init__(self, value, signals=None, later=None):
        self.value, self._signals, self.later, self.k = value, signals or {}, later, 0

    def initialise(self, m):
        self.k = 0

    def step(self, m):
        self.k += 1
        return self.value

    def signals(self):
        if self.later is not None and self.k > 2:
            return self.later
        return self._signals


def test_missing_method_is_named():
    with pytest.raises(ParameterError, match=r"NoSignals .*no method 'signals'"):
        build_setup(scenario("set1", 0.01), NoSignals())
    with pytest.raises(ParameterError, match=r"no method 'initialise', 'step', 'signals'"):
        simulate(scenario("set1", 0.01), controller=object(), backend="python")


@pytest.mark.parametrize("backend", ["python", "native"] if NATIVE else ["python"])
def test_bad_commands_and_signals_are_named(backend):
    sc = scenario("set1", 0.01)
    with pytest.raises(ShapeError, match=r"Returns.step returned an array of shape \(3,\)"):
        simulate(sc, controller=Returns(np.zeros(3)), backend=backend)
    with pytest.raises(ShapeError, match=r"Returns.step returned 'open'"):
        simulate(sc, controller=Returns("open"), backend=backend)
    with pytest.raises(ParameterError, match=r"signal 'q', which is a logged plant signal"):
        simulate(sc, controller=Returns(np.zeros(2), {"q": np.zeros(3)}), backend=backend)
    with pytest.raises(ParameterError, match=r"name 'bad name'"):
        simulate(sc, controller=Returns(np.zeros(2), {"bad name": 1.0}), backend=backend)
    with pytest.raises(ShapeError, match=r"\['a'\] has shape \(3,\) .* shape \(2,\) in the first"):
        ctrl = Returns(np.zeros(2), {"a": np.zeros(2)}, later={"a": np.zeros(3)})
        simulate(sc, controller=ctrl, backend=backend)
    with pytest.raises(ParameterError, match=r"returned a list .* must return a mapping"):
        simulate(sc, controller=Returns(np.zeros(2), [1.0]), backend=backend)  # type: ignore[arg-type]


def test_controller_set_of_an_object_setup_is_refused():
    setup = build_setup(scenario("set1", 0.01), HoldPD())
    assert setup.controller_name == "hold-pd"
    with pytest.raises(ParameterError, match="controller object hold-pd"):
        setup.controller_set()


# ------------------------------------------------------------------------------ results
def test_signals_saved_reloaded_and_used_like_the_built_in_ones(tmp_path):
    from sim.results.plotting import plot_result
    from sim.view.run import Run

    result = simulate(scenario("set1", 0.1), controller=HoldPD(), backend="python")
    folder = result.save(tmp_path / "pd")
    loaded = SimulationResult.load(folder)
    assert list(loaded.signals) == list(result.signals)
    for k, a in result.signals.items():
        assert loaded[k].shape == a.shape
        np.testing.assert_array_equal(loaded[k], a)
    assert loaded.controller == "hold-pd"
    header = (folder / "signals.csv").read_text().splitlines()[0].split(",")
    assert "joint_error_1" in header and "steps" in header and "outer_2_3" in header
    assert loaded.metrics().as_dict() == result.metrics().as_dict()
    # metrics from the logged signals themselves (independent of the result's code)
    t, fx = result["t"], result["F_hm"][:, 0]
    assert result.metrics().x.max == pytest.approx(float(np.max(np.abs(fx))), rel=0, abs=0)
    assert result.metrics().duration == pytest.approx(t[-1] - t[0])
    fig = plot_result(loaded, show=False)
    assert fig is not None
    view = Run(loaded)
    assert len(view.t) == len(result["t"])


def test_measurement_is_what_the_controller_sees():
    seen = []

    class Spy(HoldPD):
        def step(self, m):
            assert isinstance(m, Measurement)
            seen.append(m)
            return super().step(m)

    result = simulate(scenario("set1", 0.02), controller=Spy(), backend="python")
    assert len(seen) == 21
    np.testing.assert_array_equal(np.array([m.q for m in seen]), result["q"])
    np.testing.assert_array_equal(np.array([m.force_xy for m in seen]), result["F_hm"])
    assert [m.t for m in seen] == list(result["t"])


def test_object_with_the_radau_integrator_is_the_named_run():
    sc = scenario("set1", 0.01)
    named = run_python(build_setup(sc, "farc-c2-l1"), integrator="radau")
    setup = build_setup(sc, "farc-c2-l1")
    obj = run_python(build_setup(sc, setup.controller_set()), integrator="radau")
    assert obj.meta["integrator"] == "radau"
    for k, a in named.signals.items():
        np.testing.assert_array_equal(obj.signals[k], a)
    with pytest.raises(ParameterError, match="integrates with .rk45. or .rk4."):
        run(build_setup(sc, HoldPD()), backend="native", integrator="radau")


# ------------------------------------------------------------------------------ reliability
def test_non_finite_first_command_is_the_divergence_of_a_later_step():
    with pytest.raises(SimulationError, match="non-finite valve command") as info:
        simulate(scenario("set1", 0.05), controller=HoldPD(nan_at=0.0), backend="python")
    e = info.value
    assert str(e).startswith("t = 0.000000 s: NonFiniteError: controller hold-pd produced")
    assert isinstance(e.__cause__, NonFiniteError)
    assert e.result is None  # nothing was logged before the first command


class Raises(HoldPD):
    """HoldPD whose 50th step raises a RuntimeError of its own."""

    def step(self, m):
        if self.k == 49:
            raise RuntimeError("boom")
        return super().step(m)


def test_controller_exception_is_a_divergence_with_the_partial_result_and_time():
    with pytest.raises(SimulationError) as info:
        simulate(scenario("set1", 0.1), controller=Raises(), backend="python")
    e = info.value
    assert str(e) == "t = 0.049000 s: controller hold-pd raised RuntimeError: boom"
    assert isinstance(e.__cause__, RuntimeError)
    assert e.result.status == "diverged" and e.result.meta["message"] == str(e)
    assert len(e.result["t"]) == 49 and e.result["t"][-1] == pytest.approx(0.048)
    full = simulate(scenario("set1", 0.1), controller=HoldPD(), backend="python")
    for k, v in e.result.signals.items():
        assert np.array_equal(v, full[k][:49]), k


class TakesDt(HoldPD):
    def initialise(self, m, dt):
        super().initialise(m)
        self.dt = dt


class TakesKwargs(HoldPD):
    def initialise(self, m, **kwargs):
        super().initialise(m)
        self.kwargs = kwargs


def test_the_sampling_time_is_given_at_initialise():
    sc = dataclasses.replace(scenario("set1", 0.02), dt=5e-4)
    a, b, c = TakesDt(), TakesKwargs(), HoldPD()
    for ctrl in (a, b, c):
        simulate(sc, controller=ctrl, backend="python")
    assert a.dt == 5e-4 and b.kwargs == {"dt": 5e-4}
    assert arc.base.takes_sampling_time(a) and not arc.base.takes_sampling_time(c)


def test_arm_signs_are_the_packaged_cylinders_moment_arms():
    from exodyn.hydraulics import Cylinder, load_hydraulic_params

    hp = load_hydraulic_params()
    arms = [Cylinder(m, hp).moment_arm(m.q_mid) for m in (hp.knee, hp.hip)]
    assert tuple(float(np.sign(a)) for a in arms) == arc.base.ARM_SIGNS


def test_plot_shows_what_the_result_holds(tmp_path):
    r = simulate(scenario("set1", 0.05), controller=HoldPD(), backend="python")
    fig = r.plot(tmp_path / "own.png")
    visible = [ax for ax in fig.axes if ax.get_visible()]
    titles = [ax.get_title() for ax in visible]
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert not any("not logged" in t for t in texts)
    assert all(ax.lines for ax in visible)  # no empty panel
    assert "Estimates of 1/K" not in titles  # theta_F is the controller sets' signal
    for own in ("joint_error", "steps", "outer"):
        assert f"{own} (controller)" in titles
    outer = visible[titles.index("outer (controller)")]
    assert len(outer.lines) == 6  # (2, 3) per sample: every column drawn
