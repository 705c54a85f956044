"""Input checks shared by every public function: shape and finiteness of arrays."""

from __future__ import annotations

import numpy as np

from .errors import NonFiniteError, ShapeError

__all__ = ["as_vector", "as_array"]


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
