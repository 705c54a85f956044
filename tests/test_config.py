"""Tests of exodyn.config through the three TOML loaders (hydraulics, leg, interface), and of
the kinds of field it checks (integers, text, nested tables, arrays of tables, lists).

Each bad file is the packaged file with one edit, written into tmp_path; the error must be a
ParameterError that names the file, the key, the value received and the allowed range. A valid
edited file must load exactly the values written into it.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from exodyn.config import as_plain_dict, from_mapping, param, validate_instance
from exodyn.errors import ParameterError
from exodyn.hydraulics import load_hydraulic_params
from exodyn.interface import load_interface_params
from exodyn.leg import LegParams, load_leg_params

PARAMS = Path(__file__).resolve().parent.parent / "exodyn" / "params"


def edited(tmp_path: Path, name: str, old: str, new: str) -> Path:
    """The packaged ``name`` with exactly one occurrence of ``old`` replaced by ``new``."""
    text = (PARAMS / name).read_text()
    assert text.count(old) == 1, old
    path = tmp_path / f"edited_{name}"
    path.write_text(text.replace(old, new))
    return path


def file_and(path: Path, rest: str) -> str:
    return "^" + re.escape(str(path)) + ": " + rest


# ============================================================================ hydraulics.toml
@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "stroke = 0.10 ",
            "stroke = 0.10\nstrok = 0.1\n",
            r"unknown key 'hydraulics\.strok'; allowed keys: .*\bstroke\b",
        ),
        (
            "bulk_modulus = 7.0e8",
            'bulk_modulus = "7e8"',
            r"key 'hydraulics\.bulk_modulus': expected a number in \(0, 1e\+11\] Pa, got '7e8'",
        ),
        (
            "bulk_modulus = 7.0e8",
            "bulk_modulus = -7.0e8",
            r"key 'hydraulics\.bulk_modulus' = -700000000\.0 is out of range; allowed \(0, 1e\+11\] Pa",
        ),
        (
            "bulk_modulus = 7.0e8",
            "bulk_modulus = true",
            r"key 'hydraulics\.bulk_modulus': expected a number in \(0, 1e\+11\] Pa, got True",
        ),
        (
            "tank_pressure = 0.1e6",
            "tank_pressure = 12.0e6",
            r"tank_pressure = 12000000\.0 Pa must be below supply_pressure = 10000000\.0 Pa",
        ),
        (
            "a = 0.06         # m, joint to first mount",
            "a = -0.06",
            r"key 'knee\.a' = -0\.06 is out of range; allowed \(0, 2\] m",
        ),
        (
            "valve_limit = 10.0",
            "valve_limit = 10.0\nknee = 5",
            r"unknown key 'hydraulics\.knee'; the knee mount is the table \[knee\]",
        ),
        ("q_mid = -0.43", "", r"missing key\(s\) hip\.q_mid"),
        ("[hip]", "[hipp]", r"unknown table \[hipp\]; allowed tables: hip, hydraulics, knee"),
        ("[knee]", "[knee]\n[knee]", r"not valid TOML: .*"),
    ],
    ids=[
        "unknown key",
        "string for number",
        "negative bulk modulus",
        "bool for number",
        "tank above supply",
        "negative mount arm",
        "mount key in the main table",
        "missing key",
        "unknown table",
        "duplicate table",
    ],
)
def test_bad_hydraulics_file(tmp_path, old, new, message):
    path = edited(tmp_path, "hydraulics.toml", old, new)
    with pytest.raises(ParameterError, match=file_and(path, message)):
        load_hydraulic_params(path)


def test_missing_hydraulics_table(tmp_path):
    text = (PARAMS / "hydraulics.toml").read_text()
    path = tmp_path / "no_hip.toml"
    path.write_text(text[: text.index("[hip]")])
    with pytest.raises(ParameterError, match=file_and(path, r"missing table \[hip\]$")):
        load_hydraulic_params(path)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(ParameterError, match=r"parameter file not found: " + re.escape(str(path))):
        load_hydraulic_params(path)


def test_valid_hydraulics_file_loads_the_values_written(tmp_path):
    path = edited(tmp_path, "hydraulics.toml", "bulk_modulus = 7.0e8", "bulk_modulus = 1.2e9")
    text = path.read_text().replace("q_mid = 0.78", "q_mid = 0.80")
    path.write_text(text)
    hp = load_hydraulic_params(path)
    assert hp.bulk_modulus == 1.2e9
    assert hp.knee.q_mid == 0.80
    default = as_plain_dict(load_hydraulic_params())
    changed = as_plain_dict(hp)
    default["bulk_modulus"], default["knee"]["q_mid"] = 1.2e9, 0.80
    assert changed == default  # nothing else moved


# ============================================================================ leg.toml
@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "added_payload_mass = 0.0",
            "added_payload_mass = -2.0",
            r"key 'leg\.added_payload_mass' = -2\.0 is out of range; allowed \[0, 1000\] kg",
        ),
        (
            "damping = [0.5, 1.0, 1.0]",
            "damping = [0.5, 1.0]",
            r"key 'leg\.damping': expected a list of 3 numbers each in \[0, 10000\] N m s/rad, got \[0\.5, 1\.0\]",
        ),
        (
            "damping = [0.5, 1.0, 1.0]",
            "damping = [0.5, -1.0, 1.0]",
            r"key 'leg\.damping'\[1\] = -1\.0 is out of range; allowed \[0, 10000\] N m s/rad",
        ),
        (
            "gravity = 9.81",
            "gravity = nan",
            r"key 'leg\.gravity' = nan is out of range; allowed \[0, 100\] m/s\^2",
        ),
        (
            "gravity = 9.81",
            "gravity = 9.81\nmass = 3",
            r"unknown key 'leg\.mass'; allowed keys: added_payload_mass, damping, gravity",
        ),
        ("[leg]", "[legs]", r"unknown table\(s\) \['legs'\]; allowed: \[leg\]"),
    ],
    ids=[
        "negative payload",
        "wrong length",
        "negative damping",
        "nan gravity",
        "unknown key",
        "unknown table",
    ],
)
def test_bad_leg_file(tmp_path, old, new, message):
    path = edited(tmp_path, "leg.toml", old, new)
    with pytest.raises(ParameterError, match=file_and(path, message)):
        load_leg_params(path)


def test_missing_leg_table(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("# nothing\n")
    with pytest.raises(ParameterError, match=file_and(path, r"missing table \[leg\]")):
        load_leg_params(path)


def test_leg_params_arguments_are_validated():
    with pytest.raises(
        ParameterError,
        match=r"LegParams: key 'gravity' = -1 is out of range; allowed \[0, 100\] m/s\^2",
    ):
        LegParams(gravity=-1)
    with pytest.raises(
        ParameterError, match=r"LegParams: key 'added_payload_mass' = inf is out of range"
    ):
        LegParams(added_payload_mass=math.inf)
    assert LegParams(damping=[1, 2, 3]).damping == (1.0, 2.0, 3.0)


# ============================================================================ interface.toml
@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "stiffness = [1.0, 1.0]   # N/m",
            "stiffness = [-1.0, 1.0]",
            r"key 'paper\.stiffness'\[0\] = -1\.0 is out of range; allowed \(0, 1e\+09\] N/m",
        ),
        (
            "damping = [0.0, 0.0]     # N s/m",
            "damping = [0.0, 0.0]\nmass = 1",
            r"unknown key 'paper\.mass'; allowed keys: damping, stiffness",
        ),
    ],
    ids=["negative stiffness", "unknown key"],
)
def test_bad_interface_file(tmp_path, old, new, message):
    path = edited(tmp_path, "interface.toml", old, new)
    with pytest.raises(ParameterError, match=file_and(path, message)):
        load_interface_params("paper", path)


def test_unknown_interface_preset():
    with pytest.raises(
        ParameterError,
        match=r"interface\.toml: unknown interface preset 'strap'; available: cuff, paper",
    ):
        load_interface_params("strap")


def test_interface_presets_are_design_section_4():
    assert load_interface_params("paper").stiffness == (1.0, 1.0)
    assert load_interface_params("cuff").stiffness == (1.0e4, 1.0e4)


# ============================================================================ field kinds
# The kinds a field may hold (exodyn.config.KINDS), on a small dataclass of their own: each
# refuses what it does not hold with the file, the key, the value and what is allowed.
@dataclasses.dataclass(frozen=True)
class _Inner:
    gain: float = param(1.0, lo=0.0, lo_open=True, unit="1/s")


@dataclasses.dataclass(frozen=True)
class _Kinds:
    count: int = param(3, lo=1, hi=10, kind="integer")
    label: str = param("x", kind="text", empty=False, doc="a name")
    inner: _Inner = param(_Inner(), kind="table", of=_Inner)
    raw: dict | None = param(None, kind="table")
    items: tuple = param((), kind="tables", of=_Inner)
    terms: tuple = param((), lo=0.0, many=True)
    rows: tuple = param((), size=2, many=True)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"count": 2.0}, r"key 's\.count': expected an integer in \[1, 10\], got 2\.0"),
        ({"count": True}, r"key 's\.count': expected an integer in \[1, 10\], got True"),
        ({"count": 11}, r"key 's\.count' = 11 is out of range; allowed an integer in \[1, 10\]"),
        ({"label": 5}, r"key 's\.label': expected a non-empty text string \(a name\), got 5"),
        ({"label": ""}, r"key 's\.label': expected a non-empty text string \(a name\), got ''"),
        ({"inner": 1.0}, r"\[s\.inner\] must be a table, got 1\.0"),
        (
            {"inner": {"gain": 0.0}},
            r"key 's\.inner\.gain' = 0\.0 is out of range; allowed \(0, inf\)",
        ),
        ({"inner": {"gian": 1.0}}, r"unknown key 's\.inner\.gian'; allowed keys: gain"),
        ({"raw": [1]}, r"\[s\.raw\] must be a table, got \[1\]"),
        ({"items": {"gain": 1.0}}, r"\[s\.items\] must be an array of tables \[\[s\.items\]\]"),
        ({"items": [{"gain": 1.0}, 2]}, r"\[s\.items\]\[1\] must be a table, got 2"),
        ({"items": [{}, {"gain": -1}]}, r"key 's\.items\[1\]\.gain' = -1 is out of range"),
        ({"terms": 1.0}, r"key 's\.terms': expected a list \(one entry per term\), got 1\.0"),
        (
            {"terms": [1.0, -2.0]},
            r"key 's\.terms'\[1\] = -2\.0 is out of range; allowed \[0, inf\)",
        ),
        ({"rows": [[1.0, 2.0], [3.0]]}, r"key 's\.rows'\[1\]: expected a list of 2 numbers"),
    ],
)
def test_each_kind_refuses_what_it_does_not_hold(data, message):
    with pytest.raises(ParameterError, match="^f\\.toml: .*" + message):
        from_mapping(_Kinds, data, "f.toml", "s")


def test_each_kind_keeps_what_it_holds():
    got = from_mapping(
        _Kinds,
        {
            "count": 10,
            "label": "y",
            "inner": {"gain": 2},
            "raw": {"a": 1},
            "items": [{}, {"gain": 3.0}],
            "terms": [0, 1.5],
            "rows": [[1, 2], [3, 4]],
        },
        "f.toml",
        "s",
    )
    assert got == _Kinds(
        count=10,
        label="y",
        inner=_Inner(2.0),
        raw={"a": 1},
        items=(_Inner(), _Inner(3.0)),
        terms=(0.0, 1.5),
        rows=((1.0, 2.0), (3.0, 4.0)),
    )
    assert type(got.count) is int and type(got.inner.gain) is float
    # an instance given in code is kept as it is; a value out of range is refused the same way
    inner = _Inner(5.0)
    assert from_mapping(_Kinds, {"inner": inner}, "f.toml").inner is inner
    with pytest.raises(ParameterError, match=r"^<arguments>: key 'count' = 0 is out of range"):
        validate_instance(_Kinds(count=0))


def test_an_unknown_kind_is_a_programming_error():
    with pytest.raises(ValueError, match="kind must be one of"):
        param(0.0, kind="vector")
