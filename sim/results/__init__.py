"""Results of runs: the saved and loaded :class:`SimulationResult`, its metrics and its plots."""

from __future__ import annotations

from sim.results.metrics import AxisMetrics, Metrics, compute_metrics
from sim.results.result import SimulationResult

__all__ = ["AxisMetrics", "Metrics", "SimulationResult", "compute_metrics"]
