"""Scenarios: the packaged Sets 1-4, user scenarios (sinusoids or CSV samples), validation."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from exodyn.errors import ParameterError
from sim.model.scenario import SCENARIO_NAMES, load_scenario

SET1 = """
name = "mine"
duration = 2.0
[human]
offset = [-0.0499, 1.0869]
amplitude = [[0.01, 0.01]]
omega = [1.5707963267948966]
phase = [-1.5707963267948966]
[posture]
offset = [-1.759]
"""


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_packaged_sets_follow_design_section_6() -> None:
    w = math.pi / 2
    for name in SCENARIO_NAMES:
        sc = load_scenario(name)
        assert sc.duration == 10.0 and sc.dt == 1e-3 and sc.substeps == 20
        for t in (0.0, 0.37, 3.1):
            xh = sc.human.evaluate(t)[0]
            expected = np.array([-0.0499, 1.0869]) + 0.01 * math.sin(w * t - w)
            assert np.allclose(xh, expected, rtol=0, atol=1e-15)
    assert load_scenario("set1").posture.evaluate(1.3)[0][0] == -1.759
    s3 = load_scenario("set3").posture
    for t in (0.0, 0.7, 2.2):
        pos, vel, acc = s3.evaluate(t)
        assert pos[0] == pytest.approx(-1.559 + 0.2 * math.sin(w * t - w), abs=1e-15)
        assert vel[0] == pytest.approx(0.2 * w * math.cos(w * t - w), abs=1e-15)
        assert acc[0] == pytest.approx(-0.2 * w * w * math.sin(w * t - w), abs=1e-15)
    assert load_scenario("set2").plant_overrides == {"added_payload_mass": 2.72}
    assert load_scenario("set4").interface_damping == (0.07, 0.07)


def test_sinusoid_derivatives_match_finite_differences() -> None:
    tr = load_scenario("set3").human
    h = 1e-6
    for t in (0.3, 1.9):
        pos, vel, acc = tr.evaluate(t)
        fd_v = (tr.evaluate(t + h)[0] - tr.evaluate(t - h)[0]) / (2 * h)
        fd_a = (tr.evaluate(t + h)[1] - tr.evaluate(t - h)[1]) / (2 * h)
        assert np.allclose(vel, fd_v, atol=1e-9) and np.allclose(acc, fd_a, atol=1e-8)


def test_csv_human_trajectory_interpolates_its_samples(tmp_path: Path) -> None:
    t = np.linspace(0.0, 4.0, 401)
    x = -0.05 + 0.01 * np.sin(1.3 * t)
    y = 1.08 + 0.005 * np.cos(0.7 * t)
    np.savetxt(
        tmp_path / "human.csv",
        np.column_stack([t, x, y]),
        delimiter=",",
        header="t,x,y",
        comments="",
    )
    p = _write(
        tmp_path,
        SET1.replace(
            "[human]\noffset = [-0.0499, 1.0869]\namplitude = [[0.01, 0.01]]\n"
            "omega = [1.5707963267948966]\nphase = [-1.5707963267948966]",
            '[human]\ncsv = "human.csv"\ncolumns = ["x", "y"]',
        ),
    )
    sc = load_scenario(p)
    for k in (0, 57, 200, 400):
        assert np.allclose(sc.human.evaluate(t[k])[0], [x[k], y[k]], atol=1e-15)
    # between samples the natural cubic spline follows the smooth signal closely
    pos, vel, _ = sc.human.evaluate(1.2345)
    assert pos[0] == pytest.approx(-0.05 + 0.01 * math.sin(1.3 * 1.2345), abs=1e-9)
    assert vel[0] == pytest.approx(0.013 * math.cos(1.3 * 1.2345), abs=1e-6)
    # held at the end with zero derivatives
    end = sc.human.evaluate(10.0)
    assert np.allclose(end[0], [x[-1], y[-1]]) and not end[1].any()


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("duration = 2.0", "duration = -1.0"),
        ("duration = 2.0", 'duration = "long"'),
        ("[posture]", "[postures]"),
        ("offset = [-1.759]", "offset = [-1.759, 0.0]"),
        ("omega = [1.5707963267948966]", "omega = [-1.0]"),
        ("[posture]", "[noise]\nforce = -1.0\n[posture]"),
        ("[posture]", "[noise]\nseed = 1.5\n[posture]"),
        ("[posture]", "[plant]\nadded_payload_mass = -2.0\n[posture]"),
        ("[posture]", "[plant]\npayload = 2.0\n[posture]"),
        ("[posture]", "[sampling]\nsubsteps = 0\n[posture]"),
        ("[posture]", "[interface]\ndamping = [0.07]\n[posture]"),
        ("[posture]", "[[payload_change]]\ntime = 1.0\n[posture]"),
        ("[posture]", "colour = 1\n[posture]"),
    ],
)
def test_validation_errors_name_the_file_and_key(tmp_path: Path, old: str, new: str) -> None:
    p = _write(tmp_path, SET1.replace(old, new, 1))
    with pytest.raises(ParameterError) as info:
        load_scenario(p)
    msg = str(info.value)
    assert str(p) in msg
    key = {
        "duration": "duration",
        "[postures]": "postures",
        "offset": "offset",
        "omega": "omega",
        "force": "force",
        "seed": "seed",
        "added_payload_mass": "added_payload_mass",
        "payload =": "payload",
        "substeps": "substeps",
        "damping": "damping",
        "payload_change": "payload_change",
        "colour": "colour",
    }
    assert any(k in new and v in msg for k, v in key.items()), msg


def test_missing_csv_and_unknown_scenario(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        SET1.replace(
            "[posture]\noffset = [-1.759]", '[posture]\ncsv = "nope.csv"\ncolumns = ["z"]'
        ),
    )
    with pytest.raises(ParameterError, match="nope.csv"):
        load_scenario(p)
    with pytest.raises(ParameterError, match="set1, set2, set3, set4"):
        load_scenario("set9")


def test_the_tall_leg_scenario_loads_by_name_and_names_its_leg():
    """``tall_set1`` is packaged (not one of the paper's sets): it loads by name, runs the
    packaged tall leg, and the unknown-name message lists it."""
    from sim.model.scenario import PACKAGED_SCENARIOS

    sc = load_scenario("tall_set1")
    assert "tall_set1" in PACKAGED_SCENARIOS and "tall_set1" not in SCENARIO_NAMES
    assert Path(sc.leg).name == "tall_leg.urdf"
    with pytest.raises(ParameterError, match=r"set4, tall_set1\) nor an existing file"):
        load_scenario("nope")


def _table_text(section: str, key: str, value: object) -> str:
    """A scenario line setting ``section.key`` (``section`` "" for the top level)."""
    line = f"{key} = {value!r}".replace("'", '"')
    if not section:
        return line + "\n" + SET1.replace("duration = 2.0\n", "")
    if section == "payload_change":
        rest = {"time": 1.0, "added_payload_mass": 1.0}
        rest.pop(key)
        other = "".join(f"{k} = {v!r}\n" for k, v in rest.items())
        return SET1 + f"[[payload_change]]\n{other}{line}\n"
    return SET1 + f"[{section}]\n{line}\n"


def _bounded_fields():
    """(section, key, a value outside the declared range) for every bounded number or integer
    of every table class of a scenario file, read off the classes' exodyn.config metadata."""
    from sim.model.scenario import (
        InterfaceTable,
        NoiseSpec,
        PayloadChange,
        PlantTable,
        SamplingTable,
        ScenarioFile,
    )
    from sim.model.sensors import SensorSpec

    tables = [
        ("", ScenarioFile),
        ("sampling", SamplingTable),
        ("interface", InterfaceTable),
        ("plant", PlantTable),
        ("noise", NoiseSpec),
        ("payload_change", PayloadChange),
        ("sensors.force", SensorSpec),
    ]
    out = []
    for section, cls in tables:
        for f in dataclasses.fields(cls):
            meta = f.metadata
            if meta.get("kind", "number") not in ("number", "integer") or not meta:
                continue
            below = meta["lo"] if meta["lo_open"] else meta["lo"] - 1
            if math.isfinite(below):
                value = int(below) if meta["kind"] == "integer" else float(below)
                if meta.get("size"):
                    value = [value] * meta["size"]
                out.append((section, f.name, value))
            if math.isfinite(meta["hi"]):
                value = int(meta["hi"]) + 1 if meta["kind"] == "integer" else meta["hi"] * 2 + 1
                out.append((section, f.name, [value] * meta["size"] if meta["size"] else value))
    return out


@pytest.mark.parametrize(("section", "key", "value"), _bounded_fields())
def test_every_bounded_key_of_every_table_is_refused_out_of_range(tmp_path, section, key, value):
    # one validation mechanism: the ranges come from the table classes (exodyn.config.param)
    path = _write(tmp_path, _table_text(section, key, value))
    name = f"{section}.{key}" if section else key
    if section == "payload_change":
        name = f"payload_change[0].{key}"
    with pytest.raises(ParameterError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: key '{name}'") and "out of range; allowed" in msg, msg


def test_a_csv_path_that_is_not_text_is_named(tmp_path):
    # the loader raised a bare TypeError here before the tables went through exodyn.config
    path = _write(tmp_path, SET1.replace("offset = [-1.759]", "csv = 3\ncolumns = ['q']"))
    with pytest.raises(ParameterError, match=r"key 'posture\.csv': expected a non-empty text"):
        load_scenario(path)


def test_a_plant_override_has_the_range_of_its_hydraulic_parameter(tmp_path):
    from exodyn.hydraulics import HydraulicParams
    from sim.model.scenario import HYDRAULIC_OVERRIDES

    highest = {f.name: f.metadata.get("hi") for f in dataclasses.fields(HydraulicParams)}
    for key in HYDRAULIC_OVERRIDES:
        hi = highest[key]
        assert math.isfinite(hi), key
        with pytest.raises(ParameterError, match=rf"key 'plant\.{key}' = .* is out of range"):
            load_scenario(_write(tmp_path, SET1 + f"[plant]\n{key} = {hi * 2 + 1!r}\n"))


def test_the_gains_key_names_packaged_gains_or_a_file_next_to_the_scenario(tmp_path):
    from arc.gains import gains_path

    sc = load_scenario(_write(tmp_path, 'gains = "tall_leg"\n' + SET1))
    assert sc.gains == str(gains_path("tall_leg")) and Path(sc.gains).is_file()
    assert load_scenario(_write(tmp_path, SET1)).gains is None
    mine = tmp_path / "sub" / "mine.toml"
    mine.parent.mkdir()
    mine.write_text(gains_path("default").read_text())
    sc = load_scenario(_write(tmp_path, 'gains = "sub/mine.toml"\n' + SET1))
    assert sc.gains == str(mine)
    path = _write(tmp_path, 'gains = "nope.toml"\n' + SET1)
    with pytest.raises(ParameterError, match=r"key 'gains' = 'nope.toml': not packaged gains "):
        load_scenario(path)
    with pytest.raises(ParameterError, match=r"key 'gains': expected a non-empty text string"):
        load_scenario(_write(tmp_path, "gains = 3\n" + SET1))


def test_a_scenarios_gains_file_gives_its_runs_their_design_inputs(tmp_path):
    from arc.gains import default_gains, gains_path
    from exodyn import load_interface_params, load_leg
    from sim.model.setup import build_setup

    text = gains_path("default").read_text().replace("Kp = [1.7055e6, 1.7844e6]", "Kp = [1e6, 2e6]")
    (tmp_path / "g.toml").write_text(text)
    setup = build_setup(load_scenario(_write(tmp_path, 'gains = "g.toml"\n' + SET1)))
    assert setup.gains.pid.Kp == (1e6, 2e6)
    # everything else as from the packaged file (the same [rule]); gains= still replaces it
    packaged = default_gains(load_leg(), load_interface_params("paper"))
    assert dataclasses.replace(setup.gains, pid=packaged.pid) == packaged
    assert build_setup(setup.scenario, gains=packaged).gains is packaged
