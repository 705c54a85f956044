"""Ziegler-Nichols tuning of C1 (Eq. 35): the experiment's controller and the analysis.

The experiment (docs/design.md §5, docs/c1_tuning.md) is run by :mod:`sim.batch.zn_experiment`
(``python -m sim.batch.zn_experiment``): each trial is one run of the common step loop
(:func:`sim.run`) on the plant of the setup it is given, with the human held at x_h(0), and with
:class:`ZNStepController` as the controller: the low level L1 of the controller sets, a middle
level that is C1's PID with P only on the tested axis and a PD holding the other, and a step of
10 µm of x_m on the tested axis.

This module holds that controller and the computation on the runs, independent of how they are
produced: for a gain k the back position error on the tested axis rings at the loop's dominant
mode; the growth rate sigma of its peak amplitudes (1/s, > 0 growing) is estimated by
:func:`oscillation_metrics`. The ultimate gain Ku is the smallest k with sigma = 0: k is doubled
(or halved) from ``k0`` until sigma changes sign, then bisected geometrically until the bracket
is within ``rel_tol`` (1 %), and Ku is the zero of sigma interpolated linearly in log k inside
the last bracket (:func:`find_ultimate_gain`, on any experiment with ``run(axis, k, duration)``
and ``growth_rate(axis, k, duration)``). Tu is the peak spacing of a run at Ku. The classic ZN
PID values follow (:func:`zn_pid`): Kp = 0.6 Ku, Ki = 1.2 Ku / Tu, Kd = 0.075 Ku Tu.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Protocol

import numpy as np

from exodyn.errors import ParameterError
from exodyn.hydraulics import HydraulicParams
from exodyn.leg import StanceLeg

from .base import Measurement, check_measurement
from .low_level import ForceTrackingController, ForceTrackingGains
from .middle_level import PIDGains, PIDMotionController

__all__ = [
    "ZN_PID_FACTORS",
    "Oscillation",
    "find_extrema",
    "oscillation_metrics",
    "zn_pid",
    "ZNStepController",
    "StepRun",
    "StepExperiment",
    "UltimateGain",
    "find_ultimate_gain",
]

# Classic Ziegler-Nichols PID: Kp = 0.6 Ku, Ti = Tu / 2, Td = Tu / 8.
ZN_PID_FACTORS = (0.6, 1.2, 0.075)
AXES = ("x", "y")


# ---------------------------------------------------------------------------------- analysis
def zn_pid(Ku: float, Tu: float) -> tuple[float, float, float]:
    """Classic ZN PID gains (Kp N/m, Ki N/(m s), Kd N s/m) from Ku (N/m) and Tu (s)."""
    if not (math.isfinite(Ku) and Ku > 0 and math.isfinite(Tu) and Tu > 0):
        raise ParameterError(f"ZN needs Ku > 0 and Tu > 0, got Ku = {Ku}, Tu = {Tu}")
    a, b, c = ZN_PID_FACTORS
    return a * Ku, b * Ku / Tu, c * Ku * Tu


def _raw_extrema(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ParameterError(f"t and y must be 1-D of the same length, got {t.shape}, {y.shape}")
    d = np.diff(y)
    # i is an extremum if the slope changes sign across it
    idx = np.flatnonzero(d[:-1] * d[1:] < 0) + 1
    tt = np.empty(idx.size)
    yy = np.empty(idx.size)
    for n, i in enumerate(idx):
        y0, y1, y2 = y[i - 1], y[i], y[i + 1]
        den = y0 - 2.0 * y1 + y2
        h0, h1 = t[i] - t[i - 1], t[i + 1] - t[i]
        if den == 0.0 or not math.isclose(h0, h1, rel_tol=1e-6):
            tt[n], yy[n] = t[i], y1
            continue
        s = 0.5 * (y0 - y2) / den  # offset of the vertex in samples, |s| <= 1/2
        tt[n] = t[i] + s * h0
        yy[n] = y1 - 0.25 * (y0 - y2) * s
    return tt, yy, d[idx - 1] > 0


def find_extrema(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times and values of the local extrema of a sampled signal, each refined by the vertex of
    the parabola through the three samples around it."""
    tt, yy, _ = _raw_extrema(t, y)
    return tt, yy


