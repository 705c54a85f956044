"""arc/params/gains.toml is validated like the other parameter files (exodyn.config): every
error names the file, the key and the allowed range."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import arc.gains
from arc.gains import DESIGN_TABLES, load_design_inputs
from exodyn.errors import ParameterError

PACKAGED = Path(arc.gains.__file__).parent / "params" / "gains.toml"


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = PACKAGED.read_text()
    assert text.count(old) == 1, old
    p = tmp_path / "gains.toml"
    p.write_text(text.replace(old, new))
    return p


def test_packaged_file_loads_as_read():
    d = load_design_inputs()
    assert set(d) == set(DESIGN_TABLES)
    assert d["rule"]["bandwidth"] == [10.0, 60.0, 500.0]
    assert d["c1"]["Vf"] == [100.0, 100.0]


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("[l1]\n", "[l_one]\n", r"unknown table\(s\) \['l_one'\]"),
        (
            "[observer]\nbandwidth = 300.0",
            "[observer_x]\nbandwidth = 300.0",
            r"unknown table\(s\) \['observer_x'\]",
        ),
        (
            "beta_ratio = 10.0 ",
            "beta_ratio = 0.5 ",
            r"key 'rule\.beta_ratio' = 0\.5 is out of range; allowed \(1, 1e\+06\]",
        ),
        (
            "bandwidth = [10.0, 60.0, 500.0]",
            "bandwidth = [10.0, -60.0, 500.0]",
            r"key 'rule\.bandwidth'\[1\] = -60\.0 is out of range; allowed \(0, 1e\+06\] rad/s",
        ),
        (
            "bandwidth = [10.0, 60.0, 500.0]",
            "bandwidth = [10.0, 60.0]",
            r"key 'rule\.bandwidth': expected a list of 3 numbers",
        ),
        (
            "Tu = [0.018460, 0.018575]",
            "Tu = [0.018460, 0.0]",
            r"key 'c1\.Tu'\[1\] = 0\.0 is out of range; allowed \(0, 10\] s",
        ),
        ("Vf = [100.0, 100.0]", "Vf = [100.0, 100.0]\nVg = 1.0", r"unknown key 'c1\.Vg'"),
        ("Kd = [3935.4, 4143.2]\n", "", r"missing key\(s\) c1\.Kd"),
        ("derivative_bandwidth = 500.0", 'derivative_bandwidth = "fast"', r"key 'l1\.derivative"),
    ],
)
def test_a_bad_gains_file_names_the_file_key_and_range(tmp_path, old, new, message):
    p = _variant(tmp_path, old, new)
    with pytest.raises(ParameterError, match=re.escape(str(p)) + ".*" + message):
        load_design_inputs(p)


def test_a_missing_table_is_named_not_a_key_error(tmp_path):
    text = PACKAGED.read_text()
    p = tmp_path / "gains.toml"
    p.write_text(text[: text.index("[l1]")])
    with pytest.raises(ParameterError, match=re.escape(f"{p}: missing table [l1]")):
        load_design_inputs(p)
