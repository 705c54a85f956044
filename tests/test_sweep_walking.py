"""Sweeps on a walking scenario (docs/walking_studies.md): ``walking_speed`` sets the step
L = v T / 2 at the point's cadence (and the wearer's back then moves at v), a speed the gait
refuses is that point's error while the others run, the table holds each run's figures (a sum
over the saved signals), the summary's slope is the least-squares one, the keys are checked
with their ranges, swept presets reach the runs, and the packaged ``walking_speed`` spec maps
its grid and is refused by the gait exactly above 1.086 m/s at T = 1 s (1.1 to 1.4 m/s).

Native backend, walk-pd, runs of 1 s; one small sweep shared by the tests that read it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tomllib

import numpy as np
import pytest
from walking_helpers import STOPPING, stopping_set_registered

from exodyn.errors import ParameterError
from sim import cli
from sim.batch.sweep import expand_points, load_spec, load_sweep, sweep_tasks
from sim.batch.sweep.walking import is_gait_refusal
from sim.batch.sweep.walking_summary import fit_line
from sim.model.scenario import load_scenario
from sim.report.walking import WALKING_CONTROLLERS
from sim.results.result import SimulationResult

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

SPEEDS = [0.5, 0.7, 1.3]  # m/s at T = 1 s: 1.3 m/s leaves the stance leg's reach
METRICS_FROM = 0.2  # s


def _spec(**changes):
    data = {"scenario": "walk", "controllers": ["walk-pd"], "duration": 1.0, "backend": "native"}
    data.update(changes)
    return data


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """``exodyn sweep`` of walk-pd over SPEEDS, its runs saved."""
    folder = tmp_path_factory.mktemp("walking_sweep")
    spec = folder / "speeds.toml"
    spec.write_text(
        'scenario = "walk"\ncontrollers = ["walk-pd"]\nduration = 1.0\nbackend = "native"\n'
        f"metrics_from = {METRICS_FROM}\n[grid]\nwalking_speed = {SPEEDS}\n"
    )
    out = folder / "out"
    argv = ["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet", "--save-runs"]
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = cli.main(argv)
    return code, out, stdout.getvalue()


def test_walking_speed_sets_the_step_at_the_points_cadence():
    spec = load_spec(
        _spec(grid={"walking_speed": [0.5, 0.8], "gait.stride_period": [1.0, 1.4]}, duration=0.5)
    )
    points = expand_points(spec)
    assert len(points) == 4
    for p in points:
        v, period = p.values["walking_speed"], p.values["gait.stride_period"]
        assert p.definition["gait"]["stride_period"] == period
        assert p.definition["gait"]["step_length"] == pytest.approx(v * period / 2, rel=1e-15)


def test_walking_speed_without_a_cadence_takes_the_gaits_default(tmp_path):
    from exodyn.gait.parametric import DEFAULT_GAIT_FILE
    from exodyn.toml_writer import dumps
    from sim.model.scenario import scenario_path

    default = tomllib.loads(DEFAULT_GAIT_FILE.read_text())["gait"]["stride_period"]
    base = tomllib.loads(scenario_path("walk").read_text())
    del base["gait"]["stride_period"]
    (tmp_path / "w.toml").write_text(dumps(base))
    spec = load_spec(
        _spec(scenario="w.toml", grid={"walking_speed": [0.6]}, duration=0.5), tmp_path
    )
    (point,) = expand_points(spec)
    assert point.definition["gait"]["step_length"] == pytest.approx(0.6 * default / 2)


def test_a_refused_speed_is_that_points_error_and_the_others_run(sweep):
    code, out, stdout = sweep
    assert code == 0
    table = load_sweep(out)
    assert list(table["walking_speed"]) == SPEEDS and list(table["controller"]) == ["walk-pd"] * 3
    assert list(table["status"]) == ["complete", "complete", "error"]
    refused = table.iloc[2]
    assert "[gait]" in refused["message"] and "out of reach" in refused["message"]
    assert math.isnan(refused["left_back_l2"])
    assert np.all(np.isfinite(table.iloc[:2][["double_back_l2", "right_foot_l2"]].to_numpy()))
    assert "3 runs (0 already in" in stdout and "complete 2, diverged 0, error 1" in stdout
    summary = (out / "summary.md").read_text()
    assert "The gait refuses walking_speed = 1.3" in summary
    assert "walk-pd: first not complete at walking_speed = 1.3 (error:" in summary


def _l2_from(result: SimulationResult, signal: str, mode: int, start: float) -> float:
    """sqrt(sum |F_k|^2 dt_k / sum dt_k) over the samples of a mode at t >= start."""
    t = result.time
    keep = t >= start - 1e-9
    dt = np.append(np.diff(t[keep]), 0.0)
    mask = np.rint(np.asarray(result["mode"]).reshape(-1)[keep]) == mode
    force = np.asarray(result[signal]).reshape(t.size, -1)[keep][mask]
    return math.sqrt(float(np.sum(np.sum(force**2, axis=1) * dt[mask]) / np.sum(dt[mask])))


def test_the_table_holds_each_runs_figures_and_the_back_moves_at_the_speed(sweep):
    _, out, _ = sweep
    table = load_sweep(out)
    for k, v in enumerate(SPEEDS[:2]):
        result = SimulationResult.load(out / "runs" / f"{k:06d}-walk-pd")
        row = table.iloc[k]
        # the wearer's back advances 2 L per stride T: its mean speed is v
        t, x = result.time, np.asarray(result["x_h_back"])[:, 0]
        assert (x[-1] - x[0]) / (t[-1] - t[0]) == pytest.approx(v, rel=1e-9)
        assert row["right_back_l2"] == pytest.approx(
            _l2_from(result, "F_back", 2, METRICS_FROM), rel=1e-12
        )
        assert row["right_foot_l2"] == pytest.approx(
            _l2_from(result, "F_foot_left", 2, METRICS_FROM), rel=1e-12
        )


def test_the_summary_slope_is_the_least_squares_one(sweep):
    _, out, _ = sweep
    table = load_sweep(out)
    ok = table[table["status"] == "complete"]
    x, y = ok["walking_speed"].to_numpy(), ok["right_back_l2"].to_numpy()
    slope = (y[1] - y[0]) / (x[1] - x[0])  # two points: the line through them
    assert fit_line(x, y)[0] == pytest.approx(slope, rel=1e-12)
    row = next(
        r for r in (out / "summary.md").read_text().splitlines() if r.startswith("| walk-pd | ")
    )
    assert f" {slope:.3g} |" in row
    assert fit_line([1.0, 1.0], [2.0, 3.0]) is None  # one distinct speed: no line


@pytest.mark.parametrize(
    ("changes", "needles"),
    [
        ({"grid": {"walking_speed": [0.0]}}, ["walking_speed", "0.0", "(0, 3]", "m/s"]),
        ({"grid": {"walking_speed": [3.5]}}, ["walking_speed", "3.5", "(0, 3]"]),
        (
            {"grid": {"walking_speed": [0.5], "gait.step_length": [0.3]}},
            ["walking_speed", "gait.step_length"],
        ),
        ({"controllers": ["farc-c2-l1"]}, ["farc-c2-l1", "walk-pd", *WALKING_CONTROLLERS]),
        ({"interface": "cuff"}, ["interface", "[walking] interface"]),
        ({"grid": {"gains.high.K1": [1.0]}}, ["gains.high.K1", "walking.gains"]),
        ({"grid": {"hydraulics": ["nope"]}}, ["hydraulics", "nope"]),
        ({"hydraulics": "ideal", "grid": {"hydraulics": ["ideal"]}}, ["hydraulics", "both"]),
        ({"grid": {"gait.stride_period": [0.1]}}, ["stride_period", "0.1", "[0.2, 10]"]),
        ({"grid": {"plant.payload_mass": [300.0]}}, ["payload_mass", "300", "[0, 200] kg"]),
        ({"summary": {"crossover": {}}}, ["[summary]", "walking"]),
    ],
)
def test_bad_walking_keys_are_refused_naming_key_value_and_range(changes, needles):
    with pytest.raises(ParameterError) as info:
        expand_points(load_spec(_spec(duration=0.5, **changes)))
    for needle in needles:
        assert needle in str(info.value), (needle, str(info.value))


def test_walking_speed_needs_a_walking_scenario():
    with pytest.raises(ParameterError, match="'walking_speed' needs a walking scenario"):
        load_spec({"scenario": "set1", "grid": {"walking_speed": [1.0]}, "duration": 0.01})


def test_swept_presets_reach_the_runs():
    spec = load_spec(_spec(grid={"hydraulics": ["ideal", "realistic"]}, sensors="ideal"))
    points = expand_points(spec)
    tasks, _ = sweep_tasks(spec, points, "native")
    assert [(t.hydraulics, t.sensors) for t in tasks] == [
        ("ideal", "ideal"),
        ("realistic", "ideal"),
    ]
    assert all(t.metrics_from == spec.metrics_from and t.controller == "walk-pd" for t in tasks)


def test_the_packaged_walking_speed_sweep():
    spec = load_spec("walking_speed")  # what `exodyn sweep walking_speed` reads
    assert spec.family == "walking" and spec.controllers == WALKING_CONTROLLERS
    speeds = spec.grid["walking_speed"]
    assert speeds == pytest.approx(np.linspace(0.4, 1.4, 11).tolist(), abs=1e-12)
    # half a stride holds every pose of both legs (the right foot's schedule is the left's half
    # a stride later); the refusals are checked below, one load per point
    short = dataclasses.replace(spec, duration=0.5, metrics_from=0.0)
    points = expand_points(short, validate=False)
    refused = []
    for p in points:
        assert p.definition["gait"]["step_length"] == pytest.approx(p.values["walking_speed"] / 2)
        try:
            load_scenario(p.definition, "point")
        except ParameterError as exc:
            assert is_gait_refusal(exc)
            refused.append(round(p.values["walking_speed"], 6))
    assert refused == [1.1, 1.2, 1.3, 1.4]


def test_a_set_that_stops_before_metrics_from_is_its_row_beside_the_others(tmp_path):
    from sim.batch.sweep import run_sweep

    with stopping_set_registered():
        spec = _spec(
            controllers=["walk-pd", STOPPING],
            grid={"walking_speed": [0.5, 0.6]},
            duration=0.4,
            metrics_from=0.35,  # after the stop
        )
        table = run_sweep(load_spec(spec), tmp_path / "out", workers=1, quiet=True).table
    assert list(table["controller"]) == ["walk-pd", STOPPING] * 2
    done, stopped = table.iloc[2], table.iloc[3]
    assert (done["status"], stopped["status"]) == ("complete", "diverged")
    assert np.isfinite(done["right_back_l2"]) and math.isnan(stopped["right_back_l2"])
    # the last sample logged: one control period before the command that failed
    assert (done["reached"], stopped["reached"]) == pytest.approx((0.4, 0.299), abs=1e-12)
    assert stopped["message"].startswith("t = 0.300000 s") and "metrics:" not in stopped["message"]
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert f"{STOPPING}: first not complete at walking_speed = 0.5 (diverged: t = 0.3" in summary
