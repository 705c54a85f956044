"""Tests of the gain rule of Eq. (34) against the paper's own arithmetic (Sec. 4.1), and of its
bounds over a scenario's own workspace (today's packaged gains kept bit for bit; a finer grid
and the scenario's path as oracles for another leg)."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from arc.gains import (
    PAPER_WORKSPACE,
    WORKSPACE_MARGIN,
    Workspace,
    default_gains,
    gain_workspace,
    leg_bounds,
    leg_fingerprint,
    tune_gains_for_leg,
    workspace_from_scenario,
)
from arc.tuning import (
    MIN_BANDWIDTH_RATIO,
    PAPER_INPUTS,
    GainRuleWarning,
    format_table,
    to_json,
    tune_gains,
)
from exodyn.errors import KinematicsError, ParameterError
from exodyn.interface import load_interface_params
from exodyn.leg import leg_urdf_path, load_leg
from exodyn.trajectory import SinusoidTrajectory
from sim.api import simulate
from sim.cli.tune import tune_command
from sim.model.scenario import load_scenario, scenario_path
from sim.model.setup import build_setup

# Sec. 4.1, as printed in the paper (K3 rounded there to 4 significant digits).
PAPER_GAINS = {
    "K1": 20.0,
    "K2": 60.0,
    "K3": 9502.0,
    "K4": 100.0,
    "Gamma1": 100.0,
    "Gamma2": 1120.0,
    "Gamma3": 250000.0,
}


def paper(**changes):
    return {**PAPER_INPUTS, **changes}


def four_significant_digits(value: float) -> float:
    return float(f"{value:.4g}")


def test_paper_inputs_give_the_paper_gains():
    gains = tune_gains(
        bandwidth=(10, 60, 500),
        damping=(1, 1.414, 1),
        m_ea_max=56,
        kf_max=1,
        beta_ratio=10,
        phi3_min=180,
        yf_min=1,
        phi4_min=1,
    )
    for name, value in PAPER_GAINS.items():
        assert four_significant_digits(getattr(gains, name)) == value, name
        assert isinstance(getattr(gains, name), float)
    assert gains.warnings == ()


def test_each_formula_is_the_arithmetic_of_section_4_1():
    gains = tune_gains(**PAPER_INPUTS)
    # L1: lambda_min(K4) = 2 xi_d3 w_d3 beta_emin / beta_e = 2 x 1 x 500 x 1/10
    assert gains.K4 == pytest.approx(2 * 1 * 500 / 10)
    # L1: lambda_min(Gamma3) = w_d3^2 = 250,000
    assert gains.Gamma3 == pytest.approx(500**2)
    # C2: K2 = diag{w_d2}
    assert gains.K2 == pytest.approx(60)
    # C2: lambda_min(K3) = 2 xi_d2 w_d2 sup lambda_max(M_ea) = 2 x 1.414 x 60 x 56 (= 9502.08)
    assert gains.K3 == pytest.approx(2 * 1.414 * 60 * 56)
    assert gains.K3 == pytest.approx(9502.08)
    # C2: lambda_min(Gamma2) = w_d2^2 sup lambda_max(M_ea) / lambda_min(phi3^T phi3) = 60^2 x 56/180
    assert gains.Gamma2 == pytest.approx(60**2 * 56 / 180)
    # FARC: lambda_min(K1) = 2 xi_d1 w_d1 sup lambda_max(K_f) = 2 x 1 x 10 x 1
    assert gains.K1 == pytest.approx(2 * 1 * 10 * 1)
    # FARC: lambda_min(Gamma1) = w_d1^2 sup lambda_max(K_f) / lambda_min(Y Y^T) = 10^2 x 1/1
    assert gains.Gamma1 == pytest.approx(10**2 * 1 / 1)


def test_each_input_enters_only_its_own_formulas():
    base = tune_gains(**PAPER_INPUTS)
    cases = {
        "m_ea_max": {"K3": 2.0, "Gamma2": 2.0},
        "kf_max": {"K1": 2.0, "Gamma1": 2.0},
        "beta_ratio": {"K4": 0.5},
        "phi3_min": {"Gamma2": 0.5},
        "yf_min": {"Gamma1": 0.5},
        "phi4_min": {"Gamma3": 0.5},
    }
    names = list(PAPER_GAINS)
    for key, factors in cases.items():
        doubled = tune_gains(**paper(**{key: 2 * PAPER_INPUTS[key]}))
        for name in names:
            ratio = getattr(doubled, name) / getattr(base, name)
            assert ratio == pytest.approx(factors.get(name, 1.0)), (key, name)


def test_damping_scales_only_the_proportional_gains():
    gains = tune_gains(**paper(damping=(0.5, 0.7, 2.0)))
    assert gains.K1 == pytest.approx(2 * 0.5 * 10 * 1)
    assert gains.K3 == pytest.approx(2 * 0.7 * 60 * 56)
    assert gains.K4 == pytest.approx(2 * 2.0 * 500 / 10)
    assert (gains.Gamma1, gains.Gamma2, gains.Gamma3) == pytest.approx((100, 1120, 250000))


def test_this_legs_gamma2_from_design_notes():
    """docs/design.md §5: with only Delta_3an adapted (phi_3 = I), Gamma2 ~ 1.27e5 and K3 ~ 5.97e3 on
    this leg; both follow from one sup lambda_max(M_ea), consistently."""
    m_ea = 1.27e5 / 60**2
    gains = tune_gains(**paper(m_ea_max=m_ea, phi3_min=1.0))
    assert gains.Gamma2 == pytest.approx(1.27e5)
    assert gains.K3 == pytest.approx(5.97e3, rel=5e-3)


def test_result_is_frozen_and_carries_its_inputs():
    gains = tune_gains(**paper(bandwidth=np.array([10.0, 60.0, 500.0])))
    assert gains.bandwidth == (10.0, 60.0, 500.0)
    assert gains.damping == (1.0, 1.414, 1.0)
    assert gains.m_ea_max == 56.0 and gains.phi3_min == 180.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        gains.K1 = 1.0  # type: ignore[misc]
    again = tune_gains(**gains.inputs())
    assert again == gains


def test_as_dict_and_json():
    gains = tune_gains(**PAPER_INPUTS)
    data = gains.as_dict()
    assert {k: data[k] for k in PAPER_GAINS} == {k: getattr(gains, k) for k in PAPER_GAINS}
    assert data["inputs"]["bandwidth"] == [10.0, 60.0, 500.0]
    assert data["warnings"] == []
    assert json.loads(to_json(gains)) == data


def test_format_table_lists_gain_value_formula():
    text = format_table(tune_gains(**PAPER_INPUTS))
    lines = text.splitlines()
    assert lines[0].split() == ["gain", "value", "formula"]
    assert "K3" in text and "9502.08" in text and "2 xi_d2 w_d2 m_ea_max" in text
    assert "250000" in text and "w_d3^2 / phi4_min" in text
    assert "m_ea_max = 56 kg" in text


@pytest.mark.parametrize(
    ("bandwidth", "message"),
    [
        (
            (10, 60, 250),
            r"inner/middle bandwidth ratio 4\.17 < 5 \(w3 = 250 rad/s, w2 = 60 rad/s\)",
        ),
        (
            (20, 60, 500),
            r"middle/outer bandwidth ratio 3 < 5 \(w2 = 60 rad/s, w1 = 20 rad/s\)",
        ),
        (
            (10, 60, 299.99),
            r"inner/middle bandwidth ratio 4\.9998 < 5 \(w3 = 299\.99 rad/s",
        ),
    ],
)
def test_broken_bandwidth_ordering_warns_with_numbers(bandwidth, message):
    with pytest.warns(GainRuleWarning, match=message):
        gains = tune_gains(**paper(bandwidth=bandwidth))
    assert len(gains.warnings) == 1
    assert re.search(message, gains.warnings[0])


def test_both_ratios_broken_give_two_warnings():
    with pytest.warns(GainRuleWarning) as record:
        gains = tune_gains(**paper(bandwidth=(30, 60, 120)))
    assert len(record) == 2 and len(gains.warnings) == 2
    assert "inner/middle bandwidth ratio 2 < 5" in gains.warnings[0]
    assert "middle/outer bandwidth ratio 2 < 5" in gains.warnings[1]


@pytest.mark.parametrize("bandwidth", [(10, 60, 500), (12, 60, 300), (1, 100, 1e4)])
def test_no_warning_when_the_ordering_holds(bandwidth):
    assert bandwidth[2] / bandwidth[1] >= MIN_BANDWIDTH_RATIO
    with warnings.catch_warnings():
        warnings.simplefilter("error", GainRuleWarning)
        gains = tune_gains(**paper(bandwidth=bandwidth))
    assert gains.warnings == ()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"m_ea_max": 0.0}, r"m_ea_max must be > 0 and finite, got 0\.0"),
        ({"kf_max": -1.0}, r"kf_max must be > 0 and finite, got -1\.0"),
        ({"beta_ratio": float("nan")}, r"beta_ratio must be > 0 and finite, got nan"),
        ({"phi3_min": float("inf")}, r"phi3_min must be > 0 and finite, got inf"),
        ({"yf_min": "1"}, r"yf_min must be a number > 0, got '1'"),
        ({"phi4_min": True}, r"phi4_min must be a number > 0, got True"),
        (
            {"bandwidth": (10, -60, 500)},
            r"bandwidth\[1\] \(w2, rad/s\) must be > 0 and finite, got -60\.0",
        ),
        ({"damping": (1, 1, 0)}, r"damping\[2\] \(xi3\) must be > 0 and finite, got 0\.0"),
        ({"damping": (1, 1)}, r"damping must have 3 entries \(xi1, xi2, xi3\), got 2"),
        ({"bandwidth": 10.0}, r"bandwidth must be a sequence of 3 numbers"),
    ],
)
def test_bad_inputs_are_rejected_with_the_argument_and_value(changes, message):
    with pytest.raises(ParameterError, match=message):
        tune_gains(**paper(**changes))


def test_cli_json_prints_the_paper_values(capsys):
    assert tune_command(["--json"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    for name, value in PAPER_GAINS.items():
        assert four_significant_digits(data[name]) == value
    assert captured.err == ""


def test_cli_table_and_options(capsys):
    assert tune_command(["--bandwidth", "10", "60", "500", "--m-ea-max", "28"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("gains: the paper's worked example")  # which gains
    assert out.splitlines()[1].split() == ["gain", "value", "formula"]
    assert "4751.04" in out  # K3 = 2 x 1.414 x 60 x 28


def test_cli_prints_warnings_to_stderr_with_numbers(capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error", GainRuleWarning)  # the CLI must not re-emit them
        assert tune_command(["--json", "--bandwidth", "10", "60", "250"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["warnings"]
    assert (
        "warning: inner/middle bandwidth ratio 4.17 < 5 (w3 = 250 rad/s, w2 = 60 rad/s)"
        in captured.err
    )


def test_cli_defaults_hook_replaces_the_paper_inputs(capsys):
    assert tune_command(["--json"], defaults={"m_ea_max": 35.3, "phi3_min": 1.0}) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["inputs"]["m_ea_max"] == 35.3
    assert data["Gamma2"] == pytest.approx(60**2 * 35.3)
    # the command line still overrides the hook
    assert tune_command(["--json", "--m-ea-max", "56"], defaults={"m_ea_max": 35.3}) == 0
    assert json.loads(capsys.readouterr().out)["inputs"]["m_ea_max"] == 56.0


def test_cli_rejects_bad_defaults_and_bad_options(capsys):
    assert tune_command([], defaults={"mass": 3.0}) == 2
    assert "unknown default 'mass'" in capsys.readouterr().err
    assert tune_command([], defaults={"kf_max": -2.0}) == 2
    assert "kf_max must be > 0 and finite, got -2.0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as excinfo:
        tune_command(["--kf-max", "-1"])
    assert excinfo.value.code == 2
    assert "argument --kf-max: must be > 0 and finite, got '-1'" in capsys.readouterr().err


# ============================================================================ scenario workspace
# The gain rule's bounds over a scenario's own workspace (arc.gains.gain_workspace,
# docs/gain_tuning.md "Which workspace"), checked against numbers that do not come from it.
REPO = Path(__file__).resolve().parents[1]
TALL_SET1 = scenario_path("tall_set1")

# Today's packaged gains: printed by arc.gains.default_gains(load_leg(), interface) at commit
# b4778fe (before the rule took the scenario's workspace into account; the paper's box
# PAPER_WORKSPACE for every scenario), repr() of the floats. The packaged Sets 1-4 must keep
# them: the paper's Tables 1-4 are computed with them. Bit for bit on one machine, they are
# not across machines: sup lambda_max(M_ea) comes from Pinocchio and LAPACK (eigvalsh), whose
# last bits depend on the CPU's vector kernels (an AMD EPYC gives 35.454531022225986 kg for
# 35.45453102222593, 1.6e-15 relative). So the packaged sets are held bit for bit to the paper
# box's gains computed on the machine the test runs on, and those to these values to 1e-13.
TODAY_RULE = {
    "m_ea_max": 35.45453102222593,
    "m_ea_min": 29.084437363476713,
    "K1": 20.0,
    "K2": 60.0,
    "K3": 6015.924823851295,
    "K4": 100.0,
    "Gamma1": 100.0,
    "Gamma2": 127636.31168001334,
    "Gamma3": 250000.0,
}
TODAY_KF_MAX = {"paper": 1.0, "cuff": 0.0001}
TODAY_K1_CUFF, TODAY_GAMMA1_CUFF = 0.002, 0.01


@pytest.mark.parametrize("interface", ["paper", "cuff"])
@pytest.mark.parametrize("set_name", ["set1", "set2", "set3", "set4"])
def test_packaged_sets_keep_todays_gains(set_name, interface):
    setup = build_setup(set_name, interface=interface)
    rule = setup.gains.rule
    # bit for bit: the gains of the paper's box, computed here
    paper_box = default_gains(load_leg(), load_interface_params(interface), PAPER_WORKSPACE)
    assert setup.gains == paper_box
    # and those are today's gains (to the rounding of the platform, see TODAY_RULE)
    want = dict(TODAY_RULE, kf_max=TODAY_KF_MAX[interface])
    if interface == "cuff":
        want.update(K1=TODAY_K1_CUFF, Gamma1=TODAY_GAMMA1_CUFF)
    assert set(rule) == set(want)
    for key, value in want.items():
        assert rule[key] == pytest.approx(value, rel=1e-13, abs=0.0), key
    assert setup.gains.arc.K3 == (rule["K3"],) * 2
    assert setup.gains.arc.Gamma2[-2:] == (rule["Gamma2"],) * 2
    # a shortened run of a packaged set stays inside the paper's box, so keeps them too
    short = build_setup(load_scenario(set_name).with_duration(0.7), interface=interface)
    assert short.gains == setup.gains


def test_scenario_inside_the_paper_box_gets_the_paper_box():
    for name in ("set1", "set2", "set3", "set4"):
        assert gain_workspace(load_scenario(name)) is PAPER_WORKSPACE
    # the union of the four sets' own boxes is the paper's box (to sampling precision)
    boxes = [workspace_from_scenario(load_scenario(n), samples=10001) for n in ("set1", "set3")]
    lo = [min(b.x[0] for b in boxes), min(b.y[0] for b in boxes), min(b.posture[0] for b in boxes)]
    hi = [max(b.x[1] for b in boxes), max(b.y[1] for b in boxes), max(b.posture[1] for b in boxes)]
    P = PAPER_WORKSPACE
    np.testing.assert_allclose(lo, [P.x[0], P.y[0], P.posture[0]], atol=1e-12)
    np.testing.assert_allclose(hi, [P.x[1], P.y[1], P.posture[1]], atol=1e-12)


def test_tall_scenario_gets_gains_from_its_own_workspace():
    """tall_set1: x_h = (-0.0480, 1.2475) + 0.01 sin(pi t/2 - pi/2) m, x_ez = -1.759 rad (typed
    from the TOML): the box is x_h's range widened by the margin, outside the paper's box; the
    rule's sup lambda_max(M_ea) is that of this leg over this box, checked on a finer grid."""
    sc = load_scenario(TALL_SET1)
    assert sc.leg == str(leg_urdf_path("tall_leg"))
    ws = gain_workspace(sc)
    m = WORKSPACE_MARGIN
    assert m == 0.01
    np.testing.assert_allclose(ws.x, (-0.0480 - 0.01 - m, -0.0480 + 0.01 + m), atol=1e-9)
    np.testing.assert_allclose(ws.y, (1.2475 - 0.01 - m, 1.2475 + 0.01 + m), atol=1e-9)
    assert ws.posture == (-1.759, -1.759)
    assert not PAPER_WORKSPACE.contains(ws)

    setup = build_setup(sc)
    assert setup.nominal_leg.urdf_path == leg_urdf_path("tall_leg")
    assert setup.plant.leg.urdf_path == leg_urdf_path("tall_leg")
    rule = setup.gains.rule
    # oracle: lambda_max(M_ea) on a 21 x 21 grid of the box (the rule uses 7 x 7)
    tall = load_leg("tall_leg")
    lam = [
        np.linalg.eigvalsh(
            tall.constrained_dynamics(tall.inverse_kinematics([x, y, -1.759]), np.zeros(3)).M_ea
        )[-1]
        for x in np.linspace(*ws.x, 21)
        for y in np.linspace(*ws.y, 21)
    ]
    print(f"\n[tall_set1] sup lambda_max(M_ea): rule {rule['m_ea_max']:.6f}, grid {max(lam):.6f}")
    assert rule["m_ea_max"] == pytest.approx(max(lam), rel=1e-4)
    # ... and it is an upper bound of lambda_max along the scenario's own path
    path = [
        np.linalg.eigvalsh(
            tall.constrained_dynamics(
                tall.inverse_kinematics([*sc.human.evaluate(t)[0], -1.759]), np.zeros(3)
            ).M_ea
        )[-1]
        for t in np.linspace(0.0, 4.0, 81)
    ]
    assert max(path) <= rule["m_ea_max"]
    # Eq. (34) on that bound: K3 = 2 xi_d2 w_d2 m_ea_max, Gamma2 = w_d2^2 m_ea_max / phi3_min
    assert rule["K3"] == pytest.approx(2 * 1.414 * 60 * rule["m_ea_max"], rel=1e-15)
    assert rule["Gamma2"] == pytest.approx(60**2 * rule["m_ea_max"], rel=1e-15)
    # the paper's box would have given this leg a bound 11 % too low (37.32 vs 42.02 kg)
    paper_box = leg_bounds(tall, PAPER_WORKSPACE)["m_ea_max"]
    assert paper_box < 0.92 * rule["m_ea_max"]


