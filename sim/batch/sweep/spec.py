"""The sweep spec: its keys (each checked by :mod:`exodyn.config`), :class:`SweepSpec` and
:func:`load_spec` (the format: :mod:`sim.batch.sweep`, docs/sweeps.md).

Every check that needs no run happens here, before a point is built: the keys and their
ranges, the controllers, the interface, the backend (in the live registry,
:func:`sim.backends.backend_names`), the ``hydraulics`` and ``sensors`` presets (loaded), the
grid's and the draws' forms, and the size of the whole sweep (:func:`check_size`: the number of
runs, the core time and the memory estimated from the lengths alone, so that an absurd sweep is
refused with the estimate in the message before anything is expanded).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from exodyn.config import check_value, from_mapping, param, read_toml
from exodyn.errors import ExodynError, ParameterError
from sim.batch.overrides import parse_path
from sim.batch.tasks import METRIC_COLUMNS, check_batch_size
from sim.model.scenario import MAX_DURATION, scenario_path

__all__ = [
    "SweepFile",
    "RandomTable",
    "SweepSpec",
    "check_size",
    "load_spec",
    "packaged_specs",
    "scenario_definition",
    "spec_path",
]

_DISTRIBUTIONS = ("uniform", "normal", "loguniform")
_RANGES = ("linspace", "geomspace")
PRESET_KEYS = ("hydraulics", "sensors")
_SWEEPS_DIR = Path(__file__).parents[2] / "data" / "sweeps"


@dataclass(frozen=True, kw_only=True)
class SweepFile:
    """The top level of a sweep spec (docs/sweeps.md): what each key holds."""

    scenario: str = param(kind="text", empty=False, doc="a packaged scenario or a file")
    controllers: tuple[str, ...] = param(("farc-c2-l1",), kind="text", many=True)
    interface: str = param("paper", kind="text", empty=False)
    duration: float | None = param(None, lo=0.0, hi=MAX_DURATION, lo_open=True, unit="s")
    metrics_from: float = param(0.0, lo=0.0, hi=MAX_DURATION, unit="s")
    seed: int = param(0, lo=0, kind="integer")
    backend: str | None = param(None, kind="text", empty=False)
    hydraulics: str | None = param(None, kind="text", empty=False, doc="a hydraulics preset")
    sensors: str | None = param(None, kind="text", empty=False, doc="a sensor preset")
    description: str = param("", kind="text")
    grid: dict | None = param(None, kind="table")
    random: dict | None = param(None, kind="table")
    summary: dict | None = param(None, kind="table")


@dataclass(frozen=True, kw_only=True)
class RandomTable:
    """``[random]``'s own keys (the rest are the drawn parameters)."""

    n: int = param(lo=1, kind="integer", unit="draws")  # the sweep's size: check_size
    seed: int = param(0, lo=0, kind="integer")


@dataclass(frozen=True, kw_only=True)
class _Range:
    """``{linspace = [lo, hi, n]}`` / ``{geomspace = [lo, hi, n]}`` of a grid path."""

    lo: float = param()
    hi: float = param()
    n: int = param(lo=1, kind="integer", unit="values")  # the sweep's size: check_size


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (module docstring); ``data`` is the raw TOML content.

    ``grid`` maps each path to its values; ``random`` each drawn path to its distribution
    ``(kind, a, b)``; ``base_dir`` is the folder of the base scenario's relative files."""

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
    base_dir: str | None = None
    family: str = "stance"

    @property
    def metric_columns(self) -> tuple[str, ...]:
        """The metric columns of the sweep's table: :data:`sim.batch.tasks.METRIC_COLUMNS`
        for the stance leg, :data:`sim.report.walking.WALKING_COLUMNS` and ``reached`` (s)
        for a walking scenario."""
        if self.family == "walking":
            from sim.batch.sweep.walking import REACHED
            from sim.report.walking import WALKING_COLUMNS

            return (*WALKING_COLUMNS, REACHED)
        return METRIC_COLUMNS

    def point_presets(self, point_presets: Mapping[str, str]) -> dict[str, str]:
        """The presets of one point: the spec's, with the point's swept ones on top."""
        return {**self.presets, **point_presets}

    @property
    def paths(self) -> tuple[str, ...]:
        """Every swept dotted path: the grid's, then the random table's."""
        return tuple(self.grid) + tuple(self.random)

    @property
    def n_points(self) -> int:
        n_grid = math.prod(len(v) for v in self.grid.values()) if self.grid else 1
        return n_grid * (self.random_n if self.random else 1)

    @property
    def run_duration(self) -> float:
        """Simulated time of each run, s (the spec's, else the base scenario's)."""
        return self.duration or float(self.base_definition.get("duration", 10.0))

    def fingerprint(self) -> str:
        """What identifies the sweep's table (spec and base scenario), sha256 hex."""
        text = json.dumps(
            {"spec": self.data, "scenario": self.base_definition}, sort_keys=True, default=str
        )
        return hashlib.sha256(text.encode()).hexdigest()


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


