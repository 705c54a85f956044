"""Markdown tables of a benchmark run (``latest.md``) and the README's Benchmarks section."""

from __future__ import annotations

from pathlib import Path

from sim.loop.integrator import DEFAULT_INTEGRATOR

README_START = "<!-- benchmarks:start (python -m benchmarks --readme rewrites this part) -->"
README_END = "<!-- benchmarks:end -->"

#: (key, label, Python reference, native) of the pieces table, in order.
PIECES = (
    (
        "ik",
        "inverse kinematics (analytic)",
        "`StanceLeg.inverse_kinematics_unchecked`",
        "`Leg::ik`",
    ),
    ("crba", "M: `crba`", "`pin.crba`", "`crba`"),
    ("coriolis", "C: `computeCoriolisMatrix`", "binding", "C++"),
    ("gravity", "G: `computeGeneralizedGravity`", "binding", "C++"),
    ("nle", "C dq + G: `nonLinearEffects`", "binding", "C++"),
    ("jacobian", "J: joint Jacobians + frame Jacobian", "`StanceLeg.jacobian`", "`Leg::jacobian`"),
    (
        "jacobian_dot",
        "J and dJ/dt (time-variation pass)",
        "`StanceLeg.jacobian_and_rate_unchecked`",
        "`Leg::kin`",
    ),
    (
        "projection",
        "constrained projection, Eq. 3/7 (M_x, C_x, G_x, B_x, B_ea)",
        "`StanceLeg.constrained_dynamics_unchecked`",
        "`Leg::cartesian`",
    ),
    (
        "constrained_acc_reference",
        "Eq. 7 solved (ddx_ea, tau_ez), reference order",
        "`StanceLeg.constrained_acceleration_unchecked`",
        "`constrained_acc_reference`",
    ),
    (
        "constrained_acc",
        "Eq. 7 solved, native order (J, M, nle, drift)",
        "`StanceLeg.constrained_acceleration_unchecked`",
        "`Leg::constrained_acc`",
    ),
    (
        "derivative_reference",
        "one plant derivative, reference order",
        "`Plant.evaluate_unchecked`",
        "`Plant::evaluate`",
    ),
    (
        "derivative",
        "one plant derivative (what the native loop runs)",
        "`Plant.evaluate_unchecked`",
        "`Plant::evaluate`",
    ),
    (
        "derivative_via_python",
        "one plant derivative called from Python (nanobind)",
        "`Plant.evaluate_unchecked`",
        "`Simulator.derivatives`",
    ),
    (
        "regressor",
        "regressor f0, Y, Y_B (Python: 5 x M, C, G; native: one pass)",
        "`ConstrainedRegressor.evaluate`",
        "`Regressor::evaluate`",
    ),
    (
        "regressor_reference",
        "regressor, the former native path (5 x M, C, G)",
        "",
        "`Regressor::evaluate_reference`",
    ),
    ("floor_reference", "floor: the Pinocchio calls of a reference derivative", "bindings", "C++"),
    ("floor", "floor: the Pinocchio calls of a native derivative", "bindings", "C++"),
)


def _us(seconds: float | None, digits: int = 2) -> str:
    if seconds is None:
        return ""
    return f"{seconds * 1e6:.{digits}f}"


def _ratio(a: float | None, b: float | None) -> str:
    if a is None or b is None or b == 0:
        return ""
    return f"{a / b:.0f}" if a / b >= 10 else f"{a / b:.1f}"


def _t(results: dict, side: str, key: str) -> float | None:
    v = results["pieces"]["times"].get(f"{side}.{key}")
    return None if v is None else v["min"]


