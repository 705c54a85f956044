"""The layer study (sim/batch/study/, sim/batch/study/report.py) and the linear L1 loop
(sim/analysis/l1_loop.py): the ladder's definition, the run records (saturated and diverged runs
kept and marked; the saturated fraction against its closed form), the bisection against a known
boundary, the linear L1 loop against the continuous closed form, an independent zero-order-hold
discretisation and its own two stability criteria, the root finders against the bisections they
replace, the report's verdicts on metrics built to a known answer, runs too short for findings,
Ctrl-C keeping the finished runs, and the command on a short run."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from arc.controller_set import CONTROLLER_NAMES
from exodyn.errors import ParameterError
from exodyn.hydraulics import load_hydraulic_params
from sim.analysis.l1_loop import L1Loop
from sim.batch import study
from sim.batch.study import report as layers
from sim.batch.tasks import RunRecord
from sim.model.sensors import load_sensors
from sim.results.result import SimulationResult

K4, BETA_RATIO, GAMMA3, DT = 100.0, 10.0, 2.5e5, 1e-3  # the rule's L1 gains (Section 4.1)


# ------------------------------------------------------------------------- the ladder
def test_each_rung_adds_exactly_its_effect_to_the_ideal_plant() -> None:
    ideal = load_hydraulic_params("ideal")
    real = load_hydraulic_params("realistic")
    rungs = {r.name: r for r in study.ladder()}
    assert tuple(rungs) == study.CONDITIONS
    for name, names in study.EFFECT_FIELDS.items():
        hp = rungs[name].hydraulics
        for f in dataclasses.fields(hp):
            expected = getattr(real if f.name in names else ideal, f.name)
            assert getattr(hp, f.name) == expected, (name, f.name)
        assert rungs[name].sensors.is_exact
    assert rungs["ideal"].hydraulics == ideal and rungs["ideal"].sensors.is_exact
    assert rungs["sensors"].hydraulics == ideal
    assert rungs["sensors"].sensors == load_sensors("realistic")
    assert rungs["all"].hydraulics == real and rungs["all"].sensors == load_sensors("realistic")
    assert rungs["valve"].hydraulics.has_spool and not rungs["friction"].hydraulics.has_spool


# ------------------------------------------------------------------------- run records
def _result(u_cmd: np.ndarray, t: np.ndarray, status: str = "complete") -> SimulationResult:
    n = t.size
    signals = {
        "t": t,
        "F_hm": np.column_stack([np.sin(t), np.cos(t)]),
        "u": np.clip(u_cmd, -10.0, 10.0),
        "u_cmd": u_cmd,
        "x_h": np.zeros((n, 2)),
        "x_e": np.zeros((n, 3)),
    }
    return SimulationResult(
        signals=signals,
        scenario={"name": "synthetic"},
        parameters={},
        controller="farc-c2-l1",
        backend="python",
        meta={"status": status, "message": "", "valve_limit": 10.0, "wall_time": 0.0},
    )


def _executed(monkeypatch: pytest.MonkeyPatch, result: SimulationResult) -> dict:
    """The metrics.json entry of a study run whose simulation returns ``result``: the batch's
    one run task and record (sim.batch.tasks.execute), then the study's entry."""
    import sim.api

    def fake(*args, **kwargs):
        if result.status == "diverged":
            from exodyn.errors import SimulationError

            exc = SimulationError("P < 0")
            exc.result = result
            raise exc
        return result

    monkeypatch.setattr(sim.api, "simulate", fake)
    rung = study.ladder()[0]
    return study.study_entry(
        study.execute_study(study.study_task(rung, "farc-c2-l1", "set1", "cuff", 1.0))
    )


