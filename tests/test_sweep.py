"""Sweeps (sim.batch.sweep, sim.batch.engine, sim.analysis.crossover): spec checks, reproducibility on 1 worker, 2
workers and a scheduler address, resume, and the frequency crossover against the closed form.

Runs use the native backend and horizons of 2.2 s or less."""

from __future__ import annotations

import io
import logging
import math
import re
import socket
import time

import numpy as np
import pandas as pd
import pytest

from exodyn.errors import ParameterError
from sim.analysis import closed_forms as crossover
from sim.backends import native_available
from sim.batch import sweep
from sim.batch.tasks import execute
from sim.report import closed_form_force

native = pytest.mark.skipif(not native_available()[0], reason="native backend not built")

# Frequencies around the closed-form crossover sqrt(K Gamma1 / 2) = 7.07 rad/s (1.125 Hz).
# FARC's double pole at -10 1/s: 1 s settles the start transient to (1 + 10) e^-10 = 5e-4;
# 1.2 s more hold a whole period (1.14 s) of the slowest motion, so the peak after 1 s is the
# steady amplitude.
SMALL = {
    "scenario": "set1",
    "controllers": ["farc-c2-l1", "fsmc-c3-l1"],
    "interface": "paper",
    "duration": 2.2,
    "metrics_from": 1.0,
    "backend": "native",
    "grid": {"human": {"omega": {"geomspace": [5.5, 9.0, 3]}}},
    "summary": {
        "crossover": {
            "parameter": "human.omega",
            "metric": ["max_x", "max_y"],
            "controllers": ["farc-c2-l1", "fsmc-c3-l1"],
        }
    },
}


def _spec(**changes):
    if "grid" in changes:
        changes.setdefault("summary", None)
    data = {**SMALL, **changes}
    return sweep.load_spec({k: v for k, v in data.items() if v is not None})


def _same(a: pd.DataFrame, b: pd.DataFrame) -> None:
    pd.testing.assert_frame_equal(
        a.drop(columns=["wall_time"]).reset_index(drop=True),
        b.drop(columns=["wall_time"]).reset_index(drop=True),
        check_exact=True,
    )


# ---------------------------------------------------------------------------------------------
# Paths and spec checks (no run)
# ---------------------------------------------------------------------------------------------


def test_paths_index_and_broadcast():
    assert sweep.parse_path("human.amplitude[0][1]") == ["human", "amplitude", 0, 1]
    d = {"human": {"amplitude": [[0.01, 0.01]], "omega": [1.0]}}
    sweep.set_path(d, "human.omega", 3.0)
    sweep.set_path(d, "human.amplitude[0][1]", 0.02)
    sweep.set_path(d, "plant.bulk_modulus", 5e8)
    assert d == {
        "human": {"amplitude": [[0.01, 0.02]], "omega": [3.0]},
        "plant": {"bulk_modulus": 5e8},
    }
    with pytest.raises(ParameterError, match=r"human.omega\[3\].*index \[3\] is out of range"):
        sweep.set_path(d, "human.omega[3]", 1.0)
    with pytest.raises(ParameterError, match="empty name"):
        sweep.parse_path("human..omega")


def test_unknown_path_is_refused_naming_path_and_allowed_keys(tmp_path):
    spec = _spec(grid={"plant.bulk_modulu": [7e8]})
    with pytest.raises(ParameterError, match=r"plant.bulk_modulu.*unknown key.*bulk_modulus"):
        sweep.run_sweep(spec, tmp_path / "out", workers=1, quiet=True)
    assert not (tmp_path / "out").exists()  # refused before any run


def test_out_of_range_value_is_refused_with_the_range(tmp_path):
    spec = _spec(grid={"plant.bulk_modulus": [7e8, -1.0]})
    with pytest.raises(
        ParameterError,
        match=r"plant.bulk_modulus = -1.0.*bulk_modulus' = -1.0 is out of range; allowed \(0, 1e\+11\] Pa",
    ):
        sweep.expand_points(spec)
    spec = _spec(grid=None, random={"n": 4, "plant.added_payload_mass": {"normal": [0.0, 5.0]}})
    with pytest.raises(ParameterError, match=r"added_payload_mass' = -.* allowed \[0, 1000\] kg"):
        sweep.expand_points(spec)


