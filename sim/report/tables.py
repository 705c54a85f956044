"""The paper's table layout (Table 1) as text, Markdown and CSV, from metrics dicts.

A controller's entry may carry the ``"status"`` of its run (``complete``, ``diverged``,
``interrupted``, as the top-level ``metrics.json`` of compare and paper does); the row of a
run that did not complete is marked in every table (``FARC + C2 + L1 [diverged]``, and a
``status`` column in the CSV), so that its partial metrics are never read as a full run's."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from sim.report.paper_numbers import AXES, FORCE_KEYS, PAPER_CONTROLLER_ORDER, controller_label

__all__ = [
    "entry",
    "marked_label",
    "row_label",
    "format_value",
    "format_text_table",
    "format_markdown_table",
    "format_csv_table",
    "table_controllers",
]

_HEADINGS = {"max": "[F]_M (N)", "final": "[F]_F (N)", "l2": "L2[F] (N)", "u_max": "u_M (V)"}


def format_value(value: float | None, key: str = "l2") -> str:
    """Format one table entry: forces in compact e-notation with 3 significant digits
    (``2.41e-4``), voltages (``key == "u_max"``) of 0.1 V or more with 2 decimals (``16.15``,
    as the paper prints them; smaller ones as forces); ``n/a`` when missing."""
    if value is None or not math.isfinite(value):
        return "n/a"
    if key == "u_max" and abs(value) >= 0.1:
        return f"{value:.2f}"
    mantissa, exponent = f"{value:.2e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def entry(metrics: Mapping[str, Any] | None, controller: str, axis: str, key: str) -> float | None:
    """``metrics[controller][axis][key]`` as a float, or None when any level is missing."""
    try:
        value = metrics[controller][axis][key]  # type: ignore[index]
    except (KeyError, TypeError):
        return None
    return None if value is None else float(value)


def marked_label(controller: str, status: str | None = "complete") -> str:
    """The paper's label of ``controller``, with ``[status]`` when the run did not complete."""
    label = controller_label(controller)
    return label if status in (None, "complete") else f"{label} [{status}]"


def row_label(metrics: Mapping[str, Any], controller: str) -> str:
    """The row label of ``controller`` in a table of ``metrics`` (marked by its status)."""
    value = metrics.get(controller)
    status = value.get("status") if isinstance(value, Mapping) else None
    return marked_label(controller, status)


def _status(metrics: Mapping[str, Any], controller: str) -> str:
    value = metrics.get(controller)
    status = value.get("status") if isinstance(value, Mapping) else None
    return "complete" if status is None else str(status)


def table_controllers(metrics: Mapping[str, Any], order: Sequence[str] | None) -> list[str]:
    """Controllers of ``metrics`` in table order: those of ``order`` (default: the paper's row
    order) first, then the others as they come."""
    base = PAPER_CONTROLLER_ORDER if order is None else order
    names = [c for c in base if c in metrics]
    return names + [c for c in metrics if c not in names]


def format_text_table(
    metrics: Mapping[str, Any], *, title: str | None = None, order: Sequence[str] | None = None
) -> str:
    """The paper's Table 1 layout as fixed-width text: one row per axis and controller,
    columns [F]_M, [F]_F, L2[F] (N) and u_M (V)."""
    controllers = table_controllers(metrics, order)
    width = max([len("controller"), *(len(row_label(metrics, c)) for c in controllers)])
    lines = [title] if title else []
    lines.append(
        f"{'axis':<8}{'controller':<{width}}  "
        + "  ".join(f"{_HEADINGS[k]:>10}" for k in FORCE_KEYS)
    )
    for axis in AXES:
        for i, controller in enumerate(controllers):
            cells = "  ".join(
                f"{format_value(entry(metrics, controller, axis, k), k):>10}" for k in FORCE_KEYS
            )
            label = f"{axis} axis" if i == 0 else ""
            lines.append(f"{label:<8}{row_label(metrics, controller):<{width}}  {cells}")
    return "\n".join(lines)


def format_markdown_table(
    metrics: Mapping[str, Any],
    *,
    paper: Mapping[str, Any] | None = None,
    paper_text: Mapping[str, Any] | None = None,
    predictions: Mapping[str, Any] | None = None,
    order: Sequence[str] | None = None,
) -> str:
    """The paper's table layout in Markdown, optionally with the paper's numbers and the
    closed-form predictions beside ours.

    Args:
        metrics: Our metrics dict (controller -> axis -> key).
        paper: The paper's metrics dict for the same set (e.g. ``PAPER_TABLES["set1"]``); adds a
            "paper" column after each of ours.
        paper_text: The paper's numbers as printed (e.g. ``PAPER_TABLE_TEXT["set1"]``); shown
            instead of the formatted ``paper`` floats when given.
        predictions: Closed-form statistics (controller -> axis -> ``max``/``final``/``l2``);
            adds closed-form columns for [F]_M and L2[F].
        order: Row order of the controllers (default: the paper's).

    Returns:
        The table, one line per row, no trailing newline.
    """
    if paper_text is not None and paper is None:
        paper = {
            c: {a: {k: float(v) for k, v in d.items()} for a, d in by_axis.items()}
            for c, by_axis in paper_text.items()
        }
    controllers = table_controllers(metrics, order)
    if paper is not None:
        controllers += [c for c in paper if c not in controllers]
    header = ["axis", "controller"]
    for key in FORCE_KEYS:
        header.append(f"{_HEADINGS[key]} ours")
        if paper is not None:
            header.append("paper")
        if predictions is not None and key in ("max", "l2"):
            header.append("closed form")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for axis in AXES:
        for controller in controllers:
            row = [axis, row_label(metrics, controller)]
            for key in FORCE_KEYS:
                row.append(format_value(entry(metrics, controller, axis, key), key))
                if paper is not None:
                    printed = None
                    if paper_text is not None:
                        try:
                            printed = str(paper_text[controller][axis][key])
                        except KeyError:
                            printed = None
                    row.append(
                        printed
                        if printed is not None
                        else format_value(entry(paper, controller, axis, key), key)
                    )
                if predictions is not None and key in ("max", "l2"):
                    row.append(format_value(entry(predictions, controller, axis, key), key))
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def format_csv_table(metrics: Mapping[str, Any], *, order: Sequence[str] | None = None) -> str:
    """The table as CSV: ``axis,controller,F_max_N,F_final_N,F_l2_N,u_max_V,status``, one row
    per axis and controller, values in ``%.17g`` (empty when missing), ``status`` the run's
    (``complete`` when the entry has none); ends with a newline."""
    lines = ["axis,controller,F_max_N,F_final_N,F_l2_N,u_max_V,status"]
    for axis in AXES:
        for controller in table_controllers(metrics, order):
            cells = []
            for key in FORCE_KEYS:
                value = entry(metrics, controller, axis, key)
                cells.append("" if value is None else f"{value:.17g}")
            lines.append(",".join([axis, controller, *cells, _status(metrics, controller)]))
    return "\n".join(lines) + "\n"
