"""The measurements of ``python -m benchmarks`` (docs/benchmarks.md).

Everything runs in one process, native and Python interleaved repeat by repeat, and each number
is the minimum over the repeats (the median is kept in the JSON): on a shared machine the
minimum is the least disturbed estimate of a cost, and a ratio of two numbers taken side by
side is far more stable than either number. Native pieces are timed inside C++
(``exodyn._native.Simulator.time_pieces`` / ``time_controller``, ``time_rigid_body``:
std::chrono over many calls), so no Python call overhead is in them; the Python pieces are
timed with ``time.perf_counter`` around a loop of calls and include the interpreter's call
overhead, which is part of what the reference costs.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from arc.base import Measurement
from arc.controller_set import CONTROLLER_NAMES, ControllerSet
from arc.regressor import ConstrainedRegressor
from sim import backends
from sim.loop import SIGNAL_NAMES, run_python
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.model.scenario import SCENARIO_NAMES, load_scenario
from sim.model.setup import build_setup

from . import report
from .output import checkout_root, default_out, json_default, out_folder
from .robots import dof_models, robots_dir

ROOT = checkout_root()
SET = "set1"
CONTROLLER = "farc-c2-l1"  # the full runs and the pieces
#: Controller sets timed one control step each: the paper's three first, then the variants.
CONTROLLERS = ("farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1") + tuple(
    c for c in CONTROLLER_NAMES if c not in ("farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1")
)
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
RIGID_BODY_ALGOS = ("crba", "nle", "gravity", "aba", "coriolis", "frame_jacobian")


@dataclasses.dataclass(frozen=True)
class Plan:
    """How much to measure (default or ``--quick``)."""

    quick: bool
    repeats: int  # interleaved repeats of the piece and controller timings
    native_calls: int  # calls per native piece per repeat (C++ timing)
    python_budget: float  # seconds per Python piece per repeat (sets its number of calls)
    full_duration: float  # s, the full runs (native and Python)
    native_full_repeats: int
    durations: tuple[float, ...]  # growth with duration (native)
    substeps: tuple[int, ...]  # growth with substeps (native)
    substeps_duration: float
    growth_repeats: int
    dof_repeats: int
    dof_budget: float  # seconds per algorithm per repeat (each side)


DEFAULT_PLAN = Plan(
    False, 5, 20000, 0.04, 20.0, 5, (2.0, 5.0, 10.0, 20.0), (5, 10, 20, 40), 5.0, 3, 3, 0.02
)
QUICK_PLAN = Plan(True, 3, 5000, 0.015, 2.0, 3, (0.5, 1.0, 2.0), (5, 10, 20, 40), 1.0, 2, 1, 0.008)


# ------------------------------------------------------------------------------ helpers
def _per_call(fn: Callable, args: Sequence[tuple], budget: float) -> float:
    """Seconds per call of ``fn(*a)`` cycling through ``args``, over about ``budget`` s."""
    t0 = time.perf_counter()
    k = 0
    while k < 5 or time.perf_counter() - t0 < 0.2 * budget:  # calibrate
        fn(*args[k % len(args)])
        k += 1
    est = (time.perf_counter() - t0) / k
    n = int(min(max(budget / max(est, 1e-9), 20), 2_000_000))
    seq = [args[i % len(args)] for i in range(n)]
    t0 = time.perf_counter()
    for a in seq:
        fn(*a)
    return (time.perf_counter() - t0) / n


class _Best:
    """Per key: every repeat's value; ``min`` and ``median`` of them."""

    def __init__(self) -> None:
        self.values: dict[str, list[float]] = {}

    def add(self, key: str, value: float) -> None:
        self.values.setdefault(key, []).append(float(value))

    def summary(self) -> dict[str, dict[str, float]]:
        return {
            k: {"min": min(v), "median": statistics.median(v), "repeats": len(v)}
            for k, v in self.values.items()
        }


def _pin_cpu(cpu: int | None) -> int | None:
    """Pin this process to one CPU (default: the last one allowed); None: not pinned."""
    if cpu is not None and cpu < 0:
        return None
    if not hasattr(os, "sched_setaffinity"):
        return None
    allowed = sorted(os.sched_getaffinity(0))
    target = allowed[-1] if cpu is None else cpu
    os.sched_setaffinity(0, {target})
    return target


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _git() -> dict:
    def git(*a: str) -> str:
        return subprocess.run(
            ["git", *a], cwd=ROOT, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain"))}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def _environment(native, pinned: int | None) -> dict:
    return {
        "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M:%S"),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "native_build": {k: v for k, v in native.build_info().items()},
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "pinned_cpu": pinned,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "load_average_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "git": _git(),
    }


