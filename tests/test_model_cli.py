"""``exodyn simulate|compare|tune --leg FILE.urdf --hydraulics FILE.toml --gains FILE.toml`` and
``exodyn tune --out FILE.toml``: a model of the user's own on the command line.

Oracles: a payload 5 kg heavier in the URDF adds exactly 5 kg to M_ea (a point mass fixed to
the back moves with the back point when the back angle is prescribed, so it adds m I_2 to the
Cartesian mass of Eq. 7 at every pose, and 5 to its largest eigenvalue); the gains a run uses
with ``--gains FILE`` are those ``tune`` printed when it wrote FILE (Eq. 34: K1 = 2 xi_d1 omega_d1,
K3 = 2 xi_d2 omega_d2 sup lambda_max(M_ea), ...); the parameters recorded by a run are the files'.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arc.gains import PAPER_WORKSPACE, leg_bounds
from arc.gains_file import design_inputs, load_gains
from exodyn import load_leg
from sim.cli import main
from sim.results.result import SimulationResult

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def heavy_urdf(tmp_path: Path) -> Path:
    src = (ROOT / "urdf" / "stance_leg.urdf").read_text()
    assert src.count('<mass value="20.0"/>') == 1  # the payload link
    p = tmp_path / "heavy_leg.urdf"
    p.write_text(src.replace('<mass value="20.0"/>', '<mass value="25.0"/>'))
    return p


@pytest.fixture
def high_pressure(tmp_path: Path) -> Path:
    src = (ROOT / "exodyn" / "params" / "hydraulics.toml").read_text()
    assert "supply_pressure = 10.0e6" in src
    p = tmp_path / "hydraulics.toml"
    p.write_text(src.replace("supply_pressure = 10.0e6", "supply_pressure = 12.0e6"))
    return p


def _json(capsys, argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_tune_leg_file_bounds(capsys, heavy_urdf):
    m0 = leg_bounds(load_leg(), PAPER_WORKSPACE)["m_ea_max"]
    g = _json(capsys, ["tune", "--leg", str(heavy_urdf), "--json"])  # --leg implies --from-leg
    assert g["inputs"]["m_ea_max"] == pytest.approx(m0 + 5.0, rel=0, abs=1e-9)
    assert g["K3"] == pytest.approx(2 * 1.414 * 60 * (m0 + 5.0), rel=1e-12)
    g0 = _json(capsys, ["tune", "--from-leg", "--json"])
    assert g0["inputs"]["m_ea_max"] == pytest.approx(m0, rel=1e-15)


def test_tune_out_writes_the_gains_file_that_simulate_reads(capsys, tmp_path):
    out = tmp_path / "gains.toml"
    argv = ["tune", "--from-leg", "--bandwidth", "25", "50", "250", "--beta-ratio", "1.5"]
    g = _json(capsys, [*argv, "--json", "--out", str(out)])
    design = design_inputs(out)  # the format of arc/params/gains.toml, checked on load
    packaged = design_inputs()
    assert design["rule"]["bandwidth"] == [25.0, 50.0, 250.0]
    assert design["rule"]["beta_ratio"] == 1.5
    assert design["rule"]["damping"] == packaged["rule"]["damping"]
    assert {k: v for k, v in design.items() if k != "rule"} == {
        k: v for k, v in packaged.items() if k != "rule"
    }
    gains = load_gains(out)
    assert gains.high.K1 == (g["K1"], g["K1"]) and g["K1"] == pytest.approx(2 * 1.0 * 25.0)
    assert gains.arc.K2 == (g["K2"], g["K2"]) and gains.arc.K3 == (g["K3"], g["K3"])
    assert gains.low.K4 == (g["K4"], g["K4"]) and gains.low.beta_ratio == 1.5
    # the file read back by tune gives the same gains
    assert _json(capsys, ["tune", "--from-leg", "--gains", str(out), "--json"]) == g
    # an existing file is kept without --force
    assert main([*argv, "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert main([*argv, "--out", str(out), "--force"]) == 0

    # simulate with that file runs with those gains
    folder = tmp_path / "run"
    assert main(["simulate", "--duration", "0.02", "--gains", str(out), "--out", str(folder)]) == 0
    result = SimulationResult.load(folder)
    assert result.parameters["gains"] == json.loads(json.dumps(gains.as_dict()))


def test_packaged_design_through_a_file_is_the_default_run(capsys, tmp_path):
    out = tmp_path / "same.toml"
    assert main(["tune", "--from-leg", "--out", str(out)]) == 0
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["simulate", "--duration", "0.05", "--quiet", "--out", str(a)]) == 0
    argv = ["simulate", "--duration", "0.05", "--quiet", "--gains", str(out), "--out", str(b)]
    assert main(argv) == 0
    ra, rb = SimulationResult.load(a), SimulationResult.load(b)
    assert ra.parameters == rb.parameters
    for k, v in ra.signals.items():
        np.testing.assert_array_equal(rb.signals[k], v)


def test_simulate_and_compare_with_leg_and_hydraulics_files(
    capsys, tmp_path, heavy_urdf, high_pressure
):
    folder = tmp_path / "own"
    argv = [
        "simulate",
        "--duration",
        "0.05",
        "--quiet",
        "--leg",
        str(heavy_urdf),
        "--hydraulics",
        str(high_pressure),
        "--out",
        str(folder),
    ]
    assert main(argv) == 0
    own = SimulationResult.load(folder)
    assert own.parameters["plant"]["urdf"] == str(heavy_urdf)
    assert own.parameters["plant"]["hydraulics"]["supply_pressure"] == 12.0e6
    assert own.parameters["nominal"]["hydraulics"]["supply_pressure"] == 12.0e6
    # the gains follow the leg (Eq. 34: K3 = 2 xi omega sup lambda_max(M_ea))
    m0 = leg_bounds(load_leg(), PAPER_WORKSPACE)["m_ea_max"]
    assert own.parameters["gains"]["arc"]["K3"][0] == pytest.approx(
        2 * 1.414 * 60 * (m0 + 5.0), rel=1e-12
    )
    cmp_dir = tmp_path / "cmp"
    argv = [
        "compare",
        "--duration",
        "0.02",
        "--quiet",
        "--controllers",
        "farc-c2-l1",
        "--leg",
        str(heavy_urdf),
        "--out",
        str(cmp_dir),
    ]
    assert main(argv) == 0


def test_bad_model_files_are_usage_errors(capsys, tmp_path):
    assert main(["simulate", "--leg", str(tmp_path / "none.urdf")]) == 2
    assert "none.urdf" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[rule]\nbandwidth = [1.0, 2.0, 3.0]\n")
    assert main(["simulate", "--gains", str(bad)]) == 2
    assert "bad.toml" in capsys.readouterr().err
    assert main(["compare", "--hydraulics", str(bad)]) == 2
    assert "bad.toml" in capsys.readouterr().err


def test_gains_file_follows_the_scenarios_leg_and_workspace(capsys, tmp_path):
    # the packaged design inputs through a file, on a scenario outside the paper's box with
    # its own leg: the run's gains are the rule's for that leg over that scenario's box
    out = tmp_path / "packaged.toml"
    tall = str(ROOT / "sim" / "data" / "scenarios" / "tall_set1.toml")
    assert main(["tune", "--leg", "tall_leg", "--scenario", tall, "--out", str(out)]) == 0
    a, b = tmp_path / "a", tmp_path / "b"
    base = ["simulate", "--scenario", tall, "--duration", "0.02", "--quiet"]
    assert main([*base, "--out", str(a)]) == 0
    assert main([*base, "--gains", str(out), "--out", str(b)]) == 0
    ra, rb = SimulationResult.load(a), SimulationResult.load(b)
    assert rb.parameters["gains"] == ra.parameters["gains"]
    assert ra.parameters["plant"]["urdf"].endswith("tall_leg.urdf")