def test_a_limit_cycle_that_completes_is_flagged_saturated(monkeypatch) -> None:
    # u_cmd = 12 sin(2 pi t) over whole periods: |u_cmd| > 10 V a fraction
    # 1 - (2/pi) asin(10/12) = 0.3728 of the time
    t = np.linspace(0.0, 4.0, 40001)
    u = np.column_stack([12.0 * np.sin(2 * np.pi * t), np.zeros_like(t)])
    d = _executed(monkeypatch, _result(u, t))
    expected = 1.0 - 2.0 / math.pi * math.asin(10.0 / 12.0)
    assert d["status"] == "complete" and d["saturated"] is True
    assert study.run_word(d) == "saturated" and not study.is_clean(d)
    assert d["saturation_fraction"] == pytest.approx(expected, abs=1e-3)
    assert d["x"]["l2"] > 0 and "limit" in d["message"]
    # below the 5 % criterion: clean
    small = np.column_stack([10.0 * np.sin(2 * np.pi * t) + 0.02, np.zeros_like(t)])
    ok = _executed(monkeypatch, _result(small, t))
    assert ok["status"] == "complete" and study.is_clean(ok)
    assert 0 < ok["saturation_fraction"] < 0.05


def test_a_diverged_run_is_kept_with_its_partial_metrics(monkeypatch) -> None:
    t = np.linspace(0.0, 0.5, 501)
    d = _executed(monkeypatch, _result(np.zeros((t.size, 2)), t, "diverged"))
    assert d["status"] == "diverged" and d["message"].startswith("P < 0")
    assert d["x"] is not None and d["duration"] == pytest.approx(0.5)
    assert study.study_entry(RunRecord("error", message="x"))["x"] is None


# ------------------------------------------------------------------------- bisection
def _run(status: str, saturated: bool = False) -> RunRecord:
    return RunRecord(status, saturated=saturated)


def test_bisection_finds_a_known_boundary_to_the_bracket_ratio() -> None:
    boundary = 2 * math.pi * 437.0
    calls: list[float] = []

    def run_at(w: float) -> RunRecord:
        calls.append(w)
        return _run("complete", saturated=w < boundary)

    res = study.bisect_bandwidth(run_at, "farc-c2-l1", steps=8)
    lo, hi = study.BANDWIDTH_RANGE
    ratio = (hi / lo) ** (1 / 2**8)
    assert res.highest_failing < boundary <= res.lowest_clean
    assert res.lowest_clean / res.highest_failing == pytest.approx(ratio, rel=1e-9)
    assert len(calls) == len(res.evaluations) == 2 + 8
    assert res.as_dict()["lowest_clean_hz"] == pytest.approx(res.lowest_clean / (2 * math.pi))
    assert res.status == "complete"


def test_bisection_reports_both_ends_of_the_range() -> None:
    top = study.bisect_bandwidth(lambda w: _run("diverged"))
    assert top.lowest_clean is None and top.highest_failing == study.BANDWIDTH_RANGE[1]
    assert len(top.evaluations) == 1
    bottom = study.bisect_bandwidth(lambda w: _run("complete"))
    assert bottom.highest_failing is None and bottom.lowest_clean == study.BANDWIDTH_RANGE[0]
    with pytest.raises(ParameterError, match="0 < lo < hi"):
        study.bisect_bandwidth(lambda w: _run("complete"), bounds=(10.0, 1.0))


def test_an_interrupted_run_ends_the_bisection_with_its_bracket() -> None:
    runs = iter([_run("complete"), _run("diverged"), _run("complete"), _run("interrupted")])
    res = study.bisect_bandwidth(lambda w: next(runs))
    lo, hi = study.BANDWIDTH_RANGE
    mid = math.sqrt(lo * hi)
    assert res.status == "interrupted" and len(res.evaluations) == 4
    assert res.lowest_clean == pytest.approx(mid) and res.highest_failing == lo


# ------------------------------------------------------------------------- the linear loop
LOOP = L1Loop(K4, BETA_RATIO, GAMMA3, DT)


