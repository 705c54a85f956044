"""`exodyn tune --from-leg`: the gain rule of Eq. (34) fed with this leg's bounds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from arc.gains import PAPER_WORKSPACE, gain_workspace, leg_bounds, workspace_from_scenario
from exodyn import load_leg
from sim.cli import main
from sim.model.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_leg_bounds_enter_the_paper_arithmetic(capsys: pytest.CaptureFixture[str]) -> None:
    m = leg_bounds(load_leg(), PAPER_WORKSPACE)["m_ea_max"]
    g = _json(capsys, ["tune", "--from-leg", "--json"])
    # Section 4.1's arithmetic with this leg's bound in place of the paper's 56 kg
    assert g["K3"] == pytest.approx(2 * 1.414 * 60 * m, rel=1e-12)
    assert g["Gamma2"] == pytest.approx(60**2 * m / 1.0, rel=1e-12)
    assert g["K1"] == pytest.approx(20.0) and g["Gamma1"] == pytest.approx(100.0)
    assert 35.0 < m < 35.6  # docs/design.md §2: about 35.2 kg over Set 3


def test_cuff_interface_scales_the_high_level_by_one_over_k(
    capsys: pytest.CaptureFixture[str],
) -> None:
    g = _json(capsys, ["tune", "--from-leg", "--interface", "cuff", "--json"])
    assert g["K1"] == pytest.approx(20.0 / 1e4) and g["Gamma1"] == pytest.approx(100.0 / 1e4)
    assert g["K4"] == pytest.approx(100.0)


def test_scenario_workspace_is_the_box_the_scenario_visits(
    capsys: pytest.CaptureFixture[str],
) -> None:
    ws = workspace_from_scenario(load_scenario("set1"))
    assert ws.posture == (-1.759, -1.759)
    assert ws.x == pytest.approx((-0.0599, -0.0399)) and ws.y == pytest.approx((1.0769, 1.0969))
    # tune --scenario takes the bounds over the box a run of the scenario uses
    # (arc.gains.gain_workspace): the paper's box for Set 1, which lies inside it
    assert gain_workspace(load_scenario("set1")) == PAPER_WORKSPACE
    m = leg_bounds(load_leg(), PAPER_WORKSPACE)["m_ea_max"]
    g = _json(capsys, ["tune", "--scenario", "set1", "--json"])
    assert g["K3"] == pytest.approx(2 * 1.414 * 60 * m, rel=1e-12)
    # outside the paper's box: the scenario's own box + 10 mm (docs/gain_tuning.md: 42.02 kg)
    tall = ROOT / "sim" / "data" / "scenarios" / "tall_set1.toml"
    m_tall = leg_bounds(load_leg("tall_leg"), gain_workspace(load_scenario(str(tall))))
    g = _json(capsys, ["tune", "--leg", "tall_leg", "--scenario", str(tall), "--json"])
    assert g["inputs"]["m_ea_max"] == pytest.approx(m_tall["m_ea_max"], rel=1e-15)
    assert g["inputs"]["m_ea_max"] == pytest.approx(42.02, abs=0.005)


def test_unknown_scenario_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--scenario", "nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_tune_scenario_takes_the_scenarios_leg_and_gains_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # tall_set1 names leg = "tall_leg" and gains = "tall_leg": tune --scenario uses both, as a
    # run of it does (before, it took the default leg, which does not reach the scenario)
    from arc.gains import load_design_inputs
    from sim.model.setup import build_setup

    g = _json(capsys, ["tune", "--scenario", "tall_set1", "--json"])
    rule = build_setup("tall_set1").gains.rule
    assert g["inputs"]["m_ea_max"] == rule["m_ea_max"] and g["K3"] == rule["K3"]
    # the other tables of a gains file it writes are the scenario's gains file's
    out = tmp_path / "g.toml"
    assert main(["tune", "--scenario", "tall_set1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert load_design_inputs(out)["c1"] == load_design_inputs("tall_leg")["c1"]
    assert load_design_inputs(out)["c1"] != load_design_inputs("default")["c1"]


def test_tune_says_which_gains_it_prints(capsys: pytest.CaptureFixture[str]) -> None:
    # the defaults are the paper's worked example (m_ea_max = 56 kg, phi3_min = 180), which no
    # packaged run uses; --from-leg gives those of a run of set1..set4
    from arc.tuning import PAPER_INPUTS
    from sim.model.setup import build_setup

    assert main(["tune"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "paper's worked example" in first and "no packaged run uses them" in first
    assert PAPER_INPUTS["phi3_min"] == 180.0 and "phi3_min = 180" in first
    g = _json(capsys, ["tune", "--from-leg", "--json"])
    rule = build_setup("set1", interface="paper").gains.rule
    assert g["K3"] == rule["K3"] and g["Gamma2"] == rule["Gamma2"]
    assert main(["tune", "--from-leg"]) == 0
    assert "packaged sets 1-4" in capsys.readouterr().out.splitlines()[0]


def test_tune_out_without_a_scenario_writes_what_a_run_uses(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # found by hand: `tune --out` wrote the paper's worked-example inputs (phi3_min = 180),
    # which no packaged run uses; --out now takes the bounds from the leg as a run does: the
    # file written gives a run the gains printed, and with no option it gives the packaged ones
    from arc.gains import default_gains, load_design_inputs
    from exodyn import load_interface_params
    from sim.model.setup import build_setup

    out = tmp_path / "g.toml"
    assert main(["tune", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "--out takes them from the leg" in printed.splitlines()[0]
    assert load_design_inputs(out)["rule"] == load_design_inputs("default")["rule"]
    packaged = build_setup("set1", interface="paper").gains.rule
    written = default_gains(load_leg(), load_interface_params("paper"), design_path=out).rule
    assert written["K3"] == packaged["K3"] and written["Gamma2"] == packaged["Gamma2"]
    assert f"{packaged['K3']:g}" in printed  # the table printed is that run's
    # an option given changes both, consistently
    out2 = tmp_path / "g2.toml"
    assert main(["tune", "--bandwidth", "10", "60", "400", "--out", str(out2), "--json"]) == 0
    g = json.loads(capsys.readouterr().out)
    rule2 = default_gains(load_leg(), load_interface_params("paper"), design_path=out2).rule
    assert g["K4"] == rule2["K4"] == 80.0 and g["K3"] == rule2["K3"] == packaged["K3"]
