"""The 3-D view's scene of a walking run (:class:`exodyn.family.UrdfScene`, docs/design.md
§10.1, §10.4): the exoskeleton from its URDF (both legs, the left one in front), the ground
y = 0, the wearer's reference points, the ground forces at the soles and the strap forces.

Configuration of a sample from the logged ``q`` (N, 9) = [x_b, y_b, th_b, left hip, knee,
ankle, right hip, knee, ankle] (m, m, rad, rad)::

    q_pin = [x_b, y_b, cos th_b, sin th_b, q_lh, q_lk, q_la, q_rh, q_rk, q_ra]

(:meth:`exodyn.walking.model.WalkingModel.configuration`). The ground force of a foot is logged
as ``grf`` = (normal, tangential) (N); the world vector on the exoskeleton's sole is
(tangential, normal) (x forward, y up).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..family import Arrow, LinkStyle, Marker, UrdfScene
from .model import walking_urdf_path

__all__ = ["GROUND_FORCE_SCALE", "STRAP_FORCE_SCALE", "WALKING_SCENE", "walking_configuration"]

#: Arrow scales (m/N): the ground forces (a 40 kg exoskeleton and payload: ~400 N per foot in
#: single support, drawn 20 cm) and the wearer's strap and back forces (tens of N).
GROUND_FORCE_SCALE = 5e-4
STRAP_FORCE_SCALE = 2e-3

_REFERENCE_COLOR = 0x2CA02C
_GROUND_COLOR = 0x8C564B
_STRAP_COLOR = 0xD62728


def walking_urdf(parameters: Mapping[str, Any]) -> str:
    """The model file of a walking run: ``parameters["plant"]["urdf"]`` when that file exists
    here, else the packaged urdf/walking_exo.urdf (a run recorded on another machine)."""
    plant = parameters.get("plant") if isinstance(parameters, Mapping) else None
    recorded = plant.get("urdf") if isinstance(plant, Mapping) else None
    if recorded and Path(recorded).is_file():
        return str(recorded)
    return str(walking_urdf_path())


def walking_configuration(signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """(N, 10) Pinocchio configurations [x, y, cos th, sin th, 6 joints] of the logged ``q``
    (N, 9) = [x_b, y_b, th_b, joints] (m, m, rad, rad)."""
    q = np.asarray(signals["q"], dtype=float)
    if q.ndim != 2 or q.shape[1] != 9:
        raise ParameterError(f"signal 'q' of a walking run must have shape (N, 9), got {q.shape}")
    th = q[:, 2]
    return np.column_stack([q[:, :2], np.cos(th), np.sin(th), q[:, 3:]])


def _ground_force(foot: str):
    name = f"grf_{foot}"

    def world(signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """World (x, y) = (tangential, normal) ground force on the sole (N)."""
        return np.asarray(signals[name], dtype=float)[:, ::-1]

    return world


WALKING_SCENE = UrdfScene(
    urdf=walking_urdf,
    configuration=walking_configuration,
    needs=("q",),
    root="planar",
    markers=tuple(
        Marker(name, name, "green spheres: the wearer's reference", _REFERENCE_COLOR)
        for name in ("x_h_back", "x_h_foot_left", "x_h_foot_right")
    ),
    arrows=(
        *(
            Arrow(
                f"grf_{foot}",
                f"{foot}_sole",
                _ground_force(foot),
                GROUND_FORCE_SCALE,
                needs=(f"grf_{foot}",),
                label="brown arrows: ground forces on the soles",
                color=_GROUND_COLOR,
            )
            for foot in ("left", "right")
        ),
        Arrow(
            "F_back",
            "back_contact",
            "F_back",
            STRAP_FORCE_SCALE,
            label="red arrows: back and strap forces",
            color=_STRAP_COLOR,
        ),
        *(
            Arrow(
                f"F_foot_{foot}",
                f"{foot}_ankle",
                f"F_foot_{foot}",
                STRAP_FORCE_SCALE,
                label="red arrows: back and strap forces",
                color=_STRAP_COLOR,
            )
            for foot in ("left", "right")
        ),
    ),
    ground=True,
    follow=True,
    link_styles=(LinkStyle("left_", depth=0.09), LinkStyle("right_", depth=-0.09, shade=0.7)),
    description="walking exoskeleton: left leg in front, right leg (darker) behind",
)
