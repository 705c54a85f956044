r"""The walking comparison's figures as tables (docs/design.md §10.4, docs/walking_studies.md).

Everything here works on plain dicts of a walking run's metrics (``metrics.json``,
:func:`exodyn.walking.metrics.walking_metrics`), read by key: a figure whose key a run does not
carry (yet) is ``None`` and shows as ``-``, so that a table never fails on a run made before a
metric existed.

Per phase P in {double, left, right} (the true contact mode) and force F in {back, foot} (the
back strap F_b; the swing foot's strap F_f, none in double support):

.. math::
    L_2[F]_P = \sqrt{\frac{\sum_{k \in P} |F_k|^2 \Delta t_k}{\sum_{k \in P} \Delta t_k}},
    \qquad \max_P |F| = \max_{k \in P} |F_k| \quad (N)

and the run's landing error (m, the largest |x_sole - x_sole,human| at a touch-down), the
hydraulic energy drawn per stride (J), the valve saturation and the phase estimate's
disagreement with the true phase. A *walking entry* (one per controller set of a comparison)
is ``{"status": ..., "message": ..., "metrics": {...} or None}``.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "WALKING_CONTROLLERS",
    "WALKING_COLUMNS",
    "WALKING_PHASES",
    "L2_COLUMNS",
    "column_unit",
    "energy_per_stride",
    "force_figure",
    "format_walking_csv",
    "format_walking_markdown",
    "format_walking_text",
    "landing_error",
    "phase_disagreement",
    "saturation",
    "saturation_text",
    "survival_lines",
    "walking_label",
    "walking_row",
]

#: The walking controller sets: FARC + C1, FARC + C2 and FSMC + C3 on the walking
#: model (arc/walking/, built by the walking family's builder, sim/model/walking.py). The
#: default list of ``exodyn compare`` on a walking scenario and of the packaged
#: ``walking_speed`` sweep.
WALKING_CONTROLLERS: tuple[str, ...] = ("walk-farc-c1", "walk-farc-c2", "walk-fsmc-c3")

#: The phases, by true contact mode 0, 1, 2 (exodyn.walking.metrics.PHASES).
WALKING_PHASES: tuple[str, ...] = ("double", "left", "right")
_FORCES = {"back": "force_back", "foot": "force_foot"}
_FIGURES = ("l2", "max")


def _force_columns() -> list[str]:
    cols = []
    for phase in WALKING_PHASES:
        for force in _FORCES:
            if phase == "double" and force == "foot":
                continue  # no swing foot in double support
            cols += [f"{phase}_{force}_{fig}" for fig in _FIGURES]
    return cols


#: The numeric columns of a walking run (a sweep's table, the comparison's CSV), with units:
#: ``<phase>_<back|foot>_<l2|max>`` (N), then the run's figures.
WALKING_COLUMNS: dict[str, str] = {
    **{c: "N" for c in _force_columns()},
    "landing_error": "m",
    "energy_per_stride": "J",
    "phase_disagreement": "1",
    "u_max": "V",
    "friction_ratio_max": "1",
    "normal_force_min": "N",
    "drift_max": "m",
    "touch_downs": "1",
}

#: The L2 columns, by phase and force (the figures a sweep fits against a gait parameter).
L2_COLUMNS: tuple[str, ...] = tuple(c for c in WALKING_COLUMNS if c.endswith("_l2"))


def column_unit(column: str) -> str:
    """The unit of a walking column (``"N"``, ``"m"``, ...)."""
    return WALKING_COLUMNS[column]


def _number(value: Any) -> float | None:
    """A finite float, or None (a missing key, None, a bool, text, NaN)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _numbers(values: Any, key: str | None = None) -> list[float]:
    """The finite numbers of a list (of numbers, or of dicts holding ``key``)."""
    out = []
    for v in values:
        if isinstance(v, Mapping) and key is not None:
            v = v.get(key)
        n = _number(v)
        if n is not None:
            out.append(n)
    return out


def force_figure(
    metrics: Mapping[str, Any] | None, phase: str, force: str, key: str
) -> float | None:
    """``metrics["phases"][phase]["force_<force>"][key]`` (N): ``force`` ``back`` or ``foot``,
    ``key`` ``l2`` or ``max``; None when any level is missing."""
    try:
        value = metrics["phases"][phase][_FORCES[force]][key]  # type: ignore[index]
    except (KeyError, TypeError):
        return None
    return _number(value)


