"""Where the benchmarks write (docs/benchmarks.md, "Output").

By default a folder outside the source tree, :func:`default_out` (``$TMPDIR/exodyn-benchmarks``),
so that a run never rewrites the tracked ``benchmarks/results/``; ``--out DIR`` names another
folder; ``--readme`` (the maintainers' refresh) writes the tracked results of the checkout the
command is run from (:func:`committed_results`) and refreshes README.md's Benchmarks table.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["checkout_root", "committed_results", "default_out", "json_default", "out_folder"]


def checkout_root() -> Path:
    """The checkout whose ``benchmarks/results/`` and README.md ``--readme`` writes: the one the
    command was started from (``EXODYN_BENCH_ROOT``, set by benchmarks/__main__.py when it
    re-runs itself), else the current directory if it is a checkout, else this package's
    parent."""
    env = os.environ.get("EXODYN_BENCH_ROOT")
    if env:
        return Path(env)
    cwd = Path.cwd()
    if (cwd / "benchmarks" / "__init__.py").is_file() and (cwd / "pyproject.toml").is_file():
        return cwd
    return Path(__file__).resolve().parents[1]


def committed_results() -> Path:
    """The tracked results folder of the checkout (``benchmarks/results``)."""
    return checkout_root() / "benchmarks" / "results"


def default_out() -> Path:
    """The default output folder, outside the source tree: ``$TMPDIR/exodyn-benchmarks``."""
    return Path(tempfile.gettempdir()) / "exodyn-benchmarks"


def out_folder(out: Path | None, readme: bool = False) -> Path:
    """``out`` if given, else the tracked results with ``readme``, else :func:`default_out`."""
    if out is not None:
        return out
    return committed_results() if readme else default_out()


def json_default(o: object) -> object:
    """``json.dumps(default=...)``: NumPy scalars and arrays as numbers, non-finite as null."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")
