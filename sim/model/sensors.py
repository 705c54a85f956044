"""Sensors: bias, Gaussian noise, quantisation and delay of each measured quantity
(docs/design.md §8).

Each measured quantity passes, in this order (docs/design.md §8):

    y_k = Q_r(v_k + b + sigma w_k),   Q_r(x) = r round(x / r)  (r = 0: Q_r(x) = x)
    m_k = y_max(k - d, 0)

with v_k the true value at sample k, b the bias, sigma the standard deviation of the noise,
w_k a standard normal draw (seeded), r the resolution (round to the nearest multiple, ties to
even as ``numpy.rint`` and C's ``nearbyint``) and d the delay in control samples (the first
sample repeated at the start). Quantities, channels and units:

======== ===================== ========
quantity channels               unit
======== ===================== ========
force    F_hm,x, F_hm,y         N
torque   tau_ez                 N m
position q (3 joints)           rad
velocity dq (3 joints)          rad/s
pressure P1 (2), P2 (2)         Pa
======== ===================== ========

The walking family (docs/walking.md "Sensors") measures the same five quantities on its own
channels and a sixth, ``foot_force`` (the ground normal force under each foot, N, channels
left, right), through :class:`WalkingSensorChain`; the stance leg has no foot force sensor and
ignores ``foot_force``.

One :class:`SensorSpec` per quantity, all five in a :class:`SensorSuite` with the noise seed.
A scenario gives them as ``[sensors.<quantity>]`` tables with the keys ``noise``, ``bias``,
``resolution`` and ``delay`` (and ``[sensors] seed``); the older ``[noise]`` table means the
``noise`` keys (see :mod:`sim.model.scenario`).

Noise draws (the same in both backends, drawn in Python): one ``standard_normal(12)`` per sample
in the order [F (2), q (3), dq (3), P1 (2), P2 (2)], as before the torque had a noise; with
torque noise on, ``standard_normal(13)`` with tau_ez last. A run without torque noise thus
draws exactly the sequence it always did. The noise is drawn when any quantity has one.
``foot_force`` is not among the stance leg's quantities: its spec changes neither the stance
leg's draw (its width, its order) nor its measurement. A walking run draws
:data:`WALKING_NOISE_WIDTH` normals per sample in the order of :data:`WALKING_NOISE_LAYOUT`
when any of its six quantities has noise.

Presets (:data:`SENSOR_PRESETS`, sim/data/params/sensors.toml): ``ideal`` (every quantity exact) and
``realistic`` (docs/design.md §8: an ATI-class 6-axis force/torque sensor, 17-bit encoders,
0.1 %-class pressure transducers, a load cell under each foot of 2 kN full scale: 2 N noise,
0.5 N resolution, one sample of delay, docs/realistic_plant.md "Sensors"). With the ``paper`` interface (K = 1 N/m, forces of 1e-4 N)
the realistic force sensor's noise (0.03 N) and resolution (0.0625 N) swamp the signal: use the
``cuff`` interface with realistic sensors.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exodyn.config import from_mapping, not_a_file, param, read_toml, validate_instance
from exodyn.errors import ParameterError

__all__ = [
    "MAX_DELAY",
    "NOISE_LAYOUT",
    "SENSOR_PRESETS",
    "SENSOR_QUANTITIES",
    "SENSOR_UNITS",
    "WALKING_NOISE_LAYOUT",
    "WALKING_NOISE_WIDTH",
    "WALKING_QUANTITIES",
    "SensorChain",
    "SensorSpec",
    "SensorSuite",
    "WalkingSensorChain",
    "load_sensors",
    "noise_width",
    "parse_sensors_table",
    "quantise",
]

_PARAMS_FILE = Path(__file__).parents[1] / "data" / "params" / "sensors.toml"

#: The stance leg's measured quantities, in the order of its noise draw (torque last, see the
#: module doc).
SENSOR_QUANTITIES: tuple[str, ...] = ("force", "position", "velocity", "pressure", "torque")
#: The walking family's measured quantities: the stance leg's and the feet's ground normal force.
WALKING_QUANTITIES: tuple[str, ...] = (*SENSOR_QUANTITIES, "foot_force")
#: SI unit of each quantity (noise, bias and resolution share it; delay is in samples).
SENSOR_UNITS: dict[str, str] = {
    "force": "N",
    "torque": "N m",
    "position": "rad",
    "velocity": "rad/s",
    "pressure": "Pa",
    "foot_force": "N",
}
#: Columns of one sample's noise draw: quantity -> (first, last + 1); torque only with its noise.
NOISE_LAYOUT: dict[str, tuple[int, int]] = {
    "force": (0, 2),
    "position": (2, 5),
    "velocity": (5, 8),
    "pressure": (8, 12),  # P1 (knee, hip) then P2 (knee, hip)
    "torque": (12, 13),
}
#: Columns of one walking sample's noise draw (:class:`WalkingSensorChain`): quantity -> (first,
#: last + 1): F_back (x, y), the left then the right strap force F_f (x, y); the six joint
#: angles and their rates (left hip, knee, ankle, right hip, knee, ankle); P1 then P2 (left
#: knee, left hip, right knee, right hip); the wearer's torques (back, swing foot); the ground
#: normal forces (left, right).
WALKING_NOISE_LAYOUT: dict[str, tuple[int, int]] = {
    "force": (0, 6),
    "position": (6, 12),
    "velocity": (12, 18),
    "pressure": (18, 26),
    "torque": (26, 28),
    "foot_force": (28, 30),
}
#: Standard normals a walking run draws per sample when any of its quantities has noise.
WALKING_NOISE_WIDTH = 30
#: Longest allowed delay, control samples.
MAX_DELAY = 1000
#: Packaged presets (tables of sim/data/params/sensors.toml).
SENSOR_PRESETS: tuple[str, ...] = ("ideal", "realistic")


@dataclass(frozen=True)
class SensorSpec:
    """One measured quantity's sensor (docs/design.md §8), in the quantity's SI unit.

    Attributes:
        noise: sigma, standard deviation of the additive Gaussian noise (>= 0; 0 = none).
        bias: b, constant offset added to the true value.
        resolution: r, quantisation step (>= 0; 0 = none): round to the nearest multiple.
        delay: d, delay in control samples (integer in [0, MAX_DELAY]).
    """

    noise: float = param(0.0, lo=0.0, hi=1e9, doc="sigma")
    bias: float = param(0.0, lo=-1e9, hi=1e9, doc="b")
    resolution: float = param(0.0, lo=0.0, hi=1e9, doc="r")
    delay: int = param(0, lo=0, hi=MAX_DELAY, kind="integer", unit="control samples", doc="d")

    def __post_init__(self) -> None:
        validate_instance(self, "SensorSpec")

    @property
    def is_exact(self) -> bool:
        """No bias, noise, quantisation or delay: the measurement is the true value."""
        return self.noise == 0.0 and self.bias == 0.0 and self.resolution == 0.0 and self.delay == 0


@dataclass(frozen=True)
class SensorSuite:
    """The sensors of every measured quantity and the seed of their noise (docs/design.md §8)."""

    force: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    torque: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    position: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    velocity: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    pressure: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    #: The ground normal force under each foot (walking family only, N).
    foot_force: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    seed: int = param(0, lo=0, kind="integer")

    def __post_init__(self) -> None:
        validate_instance(self, "SensorSuite")

    def spec(self, quantity: str) -> SensorSpec:
        """The :class:`SensorSpec` of ``quantity`` (one of :data:`WALKING_QUANTITIES`)."""
        if quantity not in WALKING_QUANTITIES:
            raise ParameterError(
                f"unknown sensor quantity {quantity!r}; allowed: {', '.join(WALKING_QUANTITIES)}"
            )
        return getattr(self, quantity)

    def noisy_over(self, quantities: tuple[str, ...]) -> bool:
        """Some quantity of ``quantities`` has noise."""
        return any(self.spec(q).noise > 0.0 for q in quantities)

    def exact_over(self, quantities: tuple[str, ...]) -> bool:
        """Every quantity of ``quantities`` is measured exactly."""
        return all(self.spec(q).is_exact for q in quantities)

    @property
    def noise_active(self) -> bool:
        """Some stance-leg quantity (:data:`SENSOR_QUANTITIES`) has noise: the stance leg's run
        draws :func:`noise_width` normals per sample (``foot_force`` is not one of them)."""
        return self.noisy_over(SENSOR_QUANTITIES)

    @property
    def is_exact(self) -> bool:
        """Every stance-leg quantity (:data:`SENSOR_QUANTITIES`) is measured exactly (ideal
        sensors for the stance leg; the walking family also reads ``foot_force``:
        :meth:`exact_over` with :data:`WALKING_QUANTITIES`)."""
        return self.exact_over(SENSOR_QUANTITIES)

    def with_noise(self, seed: int | None = None, **noise: float) -> SensorSuite:
        """The same sensors with the noise of the given quantities (and the seed) replaced."""
        from dataclasses import replace

        changes: dict[str, Any] = {}
        for q, sigma in noise.items():
            changes[q] = replace(self.spec(q), noise=sigma)
        if seed is not None:
            changes["seed"] = seed
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """``{"seed": s, "<quantity>": {"noise", "bias", "resolution", "delay"}, ...}``: the
        stance leg's five quantities, and ``foot_force`` when it is not exact (so that a stance
        leg's record with exact foot sensors stays as it was)."""
        out: dict[str, Any] = {"seed": self.seed}
        for q in WALKING_QUANTITIES:
            s = self.spec(q)
            if q == "foot_force" and s.is_exact:
                continue
            out[q] = {
                "noise": s.noise,
                "bias": s.bias,
                "resolution": s.resolution,
                "delay": s.delay,
            }
        return out


