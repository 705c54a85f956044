"""The walking plant on the Python reference (exodyn.walking.plant, exodyn.walking.events;
docs/design.md §10.1, §10.5): energy conserved within a phase with the valves closed, the
wearer standing still and no damping; its drop at a touch-down equal to the impact loss; the
touch-down located at zero sole height; the sole at rest after the impact; the contact mode in
the state; the pull and slip statuses."""

from __future__ import annotations

import numpy as np
import pytest

from exodyn.gait import Gait, GaitSample
from exodyn.hydraulics import load_hydraulic_params
from exodyn.interface import load_interface_params
from exodyn.plant import Plant
from exodyn.walking.constraints import DOUBLE, LEFT
from exodyn.walking.events import ContactError
from exodyn.walking.model import WalkingModel
from exodyn.walking.plant import WalkingPlant

U0 = np.zeros(4)  # valves closed: every chamber a fixed mass of oil


class StandingGait:
    """The wearer standing still at the pose of a gait sample: every reference constant
    (zero rates and accelerations), both feet down; ``lifted``: feet the human has in the
    air (their references stay put)."""

    def __init__(self, sample: GaitSample, lifted: tuple[str, ...] = ()) -> None:
        self.base = sample
        self.params = Gait().params
        self.period = Gait().period
        self.lifted = lifted

    def sample(self, t: float) -> GaitSample:
        b = self.base

        def still(a: np.ndarray) -> np.ndarray:
            out = np.zeros_like(a)
            out[0] = a[0]
            return out

        on = {f: f not in self.lifted for f in ("left", "right")}
        mode = DOUBLE if all(on.values()) else (LEFT if on["left"] else 2)
        return GaitSample(
            t,
            still(b.back),
            {f: still(v) for f, v in b.sole.items()},
            {f: still(v) for f, v in b.ankle.items()},
            on,
            mode,
        )

    def on_ground(self, t: float) -> dict[str, bool]:
        return self.sample(t).on_ground

    def events(self, t_end: float) -> list:
        return []


def _plant(gait: object, damping: bool = False, mu: float = 5.0) -> WalkingPlant:
    """A plant on ``gait``, ideal hydraulics, cuff straps; mu large: these tests are about
    energy and events, the friction cone has its own test."""
    model = WalkingModel()
    return WalkingPlant(
        model,
        gait,
        load_hydraulic_params("ideal"),
        load_interface_params("cuff"),
        load_interface_params("cuff"),
        joint_damping=None if damping else np.zeros(model.nv),
        friction_limit=mu,
    )


def _energy(plant: WalkingPlant, x: np.ndarray, x0: np.ndarray) -> float:
    """Kinetic + gravity + strap springs + chamber compression (relative to x0's chambers),
    J (docs/design.md §10.5)."""
    model = plant.model
    q, v = plant.pinocchio_state(x)
    g = plant.gait.sample(0.0)
    e = model.kinetic_energy(q, v) + model.potential_energy(q)
    K = np.asarray(plant.back_interface.stiffness)
    e += 0.5 * K @ (g.back[0, :2] - model.frame_pose(q, "back_contact")[:2]) ** 2
    Kf = np.asarray(plant.foot_interface.stiffness)
    for foot in ("left", "right"):
        d = g.ankle[foot][0] - model.frame_pose(q, f"{foot}_ankle")[:2]
        e += 0.5 * Kf @ d**2
    act = plant.actuators
    xl, xl0 = act.piston_positions(x[3:9]), act.piston_positions(x0[3:9])
    beta = plant.hydraulics.bulk_modulus
    for i, cyl in enumerate(act.cylinders):
        v1, v2 = cyl.volumes(xl[i])
        r1, r2 = cyl.volumes(xl0[i])
        e += Plant.fluid_energy(x[18 + i], v1, x0[18 + i], r1, beta)
        e += Plant.fluid_energy(x[22 + i], v2, x0[22 + i], r2, beta)
    return float(e)


@pytest.fixture(scope="module")
def standing() -> WalkingPlant:
    return _plant(StandingGait(Gait().sample(0.05)))