def scenario_definition(scenario: str, spec_dir: Path | None = None) -> tuple[dict, str, str]:
    """The raw TOML definition of a scenario (a packaged name, else a file, relative to
    ``spec_dir`` when it is not one as given), with its ``name``, the file it came from and the
    folder its relative files are resolved from (the scenario file's, by
    :func:`sim.model.scenario.resolve_file_key` when the worker loads it)."""
    s = str(scenario)
    try:
        path = scenario_path(s)
    except ParameterError as exc:
        if spec_dir is None or Path(s).is_absolute() or not (spec_dir / s).is_file():
            also = f" (nor a file in {spec_dir})" if spec_dir is not None else ""
            raise ParameterError(f"key 'scenario': {exc}{also}") from None
        path = spec_dir / s
    data = read_toml(path)
    data.setdefault("name", path.stem)
    return data, str(path), str(path.parent.resolve())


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


def _grid_range(path: str, v: Any, src: str) -> tuple[str, float, float, int] | list:
    """A grid entry as a list of values, or a range ``(kind, lo, hi, n)`` still to expand."""
    where = f"{src}: [grid] '{path}'"
    if isinstance(v, list):
        if not v:
            raise ParameterError(f"{where}: the list of values is empty")
        return list(v)
    if _is_range(v):
        kind, args = next(iter(v.items()))
        if not isinstance(args, list) or len(args) != 3:
            raise ParameterError(f"{where}: {kind} needs [lo, hi, n], got {args!r}")
        r = from_mapping(_Range, dict(zip(("lo", "hi", "n"), args, strict=True)), where, kind)
        if kind == "geomspace" and not (r.lo > 0 and r.hi > 0):
            raise ParameterError(f"{where}: geomspace needs lo > 0 and hi > 0, got {args!r}")
        return (kind, r.lo, r.hi, r.n)
    raise ParameterError(
        f"{where}: expected a list of values or {{linspace = [lo, hi, n]}} / "
        f"{{geomspace = [lo, hi, n]}}, got {v!r}"
    )


def _expand_range(entry: tuple[str, float, float, int] | list) -> list:
    import numpy as np

    if isinstance(entry, list):
        return entry
    kind, lo, hi, n = entry
    fn = np.linspace if kind == "linspace" else np.geomspace
    return [float(x) for x in fn(lo, hi, n)]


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


def _check_names(
    top: SweepFile, src: str, family: str = "stance", data: Mapping | None = None
) -> None:
    from arc.controller_set import parse_controller_name
    from exodyn.interface import INTERFACE_PRESETS
    from sim.backends import backend_names

    if family == "walking":
        _check_walking_names(top, src, data or {})
        ctrls = []
    else:
        ctrls = list(top.controllers)
    if not ctrls and family != "walking":
        raise ParameterError(f"{src}: key 'controllers': expected a non-empty list of names")
    if len(set(ctrls)) != len(ctrls):
        raise ParameterError(f"{src}: key 'controllers' lists a name twice: {ctrls}")
    for c in ctrls:
        try:
            parse_controller_name(c)
        except ParameterError as exc:
            raise ParameterError(f"{src}: key 'controllers': {exc}") from None
    if top.interface not in INTERFACE_PRESETS:
        raise ParameterError(
            f"{src}: key 'interface' = {top.interface!r}; allowed: {', '.join(INTERFACE_PRESETS)}"
        )
    names = backend_names()  # the live registry: a backend registered later is allowed
    if top.backend is not None and top.backend not in names:
        raise ParameterError(f"{src}: key 'backend' = {top.backend!r}; allowed: {', '.join(names)}")


def _check_walking_names(top: SweepFile, src: str, data: Mapping) -> None:
    """A walking sweep's controllers (the walking family's, :mod:`sim.batch.sweep.walking`)
    and no ``interface`` key (the straps are the scenario's ``[walking]`` presets)."""
    from sim.batch.sweep.walking import check_walking_controllers

    check_walking_controllers(_controllers(top, "walking", data), f"{src}: key 'controllers'")
    if "interface" in data:
        raise ParameterError(
            f"{src}: key 'interface' = {top.interface!r} is the stance leg's; a walking scenario "
            f"sets its straps in [walking] interface and foot_interface (sweep them as "
            f"'walking.interface')"
        )


