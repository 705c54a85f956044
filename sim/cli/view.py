"""``exodyn view RESULT_DIR [--html FILE]``: the 3-D view of a saved result (:mod:`sim.view`)."""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sim.cli.errors import UsageError
from sim.cli.output import check_output_file
from sim.results.result import RESULT_FORMAT, SimulationResult

__all__ = [
    "add_parser",
    "check_replace_target",
    "load_view",
    "result_folder_of",
    "view_command",
    "wait_for_interrupt",
]

#: The 3-D view, imported only when a command needs it.
VIEW_MODULE = "sim.view"


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``view`` command to the subparsers ``sub``."""
    p = sub.add_parser(
        "view",
        help="show a saved result in 3-D: a live Meshcat scene, or a self-contained HTML replay",
        description="Replay a saved result (a folder written by --out) in 3-D: --html FILE "
        "writes one self-contained HTML file that plays offline; without it a Meshcat server "
        "on 127.0.0.1 plays the run live (open the printed URL).",
    )
    p.add_argument("result", type=Path, metavar="RESULT_DIR", help="a saved result folder")
    p.add_argument("--html", type=Path, metavar="FILE", default=None, help="write an HTML replay")
    p.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="replay speed (default: 1, real time)"
    )
    p.add_argument("--open", action="store_true", help="open a browser on the live scene")
    p.add_argument("--force", action="store_true", help="replace an existing HTML file")
    p.set_defaults(handler=view_command)


def load_view() -> Any:
    """Import :mod:`sim.view`; a third-party package it needs that is missing (meshcat, ...)
    is a clear :class:`UsageError`."""
    try:
        return importlib.import_module(VIEW_MODULE)
    except ModuleNotFoundError as exc:
        raise UsageError(
            f"--view and --html need the package {exc.name!r}, which is not installed ({exc})"
        ) from None


def result_folder_of(path: Path) -> Path | None:
    """The saved result folder (a ``meta.json`` of format :data:`RESULT_FORMAT`) that
    ``path`` lies in, or None."""
    import json

    for folder in Path(path).absolute().parents:
        marker = folder / "meta.json"
        if marker.is_file():
            try:
                doc = json.loads(marker.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError):
                continue
            if isinstance(doc, dict) and doc.get("format") == RESULT_FORMAT:
                return folder
    return None


def check_replace_target(
    path: Path, force: bool, option: str, result_folder: Path | None = None
) -> None:
    """Raise :class:`UsageError` unless the output file ``path`` of ``option`` may be
    written: ``--force`` replaces only a regular file, never a device, socket or FIFO, and no
    output file goes inside a saved result folder (nor inside ``result_folder``, the folder
    this command saves), whose files are exodyn's own."""
    path = Path(path)
    if path.exists() and not path.is_dir() and not path.is_file():
        raise UsageError(
            f"{option} {path}: not a regular file (a device, socket or FIFO); it is never "
            f"replaced, even with --force; choose another file"
        )
    inside = result_folder_of(path)
    if inside is None and result_folder is not None:
        out = Path(result_folder).absolute()
        if out in Path(path).absolute().parents:
            inside = out
    if inside is not None:
        raise UsageError(
            f"{option} {path}: inside the saved result folder {inside}, whose files are "
            f"exodyn's own; write it elsewhere"
        )


def wait_for_interrupt(prog: str, sleep: Callable[[float], None] | None = None) -> None:
    """Keep the process (and the 3-D scene it serves) alive until Ctrl-C (``sleep``: the
    wait, default :func:`time.sleep`)."""
    sleep = time.sleep if sleep is None else sleep
    print(f"{prog}: the 3-D view stays open; press Ctrl-C to close it", flush=True)
    try:
        while True:
            sleep(3600.0)
    except KeyboardInterrupt:
        print(file=sys.stderr)


def view_command(args: argparse.Namespace) -> int:
    """``exodyn view RESULT_DIR [--html FILE]``: the 3-D view of a saved result."""
    view = load_view()
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise UsageError(f"--speed must be > 0, got {args.speed}")
    if not (args.result / "meta.json").is_file():
        raise UsageError(f"{args.result} is not a saved exodyn result (no meta.json there)")
    if args.html is not None:
        check_replace_target(args.html, args.force, "--html")
        check_output_file(args.html, args.force)
    try:
        result = SimulationResult.load(args.result)
    except FileNotFoundError as exc:
        raise UsageError(str(exc)) from None
    if args.html is not None:
        view.write_html(result, args.html, speed=args.speed)
        print(f"3-D replay: {args.html}")
        return 0
    view.view_live(result, speed=args.speed, open_browser=args.open)
    wait_for_interrupt("exodyn view")
    return 0