def test_gain_paths_are_checked():
    with pytest.raises(
        ParameterError, match=r"gains.high.K9: unknown gain 'K9'.*allowed: K1, Gamma1"
    ):
        sweep.expand_points(_spec(grid={"gains.high.K9": [1.0]}))
    with pytest.raises(
        ParameterError,
        match=r"gains.low.K4 = -1.0: ForceTrackingGains: key 'K4'\[0\] = -1.0 is out of range",
    ):
        sweep.expand_points(_spec(grid={"gains.low.K4": [-1.0]}))
    with pytest.raises(
        ParameterError,
        match=r"rule.bandwidth\[0\] = 0.0\).*design: key 'rule.bandwidth'\[0\] = 0.0 is out of range; allowed \(0, 1e\+06\] rad/s",
    ):
        sweep.expand_points(_spec(grid={"design.rule.bandwidth[0]": [0.0]}))
    points = sweep.expand_points(_spec(grid={"gains.high.K1": [10.0, 20.0]}))
    assert [p.gains for p in points] == [{"high.K1": 10.0}, {"high.K1": 20.0}]


def test_gain_override_replaces_the_field():
    from arc.gains import default_gains
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg

    g = default_gains(load_leg(), load_interface_params("paper"))
    h = sweep.apply_gain_overrides(
        g, {"high.K1": 7.0, "low.K4[1]": 55.0, "observer_bandwidth": 250}
    )
    assert h.high.K1 == (7.0, 7.0) and h.low.K4 == (g.low.K4[0], 55.0)
    assert h.observer_bandwidth == 250.0 and h.arc == g.arc and h.high.Gamma1 == g.high.Gamma1


def test_presets_are_checked_before_any_run():
    assert sweep.load_spec(
        {**SMALL, "hydraulics": "realistic", "sensors": "realistic"}
    ).presets == {
        "hydraulics": "realistic",
        "sensors": "realistic",
    }
    with pytest.raises(ParameterError, match=r"<sweep spec>: key 'hydraulics' = 'nosuch': "):
        sweep.load_spec({**SMALL, "hydraulics": "nosuch"})
    with pytest.raises(ParameterError, match=r"<sweep spec>: key 'sensors' = 'nosuch': "):
        sweep.load_spec({**SMALL, "sensors": "nosuch"})


def test_grid_times_random_points_and_seeds():
    spec = _spec(
        grid={"human.omega": [1.0, 2.0]},
        random={"n": 3, "seed": 5, "plant.bulk_modulus": {"loguniform": [5e8, 9e8]}},
        summary=None,
    )
    points = sweep.expand_points(spec)
    assert len(points) == spec.n_points == 6
    draws = [p.values["plant.bulk_modulus"] for p in points]
    assert draws[:3] == draws[3:] and len(set(draws[:3])) == 3  # every grid point x every draw
    assert all(5e8 <= d <= 9e8 for d in draws)
    assert [p.values["human.omega"] for p in points] == [1.0] * 3 + [2.0] * 3
    again = sweep.expand_points(spec)
    assert [p.values for p in again] == [p.values for p in points]
    assert [p.seed for p in points] == [sweep.point_seed(0, i) for i in range(6)]
    assert len({p.seed for p in points}) == 6
    assert points[4].definition["human"]["omega"] == [2.0]
    assert points[4].definition["noise"]["seed"] == points[4].seed


def test_distribution_of_draws():
    """Uniform draws: mean and variance against (lo + hi)/2 and (hi - lo)²/12 (4 sigma)."""
    spec = _spec(
        grid=None, random={"n": 400, "plant.bulk_modulus": {"uniform": [5e8, 9e8]}}, summary=None
    )
    pts = sweep.expand_points(spec, validate=False)
    v = np.array([p.values["plant.bulk_modulus"] for p in pts])
    sd = 4e8 / math.sqrt(12)
    assert abs(v.mean() - 7e8) < 4 * sd / math.sqrt(v.size)
    assert abs(v.std() / sd - 1) < 0.1


# ---------------------------------------------------------------------------------------------
# Closed forms and interpolation
# ---------------------------------------------------------------------------------------------


