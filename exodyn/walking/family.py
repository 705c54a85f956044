"""The ``walking`` plant family: the signal schema, metrics and plot panels of a walking run
(docs/design.md §10.4, §11).

Signals (public names): ``t``; ``q`` and ``v`` (9 each: the back contact point x, y, the back
angle, left hip, knee, ankle, right hip, knee, ankle, and their rates); ``P1``, ``P2``, ``u``,
``F_L``, ``x_L`` (4 each: left knee, left hip, right knee, right hip); ``F_back`` (2) at the
back contact point; ``F_foot_left``, ``F_foot_right`` (2 each: the strap forces at every
time); ``grf_left``, ``grf_right`` (normal, tangential ground force; zero in the air);
``mode`` (the true contact mode: 0 double support, 1 left support, 2 right support);
``tau_wearer`` (the wearer's back and swing-foot torques); ``drift`` (the constraint
residual); the human reference ``x_h_back``, ``x_h_foot_left``, ``x_h_foot_right``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..family import Panel, PlantFamily, Signal, register_family
from .metrics import walking_metrics
from .plant import STATE_NAMES
from .scene import WALKING_SCENE

__all__ = ["WALKING"]

_XY = ("x", "y")
_CYL = ("left_knee", "left_hip", "right_knee", "right_hip")
_Q = ("x_b", "y_b", "theta_b", "left_hip", "left_knee", "left_ankle") + (
    "right_hip",
    "right_knee",
    "right_ankle",
)
_C = "controller"


def _conditions(plant: Any) -> frozenset[str]:
    """docs/design.md §7: F_f with friction, x_v with the spool modelled."""
    hp = plant.hydraulics
    return frozenset(
        (("friction",) if hp.has_friction else ()) + (("spool",) if hp.has_spool else ())
    )


def _force_norm(name: str):
    return lambda s: np.linalg.norm(np.asarray(s[name]).reshape(len(s["t"]), -1), axis=1)[:, None]


WALKING = register_family(
    PlantFamily(
        name="walking",
        description="the walking exoskeleton, both legs, phases as constraints (§10)",
        schema=(
            Signal("t", (), "s", "sample time t_k = k t_s"),
            Signal(
                "q", (9,), "m, m, rad, rad", "coordinates [back x, y, angle, joints]", columns=_Q
            ),
            Signal("v", (9,), "m/s, m/s, rad/s, rad/s", "rates of q", columns=_Q),
            Signal("P1", (4,), "Pa", "cap-side pressures", columns=_CYL),
            Signal("P2", (4,), "Pa", "rod-side pressures", columns=_CYL),
            Signal("u", (4,), "V", "applied valve voltages", "command", columns=_CYL),
            Signal("F_back", (2,), "N", "back interaction force F_b", columns=_XY),
            Signal("F_foot_left", (2,), "N", "left strap force F_f", columns=_XY),
            Signal("F_foot_right", (2,), "N", "right strap force F_f", columns=_XY),
            Signal("grf_left", (2,), "N", "left ground force", columns=("normal", "tangential")),
            Signal("grf_right", (2,), "N", "right ground force", columns=("normal", "tangential")),
            Signal("mode", (), "1", "contact mode: 0 double, 1 left, 2 right support"),
            Signal("tau_wearer", (2,), "N m", "wearer torques", columns=("back", "swing_foot")),
            Signal("drift", (), "m or rad", "max |position residual| of the constraints"),
            Signal("x_h_back", (2,), "m", "human back contact point", columns=_XY),
            Signal("x_h_foot_left", (2,), "m", "human left strap point", columns=_XY),
            Signal("x_h_foot_right", (2,), "m", "human right strap point", columns=_XY),
            Signal("F_L", (4,), "N", "cylinder forces A1 P1 - A2 P2", columns=_CYL),
            Signal("x_L", (4,), "m", "piston positions from the cap end", columns=_CYL),
            Signal("u_cmd", (4,), "V", "command before saturation", _C, columns=_CYL),
            Signal("F_f", (4,), "N", "cylinder friction (§7)", condition="friction", columns=_CYL),
            Signal("x_v", (4,), "V", "spool positions (§7)", condition="spool", columns=_CYL),
        ),
        required=("t", "q", "u", "mode", "F_back", "F_foot_left", "F_foot_right"),
        conditions=_conditions,
        metrics=walking_metrics,
        panels=(
            Panel("Back interaction force $F_b$", "N", ("F_back",), ("x", "y")),
            Panel(
                "Strap forces $|F_f|$",
                "N",
                ("F_foot_left", "F_foot_right"),
                ("left", "right"),
                values=lambda s: np.column_stack(
                    [_force_norm("F_foot_left")(s), _force_norm("F_foot_right")(s)]
                ),
            ),
            Panel(
                "Ground normal forces",
                "N",
                ("grf_left", "grf_right"),
                ("left", "right"),
                values=lambda s: np.column_stack([s["grf_left"][:, 0], s["grf_right"][:, 0]]),
            ),
            Panel("Contact mode", "0 double, 1 left, 2 right", ("mode",), ("mode",)),
            Panel("Valve voltages", "V", ("u",), _CYL, dashed=("u_cmd",)),
            Panel(
                "Cap-side pressures",
                "MPa",
                ("P1",),
                _CYL,
                values=lambda s: np.asarray(s["P1"]) * 1e-6,
            ),
            Panel("Wearer torques", "N m", ("tau_wearer",), ("back", "swing foot")),
            Panel("Constraint drift", "m or rad", ("drift",), ("drift",)),
        ),
        scene=None,
        urdf_scene=WALKING_SCENE,
        command_size=4,
        state_names=STATE_NAMES,
    )
)
