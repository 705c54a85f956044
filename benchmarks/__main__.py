"""``python -m benchmarks [--quick] [--out DIR] [--cpu N] [--readme]`` (also installed as
``exodyn-bench``): see docs/benchmarks.md.

Run from a checkout after a regular ``pip install .``, ``python -m benchmarks`` would import the
checkout's source packages (the current directory comes first on ``sys.path``), whose ``exodyn/``
has no compiled extension. :func:`main` detects that and re-runs itself with ``python -P``
(Python 3.11: the current directory is not put on ``sys.path``), so the installed packages are
measured; the results still go to the checkout's ``benchmarks/results/``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

#: Set in the re-run: the checkout the command was started from (results and README go there).
ROOT_ENV = "EXODYN_BENCH_ROOT"


def _shadowed() -> bool:
    """True if ``exodyn`` would come from a source tree whose extension cannot be imported."""
    if sys.flags.safe_path or os.environ.get(ROOT_ENV):
        return False
    try:
        import exodyn._native  # noqa: F401
    except ImportError:
        import exodyn

        src = Path(exodyn.__file__).resolve().parent
        return Path.cwd().resolve() in (src.parent, *src.parents)
    return False


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m benchmarks`` and ``exodyn-bench``."""
    args = sys.argv[1:] if argv is None else list(argv)
    if _shadowed():
        env = dict(os.environ, **{ROOT_ENV: str(Path.cwd().resolve())})
        cmd = [sys.executable, "-P", "-m", "benchmarks", *args]
        print(
            "benchmarks: the current directory shadows the installed exodyn (a source tree "
            "without the compiled extension); re-running with python -P",
            file=sys.stderr,
            flush=True,
        )
        os.execve(sys.executable, cmd, env)
    from benchmarks import run

    return run(args)


if __name__ == "__main__":
    sys.exit(main())
