"""Shared by the result tests: a run's signals and a result made by hand."""

from __future__ import annotations

import numpy as np

from sim.results.result import SimulationResult


def make_signals(n: int = 201, seed: int = 0) -> dict[str, np.ndarray]:
    """Every signal the step loop logs, with random values of the right shapes."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    shapes = {
        "x_h": 2,
        "x_e": 3,
        "F_hm": 2,
        "q": 3,
        "dq": 3,
        "P1": 2,
        "P2": 2,
        "F_L": 2,
        "u": 2,
        "u_cmd": 2,
        "theta_F": 4,
        "theta_q": 0,
        "theta_u": 4,
        "z1a": 2,
        "z2": 2,
        "z3": 2,
        "z4": 2,
        "x_m": 2,
        "dx_m": 2,
        "tau_actd": 2,
        "F_Ld": 2,
    }
    signals: dict[str, np.ndarray] = {"t": t}
    for name, k in shapes.items():
        signals[name] = rng.standard_normal((n, k)) * 10.0 ** rng.integers(-12, 8)
    signals["u"] = np.clip(signals["u_cmd"], -10.0, 10.0)
    signals["tau_ez"] = rng.standard_normal(n)
    signals["P1"] = 5e6 + 1e5 * signals["P1"] / np.max(np.abs(signals["P1"]))
    signals["P2"] = 5e6 + 1e5 * signals["P2"] / np.max(np.abs(signals["P2"]))
    signals["step_ok"] = rng.integers(0, 2, n).astype(bool)
    return signals


def make_result(**overrides) -> SimulationResult:
    kwargs = {
        "signals": make_signals(),
        "scenario": {"name": "set1", "duration": 0.2, "x_ez": -1.759, "amplitude": [0.01, 0.01]},
        "parameters": {
            "leg": {"lengths": [0.43, 0.43, 0.3], "payload": 20.0},
            "hydraulics": {"Ps": 1e7, "beta_e": 7e8, "kq": 2e-9, "u_limit": 10.0},
            "controller": {"K1": [20.0, 20.0], "Gamma1": [0.0, 0.0, 100.0, 100.0]},
        },
        "controller": "farc-c2-l1",
        "backend": "python",
        "meta": {"status": "complete", "message": "", "wall_time": 1.234, "exodyn": "0.1.0"},
    }
    kwargs.update(overrides)
    return SimulationResult(**kwargs)


def assert_same(a: SimulationResult, b: SimulationResult) -> None:
    assert list(a.signals) == list(b.signals)
    for name in a.signals:
        assert a[name].dtype == b[name].dtype, name
        assert a[name].shape == b[name].shape, name
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.scenario == b.scenario
    assert a.parameters == b.parameters
    assert a.meta == b.meta
    assert a.controller == b.controller
    assert a.backend == b.backend
