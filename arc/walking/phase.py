"""Phase estimate from the foot normal-force sensors (placeholder of the sensors' branch)."""

from __future__ import annotations

import numpy as np


class PhaseEstimator:
    def __init__(self, on_threshold: float = 30.0, off_threshold: float = 10.0) -> None:
        self.on, self.off = float(on_threshold), float(off_threshold)
        self._c = [True, True]
        self._mode = 0

    def _mode_of(self) -> int:
        l, r = self._c
        if l and r:
            return 0
        if l:
            return 1
        if r:
            return 2
        return self._mode

    def reset(self, foot_force: np.ndarray) -> int:
        half = 0.5 * (self.on + self.off)
        self._c = [bool(f > half) for f in foot_force]
        self._mode = self._mode_of() if any(self._c) else 0
        return self._mode

    def update(self, foot_force: np.ndarray) -> int:
        for i, f in enumerate(foot_force):
            if f > self.on:
                self._c[i] = True
            elif f < self.off:
                self._c[i] = False
        self._mode = self._mode_of()
        return self._mode
