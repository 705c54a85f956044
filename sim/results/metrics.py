"""Performance indexes of a simulation run (paper Section 4.2, Tables 1-4).

Every function here is pure: it reads logged time series and returns numbers. The signals are
logged once per control period, first axis = sample index, at times ``t`` (s) that must be
strictly increasing but need not be uniform.

Per Cartesian axis the paper reports, for the interaction force :math:`F` (N):

.. math::

    [F]_M = \\max_k |F(t_k)|, \\qquad [F]_F = |F(T)|, \\qquad
    L_2[F] = \\sqrt{\\frac{1}{T} \\int_{t_0}^{t_0 + T} F^2 \\, dt},

with :math:`T = t_{N-1} - t_0` and the integral evaluated by the trapezoidal rule over the sample
times, and :math:`u_M = \\max_k |u(t_k)|` (V). The paper's tables have one row per Cartesian axis
but the valves drive joints: its x-axis row reports the knee valve ``u[:, 0]`` and its y-axis row
the hip valve ``u[:, 1]``. :class:`AxisMetrics` keeps that pairing, so that ``metrics.x.u_max`` is
the knee valve's peak and ``metrics.y.u_max`` the hip valve's.

The same three statistics are given for the Cartesian tracking error :math:`x_h - x_e` (m), which
does not depend on the interface stiffness, and, when logged, for the wearer's torque
:math:`\\tau_{ez}` (N m). For each valve, :class:`ValveMetrics` adds the peak of the commanded
voltage before saturation and the time spent saturated.

:class:`HydraulicMetrics` (docs/design.md §7) gives, per chamber, the time spent below the tank
pressure (``low_pressure_time``, s, held from one sample to the next as the saturation time),
and per cylinder the peak friction force :math:`\\max_k |F_f|` (N, when ``F_f`` is logged) and
the spool's peak lag behind the command :math:`\\max_k |u - x_v|` (V, when ``x_v`` is logged).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from exodyn.errors import NonFiniteError, ParameterError, ShapeError
from exodyn.hydraulics import SATURATION_FRACTION as _SATURATION_FRACTION

__all__ = [
    "REQUIRED_SIGNALS",
    "SATURATION_RTOL",
    "AxisMetrics",
    "SignalStatistics",
    "ValveMetrics",
    "HydraulicMetrics",
    "Metrics",
    "peak",
    "final_value",
    "l2_norm",
    "saturation_time",
    "low_pressure_time",
    "signal_statistics",
    "compute_metrics",
]

#: Signals every run must log for its metrics to be computed.
REQUIRED_SIGNALS: tuple[str, ...] = ("t", "F_hm", "u", "x_h", "x_e")

#: A valve counts as saturated when ``|u_cmd| > |u| + SATURATION_RTOL * max(1 V, |u|)``.
SATURATION_RTOL: float = 1e-9
#: A run is ``saturated`` when a valve sits at its limit longer than this fraction of it (design
#: §7); defined in :mod:`exodyn.hydraulics` (the walking metrics use it too).
SATURATION_FRACTION: float = _SATURATION_FRACTION


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------


def _time(t: object, name: str = "t") -> np.ndarray:
    """Return the sample times as a finite, strictly increasing float vector of >= 2 samples."""
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric vector of sample times in s") from exc
    if arr.ndim != 1:
        raise ShapeError(f"{name} must be a vector of shape (N,), got shape {arr.shape}")
    if arr.size < 2:
        raise ShapeError(
            f"{name} must hold at least 2 samples to define a duration, got {arr.size}"
        )
    _check_finite(arr, name)
    steps = np.diff(arr)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0))
        raise ParameterError(
            f"{name} must be strictly increasing, but {name}[{k + 1}] = {float(arr[k + 1])!r} s "
            f"follows {name}[{k}] = {float(arr[k])!r} s"
        )
    return arr


def _check_finite(arr: np.ndarray, name: str) -> None:
    """Raise :class:`NonFiniteError` naming the first non-finite sample of ``arr``."""
    bad = ~np.isfinite(arr)
    if np.any(bad):
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise NonFiniteError(
            f"{name} must be finite, but {name}[{', '.join(map(str, index))}] = {float(arr[index])!r} "
            f"({int(bad.sum())} non-finite value(s) in all)"
        )


def _series(values: object, n: int, name: str, columns: int | None = None) -> np.ndarray:
    """Return ``values`` as a finite float array of ``n`` samples (and ``columns`` columns)."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array with {n} samples") from exc
    if columns is None:
        ok = arr.ndim in (1, 2) and arr.shape[0] == n
        expected = f"({n},) or ({n}, k)"
    else:
        ok = arr.shape == (n, columns)
        expected = f"({n}, {columns})"
    if not ok:
        raise ShapeError(
            f"{name} must have shape {expected} to match the {n} samples of t, "
            f"got shape {arr.shape}"
        )
    _check_finite(arr, name)
    return arr


