"""One run's setup: the true plant, the controllers' nominal model and gains built from a
scenario (:func:`build_setup`), and the run-size check that refuses a run too large to finish
or to fit in memory before it starts (:func:`check_run_size`)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from arc.base import Controller, check_controller, controller_name
from arc.controller_set import ControllerSet, parse_controller_name
from arc.gains import ControllerGains, default_gains, gain_workspace
from exodyn.config import as_plain_dict
from exodyn.errors import ParameterError
from exodyn.family import STANCE, PlantFamily
from exodyn.hydraulics import HydraulicParams, load_hydraulic_params
from exodyn.interface import InterfaceParams, load_interface_params
from exodyn.leg import StanceLeg, load_leg
from exodyn.plant import Plant
from sim.model.scenario import HYDRAULIC_OVERRIDES, MAX_DURATION, Scenario, load_scenario
from sim.model.sensors import SensorSuite, load_sensors

__all__ = [
    "LOG_BYTES_PER_SAMPLE",
    "MAX_PLANT_STEPS",
    "Setup",
    "as_scenario",
    "available_memory",
    "build_setup",
    "check_progress",
    "check_run_size",
    "run_size_message",
]

#: Most RK4 plant steps (control periods x substeps) one run may take: a scenario file's
#: longest duration (1e5 s) at the default sampling (t_s = 1 ms, 20 substeps). More is refused
#: before the run starts (hours of computing at best).
MAX_PLANT_STEPS: int = int(MAX_DURATION / 1e-3) * 20

#: Memory a run holds per logged sample, by backend, bytes: the 62 logged float64 values
#: (496 B) in the native loop's growing vectors (up to 3x while one grows), copied once to
#: NumPy, plus the 12 noise draws held twice (1680 B); the Python reference keeps one small
#: array per signal per sample until the end (about 3.7 kB measured, 4 kB taken).
LOG_BYTES_PER_SAMPLE: dict[str, int] = {"native": 8 * (62 * 3 + 12 * 2), "python": 4000}


def available_memory() -> int | None:
    """Memory available to a new run, bytes (Linux ``MemAvailable``), or None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def run_size_message(sc: Scenario, backend: str) -> str:
    """The size of a run of ``sc``: periods, RK4 steps, log memory (for error messages)."""
    n = int(round(sc.duration / sc.dt)) + 1
    per = LOG_BYTES_PER_SAMPLE.get(backend, LOG_BYTES_PER_SAMPLE["python"])
    return (
        f"duration {sc.duration:g} s at dt = {sc.dt:g} s is {n:.4g} logged samples, "
        f"{(n - 1) * sc.substeps:.4g} RK4 steps ({sc.substeps} substeps), and its log needs "
        f"about {_gb(n * per)} of memory ({per} B per sample, {backend} backend)"
    )


def check_run_size(sc: Scenario, backend: str) -> None:
    """Refuse, before it starts, a run whose plant step count exceeds :data:`MAX_PLANT_STEPS`
    or whose log would not fit in the available memory.

    Raises:
        ParameterError: Naming the estimate (periods, RK4 steps, memory) and the limit.
    """
    n = int(round(sc.duration / sc.dt)) + 1
    if (n - 1) * sc.substeps > MAX_PLANT_STEPS:
        raise ParameterError(
            f"run refused: {run_size_message(sc, backend)}; more than {MAX_PLANT_STEPS:.4g} "
            f"RK4 steps (a {MAX_DURATION:g} s run at dt = 1 ms, 20 substeps); shorten the "
            f"duration, raise dt or lower the substeps"
        )
    available = available_memory()
    need = n * LOG_BYTES_PER_SAMPLE.get(backend, LOG_BYTES_PER_SAMPLE["python"])
    if available is not None and need > available:
        raise ParameterError(
            f"run refused: {run_size_message(sc, backend)}, more than the {_gb(available)} "
            f"available; shorten the duration or raise dt"
        )


