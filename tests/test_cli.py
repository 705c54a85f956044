"""Tests of the command line (sim.cli), the report logic (sim.report) and sim.runtime.progress.

Commands run in-process through :func:`sim.cli.main` on very short durations (the Python
backend costs about 10-30 s of wall time per simulated second); the report functions are
checked on synthetic metrics and against the closed forms of docs/design.md §6.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import sim.api
from arc.controller_set import CONTROLLER_NAMES, PAPER_CONTROLLERS
from exodyn.errors import SimulationError
from sim import cli, report
from sim.results.result import RESULT_FILES, SimulationResult
from sim.runtime.progress import ProgressBar, expected_wall_time, progress_bar

ROOT = Path(__file__).resolve().parents[1]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SHORT = "0.01"  # s: 10 control periods, enough for every metric


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """Run ``exodyn argv`` in-process; return (exit code, stdout, stderr)."""
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(err: str, *needles: str) -> None:
    """A usage error: no traceback, an ``error:`` line naming the problem."""
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG_MAGIC


def synthetic_result(n: int = 51, status: str = "complete", controller: str = "farc-c2-l1"):
    """A small result of the right shape, with the parameters the closed form reads."""
    t = np.arange(n) * 1e-3
    wave = 0.01 * np.sin(np.pi * t / 2 - np.pi / 2)
    x_h = np.column_stack([-0.0499 + wave, 1.0869 + wave])
    x_e = np.column_stack([x_h - 1e-5 * np.sin(t)[:, None], np.full(n, -1.759)])
    force = 1.0 * (x_h - x_e[:, :2])
    u = np.column_stack([0.1 * np.sin(10 * t), 0.2 * np.cos(10 * t)])
    return SimulationResult(
        signals={"t": t, "F_hm": force, "u": u, "u_cmd": u, "x_h": x_h, "x_e": x_e},
        scenario={"name": "set1", "duration": float(t[-1])},
        parameters={
            "plant": {"interface": {"stiffness": [1.0, 1.0], "damping": [0.0, 0.0]}},
            "gains": {
                "high": {"K1": [20.0, 20.0], "Gamma1": [0.0, 0.0, 100.0, 100.0]},
                "high_c1": {"K1": [1.0, 5.0], "Gamma1": [0.0, 0.0, 5.0, 15.0]},
            },
        },
        controller=controller,
        backend="python",
        meta={"status": status, "message": f"synthetic {status}", "wall_time": 0.0},
    )


def paper_set1_signals(duration: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Set 1's x_h over ``duration`` at 1 ms."""
    t = np.arange(int(round(duration / 1e-3)) + 1) * 1e-3
    wave = 0.01 * np.sin(np.pi * t / 2 - np.pi / 2)
    return t, np.column_stack([-0.0499 + wave, 1.0869 + wave])


# --------------------------------------------------------------------------------------------
# Parsing and usage errors (no simulation)
# --------------------------------------------------------------------------------------------


def test_version(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0
    import exodyn

    assert out.strip() == f"exodyn {exodyn.__version__}"


def test_no_command_is_a_usage_error(capsys):
    code, _, err = run(capsys)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "choose a command")


def test_no_command_lists_every_command(capsys):
    _, _, err = run(capsys)
    line = next(line for line in err.splitlines() if "error:" in line)
    assert line == (
        "exodyn: error: choose a command: simulate, compare, paper, tune, view, sweep, optimise "
        "or study"
    )
    code, out, _ = run(capsys, "--help")
    assert code == cli.EXIT_OK
    for command in ("simulate", "compare", "paper", "tune", "view", "sweep", "optimise", "study"):
        assert re.search(rf"^\s+{command}\s", out, re.MULTILINE), (command, out)


def test_unknown_controller_lists_the_valid_names(capsys):
    code, _, err = run(capsys, "simulate", "--controller", "farc-c9-l1")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--controller", "farc-c9-l1", *CONTROLLER_NAMES)


def test_unknown_controller_in_a_list(capsys):
    code, _, err = run(capsys, "compare", "--controllers", "farc-c2-l1,pid")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--controllers", "'pid'", *CONTROLLER_NAMES)


def test_unknown_scenario(capsys):
    code, _, err = run(capsys, "simulate", "--scenario", "set9")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--scenario", "set9", "set1, set2, set3, set4")


@pytest.mark.parametrize("value", ["-1", "0", "abc", "nan", "inf"])
def test_bad_duration(capsys, value):
    code, _, err = run(capsys, "simulate", "--duration", value)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--duration", repr(value))


def test_duration_shorter_than_a_control_period(capsys):
    code, _, err = run(capsys, "simulate", "--duration", "0.0002")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--duration", "control period")


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["paper"], "--out"),
        (["paper", "--out", "x", "--jobs", "0"], "--jobs"),
        (["paper", "--out", "x", "--sets", "set5"], "set5"),
        (["simulate", "--backend", "gpu"], "--backend"),
        (["simulate", "--interface", "soft"], "--interface"),
        (["simulate", "--integrator", "euler"], "--integrator"),
    ],
)
def test_other_usage_errors(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, needle)