def _samples(values: object, name: str) -> np.ndarray:
    """Return ``values`` as a finite float array of shape (N,) or (N, k) with N >= 1."""
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array of shape (N,) or (N, k)") from exc
    if arr.ndim not in (1, 2) or arr.shape[0] < 1:
        raise ShapeError(f"{name} must have shape (N,) or (N, k) with N >= 1, got {arr.shape}")
    _check_finite(arr, name)
    return arr


# --------------------------------------------------------------------------------------------
# Elementary statistics
# --------------------------------------------------------------------------------------------


def peak(values: object) -> float | np.ndarray:
    """Largest magnitude over the samples, :math:`\\max_k |v(t_k)|`, per column.

    Args:
        values: Samples, shape (N,) or (N, k), any unit.

    Returns:
        A float for a vector, an array of shape (k,) for a matrix, in the unit of ``values``.
    """
    arr = _samples(values, "values")
    result = np.max(np.abs(arr), axis=0)
    return float(result) if arr.ndim == 1 else result


def final_value(values: object) -> float | np.ndarray:
    """Magnitude of the last sample, :math:`|v(T)|`, per column (the paper's :math:`[F]_F`).

    Args:
        values: Samples, shape (N,) or (N, k), any unit.

    Returns:
        A float for a vector, an array of shape (k,) for a matrix, in the unit of ``values``.
    """
    arr = _samples(values, "values")
    result = np.abs(arr[-1])
    return float(result) if arr.ndim == 1 else result


def l2_norm(t: object, values: object) -> float | np.ndarray:
    """Root-mean-square value over the run, the paper's :math:`L_2` norm, per column.

    .. math::

        L_2[v] = \\sqrt{\\frac{1}{T} \\int_{t_0}^{t_0+T} v^2 \\, dt}, \\qquad T = t_{N-1} - t_0,

    with the integral evaluated by the trapezoidal rule over the (possibly nonuniform) sample
    times.

    Args:
        t: Sample times, shape (N,), s, strictly increasing, N >= 2.
        values: Samples, shape (N,) or (N, k), any unit.

    Returns:
        A float for a vector, an array of shape (k,) for a matrix, in the unit of ``values``.
    """
    time = _time(t)
    arr = _series(values, time.size, "values")
    duration = time[-1] - time[0]
    result = np.sqrt(np.trapezoid(arr**2, time, axis=0) / duration)
    return float(result) if arr.ndim == 1 else result


