"""Paths given for a parameter, scenario, gains, sensor or URDF file that exist but are not
regular files (a folder, a device, a named pipe) are named for what they are, not "not found";
an oversized parameter file is refused with its size before it is read.

Oracle: the kind of each path is made by the test itself (tmp_path, os.mkfifo, /dev/null) and
checked with ``stat`` independently of exodyn.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from arc.gains import gains_path
from exodyn import ModelError, ParameterError, StanceLeg, leg_urdf_path, load_hydraulic_params
from exodyn.config import MAX_INPUT_BYTES, not_a_file, read_toml
from sim.cli import main
from sim.model.scenario import load_scenario, scenario_path
from sim.model.sensors import load_sensors

DEVNULL = Path("/dev/null")


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)
    assert stat.S_ISFIFO(os.stat(path).st_mode)
    return path


def test_not_a_file_names_each_kind(tmp_path, fifo):
    assert stat.S_ISCHR(os.stat(DEVNULL).st_mode)
    regular = tmp_path / "a.toml"
    regular.write_text("")
    assert not_a_file(tmp_path) == f"{tmp_path}: a folder, not a TOML file"
    assert not_a_file(DEVNULL) == "/dev/null: a character device, not a regular file"
    assert not_a_file(fifo) == f"{fifo}: a named pipe (FIFO), not a regular file"
    assert not_a_file(regular) is None
    assert not_a_file(tmp_path / "absent.toml") is None
    assert not_a_file(regular / "below") is None  # a path through a file does not exist


@pytest.mark.parametrize(
    ("load", "missing"),
    [
        (read_toml, r"parameter file not found"),
        (load_hydraulic_params, r"parameter file not found"),
        (gains_path, r"gains file not found"),
        (load_sensors, r"sensor file not found"),
        (scenario_path, r"unknown scenario"),
        (load_scenario, r"unknown scenario"),
    ],
)
def test_every_toml_reader_says_what_the_path_is(tmp_path, fifo, load, missing):
    with pytest.raises(ParameterError, match="^" + re.escape(f"{tmp_path}: a folder, not a")):
        load(tmp_path)
    with pytest.raises(
        ParameterError, match="^" + re.escape("/dev/null: a character device, not a regular file")
    ):
        load(DEVNULL)
    with pytest.raises(ParameterError, match=re.escape(f"{fifo}: a named pipe (FIFO)")):
        load(fifo)  # refused without opening it (opening a FIFO blocks)
    with pytest.raises(ParameterError, match=missing):
        load(tmp_path / "absent.toml")


def test_a_urdf_path_that_is_a_folder_or_device(tmp_path):
    for load in (leg_urdf_path, StanceLeg):
        with pytest.raises(ModelError, match="^" + re.escape(f"{tmp_path}: a folder, not a URDF")):
            load(tmp_path)
    with pytest.raises(ModelError, match="^" + re.escape("/dev/null: a character device")):
        StanceLeg(DEVNULL)


def test_a_scenario_leg_key_naming_a_folder(tmp_path):
    (tmp_path / "legs").mkdir()
    text = (scenario_path("set1")).read_text()
    path = tmp_path / "s.toml"
    path.write_text('leg = "legs"\n' + text)
    with pytest.raises(
        ParameterError,
        match=re.escape(f"{path}: key 'leg' = 'legs': {tmp_path / 'legs'}: a folder, not a file"),
    ):
        load_scenario(path)


def test_an_oversized_parameter_file_is_refused_with_its_size(tmp_path):
    path = tmp_path / "huge.toml"
    text = (Path(scenario_path("set1"))).read_text()
    path.write_text(text + "#" * (MAX_INPUT_BYTES + 2_000_000 - len(text)) + "\n")
    with pytest.raises(ParameterError, match=re.escape(f"{path}: 12.0 MB, larger than the 10 MB")):
        read_toml(path)


@pytest.mark.parametrize(
    "argv",
    [
        ["tune", "--hydraulics", "{dir}"],
        ["tune", "--hydraulics", "/dev/null"],
        ["simulate", "--hydraulics", "{dir}", "--duration", "0.01"],
        ["simulate", "--gains", "/dev/null", "--duration", "0.01"],
        ["tune", "--leg", "{dir}"],
    ],
)
def test_the_command_line_names_the_path_kind_and_exits_2(tmp_path, capsys, argv):
    argv = [a.replace("{dir}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "not found" not in err
    assert re.search(
        r"a folder, not a (TOML|URDF) file|a character device, not a regular file", err
    )