def _alternating(
    te: np.ndarray, ye: np.ndarray, is_max: np.ndarray, prominence: float
) -> tuple[np.ndarray, np.ndarray]:
    """Keep extrema that alternate max/min with a swing of at least ``prominence`` from the
    previous kept one (drops ripple of faster modes riding on the dominant oscillation)."""
    kt: list[float] = []
    ky: list[float] = []
    kmax: list[bool] = []
    for ti, yi, mi in zip(te, ye, is_max, strict=True):
        if kt and bool(mi) == kmax[-1]:
            if (yi > ky[-1]) == mi:  # same kind, more extreme: it replaces the last one
                kt[-1], ky[-1] = ti, yi
        elif not kt or abs(yi - ky[-1]) >= prominence:
            kt.append(ti)
            ky.append(yi)
            kmax.append(bool(mi))
    return np.asarray(kt), np.asarray(ky)


@dataclass(frozen=True)
class Oscillation:
    """Growth rate sigma (1/s; the amplitude goes as exp(sigma t)) and period (s) of a ringing
    signal, from the half peak-to-peak swings between successive extrema."""

    growth_rate: float
    period: float
    n_extrema: int
    times: tuple[float, ...] = field(default=(), repr=False)
    amplitudes: tuple[float, ...] = field(default=(), repr=False)

    @property
    def ratio_per_cycle(self) -> float:
        """Amplitude ratio of successive peaks, exp(sigma T)."""
        return math.exp(self.growth_rate * self.period)


def oscillation_metrics(
    t: np.ndarray,
    y: np.ndarray,
    skip: int = 2,
    min_extrema: int = 5,
    prominence: float = 0.02,
) -> Oscillation:
    """Estimate sigma and T of y(t) ~ c + A exp(sigma t) sin(2 pi t / T + phi).

    Extrema e_i (parabola-refined, alternating, swings below ``prominence`` times the largest
    swing dropped); the first ``skip`` are dropped as transient. The half swings
    a_i = |e_{i+1} - e_i| / 2 (free of the offset c) satisfy log a_i = log a_0 + sigma t_i
    exactly for that signal, with t_i the mid-times; sigma is their least-squares slope. T is
    twice the mean spacing of successive extrema (the extrema of that signal are exactly T/2
    apart, whatever sigma).
    """
    te, ye, kind = _raw_extrema(t, y)
    if te.size >= 2:
        swing = float(np.max(np.abs(np.diff(ye))))
        te, ye = _alternating(te, ye, kind, prominence * swing)
    te, ye = te[skip:], ye[skip:]
    if te.size < min_extrema:
        raise ParameterError(
            f"only {te.size} extrema after skipping {skip} (need {min_extrema}): run longer"
        )
    amp = 0.5 * np.abs(np.diff(ye))
    tm = 0.5 * (te[1:] + te[:-1])
    if np.any(amp <= 0):
        raise ParameterError("zero swing between extrema: no oscillation to measure")
    sigma = float(np.polyfit(tm, np.log(amp), 1)[0])
    period = float(2.0 * np.mean(np.diff(te)))
    return Oscillation(sigma, period, int(te.size), tuple(tm.tolist()), tuple(amp.tolist()))


