"""The setups of the plant families other than the stance leg (docs/design.md §11,
docs/architecture.md): what a scenario file of the family holds, and how a run's plant and
controller are built from it.

A family's builder (:class:`FamilyBuilder`, registered by name with
:func:`register_family_builder`) parses its scenario options (:meth:`FamilyBuilder.parse_options`,
called by :func:`sim.model.scenario.load_scenario` for ``family = "..."``) and builds a
:class:`FamilySetup` (:func:`sim.model.setup.build_setup` calls it). The step loops run a
:class:`FamilySetup` through its plant's interface (``initial_state``, ``measure``,
``log_sample``, ``derivatives_unchecked``, ``rk4_step``, ``check_state``), naming no signal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from arc.base import Controller, check_controller, controller_name
from arc.cylinder_pd import CYLINDER_PD, CylinderPD, SineReference
from exodyn.config import as_plain_dict, from_mapping
from exodyn.cylinder_mass import CylinderMassPlant, load_cylinder_mass_params
from exodyn.errors import ParameterError
from exodyn.family import PlantFamily, get_family
from exodyn.hydraulics import HydraulicParams, load_hydraulic_params

__all__ = [
    "FamilyBuilder",
    "FamilySetup",
    "family_builder",
    "family_controllers",
    "register_family_builder",
]

#: Keys of a scenario file that only the stance leg reads.
STANCE_KEYS: tuple[str, ...] = (
    "leg",
    "gains",
    "human",
    "posture",
    "interface",
    "plant",
    "payload_change",
    "noise",
    "sensors",
)


@dataclass(frozen=True)
class FamilySetup:
    """Everything one run of a family other than the stance leg needs (as
    :class:`sim.model.setup.Setup` for the stance leg). Running it never changes it."""

    scenario: Any
    controller: str | Controller
    plant: Any
    nominal_hydraulics: HydraulicParams
    family: PlantFamily
    make_named: Callable[[str, Any, Any], Controller]
    pressure_margin: float = 1.0e6
    payload_legs: tuple = ()
    #: ``make_sensors(suite)``: the family's sensor chain (docs/design.md §8) for a run's
    #: measurement, None for a family measured exactly (:meth:`sensor_chain`).
    make_sensors: Callable[[Any], Any] | None = None

    def sensor_chain(self) -> Any | None:
        """A fresh sensor chain of the scenario's sensors for one run (``apply(m, w)`` and
        ``width``, standard normals drawn per sample), None when the family is measured
        exactly or every sensor is exact."""
        if self.make_sensors is None:
            return None
        chain = self.make_sensors(self.scenario.sensor_suite)
        return None if chain.is_exact else chain

    @property
    def controller_name(self) -> str:
        """The controller's name in results."""
        if isinstance(self.controller, str):
            return self.controller
        return controller_name(self.controller)

    def make_controller(self) -> Controller:
        """The controller of one run: a fresh one for a name, else the object."""
        if isinstance(self.controller, str):
            return self.make_named(self.controller, self.scenario.family_options, self)
        return self.controller

    def parameters(self, plant_leg: object = None) -> dict:
        """The parameters a result records."""
        return {
            "family": self.family.name,
            "plant": self.plant.parameters(),
            "nominal": {"hydraulics": as_plain_dict(self.nominal_hydraulics)},
            "dt": self.scenario.dt,
            "substeps": self.scenario.substeps,
        }


