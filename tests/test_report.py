"""Tests of the report logic (sim.report) on synthetic metrics, the closed forms of
docs/design.md §6 it prints, and sim.runtime.progress."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from cli_helpers import (
    paper_set1_signals,
    synthetic_result,
)

from sim import report
from sim.runtime.progress import ProgressBar, expected_wall_time, progress_bar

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
