"""Output of the command line: checks of output folders and files, folders staged next to their
destination and renamed into place, JSON files, and the run record (:data:`RUN_MARKER`).

An output folder is never overwritten without ``--force``, and even with it only a folder that
holds earlier exodyn output is replaced. Folders are written next to their destination and
renamed into place at the end, so a crash leaves the previous folder (or none), never a
half-written one.
"""

from __future__ import annotations

import argparse
import json
import shutil
import uuid
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ..result import software_versions
from .errors import UsageError
from .runs import RunOutcome

__all__ = [
    "RUN_MARKER",
    "StagedFolder",
    "check_output_file",
    "check_output_folder",
    "run_record",
    "save_runs",
    "write_json",
]

#: File that marks a folder written by ``exodyn compare`` or ``exodyn paper`` (so that
#: ``--force`` replaces only such a folder); it records the command, settings and run statuses.
RUN_MARKER = "run.json"


def check_output_folder(folder: Path, force: bool, marker: str) -> None:
    """Raise :class:`UsageError` unless ``folder`` may be written.

    It may if it does not exist, is an empty folder, or (with ``force``) holds earlier exodyn
    output, recognised by the file ``marker`` in it (``meta.json`` for a saved run,
    :data:`RUN_MARKER` for compare and paper).
    """
    if not folder.exists():
        return
    if not folder.is_dir():
        raise UsageError(f"output {folder} exists and is a file, not a folder; choose another")
    if not any(folder.iterdir()):
        return
    if not force:
        raise UsageError(
            f"output folder {folder} exists and is not empty; pass --force to replace it, or "
            f"choose another folder"
        )
    if not (folder / marker).is_file():
        raise UsageError(
            f"output folder {folder} is not empty and holds no earlier exodyn output (no "
            f"{marker}), so it is not replaced even with --force; choose another folder"
        )


def check_output_file(path: Path, force: bool) -> None:
    """Raise :class:`UsageError` unless the file ``path`` may be written."""
    if path.is_dir():
        raise UsageError(f"{path} is a folder; give a file name")
    if path.exists() and not force:
        raise UsageError(f"{path} exists; pass --force to replace it, or choose another file")


class StagedFolder:
    """A hidden folder next to ``destination`` that :meth:`publish` renames into place."""

    def __init__(self, destination: Path) -> None:
        self.destination = destination
        destination.parent.mkdir(parents=True, exist_ok=True)
        self.path = destination.parent / f".{destination.name}.partial-{uuid.uuid4().hex[:12]}"
        self.path.mkdir()

    def publish(self) -> Path:
        """Replace ``destination`` by the staged folder (the previous one is removed)."""
        dest = self.destination
        if dest.exists():
            previous = dest.parent / f".{dest.name}.previous-{uuid.uuid4().hex[:12]}"
            dest.rename(previous)
            try:
                self.path.rename(dest)
            except BaseException:
                previous.rename(dest)
                raise
            shutil.rmtree(previous, ignore_errors=True)
        else:
            self.path.rename(dest)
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


def save_runs(outcomes: Sequence[RunOutcome], folder: Path) -> None:
    """Save each run with a result into ``folder/<controller>/``."""
    folder.mkdir(parents=True, exist_ok=True)
    for outcome in outcomes:
        if outcome.result is not None:
            outcome.result.save(folder / outcome.spec.controller)
