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

One :class:`SensorSpec` per quantity, all five in a :class:`SensorSuite` with the noise seed.
A scenario gives them as ``[sensors.<quantity>]`` tables with the keys ``noise``, ``bias``,
``resolution`` and ``delay`` (and ``[sensors] seed``); the older ``[noise]`` table means the
``noise`` keys (see :mod:`sim.model.scenario`).

Noise draws (the same in both backends, drawn in Python): one ``standard_normal(12)`` per sample
in the order [F (2), q (3), dq (3), P1 (2), P2 (2)], as before the torque had a noise; with
torque noise on, ``standard_normal(13)`` with tau_ez last. A run without torque noise thus
draws exactly the sequence it always did. The noise is drawn when any quantity has one.

Presets (:data:`SENSOR_PRESETS`, sim/data/params/sensors.toml): ``ideal`` (every quantity exact) and
``realistic`` (docs/design.md §8: an ATI-class 6-axis force/torque sensor, 17-bit encoders,
0.1 %-class pressure transducers). With the ``paper`` interface (K = 1 N/m, forces of 1e-4 N)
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
    "SensorChain",
    "SensorSpec",
    "SensorSuite",
    "load_sensors",
    "noise_width",
    "parse_sensors_table",
    "quantise",
]

_PARAMS_FILE = Path(__file__).parents[1] / "data" / "params" / "sensors.toml"

#: The measured quantities, in the order of the noise draw (torque last, see the module doc).
SENSOR_QUANTITIES: tuple[str, ...] = ("force", "position", "velocity", "pressure", "torque")
#: SI unit of each quantity (noise, bias and resolution share it; delay is in samples).
SENSOR_UNITS: dict[str, str] = {
    "force": "N",
    "torque": "N m",
    "position": "rad",
    "velocity": "rad/s",
    "pressure": "Pa",
}
#: Columns of one sample's noise draw: quantity -> (first, last + 1); torque only with its noise.
NOISE_LAYOUT: dict[str, tuple[int, int]] = {
    "force": (0, 2),
    "position": (2, 5),
    "velocity": (5, 8),
    "pressure": (8, 12),  # P1 (knee, hip) then P2 (knee, hip)
    "torque": (12, 13),
}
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
    seed: int = param(0, lo=0, kind="integer")

    def __post_init__(self) -> None:
        validate_instance(self, "SensorSuite")

    def spec(self, quantity: str) -> SensorSpec:
        """The :class:`SensorSpec` of ``quantity`` (one of :data:`SENSOR_QUANTITIES`)."""
        if quantity not in SENSOR_QUANTITIES:
            raise ParameterError(
                f"unknown sensor quantity {quantity!r}; allowed: {', '.join(SENSOR_QUANTITIES)}"
            )
        return getattr(self, quantity)

    @property
    def noise_active(self) -> bool:
        """Some quantity has noise: the run draws :func:`noise_width` normals per sample."""
        return any(self.spec(q).noise > 0.0 for q in SENSOR_QUANTITIES)

    @property
    def is_exact(self) -> bool:
        """Every quantity is measured exactly (ideal sensors)."""
        return all(self.spec(q).is_exact for q in SENSOR_QUANTITIES)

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
        """``{"seed": s, "<quantity>": {"noise", "bias", "resolution", "delay"}, ...}``."""
        out: dict[str, Any] = {"seed": self.seed}
        for q in SENSOR_QUANTITIES:
            s = self.spec(q)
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


def parse_sensors_table(data: Any, source: str, section: str = "sensors") -> SensorSuite:
    """A :class:`SensorSuite` from a ``[sensors]`` table: an optional ``seed`` and one sub-table
    per quantity with the keys ``noise``, ``bias``, ``resolution``, ``delay`` (all optional).

    Every error names ``source``, the key and the allowed range (:mod:`exodyn.config`)."""
    return from_mapping(SensorSuite, data, source, section)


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