def _short_leg(tmp_path: Path) -> Path:
    """The default leg scaled to shank 0.35, thigh 0.35, back 0.24 m: it cannot reach the paper's
    box (the hip would be ~0.86 m from the ankle, reach 0.70 m)."""
    text = leg_urdf_path("stance_leg").read_text()
    for old, new in (
        ('xyz="0.43 0 0"', 'xyz="0.35 0 0"'),
        ('xyz="0.215 0 0"', 'xyz="0.175 0 0"'),
        ('xyz="0.30 0 0"', 'xyz="0.24 0 0"'),
        ('xyz="0.15 0 0"', 'xyz="0.12 0 0"'),
    ):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "short_leg.urdf"
    path.write_text(text)
    return path


def test_a_leg_that_reaches_its_scenario_but_not_the_paper_box(tmp_path):
    urdf = _short_leg(tmp_path)
    short = load_leg(urdf)
    assert short.link_lengths == (0.35, 0.35, 0.24)
    with pytest.raises(ParameterError, match=r"leaves the leg's reach: .*unreachable"):
        default_gains(short, load_interface_params("paper"))  # the paper's box
    # its own Set 1: the pose at the default leg's Set 1 joint angles
    x0 = short.back_pose(np.array([1.3258, 0.7562, -0.6993]))
    scenario = tmp_path / "short_set1.toml"
    scenario.write_text(
        f'name = "short_set1"\nduration = 10.0\nleg = "short_leg.urdf"\n'
        f"[human]\noffset = [{x0[0]:.4f}, {x0[1]:.4f}]\namplitude = [[0.01, 0.01]]\n"
        f"omega = [1.5707963267948966]\nphase = [-1.5707963267948966]\n"
        f"[posture]\noffset = [-1.759]\n"
    )
    sc = load_scenario(scenario).with_duration(0.2)
    setup = build_setup(sc)  # the scenario's leg (a path relative to it) and its workspace
    assert setup.nominal_leg.urdf_path == urdf
    assert setup.gains.rule["m_ea_max"] == leg_bounds(short, gain_workspace(sc))["m_ea_max"]
    result = simulate(sc)  # the default backend (native when built)
    assert result.meta["status"] == "complete"
    assert result.parameters["plant"]["urdf"] == str(urdf)


