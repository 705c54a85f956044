"""Run one scenario (:func:`simulate`) or a built setup (:func:`run`) with a registered
backend (:mod:`sim.backends`): the one entry point every command and batch task calls."""

from __future__ import annotations

import os
from collections.abc import Callable

from arc.base import Controller
from exodyn.hydraulics import HydraulicParams
from exodyn.interface import InterfaceParams
from sim.backends import default_backend, run_backend
from sim.loop.integrator import DEFAULT_INTEGRATOR, INTEGRATORS  # noqa: F401  (docstring)
from sim.model.scenario import Scenario
from sim.model.setup import Setup, as_scenario, build_setup, check_progress, check_run_size
from sim.results.result import SimulationResult

__all__ = ["run", "simulate"]


def simulate(
    scenario: Scenario | str | os.PathLike[str] = "set1",
    controller: str | Controller | None = None,
    interface: str | InterfaceParams = "paper",
    duration: float | None = None,
    backend: str | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
    progress: Callable[[int, int], None] | None = None,
    hydraulics: HydraulicParams | str | None = None,
    **setup_kwargs: object,
) -> SimulationResult:
    """Run one scenario with one controller and return the result.

    ``controller``: a controller-set name or an :class:`arc.Controller` object of the user's
    own (docs/extending.md); with ``backend="native"`` an object runs on the compiled plant,
    called once per control period. None: the family's default (``farc-c2-l1`` for the
    stance leg, ``cylinder-pd`` for ``cylinder_mass``, docs/design.md §11).

    ``scenario``: a :class:`Scenario`, a packaged name (``set1``..``set4``, ``tall_set1``,
    ``cylinder_mass``) or a TOML file path
    (str or :class:`os.PathLike`). ``duration``: s, in (0, 1e5], a whole number of control
    periods (default: the scenario's). ``backend``: ``"python"`` (the reference), ``"native"``
    (the compiled loop, same result), another registered name (:mod:`sim.backends`) or None
    for :func:`sim.backends.default_backend` (native when it is built). ``integrator``: one of
    :data:`INTEGRATORS` (native: rk45 or rk4). ``progress``: None or a callable ``progress(k, n)``.
    ``hydraulics``: the true plant's hydraulics, a preset (``"ideal"``, the default, or
    ``"realistic"``), a TOML file or a :class:`~exodyn.hydraulics.HydraulicParams`
    (docs/design.md §7; the controllers keep the ideal model). ``setup_kwargs`` go to
    :func:`build_setup` (``leg``, ``gains``). A run too large to finish or to fit in memory is
    refused before it starts (:func:`check_run_size`)."""
    check_progress(progress)
    sc = as_scenario(scenario)
    if backend is None:
        backend = default_backend()
    if duration is not None:
        sc = sc.with_duration(duration)
    check_run_size(sc, backend)
    setup = build_setup(
        sc,
        controller,
        interface,
        hydraulics=hydraulics,
        **setup_kwargs,  # type: ignore[arg-type]
    )
    return run(setup, backend=backend, integrator=integrator, progress=progress)


def run(
    setup: Setup,
    backend: str | None = None,
    integrator: str = DEFAULT_INTEGRATOR,
    progress: Callable[[int, int], None] | None = None,
) -> SimulationResult:
    """Run a built setup with the backend ``backend`` (a name registered in
    :mod:`sim.backends`, None for the default). The setup is not changed: running it again
    gives the same result."""
    name = default_backend() if backend is None else backend
    return run_backend(name, setup, progress=progress, integrator=integrator)
