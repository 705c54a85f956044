"""arc: the three-level interaction-force controller of Section 3.

High level FARC/FSMC (Eq. 14-16) with the output differential observer, middle level C1 (PID,
Eq. 35), C2 (ARC, Eq. 17-21) and C3 (C2 without adaptation), low level L1 (ARC force tracking,
Eq. 22-26), the projection-type adaptation law (Eq. 14) and the gain rule of Eq. (34).
"""

from __future__ import annotations

from .base import Controller, Measurement, check_command, check_controller, controller_name
from .controller_set import (
    CONTROLLER_NAMES,
    PAPER_CONTROLLERS,
    ControllerSet,
    parse_controller_name,
)
from .gains import (
    PAPER_WORKSPACE,
    ControllerGains,
    Workspace,
    default_gains,
    gain_workspace,
    leg_bounds,
)
from .gains_file import gains_from_design, load_gains, save_gains
from .high_level import ForceIntentController, HighLevelGains
from .low_level import THETA_U_NAMES, ForceTrackingController, ForceTrackingGains
from .middle_level import (
    THETA_Q_NAMES,
    ARCMotionController,
    MotionARCGains,
    PIDGains,
    PIDMotionController,
)
from .native_controller import NativeControllerSet, controller_config, native_controller
from .observer import DifferentialObserver
from .projection import Projection, proj
from .regressor import ConstrainedRegressor
from .tuning import GainRuleWarning, GainSet, format_table, to_json, tune_gains

__all__ = [
    "gains_from_design",
    "load_gains",
    "save_gains",
    "ARCMotionController",
    "CONTROLLER_NAMES",
    "ConstrainedRegressor",
    "Controller",
    "ControllerGains",
    "ControllerSet",
    "DifferentialObserver",
    "ForceIntentController",
    "ForceTrackingController",
    "ForceTrackingGains",
    "GainRuleWarning",
    "GainSet",
    "HighLevelGains",
    "Measurement",
    "MotionARCGains",
    "NativeControllerSet",
    "PAPER_CONTROLLERS",
    "PAPER_WORKSPACE",
    "PIDGains",
    "PIDMotionController",
    "Projection",
    "THETA_Q_NAMES",
    "THETA_U_NAMES",
    "Workspace",
    "check_command",
    "check_controller",
    "controller_config",
    "controller_name",
    "default_gains",
    "format_table",
    "gain_workspace",
    "leg_bounds",
    "native_controller",
    "parse_controller_name",
    "proj",
    "to_json",
    "tune_gains",
]
