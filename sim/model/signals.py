"""The signals a stance-leg run logs: the plant's outputs, the applied command and the controller
set's own signals (docs/design.md §8)."""

from __future__ import annotations

from exodyn.plant import Plant

__all__ = [
    "CONTROLLER_SIGNALS",
    "OPTIONAL_SIGNALS",
    "PLANT_SIGNALS",
    "SIGNAL_NAMES",
    "signal_names",
]

#: Signals the controller set reports (ControllerSet.signals()), logged as they are.
CONTROLLER_SIGNALS = (
    "u_cmd",
    "theta_F",
    "theta_q",
    "theta_u",
    "z1a",
    "z2",
    "z3",
    "z4",
    "x_m",
    "dx_m",
    "tau_actd",
    "F_Ld",
)
SIGNAL_NAMES = (
    "t",
    "x_h",
    "x_e",
    "F_hm",
    "tau_ez",
    "q",
    "dq",
    "P1",
    "P2",
    "F_L",
    "u",
    *CONTROLLER_SIGNALS,
    "x_L",
)
#: The signals the loop logs whatever the controller: the plant's outputs and the applied
#: command u (a controller's own signals are logged beside them under their names).
PLANT_SIGNALS = tuple(k for k in SIGNAL_NAMES if k not in CONTROLLER_SIGNALS)
#: Signals logged only when their effect is on (docs/design.md §7): the cylinder friction force
#: F_f (N, knee and hip) with friction, the spool position x_v (V) with spool dynamics.
OPTIONAL_SIGNALS = ("F_f", "x_v")


def signal_names(plant: Plant) -> tuple[str, ...]:
    """The signals a run of ``plant`` logs: :data:`SIGNAL_NAMES`, then ``F_f`` with friction
    and ``x_v`` with the spool modelled."""
    hp = plant.hydraulics
    extra = (("F_f",) if hp.has_friction else ()) + (("x_v",) if hp.has_spool else ())
    return SIGNAL_NAMES + extra
