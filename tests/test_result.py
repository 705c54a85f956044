"""Tests of sim.results.result (save/load, CSV, validation) and sim.results.plotting."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from result_helpers import assert_same, make_result, make_signals  # noqa: F401

from exodyn.errors import ExodynError, ParameterError, ShapeError
from sim.results.metrics import compute_metrics
from sim.results.result import RESULT_FILES, OutputFolderError, SimulationResult, column_names
from sim.runtime.shutdown import Terminated, sigterm_as_interrupt

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True, scope="module")
def agg_backend():
    """Render with Agg, as on a machine without a display."""
    matplotlib.use("Agg")


# ---------------------------------------------------------------------------------------------
# Construction and access
# ---------------------------------------------------------------------------------------------


def test_access_and_derived_quantities():
    result = make_result()
    assert result.duration == pytest.approx(0.2)
    assert result["F_hm"].shape == (201, 2)
    assert "theta_q" in result and "nothing" not in result
    assert result.status == "complete"
    with pytest.raises(KeyError, match="no signal 'nothing'.*available"):
        result["nothing"]
    metrics = result.metrics()
    expected = compute_metrics(result.signals)
    assert metrics == expected
    assert metrics.x.u_max == np.max(np.abs(result["u"][:, 0]))
    assert metrics.y.u_max == np.max(np.abs(result["u"][:, 1]))
    with pytest.raises(AttributeError):
        result.controller = "other"  # frozen


def test_json_dicts_are_normalised():
    result = make_result(
        parameters={"K": (np.float64(1.0), np.int64(2)), "B": np.array([[0.5, 1.0]])}
    )
    assert result.parameters == {"K": [1.0, 2], "B": [[0.5, 1.0]]}
    assert [type(v) for v in result.parameters["K"]] == [float, int]


@pytest.mark.parametrize(
    ("overrides", "error", "match"),
    [
        ({"parameters": {"leg": object()}}, ParameterError, r"parameters\['leg'\] must be JSON"),
        ({"scenario": {1: "a"}}, ParameterError, "string keys"),
        ({"meta": {"status": "done"}}, ParameterError, "status'] must be one of"),
        ({"controller": 3}, ParameterError, "controller must be a str"),
    ],
)
def test_invalid_metadata(overrides, error, match):
    with pytest.raises(error, match=match):
        make_result(**overrides)


def test_invalid_signals():
    signals = make_signals()
    del signals["x_h"]
    with pytest.raises(ParameterError, match=r"missing \['x_h'\]"):
        make_result(signals=signals)
    signals = make_signals()
    signals["q"] = signals["q"][:-1]
    with pytest.raises(ShapeError, match=r"signal 'q' must have 201 samples.*\(200, 3\)"):
        make_result(signals=signals)
    signals = make_signals()
    signals["bad name"] = signals["t"]
    with pytest.raises(ParameterError, match="identifiers"):
        make_result(signals=signals)
    signals = make_signals()
    signals["F_hm_x"] = signals["t"]
    with pytest.raises(ParameterError, match="both give the CSV column 'F_hm_x'"):
        make_result(signals=signals)
    signals = make_signals()
    signals["label"] = np.array(["a"] * 201)
    with pytest.raises(ParameterError, match="must be numeric"):
        make_result(signals=signals)
    signals = make_signals()
    signals["t"] = signals["t"][::-1].copy()
    with pytest.raises(ParameterError, match="strictly increasing"):
        make_result(signals=signals)


def test_diverged_run_is_kept_but_has_no_metrics(tmp_path: Path):
    signals = make_signals()
    signals["F_hm"][-1] = np.nan
    result = make_result(signals=signals, meta={"status": "diverged", "message": "NaN at 0.2 s"})
    folder = result.save(tmp_path / "run")
    metrics = json.loads((folder / "metrics.json").read_text())
    assert "F_hm[200, 0] = nan" in metrics["error"]
    assert_same(result, SimulationResult.load(folder))


def test_column_names():
    assert column_names("t", (5,)) == ["t"]
    assert column_names("F_hm", (5, 2)) == ["F_hm_x", "F_hm_y"]
    assert column_names("x_e", (5, 3)) == ["x_e_x", "x_e_y", "x_e_z"]
    assert column_names("u", (5, 2)) == ["u_knee", "u_hip"]
    assert column_names("q", (5, 3)) == ["q_1", "q_2", "q_3"]
    assert column_names("u", (5, 3)) == ["u_1", "u_2", "u_3"]  # unexpected width: indices
    assert column_names("theta_q", (5, 0)) == []
    assert column_names("a", (5, 2, 2)) == ["a_1_1", "a_1_2", "a_2_1", "a_2_2"]


# ---------------------------------------------------------------------------------------------
# Save and load
# ---------------------------------------------------------------------------------------------


def test_round_trip_is_exact(tmp_path: Path):
    result = make_result()
    folder = result.save(tmp_path / "run")
    assert sorted(p.name for p in folder.iterdir()) == sorted(RESULT_FILES)
    loaded = SimulationResult.load(folder)
    assert_same(result, loaded)
    assert loaded["theta_q"].shape == (201, 0)
    assert loaded["step_ok"].dtype == bool
    # No temporary folder is left next to the result.
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_saved_json_files(tmp_path: Path):
    result = make_result()
    folder = result.save(tmp_path / "run")
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics == json.loads(json.dumps(result.metrics().as_dict()))
    assert set(metrics["x"]) == {"max", "final", "l2", "u_max"}
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["controller"] == "farc-c2-l1"
    assert meta["backend"] == "python"
    assert meta["meta"] == result.meta
    assert meta["saved_with"]["numpy"] == np.__version__
    assert meta["saved_with"]["exodyn"]  # the installed version, or "unknown"
    assert json.loads((folder / "scenario.json").read_text()) == result.scenario
    assert json.loads((folder / "parameters.json").read_text()) == result.parameters


def test_csv_is_readable_and_exact(tmp_path: Path):
    result = make_result()
    folder = result.save(tmp_path / "run")
    path = folder / "signals.csv"
    header = path.read_text().splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert header[0] == "t"
    assert data.shape == (201, len(header))
    expected_columns = sum(max(1, int(np.prod(a.shape[1:]))) for a in result.signals.values()) - 1
    assert len(header) == expected_columns  # theta_q (N, 0) contributes no column
    assert len(set(header)) == len(header)
    column = {name: data[:, i] for i, name in enumerate(header)}
    assert np.array_equal(column["t"], result["t"])
    assert np.array_equal(column["F_hm_x"], result["F_hm"][:, 0])
    assert np.array_equal(column["F_hm_y"], result["F_hm"][:, 1])
    assert np.array_equal(column["x_e_z"], result["x_e"][:, 2])
    assert np.array_equal(column["q_1"], result["q"][:, 0])
    assert np.array_equal(column["u_hip"], result["u"][:, 1])
    assert np.array_equal(column["theta_F_4"], result["theta_F"][:, 3])
    assert np.array_equal(column["tau_ez"], result["tau_ez"])
    assert np.array_equal(column["step_ok"], result["step_ok"].astype(float))
    # Full precision: every value, not just a few columns, reads back bit-exactly.
    for name in result.signals:
        cols = column_names(name, result[name].shape)
        if cols:
            stacked = np.column_stack([column[c] for c in cols])
            assert np.array_equal(stacked, result[name].reshape(201, -1)), name
    # numpy's structured reader agrees with the header.
    structured = np.genfromtxt(path, delimiter=",", names=True)
    assert np.array_equal(structured["P1_knee"], result["P1"][:, 0])


def test_refuses_to_overwrite(tmp_path: Path):
    folder = tmp_path / "run"
    make_result().save(folder)
    with pytest.raises(FileExistsError, match=r"run.*not empty.*force=True \(--force"):
        make_result().save(folder)
    # With force exodyn's own folder (with the plot --plot draws there) is replaced entirely.
    (folder / "result.png").write_bytes(PNG_MAGIC)
    new = make_result(signals=make_signals(seed=1))
    new.save(folder, force=True)
    assert not (folder / "result.png").exists()
    assert_same(new, SimulationResult.load(folder))
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_force_keeps_files_the_user_added_to_a_result_folder(tmp_path: Path):
    folder = make_result().save(tmp_path / "run")
    (folder / "notes.txt").write_text("my notes")
    (folder / "draft").mkdir()
    (folder / "draft" / "thesis.tex").write_text("precious")
    kept = SimulationResult.load(folder)
    with pytest.raises(
        OutputFolderError, match=r"entries exodyn did not write: draft/, notes.txt\)"
    ) as caught:
        make_result(signals=make_signals(seed=1)).save(folder, force=True)
    assert isinstance(caught.value, FileExistsError) and isinstance(caught.value, ExodynError)
    assert (folder / "notes.txt").read_text() == "my notes"
    assert (folder / "draft" / "thesis.tex").read_text() == "precious"
    assert_same(kept, SimulationResult.load(folder))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_force_never_deletes_a_folder_that_is_not_a_result(tmp_path: Path):
    folder = tmp_path / "documents"
    folder.mkdir()
    (folder / "thesis.tex").write_text("precious")
    with pytest.raises(
        FileExistsError,
        match=r"no exodyn output marker \(meta.json with format 'exodyn-simulation-result'\);"
        r" entries exodyn did not write: thesis.tex",
    ):
        make_result().save(folder, force=True)
    assert (folder / "thesis.tex").read_text() == "precious"
    # A meta.json the user wrote is no marker: the folder holds only names a result has.
    (folder / "thesis.tex").unlink()
    (folder / "meta.json").write_text('{"author": "me"}')
    (folder / "signals.csv").write_text("t,x\n0,1\n")
    with pytest.raises(FileExistsError, match=r"entries exodyn did not write: meta.json\)"):
        make_result().save(folder, force=True)
    assert (folder / "meta.json").read_text() == '{"author": "me"}'
    assert (folder / "signals.csv").read_text() == "t,x\n0,1\n"
    file = tmp_path / "file"
    file.write_text("x")
    with pytest.raises(FileExistsError, match="it is a file"):
        make_result().save(file, force=True)


def test_concurrent_saves_to_a_new_folder_one_wins_the_other_reports(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    # While this save writes its files, another save to the same new folder runs to its end:
    # the other one wins, this one raises a clear error and leaves no temporary folder behind.
    folder = tmp_path / "run"
    other = make_result(signals=make_signals(seed=1))
    write_csv = SimulationResult._write_csv

    def write_while_another_saves(self, path):
        if self is not other:
            other.save(folder, force=True)
        write_csv(self, path)

    monkeypatch.setattr(SimulationResult, "_write_csv", write_while_another_saves)
    with pytest.raises(OutputFolderError, match="another process saved there at the same time"):
        make_result(signals=make_signals(seed=2)).save(folder, force=True)
    assert_same(other, SimulationResult.load(folder))
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_concurrent_forced_saves_over_a_result_leave_one_of_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    # Both replace the old result (as --force asks); the one that renames last is kept.
    folder = tmp_path / "run"
    make_result(signals=make_signals(seed=3)).save(folder)
    other = make_result(signals=make_signals(seed=1))
    mine = make_result(signals=make_signals(seed=2))
    write_csv = SimulationResult._write_csv

    def write_while_another_saves(self, path):
        if self is mine:
            other.save(folder, force=True)
        write_csv(self, path)

    monkeypatch.setattr(SimulationResult, "_write_csv", write_while_another_saves)
    mine.save(folder, force=True)
    assert_same(mine, SimulationResult.load(folder))
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def save_interrupted_by(signum: int, folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Save a result into ``folder`` with ``signum`` sent to this process mid-way."""
    write_csv = SimulationResult._write_csv

    def signalled(self, path):
        os.kill(os.getpid(), signum)
        write_csv(self, path)

    monkeypatch.setattr(SimulationResult, "_write_csv", signalled)
    make_result().save(folder)