@dataclass(frozen=True)
class Setup:
    """Everything one run needs: the true plant(s), the controllers' nominal model, gains.

    Running a setup never changes it (nor its plant): the payload changes are a schedule that
    each run applies to its own current plant (:meth:`~exodyn.plant.Plant.with_leg`), so the
    same setup run twice, with either backend, gives the same result.

    ``controller`` is a controller-set name (``"farc-c2-l1"``, ...: a fresh
    :class:`~arc.ControllerSet` per run) or an :class:`arc.Controller` object of the user's
    own (run as given; its ``initialise`` starts each run)."""

    scenario: Scenario
    controller: str | Controller
    plant: Plant
    nominal_leg: StanceLeg
    nominal_hydraulics: HydraulicParams
    interface: InterfaceParams
    gains: ControllerGains
    payload_legs: tuple[tuple[float, StanceLeg], ...]
    pressure_margin: float = 1.0e6

    @property
    def family(self) -> PlantFamily:
        """The plant family of the run: the stance leg (:data:`exodyn.family.STANCE`)."""
        return STANCE

    @property
    def controller_name(self) -> str:
        """The controller's name in results: the set's name or the object's
        (:func:`arc.base.controller_name`)."""
        if isinstance(self.controller, str):
            return self.controller
        return controller_name(self.controller)

    def make_controller(self) -> Controller:
        """The controller of one run: a fresh controller set for a name, else the object."""
        if isinstance(self.controller, str):
            return self.controller_set()
        return self.controller

    def controller_set(self) -> ControllerSet:
        """A fresh controller set for this setup (nominal model, gains, sampling time)."""
        if not isinstance(self.controller, str):
            raise ParameterError(
                f"this setup runs the controller object {self.controller_name}; "
                f"controller_set() builds a named controller set only"
            )
        return ControllerSet(
            self.controller,
            self.nominal_leg,
            self.nominal_hydraulics,
            self.interface,
            self.gains,
            self.scenario.dt,
        )

    def parameters(self, plant_leg: StanceLeg | None = None) -> dict:
        """The parameters a result records; ``plant_leg`` is the plant leg the run ended with
        (after its payload changes; default the setup's own)."""
        p = self.plant
        leg = p.leg if plant_leg is None else plant_leg
        return {
            "plant": {
                "leg": as_plain_dict(leg.params),
                "urdf": str(leg.urdf_path),
                "hydraulics": as_plain_dict(p.hydraulics),
                "interface": as_plain_dict(p.interface),
            },
            "nominal": {
                "leg": as_plain_dict(self.nominal_leg.params),
                "hydraulics": as_plain_dict(self.nominal_hydraulics),
                "interface": as_plain_dict(self.interface),
            },
            "gains": self.gains.as_dict(),
            "dt": self.scenario.dt,
            "substeps": self.scenario.substeps,
        }