def summary_table(results: dict) -> str:
    """The targets of issues 5 and 12 and the headline numbers."""
    tg, full, env = results["targets"], results["full_runs"], results["environment"]
    pieces = results["pieces"]["times"]
    ok = {True: "met", False: "**not met**"}
    d = full["duration"]
    py = full["python"][0]
    twenty = tg["twenty_second_run"]
    rows = [
        "| target | measured | goal | |",
        "| --- | --- | --- | --- |",
        f"| 20 s Set 1 FARC+C2+L1 run, native {full['integrator']}, one core (loop wall) | "
        f"**{twenty['value']:.3f} s** ({20.0 / twenty['value']:.0f}x real time)"
        + ("" if twenty["measured"] else f" (scaled from {d:g} s)")
        + f" | <= 0.4 s (50x) | {ok[twenty['met']]} |",
    ]
    for key, label in (("c2_step", "FARC+C2+L1"), ("c3_step", "FSMC+C3+L1")):
        if key in tg:
            rows.append(
                f"| native {label} controller step (C++ timing) | "
                f"**{tg[key]['value'] * 1e6:.2f} us** | <= 3 us | {ok[tg[key]['met']]} |"
            )
    rows += [
        f"| native vs Python, full {d:g} s Set 1 run (loop wall, Python / native median) | "
        f"**{tg['ratio']['value']:.0f}x** ({py['loop_wall']:.1f} s / "
        f"{full['native_loop_median']:.3f} s) | >= 100x | {ok[tg['ratio']['met']]} |",
        f"| one plant derivative / its Pinocchio floor (both in C++) | "
        f"**{tg['derivative_over_floor']['value']:.2f}** "
        f"({pieces['native.derivative']['min'] * 1e9:.0f} ns / "
        f"{pieces['native.floor']['min'] * 1e9:.0f} ns) | <= 2 | "
        f"{ok[tg['derivative_over_floor']['met']]} |",
    ]
    nat = min(full["native"], key=lambda r: r["loop_wall"])
    rk4 = min(full["native_rk4"], key=lambda r: r["loop_wall"])
    rows.append("")
    rows.append(
        f"Full run, side by side: {full['integrator']} {full['native_loop_median']:.3f} s "
        f"({d / full['native_loop_median']:.0f}x real time, "
        f"{nat['evaluations_per_second']:,.0f} plant evaluations per simulated second) against "
        f"rk4 with {rk4['substeps']} substeps {full['native_rk4_loop_median']:.3f} s "
        f"({d / full['native_rk4_loop_median']:.0f}x, {rk4['evaluations_per_second']:,.0f} "
        f"evaluations/s) (medians); Python {d / py['loop_wall']:.3f}x real time; native and "
        f"Python agree to {full['agreement']:.1e} of each signal's peak. Machine: "
        f"{env['cpu_model']}, {env['cpu_count']} CPUs, pinned to CPU {env['pinned_cpu']}, load "
        f"average {env['load_average_start'][0]:.2f} at the start, {env['date_utc']} UTC."
    )
    return "\n".join(rows)


def pieces_table(results: dict) -> str:
    rows = [
        "| piece | Python reference | native | Python (us) | native (us) | ratio |",
        "| --- | --- | --- | ---: | ---: | ---: |",
    ]
    for key, label, py_name, nat_name in PIECES:
        # the native-order rows are compared with the reference's own function
        py_key = {
            "constrained_acc": "constrained_acc_reference",
            "derivative": "derivative_reference",
            "derivative_via_python": "derivative_reference",
        }.get(key, key)
        py = _t(results, "python", py_key)
        nat = _t(results, "native", key)
        rows.append(
            f"| {label} | {py_name} | {nat_name} | {_us(py)} | {_us(nat, 3)} | {_ratio(py, nat)} |"
        )
    return "\n".join(rows)


