"""sim: the step loop, the paper's scenarios, metrics, results, sweeps and gain optimisation,
command line and 3-D view."""

from __future__ import annotations

from .loop import SIGNAL_NAMES, Setup, build_setup, run, run_python, simulate
from .metrics import AxisMetrics, Metrics, compute_metrics
from .result import SimulationResult
from .scenario import SCENARIO_NAMES, NoiseSpec, PayloadChange, Scenario, load_scenario
from .sensors import SENSOR_PRESETS, SensorSpec, SensorSuite, load_sensors
from .sweep import SweepSpec, load_spec, load_sweep, run_sweep

__all__ = [
    "AxisMetrics",
    "Metrics",
    "NoiseSpec",
    "PayloadChange",
    "SCENARIO_NAMES",
    "SENSOR_PRESETS",
    "SIGNAL_NAMES",
    "Scenario",
    "SensorSpec",
    "SensorSuite",
    "Setup",
    "SimulationResult",
    "build_setup",
    "compute_metrics",
    "load_scenario",
    "load_sensors",
    "run",
    "run_python",
    "simulate",
    "SweepSpec",
    "load_spec",
    "load_sweep",
    "run_sweep",
]
