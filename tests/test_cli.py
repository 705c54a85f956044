"""Tests of the command line (sim.cli): parsing and usage errors, failed and interrupted runs,
the commands on short runs and --hydraulics.

Commands run in-process through :func:`sim.cli.main` on very short durations (the Python
backend costs about 10-30 s of wall time per simulated second). The report logic is in
tests/test_report.py, the command line's reliability (outputs checked first, signals, workers)
in tests/test_cli_reliability.py.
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
from pathlib import Path

import pytest
from cli_helpers import (
    ROOT,
    SHORT,
    assert_one_line_error,
    is_png,
    run,
    synthetic_result,
)

import sim.api
from arc.controller_set import CONTROLLER_NAMES, PAPER_CONTROLLERS
from exodyn.errors import SimulationError
from sim import cli, report
from sim.results.result import RESULT_FILES, SimulationResult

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
