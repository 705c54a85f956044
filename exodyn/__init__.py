"""exodyn: the plant model of an underactuated hydraulic stance-leg exoskeleton.

A 3-DOF stance leg (passive ankle, hydraulic knee and hip) loaded from a URDF into Pinocchio,
projected into the constrained 2-DOF Cartesian form of Eq. (7) with the wearer holding the back
posture, driven by two valve-controlled cylinders, coupled to the wearer by a spring interface.
"""

from __future__ import annotations

import pinocchio as _pinocchio  # noqa: F401  (loads libpinocchio before the native extension)

from . import cylinder_mass  # noqa: E402,F401  (registers the cylinder_mass family)
from .errors import (
    BackendUnavailableError,
    ExodynError,
    KinematicsError,
    ModelError,
    NonFiniteError,
    ParameterError,
    ShapeError,
    SimulationError,
)
from .family import PlantFamily, Signal, family_names, get_family, register_family
from .hydraulics import (
    HYDRAULIC_PRESETS,
    Cylinder,
    CylinderMount,
    HydraulicParams,
    effective_bulk_modulus,
    friction_force,
    load_hydraulic_params,
    orifice_flows,
    signed_root,
)
from .interface import InterfaceParams, interaction_force, load_interface_params
from .leg import (
    LEG_NAMES,
    CartesianDynamics,
    ConstrainedDynamics,
    LegParams,
    MeshFile,
    MeshWarning,
    StanceLeg,
    default_urdf_path,
    leg_urdf_path,
    load_leg,
    load_leg_params,
)
from .plant import (
    STATE_NAMES,
    STATE_SIZE,
    STATE_SIZE_WITH_SPOOL,
    VALVE_STATE_NAMES,
    Plant,
    PlantOutputs,
)
from .trajectory import SampledTrajectory, SinusoidTrajectory, Trajectory
from .walking import family as _walking_family  # noqa: E402,F401  (registers the walking family)

try:
    from importlib.metadata import version as _version

    __version__ = _version("exodyn")
except Exception:  # pragma: no cover - running from a checkout without install
    __version__ = "0.1.0"

__all__ = [
    "PlantFamily",
    "Signal",
    "family_names",
    "get_family",
    "register_family",
    "BackendUnavailableError",
    "CartesianDynamics",
    "ConstrainedDynamics",
    "Cylinder",
    "CylinderMount",
    "ExodynError",
    "HYDRAULIC_PRESETS",
    "HydraulicParams",
    "InterfaceParams",
    "KinematicsError",
    "LegParams",
    "MeshFile",
    "MeshWarning",
    "ModelError",
    "NonFiniteError",
    "ParameterError",
    "Plant",
    "PlantOutputs",
    "STATE_NAMES",
    "STATE_SIZE",
    "STATE_SIZE_WITH_SPOOL",
    "SampledTrajectory",
    "ShapeError",
    "SimulationError",
    "SinusoidTrajectory",
    "StanceLeg",
    "Trajectory",
    "VALVE_STATE_NAMES",
    "default_urdf_path",
    "effective_bulk_modulus",
    "friction_force",
    "interaction_force",
    "load_hydraulic_params",
    "load_interface_params",
    "load_leg",
    "load_leg_params",
    "leg_urdf_path",
    "LEG_NAMES",
    "orifice_flows",
    "signed_root",
]
