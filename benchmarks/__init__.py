"""Benchmarks of exodyn: the cost of each piece of the dynamics and of the step loop, the native
(C++) backend against the Python reference side by side in one run, and how Pinocchio's
rigid-body algorithms scale with the degrees of freedom.

Run ``python -m benchmarks`` (about 5 minutes: it includes one full 20 s Python run) or
``python -m benchmarks --quick`` (about a minute; the full runs are 2 s long); installed with
the package as ``exodyn-bench`` too. Results go to ``latest.md`` and ``latest.json`` in
``--out DIR`` (default ``$TMPDIR/exodyn-benchmarks``, outside the source tree); ``--readme``
writes the checkout's tracked ``benchmarks/results/`` and refreshes the targets table at the
end of README.md. ``python -m benchmarks.accuracy`` compares the ``rk45`` integrator with
``rk4`` on every scenario; ``python -m benchmarks.costs`` measures a setup's build time and a
sweep's core use. Not part of the tests: these machines are shared and noisy, so speed is
reported as ratios measured side by side in one process, never asserted. See
docs/benchmarks.md.
"""

from __future__ import annotations

import os

# The step loop is single-threaded. OpenBLAS's worker threads spin for a while after every
# NumPy call; on a pinned core they would compete with the measurement. Set before NumPy is
# imported (python -m benchmarks imports this package first); an explicit setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__all__ = ["run"]


def run(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m benchmarks`` (see :mod:`benchmarks.suite`)."""
    from .suite import main

    return main(argv)