def build_setup(
    scenario: Scenario | str = "set1",
    controller: str | Controller | None = None,
    interface: str | InterfaceParams = "paper",
    leg: StanceLeg | str | Path | None = None,
    hydraulics: HydraulicParams | str | None = None,
    gains: ControllerGains | None = None,
    sensors: SensorSuite | str | None = None,
) -> Setup:
    """Build the plant and the nominal model for a scenario (scenario differences applied to the
    plant only).

    ``controller``: a controller-set name or an :class:`arc.Controller` object (checked here:
    :class:`ParameterError` naming a missing method); None for the family's default
    (``farc-c2-l1`` for the stance leg).

    A scenario of another plant family (``family = "..."``, docs/design.md §11) gives that
    family's setup (:class:`sim.model.families.FamilySetup`); ``leg``, ``gains`` and a
    non-default ``interface`` are the stance leg's and are refused for it, ``sensors`` too
    unless the family has sensors (the walking family: docs/walking.md "Sensors").
    ``leg``: a :class:`StanceLeg`, a URDF path or a packaged leg name (loaded with the packaged
    leg.toml), or None for the scenario's ``leg`` (the default leg if it names none).
    ``gains``: None for the rule of Eq. (34) over the scenario's own workspace
    (:func:`arc.gains.gain_workspace`; the paper's box, hence the packaged gains, for a
    scenario inside it), with the design inputs of the scenario's gains file (its ``gains``
    key) or the packaged one.
    ``hydraulics``: the true plant's hydraulic parameters, a :class:`HydraulicParams`, a preset
    name (``"ideal"``, the default, or ``"realistic"``) or a TOML file (see
    :func:`exodyn.load_hydraulic_params`). The controllers' nominal model keeps the same
    cylinders and valve with every effect of docs/design.md §7 off (Eq. 12-13); the scenario's
    ``[plant]`` hydraulic keys change the true plant only.
    ``sensors``: a :class:`~sim.model.sensors.SensorSuite`, a preset name (``ideal``, ``realistic``)
    or a sensor file; it replaces the scenario's ``[noise]`` and ``[sensors]`` (None: keep
    them)."""
    sc = as_scenario(scenario)
    if sc.family != STANCE.name:
        return _family_setup(sc, controller, interface, leg, hydraulics, gains, sensors)
    if controller is None:
        controller = "farc-c2-l1"
    if sensors is not None:
        sc = sc.with_sensors(load_sensors(sensors))
    if leg is None:
        leg = sc.leg
    nominal_leg = leg if isinstance(leg, StanceLeg) else load_leg(leg)
    if hydraulics is None or isinstance(hydraulics, str):
        true_h = load_hydraulic_params(hydraulics)
    else:
        true_h = hydraulics
    nominal_h = true_h.ideal()
    itf = load_interface_params(interface) if isinstance(interface, str) else interface
    plant_itf = itf.with_damping(sc.interface_damping)
    ov = sc.plant_overrides
    plant_leg = nominal_leg
    leg_changes = {k: ov[k] for k in ("added_payload_mass", "damping") if k in ov}
    if leg_changes:
        plant_leg = nominal_leg.with_params(**leg_changes)
    plant_h = true_h
    hyd_changes = {k: v for k, v in ov.items() if k in HYDRAULIC_OVERRIDES}
    if hyd_changes:
        from dataclasses import replace

        try:
            plant_h = replace(true_h, **hyd_changes)
        except ParameterError as exc:
            raise ParameterError(f"{sc.source}: [plant]: {exc}") from exc
    plant = Plant(plant_leg, plant_h, plant_itf, sc.human, sc.posture)
    payload_legs = tuple(
        (ch.time, plant_leg.with_params(added_payload_mass=ch.added_payload_mass))
        for ch in sc.payload_changes
    )
    g = (
        gains
        if gains is not None
        else default_gains(nominal_leg, itf, gain_workspace(sc), design_path=sc.gains)
    )
    if isinstance(controller, str):
        parse_controller_name(controller)
    else:
        check_controller(controller)
    return Setup(sc, controller, plant, nominal_leg, nominal_h, itf, g, payload_legs)


def _family_setup(
    sc: Scenario,
    controller: str | Controller | None,
    interface: object,
    leg: object,
    hydraulics: HydraulicParams | str | None,
    gains: object,
    sensors: object,
) -> Any:
    """The setup of a scenario of a family other than the stance leg."""
    from sim.model.families import family_builder

    builder = family_builder(sc.family)
    given = [name for name, value in (("leg", leg), ("gains", gains)) if value is not None]
    if sensors is not None and builder.sensors is None:
        given.append("sensors")
    if interface != "paper":
        given.append("interface")
    if given:
        raise ParameterError(
            f"{', '.join(given)}: stance-leg option(s), not used by the {sc.family} family of "
            f"scenario {sc.name}"
        )
    if sensors is not None:
        sc = sc.with_sensors(load_sensors(sensors))
    return builder.build(sc, controller, hydraulics)


def as_scenario(scenario: object) -> Scenario:
    """A :class:`Scenario`, loaded when given as a name or a file path."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, str | os.PathLike):
        return load_scenario(os.fspath(scenario))
    raise ParameterError(
        f"scenario must be a Scenario, a packaged scenario name or a file path, got "
        f"{type(scenario).__name__} {scenario!r}"
    )


def check_progress(progress: object) -> None:
    if progress is not None and not callable(progress):
        raise ParameterError(
            f"progress must be None or a callable progress(k, n), got "
            f"{type(progress).__name__} {progress!r}"
        )
