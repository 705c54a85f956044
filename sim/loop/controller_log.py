"""The log of a controller's own signals: what ``signals()`` returns after each step (an
:class:`arc.Controller`), kept under its own names and shapes, one sample per control period.

The first call fixes the names and the shape of each signal; every later call must give the
same names with the same shapes (a controller that changes them gets a :class:`ShapeError`
naming the signal and the period). Names must be identifiers (they become file keys and CSV
columns, sim/results/result.py) and must not be one of the plant's logged signals. A signal of shape
``s`` is stored as an array of shape ``(n, *s)`` (a scalar as ``(n,)``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping

import numpy as np

from exodyn.errors import ParameterError, ShapeError

__all__ = ["ControllerLog"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_RESERVED = frozenset({"file", "allow_pickle"})  # keyword names of np.savez


class ControllerLog:
    """Accumulates ``signals()`` of controller ``name``; ``reserved``: the plant's signal
    names, which a controller signal cannot take."""

    def __init__(self, name: str, reserved: Iterable[str]) -> None:
        self.name = name
        self.reserved = frozenset(reserved) | _RESERVED
        self.shapes: dict[str, tuple[int, ...]] | None = None
        self.rows: dict[str, list[np.ndarray]] = {}

    def __len__(self) -> int:
        if not self.rows:
            return 0
        return min(len(v) for v in self.rows.values())

    def _first(self, signals: Mapping, t: float) -> None:
        shapes: dict[str, tuple[int, ...]] = {}
        for key in signals:
            if not isinstance(key, str) or not _NAME.match(key):
                raise ParameterError(
                    f"controller {self.name}.signals() at t = {t} s has the name {key!r}; a "
                    f"signal name must be an identifier (letters, digits, _)"
                )
            if key in self.reserved:
                raise ParameterError(
                    f"controller {self.name}.signals() at t = {t} s has the signal {key!r}, "
                    f"which is a logged plant signal; rename it"
                )
            shapes[key] = self._array(signals[key], key, t).shape
        self.shapes = shapes
        self.rows = {key: [] for key in shapes}

    def _array(self, value: object, key: str, t: float) -> np.ndarray:
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ShapeError(
                f"controller {self.name}.signals()[{key!r}] at t = {t} s is {value!r}, not a "
                f"numeric array"
            ) from exc
        return arr

    def append(self, signals: Mapping, t: float) -> None:
        """Log one period's ``signals()`` (copied) at time t (s)."""
        if not isinstance(signals, Mapping):
            raise ParameterError(
                f"controller {self.name}.signals() returned a {type(signals).__name__} at "
                f"t = {t} s; it must return a mapping of signal names to arrays"
            )
        if self.shapes is None:
            self._first(signals, t)
        assert self.shapes is not None
        if signals.keys() != self.shapes.keys():
            raise ShapeError(
                f"controller {self.name}.signals() at t = {t} s gives the names "
                f"{sorted(signals)}, the first period gave {sorted(self.shapes)}; the names "
                f"must stay the same"
            )
        arrays = {}
        for key, shape in self.shapes.items():
            arr = self._array(signals[key], key, t)
            if arr.shape != shape:
                raise ShapeError(
                    f"controller {self.name}.signals()[{key!r}] has shape {arr.shape} at "
                    f"t = {t} s, shape {shape} in the first period; a signal keeps its shape"
                )
            arrays[key] = arr
        for key, arr in arrays.items():
            self.rows[key].append(arr)

    def arrays(self, n: int) -> dict[str, np.ndarray]:
        """The first ``n`` samples of every signal, shape ``(n, *shape)``."""
        if self.shapes is None:
            return {}
        out = {}
        for key, shape in self.shapes.items():
            rows = self.rows[key][:n]
            out[key] = np.array(rows, dtype=float) if rows else np.zeros((0, *shape))
        return out
