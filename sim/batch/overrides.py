"""Dotted parameter paths and the overrides a run task applies: to a nested mapping (a
scenario's TOML definition, design inputs) and to the fields of the gain dataclasses.

Paths (docs/sweeps.md): ``human.amplitude[0][1]`` -> ``["human", "amplitude", 0, 1]``; a scalar
written onto a (nested) list fills every entry. ``gains.<field>[.<field>]`` paths are fields of
:class:`arc.gains.ControllerGains` (checked by the dataclasses); ``design.<table>.<key>`` paths
are design inputs of the rule of Eq. (34) (the tables of ``arc/params/gains.toml``).
"""

from __future__ import annotations

import copy
import dataclasses
import re
from collections.abc import Mapping
from typing import Any

from exodyn.errors import ParameterError

__all__ = ["apply_gain_overrides", "design_with_overrides", "parse_path", "set_path"]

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


def design_with_overrides(
    overrides: Mapping[str, Any], label: str, base_file: str | None = None
) -> dict:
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
