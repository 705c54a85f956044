"""Helpers of the command-line tests (tests/test_cli*.py, tests/test_report.py): running
``exodyn`` in-process, recognising a one-line usage error, a PNG, and small synthetic results."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim import cli
from sim.results.result import SimulationResult

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = "0.01"  # s: 10 control periods, enough for every metric


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """Run ``exodyn argv`` in-process; return (exit code, stdout, stderr)."""
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(err: str, *needles: str) -> None:
    """A usage error: no traceback, an ``error:`` line naming the problem."""
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG_MAGIC


def synthetic_result(n: int = 51, status: str = "complete", controller: str = "farc-c2-l1"):
    """A small result of the right shape, with the parameters the closed form reads."""
    t = np.arange(n) * 1e-3
    wave = 0.01 * np.sin(np.pi * t / 2 - np.pi / 2)
    x_h = np.column_stack([-0.0499 + wave, 1.0869 + wave])
    x_e = np.column_stack([x_h - 1e-5 * np.sin(t)[:, None], np.full(n, -1.759)])
    force = 1.0 * (x_h - x_e[:, :2])
    u = np.column_stack([0.1 * np.sin(10 * t), 0.2 * np.cos(10 * t)])
    return SimulationResult(
        signals={"t": t, "F_hm": force, "u": u, "u_cmd": u, "x_h": x_h, "x_e": x_e},
        scenario={"name": "set1", "duration": float(t[-1])},
        parameters={
            "plant": {"interface": {"stiffness": [1.0, 1.0], "damping": [0.0, 0.0]}},
            "gains": {
                "high": {"K1": [20.0, 20.0], "Gamma1": [0.0, 0.0, 100.0, 100.0]},
                "high_c1": {"K1": [1.0, 5.0], "Gamma1": [0.0, 0.0, 5.0, 15.0]},
            },
        },
        controller=controller,
        backend="python",
        meta={"status": status, "message": f"synthetic {status}", "wall_time": 0.0},
    )


def paper_set1_signals(duration: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Set 1's x_h over ``duration`` at 1 ms."""
    t = np.arange(int(round(duration / 1e-3)) + 1) * 1e-3
    wave = 0.01 * np.sin(np.pi * t / 2 - np.pi / 2)
    return t, np.column_stack([-0.0499 + wave, 1.0869 + wave])
