"""Ratios of L2[F] between controller sets and the paper's ranking of them."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from sim.report.paper_numbers import AXES, EXPECTED_RANKING, REFERENCE_CONTROLLER, controller_label
from sim.report.tables import entry, format_value

__all__ = [
    "l2_ratios",
    "ranking",
    "ranking_holds",
    "ranking_sentence",
    "final_equals_peak_count",
    "verdict",
]


def l2_ratios(
    metrics: Mapping[str, Any], *, reference: str = REFERENCE_CONTROLLER, key: str = "l2"
) -> dict[str, dict[str, float | None]]:
    """Ratio of each controller's ``key`` (default L2[F]) to the reference controller's, per
    axis: ``{axis: {controller: value / reference_value}}`` for every controller but the
    reference; None where a value is missing or the reference is 0."""
    out: dict[str, dict[str, float | None]] = {}
    for axis in AXES:
        ref = entry(metrics, reference, axis, key)
        out[axis] = {}
        for controller in metrics:
            if controller == reference:
                continue
            value = entry(metrics, controller, axis, key)
            ok = value is not None and ref is not None and ref != 0.0 and math.isfinite(ref)
            out[axis][controller] = value / ref if ok else None  # type: ignore[operator]
    return out


def ranking(metrics: Mapping[str, Any], axis: str, *, key: str = "l2") -> list[str]:
    """Controllers with a finite ``key`` on ``axis``, smallest first (ties keep dict order)."""
    values = [
        (value, i, controller)
        for i, controller in enumerate(metrics)
        if (value := entry(metrics, controller, axis, key)) is not None and math.isfinite(value)
    ]
    return [controller for _, _, controller in sorted(values)]


def ranking_holds(
    metrics: Mapping[str, Any],
    axis: str,
    *,
    order: Sequence[str] = EXPECTED_RANKING,
    key: str = "l2",
) -> bool | None:
    """Whether ``key`` (default L2[F]) on ``axis`` is strictly increasing along ``order``
    (default FARC+C2+L1 < FSMC+C3+L1 < FARC+C1+L1); None when a value is missing."""
    values = [entry(metrics, controller, axis, key) for controller in order]
    if any(v is None or not math.isfinite(v) for v in values):
        return None
    return all(a < b for a, b in zip(values[:-1], values[1:], strict=True))  # type: ignore[operator]


def verdict(holds: bool | None) -> str:
    """Words for a :func:`ranking_holds` answer."""
    return {True: "holds", False: "does not hold", None: "cannot be checked (missing runs)"}[holds]


def ranking_sentence(
    metrics: Mapping[str, Any],
    axis: str,
    *,
    paper: Mapping[str, Any] | None = None,
    order: Sequence[str] = EXPECTED_RANKING,
    key: str = "l2",
) -> str:
    """One line saying whether the ranking holds on ``axis``, with the numbers, e.g.
    ``"x axis: ranking FARC + C2 + L1 < FSMC + C3 + L1 < FARC + C1 + L1 in L2[F] holds
    (1.66e-4 < 5.54e-4 < 5.80e-3 N); paper: holds"``."""
    values = " < ".join(format_value(entry(metrics, c, axis, key), key) for c in order)
    chain = " < ".join(controller_label(c) for c in order)
    text = (
        f"{axis} axis: ranking {chain} in L2[F] "
        f"{verdict(ranking_holds(metrics, axis, order=order, key=key))} ({values} N)"
    )
    if paper is not None:
        text += f"; paper: {verdict(ranking_holds(paper, axis, order=order, key=key))}"
    actual = ranking(metrics, axis, key=key)
    if ranking_holds(metrics, axis, order=order, key=key) is False and actual:
        text += "; ours: " + " < ".join(controller_label(c) for c in actual)
    return text


def final_equals_peak_count(metrics: Mapping[str, Any], *, rtol: float = 1e-2) -> tuple[int, int]:
    """How many (controller, axis) rows have [F]_F equal to [F]_M within ``rtol``, and how many
    rows have both: ``(equal, rows)``."""
    equal = rows = 0
    for controller in metrics:
        for axis in AXES:
            peak = entry(metrics, controller, axis, "max")
            final = entry(metrics, controller, axis, "final")
            if peak is None or final is None:
                continue
            rows += 1
            if abs(final - peak) <= rtol * max(abs(peak), abs(final)):
                equal += 1
    return equal, rows