def test_force_never_replaces_a_folder_without_exodyn_output(capsys, tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    for command in ("simulate", "compare"):
        code, _, err = run(capsys, command, "--out", str(folder), "--force", "--duration", SHORT)
        assert code == cli.EXIT_USAGE
        assert_one_line_error(err, str(folder), "even with --force")
    code, _, err = run(capsys, "paper", "--out", str(folder), "--force", "--duration", SHORT)
    assert code == cli.EXIT_USAGE
    assert (folder / "thesis.tex").read_text() == "precious"


def test_check_output_folder(tmp_path):
    cli.check_output_folder(tmp_path / "new", False, "meta.json")
    (tmp_path / "empty").mkdir()
    cli.check_output_folder(tmp_path / "empty", False, "meta.json")
    full = SimulationResult.load(synthetic_result().save(tmp_path / "full")).save(
        tmp_path / "full2"
    )
    with pytest.raises(cli.UsageError, match="--force"):
        cli.check_output_folder(full, False, "meta.json")
    cli.check_output_folder(full, True, "meta.json")
    with pytest.raises(cli.UsageError, match=r"no exodyn output marker \(run.json with format"):
        cli.check_output_folder(full, True, "compare")
    (tmp_path / "file").write_text("x")
    with pytest.raises(cli.UsageError, match="is a file"):
        cli.check_output_folder(tmp_path / "file", True, "meta.json")


def test_tune_is_delegated(capsys):
    code, out, _ = run(capsys, "tune")
    assert code == 0
    assert "K1" in out and "Gamma3" in out and "250000" in out
    code, out, _ = run(capsys, "tune", "--json")
    assert code == 0
    assert json.loads(out)
    code, _, err = run(capsys, "tune", "--no-such-option")
    assert code == cli.EXIT_USAGE


def test_tune_help_shows_all_its_options(capsys):
    code, out, _ = run(capsys, "tune", "--help")
    assert code == cli.EXIT_OK
    for option in (
        "--from-leg",
        "--leg",
        "--gains",
        "--out",
        "--scenario",
        "--interface",
        "--bandwidth",
        "--damping",
        "--m-ea-max",
        "--kf-max",
        "--beta-ratio",
        "--phi3-min",
        "--yf-min",
        "--phi4-min",
        "--json",
    ):
        assert re.search(rf"^\s+{option}\b", out, re.MULTILINE), (option, out)
    assert "(default: 10 60 500)" in " ".join(out.split())  # the paper's example, Sec. 4.1


def test_python_dash_m_sim_cli():
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-m", "sim.cli", "simulate", "--controller", "nope"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == cli.EXIT_USAGE
    assert_one_line_error(done.stderr, "nope")
    done = subprocess.run(
        [sys.executable, "-m", "sim.cli", "--version"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0 and done.stdout.startswith("exodyn ")


# --------------------------------------------------------------------------------------------
# Failed and interrupted runs (the loop replaced by a stub)
# --------------------------------------------------------------------------------------------


def test_diverged_run_saves_the_partial_result_and_exits_1(capsys, monkeypatch, tmp_path):
    partial = synthetic_result(status="diverged")

    def diverging(*args, **kwargs):
        error = SimulationError("pressure P1 of the knee left [0, Ps + margin] at t = 0.042 s")
        error.result = partial
        raise error

    monkeypatch.setattr(cli.runs, "simulate", diverging)
    out_dir = tmp_path / "run"
    code, out, err = run(capsys, "simulate", "--out", str(out_dir), "--quiet")
    assert code == cli.EXIT_FAILED
    assert "Traceback" not in err
    assert "diverged" in err and "t = 0.042 s" in err and "P1" in err
    assert all((out_dir / name).is_file() for name in RESULT_FILES)
    assert SimulationResult.load(out_dir).status == "diverged"


def test_interrupted_run_is_saved_and_exits_130(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(
        cli.runs, "simulate", lambda *a, **k: synthetic_result(status="interrupted")
    )
    out_dir = tmp_path / "run"
    code, out, err = run(capsys, "simulate", "--out", str(out_dir), "--quiet")
    assert code == cli.EXIT_INTERRUPTED
    assert "[F]_M" in out
    assert SimulationResult.load(out_dir).status == "interrupted"


def test_interrupted_compare_keeps_the_finished_runs(capsys, monkeypatch, tmp_path):
    calls = []

    def fake(scenario, controller, *args, **kwargs):
        calls.append(controller)
        return synthetic_result(
            controller=controller, status="interrupted" if len(calls) == 2 else "complete"
        )

    monkeypatch.setattr(sim.api, "simulate", fake)  # compare's runs: the batch's run task
    out_dir = tmp_path / "cmp"
    code, _, _ = run(capsys, "compare", "--out", str(out_dir), "--quiet")
    assert code == cli.EXIT_INTERRUPTED
    assert calls == list(PAPER_CONTROLLERS[:2])  # no run after the interrupt
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert list(metrics) == list(PAPER_CONTROLLERS[:2])
    record = json.loads((out_dir / cli.RUN_MARKER).read_text())
    assert [r["status"] for r in record["runs"]] == ["complete", "interrupted"]


def test_unavailable_backend_is_a_usage_error(capsys, monkeypatch):
    # As where the extension is not built: importing it fails, whatever is installed here.
    import importlib

    from exodyn import native_config
    from exodyn.errors import BackendUnavailableError

    real_import = importlib.import_module

    def no_extension(name, *args, **kwargs):
        if name == "exodyn._native":
            raise ImportError("No module named 'exodyn._native'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(native_config.importlib, "import_module", no_extension)
    with pytest.raises(BackendUnavailableError, match="the native backend is not available"):
        native_config.load_native()
    code, out, err = run(capsys, "simulate", "--backend", "native", "--duration", SHORT, "--quiet")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "native backend is not available", "exodyn._native")
    assert out == ""


# --------------------------------------------------------------------------------------------
# Commands on short runs
# --------------------------------------------------------------------------------------------


def test_simulate_default_prints_the_metrics_table(capsys):
    code, out, err = run(capsys, "simulate", "--duration", SHORT, "--quiet")
    assert code == 0, err
    assert "[F]_M (N)" in out and "L2[F] (N)" in out
    assert err == ""  # --quiet: no progress bar, no notes


def test_simulate_out_plot_and_force(capsys, tmp_path):
    out_dir = tmp_path / "one"
    argv = ["simulate", "--duration", SHORT, "--out", str(out_dir), "--plot", "--quiet"]
    code, _, err = run(capsys, *argv, "--scenario", "set4", "--controller", "fsmc-c3-l1")
    assert code == 0, err
    assert all((out_dir / name).is_file() for name in RESULT_FILES)
    assert is_png(out_dir / "result.png")
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert set(metrics["x"]) == {"max", "final", "l2", "u_max"}
    saved = SimulationResult.load(out_dir)
    assert saved.controller == "fsmc-c3-l1" and saved.scenario["name"] == "set4"

    code, _, err = run(capsys, *argv)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, str(out_dir), "--force")

    code, _, err = run(capsys, *argv, "--force")
    assert code == 0, err
    assert SimulationResult.load(out_dir).controller == "farc-c2-l1"


def test_simulate_plot_without_out_writes_to_the_working_folder(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "simulate", "--duration", SHORT, "--plot", "--quiet")
    assert code == 0, err
    assert is_png(tmp_path / cli.DEFAULT_PLOT_FILE)
    code, _, err = run(capsys, "simulate", "--duration", SHORT, "--plot", "--quiet")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, cli.DEFAULT_PLOT_FILE, "--force")


def test_simulate_html_calls_the_view(capsys, monkeypatch, tmp_path):
    import types

    written = {}
    fake = types.ModuleType("sim.view")

    def write_html(result, path):
        written["controller"] = result.controller
        Path(path).write_text("<html></html>")
        return Path(path)

    fake.write_html = write_html  # type: ignore[attr-defined]
    fake.view_live = lambda result, **kw: None  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "sim.view", fake)
    page = tmp_path / "replay.html"
    code, _, err = run(capsys, "simulate", "--duration", SHORT, "--html", str(page), "--quiet")
    assert code == 0, err
    assert page.read_text() == "<html></html>" and written["controller"] == "farc-c2-l1"


def test_compare_writes_what_it_promises(capsys, tmp_path):
    out_dir = tmp_path / "cmp"
    code, out, err = run(
        capsys,
        "compare",
        "--scenario",
        "set1",
        "--out",
        str(out_dir),
        "--duration",
        SHORT,
        "--quiet",
    )
    assert code == 0, err
    for label in ("FARC + C1 + L1", "FARC + C2 + L1", "FSMC + C3 + L1", "[F]_M (N)", "u_M (V)"):
        assert label in out

    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert list(metrics) == list(PAPER_CONTROLLERS)  # exactly the public contract
    for entry in metrics.values():
        assert list(entry) == ["status", "message", "x", "y"]
        assert entry["status"] == "complete" and entry["message"] == ""
        for axis in ("x", "y"):
            assert list(entry[axis]) == ["max", "final", "l2", "u_max"]
            assert all(isinstance(v, float) and math.isfinite(v) for v in entry[axis].values())

    rows = list(csv.DictReader(io.StringIO((out_dir / "table.csv").read_text())))
    assert len(rows) == 6
    first = rows[0]
    assert (first["axis"], first["controller"]) == ("x", "farc-c1-l1")
    assert float(first["F_l2_N"]) == metrics["farc-c1-l1"]["x"]["l2"]
    table = (out_dir / "table.md").read_text()
    assert "| x | FARC + C2 + L1 |" in table and "2.41e-4" in table  # the paper's Table 1
    assert is_png(out_dir / "figure.png")
    for name in PAPER_CONTROLLERS:
        assert SimulationResult.load(out_dir / name).controller == name
    record = json.loads((out_dir / cli.RUN_MARKER).read_text())
    assert record["format"] == "exodyn-compare"
    assert {r["status"] for r in record["runs"]} == {"complete"}

    code, _, err = run(capsys, "compare", "--out", str(out_dir), "--duration", SHORT, "--quiet")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--force")
    code, _, err = run(
        capsys,
        "compare",
        "--out",
        str(out_dir),
        "--duration",
        SHORT,
        "--quiet",
        "--force",
        "--controllers",
        "fsmc-c3-l1",
    )
    assert code == 0, err
    assert list(json.loads((out_dir / "metrics.json").read_text())) == ["fsmc-c3-l1"]
    assert not (out_dir / "farc-c1-l1").exists()


def test_paper_writes_the_report(capsys, tmp_path):
    out_dir = tmp_path / "paper"
    code, out, err = run(capsys, "paper", "--out", str(out_dir), "--duration", SHORT, "--quiet")
    assert code == 0, err
    assert "Table 4 (set4)" in out
    for number in (1, 2, 3, 4):
        assert (out_dir / f"table{number}.md").is_file()
        assert (out_dir / f"table{number}.csv").is_file()
    for number in (4, 5, 6, 7):
        assert is_png(out_dir / f"figure{number}.png")
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert list(metrics) == list(report.PAPER_SETS)
    for by_controller in metrics.values():
        assert sorted(by_controller) == sorted(PAPER_CONTROLLERS)
    predictions = json.loads((out_dir / "predictions.json").read_text())
    assert set(predictions["set1"]["farc-c2-l1"]["x"]) == {"max", "final", "l2"}
    assert (out_dir / "set3" / "fsmc-c3-l1" / "meta.json").is_file()

    text = (out_dir / "report.md").read_text()
    for set_name, by_controller in report.PAPER_TABLE_TEXT.items():  # every number of Tables 1-4
        for by_axis in by_controller.values():
            for values in by_axis.values():
                for printed in values.values():
                    assert printed in text, (set_name, printed)
    assert text.count("ranking FARC + C2 + L1 < FSMC + C3 + L1 < FARC + C1 + L1 in L2[F]") == 8
    assert "[F]_F = [F]_M is not reproducible" in text
    assert "closed form" in text and "Horizon" in text
    assert "L2 FARC + C1 + L1 / FARC + C2 + L1" in text
    assert "L2 FSMC + C3 + L1 / FARC + C2 + L1" in text
    for number in (4, 5, 6, 7):
        assert f"(figure{number}.png)" in text


def test_paper_in_parallel(capsys, tmp_path):
    out_dir = tmp_path / "paper"
    code, _, err = run(
        capsys,
        "paper",
        "--out",
        str(out_dir),
        "--duration",
        SHORT,
        "--quiet",
        "--jobs",
        "2",
        "--sets",
        "set4",
    )
    assert code == 0, err
    assert is_png(out_dir / "figure7.png")
    assert list(json.loads((out_dir / "metrics.json").read_text())) == ["set4"]
    text = (out_dir / "report.md").read_text()
    assert "Table 4" in text and "7.78e-4" in text and "Table 1" not in text


# --------------------------------------------------------------------------------------------
# sim.report on synthetic data
# --------------------------------------------------------------------------------------------


def synthetic_metrics(l2: dict[str, float]) -> dict:
    return {
        c: {a: {"max": 2 * v, "final": v, "l2": v, "u_max": 1.5} for a in ("x", "y")}
        for c, v in l2.items()
    }


def test_paper_tables_as_printed():
    t1 = report.PAPER_TABLES["set1"]
    assert dict(t1["farc-c1-l1"]["x"]) == {
        "max": 3.04e-2,
        "final": 5.10e-3,
        "l2": 5.8e-3,
        "u_max": 16.15,
    }
    assert dict(t1["fsmc-c3-l1"]["y"]) == {
        "max": 7.83e-4,
        "final": 7.83e-4,
        "l2": 5.54e-4,
        "u_max": 4.75,
    }
    assert report.PAPER_TABLES["set2"]["farc-c2-l1"]["x"]["u_max"] == 0.98
    assert report.PAPER_TABLES["set3"]["fsmc-c3-l1"]["x"]["max"] == 7.84e-4
    assert report.PAPER_TABLES["set3"]["farc-c1-l1"]["y"]["l2"] == 4.2e-3
    assert report.PAPER_TABLES["set4"]["fsmc-c3-l1"]["y"]["l2"] == 5.50e-4
    assert report.PAPER_TABLES["set4"]["farc-c1-l1"]["y"]["max"] == 1.37e-2
    assert report.PAPER_TABLE_TEXT["set1"]["farc-c1-l1"]["x"]["l2"] == "5.8e-3"
    assert report.final_equals_peak_count(report.PAPER_TABLES["set1"], rtol=0.0) == (5, 6)
    for s in report.PAPER_SETS:  # the paper's ranking holds in all its tables
        assert report.ranking_holds(report.PAPER_TABLES[s], "x")
        assert report.ranking_holds(report.PAPER_TABLES[s], "y")


def test_ranking_and_ratios():
    good = synthetic_metrics({"farc-c1-l1": 4e-3, "farc-c2-l1": 1e-4, "fsmc-c3-l1": 3e-4})
    assert report.ranking(good, "x") == ["farc-c2-l1", "fsmc-c3-l1", "farc-c1-l1"]
    assert report.ranking_holds(good, "y") is True
    ratios = report.l2_ratios(good)
    assert ratios["x"] == pytest.approx({"farc-c1-l1": 40.0, "fsmc-c3-l1": 3.0})
    line = report.ranking_sentence(good, "x", paper=report.PAPER_TABLES["set1"])
    assert "holds (1.00e-4 < 3.00e-4 < 4.00e-3 N); paper: holds" in line

    bad = synthetic_metrics({"farc-c1-l1": 2e-4, "farc-c2-l1": 1e-4, "fsmc-c3-l1": 3e-4})
    assert report.ranking_holds(bad, "x") is False
    line = report.ranking_sentence(bad, "x")
    assert "does not hold" in line
    assert line.endswith("ours: FARC + C2 + L1 < FARC + C1 + L1 < FSMC + C3 + L1")

    missing = {k: v for k, v in good.items() if k != "fsmc-c3-l1"}
    assert report.ranking_holds(missing, "x") is None
    assert (
        report.l2_ratios({**good, "farc-c2-l1": synthetic_metrics({"a": 0.0})["a"]})["x"][
            "farc-c1-l1"
        ]
        is None
    )


def test_tables_text_markdown_csv():
    ours = synthetic_metrics({"farc-c2-l1": 1.657e-4, "fsmc-c3-l1": 5.537e-4})
    text = report.format_text_table(ours, title="Set 1")
    assert text.splitlines()[0] == "Set 1"
    assert "FARC + C2 + L1" in text and "1.66e-4" in text and "1.50" in text
    markdown = report.format_markdown_table(
        ours, paper_text=report.PAPER_TABLE_TEXT["set1"], predictions=ours
    )
    lines = markdown.splitlines()
    assert len(lines) == 2 + 6  # header, rule, 3 controllers x 2 axes (C1 from the paper)
    assert "| x | FARC + C1 + L1 | n/a | 3.04e-2 | n/a |" in markdown
    assert "| y | FSMC + C3 + L1 | 1.11e-3 | 7.83e-4 | 1.11e-3 |" in markdown
    rows = list(csv.reader(io.StringIO(report.format_csv_table(ours))))
    assert rows[0] == ["axis", "controller", "F_max_N", "F_final_N", "F_l2_N", "u_max_V", "status"]
    assert rows[1][:2] == ["x", "farc-c2-l1"] and float(rows[1][4]) == 1.657e-4
    assert report.format_value(None) == "n/a" and report.format_value(float("nan")) == "n/a"
    assert report.format_value(16.15, "u_max") == "16.15"
    assert report.format_value(0.0035, "u_max") == "3.50e-3"
    assert report.controller_label("fsmc-c3-l1") == "FSMC + C3 + L1"


def test_paper_report_on_synthetic_data():
    ours = {s: {c: dict(v) for c, v in t.items()} for s, t in report.PAPER_TABLES.items()}
    ours["set3"] = synthetic_metrics({"farc-c1-l1": 1e-4, "farc-c2-l1": 2e-4, "fsmc-c3-l1": 3e-4})
    text = report.paper_report(
        ours,
        info={"duration": 2.0, "interface": "cuff"},
        statuses={"set2": {"farc-c1-l1": "diverged: end stop at t = 1.2 s"}},
        figures={"set1": "figure4.png"},
    )
    assert text.startswith("# Reproduction")
    assert "| duration | 2 s |" in text
    assert "**Horizon.**" in text and "**Interface.**" in text
    assert "22 of its 24 rows" in text
    assert "[F]_F = [F]_M is not reproducible" in text
    assert "set2 FARC + C1 + L1: diverged: end stop at t = 1.2 s" in text
    assert "| set3 | x | does not hold | holds |" in text
    assert "| set1 | y | holds | holds |" in text
    assert "![Figure 4 analogue](figure4.png)" in text
    assert "| x | 34.9 | 34.9 | 3.34 | 3.34 |" in text  # set1: ours are the paper's numbers
    assert text.endswith("\n")
    assert "**Horizon.**" not in report.paper_report(ours, info={"duration": 10.0})


# --------------------------------------------------------------------------------------------
# Closed forms (docs/design.md §6)
# --------------------------------------------------------------------------------------------


def test_closed_forms_give_the_papers_c2_c3_rows():
    t, x_h = paper_set1_signals()
    farc = report.closed_form_statistics(
        t,
        report.closed_form_force(
            t, x_h, stiffness=(1, 1), K1=(20, 20), Gamma1=(100, 100), adaptive=True
        ),
    )
    fsmc = report.closed_form_statistics(
        t,
        report.closed_form_force(
            t, x_h, stiffness=(1, 1), K1=(20, 20), Gamma1=(100, 100), adaptive=False
        ),
    )
    for axis in ("x", "y"):
        assert farc[axis]["l2"] == pytest.approx(1.657e-4, rel=1e-3)
        assert farc[axis]["max"] == pytest.approx(2.41e-4, rel=3e-3)
        assert fsmc[axis]["l2"] == pytest.approx(5.537e-4, rel=1e-3)
        assert fsmc[axis]["max"] == pytest.approx(7.83e-4, rel=3e-3)
    c1 = report.closed_form_statistics(
        t,
        report.closed_form_force(
            t, x_h, stiffness=(1, 1), K1=(1, 5), Gamma1=(5, 15), adaptive=True
        ),
    )
    assert c1["x"]["l2"] == pytest.approx(5.57e-3, rel=2e-3)


def test_closed_form_with_the_set4_damper_matches_table_4():
    t, x_h = paper_set1_signals()
    wave = 0.01 * (np.pi / 2) * np.cos(np.pi * t / 2 - np.pi / 2)
    kwargs = {"stiffness": (1, 1), "K1": (20, 20), "Gamma1": (100, 100), "damping": (0.07, 0.07)}
    exact = report.closed_form_force(
        t, x_h, adaptive=False, dx_h=np.column_stack([wave, wave]), **kwargs
    )
    fsmc = report.closed_form_statistics(t, exact)
    assert fsmc["x"]["max"] == pytest.approx(7.78e-4, rel=3e-3)
    assert fsmc["x"]["l2"] == pytest.approx(5.50e-4, rel=3e-3)
    numeric = report.closed_form_force(t, x_h, adaptive=False, **kwargs)  # dx_h by gradient
    assert np.max(np.abs(numeric - exact)) < 1e-3 * np.max(np.abs(exact))
    farc = report.closed_form_statistics(
        t, report.closed_form_force(t, x_h, adaptive=True, **kwargs)
    )
    assert farc["y"]["l2"] == pytest.approx(1.66e-4, rel=5e-3)


def test_closed_form_prediction_reads_the_gains_the_run_used():
    for controller, adaptive, k1, gamma1 in [
        ("farc-c2-l1", True, (20, 20), (100, 100)),
        ("fsmc-c3-l1", False, (20, 20), (0, 0)),
        ("farc-c1-l1", True, (1, 5), (5, 15)),
    ]:
        result = synthetic_result(controller=controller)
        K1, Gamma1 = report.high_level_gains(result.parameters["gains"], controller)
        assert K1.tolist() == list(k1) and Gamma1.tolist() == list(gamma1)
        expected = report.closed_form_statistics(
            result.time,
            report.closed_form_force(
                result.time,
                result["x_h"],
                stiffness=(1, 1),
                K1=k1,
                Gamma1=gamma1,
                adaptive=adaptive,
            ),
        )
        assert report.closed_form_prediction(result) == expected


# --------------------------------------------------------------------------------------------
# sim.runtime.progress
# --------------------------------------------------------------------------------------------


def test_progress_bar_adapter():
    stream = io.StringIO()
    with ProgressBar("set1 farc-c2-l1", delay=0.0, file=stream) as bar:
        for k in range(1, 11):
            bar(k, 10)
        assert bar.count == 10
    assert "set1 farc-c2-l1" in stream.getvalue() and "10/10" in stream.getvalue()
    quiet = ProgressBar("x", enabled=False, file=stream)
    quiet(5, 10)
    assert quiet.count == 0


def test_progress_bar_only_for_long_runs():
    assert expected_wall_time(1.0, "python") == pytest.approx(10.0)
    assert math.isinf(expected_wall_time(1.0, "some-backend"))
    assert progress_bar("a", duration=10.0).enabled
    assert not progress_bar("a", duration=10.0, quiet=True).enabled
    assert not progress_bar("a", duration=0.01).enabled


# --------------------------------------------------------------------------------------------
# Reliability: outputs checked first, --force, SIGTERM, parallel Ctrl-C, partial runs marked
# --------------------------------------------------------------------------------------------


def never_run(monkeypatch) -> list:
    """Make any run fail the test; return the list of calls (stays empty)."""
    calls: list = []

    def refuse(*args, **kwargs):
        calls.append(args)
        raise AssertionError("a run started although an output path is unusable")

    monkeypatch.setattr(cli.runs, "simulate", refuse)
    monkeypatch.setattr(sim.api, "simulate", refuse)  # the batch's run task (compare, paper)
    return calls


@pytest.mark.parametrize("command", ["simulate", "compare", "paper"])
def test_output_paths_are_checked_before_the_first_run(capsys, monkeypatch, tmp_path, command):
    calls = never_run(monkeypatch)
    file = tmp_path / "file"
    file.write_text("x")
    cases = [
        (file, "is a file, not a folder"),
        (file / "sub", f"{file} is a file, not a folder"),
        (Path("."), "is the current folder"),
    ]
    monkeypatch.chdir(tmp_path)
    for out, needle in cases:
        code, _, err = run(capsys, command, "--out", str(out), "--duration", SHORT, "--quiet")
        assert code == cli.EXIT_USAGE, (out, err)
        assert_one_line_error(err, needle)
    assert calls == []


def test_html_and_plot_paths_are_checked_before_the_run(capsys, monkeypatch, tmp_path):
    calls = never_run(monkeypatch)
    file = tmp_path / "file"
    file.write_text("x")
    code, _, err = run(capsys, "simulate", "--html", str(file / "r.html"), "--duration", SHORT)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "is a file, not a folder")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "exodyn_result.png").mkdir()
    code, _, err = run(capsys, "simulate", "--plot", "--duration", SHORT)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "is a folder")
    assert calls == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a read-only folder")