def test_ctrl_c_while_saving_finishes_the_save_then_interrupts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    with pytest.raises(KeyboardInterrupt):
        save_interrupted_by(signal.SIGINT, tmp_path / "run", monkeypatch)
    assert_same(make_result(), SimulationResult.load(tmp_path / "run"))
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_sigterm_while_saving_finishes_the_save(tmp_path: Path, monkeypatch):
    # As exodyn's command line handles SIGTERM: like Ctrl-C.
    with sigterm_as_interrupt(), pytest.raises(Terminated):
        save_interrupted_by(signal.SIGTERM, tmp_path / "run", monkeypatch)
    assert_same(make_result(), SimulationResult.load(tmp_path / "run"))
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_sigterm_with_its_default_action_ends_the_process_after_the_save(tmp_path: Path):
    script = f"""
import os, signal, sys
sys.path.insert(0, {str(Path(__file__).parent)!r})
from test_result import make_result
from sim.results.result import SimulationResult
write_csv = SimulationResult._write_csv
def signalled(self, path):
    os.kill(os.getpid(), signal.SIGTERM)
    write_csv(self, path)
SimulationResult._write_csv = signalled
make_result().save({str(tmp_path / "run")!r})
print("not reached")
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert done.returncode == -signal.SIGTERM, done.stderr.decode()
    assert b"not reached" not in done.stdout
    assert_same(make_result(), SimulationResult.load(tmp_path / "run"))
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_saves_into_an_empty_or_new_nested_folder(tmp_path: Path):
    (tmp_path / "empty").mkdir()
    make_result().save(tmp_path / "empty")
    assert (tmp_path / "empty" / "signals.npz").is_file()
    make_result().save(tmp_path / "a" / "b" / "run")
    assert (tmp_path / "a" / "b" / "run" / "meta.json").is_file()


def test_interrupted_save_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    result = make_result()
    folder = tmp_path / "run"
    previous = make_result(signals=make_signals(seed=2))
    previous.save(folder)

    def interrupted(self, path):
        raise KeyboardInterrupt

    monkeypatch.setattr(SimulationResult, "_write_csv", interrupted)
    with pytest.raises(KeyboardInterrupt):
        result.save(tmp_path / "new")
    with pytest.raises(KeyboardInterrupt):
        result.save(folder, force=True)
    # No half-written folder, no temporary left, and the previous result is intact.
    assert [p.name for p in tmp_path.iterdir()] == ["run"]
    assert_same(previous, SimulationResult.load(folder))


def test_load_missing_folder(tmp_path: Path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        SimulationResult.load(tmp_path / "nope")


def test_load_incomplete_folder(tmp_path: Path):
    folder = make_result().save(tmp_path / "run")
    (folder / "parameters.json").unlink()
    with pytest.raises(FileNotFoundError, match="parameters.json is missing"):
        SimulationResult.load(folder)


def test_load_corrupt_files(tmp_path: Path):
    folder = make_result().save(tmp_path / "run")
    npz = folder / "signals.npz"
    good = npz.read_bytes()
    npz.write_bytes(good[: len(good) // 2])
    with pytest.raises(ParameterError, match="signals.npz is corrupt"):
        SimulationResult.load(folder)
    npz.write_bytes(good)
    (folder / "scenario.json").write_text('{"name": ')
    with pytest.raises(ParameterError, match="scenario.json is corrupt: not valid JSON"):
        SimulationResult.load(folder)


CORRUPT_NPZ = r"signals.npz is corrupt or not a NumPy .npz archive: "


def test_load_npz_with_damaged_compressed_data(tmp_path: Path):
    folder = make_result().save(tmp_path / "run")
    npz = folder / "signals.npz"
    data = bytearray(npz.read_bytes())
    with zipfile.ZipFile(npz) as archive:
        info = archive.getinfo("F_hm.npy")
    # the member's compressed bytes start after its local header (30 bytes, name, extra)
    name_len, extra_len = struct.unpack(
        "<HH", data[info.header_offset + 26 : info.header_offset + 30]
    )
    start = info.header_offset + 30 + name_len + extra_len
    data[start + 10 : start + 60] = bytes(range(50))
    npz.write_bytes(bytes(data))
    with pytest.raises(ParameterError, match=CORRUPT_NPZ + "damaged data"):
        SimulationResult.load(folder)


def test_load_npz_of_random_bytes(tmp_path: Path):
    folder = make_result().save(tmp_path / "run")
    (folder / "signals.npz").write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(ParameterError, match=CORRUPT_NPZ + "it is not a zip archive") as caught:
        SimulationResult.load(folder)
    assert "pickle" not in str(caught.value)


def test_load_npz_holding_pickled_objects(tmp_path: Path):
    folder = make_result().save(tmp_path / "run")
    np.savez(folder / "signals.npz", t=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ParameterError, match=CORRUPT_NPZ + "a member is not a plain numeric"):
        SimulationResult.load(folder)


def test_metrics_use_the_valve_limit_recorded_in_meta():
    # No u_cmd logged: saturation is |u| >= the limit. The valve sits at +-10 V on the
    # first 50 of 200 periods (t_s = 1 ms): 50 ms saturated, on the knee valve only.
    signals = make_signals()
    del signals["u_cmd"]
    signals["u"] = np.zeros((201, 2))
    signals["u"][:50, 0] = 10.0
    result = make_result(signals=signals, meta={"valve_limit": 10.0})
    assert result.metrics().saturation_time == pytest.approx((0.05, 0.0), abs=1e-15)
    assert make_result(signals=signals).metrics().saturation_time == (None, None)
    # an explicit limit still wins
    assert result.metrics(valve_limit=20.0).saturation_time == (0.0, 0.0)


def test_load_foreign_meta(tmp_path: Path):
    folder = make_result().save(tmp_path / "run")
    meta = folder / "meta.json"
    doc = json.loads(meta.read_text())
    meta.write_text(json.dumps({"status": "complete"}))
    with pytest.raises(ParameterError, match="not the meta file of a saved simulation result"):
        SimulationResult.load(folder)
    meta.write_text(json.dumps({**doc, "format_version": 99}))
    with pytest.raises(ParameterError, match="format_version 99"):
        SimulationResult.load(folder)
    meta.write_text(json.dumps({**doc, "controller": None}))
    with pytest.raises(ParameterError, match="invalid simulation result: controller must be"):
        SimulationResult.load(folder)
