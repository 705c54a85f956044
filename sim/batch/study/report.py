"""The layer study's report (``exodyn study layers``, :mod:`sim.batch.study`): spreads of L2[F]
across levels, ratios to the high level's closed form, the tables, the report's prose and the
figure, from the study's plain ``metrics.json`` dicts."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from arc.controller_set import parse_controller_name
from sim.analysis.closed_forms import AXES
from sim.batch.study.ladder import (
    CLOSED_FORM_TOLERANCE,
    CONDITION_LABELS,
    CONDITIONS,
    PAPER_RANKING,
    SATURATION_FRACTION,
    is_clean,
    run_word,
)
from sim.report.paper_numbers import controller_label
from sim.report.rankings import ranking_holds
from sim.report.tables import format_value

if TYPE_CHECKING:
    from sim.batch.study import StudyResult

__all__ = [
    "closed_form_ratios",
    "layer_spreads",
    "layers_report",
    "layers_table",
    "plot_study",
    "study_report",
    "study_table",
    "too_short_for_findings",
]


def _l2(metrics: Mapping[str, Any], controller: str, axis: str, clean_only: bool) -> float | None:
    rec = metrics.get(controller)
    if not rec or rec.get(axis) is None:
        return None
    if clean_only and not is_clean(rec):
        return None
    v = rec[axis].get("l2")
    return float(v) if v is not None and math.isfinite(v) and v > 0 else None


def _spread(values: Iterable[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    if len(vals) < 2:
        return None
    return max(vals) / min(vals)


def layer_spreads(condition_metrics: Mapping[str, Any], axis: str) -> dict[str, Any]:
    """Spreads of L2[F] (max / min over clean runs) on ``axis`` under one condition:
    ``{"middle": {high: spread over C1..C3}, "middle_c2_c3": {high: C2 vs C3},
    "high": {middle: spread over FARC, FSMC}}`` (None where fewer than two clean runs)."""
    highs = sorted({parse_controller_name(c)[0] for c in condition_metrics})
    mids = sorted({parse_controller_name(c)[1] for c in condition_metrics})
    name = {parse_controller_name(c)[:2]: c for c in condition_metrics}

    def l2(h: str, m: str) -> float | None:
        c = name.get((h, m))
        return None if c is None else _l2(condition_metrics, c, axis, True)

    return {
        "middle": {h: _spread(l2(h, m) for m in mids) for h in highs},
        "middle_c2_c3": {h: _spread(l2(h, m) for m in ("c2", "c3")) for h in highs},
        "high": {m: _spread(l2(h, m) for h in highs) for m in mids},
    }


def _mark(rec: Mapping[str, Any] | None) -> str:
    word = run_word(rec)
    return {"complete": "", "saturated": " (sat.)", "diverged": " (div.)"}.get(word, f" ({word})")


def study_table(metrics: Mapping[str, Any], controllers: Sequence[str] | None = None) -> str:
    """Markdown tables of L2[F] (N) per controller (rows) and condition (columns), x then y;
    ``(sat.)`` marks a saturated run, ``(div.)`` a diverged one (L2 of the part computed)."""
    conds = [c for c in CONDITIONS if c in metrics] + [c for c in metrics if c not in CONDITIONS]
    ctrls = list(controllers or next(iter(metrics.values()), {}).keys())
    out = []
    for axis in AXES:
        out.append(f"L2[F] on the {axis} axis, N\n")
        out.append("| controller | " + " | ".join(CONDITION_LABELS.get(c, c) for c in conds) + " |")
        out.append("|---|" + "---|" * len(conds))
        for ctrl in ctrls:
            cells = []
            for cond in conds:
                rec = metrics[cond].get(ctrl)
                v = None if rec is None or rec.get(axis) is None else rec[axis].get("l2")
                cells.append(format_value(v) + _mark(rec))
            out.append(f"| {controller_label(ctrl)} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def _fmt_spread(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4g}x"


def closed_form_ratios(condition_metrics: Mapping[str, Any], axis: str) -> dict[str, float | None]:
    """L2[F] of each run over the L2[F] the high level alone predicts (x_e = x_m, docs/design.md §6) on ``axis``: 1 when the middle and low levels add nothing to the force."""
    out: dict[str, float | None] = {}
    for c, rec in condition_metrics.items():
        v = _l2(condition_metrics, c, axis, False)
        cf = (rec.get("closed_form") or {}).get(axis) or {}
        ref = cf.get("l2")
        out[c] = v / ref if v is not None and ref else None
    return out


def _bandwidth_by_level(bandwidths: Sequence[Mapping[str, Any]]) -> str:
    # which level the spool requirement depends on: max / min of the slowest clean spool over
    # the middle levels under one high level, and over the high levels under one middle level
    found = {
        parse_controller_name(b["controller"])[:2]: b["lowest_clean"]
        for b in bandwidths
        if b.get("lowest_clean") is not None
    }
    highs = sorted({h for h, _ in found})
    mids = sorted({m for _, m in found})
    by_mid = {h: _spread(found.get((h, m)) for m in mids) for h in highs}
    by_high = {m: _spread(found.get((h, m)) for h in highs) for m in mids}
    mid_hz = ", ".join(
        f"{m.upper()} "
        + "/".join(f"{found[(h, m)] / (2 * math.pi):.0f}" for h in highs if (h, m) in found)
        + " Hz"
        for m in mids
    )
    text = (
        "Spread of the slowest clean spool across middle levels: "
        + ", ".join(f"{h.upper()} {_fmt_spread(v)}" for h, v in by_mid.items())
        + "; across high levels: "
        + ", ".join(f"{m.upper()} {_fmt_spread(v)}" for m, v in by_high.items())
        + f" (by middle level, {'/'.join(h.upper() for h in highs)}: {mid_hz})."
    )
    mid_vals = [v for v in by_mid.values() if v is not None]
    high_vals = [v for v in by_high.values() if v is not None]
    if mid_vals and high_vals:
        which = "middle" if max(mid_vals) > max(high_vals) else "high"
        text += f" The spool the loops need depends on the **{which} level**."
    return text


def too_short_for_findings(settings: Mapping[str, Any] | None) -> str:
    """Why the study's runs are too short for its findings, or ``""``.

    The findings compare L2[F] of whole runs: which level sets the force, the paper's ranking
    and whether a spool is clean. Over less than one period of the wearer's motion
    (``settings["findings_minimum_duration"]``, 2 pi / omega_h, 4 s for the packaged sets)
    L2[F] measures only the start of the motion, where the force grows from zero with the
    motion and every controller set's force is close to the high level's closed form, so the
    verdicts would say nothing about the controllers."""
    if not settings:
        return ""
    duration = settings.get("duration")
    minimum = settings.get("findings_minimum_duration")
    if duration is None or minimum is None or duration >= minimum:
        return ""
    return (
        f"The runs last {duration:g} s, less than one period of the wearer's motion "
        f"({minimum:.4g} s, 2 pi / omega_h): L2[F] over them measures the start of the motion "
        f"only, where every controller set's force grows from zero close to the high level's "
        f"closed form. The tables give the numbers; which level sets the force, the paper's "
        f"ranking and the clean spools are not judged. Run with --duration {minimum:.4g} or "
        f"longer for them."
    )


def study_report(
    metrics: Mapping[str, Any],
    bandwidths: Sequence[Mapping[str, Any]] | None = None,
    linear: Mapping[str, Any] | None = None,
    settings: Mapping[str, Any] | None = None,
    interruption: str = "",
) -> str:
    """The report: from the numbers, which level sets the force under which condition, where
    the paper's ranking C2 < C3 < C1 holds or breaks, and the spool bandwidth each controller
    set needs beside the linear estimate. ``interruption`` (what an interruption left) heads it,
    and then no finding is drawn from the partial ladder."""
    lines = ["# Which control layer sets the interaction force", ""]
    if interruption:
        lines += [f"**{interruption}** No finding is drawn from a partial ladder.", ""]
    if settings:
        lines.append(", ".join(f"{k} {v}" for k, v in settings.items() if v is not None) + ".")
        lines.append("")
    short = too_short_for_findings(settings)
    if short:
        lines += [f"**No findings.** {short}", ""]
    short = short or interruption
    lines += [
        "Two measures, both from L2[F]. *Closed-form ratio*: a run's L2[F] over the L2[F] the "
        "high level alone predicts with x_e = x_m (docs/design.md §6) from the same human motion "
        f"and the run's own high-level gains; within {100 * CLOSED_FORM_TOLERANCE:g} % of 1 the "
        "high level sets the force, above it the middle and low levels add their tracking "
        "error. *Spread*: max / min of L2[F] over clean runs, across the middle levels under one "
        "high level (C1 runs with the paper's own high-level gains, so C2 vs C3, with the same "
        "gains, is the clean comparison) and across the high levels under one middle level. A "
        "run that is not clean (saturated or diverged) is left out and named.",
        "",
        "## Which level sets the force",
        "",
    ]
    for cond in [c for c in CONDITIONS if c in metrics]:
        cm = metrics[cond]
        bad = [f"{controller_label(c)} {run_word(r)}" for c, r in cm.items() if not is_clean(r)]
        clean = [c for c, r in cm.items() if is_clean(r)]
        parts = []
        high_sets: set[str] = set(clean)
        excess: dict[str, float] = {}
        for axis in AXES:
            ratios = closed_form_ratios(cm, axis)
            for c in clean:
                r = ratios.get(c)
                if r is None:
                    high_sets.discard(c)
                elif abs(r - 1.0) > CLOSED_FORM_TOLERANCE:
                    high_sets.discard(c)
                    excess[c] = max(excess.get(c, 0.0), r)
            s = layer_spreads(cm, axis)
            parts.append(
                f"{axis}: L2[F] / closed form "
                + ", ".join(
                    f"{controller_label(c)} {ratios[c]:.4f}" for c in clean if ratios.get(c)
                )
                + "; spread across middle levels "
                + ", ".join(f"{h.upper()} {_fmt_spread(v)}" for h, v in s["middle"].items())
                + " (C2 vs C3: "
                + ", ".join(f"{h.upper()} {_fmt_spread(v)}" for h, v in s["middle_c2_c3"].items())
                + "), across high levels "
                + ", ".join(f"{m.upper()} {_fmt_spread(v)}" for m, v in s["high"].items())
            )
        if short:
            verdict = "not drawn (see above)"
        elif not clean:
            verdict = "no clean run"
        elif not excess and high_sets:
            verdict = "the **high level** sets the force of every clean run"
        else:
            verdict = (
                "the **high level** sets the force of "
                + (", ".join(controller_label(c) for c in clean if c in high_sets) or "none")
                + "; the **middle and low levels** add to "
                + ", ".join(f"{controller_label(c)} (up to {r:.3g}x)" for c, r in excess.items())
            )
        lines.append(f"- **{CONDITION_LABELS.get(cond, cond)}**: {verdict}.")
        lines += [f"  - {p}." for p in parts]
        if bad:
            lines.append(f"  - Not clean: {', '.join(bad)}.")
    lines += ["", "## The paper's ranking FARC+C2+L1 < FSMC+C3+L1 < FARC+C1+L1 (L2[F])", ""]
    for cond in [c for c in CONDITIONS if c in metrics]:
        cm = metrics[cond]
        items = []
        for axis in AXES:
            holds = ranking_holds(cm, axis, order=PAPER_RANKING)
            word = {True: "holds", False: "breaks", None: "cannot be checked"}[holds]
            if short:
                holds, word = None, "not checked (see above)"
            dirty = [c for c in PAPER_RANKING if not is_clean(cm.get(c))]
            if dirty and holds is not None:
                word += " (not clean: " + ", ".join(controller_label(c) for c in dirty) + ")"
            nums = " < ".join(format_value(_l2(cm, c, axis, False)) for c in PAPER_RANKING)
            items.append(f"{axis} {word} ({nums} N)")
        lines.append(f"- {CONDITION_LABELS.get(cond, cond)}: " + "; ".join(items) + ".")
    if bandwidths:
        lines += [
            "",
            "## The slowest spool each controller set runs clean with",
            "",
            "Bisection on `valve_bandwidth` (ideal plant plus the spool, ideal sensors), clean = "
            f"complete and no valve at its limit more than {100 * SATURATION_FRACTION:g} % of "
            "the time.",
            "",
            "| controller | slowest clean (Hz) | fastest not clean (Hz) | linear estimate (Hz) "
            "| runs |",
            "|---|---|---|---|---|",
        ]
        lin_hz = None if not linear else linear.get("boundary_hz")
        for b in bandwidths:
            lc = b.get("lowest_clean_hz")
            hf = b.get("highest_failing_hz")
            lines.append(
                f"| {controller_label(b['controller'])} | "
                + ("none up to the top of the range" if lc is None else f"{lc:.0f}")
                + " | "
                + ("none down to the bottom of the range" if hf is None else f"{hf:.0f}")
                + " | "
                + ("n/a" if lin_hz is None else f"{lin_hz:.0f}")
                + f" | {len(b.get('evaluations', []))} |"
            )
        lines += [
            "",
            "Not judged (see above)." if short else _bandwidth_by_level(bandwidths),
        ]
    if linear:
        lines += ["", "## Linear estimate from the L1 loop", ""]
        lines.append(linear["text"])
    return "\n".join(lines) + "\n"


def layers_report(result: StudyResult) -> str:
    """The report of a study (:func:`study_report`), headed by its interruption if there was
    one."""
    return study_report(
        result.metrics,
        result.bandwidths,
        result.linear,
        result.settings,
        result.interruption_note(),
    )


def layers_table(result: StudyResult) -> str:
    """The L2[F] tables of a study (:func:`study_table`), headed by its interruption if there
    was one."""
    note = result.interruption_note()
    return (f"**{note}**\n\n" if note else "") + study_table(result.metrics)


def plot_study(metrics: Mapping[str, Any], path: str | Path) -> str | Path:
    """L2[F] per controller set (bars) and condition (groups), log scale, one panel per axis;
    a hatched bar is a saturated run, a cross above its bar a diverged one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = [c for c in CONDITIONS if c in metrics]
    ctrls = list(next(iter(metrics.values()), {}).keys())
    fig, axes = plt.subplots(len(AXES), 1, figsize=(11, 7), sharex=True)
    width = 0.8 / max(1, len(ctrls))
    values = [
        v
        for cond in conds
        for rec in metrics[cond].values()
        for axis in AXES
        if (v := ((rec or {}).get(axis) or {}).get("l2")) is not None and v > 0 and math.isfinite(v)
    ]
    for ax, axis in zip(axes, AXES, strict=True):
        for j, ctrl in enumerate(ctrls):
            xs, ys, hatch, div = [], [], [], []
            for i, cond in enumerate(conds):
                rec = metrics[cond].get(ctrl) or {}
                v = (rec.get(axis) or {}).get("l2")
                if v is None or not (v > 0 and math.isfinite(v)):
                    continue
                xs.append(i + (j - (len(ctrls) - 1) / 2) * width)
                ys.append(v)
                hatch.append(run_word(rec) == "saturated")
                div.append(rec.get("status") == "diverged")
            bars = ax.bar(xs, ys, width, label=controller_label(ctrl), color=f"C{j}")
            for bar, h, d in zip(bars, hatch, div, strict=True):
                if h:
                    bar.set_hatch("//")
                if d:
                    ax.plot(bar.get_x() + bar.get_width() / 2, bar.get_height() * 1.5, "kx")
        ax.set_yscale("log")
        if values:
            ax.set_ylim(min(values) / 3.0, max(values) * 4.0)
        ax.set_ylabel(f"L2[F] {axis} (N)")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[-1].set_xticks(range(len(conds)), [CONDITION_LABELS.get(c, c) for c in conds])
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title(
        "L2[F] per controller set and plant condition (hatched: saturated, x: diverged)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