def _scenario(duration: float, substeps: int | None = None):
    sc = load_scenario(SET).with_duration(duration)
    if substeps is not None:
        sc = dataclasses.replace(sc, substeps=substeps)
    return sc


def _n_evaluations(sc, result) -> int:
    """Plant evaluations of one run: the integrator's (``meta.integrator_stats``) plus one
    measurement per sample."""
    n_steps = int(round(sc.duration / sc.dt))
    return int(result.meta["integrator_stats"]["evaluations"]) + n_steps + 1


def _say(msg: str) -> None:
    print(msg, flush=True)


# ------------------------------------------------------------------------------ pieces
def _sample_states(native, setup, k: int = 64, duration: float = 0.5):
    """k (t, state, u) triples along a native Set 1 run (states the loop really visits)."""
    sim = native.Simulator(backends.native_config(setup))
    per = max(1, int(round(duration / setup.scenario.dt)) // k)
    ts, xs, us = [], [], []
    for _ in range(k):
        r = sim.run(per)
        if r["status"] != "running":
            break
        i = int(r["iterations"])
        ts.append(i * setup.scenario.dt)
        xs.append(np.array(sim.state()))
        us.append(np.array(sim.logs()["u"][-1]))
    return np.array(ts), np.array(xs), np.array(us)


def measure_pieces(native, plan: Plan) -> dict:
    """Each piece of one plant derivative (and the regressor), Python and C++, interleaved."""
    setup = build_setup(_scenario(1.0), CONTROLLER)
    ts, xs, us = _sample_states(native, setup)
    sim = native.Simulator(backends.native_config(setup))
    plant, leg = setup.plant, setup.plant.leg
    model, data, fid = leg.model, leg.data, leg.frame_id
    hip = model.getJointId("hip")
    reg = ConstrainedRegressor(setup.nominal_leg)
    tau_act, force = np.array([60.0, -40.0]), np.array([1.0, -1.0])
    qs, dqs, xes = [], [], []
    for t, x in zip(ts, xs, strict=True):
        xz, dxz, _ = plant.posture.evaluate(t)
        x_e, dx_e = np.array([x[2], x[3], xz[0]]), np.array([x[4], x[5], dxz[0]])
        q = leg.inverse_kinematics_unchecked(x_e)
        qs.append(q)
        dqs.append(np.linalg.solve(leg.jacobian(q), dx_e))
        xes.append(x_e)
    qd = list(zip(qs, dqs, strict=True))

    def floor_reference(q, dq):  # the Pinocchio calls of one Python derivative
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, fid, LWA)
        pin.crba(model, data, q)
        pin.computeCoriolisMatrix(model, data, q, dq)
        pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, fid, LWA)
        pin.getFrameJacobianTimeVariation(model, data, fid, LWA)

    def floor_native_calls(q, dq):  # the native derivative's calls, through the bindings
        pin.computeJointJacobians(model, data, q)
        pin.getFrameJacobian(model, data, fid, LWA)
        pin.crba(model, data, q)
        pin.nonLinearEffects(model, data, q, dq)
        data.a[hip] = data.a_gf[hip] + data.oMi[hip].actInv(model.gravity)
        pin.getFrameClassicalAcceleration(model, data, fid, LWA)

    def regressor(q, dq):
        dx_r = (leg.jacobian(q) @ dq)[:2]
        return reg.evaluate(q, dq, dx_r, np.array([0.1, -0.1]))

    python_pieces: dict[str, tuple[Callable, list[tuple]]] = {
        "ik": (leg.inverse_kinematics_unchecked, [(x,) for x in xes]),
        "crba": (lambda q, dq: pin.crba(model, data, q), qd),
        "coriolis": (lambda q, dq: pin.computeCoriolisMatrix(model, data, q, dq), qd),
        "gravity": (lambda q, dq: pin.computeGeneralizedGravity(model, data, q), qd),
        "nle": (lambda q, dq: pin.nonLinearEffects(model, data, q, dq), qd),
        "jacobian": (lambda q, dq: leg.jacobian(q), qd),
        "jacobian_dot": (leg.jacobian_and_rate_unchecked, qd),
        "floor": (floor_native_calls, qd),
        "floor_reference": (floor_reference, qd),
        "projection": (leg.constrained_dynamics_unchecked, qd),
        "constrained_acc_reference": (
            lambda q, dq: leg.constrained_acceleration_unchecked(q, dq, tau_act, force, 0.0),
            qd,
        ),
        "derivative_reference": (plant.evaluate_unchecked, list(zip(ts, xs, us, strict=True))),
        "regressor": (regressor, qd),
    }
    via = list(zip(ts, xs, us, strict=True))
    best = _Best()
    for rep in range(plan.repeats):
        _say(f"  pieces: repeat {rep + 1}/{plan.repeats}")
        for key, value in sim.time_pieces(ts, xs, us, plan.native_calls).items():
            if key not in ("n", "sink"):
                best.add(f"native.{key}", value)
        best.add(
            "native.derivative_via_python", _per_call(sim.derivatives, via, plan.python_budget)
        )
        for key, (fn, args) in python_pieces.items():
            best.add(f"python.{key}", _per_call(fn, args, plan.python_budget))
    return {"states": len(ts), "native_calls": plan.native_calls, "times": best.summary()}