def landing_error(metrics: Mapping[str, Any] | None) -> float | None:
    """The largest landing error of the run, m: ``landing_error_max``, else ``landing_error``
    (a number, a list of them, or a table with ``max``)."""
    if not isinstance(metrics, Mapping):
        return None
    value = metrics.get("landing_error_max", metrics.get("landing_error"))
    if isinstance(value, Mapping):
        value = value.get("max")
    if isinstance(value, list):
        found = [abs(v) for v in _numbers(value)]
        return max(found) if found else None
    n = _number(value)
    return None if n is None else abs(n)


def energy_per_stride(metrics: Mapping[str, Any] | None) -> float | None:
    """The hydraulic energy drawn from the supply per stride, J (docs/design.md §10.4): the key
    ``energy_per_stride`` as a number, the mean of its list (numbers, or tables with
    ``energy``), or its table's ``mean``."""
    if not isinstance(metrics, Mapping):
        return None
    value = metrics.get("energy_per_stride")
    if isinstance(value, Mapping):
        value = value.get("mean", value.get("energy"))
    if isinstance(value, list):
        found = _numbers(value, "energy")
        return sum(found) / len(found) if found else None
    return _number(value)


def phase_disagreement(metrics: Mapping[str, Any] | None) -> float | None:
    """The fraction of the run (1) in which the phase estimate differs from the true phase:
    ``phase_disagreement`` as a number or its table's ``fraction``; None without an estimate."""
    if not isinstance(metrics, Mapping):
        return None
    value = metrics.get("phase_disagreement")
    if isinstance(value, Mapping):
        value = value.get("fraction")
    return _number(value)


def saturation(metrics: Mapping[str, Any] | None) -> bool | float | None:
    """The run's ``saturated`` figure as it is: a flag, a fraction of the samples (or a
    table's ``fraction``), or None when the run does not carry it."""
    if not isinstance(metrics, Mapping):
        return None
    value = metrics.get("saturated")
    if isinstance(value, Mapping):
        value = value.get("fraction", value.get("saturated"))
    if isinstance(value, bool):
        return value
    return _number(value)


def saturation_text(value: bool | float | None) -> str:
    """``yes``/``no`` for a flag, a percentage for a fraction, ``-`` when missing."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{100.0 * value:.3g} %"


def walking_row(metrics: Mapping[str, Any] | None) -> dict[str, float | None]:
    """The :data:`WALKING_COLUMNS` of one run's metrics (None where missing)."""
    row: dict[str, float | None] = {}
    for column in WALKING_COLUMNS:
        parts = column.split("_")
        if len(parts) == 3 and parts[0] in WALKING_PHASES and parts[1] in _FORCES:
            row[column] = force_figure(metrics, *parts)
    row["landing_error"] = landing_error(metrics)
    row["energy_per_stride"] = energy_per_stride(metrics)
    row["phase_disagreement"] = phase_disagreement(metrics)
    m = metrics if isinstance(metrics, Mapping) else {}
    for key in ("u_max", "friction_ratio_max", "normal_force_min", "drift_max", "touch_downs"):
        row[key] = _number(m.get(key))
    return row


def walking_label(controller: str, status: str | None = "complete") -> str:
    """A controller's row label, with ``[status]`` when its run did not complete."""
    return controller if status in (None, "complete") else f"{controller} [{status}]"


def _entry_metrics(entry: Any) -> Mapping[str, Any] | None:
    return entry.get("metrics") if isinstance(entry, Mapping) else None


def _entry_status(entry: Any) -> str:
    status = entry.get("status") if isinstance(entry, Mapping) else None
    return "complete" if status is None else str(status)


def _fmt(value: float | None, spec: str = ".4g") -> str:
    return "-" if value is None else format(value, spec)


def _phase_rows(entries: Mapping[str, Any]) -> list[list[str]]:
    """Rows phase, controller, L2 F_b, max F_b, L2 F_f, max F_f (N)."""
    rows = []
    for phase in WALKING_PHASES:
        for i, (controller, entry) in enumerate(entries.items()):
            m = _entry_metrics(entry)
            rows.append(
                [
                    phase if i == 0 else "",
                    walking_label(controller, _entry_status(entry)),
                    *(
                        _fmt(force_figure(m, phase, force, fig))
                        for force in _FORCES
                        for fig in _FIGURES
                    ),
                ]
            )
    return rows


