"""``cylinder-pd``: the PD position controller of the ``cylinder_mass`` family
(docs/design.md §11), an :class:`arc.Controller`.

u = Kp (x_ref - x_p) + Kd (dx_ref - v), V, with the reference x_ref(t) = A sin(2 pi f t) (m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from exodyn.config import param, validate_instance

__all__ = ["CYLINDER_PD", "CylinderPD", "CylinderPDGains", "SineReference"]

#: The controller's name in results and scenarios.
CYLINDER_PD = "cylinder-pd"


@dataclass(frozen=True)
class CylinderPDGains:
    """Gains of :class:`CylinderPD` (docs/design.md §11)."""

    kp: float = param(400.0, lo=0.0, unit="V/m")
    kd: float = param(4.0, lo=0.0, unit="V s/m")

    def __post_init__(self) -> None:
        validate_instance(self, "CylinderPDGains")


@dataclass(frozen=True)
class SineReference:
    """x_ref(t) = amplitude sin(2 pi frequency t), m."""

    amplitude: float = param(0.02, lo=0.0, hi=1.0, unit="m")
    frequency: float = param(1.0, lo=0.0, hi=1e3, unit="Hz")

    def __post_init__(self) -> None:
        validate_instance(self, "SineReference")

    def evaluate(self, t: float) -> tuple[float, float]:
        """(x_ref, dx_ref/dt) at t, m and m/s."""
        w = 2.0 * math.pi * self.frequency
        return self.amplitude * math.sin(w * t), self.amplitude * w * math.cos(w * t)


class CylinderPD:
    """u = Kp (x_ref - x_p) + Kd (dx_ref - v) (V, shape (1,)); logs ``x_ref`` and ``e``."""

    name = CYLINDER_PD

    def __init__(
        self, reference: SineReference | None = None, gains: CylinderPDGains | None = None
    ) -> None:
        self.reference = reference if reference is not None else SineReference()
        self.gains = gains if gains is not None else CylinderPDGains()
        self.x_ref = 0.0
        self.e = 0.0

    def initialise(self, measurement: object, dt: float | None = None) -> None:
        """Reset the logged signals (the law has no internal state)."""
        self.x_ref, _ = self.reference.evaluate(float(measurement.t))  # type: ignore[attr-defined]
        self.e = self.x_ref - float(measurement.x_p)  # type: ignore[attr-defined]

    def step(self, measurement: object) -> np.ndarray:
        """One sample: the valve voltage (V), shape (1,)."""
        m = measurement
        x_ref, dx_ref = self.reference.evaluate(float(m.t))  # type: ignore[attr-defined]
        self.x_ref = x_ref
        self.e = x_ref - float(m.x_p)  # type: ignore[attr-defined]
        g = self.gains
        return np.array([g.kp * self.e + g.kd * (dx_ref - float(m.v))])  # type: ignore[attr-defined]

    def signals(self) -> dict[str, float]:
        """``x_ref`` and ``e`` = x_ref - x_p (m)."""
        return {"x_ref": self.x_ref, "e": self.e}