def test_closed_form_crossover_is_sqrt_k_gamma1_over_two():
    for k, k1, g1 in ((1.0, 20.0, 100.0), (1e4, 2e-3, 1e-2), (3.0, 0.5, 40.0)):
        w = crossover.closed_form_crossover(stiffness=k, K1_farc=k1, Gamma1=g1, K1_fsmc=k1)
        assert w == pytest.approx(math.sqrt(k * g1 / 2), rel=1e-13)
    # with different K1 the amplitudes are equal at the root (and differ on either side)
    w = crossover.closed_form_crossover(stiffness=1.0, K1_farc=20.0, Gamma1=100.0, K1_fsmc=25.0)
    a = crossover.steady_amplitude(w, stiffness=1.0, K1=20.0, Gamma1=100.0, adaptive=True)
    b = crossover.steady_amplitude(w, stiffness=1.0, K1=25.0, Gamma1=0.0, adaptive=False)
    assert a == pytest.approx(b, rel=1e-12)


def test_steady_amplitude_against_the_simulated_transfer_function():
    """The amplitude formula against lsim of the same transfer functions (sim.report), late peak."""
    for w in (0.8, 7.0, 15.0):
        period = 2 * math.pi / w
        t = np.arange(0.0, 2.0 + period, 1e-3)  # 2 s settle the double pole at -10 1/s
        xh = np.column_stack([0.01 * np.sin(w * t)] * 2)
        for adaptive in (True, False):
            f = closed_form_force(
                t, xh, stiffness=(1, 1), K1=(20, 20), Gamma1=(100, 100), adaptive=adaptive
            )
            late = np.abs(f[t >= 2.0, 0]).max()
            amp = crossover.steady_amplitude(
                w, stiffness=1, K1=20, Gamma1=100, adaptive=adaptive, amplitude=0.01
            )
            assert late == pytest.approx(amp, rel=2e-4)


def test_grid_crossovers_interpolate_in_log():
    x = np.geomspace(1, 100, 9)
    a, b = x**1.5, 10.0 * x  # cross at x = 100 exactly; a/b = sqrt(x)/10 is log-linear
    assert crossover.grid_crossovers(x, a, b) == pytest.approx([100.0])
    a = x**2
    b = 50.0 * x  # log(a/b) = log x - log 50: linear in log x, exact
    assert crossover.grid_crossovers(x, a, b) == pytest.approx([50.0], rel=1e-12)
    assert crossover.grid_crossovers(x, a, a * 2) == []


# ---------------------------------------------------------------------------------------------
# Runs
# ---------------------------------------------------------------------------------------------


@native
def test_failed_runs_are_rows():
    """A run that diverges (a fast, large motion) or cannot start is a row, never an exception."""
    grid = {"human.amplitude": [0.1], "human.phase": [0.0], "human.omega": [20.0]}
    spec = _spec(grid=grid, duration=1.0, metrics_from=0.0)
    points = sweep.expand_points(spec)
    (task, *_), _ = sweep.sweep_tasks(spec, points, "native")
    row = sweep.record_row(points[0], "farc-c2-l1", execute(task))
    assert row["status"] == "diverged" and row["message"].startswith("t = ")
    assert math.isnan(row["l2_x"]) and row["human.omega"] == 20.0
    spec = _spec(grid={"human.amplitude": [0.5]})  # x_h(0) out of reach
    points = sweep.expand_points(spec)
    (task, *_), _ = sweep.sweep_tasks(spec, points, "native")
    row = sweep.record_row(points[0], "farc-c2-l1", execute(task))
    assert row["status"] == "error" and "initial" in row["message"]


@pytest.fixture(scope="module")
def scheduler():
    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    )
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "w1"
    return sweep.run_sweep(_spec(), out, workers=1, quiet=True)


