"""Ziegler-Nichols tuning of C1 (Eq. 35) on this plant: ``python -m arc.zn_tuning``.

The experiment (DESIGN section 5, docs/c1_tuning.md): the full plant (Set 1 pose, the human
held at x_h(0), ideal sensors, RK4 substeps, controller at t_s with zero-order hold) with

* the low level L1 exactly as in the controller sets (default gains, adaptation on);
* a middle level that is C1's :class:`~arc.middle_level.PIDMotionController` with, on the tested
  axis, Kp = k and Ki = Kd = Vf = 0 (P only), and on the other axis a PD holding it
  (Kp = m omega², Kd = 2 xi m omega with m = sup lambda_max(M_ea), omega = omega_d2 of the gain
  rule, xi = 1). The integral term is C1's initial value G_ea(q0) and stays there (Ki = 0): it
  is the gravity/holding term;
* no high level and no observer: x_m = x_e(0) (dx_m = ddx_m = 0), plus a step of 10 µm on the
  tested axis from the first sample on (t = 0+).

For a gain k the back position error on the tested axis rings at the loop's dominant mode; the
growth rate sigma of its peak amplitudes (1/s, > 0 growing) is estimated by
:func:`oscillation_metrics`. The ultimate gain Ku is the smallest k with sigma = 0: k is doubled
(or halved) from ``k0`` until sigma changes sign, then bisected geometrically until the bracket
is within ``rel_tol`` (1 %), and Ku is the zero of sigma interpolated linearly in log k inside
the last bracket. Tu is the peak spacing of a run at Ku. The classic ZN PID values follow
(:func:`zn_pid`): Kp = 0.6 Ku, Ki = 1.2 Ku / Tu, Kd = 0.075 Ku Tu.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from exodyn.errors import ParameterError, SimulationError

__all__ = [
    "ZN_PID_FACTORS",
    "Oscillation",
    "find_extrema",
    "oscillation_metrics",
    "zn_pid",
    "StepRun",
    "ZNExperiment",
    "UltimateGain",
    "find_ultimate_gain",
    "main",
]

# Classic Ziegler-Nichols PID: Kp = 0.6 Ku, Ti = Tu / 2, Td = Tu / 8.
ZN_PID_FACTORS = (0.6, 1.2, 0.075)
AXES = ("x", "y")
PAPER_VF = 100.0  # N s/m, the paper's velocity feed-forward (Sec. 4.1)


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


# ---------------------------------------------------------------------------------- experiment
@dataclass
class StepRun:
    """One run of the experiment: plant-rate samples of the tested axis error and the
    per-sample maxima of the valve command."""

    axis: str
    k: float
    t: np.ndarray  # s, every RK4 substep
    error: np.ndarray  # (n, 2) x_ea - x_m, m
    u_cmd_max: float  # V
    status: str  # complete | stopped (amplitude limit) | diverged
    message: str = ""
    wall_time: float = 0.0

    def oscillation(self, **kw: object) -> Oscillation:
        i = AXES.index(self.axis)
        return oscillation_metrics(self.t, self.error[:, i], **kw)  # type: ignore[arg-type]


class ZNExperiment:
    """The ZN step experiment on the Set 1 plant (see the module docstring)."""

    def __init__(
        self,
        scenario: str = "set1",
        step: float = 10e-6,
        substeps: int | None = None,
        hold_omega: float | None = None,
        hold_damping: float = 1.0,
        stop_amplitude: float = 20.0,
    ) -> None:
        from exodyn.trajectory import SinusoidTrajectory
        from sim.loop import build_setup

        self.setup = build_setup(scenario, "farc-c1-l1")
        sc = self.setup.scenario
        plant = self.setup.plant
        xh0 = plant.human.evaluate(0.0)[0]
        plant.human = SinusoidTrajectory(offset=tuple(float(v) for v in xh0))  # human held
        self.plant = plant
        self.dt = sc.dt
        self.substeps = int(substeps if substeps is not None else sc.substeps)
        self.step_size = float(step)
        g = self.setup.gains
        m = g.rule["m_ea_max"]
        w = float(hold_omega if hold_omega is not None else _rule_omega_d2())
        self.hold_kp = m * w * w
        self.hold_kd = 2.0 * hold_damping * m * w
        self.stop_amplitude = float(stop_amplitude)  # in steps (at least 1 µm)

    def run(self, axis: str, k: float, duration: float = 0.3) -> StepRun:
        """Simulate ``duration`` s with P gain k (N/m) on ``axis``; stops early once the error
        exceeds ``stop_amplitude`` steps (clearly growing)."""
        from arc.base import Measurement
        from arc.low_level import ForceTrackingController
        from arc.middle_level import PIDGains, PIDMotionController

        if axis not in AXES:
            raise ParameterError(f"axis must be one of {AXES}, got {axis!r}")
        i = AXES.index(axis)
        o = 1 - i
        s = self.setup
        plant = self.plant
        Kp, Kd = [0.0, 0.0], [0.0, 0.0]
        Kp[i], Kp[o], Kd[o] = float(k), self.hold_kp, self.hold_kd
        gains = PIDGains(Kp=tuple(Kp), Ki=(0.0, 0.0), Kd=tuple(Kd), Vf=(0.0, 0.0))
        mid = PIDMotionController(s.nominal_leg, gains, self.dt)
        low = ForceTrackingController(s.nominal_hydraulics, s.gains.low, self.dt)
        x = plant.initial_state(0.0)
        out = plant.outputs(0.0, x)
        x_m = out.x_e[:2].copy()
        zero = np.zeros(2)
        mid.initialise(out.q, out.dq)
        tau0, _ = mid.step(out.q, out.dq, x_m, zero, zero, commit=False)
        low.initialise(tau0, out.q)
        x_m[i] += self.step_size  # the step, at t = 0+
        dt, sub = self.dt, self.substeps
        h = dt / sub
        n_steps = int(round(duration / dt))
        ts = [0.0]
        errs = [x[2:4] - x_m]
        u_max = 0.0
        status, message = "complete", ""
        limit = self.stop_amplitude * max(self.step_size, 1e-6)
        wall0 = time.perf_counter()
        try:
            for n in range(n_steps):
                t = n * dt
                if n > 0:
                    out = plant.outputs(t, x)
                m = Measurement(t, out.force_xy, out.tau_ez, out.q, out.dq, out.p1, out.p2)
                tau, _ = mid.step(m.q, m.dq, x_m, zero, zero)
                u = low.step(tau, m.q, m.dq, m.p1, m.p2)
                u_max = max(u_max, float(np.max(np.abs(low.u_cmd))))
                for j in range(sub):
                    tj = t + j * h
                    x = plant.rk4_step(tj, x, u, h)
                    ts.append(tj + h)
                    errs.append(x[2:4] - x_m)
                plant.check_state(t + dt, x, s.pressure_margin)
                if abs(x[2 + i] - x_m[i]) > limit:
                    status = "stopped"
                    message = f"|error| > {limit:g} m at t = {t + dt:.4f} s"
                    break
        except SimulationError as exc:
            status, message = "diverged", str(exc)
        return StepRun(
            axis,
            float(k),
            np.asarray(ts),
            np.asarray(errs),
            u_max,
            status,
            message,
            time.perf_counter() - wall0,
        )

    def growth_rate(self, axis: str, k: float, duration: float = 0.3) -> tuple[float, StepRun]:
        """sigma (1/s) for gain k; +inf for a run stopped or diverged before enough peaks."""
        r = self.run(axis, k, duration)
        try:
            return r.oscillation().growth_rate, r
        except ParameterError:
            if r.status != "complete":
                return math.inf, r
            raise


def _rule_omega_d2() -> float:
    from arc.gains import load_design_inputs

    return float(load_design_inputs()["rule"]["bandwidth"][1])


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
    experiment: ZNExperiment | None = None,
    log: bool = False,
    keep_run: list | None = None,
) -> UltimateGain:
    """Bracket (factor 2 from k0) and bisect (geometric) sigma(k) = 0 to ``rel_tol`` in k."""
    exp = experiment if experiment is not None else ZNExperiment()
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


# ---------------------------------------------------------------------------------- check
def closed_loop_check(
    Kp: tuple[float, float],
    Ki: tuple[float, float],
    Kd: tuple[float, float],
    duration: float = 2.0,
    scenario: str = "set1",
) -> dict:
    """Run FARC+C1+L1 on ``scenario`` with these C1 gains (Vf the paper's) for ``duration`` s;
    return the status and max |z2|, max |u_cmd|, max |F_hm| per axis."""
    import dataclasses

    from arc.gains import default_gains
    from arc.middle_level import PIDGains
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg
    from sim.loop import simulate

    g = default_gains(load_leg(), load_interface_params("paper"))
    pid = PIDGains(Kp=tuple(Kp), Ki=tuple(Ki), Kd=tuple(Kd), Vf=(PAPER_VF, PAPER_VF))
    g = dataclasses.replace(g, pid=pid)
    try:
        res = simulate(scenario, "farc-c1-l1", duration=duration, gains=g)
        status, message = res.meta["status"], res.meta["message"]
    except SimulationError as exc:
        res = exc.result  # type: ignore[attr-defined]
        status, message = "diverged", str(exc)
    sig = res.signals
    t = sig["t"]
    half = t >= 0.5 * t[-1]
    return {
        "scenario": scenario,
        "duration": duration,
        "status": status,
        "message": message,
        "t_end": float(t[-1]),
        "max_abs_z2": np.max(np.abs(sig["z2"]), axis=0).tolist(),
        "max_abs_z2_second_half": np.max(np.abs(sig["z2"][half]), axis=0).tolist(),
        "max_abs_u_cmd": np.max(np.abs(sig["u_cmd"]), axis=0).tolist(),
        "max_abs_F_hm": np.max(np.abs(sig["F_hm"]), axis=0).tolist(),
    }


# ---------------------------------------------------------------------------------- CLI
def _search(args: tuple[str, dict]) -> tuple[UltimateGain, StepRun]:
    axis, kw = args
    exp = ZNExperiment(substeps=kw.pop("substeps"), step=kw.pop("step"))
    runs: list[StepRun] = []
    res = find_ultimate_gain(axis, experiment=exp, keep_run=runs, **kw)
    return res, runs[0]


def plot_ultimate(runs: list[StepRun], results: list[UltimateGain], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(len(runs), 1, figsize=(8, 2.8 * len(runs)), squeeze=False)
    for ax, run, res in zip(axs[:, 0], runs, results, strict=True):
        i = AXES.index(run.axis)
        ax.plot(run.t * 1e3, run.error[:, i] * 1e6, lw=1.0, label=f"tested axis {run.axis}")
        ax.plot(run.t * 1e3, run.error[:, 1 - i] * 1e6, lw=0.8, label="held axis (PD)")
        ax.set_ylabel("x_ea - x_m (µm)")
        ax.set_title(
            f"axis {run.axis}: P gain k = Ku = {res.Ku:.4g} N/m, Tu = {res.Tu * 1e3:.3f} ms, "
            f"peak ratio/cycle = {res.ratio_per_cycle_at_Ku:.4f}",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    axs[-1, 0].set_xlabel("t (ms)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m arc.zn_tuning",
        description="Ziegler-Nichols ultimate gain/period of C1 on the Set 1 plant, and the "
        "classic ZN PID gains (see docs/c1_tuning.md).",
    )
    p.add_argument("--axis", choices=("x", "y", "both"), default="both")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--k0", type=float, default=5.0e5, help="first gain of the bracket, N/m")
    p.add_argument("--tol", type=float, default=0.01, help="relative bracket width in k")
    p.add_argument("--duration", type=float, default=0.3, help="simulated s per run")
    p.add_argument("--substeps", type=int, default=20, help="RK4 substeps per 1 ms sample")
    p.add_argument("--step", type=float, default=10.0, help="step of x_m on the tested axis, µm")
    p.add_argument("--plot", metavar="PNG", help="save the oscillation at Ku to this file")
    p.add_argument("--serial", action="store_true", help="search the axes one after the other")
    p.add_argument(
        "--check",
        type=float,
        metavar="SECONDS",
        help="then run FARC+C1+L1 on Set 1 this long with the ZN gains (the axis not searched "
        "keeps its gains from gains.toml)",
    )
    a = p.parse_args(argv)
    axes = AXES if a.axis == "both" else (a.axis,)
    kw = {"k0": a.k0, "rel_tol": a.tol, "duration": a.duration, "log": True}
    jobs = [(ax, {**kw, "substeps": a.substeps, "step": a.step * 1e-6}) for ax in axes]
    if len(jobs) > 1 and not a.serial:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(len(jobs)) as pool:
            out = list(pool.map(_search, jobs))
    else:
        out = [_search(j) for j in jobs]
    results = [r for r, _ in out]
    if a.plot:
        plot_ultimate([run for _, run in out], results, a.plot)
    check = None
    if a.check:
        from arc.gains import load_design_inputs

        c1 = load_design_inputs()["c1"]
        gains = [list(c1["Kp"]), list(c1["Ki"]), list(c1["Kd"])]
        for r in results:
            for row, v in zip(gains, r.gains, strict=True):
                row[AXES.index(r.axis)] = v
        check = closed_loop_check(*(tuple(row) for row in gains), duration=a.check)
    if a.json:
        doc = {"vf": PAPER_VF, "axes": [r.as_dict() for r in results]}
        if check is not None:
            doc["check"] = check
        print(json.dumps(doc, indent=2))
    else:
        print(f"{'axis':4} {'Ku (N/m)':>12} {'Tu (ms)':>9} {'Kp':>11} {'Ki':>11} {'Kd':>10}")
        for r in results:
            kp, ki, kd = r.gains
            print(
                f"{r.axis:4} {r.Ku:12.5g} {r.Tu * 1e3:9.4f} {kp:11.4g} {ki:11.4g} {kd:10.4g}"
                f"   bracket [{r.bracket[0]:.5g}, {r.bracket[1]:.5g}], "
                f"{len(r.history)} runs, {r.wall_time:.0f} s wall"
            )
        print(f"Vf = {PAPER_VF:g} N s/m (the paper's)")
        if check is not None:
            print(
                f"FARC+C1+L1 on {check['scenario']}, {check['t_end']:g} s: {check['status']}; "
                f"max|z2| = {_pair(check['max_abs_z2'])} m, "
                f"max|u_cmd| = {_pair(check['max_abs_u_cmd'])} V, "
                f"max|F_hm| = {_pair(check['max_abs_F_hm'])} N"
            )
    return 0


def _pair(v: list[float]) -> str:
    return f"[{v[0]:.3g}, {v[1]:.3g}]"


if __name__ == "__main__":
    raise SystemExit(main())
