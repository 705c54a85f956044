"""Tests of the Ziegler-Nichols tuning of C1 (arc.zn_tuning, sim.batch.zn_experiment): the
peak/growth-rate estimator and the ZN formulas on synthetic signals with known rate and period,
the bracket-and-bisect search on a synthetic sigma(k), the stored [c1] gains against the stored
Ku/Tu, and the plant experiment: each trial is one run of the common loop (sim.run) equal to a
run of the same controller object on a setup built independently, the given setup is not
changed, and the full search on the native plant finds the stored Ku and Tu on both axes."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from arc.gains import load_design_inputs
from arc.middle_level import PIDGains
from arc.zn_tuning import (
    ZN_PID_FACTORS,
    StepRun,
    find_extrema,
    find_ultimate_gain,
    oscillation_metrics,
    zn_pid,
)
from exodyn.errors import ParameterError, SimulationError


def ringing(sigma: float, period: float, duration: float = 0.3, h: float = 5e-5, **kw: float):
    """c + A exp(sigma t) sin(2 pi t / T + phi), sampled every h (the plant's RK4 step)."""
    t = np.arange(0.0, duration + h / 2, h)
    c, a, phi = kw.get("offset", 3e-6), kw.get("amplitude", 10e-6), kw.get("phase", -1.2)
    return t, c + a * np.exp(sigma * t) * np.sin(2 * np.pi * t / period + phi)


# ---------------------------------------------------------------------- estimator
def test_extremum_of_a_parabola_is_its_vertex_exactly():
    h = 1e-3
    t = np.arange(0.0, 0.01, h)
    t0 = 0.00437  # between samples
    t_e, y_e = find_extrema(t, 2.0 - 5e3 * (t - t0) ** 2)
    assert t_e.size == 1
    assert t_e[0] == pytest.approx(t0, abs=1e-15)
    assert y_e[0] == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("sigma", [-8.0, -1.0, 0.0, 0.5, 6.0])
@pytest.mark.parametrize("period", [0.018537, 0.05173])  # not multiples of h: peaks off-grid
def test_growth_rate_and_period_of_a_synthetic_ringing(sigma, period):
    t, y = ringing(sigma, period)
    osc = oscillation_metrics(t, y)
    # exact for this signal up to the parabolic refinement of the peaks (T / h = 370+ samples)
    assert osc.growth_rate == pytest.approx(sigma, abs=1e-6)
    assert osc.period == pytest.approx(period, rel=1e-6)
    assert osc.ratio_per_cycle == pytest.approx(math.exp(sigma * period), rel=1e-6)
    assert osc.n_extrema == len(osc.amplitudes) + 1


def test_estimator_ignores_the_offset_and_the_amplitude():
    t, y1 = ringing(-2.0, 0.0185, offset=0.0, amplitude=1e-6)
    _, y2 = ringing(-2.0, 0.0185, offset=5e-3, amplitude=4e-5)
    s1 = oscillation_metrics(t, y1).growth_rate
    s2 = oscillation_metrics(t, y2).growth_rate
    assert s1 == pytest.approx(s2, abs=1e-6)


def test_estimator_on_the_1ms_controller_samples():
    # coarse sampling (18 samples a period): the parabolic refinement still gets sigma and T
    t, y = ringing(1.5, 0.018537, h=1e-3)
    osc = oscillation_metrics(t, y)
    assert osc.growth_rate == pytest.approx(1.5, abs=1e-3)
    assert osc.period == pytest.approx(0.018537, rel=1e-4)


def test_fast_ripple_riding_on_the_oscillation_is_not_counted_as_peaks():
    t, y = ringing(-3.0, 0.018537)
    # 1 % at 17x the frequency: its slope is 17 % of the main one, so it makes extra extrema
    ripple = 0.1e-6 * np.sin(2 * np.pi * t / 0.0011)
    osc = oscillation_metrics(t, y + ripple)
    assert osc.period == pytest.approx(0.018537, rel=2e-3)
    assert osc.growth_rate == pytest.approx(-3.0, abs=0.2)


def test_too_few_peaks_is_an_error_naming_the_count():
    t, y = ringing(0.0, 0.1, duration=0.2)
    with pytest.raises(ParameterError, match="extrema"):
        oscillation_metrics(t, y)


# ---------------------------------------------------------------------- ZN formulas
def test_classic_zn_pid_values():
    Ku, Tu = 2.9e6, 0.0185
    kp, ki, kd = zn_pid(Ku, Tu)
    assert ZN_PID_FACTORS == (0.6, 1.2, 0.075)
    assert kp == pytest.approx(0.6 * Ku, rel=1e-15)
    assert ki == pytest.approx(1.2 * Ku / Tu, rel=1e-15)
    assert kd == pytest.approx(0.075 * Ku * Tu, rel=1e-15)
    # the textbook form: Ti = Tu / 2, Td = Tu / 8
    assert kp / ki == pytest.approx(Tu / 2, rel=1e-14)
    assert kd / kp == pytest.approx(Tu / 8, rel=1e-14)
    # the placeholder numbers of docs/design.md §5 for Ku = 2.9e6, Tu = 18.5 ms
    assert (kp, ki, kd) == pytest.approx((1.74e6, 1.88e8, 4.02e3), rel=2e-3)


@pytest.mark.parametrize("Ku, Tu", [(0.0, 0.02), (1e6, 0.0), (-1.0, 0.02), (math.nan, 0.02)])
def test_zn_pid_rejects_non_positive_inputs(Ku, Tu):
    with pytest.raises(ParameterError):
        zn_pid(Ku, Tu)


# ---------------------------------------------------------------------- the search
class FakeExperiment:
    """sigma(k) = a log(k / Ku) (negative below Ku), ringing at Tu: the search's exact oracle."""

    substeps = 20

    def __init__(self, Ku: float, Tu: float, a: float = 5.0) -> None:
        self.Ku, self.Tu, self.a = Ku, Tu, a
        self.calls: list[float] = []

    def sigma(self, k: float) -> float:
        return self.a * math.log(k / self.Ku)

    def run(self, axis: str, k: float, duration: float = 0.3) -> StepRun:
        t, y = ringing(self.sigma(k), self.Tu, duration)
        err = np.column_stack([y, np.zeros_like(y)] if axis == "x" else [np.zeros_like(y), y])
        return StepRun(axis, k, t, err, 1.0, "complete")

    def growth_rate(self, axis: str, k: float, duration: float = 0.3):
        self.calls.append(k)
        return self.sigma(k), _Dummy()


class _Dummy:
    status, u_cmd_max, wall_time = "complete", 1.0, 0.0


@pytest.mark.parametrize("k0", [5e5, 1e7])
def test_bracket_and_bisect_find_the_ultimate_gain_and_period(k0):
    fake = FakeExperiment(Ku=2.87e6, Tu=0.0184)
    res = find_ultimate_gain("y", k0=k0, rel_tol=0.01, experiment=fake)
    lo, hi = res.bracket
    assert lo < 2.87e6 < hi and hi / lo <= 1.01
    # sigma is linear in log k here, so the interpolation inside the bracket is exact
    assert res.Ku == pytest.approx(2.87e6, rel=1e-9)
    assert res.Tu == pytest.approx(0.0184, rel=1e-5)
    assert res.gains == pytest.approx(zn_pid(2.87e6, 0.0184), rel=1e-5)
    assert len(fake.calls) < 15


# ---------------------------------------------------------------------- the stored gains
def test_stored_c1_gains_are_zn_of_the_stored_ultimate_gain_and_period():
    c1 = load_design_inputs()["c1"]
    for i in range(2):
        kp, ki, kd = zn_pid(c1["Ku"][i], c1["Tu"][i])
        assert c1["Kp"][i] == pytest.approx(kp, rel=1e-3)
        assert c1["Ki"][i] == pytest.approx(ki, rel=1e-3)
        assert c1["Kd"][i] == pytest.approx(kd, rel=1e-3)
    assert c1["Vf"] == [100.0, 100.0]  # the paper's velocity feed-forward
    # the measured values are in the range docs/design.md §5 expects on this plant
    assert all(2.5e6 < k < 3.3e6 for k in c1["Ku"])
    assert all(0.016 < t < 0.021 for t in c1["Tu"])
    PIDGains(Kp=tuple(c1["Kp"]), Ki=tuple(c1["Ki"]), Kd=tuple(c1["Kd"]), Vf=tuple(c1["Vf"]))


# ---------------------------------------------------------------------- the plant experiment
def _native_or_skip() -> None:
    from sim.backends import native_available

    ok, reason = native_available()
    if not ok:
        pytest.skip(reason)


def test_experiment_holds_the_leg_and_applies_the_step():
    from sim.batch.zn_experiment import ZNExperiment

    _native_or_skip()
    exp = ZNExperiment(substeps=10, backend="native")
    still = ZNExperiment(step=0.0, substeps=10, backend="native")
    r0 = still.run("x", 2.0e6, duration=0.01)
    assert r0.status == "complete"
    assert r0.t.shape == (11,)  # the logged samples, every t_s = 1 ms
    assert np.max(np.abs(r0.error)) < 1e-9  # G_ea(q0) holds the leg: no drop at t = 0
    r = exp.run("y", 2.0e6, duration=0.01)
    assert r.error[0, 1] == pytest.approx(-10e-6, rel=1e-9)  # the 10 µm step at t = 0+
    assert r.error[0, 0] == pytest.approx(0.0, abs=1e-15)
    assert r.error[-1, 1] > -10e-6  # moving towards x_m


def test_held_scenario_holds_the_human_and_leaves_the_scenario_as_it_was():
    from sim.batch.zn_experiment import held_scenario
    from sim.model.scenario import NoiseSpec, PayloadChange, load_scenario

    base = load_scenario("set2")
    sc = dataclasses.replace(
        base, payload_changes=(PayloadChange(0.1, 6.0),), noise=NoiseSpec(force=0.1, seed=3)
    )
    before = {f.name: getattr(sc, f.name) for f in dataclasses.fields(sc)}
    definition = copy.deepcopy(sc.definition)
    held = held_scenario(sc, 0.25, substeps=7)
    # a new scenario; this one as it was (the same objects, its definition unchanged)
    assert all(getattr(sc, k) is v for k, v in before.items())
    assert sc.definition == definition and held.definition["human"] == {"offset": [*xh0_of(sc)]}
    assert (held.duration, held.substeps, held.dt) == (0.25, 7, sc.dt)
    assert held.payload_changes == () and not held.noise.active
    assert held.posture is sc.posture and held.plant_overrides == sc.plant_overrides
    xh0 = sc.human.evaluate(0.0)[0]
    for t in (0.0, 0.1, 0.25, 3.0):
        pos, vel, acc = held.human.evaluate(t)
        np.testing.assert_array_equal(pos, xh0)
        assert not np.any(vel) and not np.any(acc)
    assert np.ptp([sc.human.evaluate(t)[0] for t in (0.0, 1.0, 2.0)], axis=0).max() > 1e-3


def xh0_of(sc) -> tuple[float, ...]:
    return tuple(float(v) for v in sc.human.evaluate(0.0)[0])


def _setup_fields(setup) -> dict:
    """What a run of ``setup`` reads of it: every field (the plant's by its parts)."""
    p = setup.plant
    return {
        **{f.name: getattr(setup, f.name) for f in dataclasses.fields(setup) if f.name != "plant"},
        "plant": (p.leg, p.hydraulics, p.interface, p.human, p.posture),
        "parameters": setup.parameters(),
        "leg_params": setup.plant.leg.params,
        "human_path": [tuple(p.human.evaluate(t)[0]) for t in np.linspace(0.0, 2.0, 9)],
    }


def test_experiment_does_not_change_the_setup_it_is_given():
    from sim import build_setup, run
    from sim.batch.zn_experiment import ZNExperiment
    from sim.model.scenario import load_scenario

    _native_or_skip()
    setup = build_setup(load_scenario("set1").with_duration(0.1), "farc-c1-l1")
    fields = _setup_fields(setup)
    first = run(setup, backend="native")
    exp = ZNExperiment(substeps=10, setup=setup, backend="native")
    assert exp.run("y", 2.0e6, duration=0.02).status == "complete"
    assert exp.run("x", 4.0e6, duration=0.3).status == "stopped"  # (diverges in the loop)
    after = _setup_fields(setup)
    assert after.keys() == fields.keys()
    for key, value in fields.items():
        if key in ("parameters", "leg_params", "human_path", "scenario"):
            assert after[key] == value, key
        elif key == "plant":
            assert all(a is b for a, b in zip(after[key], value, strict=True))
        else:
            assert after[key] is value, key
    again = run(setup, backend="native")
    for name, sig in first.signals.items():
        np.testing.assert_array_equal(again.signals[name], sig, err_msg=name)
    # the trial's plant holds the human at x_h(0); the setup's moves (Set 1 sways)
    trial = exp.trial_setup("y", 2.0e6, duration=0.02)
    assert trial.plant is not setup.plant and trial.scenario is not setup.scenario
    xh0 = setup.plant.human.evaluate(0.0)[0]
    np.testing.assert_array_equal(trial.plant.human.evaluate(1.0)[0], xh0)
    assert np.max(np.abs(setup.plant.human.evaluate(1.0)[0] - xh0)) > 1e-3


@pytest.mark.parametrize("backend", ["python", "native"])
def test_a_trial_is_one_run_of_the_common_loop(backend):
    """The trial through the experiment equals sim.run of the same controller object on a
    setup built by sim.build_setup from the held scenario (the plant built from scratch)."""
    from sim import build_setup, run
    from sim.batch.zn_experiment import ZNExperiment, held_scenario

    if backend == "native":
        _native_or_skip()
    exp = ZNExperiment(substeps=5, backend=backend)
    trial = exp.trial_setup("x", 2.5e6, duration=0.04)
    res = exp.trial("x", 2.5e6, duration=0.04)
    ctrl = trial.controller  # the same controller object, run directly
    sc = held_scenario(exp.setup.scenario, 0.04, substeps=5)
    direct = run(build_setup(sc, ctrl), backend=backend)
    assert res.meta["status"] == direct.meta["status"] == "complete"
    assert res.controller == direct.controller == "zn-step" and res.backend == direct.backend
    assert set(res.signals) == set(direct.signals)
    again = run(build_setup(sc, ctrl), backend=backend)  # initialise resets the object
    for name, sig in direct.signals.items():
        np.testing.assert_array_equal(res.signals[name], sig, err_msg=name)
        np.testing.assert_array_equal(again.signals[name], sig, err_msg=name)
    # what the estimator reads is the logged x_e minus the controller's logged x_m
    r = exp.step_run(res, "x", 2.5e6)
    np.testing.assert_array_equal(r.t, direct.signals["t"])
    np.testing.assert_array_equal(r.error, direct.signals["x_e"][:, :2] - direct.signals["x_m"])
    # C1's own error z2 (Eq. 35) from the forward kinematics of the measured q: to roundoff
    np.testing.assert_allclose(r.error, direct.signals["z2"], rtol=0.0, atol=1e-15)


def test_a_growing_trial_is_read_up_to_the_first_sample_past_the_limit():
    from sim.batch.zn_experiment import ZNExperiment

    _native_or_skip()
    exp = ZNExperiment(substeps=10, backend="native")
    res = exp.trial("x", 4.0e6, duration=0.3)  # far above Ku: grows until the loop stops it
    assert res.meta["status"] == "diverged"
    r = exp.step_run(res, "x", 4.0e6)
    assert r.status == "stopped" and r.message.startswith("|error| > 0.0002 m at t = ")
    err = res.signals["x_e"][:, 0] - res.signals["x_m"][:, 0]
    n = r.t.size
    assert np.all(np.abs(err[: n - 1]) <= 200e-6) and abs(err[n - 1]) > 200e-6
    assert n < res.signals["t"].size  # the loop ran on past the limit: those samples not read
    assert r.u_cmd_max == np.max(np.abs(res.signals["u_cmd"][:n]))
    assert exp.growth_rate("x", 4.0e6)[0] > 10.0


def test_the_search_on_the_plant_finds_the_stored_ultimate_gain_and_period():
    """The full ZN search (defaults of python -m sim.batch.zn_experiment, native plant + the Python
    controller) against the stored [c1] Ku and Tu of gains.toml, on both axes. Tolerance
    1e-4 relative: the stored values have 5 significant digits (rounding <= 2.3e-5); the
    measured differences are <= 2.3e-5 (docs/c1_tuning.md)."""
    from sim.batch.zn_experiment import ZNExperiment

    _native_or_skip()
    c1 = load_design_inputs()["c1"]
    exp = ZNExperiment(substeps=20, backend="native")
    for i, axis in enumerate(("x", "y")):
        res = find_ultimate_gain(axis, k0=5.0e5, rel_tol=0.01, duration=0.3, experiment=exp)
        assert res.Ku == pytest.approx(c1["Ku"][i], rel=1e-4), axis
        assert res.Tu == pytest.approx(c1["Tu"][i], rel=1e-4), axis
        lo, hi = res.bracket
        assert lo < res.Ku < hi and hi / lo <= 1.01
        assert abs(res.ratio_per_cycle_at_Ku - 1.0) < 1e-4  # neither grows nor decays at Ku


def test_search_needs_an_experiment():
    with pytest.raises(ParameterError, match="needs an experiment"):
        find_ultimate_gain("x")


def test_arc_imports_nothing_from_sim():
    import ast
    from pathlib import Path

    import arc

    offenders = []
    for path in sorted(Path(arc.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [
                f"{path.name}: {n}" for n in names if n.split(".")[0] in ("sim", "benchmarks")
            ]
    assert not offenders, offenders


# ---------------------------------------------------------------------- the tall leg's C1
def test_the_tall_legs_gains_are_what_the_experiment_measures_there(tmp_path, capsys):
    """arc/params/gains_tall_leg.toml (the gains of tall_set1) is the output of
    ``python -m sim.batch.zn_experiment --scenario tall_set1 --out``: run again, the experiment
    writes the same [c1] (to the 1e-6 the bisection's rounding could move it), the ZN values
    of its own Ku, Tu; every other table is the packaged gains.toml's."""
    from sim.batch.zn_experiment import main

    _native_or_skip()
    out = tmp_path / "tall.toml"
    assert main(["--scenario", "tall_set1", "--out", str(out)]) == 0
    capsys.readouterr()
    fresh, packaged = load_design_inputs(out), load_design_inputs("tall_leg")
    default = load_design_inputs("default")
    for key in ("Ku", "Tu", "Kp", "Ki", "Kd", "Vf"):
        assert fresh["c1"][key] == pytest.approx(packaged["c1"][key], rel=1e-6), key
    for i in range(2):  # the classic ZN rule, written out: 0.6 Ku, 1.2 Ku/Tu, 0.075 Ku Tu
        ku, tu = packaged["c1"]["Ku"][i], packaged["c1"]["Tu"][i]
        assert packaged["c1"]["Kp"][i] == pytest.approx(0.6 * ku, rel=1e-12)
        assert packaged["c1"]["Ki"][i] == pytest.approx(1.2 * ku / tu, rel=1e-12)
        assert packaged["c1"]["Kd"][i] == pytest.approx(0.075 * ku * tu, rel=1e-12)
    assert {k: v for k, v in packaged.items() if k != "c1"} == {
        k: v for k, v in default.items() if k != "c1"
    }
    # the tall leg is a different plant: its ultimate gains differ from the default leg's
    pairs = zip(packaged["c1"]["Ku"], default["c1"]["Ku"], strict=True)
    assert all(abs(t / d - 1) > 0.05 for t, d in pairs)


def test_c1_on_the_tall_leg_runs_with_its_own_gains_and_diverged_with_the_default_legs():
    from sim.api import simulate
    from sim.backends import native_available
    from sim.model.setup import build_setup

    if not native_available()[0]:
        pytest.skip("native backend not built")
    from arc.gains_file import load_gains

    setup = build_setup("tall_set1", "farc-c1-l1")
    c1 = load_design_inputs("tall_leg")["c1"]
    assert setup.gains.pid == PIDGains(
        Kp=tuple(c1["Kp"]), Ki=tuple(c1["Ki"]), Kd=tuple(c1["Kd"]), Vf=tuple(c1["Vf"])
    )
    assert simulate("tall_set1", "farc-c1-l1", backend="native").meta["status"] == "complete"
    # the default leg's C1 gains (--gains default) on the tall leg: the run diverges
    default = load_gains("default", setup.nominal_leg, "paper", _tall_workspace())
    with pytest.raises(SimulationError):
        simulate("tall_set1", "farc-c1-l1", backend="native", gains=default)


def _tall_workspace():
    from arc.gains import gain_workspace
    from sim.model.scenario import load_scenario

    return gain_workspace(load_scenario("tall_set1"))
