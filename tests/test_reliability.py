"""Reliability: bounded runs, timing checks, argument errors that name the argument, the same
divergence time in both backends, a native allocation failure made a clear error."""

from __future__ import annotations

import dataclasses
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import sim.backends.native
import sim.model.setup
from exodyn.errors import ParameterError, SimulationError
from sim.api import simulate
from sim.backends import run_native
from sim.model.scenario import PayloadChange, TimingWarning, load_scenario, scenario_path
from sim.model.setup import MAX_PLANT_STEPS, build_setup

SET1_TEXT = scenario_path("set1").read_text()


def fake_memory(monkeypatch, available) -> None:
    """Make the run-size check see ``available()`` bytes of memory: patched where it is looked
    up (sim.model.setup.check_run_size, and the native loop's allocation-failure message)."""
    import sim.backends.native
    import sim.model.setup

    monkeypatch.setattr(sim.model.setup, "available_memory", available)
    monkeypatch.setattr(sim.backends.native, "available_memory", available)


def write_scenario(tmp_path: Path, extra: str, duration: float | None = None) -> Path:
    """Set 1 with ``extra`` TOML appended (and its duration replaced)."""
    text = SET1_TEXT
    if duration is not None:
        text = re.sub(r"(?m)^duration = .*$", f"duration = {duration!r}", text)
    path = tmp_path / "scenario.toml"
    path.write_text(text + "\n" + extra + "\n")
    return path


# ---------------------------------------------------------------------------------------------
# Arguments of simulate
# ---------------------------------------------------------------------------------------------


def test_duration_of_the_wrong_type_is_named():
    with pytest.raises(
        ParameterError, match=r"^duration: expected a number in \(0, 100000\] s, got '1.0'$"
    ):
        simulate("set1", duration="1.0")  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [1e9, 1e5 + 1.0, float("inf"), float("nan"), -1.0, 0.0])
def test_duration_is_bounded_like_a_scenario_file(value):
    with pytest.raises(ParameterError, match=r"duration"):
        simulate("set1", duration=value, backend="native")


def test_duration_above_the_scenario_file_limit_names_it():
    with pytest.raises(
        ParameterError, match=r"^duration = 1000000000.0 is out of range; allowed \(0, 100000\] s$"
    ):
        simulate("set1", duration=1e9, backend="python")


def test_scenario_as_a_path(tmp_path):
    path = write_scenario(tmp_path, "", duration=0.01)
    result = simulate(path, backend="native")
    assert result.time.size == 11 and result.scenario["source"] == str(path)


def test_scenario_of_another_type_is_named():
    with pytest.raises(ParameterError, match=r"scenario must be a Scenario.*got int 5"):
        simulate(5)  # type: ignore[arg-type]


def test_progress_that_is_not_callable():
    with pytest.raises(ParameterError, match=r"progress must be None or a callable.*got int 5"):
        simulate("set1", duration=0.01, backend="native", progress=5)  # type: ignore[arg-type]


@pytest.mark.parametrize("backend", ["native", "python"])
def test_unknown_integrator_lists_the_valid_ones(backend):
    with pytest.raises(
        ParameterError, match=r"integrator must be one of 'rk45', 'rk4', 'radau', got 'euler'"
    ):
        simulate("set1", duration=0.01, backend=backend, integrator="euler")


def test_unknown_backend_lists_the_valid_ones():
    with pytest.raises(ParameterError, match=r"unknown backend 'fortran'; available: python"):
        simulate("set1", duration=0.01, backend="fortran")


# ---------------------------------------------------------------------------------------------
# Timing: dt, duration, payload changes
# ---------------------------------------------------------------------------------------------


def test_dt_longer_than_the_duration_is_refused(tmp_path):
    with pytest.raises(
        ParameterError, match=r"duration = 0.0005 s is shorter than one control period dt = 0.001"
    ):
        load_scenario("set1").with_duration(0.0005)
    path = write_scenario(tmp_path, "[sampling]\ndt = 0.1", duration=0.05)
    with pytest.raises(ParameterError, match=r"scenario.toml: key 'duration' = 0.05 s is shorter"):
        load_scenario(path)


def test_duration_not_a_multiple_of_dt_is_refused_naming_both_neighbours(tmp_path):
    with pytest.raises(
        ParameterError,
        match=r"duration = 0.0105 s is not a whole number of control periods dt = 0.001 s "
        r"\(10.5 periods\); use 0.01 s or 0.011 s",
    ):
        simulate("set1", duration=0.0105, backend="native")
    path = write_scenario(tmp_path, "[sampling]\ndt = 0.003", duration=0.01)
    with pytest.raises(ParameterError, match=r"key 'duration' = 0.01 s is not a whole number"):
        load_scenario(path)
    # multiples that are inexact in binary are accepted: 0.3 / 0.1 = 2.9999999999999996
    path = write_scenario(tmp_path, "[sampling]\ndt = 0.1", duration=0.3)
    assert load_scenario(path).duration == 0.3


def test_payload_change_after_the_end_is_warned_about(tmp_path):
    path = write_scenario(
        tmp_path, "[[payload_change]]\ntime = 5.0\nadded_payload_mass = 2.0", duration=2.0
    )
    with pytest.warns(TimingWarning, match=r"payload change at t = 5 s is at or after the end "):
        sc = load_scenario(path)
    with pytest.warns(TimingWarning, match=r"\(duration = 0.01 s\): it is never applied"):
        simulate(sc, duration=0.01, backend="native")
    inside = dataclasses.replace(sc, payload_changes=(PayloadChange(1.0, 2.0),))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        inside.with_duration(1.5)