# ------------------------------------------------------------------------------ controllers
def _recorded_measurements(native, controller: str, duration: float = 0.3):
    """Noise-free measurements of a native Set 1 run (equal to the logged outputs)."""
    setup = build_setup(_scenario(duration), controller)
    res = backends.run_native(setup)
    s = res.signals
    rows = np.column_stack([s["t"], s["F_hm"], s["tau_ez"], s["q"], s["dq"], s["P1"], s["P2"]])
    return setup, rows


def measure_controllers(native, plan: Plan) -> dict:
    """One ControllerSet.step per controller set, Python and C++, interleaved."""
    out = {}
    for name in CONTROLLERS:
        setup, rows = _recorded_measurements(native, name)
        sim = native.Simulator(backends.native_config(setup))
        ms = [
            Measurement(
                r[0],
                r[1:3].copy(),
                float(r[3]),
                r[4:7].copy(),
                r[7:10].copy(),
                r[10:12].copy(),
                r[12:14].copy(),
            )
            for r in rows
        ]
        best = _Best()
        for _ in range(plan.repeats):
            best.add("native", sim.time_controller(rows, 3 if plan.quick else 10))
            ctrl = ControllerSet(
                name,
                setup.nominal_leg,
                setup.nominal_hydraulics,
                setup.interface,
                setup.gains,
                setup.scenario.dt,
            )
            ctrl.initialise(ms[0])
            t0 = time.perf_counter()
            for m in ms[1:]:
                ctrl.step(m)
            best.add("python", (time.perf_counter() - t0) / (len(ms) - 1))
        out[name] = best.summary()
        _say(
            f"  controller {name}: python {out[name]['python']['min'] * 1e6:.1f} us, "
            f"native {out[name]['native']['min'] * 1e6:.2f} us"
        )
    return out


# ------------------------------------------------------------------------------ full runs
def _agreement(ref, nat) -> float:
    """Worst max|native - python| / peak over the main logged signals."""
    worst = 0.0
    for name in ("x_e", "q", "P1", "P2", "F_hm", "u"):
        a, b = ref.signals[name], nat.signals[name]
        worst = max(worst, float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300)))
    return worst


def _timed_run(
    backend: str, sc, integrator: str = DEFAULT_INTEGRATOR, controller: str = CONTROLLER
) -> tuple[dict, object]:
    setup = build_setup(sc, controller)
    t0 = time.perf_counter()
    if backend == "python":
        res = run_python(setup, integrator=integrator)
    else:
        res = backends.run_native(setup, integrator=integrator)
    end_to_end = time.perf_counter() - t0
    assert res.status == "complete", res.meta["message"]
    loop = float(res.meta["wall_time"])
    n_eval = _n_evaluations(sc, res)
    return {
        "backend": backend,
        "integrator": integrator,
        "scenario": sc.name,
        "controller": controller,
        "duration": sc.duration,
        "substeps": sc.substeps,
        "evaluations_per_second": n_eval / sc.duration,
        "loop_wall": loop,
        "end_to_end_wall": end_to_end,
        "real_time_factor": sc.duration / loop,
        "evaluations": n_eval,
        "per_evaluation": loop / n_eval,
    }, res