def test_a_read_only_output_location_is_refused_before_the_run(capsys, monkeypatch, tmp_path):
    calls = never_run(monkeypatch)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        code, _, err = run(capsys, "simulate", "--out", str(locked / "run"), "--duration", SHORT)
    finally:
        locked.chmod(0o700)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, f"cannot write in the folder {locked} (Permission denied)")
    assert calls == []


#: A folder nobody can create entries in, root included (permission bits do not stop root).
UNWRITABLE = Path("/proc")


@pytest.mark.skipif(not (UNWRITABLE / "self").exists(), reason="needs Linux's /proc")
@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--out", "UNW/run"],
        ["simulate", "--html", "UNW/r.html"],
        ["simulate", "--plot", "--out", "UNW/a/b"],
        ["compare", "--out", "UNW/cmp"],
        ["paper", "--out", "UNW/paper", "--sets", "set1"],
        ["study", "layers", "--out", "UNW/layers"],
        ["sweep", "frequency", "--out", "UNW/sweep", "--quiet"],
        [
            "optimise",
            "--scenario",
            "set1",
            "--controller",
            "farc-c2-l1",
            "--budget",
            "2",
            "--out",
            "UNW/opt",
            "--quiet",
        ],
        ["tune", "--out", "UNW/g.toml"],
    ],
    ids=lambda argv: " ".join(argv[:2]),
)
def test_an_output_location_that_cannot_be_written_is_refused_before_any_run(
    capsys, monkeypatch, argv
):
    # found by hand: under /proc every one of these ran (simulate, compare, paper, study for
    # their whole duration) and then ended in a FileNotFoundError traceback: the check read
    # permission bits, which let root write anywhere
    calls = never_run(monkeypatch)
    argv = [a.replace("UNW", str(UNWRITABLE)) for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == cli.EXIT_USAGE, (argv, out, err)
    assert_one_line_error(err, f"cannot write in the folder {UNWRITABLE}")
    assert calls == [] and "gain " not in out  # nothing ran, nothing printed first


def test_force_keeps_files_the_user_added_to_a_compare_folder(capsys, tmp_path):
    out_dir = tmp_path / "cmp"
    args = ("compare", "--controllers", "farc-c2-l1", "--duration", SHORT, "--quiet")
    assert run(capsys, *args, "--out", str(out_dir))[0] == 0
    (out_dir / "notes.txt").write_text("mine")
    (out_dir / "farc-c2-l1" / "draft.tex").write_text("mine too")
    code, _, err = run(capsys, *args, "--out", str(out_dir), "--force")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "entries exodyn did not write: farc-c2-l1/draft.tex, notes.txt")
    assert (out_dir / "notes.txt").read_text() == "mine"
    assert (out_dir / "farc-c2-l1" / "draft.tex").read_text() == "mine too"
    # the folder as exodyn wrote it is replaced
    (out_dir / "notes.txt").unlink()
    (out_dir / "farc-c2-l1" / "draft.tex").unlink()
    assert run(capsys, *args, "--out", str(out_dir), "--force")[0] == 0