@native
def test_frequency_crossover_against_the_closed_form(one_worker):
    table = one_worker.table
    assert list(table.columns[:3]) == ["point", "human.omega", "controller"]
    assert (table["status"] == "complete").all() and not table["saturated"].any()
    assert len(table) == 6 and list(table["controller"]) == ["farc-c2-l1", "fsmc-c3-l1"] * 3
    rep = sweep_plots_report(one_worker)
    w_exact = math.sqrt(1.0 * 100.0 / 2)
    inputs = rep["closed_form_inputs"]
    assert inputs["Gamma1"] == [100.0, 100.0] and inputs["stiffness"] == [1.0, 1.0]
    grid = rep["curves"]["max_x"]["x"]
    # the closed-form amplitudes at the same grid, interpolated the same way: the oracle of
    # the simulated crossing (separates the physics from the interpolation error)
    cf = [
        crossover.steady_amplitude(w, stiffness=1, K1=20, Gamma1=100, adaptive=a, amplitude=0.01)
        for a in (True, False)
        for w in [grid]
    ]
    (w_grid,) = crossover.grid_crossovers(grid, cf[0], cf[1])
    for metric in ("max_x", "max_y"):
        e = rep["metrics"][metric]
        assert e["closed_form"] == pytest.approx(w_exact, rel=1e-12)
        (w_sim,) = e["simulated"]
        assert w_sim == pytest.approx(w_grid, rel=1e-2)  # measured: 0.66 % low
        assert w_sim == pytest.approx(w_exact, rel=2e-2)
    # the steady amplitudes themselves, against the closed form
    for c, adaptive in (("farc-c2-l1", True), ("fsmc-c3-l1", False)):
        sim = np.array(rep["curves"]["max_x"][c])
        amp = crossover.steady_amplitude(
            np.array(grid), stiffness=1, K1=20, Gamma1=100, adaptive=adaptive, amplitude=0.01
        )
        np.testing.assert_allclose(sim, amp, rtol=1e-2)
    summary = (one_worker.folder / "summary.md").read_text()
    assert "## Crossover: farc-c2-l1 against fsmc-c3-l1 over human.omega" in summary
    assert "7.071 rad/s (1.125 Hz)" in summary
    assert (one_worker.folder / "grid_human.omega.png").is_file()


def sweep_plots_report(outcome):
    from sim.batch.sweep.summary import crossover_report

    return crossover_report(outcome.table, _spec())


@native
def test_same_table_on_two_workers_and_on_a_scheduler(one_worker, scheduler, tmp_path):
    two = sweep.run_sweep(_spec(), tmp_path / "w2", workers=2, quiet=True)
    assert "LocalCluster, 2 worker" in two.engine
    _same(one_worker.table, two.table)
    remote = sweep.run_sweep(_spec(), tmp_path / "sched", scheduler=scheduler, quiet=True)
    assert scheduler in remote.engine
    _same(one_worker.table, remote.table)
    _same(one_worker.table, sweep.load_sweep(tmp_path / "sched"))
    csv = pd.read_csv(tmp_path / "sched" / "runs.csv", dtype={"message": "str"})
    csv = csv.fillna({"message": ""})
    _same(one_worker.table, csv)


@native
def test_killed_sweep_resumes_to_the_same_table(one_worker, tmp_path):
    out = tmp_path / "killed"
    first = sweep.run_sweep(_spec(), out, workers=1, quiet=True, limit=2, figures=False)
    assert first.ran == 2 and len(sweep.load_sweep(out)) == 2
    assert "**Incomplete**: 2 of 6 runs" in (out / "summary.md").read_text()
    with pytest.raises(ParameterError, match="is not empty; pass resume"):
        sweep.run_sweep(_spec(), out, workers=1, quiet=True)
    with pytest.raises(ParameterError, match="holds a sweep of another spec"):
        sweep.run_sweep(_spec(duration=2.1), out, workers=1, quiet=True, resume=True)
    rest = sweep.run_sweep(_spec(), out, workers=1, quiet=True, resume=True, figures=False)
    assert (rest.skipped, rest.ran) == (2, 4)
    _same(one_worker.table, rest.table)
    again = sweep.run_sweep(_spec(), out, workers=1, quiet=True, resume=True, figures=False)
    assert again.ran == 0
    _same(one_worker.table, sweep.load_sweep(out))


def test_non_sweep_folder_is_refused(tmp_path):
    (tmp_path / "x.txt").write_text("mine")
    with pytest.raises(ParameterError, match="holds no sweep"):
        sweep.run_sweep(_spec(), tmp_path, workers=1, quiet=True, resume=True)


# ---------------------------------------------------------------------------------------------
# exodyn sweep
# ---------------------------------------------------------------------------------------------


