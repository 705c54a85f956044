"""The step loop: the Python reference (:func:`run_python`), the plant integrators and the
controller log; the setup it runs (:mod:`sim.model.setup`) and its signals
(:mod:`sim.model.signals`) are re-exported for the loop's callers."""

from __future__ import annotations

from sim.loop.controller_log import ControllerLog
from sim.loop.integrator import DEFAULT_INTEGRATOR, DEFAULT_TOLERANCES, INTEGRATORS, Rk45
from sim.loop.reference import (
    controller_signals,
    make_result,
    measure,
    run_loop,
    run_python,
    sensor_rng,
)
from sim.model.setup import (
    LOG_BYTES_PER_SAMPLE,
    MAX_PLANT_STEPS,
    Setup,
    available_memory,
    build_setup,
    check_run_size,
    run_size_message,
)
from sim.model.signals import (
    CONTROLLER_SIGNALS,
    OPTIONAL_SIGNALS,
    PLANT_SIGNALS,
    SIGNAL_NAMES,
    signal_names,
)

__all__ = [
    "CONTROLLER_SIGNALS",
    "ControllerLog",
    "DEFAULT_INTEGRATOR",
    "DEFAULT_TOLERANCES",
    "INTEGRATORS",
    "LOG_BYTES_PER_SAMPLE",
    "MAX_PLANT_STEPS",
    "OPTIONAL_SIGNALS",
    "PLANT_SIGNALS",
    "Rk45",
    "SIGNAL_NAMES",
    "Setup",
    "available_memory",
    "build_setup",
    "check_run_size",
    "controller_signals",
    "make_result",
    "measure",
    "run_loop",
    "run_python",
    "run_size_message",
    "sensor_rng",
    "signal_names",
]
