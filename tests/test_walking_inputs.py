"""Bad input to a walking run is refused before any run, with one line naming the value
(docs/design.md §10, issue contract): a gait out of reach, a duty factor of 0.5 or less, a
URDF without two feet or with a foot that is not a leaf, a gait past a cylinder's stroke, a
start below the ground. Through the command line: exit status 2 and one error line."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from exodyn.errors import ModelError, ParameterError
from exodyn.walking.model import WalkingModel, walking_urdf_path
from sim.cli.main import main
from sim.model.scenario import load_scenario, scenario_path


def _walk(**gait: float) -> dict:
    data = tomllib.loads(scenario_path("walk").read_text())
    data["gait"].update(gait)
    return data


def _error_line(capsys: pytest.CaptureFixture, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    return err[-1]


def _write(tmp_path: Path, data: dict, name: str = "bad.toml") -> Path:
    from exodyn.toml_writer import dumps

    path = tmp_path / name
    path.write_text(dumps(data))
    return path


def test_duty_factor_without_double_support(tmp_path, capsys):
    line = _error_line(
        capsys, ["simulate", "--scenario", str(_write(tmp_path, _walk(duty_factor=0.5)))]
    )
    assert "duty_factor" in line and "0.5" in line and "double support" in line


def test_gait_out_of_reach_names_the_time_and_pose(tmp_path, capsys):
    line = _error_line(
        capsys, ["simulate", "--scenario", str(_write(tmp_path, _walk(step_length=0.9)))]
    )
    assert "out of reach" in line
    assert re.search(r"t = \d+\.\d+ s", line) and "hip (" in line and "ankle (" in line


def test_straight_knee_refused():
    with pytest.raises(ParameterError, match="knee too straight"):
        load_scenario(_walk(hip_height=0.858, step_length=0.2))


def test_gait_past_a_cylinder_stroke_refused_before_the_run():
    from sim.model.setup import build_setup

    with pytest.raises(ParameterError, match=r"past its cylinder's stroke"):
        build_setup(load_scenario(_walk(hip_height=0.3)), "walk-pd")


def _urdf_without(tmp_path: Path, pattern: str, replacement: str = "") -> Path:
    text = walking_urdf_path().read_text()
    new = re.sub(pattern, replacement, text, count=1, flags=re.S)
    assert new != text
    path = tmp_path / "exo.urdf"
    path.write_text(new)
    return path


def test_urdf_without_two_feet(tmp_path):
    text = walking_urdf_path().read_text().replace("right_sole", "right_plate")
    bad = tmp_path / "exo.urdf"
    bad.write_text(text)
    with pytest.raises(ModelError, match=r"two feet: frame\(s\) right_sole missing"):
        WalkingModel(bad)


def test_urdf_with_a_foot_that_is_not_a_leaf(tmp_path, capsys):
    extra = (
        '<link name="toe_tip"><inertial><mass value="0.1"/>'
        '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>'
        '<joint name="left_toe_joint_extra" type="revolute"><parent link="left_foot"/>'
        '<child link="toe_tip"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    bad = _urdf_without(tmp_path, r"</robot>", extra)
    with pytest.raises(ModelError, match="not a leaf"):
        WalkingModel(bad)
    data = _walk()
    data["walking"]["urdf"] = str(bad)
    line = _error_line(capsys, ["simulate", "--scenario", str(_write(tmp_path, data))])
    assert "not a leaf" in line and "urdf" in line
