"""``exodyn view RESULT_DIR [--html FILE]``: the 3-D view of a saved result (:mod:`sim.view`)."""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from pathlib import Path
from typing import Any

from sim.cli.errors import UsageError
from sim.cli.output import check_output_file
from sim.results.result import SimulationResult

__all__ = ["add_parser", "load_view", "view_command"]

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


def view_command(args: argparse.Namespace) -> int:
    """``exodyn view RESULT_DIR [--html FILE]``: the 3-D view of a saved result."""
    view = load_view()
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise UsageError(f"--speed must be > 0, got {args.speed}")
    if not (args.result / "meta.json").is_file():
        raise UsageError(f"{args.result} is not a saved exodyn result (no meta.json there)")
    result = SimulationResult.load(args.result)
    if args.html is not None:
        check_output_file(args.html, args.force)
        view.write_html(result, args.html, speed=args.speed)
        print(f"3-D replay: {args.html}")
        return 0
    view.view_live(result, speed=args.speed, open_browser=args.open)
    if sys.stdin is not None and sys.stdin.isatty():
        try:
            input("exodyn view: press Enter to close the 3-D view ")
        except (EOFError, KeyboardInterrupt):
            print(file=sys.stderr)
    return 0