# ---------------------------------------------------------------------------------- controller
class ZNStepController:
    """The controller of the ZN step experiment, an :class:`arc.Controller` (docs/c1_tuning.md).

    * Middle level: C1's :class:`~arc.middle_level.PIDMotionController` (Eq. 35) with, on the
      tested ``axis``, Kp = ``k`` and Ki = Kd = Vf = 0 (P only), and on the other axis a PD
      holding it, Kp = ``hold_kp`` (N/m), Kd = ``hold_kd`` (N s/m). The integral term starts at
      G_ea(q0) and stays there (Ki = 0): it is the gravity/holding term.
    * Low level: L1 (:class:`~arc.low_level.ForceTrackingController`, Eq. 22-26) with
      ``low_gains`` (adaptation on, as in the controller sets).
    * Set-point: no high level and no observer: x_m = x_e(0) from the first measurement
      (forward kinematics of the nominal ``leg``), dx_m = ddx_m = 0, plus ``step`` (m) on the
      tested axis from the first sample on (t = 0+). L1 starts from the torque that holds
      x_e(0), so the step starts the ringing and the leg does not sag.

    ``initialise`` builds both levels afresh, so the same object run twice gives the same run.
    ``signals`` logs x_m, z2 (= x_ea - x_m), z3 (= dx_ea), z4, tau_actd, F_Ld, u_cmd (before
    the valve limit) and theta_u.
    """

    name = "zn-step"

    def __init__(
        self,
        leg: StanceLeg,
        hydraulics: HydraulicParams,
        low_gains: ForceTrackingGains,
        dt: float,
        axis: str,
        k: float,
        hold_kp: float,
        hold_kd: float,
        step: float = 10e-6,
    ) -> None:
        if axis not in AXES:
            raise ParameterError(f"axis must be one of {AXES}, got {axis!r}")
        if not (math.isfinite(step)):
            raise ParameterError(f"step = {step} m must be finite")
        i = AXES.index(axis)
        kp, kd = [0.0, 0.0], [0.0, 0.0]
        kp[i], kp[1 - i], kd[1 - i] = float(k), float(hold_kp), float(hold_kd)
        # PIDGains validates the gains (finite, >= 0) and names the one that is not
        self.gains = PIDGains(Kp=tuple(kp), Ki=(0.0, 0.0), Kd=tuple(kd), Vf=(0.0, 0.0))
        self.leg, self.hydraulics, self.low_gains = leg, hydraulics, low_gains
        self.dt = float(dt)
        self.axis, self.k, self.step_size = axis, float(k), float(step)
        self.x_m = np.zeros(2)
        self.tau_actd = np.zeros(2)
        self.middle: PIDMotionController | None = None
        self.low: ForceTrackingController | None = None

    def initialise(self, measurement: Measurement) -> None:
        """Fresh levels; x_m = x_e(0) + the step; L1 from the torque holding x_e(0)."""
        m = measurement
        check_measurement(m)
        self.middle = PIDMotionController(self.leg, self.gains, self.dt)
        self.low = ForceTrackingController(self.hydraulics, self.low_gains, self.dt)
        zero = np.zeros(2)
        self.x_m = self.leg.back_pose(m.q)[:2].copy()
        self.middle.initialise(m.q, m.dq)
        tau0, _ = self.middle.step(m.q, m.dq, self.x_m, zero, zero, commit=False)
        self.low.initialise(tau0, m.q)
        self.tau_actd = tau0
        self.x_m[AXES.index(self.axis)] += self.step_size  # the step, at t = 0+

    def step(self, measurement: Measurement) -> np.ndarray:
        """One sample: P (tested axis) / PD (held axis) force, then L1 -> u (V), shape (2,)."""
        m = measurement
        if self.middle is None or self.low is None:
            raise ParameterError("ZNStepController.step before initialise")
        check_measurement(m)
        zero = np.zeros(2)
        self.tau_actd, _ = self.middle.step(m.q, m.dq, self.x_m, zero, zero)
        return self.low.step(self.tau_actd, m.q, m.dq, m.p1, m.p2).copy()

    def signals(self) -> dict[str, np.ndarray]:
        """The logged signals of the last step (see the class docstring)."""
        mid, low = self.middle, self.low
        if mid is None or low is None:
            raise ParameterError("ZNStepController.signals before initialise")
        return {
            "x_m": self.x_m.copy(),
            "z2": mid.z2.copy(),
            "z3": mid.z3.copy(),
            "z4": low.z4.copy(),
            "tau_actd": self.tau_actd.copy(),
            "F_Ld": low.F_Ld.copy(),
            "u_cmd": low.u_cmd.copy(),
            "theta_u": low.theta.copy(),
        }


# ---------------------------------------------------------------------------------- experiment
@dataclass
class StepRun:
    """One trial of the experiment: the logged samples of the error x_ea - x_m (every control
    period t_s, up to the first sample past the amplitude limit if the trial passed it) and the
    largest valve command before the valve limit."""

    axis: str
    k: float
    t: np.ndarray  # s, the logged samples (every t_s)
    error: np.ndarray  # (n, 2) x_ea - x_m, m
    u_cmd_max: float  # V
    status: str  # complete | stopped (past the amplitude limit) | diverged
    message: str = ""
    wall_time: float = 0.0

    def oscillation(self, **kw: object) -> Oscillation:
        i = AXES.index(self.axis)
        return oscillation_metrics(self.t, self.error[:, i], **kw)  # type: ignore[arg-type]


