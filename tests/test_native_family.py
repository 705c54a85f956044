"""The C++ loop held to the Python signal schema, and the second plant family in C++.

Oracles:

* The signal schema: ``exodyn._native.signal_layout()`` (the names and per-sample shapes the C++
  loop logs) against sim/model/signals.py (PLANT_SIGNALS, OPTIONAL_SIGNALS,
  CONTROLLER_SIGNALS), and each native object's layout against the shapes of the signals of a
  Python reference run of the same setup.
* ``exodyn._native.CylinderMassPlant`` (native/cylinder_mass.hpp) against a second
  implementation written out here from the family's equations (docs/native_backend.md): the
  orifice law of docs/design.md §3 (Eq. 12-13) and the chamber volumes, not exodyn's
  functions; derivatives to 1e-12 relative at random states, one rk45 period against
  ``sim.loop.integrator.Rk45`` on those derivatives to 1e-9, one rk4 period against RK4 written
  out here; the counters against the integrator's.
* Physics: with the valve closed (u = 0) a small motion oscillates at the closed form
  omega = sqrt((k + k_h) / m), k_h = beta_e (A1²/V1 + A2²/V2) (the oil columns' stiffness).
* The generic native family loop (sim/backends/native_family.py) against the same loop written
  out here in Python on the transcription; a family without a compiled plant is refused
  naming it; a controller failure keeps the partial log with the time.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from sim.backends import native_available

if not native_available()[0]:
    pytest.skip("the native extension is not built", allow_module_level=True)

from exodyn.errors import BackendUnavailableError, SimulationError  # noqa: E402
from exodyn.hydraulics import load_hydraulic_params  # noqa: E402
from exodyn.native_config import hydraulics_config, load_native  # noqa: E402
from sim.backends.native_family import native_family_loop, run_native_family  # noqa: E402
from sim.loop import CONTROLLER_SIGNALS, OPTIONAL_SIGNALS, PLANT_SIGNALS, run_python  # noqa: E402
from sim.loop.integrator import DEFAULT_TOLERANCES, Rk45  # noqa: E402
from sim.model.scenario import load_scenario  # noqa: E402
from sim.model.setup import build_setup  # noqa: E402

native = load_native()

MASS, SPRING, DAMPING = 20.0, 2.0e4, 400.0  # the family's defaults (kg, N/m, N s/m)


# ------------------------------------------------------------------------------ the schema
def test_signal_layout_is_the_python_schema():
    layout = native.signal_layout()
    assert tuple(layout["plant"]) == PLANT_SIGNALS
    assert tuple(layout["optional"]) == OPTIONAL_SIGNALS
    assert set(layout["controller"]) == set(CONTROLLER_SIGNALS)
    assert len(layout["controller"]) == len(CONTROLLER_SIGNALS)


@pytest.mark.parametrize(
    ("controller", "hydraulics"),
    [("farc-c2-l1", None), ("fsmc-c1-l1", None), ("farc-c3-l1", "realistic")],
)
def test_object_layouts_are_the_shapes_of_a_reference_run(controller, hydraulics):
    sc = load_scenario("set1").with_duration(0.005)
    setup = build_setup(sc, controller, hydraulics=hydraulics)
    ref = run_python(setup)
    shapes = {k: v.shape[1:] for k, v in ref.signals.items()}
    from sim.backends.native import native_config

    sim = native.Simulator(native_config(setup))
    assert {k: tuple(v) for k, v in sim.signal_layout().items()} == shapes
    stepper = native.PlantStepper(
        native_config(build_setup(sc, setup.controller_set(), hydraulics=hydraulics))
    )
    plant_shapes = {k: v for k, v in shapes.items() if k not in CONTROLLER_SIGNALS}
    assert {k: tuple(v) for k, v in stepper.signal_layout().items()} == plant_shapes
    # and the logs have those shapes
    sim.run(sim.n_steps + 1)
    assert {k: v.shape[1:] for k, v in sim.logs().items()} == shapes


# ------------------------------------------------------------------------------ cylinder_mass
HYD = load_hydraulic_params("ideal")


def config(integrator="rk45", substeps=4, dt=1e-3, **changes):
    cfg = {
        "mass": MASS,
        "spring_stiffness": SPRING,
        "damping": DAMPING,
        "hydraulics": hydraulics_config(HYD),
        "integrator": integrator,
        "substeps": substeps,
        "dt": dt,
    }
    cfg.update(changes)
    return cfg


def areas():
    # A1 = pi bore²/4, A2 = pi (bore² - rod²)/4 from exodyn/params/hydraulics.toml's diameters
    return np.pi * 0.020**2 / 4.0, np.pi * (0.020**2 - 0.010**2) / 4.0


def sroot(dp, dp0):
    """sign(dp) sqrt(|dp|), linear inside |dp| < dp0 (docs/design.md §3)."""
    if abs(dp) >= dp0:
        return np.sign(dp) * np.sqrt(abs(dp))
    return dp / np.sqrt(dp0)


def reference_terms(x, u):
    """The family's equations written out: [dx_p, dv, dP1, dP2] and, per entry, the sum of
    the magnitudes of its terms (the scale of its rounding)."""
    h = HYD
    a1, a2 = areas()
    x_p, v, p1, p2 = x
    x_l = x_p + h.stroke / 2.0
    v1 = h.dead_volume + a1 * x_l
    v2 = h.dead_volume + a2 * (h.stroke - x_l)
    ps, pr, kq, dp0 = h.supply_pressure, h.tank_pressure, h.flow_gain, h.laminar_pressure_drop
    if u >= 0.0:  # the valve connects chamber 1 to supply, chamber 2 to tank
        q1 = kq * u * sroot(ps - p1, dp0)
        q2 = -kq * u * sroot(p2 - pr, dp0)
    else:
        q1 = kq * u * sroot(p1 - pr, dp0)
        q2 = -kq * u * sroot(ps - p2, dp0)
    be = h.bulk_modulus
    d = np.array(
        [
            v,
            (a1 * p1 - a2 * p2 - SPRING * x_p - DAMPING * v) / MASS,
            be / v1 * (q1 - a1 * v),
            be / v2 * (q2 + a2 * v),
        ]
    )
    scale = np.array(
        [
            abs(v),
            (abs(a1 * p1) + abs(a2 * p2) + abs(SPRING * x_p) + abs(DAMPING * v)) / MASS,
            be / v1 * (abs(q1) + abs(a1 * v)),
            be / v2 * (abs(q2) + abs(a2 * v)),
        ]
    )
    return d, scale


def reference_derivatives(t, x, u):
    return reference_terms(x, u)[0]


def random_states(n, seed=3):
    rng = np.random.default_rng(seed)
    half = HYD.stroke / 2.0
    ps = HYD.supply_pressure
    return [
        (
            np.array(
                [
                    rng.uniform(-0.9, 0.9) * half,
                    rng.uniform(-0.5, 0.5),
                    rng.uniform(0.0, ps),
                    rng.uniform(0.0, ps),
                ]
            ),
            float(rng.uniform(-10.0, 10.0)),
        )
        for _ in range(n)
    ]


def test_derivatives_match_the_equations():
    plant = native.CylinderMassPlant(config())
    for x, u in random_states(200):
        d = plant.derivatives(0.0, x, np.array([u]))
        ref, scale = reference_terms(x, u)
        assert d.shape == (4,)
        assert np.all(np.abs(d - ref) <= 1e-12 * scale + 1e-300), (x, u, d, ref)
    # the laminar zone and u = 0 (no flow): pressures change with the motion alone
    a1, a2 = areas()
    x = np.array([0.0, 0.1, 5e6, 5e6 + 1e3])
    d = plant.derivatives(0.0, x, np.array([0.0]))
    v1 = HYD.dead_volume + a1 * HYD.stroke / 2
    assert d[2] == pytest.approx(-HYD.bulk_modulus / v1 * a1 * 0.1, rel=1e-14)


def test_rk45_period_matches_the_python_integrator():
    plant = native.CylinderMassPlant(config("rk45"))
    rk45 = Rk45(DEFAULT_TOLERANCES, None)
    rng = np.random.default_rng(5)
    x_ref = x = np.array([0.0, 0.0, 5e6 * areas()[1] / areas()[0], 5e6])
    t = 0.0
    for k in range(40):  # the integrator's level carries over from one period to the next
        u = np.array([rng.uniform(-10.0, 10.0)])
        x = plant.period(t, x, u, 1e-3)
        x_ref = rk45.period(lambda tt, xx, u=u: reference_derivatives(tt, xx, u[0]), t, x_ref, 1e-3)
        scale = np.array([HYD.stroke, 1.0, HYD.supply_pressure, HYD.supply_pressure])
        assert np.all(np.abs(x - x_ref) <= 1e-9 * np.maximum(np.abs(x_ref), scale)), k
        t += 1e-3
    stats = plant.integrator_stats()
    ref = rk45.stats.as_dict()
    assert plant.evaluations == stats["evaluations"] == ref["evaluations"]
    assert (stats["accepted"], stats["rejected"], stats["forced"]) == (
        ref["accepted"],
        ref["rejected"],
        ref["forced"],
    )
    assert ref["rejected"] > 0  # the error control was exercised
    plant.reset()
    assert plant.evaluations == 0


def test_rk4_period_matches_rk4_written_out():
    substeps = 5
    plant = native.CylinderMassPlant(config("rk4", substeps=substeps))
    x0 = np.array([0.002, -0.01, 3e6, 4e6])
    u = 2.5
    dt = 1e-3
    h = dt / substeps
    x = x0.copy()
    f = reference_derivatives
    for j in range(substeps):
        tj = j * h
        k1 = f(tj, x, u)
        k2 = f(tj + h / 2, x + h / 2 * k1, u)
        k3 = f(tj + h / 2, x + h / 2 * k2, u)
        k4 = f(tj + h, x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    got = plant.period(0.0, x0, np.array([u]), dt)
    assert np.all(np.abs(got - x) <= 1e-12 * np.maximum(np.abs(x), [1e-3, 1e-3, 1e6, 1e6]))
    assert plant.evaluations == 4 * substeps
    plant.period(dt, got, np.array([u]), dt)
    assert plant.evaluations == 8 * substeps


def test_closed_valve_oscillates_at_the_hydraulic_natural_frequency():
    # no damping, u = 0: m x'' = -(k + k_h) x for small x, k_h = beta_e (A1²/V1 + A2²/V2)
    plant = native.CylinderMassPlant(config("rk45", damping=0.0))
    a1, a2 = areas()
    v1 = HYD.dead_volume + a1 * HYD.stroke / 2
    v2 = HYD.dead_volume + a2 * HYD.stroke / 2
    k_h = HYD.bulk_modulus * (a1**2 / v1 + a2**2 / v2)
    omega = np.sqrt((SPRING + k_h) / MASS)
    v0 = 1e-5
    p2 = HYD.supply_pressure / 2
    x = np.array([0.0, v0, p2 * a2 / a1, p2])
    dt = 1e-4
    xs = []
    for k in range(400):  # about 4 periods of the oscillation
        x = plant.period(k * dt, x, np.array([0.0]), dt)
        xs.append(x[0])
    t = dt * np.arange(1, 401)
    closed = v0 / omega * np.sin(omega * t)
    assert np.max(np.abs(np.array(xs) - closed)) <= 1e-3 * v0 / omega


def test_config_errors_name_the_value():
    with pytest.raises(ValueError, match="mass > 0"):
        native.CylinderMassPlant(config(mass=0.0))
    with pytest.raises(ValueError, match="integrator must be 'rk45' or 'rk4'"):
        native.CylinderMassPlant(config("radau"))
    with pytest.raises(ValueError, match="no spool"):
        native.CylinderMassPlant(
            config(hydraulics=hydraulics_config(load_hydraulic_params("realistic")))
        )
    plant = native.CylinderMassPlant(config())
    with pytest.raises(ValueError, match="state has 3 entries, expected 4"):
        plant.derivatives(0.0, np.zeros(3), np.zeros(1))
    with pytest.raises(ValueError, match="u has 2 entries, expected 1"):
        plant.period(0.0, np.zeros(4), np.zeros(2), 1e-3)


# ------------------------------------------------------------------------------ family loop
class PD:
    """cylinder-pd: u = Kp (x_ref - x_p) + Kd (dx_ref - v), x_ref = 0.02 sin(2 pi t)."""

    name = "cylinder-pd"

    def __init__(self, raise_at=None):
        self.raise_at = raise_at
        self.e = 0.0

    def initialise(self, m):
        self.x_ref = 0.0

    def step(self, m):
        t, x_p, v = m
        if self.raise_at is not None and t >= self.raise_at - 1e-12:
            raise RuntimeError("sensor cable unplugged")
        w = 2 * np.pi
        self.x_ref = 0.02 * np.sin(w * t)
        self.e = self.x_ref - x_p
        return np.array([400.0 * self.e + 4.0 * (0.02 * w * np.cos(w * t) - v)])

    def signals(self):
        return {"x_ref": self.x_ref, "e": self.e}


class TranscribedFamily:
    """A family object on the transcription above, with the compiled plant."""

    name = "cylinder_mass"
    command_size = 1

    def __init__(self, compiled=True):
        self.compiled = compiled

    def initial_state(self, setup):
        a1, a2 = areas()
        p2 = HYD.supply_pressure / 2
        return np.array([0.0, 0.0, p2 * a2 / a1, p2])

    def native_plant(self, setup, integrator):
        return native.CylinderMassPlant(config(integrator)) if self.compiled else None

    def measure(self, setup, t, x):
        return (t, float(x[0]), float(x[1]))

    def log_sample(self, setup, t, x, u):
        a1, a2 = areas()
        return {
            "t": t,
            "x_p": x[0],
            "v": x[1],
            "P1": x[2],
            "P2": x[3],
            "F_L": a1 * x[2] - a2 * x[3],
            "u": u.copy(),
        }

    def check_state(self, setup, t, x):
        if not abs(x[0]) < HYD.stroke / 2:
            raise SimulationError(f"t = {t:.6f} s: piston at its end stop")


def family_setup(duration=0.2, controller=None):
    sc = SimpleNamespace(dt=1e-3, duration=duration, substeps=4)
    ctrl = PD() if controller is None else controller
    return SimpleNamespace(
        scenario=sc,
        controller_name="cylinder-pd",
        nominal_hydraulics=HYD,
        make_controller=lambda: ctrl,
    )


def test_family_loop_matches_the_loop_written_out():
    setup = family_setup()
    family = TranscribedFamily()
    logs, status, message, error = native_family_loop(
        setup, family, family.native_plant(setup, "rk45"), PD()
    )
    assert (status, message, error) == ("complete", "", None)
    # the same loop in Python on the transcription, with sim.loop.integrator.Rk45
    ctrl, rk45 = PD(), Rk45(DEFAULT_TOLERANCES, None)
    x = family.initial_state(setup)
    ctrl.initialise(family.measure(setup, 0.0, x))
    ref = {k: [] for k in ("x_p", "u", "e")}
    for k in range(201):
        t = k * 1e-3
        u = np.clip(ctrl.step(family.measure(setup, t, x)), -10.0, 10.0)
        ref["x_p"].append(x[0])
        ref["u"].append(u.copy())
        ref["e"].append(ctrl.e)
        x = rk45.period(lambda tt, xx, u=u: reference_derivatives(tt, xx, u[0]), t, x, 1e-3)
    assert len(logs["t"]) == 201
    for key in ("x_p", "u", "e"):
        a, b = np.asarray(logs[key], dtype=float).ravel(), np.asarray(ref[key]).ravel()
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), key
    assert np.max(np.abs(ref["e"])) < 0.02  # it tracks


def test_family_without_compiled_plant_is_refused_by_name():
    with pytest.raises(BackendUnavailableError, match="'cylinder_mass'"):
        run_native_family(family_setup(), TranscribedFamily(compiled=False))


def test_family_controller_exception_keeps_the_partial_log_and_time():
    setup = family_setup()
    family = TranscribedFamily()
    logs, status, message, error = native_family_loop(
        setup, family, family.native_plant(setup, "rk4"), PD(raise_at=0.05)
    )
    assert status == "diverged"
    assert isinstance(error, SimulationError)
    assert message.startswith("t = 0.050000 s: controller cylinder-pd raised RuntimeError")
    assert isinstance(error.__cause__, RuntimeError)
    assert len(logs["t"]) == len(logs["e"]) == 50


def test_a_stance_setup_keeps_the_stance_native_path(monkeypatch):
    # the family path is for setups other than the stance leg's: a stance Setup never reaches it
    import sim.backends.native as native_backend
    from sim.backends.native import run_native

    def refuse(*args, **kwargs):
        raise AssertionError("the stance setup took the family path")

    monkeypatch.setattr(native_backend, "run_native_family", refuse)
    sc = dataclasses.replace(load_scenario("set1").with_duration(0.002), substeps=2)
    r = run_python(build_setup(sc, "farc-c2-l1"))
    n = run_native(build_setup(sc, "farc-c2-l1"))
    assert list(n.signals) == list(r.signals)
    with pytest.raises(AssertionError, match="family path"):
        run_native(SimpleNamespace(family=SimpleNamespace(name="other")))  # not a Setup