def saturation_time(
    t: object,
    applied: object,
    commanded: object | None = None,
    limit: float | None = None,
) -> float | np.ndarray:
    """Time a valve spends saturated, per column, s.

    Sample ``k`` counts as saturated when

    - ``limit`` is given and ``commanded`` is logged: :math:`|u_{cmd}(t_k)| > u_{lim}`;
    - ``limit`` is given and ``commanded`` is not: :math:`|u(t_k)| \\ge u_{lim}` (within
      :data:`SATURATION_RTOL`);
    - no ``limit``: :math:`|u_{cmd}(t_k)| > |u(t_k)| + \\epsilon` with
      :math:`\\epsilon =` :data:`SATURATION_RTOL` :math:`\\max(1, |u(t_k)|)` V.

    The applied voltage is held from :math:`t_k` to :math:`t_{k+1}` (zero-order hold), so a
    saturated sample contributes :math:`t_{k+1} - t_k`; the last sample, held beyond the end of
    the run, contributes nothing.

    Args:
        t: Sample times, shape (N,), s, strictly increasing, N >= 2.
        applied: Applied valve voltage u, shape (N,) or (N, k), V.
        commanded: Commanded voltage before saturation u_cmd, same shape, V; optional if
            ``limit`` is given.
        limit: Saturation limit, V, > 0; optional if ``commanded`` is given.

    Returns:
        A float for vectors, an array of shape (k,) for matrices, s.
    """
    time = _time(t)
    u = _series(applied, time.size, "applied")
    if limit is not None and not (np.isfinite(limit) and limit > 0.0):
        raise ParameterError(f"limit must be a finite positive voltage in V, got {limit!r}")
    if commanded is None:
        if limit is None:
            raise ParameterError(
                "saturation_time needs the commanded voltage, a saturation limit, or both"
            )
        saturated = np.abs(u) >= limit * (1.0 - SATURATION_RTOL)
    else:
        u_cmd = _series(commanded, time.size, "commanded")
        if u_cmd.shape != u.shape:
            raise ShapeError(
                f"commanded must have the shape of applied {u.shape}, got shape {u_cmd.shape}"
            )
        if limit is not None:
            saturated = np.abs(u_cmd) > limit
        else:
            tolerance = SATURATION_RTOL * np.maximum(1.0, np.abs(u))
            saturated = np.abs(u_cmd) > np.abs(u) + tolerance
    held = np.diff(time) @ saturated[:-1]
    return held if u.ndim == 2 else float(held)


def low_pressure_time(t: object, pressure: object, tank_pressure: float) -> float | np.ndarray:
    """Time a chamber spends below the tank pressure, per column, s (docs/design.md §7).

    Sample ``k`` counts when :math:`P(t_k) < P_r`; as in :func:`saturation_time` it contributes
    :math:`t_{k+1} - t_k` and the last sample nothing.

    Args:
        t: Sample times, shape (N,), s, strictly increasing, N >= 2.
        pressure: Chamber pressures, shape (N,) or (N, k), Pa.
        tank_pressure: :math:`P_r`, Pa.
    """
    time = _time(t)
    p = _series(pressure, time.size, "pressure")
    if not np.isfinite(tank_pressure):
        raise ParameterError(f"tank_pressure must be finite in Pa, got {tank_pressure!r}")
    below = p < tank_pressure
    held = np.diff(time) @ below[:-1]
    return held if p.ndim == 2 else float(held)


# --------------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SignalStatistics:
    """Peak, final magnitude and L2 norm of one scalar signal, in the signal's unit.

    Attributes:
        max: :math:`\\max_k |v(t_k)|`.
        final: :math:`|v(T)|`, the last sample.
        l2: :math:`\\sqrt{(1/T)\\int v^2 dt}` (trapezoidal rule).
    """

    max: float
    final: float
    l2: float

    def as_dict(self) -> dict[str, float]:
        """Return ``{"max": ..., "final": ..., "l2": ...}``."""
        return asdict(self)