def floor_table(results: dict) -> str:
    t = lambda s, k: _t(results, s, k)  # noqa: E731
    rows = [
        "| derivative | its Pinocchio floor | derivative (us) | floor (us) | derivative / floor |",
        "| --- | --- | ---: | ---: | ---: |",
        f"| native (loop's order) | C++: computeJointJacobians, getFrameJacobian, crba, "
        f"nonLinearEffects, getFrameClassicalAcceleration | {_us(t('native', 'derivative'), 3)} | "
        f"{_us(t('native', 'floor'), 3)} | "
        f"{t('native', 'derivative') / t('native', 'floor'):.2f} |",
        f"| native, reference order | C++: the reference's 10 calls | "
        f"{_us(t('native', 'derivative_reference'), 3)} | {_us(t('native', 'floor_reference'), 3)} | "
        f"{t('native', 'derivative_reference') / t('native', 'floor_reference'):.2f} |",
        f"| Python reference | bindings: the same 10 calls | "
        f"{_us(t('python', 'derivative_reference'))} | {_us(t('python', 'floor_reference'))} | "
        f"{t('python', 'derivative_reference') / t('python', 'floor_reference'):.2f} |",
    ]
    return "\n".join(rows)


def controllers_table(results: dict) -> str:
    rows = [
        "| controller set | Python (us) | native (us) | ratio |",
        "| --- | ---: | ---: | ---: |",
    ]
    for name, v in results["controllers"].items():
        py, nat = v["python"]["min"], v["native"]["min"]
        rows.append(f"| {name} | {_us(py, 1)} | {_us(nat, 2)} | {_ratio(py, nat)} |")
    return "\n".join(rows)


def _run_row(r: dict) -> str:
    return (
        f"| {r['backend']} | {r.get('integrator', 'rk4')} | {r['duration']:g} s | "
        f"{r['loop_wall']:.3f} | {r['end_to_end_wall']:.3f} | {r['real_time_factor']:.3g} | "
        f"{r['evaluations_per_second']:,.0f} | {r['per_evaluation'] * 1e9:,.0f} |"
    )


RUN_HEAD = (
    "| backend | integrator | run | loop wall (s) | end to end (s) | real-time factor "
    "| plant evaluations per simulated s | loop wall per evaluation (ns) |\n"
    "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"
)


def full_runs_table(results: dict) -> str:
    full = results["full_runs"]
    rows = [RUN_HEAD]
    for r in full["python"] + full["native"] + full.get("native_rk4", []):
        rows.append(_run_row(r))
    rows.append("")
    rows.append(
        f"Python / native, loop: {full['ratio_loop_median']:.0f}x against the native median "
        f"({full['ratio_loop_min']:.0f}x against its best), end to end "
        f"{full['ratio_end_to_end_median']:.0f}x. The loop wall per evaluation includes the "
        f"controller step, the measurement and the logging of each period."
    )
    return "\n".join(rows)


def sets_table(results: dict) -> str:
    if "sets" not in results:
        return "(not measured)"
    head, sep = RUN_HEAD.split("\n")
    rows = ["| scenario " + head, "| --- " + sep]
    for r in results["sets"]["runs"]:
        rows.append(f"| {r['scenario']} " + _run_row(r))
    return "\n".join(rows)