def measure_full_runs(plan: Plan) -> dict:
    """Set 1, FARC+C2+L1, native several times around one Python run of the same duration
    (both with the default integrator), and native with fixed-step rk4 interleaved with the
    native default runs."""
    sc = _scenario(plan.full_duration)
    native_runs, python_runs, rk4_runs = [], [], []
    before = plan.native_full_repeats - plan.native_full_repeats // 2
    nat_res = None

    def native_pair(i: int):
        r, res = _timed_run("native", sc)
        native_runs.append(r)
        q, _ = _timed_run("native", sc, integrator="rk4")
        rk4_runs.append(q)
        _say(
            f"  native {sc.duration:g} s run {i + 1}: {DEFAULT_INTEGRATOR} "
            f"{r['loop_wall']:.3f} s, rk4 {q['loop_wall']:.3f} s"
        )
        return res

    for i in range(before):
        nat_res = native_pair(i)
    _say(f"  python {sc.duration:g} s run (the reference; this takes a while) ...")
    r, py_res = _timed_run("python", sc)
    python_runs.append(r)
    _say(f"  python {sc.duration:g} s run: {r['loop_wall']:.1f} s")
    for i in range(before, plan.native_full_repeats):
        nat_res = native_pair(i)
    nat_loop = [r["loop_wall"] for r in native_runs]
    nat_e2e = [r["end_to_end_wall"] for r in native_runs]
    py = python_runs[0]
    return {
        "duration": sc.duration,
        "controller": CONTROLLER,
        "integrator": DEFAULT_INTEGRATOR,
        "native": native_runs,
        "native_rk4": rk4_runs,
        "python": python_runs,
        "native_rk4_loop_median": statistics.median(r["loop_wall"] for r in rk4_runs),
        "native_loop_min": min(nat_loop),
        "native_loop_median": statistics.median(nat_loop),
        "native_end_to_end_min": min(nat_e2e),
        "native_end_to_end_median": statistics.median(nat_e2e),
        "ratio_loop_median": py["loop_wall"] / statistics.median(nat_loop),
        "ratio_loop_min": py["loop_wall"] / min(nat_loop),
        "ratio_end_to_end_median": py["end_to_end_wall"] / statistics.median(nat_e2e),
        "agreement": _agreement(py_res, nat_res),
        "signals": list(SIGNAL_NAMES),
    }


def measure_sets(plan: Plan) -> dict:
    """Real-time factor of every packaged scenario (native, the default integrator and rk4,
    FARC+C2+L1, the full-run duration; the best of the growth repeats)."""
    rows = []
    for name in SCENARIO_NAMES:
        sc = load_scenario(name).with_duration(plan.full_duration)
        for integ in (DEFAULT_INTEGRATOR, "rk4"):
            runs = [
                _timed_run("native", sc, integrator=integ)[0] for _ in range(plan.growth_repeats)
            ]
            best = min(runs, key=lambda r: r["loop_wall"])
            rows.append(best)
            _say(
                f"  {name} {integ}: {best['loop_wall']:.3f} s "
                f"({best['real_time_factor']:.1f}x real time)"
            )
    return {"runs": rows}


def measure_growth(plan: Plan) -> dict:
    """Native loop cost against the duration (default integrator) and against the substeps
    (fixed-step rk4)."""
    by_duration, by_substeps = [], []
    for d in plan.durations:
        runs = [_timed_run("native", _scenario(d))[0] for _ in range(plan.growth_repeats)]
        best = min(runs, key=lambda r: r["loop_wall"])
        by_duration.append(best)
        _say(f"  native {d:g} s: {best['loop_wall']:.3f} s")
    for n in plan.substeps:
        sc = _scenario(plan.substeps_duration, n)
        runs = [_timed_run("native", sc, integrator="rk4")[0] for _ in range(plan.growth_repeats)]
        best = min(runs, key=lambda r: r["loop_wall"])
        by_substeps.append(best)
        _say(f"  native {sc.duration:g} s, {n} substeps: {best['loop_wall']:.3f} s")
    return {"by_duration": by_duration, "by_substeps": by_substeps}


# ------------------------------------------------------------------------------ DOF scaling
def _rigid_body_calls(model, data, q, v, tau, fid) -> dict[str, Callable]:
    """The Python-binding calls timed against ``exodyn._native.time_rigid_body``."""
    return {
        "crba": lambda: pin.crba(model, data, q),
        "nle": lambda: pin.nonLinearEffects(model, data, q, v),
        "gravity": lambda: pin.computeGeneralizedGravity(model, data, q),
        "aba": lambda: pin.aba(model, data, q, v, tau),
        "coriolis": lambda: pin.computeCoriolisMatrix(model, data, q, v),
        "frame_jacobian": lambda: pin.computeFrameJacobian(model, data, q, fid, LWA),
    }


