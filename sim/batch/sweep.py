r"""Parameter sweeps and Monte Carlo studies: many runs from one spec, on Dask or in process.

A sweep spec (TOML, docs/design.md §9)::

    scenario = "set1"                       # base scenario: packaged name or file (relative to
                                            # the spec file)
    controllers = ["farc-c2-l1", "fsmc-c3-l1"]
    interface = "paper"                     # interface preset
    duration = 11.0                         # s (optional: the scenario's)
    metrics_from = 1.0                      # s (optional, default 0): metrics over t >= this
    seed = 0                                # sweep seed (sensor-noise seeds derive from it)
    backend = "native"                      # optional: the default backend
    # hydraulics = "realistic"; sensors = "realistic"   (presets, when the loop has them)
    [grid]                                  # cartesian product of these lists
    "human.omega" = {geomspace = [0.628, 18.85, 25]}   # or a list, or {linspace = [lo, hi, n]}
    "plant.added_payload_mass" = [0.0, 2.72]
    [random]                                # n draws (seeded) of these distributions
    n = 100
    seed = 1
    "plant.bulk_modulus" = {uniform = [5e8, 9e8]}     # or {normal = [mean, std]},
                                                       # {loguniform = [lo, hi]}
    [summary.crossover]                     # optional: where two controllers' metric curves cross
    parameter = "human.omega"
    metric = ["max_x", "max_y"]
    controllers = ["farc-c2-l1", "fsmc-c3-l1"]

With both tables every grid point is combined with every random draw; point index
``i = i_grid * n + i_random``.

Dotted paths (``name[i]`` selects an entry of a list; a scalar given for a list is written to
every entry):

- ``gains.<field>[.<field>]`` overrides a field of :class:`arc.gains.ControllerGains`, e.g.
  ``gains.high.K1``, ``gains.low.K4``, ``gains.observer_bandwidth`` (checked by the gain
  dataclasses);
- ``design.<table>.<key>`` overrides a design input of the rule of Eq. (34) (the tables of
  ``arc/params/gains.toml``), e.g. ``design.rule.bandwidth[0]``;
- any other path is a key of the base scenario's TOML definition (``human.omega``,
  ``plant.bulk_modulus``, ``sensors.force.noise``, ...). Every point's scenario is built and
  validated by the scenario loader itself before any run starts, so a key the loader does not
  know, or a value out of its range, is refused naming the path and the allowed range; a key the
  loader learns later is reached without a change here.

Output folder: ``runs.csv`` and ``runs.parquet`` (one row per point and controller, sorted by
point index then controller in the spec's order), ``spec.toml`` (a copy), ``sweep.json`` (what
identifies the sweep, for ``resume``), ``summary.md``, figures (``*.png``), and ``parts/``
(results written atomically chunk by chunk as they complete: a killed sweep loses at most the
chunks in flight, and ``resume=True`` runs only the missing rows). :func:`load_sweep` returns
the table as a pandas DataFrame.

Columns: ``point``, one per dotted path (named by the path; list values as JSON text),
``controller``, ``status`` (``complete``, ``diverged``, ``error``), ``saturated`` (bool: a valve
command at its limit for more than 5 % of the run, docs/design.md §7, also for a complete run),
``message``, the metrics per axis (see :data:`METRIC_COLUMNS`: interaction force ``l2``,
``max``, ``final`` in N, valve peak ``u_max`` in V, tracking error ``e_l2``/``e_max`` in m),
``saturation_fraction``, ``seed`` and ``wall_time`` (s, the only column that differs between
two executions of the same spec).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import inspect
import itertools
import json
import math
import os
import re
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from exodyn.config import read_toml
from exodyn.errors import ExodynError, ParameterError, SimulationError
from exodyn.toml_writer import dumps
from sim.batch.engine import Engine, TaskFailure
from sim.model.scenario import Scenario, load_scenario, scenario_path
from sim.results.result import check_can_write

__all__ = [
    "METRIC_COLUMNS",
    "STATUSES",
    "SATURATION_FRACTION",
    "SweepSpec",
    "SweepPoint",
    "RunTask",
    "SweepOutcome",
    "load_spec",
    "packaged_specs",
    "spec_path",
    "point_seed",
    "expand_points",
    "parse_path",
    "set_path",
    "scenario_definition",
    "scenario_from_definition",
    "apply_gain_overrides",
    "execute_run",
    "run_chunk",
    "run_sweep",
    "load_sweep",
    "presets_supported",
]

#: Metric columns, per axis x and y: interaction force L2, peak and final value (N), the peak
#: valve voltage the paper pairs with the axis (V), tracking error x_h - x_e L2 and peak (m).
METRIC_COLUMNS: tuple[str, ...] = (
    "l2_x",
    "l2_y",
    "max_x",
    "max_y",
    "final_x",
    "final_y",
    "u_max_x",
    "u_max_y",
    "e_l2_x",
    "e_l2_y",
    "e_max_x",
    "e_max_y",
)
STATUSES: tuple[str, ...] = ("complete", "diverged", "error")
#: A run is flagged ``saturated`` when a valve sits at its limit longer than this fraction of
#: the run (docs/design.md §7).
SATURATION_FRACTION: float = 0.05

_SPEC_KEYS = {
    "scenario",
    "controllers",
    "interface",
    "duration",
    "metrics_from",
    "seed",
    "backend",
    "hydraulics",
    "sensors",
    "description",
    "grid",
    "random",
    "summary",
}
_DISTRIBUTIONS = ("uniform", "normal", "loguniform")
_RANGES = ("linspace", "geomspace")
_PRESET_KEYS = ("hydraulics", "sensors")
#: Target wall time of one task (a chunk of runs), s: well over 0.1 s (docs/design.md §9).
CHUNK_SECONDS = 1.0
_RUN_COST = {"native": 0.1, "python": 15.0}  # rough wall s per simulated s


# --------------------------------------------------------------------------------------------
# Paths
# --------------------------------------------------------------------------------------------

_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def parse_path(path: str) -> list[str | int]:
    """``"human.amplitude[0][1]"`` -> ``["human", "amplitude", 0, 1]``."""
    if not isinstance(path, str) or not path:
        raise ParameterError(f"a parameter path must be a non-empty string, got {path!r}")
    tokens: list[str | int] = []
    pos = 0
    expect_dot = False
    while pos < len(path):
        if path[pos] == ".":
            if not expect_dot:
                raise ParameterError(f"parameter path '{path}': empty name at position {pos}")
            pos += 1
            expect_dot = False
            continue
        m = _TOKEN.match(path, pos)
        if m is None or (m.group(1) is not None and expect_dot):
            raise ParameterError(f"parameter path '{path}': cannot read it at position {pos}")
        tokens.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
        expect_dot = True
    if not expect_dot or not isinstance(tokens[0], str):
        raise ParameterError(f"parameter path '{path}' must start with a name and end with one")
    return tokens


def _broadcast(existing: Any, value: Any) -> Any:
    """A scalar written onto a (nested) list fills every entry; anything else replaces."""
    if isinstance(existing, list) and not isinstance(value, list | dict):
        return [_broadcast(e, value) for e in existing]
    return value


def set_path(data: dict, path: str, value: Any) -> None:
    """Write ``value`` at the dotted ``path`` of a nested mapping (tables created as needed)."""
    tokens = parse_path(path)
    node: Any = data
    for k, tok in enumerate(tokens[:-1]):
        nxt = tokens[k + 1]
        if isinstance(tok, int):
            if not isinstance(node, list) or tok >= len(node):
                raise ParameterError(f"parameter path '{path}': index [{tok}] is out of range")
            node = node[tok]
            continue
        if not isinstance(node, dict):
            raise ParameterError(f"parameter path '{path}': '{tok}' is inside a value, not a table")
        if tok not in node:
            if isinstance(nxt, int):
                raise ParameterError(f"parameter path '{path}': '{tok}' does not exist")
            node[tok] = {}
        node = node[tok]
    last = tokens[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ParameterError(f"parameter path '{path}': index [{last}] is out of range")
        node[last] = _broadcast(node[last], value)
    else:
        if not isinstance(node, dict):
            raise ParameterError(
                f"parameter path '{path}': '{last}' is inside a value, not a table"
            )
        node[last] = _broadcast(node.get(last), value)


def _namespace(path: str) -> str:
    head = parse_path(path)[0]
    return head if head in ("gains", "design") else "scenario"


def _strip(path: str, ns: str) -> str:
    return path[len(ns) + 1 :]


# --------------------------------------------------------------------------------------------
# Scenario from a definition (the scenario loader validates every value)
# --------------------------------------------------------------------------------------------


def _absolute_csv(node: Any, base: Path) -> Any:
    if isinstance(node, dict):
        out = {k: _absolute_csv(v, base) for k, v in node.items()}
        if isinstance(out.get("csv"), str) and not Path(out["csv"]).is_absolute():
            out["csv"] = str((base / out["csv"]).resolve())
        return out
    if isinstance(node, list):
        return [_absolute_csv(v, base) for v in node]
    return node


def scenario_from_definition(
    definition: Mapping[str, Any], label: str = "<sweep point>"
) -> Scenario:
    """Build a scenario from its TOML definition with :func:`sim.model.scenario.load_scenario`'s own
    validation (the definition is written to a temporary file and loaded); errors name
    ``label`` in place of the temporary file."""
    fd, tmp = tempfile.mkstemp(prefix="exodyn-scenario-", suffix=".toml")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(dumps(dict(definition)))
        try:
            sc = load_scenario(tmp)
        except ParameterError as exc:
            raise ParameterError(str(exc).replace(tmp, label)) from None
    finally:
        os.unlink(tmp)
    return dataclasses.replace(sc, source=label)


def scenario_definition(scenario: str, spec_dir: Path | None = None) -> tuple[dict, str]:
    """The raw TOML definition of a scenario (packaged name or file, also looked up in
    ``spec_dir``), with its ``name`` and absolute csv paths, and the file it came from."""
    s = str(scenario)
    try:
        path = scenario_path(s)
    except ParameterError:
        if spec_dir is None or not (spec_dir / s).is_file():
            raise
        path = spec_dir / s
    data = read_toml(path)
    data.setdefault("name", path.stem)
    for key in ("leg", "gains"):  # a URDF or a gains file next to the scenario
        value = data.get(key)
        if isinstance(value, str) and not Path(value).is_absolute():
            if (path.parent / value).is_file():
                data[key] = str((path.parent / value).resolve())
    return _absolute_csv(data, path.parent), str(path)


# --------------------------------------------------------------------------------------------
# Gains
# --------------------------------------------------------------------------------------------


def apply_gain_overrides(gains: Any, overrides: Mapping[str, Any]) -> Any:
    """A copy of an :class:`arc.gains.ControllerGains` with fields replaced; paths relative to
    ``gains.`` (``high.K1``, ``low.K4[1]``, ``observer_bandwidth``), checked by the dataclasses."""
    for path, value in overrides.items():
        tokens = parse_path(path)
        gains = _replace_field(gains, tokens, value, f"gains.{path}")
    return gains


def _replace_field(obj: Any, tokens: list, value: Any, full: str) -> Any:
    name = tokens[0]
    if not dataclasses.is_dataclass(obj) or isinstance(name, int):
        raise ParameterError(f"{full}: '{name}' is not a field of the gains")
    names = [f.name for f in dataclasses.fields(obj) if f.name != "rule"]
    if name not in names:
        raise ParameterError(
            f"{full}: unknown gain '{name}' of {type(obj).__name__}; allowed: {', '.join(names)}"
        )
    current = getattr(obj, name)
    rest = tokens[1:]
    if rest and isinstance(rest[0], str):
        new = _replace_field(current, rest, value, full)
    else:
        new = _with_value(current, rest, value, full)
    try:
        return dataclasses.replace(obj, **{name: new})
    except ParameterError as exc:
        raise ParameterError(f"{full} = {value!r}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{full} = {value!r}: {exc}") from None


def _with_value(current: Any, indices: list, value: Any, full: str) -> Any:
    if dataclasses.is_dataclass(current):
        raise ParameterError(f"{full}: name a field of {type(current).__name__}")
    if not indices:
        if isinstance(current, tuple):
            if isinstance(value, list):
                if len(value) != len(current):
                    raise ParameterError(
                        f"{full}: expected {len(current)} values, got {len(value)}"
                    )
                return tuple(float(v) for v in value)
            return tuple(float(value) for _ in current)
        return float(value)
    i = indices[0]
    if not isinstance(current, tuple) or i >= len(current) or len(indices) > 1:
        raise ParameterError(f"{full}: index [{i}] is out of range")
    items = list(current)
    items[i] = float(value)
    return tuple(items)


# --------------------------------------------------------------------------------------------
# The spec
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (module docstring); ``data`` is the raw TOML content."""

    source: str
    data: dict
    base_definition: dict
    base_source: str
    controllers: tuple[str, ...]
    interface: str
    duration: float | None
    metrics_from: float
    seed: int
    backend: str | None
    presets: dict[str, str]
    grid: dict[str, list]
    random_n: int
    random_seed: int
    random: dict[str, tuple[str, float, float]]
    crossover: dict | None = None

    @property
    def paths(self) -> tuple[str, ...]:
        """Every swept dotted path: the grid's, then the random table's."""
        return tuple(self.grid) + tuple(self.random)

    @property
    def n_points(self) -> int:
        n_grid = math.prod(len(v) for v in self.grid.values()) if self.grid else 1
        return n_grid * (self.random_n if self.random else 1)

    def fingerprint(self) -> str:
        """What identifies the sweep's table (spec and base scenario), sha256 hex."""
        text = json.dumps(
            {"spec": self.data, "scenario": self.base_definition}, sort_keys=True, default=str
        )
        return hashlib.sha256(text.encode()).hexdigest()


