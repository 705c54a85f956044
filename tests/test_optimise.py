"""Gain optimisation (sim.batch.optimise) and gains files (arc.gains_file, exodyn.toml_writer).

Runs use the native backend and 0.3 s horizons."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pandas as pd
import pytest

from arc.gains import default_gains
from arc.gains_file import design_inputs, gains_from_design, load_gains, save_gains, with_rule
from exodyn.errors import ParameterError
from exodyn.interface import load_interface_params
from exodyn.leg import load_leg
from exodyn.toml_writer import dumps
from sim.backends import native_available
from sim.batch import optimise as opt

native = pytest.mark.skipif(not native_available()[0], reason="native backend not built")


def test_toml_round_trip_is_exact():
    data = {
        "name": 'a "quoted" name',
        "x": 0.1 + 0.2,
        "n": 3,
        "flag": True,
        "v": [1e-300, -2.5, 7e8],
        "m": [[0.01, 0.02]],
        "plant": {"bulk_modulus": 5e8, "dotted.key": 1.0},
        "payload_change": [
            {"time": 1.0, "added_payload_mass": 2.0},
            {"time": 2.0, "added_payload_mass": 3.0},
        ],
    }
    assert tomllib.loads(dumps(data, header="line one\nline two")) == data
    with pytest.raises(ParameterError, match=r"x = nan: TOML parameter files hold finite numbers"):
        dumps({"x": math.nan})


def test_gains_file_round_trip_and_the_rule(tmp_path):
    base = design_inputs()
    d = with_rule(base, bandwidth=[12.0, 70.0, 400.0], damping=[0.9, 1.2, 0.8])
    path = save_gains(tmp_path / "gains.toml", d, "found by a test")
    assert design_inputs(path) == d
    leg, itf = load_leg(), load_interface_params("cuff")
    g = load_gains(path, leg, itf)
    kf = 1.0 / min(itf.stiffness)
    m = g.rule["m_ea_max"]
    # Eq. (34): K1 = 2 xi1 w1 kf, Gamma1 = w1² kf, K3 = 2 xi2 w2 M, Gamma2 = w2² M, K4 = 2 xi3 w3 / 10
    assert g.high.K1 == pytest.approx((2 * 0.9 * 12.0 * kf,) * 2, rel=1e-14)
    assert g.high.Gamma1[2:] == pytest.approx((144.0 * kf,) * 2, rel=1e-14)
    assert g.arc.K2 == (70.0, 70.0) and g.arc.K3 == pytest.approx((2 * 1.2 * 70.0 * m,) * 2)
    assert g.arc.Gamma2[-1] == pytest.approx(70.0**2 * m)
    assert g.low.K4 == pytest.approx((2 * 0.8 * 400.0 / 10.0,) * 2) and g.low.Gamma3[-1] == 400.0**2
    assert gains_from_design(d, leg, itf) == g
    assert load_gains(tmp_path / "gains.toml", leg, "paper") != g  # the interface enters
    packaged = load_gains(_packaged(), leg, itf)
    assert packaged == default_gains(leg, itf)


def _packaged():
    from arc.gains_file import DEFAULT_GAINS_FILE

    return DEFAULT_GAINS_FILE


def test_bad_gains_files_are_refused(tmp_path):
    bad = with_rule(design_inputs(), bandwidth=[10.0, -60.0, 500.0])
    with pytest.raises(
        ParameterError,
        match=r"gains.toml: key 'rule.bandwidth'\[1\] = -60.0 is out of range; allowed \(0, 1e\+06\] rad/s",
    ):
        save_gains(tmp_path / "gains.toml", bad)
    p = tmp_path / "partial.toml"
    p.write_text("[rule]\nbandwidth = [1.0, 2.0, 3.0]\n")
    with pytest.raises(ParameterError, match=r"partial.toml: missing key\(s\) rule.damping"):
        load_gains(p)


def test_search_coordinates():
    x = np.array([10.0, 60.0, 500.0, 1.0, 1.414, 1.0])
    z = opt.to_search(x)
    np.testing.assert_allclose(z[:3], np.log([10.0, 6.0, 500.0 / 60.0]), rtol=1e-15)
    np.testing.assert_allclose(opt.from_search(z), x, rtol=1e-14)
    lo, hi = opt.search_box(x)
    assert lo[1] == lo[2] == math.log(5.0) and hi[1] == pytest.approx(math.log(24.0))
    assert np.all(lo < z) and np.all(z < hi)


def test_candidate_cost_arithmetic():
    ref = {"a": (2.0, 4.0), "b": (1.0, 1.0)}
    rows = [
        {
            "scenario": "a",
            "status": "complete",
            "saturated": False,
            "message": "",
            "l2_x": 1.0,
            "l2_y": 4.0,
        },
        {
            "scenario": "b",
            "status": "complete",
            "saturated": False,
            "message": "",
            "l2_x": 3.0,
            "l2_y": 1.0,
        },
    ]
    # ((0.5 + 1) / 2 + (3 + 1) / 2) / 2 = 1.375
    assert opt.candidate_cost(rows, ref) == (1.375, "complete", "", False)
    sat = [rows[0], {**rows[1], "saturated": True}]
    cost, status, msg, saturated = opt.candidate_cost(sat, ref)
    assert (cost, status, saturated) == (1.375 + opt.SATURATED_PENALTY, "complete", True)
    assert "b" in msg
    div = [rows[0], {**rows[1], "status": "diverged", "message": "t = 0.1 s: pressure"}]
    assert opt.candidate_cost(div, ref)[:2] == (opt.DIVERGED_COST, "diverged")


def test_arguments_are_checked(tmp_path):
    with pytest.raises(ParameterError, match=r"budget = 1 must be an integer >= 2"):
        opt.optimise(["set1"], "farc-c2-l1", 1, tmp_path / "o")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(ParameterError, match="is not empty"):
        opt.optimise(["set1"], "farc-c2-l1", 4, tmp_path / "full")
    with pytest.raises(ParameterError, match="unknown scenario 'set9'"):
        opt.optimise(["set9"], "farc-c2-l1", 4, tmp_path / "o")
    # one search, one set of design inputs: scenarios naming different gains files are refused
    with pytest.raises(ParameterError, match=r"different gains files \(set1: default, tall_set1: "):
        opt.optimise(["set1", "tall_set1"], "farc-c2-l1", 4, tmp_path / "o")
    assert not (tmp_path / "o").exists()


@native
def test_tiny_optimisation_writes_gains_that_load_and_run(tmp_path):
    from sim import simulate

    kw = dict(duration=0.3, workers=1, seed=4, backend="native", quiet=True, popsize=3)
    r = opt.optimise(["set1", "set2"], "fsmc-c3-l1", 6, tmp_path / "a", **kw)
    h = r.history
    assert len(h) == 7 and list(h["kind"]) == ["rule"] + ["cma-es"] * 6
    assert h["cost"].iloc[0] == 1.0 and r.rule_cost == 1.0  # the rule against itself
    assert r.best_cost == h["cost"].min() and r.best_cost <= 1.0
    assert (h["best_so_far"].diff().dropna() <= 0).all()
    # every candidate stays in the search box and keeps the bandwidth ordering (Sec. 3.6)
    rule = design_inputs()["rule"]
    v = h[list(opt.DESIGN_NAMES)].to_numpy()
    assert np.all(v[:, 1] >= 5 * v[:, 0] * (1 - 1e-12)) and np.all(
        v[:, 2] >= 5 * v[:, 1] * (1 - 1e-12)
    )
    assert np.all(np.abs(np.log(v[:, 0] / rule["bandwidth"][0])) <= math.log(4) + 1e-12)
    assert np.all(np.abs(np.log(v[:, 3:] / np.array(rule["damping"]))) <= math.log(3) + 1e-12)
    for f in ("gains.toml", "history.csv", "convergence.png"):
        assert (tmp_path / "a" / f).is_file()
    pd.testing.assert_frame_equal(
        pd.read_csv(tmp_path / "a" / "history.csv", keep_default_na=False), h, check_dtype=False
    )
    gains = load_gains(tmp_path / "a" / "gains.toml")
    assert r.best_inputs["w_d1"] == pytest.approx(gains.high.K1[0] / (2 * r.best_inputs["xi_d1"]))
    # the best candidate's cost is reproduced by running the saved gains
    costs = []
    for s in ("set1", "set2"):
        run = simulate(s, "fsmc-c3-l1", "paper", 0.3, backend="native", gains=gains)
        assert run.status == "complete"
        m = run.metrics()
        ref = r.reference[s]
        costs.append(0.5 * (m.x.l2 / ref[0] + m.y.l2 / ref[1]))
    assert np.mean(costs) == pytest.approx(r.best_cost, rel=1e-12)
    # seeded: a second search repeats the first exactly
    again = opt.optimise(["set1", "set2"], "fsmc-c3-l1", 6, tmp_path / "b", **kw)
    pd.testing.assert_frame_equal(again.history, h, check_exact=True)


@native
def test_optimise_command(tmp_path, capsys):
    from sim import simulate
    from sim.cli import main

    out = tmp_path / "opt"
    argv = ["optimise", "--scenario", "set1", "--controller", "farc-c2-l1", "--budget", "2"]
    argv += ["--out", str(out), "--duration", "0.3", "--workers", "1", "--seed", "1", "--quiet"]
    assert main(argv + ["--backend", "native"]) == 0
    text = capsys.readouterr().out
    assert "best cost" in text and "(the rule's gains: 1)" in text
    h = pd.read_csv(out / "history.csv")
    assert len(h) == 3 and f"{h['cost'].min():.6g}" in text
    gains = load_gains(out / "gains.toml")
    assert (
        simulate("set1", "farc-c2-l1", "paper", 0.3, backend="native", gains=gains).status
        == "complete"
    )
    assert main(argv) == 2  # the folder is not empty now
    assert "is not empty" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# Budget, repeated scenarios, interruption
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["0", "-5", "2.5", "1", "many"])
def test_budget_argument_names_the_budget_and_its_minimum(tmp_path, capsys, text):
    from sim.cli import main

    argv = ["optimise", "--scenario", "set1", "--controller", "farc-c2-l1", "--budget", text]
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"argument --budget: invalid budget '{text}'" in err and "candidates >= 2" in err
    assert "jobs" not in err


def test_an_absurd_budget_is_refused_with_the_estimate(tmp_path):
    with pytest.raises(
        ParameterError, match=r"optimise --budget 1000000000: 1e\+09 run\(s\).*core-hour"
    ):
        opt.optimise(["set1"], "farc-c2-l1", 1_000_000_000, tmp_path / "o")
    assert not (tmp_path / "o").exists()


def test_the_same_scenario_twice_is_refused(tmp_path):
    from sim.model.scenario import scenario_path

    with pytest.raises(ParameterError, match=r"a scenario is given twice \(set1, .*set1.toml"):
        opt.optimise(["set1", str(scenario_path("set1"))], "farc-c2-l1", 4, tmp_path / "o")


@native
def test_the_budget_is_the_number_of_candidates(tmp_path):
    """Budget 5 with generations of 3: one whole generation and one cut to 2."""
    kw = dict(duration=0.05, workers=1, seed=2, backend="native", quiet=True, popsize=3)
    r = opt.optimise(["set1"], "farc-c2-l1", 5, tmp_path / "a", **kw)
    assert r.evaluations == 5 and list(r.history["generation"]) == [0, 1, 1, 1, 2, 2]


@native
def test_sigterm_keeps_the_history_and_the_best_gains_so_far(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "opt"
    argv = [sys.executable, "-m", "sim.cli", "optimise", "--scenario", "set1", "--controller"]
    argv += ["fsmc-c3-l1", "--budget", "400", "--popsize", "2", "--duration", "0.05"]
    argv += ["--workers", "1", "--backend", "native", "--quiet", "--out", str(out)]
    # started outside the checkout: its source tree (no compiled extension) must not shadow
    # the installed package
    proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # the reference and two generations are in
            if (out / "history.csv").is_file() and len(pd.read_csv(out / "history.csv")) >= 5:
                break
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    h = pd.read_csv(out / "history.csv")
    assert 5 <= len(h) < 401
    text = (out / "gains.toml").read_text()
    assert f"INTERRUPTED after {len(h) - 1} of 400 candidate(s)" in text
    best = h.iloc[int(h["cost"].idxmin())]
    d = design_inputs(out / "gains.toml")["rule"]
    assert d["bandwidth"][0] == pytest.approx(best["w_d1"], rel=1e-12)
