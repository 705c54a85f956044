"""Exit codes of ``exodyn``, the usage error, and the one-line messages on stderr.

Exit codes: 0 success; 1 a run diverged (its partial result is saved with ``--out``); 2 a usage
error (bad name, bad value, output folder in the way; one line on stderr, no traceback); 130
interrupted with Ctrl-C, 143 stopped by SIGTERM (``kill``): both end a run as Ctrl-C does, what
was computed is saved with ``--out`` (status ``interrupted``).
"""

from __future__ import annotations

import sys

from exodyn.errors import ExodynError

__all__ = [
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_USAGE",
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
    "UsageError",
    "error",
    "note",
]

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143  # 128 + SIGTERM


class UsageError(ExodynError):
    """A problem with the command line or the file system that the user can fix (exit code 2)."""


def error(prog: str, message: str) -> None:
    """Print ``prog: error: message`` on stderr (argparse's style)."""
    print(f"{prog}: error: {message}", file=sys.stderr)


def note(prog: str, message: str) -> None:
    """Print ``prog: message`` on stderr."""
    print(f"{prog}: {message}", file=sys.stderr)
