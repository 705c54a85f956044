"""Input checks shared by every public function: shape and finiteness of arrays, and the
physical consistency of a rigid body's inertia."""

from __future__ import annotations

import numpy as np

from .errors import NonFiniteError, ShapeError

__all__ = ["as_vector", "as_array", "inertia_problem"]


def as_array(value: object, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Return ``value`` as a float array of exactly ``shape``; raise if not, or if not finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array of shape {shape}, got {value!r}") from exc
    if arr.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite (no NaN or inf), got {arr.tolist()}")
    return arr


def as_vector(value: object, size: int, name: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of length ``size``."""
    return as_array(value, (size,), name)


def inertia_problem(inertia: np.ndarray, rel_tol: float = 1e-9) -> str | None:
    """What makes a rotational inertia (3x3, kg m², about the centre of mass) unphysical, or None.

    A rigid body's inertia is symmetric positive semi-definite and its principal moments
    I1 <= I2 <= I3 obey the triangle inequality I3 <= I1 + I2 (each moment is a sum of two
    second moments of the mass distribution). Zero is allowed: a point mass has no rotational
    inertia. ``rel_tol`` (relative to the largest moment) absorbs the rounding of printed values.
    """
    arr = np.asarray(inertia, dtype=float)
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        return f"must be a finite 3x3 matrix, got {arr.tolist()}"
    if not np.array_equal(arr, arr.T):
        return f"is not symmetric: {arr.tolist()}"
    eig = np.linalg.eigvalsh(arr)
    tol = rel_tol * max(float(np.abs(eig).max()), 1e-300)
    text = np.array2string(eig, precision=6)
    if eig[0] < -tol:
        return f"is not positive semi-definite: principal moments {text} kg m^2"
    if eig[2] > eig[0] + eig[1] + tol:
        return (
            f"breaks the triangle inequality I3 <= I1 + I2 of a rigid body: principal moments "
            f"{text} kg m^2"
        )
    return None
