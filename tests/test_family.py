"""The second plant family, ``cylinder_mass`` (docs/design.md §11), against independent oracles.

Oracles:

* Static equilibrium: at the initial state (A1 P1 = A2 P2, at mid-stroke, at rest) with the
  valve closed every derivative is zero; with a command the pressure rates are the orifice
  law written out here (kq u sqrt(Ps - P1) into the cap side, out of the rod side).
* The linearisation written out by hand (closed chambers: dP1/dv = -beta A1 / V1, ...)
  against a central finite-difference Jacobian of ``derivatives``.
* Small-signal oscillation with the valve closed: the oil columns are springs of
  k_h = beta (A1^2 / V1 + A2^2 / V2) beside the mechanical one, so the damped frequency is
  sqrt((k + k_h)/m - (c/2m)^2) and the envelope decays as exp(-c t / 2m); measured on a
  trajectory of scipy's solve_ivp (a second integrator) and on the loop's logged x_p.
* Divergence at the end stop: a SimulationError naming the time and x_p, with the partial
  result; parameter files checked by exodyn.config (file, key, range, unit).
* End to end: simulate, save, load (bit-exact), metrics against sums written out, plot (the
  family's panels), ``exodyn view RUN --html``, on the Python backend and, when the compiled
  plant exists, on the native backend to 1e-9 of each signal's peak.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from arc.cylinder_pd import CylinderPD
from exodyn.cylinder_mass import (
    CYLINDER_MASS,
    CylinderMassParams,
    CylinderMassPlant,
    load_cylinder_mass_params,
)
from exodyn.errors import ParameterError, SimulationError
from exodyn.hydraulics import load_hydraulic_params
from sim.api import simulate
from sim.cli import main
from sim.results.result import SimulationResult
from sim.view import decode_html_commands

try:
    from exodyn import _native

    HAS_NATIVE_PLANT = hasattr(_native, "CylinderMassPlant")
except ImportError:
    HAS_NATIVE_PLANT = False


@pytest.fixture(scope="module")
def plant() -> CylinderMassPlant:
    return CylinderMassPlant(load_cylinder_mass_params(), load_hydraulic_params("ideal"))


def closed_form(plant: CylinderMassPlant, x_p: float = 0.0) -> tuple[float, float]:
    """(k_h, damped angular frequency) of the closed-valve small-signal oscillation."""
    hp = plant.hydraulics
    a1 = math.pi * hp.bore_diameter**2 / 4.0
    a2 = math.pi * (hp.bore_diameter**2 - hp.rod_diameter**2) / 4.0
    x_l = x_p + hp.stroke / 2.0
    v1 = hp.dead_volume + a1 * x_l
    v2 = hp.dead_volume + a2 * (hp.stroke - x_l)
    k_h = hp.bulk_modulus * (a1**2 / v1 + a2**2 / v2)
    p = plant.params
    w0sq = (p.spring_stiffness + k_h) / p.mass
    return k_h, math.sqrt(w0sq - (p.damping / (2.0 * p.mass)) ** 2)


def crossing_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """Angular frequency from the upward zero crossings of y (linear interpolation)."""
    idx = np.flatnonzero((y[:-1] < 0.0) & (y[1:] >= 0.0))
    times = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    assert times.size >= 5
    return 2.0 * math.pi * (times.size - 1) / (times[-1] - times[0])


def test_rest_is_an_equilibrium_and_the_orifice_law(plant):
    x0 = plant.initial_state()
    hp = plant.hydraulics
    assert x0[0] == 0.0 and x0[1] == 0.0 and x0[3] == hp.supply_pressure / 2.0
    d = plant.derivatives(0.0, x0, np.array([0.0]))
    assert np.all(np.abs(d) <= [0.0, 1e-9, 0.0, 0.0])
    u = 2.0
    d = plant.derivatives(0.0, x0, np.array([u]))
    a1 = math.pi * hp.bore_diameter**2 / 4.0
    a2 = math.pi * (hp.bore_diameter**2 - hp.rod_diameter**2) / 4.0
    v1 = hp.dead_volume + a1 * hp.stroke / 2.0
    v2 = hp.dead_volume + a2 * hp.stroke / 2.0
    q1 = hp.flow_gain * u * math.sqrt(hp.supply_pressure - x0[2])
    q2 = hp.flow_gain * u * math.sqrt(x0[3] - hp.tank_pressure)  # out of the rod side
    assert d[2] == pytest.approx(hp.bulk_modulus / v1 * q1, rel=1e-12)
    assert d[3] == pytest.approx(-hp.bulk_modulus / v2 * q2, rel=1e-12)


def test_jacobian_matches_the_linearisation_by_hand(plant):
    hp, p = plant.hydraulics, plant.params
    x0 = plant.initial_state()
    u0 = np.array([0.0])
    a1 = math.pi * hp.bore_diameter**2 / 4.0
    a2 = math.pi * (hp.bore_diameter**2 - hp.rod_diameter**2) / 4.0
    v1 = hp.dead_volume + a1 * hp.stroke / 2.0
    v2 = hp.dead_volume + a2 * hp.stroke / 2.0
    m, be = p.mass, hp.bulk_modulus
    expected = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-p.spring_stiffness / m, -p.damping / m, a1 / m, -a2 / m],
            [0.0, -be * a1 / v1, 0.0, 0.0],
            [0.0, be * a2 / v2, 0.0, 0.0],
        ]
    )
    steps = np.array([1e-7, 1e-6, 10.0, 10.0])
    fd = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = steps[j]
        fd[:, j] = (plant.derivatives(0.0, x0 + e, u0) - plant.derivatives(0.0, x0 - e, u0)) / (
            2.0 * steps[j]
        )
    # each row to 1e-6 of its largest entry (the zeros included)
    row_scale = np.max(np.abs(expected), axis=1, keepdims=True)
    assert np.all(np.abs(fd - expected) <= 1e-6 * row_scale)
    # the input column, one-sided (the metering edge switches at u = 0): for u > 0
    # dQ1/du = kq sqrt(Ps - P1), dQ2/du = -kq sqrt(P2 - Pr); for u < 0 kq sqrt(P1 - Pr),
    # -kq sqrt(Ps - P2)
    du = 1e-6
    d0 = plant.derivatives(0.0, x0, u0)
    right = (plant.derivatives(0.0, x0, [du]) - d0) / du
    left = (d0 - plant.derivatives(0.0, x0, [-du])) / du
    kq, ps, pr = hp.flow_gain, hp.supply_pressure, hp.tank_pressure
    assert right[2] == pytest.approx(be / v1 * kq * math.sqrt(ps - x0[2]), rel=1e-9)
    assert right[3] == pytest.approx(-be / v2 * kq * math.sqrt(x0[3] - pr), rel=1e-9)
    assert left[2] == pytest.approx(be / v1 * kq * math.sqrt(x0[2] - pr), rel=1e-9)
    assert left[3] == pytest.approx(-be / v2 * kq * math.sqrt(ps - x0[3]), rel=1e-9)


def test_closed_valve_oscillation_frequency_and_decay_scipy(plant):
    from scipy.integrate import solve_ivp

    x0 = plant.initial_state()
    x0[0] = 1e-6  # a small displacement, closed valve
    u = np.array([0.0])
    t = np.linspace(0.0, 0.1, 20001)
    sol = solve_ivp(
        lambda tt, xx: plant.derivatives(tt, xx, u),
        (0.0, 0.1),
        x0,
        t_eval=t,
        rtol=1e-11,
        atol=[1e-15, 1e-12, 1e-3, 1e-3],
        method="DOP853",
    )
    k_h, wd = closed_form(plant)
    assert plant.hydraulic_stiffness() == pytest.approx(k_h, rel=1e-12)
    # the equilibrium with closed chambers: k x = k_h (x0 - x) -> oscillation about x_eq
    p = plant.params
    x_eq = k_h * 1e-6 / (p.spring_stiffness + k_h)
    y = sol.y[0] - x_eq
    assert crossing_frequency(t, y) == pytest.approx(wd, rel=1e-4)
    # envelope: exp(-c t / 2 m) between the first and the last peak
    peaks = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    rate = math.log(y[peaks[0]] / y[peaks[-1]]) / (t[peaks[-1]] - t[peaks[0]])
    assert rate == pytest.approx(p.damping / (2.0 * p.mass), rel=1e-3)


class Pulse:
    """u = 1 V for the first 3 ms, then the valve closed: a free oscillation."""

    name = "pulse"

    def __init__(self) -> None:
        self.dt = None

    def initialise(self, m, dt=None):
        self.dt = dt

    def step(self, m):
        return np.array([1.0 if m.t < 3e-3 - 1e-12 else 0.0])

    def signals(self):
        return {}


def test_loop_oscillation_matches_the_closed_form_at_its_mean_position(plant):
    ctrl = Pulse()
    r = simulate("cylinder_mass", controller=ctrl, duration=0.2, backend="python")
    assert ctrl.dt == 1e-3  # the sampling time given at initialise
    t, x = r["t"], r["x_p"]
    keep = t >= 0.01
    mean = float(np.mean(x[keep]))
    # a sampled, decaying oscillation: fit the mean by the last half, measure on all of it
    _, wd = closed_form(plant, mean)
    assert crossing_frequency(t[keep], x[keep] - mean) == pytest.approx(wd, rel=0.01)
    assert np.all(r["u"][t >= 3e-3, 0] == 0.0)


def test_end_stop_divergence_names_time_and_signal():
    class Open:
        def initialise(self, m):
            pass

        def step(self, m):
            return np.array([10.0])

        def signals(self):
            return {}

    with pytest.raises(SimulationError, match=r"t = \d+\.\d{6} s: piston at x_p") as info:
        simulate("cylinder_mass", controller=Open(), duration=2.0, backend="python")
    r = info.value.result
    assert r.status == "diverged" and 1 < len(r["t"]) < 2001
    assert np.max(np.abs(r["x_p"])) < 0.05


def test_parameters_are_validated(tmp_path):
    bad = tmp_path / "cm.toml"
    bad.write_text("[cylinder_mass]\nmass = 0.0\n")
    with pytest.raises(ParameterError, match=r"cm\.toml.*mass.*\(0, 10000\] kg"):
        load_cylinder_mass_params(bad)
    with pytest.raises(ParameterError, match="spring_stiffness"):
        CylinderMassParams(spring_stiffness=-1.0)
    scen = tmp_path / "s.toml"
    scen.write_text('family = "cylinder_mass"\nduration = 1.0\n[human]\noffset = [0, 0]\n')
    with pytest.raises(ParameterError, match="human.*stance-leg"):
        simulate(str(scen), backend="python")
    scen.write_text('family = "no_such"\nduration = 1.0\n')
    with pytest.raises(ParameterError, match="key 'family'.*no_such"):
        simulate(str(scen), backend="python")
    with pytest.raises(ParameterError, match="cylinder-pd"):
        simulate("cylinder_mass", controller="farc-c2-l1", backend="python")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("cm") / "run"
    simulate("cylinder_mass", duration=0.5, backend="python").save(folder)
    return folder


def test_end_to_end_save_load_metrics(run_dir):
    r = SimulationResult.load(run_dir)
    assert r.family is CYLINDER_MASS and r.controller == "cylinder-pd"
    again = simulate("cylinder_mass", duration=0.5, backend="python")
    assert list(r.signals) == list(again.signals)
    for k in r.signals:
        assert np.array_equal(r[k], again[k]), k
    # the reference and error written out: x_ref = 0.02 sin(2 pi t), e = x_ref - x_p
    t = r["t"]
    assert np.allclose(r["x_ref"], 0.02 * np.sin(2 * np.pi * t), rtol=0, atol=1e-15)
    assert np.array_equal(r["e"], r["x_ref"] - r["x_p"])
    # u = 400 e + 4 (dx_ref - v), saturated at 10 V
    u = 400.0 * r["e"] + 4.0 * (0.02 * 2 * np.pi * np.cos(2 * np.pi * t) - r["v"])
    assert np.allclose(r["u_cmd"][:, 0], u, rtol=0, atol=1e-12)
    m = r.metrics()
    e = r["e"]
    l2 = math.sqrt(
        sum((e[i] ** 2 + e[i + 1] ** 2) / 2 * (t[i + 1] - t[i]) for i in range(len(t) - 1)) / 0.5
    )
    assert m.error_l2 == pytest.approx(l2, rel=1e-12)
    assert m.error_max == max(abs(e)) and m.u_max == max(abs(r["u"][:, 0]))
    assert m.saturated is False and m.status == "complete"
    import json

    saved = json.loads((run_dir / "metrics.json").read_text())
    assert saved == m.as_dict()
    header = (run_dir / "signals.csv").read_text().splitlines()[0]
    assert header == "t,x_p,v,P1,P2,F_L,u_1,u_cmd_1,x_ref,e"
    # F_L = A1 P1 - A2 P2
    hp = load_hydraulic_params()
    a1 = math.pi * hp.bore_diameter**2 / 4.0
    a2 = math.pi * (hp.bore_diameter**2 - hp.rod_diameter**2) / 4.0
    assert np.allclose(r["F_L"], a1 * r["P1"] - a2 * r["P2"], rtol=1e-12, atol=1e-9)


def test_end_to_end_plot_and_view(run_dir, tmp_path):
    r = SimulationResult.load(run_dir)
    png = tmp_path / "cm.png"
    fig = r.plot(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible()]
    assert titles == [p.title for p in CYLINDER_MASS.panels]
    assert all(ax.lines for ax in fig.axes if ax.get_visible())
    html = tmp_path / "cm.html"
    assert main(["view", str(run_dir), "--html", str(html)]) == 0
    commands = decode_html_commands(html.read_text())
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {f"/meshcat/exodyn/bodies/{b.name}" for b in CYLINDER_MASS.scene} <= objects
    assert any(c["type"] == "set_animation" for c in commands)


def test_controller_alone():
    from exodyn.cylinder_mass import CylinderMassMeasurement

    c = CylinderPD()
    c.initialise(CylinderMassMeasurement(0.0, 0.0, 0.0, 1e6, 1e6))
    u = c.step(CylinderMassMeasurement(0.125, 0.001, 0.0, 1e6, 1e6))
    x_ref = 0.02 * math.sin(2 * math.pi * 0.125)
    dx_ref = 0.02 * 2 * math.pi * math.cos(2 * math.pi * 0.125)
    assert u.shape == (1,) and u[0] == pytest.approx(400 * (x_ref - 0.001) + 4 * dx_ref)
    assert c.signals() == {"x_ref": x_ref, "e": x_ref - 0.001}


@pytest.mark.skipif(not HAS_NATIVE_PLANT, reason="exodyn._native has no CylinderMassPlant")
def test_native_backend_matches_the_python_reference():
    py = simulate("cylinder_mass", duration=0.5, backend="python")
    nat = simulate("cylinder_mass", duration=0.5, backend="native")
    assert list(py.signals) == list(nat.signals)
    for k, a in py.signals.items():
        b = nat[k]
        assert a.shape == b.shape, k
        scale = max(float(np.max(np.abs(a))), 1e-300)
        assert float(np.max(np.abs(a - b))) / scale <= 1e-9, k


def test_loop_with_a_period_of_another_integrator(plant):
    """run_loop(period=...): the loop of a compiled plant (docs/architecture.md), here with
    scipy's DOP853 as the second integrator: the same run to the integrators' accuracy."""
    from scipy.integrate import solve_ivp

    from sim.loop import run_loop
    from sim.model.setup import build_setup

    setup = build_setup("cylinder_mass")
    setup = dataclasses.replace(setup, scenario=setup.scenario.with_duration(0.2))

    def period(t, x, u):
        sol = solve_ivp(
            lambda tt, xx: setup.plant.derivatives_unchecked(tt, xx, u), (t, t + 1e-3), x,
            method="DOP853", rtol=1e-12, atol=[1e-15, 1e-12, 1e-3, 1e-3],
        )  # fmt: skip
        return sol.y[:, -1]

    ref = run_loop(setup)
    other = run_loop(setup, period=period, backend="scipy")
    assert other.backend == "scipy" and list(other.signals) == list(ref.signals)
    for k, a in ref.signals.items():
        scale = max(float(np.max(np.abs(a))), 1e-300)
        assert float(np.max(np.abs(a - other[k]))) / scale < 1e-6, k


def test_native_config_is_the_contract(plant):
    from exodyn.native_config import hydraulics_config

    cfg = plant.native_config("rk45", 20, 1e-3)
    assert set(cfg) == {"mass", "spring_stiffness", "damping", "hydraulics", "integrator",
                        "substeps", "dt"}  # fmt: skip
    assert cfg["hydraulics"] == hydraulics_config(plant.hydraulics)
    assert (cfg["mass"], cfg["spring_stiffness"], cfg["damping"]) == (20.0, 2.0e4, 400.0)


@pytest.mark.skipif(not HAS_NATIVE_PLANT, reason="exodyn._native has no CylinderMassPlant")
def test_compiled_derivatives_and_period_match_the_python_plant(plant):
    from sim.loop import Rk45
    from sim.loop.integrator import DEFAULT_TOLERANCES

    compiled = _native.CylinderMassPlant(plant.native_config("rk45", 20, 1e-3))
    rng = np.random.default_rng(0)
    x0 = plant.initial_state()
    for _ in range(20):
        x = x0 + rng.normal(size=4) * [1e-3, 1e-2, 1e5, 1e5]
        u = rng.normal(size=1) * 3.0
        a, b = plant.derivatives(0.0, x, u), np.asarray(compiled.derivatives(0.0, x, u))
        assert np.all(np.abs(a - b) <= 1e-12 * np.maximum(np.abs(a), 1.0))
        ref = Rk45(DEFAULT_TOLERANCES, None).period(
            lambda tt, xx, u=u: plant.derivatives_unchecked(tt, xx, u), 0.0, x, 1e-3
        )
        got = np.asarray(compiled.period(0.0, x, u, 1e-3))
        assert np.all(np.abs(ref - got) <= 1e-9 * np.maximum(np.abs(ref), 1.0))


def test_native_plant_of_the_family():
    from exodyn.errors import BackendUnavailableError
    from sim.model.setup import build_setup

    setup = build_setup("cylinder_mass")
    assert setup.family.native_plant is not None
    if HAS_NATIVE_PLANT:
        compiled = setup.family.native_plant(setup, "rk4")
        x = setup.plant.initial_state()
        d = np.asarray(compiled.derivatives(0.0, x, np.array([1.0])))
        assert np.allclose(d, setup.plant.derivatives(0.0, x, [1.0]), rtol=1e-12, atol=1e-9)
    else:
        with pytest.raises(BackendUnavailableError, match="CylinderMassPlant"):
            setup.family.native_plant(setup)