@native
def test_sweep_command(tmp_path, capsys):
    from sim.cli import main
    from sim.model.scenario import scenario_path

    (tmp_path / "mine.toml").write_text(scenario_path("set1").read_text())
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'scenario = "mine.toml"\ncontrollers = ["fsmc-c3-l1"]\nduration = 0.3\nbackend = "native"\n'
        "[grid]\nplant.added_payload_mass = [0.0, 2.72]\n"
    )
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "2 runs (0 already in" in text and "complete 2, diverged 0, error 0" in text
    table = sweep.load_sweep(out)
    assert list(table["plant.added_payload_mass"]) == [0.0, 2.72]
    assert (out / "spec.toml").read_text() == spec.read_text()
    assert (out / "summary.md").is_file() and (out / "runs.csv").is_file()
    # the point with 2.72 kg is Set 2 (the payload in the plant only): the same run directly
    from sim import simulate

    set2 = simulate("set2", "fsmc-c3-l1", "paper", 0.3, backend="native").metrics()
    assert table["l2_x"].iloc[1] == set2.x.l2 and table["max_y"].iloc[1] == set2.y.max
    assert table["l2_x"].iloc[1] != table["l2_x"].iloc[0]
    assert (
        main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet", "--resume"]) == 0
    )
    assert "2 runs (2 already in" in capsys.readouterr().out
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 2
    assert "is not empty; pass resume (--resume)" in capsys.readouterr().err
    spec.write_text(spec.read_text().replace("[0.0, 2.72]", "[0.0, 2e3]"))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o2"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert (
        "exodyn sweep: error:" in err
        and "added_payload_mass' = 2000.0 is out of range; allowed [0, 1000] kg" in err
    )


def test_packaged_frequency_spec():
    spec = sweep.load_spec("frequency")
    assert spec.controllers == ("farc-c2-l1", "fsmc-c3-l1") and spec.metrics_from == 1.0
    w = np.array(spec.grid["human.omega"])
    assert (
        len(w) == 25
        and w[0] / (2 * math.pi) == pytest.approx(0.1)
        and w[-1] / (2 * math.pi) == pytest.approx(3.0)
    )
    # the window after metrics_from holds a whole period of the slowest motion
    assert spec.duration - spec.metrics_from >= 2 * math.pi / w[0]
    points = sweep.expand_points(spec)  # every point validated by the scenario loader
    assert points[0].definition["posture"] == {"offset": [-1.759]}
    with pytest.raises(ParameterError, match="not a file nor a packaged spec"):
        sweep.load_spec("frequencies")


@native
def test_a_scenario_naming_a_gains_file_is_swept_with_it(tmp_path):
    # the base scenario names a gains file next to it (relative path); the sweep's runs use
    # it as a direct run of the scenario does, and a design.* override starts from it
    from arc.gains import gains_path
    from sim import simulate
    from sim.model.scenario import scenario_path

    folder = tmp_path / "mine"
    folder.mkdir()
    gains = gains_path("default").read_text().replace("[10.0, 60.0, 500.0]", "[10.0, 55.0, 500.0]")
    (folder / "g.toml").write_text(gains)
    (folder / "s.toml").write_text('gains = "g.toml"\n' + scenario_path("set1").read_text())
    spec = sweep.load_spec(
        {
            "scenario": str(folder / "s.toml"),
            "controllers": ["farc-c2-l1"],
            "duration": 0.3,
            "backend": "native",
            "grid": {"plant.added_payload_mass": [0.0]},
        }
    )
    table = sweep.run_sweep(spec, tmp_path / "out", workers=1, quiet=True).table
    direct = simulate(str(folder / "s.toml"), "farc-c2-l1", "paper", 0.3, backend="native")
    default = simulate("set1", "farc-c2-l1", "paper", 0.3, backend="native")
    assert table["l2_x"].iloc[0] == direct.metrics().x.l2
    assert direct.metrics().x.l2 != default.metrics().x.l2  # the file's w_d2 = 55 rad/s acts
    # a design.* point starts from the scenario's file: w_d2 = 55 kept, xi_d1 replaced
    spec2 = sweep.load_spec(
        {
            "scenario": str(folder / "s.toml"),
            "controllers": ["farc-c2-l1"],
            "duration": 0.3,
            "backend": "native",
            "grid": {"design.rule.damping[0]": [1.0]},
        }
    )
    swept = sweep.run_sweep(spec2, tmp_path / "out2", workers=1, quiet=True).table
    assert swept["l2_x"].iloc[0] == direct.metrics().x.l2  # xi_d1 = 1.0 is the file's own


# ---------------------------------------------------------------------------------------------
# Reliability: damaged files, absurd sizes, bad schedulers, warnings
# ---------------------------------------------------------------------------------------------

TINY = {"scenario": "set1", "controllers": ["farc-c2-l1"], "duration": 0.05}


def _tiny(**grid):
    return sweep.load_spec({**TINY, "grid": grid or {"human.omega": [1.0, 2.0, 3.0]}})


