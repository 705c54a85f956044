r"""Tables, ratios, rankings and the reproduction report of the paper's Section 4.

Everything here works on plain metrics dicts, so it can be tested without running a
simulation. A *metrics dict* of one scenario maps a controller-set name to the public part of
:meth:`sim.results.metrics.Metrics.as_dict`::

    {"farc-c2-l1": {"x": {"max": ..., "final": ..., "l2": ..., "u_max": ...}, "y": {...}},
     "fsmc-c3-l1": {...}, ...}                                    # N, N, N, V

:data:`PAPER_TABLES` holds the paper's Tables 1-4 in that shape, and :data:`PAPER_TABLE_TEXT`
the same numbers as printed in the paper (``"5.8e-3"`` keeps its two significant digits).

The closed-form predictions of the high level (docs/design.md §6) are
:mod:`sim.analysis.closed_forms`'s, re-exported here.
"""

from __future__ import annotations

from sim.analysis.closed_forms import (
    closed_form_force,
    closed_form_prediction,
    closed_form_statistics,
    high_level_gains,
)
from sim.report.figures import plot_set_figure
from sim.report.paper_numbers import (
    AXES,
    EXPECTED_RANKING,
    FIGURE_NUMBERS,
    FORCE_KEYS,
    PAPER_CONTROLLER_ORDER,
    PAPER_SETS,
    PAPER_TABLE_TEXT,
    PAPER_TABLES,
    REFERENCE_CONTROLLER,
    TABLE_NUMBERS,
    controller_label,
)
from sim.report.rankings import (
    final_equals_peak_count,
    l2_ratios,
    ranking,
    ranking_holds,
    ranking_sentence,
)
from sim.report.reproduction import paper_report
from sim.report.tables import (
    format_csv_table,
    format_markdown_table,
    format_text_table,
    format_value,
    marked_label,
)

__all__ = [
    "AXES",
    "FORCE_KEYS",
    "PAPER_SETS",
    "PAPER_CONTROLLER_ORDER",
    "EXPECTED_RANKING",
    "REFERENCE_CONTROLLER",
    "TABLE_NUMBERS",
    "FIGURE_NUMBERS",
    "PAPER_TABLE_TEXT",
    "PAPER_TABLES",
    "controller_label",
    "marked_label",
    "format_value",
    "format_text_table",
    "format_markdown_table",
    "format_csv_table",
    "l2_ratios",
    "ranking",
    "ranking_holds",
    "ranking_sentence",
    "final_equals_peak_count",
    "high_level_gains",
    "closed_form_force",
    "closed_form_statistics",
    "closed_form_prediction",
    "paper_report",
    "plot_set_figure",
]
