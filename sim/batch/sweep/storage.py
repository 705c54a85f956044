"""A sweep's folder: the table's columns, the parts written as chunks complete, the files that
identify the sweep (for ``resume``), and :func:`load_sweep`.

Folder (docs/sweeps.md): ``parts/part-*.parquet`` (each chunk's rows, written atomically as it
completes: a killed sweep loses at most the chunks in flight), ``runs.parquet`` and
``runs.csv`` (the whole table, sorted by point then controller in the spec's order),
``spec.toml`` (a copy), ``sweep.json`` (what identifies the sweep). A damaged part (a file that
is not a readable parquet table of the sweep's columns) is named, moved aside to
``parts/damaged/`` and its points run again on ``resume``; a damaged ``runs.parquet`` is
rebuilt from the parts.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from exodyn.errors import ParameterError
from exodyn.toml_writer import dumps
from sim.batch.files import atomic_write
from sim.batch.sweep.spec import SweepSpec
from sim.results.result import check_can_write

__all__ = [
    "atomic_write",
    "check_folder",
    "frame",
    "load_sweep",
    "read_parts",
    "sorted_table",
    "table_columns",
    "write_spec_files",
]

#: The columns every row has besides the swept paths.
_FIXED = ("point", "controller", "status", "saturated", "message")


def table_columns(spec: SweepSpec) -> list[str]:
    """The table's columns, in order: point, the swept paths, controller, status, saturated,
    message, the metrics (:attr:`SweepSpec.metric_columns`: the stance leg's
    :data:`~sim.batch.tasks.METRIC_COLUMNS` or the walking columns), saturation_fraction, seed,
    wall_time."""
    return [
        "point",
        *spec.paths,
        "controller",
        "status",
        "saturated",
        "message",
        *spec.metric_columns,
        "saturation_fraction",
        "seed",
        "wall_time",
    ]


def check_folder(folder: Path, spec: SweepSpec, resume: bool) -> None:
    """Refuse an output folder that is a file, not writable, or not empty (without ``resume``,
    or holding another sweep)."""
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"{folder} exists and is not a folder")
    check_can_write(folder, "sweep folder", inside=True)  # OutputFolderError: not writable
    if not folder.exists() or not any(folder.iterdir()):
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


def _read_table(path: Path) -> Any:
    """A parquet table with the columns of every row, or None when it is damaged."""
    import pandas as pd

    try:
        df = pd.read_parquet(path)
    except Exception:  # noqa: BLE001 - pyarrow raises ArrowInvalid, OSError, ...: damaged
        return None
    if not set(_FIXED) <= set(df.columns):
        return None
    return df


def read_parts(folder: Path, on_damaged: Callable[[Path], None] | None = None) -> Any:
    """The rows of every part, or None without a part. A damaged part is passed to
    ``on_damaged`` (None: left where it is) and its rows count as missing."""
    import pandas as pd

    parts_dir = folder / "parts"
    parts = sorted(parts_dir.glob("part-*.parquet")) if parts_dir.is_dir() else []
    frames = []
    for p in parts:
        df = _read_table(p)
        if df is None:
            if on_damaged is not None:
                on_damaged(p)
            continue
        frames.append(df)
    if not frames:
        return None
    return pd.concat(frames, ignore_index=True)


def move_damaged(part: Path) -> Path:
    """Move a damaged part to ``parts/damaged/`` (kept for inspection, no longer read)."""
    target = part.parent / "damaged"
    target.mkdir(exist_ok=True)
    dest = target / part.name
    os.replace(part, dest)
    return dest


def frame(rows: Sequence[Mapping[str, Any]], spec: SweepSpec) -> Any:
    """The rows as a table of :func:`table_columns`, with their types."""
    import pandas as pd

    cols = table_columns(spec)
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
    for c in (*spec.metric_columns, "saturation_fraction", "wall_time"):
        df[c] = df[c].astype(float)
    return df


def sorted_table(df: Any, controllers: Sequence[str]) -> Any:
    """Rows sorted by point, then controller in the spec's order (a controller not listed
    last); one row per point and controller (the last saved)."""
    order = {c: i for i, c in enumerate(controllers)}
    key = df["controller"].map(lambda c: order.get(c, len(order)))
    df = df.assign(_c=key).sort_values(["point", "_c"], kind="stable").drop(columns="_c")
    return df.drop_duplicates(["point", "controller"], keep="last").reset_index(drop=True)


def write_spec_files(folder: Path, spec: SweepSpec, backend: str) -> None:
    """``spec.toml`` (a copy of the spec) and ``sweep.json`` (what identifies the sweep), once."""
    spec_copy = folder / "spec.toml"
    if not spec_copy.exists():
        if Path(spec.source).is_file():
            shutil.copyfile(spec.source, spec_copy)
        else:
            atomic_write(spec_copy, lambda p: p.write_text(dumps(spec.data)))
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
        atomic_write(info, lambda p: p.write_text(json.dumps(payload, indent=1, default=str)))


def load_sweep(folder: str | Path) -> Any:
    """The table of a sweep folder as a pandas DataFrame (``runs.parquet``; for a sweep still
    running or killed, the rows saved so far). A damaged ``runs.parquet`` is rebuilt from the
    intact parts; with none, one :class:`ParameterError` names the damaged file."""
    f = Path(folder)
    damaged: list[Path] = []
    parts = read_parts(f, damaged.append)
    path = f / "runs.parquet"
    if path.is_file():
        table = _read_table(path)
        if table is None:
            if parts is None:
                raise ParameterError(
                    f"{path}: corrupt (not a readable sweep table) and no intact part in "
                    f"{f / 'parts'} to rebuild it from"
                )
        elif parts is None or len(parts) <= len(table):
            return table
    if parts is None:
        if damaged:
            raise ParameterError(
                f"{f}: every part is corrupt ({', '.join(p.name for p in damaged)}) and there "
                f"is no runs.parquet"
            )
        raise ParameterError(f"{f} holds no sweep results (no runs.parquet, no parts/)")
    try:
        info = json.loads((f / "sweep.json").read_text()) if (f / "sweep.json").is_file() else {}
    except (OSError, json.JSONDecodeError):
        info = {}
    return sorted_table(parts, info.get("controllers", []))
