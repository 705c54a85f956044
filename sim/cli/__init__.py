"""Command line of exodyn: ``exodyn simulate | compare | paper | tune | view | sweep | optimise |
study``.

One module per command, named after it; the options several commands share are defined once in
:mod:`sim.cli.options`.

==========  ====================================================================================
simulate    one run (default: Set 1, FARC + C2 + L1, the paper's interface); prints the metrics
            table; ``--out DIR`` saves the result (see :mod:`sim.results.result`), ``--plot`` draws it
            (:mod:`sim.cli.simulate`)
compare     the paper's three controller sets on one scenario: Table 1 layout on screen, and with
            ``--out DIR``: ``metrics.json``, ``table.md``, ``table.csv``, ``figure.png``
            (Figure 4 analogue), ``run.json`` and one saved run per controller in ``DIR/<name>/``
            (:mod:`sim.cli.compare`)
paper       Sets 1-4 x the three controller sets into one folder: ``report.md`` (the paper's
            numbers beside ours, ratios, rankings, closed forms), ``table1..4.md/.csv``,
            ``figure4..7.png``, ``metrics.json``, ``predictions.json``, ``paper_tables.json``,
            ``run.json`` and the runs in ``DIR/<set>/<controller>/`` (:mod:`sim.cli.paper`)
tune        the gain rule of Eq. (34), with the paper's inputs or this leg's bounds
            (:mod:`sim.cli.tune`)
view        a saved result in 3-D: a live Meshcat scene, or a self-contained HTML replay
            (:mod:`sim.cli.view`)
sweep       a parameter sweep or Monte Carlo study from a spec, on Dask distributed or in
            process: ``runs.csv``, ``runs.parquet``, ``summary.md``, figures; ``--resume``
            (:mod:`sim.cli.sweep`, :mod:`sim.batch.sweep`)
optimise    CMA-ES over the gain rule's design inputs: ``gains.toml``, ``history.csv``,
            ``convergence.png`` (:mod:`sim.cli.optimise`, :mod:`sim.batch.optimise`)
study       ``study layers``: every controller set under the ladder ideal -> realistic plant and
            sensors, the slowest clean spool of each, ``report.md`` (:mod:`sim.cli.study`)
==========  ====================================================================================

The parser and the entry point are in :mod:`sim.cli.main`, the runs in :mod:`sim.cli.runs`, the
output folders in :mod:`sim.cli.output`.

Exit codes: 0 success; 1 a run diverged (its partial result is saved with ``--out``); 2 a usage
error (bad name, bad value, output folder in the way; one line on stderr, no traceback); 130
interrupted with Ctrl-C (what was computed is saved with ``--out``).

An output folder is never overwritten without ``--force``, and even with it only a folder that
holds earlier exodyn output is replaced. Folders are written next to their destination and
renamed into place at the end, so a crash leaves the previous folder (or none), never a
half-written one.
"""

from __future__ import annotations

from sim.cli.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, UsageError
from sim.cli.main import build_parser, main
from sim.cli.options import BACKENDS, INTEGRATORS
from sim.cli.output import RUN_MARKER, check_output_folder
from sim.cli.runs import RunOutcome, RunSpec, run_one
from sim.cli.simulate import DEFAULT_PLOT_FILE as DEFAULT_PLOT_FILE  # importable, as before

__all__ = [
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_USAGE",
    "EXIT_INTERRUPTED",
    "BACKENDS",
    "INTEGRATORS",
    "RUN_MARKER",
    "RunSpec",
    "RunOutcome",
    "UsageError",
    "build_parser",
    "check_output_folder",
    "main",
    "run_one",
]
