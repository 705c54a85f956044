"""The walking phase estimate from the foot force sensors (docs/design.md §10.3).

Per foot a contact flag c with hysteresis on the measured ground normal force F (N):

    c_k = 1 if F_k > F_on,   c_k = 0 if F_k < F_off,   c_k = c_(k-1) otherwise,

with F_off <= F_on (the thresholds ``off_threshold`` and ``on_threshold``), so a force that
stays between the thresholds never toggles the flag, and noise smaller than the band
F_on - F_off cannot make it chatter. The first sample (:meth:`PhaseEstimator.reset`) has no
past: each flag is F_0 > (F_on + F_off) / 2. The mode, as the plant's contact mode
(:data:`exodyn.walking.constraints.DOUBLE`, ``LEFT``, ``RIGHT``):

    both feet on -> 0 (double support),  left only -> 1 (left support),  right only -> 2,

and with neither foot on the previous mode is kept (and the sample counted in
:attr:`PhaseEstimator.airborne_samples`: the plant has no flight phase, so such a sample is a
sensor's or a threshold's artefact). The estimate reads the sensors only, never the gait clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from exodyn.config import param, validate_instance
from exodyn.errors import ParameterError

__all__ = [
    "DOUBLE_SUPPORT",
    "LEFT_SUPPORT",
    "RIGHT_SUPPORT",
    "PhaseEstimator",
    "PhaseEstimatorParams",
]

#: The modes the estimator gives, the plant's contact modes (docs/design.md §10.1).
DOUBLE_SUPPORT, LEFT_SUPPORT, RIGHT_SUPPORT = 0, 1, 2
#: Mode of the flags (left on, right on); neither on has no mode of its own.
_MODES = {(True, True): DOUBLE_SUPPORT, (True, False): LEFT_SUPPORT, (False, True): RIGHT_SUPPORT}


@dataclass(frozen=True)
class PhaseEstimatorParams:
    """The thresholds of the phase estimate (docs/design.md §10.3), N: a foot's contact turns on
    when its normal force exceeds ``on_threshold`` and off when it falls below
    ``off_threshold`` (<= ``on_threshold``)."""

    on_threshold: float = param(30.0, lo=0.0, hi=1e5, unit="N", doc="F_on")
    off_threshold: float = param(10.0, lo=0.0, hi=1e5, unit="N", doc="F_off <= F_on")

    def __post_init__(self) -> None:
        validate_instance(self, "PhaseEstimatorParams")
        if self.off_threshold > self.on_threshold:
            raise ParameterError(
                f"PhaseEstimatorParams: off_threshold = {self.off_threshold:g} N must not exceed "
                f"on_threshold = {self.on_threshold:g} N (the hysteresis band F_off <= F_on)"
            )

    @property
    def reset_threshold(self) -> float:
        """(F_on + F_off) / 2, N: the single threshold of the first sample."""
        return 0.5 * (self.on_threshold + self.off_threshold)


class PhaseEstimator:
    """The contact mode from the two feet's ground normal force sensors (module docstring).

    Args:
        on_threshold: F_on, N: a foot's contact turns on above it.
        off_threshold: F_off, N (<= F_on): it turns off below it.
        params: The thresholds as :class:`PhaseEstimatorParams` (instead of the two values).
    """

    def __init__(
        self,
        on_threshold: float = 30.0,
        off_threshold: float = 10.0,
        params: PhaseEstimatorParams | None = None,
    ) -> None:
        self.params = (
            params
            if params is not None
            else PhaseEstimatorParams(on_threshold=on_threshold, off_threshold=off_threshold)
        )
        self._contacts = (True, True)
        self._mode = DOUBLE_SUPPORT
        self._started = False
        self.airborne_samples = 0

    @staticmethod
    def _forces(foot_force: object) -> tuple[float, float]:
        f = np.asarray(foot_force, dtype=float).reshape(-1)
        if f.shape != (2,):
            raise ParameterError(
                f"foot_force must be the two ground normal forces (left, right) in N, got shape "
                f"{f.shape}"
            )
        left, right = float(f[0]), float(f[1])
        if not (math.isfinite(left) and math.isfinite(right)):
            raise ParameterError(f"foot_force must be finite, got ({left!r}, {right!r}) N")
        return left, right

    def _set(self, contacts: tuple[bool, bool]) -> int:
        self._contacts = contacts
        mode = _MODES.get(contacts)
        if mode is None:
            self.airborne_samples += 1  # neither foot on: the previous mode is kept
        else:
            self._mode = mode
        return self._mode

    def reset(self, foot_force: object) -> int:
        """Start from the first sample's forces (N, left and right): each foot on above
        (F_on + F_off) / 2; the mode (0, 1, 2). Neither foot on: double support (the plant's
        start, there is no previous mode), counted in :attr:`airborne_samples`."""
        left, right = self._forces(foot_force)
        thr = self.params.reset_threshold
        self._mode = DOUBLE_SUPPORT
        self.airborne_samples = 0
        self._started = True
        return self._set((left > thr, right > thr))

    def update(self, foot_force: object) -> int:
        """The mode (0, 1, 2) after one more sample of the forces (N, left and right), each
        foot's flag with the hysteresis of the module docstring. Before :meth:`reset` the
        first call resets."""
        if not self._started:
            return self.reset(foot_force)
        on, off = self.params.on_threshold, self.params.off_threshold
        flags = []
        for force, was in zip(self._forces(foot_force), self._contacts, strict=True):
            flags.append(True if force > on else False if force < off else was)
        return self._set((flags[0], flags[1]))

    @property
    def contacts(self) -> tuple[bool, bool]:
        """The contact flags (left, right)."""
        return self._contacts

    @property
    def mode(self) -> int:
        """The current mode estimate: 0 double, 1 left, 2 right support."""
        return self._mode
