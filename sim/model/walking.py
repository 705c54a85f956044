"""Scenarios and setups of the ``walking`` plant family (docs/design.md §10, §11).

A walking scenario file (``family = "walking"``) holds ``[gait]`` (the wearer's gait,
:func:`exodyn.gait.load_gait`: its keys and ranges), ``[walking]`` (the straps' presets, the
drift correction, mu, the gains of ``walk-pd``), ``[plant]`` (hydraulic overrides, as the
stance leg's, and ``payload_mass``), ``[[payload_change]]`` (from ``time`` on the back carries
``added_payload_mass`` more), ``[sensors]`` (the sensors of docs/design.md §8 on the walking
measurement, ``[sensors.foot_force]`` among them: :class:`sim.model.sensors.WalkingSensorChain`,
docs/walking.md "Sensors") and ``[sampling]``. The gait is checked before any run: a pose out
of reach, a knee straighter than 10 degrees or a duty factor of 0.5 or less is refused with
one line naming the value, the time and the pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from arc.base import Controller
from arc.walk_pd import WALK_PD, WalkPD, WalkPDGains
from arc.walking import WALKING_SETS, controller_gains, walking_set
from exodyn.config import from_mapping, not_a_file, param
from exodyn.errors import ExodynError, ParameterError
from exodyn.gait import NormativeGait, load_gait
from exodyn.hydraulics import HydraulicParams
from exodyn.interface import INTERFACE_PRESETS, InterfaceParams, load_interface_params
from exodyn.walking.model import WalkingModel
from exodyn.walking.plant import WalkingPlant
from sim.model.families import FamilyBuilder, register_family_builder
from sim.model.scenario import HYDRAULIC_OVERRIDES
from sim.model.sensors import WalkingSensorChain

__all__ = ["WalkingOptions", "WalkingTable"]

#: Keys of a scenario file only the stance leg reads (a walking scenario refuses them).
_STANCE_ONLY = ("leg", "gains", "human", "posture", "noise", "reference")
#: ``[gait] source``: the parametric gait or the normative data's swing (docs/gait.md).
GAIT_SOURCES = ("parametric", "normative")
#: [plant] keys of the walking family besides the hydraulic ones.
_PLANT_KEYS = ("payload_mass",)


@dataclass(frozen=True)
class WalkingTable:
    """``[walking]``: the straps' presets (exodyn/params/interface.toml), the constraints'
    drift correction rate (1/s) and the friction limit mu; ``[walking.gains]`` holds the
    gains of ``walk-pd`` (:class:`arc.walk_pd.WalkPDGains`) and ``[walking.hydraulics]`` the
    walking exoskeleton's hydraulic parameters (keys of
    :class:`exodyn.hydraulics.HydraulicParams`) on top of the preset, for the plant and the
    controllers alike (``[plant]`` changes the plant only)."""

    interface: str = param("cuff", kind="text", empty=False, doc=", ".join(INTERFACE_PRESETS))
    foot_interface: str = param("cuff", kind="text", empty=False, doc=", ".join(INTERFACE_PRESETS))
    baumgarte: float = param(50.0, lo=0.0, hi=1e4, unit="1/s")
    friction_limit: float = param(0.8, lo=0.0, hi=10.0, lo_open=True)
    urdf: str | None = param(
        None, kind="text", empty=False, doc="the model's URDF (default urdf/walking_exo.urdf)"
    )


@dataclass(frozen=True)
class WalkingOptions:
    """A walking scenario's options: its gait, straps, plant overrides, payload schedule,
    drift correction, mu and ``walk-pd`` gains."""

    gait: Any
    back_interface: InterfaceParams
    foot_interface: InterfaceParams
    hydraulic_overrides: dict
    payload_mass: float | None
    payload_changes: tuple
    baumgarte: float
    friction_limit: float
    gains: WalkPDGains
    hydraulics: dict = field(default_factory=dict)
    urdf: str | None = None
    source: str = "<scenario>"


def _options(top: Any, data: dict, src: str) -> WalkingOptions:
    given = [k for k in _STANCE_ONLY if k in data]
    if given:
        raise ParameterError(
            f"{src}: key(s) {', '.join(given)} are not read by the walking family; remove them"
        )
    walking = dict(top.walking or {})
    gains_table = walking.pop("gains", {})
    hydraulics_table = walking.pop("hydraulics", {})
    if not isinstance(hydraulics_table, dict):
        raise ParameterError(f"{src}: [walking.hydraulics] must be a table")
    bad = [k for k in hydraulics_table if k not in HYDRAULIC_OVERRIDES]
    if bad:
        raise ParameterError(
            f"{src}: [walking.hydraulics] key(s) {', '.join(bad)} unknown; allowed: "
            f"{', '.join(HYDRAULIC_OVERRIDES)}"
        )
    table = from_mapping(WalkingTable, walking, src, "walking")
    for key in ("interface", "foot_interface"):
        if getattr(table, key) not in INTERFACE_PRESETS:
            raise ParameterError(
                f"{src}: [walking] {key} = {getattr(table, key)!r}: not an interface preset "
                f"({', '.join(INTERFACE_PRESETS)})"
            )
    gait_table = dict(top.gait or {})
    source = gait_table.pop("source", "parametric")
    if source not in GAIT_SOURCES:
        raise ParameterError(
            f"{src}: [gait] source = {source!r}: expected one of {', '.join(GAIT_SOURCES)}"
        )
    try:
        gait = load_gait(overrides=gait_table, check=source == "parametric")
        if source == "normative":
            gait = NormativeGait(gait.params)
        gait.check(top.duration)
    except ParameterError as exc:
        raise ParameterError(f"{src}: [gait]: {exc}") from exc
    plant = dict(top.plant or {})
    payload = plant.pop("payload_mass", None)
    if payload is not None and not (isinstance(payload, int | float) and 0.0 <= payload <= 200.0):
        raise ParameterError(
            f"{src}: [plant] payload_mass = {payload!r}: expected a mass in [0, 200] kg"
        )
    unknown = [k for k in plant if k not in HYDRAULIC_OVERRIDES]
    if unknown:
        raise ParameterError(
            f"{src}: [plant] key(s) {', '.join(unknown)} unknown to the walking family; "
            f"allowed: {', '.join((*_PLANT_KEYS, *HYDRAULIC_OVERRIDES))}"
        )
    if not isinstance(gains_table, dict):
        raise ParameterError(f"{src}: [walking.gains] must be a table, got {gains_table!r}")
    gains = from_mapping(WalkPDGains, gains_table, src, "walking.gains")
    return WalkingOptions(
        gait=gait,
        back_interface=load_interface_params(table.interface),
        foot_interface=load_interface_params(table.foot_interface),
        hydraulic_overrides=plant,
        payload_mass=None if payload is None else float(payload),
        payload_changes=tuple(top.payload_change),
        baumgarte=table.baumgarte,
        friction_limit=table.friction_limit,
        gains=gains,
        hydraulics=dict(hydraulics_table),
        urdf=_urdf(table.urdf, src),
        source=src,
    )


def _urdf(value: str | None, src: str) -> str | None:
    """``[walking] urdf``: a path, relative to the scenario file's folder; checked now."""
    if value is None:
        return None
    base = Path(src).parent if Path(src).exists() else Path.cwd()
    path = Path(value) if Path(value).is_absolute() else base / value
    problem = not_a_file(path, "a URDF file")
    if problem or not path.is_file():
        raise ParameterError(f"{src}: [walking] urdf = {value!r}: {problem or 'no such file'}")
    try:
        WalkingModel(path)
    except ExodynError as exc:
        raise ParameterError(f"{src}: [walking] urdf: {exc}") from exc
    return str(path)