# ---------------------------------------------------------------------------------------------
# Bounded work
# ---------------------------------------------------------------------------------------------


def test_a_run_whose_log_does_not_fit_is_refused_with_the_estimate(monkeypatch):
    # 1e4 s at 1 ms: 1e7 + 1 samples; the native loop holds 1680 B per sample: 16.8 GB.
    fake_memory(monkeypatch, lambda: 8_000_000_000)
    with pytest.raises(
        ParameterError,
        match=r"^run refused: duration 10000 s at dt = 0.001 s is 1e\+07 logged samples, "
        r"2e\+08 RK4 steps \(20 substeps\), and its log needs about 16.8 GB of memory "
        r"\(1680 B per sample, native backend\), more than the 8 GB available",
    ):
        simulate("set1", duration=1e4, backend="native")
    # the Python reference: 4000 B per sample, 40 GB
    with pytest.raises(ParameterError, match=r"about 40 GB of memory \(4000 B per sample"):
        simulate("set1", duration=1e4, backend="python")


def test_the_longest_duration_on_a_23_gb_machine_is_refused(monkeypatch):
    fake_memory(monkeypatch, lambda: 23_000_000_000)
    with pytest.raises(ParameterError, match=r"about 168 GB of memory"):
        simulate("set1", duration=1e5, backend="native")


def test_an_absurd_step_count_is_refused_before_the_run(tmp_path, monkeypatch):
    # each value in range, together 1e10 periods x 1e4 substeps = 1e14 RK4 steps
    fake_memory(monkeypatch, lambda: None)  # memory not the reason
    path = write_scenario(tmp_path, "[sampling]\ndt = 1e-9\nsubsteps = 10000")
    with pytest.raises(
        ParameterError,
        match=r"1e\+14 RK4 steps .*more than 2e\+09 RK4 steps \(a 100000 s run at dt = 1 ms",
    ):
        simulate(path, backend="native")
    assert MAX_PLANT_STEPS == 2_000_000_000  # 1e5 s / 1 ms x 20


def test_a_native_allocation_failure_is_the_same_clear_error(monkeypatch):
    # As if the memory check had passed: the native loop's log cannot be allocated
    # (1e12 samples), std::bad_alloc in C++ becomes the check's error, not a MemoryError.
    setup = build_setup(load_scenario("set1"))
    setup = dataclasses.replace(setup, scenario=dataclasses.replace(setup.scenario, duration=1e9))
    monkeypatch.setattr(sim.backends.native, "check_run_size", lambda sc, backend: None)
    with pytest.raises(
        ParameterError,
        match=r"^run refused: duration 1e\+09 s .*the native loop could not allocate",
    ) as caught:
        run_native(setup)
    assert isinstance(caught.value.__cause__, MemoryError)


# ---------------------------------------------------------------------------------------------
# Honest partial results
# ---------------------------------------------------------------------------------------------


def test_unreachable_pose_divergence_reports_the_real_time_in_both_backends(tmp_path):
    # A soft oil (bulk modulus 1e5 Pa) on Set 1: the back is driven out of reach. The Python
    # reference names the loop time of the failing period; the native loop must too.
    path = write_scenario(tmp_path, "[plant]\nbulk_modulus = 1e5", duration=2.0)
    errors = {}
    for backend in ("native", "python"):
        with pytest.raises(SimulationError) as caught:
            simulate(path, backend=backend)
        errors[backend] = caught.value
    assert str(errors["native"]) == str(errors["python"])
    message = str(errors["python"])
    time = float(re.match(r"t = (\d+\.\d{6}) s: KinematicsError: ", message).group(1))
    assert time > 0.5
    for error in errors.values():
        result = error.result
        assert result.status == "diverged" and result.meta["message"] == message
        # the failing period starts at the last logged sample
        assert result.time[-1] == pytest.approx(time, abs=5e-7)
    assert np.array_equal(errors["native"].result["t"], errors["python"].result["t"])


# ---------------------------------------------------------------------------------------------
# Shutdown: the live view's Meshcat server ends with the process that started it
# ---------------------------------------------------------------------------------------------


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, ended but not yet reaped, counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="watches the server in /proc")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_the_meshcat_server_ends_with_its_process_however_it_ends(signum):
    script = (
        "import time\n"
        "from sim.view.server import start_server\n"
        "vis = start_server()\n"
        "print(vis.window.server_proc.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    parent = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        line = parent.stdout.readline()
        assert line.strip().isdigit(), parent.stderr.read()
        server = int(line)
        assert _alive(server)
    finally:
        parent.send_signal(signum)
        parent.wait(timeout=60)
    deadline = time.monotonic() + 60  # a guard against hanging, not a measurement
    while _alive(server) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(server), f"the Meshcat server {server} outlived its parent ({signum!r})"


@pytest.mark.parametrize("table", ["interface", "plant", "noise", "sampling"])
def test_a_scenario_table_given_as_a_value_is_named(tmp_path, table):
    # found by tests/test_fuzz.py: `plant = nan` raised a TypeError
    path = tmp_path / "s.toml"
    path.write_text(f"{table} = nan\n" + SET1_TEXT)
    with pytest.raises(ParameterError, match=rf"s.toml: \[{table}\] must be a table, got nan"):
        load_scenario(path)
