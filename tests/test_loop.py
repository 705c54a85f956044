"""The step loop: zero-order hold, logged signals, reference integrator, payload changes, noise."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from exodyn.errors import ParameterError
from sim.api import simulate
from sim.loop import SIGNAL_NAMES, run_python
from sim.model.scenario import NoiseSpec, PayloadChange, load_scenario
from sim.model.setup import build_setup


def _short(name: str = "set1", duration: float = 0.03, **changes):
    return dataclasses.replace(load_scenario(name).with_duration(duration), **changes)


def test_every_signal_is_logged_once_per_control_period() -> None:
    r = simulate(_short(duration=0.02), "farc-c2-l1", backend="python")
    n = 21
    assert set(SIGNAL_NAMES) <= set(r.signals)
    assert np.allclose(r["t"], np.arange(n) * 1e-3, rtol=0, atol=1e-15)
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
        "theta_F": 4,
        "theta_q": 9,
        "theta_u": 4,
        "z1a": 2,
        "z4": 2,
        "x_m": 2,
    }
    for k, m in shapes.items():
        assert r[k].shape == (n, m), k
    assert r["tau_ez"].shape == (n,)


def test_zero_order_hold_matches_an_independent_integration() -> None:
    """Each period the logged command is held: re-integrating the plant from the logged state
    with that command (scipy Radau, tight) reproduces the next logged state."""
    setup = build_setup(_short(duration=0.01), "farc-c2-l1")
    r = run_python(setup)
    plant = setup.plant
    leg = plant.leg
    for k in (0, 4, 9):
        x = np.zeros(10)
        x[2:4] = r["x_e"][k, :2]
        x[4:6] = (leg.jacobian(r["q"][k]) @ r["dq"][k])[:2]
        x[6:8], x[8:10] = r["P1"][k], r["P2"][k]
        u = r["u"][k]
        t0 = r["t"][k]
        sol = solve_ivp(
            lambda t, y, u=u: plant.derivatives(t, y, u),
            (t0, t0 + 1e-3),
            x,
            method="Radau",
            rtol=1e-12,
            atol=1e-14,
        )
        y = sol.y[:, -1]
        assert np.allclose(y[2:4], r["x_e"][k + 1, :2], rtol=0, atol=1e-12)
        assert np.allclose(y[6:8], r["P1"][k + 1], rtol=1e-9)
        assert np.allclose(y[8:10], r["P2"][k + 1], rtol=1e-9)


def test_reference_integrator_agrees_with_rk4() -> None:
    sc = _short(duration=0.02)
    a = simulate(sc, "fsmc-c3-l1", backend="python")
    b = simulate(sc, "fsmc-c3-l1", backend="python", integrator="radau")
    assert b.meta["integrator"] == "radau"
    for k in ("P1", "P2", "F_hm", "u"):
        scale = np.abs(a[k]).max()
        assert np.abs(a[k] - b[k]).max() <= 1e-7 * scale, k
    with pytest.raises(ParameterError, match="integrator"):
        run_python(build_setup(sc, "fsmc-c3-l1"), integrator="euler")


def test_payload_change_acts_from_its_time_on() -> None:
    base = _short(duration=0.06)
    changed = dataclasses.replace(base, payload_changes=(PayloadChange(0.03, 5.0),))
    a = simulate(base, "farc-c2-l1")
    b = simulate(changed, "farc-c2-l1")
    k = 30  # the sample at t = 0.03 s still holds the state reached before the change
    for s in ("x_e", "P1", "u"):
        assert np.array_equal(a[s][: k + 1], b[s][: k + 1]), s
    # 5 kg more at the back contact: the wearer's torque and the cylinders' load change
    assert np.abs(a["tau_ez"][-1] - b["tau_ez"][-1]) > 1.0
    assert np.abs(a["P1"][-1] - b["P1"][-1]).max() > 1e4


def test_sensor_noise_is_seeded() -> None:
    noisy = _short(duration=0.02, noise=NoiseSpec(force=1e-5, pressure=1e3, seed=3))
    a = simulate(noisy, "farc-c2-l1")
    b = simulate(noisy, "farc-c2-l1")
    c = simulate(
        dataclasses.replace(noisy, noise=NoiseSpec(force=1e-5, pressure=1e3, seed=4)), "farc-c2-l1"
    )
    clean = simulate(_short(duration=0.02), "farc-c2-l1")
    assert np.array_equal(a["u"], b["u"])
    assert not np.array_equal(a["u"], c["u"])
    assert not np.array_equal(a["u"], clean["u"])