def growth_tables(results: dict) -> str:
    g = results["growth"]
    rows = [
        "| duration (s) | loop wall (s) | real-time factor | per period (us) | per evaluation (ns) |",
        "| ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in g["by_duration"]:
        periods = r["duration"] / 1e-3
        rows.append(
            f"| {r['duration']:g} | {r['loop_wall']:.3f} | {r['real_time_factor']:.2f} | "
            f"{r['loop_wall'] / periods * 1e6:.1f} | {r['per_evaluation'] * 1e9:.0f} |"
        )
    rows += [
        "",
        "| substeps | run (s) | loop wall (s) | real-time factor | per period (us) | per evaluation (ns) |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in g["by_substeps"]:
        periods = r["duration"] / 1e-3
        rows.append(
            f"| {r['substeps']} | {r['duration']:g} | {r['loop_wall']:.3f} | "
            f"{r['real_time_factor']:.2f} | {r['loop_wall'] / periods * 1e6:.1f} | "
            f"{r['per_evaluation'] * 1e9:.0f} |"
        )
    return "\n".join(rows)


def dof_table(results: dict) -> str:
    if "dof" not in results:
        return "(not measured)"
    algos = (
        ("crba", "M (crba)"),
        ("nle", "nle (RNEA)"),
        ("gravity", "G"),
        ("aba", "ABA"),
        ("coriolis", "C (Coriolis)"),
        ("frame_jacobian", "frame J"),
    )
    head = "| model | nq | nv | " + " | ".join(f"{a} C++ / Py (us)" for _, a in algos)
    head += " | frame depth | nle C++ per DOF (ns) |"
    rows = [head, "| --- | ---: | ---: | " + " | ".join("---:" for _ in algos) + " | ---: | ---: |"]
    for m in results["dof"]["models"]:
        t = m["times"]
        cells = []
        for key, _ in algos:
            c, p = t[f"native.{key}"]["min"], t[f"python.{key}"]["min"]
            cells.append(f"{_us(c, 3)} / {_us(p, 2)}")
        per = t["native.nle"]["min"] / m["nv"] * 1e9
        rows.append(
            f"| {m['model']} | {m['nq']} | {m['nv']} | "
            + " | ".join(cells)
            + f" | {m['frame_depth']} | {per:.0f} |"
        )
    for s in results["dof"]["skipped"]:
        rows.append(f"\nskipped {s['model']}: {s['reason']}")
    return "\n".join(rows)


def markdown(results: dict) -> str:
    env = results["environment"]
    plan = results["plan"]
    git = env["git"]
    mode = "--quick" if plan["quick"] else "default"
    parts = [
        "# exodyn benchmarks: latest run",
        "",
        f"`python -m benchmarks` ({mode} mode), {env['date_utc']} UTC, commit "
        f"`{(git['commit'] or 'unknown')[:12]}`{' (with local changes)' if git['dirty'] else ''}. "
        f"{env['cpu_model']}, {env['cpu_count']} CPUs, pinned to CPU {env['pinned_cpu']} (the "
        f"loop is single-threaded), OPENBLAS_NUM_THREADS={env['blas_threads']}, load average "
        f"{' / '.join(f'{x:.2f}' for x in env['load_average_start'])} at the start, "
        f"{' / '.join(f'{x:.2f}' for x in env['load_average_end'])} at the end; Python "
        f"{env['python']}, NumPy {env['numpy']}, pin {env['pinocchio']}, extension built with "
        f"{env['native_build'].get('compiler')}. The whole benchmark took "
        f"{env['benchmark_wall']:.0f} s. How it is measured: docs/benchmarks.md.",
        "",
        "## Targets",
        "",
        summary_table(results),
        "",
        f"## Cost of each piece (Set 1 states, minimum over {plan['repeats']} interleaved repeats)",
        "",
        "Native pieces are timed inside C++ (std::chrono over "
        f"{results['pieces']['native_calls']:,} calls cycling through "
        f"{results['pieces']['states']} states of a Set 1 run); Python pieces with perf_counter "
        "around a loop of calls (interpreter call overhead included: it is part of the "
        "reference's cost). Ratio = Python / native.",
        "",
        pieces_table(results),
        "",
        "## The floor",
        "",
        floor_table(results),
        "",
        "## One control step",
        "",
        "Each set stepped through the recorded measurements of a 0.3 s native run of it "
        "(re-initialised on the first).",
        "",
        controllers_table(results),
        "",
        f"## Full runs (Set 1, {results['full_runs']['controller']})",
        "",
        "Loop wall: the step loop alone (`result.meta['wall_time']`); end to end: "
        "`build_setup` + the backend's run + the result, as `simulate()` costs it. "
        + ("In --quick mode both backends run 2 s, not 20 s. " if plan["quick"] else ""),
        "",
        full_runs_table(results),
        "",
        "## Every packaged scenario (native, FARC+C2+L1)",
        "",
        sets_table(results),
        "",
        "## Growth (native; duration: the default integrator, substeps: rk4)",
        "",
        growth_tables(results),
        "",
        "## Rigid-body scaling with the degrees of freedom",
        "",
        "Pinocchio on example-robot-data's models (`pinocchio.buildModelFromUrdf`, no "
        "free-flyer: nq, nv as built) and the exodyn leg, at a random configuration; C++ "
        "timing of libpinocchio_default against the Python bindings, sorted by nv. frame J: "
        "`computeFrameJacobian` (LOCAL_WORLD_ALIGNED) of a frame at the end of the longest "
        "chain (its depth: joints on its support). The last column is the RNEA cost per "
        "degree of freedom (RNEA, ABA and gravity are O(n); CRBA and the Coriolis matrix "
        "O(n d), d the depth of the tree).",
        "",
        dof_table(results),
        "",
    ]
    return "\n".join(parts)


def readme_section(results: dict) -> str:
    return "\n".join(
        [
            README_START,
            "",
            summary_table(results),
            "",
            README_END,
        ]
    )


def update_readme(path: Path, results: dict) -> None:
    """Replace the marked part of README.md's Benchmarks section (append the section if the
    README has none)."""
    text = path.read_text(encoding="utf-8")
    section = readme_section(results)
    if README_START in text and README_END in text:
        head, rest = text.split(README_START, 1)
        _, tail = rest.split(README_END, 1)
        text = head + section + tail
    else:
        text = text.rstrip("\n") + "\n\n" + README_INTRO + "\n" + section + "\n"
    path.write_text(text, encoding="utf-8")


README_INTRO = """## Benchmarks

```bash
python -m benchmarks            # ~5 min (one full 20 s Python run); --quick: ~1 min, 2 s runs
python -m benchmarks --readme   # the same, and refresh the targets table below
exodyn-bench --quick            # the same command, installed with the package
```

Cost of each piece of the dynamics in both backends, native against Python side by side in one
process (ratios), the Pinocchio floor of one plant derivative, the control steps, full runs
(real-time factor, growth with duration and substeps) and Pinocchio's scaling with the degrees
of freedom on example-robot-data's models. All tables: `benchmarks/results/latest.md` (numbers:
`latest.json`); how it is measured: [docs/benchmarks.md](docs/benchmarks.md). Not part of the
tests: the machines are shared and noisy. The targets of the latest run:
"""


def targets(results: dict) -> dict:
    """The targets of issues 5 and 12 and whether this run meets them."""
    full = results["full_runs"]
    pieces = results["pieces"]["times"]
    deriv, floor = pieces["native.derivative"]["min"], pieces["native.floor"]["min"]
    measured = full["duration"] >= 20.0
    loop = full["native_loop_median"] * 20.0 / full["duration"]
    ctl = results["controllers"]
    out = {
        "ratio": {
            "value": full["ratio_loop_median"],
            "target": 100.0,
            "met": full["ratio_loop_median"] >= 100.0,
            "what": f"Python / native loop wall time, full {full['duration']:g} s Set 1 run "
            f"({DEFAULT_INTEGRATOR} on both)",
        },
        "twenty_second_run": {
            "value": loop,
            "target": 0.4,
            "met": loop <= 0.4,
            "measured": measured,
            "what": f"loop wall time of a 20 s Set 1 FARC+C2+L1 run (native, {DEFAULT_INTEGRATOR}"
            ", one core; 0.4 s = 50x real time)",
        },
        "derivative_over_floor": {
            "value": deriv / floor,
            "target": 2.0,
            "met": deriv / floor <= 2.0,
            "what": "one native plant derivative / its Pinocchio calls (both timed in C++)",
        },
    }
    for name, key in (("farc-c2-l1", "c2_step"), ("fsmc-c3-l1", "c3_step")):
        if name in ctl:
            v = ctl[name]["native"]["min"]
            out[key] = {
                "value": v,
                "target": 3e-6,
                "met": v <= 3e-6,
                "what": f"one native {name} controller step (C++ timing)",
            }
    return out
