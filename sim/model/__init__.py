"""What a run is made of: the scenario, the sensors, the logged signals and the setup built
from them."""

from __future__ import annotations

from sim.model.scenario import SCENARIO_NAMES, NoiseSpec, PayloadChange, Scenario, load_scenario
from sim.model.sensors import SENSOR_PRESETS, SensorSpec, SensorSuite, load_sensors
from sim.model.setup import Setup, build_setup, check_run_size

# the walking family's scenario builder registers itself (docs/design.md §10)
import sim.model.walking  # noqa: E402, F401  isort: skip

__all__ = [
    "NoiseSpec",
    "PayloadChange",
    "SCENARIO_NAMES",
    "SENSOR_PRESETS",
    "Scenario",
    "SensorSpec",
    "SensorSuite",
    "Setup",
    "build_setup",
    "check_run_size",
    "load_scenario",
    "load_sensors",
]
