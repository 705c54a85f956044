"""The Markdown report of a reproduction of the paper's Section 4 (``exodyn paper``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sim.report.paper_numbers import (
    AXES,
    FIGURE_NUMBERS,
    PAPER_CONTROLLER_ORDER,
    PAPER_SETS,
    PAPER_TABLE_TEXT,
    PAPER_TABLES,
    REFERENCE_CONTROLLER,
    SET_TITLES,
    TABLE_NUMBERS,
    controller_label,
)
from sim.report.rankings import (
    final_equals_peak_count,
    l2_ratios,
    ranking_holds,
    ranking_sentence,
    verdict,
)
from sim.report.tables import entry, format_markdown_table, format_value

__all__ = [
    "paper_report",
]


def _ratio_table(
    metrics: Mapping[str, Any], paper: Mapping[str, Any] | None, reference: str
) -> list[str]:
    """Markdown lines of the L2[F] ratios to ``reference``, ours beside the paper's."""
    ours = l2_ratios(metrics, reference=reference)
    theirs = l2_ratios(paper, reference=reference) if paper is not None else None
    others = [c for c in PAPER_CONTROLLER_ORDER if c != reference and (c in metrics)]
    others += [c for c in metrics if c != reference and c not in others]
    if not others:
        return []
    header = ["axis"]
    for c in others:
        header.append(f"L2 {controller_label(c)} / {controller_label(reference)} ours")
        if theirs is not None:
            header.append("paper")
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for axis in AXES:
        row = [axis]
        for c in others:
            value = ours[axis].get(c)
            row.append("n/a" if value is None else f"{value:.3g}")
            if theirs is not None:
                value = theirs[axis].get(c)
                row.append("n/a" if value is None else f"{value:.3g}")
        lines.append("| " + " | ".join(row) + " |")
    return lines


def _closed_form_lines(
    metrics: Mapping[str, Any], predictions: Mapping[str, Any] | None
) -> list[str]:
    """Markdown bullets comparing the simulated C2/C3 L2[F] with the closed forms."""
    if not predictions:
        return []
    lines = []
    for controller in ("farc-c2-l1", "fsmc-c3-l1"):
        for axis in AXES:
            ours = entry(metrics, controller, axis, "l2")
            pred = entry(predictions, controller, axis, "l2")
            if ours is None or pred is None or pred == 0.0:
                continue
            lines.append(
                f"- {controller_label(controller)}, {axis} axis: simulated L2[F] "
                f"{format_value(ours)} N, closed form {format_value(pred)} N "
                f"(simulated / closed form = {ours / pred:.4f})"
            )
    return lines