@dataclass(frozen=True)
class FamilyBuilder:
    """How a family's scenarios and setups are made.

    ``parse_options(top, data, source)``: the family's options from the scenario file's
    checked top level (:class:`sim.model.scenario.ScenarioFile`) and its raw content;
    ``make_plant(hydraulics, options)``: the plant; ``controllers``: the controller names it
    builds, the first the default; ``make_controller(name, options, setup)``: a fresh
    controller for the run of ``setup`` (:class:`FamilySetup`)."""

    family: str
    parse_options: Callable[[Any, dict, str], Any]
    make_plant: Callable[[HydraulicParams, Any], Any]
    controllers: tuple[str, ...]
    make_controller: Callable[[str, Any, FamilySetup], Controller]
    #: ``hydraulics_for(hydraulics, options)``: the family's hydraulics from a preset (e.g.
    #: its own valve size), the plant's and the controllers' nominal; None: the preset's.
    hydraulics_for: Callable[[HydraulicParams, Any], HydraulicParams] | None = None
    #: ``sensors(suite)``: the family's sensor chain (docs/design.md §8; e.g.
    #: :class:`sim.model.sensors.WalkingSensorChain`): the family reads a scenario's
    #: ``[sensors]`` and ``build_setup(sensors=...)``; None: it refuses them.
    sensors: Callable[[Any], Any] | None = None

    def build(
        self,
        sc: Any,
        controller: str | Controller | None,
        hydraulics: HydraulicParams | str | None,
    ) -> FamilySetup:
        """The setup of a run of ``sc`` with ``controller`` (None: the family's default)."""
        if hydraulics is None or isinstance(hydraulics, str):
            true_h = load_hydraulic_params(hydraulics)
        else:
            true_h = hydraulics
        if self.hydraulics_for is not None:
            true_h = self.hydraulics_for(true_h, sc.family_options)
        if controller is None:
            controller = self.controllers[0]
        if isinstance(controller, str):
            if controller not in self.controllers:
                raise ParameterError(
                    f"controller {controller!r} does not drive the {self.family} plant family; "
                    f"its controllers: {', '.join(self.controllers)} (or an arc.Controller "
                    f"object)"
                )
        else:
            check_controller(controller)
        return FamilySetup(
            scenario=sc,
            controller=controller,
            plant=self.make_plant(true_h, sc.family_options),
            nominal_hydraulics=true_h,
            family=get_family(self.family),
            make_named=self.make_controller,
            make_sensors=self.sensors,
        )


_BUILDERS: dict[str, FamilyBuilder] = {}


def register_family_builder(builder: FamilyBuilder) -> FamilyBuilder:
    """Register (or replace) the builder of ``builder.family``."""
    _BUILDERS[builder.family] = builder
    return builder


def family_controllers() -> dict[str, str]:
    """Every controller-set name a family builder registers, with its family
    (``{"walk-pd": "walking", ...}``)."""
    return {c: b.family for b in _BUILDERS.values() for c in b.controllers}


def family_builder(name: str, where: str = "family") -> FamilyBuilder:
    """The builder of the family ``name``; :class:`ParameterError` naming ``where``."""
    get_family_or_error(name, where)
    try:
        return _BUILDERS[name]
    except KeyError:
        raise ParameterError(
            f"{where} = {name!r}: the family has no scenario builder here; families with one: "
            f"{', '.join(_BUILDERS)}"
        ) from None


def get_family_or_error(name: str, where: str) -> PlantFamily:
    try:
        return get_family(name)
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None


def _refuse_stance_keys(data: dict, family: str, src: str) -> None:
    given = [k for k in STANCE_KEYS if k in data]
    if given:
        raise ParameterError(
            f"{src}: key(s) {', '.join(given)} are stance-leg keys, not read by the {family} "
            f"family; remove them"
        )


# --------------------------------------------------------------------------------------------
# cylinder_mass (docs/design.md §11)
# --------------------------------------------------------------------------------------------


def _cylinder_mass_options(top: Any, data: dict, src: str) -> SineReference:
    _refuse_stance_keys(data, "cylinder_mass", src)
    return from_mapping(SineReference, top.reference or {}, src, "reference")


def _cylinder_mass_plant(hydraulics: HydraulicParams, options: object) -> CylinderMassPlant:
    return CylinderMassPlant(load_cylinder_mass_params(), hydraulics)


def _cylinder_mass_controller(name: str, options: SineReference, setup: object) -> Controller:
    return CylinderPD(reference=options)  # the only name: CYLINDER_PD


register_family_builder(
    FamilyBuilder(
        family="cylinder_mass",
        parse_options=_cylinder_mass_options,
        make_plant=_cylinder_mass_plant,
        controllers=(CYLINDER_PD,),
        make_controller=_cylinder_mass_controller,
    )
)