def noise_width(suite: SensorSuite) -> int:
    """Standard normals drawn per sample: 0 without noise, 12 without torque noise, else 13."""
    if not suite.noise_active:
        return 0
    return 13 if suite.torque.noise > 0.0 else 12


def quantise(value: np.ndarray | float, resolution: float) -> np.ndarray | float:
    """Q_r(x) = r rint(x / r), the nearest multiple of r (ties to even); x itself for r = 0
    (docs/design.md §8)."""
    if resolution == 0.0:
        return value
    return resolution * np.rint(np.asarray(value, dtype=float) / resolution)


@dataclass(frozen=True)
class _StanceSensorsTable:
    """A stance-leg scenario's ``[sensors]`` table: :class:`SensorSuite` without ``foot_force``
    (the stance leg has no foot; its key list stays the five quantities and the seed)."""

    force: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    torque: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    position: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    velocity: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    pressure: SensorSpec = param(SensorSpec(), kind="table", of=SensorSpec)
    seed: int = param(0, lo=0, kind="integer")

    def __post_init__(self) -> None:
        validate_instance(self, "SensorSuite")


def parse_sensors_table(
    data: Any,
    source: str,
    section: str = "sensors",
    quantities: tuple[str, ...] = WALKING_QUANTITIES,
) -> SensorSuite:
    """A :class:`SensorSuite` from a ``[sensors]`` table: an optional ``seed`` and one sub-table
    per quantity with the keys ``noise``, ``bias``, ``resolution``, ``delay`` (all optional).
    ``quantities``: the quantities the run measures, :data:`WALKING_QUANTITIES` or the stance
    leg's :data:`SENSOR_QUANTITIES`; a stance-leg table's error messages list its five (a
    ``foot_force`` sub-table is still read and checked, as a record made from a suite that
    has one holds it, and the stance leg ignores it).

    Every error names ``source``, the key and the allowed range (:mod:`exodyn.config`)."""
    if "foot_force" in quantities or not isinstance(data, dict):
        return from_mapping(SensorSuite, data, source, section)
    rest = {k: v for k, v in data.items() if k != "foot_force"}
    table = from_mapping(_StanceSensorsTable, rest, source, section)
    foot = from_mapping(SensorSpec, data.get("foot_force", {}), source, f"{section}.foot_force")
    return SensorSuite(
        **{q: getattr(table, q) for q in SENSOR_QUANTITIES}, foot_force=foot, seed=table.seed
    )