def paper_report(
    ours: Mapping[str, Mapping[str, Any]],
    *,
    predictions: Mapping[str, Mapping[str, Any]] | None = None,
    info: Mapping[str, Any] | None = None,
    statuses: Mapping[str, Mapping[str, str]] | None = None,
    figures: Mapping[str, str] | None = None,
    tables: Mapping[str, str] | None = None,
) -> str:
    """The Markdown report of a reproduction of the paper's Section 4.

    Args:
        ours: Our metrics dict per set: ``{set: {controller: {axis: {key: value}}}}``.
        predictions: Closed-form statistics per set, same nesting (keys max, final, l2).
        info: Run settings shown at the top, e.g. ``{"duration": 10.0, "interface": "paper",
            "backend": "python", "integrator": "rk4", "exodyn": "0.1.0"}``; ``duration`` (s) and
            ``interface`` also select the caveats printed.
        statuses: ``{set: {controller: "complete" | "diverged: ..." | ...}}``; runs whose status
            is not "complete" are listed.
        figures: ``{set: file name}`` of each set's figure, linked from its section.
        tables: ``{set: file name}`` of each set's CSV table, linked from its section.

    Returns:
        The report text, ending with a newline.
    """
    info = dict(info or {})
    predictions = predictions or {}
    statuses = statuses or {}
    figures = figures or {}
    tables = tables or {}
    sets = [s for s in PAPER_SETS if s in ours] + [s for s in ours if s not in PAPER_SETS]
    out = ["# Reproduction of the paper's Section 4 (Tables 1-4, Figures 4-7)", ""]
    out.append(
        "Each set is run with the paper's three controller sets; the paper's numbers are printed "
        "beside ours as the paper prints them. [F]_M = max |F|, [F]_F = |F(T)|, "
        "L2[F] = sqrt((1/T) ∫ F² dt) (N), u_M = max |u| (V; x row: knee valve, y row: hip valve)."
    )
    out.append("")
    if info:
        out.append("| setting | value |")
        out.append("|---|---|")
        for key, value in info.items():
            shown = f"{value:g} s" if key == "duration" and isinstance(value, float) else value
            out.append(f"| {key} | {shown} |")
        out.append("")

    out += ["## Notes", ""]
    duration = info.get("duration")
    if isinstance(duration, int | float) and abs(float(duration) - 10.0) > 1e-9:
        out.append(
            f"- **Horizon.** These runs last T = {float(duration):g} s; the comparison with the "
            "paper is made at T = 10 s (docs/design.md §6), the horizon at which the closed forms "
            "give the paper's L2 values. Peaks, final values and L2 norms over a different "
            "horizon are not comparable with the paper's; the closed forms below are computed "
            "over the same T as the runs, so simulated against closed form still compares."
        )
    interface = info.get("interface")
    if interface is not None and interface != "paper":
        out.append(
            f"- **Interface.** The `{interface}` interface is not the paper's K = 1 N/m: forces "
            "scale with the stiffness and are not comparable in magnitude with the paper's; the "
            "ratios and the ranking still are."
        )
    paper_equal = paper_rows = 0
    for s in sets:
        if s in PAPER_TABLES:
            e, r = final_equals_peak_count(PAPER_TABLES[s], rtol=1e-12)
            paper_equal, paper_rows = paper_equal + e, paper_rows + r
    our_equal = our_rows = 0
    for s in sets:
        e, r = final_equals_peak_count(ours[s])
        our_equal, our_rows = our_equal + e, our_rows + r
    out.append(
        f"- **[F]_F = [F]_M is not reproducible.** The paper prints a final value equal to the "
        f"peak in {paper_equal} of its {paper_rows} rows here (every C2 and C3 row among them). "
        "A sinusoidal "
        "steady state does not end at its peak: the closed forms give, at T = 10 s, "
        "[F]_F = 2.29e-4 N against [F]_M = 2.41e-4 N for FARC + C2 + L1 and 6.13e-5 N against "
        "7.83e-4 N for FSMC + C3 + L1. The paper's final values look like a reporting artefact "
        f"(docs/design.md §6); ours are |F(T)| (equal to the peak within 1% in {our_equal} of "
        f"{our_rows} rows)."
    )
    out.append(
        "- **Closed forms.** With ideal sensors and fast inner loops the back follows the "
        "inferred intent (x_e = x_m) and the high level alone sets the force: "
        "FARC F = K s² x_h / (s² + K K1 s + K Γ1), FSMC F = K s x_h / (s + K K1) (with the "
        "interface damper B of Set 4: F = (K + B s) s² x_h / ((1 + B K1) s² + (K K1 + B Γ1) s "
        "+ K Γ1) and (K + B s) s x_h / ((1 + B K1) s + K K1)). They are computed with "
        "scipy.signal.lsim on each run's x_h and the gains the run used. They hold for C2 and "
        "C3; for C1 they give only the high level's share (the PID's tracking error adds to it)."
    )
    out.append(
        "- **C1.** The paper's PID gains were tuned by Ziegler-Nichols on its own plant; ours "
        "are tuned the same way on this plant (docs/design.md §5), so the C1 rows' y axis, peaks "
        "and u_M are not expected to match the paper's. The C1 row's x-axis L2 is expected near "
        "the closed form (5.57e-3 N at T = 10 s)."
    )
    out.append("")

    failed = [
        f"- {s} {controller_label(c)}: {status}"
        for s in sets
        for c, status in statuses.get(s, {}).items()
        if status != "complete"
    ]
    if failed:
        out += ["## Runs that did not complete", "", *failed, ""]

    for s in sets:
        number = TABLE_NUMBERS.get(s)
        figure_number = FIGURE_NUMBERS.get(s)
        title = SET_TITLES.get(s, s)
        heading = f"## {title}"
        if number is not None:
            heading += f" (Table {number}, Figure {figure_number})"
        out += [heading, ""]
        paper = PAPER_TABLES.get(s)
        out.append(
            format_markdown_table(
                ours[s],
                paper_text=PAPER_TABLE_TEXT.get(s),
                predictions=predictions.get(s),
            )
        )
        out.append("")
        if s in tables:
            out += [f"CSV: [{tables[s]}]({tables[s]})", ""]
        ratio_lines = _ratio_table(ours[s], paper, REFERENCE_CONTROLLER)
        if ratio_lines:
            out += ["Ratios of L2[F] to FARC + C2 + L1:", "", *ratio_lines, ""]
        out += ["Ranking:", ""]
        for axis in AXES:
            out.append("- " + ranking_sentence(ours[s], axis, paper=paper))
        out.append("")
        closed = _closed_form_lines(ours[s], predictions.get(s))
        if closed:
            out += ["Simulated against closed form:", "", *closed, ""]
        if s in figures:
            label = f"Figure {figure_number} analogue" if figure_number else "figure"
            out += [f"![{label}]({figures[s]})", ""]

    out += ["## Summary: does FARC + C2 + L1 < FSMC + C3 + L1 < FARC + C1 + L1 hold in L2[F]?", ""]
    out.append("| set | axis | ours | paper |")
    out.append("|---|---|---|---|")
    for s in sets:
        paper = PAPER_TABLES.get(s)
        for axis in AXES:
            theirs = verdict(ranking_holds(paper, axis)) if paper is not None else "n/a"
            out.append(f"| {s} | {axis} | {verdict(ranking_holds(ours[s], axis))} | {theirs} |")
    out.append("")
    return "\n".join(out)