def test_a_run_json_the_user_wrote_is_no_marker(capsys, tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "run.json").write_text('{"format": "my-own"}')
    (folder / "table.md").write_text("my table")
    code, _, err = run(capsys, "compare", "--out", str(folder), "--force", "--duration", SHORT)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "entries exodyn did not write: run.json")
    assert (folder / "table.md").read_text() == "my table"


def test_duration_above_the_scenario_limit_on_the_command_line(capsys):
    code, _, err = run(capsys, "simulate", "--duration", "1e9")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--duration", "at most 100000 s")


def test_a_run_too_large_for_memory_is_refused_before_it_starts(capsys, monkeypatch):
    import sim.loop

    calls = never_run(monkeypatch)
    monkeypatch.setattr(sim.loop, "available_memory", lambda: 1_000_000_000)
    code, _, err = run(capsys, "simulate", "--duration", "1e4", "--backend", "native")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--duration", "16.8 GB of memory", "more than the 1 GB available")
    assert calls == []


def test_a_utf16_scenario_file_is_a_clear_error(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_bytes((ROOT / "sim" / "scenarios" / "set1.toml").read_text().encode("utf-16"))
    code, _, err = run(capsys, "simulate", "--scenario", str(path))
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, str(path), "not a UTF-8 text file")
    assert "invalid scenario_arg value" not in err