def _controllers(top: SweepFile, family: str, data: Mapping) -> tuple[str, ...]:
    """The spec's controllers; for a walking scenario that names none, the walking sets
    (:data:`sim.report.walking.WALKING_CONTROLLERS`)."""
    if family == "walking" and "controllers" not in data:
        from sim.report.walking import WALKING_CONTROLLERS

        return WALKING_CONTROLLERS
    return tuple(top.controllers)


def _preset_loader(key: str) -> Callable[[Any], Any]:
    from exodyn.hydraulics import load_hydraulic_params
    from sim.model.sensors import load_sensors

    return load_hydraulic_params if key == "hydraulics" else load_sensors


def _check_swept_presets(raw_grid: Mapping, random: Mapping, top: SweepFile, src: str) -> None:
    """A ``[grid]`` list of ``hydraulics`` or ``sensors`` presets (or files), each loaded now;
    not with the spec's own key of that name, never drawn at random."""
    for key in PRESET_KEYS:
        if key in random:
            raise ParameterError(f"{src}: [random] '{key}': a preset is swept in [grid], not drawn")
        if key not in raw_grid:
            continue
        if getattr(top, key) is not None:
            raise ParameterError(
                f"{src}: '{key}' is both the spec's key and a [grid] path; give one"
            )
        values = raw_grid[key]
        if not isinstance(values, list):
            raise ParameterError(f"{src}: [grid] '{key}': expected a list of preset names")
        for value in values:
            if not isinstance(value, str) or not value:
                raise ParameterError(
                    f"{src}: [grid] '{key}' = {value!r}: expected a preset name or a file"
                )
            try:
                _preset_loader(key)(value)
            except ExodynError as exc:
                raise ParameterError(f"{src}: [grid] '{key}' = {value!r}: {exc}") from None


def _check_family_paths(paths: list[str], raw_grid: Mapping, family: str, src: str) -> None:
    """The paths a family reads: ``walking_speed`` for a walking scenario only (and not with
    ``gait.step_length``, which it sets), each grid value in its range; no stance-leg gains
    (``gains.``, ``design.``) for a walking scenario."""
    from sim.batch.sweep.walking import WALKING_SPEED, check_walking_speed

    for path in paths:
        head = parse_path(path)[0]
        if family == "walking" and head in ("gains", "design"):
            raise ParameterError(
                f"{src}: path '{path}': the stance leg's gains; a walking scenario's gains are "
                f"its [walking.gains] keys (sweep 'walking.gains.<key>')"
            )
        if path == WALKING_SPEED and family != "walking":
            raise ParameterError(
                f"{src}: path '{WALKING_SPEED}' needs a walking scenario (family = \"walking\"); "
                f"the base scenario is of the {family} family"
            )
    if WALKING_SPEED in paths and "gait.step_length" in paths:
        raise ParameterError(
            f"{src}: '{WALKING_SPEED}' sets gait.step_length = v T / 2; sweep one of the two"
        )
    if WALKING_SPEED in raw_grid:
        for value in _expand_range(raw_grid[WALKING_SPEED]):
            check_walking_speed(value, f"{src}: [grid] '{WALKING_SPEED}'")


def _check_presets(top: SweepFile, src: str) -> dict[str, str]:
    """The ``hydraulics`` / ``sensors`` presets, each loaded here (an unknown name or a bad
    file is refused before any run)."""
    from exodyn.hydraulics import load_hydraulic_params
    from sim.model.sensors import load_sensors

    presets = {}
    for key, load in (("hydraulics", load_hydraulic_params), ("sensors", load_sensors)):
        value = getattr(top, key)
        if value is None:
            continue
        try:
            load(value)
        except ExodynError as exc:
            raise ParameterError(f"{src}: key '{key}' = {value!r}: {exc}") from None
        presets[key] = value
    return presets


def _point_bytes(base: Mapping[str, Any]) -> float:
    """Rough memory of one point held in the main process (its definition, a deep copy of the
    base scenario's, and its rows), bytes: measured as 8 x the JSON text of the definition
    (Python objects) plus 2 kB."""
    return 8.0 * len(json.dumps(base, default=str)) + 2048.0


