"""``exodyn compare`` on a walking scenario (docs/walking_studies.md): the table's figures are
the runs' own metrics (and the L2 of a phase the closed sum over its samples), a set that stops
is reported with its status and partial figures beside the others, the figure has two panels
with one line per set over the human's single support in the middle of the run, the options
reach the runs, and the stance compare writes what it always wrote.

Native backend, runs of 1 s or less; one walking comparison shared by the tests that read it.
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest
from cli_helpers import SHORT, assert_one_line_error, is_png, run
from walking_helpers import STOPPING, T_STOP, stopping_set_registered

from arc.controller_set import CONTROLLER_NAMES, PAPER_CONTROLLERS
from exodyn.errors import ParameterError
from sim import cli, report
from sim.report.walking import WALKING_COLUMNS, walking_row
from sim.report.walking_figure import plot_walking_comparison, single_support_window
from sim.results.result import SimulationResult

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

DURATION = "1.0"  # s


@pytest.fixture(scope="module")
def stopping_set():
    """The walking family's builder with STOPPING registered too (restored after)."""
    with stopping_set_registered() as name:
        yield name


@pytest.fixture(scope="module")
def comparison(tmp_path_factory, stopping_set):
    """``compare --scenario walk --controllers walk-pd,walk-test-stop`` written to a folder."""
    out = tmp_path_factory.mktemp("walking") / "cmp"
    argv = ["compare", "--scenario", "walk", "--controllers", f"walk-pd,{stopping_set}"]
    argv += ["--duration", DURATION, "--backend", "native", "--out", str(out), "--quiet"]
    code = cli.main(argv)
    return code, out


def _phase_l2(result: SimulationResult, signal: str, mode: int) -> float:
    """sqrt(sum |F_k|^2 dt_k / sum dt_k) over the samples of a mode, dt_k = t_{k+1} - t_k."""
    t = result.time
    dt = np.append(np.diff(t), 0.0)
    mask = np.rint(np.asarray(result["mode"]).reshape(-1)) == mode
    mag2 = np.sum(np.asarray(result[signal]).reshape(t.size, -1)[mask] ** 2, axis=1)
    return math.sqrt(float(np.sum(mag2 * dt[mask]) / np.sum(dt[mask])))


def test_the_table_holds_the_runs_metrics(comparison):
    code, out = comparison
    assert code == cli.EXIT_FAILED  # one set did not complete
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics) == ["walk-pd", STOPPING]
    result = SimulationResult.load(out / "walk-pd")
    own = result.metrics().as_dict()
    assert metrics["walk-pd"]["metrics"] == json.loads(json.dumps(own))
    # an independent sum over the saved signals: left support (mode 1), the right strap swings
    left = metrics["walk-pd"]["metrics"]["phases"]["left"]
    assert left["force_back"]["l2"] == pytest.approx(_phase_l2(result, "F_back", 1), rel=1e-12)
    assert left["force_foot"]["l2"] == pytest.approx(
        _phase_l2(result, "F_foot_right", 1), rel=1e-12
    )
    rows = {
        r["controller"]: r for r in csv.DictReader(io.StringIO((out / "table.csv").read_text()))
    }
    expected = walking_row(own)
    for column, unit in WALKING_COLUMNS.items():
        cell = rows["walk-pd"][f"{column}_{unit}"]
        assert (cell == "") == (expected[column] is None), column
        if cell:
            assert float(cell) == expected[column], column  # %.17g: the same float
    assert rows["walk-pd"]["status"] == "complete"
    table = (out / "table.md").read_text()
    assert f"| walk-pd | {left['force_back']['l2']:.4g} |" in table
    assert "Complete: walk-pd." in table and f"Not complete: {STOPPING} (diverged)." in table


def test_a_set_that_stops_keeps_its_status_and_partial_figures(comparison):
    _, out = comparison
    metrics = json.loads((out / "metrics.json").read_text())
    stopped = metrics[STOPPING]
    assert stopped["status"] == "diverged" and f"t = {T_STOP:.6f} s" in stopped["message"]
    partial = SimulationResult.load(out / STOPPING)
    assert partial.time[-1] < T_STOP <= float(DURATION)
    assert stopped["metrics"]["duration"] == pytest.approx(partial.time[-1] - partial.time[0])
    # its figures are those of its partial run, the other set's are its whole run's
    assert stopped["metrics"]["phases"]["double"]["force_back"]["l2"] == pytest.approx(
        _phase_l2(partial, "F_back", 0), rel=1e-12
    )
    assert metrics["walk-pd"]["metrics"]["duration"] == pytest.approx(float(DURATION))
    record = json.loads((out / cli.RUN_MARKER).read_text())
    assert [(r["controller"], r["status"]) for r in record["runs"]] == [
        ("walk-pd", "complete"),
        (STOPPING, "diverged"),
    ]
    assert f"| {STOPPING} [diverged] |" in (out / "table.md").read_text()