def load_sensors(name_or_file: str | Path | SensorSuite | None = None) -> SensorSuite:
    """Load a sensor preset (``ideal``, ``realistic``) or a TOML file with a ``[sensors]`` table
    (the same tables as a scenario's ``[sensors.<quantity>]``). A :class:`SensorSuite` is
    returned as it is; None means ``ideal``. A preset name wins over a file of the same name
    (write ``./realistic`` for the file)."""
    if isinstance(name_or_file, SensorSuite):
        return name_or_file
    if name_or_file is None:
        name_or_file = "ideal"
    if isinstance(name_or_file, str) and name_or_file in SENSOR_PRESETS:
        data = read_toml(_PARAMS_FILE)
        return parse_sensors_table(data[name_or_file], str(_PARAMS_FILE), name_or_file)
    p = Path(name_or_file)
    if not p.is_file():
        raise ParameterError(
            (not_a_file(p) or f"sensor file not found: {p}")
            + f" (nor a sensor preset: {', '.join(SENSOR_PRESETS)})"
        )
    data = read_toml(p)
    extra = set(data) - {"sensors"}
    if extra or "sensors" not in data:
        raise ParameterError(
            f"{p}: a sensor file holds one table [sensors] (with [sensors.<quantity>] "
            f"sub-tables); found {sorted(data)}"
        )
    return parse_sensors_table(data["sensors"], str(p))