def test_gain_workspace_follows_the_sampled_extremes():
    """A human target whose extreme falls between samples of a coarse grid: the dense sampling
    (one per control period) finds it to < 1e-8 m."""
    sc = load_scenario(TALL_SET1)
    sc = dataclasses.replace(
        sc,
        human=SinusoidTrajectory(
            offset=(-0.048, 1.2475), amplitude=((0.02, 0.0),), omega=(3.0,), phase=(0.1,)
        ),
    ).with_duration(1.3)
    ws = gain_workspace(sc, margin=0.0)
    # x_h = -0.048 + 0.02 sin(3 t + 0.1) on [0, 1.3]: max at t = (pi/2 - 0.1)/3, min at t = 1.3
    assert ws.x[1] == pytest.approx(-0.048 + 0.02, abs=1e-8)
    assert ws.x[0] == pytest.approx(-0.048 + 0.02 * math.sin(3 * 1.3 + 0.1), abs=1e-12)
    assert ws.y == (1.2475, 1.2475)


def test_grid_poses_out_of_reach_are_skipped_and_none_reachable_is_an_error():
    """A box that pokes out of the default leg's reach (hip up to 0.863 m from the ankle, reach
    0.86 m): the bound is the sup over the grid poses the leg can take, computed here by hand."""
    leg = load_leg()
    box = Workspace(x=(-0.0699, -0.0399), y=(1.0669, 1.0969), posture=(-1.559, -0.886))
    lam, skipped = [], 0
    for x in np.linspace(*box.x, 7):
        for y in np.linspace(*box.y, 7):
            for z in np.linspace(*box.posture, 7):
                try:
                    q = leg.inverse_kinematics([x, y, z])
                except KinematicsError:
                    skipped += 1
                    continue
                lam.append(np.linalg.eigvalsh(leg.constrained_dynamics(q, np.zeros(3)).M_ea)[-1])
    assert skipped > 0 and lam
    assert leg_bounds(leg, box)["m_ea_max"] == max(lam)
    # near the straight knee lambda_max(M_ea) grows without bound: so does the rule's K3
    assert max(lam) > 10 * TODAY_RULE["m_ea_max"]
    far = Workspace(x=(0.5, 0.6), y=(1.5, 1.6), posture=(-1.6, -1.5))
    with pytest.raises(
        ParameterError, match=r"leaves the leg's reach: back pose x_e = .* unreachable"
    ):
        leg_bounds(leg, far)