def _flatten(tab: Mapping[str, Any], prefix: str, leaf: Callable[[Any], bool]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in tab.items():
        path = f"{prefix}{k}"
        if isinstance(v, Mapping) and not leaf(v):
            out.update(_flatten(v, f"{path}.", leaf))
        else:
            out[path] = v
    return out


def _is_range(v: Any) -> bool:
    return isinstance(v, Mapping) and len(v) == 1 and next(iter(v)) in _RANGES


def _is_distribution(v: Any) -> bool:
    return isinstance(v, Mapping) and len(v) == 1 and next(iter(v)) in _DISTRIBUTIONS


def _grid_values(path: str, v: Any, src: str) -> list:
    where = f"{src}: [grid] '{path}'"
    if isinstance(v, list):
        if not v:
            raise ParameterError(f"{where}: the list of values is empty")
        return list(v)
    if _is_range(v):
        kind, args = next(iter(v.items()))
        if (
            not isinstance(args, list)
            or len(args) != 3
            or isinstance(args[2], bool)
            or not isinstance(args[2], int)
            or args[2] < 1
            or not all(isinstance(a, int | float) and not isinstance(a, bool) for a in args[:2])
        ):
            raise ParameterError(f"{where}: {kind} needs [lo, hi, n] with an integer n >= 1")
        lo, hi, n = float(args[0]), float(args[1]), args[2]
        if kind == "geomspace" and not (lo > 0 and hi > 0):
            raise ParameterError(f"{where}: geomspace needs lo > 0 and hi > 0, got {args!r}")
        fn = np.linspace if kind == "linspace" else np.geomspace
        return [float(x) for x in fn(lo, hi, n)]
    raise ParameterError(
        f"{where}: expected a list of values or {{linspace = [lo, hi, n]}} / "
        f"{{geomspace = [lo, hi, n]}}, got {v!r}"
    )


def _distribution(path: str, v: Any, src: str) -> tuple[str, float, float]:
    where = f"{src}: [random] '{path}'"
    if not _is_distribution(v):
        raise ParameterError(
            f"{where}: expected {{uniform = [lo, hi]}}, {{normal = [mean, std]}} or "
            f"{{loguniform = [lo, hi]}}, got {v!r}"
        )
    kind, args = next(iter(v.items()))
    if not (
        isinstance(args, list)
        and len(args) == 2
        and all(isinstance(a, int | float) and not isinstance(a, bool) for a in args)
        and all(math.isfinite(a) for a in args)
    ):
        raise ParameterError(f"{where}: {kind} needs two finite numbers, got {args!r}")
    a, b = float(args[0]), float(args[1])
    if kind in ("uniform", "loguniform") and not a < b:
        raise ParameterError(f"{where}: {kind} needs lo < hi, got {args!r}")
    if kind == "loguniform" and not a > 0:
        raise ParameterError(f"{where}: loguniform needs lo > 0, got {args!r}")
    if kind == "normal" and not b >= 0:
        raise ParameterError(f"{where}: normal needs std >= 0, got {args!r}")
    return kind, a, b


def _int(v: Any, where: str, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ParameterError(f"{where} = {v!r} must be an integer >= {lo}")
    return v


_SWEEPS_DIR = Path(__file__).parents[1] / "data" / "sweeps"


def packaged_specs() -> tuple[str, ...]:
    """Names of the sweep specs shipped in ``sim/data/sweeps/`` (e.g. ``frequency``)."""
    return tuple(sorted(p.stem for p in _SWEEPS_DIR.glob("*.toml")))


def spec_path(name_or_file: str | Path) -> Path:
    """A spec file, or the packaged spec of that name (``frequency``)."""
    p = Path(name_or_file)
    if p.is_file():
        return p
    if str(name_or_file) in packaged_specs():
        return _SWEEPS_DIR / f"{name_or_file}.toml"
    raise ParameterError(
        f"sweep spec '{name_or_file}' is not a file nor a packaged spec "
        f"({', '.join(packaged_specs())})"
    )


def load_spec(
    spec: str | Path | Mapping[str, Any], base_dir: str | Path | None = None
) -> SweepSpec:
    """Read and check a sweep spec (a TOML file or its content as a mapping).

    Relative scenario files are found next to the spec file (or in ``base_dir``). The points
    themselves are checked by :func:`expand_points`."""
    if isinstance(spec, Mapping):
        data = copy.deepcopy(dict(spec))
        src = "<sweep spec>"
        spec_dir = Path(base_dir) if base_dir is not None else None
    else:
        p = spec_path(spec)
        data = read_toml(p)
        src = str(p)
        spec_dir = Path(base_dir) if base_dir is not None else p.parent
    extra = set(data) - _SPEC_KEYS
    if extra:
        raise ParameterError(
            f"{src}: unknown key(s) {sorted(extra)}; allowed: {sorted(_SPEC_KEYS)}"
        )
    if "scenario" not in data:
        raise ParameterError(f"{src}: missing key 'scenario' (a packaged name or a file)")
    base, base_src = scenario_definition(data["scenario"], spec_dir)
    from arc.controller_set import parse_controller_name
    from exodyn.interface import INTERFACE_PRESETS

    ctrls = data.get("controllers", ["farc-c2-l1"])
    if isinstance(ctrls, str):
        ctrls = [ctrls]
    if not isinstance(ctrls, list) or not ctrls or not all(isinstance(c, str) for c in ctrls):
        raise ParameterError(f"{src}: 'controllers' must be a non-empty list of names")
    if len(set(ctrls)) != len(ctrls):
        raise ParameterError(f"{src}: 'controllers' lists a name twice: {ctrls}")
    for c in ctrls:
        try:
            parse_controller_name(c)
        except ParameterError as exc:
            raise ParameterError(f"{src}: controllers: {exc}") from None
    interface = data.get("interface", "paper")
    if interface not in INTERFACE_PRESETS:
        raise ParameterError(
            f"{src}: interface = {interface!r}; allowed: {', '.join(INTERFACE_PRESETS)}"
        )
    duration = data.get("duration")
    if duration is not None and (
        isinstance(duration, bool)
        or not isinstance(duration, int | float)
        or not (0 < duration <= 1e5)
    ):
        raise ParameterError(
            f"{src}: duration = {duration!r} is out of range; allowed (0, 1e+05] s"
        )
    metrics_from = data.get("metrics_from", 0.0)
    if (
        isinstance(metrics_from, bool)
        or not isinstance(metrics_from, int | float)
        or metrics_from < 0
    ):
        raise ParameterError(f"{src}: metrics_from = {metrics_from!r} must be a number >= 0 (s)")
    seed = _int(data.get("seed", 0), f"{src}: seed")
    backend = data.get("backend")
    if backend is not None:
        from sim.backends import BACKENDS

        if backend not in BACKENDS:
            raise ParameterError(f"{src}: backend = {backend!r}; allowed: {', '.join(BACKENDS)}")
    presets = {}
    for key in _PRESET_KEYS:
        if key in data:
            if not isinstance(data[key], str):
                raise ParameterError(f"{src}: {key} must be a preset name, got {data[key]!r}")
            presets[key] = data[key]
    unsupported = [k for k in presets if k not in presets_supported()]
    if unsupported:
        raise ParameterError(
            f"{src}: the {' and '.join(unsupported)} preset(s) "
            f"{', '.join(repr(presets[k]) for k in unsupported)} are not available: this "
            f"version's sim.simulate() takes no {' / '.join(unsupported)} preset argument"
        )
    grid_tab = data.get("grid", {})
    if not isinstance(grid_tab, Mapping):
        raise ParameterError(f"{src}: [grid] must be a table")
    grid = {
        path: _grid_values(path, v, src)
        for path, v in _flatten(grid_tab, "", lambda v: _is_range(v)).items()
    }
    rnd_tab = dict(data.get("random", {}))
    random_n, random_seed, random = 0, seed, {}
    if rnd_tab:
        if "n" not in rnd_tab:
            raise ParameterError(f"{src}: [random] needs n, the number of draws")
        random_n = _int(rnd_tab.pop("n"), f"{src}: [random].n", lo=1)
        random_seed = _int(rnd_tab.pop("seed", seed), f"{src}: [random].seed")
        random = {
            path: _distribution(path, v, src)
            for path, v in _flatten(rnd_tab, "", _is_distribution).items()
        }
        if not random:
            raise ParameterError(f"{src}: [random] names no parameter to draw")
    both = set(grid) & set(random)
    if both:
        raise ParameterError(f"{src}: path(s) {sorted(both)} are in both [grid] and [random]")
    for path in (*grid, *random):
        parse_path(path)
        if path in ("duration",):
            raise ParameterError(f"{src}: sweep the duration with the spec's 'duration' key")
    crossover = _crossover_spec(data.get("summary", {}), grid, tuple(ctrls), src)
    return SweepSpec(
        source=src,
        data=data,
        base_definition=base,
        base_source=base_src,
        controllers=tuple(ctrls),
        interface=interface,
        duration=None if duration is None else float(duration),
        metrics_from=float(metrics_from),
        seed=seed,
        backend=backend,
        presets=presets,
        grid=grid,
        random_n=random_n,
        random_seed=random_seed,
        random=random,
        crossover=crossover,
    )


def _crossover_spec(summary: Any, grid: Mapping, ctrls: tuple, src: str) -> dict | None:
    if not isinstance(summary, Mapping):
        raise ParameterError(f"{src}: [summary] must be a table")
    extra = set(summary) - {"crossover"}
    if extra:
        raise ParameterError(f"{src}: [summary] unknown key(s) {sorted(extra)}; allowed: crossover")
    cx = summary.get("crossover")
    if cx is None:
        return None
    where = f"{src}: [summary.crossover]"
    if not isinstance(cx, Mapping) or set(cx) - {"parameter", "metric", "controllers"}:
        raise ParameterError(f"{where}: needs parameter, metric and controllers")
    par = cx.get("parameter")
    if par not in grid:
        raise ParameterError(f"{where}: parameter {par!r} must be a [grid] path ({list(grid)})")
    metrics = cx.get("metric", ["max_x", "max_y"])
    metrics = [metrics] if isinstance(metrics, str) else metrics
    bad = [m for m in metrics if m not in METRIC_COLUMNS]
    if bad:
        raise ParameterError(
            f"{where}: unknown metric(s) {bad}; allowed: {', '.join(METRIC_COLUMNS)}"
        )
    pair = cx.get("controllers", list(ctrls[:2]))
    if not isinstance(pair, list) or len(pair) != 2 or not all(c in ctrls for c in pair):
        raise ParameterError(f"{where}: controllers must be two of the spec's {list(ctrls)}")
    return {"parameter": par, "metric": list(metrics), "controllers": list(pair)}


def presets_supported() -> tuple[str, ...]:
    """Which of the ``hydraulics`` / ``sensors`` presets :func:`sim.simulate` takes (by name,
    in its signature)."""
    from sim.api import simulate

    params = inspect.signature(simulate).parameters
    return tuple(k for k in _PRESET_KEYS if k in params)


# --------------------------------------------------------------------------------------------
# Points
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepPoint:
    """One point: its index, the swept values (by path), its scenario definition, overrides."""

    index: int
    values: dict[str, Any]
    definition: dict
    gains: dict[str, Any]
    design: dict[str, Any]
    seed: int


def _draw(rng: np.random.Generator, dist: tuple[str, float, float], n: int) -> np.ndarray:
    kind, a, b = dist
    if kind == "uniform":
        return rng.uniform(a, b, n)
    if kind == "normal":
        return rng.normal(a, b, n)
    return np.exp(rng.uniform(math.log(a), math.log(b), n))


def point_seed(sweep_seed: int, index: int) -> int:
    """The seed of point ``index`` (sensor noise): from the sweep seed and the index alone."""
    return int(np.random.SeedSequence([sweep_seed, index]).generate_state(1)[0])


def _value_text(v: Any) -> Any:
    if isinstance(v, list | dict):
        return json.dumps(v)
    return v


def expand_points(spec: SweepSpec, validate: bool = True) -> list[SweepPoint]:
    """Every point of the sweep, each scenario built and checked by the scenario loader, the
    gain overrides by the gain dataclasses, before any run starts."""
    grid_paths = list(spec.grid)
    combos = list(itertools.product(*spec.grid.values())) if spec.grid else [()]
    draws: list[dict[str, float]] = [{}]
    if spec.random:
        rng = np.random.default_rng(np.random.SeedSequence([spec.random_seed]))
        cols = {p: _draw(rng, d, spec.random_n) for p, d in spec.random.items()}
        draws = [{p: float(cols[p][r]) for p in spec.random} for r in range(spec.random_n)]
    points = []
    for g, combo in enumerate(combos):
        for r, draw in enumerate(draws):
            index = g * len(draws) + r
            values = {**dict(zip(grid_paths, combo, strict=True)), **draw}
            definition = copy.deepcopy(spec.base_definition)
            gains: dict[str, Any] = {}
            design: dict[str, Any] = {}
            for path, value in values.items():
                ns = _namespace(path)
                if ns == "gains":
                    gains[_strip(path, ns)] = value
                elif ns == "design":
                    design[_strip(path, ns)] = value
                else:
                    try:
                        set_path(definition, path, copy.deepcopy(value))
                    except ParameterError as exc:
                        raise ParameterError(f"{spec.source}: {exc}") from None
            if spec.duration is not None:
                definition["duration"] = spec.duration
            seed = point_seed(spec.seed, index)
            if "noise.seed" not in values:
                definition.setdefault("noise", {})
                if isinstance(definition["noise"], dict):
                    definition["noise"]["seed"] = seed
            points.append(SweepPoint(index, values, definition, gains, design, seed))
    if validate:
        _validate(spec, points)
    return points


def _point_label(spec: SweepSpec, point: SweepPoint) -> str:
    vals = ", ".join(f"{p} = {point.values[p]!r}" for p in spec.paths)
    return f"{spec.source}: point {point.index} ({vals})" if vals else f"{spec.source}: base"


def _validate(spec: SweepSpec, points: Sequence[SweepPoint]) -> None:
    seen: dict[str, bool] = {}
    for point in points:
        key = json.dumps(point.definition, sort_keys=True)
        if key in seen:
            continue
        seen[key] = True
        label = _point_label(spec, point)
        sc = scenario_from_definition(point.definition, label)
        if spec.metrics_from >= sc.duration - sc.dt:
            raise ParameterError(
                f"{spec.source}: metrics_from = {spec.metrics_from:g} s leaves no samples in a "
                f"run of {sc.duration:g} s; allowed [0, {sc.duration - sc.dt:g}) s"
            )
    designs = {
        json.dumps([p.design, p.definition.get("gains")], sort_keys=True): p
        for p in points
        if p.design
    }
    for point in designs.values():  # the scenario's gains (a name or an absolute path, above)
        _design_for(point.design, _point_label(spec, point), point.definition.get("gains"))
    overrides = {json.dumps(p.gains, sort_keys=True): p for p in points if p.gains}
    if overrides:
        from arc.gains import PAPER_WORKSPACE

        base = _rule_gains(None, spec.interface, PAPER_WORKSPACE, None)
        for point in overrides.values():
            try:
                apply_gain_overrides(base, point.gains)
            except ParameterError as exc:
                raise ParameterError(f"{_point_label(spec, point)}: {exc}") from None


def _design_for(overrides: Mapping[str, Any], label: str, base_file: str | None = None) -> dict:
    """The design inputs of the gains file ``base_file`` (the scenario's; None: the packaged)
    with the ``design.`` overrides of a point, checked."""
    from arc.gains_file import check_design_inputs, design_inputs

    design = design_inputs(base_file)
    for path, value in overrides.items():
        tokens = parse_path(path)
        if tokens[0] not in design:
            raise ParameterError(
                f"{label}: design.{path}: unknown table '{tokens[0]}'; allowed: {', '.join(design)}"
            )
        table = design[tokens[0]]
        if len(tokens) < 2 or tokens[1] not in table:
            raise ParameterError(
                f"{label}: design.{path}: unknown key; allowed in [{tokens[0]}]: {', '.join(table)}"
            )
        set_path(design, path, copy.deepcopy(value))
    try:
        check_design_inputs(design, f"{label}: design")
    except ParameterError as exc:
        raise ParameterError(str(exc)) from None
    return design


# --------------------------------------------------------------------------------------------
# One run (in a worker: rebuilt from plain data)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run, as plain picklable data."""

    point: int
    controller: str
    definition: dict
    interface: str = "paper"
    backend: str | None = None
    gains: dict = field(default_factory=dict)
    design: dict = field(default_factory=dict)
    design_inputs: dict | None = None
    presets: dict = field(default_factory=dict)
    metrics_from: float = 0.0
    values: dict = field(default_factory=dict)
    seed: int = 0
    save_dir: str | None = None
    label: str = "<sweep point>"


def _nan_metrics() -> dict[str, float]:
    return {k: math.nan for k in METRIC_COLUMNS}


def _window(signals: Mapping[str, np.ndarray], start: float) -> dict[str, np.ndarray]:
    t = signals["t"]
    keep = t >= start - 1e-9
    return {k: v[keep] for k, v in signals.items() if hasattr(v, "shape") and len(v) == len(t)}


def run_metrics(result: Any, metrics_from: float = 0.0) -> tuple[dict[str, float], float]:
    """The metric columns of one result (over t >= ``metrics_from``) and the largest fraction of
    the whole run that a valve spent saturated."""
    from sim.results.metrics import compute_metrics

    limit = result.meta.get("valve_limit")
    full = compute_metrics(result.signals, valve_limit=limit)
    sat = [s for s in full.saturation_time if s is not None]
    fraction = max(sat) / full.duration if sat and full.duration > 0 else 0.0
    m = (
        full
        if metrics_from <= 0
        else compute_metrics(_window(result.signals, metrics_from), valve_limit=limit)
    )
    row = {
        "l2_x": m.x.l2,
        "l2_y": m.y.l2,
        "max_x": m.x.max,
        "max_y": m.y.max,
        "final_x": m.x.final,
        "final_y": m.y.final,
        "u_max_x": m.x.u_max,
        "u_max_y": m.y.u_max,
        "e_l2_x": m.tracking_x.l2,
        "e_l2_y": m.tracking_y.l2,
        "e_max_x": m.tracking_x.max,
        "e_max_y": m.tracking_y.max,
    }
    return row, float(fraction)


@functools.lru_cache(maxsize=64)
def _rule_gains(
    leg: str | None,
    interface: str,
    workspace: Any,
    design_json: str | None,
    design_file: str | None = None,
) -> Any:
    """The rule's gains (Eq. 34) for a nominal leg (URDF path, None for the default leg), an
    interface preset and a workspace, from the gains file ``design_file`` (the scenario's;
    None: the packaged) or the design inputs ``design_json``:
    computed once per worker process and key (sup lambda_max(M_ea) over the workspace is the
    costly part), exactly as :func:`sim.loop.build_setup` computes them for every run."""
    from arc.gains import default_gains
    from arc.gains_file import gains_from_design
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg

    nominal = load_leg(leg)
    itf = load_interface_params(interface)
    if design_json is None:
        return default_gains(nominal, itf, workspace, design_path=design_file)
    return gains_from_design(json.loads(design_json), nominal, itf, workspace)


def _task_gains(task: RunTask, scenario: Scenario) -> Any:
    from arc.gains import gain_workspace

    design_json = None
    if task.design or task.design_inputs is not None:
        design = (
            copy.deepcopy(task.design_inputs)
            if task.design_inputs is not None
            else _design_for(task.design, task.label, scenario.gains)
        )
        if task.design and task.design_inputs is not None:
            for path, value in task.design.items():
                set_path(design, path, value)
        design_json = json.dumps(design, sort_keys=True)
    base = _rule_gains(
        scenario.leg, task.interface, gain_workspace(scenario), design_json, scenario.gains
    )
    return apply_gain_overrides(base, task.gains)


def execute_run(task: RunTask) -> dict[str, Any]:
    """Run one task and return its table row; a run that diverges or raises is a row with its
    status and message, never an exception."""
    from sim.api import simulate

    wall0 = time.perf_counter()
    row: dict[str, Any] = {"point": task.point}
    row.update({p: _value_text(v) for p, v in task.values.items()})
    row.update(
        controller=task.controller, status="complete", saturated=False, message="", **_nan_metrics()
    )
    row["saturation_fraction"] = math.nan
    result = None
    try:
        sc = scenario_from_definition(task.definition, task.label)
        gains = _task_gains(task, sc)
        kwargs: dict[str, Any] = dict(task.presets)
        kwargs["gains"] = gains
        result = simulate(sc, task.controller, task.interface, backend=task.backend, **kwargs)
        if result.status == "interrupted":
            # Ctrl-C inside the loop (which returns a partial result): stop the sweep, keep
            # this run missing so that resume runs it again
            raise KeyboardInterrupt
        metrics, fraction = run_metrics(result, task.metrics_from)
        row.update(metrics)
        row["saturation_fraction"] = fraction
        row["saturated"] = bool(fraction > SATURATION_FRACTION)
        if result.status != "complete":
            row["status"] = "error"
            row["message"] = f"run {result.status}: {result.meta.get('message', '')}"
    except SimulationError as exc:
        row["status"] = "diverged"
        row["message"] = str(exc)
        result = getattr(exc, "result", None)
        if result is not None:
            try:
                _, fraction = run_metrics(result, 0.0)
                row["saturation_fraction"] = fraction
                row["saturated"] = bool(fraction > SATURATION_FRACTION)
            except ExodynError:
                pass
    except Exception as exc:  # noqa: BLE001 - every failure is a row, never the end of a sweep
        row["status"] = "error"
        row["message"] = f"{type(exc).__name__}: {exc}"
    if task.save_dir is not None and result is not None:
        try:
            result.save(Path(task.save_dir) / f"{task.point:06d}-{task.controller}", force=True)
        except Exception as exc:  # noqa: BLE001
            row["message"] = (row["message"] + f"; saving the run failed: {exc}").lstrip("; ")
    row["seed"] = task.seed
    row["wall_time"] = time.perf_counter() - wall0
    return row


def run_chunk(tasks: Sequence[RunTask]) -> list[dict[str, Any]]:
    """The rows of a chunk of runs (one Dask task), in the chunk's order."""
    return [execute_run(t) for t in tasks]


# --------------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did: the table, the folder, counts, wall time (s)."""

    table: Any
    folder: Path
    ran: int
    skipped: int
    failed: int
    wall_time: float
    engine: str


def _check_folder(folder: Path, spec: SweepSpec, resume: bool) -> None:
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"{folder} exists and is not a folder")
    check_can_write(folder, "sweep folder", inside=True)  # OutputFolderError: not writable
    if not folder.exists():
        return
    if not any(folder.iterdir()):
        return
    info = folder / "sweep.json"
    if not resume:
        raise ParameterError(
            f"{folder} is not empty; pass resume (--resume) to continue the sweep saved there, "
            f"or choose an empty or new folder"
        )
    if not info.is_file():
        raise ParameterError(
            f"{folder} is not empty and holds no sweep (no sweep.json): not resumed"
        )
    try:
        saved = json.loads(info.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ParameterError(f"{info}: cannot read it ({exc})") from None
    if saved.get("fingerprint") != spec.fingerprint():
        raise ParameterError(
            f"{folder} holds a sweep of another spec (or another base scenario): not resumed; "
            f"use a new folder"
        )


def _read_parts(folder: Path) -> Any:
    import pandas as pd

    parts = sorted((folder / "parts").glob("part-*.parquet")) if (folder / "parts").is_dir() else []
    if not parts:
        return None
    return pd.concat([pd.read_parquet(p) for p in parts], ignore_index=True)


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _frame(rows: Sequence[Mapping[str, Any]], spec: SweepSpec) -> Any:
    import pandas as pd

    cols = [
        "point",
        *spec.paths,
        "controller",
        "status",
        "saturated",
        "message",
        *METRIC_COLUMNS,
        "saturation_fraction",
        "seed",
        "wall_time",
    ]
    df = pd.DataFrame(list(rows))
    for c in cols:
        if c not in df.columns:
            df[c] = math.nan
    df = df[cols]
    df["point"] = df["point"].astype("int64")
    df["seed"] = df["seed"].astype("int64")
    df["saturated"] = df["saturated"].astype(bool)
    for c in ("controller", "status", "message"):
        df[c] = df[c].astype(str)
    for c in (*METRIC_COLUMNS, "saturation_fraction", "wall_time"):
        df[c] = df[c].astype(float)
    return df


def _sorted(df: Any, spec: SweepSpec) -> Any:
    order = {c: i for i, c in enumerate(spec.controllers)}
    key = df["controller"].map(order)
    df = df.assign(_c=key).sort_values(["point", "_c"], kind="stable").drop(columns="_c")
    return df.drop_duplicates(["point", "controller"], keep="last").reset_index(drop=True)


def _chunks(
    tasks: list[RunTask], duration: float, backend: str, workers: int
) -> list[list[RunTask]]:
    per_run = 0.05 + duration * _RUN_COST.get(backend, 1.0)
    size_min = max(1, math.ceil(CHUNK_SECONDS / per_run))
    size_balance = max(1, math.ceil(len(tasks) / (2 * max(1, workers))))
    size = max(1, min(size_min, size_balance) if workers > 1 else size_min)
    size = max(size, math.ceil(0.2 / per_run))  # never a task much under 0.1 s
    return [tasks[i : i + size] for i in range(0, len(tasks), size)]


def run_sweep(
    spec: SweepSpec | str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    quiet: bool = False,
    save_runs: bool = False,
    limit: int | None = None,
    figures: bool = True,
    file: Any = None,
) -> SweepOutcome:
    """Run a sweep into the folder ``out`` and return its table (module docstring).

    Args:
        spec: A :class:`SweepSpec` or a spec file.
        out: Output folder (created; a non-empty one only with ``resume`` and the same spec).
        workers: Worker processes (None: the machine's cores; 1: in process, in order).
        scheduler: Address of an existing Dask scheduler (then ``workers`` is ignored).
        resume: Skip the runs already saved in ``out``.
        quiet: No progress bar.
        save_runs: Also save every run's signals under ``out/runs/``.
        limit: Run at most this many of the missing runs (the rest stay missing; ``resume``
            continues). For tests and for trying a spec.
        figures: Draw the figures.
        file: Stream of the progress bar (stderr when None).
    """
    from tqdm import tqdm

    from sim.backends import default_backend

    t0 = time.perf_counter()
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    folder = Path(out)
    _check_folder(folder, spec, resume)
    points = expand_points(spec)
    backend = spec.backend or default_backend()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "parts").mkdir(exist_ok=True)
    _write_spec_files(folder, spec, backend)
    done = _read_parts(folder)
    have = set() if done is None else set(zip(done["point"], done["controller"], strict=True))
    design_inputs = None
    save_dir = str(folder / "runs") if save_runs else None
    tasks = []
    for p in points:
        label = _point_label(spec, p)
        for c in spec.controllers:
            if (p.index, c) in have:
                continue
            tasks.append(
                RunTask(
                    point=p.index,
                    controller=c,
                    definition=p.definition,
                    interface=spec.interface,
                    backend=backend,
                    gains=p.gains,
                    design=p.design,
                    design_inputs=design_inputs,
                    presets=dict(spec.presets),
                    metrics_from=spec.metrics_from,
                    values=p.values,
                    seed=p.seed,
                    save_dir=save_dir,
                    label=label,
                )
            )
    skipped = len(have)
    if limit is not None:
        tasks = tasks[: max(0, int(limit))]
    duration = spec.duration or float(spec.base_definition.get("duration", 10.0))
    engine = Engine(workers, scheduler)
    chunks: list[list[RunTask]] = []
    failed = 0
    ran = 0
    if tasks:
        bar = tqdm(
            total=len(tasks),
            desc="sweep",
            unit="run",
            disable=quiet,
            file=file,
            dynamic_ncols=True,
        )
        try:
            with engine:
                chunks = _chunks(tasks, duration, backend, engine.worker_count())
                for i, rows in engine.map(run_chunk, chunks):
                    if isinstance(rows, TaskFailure):
                        rows = [_lost_row(t, rows.message) for t in chunks[i]]
                    df = _frame(rows, spec)
                    _atomic(
                        folder / "parts" / f"part-{uuid.uuid4().hex}.parquet",
                        lambda p, df=df: df.to_parquet(p, index=False),
                    )
                    ran += len(rows)
                    failed += int((df["status"] != "complete").sum())
                    bar.set_postfix(complete=ran - failed, failed=failed, refresh=False)
                    bar.update(len(rows))
        finally:
            bar.close()
    table = _read_parts(folder)
    table = (
        _frame([], spec) if table is None else _sorted(_frame(table.to_dict("records"), spec), spec)
    )
    _atomic(folder / "runs.parquet", lambda p: table.to_parquet(p, index=False))
    _atomic(folder / "runs.csv", lambda p: table.to_csv(p, index=False))
    complete_table = len(table) == spec.n_points * len(spec.controllers)
    from sim.batch import sweep_plots

    summary = sweep_plots.summary_markdown(table, spec, complete=complete_table)
    _atomic(folder / "summary.md", lambda p: p.write_text(summary))
    if figures and len(table):
        sweep_plots.draw_figures(table, spec, folder)
    return SweepOutcome(
        table=table,
        folder=folder,
        ran=ran,
        skipped=skipped,
        failed=failed,
        wall_time=time.perf_counter() - t0,
        engine=engine.description,
    )


def _lost_row(task: RunTask, message: str) -> dict[str, Any]:
    return {
        "point": task.point,
        **{p: _value_text(v) for p, v in task.values.items()},
        "controller": task.controller,
        "status": "error",
        "saturated": False,
        "message": f"the task was lost: {message}",
        **_nan_metrics(),
        "saturation_fraction": math.nan,
        "seed": task.seed,
        "wall_time": math.nan,
    }


def _write_spec_files(folder: Path, spec: SweepSpec, backend: str) -> None:
    spec_copy = folder / "spec.toml"
    if not spec_copy.exists():
        if Path(spec.source).is_file():
            shutil.copyfile(spec.source, spec_copy)
        else:
            spec_copy.write_text(dumps(spec.data))
    info = folder / "sweep.json"
    if not info.exists():
        import exodyn

        payload = {
            "fingerprint": spec.fingerprint(),
            "spec": spec.data,
            "spec_source": spec.source,
            "scenario_source": spec.base_source,
            "backend": backend,
            "points": spec.n_points,
            "controllers": list(spec.controllers),
            "exodyn_version": exodyn.__version__,
        }
        _atomic(info, lambda p: p.write_text(json.dumps(payload, indent=1, default=str)))


def load_sweep(folder: str | Path) -> Any:
    """The table of a sweep folder as a pandas DataFrame (``runs.parquet``; for a sweep still
    running or killed, the rows saved so far)."""
    import pandas as pd

    f = Path(folder)
    parts = _read_parts(f)
    path = f / "runs.parquet"
    if path.is_file():
        table = pd.read_parquet(path)
        if parts is None or len(parts) <= len(table):
            return table
    if parts is None:
        raise ParameterError(f"{f} holds no sweep results (no runs.parquet, no parts/)")
    info = json.loads((f / "sweep.json").read_text()) if (f / "sweep.json").is_file() else {}
    order = {c: i for i, c in enumerate(info.get("controllers", []))}
    key = parts["controller"].map(lambda c: order.get(c, len(order)))
    parts = parts.assign(_c=key).sort_values(["point", "_c"], kind="stable").drop(columns="_c")
    return parts.drop_duplicates(["point", "controller"], keep="last").reset_index(drop=True)
