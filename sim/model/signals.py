"""The signals a run logs, read from its plant family's schema (:mod:`exodyn.family`,
docs/design.md §8 and §11): the plant's outputs, the applied command and the controller set's
own signals. The stance leg's names are kept as the constants below."""

from __future__ import annotations

from exodyn.family import STANCE, PlantFamily, Signal, family_names, get_family

__all__ = [
    "CONTROLLER_SIGNALS",
    "OPTIONAL_SIGNALS",
    "PLANT_SIGNALS",
    "SIGNAL_NAMES",
    "PlantFamily",
    "Signal",
    "family_names",
    "get_family",
    "signal_names",
]

#: Signals the stance leg's controller set reports (ControllerSet.signals()), logged as they are.
CONTROLLER_SIGNALS: tuple[str, ...] = STANCE.names_of("controller")
#: The stance leg's signals logged in every run, in the order results hold them.
SIGNAL_NAMES: tuple[str, ...] = tuple(s.name for s in STANCE.schema if not s.condition)
#: The signals the loop logs whatever the controller: the plant's outputs and the applied
#: command u (a controller's own signals are logged beside them under their names).
PLANT_SIGNALS: tuple[str, ...] = tuple(k for k in SIGNAL_NAMES if k not in CONTROLLER_SIGNALS)
#: Signals logged only when their effect is on (docs/design.md §7): the cylinder friction force
#: F_f (N, knee and hip) with friction, the spool position x_v (V) with spool dynamics.
OPTIONAL_SIGNALS: tuple[str, ...] = tuple(s.name for s in STANCE.schema if s.condition)


def signal_names(plant: object, family: PlantFamily = STANCE) -> tuple[str, ...]:
    """The signals a run of ``plant`` logs: for the stance leg :data:`SIGNAL_NAMES`, then
    ``F_f`` with friction and ``x_v`` with the spool modelled; for another family its
    schema's signals, those with a condition when it holds for ``plant``."""
    held = family.conditions(plant)
    always = tuple(s.name for s in family.schema if not s.condition)
    return always + tuple(s.name for s in family.schema if s.condition and s.condition in held)
