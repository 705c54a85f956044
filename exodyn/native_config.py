"""The compiled extension ``exodyn._native`` and the description of the plant's objects it is
built from (plain dicts of floats and arrays, read by native/config.hpp).

:func:`load_native` imports the extension (or says why it cannot and how to build it);
:func:`leg_config`, :func:`hydraulics_config` and :func:`cylinder_config` describe a
:class:`~exodyn.leg.StanceLeg`, :class:`~exodyn.hydraulics.HydraulicParams` and
:class:`~exodyn.hydraulics.Cylinder` through their public parameters and properties. The
controller sets' description is :func:`arc.native_controller.controller_config`, a scenario's
:func:`sim.backends.native_config`.
"""

from __future__ import annotations

import importlib
from types import ModuleType

import numpy as np

from .errors import BackendUnavailableError
from .hydraulics import Cylinder, HydraulicParams
from .leg import StanceLeg

__all__ = [
    "cylinder_config",
    "float_array",
    "hydraulics_config",
    "leg_config",
    "load_native",
    "native_available",
]

_BUILD_HINT = (
    "build it with `pip install .` (a regular install compiles it), or for development "
    "`pip install --no-build-isolation -e .` in an environment that has the build requirements "
    "(scikit-build-core, nanobind, pin==4.1.0, cmeel-eigen, cmeel-urdfdom-headers, a C++17 "
    "compiler); see docs/native_build.md"
)


def load_native() -> ModuleType:
    """Import ``exodyn._native`` or raise :class:`BackendUnavailableError` saying why and how
    to build it."""
    try:
        import pinocchio  # noqa: F401  (loads libpinocchio_default.so first)

        native = importlib.import_module("exodyn._native")
    except ImportError as exc:
        raise BackendUnavailableError(
            f"the native backend is not available: importing exodyn._native failed ({exc}); "
            + _BUILD_HINT
        ) from exc
    if not hasattr(native, "Simulator"):
        raise BackendUnavailableError(
            "the native backend is not available: exodyn._native was built from older sources "
            "(it has no Simulator, only the stage-1 functions); rebuild it: " + _BUILD_HINT
        )
    return native


def native_available() -> tuple[bool, str]:
    """``(True, "")`` if the native extension can be used, else ``(False, reason)``."""
    try:
        load_native()
    except BackendUnavailableError as exc:
        return False, str(exc)
    return True, ""


def float_array(a: object) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (what the extension reads)."""
    return np.ascontiguousarray(np.asarray(a, dtype=float))


def leg_config(leg: StanceLeg) -> dict:
    """The leg as the extension rebuilds it: URDF, gravity (m/s^2), joint damping (N m s/rad),
    added payload mass (kg) and link lengths (m)."""
    p = leg.params
    return {
        "urdf": str(leg.urdf_path),
        "gravity": float(p.gravity),
        "damping": float_array(p.damping),
        "added_payload_mass": float(p.added_payload_mass),
        "link_lengths": float_array(leg.link_lengths),
    }


def hydraulics_config(hp: HydraulicParams) -> dict:
    """The hydraulic parameters (SI units, exodyn/params/hydraulics.toml), with the cylinder
    areas A1 = ``cap_area`` and A2 = ``rod_side_area`` (m²)."""
    return {
        "supply_pressure": hp.supply_pressure,
        "tank_pressure": hp.tank_pressure,
        "bulk_modulus": hp.bulk_modulus,
        "stroke": hp.stroke,
        "dead_volume": hp.dead_volume,
        "flow_gain": hp.flow_gain,
        "laminar_pressure_drop": hp.laminar_pressure_drop,
        "valve_limit": hp.valve_limit,
        # A1, A2 (m²) as HydraulicParams computes them (a cylinder of the family cylinder_mass)
        "cap_area": hp.cap_area,
        "rod_side_area": hp.rod_side_area,
        # docs/design.md §7
        "valve_bandwidth": hp.valve_bandwidth,
        "valve_damping": hp.valve_damping,
        "coulomb_friction": hp.coulomb_friction,
        "static_friction": hp.static_friction,
        "stribeck_velocity": hp.stribeck_velocity,
        "friction_smoothing_velocity": hp.friction_smoothing_velocity,
        "viscous_friction": hp.viscous_friction,
        "internal_leakage": hp.internal_leakage,
        "air_fraction": hp.air_fraction,
    }


def cylinder_config(cyl: Cylinder) -> dict:
    """One cylinder's derived constants exactly as the Python object holds them."""
    return {
        "name": cyl.name,
        "A1": cyl.A1,
        "A2": cyl.A2,
        "A1sq": cyl.A1**2,
        "A2sq": cyl.A2**2,
        "ab": cyl.ab,
        "a2b2": cyl.a2b2,
        "phi0": cyl.mount.phi0,
        "l_retracted": cyl.l_retracted,
    }
