"""Output of the command line: checks of output folders and files, folders staged next to their
destination and renamed into place, JSON files, and the run record (:data:`RUN_MARKER`).

Every output path is checked before the first run starts (:func:`check_output_folder`,
:func:`check_output_file`): a path that is a file where a folder is wanted (or the reverse),
whose parent is a file, that cannot be written, or that is the current folder is a usage error
(exit 2, one line), not a traceback after the runs. An output folder is never overwritten
without ``--force``, and even with it only a folder that exodyn wrote is replaced: its marker
(``meta.json`` of a result, :data:`RUN_MARKER` of compare and paper) and nothing but the
entries exodyn writes there (:data:`COMPARE_LAYOUT`, :data:`PAPER_LAYOUT`,
:data:`sim.results.result.RESULT_LAYOUT`); the entries it does not recognise are named. Folders are
written next to their destination and renamed into place at the end with SIGINT and SIGTERM
held, so an interruption or a crash leaves the previous folder (or none), never a half-written
one or a hidden temporary.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import uuid
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from arc.controller_set import CONTROLLER_NAMES
from sim import report
from sim.cli.errors import UsageError
from sim.cli.runs import RunOutcome
from sim.results.result import (
    RESULT_LAYOUT,
    FolderLayout,
    OutputFolderError,
    check_can_write,
    publish_folder,
    software_versions,
)

__all__ = [
    "COMPARE_LAYOUT",
    "PAPER_LAYOUT",
    "RUN_MARKER",
    "STUDY_LAYOUT",
    "StagedFolder",
    "check_output_file",
    "check_output_folder",
    "run_record",
    "run_entries",
    "save_runs",
    "write_json",
]

#: File that marks a folder written by ``exodyn compare`` or ``exodyn paper`` (so that
#: ``--force`` replaces only such a folder); it records the command, settings and run statuses.
RUN_MARKER = "run.json"

_RUNS = {name: RESULT_LAYOUT for name in CONTROLLER_NAMES}

#: What ``exodyn compare --out DIR`` writes.
COMPARE_LAYOUT = FolderLayout(
    marker=RUN_MARKER,
    format="exodyn-compare",
    files=frozenset({"table.md", "table.csv", "metrics.json", "figure.png"}),
    folders=_RUNS,
)

#: What ``exodyn paper --out DIR`` writes.
PAPER_LAYOUT = FolderLayout(
    marker=RUN_MARKER,
    format="exodyn-paper",
    files=frozenset(
        {"report.md", "metrics.json", "predictions.json", "paper_tables.json"}
        | {f"table{n}.{ext}" for n in report.TABLE_NUMBERS.values() for ext in ("md", "csv")}
        | {f"figure{n}.png" for n in report.FIGURE_NUMBERS.values()}
    ),
    folders={s: FolderLayout(None, None, frozenset(), _RUNS) for s in report.PAPER_SETS},
)

#: What ``exodyn study layers --out DIR`` writes.
STUDY_LAYOUT = FolderLayout(
    marker=RUN_MARKER,
    format="exodyn-study-layers",
    files=frozenset(
        {"metrics.json", "bandwidth.json", "linear.json", "table.md", "report.md", "figure.png"}
    ),
    folders={},
)

#: The layout of each output folder kind, by the marker file's name.
LAYOUTS = {
    "meta.json": RESULT_LAYOUT,
    "compare": COMPARE_LAYOUT,
    "paper": PAPER_LAYOUT,
    "study": STUDY_LAYOUT,
}


def _check_writable(path: Path, what: str) -> None:
    """Raise :class:`UsageError` unless ``path`` can be created or replaced
    (:func:`sim.results.result.check_can_write`: its nearest existing ancestor must be a folder this
    process can create an entry in)."""
    try:
        check_can_write(path, what)
    except OutputFolderError as exc:
        raise UsageError(str(exc)) from None


def check_output_folder(folder: Path, force: bool, layout: FolderLayout | str) -> None:
    """Raise :class:`UsageError` unless ``folder`` may be written (before any run starts).

    It may if it is not the current folder (or one of its parents), its parent can be
    written, and it does not exist, is an empty folder, or (with ``force``) is a folder that
    exodyn wrote with this ``layout`` (a :class:`~sim.results.result.FolderLayout`, or ``"meta.json"``,
    ``"compare"``, ``"paper"``).
    """
    if isinstance(layout, str):
        layout = LAYOUTS[layout]
    resolved = folder.resolve()
    if resolved == Path.cwd().resolve() or resolved in Path.cwd().resolve().parents:
        raise UsageError(
            f"output folder {folder} is the current folder (or holds it); give a new folder "
            f"name, e.g. --out {folder / 'run'}"
        )
    _check_writable(folder, "output folder")
    if folder.is_dir() and any(folder.iterdir()) and not os.access(folder, os.W_OK | os.X_OK):
        raise UsageError(f"output folder {folder} is not writable; choose another folder")
    hint = "" if force else "pass --force"
    try:
        layout.check_replaceable(folder, "the output", hint)
    except OutputFolderError as exc:
        raise UsageError(str(exc)) from None


def check_output_file(path: Path, force: bool) -> None:
    """Raise :class:`UsageError` unless the file ``path`` may be written (before any run)."""
    if path.is_dir():
        raise UsageError(f"{path} is a folder; give a file name")
    if path.exists() and not force:
        raise UsageError(f"{path} exists; pass --force to replace it, or choose another file")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{path} is not writable; choose another file")
    _check_writable(path, "output file")


class StagedFolder:
    """A hidden folder next to ``destination`` that :meth:`publish` renames into place.

    Write into it inside :func:`sim.runtime.shutdown.deferred_signals`, so that an interruption while
    writing finishes the output first."""

    def __init__(self, destination: Path) -> None:
        self.destination = destination
        destination.parent.mkdir(parents=True, exist_ok=True)
        self.path = destination.parent / f".{destination.name}.partial-{uuid.uuid4().hex[:12]}"
        self.path.mkdir()

    def publish(self) -> Path:
        """Replace ``destination`` by the staged folder (the previous one is removed); when
        another process published there meanwhile, raise :class:`OutputFolderError`."""
        dest = self.destination
        publish_folder(self.path, dest, dest.exists(), "the output")
        return dest

    def discard(self) -> None:
        """Remove the staged folder (after a failure)."""
        shutil.rmtree(self.path, ignore_errors=True)


def write_json(path: Path, value: Any) -> None:
    """Write ``value`` as indented UTF-8 JSON."""
    path.write_text(json.dumps(value, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")


def run_record(kind: str, args: argparse.Namespace, outcomes: Sequence[RunOutcome]) -> dict:
    """Content of :data:`RUN_MARKER`: what was run, how, with what outcome."""
    settings = {
        key: (str(value) if isinstance(value, Path) else value)
        for key, value in vars(args).items()
        if key not in ("handler", "command", "argv")
    }
    return {
        "format": f"exodyn-{kind}",
        "format_version": 1,
        "command": ["exodyn", *getattr(args, "argv", [kind])],
        "settings": settings,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "saved_with": software_versions(),
        "runs": [
            {
                "scenario": o.spec.scenario,
                "controller": o.spec.controller,
                "status": o.status,
                "message": o.message,
                "wall_time": None if o.result is None else o.result.meta.get("wall_time"),
            }
            for o in outcomes
        ],
    }


def run_entries(outcomes: Sequence[RunOutcome]) -> dict[str, dict[str, Any]]:
    """The top-level ``metrics.json`` of compare (one set of paper): by controller, the run's
    ``status`` (complete, diverged, interrupted), ``message`` and its ``x``/``y`` metrics
    (None when it has none), so that a partial run is never mistaken for a complete one."""
    from sim.cli.runs import metrics_dict

    entries: dict[str, dict[str, Any]] = {}
    for o in outcomes:
        metrics = metrics_dict(o.result) or {}
        entries[o.spec.controller] = {
            "status": o.status,
            "message": o.message,
            **{axis: metrics.get(axis) for axis in report.AXES},
        }
    return entries


def save_runs(outcomes: Sequence[RunOutcome], folder: Path) -> None:
    """Save each run with a result into ``folder/<controller>/``."""
    folder.mkdir(parents=True, exist_ok=True)
    for outcome in outcomes:
        if outcome.result is not None:
            outcome.result.save(folder / outcome.spec.controller)