def measure_dof(native, plan: Plan) -> dict:
    """Pinocchio's rigid-body algorithms on models from 2 to 44 DOF, C++ and Python."""
    rows, skipped = [], []
    robots = robots_dir()
    for name, path in dof_models():
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # noqa: BLE001 - a model the parser cannot read is skipped
            skipped.append({"model": name, "reason": str(exc)})
            continue
        data = model.createData()
        rng = np.random.default_rng(model.nv)
        q = pin.integrate(model, pin.neutral(model), rng.normal(scale=0.3, size=model.nv))
        v = rng.normal(size=model.nv)
        tau = rng.normal(size=model.nv)
        # the frame Jacobian of the longest chain: the last frame on the deepest joint
        deepest = max(range(model.njoints), key=lambda j: (len(model.supports[j]), j))
        fid = max(i for i, f in enumerate(model.frames) if f.parentJoint == deepest)
        frame = model.frames[fid].name
        fid = model.getFrameId(frame)
        py = _rigid_body_calls(model, data, q, v, tau, fid)
        est = native.time_rigid_body(str(path), q, v, tau, frame, 20)
        n = int(min(max(plan.dof_budget / max(est[a] for a in RIGID_BODY_ALGOS), 50), 200000))
        best = _Best()
        for _ in range(plan.dof_repeats):
            cpp = native.time_rigid_body(str(path), q, v, tau, frame, n)
            for a in RIGID_BODY_ALGOS:
                best.add(f"native.{a}", cpp[a])
                best.add(f"python.{a}", _per_call(py[a], [()], plan.dof_budget))
        rel = str(path.relative_to(robots)) if robots and path.is_relative_to(robots) else path.name
        rows.append(
            {
                "model": name,
                "file": rel,
                "nq": model.nq,
                "nv": model.nv,
                "njoints": model.njoints,
                "nframes": model.nframes,
                "frame": frame,
                "frame_depth": len(model.supports[model.frames[fid].parentJoint]) - 1,
                "native_calls": n,
                "times": best.summary(),
            }
        )
        _say(
            f"  {name}: nv = {model.nv}, nle C++ {best.summary()['native.nle']['min'] * 1e6:.2f} us"
        )
    rows.sort(key=lambda r: (r["nv"], r["nq"], r["model"]))
    return {"models": rows, "skipped": skipped, "robots_dir": str(robots) if robots else None}


# ------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Cost of the dynamics and of the step loop, native against Python "
        "(docs/benchmarks.md). Writes latest.md and latest.json.",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="about half a minute: 2 s full runs (native and Python), fewer repeats",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help=f"output folder (default {default_out()}, outside the source tree; with --readme "
        "the checkout's benchmarks/results)",
    )
    ap.add_argument(
        "--cpu",
        type=int,
        default=None,
        help="pin to this CPU (default: the last allowed one; -1: do not pin)",
    )
    ap.add_argument(
        "--readme",
        action="store_true",
        help="the maintainers' refresh: write the checkout's benchmarks/results (unless --out) "
        "and replace the table of README.md's Benchmarks section",
    )
    args = ap.parse_args(argv)
    args.out = out_folder(args.out, args.readme)
    plan = QUICK_PLAN if args.quick else DEFAULT_PLAN
    native = backends.load_native()
    if not (hasattr(native.Simulator, "time_pieces") and hasattr(native, "time_rigid_body")):
        raise SystemExit(
            "exodyn._native was built from older sources (no Simulator.time_pieces / "
            "time_rigid_body): rebuild it (docs/native_build.md)"
        )
    pinned = _pin_cpu(args.cpu)
    results: dict = {"plan": dataclasses.asdict(plan), "environment": _environment(native, pinned)}
    t_start = time.perf_counter()
    _say(
        f"benchmarks ({'quick' if plan.quick else 'full'}), pinned to CPU {pinned}, "
        f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}"
    )
    _say("pieces of one plant derivative ...")
    results["pieces"] = measure_pieces(native, plan)
    _say("control steps ...")
    results["controllers"] = measure_controllers(native, plan)
    _say("full runs ...")
    results["full_runs"] = measure_full_runs(plan)
    _say("packaged scenarios ...")
    results["sets"] = measure_sets(plan)
    _say("growth with duration and substeps ...")
    results["growth"] = measure_growth(plan)
    _say("rigid-body scaling with the degrees of freedom ...")
    results["dof"] = measure_dof(native, plan)
    results["targets"] = report.targets(results)
    env = results["environment"]
    env["load_average_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    env["benchmark_wall"] = time.perf_counter() - t_start
    args.out.mkdir(parents=True, exist_ok=True)
    md = report.markdown(results)
    (args.out / "latest.json").write_text(json.dumps(results, indent=1, default=json_default))
    (args.out / "latest.md").write_text(md)
    _say(f"wrote {args.out / 'latest.md'} and {args.out / 'latest.json'}")
    if args.readme:
        report.update_readme(ROOT / "README.md", results)
        _say("updated README.md (Benchmarks section)")
    _say("")
    _say(report.summary_table(results))
    return 0
