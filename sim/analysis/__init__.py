"""Closed forms and checks that predict or explain runs without running them: the high level's
closed forms and the crossover frequency (:mod:`sim.analysis.closed_forms`), the linear L1 loop
(:mod:`sim.analysis.l1_loop`) and the gain rule's hydraulic assumptions
(:mod:`sim.analysis.rule_hydraulics`)."""

from __future__ import annotations

from sim.analysis.closed_forms import (
    AXES,
    closed_form_crossover,
    closed_form_force,
    closed_form_prediction,
    closed_form_statistics,
    grid_crossovers,
    high_level_gains,
    steady_amplitude,
)
from sim.analysis.l1_loop import L1Loop, LoopMargins

__all__ = [
    "AXES",
    "L1Loop",
    "LoopMargins",
    "closed_form_crossover",
    "closed_form_force",
    "closed_form_prediction",
    "closed_form_statistics",
    "grid_crossovers",
    "high_level_gains",
    "steady_amplitude",
]
