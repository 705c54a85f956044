r"""Tables, ratios, rankings and the reproduction report of the paper's Section 4.

Everything here works on plain metrics dicts, so it can be tested without running a
simulation. A *metrics dict* of one scenario maps a controller-set name to the public part of
:meth:`sim.metrics.Metrics.as_dict`::

    {"farc-c2-l1": {"x": {"max": ..., "final": ..., "l2": ..., "u_max": ...}, "y": {...}},
     "fsmc-c3-l1": {...}, ...}                                    # N, N, N, V

:data:`PAPER_TABLES` holds the paper's Tables 1-4 in that shape, and :data:`PAPER_TABLE_TEXT`
the same numbers as printed in the paper (``"5.8e-3"`` keeps its two significant digits).

The closed-form predictions (DESIGN section 6): with ideal sensors and fast inner loops the
back follows the inferred intent, :math:`x_e = x_m`, and the high level alone sets the force.
The high level integrates the force, :math:`\dot x_m = K_1 F + \Gamma_1 \int F\,dt` (FARC,
with the adapted offset rate :math:`\Gamma_1`) or :math:`\dot x_m = K_1 F` (FSMC), so with the
interface :math:`F = (K + B s)(x_h - x_e)` per axis

.. math::

    F_\mathrm{FARC} = \frac{(K + B s) s^2}{(1 + B K_1) s^2 + (K K_1 + B \Gamma_1) s
        + K \Gamma_1} x_h, \qquad
    F_\mathrm{FSMC} = \frac{(K + B s) s}{(1 + B K_1) s + K K_1} x_h,

which for :math:`B = 0` (Sets 1-3) are DESIGN's :math:`K s^2 x_h / (s^2 + K K_1 s + K\Gamma_1)`
and :math:`K s x_h / (s + K K_1)`; the damper of Set 4 enters through :math:`B`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from exodyn.errors import ParameterError

from .metrics import signal_statistics

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .result import SimulationResult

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

#: Cartesian axes of the tables (rows x then y).
AXES: tuple[str, str] = ("x", "y")

#: Columns of the paper's tables: [F]_M, [F]_F, L2[F] (N) and u_M (V).
FORCE_KEYS: tuple[str, str, str, str] = ("max", "final", "l2", "u_max")

#: The paper's scenarios, in table order.
PAPER_SETS: tuple[str, ...] = ("set1", "set2", "set3", "set4")

#: Row order of the paper's tables.
PAPER_CONTROLLER_ORDER: tuple[str, ...] = ("farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1")

#: The ranking the paper reports, smallest L2[F] first (DESIGN section 6).
EXPECTED_RANKING: tuple[str, ...] = ("farc-c2-l1", "fsmc-c3-l1", "farc-c1-l1")

#: The controller the ratios are taken against (the paper's proposed one).
REFERENCE_CONTROLLER: str = "farc-c2-l1"

#: Paper table / figure of each set.
TABLE_NUMBERS: Mapping[str, int] = MappingProxyType({"set1": 1, "set2": 2, "set3": 3, "set4": 4})
FIGURE_NUMBERS: Mapping[str, int] = MappingProxyType({"set1": 4, "set2": 5, "set3": 6, "set4": 7})

_HEADINGS = {"max": "[F]_M (N)", "final": "[F]_F (N)", "l2": "L2[F] (N)", "u_max": "u_M (V)"}
_SET_TITLES = {
    "set1": "Set 1: constant back posture",
    "set2": "Set 2: 2.72 kg load added (plant only)",
    "set3": "Set 3: sinusoidal back posture",
    "set4": "Set 4: interface damper (modelling error)",
}

# The paper's Tables 1-4 as printed: set -> axis -> controller -> ([F]_M, [F]_F, L2[F], u_M).
_PAPER_ROWS: dict[str, dict[str, dict[str, tuple[str, str, str, str]]]] = {
    "set1": {
        "x": {
            "farc-c1-l1": ("3.04e-2", "5.10e-3", "5.8e-3", "16.15"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "1.52"),
            "fsmc-c3-l1": ("7.83e-4", "7.83e-4", "5.54e-4", "1.64"),
        },
        "y": {
            "farc-c1-l1": ("8.3e-3", "8.30e-3", "2.5e-3", "15.72"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "4.42"),
            "fsmc-c3-l1": ("7.83e-4", "7.83e-4", "5.54e-4", "4.75"),
        },
    },
    "set2": {
        "x": {
            "farc-c1-l1": ("3.11e-2", "3.11e-3", "5.90e-3", "16.15"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "0.98"),
            "fsmc-c3-l1": ("7.83e-4", "7.83e-4", "5.54e-4", "1.11"),
        },
        "y": {
            "farc-c1-l1": ("8.7e-3", "8.7e-3", "2.7e-3", "15.72"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "2.97"),
            "fsmc-c3-l1": ("7.83e-4", "7.83e-4", "5.54e-4", "3.30"),
        },
    },
    "set3": {
        "x": {
            "farc-c1-l1": ("3.12e-2", "3.12e-2", "6.2e-3", "16.15"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "1.69"),
            "fsmc-c3-l1": ("7.84e-4", "7.84e-4", "5.54e-4", "1.82"),
        },
        "y": {
            "farc-c1-l1": ("1.06e-2", "1.06e-2", "4.2e-3", "15.72"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "5.19"),
            "fsmc-c3-l1": ("7.84e-4", "7.84e-4", "5.54e-4", "5.52"),
        },
    },
    "set4": {
        "x": {
            "farc-c1-l1": ("3.45e-2", "3.45e-2", "5.6e-3", "16.15"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "1.52"),
            "fsmc-c3-l1": ("7.78e-4", "7.78e-4", "5.50e-4", "1.64"),
        },
        "y": {
            "farc-c1-l1": ("1.37e-2", "1.37e-2", "2.4e-3", "15.72"),
            "farc-c2-l1": ("2.41e-4", "2.41e-4", "1.66e-4", "4.42"),
            "fsmc-c3-l1": ("7.78e-4", "7.78e-4", "5.50e-4", "4.75"),
        },
    },
}


def _freeze(rows: dict) -> Mapping:
    """``_PAPER_ROWS`` re-nested as set -> controller -> axis -> key, read-only."""
    return MappingProxyType(
        {
            set_name: MappingProxyType(
                {
                    controller: MappingProxyType(
                        {
                            axis: MappingProxyType(
                                dict(zip(FORCE_KEYS, by_axis[axis][controller], strict=True))
                            )
                            for axis in AXES
                        }
                    )
                    for controller in PAPER_CONTROLLER_ORDER
                }
            )
            for set_name, by_axis in rows.items()
        }
    )


#: The paper's Tables 1-4 as printed (strings): set -> controller -> axis -> key -> text.
PAPER_TABLE_TEXT: Mapping[str, Mapping[str, Mapping[str, Mapping[str, str]]]] = _freeze(_PAPER_ROWS)

#: The paper's Tables 1-4 as numbers, a metrics dict per set: set -> controller -> axis -> key.
PAPER_TABLES: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]] = MappingProxyType(
    {
        set_name: MappingProxyType(
            {
                controller: MappingProxyType(
                    {
                        axis: MappingProxyType({k: float(v) for k, v in values.items()})
                        for axis, values in by_axis.items()
                    }
                )
                for controller, by_axis in by_controller.items()
            }
        )
        for set_name, by_controller in PAPER_TABLE_TEXT.items()
    }
)


# --------------------------------------------------------------------------------------------
# Names and numbers
# --------------------------------------------------------------------------------------------


def controller_label(name: str) -> str:
    """The paper's spelling of a controller set: ``"farc-c2-l1"`` -> ``"FARC + C2 + L1"``."""
    return " + ".join(part.upper() for part in str(name).split("-"))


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