def test_linear_loop_tends_to_the_continuous_closed_form() -> None:
    # L(s) = (Kp + Gamma3 / s) / s, Kp = K4 beta_ratio: |L| = 1 at
    # w_c^2 = (Kp^2 + sqrt(Kp^4 + 4 Gamma3^2)) / 2, PM = atan(Kp w_c / Gamma3); the zero-order
    # hold at t_s adds about w_c t_s / 2 of lag
    kp = K4 * BETA_RATIO
    wc = math.sqrt((kp**2 + math.sqrt(kp**4 + 4 * GAMMA3**2)) / 2)
    pm = math.atan(kp * wc / GAMMA3)
    fine = dataclasses.replace(LOOP, dt=1e-6).margins()
    assert fine.crossover == pytest.approx(wc, rel=1e-3)
    assert fine.phase_margin == pytest.approx(pm - wc * 1e-6 / 2, abs=2e-3)
    coarse = LOOP.margins()
    assert coarse.phase_margin == pytest.approx(pm - coarse.crossover * DT / 2, abs=math.radians(3))
    assert 40.0 < coarse.phase_margin_deg < 50.0
    # the crossover is a root of |L| = 1 to machine precision
    assert abs(LOOP.response(coarse.crossover)[0]) == pytest.approx(1.0, abs=1e-12)


def test_linear_loop_response_against_a_direct_zoh_discretisation() -> None:
    from scipy.linalg import expm

    w_v, zeta = 2 * math.pi * 600, 0.7
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -(w_v**2), -2 * zeta * w_v]])
    B = np.array([0.0, 0.0, w_v**2])
    M = np.zeros((4, 4))
    M[:3, :3], M[:3, 3] = A * DT, B * DT
    E = expm(M)
    omega = np.array([50.0, 500.0, 1000.0, 2500.0])
    got = L1Loop(K4, BETA_RATIO, GAMMA3, DT, w_v, zeta).response(omega)
    for wi, g in zip(omega, got, strict=True):
        z = np.exp(1j * wi * DT)
        P = np.array([1.0, 0.0, 0.0]) @ np.linalg.solve(z * np.eye(3) - E[:3, :3], E[:3, 3])
        C = K4 * BETA_RATIO + GAMMA3 * DT / (z - 1.0)
        assert g == pytest.approx(C * P, rel=1e-9)
    plain = LOOP.response(omega)
    z = np.exp(1j * omega * DT)
    np.testing.assert_allclose(plain, (K4 * BETA_RATIO + GAMMA3 * DT / (z - 1)) * DT / (z - 1))


def test_stability_boundary_is_where_the_phase_margin_vanishes() -> None:
    w_est = LOOP.slowest_stable_valve()
    # closed-loop poles on the unit circle <=> zero phase margin (two independent criteria)
    m = LOOP.with_valve(w_est).margins()
    assert abs(m.phase_margin_deg) < 0.5
    assert LOOP.with_valve(w_est).pole_radius() == pytest.approx(1.0, abs=1e-12)
    assert LOOP.with_valve(1.05 * w_est).stable
    assert not LOOP.with_valve(0.95 * w_est).stable
    # the small-lag estimate 2 zeta w_c / PM0 is within 10 %
    m0 = LOOP.margins()
    assert 2 * 0.7 * m0.crossover / m0.phase_margin == pytest.approx(w_est, rel=0.1)


def test_gain_factor_puts_the_boundary_at_the_valve() -> None:
    w_v = 2 * math.pi * 100.0
    f = LOOP.gain_factor_for_valve(w_v)
    assert 0.0 < f < 1.0
    at = LOOP.scaled(f).slowest_stable_valve()
    assert at == pytest.approx(w_v, rel=1e-9)
    # K4 and beta_e/beta_emin enter as a product
    alt = L1Loop(K4, BETA_RATIO * f, GAMMA3 * f * f, DT).slowest_stable_valve()
    assert alt == pytest.approx(at, rel=1e-9)
    # the proportional part alone is unstable behind a 100 Hz spool: Gamma3 cannot fix it
    assert not L1Loop(K4, BETA_RATIO, 0.0, DT, w_v).stable
    assert LOOP.gain_factor_for_valve(w_v, scale_gamma=False) is None
    assert LOOP.gain_factor_for_valve(2 * math.pi * 2000.0) == 1.0


