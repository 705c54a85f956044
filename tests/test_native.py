"""Equivalence of the native backend (``exodyn._native``, C++/Pinocchio) with the Python
reference (``sim.loop.run_python``), and the backend registry (``sim.backends``).

What is compared, and the bounds asserted (measured values in docs/native_backend.md):

* Closed loop, the 12 combinations of the paper's controller sets (farc-c2-l1, farc-c1-l1,
  fsmc-c3-l1) and Sets 1-4, 0.5 s (Set 1 with farc-c1-l1, the worst, 2 s) with 2 RK4
  substeps per period (the same algorithm on both
  sides; the Python reference costs ~1.3 s per simulated second at 2 substeps, ~10 s at 20),
  plus one run at the default 20 substeps, a run with sensor noise, one with a payload change,
  one with a sampled (spline) human trajectory. Every logged signal s must satisfy
  ``max|s_native - s_python| <= 1e-9 * scale(s)`` with ``scale(s) = max|s_python|``, except
  the three loop errors z2 = x_2a - x_m, z3 = x_3a - dx_r and z4 = F_L - F_Ld. These are
  differences of nearly equal quantities (z2 ~ 1e-8 m out of x_e ~ 1 m): their absolute
  difference is set by the rounding of the operands, so for them ``scale`` is the peak of the
  operands (x_e[:, :2], dx_m, F_L). Bit-identity is impossible because NumPy's 3x3 products and
  solves go through OpenBLAS/LAPACK kernels (FMA, their own summation order) while the C++ side
  uses Eigen; the reference loop itself amplifies a 1-ulp change of one initial pressure to
  ~5e-10 of the peak valve command (C1), so this floor is a property of the loop, not of the
  port. Measured worst (2 s, 12 combinations): 5.6e-10 (u, u_cmd; C1), all other signals
  <= 2e-10; z2/z3/z4 vs their operands <= 3e-11 (vs their own peaks <= 2e-6). The differences
  do not grow with time (they are a stationary floor).
* Plant derivatives at random states: per physical block (F, velocity, acceleration, dP1, dP2)
  ``max|d_native - d_python| <= 1e-12 * max|d_python|`` (measured <= 1e-14).
* The regressor (f0, Y, Y_B) at random inputs: 1e-12 of each array's peak, against the
  Python reference and against the former native five-model path; the projection
  step: bit-identical (elementwise arithmetic only); each controller set stepped on recorded
  measurements (identical inputs, no plant in the loop): u and every signal to 1e-9 (z-rule
  as above; measured ~1e-13).
* Divergence: a run that drives the hip piston to its end stop and one whose pressure leaves
  [0, Ps + margin] stop with a SimulationError at the same time with the same message, with
  equal partial results.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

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
    VALVE_LIMIT,
    assert_equivalent,
    both,
    scenario,
)

from arc.base import Measurement  # noqa: E402
from arc.controller_set import PAPER_CONTROLLERS, ControllerSet  # noqa: E402
from arc.projection import Projection  # noqa: E402
from arc.regressor import ConstrainedRegressor  # noqa: E402
from exodyn.errors import (  # noqa: E402
    BackendUnavailableError,
    NonFiniteError,
    ParameterError,
    SimulationError,
)
from exodyn.interface import InterfaceParams  # noqa: E402
from exodyn.leg import LegParams, load_leg  # noqa: E402
from exodyn.trajectory import SampledTrajectory, SinusoidTrajectory  # noqa: E402
from sim import backends  # noqa: E402
from sim.api import simulate  # noqa: E402
from sim.loop import SIGNAL_NAMES, run_python  # noqa: E402
from sim.model.scenario import NoiseSpec, PayloadChange, load_scenario  # noqa: E402
from sim.model.setup import build_setup  # noqa: E402

_native = backends.load_native()


# ------------------------------------------------------------------------------ closed loop
# 0.5 s (500 periods, the start transient and the adaptation's first half second) for 11 of the
# 12 combinations; the worst one (C1's valve command, Set 1) over 2 s, where the differences
# stay at the floor they reach in the first period (they do not grow with time).
LONG_CLOSED_LOOP = ("set1", "farc-c1-l1")


@pytest.mark.parametrize("controller", PAPER_CONTROLLERS)
@pytest.mark.parametrize("set_name", SETS)
def test_closed_loop_matches_python(set_name, controller):
    duration = 2.0 if (set_name, controller) == LONG_CLOSED_LOOP else 0.5
    n = round(duration / 1e-3) + 1
    ref, nat = both(scenario(set_name, duration), controller)
    assert ref.status == "complete"
    assert ref.signals["t"].shape == (n,)
    assert nat.signals["theta_q"].shape == ((n, 0) if "c1" in controller else (n, 9))
    assert_equivalent(ref, nat)


@pytest.mark.parametrize(
    ("set_name", "controller", "interface", "duration"),
    [
        ("set1", "farc-c2-l1", "paper", 0.5),
        ("set1", "farc-c1-l1", "paper", 0.5),
        ("set1", "fsmc-c3-l1", "paper", 0.5),
        ("set2", "farc-c2-l1", "paper", 0.5),
        ("set3", "fsmc-c3-l1", "paper", 0.5),
        ("set4", "farc-c1-l1", "paper", 0.5),
        ("set1", "farc-c2-l1", "cuff", 0.5),
    ],
)
def test_rk45_closed_loop_matches_python(set_name, controller, interface, duration):
    """The default integrator: the same step decisions (accepted, rejected, evaluations) and
    the same signals to 1e-9 on both backends."""
    sc = load_scenario(set_name).with_duration(duration)
    ref, nat = both(sc, controller, integrator="rk45", interface=interface)
    assert ref.status == nat.status == "complete"
    assert ref.meta["integrator"] == nat.meta["integrator"] == "rk45"
    assert nat.meta["integrator_stats"] == ref.meta["integrator_stats"]
    # the counters add up (sim/loop/integrator.py): one evaluation at the start of each period
    # plus 6 per attempted step, and at least one accepted step per period
    stats, periods = ref.meta["integrator_stats"], len(ref.signals["t"]) - 1
    assert stats["evaluations"] == periods + 6 * (stats["accepted"] + stats["rejected"]), stats
    assert stats["accepted"] >= periods, stats
    assert_equivalent(ref, nat)


def test_rk45_realistic_plant_matches_python():
    """The default integrator on the 14-entry state of the realistic plant (docs/design.md §7):
    the spool's states (V, V/s) enter the error norm; the same step decisions and the same
    signals, x_v included, to 1e-9 on both backends."""
    sc = load_scenario("set1").with_duration(0.1)
    ref, nat = both(sc, "farc-c2-l1", integrator="rk45", interface="cuff", hydraulics="realistic")
    assert ref.status == nat.status == "complete"
    assert tuple(ref.signals) == (*SIGNAL_NAMES, "F_f", "x_v")
    assert nat.meta["integrator_stats"] == ref.meta["integrator_stats"]
    assert_equivalent(ref, nat)
    spool = float(np.max(np.abs(ref.signals["x_v"] - nat.signals["x_v"])))
    assert spool <= 1e-9 * VALVE_LIMIT


def test_default_substeps_match_python():
    sc = load_scenario("set3").with_duration(0.15)
    assert sc.substeps == 20
    ref, nat = both(sc, "farc-c2-l1")
    assert_equivalent(ref, nat)


def test_noise_run_matches_python():
    noise = NoiseSpec(force=1e-5, position=1e-6, velocity=1e-4, pressure=1e3, seed=7)
    sc = scenario("set1", 0.3, noise=noise)
    ref, nat = both(sc, "fsmc-c3-l1")
    assert_equivalent(ref, nat)
    quiet = backends.run_native(build_setup(scenario("set1", 0.3), "fsmc-c3-l1"))
    assert not np.array_equal(quiet.signals["u"], nat.signals["u"])  # the noise is applied


def test_noise_samples_are_the_per_sample_draws():
    sc = scenario("set1", 0.01, noise=NoiseSpec(force=1.0, seed=3))
    rng = np.random.default_rng(3)
    expected = np.array([rng.standard_normal(12) for _ in range(11)])
    np.testing.assert_array_equal(backends.noise_samples(sc, 10), expected)
    assert backends.noise_samples(scenario("set1", 0.01), 10) is None


def test_payload_change_matches_python():
    sc = scenario("set2", 0.3, payload_changes=(PayloadChange(0.1, 6.0), PayloadChange(0.2, 0.0)))
    ref, nat = both(sc, "farc-c2-l1")
    assert_equivalent(ref, nat)
    plain = backends.run_native(build_setup(scenario("set2", 0.3), "farc-c2-l1"), integrator="rk4")
    k = 100  # t = 0.1 s: the change acts from this sample on
    np.testing.assert_array_equal(plain.signals["u"][: k + 1], nat.signals["u"][: k + 1])
    assert not np.allclose(plain.signals["tau_ez"][k + 5 :], nat.signals["tau_ez"][k + 5 :])


def test_sampled_trajectory_matches_python():
    base = load_scenario("set1")
    t = np.linspace(-0.05, 0.4, 46)
    x_h = np.column_stack([base.human.evaluate(ti)[0] for ti in t]).T
    x_h[:, 0] += 0.002 * np.sin(9.0 * t)
    human = SampledTrajectory(t, x_h, source="test")
    sc = scenario("set1", 0.45, human=human)  # crosses the last sample: held afterwards
    ref, nat = both(sc, "farc-c1-l1")
    assert_equivalent(ref, nat)


# ------------------------------------------------------------------------------ divergence
def _diverge(sc, controller: str, run):
    # the packaged gains (the paper's workspace): these postures leave that workspace, and the
    # rule over their own one (up to the knee's singularity) would give 12x larger gains
    gains = build_setup("set3", controller).gains
    with pytest.raises(SimulationError) as info:
        run(build_setup(sc, controller, gains=gains))
    return info.value


@pytest.mark.parametrize(
    ("amplitude", "omega", "signal_name"),
    [(0.8, 1.0, "hip piston"), (1.0, 3.0, "pressure P1_hip")],
)
def test_divergence_same_time_and_signal(amplitude, omega, signal_name):
    posture = SinusoidTrajectory(
        offset=(-1.559,), amplitude=((amplitude,),), omega=(omega,), phase=(0.0,)
    )
    sc = scenario("set3", 1.0, posture=posture)
    e_py = _diverge(sc, "farc-c2-l1", run_python)
    e_nat = _diverge(sc, "farc-c2-l1", backends.run_native)
    assert signal_name in str(e_py)
    assert str(e_nat) == str(e_py)
    assert e_nat.result.status == e_py.result.status == "diverged"
    assert e_nat.result.meta["message"] == str(e_py)
    assert_equivalent(e_py.result, e_nat.result)


def test_failure_reports_map_to_the_reference_exceptions():
    setup = build_setup(scenario("set1", 0.01), "farc-c2-l1")
    ctrl = ControllerSet(
        "farc-c2-l1",
        setup.nominal_leg,
        setup.nominal_hydraulics,
        setup.interface,
        setup.gains,
        1e-3,
    )
    x0 = setup.plant.initial_state(0.0)
    out = setup.plant.outputs(0.0, x0)
    m = Measurement(0.0, out.force_xy, out.tau_ez, out.q, out.dq, out.p1, out.p2)
    ctrl.initialise(m)
    bad = m._replace(t=0.001, force_xy=np.array([np.nan, 1.0]))
    with pytest.raises(NonFiniteError) as ref:
        ctrl.step(bad)
    report = {
        "kind": "measurement",
        "name": "force_xy",
        "t": 0.001,
        "index": -1,
        "values": np.array([np.nan, 1.0]),
        "message": "",
    }
    mapped = backends.failure_exception(setup, report)
    assert isinstance(mapped, NonFiniteError) and str(mapped) == str(ref.value)
    sim = _native.Simulator(backends.native_config(setup))
    with pytest.raises(RuntimeError, match="measurement force_xy"):
        sim.controller_step(0.001, np.array([np.nan, 1.0]), m.tau_ez, m.q, m.dq, m.p1, m.p2)
    x = x0.copy()
    x[7] = -5.0
    with pytest.raises(SimulationError) as ref_state:
        setup.plant.check_state(0.25, x)
    report = {"kind": "state", "t": 0.25, "values": x, "message": "", "index": -1, "name": ""}
    assert str(backends.failure_exception(setup, report)) == str(ref_state.value)
    with pytest.raises(RuntimeError, match="pressure P1_hip"):
        sim.check_state(0.25, x)


def test_bad_start_raises_the_reference_error():
    # 1/K = 1e-7 m/N is below the compliance bounds of theta_F: ControllerSet.initialise fails
    stiff = InterfaceParams(stiffness=(1e7, 1e7))
    sc = scenario("set1", 0.01)
    with pytest.raises(ParameterError) as ref:
        run_python(build_setup(sc, "farc-c2-l1", interface=stiff))
    with pytest.raises(ParameterError) as nat:
        backends.run_native(build_setup(sc, "farc-c2-l1", interface=stiff))
    assert "theta_F[0]" in str(ref.value) and str(nat.value) == str(ref.value)


# ------------------------------------------------------------------------------ pieces
@pytest.mark.parametrize("set_name", SETS)
def test_plant_derivatives_at_random_states(set_name):
    setup = build_setup(load_scenario(set_name), "farc-c2-l1")
    sim = _native.Simulator(backends.native_config(setup))
    plant = setup.plant
    x0 = plant.initial_state(0.0)
    rng = np.random.default_rng(sum(map(ord, set_name)))
    worst = np.zeros(5)
    for _ in range(200):
        x = x0.copy()
        x[0:2] = rng.normal(scale=1e-3, size=2)
        x[2:4] += rng.normal(scale=0.01, size=2)
        x[4:6] = rng.normal(scale=0.1, size=2)
        x[6:10] = rng.uniform(0.5e6, 9.5e6, 4)
        u = rng.uniform(-10.0, 10.0, 2)
        t = float(rng.uniform(0.0, 10.0))
        ref = plant.derivatives(t, x, u)
        nat = sim.derivatives(t, x, u)
        for j in range(5):
            blk = slice(2 * j, 2 * j + 2)
            scale = np.max(np.abs(ref[blk]))
            worst[j] = max(worst[j], np.max(np.abs(ref[blk] - nat[blk])) / scale)
        out = plant.outputs(t, x, u)
        nat_out = sim.outputs(t, x, u)
        for field in (
            "x_e",
            "dx_e",
            "q",
            "x_h",
            "dx_h",
            "force_xy",
            "p1",
            "p2",
            "cylinder_force",
            "piston_position",
            "ddx_ez",
        ):
            np.testing.assert_array_equal(nat_out[field], getattr(out, field), err_msg=field)
        np.testing.assert_allclose(nat_out["dq"], out.dq, rtol=0, atol=1e-14)
        assert abs(nat_out["tau_ez"] - out.tau_ez) <= DERIVATIVE_TOL * abs(out.tau_ez)
    assert np.all(worst <= DERIVATIVE_TOL), worst


@pytest.mark.parametrize("payload", [0.0, 3.5])
def test_regressor_at_random_inputs(payload):
    leg = load_leg(params=LegParams(added_payload_mass=payload))
    setup = build_setup(scenario("set1", 0.01), "farc-c2-l1", leg=leg)
    sim = _native.Simulator(backends.native_config(setup))
    reg = ConstrainedRegressor(leg)
    np.testing.assert_array_equal(sim.beta_nominal(), reg.beta_nominal)
    rng = np.random.default_rng(11)
    q0 = leg.inverse_kinematics(np.array([-0.0499, 1.0869, -1.559]))
    for _ in range(100):
        q = q0 + rng.normal(scale=0.1, size=3)
        dq = rng.normal(scale=0.5, size=3)
        dx_r = rng.normal(scale=0.05, size=2)
        ddx_r = rng.normal(scale=0.5, size=2)
        ref = reg.evaluate(q, dq, dx_r, ddx_r)
        nat = sim.regressor(q, dq, dx_r, ddx_r)
        old = sim.regressor(q, dq, dx_r, ddx_r, reference=True)
        for name, a, b, c in zip(("f0", "Y", "Y_B"), ref, nat, old, strict=True):
            assert b.shape == a.shape == c.shape
            assert np.max(np.abs(a - b)) <= DERIVATIVE_TOL * np.max(np.abs(a)), name
            # the one-pass regressor against the five-model path it replaced (with dx_ez =
            # ddx_ez = 0 the columns of m c_x, m c_y and I_zz vanish; the differenced path
            # leaves ~1e-14 of the peak in them, the one-pass path ~1e-16)
            assert np.max(np.abs(c - b)) <= DERIVATIVE_TOL * np.max(np.abs(c)), name


def test_projection_step_is_bit_identical():
    rng = np.random.default_rng(5)
    for n in (2, 4, 9):
        for _ in range(200):
            lo = rng.uniform(-2.0, 0.0, n)
            hi = lo + rng.uniform(0.0, 3.0, n)
            rate = rng.choice([0.0, 1e-3, 1.0, 1e3, 1e300], n)
            theta = rng.uniform(lo, hi)
            at = rng.random(n) < 0.3  # some estimates on a bound
            theta[at] = np.where(rng.random(at.sum()) < 0.5, lo[at], hi[at])
            tau = rng.normal(scale=10.0 ** rng.integers(-3, 300), size=n)
            dt = float(rng.choice([1e-4, 1e-3, 0.05]))
            ref = Projection(lower=lo, upper=hi, rate=rate).step(theta, tau, dt)
            nat = _native.projection_step(theta, tau, dt, lo, hi, rate)
            np.testing.assert_array_equal(nat, ref)
    with pytest.raises(ValueError, match=r"tau\[1\] = nan must be finite"):
        _native.projection_step(
            np.zeros(2), np.array([0.0, np.nan]), 1e-3, -np.ones(2), np.ones(2), np.ones(2)
        )
    with pytest.raises(ValueError, match="outside its bounds"):
        _native.projection_step(
            np.full(2, 2.0), np.zeros(2), 1e-3, -np.ones(2), np.ones(2), np.ones(2)
        )


@pytest.mark.parametrize("controller", PAPER_CONTROLLERS)
def test_controller_steps_on_recorded_measurements(controller):
    noise = NoiseSpec(force=1e-5, position=1e-6, velocity=1e-4, pressure=1e3, seed=1)
    sc = scenario("set3", 0.1)
    rec = run_python(build_setup(sc, controller)).signals
    setup = build_setup(sc, controller)
    ctrl = ControllerSet(
        controller, setup.nominal_leg, setup.nominal_hydraulics, setup.interface, setup.gains, sc.dt
    )
    sim = _native.Simulator(backends.native_config(setup))
    rng = np.random.default_rng(noise.seed)
    n = len(rec["t"])
    u_py, u_nat = np.empty((n, 2)), np.empty((n, 2))
    sig_py = {k: [] for k in ctrl.signals()}
    sig_nat = {k: [] for k in ctrl.signals()}
    for k in range(n):
        w = rng.standard_normal(12)  # measurements off the recorded run: arbitrary inputs
        m = Measurement(
            float(rec["t"][k]),
            rec["F_hm"][k] + noise.force * w[0:2],
            float(rec["tau_ez"][k]),
            rec["q"][k] + noise.position * w[2:5],
            rec["dq"][k] + noise.velocity * w[5:8],
            rec["P1"][k] + noise.pressure * w[8:10],
            rec["P2"][k] + noise.pressure * w[10:12],
        )
        if k == 0:
            ctrl.initialise(m)
            sim.controller_initialise(*m)
        u_py[k] = ctrl.step(m)
        u_nat[k] = sim.controller_step(*m)
        for key, v in ctrl.signals().items():
            sig_py[key].append(v)
        for key, v in sim.controller_signals().items():
            sig_nat[key].append(v)
    ref = {k: np.asarray(v, dtype=float).reshape(n, -1) for k, v in sig_py.items()}
    nat = {k: np.asarray(v, dtype=float).reshape(n, -1) for k, v in sig_nat.items()}
    ref["u"], nat["u"] = u_py, u_nat
    for name in ref:
        a, b = ref[name], nat[name]
        assert a.shape == b.shape, name
        if a.size == 0:
            continue
        scale = np.max(np.abs(a))
        if name == "z2":
            scale = max(scale, np.max(np.abs(rec["x_e"][:, :2])))
        if name in ("z3",):
            scale = max(scale, np.max(np.abs(ref["dx_m"])))
        if name == "z4":
            scale = max(scale, np.max(np.abs(rec["F_L"])))
        assert np.max(np.abs(a - b)) <= TOL * scale, name


# ------------------------------------------------------------------------------ registry
def test_registry_and_default_backend():
    assert backends.available_backends() == ("python", "native")
    assert backends.default_backend() == "native"
    assert backends.native_available() == (True, "")
    result = simulate(scenario("set1", 0.02))
    assert result.backend == "native" and result.status == "complete"
    assert simulate(scenario("set1", 0.02), backend="python").backend == "python"
    with pytest.raises(ParameterError, match="unknown backend"):
        backends.run_backend("gpu", build_setup(scenario("set1", 0.01), "farc-c2-l1"))
    with pytest.raises(ParameterError, match="integrates with .rk45. or .rk4."):
        simulate(scenario("set1", 0.01), backend="native", integrator="radau")


def test_missing_extension_says_why_and_how(monkeypatch):
    monkeypatch.setitem(sys.modules, "exodyn._native", None)  # import fails
    ok, reason = backends.native_available()
    assert not ok
    assert "exodyn._native" in reason and "pip install ." in reason
    assert "pip install --no-build-isolation -e ." in reason
    assert backends.default_backend() == "python"
    assert backends.available_backends() == ("python",)
    with pytest.raises(BackendUnavailableError, match="pip install"):
        simulate(scenario("set1", 0.01), backend="native")


def test_progress_and_interrupt():
    setup = build_setup(scenario("set1", 0.6), "farc-c1-l1")
    full = backends.run_native(setup)
    calls = []
    backends.run_native(setup, progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (600, 600) and calls[0] == (backends.PROGRESS_CHUNK, 600)

    def stop(k, n):
        raise KeyboardInterrupt

    part = backends.run_native(setup, progress=stop)
    n = backends.PROGRESS_CHUNK + 0
    assert part.status == "interrupted"
    assert part.meta["message"] == f"interrupted by the user at t = {n * 1e-3:.3f} s"
    for name in SIGNAL_NAMES:
        np.testing.assert_array_equal(part.signals[name], full.signals[name][:n])


@pytest.mark.skipif(os.name != "posix", reason="needs SIGINT to the own process")
def test_ctrl_c_during_one_native_call():
    setup = build_setup(load_scenario("set1").with_duration(60.0), "farc-c2-l1")
    # Python's own Ctrl-C handler (another test or library may have replaced it)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(1.0, os.kill, args=(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        result = backends.run_native(setup)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    assert result.status == "interrupted"
    n = len(result.signals["t"])
    assert 0 < n < 60001
    assert all(len(v) == n for v in result.signals.values())