def _entry(metrics: Mapping[str, Any] | None, controller: str, axis: str, key: str) -> float | None:
    """``metrics[controller][axis][key]`` as a float, or None when any level is missing."""
    try:
        value = metrics[controller][axis][key]  # type: ignore[index]
    except (KeyError, TypeError):
        return None
    return None if value is None else float(value)


def _controllers(metrics: Mapping[str, Any], order: Sequence[str] | None) -> list[str]:
    """Controllers of ``metrics`` in table order: those of ``order`` (default: the paper's row
    order) first, then the others as they come."""
    base = PAPER_CONTROLLER_ORDER if order is None else order
    names = [c for c in base if c in metrics]
    return names + [c for c in metrics if c not in names]


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------


def format_text_table(
    metrics: Mapping[str, Any], *, title: str | None = None, order: Sequence[str] | None = None
) -> str:
    """The paper's Table 1 layout as fixed-width text: one row per axis and controller,
    columns [F]_M, [F]_F, L2[F] (N) and u_M (V)."""
    controllers = _controllers(metrics, order)
    width = max([len("controller"), *(len(controller_label(c)) for c in controllers)])
    lines = [title] if title else []
    lines.append(
        f"{'axis':<8}{'controller':<{width}}  "
        + "  ".join(f"{_HEADINGS[k]:>10}" for k in FORCE_KEYS)
    )
    for axis in AXES:
        for i, controller in enumerate(controllers):
            cells = "  ".join(
                f"{format_value(_entry(metrics, controller, axis, k), k):>10}" for k in FORCE_KEYS
            )
            label = f"{axis} axis" if i == 0 else ""
            lines.append(f"{label:<8}{controller_label(controller):<{width}}  {cells}")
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
    controllers = _controllers(metrics, order)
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
            row = [axis, controller_label(controller)]
            for key in FORCE_KEYS:
                row.append(format_value(_entry(metrics, controller, axis, key), key))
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
                        else format_value(_entry(paper, controller, axis, key), key)
                    )
                if predictions is not None and key in ("max", "l2"):
                    row.append(format_value(_entry(predictions, controller, axis, key), key))
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def format_csv_table(metrics: Mapping[str, Any], *, order: Sequence[str] | None = None) -> str:
    """The table as CSV: ``axis,controller,F_max_N,F_final_N,F_l2_N,u_max_V``, one row per
    axis and controller, values in ``%.17g`` (empty when missing); ends with a newline."""
    lines = ["axis,controller,F_max_N,F_final_N,F_l2_N,u_max_V"]
    for axis in AXES:
        for controller in _controllers(metrics, order):
            cells = []
            for key in FORCE_KEYS:
                value = _entry(metrics, controller, axis, key)
                cells.append("" if value is None else f"{value:.17g}")
            lines.append(",".join([axis, controller, *cells]))
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# Ratios and rankings
# --------------------------------------------------------------------------------------------


