"""sim: the step loop, the paper's scenarios, metrics, results, sweeps and gain optimisation,
command line and 3-D view."""

from __future__ import annotations

from sim.api import run, simulate
from sim.batch.sweep import SweepSpec, load_spec, load_sweep, run_sweep
from sim.loop import SIGNAL_NAMES, run_python
from sim.model.scenario import SCENARIO_NAMES, NoiseSpec, PayloadChange, Scenario, load_scenario
from sim.model.sensors import SENSOR_PRESETS, SensorSpec, SensorSuite, load_sensors
from sim.model.setup import Setup, build_setup
from sim.results.metrics import AxisMetrics, Metrics, compute_metrics
from sim.results.result import SimulationResult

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
