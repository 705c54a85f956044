"""Writing TOML: the inverse of :func:`exodyn.config.read_toml` for plain parameter data.

The standard library reads TOML (``tomllib``) but does not write it. :func:`dumps` writes the
subset that parameter files use: tables, arrays of tables, inline arrays (nested arrays too),
strings, booleans, integers and floats. Floats are written with ``repr``, so a value read back
is bit-for-bit the value written; ``nan`` and ``inf`` are refused (parameter files hold finite
numbers only).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import ParameterError

__all__ = ["dumps", "write_toml"]

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: object) -> str:
    if not isinstance(key, str):
        raise ParameterError(f"TOML keys must be strings, got {key!r}")
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _value(value: Any, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ParameterError(f"{where} = {value!r}: TOML parameter files hold finite numbers")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        return _value(value.item(), where)  # numpy scalar
    if isinstance(value, Mapping):
        items = ", ".join(f"{_key(k)} = {_value(v, f'{where}.{k}')}" for k, v in value.items())
        return "{" + items + "}"
    if isinstance(value, Sequence) or hasattr(value, "tolist"):
        seq = value.tolist() if hasattr(value, "tolist") else value
        return "[" + ", ".join(_value(v, f"{where}[{i}]") for i, v in enumerate(seq)) + "]"
    raise ParameterError(f"{where}: cannot write a {type(value).__name__} to TOML ({value!r})")


def _is_table_array(value: Any) -> bool:
    return (
        isinstance(value, list | tuple)
        and len(value) > 0
        and all(isinstance(v, Mapping) for v in value)
    )


def _table(data: Mapping[str, Any], prefix: str, lines: list[str]) -> None:
    scalars = [
        (k, v) for k, v in data.items() if not isinstance(v, Mapping) and not _is_table_array(v)
    ]
    for k, v in scalars:
        lines.append(f"{_key(k)} = {_value(v, prefix + k)}")
    for k, v in data.items():
        name = f"{prefix}{_key(k)}"
        if isinstance(v, Mapping):
            lines.append("")
            lines.append(f"[{name}]")
            _table(v, name + ".", lines)
        elif _is_table_array(v):
            for item in v:
                lines.append("")
                lines.append(f"[[{name}]]")
                _table(item, name + ".", lines)


def dumps(data: Mapping[str, Any], header: str = "") -> str:
    """TOML text of ``data``; ``header`` (lines of text) is written first as ``#`` comments."""
    if not isinstance(data, Mapping):
        raise ParameterError(f"a TOML document is a table, got {type(data).__name__}")
    lines = [f"# {line}".rstrip() for line in header.splitlines()] if header else []
    _table(data, "", lines)
    return "\n".join(lines).strip("\n") + "\n"


def write_toml(path: str | Path, data: Mapping[str, Any], header: str = "") -> Path:
    """Write ``data`` to ``path`` atomically (a temporary file renamed into place)."""
    import os

    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}")
    tmp.write_text(dumps(data, header))
    os.replace(tmp, p)
    return p
