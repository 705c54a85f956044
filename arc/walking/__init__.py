"""arc.walking: the walking exoskeleton's controllers (docs/design.md §10.3)."""

from __future__ import annotations

from .phase import PhaseEstimator, PhaseEstimatorParams

__all__ = ["PhaseEstimator", "PhaseEstimatorParams"]