def _nudged(plant: WalkingPlant, dv: np.ndarray) -> np.ndarray:
    """The standing start with joint rates ``dv`` (6) made consistent with the welds."""
    x = plant.initial_state(0.0)
    q, _ = plant.pinocchio_state(x)
    cs_rates = np.array(x[9:18])
    cs_rates[3:9] = dv
    x2 = np.array(x)
    x2[9:18] = cs_rates
    # project the rates onto the constraints: least change that satisfies J v = v_ref
    from exodyn.walking.constraints import constraint_set

    qp, vp = plant.pinocchio_state(x2)
    cs = constraint_set(
        plant.model, (qp, vp), plant.mode(x2), plant.anchors(x2), plant.held_angles(0.0, 0)
    )
    J = cs.J
    dvp = -np.linalg.pinv(J) @ cs.velocity_residual
    v_new = vp + dvp
    x2[9:12] = plant.model.back_rate(qp, v_new)
    x2[12:18] = v_new[3:9]
    return x2


def test_energy_conserved_in_double_support_python_reference(standing):
    """Closed valves, no damping, the wearer still: the total energy is constant (docs/design.md
    §10.5: 1e-8 relative) while it moves, over 0.3 s on the Python reference (a whole stride
    on the native plant, tests/test_walking_native.py)."""
    plant = standing
    x0 = _nudged(plant, np.array([0.03, -0.02, 0.01, -0.03, 0.02, -0.01]))
    stepper = plant.stepper(1e-3, 10)
    e0 = _energy(plant, x0, x0)
    x = np.array(x0)
    ke_max = 0.0
    for k in range(300):
        x = stepper.period(k * 1e-3, x, U0)
        q, v = plant.pinocchio_state(x)
        ke_max = max(ke_max, plant.model.kinetic_energy(q, v))
    assert plant.mode(x) == DOUBLE and not stepper.events
    assert ke_max > 1e-6  # it moved
    drift = abs(_energy(plant, x, x0) - e0) / abs(e0)
    assert drift < 1e-8, drift


def test_energy_dissipated_with_damping_python_reference():
    """With the joints' damping the energy only decreases (a check that the energy above
    sees the dissipation)."""
    plant = _plant(StandingGait(Gait().sample(0.05)), damping=True)
    x0 = _nudged(plant, np.array([0.03, -0.02, 0.01, -0.03, 0.02, -0.01]))
    stepper = plant.stepper(1e-3, 10)
    x = np.array(x0)
    energies = [_energy(plant, x, x0)]
    for k in range(100):
        x = stepper.period(k * 1e-3, x, U0)
        energies.append(_energy(plant, x, x0))
    steps = np.diff(energies)
    assert energies[-1] < energies[0]
    assert np.all(steps <= 1e-9 * abs(energies[0])), steps.max()


def _dropping_foot() -> tuple[WalkingPlant, np.ndarray]:
    """Right support, the left (swing) foot 0.05 mm above the ground moving down at 0.2 m/s
    (the closed valves' oil stops it within about 0.2 mm), the human's left foot lifted."""
    g0 = Gait().sample(0.55)  # right support in the gait: the left foot about to land
    plant = _plant(StandingGait(g0, lifted=("left",)))
    x = plant.initial_state(0.0)
    assert plant.mode(x) == 2
    # raise the swing sole (left) 2 mm and give it a downward speed through its joints
    model = plant.model
    q, _ = plant.pinocchio_state(x)
    sole = model.frame_pose(q, "left_sole")
    sole[1:] = (5e-5, 0.0)
    joints = model.leg_inverse_kinematics(x[0:3], sole, "left")
    x[3:6] = joints
    J = model.frame_jacobian(plant.pinocchio_state(x)[0], "left_sole")[:, 3:6]
    x[12:15] = np.linalg.solve(J, np.array([0.0, -0.2, 0.0]))
    x[plant.i_armed] = 1.0  # the left foot's touch-down is armed
    return plant, x