def test_root_finders_give_the_values_of_the_bisections_they_replace() -> None:
    # the values the 60-step bisections gave (sim/batch/study.py before Brent's method) for
    # the rule's gains: the roots agree to far below the bisections' 1e-15 bracket
    assert LOOP.slowest_stable_valve() == pytest.approx(1546.9506035580578, rel=1e-12)
    m0 = LOOP.margins()
    assert m0.crossover == pytest.approx(943.259025283976, rel=1e-12)
    assert m0.phase_margin == pytest.approx(0.8260631637118943, rel=1e-12)
    m600 = LOOP.with_valve(2 * math.pi * 600).margins()
    assert m600.crossover == pytest.approx(875.6208549504563, rel=1e-12)
    assert m600.phase_margin == pytest.approx(0.50983632866502, rel=1e-12)
    assert LOOP.gain_factor_for_valve(2 * math.pi * 100) == pytest.approx(
        0.4867051518344833, rel=1e-12
    )
    assert LOOP.gain_factor_for_valve(2 * math.pi * 50) == pytest.approx(
        0.26507858202129936, rel=1e-12
    )
    assert (
        L1Loop(K4, BETA_RATIO, GAMMA3, 1e-3, None, 0.7)
        .with_valve(2 * math.pi * 250)
        .gain_factor_for_valve(2 * math.pi * 250)
        == 1.0
    )
    lin = study.linear_summary(LOOP, [{"lowest_clean": 2 * math.pi * 700}])
    assert lin["boundary"] == pytest.approx(1546.9506035580578, rel=1e-12)
    assert lin["factors"]["100"]["K4"] == pytest.approx(0.4867051518344833, rel=1e-12)
    assert lin["factors"]["100"]["Gamma3_alone"] is None
    assert "246 Hz" in lin["text"] and "2.84 times the linear estimate" in lin["text"]


# ------------------------------------------------------------------------- the report
def _metrics(
    l2: dict[str, float],
    status: dict[str, str] | None = None,
    closed: dict[str, float] | None = None,
) -> dict:
    status = status or {}
    closed = closed or l2
    return {
        c: {
            "status": status.get(c, "complete"),
            "x": {"max": 1.0, "final": 0.0, "l2": v, "u_max": 1.0},
            "y": {"max": 1.0, "final": 0.0, "l2": v, "u_max": 1.0},
            "closed_form": {axis: {"l2": closed[c]} for axis in ("x", "y")},
        }
        for c, v in l2.items()
    }


def test_layer_spreads_and_the_verdicts() -> None:
    high_sets = {c: (1.0 if c.startswith("farc") else 4.0) * (1.0 + 0.01 * i)
                 for i, c in enumerate(CONTROLLER_NAMES)}  # fmt: skip
    mid_sets = {c: {"c1": 10.0, "c2": 1.0, "c3": 3.0}[c.split("-")[1]] for c in CONTROLLER_NAMES}
    s = layers.layer_spreads(_metrics(high_sets), "x")
    assert s["high"]["c2"] == pytest.approx(4.0 * 1.04 / 1.01)
    assert s["middle"]["farc"] == pytest.approx(1.02)
    s2 = layers.layer_spreads(_metrics(mid_sets), "y")
    assert s2["middle"]["fsmc"] == pytest.approx(10.0) and s2["high"]["c1"] == 1.0
    assert s2["middle_c2_c3"]["farc"] == pytest.approx(3.0)
    # the high level's closed form explains every run of "ideal"; in "valve" C1's and C3's
    # runs are 10 and 3 times their closed form (the C2 runs' value)
    metrics = {
        "ideal": _metrics(high_sets),
        "valve": _metrics(mid_sets, closed={c: 1.0 for c in CONTROLLER_NAMES}),
    }
    text = layers.study_report(metrics)
    ideal_line = next(line for line in text.splitlines() if line.startswith("- **ideal**"))
    valve_line = next(line for line in text.splitlines() if "+ valve dynamics**" in line)
    assert "the **high level** sets the force of every clean run" in ideal_line
    assert "the **high level** sets the force of FARC + C2 + L1, FSMC + C2 + L1" in valve_line
    assert "FARC + C1 + L1 (up to 10x)" in valve_line and "FSMC + C3 + L1 (up to 3x)" in valve_line
    ratios = layers.closed_form_ratios(metrics["valve"], "x")
    assert ratios["farc-c1-l1"] == pytest.approx(10.0) and ratios["fsmc-c2-l1"] == 1.0
    # ranking C2 < C3 < C1: holds in "valve" (1 < 3 < 10), breaks in "ideal" (FSMC+C3 > FARC+C1)
    rank = text.split("## The paper's ranking")[1]
    assert "- + valve dynamics: x holds" in rank
    assert "- ideal: x breaks" in rank


