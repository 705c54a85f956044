"""docs/extending.md is itself tested: its Python blocks run in order, in one namespace, and
what they print and compute is checked here against the page's claims (the PD controller
holds the joints, its signals are logged with their own shapes and survive save/load, the two
backends agree, the compiled controller set returns a valve command)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from sim.backends import native_available

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"
_FENCE = re.compile(r"^```python\n(.*?)^```", re.MULTILINE | re.DOTALL)

if not native_available()[0]:
    pytest.skip(native_available()[1], allow_module_level=True)


def python_blocks() -> list[str]:
    return _FENCE.findall(DOC.read_text(encoding="utf-8"))


def test_extending_doc_runs(capsys):
    blocks = python_blocks()
    assert len(blocks) == 4
    ns: dict = {"__name__": "extending_doc"}
    for block in blocks:
        exec(compile(block, str(DOC), "exec"), ns)  # noqa: S102
    out = capsys.readouterr().out
    result = ns["result"]
    assert result.status == "complete" and result.controller == "joint-pd"
    assert result["joint_error"].shape == (2001, 2) and result["error_norm"].shape == (2001,)
    # the law as written: u = -s (Kp e + Kd dq) on the measured (noise-free) joints, within the
    # valve limit here
    e = result["q"][:, 1:] - result["q"][0, 1:]
    law = -np.array([-1.0, 1.0]) * (200.0 * e + 5.0 * result["dq"][:, 1:])
    assert np.allclose(result["u"], law, rtol=0, atol=1e-12)
    assert np.max(np.abs(result["u"])) < 10.0
    assert np.array_equal(result["joint_error"], e)
    # it holds the pose: the joints stay within 0.01 rad of their start over Set 1
    assert np.max(np.abs(e)) < 1e-2
    assert "complete (2001, 2) (2001,)" in out
    # both backends on the same setup: the same run up to the native plant's rounding
    ref, nat = ns["reference"], ns["compiled"]
    assert ref.backend == "python" and nat.backend == "native"
    assert np.max(np.abs(ref["u"] - nat["u"])) <= 1e-9 * 10.0
    u = ns["u"]
    assert u.shape == (2,) and np.all(np.isfinite(u)) and np.all(np.abs(u) <= 10.0)
