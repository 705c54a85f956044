"""Walking controllers (docs/design.md §10.3): the phase estimate, the task models per phase,
the double support's allocation and the three-level sets ``walk-farc-c1``, ``walk-farc-c2``,
``walk-fsmc-c3``."""

from .allocation import Allocation, allocate_double_support, weighted_least_norm
from .controller import WALKING_SETS, WalkingARC, walking_set
from .friction import FrictionLimit, friction_compatible_force
from .gains import (
    PhaseBounds,
    WalkingGains,
    WalkingRuleInputs,
    controller_gains,
    double_support_time,
    phase_bounds,
    walking_gains,
)
from .phase import PhaseEstimator, PhaseEstimatorParams
from .task_model import CYLINDERS, TaskModel, WalkingTaskModel, task_axes

__all__ = [
    "Allocation",
    "allocate_double_support",
    "weighted_least_norm",
    "WALKING_SETS",
    "WalkingARC",
    "walking_set",
    "FrictionLimit",
    "friction_compatible_force",
    "PhaseBounds",
    "WalkingGains",
    "WalkingRuleInputs",
    "controller_gains",
    "double_support_time",
    "phase_bounds",
    "walking_gains",
    "PhaseEstimator",
    "PhaseEstimatorParams",
    "CYLINDERS",
    "TaskModel",
    "WalkingTaskModel",
    "task_axes",
]
