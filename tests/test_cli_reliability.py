"""Reliability of the command line: output locations checked before the first run, --force,
clear errors for bad files, runs that did not complete marked, SIGTERM and Ctrl-C with and
without workers."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import (
    SHORT,
    assert_one_line_error,
    run,
    synthetic_result,
)

import sim.api
from exodyn.errors import SimulationError
from sim import cli, report
from sim.model.scenario import scenario_path
from sim.results.result import SimulationResult

# --------------------------------------------------------------------------------------------
# Reliability: outputs checked first, --force, SIGTERM, parallel Ctrl-C, partial runs marked
# --------------------------------------------------------------------------------------------


def fake_memory(monkeypatch, available) -> None:
    """Make the run-size check see ``available()`` bytes of memory: patched where it is looked
    up (sim.model.setup.check_run_size, and the native loop's allocation-failure message)."""
    import sim.backends.native
    import sim.model.setup

    monkeypatch.setattr(sim.model.setup, "available_memory", available)
    monkeypatch.setattr(sim.backends.native, "available_memory", available)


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
    calls = never_run(monkeypatch)
    fake_memory(monkeypatch, lambda: 1_000_000_000)
    code, _, err = run(capsys, "simulate", "--duration", "1e4", "--backend", "native")
    assert code == cli.EXIT_USAGE
    assert_one_line_error(err, "--duration", "16.8 GB of memory", "more than the 1 GB available")
    assert calls == []


def test_a_utf16_scenario_file_is_a_clear_error(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_bytes(scenario_path("set1").read_text().encode("utf-16"))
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