def test_a_damaged_part_is_named_moved_aside_and_run_again(tmp_path):
    out = tmp_path / "s"
    whole = sweep.run_sweep(_tiny(), tmp_path / "whole", workers=1, quiet=True, figures=False)
    sweep.run_sweep(_tiny(), out, workers=1, quiet=True, limit=2, figures=False)
    (part,) = (out / "parts").glob("part-*.parquet")
    part.write_bytes(part.read_bytes()[:50])  # truncated
    stream = io.StringIO()
    rest = sweep.run_sweep(
        _tiny(), out, workers=1, quiet=True, resume=True, figures=False, file=stream
    )
    assert f"part {part.name} is damaged" in stream.getvalue() and "run again" in stream.getvalue()
    assert rest.notes and (rest.skipped, rest.ran) == (0, 3)
    assert (out / "parts" / "damaged" / part.name).is_file()
    _same(whole.table, rest.table)


def test_load_sweep_rebuilds_a_corrupt_table_or_names_it(tmp_path):
    out = tmp_path / "s"
    done = sweep.run_sweep(_tiny(), out, workers=1, quiet=True, figures=False)
    (out / "runs.parquet").write_bytes(b"junk, not parquet")
    _same(done.table, sweep.load_sweep(out))  # rebuilt from the intact parts
    for p in (out / "parts").glob("part-*.parquet"):
        p.unlink()
    with pytest.raises(ParameterError, match=r"runs.parquet: corrupt .* no intact part"):
        sweep.load_sweep(out)


@pytest.mark.parametrize(
    ("table", "what"),
    [
        ({"random": {"n": 1_000_000_000, "plant.bulk_modulus": {"uniform": [5e8, 9e8]}}}, "1e+09"),
        ({"grid": {"human.omega": {"geomspace": [0.1, 10.0, 10_000_000]}}}, "1e+07"),
    ],
)
def test_an_absurd_sweep_is_refused_before_expanding_with_the_estimate(table, what):
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    with pytest.raises(
        ParameterError, match=rf"{re.escape(what)} point\(s\).*core-hour.*GiB to hold them"
    ):
        sweep.load_spec({"scenario": "set1", **table})
    assert time.perf_counter() - t0 < 2.0
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # kB


def test_spec_checks_before_any_run(tmp_path):
    with pytest.raises(ParameterError, match=r"\[grid\] names no parameter"):
        sweep.load_spec({**TINY, "grid": {}})
    with pytest.raises(ParameterError, match=r"key 'duration' = 200000.0 is out of range"):
        sweep.load_spec({**TINY, "duration": 2e5})
    with pytest.raises(ParameterError, match=r"key 'backend' = 'nosuch'; allowed: .*python"):
        sweep.load_spec({**TINY, "backend": "nosuch"})


def test_the_live_backend_registry_is_consulted(monkeypatch):
    import sim.backends

    names = sim.backends.backend_names()
    monkeypatch.setattr(sim.backends, "backend_names", lambda: (*names, "later"))
    assert sweep.load_spec({**TINY, "backend": "later"}).backend == "later"


def test_numpy_warnings_stay_off_the_terminal(tmp_path, capfd):
    out = tmp_path / "s"
    spec = _tiny(**{"human.omega": [1e300]})
    done = sweep.run_sweep(spec, out, workers=1, quiet=True, figures=True)
    assert "RuntimeWarning: overflow" in done.table["message"].iloc[0]
    captured = capfd.readouterr()
    assert "Warning" not in captured.err + captured.out


def test_a_sweep_that_never_started_leaves_no_folder(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    out = tmp_path / "never"
    with pytest.raises(
        ParameterError, match=rf"scheduler 'tcp://127.0.0.1:{port}': cannot connect"
    ):
        sweep.run_sweep(_tiny(), out, scheduler=f"tcp://127.0.0.1:{port}", quiet=True)
    assert not out.exists()


@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("not a url::", "'not a url::' is not an address"),
        ("ftp://example.org:21", "scheme 'ftp' is not a Dask scheduler's"),
        ("tcp://127.0.0.1:1", "'tcp://127.0.0.1:1': cannot connect within"),
    ],
)
def test_sweep_command_bad_scheduler_is_one_line_exit_2(tmp_path, capsys, address, message):
    from sim.cli import main

    code = main(["sweep", "frequency", "--out", str(tmp_path / "o"), "--scheduler", address])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    errors = [line for line in err.splitlines() if "error:" in line]
    assert len(errors) == 1 and message in errors[0]  # one line (argparse adds its usage)
    assert not (tmp_path / "o").exists()
