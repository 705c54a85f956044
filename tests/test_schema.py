"""The signal schema of each plant family (exodyn.family, docs/design.md §11).

Oracles: the signals a run actually logs (stance leg, ideal and realistic hydraulics, with a
controller set and with a controller of the user's own; cylinder_mass) against its family's
declared schema: every logged signal is declared, with the declared shape per sample; nothing
is logged outside it but the controller's own signals; the optional ones exactly when their
condition holds. The stance constants keep their names; the layers that read the schema
(sim/loop, sim/results, sim/view) name no signal of the second family.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from exodyn.errors import ParameterError
from exodyn.family import STANCE, PlantFamily, Signal, family_names, get_family
from sim import backends
from sim.api import simulate
from sim.loop import CONTROLLER_SIGNALS, OPTIONAL_SIGNALS, PLANT_SIGNALS, SIGNAL_NAMES

ROOT = Path(__file__).resolve().parents[1]


def check_against_schema(result, family: PlantFamily, own: set[str] = frozenset()) -> None:
    n = result["t"].shape[0]
    for name, arr in result.signals.items():
        spec = family.signal(name)
        if spec is None:
            assert name in own, f"{name} logged outside the schema of {family.name}"
            continue
        assert name not in own
        if spec.shape is None:
            assert arr.ndim == 2 and arr.shape[0] == n, name
        else:
            assert arr.shape == (n, *spec.shape), (name, arr.shape, spec.shape)
    assert set(own) <= set(result.signals)


class Own:
    name = "own"

    def initialise(self, m):
        pass

    def step(self, m):
        return np.zeros(2)

    def signals(self):
        return {"mine": np.ones(3), "scalar": 1.0}


def test_the_stance_constants_keep_their_names():
    assert SIGNAL_NAMES == (
        "t", "x_h", "x_e", "F_hm", "tau_ez", "q", "dq", "P1", "P2", "F_L", "u",
        "u_cmd", "theta_F", "theta_q", "theta_u", "z1a", "z2", "z3", "z4", "x_m", "dx_m",
        "tau_actd", "F_Ld", "x_L",
    )  # fmt: skip
    assert PLANT_SIGNALS == tuple(k for k in SIGNAL_NAMES if k not in CONTROLLER_SIGNALS)
    assert OPTIONAL_SIGNALS == ("F_f", "x_v")
    assert {s.condition for s in STANCE.schema if s.condition} == {"friction", "spool"}
    assert all(s.unit for s in STANCE.schema) and all(s.description for s in STANCE.schema)


def test_stance_run_logs_its_schema():
    r = simulate("set1", duration=0.02, backend="python")
    check_against_schema(r, STANCE)
    assert list(r.signals) == list(SIGNAL_NAMES)  # nothing optional with ideal hydraulics


def test_stance_realistic_run_logs_the_optional_signals():
    r = simulate("set1", duration=0.02, backend="python", hydraulics="realistic")
    check_against_schema(r, STANCE)
    assert list(r.signals)[-2:] == ["F_f", "x_v"]


def test_stance_run_with_an_own_controller_logs_its_signals_beside_the_plant_s():
    r = simulate("set1", controller=Own(), duration=0.02, backend="python")
    check_against_schema(r, STANCE, {"mine", "scalar"})
    plant = {s.name for s in STANCE.schema if s.source != "controller" and not s.condition}
    assert set(r.signals) == plant | {"u_cmd", "mine", "scalar"}


def test_cylinder_mass_run_logs_its_schema():
    family = get_family("cylinder_mass")
    r = simulate("cylinder_mass", duration=0.02, backend="python")
    check_against_schema(r, family)
    assert list(r.signals) == list(family.names)
    assert r.family is family and "cylinder_mass" in family_names()


def test_schema_declarations_are_checked():
    with pytest.raises(ParameterError, match="source"):
        Signal("a", (), "m", "a", source="nobody")
    with pytest.raises(ParameterError, match="declared twice"):
        PlantFamily("f", "", (Signal("t", (), "s", "t"), Signal("t", (), "s", "t")), ("t",))
    with pytest.raises(ParameterError, match="not declared"):
        PlantFamily("f", "", (Signal("t", (), "s", "t"),), ("t", "x"))
    with pytest.raises(ParameterError, match="unknown plant family"):
        get_family("nope")


def test_the_generic_layers_name_no_signal_of_the_second_family():
    family = get_family("cylinder_mass")
    own = {s.name for s in family.schema if STANCE.signal(s.name) is None and len(s.name) > 1}
    words = own | {"cylinder_mass", "CylinderMass", "cylinder_pd", "cylinder-pd"}
    pattern = re.compile(r"\b(" + "|".join(map(re.escape, sorted(words))) + r")\b")
    for layer in ("sim/loop", "sim/results", "sim/view"):
        for path in sorted((ROOT / layer).glob("*.py")):
            for i, line in enumerate(path.read_text().splitlines(), 1):
                assert not pattern.search(line), f"{path.relative_to(ROOT)}:{i}: {line}"


@pytest.mark.skipif(not backends.native_available()[0], reason="the native extension is not built")
def test_native_stance_run_logs_the_same_schema():
    """The C++ loop is held to the schema: the same names, order and shapes as the Python
    reference, for the ideal and the realistic plant."""
    for hydraulics in ("ideal", "realistic"):
        py = simulate("set1", duration=0.02, backend="python", hydraulics=hydraulics)
        nat = simulate("set1", duration=0.02, backend="native", hydraulics=hydraulics)
        check_against_schema(nat, STANCE)
        assert list(nat.signals) == list(py.signals)
        assert {k: v.shape for k, v in nat.signals.items()} == {
            k: v.shape for k, v in py.signals.items()
        }