class SensorChain:
    """The sensors of one run: bias, noise, quantisation (per sample) and the delay lines.

    :meth:`apply` takes the true values of sample k (in order k = 0, 1, ...) and the sample's
    noise draw ``w`` (:func:`noise_width` entries, None without noise) and returns what the
    controller measures. A fresh chain per run (the delay lines hold the run's past samples).
    """

    def __init__(self, suite: SensorSuite) -> None:
        self.suite = suite
        self._specs = {q: suite.spec(q) for q in SENSOR_QUANTITIES}
        self._lines: dict[str, deque] = {
            q: deque(maxlen=s.delay + 1) for q, s in self._specs.items()
        }

    def _one(self, q: str, value: Any, w: np.ndarray | None) -> Any:
        s = self._specs[q]
        if s.is_exact:
            return value
        v = value + s.bias if s.bias != 0.0 else value
        if w is not None and s.noise > 0.0:
            lo, hi = NOISE_LAYOUT[q]
            v = v + s.noise * (w[lo] if q == "torque" else w[lo:hi])
        v = quantise(v, s.resolution)
        if q == "torque":
            v = float(v)
        if s.delay == 0:
            return v
        line = self._lines[q]
        line.append(v)
        return line[0]

    def apply(
        self,
        force: np.ndarray,
        torque: float,
        position: np.ndarray,
        velocity: np.ndarray,
        p1: np.ndarray,
        p2: np.ndarray,
        w: np.ndarray | None,
    ) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The measured (force, torque, position, velocity, P1, P2) of one sample."""
        pressure = np.concatenate([p1, p2]) if not self._specs["pressure"].is_exact else None
        F = self._one("force", force, w)
        tau = self._one("torque", torque, w)
        q = self._one("position", position, w)
        dq = self._one("velocity", velocity, w)
        if pressure is not None:
            p = self._one("pressure", pressure, w)
            p1, p2 = p[:2], p[2:]
        return F, tau, q, dq, p1, p2


def _sensed(spec: SensorSpec, value: np.ndarray, w: np.ndarray | None, line: deque) -> np.ndarray:
    """One quantity's measurement of docs/design.md §8: Q_r(v + b + sigma w), then ``line``'s
    delay of ``spec.delay`` samples (the value itself when the spec is exact)."""
    if spec.is_exact:
        return value
    v = value + spec.bias if spec.bias != 0.0 else value
    if w is not None and spec.noise > 0.0:
        v = v + spec.noise * w
    v = quantise(v, spec.resolution)
    if spec.delay == 0:
        return v
    line.append(v)
    return line[0]


class WalkingSensorChain:
    """The sensors of one walking run (docs/design.md §8, docs/walking.md "Sensors"): each of
    :data:`WALKING_QUANTITIES` on the walking measurement's channels
    (:class:`exodyn.walking.plant.WalkingMeasurement`), per sample k

        y_k = Q_r(v_k + b + sigma w_k),   m_k = y_max(k - d, 0)

    with w_k the quantity's columns of the sample's draw (:data:`WALKING_NOISE_LAYOUT`):

    ========== ============================================== ========
    quantity   channels                                       unit
    ========== ============================================== ========
    force      F_back (x, y), F_f left (x, y), F_f right      N
    position   the six joint angles q[3:9]                    rad
    velocity   their rates v[3:9]                             rad/s
    pressure   P1 (4), P2 (4)                                 Pa
    torque     tau_wearer (back, swing foot)                  N m
    foot_force ground normal force (left, right)              N
    ========== ============================================== ========

    The back's pose q[0:3] (x_b, y_b in m, theta_b in rad) and its rates v[0:3] pass exactly
    (docs/walking.md "Sensors" says why). :meth:`apply` takes sample k's exact measurement (in
    order k = 0, 1, ...) and its draw ``w`` (:attr:`width` standard normals, None without
    noise). A fresh chain per run: its delay lines hold the run's past samples."""

    def __init__(self, suite: SensorSuite) -> None:
        self.suite = suite
        self._specs = {q: suite.spec(q) for q in WALKING_QUANTITIES}
        self._lines: dict[str, deque] = {
            q: deque(maxlen=s.delay + 1) for q, s in self._specs.items()
        }

    @property
    def is_exact(self) -> bool:
        """Every walking quantity is measured exactly: :meth:`apply` returns its input."""
        return self.suite.exact_over(WALKING_QUANTITIES)

    @property
    def width(self) -> int:
        """Standard normals per sample: :data:`WALKING_NOISE_WIDTH` with noise, else 0."""
        return WALKING_NOISE_WIDTH if self.suite.noisy_over(WALKING_QUANTITIES) else 0

    def _one(self, q: str, value: np.ndarray, w: np.ndarray | None) -> np.ndarray:
        lo, hi = WALKING_NOISE_LAYOUT[q]
        return _sensed(self._specs[q], value, None if w is None else w[lo:hi], self._lines[q])

    def apply(self, m: Any, w: np.ndarray | None) -> Any:
        """The measured :class:`~exodyn.walking.plant.WalkingMeasurement` of one sample from
        the exact one ``m`` (the same tuple when every quantity is exact)."""
        if self.is_exact:
            return m
        forces = np.concatenate([m.force_back, m.force_foot["left"], m.force_foot["right"]])
        f = self._one("force", forces, w)
        joints = self._one("position", np.asarray(m.q[3:9]), w)
        rates = self._one("velocity", np.asarray(m.v[3:9]), w)
        p = self._one("pressure", np.concatenate([m.p1, m.p2]), w)
        return m._replace(
            q=np.concatenate([m.q[0:3], joints]),
            v=np.concatenate([m.v[0:3], rates]),
            p1=p[0:4],
            p2=p[4:8],
            force_back=f[0:2],
            force_foot={"left": f[2:4], "right": f[4:6]},
            tau_wearer=self._one("torque", np.asarray(m.tau_wearer, dtype=float), w),
            foot_force=self._one("foot_force", np.asarray(m.foot_force, dtype=float), w),
        )