def _hydraulics(hydraulics: HydraulicParams, options: WalkingOptions) -> HydraulicParams:
    """The walking exoskeleton's hydraulics (``[walking.hydraulics]``: its valves and return
    line), the plant's and the controllers' nominal."""
    if not options.hydraulics:
        return hydraulics
    try:
        return replace(hydraulics, **options.hydraulics)
    except ParameterError as exc:
        raise ParameterError(f"[walking.hydraulics]: {exc}") from exc


def _plant(hydraulics: HydraulicParams, options: WalkingOptions) -> WalkingPlant:
    if options.hydraulic_overrides:
        try:
            hydraulics = replace(hydraulics, **options.hydraulic_overrides)
        except ParameterError as exc:
            raise ParameterError(f"[plant]: {exc}") from exc
    model = WalkingModel(options.urdf, payload_mass=options.payload_mass)
    plant = WalkingPlant(
        model,
        options.gait,
        hydraulics,
        options.back_interface,
        options.foot_interface,
        baumgarte=options.baumgarte,
        friction_limit=options.friction_limit,
    )
    plant.check_gait(f"{options.source}: [gait]")
    if not options.payload_changes:
        return plant
    pin_model = model.model
    base = pin_model.frames[pin_model.getFrameId("payload_mount")].inertia.mass
    changes = tuple((c.time, base + c.added_payload_mass) for c in options.payload_changes)
    return plant.with_payload_schedule(changes)


def _controller(name: str, options: WalkingOptions, setup: Any) -> Controller:
    # the controller's own model (its Pinocchio data is not the plant's), nominal payload
    model = WalkingModel(options.urdf, payload_mass=options.payload_mass)
    if name in WALKING_SETS:
        kb, kf = strap_stiffness(options)
        gains = controller_gains(model, options.gait, kb, kf)
        return walking_set(name, model, setup.nominal_hydraulics, gains, kb, kf)
    return WalkPD(model, options.gait, setup.nominal_hydraulics, options.gains)


def strap_stiffness(options: WalkingOptions) -> tuple[float, float]:
    """(K_back, K_foot) (N/m): each strap's smallest stiffness, the rule's K_min and the
    walking sets' nominal stiffness."""
    return (
        float(min(options.back_interface.stiffness)),
        float(min(options.foot_interface.stiffness)),
    )


def walking_set_gains(options: WalkingOptions) -> Any:
    """The gains the walking sets of a scenario run with (:func:`arc.walking.controller_gains`
    on the scenario's nominal model, gait and straps)."""
    model = WalkingModel(options.urdf, payload_mass=options.payload_mass)
    return controller_gains(model, options.gait, *strap_stiffness(options))


register_family_builder(
    FamilyBuilder(
        family="walking",
        parse_options=_options,
        make_plant=_plant,
        controllers=(WALK_PD, *WALKING_SETS),
        make_controller=_controller,
        hydraulics_for=_hydraulics,
        sensors=WalkingSensorChain,
    )
)