def test_view_of_a_corrupt_signals_file(capsys, tmp_path):
    folder = synthetic_result().save(tmp_path / "run")
    (folder / "signals.npz").write_bytes(np.random.default_rng(1).bytes(2048))
    code, _, err = run(capsys, "view", str(folder), "--html", str(tmp_path / "v.html"))
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "signals.npz is corrupt or not a NumPy .npz archive")
    assert "pickle" not in err


def test_a_diverged_run_is_marked_in_compare_outputs(capsys, monkeypatch, tmp_path):
    def fake(scenario, controller, *args, **kwargs):
        result = synthetic_result(controller=controller)
        if controller != "fsmc-c3-l1":
            return result
        partial = synthetic_result(controller=controller, status="diverged")
        error = SimulationError("t = 0.042000 s: pressure P1 of the knee left its range")
        error.result = partial
        raise error

    monkeypatch.setattr(sim.api, "simulate", fake)  # compare's runs: the batch's run task
    out_dir = tmp_path / "cmp"
    code, out, _ = run(capsys, "compare", "--out", str(out_dir), "--quiet")
    assert code == cli.EXIT_FAILED
    assert "FSMC + C3 + L1 [diverged]" in out and "FARC + C2 + L1 [" not in out
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert metrics["fsmc-c3-l1"]["status"] == "diverged"
    assert metrics["fsmc-c3-l1"]["message"].startswith("t = 0.042000 s: pressure P1")
    assert metrics["farc-c2-l1"]["status"] == "complete"
    markdown = (out_dir / "table.md").read_text()
    assert markdown.count("FSMC + C3 + L1 [diverged]") == 2  # both axes
    rows = list(csv.DictReader(io.StringIO((out_dir / "table.csv").read_text())))
    assert {r["controller"]: r["status"] for r in rows}["fsmc-c3-l1"] == "diverged"


