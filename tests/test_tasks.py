"""The one run task (sim.batch.tasks) and its executor in process (sim.batch.engine)."""

from __future__ import annotations

import math
import pickle
import warnings

import numpy as np
import pytest

from exodyn.config import read_toml
from exodyn.errors import ParameterError
from sim.batch import tasks as T
from sim.batch.engine import Engine
from sim.model.scenario import scenario_path
from sim.results.metrics import SATURATION_FRACTION


def _fraction_at_limit(result) -> float:
    """Independent oracle: the largest share of the run a valve's applied voltage sits at its
    limit (each sample held until the next), docs/design.md §7."""
    t = result.signals["t"]
    u = np.abs(result.signals["u"])
    limit = result.meta["valve_limit"]
    at = u >= limit * (1.0 - 1e-9)
    held = np.diff(t) @ at[:-1]
    return float(np.max(held) / (t[-1] - t[0]))


def test_statuses_are_the_four_words():
    assert T.STATUSES == ("complete", "diverged", "interrupted", "error")
    assert T.SATURATION_FRACTION is SATURATION_FRACTION == 0.05


def test_complete_run_metrics_match_the_result_object():
    """Two paths to the same numbers: the record's columns and SimulationResult.metrics()."""
    from sim.api import simulate

    rec = T.execute(T.RunTask("set1", "farc-c2-l1", duration=0.5, keep_result=True))
    assert rec.status == "complete" and rec.message == "" and not rec.saturated
    ref = simulate("set1", "farc-c2-l1", duration=0.5).metrics()
    assert rec.metrics["l2_x"] == ref.x.l2 and rec.metrics["max_y"] == ref.y.max
    assert rec.duration == pytest.approx(0.5, abs=1e-12)
    assert rec.result is not None and rec.wall_time > 0


def test_saturated_flag_against_the_signals():
    """K4 x 1e3 pins a valve at its limit: the flag follows the fraction computed from u."""
    rec = T.execute(
        T.RunTask(
            "set1", "farc-c2-l1", duration=0.5, gain_overrides={"low.K4": 1e4}, keep_result=True
        )
    )
    frac = _fraction_at_limit(rec.result)
    assert rec.saturation_fraction == pytest.approx(frac, rel=1e-12)
    assert frac > SATURATION_FRACTION and rec.saturated and rec.status == "complete"
    assert not rec.clean


def test_diverged_and_error_are_records():
    definition = read_toml(scenario_path("set1"))
    definition["human"].update(amplitude=[[0.1, 0.1]], phase=[0.0], omega=[20.0])
    rec = T.execute(T.RunTask(definition, "farc-c2-l1", duration=1.0, label="fast"))
    assert rec.status == "diverged" and rec.message.startswith("t = ")
    bad = T.execute(T.RunTask("nosuch", "farc-c2-l1"))
    assert bad.status == "error" and "nosuch" in bad.message and math.isnan(bad.metrics["l2_x"])


def test_a_mapping_scenario_is_the_file_scenario():
    """The definition of set1 as a mapping gives the run of the name, bit for bit."""
    definition = read_toml(scenario_path("set1"))
    a = T.execute(T.RunTask("set1", "farc-c2-l1", duration=0.3))
    b = T.execute(T.RunTask(definition, "farc-c2-l1", duration=0.3, label="mine"))
    assert a.metrics == b.metrics


def test_a_mapping_scenario_resolves_its_files_from_scenario_dir(tmp_path):
    from exodyn.errors import ParameterError
    from sim.model.scenario import load_scenario

    definition = read_toml(scenario_path("set1"))
    definition["gains"] = "mine.toml"
    with pytest.raises(ParameterError, match=r"point 3: key 'gains' = 'mine.toml'"):
        load_scenario(definition, "point 3", tmp_path)
    (tmp_path / "mine.toml").write_text(scenario_path("set1").read_text())  # any file
    assert load_scenario(definition, "point 3", tmp_path).gains == str(tmp_path / "mine.toml")
    definition["gains"] = "tall_leg"  # a packaged name first
    assert load_scenario(definition, "p", tmp_path).gains.endswith("tall_leg.toml")


def test_task_and_record_pickle():
    task = T.RunTask("set1", "farc-c2-l1", duration=0.2, design={"rule.bandwidth[0]": 9.0})
    assert pickle.loads(pickle.dumps(task)) == task
    rec = T.execute(task)
    again = pickle.loads(pickle.dumps(rec))
    assert again.status == rec.status and again.metrics == rec.metrics


def test_interrupted_run_stops_the_in_process_engine(monkeypatch):
    """A Ctrl-C in a run is its record (status interrupted); the engine yields it and raises
    KeyboardInterrupt: the next task never starts."""
    import sim.api

    calls = []

    def fake(*args, **kwargs):
        calls.append(args)
        raise KeyboardInterrupt

    monkeypatch.setattr(sim.api, "simulate", fake)
    tasks = [T.RunTask("set1", "farc-c2-l1", duration=0.2)] * 3
    got = []
    with pytest.raises(KeyboardInterrupt), Engine(workers=1) as engine:
        for i, rec in engine.map(T.execute, tasks):
            got.append((i, rec.status))
    assert got == [(0, "interrupted")] and len(calls) == 1
    assert T.execute_all(tasks)[-1].status == "interrupted" and len(calls) == 2


def test_warnings_go_to_the_message_not_the_terminal(monkeypatch, recwarn):
    import sim.api

    def noisy(*args, **kwargs):
        np.float64(1e300) * np.float64(1e300)  # numpy: overflow encountered
        warnings.warn("something odd", UserWarning, stacklevel=1)
        raise ParameterError("stop here")

    monkeypatch.setattr(sim.api, "simulate", noisy)
    rec = T.execute(T.RunTask("set1", "farc-c2-l1", duration=0.2))
    assert rec.status == "error" and rec.message.startswith("stop here; warnings: ")
    assert "RuntimeWarning: overflow" in rec.message and "UserWarning: something odd" in rec.message
    assert len(recwarn) == 0


def test_engine_run_keeps_the_order_and_reports_progress():
    seen = []
    with Engine(workers=1) as engine:
        out = engine.run(abs, [-3, 1, -2], progress=lambda k, n: seen.append((k, n)))
    assert out == [3, 1, 2] and seen == [(1, 3), (2, 3), (3, 3)]


def test_a_progress_callback_that_raises_interrupts_the_run():
    """As a Ctrl-C would: the loop keeps what it computed, the record says interrupted."""
    calls = []

    def stop_at_half(k, n):
        calls.append((k, n))
        if k >= n // 2:
            raise KeyboardInterrupt

    rec = T.execute(T.RunTask("set1", "farc-c2-l1", duration=0.4, keep_result=True), stop_at_half)
    assert rec.status == "interrupted" and calls and rec.result is not None
    assert 0.0 < rec.duration < 0.4


def _interrupt_extra(result) -> dict:
    """A task's extra step that a Ctrl-C interrupts (after the run itself finished)."""
    raise KeyboardInterrupt


def test_an_interruption_while_the_record_is_made_keeps_the_run():
    # the run completed; a Ctrl-C in its extra step (after the metrics) is an interrupted
    # record that keeps the metrics and the result, never an exception out of execute
    task = T.RunTask("set1", "farc-c2-l1", duration=0.02, extra=_interrupt_extra, keep_result=True)
    record = T.execute(task)
    assert record.status == "interrupted"
    assert "after the run" in record.message
    assert record.result is not None and record.result.status == "complete"
    assert math.isfinite(record.metrics["l2_x"])