def l2_ratios(
    metrics: Mapping[str, Any], *, reference: str = REFERENCE_CONTROLLER, key: str = "l2"
) -> dict[str, dict[str, float | None]]:
    """Ratio of each controller's ``key`` (default L2[F]) to the reference controller's, per
    axis: ``{axis: {controller: value / reference_value}}`` for every controller but the
    reference; None where a value is missing or the reference is 0."""
    out: dict[str, dict[str, float | None]] = {}
    for axis in AXES:
        ref = _entry(metrics, reference, axis, key)
        out[axis] = {}
        for controller in metrics:
            if controller == reference:
                continue
            value = _entry(metrics, controller, axis, key)
            ok = value is not None and ref is not None and ref != 0.0 and math.isfinite(ref)
            out[axis][controller] = value / ref if ok else None  # type: ignore[operator]
    return out


def ranking(metrics: Mapping[str, Any], axis: str, *, key: str = "l2") -> list[str]:
    """Controllers with a finite ``key`` on ``axis``, smallest first (ties keep dict order)."""
    values = [
        (value, i, controller)
        for i, controller in enumerate(metrics)
        if (value := _entry(metrics, controller, axis, key)) is not None and math.isfinite(value)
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
    values = [_entry(metrics, controller, axis, key) for controller in order]
    if any(v is None or not math.isfinite(v) for v in values):
        return None
    return all(a < b for a, b in zip(values[:-1], values[1:], strict=True))  # type: ignore[operator]


def _verdict(holds: bool | None) -> str:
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
    values = " < ".join(format_value(_entry(metrics, c, axis, key), key) for c in order)
    chain = " < ".join(controller_label(c) for c in order)
    text = (
        f"{axis} axis: ranking {chain} in L2[F] "
        f"{_verdict(ranking_holds(metrics, axis, order=order, key=key))} ({values} N)"
    )
    if paper is not None:
        text += f"; paper: {_verdict(ranking_holds(paper, axis, order=order, key=key))}"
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
            peak = _entry(metrics, controller, axis, "max")
            final = _entry(metrics, controller, axis, "final")
            if peak is None or final is None:
                continue
            rows += 1
            if abs(final - peak) <= rtol * max(abs(peak), abs(final)):
                equal += 1
    return equal, rows


# --------------------------------------------------------------------------------------------
# Closed-form predictions (DESIGN section 6)
# --------------------------------------------------------------------------------------------


def high_level_gains(gains: Mapping[str, Any], controller: str) -> tuple[np.ndarray, np.ndarray]:
    """The high-level gains a controller set uses, from ``result.parameters["gains"]``.

    C1 sets use ``gains["high_c1"]``, the others ``gains["high"]`` (as
    :class:`arc.controller_set.ControllerSet` does).

    Returns:
        ``(K1, Gamma1)`` per axis, shape (2,) each: K1 in m/(N s) and the offset adaptation
        rates ``Gamma1[2:4]`` in m/(N s²) (0 for an FSMC high level, which does not adapt).
    """
    parts = str(controller).lower().split("-")
    if len(parts) != 3:
        raise ParameterError(f"controller must look like 'farc-c2-l1', got {controller!r}")
    high, middle, _ = parts
    key = "high_c1" if middle == "c1" else "high"
    try:
        table = gains[key]
        k1 = np.asarray(table["K1"], dtype=float).reshape(2)
        gamma1 = np.asarray(table["Gamma1"], dtype=float).reshape(4)[2:4]
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(
            f"gains must hold {key}.K1 (2 values) and {key}.Gamma1 (4 values): {exc}"
        ) from exc
    return k1, (gamma1 if high == "farc" else np.zeros(2))


def closed_form_force(
    t: np.ndarray,
    x_h: np.ndarray,
    *,
    stiffness: Sequence[float],
    K1: Sequence[float],
    Gamma1: Sequence[float],
    adaptive: bool,
    damping: Sequence[float] = (0.0, 0.0),
    dx_h: np.ndarray | None = None,
) -> np.ndarray:
    """Interaction force predicted by the high level alone (module docstring), per axis.

    The input is the wearer's motion from rest, :math:`x_h(t) - x_h(t_0)` (the run starts with
    :math:`x_e = x_h` and zero force), simulated with :func:`scipy.signal.lsim` from a zero
    state. The damper's part uses :math:`\\dot x_h` as a separate input so that every transfer
    function stays proper.

    Args:
        t: Sample times, shape (N,), s, uniform (as lsim needs).
        x_h: Wearer's position, shape (N, 2), m.
        stiffness: Interface stiffness K per axis, N/m.
        K1: High-level gain per axis, m/(N s).
        Gamma1: Offset adaptation rate per axis, m/(N s²) (ignored when not ``adaptive``).
        adaptive: FARC (True) or FSMC (False).
        damping: Interface damping B per axis, N s/m.
        dx_h: Wearer's velocity, shape (N, 2), m/s; by default :func:`numpy.gradient` of x_h.

    Returns:
        The force, shape (N, 2), N.
    """
    from scipy import signal

    time = np.asarray(t, dtype=float)
    xh = np.asarray(x_h, dtype=float)
    if time.ndim != 1 or time.size < 2 or xh.shape != (time.size, 2):
        raise ParameterError(
            f"t must have shape (N,) with N >= 2 and x_h shape (N, 2), got {time.shape} and "
            f"{xh.shape}"
        )
    velocity = np.gradient(xh, time, axis=0) if dx_h is None else np.asarray(dx_h, dtype=float)
    motion = xh - xh[0]
    force = np.zeros_like(motion)
    for j in range(2):
        k, b, k1 = float(stiffness[j]), float(damping[j]), float(K1[j])
        if adaptive:
            g1 = float(Gamma1[j])
            den = [1.0 + b * k1, k * k1 + b * g1, k * g1]
            numerator = [1.0, 0.0, 0.0]
        else:
            den = [1.0 + b * k1, k * k1]
            numerator = [1.0, 0.0]
        _, spring, _ = signal.lsim((numerator, den), motion[:, j], time)
        force[:, j] = k * spring
        if b != 0.0:
            _, damper, _ = signal.lsim((numerator, den), velocity[:, j], time)
            force[:, j] += b * damper
    return force


def closed_form_statistics(t: np.ndarray, force: np.ndarray) -> dict[str, dict[str, float]]:
    """``{axis: {"max", "final", "l2"}}`` of a force of shape (N, 2), as the tables define them."""
    force = np.asarray(force, dtype=float)
    return {axis: signal_statistics(t, force[:, j]).as_dict() for j, axis in enumerate(AXES)}


def closed_form_prediction(result: SimulationResult) -> dict[str, dict[str, float]]:
    """Closed-form force statistics for one run, from its logged ``x_h``, the plant's interface
    (``parameters["plant"]["interface"]``) and the gains it used (``parameters["gains"]``)."""
    params = result.parameters
    try:
        interface = params["plant"]["interface"]
        stiffness = interface["stiffness"]
        damping = interface.get("damping", (0.0, 0.0))
        gains = params["gains"]
    except (KeyError, TypeError) as exc:
        raise ParameterError(
            f"the result's parameters lack the interface or the gains needed for the closed "
            f"form: {exc}"
        ) from exc
    k1, gamma1 = high_level_gains(gains, result.controller)
    force = closed_form_force(
        result.time,
        result["x_h"],
        stiffness=stiffness,
        damping=damping,
        K1=k1,
        Gamma1=gamma1,
        adaptive=result.controller.lower().startswith("farc"),
    )
    return closed_form_statistics(result.time, force)


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------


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
            ours = _entry(metrics, controller, axis, "l2")
            pred = _entry(predictions, controller, axis, "l2")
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
            "paper is made at T = 10 s (DESIGN section 6), the horizon at which the closed forms "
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
        f"(DESIGN section 6); ours are |F(T)| (equal to the peak within 1% in {our_equal} of "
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
        "are tuned the same way on this plant (DESIGN section 5), so the C1 rows' y axis, peaks "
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
        title = _SET_TITLES.get(s, s)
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
            theirs = _verdict(ranking_holds(paper, axis)) if paper is not None else "n/a"
            out.append(f"| {s} | {axis} | {_verdict(ranking_holds(ours[s], axis))} | {theirs} |")
    out.append("")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------
# Figures 5-7 analogue
# --------------------------------------------------------------------------------------------


def plot_set_figure(
    results: Mapping[str, SimulationResult],
    path: str | os.PathLike[str] | None = None,
    *,
    extra: str | None = None,
    title: str | None = None,
) -> Figure:
    """Per-controller interaction force, as the paper's Figures 5-7 (a)-(c) show it.

    One panel per controller with F_hm on x and y (N) against t (s), and optionally a last panel:
    ``extra="theta_q"`` the change of the middle-level estimates of the adaptive (C2) runs
    (Figure 5d), ``extra="tau_ez"`` the wearer's torque of every run, N m (Figure 6d).

    Args:
        results: Runs by controller name, in panel order.
        path: If given, save the figure there (PNG by default).
        extra: None, ``"theta_q"`` or ``"tau_ez"``.
        title: Figure title.

    Returns:
        The figure (a standalone matplotlib Figure, no pyplot state).
    """
    from matplotlib.figure import Figure

    if not isinstance(results, Mapping) or not results:
        raise ParameterError("results must be a non-empty dict of controller -> SimulationResult")
    if extra not in (None, "theta_q", "tau_ez"):
        raise ParameterError(f"extra must be None, 'theta_q' or 'tau_ez', got {extra!r}")
    rows = len(results) + (extra is not None)
    fig = Figure(figsize=(10.0, 2.6 * rows), layout="constrained")
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    letters = "abcdefghij"
    for i, (controller, result) in enumerate(results.items()):
        ax = axes[i]
        force = result["F_hm"]
        for j, axis in enumerate(AXES):
            ax.plot(result.time, force[:, j], label=f"$F_{{hm,{axis}}}$")
        ax.set_title(f"({letters[i]}) interaction force, {controller_label(controller)}")
        ax.set_ylabel("N")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    if extra is not None:
        ax = axes[-1]
        letter = letters[len(results)]
        if extra == "tau_ez":
            for k, (controller, result) in enumerate(results.items()):
                if "tau_ez" in result:
                    tau = np.asarray(result["tau_ez"]).reshape(result.time.size, -1)[:, 0]
                    ax.plot(result.time, tau, color=f"C{k}", label=controller_label(controller))
            ax.set_title(f"({letter}) torque provided by the wearer $\\tau_{{ez}}$")
            ax.set_ylabel("N m")
        else:
            _plot_theta_q(ax, results)
            ax.set_title(f"({letter}) middle-level estimates $\\theta_q - \\theta_q(0)$ (C2)")
            ax.set_ylabel("parameter unit")
        ax.grid(True, alpha=0.3)
        if ax.lines:
            ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t (s)")
    if title:
        fig.suptitle(title)
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def _plot_theta_q(ax: Any, results: Mapping[str, SimulationResult]) -> None:
    """Plot the adapted entries of theta_q (those that change) of the runs with C2."""
    try:
        from arc.middle_level import THETA_Q_NAMES
    except ImportError:  # pragma: no cover - arc is part of the project
        THETA_Q_NAMES = ()
    for controller, result in results.items():
        if "-c2-" not in controller or "theta_q" not in result:
            continue
        theta = result["theta_q"]
        if theta.ndim != 2 or theta.shape[1] == 0:
            continue
        change = theta - theta[0]
        names: Iterable[str] = (
            THETA_Q_NAMES
            if len(THETA_Q_NAMES) == theta.shape[1]
            else [str(j + 1) for j in range(theta.shape[1])]
        )
        for j, name in enumerate(names):
            if np.any(change[:, j] != 0.0):
                ax.plot(result.time, change[:, j], label=f"{name} ({controller_label(controller)})")
    if not ax.lines:
        ax.text(
            0.5, 0.5, "no adapted entry changed", ha="center", va="center", transform=ax.transAxes
        )