@dataclass(frozen=True)
class AxisMetrics:
    """One row of the paper's Tables 1-4: interaction force on one Cartesian axis.

    Attributes:
        max: :math:`[F_{hm}]_M = \\max_k |F(t_k)|`, N.
        final: :math:`[F_{hm}]_F = |F(T)|`, N.
        l2: :math:`L_2[F_{hm}]`, N.
        u_max: :math:`u_M`, V: peak applied voltage of the valve the paper pairs with this axis
            (x: knee valve ``u[:, 0]``; y: hip valve ``u[:, 1]``).
    """

    max: float
    final: float
    l2: float
    u_max: float

    def as_dict(self) -> dict[str, float]:
        """Return ``{"max": ..., "final": ..., "l2": ..., "u_max": ...}`` (a public contract)."""
        return asdict(self)


@dataclass(frozen=True)
class ValveMetrics:
    """Voltage statistics of one servo valve.

    Attributes:
        applied_max: Peak applied voltage :math:`\\max_k |u(t_k)|`, V.
        command_max: Peak commanded voltage before saturation :math:`\\max_k |u_{cmd}(t_k)|`, V;
            None when ``u_cmd`` was not logged.
        saturation_time: Time spent saturated (see :func:`saturation_time`), s; None when
            neither ``u_cmd`` nor a limit is available.
    """

    applied_max: float
    command_max: float | None
    saturation_time: float | None

    def as_dict(self) -> dict[str, float | None]:
        """Return ``{"applied_max": ..., "command_max": ..., "saturation_time": ...}``."""
        return asdict(self)


@dataclass(frozen=True)
class HydraulicMetrics:
    """Chamber pressures, friction and spool lag of the two cylinders (docs/design.md §7).

    Attributes:
        tank_pressure: :math:`P_r`, Pa.
        low_pressure_time: Time below :math:`P_r` per chamber, s, keys ``P1_knee``,
            ``P1_hip``, ``P2_knee``, ``P2_hip`` (cap side P1, rod side P2).
        friction_force_max: :math:`\\max_k |F_f|` per cylinder (``knee``, ``hip``), N; None
            when ``F_f`` was not logged (no friction).
        spool_lag_max: :math:`\\max_k |u - x_v|` per cylinder, V; None when ``x_v`` was not
            logged (no spool dynamics).
    """

    tank_pressure: float
    low_pressure_time: dict[str, float]
    friction_force_max: dict[str, float] | None
    spool_lag_max: dict[str, float] | None

    def as_dict(self) -> dict[str, Any]:
        """Return the fields as a plain dict."""
        return asdict(self)