class StepExperiment(Protocol):
    """What :func:`find_ultimate_gain` needs of an experiment."""

    substeps: int

    def run(self, axis: str, k: float, duration: float = 0.3) -> StepRun: ...

    def growth_rate(self, axis: str, k: float, duration: float = 0.3) -> tuple[float, StepRun]: ...


# ---------------------------------------------------------------------------------- search
@dataclass
class UltimateGain:
    """Result of the ZN search on one axis."""

    axis: str
    Ku: float  # N/m
    Tu: float  # s
    bracket: tuple[float, float]  # k with sigma < 0, k with sigma > 0
    ratio_per_cycle_at_Ku: float
    history: list[dict]
    substeps: int
    duration: float
    step: float  # m
    u_cmd_max_at_Ku: float
    wall_time: float

    @property
    def gains(self) -> tuple[float, float, float]:
        return zn_pid(self.Ku, self.Tu)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["Kp"], d["Ki"], d["Kd"] = self.gains
        return d


def find_ultimate_gain(
    axis: str,
    k0: float = 5.0e5,
    rel_tol: float = 0.01,
    duration: float = 0.3,
    experiment: StepExperiment | None = None,
    log: bool = False,
    keep_run: list | None = None,
) -> UltimateGain:
    """Bracket (factor 2 from k0) and bisect (geometric) sigma(k) = 0 to ``rel_tol`` in k, on
    ``experiment`` (the plant's is :class:`sim.batch.zn_experiment.ZNExperiment`)."""
    if experiment is None:
        raise ParameterError(
            "find_ultimate_gain needs an experiment, e.g. sim.batch.zn_experiment.ZNExperiment()"
        )
    exp = experiment
    wall0 = time.perf_counter()
    history: list[dict] = []

    def sigma(k: float) -> float:
        s, r = exp.growth_rate(axis, k, duration)
        history.append(
            {"k": k, "sigma": s, "status": r.status, "u_cmd_max": r.u_cmd_max, "wall": r.wall_time}
        )
        if log:
            print(
                f"[{axis}] k = {k:.6g} N/m: sigma = {s:+.4g} 1/s ({r.status}, "
                f"max|u_cmd| = {r.u_cmd_max:.3g} V, {r.wall_time:.1f} s wall)",
                file=sys.stderr,
                flush=True,
            )
        return s

    lo, hi = k0, k0
    s0 = sigma(k0)
    s_lo = s_hi = s0
    if s0 < 0:
        while s_hi < 0:
            lo, s_lo = hi, s_hi
            hi *= 2.0
            s_hi = sigma(hi)
            if hi > 1e3 * k0:
                raise ParameterError(f"no ultimate gain below {hi:g} N/m on axis {axis}")
    else:
        while s_lo >= 0:
            hi, s_hi = lo, s_lo
            lo /= 2.0
            s_lo = sigma(lo)
            if lo < 1e-3 * k0:
                raise ParameterError(f"axis {axis} oscillates growing down to k = {lo:g} N/m")
    while hi / lo > 1.0 + rel_tol:
        mid = math.sqrt(lo * hi)
        s_mid = sigma(mid)
        if s_mid < 0:
            lo, s_lo = mid, s_mid
        else:
            hi, s_hi = mid, s_mid
    if math.isfinite(s_hi) and s_hi > s_lo:
        f = -s_lo / (s_hi - s_lo)
        Ku = math.exp(math.log(lo) + f * (math.log(hi) - math.log(lo)))
    else:
        Ku = math.sqrt(lo * hi)
    run = exp.run(axis, Ku, duration)
    osc = run.oscillation()
    history.append(
        {
            "k": Ku,
            "sigma": osc.growth_rate,
            "status": run.status,
            "u_cmd_max": run.u_cmd_max,
            "wall": run.wall_time,
        }
    )
    if keep_run is not None:
        keep_run.append(run)
    if log:
        print(
            f"[{axis}] Ku = {Ku:.6g} N/m: sigma = {osc.growth_rate:+.4g} 1/s, "
            f"Tu = {osc.period * 1e3:.4g} ms",
            file=sys.stderr,
            flush=True,
        )
    return UltimateGain(
        axis,
        Ku,
        osc.period,
        (lo, hi),
        osc.ratio_per_cycle,
        history,
        exp.substeps,
        duration,
        float(getattr(exp, "step_size", math.nan)),
        run.u_cmd_max,
        time.perf_counter() - wall0,
    )
