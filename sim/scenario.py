"""Scenarios: what the wearer does, what differs between the plant and the controllers' model.

A scenario is a TOML file (the paper's Sets 1-4 ship with the package as ``set1`` ... ``set4``):

.. code-block:: toml

    name = "mine"
    duration = 10.0                    # s
    leg = "tall_leg"                   # optional: a packaged leg (stance_leg, tall_leg) or a
                                       # URDF file, relative to this file (default: stance_leg)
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
    [sensors]                          # optional: sensors (docs/design.md §8, sim/sensors.py)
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

import math
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from exodyn.config import check_value, read_toml
from exodyn.errors import ModelError, ParameterError
from exodyn.hydraulics import CylinderMount, HydraulicParams
from exodyn.leg import LEG_NAMES, leg_urdf_path
from exodyn.trajectory import SampledTrajectory, SinusoidTrajectory, Trajectory

from .sensors import SensorSuite, parse_sensors_table

__all__ = [
    "Scenario",
    "NoiseSpec",
    "PayloadChange",
    "load_scenario",
    "MAX_DURATION",
    "SCENARIO_NAMES",
    "PACKAGED_SCENARIOS",
    "TimingWarning",
    "check_timing",
    "HYDRAULIC_OVERRIDES",
    "scenario_path",
]

_DIR = Path(__file__).parent / "scenarios"
#: [plant] keys that override a hydraulic parameter of the true plant only: every scalar field
#: of :class:`~exodyn.hydraulics.HydraulicParams` (the cylinder mounts excepted).
HYDRAULIC_OVERRIDES: tuple[str, ...] = tuple(
    f.name for f in fields(HydraulicParams) if f.type not in ("CylinderMount", CylinderMount)
)
SCENARIO_NAMES = ("set1", "set2", "set3", "set4")
#: Every packaged scenario: the paper's Sets 1-4 and ``tall_set1`` (Set 1's motion on the
#: packaged tall leg, ``urdf/tall_leg.urdf``).
PACKAGED_SCENARIOS = (*SCENARIO_NAMES, "tall_set1")
_TOP_KEYS = {
    "name",
    "description",
    "duration",
    "leg",
    "human",
    "posture",
    "interface",
    "plant",
    "payload_change",
    "noise",
    "sensors",
    "sampling",
}


@dataclass(frozen=True)
class NoiseSpec:
    """Gaussian sensor noise, standard deviations in SI units; ``seed`` makes it repeatable."""

    force: float = 0.0
    position: float = 0.0
    velocity: float = 0.0
    pressure: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        return any(v > 0 for v in (self.force, self.position, self.velocity, self.pressure))


@dataclass(frozen=True)
class PayloadChange:
    time: float
    added_payload_mass: float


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
    sensors: SensorSuite = field(default_factory=SensorSuite)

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
        value = _number(duration, "duration", lo=0.0, hi=MAX_DURATION, lo_open=True)
        check_timing(value, self.dt, self.payload_changes, "duration")
        from dataclasses import replace

        return replace(self, duration=value, definition={**self.definition, "duration": value})


#: Longest simulated duration, s (a scenario file's ``duration``, ``--duration``, ``simulate``).
MAX_DURATION: float = 1e5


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
    if s in PACKAGED_SCENARIOS:
        return _DIR / f"{s}.toml"
    p = Path(s)
    if p.is_file():
        return p
    raise ParameterError(
        f"unknown scenario '{s}': not a packaged scenario ({', '.join(PACKAGED_SCENARIOS)}) nor an existing file"
    )


def _number(
    v: Any, where: str, lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False
) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ParameterError(f"{where}: expected a finite number, got {v!r}")
    if v > hi or (v <= lo if lo_open else v < lo):
        left = "(" if lo_open else "["
        raise ParameterError(f"{where} = {v!r} is out of range; allowed {left}{lo:g}, {hi:g}]")
    return float(v)


def _vector(v: Any, n: int, where: str, **kw: Any) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        raise ParameterError(f"{where}: expected a list of {n} numbers, got {v!r}")
    return tuple(_number(x, f"{where}[{i}]", **kw) for i, x in enumerate(v))


def _table(data: dict[str, Any], key: str, src: str) -> dict[str, Any]:
    """The optional table ``[key]`` of a scenario file ({} when absent)."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ParameterError(f"{src}: [{key}] must be a table, got {value!r}")
    return value