def test_figures_mark_a_run_that_did_not_complete():
    results = {
        "farc-c2-l1": synthetic_result(),
        "fsmc-c3-l1": synthetic_result(controller="fsmc-c3-l1", status="interrupted"),
    }
    fig = report.plot_set_figure(results)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == [
        "(a) interaction force, FARC + C2 + L1",
        "(b) interaction force, FSMC + C3 + L1 [interrupted]",
    ]


def _spawn_exodyn(*argv: str, **kwargs) -> subprocess.Popen:
    """``python -m sim.cli ARGV`` as a user runs it: the installed package (with its compiled
    extension), started outside the checkout so that its source tree does not shadow it."""
    kwargs.setdefault("cwd", tempfile.gettempdir())
    return subprocess.Popen(
        [sys.executable, "-m", "sim.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def test_sigterm_during_a_run_saves_the_partial_result(tmp_path):
    import signal

    out_dir = tmp_path / "run"
    proc = _spawn_exodyn(
        "simulate", "--duration", "100", "--backend", "native", "--out", str(out_dir)
    )
    # the progress bar (drawn after 1 s of running) shows the loop has started
    seen = ""
    while "step" not in seen:
        char = proc.stderr.read(1)
        assert char, seen
        seen += char
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    result = SimulationResult.load(out_dir)
    assert result.status == "interrupted"
    assert 0.0 < result.duration < 100.0
    assert result.meta["message"].startswith("interrupted by SIGTERM at t = ")
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no hidden temporary left


def _spawned_workers(pid: int) -> list[int]:
    """The worker processes (multiprocessing spawn_main) whose parent is ``pid``."""
    workers = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            workers.append(int(entry.name))
    return workers


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the workers in /proc")
def test_paper_in_parallel_stops_at_ctrl_c(tmp_path):
    import signal

    out_dir = tmp_path / "paper"
    proc = _spawn_exodyn(
        "paper",
        "--jobs",
        "2",
        "--sets",
        "set1,set2",
        "--duration",
        "100",
        "--backend",
        "native",
        "--quiet",
        "--out",
        str(out_dir),
    )
    while not _spawned_workers(proc.pid):  # the pool is up: the runs are being submitted
        assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)  # to the main process only: the workers see the stop
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == cli.EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    record = json.loads((out_dir / cli.RUN_MARKER).read_text())
    # 6 runs of 100 s: none completed, at most the two that were running are recorded
    assert len(record["runs"]) <= 2
    assert all(r["status"] == "interrupted" for r in record["runs"])


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the workers in /proc")
@pytest.mark.parametrize("command", ["paper", "study", "sweep"])
def test_a_terminal_ctrl_c_while_the_workers_start_prints_no_traceback(tmp_path, command):
    """A terminal sends Ctrl-C to the whole process group: the workers too, which are then
    still importing. Found by hand: each printed a KeyboardInterrupt traceback from its imports
    (numpy, scipy, socket), and the Dask workers of a sweep one from their event loop at any
    time. They now start with SIGINT blocked and drop it (sim.runtime.shutdown, sim.runtime.dask_worker)."""
    import signal

    argv = {
        "paper": ["paper", "--jobs", "2", "--sets", "set1,set2", "--duration", "100"],
        "study": ["study", "layers", "--jobs", "2", "--backend", "native", "--duration", "1"],
        "sweep": ["sweep", "frequency", "--workers", "2", "--quiet"],
    }[command]
    if command == "paper":
        argv += ["--backend", "native"]
    proc = _spawn_exodyn(*argv, "--out", str(tmp_path / "out"), start_new_session=True)
    while not _spawned_workers(proc.pid):  # the first worker process exists: it is importing
        assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)  # as the terminal does: main process and workers
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == cli.EXIT_INTERRUPTED, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


