"""The paper's published numbers (Tables 1-4 of its Section 4) and the names of its sets and
controller sets.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from arc.controller_set import HIGH_LEVELS
from sim.analysis.closed_forms import AXES

__all__ = [
    "AXES",
    "FORCE_KEYS",
    "PAPER_SETS",
    "PAPER_CONTROLLER_ORDER",
    "EXPECTED_RANKING",
    "REFERENCE_CONTROLLER",
    "TABLE_NUMBERS",
    "FIGURE_NUMBERS",
    "SET_TITLES",
    "PAPER_TABLE_TEXT",
    "PAPER_TABLES",
    "controller_label",
]

#: Columns of the paper's tables: [F]_M, [F]_F, L2[F] (N) and u_M (V).
FORCE_KEYS: tuple[str, str, str, str] = ("max", "final", "l2", "u_max")

#: The paper's scenarios, in table order.
PAPER_SETS: tuple[str, ...] = ("set1", "set2", "set3", "set4")

#: Row order of the paper's tables.
PAPER_CONTROLLER_ORDER: tuple[str, ...] = ("farc-c1-l1", "farc-c2-l1", "fsmc-c3-l1")

#: The ranking the paper reports, smallest L2[F] first (docs/design.md §6).
EXPECTED_RANKING: tuple[str, ...] = ("farc-c2-l1", "fsmc-c3-l1", "farc-c1-l1")

#: The controller the ratios are taken against (the paper's proposed one).
REFERENCE_CONTROLLER: str = "farc-c2-l1"

#: Paper table / figure of each set.
TABLE_NUMBERS: Mapping[str, int] = MappingProxyType({"set1": 1, "set2": 2, "set3": 3, "set4": 4})
FIGURE_NUMBERS: Mapping[str, int] = MappingProxyType({"set1": 4, "set2": 5, "set3": 6, "set4": 7})
SET_TITLES = {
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


def controller_label(name: str) -> str:
    """The paper's spelling of a controller set: ``"farc-c2-l1"`` -> ``"FARC + C2 + L1"``;
    a name that is not a stance-leg set (e.g. ``"walk-pd"``, ``"cylinder-pd"``) as it is."""
    parts = str(name).split("-")
    if parts[0] not in HIGH_LEVELS:
        return str(name)
    return " + ".join(part.upper() for part in parts)
