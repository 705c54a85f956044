"""Scenarios: what the wearer does, what differs between the plant and the controllers' model.

A scenario is a TOML file (the paper's Sets 1-4 ship with the package as ``set1`` ... ``set4``):

.. code-block:: toml

    name = "mine"
    duration = 10.0                    # s
    leg = "tall_leg"                   # optional: a packaged leg (stance_leg, tall_leg) or a
                                       # URDF file, relative to this file (default: stance_leg)
    gains = "tall_leg"                 # optional: the gains file of its controllers, a packaged
                                       # name (default, tall_leg) or a file relative to this one
    [human]                            # x_h(t): sum of sinusoids ...
    offset = [-0.0499, 1.0869]         # m
    amplitude = [[0.01, 0.01]]         # one row per term, m
    omega = [1.5708]                   # rad/s
    phase = [-1.5708]                  # rad
    # ... or samples: csv = "human.csv", columns = ["x", "y"]  (plus a column "t")
    [posture]                          # x_ezd(t), rad; same two forms (one column)
    offset = [-1.759]
    [interface]                        # optional: the strap's damping B_hm (N s/m)
    damping = [0.07, 0.07]
    [plant]                            # optional: the true plant differs from the nominal model
    added_payload_mass = 2.72          # kg
    damping = [0.5, 1.0, 1.0]          # N m s/rad
    bulk_modulus = 7e8                 # Pa; any scalar of [hydraulics] (HydraulicParams), e.g.
    valve_bandwidth = 2639.0           # rad/s (docs/design.md §7), flow_gain, air_fraction, ...
    [[payload_change]]                 # optional: payload added (kg) in the plant from a time on
    time = 5.0
    added_payload_mass = 5.0
    [noise]                            # optional sensor noise (standard deviations), seeded
    force = 1e-5                       # N
    position = 1e-6                    # rad (encoders)
    velocity = 1e-4                    # rad/s
    pressure = 1e3                     # Pa
    seed = 0
    [sensors]                          # optional: sensors (docs/design.md §8, sim/model/sensors.py)
    seed = 0                           # noise seed (or [noise].seed, not both)
    [sensors.force]                    # force, torque, position, velocity, pressure
    noise = 0.03                       # standard deviation (or [noise].force, not both), N
    bias = 0.0                         # N
    resolution = 0.0625                # quantisation step, N (0 = none)
    delay = 1                          # control samples
    [sampling]
    dt = 1e-3                          # control period t_s, s
    substeps = 20                      # RK4 plant steps per control period
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from arc.gains import GAINS_PRESETS, gains_path
from exodyn.config import check_value, from_mapping, not_a_file, param, read_toml, validate_instance
from exodyn.errors import ParameterError
from exodyn.hydraulics import CylinderMount, HydraulicParams
from exodyn.leg import LEG_NAMES, leg_urdf_path
from exodyn.trajectory import SampledTrajectory, SinusoidTrajectory, Trajectory
from sim.model.sensors import SENSOR_QUANTITIES, SensorSuite, parse_sensors_table

__all__ = [
    "Scenario",
    "NoiseSpec",
    "PayloadChange",
    "ScenarioFile",
    "SamplingTable",
    "InterfaceTable",
    "PlantTable",
    "HumanSinusoid",
    "PostureSinusoid",
    "HumanSamples",
    "PostureSamples",
    "load_scenario",
    "MAX_DURATION",
    "SCENARIO_NAMES",
    "PACKAGED_SCENARIOS",
    "FAMILY_SCENARIOS",
    "TimingWarning",
    "check_timing",
    "check_duration",
    "HYDRAULIC_OVERRIDES",
    "scenario_path",
    "resolve_file_key",
]

_DIR = Path(__file__).parents[1] / "data" / "scenarios"
#: [plant] keys that override a hydraulic parameter of the true plant only: every scalar field
#: of :class:`~exodyn.hydraulics.HydraulicParams` (the cylinder mounts excepted).
HYDRAULIC_OVERRIDES: tuple[str, ...] = tuple(
    f.name for f in fields(HydraulicParams) if f.type not in ("CylinderMount", CylinderMount)
)
SCENARIO_NAMES = ("set1", "set2", "set3", "set4")
#: Every packaged scenario: the paper's Sets 1-4 and ``tall_set1`` (Set 1's motion on the
#: packaged tall leg, ``urdf/tall_leg.urdf``).
PACKAGED_SCENARIOS = (*SCENARIO_NAMES, "tall_set1")
#: Packaged scenarios of the other plant families (docs/design.md §11).
FAMILY_SCENARIOS = ("cylinder_mass", "walk", "walk_slow", "walk_loaded")
#: Longest simulated duration, s (a scenario file's ``duration``, ``--duration``, ``simulate``).
MAX_DURATION: float = 1e5
#: Largest payload added to the plant, kg ([plant] and [[payload_change]]).
MAX_PAYLOAD: float = 1e3


# ---------------------------------------------------------------------------------------------
# The tables of a scenario file, each validated by exodyn.config (kind, range, unknown keys)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NoiseSpec:
    """``[noise]``: Gaussian sensor noise, standard deviations in SI units; ``seed`` makes it
    repeatable (docs/design.md §8)."""

    force: float = param(0.0, lo=0.0, unit="N")
    position: float = param(0.0, lo=0.0, unit="rad")
    velocity: float = param(0.0, lo=0.0, unit="rad/s")
    pressure: float = param(0.0, lo=0.0, unit="Pa")
    seed: int = param(0, lo=0, kind="integer")

    def __post_init__(self) -> None:
        validate_instance(self, "NoiseSpec")

    @property
    def active(self) -> bool:
        return any(v > 0 for v in (self.force, self.position, self.velocity, self.pressure))


@dataclass(frozen=True)
class PayloadChange:
    """``[[payload_change]]``: from ``time`` (s) on, the plant carries ``added_payload_mass``
    (kg) on its back frame (instead of the scenario's [plant] payload)."""

    time: float = param(lo=0.0, unit="s")
    added_payload_mass: float = param(lo=0.0, hi=MAX_PAYLOAD, unit="kg")

    def __post_init__(self) -> None:
        validate_instance(self, "PayloadChange")


@dataclass(frozen=True)
class SamplingTable:
    """``[sampling]``: the control period t_s and the fixed-step plant substeps (design §6)."""

    dt: float = param(1e-3, lo=0.0, hi=0.1, lo_open=True, unit="s")
    substeps: int = param(20, lo=1, hi=10000, kind="integer", unit="RK4 steps per period")


@dataclass(frozen=True)
class InterfaceTable:
    """``[interface]``: the strap's damping B_hm along x and y (design §4)."""

    damping: tuple[float, float] = param((0.0, 0.0), lo=0.0, size=2, unit="N s/m")


@dataclass(frozen=True)
class PlantTable:
    """The keys of ``[plant]`` besides the hydraulic ones (:data:`HYDRAULIC_OVERRIDES`, with
    the ranges of :class:`~exodyn.hydraulics.HydraulicParams`): None = as the nominal model."""

    added_payload_mass: float | None = param(None, lo=0.0, hi=MAX_PAYLOAD, unit="kg")
    damping: tuple[float, float, float] | None = param(None, lo=0.0, size=3, unit="N m s/rad")


def _plant_table_class() -> type:
    """:class:`PlantTable` with one optional field per hydraulic override, each with the kind and
    range of its :class:`~exodyn.hydraulics.HydraulicParams` field."""
    hydraulic = {f.name: f for f in fields(HydraulicParams)}
    extra = [
        (name, float | None, field(default=None, metadata=hydraulic[name].metadata))
        for name in HYDRAULIC_OVERRIDES
    ]
    cls = dataclasses.make_dataclass("PlantOverrides", extra, bases=(PlantTable,), frozen=True)
    cls.__module__ = __name__
    return cls


_PlantOverrides = _plant_table_class()


@dataclass(frozen=True, kw_only=True)
class _Sinusoid:
    omega: tuple[float, ...] = param((), lo=0.0, many=True, unit="rad/s")
    phase: tuple[float, ...] | None = param(None, many=True, unit="rad")


@dataclass(frozen=True, kw_only=True)
class HumanSinusoid(_Sinusoid):
    """``[human]`` as a sum of sinusoids: x_h(t) = offset + sum_k amplitude_k sin(omega_k t +
    phase_k) (design §6), in m; ``phase`` defaults to zeros."""

    offset: tuple[float, float] = param(size=2, unit="m")
    amplitude: tuple[tuple[float, float], ...] = param((), size=2, many=True, unit="m")


@dataclass(frozen=True, kw_only=True)
class PostureSinusoid(_Sinusoid):
    """``[posture]`` as a sum of sinusoids: x_ezd(t), rad (design §6)."""

    offset: tuple[float] = param(size=1, unit="rad")
    amplitude: tuple[tuple[float], ...] = param((), size=1, many=True, unit="rad")


@dataclass(frozen=True)
class HumanSamples:
    """``[human]`` as samples: a CSV file (relative to the scenario) with a column ``t`` and
    the two named columns x, y (m)."""

    csv: str = param(kind="text", empty=False)
    columns: tuple[str, str] = param(kind="text", size=2)


@dataclass(frozen=True)
class PostureSamples:
    """``[posture]`` as samples: a CSV file with a column ``t`` and one named column (rad)."""

    csv: str = param(kind="text", empty=False)
    columns: tuple[str] = param(kind="text", size=1)


@dataclass(frozen=True, kw_only=True)
class ScenarioFile:
    """The top level of a scenario file (the module's docstring shows one): what each key
    holds. ``[human]``, ``[posture]``, ``[plant]`` and ``[sensors]`` are read further by
    :func:`load_scenario`."""

    name: str | None = param(None, kind="text")
    description: str = param("", kind="text")
    family: str = param("stance", kind="text", empty=False, doc="a plant family (exodyn.family)")
    duration: float = param(10.0, lo=0.0, hi=MAX_DURATION, lo_open=True, unit="s")
    leg: str | None = param(
        None,
        kind="text",
        empty=False,
        doc=f"a packaged leg, {', '.join(LEG_NAMES)}, or a URDF path",
    )
    gains: str | None = param(
        None,
        kind="text",
        empty=False,
        doc=f"packaged gains, {', '.join(GAINS_PRESETS)}, or a gains file path",
    )
    human: dict | None = param(None, kind="table")
    posture: dict | None = param(None, kind="table")
    reference: dict | None = param(None, kind="table")
    gait: dict | None = param(None, kind="table")
    walking: dict | None = param(None, kind="table")
    interface: InterfaceTable = param(InterfaceTable(), kind="table", of=InterfaceTable)
    plant: dict | None = param(None, kind="table")
    payload_change: tuple[PayloadChange, ...] = param((), kind="tables", of=PayloadChange)
    noise: dict | None = param(None, kind="table")
    sensors: dict | None = param(None, kind="table")
    sampling: SamplingTable = param(SamplingTable(), kind="table", of=SamplingTable)


def check_duration(value: Any, where: str = "duration") -> float:
    """A simulated duration checked as a scenario file's ``duration``: a number in
    (0, :data:`MAX_DURATION`] s."""
    return check_value(ScenarioFile, "duration", value, where)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario; ``definition`` is the raw TOML content (JSON-serialisable)."""

    name: str
    description: str
    duration: float
    human: Trajectory
    posture: Trajectory
    interface_damping: tuple[float, float]
    plant_overrides: dict[str, Any]
    payload_changes: tuple[PayloadChange, ...]
    noise: NoiseSpec
    dt: float
    substeps: int
    source: str
    definition: dict = field(default_factory=dict)
    #: The URDF of the leg the scenario is written for (key ``leg``), None for the default leg.
    leg: str | None = None
    #: The gains file of its controllers (key ``gains``, :func:`arc.gains.gains_path`), None for
    #: the packaged ``default``; ``build_setup(gains=...)`` and ``--gains`` replace it.
    gains: str | None = None
    sensors: SensorSuite = field(default_factory=SensorSuite)
    #: The plant family (key ``family``, docs/design.md §11) and its options (None: stance).
    family: str = "stance"
    family_options: Any = None

    @property
    def sensor_suite(self) -> SensorSuite:
        """The sensors of a run (docs/design.md §8): :attr:`sensors` with the noise of the
        ``[noise]`` table (:attr:`noise`) for the quantities it gives (> 0), and its seed when
        it gives a noise."""
        n = self.noise
        given = {
            q: getattr(n, q)
            for q in ("force", "position", "velocity", "pressure")
            if getattr(n, q) > 0.0
        }
        if not given:
            return self.sensors
        return self.sensors.with_noise(seed=n.seed, **given)

    def with_sensors(self, sensors: SensorSuite) -> Scenario:
        """The same scenario measured by ``sensors`` alone (its ``[noise]`` and ``[sensors]``
        replaced)."""
        from dataclasses import replace

        definition = {k: v for k, v in self.definition.items() if k not in ("noise", "sensors")}
        definition["sensors"] = sensors.as_dict()
        return replace(self, noise=NoiseSpec(), sensors=sensors, definition=definition)

    def with_duration(self, duration: float) -> Scenario:
        """This scenario run for ``duration`` s instead (checked as :func:`check_timing`)."""
        value = check_duration(duration)
        check_timing(value, self.dt, self.payload_changes, "duration")
        from dataclasses import replace

        return replace(self, duration=value, definition={**self.definition, "duration": value})


def check_timing(
    duration: float, dt: float, payload_changes: tuple[PayloadChange, ...], where: str
) -> None:
    """Check that a run of ``duration`` s is a whole number >= 1 of control periods ``dt``
    (the loop logs t_k = k dt, k = 0..N, N = duration / dt); warn (:class:`TimingWarning`)
    about a payload change at or after the end of the run, which never acts.

    Raises:
        ParameterError: ``dt`` > ``duration``, or ``duration`` not a multiple of ``dt``.
    """
    periods = duration / dt
    n = round(periods)
    if n < 1:
        raise ParameterError(
            f"{where} = {duration:g} s is shorter than one control period dt = {dt:g} s; "
            f"give at least {dt:g} s"
        )
    if abs(periods - n) > 1e-9 * n:
        low, high = math.floor(periods) * dt, math.ceil(periods) * dt
        raise ParameterError(
            f"{where} = {duration!r} s is not a whole number of control periods dt = {dt:g} s "
            f"({periods:.6g} periods); use {low:.12g} s or {high:.12g} s"
        )
    for change in payload_changes:
        if change.time >= duration:
            warnings.warn(
                f"the payload change at t = {change.time:g} s is at or after the end of the "
                f"run ({where} = {duration:g} s): it is never applied",
                TimingWarning,
                stacklevel=3,
            )


class TimingWarning(UserWarning):
    """A scenario setting that has no effect on the run (e.g. a payload change after its end)."""


def scenario_path(name_or_file: str | Path) -> Path:
    """Resolve a packaged scenario name (:data:`PACKAGED_SCENARIOS`) or a file path."""
    s = str(name_or_file)
    if s in PACKAGED_SCENARIOS or s in FAMILY_SCENARIOS:
        return _DIR / f"{s}.toml"
    p = Path(s)
    if p.is_file():
        return p
    raise ParameterError(
        not_a_file(p, "a scenario TOML file")
        or f"unknown scenario '{s}': not a packaged scenario ({', '.join(PACKAGED_SCENARIOS)}) nor an existing file"
        f" (packaged scenarios of other plant families: {', '.join(FAMILY_SCENARIOS)})"
    )


def _trajectory(tab: dict[str, Any], dim: int, src: str, key: str, base: Path) -> Trajectory:
    """``[human]`` (dim 2) or ``[posture]`` (dim 1): samples from a CSV file or sinusoids."""
    if "csv" in tab:
        samples = from_mapping(HumanSamples if dim == 2 else PostureSamples, tab, src, key)
        path = resolve_file_key(samples.csv, f"{src}: key '{key}.csv'", base)
        try:
            return SampledTrajectory.from_csv(Path(path), list(samples.columns))
        except ParameterError as exc:
            raise ParameterError(f"{src}: [{key}]: {exc}") from exc
    sine = from_mapping(HumanSinusoid if dim == 2 else PostureSinusoid, tab, src, key)
    phase = sine.phase if sine.phase is not None else (0.0,) * len(sine.omega)
    if not len(sine.amplitude) == len(sine.omega) == len(phase):
        raise ParameterError(
            f"{src}: [{key}]: amplitude, omega and phase must be lists with one entry per term "
            f"(got {len(sine.amplitude)}, {len(sine.omega)} and {len(phase)})"
        )
    return SinusoidTrajectory(
        offset=sine.offset, amplitude=sine.amplitude, omega=sine.omega, phase=phase
    )


#: The keys of a scenario that name a packaged file or a file of one's own: the packaged names
#: of each and the function turning such a name into its file.
_FILE_KEYS: dict[str, tuple[Any, Any, str]] = {
    "leg": (LEG_NAMES, leg_urdf_path, "a packaged leg"),
    "gains": (GAINS_PRESETS, gains_path, "packaged gains"),
}


def resolve_file_key(
    value: str | None, where: str, base: str | Path, key: str = "csv"
) -> str | None:
    """The file a scenario key names (``leg``, ``gains``, a ``csv``): a packaged name of that
    key first (for ``leg`` and ``gains``), else a file relative to ``base`` (the scenario's
    folder); the one resolver of a scenario's file keys. Raises :class:`ParameterError` naming
    ``where`` when it is neither."""
    if value is None:
        return None
    names, resolve, what = _FILE_KEYS.get(key, ((), None, "a file"))
    if value in names:
        return str(resolve(value))
    base = Path(base)
    path = Path(value)
    if not path.is_absolute():
        path = base / path
    if not path.is_file():
        problem = not_a_file(path, "a file")
        if not problem and not names:
            problem = f"no such file (looked for {path})"
        raise ParameterError(
            f"{where} = {value!r}: {problem}"
            if problem
            else f"{where} = {value!r}: not {what} ({', '.join(names)}) nor an existing file "
            f"(looked for {path})"
        )
    return str(path)


def load_scenario(
    scenario: str | Path | Mapping[str, Any],
    source: str | None = None,
    base_dir: str | Path | None = None,
) -> Scenario:
    """Load and validate a scenario: a packaged name, a TOML file, or the content of one as a
    mapping (a sweep point's definition); every error names the file (or ``source``, the label
    of a mapping) and the key (and the allowed range); every table is checked by
    :mod:`exodyn.config` against its dataclass above.

    The files a scenario names (keys ``leg``, ``gains``, ``csv`` of ``[human]``/``[posture]``)
    are resolved by one rule (:func:`resolve_file_key`): a packaged name first, else a file
    relative to the scenario file's folder (for a mapping: ``base_dir``, default the current
    folder)."""
    if isinstance(scenario, Mapping):
        data = copy.deepcopy(dict(scenario))
        src = source or "<scenario>"
        base = Path(base_dir) if base_dir is not None else Path.cwd()
        stem = "scenario"
    else:
        path = scenario_path(scenario)
        data = read_toml(path)
        src = source or str(path)
        base = Path(base_dir) if base_dir is not None else path.parent
        stem = path.stem
    top = from_mapping(ScenarioFile, data, src)
    if top.family != "stance":
        return _family_scenario(top, data, src)
    for key in ("human", "posture"):
        if getattr(top, key) is None:
            raise ParameterError(f"{src}: missing key(s) {key}")
    for key in ("reference", "gait", "walking"):
        if getattr(top, key) is not None:
            raise ParameterError(
                f"{src}: [{key}] is not read by the stance leg (it is another family's table)"
            )
    leg = resolve_file_key(top.leg, f"{src}: key 'leg'", base, "leg")
    gains = resolve_file_key(top.gains, f"{src}: key 'gains'", base, "gains")
    human = _trajectory(top.human, 2, src, "human", base)
    posture = _trajectory(top.posture, 1, src, "posture", base)
    plant_table = from_mapping(_PlantOverrides, top.plant or {}, src, "plant")
    plant = {k: getattr(plant_table, k) for k in (top.plant or {})}
    raw_noise = top.noise or {}
    noise = from_mapping(NoiseSpec, raw_noise, src, "noise")
    raw_sensors = top.sensors or {}
    sensors = parse_sensors_table(raw_sensors, src, quantities=SENSOR_QUANTITIES)
    both = [
        q
        for q in ("force", "position", "velocity", "pressure")
        if q in raw_noise and "noise" in raw_sensors.get(q, {})
    ]
    if both:
        raise ParameterError(
            f"{src}: the noise of {', '.join(both)} is given twice, in [noise] and in "
            f"[sensors.{both[0]}].noise; give it once"
        )
    if "seed" in raw_noise and "seed" in raw_sensors and noise.seed != sensors.seed:
        raise ParameterError(
            f"{src}: two noise seeds, [noise].seed = {noise.seed} and [sensors].seed = "
            f"{sensors.seed}; give one"
        )
    if "seed" in raw_noise and "seed" not in raw_sensors:
        sensors = dataclasses.replace(sensors, seed=noise.seed)
    payload_changes = tuple(sorted(top.payload_change, key=lambda c: c.time))
    dt = top.sampling.dt
    check_timing(top.duration, dt, payload_changes, f"{src}: key 'duration'")
    return Scenario(
        name=top.name if top.name is not None else stem,
        description=top.description,
        duration=top.duration,
        human=human,
        posture=posture,
        interface_damping=top.interface.damping,
        plant_overrides=plant,
        payload_changes=payload_changes,
        noise=noise,
        dt=dt,
        substeps=top.sampling.substeps,
        source=src,
        definition=data,
        leg=leg,
        sensors=sensors,
        gains=gains,
    )


def _family_scenario(top: ScenarioFile, data: dict[str, Any], src: str) -> Scenario:
    """A scenario of another plant family than the stance leg (docs/design.md §11): its
    options parsed by the family (:mod:`sim.model.families`), no stance-leg tables."""
    from sim.model.families import family_builder

    builder = family_builder(top.family, f"{src}: key 'family'")
    options = builder.parse_options(top, data, src)
    check_timing(top.duration, top.sampling.dt, (), f"{src}: key 'duration'")
    # a family with sensors (docs/design.md §8) reads [sensors]; the others refuse it
    sensors = (
        SensorSuite() if builder.sensors is None else parse_sensors_table(top.sensors or {}, src)
    )
    return Scenario(
        name=top.name if top.name is not None else Path(src).stem,
        description=top.description,
        duration=top.duration,
        human=SinusoidTrajectory(offset=(0.0, 0.0)),  # no wearer in this family
        posture=SinusoidTrajectory(offset=(0.0,)),
        interface_damping=(0.0, 0.0),
        plant_overrides={},
        payload_changes=(),
        noise=NoiseSpec(),
        dt=top.sampling.dt,
        substeps=top.sampling.substeps,
        source=src,
        definition=data,
        sensors=sensors,
        family=top.family,
        family_options=options,
    )