# ------------------------------------------------------------------ --hydraulics (§7)
def test_simulate_hydraulics_preset_and_file(capsys, tmp_path):
    """``--hydraulics realistic`` runs the realistic plant (metrics.json reports friction and
    spool lag); a file works the same; an unknown name fails on the option with exit 2."""
    import exodyn.hydraulics

    out = tmp_path / "real"
    common = ("--duration", "0.05", "--interface", "cuff", "--quiet")
    code, stdout, _ = run(
        capsys, "simulate", "--hydraulics", "realistic", "--out", str(out), *common
    )
    assert code == 0 and "L2[F]" in stdout
    hyd = json.loads((out / "metrics.json").read_text())["hydraulics"]
    assert hyd["friction_force_max"]["knee"] > 0.0 and hyd["spool_lag_max"]["hip"] > 0.0
    params = json.loads((out / "parameters.json").read_text())
    assert params["plant"]["hydraulics"]["air_fraction"] == 1e-3
    assert params["nominal"]["hydraulics"]["air_fraction"] == 0.0  # controllers: ideal model
    src = Path(exodyn.hydraulics.__file__).parent / "params" / "hydraulics_realistic.toml"
    mine = tmp_path / "mine.toml"
    mine.write_text(src.read_text().replace("air_fraction = 1.0e-3", "air_fraction = 2.0e-3"))
    out2 = tmp_path / "mine"
    code, _, _ = run(capsys, "simulate", "--hydraulics", str(mine), "--out", str(out2), *common)
    assert code == 0
    params = json.loads((out2 / "parameters.json").read_text())
    assert params["plant"]["hydraulics"]["air_fraction"] == 2e-3
    code, _, err = run(capsys, "simulate", "--hydraulics", "realistik", "--duration", SHORT)
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--hydraulics", "realistik", "ideal, realistic")