def test_the_window_is_the_humans_single_support_in_the_middle_of_the_run():
    from exodyn.gait import load_gait

    gait = load_gait(overrides={"stride_period": 1.0, "duty_factor": 0.6, "step_length": 0.5})
    # single supports [0.1, 0.5] (left swings), [0.6, 1.0], [1.1, 1.5] (s): the middle of a 2 s
    # run, 1.0 s, is nearest 0.8 s; widened by a quarter of 0.4 s on each side
    w = single_support_window(gait.events(2.0), 2.0)
    assert (w.lift_off, w.touch_down, w.swing, w.phase) == (0.6, 1.0, "right", "left")
    assert (w.start, w.end) == pytest.approx((0.5, 1.1), abs=1e-12)
    # every set stopped at 0.44 s: the first single support begun, to the end of the span
    w = single_support_window(gait.events(10.0), 0.44)
    assert w.swing == "left" and w.end == 0.44
    assert (w.lift_off, w.touch_down, w.start) == pytest.approx((0.1, 0.5, 0.0), abs=1e-12)
    assert single_support_window(gait.events(10.0), 0.05) is None  # no lift-off yet


def test_the_figure_has_two_panels_and_one_line_per_set(comparison, tmp_path):
    _, out = comparison
    assert is_png(out / "figure.png")
    results = {
        "walk-pd": SimulationResult.load(out / "walk-pd"),
        f"{STOPPING} [diverged]": SimulationResult.load(out / STOPPING),
    }
    window = single_support_window([(0.1, "lift-off", "left"), (0.5, "touch-down", "left")], 1.0)
    fig = plot_walking_comparison(results, window, tmp_path / "f.png")
    assert is_png(tmp_path / "f.png") and len(fig.axes) == 2
    for ax, signal in zip(fig.axes, ("F_back", "F_foot_left"), strict=True):
        lines = {ln.get_label(): ln for ln in ax.lines if ln.get_label() in results}
        assert list(lines) == list(results)  # one per set, the stopped one too
        t = results["walk-pd"].time
        keep = (t >= window.start - 1e-12) & (t <= window.end + 1e-12)
        force = np.asarray(results["walk-pd"][signal]).reshape(t.size, -1)[keep]
        np.testing.assert_array_equal(lines["walk-pd"].get_ydata(), np.linalg.norm(force, axis=1))
        assert ax.get_xlim() == pytest.approx((window.start, window.end))


def test_hydraulics_and_sensors_reach_every_walking_run(capsys, monkeypatch):
    import sim.api

    seen = []

    def refuse(scenario, controller, **kwargs):
        seen.append((controller, kwargs.get("hydraulics"), kwargs.get("sensors")))
        raise ParameterError("refused here")

    monkeypatch.setattr(sim.api, "simulate", refuse)
    code, _, err = run(
        capsys,
        "compare", "--scenario", "walk", "--controllers", "walk-pd,walk-farc-c2",
        "--duration", "0.01", "--hydraulics", "realistic", "--sensors", "realistic", "--quiet",
    )  # fmt: skip
    assert code == cli.EXIT_USAGE  # every run refused alike: one usage error
    assert_one_line_error(err, "refused here")
    assert seen == [(c, "realistic", "realistic") for c in ("walk-pd", "walk-farc-c2")]


def test_realistic_hydraulics_says_which_sets_complete(capsys):
    code, out, _ = run(
        capsys,
        "compare", "--scenario", "walk", "--controllers", "walk-pd,walk-farc-c2",
        "--duration", "0.2", "--backend", "native", "--hydraulics", "realistic", "--quiet",
    )  # fmt: skip
    # with the realistic valves walk-pd walks (its spools start where the cylinders' forces
    # are steady); walk-farc-c2's trailing foot slips in the first double support
    assert code == cli.EXIT_FAILED
    assert "Complete: walk-pd." in out and "Not complete: walk-farc-c2 (slip)." in out


def test_controllers_of_the_other_family_are_usage_errors(capsys):
    code, _, err = run(capsys, "compare", "--scenario", "walk", "--controllers", "farc-c2-l1")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--controllers", "farc-c2-l1", "walk-pd")
    code, _, err = run(capsys, "compare", "--scenario", "set1", "--controllers", "walk-pd")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--controllers", "walk-pd", *CONTROLLER_NAMES)
    code, _, err = run(capsys, "compare", "--scenario", "walk", "--interface", "cuff")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--interface", "[walking] interface")


def test_the_stance_compare_writes_what_it_wrote(capsys, tmp_path):
    from sim.api import simulate
    from sim.cli.runs import metrics_dict

    out = tmp_path / "stance"
    code, _, err = run(
        capsys, "compare", "--out", str(out), "--duration", SHORT, "--backend", "native", "--quiet"
    )
    assert code == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics) == list(PAPER_CONTROLLERS)
    own = {}
    for name in PAPER_CONTROLLERS:  # the same runs made here, through the library
        result = simulate("set1", name, "paper", float(SHORT), backend="native")
        own[name] = {"status": "complete", "message": "", **metrics_dict(result)}
    assert metrics == json.loads(json.dumps(own))
    markdown = report.format_markdown_table(own, paper_text=report.PAPER_TABLE_TEXT["set1"])
    markdown += "\n\n'paper': Table 1 of the paper (T = 10 s, K = 1 N/m).\n"
    assert (out / "table.md").read_text() == markdown
    assert (out / "table.csv").read_text() == report.format_csv_table(own)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["figure.png", "metrics.json", "run.json", "table.csv", "table.md", *PAPER_CONTROLLERS]
    )