# ============================================================================ cached bounds
# arc.gains caches leg_bounds by value (the leg's fingerprint, the workspace, n) and a
# scenario's box of poses by its trajectories: the oracle is the uncached computation
# (cache=False) and, for the default leg, the grid written out above.
def test_cached_bounds_equal_the_uncached_ones_for_each_leg_and_workspace():
    default, tall = load_leg(), load_leg("tall_leg")
    heavy = default.with_params(added_payload_mass=5.0)
    small = Workspace(x=(-0.0599, -0.0499), y=(1.0769, 1.0869), posture=(-1.6, -1.5))
    seen = {}
    for name, leg, box in (
        ("default", default, PAPER_WORKSPACE),
        ("default, small box", default, small),
        ("payload", heavy, PAPER_WORKSPACE),
        ("tall", tall, PAPER_WORKSPACE),
    ):
        first = leg_bounds(leg, box)
        assert leg_bounds(leg, box) == first == leg_bounds(leg, box, cache=False), name
        assert leg_bounds(leg, box, n=3) == leg_bounds(leg, box, n=3, cache=False), name
        seen[name] = first["m_ea_max"]
    assert len(set(seen.values())) == len(seen), seen  # each case its own bounds
    # the default leg against the grid written out (no arc.gains code)
    lam = [
        np.linalg.eigvalsh(
            default.constrained_dynamics(default.inverse_kinematics([x, y, z]), np.zeros(3)).M_ea
        )[-1]
        for x in np.linspace(*PAPER_WORKSPACE.x, 7)
        for y in np.linspace(*PAPER_WORKSPACE.y, 7)
        for z in np.linspace(*PAPER_WORKSPACE.posture, 7)
    ]
    assert seen["default"] == max(lam)
    # a leg loaded again from the same file and parameters is the same value
    assert leg_fingerprint(load_leg()) == leg_fingerprint(default)
    assert leg_fingerprint(heavy) != leg_fingerprint(default)