@dataclass(frozen=True)
class Metrics:
    """All performance indexes of one run.

    Attributes:
        x: Interaction force on the x axis, with the knee valve's peak voltage (Tables 1-4).
        y: Interaction force on the y axis, with the hip valve's peak voltage.
        tracking_x: Tracking error :math:`x_{h,x} - x_{e,x}`, m.
        tracking_y: Tracking error :math:`x_{h,y} - x_{e,y}`, m.
        knee_valve: Voltage statistics of the knee valve (``u[:, 0]``).
        hip_valve: Voltage statistics of the hip valve (``u[:, 1]``).
        wearer_torque: Statistics of :math:`\\tau_{ez}`, N m; None when not logged.
        duration: :math:`T = t_{N-1} - t_0`, s.
        samples: Number of samples N.
        hydraulics: :class:`HydraulicMetrics`; None without ``P1``, ``P2`` or a tank pressure.
    """

    x: AxisMetrics
    y: AxisMetrics
    tracking_x: SignalStatistics
    tracking_y: SignalStatistics
    knee_valve: ValveMetrics
    hip_valve: ValveMetrics
    wearer_torque: SignalStatistics | None
    duration: float
    samples: int
    hydraulics: HydraulicMetrics | None = None

    @property
    def saturation_time(self) -> tuple[float | None, float | None]:
        """Time each valve spent saturated, (knee, hip), s."""
        return (self.knee_valve.saturation_time, self.hip_valve.saturation_time)

    @property
    def command_max(self) -> tuple[float | None, float | None]:
        """Peak commanded voltage before saturation, (knee, hip), V."""
        return (self.knee_valve.command_max, self.hip_valve.command_max)

    def as_dict(self) -> dict[str, Any]:
        """Return the metrics as nested plain dicts (JSON-serialisable).

        Shape::

            {"x": {"max", "final", "l2", "u_max"}, "y": {...},          # N, N, N, V
             "tracking": {"x": {"max", "final", "l2"}, "y": {...}},     # m
             "valves": {"knee": {"applied_max", "command_max", "saturation_time"},
                        "hip": {...}},                                  # V, V, s
             "wearer_torque": {"max", "final", "l2"} or None,           # N m
             "duration": T, "samples": N,                               # s, -
             "hydraulics": {"tank_pressure", "low_pressure_time": {"P1_knee", ...},
                            "friction_force_max": {"knee", "hip"} or None,
                            "spool_lag_max": {"knee", "hip"} or None} or None}  # Pa, s, N, V

        The ``"x"`` and ``"y"`` entries, with exactly those four keys, are a public contract.
        """
        return {
            "x": self.x.as_dict(),
            "y": self.y.as_dict(),
            "tracking": {"x": self.tracking_x.as_dict(), "y": self.tracking_y.as_dict()},
            "valves": {"knee": self.knee_valve.as_dict(), "hip": self.hip_valve.as_dict()},
            "wearer_torque": None if self.wearer_torque is None else self.wearer_torque.as_dict(),
            "duration": self.duration,
            "samples": self.samples,
            "hydraulics": None if self.hydraulics is None else self.hydraulics.as_dict(),
        }

    def table(self) -> str:
        """Return the paper's table layout (one row per axis) as fixed-width text."""
        lines = [
            f"{'axis':<5} {'[F]_M (N)':>12} {'[F]_F (N)':>12} {'L2[F] (N)':>12} {'u_M (V)':>9}"
            f" {'[e]_M (m)':>12} {'L2[e] (m)':>12}"
        ]
        for label, force, error in (
            ("x", self.x, self.tracking_x),
            ("y", self.y, self.tracking_y),
        ):
            lines.append(
                f"{label:<5} {force.max:12.3e} {force.final:12.3e} {force.l2:12.3e} "
                f"{force.u_max:9.2f} {error.max:12.3e} {error.l2:12.3e}"
            )
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Metrics of a whole run
# --------------------------------------------------------------------------------------------


def signal_statistics(t: object, values: object) -> SignalStatistics:
    """Peak, final magnitude and L2 norm of one scalar signal.

    Args:
        t: Sample times, shape (N,), s, strictly increasing, N >= 2.
        values: Samples, shape (N,), any unit.

    Returns:
        :class:`SignalStatistics` in the unit of ``values``.
    """
    time = _time(t)
    v = _series(values, time.size, "values")
    if v.ndim != 1:
        raise ShapeError(f"values must be a vector of shape ({time.size},), got {v.shape}")
    return _statistics(time, v)


def _statistics(time: np.ndarray, v: np.ndarray) -> SignalStatistics:
    """:func:`signal_statistics` on already checked inputs."""
    duration = time[-1] - time[0]
    return SignalStatistics(
        max=float(np.max(np.abs(v))),
        final=float(abs(v[-1])),
        l2=float(np.sqrt(np.trapezoid(v**2, time) / duration)),
    )


