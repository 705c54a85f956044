"""Output folders exodyn writes and may replace: the layout that recognises one
(:class:`FolderLayout`), the write check (:func:`check_can_write`) and the atomic publication
of a written folder (:func:`publish_folder`); see :mod:`sim.results.result`."""

from __future__ import annotations

import json
import shutil
import uuid
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from exodyn.errors import ExodynError

__all__ = ["FolderLayout", "OutputFolderError", "check_can_write", "publish_folder"]


class OutputFolderError(ExodynError, FileExistsError):
    """An output folder or file is in the way: it exists, is not exodyn's, or another process
    wrote it meanwhile (nothing of it is deleted)."""


#: How many unrecognised entries a refusal names before "and N more".
_LISTED_ENTRIES = 8


@dataclass(frozen=True)
class FolderLayout:
    """What exodyn writes into one kind of output folder, to recognise such a folder.

    Attributes:
        marker: The marker file, a JSON object whose ``"format"`` is ``format`` (None: a folder
            without a marker, e.g. the per-set folders of ``exodyn paper``).
        format: The marker's ``"format"``.
        files: Names of the other files exodyn writes there.
        folders: Names of the subfolders exodyn writes there, each with its layout.
    """

    marker: str | None
    format: str | None
    files: frozenset[str]
    folders: Mapping[str, FolderLayout] = field(default_factory=dict)

    def unrecognised(self, folder: Path) -> list[str]:
        """Entries of ``folder`` (relative paths, folders ending in ``/``) that this layout
        does not account for; [] for exodyn's own folder. A marker file that is not exodyn's
        counts as unrecognised (see :meth:`marker_missing` for a missing one)."""
        found: list[str] = []
        for entry in sorted(folder.iterdir(), key=lambda p: p.name):
            name = entry.name
            if name in self.folders and entry.is_dir() and not entry.is_symlink():
                sub = self.folders[name]
                missing = sub.marker_missing(entry)
                found.extend([f"{name}/ (no {missing})"] if missing else [])
                found.extend(f"{name}/{e}" for e in sub.unrecognised(entry))
            elif name == self.marker and entry.is_file():
                if _marker_format(entry) != self.format:
                    found.append(name)
            elif name in self.files and entry.is_file() and not entry.is_symlink():
                continue
            else:
                found.append(name + ("/" if entry.is_dir() else ""))
        return found

    def marker_missing(self, folder: Path) -> str:
        """ "" when ``folder`` has this layout's marker file, else a description of it."""
        if self.marker is None or (folder / self.marker).is_file():
            return ""
        return f"{self.marker} with format {self.format!r}"

    def check_replaceable(self, folder: Path, what: str, force_hint: str) -> bool:
        """Return whether ``folder`` exists (and may be replaced); raise if it may not.

        A missing folder or an empty one may be written; a non-empty one only with force (the
        caller passes ``force_hint`` = "" when force is given, else the hint to give it), and
        only when it is exodyn's own (its marker present, :meth:`unrecognised` finds nothing).

        Raises:
            OutputFolderError: ``folder`` is a file, or is not empty and may not be replaced.
        """
        if not folder.exists():
            return False
        if not folder.is_dir():
            raise OutputFolderError(f"cannot save {what} to {folder}: it is a file, not a folder")
        if not any(folder.iterdir()):
            return True
        if force_hint:
            raise OutputFolderError(
                f"cannot save {what} to {folder}: the folder exists and is not empty; "
                f"{force_hint} to replace it, or choose another folder"
            )
        missing = self.marker_missing(folder)
        unknown = self.unrecognised(folder)
        if missing or unknown:
            reasons = [f"no exodyn output marker ({missing})"] if missing else []
            if unknown:
                listed = ", ".join(unknown[:_LISTED_ENTRIES])
                if len(unknown) > _LISTED_ENTRIES:
                    listed += f" and {len(unknown) - _LISTED_ENTRIES} more"
                reasons.append(f"entries exodyn did not write: {listed}")
            raise OutputFolderError(
                f"cannot save {what} to {folder}: it is not a folder exodyn wrote "
                f"({'; '.join(reasons)}), so it is not replaced even with --force (force=True); "
                f"move those entries or choose another folder"
            )
        return True


def _marker_format(path: Path) -> object:
    """The ``"format"`` of the JSON marker file ``path``, or None if it is not one."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return doc.get("format") if isinstance(doc, dict) else None


def check_can_write(path: Path, what: str = "output", inside: bool = False) -> None:
    """Raise :class:`OutputFolderError` unless ``path`` (a file or folder to create or
    replace; with ``inside``, a folder to write into when it exists) can be written: the folder
    that would receive the new entry (its nearest existing ancestor) is one in which this
    process can create an entry. The check creates and removes an empty hidden folder there,
    since permission bits do not tell (root may write anywhere by them, yet not under /proc, a
    read-only mount or a full quota)."""
    parent = path if inside and path.is_dir() else path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputFolderError(
            f"{what} {path}: {parent} is a file, not a folder; choose another path"
        )
    probe = parent / f".exodyn-write-check-{uuid.uuid4().hex[:12]}"
    try:
        probe.mkdir()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutputFolderError(
            f"{what} {path}: cannot write in the folder {parent} ({reason}); choose another path"
        ) from None
    probe.rmdir()


def publish_folder(partial: Path, folder: Path, existing: bool, what: str) -> None:
    """Rename the written folder ``partial`` to ``folder`` (replacing it if ``existing``).

    When another process saved to ``folder`` at the same time, the first rename wins and this
    one raises :class:`OutputFolderError` (``partial`` removed, the other's folder kept)."""
    previous = folder.parent / f".{folder.name}.previous-{uuid.uuid4().hex[:12]}"
    moved = False
    try:
        if existing:
            try:
                folder.rename(previous)
                moved = True
            except FileNotFoundError:
                pass  # another save moved it away meanwhile; the rename below decides
        partial.rename(folder)
    except OSError as exc:
        shutil.rmtree(partial, ignore_errors=True)
        if moved:
            if folder.exists():  # the other save's folder took its place: drop the old one
                shutil.rmtree(previous, ignore_errors=True)
            else:
                previous.rename(folder)
        raise OutputFolderError(
            f"cannot save {what} to {folder}: another process saved there at the same time "
            f"and finished first ({exc.strerror or exc}); {what} was not saved"
        ) from exc
    if moved:
        shutil.rmtree(previous, ignore_errors=True)
