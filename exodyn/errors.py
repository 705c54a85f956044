"""Exception tree of exodyn.

Every error raised for user input is one of these classes. Each subclasses the matching
built-in exception so that ``except ValueError`` keeps working, and each message names the
quantity, the value received and what was expected.
"""

from __future__ import annotations

__all__ = [
    "ExodynError",
    "ParameterError",
    "ShapeError",
    "NonFiniteError",
    "KinematicsError",
    "ModelError",
    "SimulationError",
    "BackendUnavailableError",
]


class ExodynError(Exception):
    """Base class of every exception raised by exodyn, arc and sim."""


class ParameterError(ExodynError, ValueError):
    """A parameter (from a TOML file or an argument) is unknown, of the wrong type or out of range."""


class ShapeError(ExodynError, ValueError):
    """An array argument has the wrong shape."""


class NonFiniteError(ExodynError, ValueError):
    """An array argument holds NaN or inf."""


class KinematicsError(ExodynError, ValueError):
    """A pose is unreachable or singular (straight knee)."""


class ModelError(ExodynError, ValueError):
    """A URDF file is malformed or does not describe the expected planar 3-joint leg."""


class SimulationError(ExodynError, RuntimeError):
    """A run diverged or left the physical range (NaN, end stop, pressure out of range)."""


class BackendUnavailableError(ExodynError, ImportError):
    """The requested simulation backend is not available (e.g. the native extension is not built)."""