def compute_metrics(
    signals: Mapping[str, object],
    *,
    valve_limit: float | None = None,
    tank_pressure: float | None = None,
) -> Metrics:
    """Compute every performance index of a run from its logged signals.

    Args:
        signals: Logged time series, first axis = sample index. Needs ``t`` (N,) s,
            ``F_hm`` (N, 2) N, ``u`` (N, 2) V (knee, hip), ``x_h`` (N, 2) m and ``x_e`` (N, 3)
            [m, m, rad]; uses ``u_cmd`` (N, 2) V and ``tau_ez`` (N,) N m when present; ignores
            any other entry. With ``tank_pressure``, ``P1`` and ``P2`` (N, 2) Pa give
            :class:`HydraulicMetrics`, with ``F_f`` (N, 2) N and ``x_v`` (N, 2) V when logged.
        valve_limit: Valve saturation limit, V. When None, saturation is read from the
            difference between ``u_cmd`` and ``u``.
        tank_pressure: :math:`P_r`, Pa, for the hydraulic metrics (None: none computed).

    Returns:
        :class:`Metrics`.

    Raises:
        ParameterError: A required signal is missing, or ``t`` is not strictly increasing.
        ShapeError: A signal has the wrong shape or fewer than 2 samples.
        NonFiniteError: A signal used here holds NaN or inf (e.g. a diverged run).
    """
    missing = [name for name in REQUIRED_SIGNALS if name not in signals]
    if missing:
        raise ParameterError(
            f"the metrics need the signals {list(REQUIRED_SIGNALS)}; missing {missing}"
        )
    time = _time(signals["t"])
    n = time.size
    force = _series(signals["F_hm"], n, "F_hm", 2)
    u = _series(signals["u"], n, "u", 2)
    error = _series(signals["x_h"], n, "x_h", 2) - _series(signals["x_e"], n, "x_e", 3)[:, :2]
    u_cmd = _series(signals["u_cmd"], n, "u_cmd", 2) if "u_cmd" in signals else None

    u_max = np.max(np.abs(u), axis=0)
    if u_cmd is None and valve_limit is None:
        saturated: list[float | None] = [None, None]
    else:
        seconds = saturation_time(time, u, u_cmd, valve_limit)
        saturated = [float(seconds[0]), float(seconds[1])]
    command = [None, None] if u_cmd is None else [float(v) for v in np.max(np.abs(u_cmd), axis=0)]
    valves = [
        ValveMetrics(
            applied_max=float(u_max[j]), command_max=command[j], saturation_time=saturated[j]
        )
        for j in range(2)
    ]

    axes = []
    for j in range(2):
        stats = _statistics(time, force[:, j])
        axes.append(AxisMetrics(stats.max, stats.final, stats.l2, u_max=float(u_max[j])))

    wearer = None
    if "tau_ez" in signals:
        tau = _series(signals["tau_ez"], n, "tau_ez")
        if tau.ndim != 1:
            raise ShapeError(f"tau_ez must have shape ({n},), got shape {tau.shape}")
        wearer = _statistics(time, tau)

    hydraulics = None
    if tank_pressure is not None and "P1" in signals and "P2" in signals:
        p1 = _series(signals["P1"], n, "P1", 2)
        p2 = _series(signals["P2"], n, "P2", 2)
        low1 = low_pressure_time(time, p1, tank_pressure)
        low2 = low_pressure_time(time, p2, tank_pressure)
        friction = None
        if "F_f" in signals:
            ff = np.max(np.abs(_series(signals["F_f"], n, "F_f", 2)), axis=0)
            friction = {"knee": float(ff[0]), "hip": float(ff[1])}
        lag = None
        if "x_v" in signals:
            dv = np.max(np.abs(u - _series(signals["x_v"], n, "x_v", 2)), axis=0)
            lag = {"knee": float(dv[0]), "hip": float(dv[1])}
        hydraulics = HydraulicMetrics(
            tank_pressure=float(tank_pressure),
            low_pressure_time={
                "P1_knee": float(low1[0]),
                "P1_hip": float(low1[1]),
                "P2_knee": float(low2[0]),
                "P2_hip": float(low2[1]),
            },
            friction_force_max=friction,
            spool_lag_max=lag,
        )

    return Metrics(
        x=axes[0],
        y=axes[1],
        tracking_x=_statistics(time, error[:, 0]),
        tracking_y=_statistics(time, error[:, 1]),
        knee_valve=valves[0],
        hip_valve=valves[1],
        wearer_torque=wearer,
        duration=float(time[-1] - time[0]),
        samples=int(n),
        hydraulics=hydraulics,
    )
