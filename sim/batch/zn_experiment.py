"""The Ziegler-Nichols experiment on the plant (Eq. 35): ``python -m sim.batch.zn_experiment``.

The experiment (docs/design.md §5, docs/c1_tuning.md) runs the setup it is given (default
Set 1 with farc-c1-l1) with the human held at x_h(0), ideal sensors and no payload change; its
controller is :class:`arc.zn_tuning.ZNStepController` (L1 as in the controller sets, C1's PID
with P only on the tested axis and a PD holding the other, a 10 µm step of x_m on the tested
axis at t = 0+).

Each trial is one run of the common step loop, :func:`sim.run` (measurement, controller at t_s
with zero-order hold, RK4 substeps, the state checks, the valve limit: the same loop as every
other run, in either backend), on a new :class:`~sim.loop.Setup` made from the given one by
``dataclasses.replace``; the given setup is not changed. The estimator reads the logged signals
of the result: the error x_ea - x_m of the tested axis at every control period (x_e and the
controller's x_m), up to the first sample whose error exceeds ``stop_amplitude`` steps (a trial
that grows past it is "stopped": its later, larger swings are not used). The analysis (growth
rate, the search for the ultimate gain, the ZN formulas) is :mod:`arc.zn_tuning`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from arc.gains import load_design_inputs
from arc.middle_level import PIDGains
from arc.zn_tuning import AXES, StepRun, UltimateGain, ZNStepController, find_ultimate_gain
from exodyn.errors import ExodynError, ParameterError, SimulationError
from exodyn.plant import Plant
from exodyn.trajectory import SinusoidTrajectory
from sim.api import run, simulate
from sim.model.scenario import NoiseSpec, Scenario, load_scenario
from sim.model.setup import Setup, build_setup
from sim.results.result import SimulationResult, check_can_write

__all__ = [
    "PAPER_VF",
    "ZNExperiment",
    "held_scenario",
    "closed_loop_check",
    "plot_ultimate",
    "main",
]

PAPER_VF = 100.0  # N s/m, the paper's velocity feed-forward (Sec. 4.1)


def held_scenario(
    scenario: Scenario, duration: float, substeps: int | None = None, name: str = "zn-step"
) -> Scenario:
    """``scenario`` with the human held at x_h(0), no sensor noise, no payload change, and the
    given ``duration`` (s) and ``substeps``: the scenario of one trial (``scenario`` itself is
    not changed, :class:`~sim.model.scenario.Scenario` is frozen)."""
    xh0 = tuple(float(v) for v in scenario.human.evaluate(0.0)[0])
    sub = int(scenario.substeps if substeps is None else substeps)
    definition = {
        k: v for k, v in scenario.definition.items() if k not in ("noise", "payload_change")
    }
    sampling = {**definition.get("sampling", {}), "dt": scenario.dt, "substeps": sub}
    definition.update(name=name, human={"offset": list(xh0)}, sampling=sampling)
    return dataclasses.replace(
        scenario,
        name=name,
        description=f"ZN step trial on {scenario.name}: human held at x_h(0)",
        human=SinusoidTrajectory(offset=xh0),
        payload_changes=(),
        noise=NoiseSpec(),
        substeps=sub,
        definition=definition,
    ).with_duration(duration)


class ZNExperiment:
    """The ZN step experiment on a setup's plant (see the module docstring).

    ``setup`` (default: built for ``scenario`` with farc-c1-l1) gives the plant, the nominal
    model, the sampling time and the gains; it is not changed. ``substeps`` (default the
    scenario's) are the RK4 substeps of every trial; ``backend`` is the backend of
    :func:`sim.run` (None: the default, the native plant with this Python controller when the
    extension is built)."""

    def __init__(
        self,
        scenario: str = "set1",
        step: float = 10e-6,
        substeps: int | None = None,
        hold_omega: float | None = None,
        hold_damping: float = 1.0,
        stop_amplitude: float = 20.0,
        setup: Setup | None = None,
        backend: str | None = None,
    ) -> None:
        self.setup = setup if setup is not None else build_setup(scenario, "farc-c1-l1")
        sc = self.setup.scenario
        self.dt = sc.dt
        self.substeps = int(substeps if substeps is not None else sc.substeps)
        if self.substeps < 1:
            raise ParameterError(f"substeps = {self.substeps} must be >= 1")
        self.step_size = float(step)
        self.backend = backend
        m = self.setup.gains.rule["m_ea_max"]
        w = float(hold_omega if hold_omega is not None else _rule_omega_d2())
        self.hold_kp = m * w * w  # N/m, PD holding the other axis: m omega^2
        self.hold_kd = 2.0 * hold_damping * m * w  # N s/m, 2 xi m omega
        self.stop_amplitude = float(stop_amplitude)  # in steps (at least 1 µm)

    def controller(self, axis: str, k: float) -> ZNStepController:
        """The trial's controller: P gain ``k`` (N/m) on ``axis``, the holding PD on the other."""
        s = self.setup
        return ZNStepController(
            s.nominal_leg,
            s.nominal_hydraulics,
            s.gains.low,
            self.dt,
            axis,
            k,
            self.hold_kp,
            self.hold_kd,
            self.step_size,
        )

    def trial_setup(self, axis: str, k: float, duration: float = 0.3) -> Setup:
        """The setup of one trial: the given setup's plant with the human held at x_h(0)
        (:func:`held_scenario`), no payload change, and :meth:`controller` ``(axis, k)``; a new
        frozen :class:`~sim.loop.Setup` (``dataclasses.replace``), the given one unchanged."""
        s = self.setup
        sc = held_scenario(s.scenario, duration, self.substeps)
        p = s.plant
        plant = Plant(p.leg, p.hydraulics, p.interface, sc.human, p.posture)
        return dataclasses.replace(
            s, scenario=sc, controller=self.controller(axis, k), plant=plant, payload_legs=()
        )

    def trial(self, axis: str, k: float, duration: float = 0.3) -> SimulationResult:
        """One trial, one call of :func:`sim.run`: its result (a diverged trial's partial
        result, status ``diverged``, instead of the exception). A trial interrupted by Ctrl-C
        (the loop's partial result, status ``interrupted``) raises KeyboardInterrupt: the
        search stops rather than read it as a short trial."""
        try:
            result = run(self.trial_setup(axis, k, duration), backend=self.backend)
        except SimulationError as exc:
            return exc.result  # type: ignore[attr-defined]
        if result.meta["status"] == "interrupted":
            raise KeyboardInterrupt(result.meta["message"])
        return result

    def step_run(self, result: SimulationResult, axis: str, k: float) -> StepRun:
        """What the estimator reads of a trial's result: t and x_ea - x_m (logged x_e and the
        controller's x_m, every t_s) up to and including the first sample past
        ``stop_amplitude`` steps (status ``stopped``), and max |u_cmd| over those samples."""
        i = AXES.index(axis)
        sig = result.signals
        t = sig["t"]
        err = sig["x_e"][:, :2] - sig["x_m"]
        u_cmd = sig["u_cmd"]
        status, message = result.meta["status"], result.meta["message"]
        limit = self.stop_amplitude * max(self.step_size, 1e-6)
        past = np.flatnonzero(np.abs(err[:, i]) > limit)
        if past.size:
            n = int(past[0]) + 1
            t, err, u_cmd = t[:n], err[:n], u_cmd[:n]
            message = f"|error| > {limit:g} m at t = {t[-1]:.4f} s" + (
                f" ({status}: {message})" if status != "complete" else ""
            )
            status = "stopped"
        return StepRun(
            axis,
            float(k),
            t.copy(),
            err.copy(),
            float(np.max(np.abs(u_cmd))) if u_cmd.size else 0.0,
            status,
            message,
            float(result.meta["wall_time"]),
        )

    def run(self, axis: str, k: float, duration: float = 0.3) -> StepRun:
        """Trial of ``duration`` s with P gain k (N/m) on ``axis``, as the estimator reads it
        (:meth:`step_run`)."""
        if axis not in AXES:
            raise ParameterError(f"axis must be one of {AXES}, got {axis!r}")
        return self.step_run(self.trial(axis, k, duration), axis, k)

    def growth_rate(self, axis: str, k: float, duration: float = 0.3) -> tuple[float, StepRun]:
        """sigma (1/s) for gain k; +inf for a trial stopped or diverged before enough peaks."""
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
    """Run FARC+C1+L1 on ``scenario`` (its leg) with these C1 gains (Vf the paper's) for
    ``duration`` s; return the status and max |z2|, max |u_cmd|, max |F_hm| per axis."""
    g = build_setup(scenario, "farc-c1-l1").gains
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
def _search(args: tuple[str, dict]) -> tuple[UltimateGain, StepRun] | Any:
    """One axis's search (one engine task); an exodyn error (a bad input, a run too short to
    measure) is returned as the task's failure, a one-line message."""
    from sim.batch.engine import TaskFailure

    try:
        return _search_axis(*args)
    except ExodynError as exc:
        return TaskFailure(str(exc))


def _search_axis(axis: str, kw: dict) -> tuple[UltimateGain, StepRun]:
    kw = dict(kw)
    exp = ZNExperiment(
        scenario=kw.pop("scenario"),
        substeps=kw.pop("substeps"),
        step=kw.pop("step"),
        backend=kw.pop("backend"),
    )
    runs: list[StepRun] = []
    res = find_ultimate_gain(axis, experiment=exp, keep_run=runs, **kw)
    return res, runs[0]


def write_c1_gains(path: str | Path, results: list[UltimateGain], scenario: Scenario) -> Path:
    """Write a gains file: ``scenario``'s design inputs (its ``gains`` file, or the packaged
    one) with [c1] Ku, Tu, Kp, Ki, Kd replaced on the axes of ``results`` (the classic ZN rule,
    Kp = 0.6 Ku, Ki = 1.2 Ku/Tu, Kd = 0.075 Ku Tu, :attr:`arc.zn_tuning.UltimateGain.gains`);
    the other axis and Vf are kept. Written atomically (:func:`arc.gains_file.save_gains`)."""
    from arc.gains_file import design_inputs, save_gains

    design = design_inputs(scenario.gains)
    c1 = {k: list(v) for k, v in design["c1"].items()}
    for r in results:
        i = AXES.index(r.axis)
        kp, ki, kd = r.gains
        for key, value in (("Ku", r.Ku), ("Tu", r.Tu), ("Kp", kp), ("Ki", ki), ("Kd", kd)):
            c1[key][i] = float(value)
    design["c1"] = c1
    measured = "\n".join(
        f"  {r.axis}: Ku = {r.Ku:.5g} N/m, Tu = {r.Tu * 1e3:.4f} ms" for r in results
    )
    header = (
        f"Gains file written by 'python -m sim.batch.zn_experiment --scenario {scenario.name} --out'.\n"
        f"[c1]: Ziegler-Nichols (classic PID: Kp = 0.6 Ku, Ki = 1.2 Ku/Tu, Kd = 0.075 Ku Tu) from\n"
        f"the ultimate gain and period measured on the plant of {scenario.name}:\n{measured}\n"
        f"The other tables as in {_design_source(scenario.gains)} (docs/c1_tuning.md)."
    )
    return save_gains(path, design, header)


def _design_source(path: str | None) -> str:
    """How a header names the gains file the design inputs came from."""
    return "arc/params/gains.toml" if path is None else Path(path).name


def plot_ultimate(runs: list[StepRun], results: list[UltimateGain], path: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(len(runs), 1, figsize=(8, 2.8 * len(runs)), squeeze=False)
    for ax, trial, res in zip(axs[:, 0], runs, results, strict=True):
        i = AXES.index(trial.axis)
        ax.plot(trial.t * 1e3, trial.error[:, i] * 1e6, lw=1.0, label=f"tested axis {trial.axis}")
        ax.plot(trial.t * 1e3, trial.error[:, 1 - i] * 1e6, lw=0.8, label="held axis (PD)")
        ax.set_ylabel("x_ea - x_m (µm)")
        ax.set_title(
            f"axis {trial.axis}: P gain k = Ku = {res.Ku:.4g} N/m, Tu = {res.Tu * 1e3:.3f} ms, "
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
        prog="python -m sim.batch.zn_experiment",
        description="Ziegler-Nichols ultimate gain/period of C1 on the Set 1 plant, and the "
        "classic ZN PID gains (see docs/c1_tuning.md).",
    )
    p.add_argument(
        "--scenario",
        default="set1",
        metavar="NAME|FILE",
        help="the scenario whose pose, leg and plant the experiment runs on (default: set1)",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="FILE.toml",
        help="also write a gains file: the scenario's design inputs (its gains file, or the "
        "packaged one) with [c1] replaced by the measured Ku, Tu and ZN gains of the searched "
        "axes; read by --gains FILE (simulate, compare, tune) or a scenario's gains key",
    )
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--axis", choices=("x", "y", "both"), default="both")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--k0", type=float, default=5.0e5, help="first gain of the bracket, N/m")
    p.add_argument("--tol", type=float, default=0.01, help="relative bracket width in k")
    p.add_argument("--duration", type=float, default=0.3, help="simulated s per run")
    p.add_argument("--substeps", type=int, default=20, help="RK4 substeps per 1 ms sample")
    p.add_argument("--step", type=float, default=10.0, help="step of x_m on the tested axis, µm")
    p.add_argument("--plot", metavar="PNG", help="save the oscillation at Ku to this file")
    p.add_argument(
        "--serial",
        action="store_true",
        help="search the axes one after the other, in this process",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="search on the workers of an existing Dask scheduler, e.g. tcp://host:8786 "
        "(default: one local worker process per axis)",
    )
    p.add_argument(
        "--backend",
        default=None,
        help="backend of sim.run for every trial (default: native plant with the Python "
        "controller when the extension is built, else python)",
    )
    p.add_argument(
        "--check",
        type=float,
        metavar="SECONDS",
        help="then run FARC+C1+L1 on Set 1 this long with the ZN gains (the axis not searched "
        "keeps its gains from gains.toml)",
    )
    a = p.parse_args(argv)
    try:
        scenario = load_scenario(a.scenario)
        if a.out is not None:
            if a.out.exists() and not a.force:
                p.error(f"{a.out} exists; pass --force to replace it")
            check_can_write(a.out, "output file")  # before the search, not after it
    except ExodynError as exc:
        p.error(str(exc))
    axes = AXES if a.axis == "both" else (a.axis,)
    kw = {"k0": a.k0, "rel_tol": a.tol, "duration": a.duration, "log": True}
    jobs = [
        (
            ax,
            {
                **kw,
                "scenario": a.scenario,
                "substeps": a.substeps,
                "step": a.step * 1e-6,
                "backend": a.backend,
            },
        )
        for ax in axes
    ]
    # one engine task per axis (each search's trials follow each other): in this process with
    # --serial or one axis, else on local workers or the --scheduler's
    from sim.batch.engine import Engine, TaskFailure

    workers = 1 if a.serial or len(jobs) == 1 else len(jobs)
    try:
        with Engine(workers=workers, scheduler=a.scheduler) as engine:
            out = engine.run(_search, jobs)
    except ExodynError as exc:  # a scheduler that cannot be reached
        p.error(str(exc))
    failed = [r.message for r in out if isinstance(r, TaskFailure)]
    if failed:
        print(f"{p.prog}: error: {failed[0]}", file=sys.stderr)
        return 1
    results = [r for r, _ in out]
    if a.plot:
        plot_ultimate([run for _, run in out], results, a.plot)
    if a.out is not None:
        write_c1_gains(a.out, results, scenario)
        print(f"gains file: {a.out}", file=sys.stderr)
    check = None
    if a.check:
        c1 = load_design_inputs(scenario.gains)["c1"]
        gains = [list(c1["Kp"]), list(c1["Ki"]), list(c1["Kd"])]
        for r in results:
            for row, v in zip(gains, r.gains, strict=True):
                row[AXES.index(r.axis)] = v
        check = closed_loop_check(
            *(tuple(row) for row in gains), duration=a.check, scenario=a.scenario
        )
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
