"""Shared by the view tests: a stance-leg run made by hand and the replay's animation."""

from __future__ import annotations

import numpy as np

from exodyn import Cylinder, load_hydraulic_params, load_leg
from exodyn.config import as_plain_dict
from sim.results.result import SimulationResult

# Joint angles of the Set 1 posture (IK of x_e = [-0.0499, 1.0869, -1.759]), rad
Q0 = np.array([1.32576276, 0.75616743, -0.69933754])
AMPLITUDE = np.array([0.05, 0.25, -0.2])  # rad, a slow squat with the back turning


def synthetic_result(duration: float = 0.4, dt: float = 1e-3, **meta) -> SimulationResult:
    """A run made by hand: q a 0.5 Hz sinusoid about the Set 1 posture, x_e its forward
    kinematics, x_h 0.1 mm away, F_hm = 1 N/m (x_h - x_e) (the `paper` stiffness, ~1e-4 N),
    tau_ez a 1 Hz sinusoid of 5 N m."""
    leg = load_leg()
    hydraulics = load_hydraulic_params()
    t = np.arange(int(round(duration / dt)) + 1) * dt
    q = Q0 + np.sin(np.pi * t)[:, None] * AMPLITUDE
    x_e = np.array([leg.back_pose(qk) for qk in q])
    x_h = x_e[:, :2] + 1e-4 * np.column_stack([np.cos(3 * t), np.sin(2 * t)])
    cylinders = [Cylinder(hydraulics.knee, hydraulics), Cylinder(hydraulics.hip, hydraulics)]
    x_L = np.column_stack(
        [[c.piston_position(qk[i + 1]) for qk in q] for i, c in enumerate(cylinders)]
    )
    signals = {
        "t": t,
        "q": q,
        "x_e": x_e,
        "x_h": x_h,
        "F_hm": 1.0 * (x_h - x_e[:, :2]),
        "tau_ez": 5.0 * np.sin(2 * np.pi * t),
        "x_L": x_L,
        "u": np.zeros((t.size, 2)),
    }
    return SimulationResult(
        signals=signals,
        scenario={"name": "synthetic"},
        parameters={"plant": {"urdf": str(leg.urdf_path), "hydraulics": as_plain_dict(hydraulics)}},
        controller="farc-c2-l1",
        backend="python",
        meta=meta,
    )


def animation_of(commands: list[dict]) -> dict[str, dict[str, list]]:
    """{node path: {track name: [(time, value), ...]}} of the set_animation command."""
    anims = [c for c in commands if c["type"] == "set_animation"]
    assert len(anims) == 1, "exactly one set_animation command"
    out: dict[str, dict[str, list]] = {}
    for a in anims[0]["animations"]:
        fps = a["clip"]["fps"]
        out[a["path"]] = {
            track["name"]: [(k["time"] / fps, k["value"]) for k in track["keys"]]
            for track in a["clip"]["tracks"]
        }
    return out


P = "/meshcat/exodyn/"
