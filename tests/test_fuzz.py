"""Fuzzed inputs: mutated scenario, parameter and gain files and command lines.

Property: every case ends in its expected outcome class. A value that is NaN or infinite (and,
in a parameter or gains file, every key of which has a declared range, also +-1e300) is an
exodyn error (a subclass of :class:`exodyn.errors.ExodynError`) whose one-line message names
the key, never a run; any other mutation ends either in a valid run or in an exodyn error with
a one-line message; never another exception, a hang or, on the command line, a traceback.
Each run uses the native backend for a few control periods, so the file stays within about a
minute. Sweep specs and ``exodyn optimise`` arguments: tests/test_fuzz_batch.py.

The cases are derived deterministically (``derandomize``) so that CI is repeatable. Set
``EXODYN_FUZZ_EXAMPLES=N`` for N random cases per property instead (a deeper local run); with
``-s`` a summary of the outcomes is printed at the end.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import io
import math
import os
import sys
import tomllib
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from exodyn.errors import ExodynError
from exodyn.hydraulics import load_hydraulic_params
from exodyn.interface import INTERFACE_PRESETS, load_interface_params
from exodyn.leg import load_leg
from sim.api import simulate
from sim.backends import native_available
from sim.model.scenario import load_scenario, scenario_path

pytestmark = pytest.mark.skipif(not native_available()[0], reason="needs the native backend")

_RANDOM_EXAMPLES = int(os.environ.get("EXODYN_FUZZ_EXAMPLES", "0"))
OUTCOMES: collections.Counter[tuple[str, str]] = collections.Counter()

ROOT = Path(__file__).resolve().parent.parent
PARAMETER_FILES = {
    "leg": ROOT / "exodyn" / "params" / "leg.toml",
    "hydraulics": ROOT / "exodyn" / "params" / "hydraulics.toml",
    "interface": ROOT / "exodyn" / "params" / "interface.toml",
    "gains": ROOT / "arc" / "params" / "gains.toml",
}

#: A scenario with every table, so that mutations reach every key.
FULL_SCENARIO = (
    scenario_path("set1").read_text()
    + """
[interface]
damping = [0.07, 0.07]
[plant]
added_payload_mass = 2.72
bulk_modulus = 7e8
damping = [0.5, 1.0, 1.0]
[[payload_change]]
time = 0.002
added_payload_mass = 5.0
[noise]
force = 1e-5
position = 1e-6
velocity = 1e-4
pressure = 1e3
seed = 3
[sampling]
dt = 1e-3
substeps = 20
"""
)
SCENARIOS = [FULL_SCENARIO] + [scenario_path(f"set{i}").read_text() for i in (2, 3)]

#: Control periods of each fuzzed run.
PERIODS = 4


def fuzz_settings(examples: int) -> settings:
    return settings(
        max_examples=_RANDOM_EXAMPLES or examples,
        derandomize=not _RANDOM_EXAMPLES,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )


@pytest.fixture(scope="module", autouse=True)
def outcome_summary():
    """Print the outcomes of every case when the module ends (shown with ``pytest -s``)."""
    yield
    total = sum(OUTCOMES.values())
    lines = [f"fuzzed inputs: {total} cases"]
    for (target, outcome), count in sorted(OUTCOMES.items()):
        lines.append(f"  {target:<11} {outcome:<32} {count}")
    print("\n" + "\n".join(lines), file=sys.stderr)


def record(target: str, case: Callable[[], object], names: frozenset[str] | None = None) -> str:
    """Run ``case``; return and count its outcome: "run" or the exodyn error's class. Any
    other exception fails the test (it propagates), as does a message of several lines. With
    ``names`` (the case holds a value that must be refused), the outcome must be an exodyn
    error whose message contains one of ``names``."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a TimingWarning is a valid outcome
            case()
    except ExodynError as exc:
        message = str(exc)
        assert message.strip() and "\n" not in message, repr(message)
        if names is not None:
            assert any(n in message for n in names), f"the error names none of {names}: {message}"
        outcome = f"error {type(exc).__name__}"
    else:
        assert names is None, f"a run although a value of {sorted(names)} must be refused"
        outcome = "run"
    OUTCOMES[(target, outcome)] += 1
    return outcome


