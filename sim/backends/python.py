"""The ``python`` backend: the reference step loop :func:`sim.loop.run_python` (always
available; the only one with ``integrator="radau"``)."""

from __future__ import annotations

from collections.abc import Callable

from sim.loop import run_python
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.model.setup import Setup
from sim.results.result import SimulationResult

__all__ = ["python_available", "run"]


def python_available() -> tuple[bool, str]:
    """The reference loop needs nothing beyond the package: always ``(True, "")``."""
    return True, ""


def run(
    setup: Setup,
    progress: Callable[[int, int], None] | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
) -> SimulationResult:
    """Run ``setup`` with the reference loop (``backend="python"``)."""
    return run_python(setup, integrator=integrator, progress=progress)
