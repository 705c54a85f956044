"""The ``exodyn`` parser (one subparser per command module) and the entry point :func:`main`."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence

import exodyn
from exodyn.errors import ExodynError
from sim.cli import compare, optimise, paper, simulate, study, sweep, tune, view
from sim.cli.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE, error, note
from sim.runtime.shutdown import Terminated, exit_code_of, sigterm_as_interrupt

__all__ = ["COMMANDS", "COMMAND_NAMES", "build_parser", "main"]

#: The command modules, in the order ``exodyn --help`` lists them; each is named after its
#: command and has ``add_parser(sub)``.
COMMANDS = (simulate, compare, paper, tune, view, sweep, optimise, study)
COMMAND_NAMES: tuple[str, ...] = tuple(module.__name__.rsplit(".", 1)[1] for module in COMMANDS)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``exodyn``: each command's handler is its ``handler`` default."""
    parser = argparse.ArgumentParser(
        prog="exodyn",
        description="Simulation and three-level adaptive robust interaction-force control of an "
        "underactuated hydraulic stance-leg exoskeleton.",
        epilog="Exit codes: 0 success, 1 a run diverged, 2 usage error, 130 interrupted "
        "(Ctrl-C), 143 terminated (SIGTERM); an interrupted run is saved as status interrupted.",
    )
    parser.add_argument("--version", action="version", version=f"exodyn {exodyn.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _system_exit_code(exc: SystemExit) -> int:
    """The exit code argparse asked for (``--help``/``--version``: 0, a bad option: 2)."""
    code = exc.code
    if code is None:
        return EXIT_OK
    return code if isinstance(code, int) else EXIT_USAGE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``exodyn`` command line with ``argv`` (``sys.argv[1:]`` when None).

    Returns:
        The exit code (see :mod:`sim.cli.errors`); the ``exodyn`` script exits with it.
    """
    try:
        return _main(argv)
    except BrokenPipeError:
        # The reader went away (``exodyn ... | head``): stop quietly, as other tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILED


def _main(argv: Sequence[str] | None) -> int:
    """:func:`main` without the broken-pipe guard."""
    arguments = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(arguments)
    except SystemExit as exc:
        return _system_exit_code(exc)
    if getattr(args, "backend", "unset") is None:
        from sim.backends import default_backend

        args.backend = "python" if args.integrator == "radau" else default_backend()
    if getattr(args, "handler", None) is None:
        parser.print_usage(sys.stderr)
        *first, last = COMMAND_NAMES
        error("exodyn", f"choose a command: {', '.join(first)} or {last}")
        return EXIT_USAGE
    args.argv = arguments
    prog = f"exodyn {args.command}"
    formatwarning = warnings.formatwarning
    warnings.formatwarning = _one_line_warning(prog)
    try:
        with sigterm_as_interrupt():  # SIGTERM ends a run as Ctrl-C does (exit 143)
            return args.handler(args)
    except KeyboardInterrupt as exc:
        note(
            prog,
            "terminated (SIGTERM)" if isinstance(exc, Terminated) else "interrupted by the user",
        )
        return exit_code_of(exc)
    except (ExodynError, FileExistsError) as exc:
        error(prog, str(exc))
        return EXIT_USAGE
    finally:
        warnings.formatwarning = formatwarning


def _one_line_warning(prog: str):
    """A warning on the command line as one line, ``exodyn CMD: CATEGORY: MESSAGE`` (Python's
    default adds the file, the line and the source line)."""

    def format_warning(message, category, filename, lineno, line=None) -> str:
        return f"{prog}: {category.__name__}: {message}\n"

    return format_warning