def _trajectory(tab: Any, dim: int, where: str, base: Path) -> Trajectory:
    if not isinstance(tab, dict):
        raise ParameterError(f"{where}: must be a table, got {tab!r}")
    if "csv" in tab:
        extra = set(tab) - {"csv", "columns"}
        if extra:
            raise ParameterError(
                f"{where}: unknown key(s) {sorted(extra)} with csv; allowed: csv, columns"
            )
        cols = tab.get("columns")
        if (
            not isinstance(cols, list)
            or len(cols) != dim
            or not all(isinstance(c, str) for c in cols)
        ):
            raise ParameterError(
                f"{where}.columns: expected a list of {dim} column names, got {cols!r}"
            )
        path = Path(tab["csv"])
        if not path.is_absolute():
            path = base / path
        try:
            return SampledTrajectory.from_csv(path, cols)
        except ParameterError as exc:
            raise ParameterError(f"{where}: {exc}") from exc
    allowed = {"offset", "amplitude", "omega", "phase"}
    extra = set(tab) - allowed
    if extra:
        raise ParameterError(
            f"{where}: unknown key(s) {sorted(extra)}; allowed: {sorted(allowed)} or csv, columns"
        )
    if "offset" not in tab:
        raise ParameterError(f"{where}: missing key 'offset'")
    off = _vector(tab["offset"], dim, f"{where}.offset")
    amp = tab.get("amplitude", [])
    om = tab.get("omega", [])
    ph = tab.get("phase", [0.0] * len(om) if isinstance(om, list) else [])
    if not (isinstance(amp, list) and isinstance(om, list) and isinstance(ph, list)) or not (
        len(amp) == len(om) == len(ph)
    ):
        raise ParameterError(
            f"{where}: amplitude, omega and phase must be lists with one entry per term"
        )
    amp_t = tuple(_vector(a, dim, f"{where}.amplitude[{k}]") for k, a in enumerate(amp))
    om_t = tuple(_number(w, f"{where}.omega[{k}]", lo=0.0) for k, w in enumerate(om))
    ph_t = tuple(_number(p, f"{where}.phase[{k}]") for k, p in enumerate(ph))
    return SinusoidTrajectory(offset=off, amplitude=amp_t, omega=om_t, phase=ph_t)


def _leg(value: Any, where: str, base: Path) -> str | None:
    """The URDF path of the scenario's leg: a packaged name or a file relative to the scenario."""
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ParameterError(
            f"{where}: expected a packaged leg name ({', '.join(LEG_NAMES)}) or a URDF path, "
            f"got {value!r}"
        )
    if value in LEG_NAMES:
        return str(leg_urdf_path(value))
    path = Path(value)
    if not path.is_absolute():
        path = base / path
    try:
        return str(leg_urdf_path(path))
    except ModelError:
        raise ParameterError(
            f"{where} = {value!r}: not a packaged leg ({', '.join(LEG_NAMES)}) nor an existing "
            f"file (looked for {path})"
        ) from None