# ---------------------------------------------------------------------------------------------
# TOML documents and their mutations
# ---------------------------------------------------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))  # pragma: no cover


def to_toml(doc: dict[str, Any]) -> str:
    """TOML text of ``doc`` (top-level tables and arrays of tables, inline values below)."""
    lines = []
    for key, value in doc.items():
        if not isinstance(value, dict) and not _table_array(value):
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in doc.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in value.items())
        elif _table_array(value):
            for table in value:
                lines.append(f"[[{key}]]")
                lines.extend(f"{k} = {_toml_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


def _table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (keys and list indices) to a value inside ``node``."""
    out = []
    items = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else ()
    )
    for key, value in items:
        out.append((*prefix, key))
        out.extend(_paths(value, (*prefix, key)))
    return out


def _parent(doc: Any, path: tuple) -> Any:
    for key in path[:-1]:
        doc = doc[key]
    return doc


#: Values put in place of a valid one.
BAD_VALUES = st.sampled_from(
    [
        math.nan,
        math.inf,
        -math.inf,
        1e300,
        -1e300,
        -1.0,
        0.0,
        -1,
        0,
        2**63 - 1,
        1e-300,
        "text",
        "",
        True,
        [],
        [1.0],
        [1.0, "a"],
        {"x": 1.0},
    ]
)


def refused(value: Any, absurd: bool) -> bool:
    """Whether ``value`` (or a number inside it) must be refused wherever it is put: NaN or
    infinite; with ``absurd`` also a magnitude of 1e300 or more."""
    if isinstance(value, bool) or isinstance(value, str):
        return False
    if isinstance(value, float):
        return not math.isfinite(value) or (absurd and abs(value) >= 1e300)
    if isinstance(value, list):
        return any(refused(v, absurd) for v in value)
    if isinstance(value, dict):
        return any(refused(v, absurd) for v in value.values())
    return False


@st.composite
def mutated_document(
    draw: st.DrawFn, text: str, absurd: bool = False
) -> tuple[bytes, frozenset[str] | None]:
    """``text`` with one or two structural mutations, or damaged as bytes; and the names one
    of which the error must contain when the result holds a value that must be refused
    (:func:`refused`; None: a run or any exodyn error is a valid outcome)."""
    kind = draw(st.sampled_from(["value", "value", "drop", "add", "truncate", "bytes", "utf16"]))
    raw = text.encode()
    if kind == "truncate":
        return raw[: draw(st.integers(0, len(raw) - 1))], None
    if kind == "bytes":
        at = draw(st.integers(0, len(raw)))
        return raw[:at] + draw(st.binary(min_size=1, max_size=8)) + raw[at:], None
    if kind == "utf16":
        return text.encode("utf-16"), None
    doc = tomllib.loads(text)
    names: set[str] = set()
    for _ in range(draw(st.integers(1, 2))):
        paths = _paths(doc)
        if not paths:  # the first mutation dropped the only table
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(doc, path)
        names.update(k for k in path if isinstance(k, str))
        if kind == "drop":
            del parent[path[-1]]
        elif kind == "add":
            target = parent if isinstance(parent, dict) else doc
            key = draw(st.sampled_from(["colour", "speed", "dt", "payload"]))
            target[key] = copy.deepcopy(draw(BAD_VALUES))  # never the shared sample itself
            names.add(key)
        else:
            parent[path[-1]] = copy.deepcopy(draw(BAD_VALUES))
    return to_toml(doc).encode(), frozenset(names) if refused(doc, absurd) else None


def write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------


def run_scenario_file(path: Path) -> None:
    sc = load_scenario(path)
    simulate(sc, duration=PERIODS * sc.dt, backend="native")


@fuzz_settings(60)
@given(data=st.data())
def test_mutated_scenario_files(tmp_path_factory, data):
    text = data.draw(st.sampled_from(SCENARIOS))
    blob, names = data.draw(mutated_document(text))
    path = write(tmp_path_factory.mktemp("scenario"), "scenario.toml", blob)
    record("scenario", lambda: run_scenario_file(path), names)


def run_with_parameter_file(which: str, path: Path) -> None:
    from arc.gains import default_gains

    leg = load_leg(params=path) if which == "leg" else load_leg()
    hydraulics = load_hydraulic_params(path) if which == "hydraulics" else None
    interface = None
    if which == "interface":  # every preset of the file is read (a bad cuff is an error too)
        for preset in INTERFACE_PRESETS:
            loaded = load_interface_params(preset, path)
            interface = interface or loaded
    from exodyn.interface import load_interface_params as itf

    gains = (
        default_gains(leg, interface or itf("paper"), design_path=path)
        if which == "gains"
        else None
    )
    simulate(
        "set1",
        interface=interface or "paper",
        duration=PERIODS * 1e-3,
        backend="native",
        leg=leg,
        hydraulics=hydraulics,
        gains=gains,
    )


@fuzz_settings(60)
@given(data=st.data())
def test_mutated_parameter_and_gain_files(tmp_path_factory, data):
    which = data.draw(st.sampled_from(sorted(PARAMETER_FILES)))
    blob, names = data.draw(mutated_document(PARAMETER_FILES[which].read_text(), absurd=True))
    path = write(tmp_path_factory.mktemp(which), f"{which}.toml", blob)
    record(which, lambda: run_with_parameter_file(which, path), names)


def _leaves(node: Any, prefix: tuple = ()) -> list[tuple]:
    return [p for p in _paths(node, prefix) if not isinstance(_get(node, p), (dict, list))]


def _get(doc: Any, path: tuple) -> Any:
    for key in path:
        doc = doc[key]
    return doc


#: Every number of every file, each to be set to NaN: (target, path).
NUMBER_LEAVES = [
    ("scenario", path)
    for path in _leaves(tomllib.loads(FULL_SCENARIO))
    if isinstance(_get(tomllib.loads(FULL_SCENARIO), path), (int, float))
] + [
    (which, path)
    for which, file in sorted(PARAMETER_FILES.items())
    for path in _leaves(tomllib.loads(file.read_text()))
    if isinstance(_get(tomllib.loads(file.read_text()), path), (int, float))
    and not isinstance(_get(tomllib.loads(file.read_text()), path), bool)
]


def test_every_number_set_to_nan_is_refused_naming_its_key(tmp_path):
    """Each number of the full scenario and of each parameter and gains file, set to NaN in
    turn: an exodyn error naming its key (the last name on its path), never a run."""
    for target, path in NUMBER_LEAVES:
        text = FULL_SCENARIO if target == "scenario" else PARAMETER_FILES[target].read_text()
        doc = tomllib.loads(text)
        _parent(doc, path)[path[-1]] = math.nan
        file = write(tmp_path, f"{target}.toml", to_toml(doc).encode())
        key = [k for k in path if isinstance(k, str)][-1]
        if target == "scenario":
            record(target, lambda f=file: run_scenario_file(f), frozenset([key]))
        else:
            record(target, lambda f=file, w=target: run_with_parameter_file(w, f), frozenset([key]))


# ---------------------------------------------------------------------------------------------
# Command lines
# ---------------------------------------------------------------------------------------------

BASE_COMMANDS = [
    ["simulate"],
    ["simulate", "--scenario", "set2", "--controller", "fsmc-c3-l1", "--out", "OUT", "--plot"],
    ["simulate", "--scenario", "set3", "--html", "OUT/replay.html", "--quiet"],
    ["compare", "--scenario", "set4", "--controllers", "farc-c1-l1,farc-c2-l1", "--out", "OUT"],
    ["paper", "--out", "OUT", "--sets", "set1", "--jobs", "1", "--quiet"],
    ["view", "SAVED", "--html", "OUT/v.html", "--speed", "2"],
    ["tune", "--leg", "--interface", "cuff"],
    ["tune", "--hydraulics", "realistic", "--out", "OUT/g.toml"],
    ["sweep", "SPEC", "--out", "OUT", "--quiet"],
    [
        "optimise",
        "--scenario",
        "set1",
        "--controller",
        "farc-c2-l1",
        "--budget",
        "2",
        "--out",
        "OUT",
        "--quiet",
    ],
]
#: A sweep of two runs of a few control periods (SPEC in BASE_COMMANDS).
SWEEP_SPEC = f"""
scenario = "set1"
controllers = ["farc-c2-l1"]
duration = {PERIODS * 1e-3!r}
backend = "native"
[grid]
"plant.added_payload_mass" = [0.0, 1.0]
"""
#: Words put into a command line.
WORDS = st.sampled_from(
    [
        "--duration",
        "--force",
        "--out",
        "--scenario",
        "--controller",
        "--controllers",
        "--sets",
        "--jobs",
        "--backend",
        "--integrator",
        "--interface",
        "--speed",
        "--html",
        "--plot",
        "--budget",
        "--resume",
        "--workers",
        "--hydraulics",
        "realistic",
        "sweep",
        "optimise",
        "SPEC",
        "simulate",
        "view",
        "set9",
        "farc-c9-l1",
        "radau",
        "python",
        "0",
        "-1",
        "1e9",
        "nan",
        "inf",
        "",
        "é",
        "OUT",
        "OUT/x",
        "SAVED",
        "SAVED/meta.json",
        "/",
        ".",
        "--",
        "-",
    ]
)


@st.composite
def mutated_command(draw: st.DrawFn) -> list[str]:
    argv = list(draw(st.sampled_from(BASE_COMMANDS)))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["insert", "replace", "drop", "swap"]))
        at = draw(st.integers(0, len(argv)))
        if kind == "insert" or not argv:
            argv.insert(at, draw(WORDS))
        elif kind == "replace":
            argv[min(at, len(argv) - 1)] = draw(WORDS)
        elif kind == "drop":
            del argv[min(at, len(argv) - 1)]
        else:
            i = min(at, len(argv) - 1)
            j = draw(st.integers(0, len(argv) - 1))
            argv[i], argv[j] = argv[j], argv[i]
    return argv


@pytest.fixture(scope="module")
def saved_result(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("saved") / "run"
    simulate("set1", duration=PERIODS * 1e-3, backend="native").save(folder)
    return folder


@fuzz_settings(40)
@given(data=st.data())
def test_mutated_command_lines(tmp_path_factory, saved_result, data):
    from sim.cli import main

    work = tmp_path_factory.mktemp("cli")
    spec = work / "spec.toml"
    spec.write_text(SWEEP_SPEC)
    argv = [
        w.replace("OUT", str(work / "out"))
        .replace("SAVED", str(saved_result))
        .replace("SPEC", str(spec))
        for w in data.draw(mutated_command())
    ]
    if argv and argv[0] == "optimise":  # bounded work: at most 2 candidates of a few periods
        argv += ["--duration", f"{PERIODS * 1e-3}", "--budget", "2", "--workers", "1"]
    if argv and argv[0] == "sweep":
        argv += ["--workers", "1"]
    if argv and argv[0] in ("simulate", "compare", "paper"):
        # bounded work: a few control periods whatever the mutation did, the native backend
        argv += ["--duration", f"{PERIODS * 1e-3}", "--backend", "native", "--integrator", "rk4"]
    if "--view" in argv:  # pragma: no cover - not in WORDS: the live view waits for a browser
        return
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            code = main(argv)
    err = stderr.getvalue()
    assert "Traceback" not in err, (argv, err)
    assert code in (0, 1, 2), (argv, code, err)
    if code == 2 and argv and argv[0] != "tune":
        errors = [line for line in err.splitlines() if ": error: " in line]
        assert len(errors) == 1, (argv, err)
    OUTCOMES[("command", f"exit {code}")] += 1
