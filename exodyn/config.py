"""Loading of TOML parameter files into frozen dataclasses, with validation.

Each parameter dataclass declares, per field, the allowed range and the unit in the field's
metadata (see :func:`param`). :func:`from_mapping` builds an instance from a mapping read from a
TOML file and raises :class:`~exodyn.errors.ParameterError` naming the file, the key, the value
and the allowed range for an unknown key, a wrong type or a value out of range.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from .errors import ParameterError

__all__ = [
    "param",
    "from_mapping",
    "check_value",
    "read_toml",
    "validate_instance",
    "as_plain_dict",
]

T = TypeVar("T")


def param(
    default: Any = dataclasses.MISSING,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    unit: str = "",
    doc: str = "",
    size: int | None = None,
) -> Any:
    """A dataclass field with a validated range ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``)."""
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "unit": unit, "doc": doc, "size": size}
    if isinstance(default, list | tuple):
        tup = tuple(default)
        return dataclasses.field(default_factory=lambda: tup, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta["lo"], meta["hi"]
    left = "(" if meta["lo_open"] or lo == -math.inf else "["
    right = ")" if hi == math.inf else "]"
    unit = f" {meta['unit']}" if meta["unit"] else ""
    return f"{left}{lo:g}, {hi:g}{right}{unit}"


def _check_scalar(value: Any, meta: Mapping[str, Any], where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where}: expected a number in {_range_text(meta)}, got {value!r}")
    v = float(value)
    lo, hi = meta["lo"], meta["hi"]
    bad = not math.isfinite(v) or v > hi or (v <= lo if meta["lo_open"] else v < lo)
    if bad:
        raise ParameterError(f"{where} = {value!r} is out of range; allowed {_range_text(meta)}")
    return v


def _check_field(field: dataclasses.Field, value: Any, where: str) -> Any:
    meta = field.metadata
    if not meta:
        return value
    size = meta.get("size")
    if size is not None:
        if not isinstance(value, list | tuple) or len(value) != size:
            raise ParameterError(
                f"{where}: expected a list of {size} numbers each in {_range_text(meta)}, "
                f"got {value!r}"
            )
        return tuple(_check_scalar(v, meta, f"{where}[{i}]") for i, v in enumerate(value))
    return _check_scalar(value, meta, where)


def validate_instance(obj: Any, source: str = "<arguments>") -> None:
    """Check every field of a parameter dataclass instance against its declared range."""
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        checked = _check_field(field, value, f"{source}: key '{field.name}'")
        if checked is not value and field.metadata:
            object.__setattr__(obj, field.name, checked)


def from_mapping(cls: type[T], data: Mapping[str, Any], source: str, section: str = "") -> T:
    """Build the dataclass ``cls`` from ``data``; every key is checked (unknown keys rejected)."""
    prefix = f"{section}." if section else ""
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: [{section}] must be a table, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            raise ParameterError(
                f"{source}: unknown key '{prefix}{key}'; allowed keys: {', '.join(sorted(fields))}"
            )
        kwargs[key] = _check_field(fields[key], value, f"{source}: key '{prefix}{key}'")
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING  # type: ignore[misc]
    ]
    if missing:
        raise ParameterError(f"{source}: missing key(s) {', '.join(prefix + m for m in missing)}")
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        raise ParameterError(f"{source}: {exc}") from exc


def check_value(cls: type, key: str, value: Any, where: str) -> Any:
    """Check one key of the dataclass ``cls`` on its own (range, type), as :func:`from_mapping`
    does, and return the checked value; ``where`` names the file and the key in an error (e.g.
    ``"file.toml: [plant].flow_gain"``). For partial overrides of a parameter set."""
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    if key not in fields:
        raise ParameterError(f"{where}: unknown key; allowed keys: {', '.join(sorted(fields))}")
    return _check_field(fields[key], value, where)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error names the file."""
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"parameter file not found: {p}")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{p}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:  # UTF-16 text, a binary file: TOML is UTF-8
        raise ParameterError(
            f"{p}: not a UTF-8 text file, so not valid TOML (byte {exc.start}: {exc.reason})"
        ) from exc


def as_plain_dict(obj: Any) -> dict[str, Any]:
    """A JSON-serialisable dict of a (nested) parameter dataclass; tuples become lists."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        return v

    return conv(obj)