def load_scenario(name_or_file: str | Path) -> Scenario:
    """Load and validate a scenario; every error names the file and the key."""
    path = scenario_path(name_or_file)
    data = read_toml(path)
    src = str(path)
    extra = set(data) - _TOP_KEYS
    if extra:
        raise ParameterError(f"{src}: unknown key(s) {sorted(extra)}; allowed: {sorted(_TOP_KEYS)}")
    for key in ("human", "posture"):
        if key not in data:
            raise ParameterError(f"{src}: missing table [{key}]")
    name = str(data.get("name", path.stem))
    duration = _number(
        data.get("duration", 10.0), f"{src}: key 'duration'", lo=0.0, hi=MAX_DURATION, lo_open=True
    )
    leg = _leg(data.get("leg"), f"{src}: key 'leg'", path.parent)
    human = _trajectory(data["human"], 2, f"{src}: [human]", path.parent)
    posture = _trajectory(data["posture"], 1, f"{src}: [posture]", path.parent)
    itf = _table(data, "interface", src)
    if set(itf) - {"damping"}:
        raise ParameterError(
            f"{src}: [interface] unknown key(s) {sorted(set(itf) - {'damping'})}; allowed: damping"
        )
    damping = _vector(itf.get("damping", [0.0, 0.0]), 2, f"{src}: [interface].damping", lo=0.0)
    plant = dict(_table(data, "plant", src))
    allowed_plant = {"added_payload_mass", "damping", *HYDRAULIC_OVERRIDES}
    if set(plant) - allowed_plant:
        raise ParameterError(
            f"{src}: [plant] unknown key(s) {sorted(set(plant) - allowed_plant)}; allowed: {sorted(allowed_plant)}"
        )
    if "added_payload_mass" in plant:
        plant["added_payload_mass"] = _number(
            plant["added_payload_mass"], f"{src}: [plant].added_payload_mass", lo=0.0, hi=1e3
        )
    for key in HYDRAULIC_OVERRIDES:
        if key in plant:  # the ranges of [hydraulics]; consistency checked when applied
            plant[key] = check_value(HydraulicParams, key, plant[key], f"{src}: [plant].{key}")
    if "damping" in plant:
        plant["damping"] = _vector(plant["damping"], 3, f"{src}: [plant].damping", lo=0.0)
    changes = []
    raw_changes = data.get("payload_change", [])
    if not isinstance(raw_changes, list):
        raise ParameterError(f"{src}: payload_change must be an array of tables [[payload_change]]")
    for k, ch in enumerate(raw_changes):
        if not isinstance(ch, dict) or set(ch) != {"time", "added_payload_mass"}:
            raise ParameterError(
                f"{src}: [[payload_change]] #{k} needs exactly the keys time, added_payload_mass"
            )
        changes.append(
            PayloadChange(
                _number(ch["time"], f"{src}: payload_change[{k}].time", lo=0.0),
                _number(
                    ch["added_payload_mass"],
                    f"{src}: payload_change[{k}].added_payload_mass",
                    lo=0.0,
                    hi=1e3,
                ),
            )
        )
    nz = _table(data, "noise", src)
    allowed_noise = {"force", "position", "velocity", "pressure", "seed"}
    if set(nz) - allowed_noise:
        raise ParameterError(
            f"{src}: [noise] unknown key(s) {sorted(set(nz) - allowed_noise)}; allowed: {sorted(allowed_noise)}"
        )
    seed = nz.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"{src}: [noise].seed = {seed!r} must be an integer >= 0")
    noise = NoiseSpec(
        **{k: _number(nz[k], f"{src}: [noise].{k}", lo=0.0) for k in nz if k != "seed"}, seed=seed
    )
    sensors = parse_sensors_table(_table(data, "sensors", src), src)
    both = [
        q
        for q in ("force", "position", "velocity", "pressure")
        if q in nz and "noise" in _table(data, "sensors", src).get(q, {})
    ]
    if both:
        raise ParameterError(
            f"{src}: the noise of {', '.join(both)} is given twice, in [noise] and in "
            f"[sensors.{both[0]}].noise; give it once"
        )
    if "seed" in nz and "seed" in _table(data, "sensors", src) and nz["seed"] != sensors.seed:
        raise ParameterError(
            f"{src}: two noise seeds, [noise].seed = {nz['seed']} and [sensors].seed = "
            f"{sensors.seed}; give one"
        )
    if "seed" in nz and "seed" not in _table(data, "sensors", src):
        from dataclasses import replace as _replace

        sensors = _replace(sensors, seed=seed)
    smp = _table(data, "sampling", src)
    if set(smp) - {"dt", "substeps"}:
        raise ParameterError(
            f"{src}: [sampling] unknown key(s) {sorted(set(smp) - {'dt', 'substeps'})}; allowed: dt, substeps"
        )
    dt = _number(smp.get("dt", 1e-3), f"{src}: [sampling].dt", lo=0.0, hi=0.1, lo_open=True)
    sub = smp.get("substeps", 20)
    if isinstance(sub, bool) or not isinstance(sub, int) or not (1 <= sub <= 10000):
        raise ParameterError(
            f"{src}: [sampling].substeps = {sub!r} must be an integer in [1, 10000]"
        )
    payload_changes = tuple(sorted(changes, key=lambda c: c.time))
    check_timing(duration, dt, payload_changes, f"{src}: key 'duration'")
    return Scenario(
        name=name,
        description=str(data.get("description", "")),
        duration=duration,
        human=human,
        posture=posture,
        interface_damping=damping,
        plant_overrides=plant,
        payload_changes=payload_changes,
        noise=noise,
        dt=dt,
        substeps=sub,
        source=src,
        definition=data,
        leg=leg,
        sensors=sensors,
    )