def test_a_leg_changed_in_place_or_on_disk_gets_its_own_bounds(tmp_path):
    import pinocchio as pin

    leg = load_leg()
    before = leg_bounds(leg)
    knee = leg.model.getJointId("knee")
    leg.model.inertias[knee] = leg.model.inertias[knee] + pin.Inertia(
        2.0, np.array([0.1, 0.0, 0.0]), np.zeros((3, 3))
    )
    after = leg_bounds(leg)
    assert after == leg_bounds(leg, cache=False) and after["m_ea_max"] != before["m_ea_max"]
    # a URDF file rewritten between two loads (same path): the new content's bounds
    own = tmp_path / "leg.urdf"
    text = leg_urdf_path("stance_leg").read_text()
    own.write_text(text)
    first = leg_bounds(load_leg(own))
    masses = re.findall(r'<mass value="([0-9.]+)"', text)
    own.write_text(text.replace(f'<mass value="{masses[-1]}"', '<mass value="30.0"', 1))
    heavier = load_leg(own)
    assert leg_bounds(heavier) == leg_bounds(heavier, cache=False) != first


def test_interfaces_share_the_leg_bounds_and_get_their_own_gains():
    leg = load_leg()
    for name in ("paper", "cuff"):
        itf = load_interface_params(name)
        g = default_gains(leg, itf)
        expected = tune_gains_for_leg(leg, itf)
        assert g.rule["m_ea_max"] == leg_bounds(leg, cache=False)["m_ea_max"]
        assert g.rule["kf_max"] == 1.0 / min(itf.stiffness)
        assert (g.high.K1[0], g.low.K4[0]) == (expected.K1, expected.K4), name
    paper = default_gains(leg, load_interface_params("paper"))
    cuff = default_gains(leg, load_interface_params("cuff"))
    assert paper.high.K1 != cuff.high.K1


