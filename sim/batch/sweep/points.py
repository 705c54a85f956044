"""The points of a sweep: the grid's cartesian product times the random draws, each a scenario
definition and its gain and design overrides (docs/sweeps.md), checked before any run.

Point index ``i = i_grid * n + i_random`` (``n`` draws); a point's sensor-noise seed comes from
the sweep seed and its index alone (:func:`point_seed`). A dotted path whose head is ``gains``
overrides a field of the rule's gains, ``design`` a design input of the rule of Eq. (34), any
other a key of the base scenario's TOML definition (validated by the scenario loader itself);
``hydraulics`` and ``sensors`` select the point's preset; on a walking scenario
``walking_speed`` sets ``gait.step_length`` = v T / 2 at the point's stride period
(:mod:`sim.batch.sweep.walking`), and a point whose gait the leg cannot reach is kept: its
runs' status is ``error`` with the gait's message, the other points run.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from exodyn.errors import ParameterError
from sim.batch.overrides import (
    apply_gain_overrides,
    design_with_overrides,
    parse_path,
    set_path,
)
from sim.batch.sweep.spec import PRESET_KEYS, SweepSpec
from sim.batch.sweep.walking import WALKING_SPEED, apply_walking_speed, is_gait_refusal
from sim.batch.tasks import rule_gains
from sim.model.scenario import load_scenario

__all__ = ["SweepPoint", "expand_points", "point_label", "point_seed", "value_text"]


@dataclass(frozen=True)
class SweepPoint:
    """One point: its index, the swept values (by path), its scenario definition, overrides,
    and the presets swept (``hydraulics``, ``sensors``: the spec's own apply otherwise)."""

    index: int
    values: dict[str, Any]
    definition: dict
    gains: dict[str, Any]
    design: dict[str, Any]
    seed: int
    presets: dict[str, str] = field(default_factory=dict)


def _namespace(path: str) -> str:
    if path in PRESET_KEYS:
        return "preset"
    if path == WALKING_SPEED:
        return "speed"
    head = parse_path(path)[0]
    return head if head in ("gains", "design") else "scenario"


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


def value_text(v: Any) -> Any:
    """A swept value as a table cell: lists and tables as JSON text."""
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
            presets: dict[str, str] = {}
            for path, value in values.items():
                ns = _namespace(path)
                if ns == "gains":
                    gains[path[len(ns) + 1 :]] = value
                elif ns == "design":
                    design[path[len(ns) + 1 :]] = value
                elif ns == "preset":
                    presets[path] = value
                elif ns == "scenario":
                    try:
                        set_path(definition, path, copy.deepcopy(value))
                    except ParameterError as exc:
                        raise ParameterError(f"{spec.source}: {exc}") from None
            if WALKING_SPEED in values:  # after the point's stride period is set
                where = f"{spec.source}: point {index} ('{WALKING_SPEED}')"
                apply_walking_speed(definition, values[WALKING_SPEED], where)
            if spec.duration is not None:
                definition["duration"] = spec.duration
            seed = point_seed(spec.seed, index)
            # the walking family reads no [noise] table: its seed only where the base has one
            if "noise.seed" not in values and (spec.family != "walking" or "noise" in definition):
                definition.setdefault("noise", {})
                if isinstance(definition["noise"], dict):
                    definition["noise"]["seed"] = seed
            points.append(SweepPoint(index, values, definition, gains, design, seed, presets))
    if validate:
        _validate(spec, points)
    return points


def point_label(spec: SweepSpec, point: SweepPoint) -> str:
    """How messages name a point: the spec, the index and the swept values."""
    vals = ", ".join(f"{p} = {point.values[p]!r}" for p in spec.paths)
    return f"{spec.source}: point {point.index} ({vals})" if vals else f"{spec.source}: base"


def _validate(spec: SweepSpec, points: Sequence[SweepPoint]) -> None:
    seen: set[str] = set()
    gains_files: dict[str, str | None] = {}
    with np.errstate(all="ignore"):  # an extreme value is refused or run, never a warning here
        for point in points:
            key = json.dumps(point.definition, sort_keys=True)
            if key in seen:
                continue
            seen.add(key)
            label = point_label(spec, point)
            try:
                sc = load_scenario(point.definition, label, spec.base_dir)
            except ParameterError as exc:
                if spec.family == "walking" and is_gait_refusal(exc):
                    continue  # the gait's own refusal: that point's runs say so (status error)
                raise
            gains_files[key] = getattr(sc, "gains", None)
            if spec.metrics_from >= sc.duration - sc.dt:
                raise ParameterError(
                    f"{spec.source}: metrics_from = {spec.metrics_from:g} s leaves no samples "
                    f"in a run of {sc.duration:g} s; allowed [0, {sc.duration - sc.dt:g}) s"
                )
    designs = {}
    for p in points:
        if p.design:
            gains_file = gains_files[json.dumps(p.definition, sort_keys=True)]
            designs[json.dumps([p.design, gains_file], sort_keys=True)] = (p, gains_file)
    for point, gains_file in designs.values():  # the scenario's gains file (resolved above)
        design_with_overrides(point.design, point_label(spec, point), gains_file)
    overrides = {json.dumps(p.gains, sort_keys=True): p for p in points if p.gains}
    if overrides:
        from arc.gains import PAPER_WORKSPACE

        base = rule_gains(None, spec.interface, PAPER_WORKSPACE, None)
        for point in overrides.values():
            try:
                apply_gain_overrides(base, point.gains)
            except ParameterError as exc:
                raise ParameterError(f"{point_label(spec, point)}: {exc}") from None
