"""Registry of the simulation backends, one adapter module each: ``python`` (the reference,
:mod:`sim.backends.python`) and ``native`` (the compiled step loop of ``exodyn._native``,
:mod:`sim.backends.native`).

A backend is a name, a runner ``run(setup, progress=None, integrator="rk45") ->
SimulationResult`` and an availability check ``available() -> (ok, reason)``; :func:`register`
adds one (the built-in two are registered on import). Every backend takes the same
:class:`~sim.loop.Setup`, does not change it, and returns the same
:class:`~sim.results.result.SimulationResult` (same signal names and shapes, scenario, parameters,
status and messages); only ``result.backend`` and the wall time differ.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from exodyn.errors import ParameterError
from sim.backends import native as _native_adapter
from sim.backends import python as _python_adapter
from sim.backends.native import (
    PROGRESS_CHUNK,
    failure_exception,
    load_native,
    native_available,
    native_config,
    noise_samples,
    run_native,
    run_native_plant,
)
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.model.setup import Setup
from sim.results.result import SimulationResult

__all__ = [
    "BACKENDS",
    "Backend",
    "PROGRESS_CHUNK",
    "available_backends",
    "backend_names",
    "default_backend",
    "failure_exception",
    "get_backend",
    "load_native",
    "native_available",
    "native_config",
    "noise_samples",
    "register",
    "unregister",
    "run_backend",
    "run_native",
    "run_native_plant",
]

Runner = Callable[..., SimulationResult]


@dataclass(frozen=True)
class Backend:
    """One registered backend: ``run(setup, progress=None, integrator="rk45")`` and
    ``available() -> (ok, reason)``; among the available ones the highest ``priority`` is the
    default."""

    name: str
    run: Runner
    available: Callable[[], tuple[bool, str]]
    priority: int = 0


_REGISTRY: dict[str, Backend] = {}


def register(
    name: str,
    run: Runner,
    available: Callable[[], tuple[bool, str]] | None = None,
    priority: int = 0,
) -> Backend:
    """Register (or replace) the backend ``name``; ``available`` defaults to always
    available."""
    if not isinstance(name, str) or not name:
        raise ParameterError(f"a backend name must be a non-empty string, got {name!r}")
    backend = Backend(name, run, available or (lambda: (True, "")), int(priority))
    _REGISTRY[name] = backend
    return backend


def unregister(name: str) -> None:
    """Remove the backend ``name`` (:class:`ParameterError` if it is not registered)."""
    get_backend(name)
    del _REGISTRY[name]


def backend_names() -> tuple[str, ...]:
    """Every registered backend name, available or not, in registration order."""
    return tuple(_REGISTRY)


def get_backend(name: str) -> Backend:
    """The registered backend ``name``; :class:`ParameterError` naming the known ones if none."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ParameterError(
            f"unknown backend {name!r}; available: {', '.join(_REGISTRY)}"
        ) from None


def available_backends() -> tuple[str, ...]:
    """The backends that can run here (``python`` always, ``native`` when it is built)."""
    return tuple(name for name, b in _REGISTRY.items() if b.available()[0])


def default_backend() -> str:
    """The available backend of highest priority: ``"native"`` when the extension is
    importable, else ``"python"``."""
    best = max(
        (b for b in _REGISTRY.values() if b.available()[0]), key=lambda b: b.priority, default=None
    )
    if best is None:  # pragma: no cover - python is always available
        raise ParameterError(f"no backend is available among {', '.join(_REGISTRY)}")
    return best.name


def run_backend(
    name: str,
    setup: Setup,
    progress: Callable[[int, int], None] | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
) -> SimulationResult:
    """Run ``setup`` with the registered backend ``name``."""
    return get_backend(name).run(setup, progress=progress, integrator=integrator)


register("python", _python_adapter.run, _python_adapter.python_available, priority=0)
register("native", _native_adapter.run_native, _native_adapter.native_available, priority=10)

#: The built-in backend names, available or not (:func:`backend_names` lists every registered
#: one).
BACKENDS: tuple[str, ...] = backend_names()