def _run_rows(entries: Mapping[str, Any]) -> list[list[str]]:
    """Rows controller, status, landing error, energy per stride, saturated, disagreement."""
    rows = []
    for controller, entry in entries.items():
        m = _entry_metrics(entry)
        pd = phase_disagreement(m)
        rows.append(
            [
                controller,
                _entry_status(entry),
                _fmt(landing_error(m), ".3g"),
                _fmt(energy_per_stride(m), ".4g"),
                saturation_text(saturation(m)),
                "-" if pd is None else f"{100.0 * pd:.3g} %",
            ]
        )
    return rows


_PHASE_HEAD = ["phase", "controller", "L2 F_b (N)", "max F_b (N)", "L2 F_f (N)", "max F_f (N)"]
_RUN_HEAD = [
    "controller",
    "status",
    "landing error (m)",
    "energy per stride (J)",
    "saturated",
    "phase disagreement",
]


def _fixed(head: list[str], rows: list[list[str]]) -> list[str]:
    """Fixed-width lines: the first two columns left-aligned, the others right-aligned."""
    table = [head, *rows]
    widths = [max(len(r[j]) for r in table) for j in range(len(head))]
    return [
        "  ".join(
            c.ljust(w) if j < 2 else c.rjust(w)
            for j, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in table
    ]


def format_walking_text(entries: Mapping[str, Any], *, title: str | None = None) -> str:
    """The comparison as fixed-width text: one row per phase and set (the back and swing-foot
    forces), then one row per set (status, landing error, energy, saturation, disagreement)."""
    lines = [title] if title else []
    lines += _fixed(_PHASE_HEAD, _phase_rows(entries))
    lines.append("")
    lines += _fixed(_RUN_HEAD, _run_rows(entries))
    return "\n".join(lines)


def _markdown(head: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def format_walking_markdown(entries: Mapping[str, Any], *, title: str | None = None) -> str:
    """The comparison in Markdown: the per-phase force table, then the per-set table, then each
    set that did not complete with its message. No trailing newline."""
    lines = [f"## {title}", ""] if title else []
    lines += _markdown(_PHASE_HEAD, _phase_rows(entries))
    lines.append("")
    lines += _markdown(_RUN_HEAD, _run_rows(entries))
    stopped = [(c, e) for c, e in entries.items() if _entry_status(e) != "complete"]
    if stopped:
        lines.append("")
        for controller, entry in stopped:
            message = entry.get("message", "") if isinstance(entry, Mapping) else ""
            lines.append(f"- {controller}: {_entry_status(entry)}: {message or '(no message)'}")
    return "\n".join(lines)


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return f"{value:.17g}"


def format_walking_csv(entries: Mapping[str, Any], *, order: Sequence[str] | None = None) -> str:
    """One row per set: ``controller,status,<column>_<unit>...,saturated,message``, numbers in
    ``%.17g`` (empty when missing), ``saturated`` ``true``/``false`` or a fraction; ends with a
    newline."""
    names = list(order) if order is not None else list(entries)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(
        ["controller", "status", *(f"{c}_{u}" for c, u in WALKING_COLUMNS.items()), "saturated"]
        + ["message"]
    )
    for controller in names:
        entry = entries.get(controller)
        m = _entry_metrics(entry)
        row = walking_row(m)
        message = entry.get("message", "") if isinstance(entry, Mapping) else ""
        writer.writerow(
            [controller, _entry_status(entry), *(_csv_cell(row[c]) for c in WALKING_COLUMNS)]
            + [_csv_cell(saturation(m)), message]
        )
    return buf.getvalue()


def survival_lines(entries: Mapping[str, Any]) -> list[str]:
    """Which sets complete their run (status ``complete``) and which do not (their status)."""
    done = [c for c, e in entries.items() if _entry_status(e) == "complete"]
    stopped = [f"{c} ({_entry_status(e)})" for c, e in entries.items() if c not in done]
    return [
        f"Complete: {', '.join(done) or 'none'}.",
        f"Not complete: {', '.join(stopped) or 'none'}.",
    ]