def test_not_clean_runs_are_left_out_of_the_spreads_and_named() -> None:
    l2 = {c: 1.0 for c in CONTROLLER_NAMES}
    l2["farc-c2-l1"] = 100.0
    m = _metrics(l2, {"farc-c2-l1": "saturated"})
    assert layers.layer_spreads(m, "x")["middle"]["farc"] == 1.0
    text = layers.study_report({"valve": m})
    assert "Not clean: FARC + C2 + L1 saturated" in text
    assert "(not clean: FARC + C2 + L1)" in text
    table = layers.study_table({"valve": m})
    assert "| 1.00e2 (sat.) |" in table


# ------------------------------------------------------------------------- a real run
def test_run_case_on_the_valve_rung_and_the_command(tmp_path: Path) -> None:
    from sim.backends import native_available

    if not native_available()[0]:
        pytest.skip("native backend not built")
    rungs = {r.name: r for r in study.ladder()}
    r = rungs["valve"]
    rec = study.study_entry(
        study.execute_study(study.study_task(r, "fsmc-c3-l1", "set1", "cuff", 0.2, "native"))
    )
    assert rec["status"] == "complete" and rec["saturation_fraction"] == 0.0
    assert rec["hydraulics"]["spool_lag_max"] is not None
    # the high level's closed form (x_e = x_m) explains FSMC + C3 + L1's force
    assert rec["x"]["l2"] == pytest.approx(rec["closed_form"]["x"]["l2"], rel=0.05)
    # a spool far too slow for L1 (20 Hz): kept and marked, never dropped
    slow = dataclasses.replace(r, hydraulics=dataclasses.replace(r.hydraulics, valve_bandwidth=2 * math.pi * 20.0))  # fmt: skip
    bad = study.study_entry(study.execute_study(study.study_task(slow, "fsmc-c3-l1", "set1", "cuff", 0.5, "native")))  # fmt: skip
    assert not study.is_clean(bad) and bad["x"] is not None

    from sim.cli import main

    out = tmp_path / "layers"
    two = ("farc-c2-l1", "fsmc-c1-l1")
    code = main(["study", "layers", "--duration", "0.05", "--backend", "native", "--out",
                 str(out), "--quiet", "--steps", "1", "--controllers", ",".join(two)])  # fmt: skip
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert tuple(metrics) == study.CONDITIONS
    for cond in metrics.values():
        assert tuple(cond) == two
        for rec in cond.values():
            assert set(rec) >= {"status", "x", "y", "saturated"}
            assert set(rec["x"]) >= {"max", "l2"}
    assert (out / "figure.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "## Which level sets the force" in report and "Linear estimate" in report
    assert len(json.loads((out / "bandwidth.json").read_text())) == len(two)
    # 0.05 s is less than one period of the motion (4 s): the numbers, no finding
    assert "No findings" in report and "Spread of the slowest clean spool" not in report


def test_a_run_shorter_than_one_motion_period_draws_no_findings() -> None:
    # the packaged sets' wearer moves at omega_h = pi/2 rad/s: one period is 4 s
    from sim.model.scenario import load_scenario

    assert study.findings_minimum_duration(load_scenario("set1")) == pytest.approx(4.0)
    metrics = {"valve": _metrics({c: 1.0 for c in CONTROLLER_NAMES})}
    short = {"duration": 0.001, "findings_minimum_duration": 4.0}
    text = layers.study_report(metrics, settings=short)
    assert "the **high level** sets the force" not in text
    assert "No findings" in text and "--duration 4 or longer" in text and "not drawn" in text
    assert "holds" not in text.split("## The paper's ranking")[1]
    long = {"duration": 4.0, "findings_minimum_duration": 4.0}
    assert "the **high level** sets the force of every clean run" in layers.study_report(
        metrics, settings=long
    )


def test_ctrl_c_keeps_the_finished_ladder_runs_and_stops_the_bar_first(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    # found by hand: Ctrl-C during `exodyn study layers` discarded the finished runs and wrote
    # nothing, and the progress bar was redrawn after the "interrupted" line. The third run
    # here is interrupted as the loop reports a Ctrl-C (status interrupted, partial result)
    import sim.batch.study.run as study_run
    from sim.cli import main

    calls: list[str] = []

    def fake(task):
        calls.append(task.label)
        if len(calls) == 3:
            return RunRecord("interrupted", message="interrupted by the user at t = 0.1 s")
        return RunRecord("complete", saturation_fraction=0.0, duration=0.2)

    monkeypatch.setattr(study_run, "execute_study", fake)
    out = tmp_path / "layers"
    code = main(["study", "layers", "--duration", "0.2", "--backend", "python", "--out",
                 str(out), "--controllers", "farc-c2-l1,fsmc-c3-l1"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 130 and len(calls) == 3  # no run after the interrupted one
    metrics = json.loads((out / "metrics.json").read_text())
    statuses = [(c, k, r["status"]) for c, recs in metrics.items() for k, r in recs.items()]
    assert statuses == [
        ("ideal", "farc-c2-l1", "complete"),
        ("ideal", "fsmc-c3-l1", "complete"),
        ("valve", "farc-c2-l1", "interrupted"),
    ]
    marker = json.loads((out / "run.json").read_text())
    assert marker["interrupted"] == "the user" and len(marker["runs"]) == 3
    table = (out / "table.md").read_text()
    assert table.startswith("**Interrupted by the user: 3 of 14 ladder runs finished")
    assert "No finding is drawn" in (out / "report.md").read_text()
    assert json.loads((out / "bandwidth.json").read_text()) == []  # no search after Ctrl-C
    # the bar is closed before the lines about the interruption, which end the output
    lines = err.rstrip().splitlines()
    assert lines[-1] == "exodyn study: interrupted by the user"
    assert lines[-2].startswith("exodyn study layers: Interrupted by the user: 3 of 14")


def test_a_ctrl_c_after_the_run_keeps_its_record_and_ends_the_study(monkeypatch) -> None:
    # found by hand: a SIGTERM that came while the closed form of a finished run was computed
    # (scipy's first import) left the study without that run; it is kept, marked interrupted
    # (the engine stops after it), with the run's metrics
    import sys

    ladder_module = sys.modules["sim.batch.study.ladder"]  # (the package's `ladder` is the rungs)

    def interrupted(result):
        raise KeyboardInterrupt

    t = np.linspace(0.0, 0.5, 501)
    monkeypatch.setattr(ladder_module, "study_extra", interrupted)
    import sim.api

    monkeypatch.setattr(sim.api, "simulate", lambda *a, **k: _result(np.zeros((t.size, 2)), t))
    rec = study.execute_study(
        study.study_task(study.ladder()[0], "farc-c2-l1", "set1", "cuff", 0.5)
    )
    assert rec.status == "interrupted" and "after the run (complete)" in rec.message
    assert rec.metrics["l2_x"] > 0 and rec.result is None
