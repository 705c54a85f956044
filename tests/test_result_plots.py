"""Tests of sim.results.plotting and of a plant family's result (docs/design.md §11)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure
from result_helpers import assert_same, make_result, make_signals

from exodyn.errors import ParameterError
from sim.results.plotting import plot_comparison, plot_result
from sim.results.result import SimulationResult, column_names

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(autouse=True, scope="module")
def agg_backend():
    """Render with Agg, as on a machine without a display."""
    matplotlib.use("Agg")


# ---------------------------------------------------------------------------------------------
# Plotting
# ---------------------------------------------------------------------------------------------


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert len(data) > 10_000
    assert data.startswith(PNG_MAGIC)


def test_plot_result_writes_png(tmp_path: Path):
    result = make_result()
    fig = plot_result(result, tmp_path / "run.png")
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 8
    assert_png(tmp_path / "run.png")
    assert fig.axes[0].get_title() == "Interaction force $F_{hm}$"
    # The force panel plots the logged force itself.
    np.testing.assert_array_equal(fig.axes[0].lines[0].get_ydata(), result["F_hm"][:, 0])


def test_plot_method_and_minimal_signals(tmp_path: Path):
    signals = {name: make_signals()[name] for name in ("t", "F_hm", "u", "x_h", "x_e")}
    result = make_result(signals=signals, meta={"status": "interrupted", "message": "Ctrl-C"})
    fig = result.plot(tmp_path / "minimal.png")
    assert_png(tmp_path / "minimal.png")
    assert "interrupted" in fig.get_suptitle()


def test_plot_comparison_writes_png(tmp_path: Path):
    results = {
        "FARC + C1 + L1": make_result(signals=make_signals(seed=1), controller="farc-c1-l1"),
        "FARC + C2 + L1": make_result(signals=make_signals(seed=2)),
        "FSMC + C3 + L1": make_result(signals=make_signals(seed=3), controller="fsmc-c3-l1"),
    }
    fig = plot_comparison(results, tmp_path / "figure4.png")
    assert_png(tmp_path / "figure4.png")
    assert len(fig.axes) == 10
    by_title = {ax.get_title(): ax for ax in fig.axes}
    delta_y = by_title["(b) estimate of $\\Delta_{1an,y}$"]
    assert [line.get_label() for line in delta_y.lines] == list(results)
    for line, result in zip(delta_y.lines, results.values(), strict=True):
        np.testing.assert_array_equal(line.get_ydata(), result["theta_F"][:, 3])
    z4_hip = by_title["(d) low-level force error $z_4$, hip"]
    np.testing.assert_array_equal(
        z4_hip.lines[0].get_ydata(), results["FARC + C1 + L1"]["z4"][:, 1]
    )


def test_plot_comparison_rejects_empty():
    with pytest.raises(ParameterError, match="non-empty"):
        plot_comparison({})


def test_l2_of_saved_metrics_matches_closed_form(tmp_path: Path):
    # A result whose force is a whole number of periods of a sinusoid: L2 = A / sqrt(2).
    signals = make_signals(n=4001)
    t = signals["t"]
    signals["F_hm"] = 2.41e-4 * np.column_stack([np.sin(math.pi * t / 2), np.cos(math.pi * t / 2)])
    folder = make_result(signals=signals).save(tmp_path / "run")
    metrics = json.loads((folder / "metrics.json").read_text())
    for axis in ("x", "y"):
        assert metrics[axis]["l2"] == pytest.approx(2.41e-4 / math.sqrt(2), rel=1e-12)


# ---------------------------------------------------------------------------------------------
# Plant families (docs/design.md §11)
# ---------------------------------------------------------------------------------------------


def cylinder_signals(n: int = 11) -> dict[str, np.ndarray]:
    t = np.arange(n) * 1e-3
    x = 1e-3 * np.sin(t * 50.0)
    return {"t": t, "x_p": x, "v": np.gradient(x, t), "u": np.ones((n, 1)), "e": -x}


def test_the_family_sets_required_signals_columns_and_metrics(tmp_path: Path):
    from exodyn.family import STANCE, get_family

    assert make_result().family is STANCE  # no "family" key: the stance leg
    scenario = {"name": "cm", "family": "cylinder_mass"}
    r = make_result(signals=cylinder_signals(), scenario=scenario, meta={"valve_limit": 10.0})
    assert r.family is get_family("cylinder_mass")
    with pytest.raises(ParameterError, match=r"\['t', 'x_p', 'u'\]; missing \['x_p'\]"):
        make_result(signals={"t": np.arange(3.0), "u": np.ones((3, 1))}, scenario=scenario)
    # the stance leg's required signals are not asked of another family, and vice versa
    with pytest.raises(ParameterError, match="missing"):
        make_result(signals=cylinder_signals())
    m = r.metrics()
    assert m.error_max == pytest.approx(np.max(np.abs(cylinder_signals()["e"])))
    assert m.u_max == 1.0 and m.saturated is None  # no u_cmd logged
    r.save(tmp_path / "cm")
    header = (tmp_path / "cm" / "signals.csv").read_text().splitlines()[0]
    assert header == "t,x_p,v,u_1,e"
    assert json.loads((tmp_path / "cm" / "metrics.json").read_text()) == m.as_dict()
    assert_same(SimulationResult.load(tmp_path / "cm"), r)
    assert column_names("P1", (5,), get_family("cylinder_mass")) == ["P1"]
    assert column_names("P1", (5, 2), STANCE) == ["P1_knee", "P1_hip"]
