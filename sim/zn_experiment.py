"""The Ziegler-Nichols experiment on the plant (Eq. 35): ``python -m sim.zn_experiment``.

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

Each period is the step loop's (:mod:`sim.loop`): the measurement of :func:`sim.loop.measure`,
the commands held over the RK4 substeps of :meth:`~exodyn.plant.Plant.rk4_step`, the state
checked by :meth:`~exodyn.plant.Plant.check_state`; the experiment logs the error at every
substep and stops once it clearly grows. The analysis of the runs (growth rate, the search for
the ultimate gain, the ZN formulas) is :mod:`arc.zn_tuning`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from arc.gains import default_gains, load_design_inputs
from arc.low_level import ForceTrackingController
from arc.middle_level import PIDGains, PIDMotionController
from arc.zn_tuning import AXES, StepRun, UltimateGain, find_ultimate_gain
from exodyn.errors import ParameterError, SimulationError
from exodyn.interface import load_interface_params
from exodyn.leg import load_leg
from exodyn.plant import Plant
from exodyn.trajectory import SinusoidTrajectory

from .loop import Setup, build_setup, measure, simulate

__all__ = ["PAPER_VF", "ZNExperiment", "closed_loop_check", "plot_ultimate", "main"]

PAPER_VF = 100.0  # N s/m, the paper's velocity feed-forward (Sec. 4.1)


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
        setup: Setup | None = None,
    ) -> None:
        """``setup`` (default: built for ``scenario`` with farc-c1-l1) gives the plant, the
        nominal model and the gains; it is not changed (the experiment runs its own plant with
        the human held at x_h(0))."""
        self.setup = setup if setup is not None else build_setup(scenario, "farc-c1-l1")
        sc = self.setup.scenario
        base = self.setup.plant
        xh0 = base.human.evaluate(0.0)[0]
        held = SinusoidTrajectory(offset=tuple(float(v) for v in xh0))  # human held
        self.plant = Plant(base.leg, base.hydraulics, base.interface, held, base.posture)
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
        m0, out = measure(plant, 0.0, x, None, s.scenario)  # ideal sensors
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
                m, out = measure(plant, t, x, None, s.scenario) if n > 0 else (m0, out)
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
    return float(load_design_inputs()["rule"]["bandwidth"][1])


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
        prog="python -m sim.zn_experiment",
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