def test_touch_down_located_and_impact_python_reference():
    """The touch-down is found where the sole's height is 0 (1e-12 m), the sole is at rest
    after the plastic impact (1e-12 m/s), and the energy drops by exactly the impact loss."""
    plant, x0 = _dropping_foot()
    stepper = plant.stepper(1e-3, 10)
    e0 = _energy(plant, x0, x0)
    x = np.array(x0)
    for k in range(30):
        x = stepper.period(k * 1e-3, x, U0)
        if stepper.events:
            break
    assert [e.kind for e in stepper.events] == ["touch-down"]
    ev = stepper.events[0]
    assert ev.foot == "left" and plant.mode(x) == DOUBLE
    assert 0.0 < ev.time < 1e-3
    # the state at the event: sole height 0; after the impact the sole is at rest
    q, v = plant.pinocchio_state(x)
    vel = plant.model.frame_velocity(q, v, "left_sole")
    assert ev.impact_loss > 0.0
    # energy: the run continued to the end of the period in double support without losses
    drift = (_energy(plant, x, x0) - (e0 - ev.impact_loss)) / abs(e0)
    assert abs(drift) < 1e-8, drift
    # rebuild the event state exactly and check the height and the velocity after it
    xa = x0
    t = 0.0
    h = 1e-3 / 10
    while t + h < ev.time:
        xa = plant.rk4_step(t, xa, U0, h)
        t += h
    xe = plant.rk4_step(t, xa, U0, ev.time - t)
    qe, _ = plant.pinocchio_state(xe)
    assert abs(plant.model.frame_pose(qe, "left_sole")[1]) < 1e-12
    assert np.max(np.abs(vel)) < 1e-6  # decayed little over the rest of the period
    x_plus = stepper._apply(ev.time, xe, U0, "touch-down", "left")
    qp, vp = plant.pinocchio_state(x_plus)
    assert np.max(np.abs(plant.model.frame_velocity(qp, vp, "left_sole"))) < 1e-12


class LiftingGait(StandingGait):
    """Standing on the right foot, the human lifting that foot's strap point 5 cm at t = 0
    (500 N up through the cuff, more than the weight on it)."""

    def sample(self, t: float) -> GaitSample:
        s = super().sample(t)
        ankle = dict(s.ankle)
        ankle["right"] = ankle["right"] + np.array([[0.0, 0.05], [0.0, 0.0], [0.0, 0.0]])
        return s._replace(ankle=ankle)


def test_pull_on_the_only_support_stops_the_run_python_reference():
    """A normal force that would pull on the only support is a ContactError with the status
    "pull" naming the time and the foot (docs/design.md §10.1)."""
    plant = _plant(LiftingGait(Gait().sample(0.3), lifted=("left",)), mu=100.0)
    x = plant.initial_state(0.0)
    # the start holds the gait's pose: lift the strap only now (the start's pressures hold
    # the standing pose without the lift)
    stepper = plant.stepper(1e-3, 10)
    with pytest.raises(ContactError) as info:
        for k in range(50):
            x = stepper.period(k * 1e-3, x, U0)
    assert info.value.status == "pull"
    assert "right foot" in str(info.value) and "only support" in str(info.value)


def test_mode_and_anchors_are_state(standing):
    """The contact mode and the welds' poses are entries of the state vector."""
    x = standing.initial_state(0.0)
    assert standing.state_names[standing.i_mode] == "mode"
    assert standing.mode(x) == DOUBLE
    a = standing.anchors(x)
    q, _ = standing.pinocchio_state(x)
    for foot in ("left", "right"):
        np.testing.assert_allclose(
            a.of(foot), standing.model.frame_pose(q, f"{foot}_sole"), atol=1e-12
        )


def test_realistic_start_holds_each_cylinders_force_steady():
    """With §7's valve dynamics the start's spools are where each cylinder's force is steady
    at its piston velocity (docs/walking.md "The start"): A1 dP1/dt - A2 dP2/dt = 0 in the
    plant's own derivative, against millions of N/s with the spools closed, and the spools at
    rest; the ideal plant has no spool state (Python reference)."""
    import sim

    sc = sim.load_scenario("walk")
    plant = sim.build_setup(sc, controller="walk-pd", hydraulics="realistic").plant
    assert plant.spool
    x = plant.initial_state(0.0)
    s = plant.i_spool
    u = x[s : s + 4].copy()
    assert np.abs(u).max() > 0.0 and np.all(x[s + 4 : s + 8] == 0.0)
    act = plant.actuators
    areas = np.array([[c.A1, c.A2] for c in act.cylinders])

    def force_rates(state):
        rate = plant.derivatives(0.0, state, u)
        return areas[:, 0] * rate[18:22] - areas[:, 1] * rate[22:26]

    steady = force_rates(x)
    closed = x.copy()
    closed[s : s + 4] = 0.0
    unsteady = force_rates(closed)
    assert np.abs(unsteady).max() > 1e5  # N/s: a closed spool on moving pistons
    assert np.abs(steady).max() < 1e-6 * np.abs(unsteady).max()
    rate = plant.derivatives(0.0, x, u)
    assert np.abs(rate[s : s + 8]).max() == 0.0  # the spools at rest at u = x_v
    ideal = sim.build_setup(sc, controller="walk-pd").plant
    assert not ideal.spool and ideal.initial_state(0.0).size == x.size - 8