def test_a_second_setup_evaluates_no_leg_dynamics(monkeypatch):
    """The cache is hit: build_setup("set1") after the first evaluates the constrained dynamics
    at no grid pose (the uncached bounds evaluate 7^3 = 343) and samples no trajectory densely
    (the uncached box samples x_h and x_ezd at 20001 instants)."""
    from exodyn.leg import StanceLeg
    from sim.model.setup import build_setup

    calls = {"dynamics": 0, "trajectory": 0}
    dynamics, evaluate = StanceLeg.constrained_dynamics, SinusoidTrajectory.evaluate

    def counted_dynamics(self, q, dq):
        calls["dynamics"] += 1
        return dynamics(self, q, dq)

    def counted_evaluate(self, t):
        calls["trajectory"] += 1
        return evaluate(self, t)

    monkeypatch.setattr(StanceLeg, "constrained_dynamics", counted_dynamics)
    monkeypatch.setattr(SinusoidTrajectory, "evaluate", counted_evaluate)
    leg_bounds(load_leg(), cache=False)
    assert calls["dynamics"] == 343
    build_setup("set1")
    calls.update(dynamics=0, trajectory=0)
    setup = build_setup("set1")
    assert calls == {"dynamics": 0, "trajectory": calls["trajectory"]}
    assert calls["trajectory"] < 100, calls
    assert setup.gains.rule["m_ea_max"] == leg_bounds(load_leg(), cache=False)["m_ea_max"]


def test_design_inputs_are_read_again_when_the_file_changes(tmp_path):
    from arc.gains import gains_path, load_design_inputs

    own = tmp_path / "gains.toml"
    text = gains_path().read_text()
    own.write_text(text)
    first = load_design_inputs(own)
    first["rule"]["beta_ratio"] = -1.0  # a caller's change does not reach the next caller
    again = load_design_inputs(own)
    assert again == load_design_inputs(gains_path()) and again["rule"]["beta_ratio"] > 0
    bandwidth = again["rule"]["bandwidth"]
    new = [2.0 * b for b in bandwidth]
    own.write_text(text.replace(f"bandwidth = {bandwidth}", f"bandwidth = {new}", 1))
    assert f"bandwidth = {new}" in own.read_text()
    assert load_design_inputs(own)["rule"]["bandwidth"] == new
