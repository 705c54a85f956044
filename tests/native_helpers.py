"""Helpers of the native-backend equivalence tests (tests/test_native.py,
tests/test_native_realistic.py): the comparison rule of their module docstrings."""

from __future__ import annotations

import dataclasses

import numpy as np
from conftest import signal_differences

from sim import backends
from sim.loop import OPTIONAL_SIGNALS, SIGNAL_NAMES, run_python
from sim.model.scenario import load_scenario
from sim.model.setup import build_setup

TOL = 1e-9
DERIVATIVE_TOL = 1e-12
SETS = ("set1", "set2", "set3", "set4")
VALVE_LIMIT = 10.0  # V, full scale of u and u_cmd (exodyn/params/hydraulics.toml)
# Signals compared on a larger scale than their own peak (see the module docstring and
# tests/conftest.py): each also meets a looser bound on its own peak (OWN_PEAK_TOL).
OWN_PEAK_TOL = {"z2": 1e-5, "z3": 1e-5, "z4": 1e-5, "u": 1e-8, "u_cmd": 1e-8}


def scenario(name: str, duration: float, substeps: int = 2, **changes):
    sc = load_scenario(name).with_duration(duration)
    return dataclasses.replace(sc, substeps=substeps, **changes)


def both(sc, controller: str, integrator: str = "rk4", **kw):
    """(python result, native result) from two independent setups; fixed-step RK4 with the
    scenario's substeps unless ``integrator`` says otherwise."""
    ref = run_python(build_setup(sc, controller, **kw), integrator=integrator)
    nat = backends.run_native(build_setup(sc, controller, **kw), integrator=integrator)
    return ref, nat


def differences(ref: dict, nat: dict) -> dict[str, float]:
    """max|native - python| / scale per signal (the rule of tests/conftest.py)."""
    assert set(SIGNAL_NAMES) <= set(ref) <= set(SIGNAL_NAMES) | set(OPTIONAL_SIGNALS)
    for name in ref:
        assert ref[name].dtype == nat[name].dtype == np.float64, name
    return signal_differences(ref, nat, VALVE_LIMIT)


def assert_equivalent(ref, nat, tol: float = TOL, own_scale: float = 1.0) -> dict[str, float]:
    assert ref.backend == "python" and nat.backend == "native"
    assert nat.status == ref.status
    assert nat.controller == ref.controller
    assert nat.scenario == ref.scenario
    assert nat.parameters == ref.parameters
    assert set(nat.meta) == set(ref.meta)
    assert nat.meta["message"] == ref.meta["message"]
    np.testing.assert_array_equal(nat.signals["t"], ref.signals["t"])
    diff = differences(ref.signals, nat.signals)
    bad = {k: v for k, v in diff.items() if not v <= tol}
    assert not bad, f"signals beyond {tol:g} (relative): {bad}"
    own = {
        k: float(np.max(np.abs(ref.signals[k] - nat.signals[k])))
        / max(float(np.max(np.abs(ref.signals[k]))), 1e-300)
        for k in OWN_PEAK_TOL
    }
    bad = {k: v for k, v in own.items() if not v <= OWN_PEAK_TOL[k] * own_scale}
    assert not bad, f"signals beyond their own-peak bounds {OWN_PEAK_TOL}: {bad}"
    worst = max(diff, key=diff.get)
    print(
        f"worst {worst} {diff[worst]:.2e}; own peak: "
        + ", ".join(f"{k} {v:.1e}" for k, v in own.items())
    )
    return diff
