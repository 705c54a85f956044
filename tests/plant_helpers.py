"""Helpers of the plant tests (tests/test_plant.py, tests/test_plant_effects.py): the cases
(each packaged leg with its Set 1 target), a plant of a preset, a displaced start, the energies
of the power balance and the chamber volumes."""

from __future__ import annotations

import math

import numpy as np

from exodyn.interface import load_interface_params
from exodyn.plant import Plant
from exodyn.trajectory import SinusoidTrajectory

DAMPING = np.diag([0.5, 1.0, 1.0])  # docs/design.md §2, N m s/rad
X_H0 = (-0.0499 - 0.01, 1.0869 - 0.01)  # Set 1 human target at t = 0, held fixed here
SET1_POSTURE = SinusoidTrajectory(offset=(-1.759,))
SET3_POSTURE = SinusoidTrajectory(
    offset=(-1.559,), amplitude=((0.2,),), omega=(math.pi / 2,), phase=(-math.pi / 2,)
)
GROUPS = {
    "x1a": slice(0, 2),
    "x_ea": slice(2, 4),
    "dx_ea": slice(4, 6),
    "P1": slice(6, 8),
    "P2": slice(8, 10),
}


# Each packaged leg with the human target of its Set 1 at t = 0 (held fixed here): the default
# leg's sim/data/scenarios/set1.toml and the tall leg's sim/data/scenarios/tall_set1.toml. Every physics
# check below runs on both (nothing in the plant may be hard-wired to the default leg).
LEG_CASES = {
    "stance_leg": X_H0,
    "tall_leg": (-0.0480 - 0.01, 1.2475 - 0.01),
}


def make_plant(leg, hydraulics, preset: str, posture, human=None, x_h0=X_H0) -> Plant:
    human = SinusoidTrajectory(offset=x_h0) if human is None else human
    return Plant(leg, hydraulics, load_interface_params(preset), human, posture)


def displaced_start(plant: Plant) -> np.ndarray:
    """Static equilibrium of docs/design.md §6, then the back pushed 2 mm forward so it moves."""
    x0 = plant.initial_state()
    x0[2] += 0.002
    return x0


def ddt(f, x: float, h: float) -> float:
    return (f(x - 2 * h) - 8 * f(x - h) + 8 * f(x + h) - f(x + 2 * h)) / (12 * h)


def energies(plant: Plant, t: float, s: np.ndarray, ref: tuple[np.ndarray, np.ndarray]):
    """Kinetic, gravitational, interface-spring and fluid energy (four chambers) at (t, s)."""
    leg, hp = plant.leg, plant.hydraulics
    o = plant.outputs(t, s)
    K = np.array(plant.interface.stiffness)
    p_ref, v_ref = ref
    fluid = 0.0
    for i, cyl in enumerate(plant.cylinders):
        v1, v2 = cyl.volumes(o.piston_position[i])
        fluid += Plant.fluid_energy(s[6 + i], v1, p_ref[i], v_ref[i], hp.bulk_modulus)
        fluid += Plant.fluid_energy(s[8 + i], v2, p_ref[2 + i], v_ref[2 + i], hp.bulk_modulus)
    return np.array(
        [
            leg.kinetic_energy(o.q, o.dq),
            leg.potential_energy(o.q),
            0.5 * float(np.sum(K * (o.x_h - o.x_e[:2]) ** 2)),
            fluid,
        ]
    )


def chamber_volumes(plant: Plant, t: float, s: np.ndarray) -> np.ndarray:
    o = plant.outputs(t, s)
    v = [plant.cylinders[i].volumes(o.piston_position[i]) for i in range(2)]
    return np.array([v[0][0], v[1][0], v[0][1], v[1][1]])  # order of the state: P1 knee, hip, P2
