"""Runs without hidden state (a setup is never changed by running it) and the backend registry.

Oracle: the same setup run twice, or a second setup built from the same inputs, gives bit-equal
signals; the Python reference and the native loop agree to 1e-9 of each signal's peak on the
same setup object."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import sim
from exodyn.errors import ParameterError
from sim import backends
from sim.loop import run_python
from sim.model.scenario import PayloadChange, load_scenario
from sim.model.setup import build_setup

native_ok = backends.native_available()[0]
needs_native = pytest.mark.skipif(not native_ok, reason="native backend not built")


def _payload_scenario(duration: float = 0.12):
    sc = load_scenario("set2").with_duration(duration)
    changes = (PayloadChange(0.04, 6.0), PayloadChange(0.08, 1.5))
    return dataclasses.replace(sc, substeps=2, payload_changes=changes)


def _assert_same(a, b) -> None:
    assert a.status == b.status and a.parameters == b.parameters
    assert set(a.signals) == set(b.signals)
    for name in a.signals:
        np.testing.assert_array_equal(a.signals[name], b.signals[name], err_msg=name)


def test_setup_is_frozen():
    setup = build_setup(_payload_scenario(), "farc-c2-l1")
    with pytest.raises(dataclasses.FrozenInstanceError):
        setup.plant = None  # type: ignore[misc]


def test_python_run_twice_is_identical_and_leaves_the_setup_unchanged():
    sc = _payload_scenario()
    setup = build_setup(sc, "farc-c2-l1")
    leg0 = setup.plant.leg
    before = setup.parameters()
    first = run_python(setup)
    assert setup.plant.leg is leg0 and setup.parameters() == before
    second = run_python(setup)
    _assert_same(first, second)
    # and equal to a run of a freshly built setup: nothing of the first run carried over
    _assert_same(first, run_python(build_setup(sc, "farc-c2-l1")))
    # the payload changes acted (the last one, 1.5 kg, is what the result records as the plant
    # leg, as before; the setup keeps the scenario's 2.72 kg)
    assert first.parameters["plant"]["leg"]["added_payload_mass"] == 1.5
    assert before["plant"]["leg"]["added_payload_mass"] == pytest.approx(2.72)


def test_payload_changes_change_pressures_and_commands():
    sc = _payload_scenario()
    plain = dataclasses.replace(sc, payload_changes=())
    a = run_python(build_setup(sc, "farc-c2-l1"))
    b = run_python(build_setup(plain, "farc-c2-l1"))
    k = 40  # the change at t = 0.04 s acts from this sample on
    np.testing.assert_array_equal(a["u"][: k + 1], b["u"][: k + 1])
    assert np.abs(a["P1"][-1] - b["P1"][-1]).max() > 1e4
    assert np.abs(a["u"][k + 5 :] - b["u"][k + 5 :]).max() > 1e-6


@needs_native
def test_native_run_twice_is_identical_and_matches_python_on_the_same_setup():
    setup = build_setup(_payload_scenario(), "farc-c2-l1")
    before = setup.parameters()
    nat1 = sim.run(setup, backend="native")
    nat2 = sim.run(setup, backend="native")
    _assert_same(nat1, nat2)
    assert setup.parameters() == before
    ref = sim.run(setup, backend="python")
    assert ref.backend == "python" and nat1.backend == "native"
    assert ref.parameters == nat1.parameters
    for name in ("P1", "P2", "u", "tau_ez", "x_e", "F_hm"):
        scale = max(float(np.max(np.abs(ref[name]))), 1e-300)
        assert float(np.max(np.abs(ref[name] - nat1[name]))) <= 1e-9 * scale, name
    # python after native: still the first python result
    _assert_same(ref, sim.run(setup, backend="python"))


def test_run_uses_the_default_backend_and_simulate_goes_through_the_registry():
    calls = []

    def fake(setup, progress=None, integrator="rk4"):
        calls.append((setup.controller, integrator))
        return run_python(setup, integrator=integrator, progress=progress)

    backends.register("recording", fake)
    try:
        assert "recording" in backends.backend_names()
        assert "recording" in backends.available_backends()
        r = sim.simulate(_payload_scenario(0.01), "fsmc-c3-l1", backend="recording")
        assert calls == [("fsmc-c3-l1", "rk45")] and r.backend == "python"  # the default integrator
    finally:
        backends.unregister("recording")
    assert "recording" not in backends.backend_names()
    setup = build_setup(_payload_scenario(0.01), "fsmc-c3-l1")
    assert sim.run(setup).backend == backends.default_backend()
    with pytest.raises(ParameterError, match=r"unknown backend 'gpu'; available: python"):
        sim.run(setup, backend="gpu")
    with pytest.raises(ParameterError, match="unknown backend"):
        backends.unregister("gpu")


def test_unavailable_backend_is_not_the_default():
    backends.register("never", run_python, lambda: (False, "no"), priority=100)
    try:
        assert "never" not in backends.available_backends()
        assert backends.default_backend() != "never"
    finally:
        backends.unregister("never")


# ------------------------------------------------------------ compare/paper on the batch engine
@needs_native
def test_compare_on_two_workers_writes_what_it_writes_in_process(tmp_path, capsys) -> None:
    # the same runs in this process (--jobs 1) and on a local Dask cluster (--jobs 2) through
    # the one run task: metrics.json and table.csv byte for byte, and the saved signals
    import json

    from sim.cli import main
    from sim.results.result import SimulationResult

    common = ["compare", "--duration", "0.05", "--backend", "native", "--quiet",
              "--controllers", "farc-c2-l1,fsmc-c3-l1"]  # fmt: skip
    one, two = tmp_path / "one", tmp_path / "two"
    assert main([*common, "--out", str(one)]) == 0
    assert main([*common, "--jobs", "2", "--out", str(two)]) == 0
    capsys.readouterr()
    for name in ("metrics.json", "table.csv"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    assert list(json.loads((two / "metrics.json").read_text())) == ["farc-c2-l1", "fsmc-c3-l1"]
    _assert_same(
        SimulationResult.load(one / "fsmc-c3-l1"), SimulationResult.load(two / "fsmc-c3-l1")
    )


@pytest.mark.parametrize(
    "command", [["compare"], ["paper", "--out", "X"], ["study", "layers", "--out", "X"]]
)
def test_a_bad_scheduler_address_is_a_usage_error_naming_it(command, capsys) -> None:
    from sim.cli import main

    assert main([*command, "--scheduler", "http://host:8786"]) == 2
    err = capsys.readouterr().err
    assert "--scheduler" in err and "http" in err and "tcp://host:port" in err
