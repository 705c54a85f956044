"""Loading of TOML parameter files into frozen dataclasses, with validation.

Each parameter dataclass declares, per field, what the field holds and its allowed range in the
field's metadata (see :func:`param`). :func:`from_mapping` builds an instance from a mapping read
from a TOML file and raises :class:`~exodyn.errors.ParameterError` naming the file, the key, the
value and the allowed range for an unknown key, a missing key, a wrong type or a value out of
range; :func:`validate_instance` checks an instance built in code the same way, and
:func:`check_value` one key on its own. The physical parameter files, the gains files, the
scenario files (every table, sensors included) and the points of a sweep are checked by this
module.

A field is one of these kinds (``param(kind=...)``):

- ``"number"`` (default): a finite int or float in ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``),
  stored as float;
- ``"integer"``: an int (not a bool, not a float) in the range, stored as int;
- ``"text"``: a string (``empty=False`` refuses the empty string);
- ``"table"``: a TOML table; with ``of=Cls`` it is built by :func:`from_mapping` into ``Cls``
  (an instance of ``Cls`` given in code is kept), else kept as a dict for its owner to read;
- ``"tables"``: an array of tables ``[[key]]``, each built into ``of`` (or kept as a dict).

``size=n`` makes a number, integer or text field a list of exactly ``n`` entries (stored as a
tuple); ``many=True`` makes it a list of any length, each entry one value (or, with ``size``,
one list of ``n``), stored as a tuple.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import stat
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
    "not_a_file",
    "MAX_INPUT_BYTES",
    "validate_instance",
    "as_plain_dict",
    "KINDS",
]

T = TypeVar("T")

#: What a field may hold (see the module's docstring).
KINDS: tuple[str, ...] = ("number", "integer", "text", "table", "tables")
#: Largest input file (parameter TOML, URDF) read, in bytes: 10 MB, a thousand times the
#: packaged files; a larger file is refused with its size before it is parsed.
MAX_INPUT_BYTES = 10_000_000


def param(
    default: Any = dataclasses.MISSING,
    *,
    lo: float = -math.inf,
    hi: float = math.inf,
    lo_open: bool = False,
    unit: str = "",
    doc: str = "",
    size: int | None = None,
    kind: str = "number",
    many: bool = False,
    of: type | None = None,
    empty: bool = True,
) -> Any:
    """A dataclass field with what it holds (``kind``, ``size``, ``many``, ``of``) and, for
    numbers and integers, the allowed range ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``) in
    ``unit``. A text field with ``empty=False`` refuses the empty string. A list, tuple or
    dataclass default is shared safely (a tuple, or a factory)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    meta = {
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "unit": unit,
        "doc": doc,
        "size": size,
        "kind": kind,
        "many": many,
        "of": of,
        "empty": empty,
    }
    if isinstance(default, list | tuple):
        tup = tuple(default)
        return dataclasses.field(default_factory=lambda: tup, metadata=meta)
    if dataclasses.is_dataclass(default) and not isinstance(default, type):
        instance = default
        return dataclasses.field(default_factory=lambda: instance, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    lo, hi = meta["lo"], meta["hi"]
    left = "(" if meta["lo_open"] or lo == -math.inf else "["
    right = ")" if hi == math.inf else "]"
    unit = f" {meta['unit']}" if meta["unit"] else ""
    return f"{left}{lo:g}, {hi:g}{right}{unit}"


def _what(meta: Mapping[str, Any]) -> str:
    """'a number in [0, 1] m', 'an integer in [1, 10000]', 'a text string'."""
    kind = meta.get("kind", "number")
    if kind == "integer":
        return f"an integer in {_range_text(meta)}"
    if kind == "text":
        what = "a text string" if meta.get("empty", True) else "a non-empty text string"
        return f"{what} ({meta['doc']})" if meta.get("doc") else what
    return f"a number in {_range_text(meta)}"


def _in_range(v: float, meta: Mapping[str, Any]) -> bool:
    lo, hi = meta["lo"], meta["hi"]
    return math.isfinite(v) and v <= hi and (v > lo if meta["lo_open"] else v >= lo)


def _check_scalar(value: Any, meta: Mapping[str, Any], where: str) -> Any:
    kind = meta.get("kind", "number")
    if kind == "text":
        if not isinstance(value, str) or (not value and not meta.get("empty", True)):
            raise ParameterError(f"{where}: expected {_what(meta)}, got {value!r}")
        return value
    if kind == "integer":
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ParameterError(f"{where}: expected {_what(meta)}, got {value!r}")
        if not _in_range(value, meta):
            raise ParameterError(f"{where} = {value!r} is out of range; allowed {_what(meta)}")
        return int(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{where}: expected {_what(meta)}, got {value!r}")
    v = float(value)
    if not _in_range(v, meta):
        raise ParameterError(f"{where} = {value!r} is out of range; allowed {_range_text(meta)}")
    return v


def _as_list(value: Any) -> Any:
    """A one-dimensional array (numpy's, given in code) as a list; anything else as it is."""
    if hasattr(value, "tolist") and getattr(value, "ndim", None) == 1:
        return value.tolist()
    return value


def _check_list(value: Any, meta: Mapping[str, Any], where: str) -> tuple[Any, ...]:
    """A list of exactly ``size`` entries, each checked as a scalar."""
    size = meta["size"]
    value = _as_list(value)
    if not isinstance(value, list | tuple) or len(value) != size:
        kind = meta.get("kind", "number")
        if kind == "text":
            each = "text strings"
        else:
            noun = "integers" if kind == "integer" else "numbers"
            each = f"{noun} each in {_range_text(meta)}"
        names = f" ({meta['doc']})" if meta.get("doc") else ""
        raise ParameterError(f"{where}: expected a list of {size} {each}{names}, got {value!r}")
    return tuple(_check_scalar(v, meta, f"{where}[{i}]") for i, v in enumerate(value))


def _check_table(value: Any, meta: Mapping[str, Any], where: str, source: str, key: str) -> Any:
    of = meta.get("of")
    if of is not None and isinstance(value, of):
        return value
    if not isinstance(value, Mapping):
        raise ParameterError(f"{where} must be a table, got {value!r}")
    if of is None:
        return dict(value)
    return from_mapping(of, value, source, key)


def _check_field(
    field: dataclasses.Field, value: Any, where: str, source: str = "", key: str = ""
) -> Any:
    meta = field.metadata
    if not meta:
        return value
    kind = meta.get("kind", "number")
    if kind == "table":
        return _check_table(value, meta, where, source, key)
    if kind == "tables":
        if not isinstance(value, list | tuple):
            raise ParameterError(f"{where} must be an array of tables [[{key}]], got {value!r}")
        return tuple(
            _check_table(v, meta, f"{where}[{i}]", source, f"{key}[{i}]")
            for i, v in enumerate(value)
        )
    if meta.get("many"):
        value = _as_list(value)
        if not isinstance(value, list | tuple):
            raise ParameterError(f"{where}: expected a list (one entry per term), got {value!r}")
        one = _check_list if meta.get("size") is not None else _check_scalar
        return tuple(one(v, meta, f"{where}[{i}]") for i, v in enumerate(value))
    if meta.get("size") is not None:
        return _check_list(value, meta, where)
    return _check_scalar(value, meta, where)


def _where(source: str, key: str, field: dataclasses.Field) -> str:
    """How an error names a key: ``file: [table]`` for a table, ``file: key 'a.b'`` else."""
    if field.metadata.get("kind") in ("table", "tables"):
        return f"{source}: [{key}]"
    return f"{source}: key '{key}'"


def validate_instance(obj: Any, source: str = "<arguments>") -> None:
    """Check every field of a parameter dataclass instance against its declared range (a list
    given for a vector field is stored as a tuple)."""
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        checked = _check_field(field, value, _where(source, field.name, field), source, field.name)
        if checked is not value and field.metadata:
            object.__setattr__(obj, field.name, checked)


def from_mapping(cls: type[T], data: Mapping[str, Any], source: str, section: str = "") -> T:
    """Build the dataclass ``cls`` from ``data`` (a table of a TOML file ``source``, at
    ``section`` in it); every key is checked, unknown and missing keys are refused."""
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
        f = fields[key]
        kwargs[key] = _check_field(f, value, _where(source, prefix + key, f), source, prefix + key)
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs
        and f.init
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
    """Check one key of the dataclass ``cls`` on its own (kind, range), as :func:`from_mapping`
    does, and return the checked value; ``where`` names the file and the key in an error (e.g.
    ``"file.toml: [plant].flow_gain"``). For partial overrides of a parameter set."""
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    if key not in fields:
        raise ParameterError(f"{where}: unknown key; allowed keys: {', '.join(sorted(fields))}")
    return _check_field(fields[key], value, where, where, key)


def not_a_file(path: str | Path, what: str = "a TOML file") -> str | None:
    """Why an existing ``path`` cannot be read as ``what``: ``"<path>: a folder, not a TOML
    file"``, ``"<path>: a character device, not a regular file"`` (a named pipe, a socket...);
    None for a regular file or a path that does not exist (whose caller says "not found")."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):  # missing, a broken link, a path through a file, a NUL byte
        return None
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return f"{path}: a folder, not {what}"
    kinds = (
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a named pipe (FIFO)"),
        (stat.S_ISSOCK, "a socket"),
    )
    kind = next((name for test, name in kinds if test(mode)), "a special file")
    return f"{path}: {kind}, not a regular file"


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a syntax error names the file, a path that is a folder or a device
    says so, a file over :data:`MAX_INPUT_BYTES` is refused with its size before it is read."""
    p = Path(path)
    if not p.is_file():
        raise ParameterError(not_a_file(p) or f"parameter file not found: {p}")
    size = p.stat().st_size
    if size > MAX_INPUT_BYTES:
        raise ParameterError(
            f"{p}: {size / 1e6:.1f} MB, larger than the {MAX_INPUT_BYTES / 1e6:.0f} MB a "
            "parameter file may have; not read"
        )
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{p}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:  # UTF-16 text, a binary file: TOML is UTF-8
        raise ParameterError(
            f"{p}: not a UTF-8 text file, so not valid TOML (byte {exc.start}: {exc.reason})"
        ) from exc
    except OSError as exc:  # no read permission, an I/O error
        raise ParameterError(f"{p}: cannot be read: {exc.strerror or exc}") from exc


def as_plain_dict(obj: Any) -> dict[str, Any]:
    """A JSON-serialisable dict of a (nested) parameter dataclass; tuples become lists."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        return v

    return conv(obj)