def check_size(
    n_points: int, n_controllers: int, duration: float, backend: str | None, base: Mapping, src: str
) -> None:
    """Refuse a sweep too large to run (:func:`sim.batch.tasks.check_batch_size`) from its
    counts alone, before a point is built."""
    from sim.backends import default_backend

    check_batch_size(
        n_points * n_controllers,
        duration,
        backend or default_backend(),
        f"{src}: {n_points:.4g} point(s) x {n_controllers} controller set(s)",
        memory=n_points * _point_bytes(base),
    )


def load_spec(
    spec: str | Path | Mapping[str, Any], base_dir: str | Path | None = None
) -> SweepSpec:
    """Read and check a sweep spec (a TOML file or its content as a mapping; module docstring).

    Relative scenario files are found next to the spec file (or in ``base_dir``). The points
    themselves are checked by :func:`sim.batch.sweep.expand_points`."""
    if isinstance(spec, Mapping):
        data = copy.deepcopy(dict(spec))
        src = "<sweep spec>"
        spec_dir = Path(base_dir) if base_dir is not None else None
    else:
        p = spec_path(spec)
        data = read_toml(p)
        src = str(p)
        spec_dir = Path(base_dir) if base_dir is not None else p.parent
    if isinstance(data.get("controllers"), str):
        data["controllers"] = [data["controllers"]]
    top = from_mapping(SweepFile, data, src)
    try:
        base, base_src, base_folder = scenario_definition(top.scenario, spec_dir)
    except ParameterError as exc:
        raise ParameterError(f"{src}: {exc}") from None
    family = str(base.get("family", "stance"))
    _check_names(top, src, family, data)
    presets = _check_presets(top, src)
    grid_tab = top.grid or {}
    raw_grid = {
        path: _grid_range(path, v, src) for path, v in _flatten(grid_tab, "", _is_range).items()
    }
    if "grid" in data and not raw_grid:
        raise ParameterError(
            f"{src}: [grid] names no parameter; give at least one path with its values, or "
            f"leave the table out (with no [grid] and no [random] the sweep is one base run)"
        )
    rnd_tab = dict(top.random or {})
    random_n, random_seed, random = 0, top.seed, {}
    if "random" in data:
        own = {k: rnd_tab.pop(k) for k in ("n", "seed") if k in rnd_tab}
        own.setdefault("seed", top.seed)
        table = from_mapping(RandomTable, own, src, "random")
        random_n, random_seed = table.n, table.seed
        random = {
            path: _distribution(path, v, src)
            for path, v in _flatten(rnd_tab, "", _is_distribution).items()
        }
        if not random:
            raise ParameterError(f"{src}: [random] names no parameter to draw")
    both = set(raw_grid) & set(random)
    if both:
        raise ParameterError(f"{src}: path(s) {sorted(both)} are in both [grid] and [random]")
    for path in (*raw_grid, *random):
        parse_path(path)
        if path == "duration":
            raise ParameterError(f"{src}: sweep the duration with the spec's 'duration' key")
    _check_family_paths([*raw_grid, *random], raw_grid, family, src)
    _check_swept_presets(raw_grid, random, top, src)
    n_grid = math.prod(len(v) if isinstance(v, list) else v[3] for v in raw_grid.values())
    n_points = n_grid * (random_n if random else 1)
    duration = top.duration or float(
        check_value(
            SweepFile, "duration", base.get("duration", 10.0), f"{base_src}: key 'duration'"
        )
    )
    controllers = _controllers(top, family, data)
    check_size(n_points, len(controllers), duration, top.backend, base, src)
    grid = {path: _expand_range(v) for path, v in raw_grid.items()}
    if family == "walking" and (top.summary or {}):
        raise ParameterError(
            f"{src}: [summary] (a crossover of the stance metrics) is not read for a walking "
            f"scenario; its summary fits each force against the grid's parameters"
        )
    crossover = _crossover_spec(top.summary or {}, grid, controllers, src)
    return SweepSpec(
        source=src,
        data=data,
        base_definition=base,
        base_source=base_src,
        controllers=controllers,
        interface=top.interface,
        duration=top.duration,
        metrics_from=top.metrics_from,
        seed=top.seed,
        backend=top.backend,
        presets=presets,
        grid=grid,
        random_n=random_n,
        random_seed=random_seed,
        random=random,
        crossover=crossover,
        base_dir=base_folder,
        family=family,
    )


def _crossover_spec(summary: Any, grid: Mapping, ctrls: tuple, src: str) -> dict | None:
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
