"""The wearer's gait (docs/design.md §10.2, docs/gait.md): a parametric gait consistent with the
flat-foot walking model by construction (:class:`Gait`: the back pose, the feet and the joint
angles over time, the contact schedule and its events, the reach and straight-knee refusals),
and published normative joint angles mapped to the model's joints (:class:`NormativeAngles`)."""

from __future__ import annotations

from .normative import DEFAULT_NORMATIVE_FILE, NormativeAngles, load_normative_angles
from .normative_gait import NormativeGait
from .parametric import (
    DEFAULT_GAIT_FILE,
    FEET,
    JOINTS,
    MIN_KNEE_ANGLE,
    Gait,
    GaitBase,
    GaitError,
    GaitParams,
    GaitSample,
    ankle_from_sole,
    leg_inverse_kinematics,
    load_gait,
)

__all__ = [
    "NormativeGait",
    "Gait",
    "GaitBase",
    "GaitError",
    "GaitParams",
    "GaitSample",
    "NormativeAngles",
    "DEFAULT_NORMATIVE_FILE",
    "load_gait",
    "load_normative_angles",
    "leg_inverse_kinematics",
    "ankle_from_sole",
    "FEET",
    "JOINTS",
    "MIN_KNEE_ANGLE",
    "DEFAULT_GAIT_FILE",
]
