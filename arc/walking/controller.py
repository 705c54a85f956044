r"""The walking controller sets ``walk-farc-c1``, ``walk-farc-c2``, ``walk-fsmc-c3``: the
three-level interaction-force controller through the gait (docs/design.md §10.3,
docs/walking_control.md).

Per control period, from the measurement (:class:`exodyn.walking.plant.WalkingMeasurement`):

1. **Phase** from the foot normal-force sensors (:class:`.phase.PhaseEstimator`, threshold and
   hysteresis; never the gait clock): double support, or single support on one foot.
2. **High level** (Eq. 14, :class:`arc.high_level.ForceIntentController`, FARC or FSMC): on the
   back force F_b always, on the swing foot's strap force F_f in single support; each gives its
   point's intended position x_m (m), passed through the output differential observer
   (:class:`arc.observer.DifferentialObserver`) for x_m_hat and its two derivatives.
3. **Middle level** (:mod:`.middle`: C1, C2 or C3) on the phase's task model
   (:mod:`.task_model`: [x_b, y_b, x_f, y_f] in single support, [x_b, y_b] in double) gives the
   task force F_c; single support: tau = B_X^-1 F_c (B_X square); double support: the allocation
   (:mod:`.allocation`: weighted least squares, the leading leg's weight share ramping 0 -> 1
   over ``double_support_time`` from the estimated touch-down). In single support the task force
   is first brought within the stance sole's friction cone (:mod:`.friction`, ``friction_limit``
   below the plant's mu, ``normal_min``): the closest force in the task-inertia metric.
4. **Low level** L1 per cylinder (Eq. 22-26, :class:`arc.low_level.ForceTrackingController`).

Switching (§10.3): the back's high-level states (x_1a, Delta_1an_hat), observer and middle-level
states are kept through every phase change; the swing foot's loop starts at lift-off from the
measured ankle point (x_1a = 0, Delta_1an_hat = x_f, the observer at x_f and its measured rate,
the middle level's foot states at zero); L1's states are kept. The desired torques pass linearly
from the last torques of the previous phase to the new phase's over ``blend_time``, so the valve
command changes at a transition by no more than L1's ordinary step (a test holds this).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from exodyn.hydraulics import HydraulicParams
from exodyn.walking.constraints import DOUBLE, LEFT, RIGHT

from ..high_level import ForceIntentController, HighLevelGains
from ..observer import DifferentialObserver
from .allocation import allocate_double_support
from .friction import friction_compatible_force
from .gains import WalkingGains
from .legs_l1 import WalkingL1
from .middle import TaskARC, TaskPID
from .phase import PhaseEstimator
from .task_model import WalkingTaskModel

__all__ = ["WALKING_SETS", "WalkingARC", "walking_set"]

#: The walking controller sets: name -> (high level, middle level).
WALKING_SETS: dict[str, tuple[str, str]] = {
    "walk-farc-c1": ("farc", "c1"),
    "walk-farc-c2": ("farc", "c2"),
    "walk-fsmc-c3": ("fsmc", "c3"),
}
_BACK, _FOOT = slice(0, 2), slice(2, 4)


def _swing(mode: int) -> str | None:
    return {DOUBLE: None, LEFT: "right", RIGHT: "left"}[mode]


class WalkingARC:
    """One walking controller set (an :class:`arc.Controller` of the walking plant).

    Args:
        model: the controller's own :class:`exodyn.walking.model.WalkingModel` (nominal).
        hydraulics: the nominal hydraulics L1 and the allocation are designed with.
        gains: :class:`.gains.WalkingGains`.
        high: ``"farc"`` (adaptive) or ``"fsmc"``.
        middle: ``"c1"``, ``"c2"`` or ``"c3"``.
        back_stiffness, foot_stiffness: the straps' nominal stiffness (N/m), the high level's
            compliance estimates 1/K.
        name: the set's name in results.
    """

    def __init__(
        self,
        model: Any,
        hydraulics: HydraulicParams,
        gains: WalkingGains,
        high: str = "farc",
        middle: str = "c2",
        back_stiffness: float = 1.0e4,
        foot_stiffness: float = 1.0e4,
        name: str | None = None,
    ) -> None:
        if high not in ("farc", "fsmc") or middle not in ("c1", "c2", "c3"):
            from exodyn.errors import ParameterError

            raise ParameterError(f"high = {high!r}, middle = {middle!r}: farc|fsmc, c1|c2|c3")
        self.model = model
        self.hydraulics = hydraulics
        self.gains = gains
        self.high = high
        self.middle_kind = middle
        self.name = name or f"walk-{high}-{middle}"
        self.tasks = WalkingTaskModel(model)
        self._needs_gravity = middle == "c1"  # C1's G_X(q); C2/C3 take n_X from the regressor
        self.stiffness = (float(back_stiffness), float(foot_stiffness))
        self._signals: dict[str, np.ndarray] = {}
        hp = hydraulics
        self._force_max = hp.cap_area * (hp.supply_pressure - hp.tank_pressure)

    # ------------------------------------------------------------------ construction
    def _high(self, stiffness: float, which: str) -> ForceIntentController:
        g = self.gains
        K1 = getattr(g, f"K1_{which}")
        G1 = getattr(g, f"Gamma1_{which}")
        hl = HighLevelGains(K1=(K1, K1), Gamma1=(0.0, 0.0, G1, G1), delta_range=g.delta_range)
        return ForceIntentController(
            hl, np.array([stiffness, stiffness]), self.dt, adaptive=self.high == "farc"
        )

    def initialise(self, measurement: Any, dt: float = 1e-3) -> None:
        """Fresh states for a run sampled at ``dt`` (s), from the first measurement."""
        m = measurement
        g = self.gains
        self.dt = float(dt)
        self.phase = PhaseEstimator(g.contact_on, g.contact_off)
        self.mode = int(self.phase.reset(np.asarray(m.foot_force, dtype=float)))
        self.high_back = self._high(self.stiffness[0], "back")
        self.high_foot = self._high(self.stiffness[1], "foot")
        self.obs_back = DifferentialObserver(g.observer_bandwidth, 2, self.dt, hold="foh")
        self.obs_foot = DifferentialObserver(g.observer_bandwidth, 2, self.dt, hold="foh")
        if self.middle_kind == "c1":
            self.middle: TaskPID | TaskARC = TaskPID(g, self.dt)
        else:
            self.middle = TaskARC(self.tasks, g, self.dt, adaptive=self.middle_kind == "c2")
        self._l1 = WalkingL1(self.hydraulics, g.K4, g.Gamma3, self.dt)
        tm = self.tasks.evaluate(m.q, m.v, self.mode, gravity=self._needs_gravity)
        self.high_back.initialise(np.asarray(m.force_back), tm.X[_BACK], tm.dX[_BACK])
        # the observer one period back on the measured motion: its first update (this
        # instant's x_m) then returns (x, dx/dt, 0) exactly for a point moving steadily
        self.obs_back.reset(tm.X[_BACK])
        self.obs_back.set_rate(tm.dX[_BACK])
        self.x_m = np.concatenate([tm.X[_BACK], np.zeros(2)])
        self._start_foot(m, tm)
        if self.mode != DOUBLE:  # the first torques with the observer on the measured motion
            self.obs_foot.reset(tm.X[_FOOT])
            self.obs_foot.set_rate(tm.dX[_FOOT])
        self.leading = self._front_foot(tm)
        self.ds_start = float(m.t) if self.mode == DOUBLE else -np.inf
        self.share_start = self._measured_share(m) if self.mode == DOUBLE else 0.0
        self.transitions = 0
        # a bumpless start: from the torques the measured pressures give
        self.t_switch = float(m.t)
        self._tau_from = self._measured_torques(m)
        tau = self._torques(m, tm, commit=False)
        self._tau = tau
        # the observers one period back on the measured motion: their first update (this
        # instant's x_m) then returns (x, dx/dt, 0) exactly for a point moving steadily
        self._shift_back(self.obs_back, tm.X[_BACK], tm.dX[_BACK])
        if self.mode != DOUBLE:
            self._shift_back(self.obs_foot, tm.X[_FOOT], tm.dX[_FOOT])
        self._l1.initialise(tau, m.q)
        self._record(tau, np.zeros(4), np.zeros(4), np.zeros(4))

    def _front_foot(self, tm: Any) -> str:
        """The foot whose sole is ahead (larger x): the leading leg of a double support."""
        xl = self.model.frame_pose(tm.q, "left_sole")[0]
        xr = self.model.frame_pose(tm.q, "right_sole")[0]
        return "left" if xl > xr else "right"

    def _start_foot(self, m: Any, tm: Any) -> None:
        """The swing foot's loop starts at the measured ankle point (x_1a = 0, Delta_1an_hat =
        x_f, the observer at x_f and its measured rate, the middle level's foot states 0)."""
        swing = _swing(self.mode)
        if swing is None:
            return
        x_f, dx_f = tm.X[_FOOT], tm.dX[_FOOT]
        self.high_foot.initialise(np.asarray(m.force_foot[swing]), x_f, dx_f)
        self._shift_back(self.obs_foot, x_f, dx_f)
        self.middle.start(_FOOT)
        self.x_m[_FOOT] = x_f

    def _shift_back(self, observer: DifferentialObserver, x: np.ndarray, dx: np.ndarray) -> None:
        observer.reset(x - dx * self.dt)
        observer.set_rate(dx)

    # ------------------------------------------------------------------ one period
    def _switch(self, m: Any, mode: int, tm_new: Any) -> None:
        previous = self.mode
        self.mode = mode
        self.transitions += 1
        self.t_switch = float(m.t)
        self._tau_from = self._tau.copy()
        if mode == DOUBLE:
            self.ds_start = float(m.t)
            landed = _swing(previous)
            self.leading = landed if landed is not None else self._front_foot(tm_new)
            self.share_start = self._measured_share(m)
        else:
            self._start_foot(m, tm_new)

    def _torques(self, m: Any, tm: Any, commit: bool) -> np.ndarray:
        self._friction = (0.0, 0.0)
        x_hat = np.concatenate([self.obs_back.state[0], self.obs_foot.state[0]])
        dx_hat = np.concatenate([self.obs_back.state[1], self.obs_foot.state[1]])
        ddx_hat = np.concatenate([self.obs_back.state[2], self.obs_foot.state[2]])
        F_c = self.middle.force(tm, x_hat, dx_hat, ddx_hat, commit=commit)
        if tm.size == 4:
            self._share, self._internal = np.nan, 0.0
            mu_s = self.gains.friction_limit
            if mu_s > 0.0:
                swing = _swing(self.mode)
                stance = "left" if swing == "right" else "right"
                F = np.concatenate([m.force_back, m.force_foot[swing]])
                lim = friction_compatible_force(tm, F_c, F, stance, mu_s, self.gains.normal_min)
                F_c = lim.force
                self._friction = (lim.ratio_asked, lim.ratio)
            return np.linalg.solve(tm.B, F_c)
        T = self.gains.double_support_time
        ramp = min(1.0, max(0.0, (float(m.t) - self.ds_start) / T))
        top = max(self.gains.share_max, self.share_start)
        share = self.share_start + (top - self.share_start) * ramp
        alloc = allocate_double_support(
            tm, F_c, ddx_hat[:2], share, self.leading, self._available(m.q)
        )
        self._share, self._internal = alloc.share, alloc.internal_force
        return alloc.torques

    def _measured_share(self, m: Any) -> float:
        """The leading foot's share of the measured normal forces (0 if both read <= 0)."""
        f = np.maximum(np.asarray(m.foot_force, dtype=float), 0.0)
        total = float(f.sum())
        lead = f[0] if self.leading == "left" else f[1]
        return float(lead / total) if total > 0.0 else 0.0

    def _measured_torques(self, m: Any) -> np.ndarray:
        """The cylinder torques of the measured pressures (4, N m)."""
        return self._l1.pressure_torques(m.q, m.p1, m.p2)

    def _available(self, q: np.ndarray) -> np.ndarray:
        """tau_avail (4, N m): |h_i(q)| A_1 (P_s - P_t) per cylinder (:mod:`.allocation`)."""
        return np.abs(self._l1.moment_arms(q)) * self._force_max

    def step(self, measurement: Any) -> np.ndarray:
        """Valve commands u (4, V) from one measurement (module docstring)."""
        m = measurement
        mode = int(self.phase.update(np.asarray(m.foot_force, dtype=float)))
        tm = self.tasks.evaluate(m.q, m.v, mode, gravity=self._needs_gravity)
        if mode != self.mode:
            self._switch(m, mode, tm)
        self.x_m[_BACK] = self.high_back.step(np.asarray(m.force_back))
        swing = _swing(self.mode)
        if swing is not None:
            self.x_m[_FOOT] = self.high_foot.step(np.asarray(m.force_foot[swing]))
            self.obs_foot.update(self.x_m[_FOOT].copy())
        self.obs_back.update(self.x_m[_BACK].copy())
        tau = self._torques(m, tm, commit=True)
        T = self.gains.blend_time
        r = 1.0 if T <= 0.0 else min(1.0, (float(m.t) - self.t_switch) / T)
        alpha = r * r * (3.0 - 2.0 * r)  # smoothstep: no step in the torques nor their rate
        if alpha < 1.0:
            tau = alpha * tau + (1.0 - alpha) * self._tau_from
        self._tau = tau
        u = self._l1.step(tau, m)
        self._record(tau, self._l1.u_cmd, self._l1.F_Ld, self.middle.z2)
        return u

    def _record(self, tau: np.ndarray, u_cmd: np.ndarray, F_Ld: np.ndarray, z2: np.ndarray) -> None:
        self._signals = {
            "mode_estimate": np.array(float(self.mode)),
            "tau_d": np.array(tau),
            "u_cmd": np.array(u_cmd),
            "F_Ld": np.array(F_Ld),
            "x_m": self.x_m.copy(),
            "z2": np.array(z2),
            "weight_share": np.array(0.0 if np.isnan(self._share) else self._share),
            "internal_force": np.array(self._internal),
            "friction_ratio": np.array(self._friction),
        }

    def native_config(self, dt: float = 1e-3) -> dict[str, Any]:
        """The dict ``exodyn._native.WalkingARC`` is built from (native/walking_arc.hpp, the
        compiled twin) for a run sampled at ``dt`` (s): the set's ``name``, ``high``
        (farc|fsmc) and ``middle`` (c1|c2|c3), the gains (:class:`.gains.WalkingGains`'
        fields, SI units), the straps' nominal stiffness (N/m) and the high level's compliance
        bounds (m/N), the observer's exact discrete matrices at dt (hold "foh"), C2/C3's
        nominal beta = [m, m c_x, m c_y, I_zz] of the back body and the projection's bounds of
        theta = [beta, Delta_3an] and beta's rate, A_1 (P_s - P_t) (N), the nominal u_max (V),
        the controller's model (:func:`exodyn.walking.native.model_config`) and L1's constants
        (:class:`arc.low_level.ForceTrackingController`: the nominal hydraulics, the knee and
        hip cylinders, K4 1/s, the projection's bounds and rates, the derivative filter's
        bandwidth rad/s, beta_emin Pa)."""
        from dataclasses import asdict

        from exodyn.native_config import float_array
        from exodyn.walking.native import model_config

        from ..high_level import HighLevelGains

        g = self.gains
        obs = DifferentialObserver(g.observer_bandwidth, 2, float(dt), hold="foh")
        arc = TaskARC(self.tasks, g, float(dt), adaptive=self.middle_kind == "c2")
        hl = HighLevelGains(  # as _high builds them: the compliance bounds are its defaults
            K1=(g.K1_back, g.K1_back),
            Gamma1=(0.0, 0.0, g.Gamma1_back, g.Gamma1_back),
            delta_range=g.delta_range,
        )
        return {
            "name": self.name,
            "high": self.high,
            "middle": self.middle_kind,
            "dt": float(dt),
            "gains": {k: float(v) for k, v in asdict(g).items()},
            "back_stiffness": self.stiffness[0],
            "foot_stiffness": self.stiffness[1],
            "compliance_bounds": float_array(hl.compliance_bounds),
            "observer": {
                "transition": np.array(obs.transition, dtype=float),
                "input_gain": float_array(obs.input_gain),
                "slope_gain": float_array(obs.slope_gain),
            },
            "beta_nominal": float_array(self.tasks.beta_nominal),
            "theta_lower": float_array(arc.proj.lower),
            "theta_upper": float_array(arc.proj.upper),
            "beta_rate": float(arc.beta_rate),
            "force_max": float(self._force_max),
            "valve_limit": float(self.hydraulics.valve_limit),
            "model": model_config(self.model),
            "low": WalkingL1(self.hydraulics, g.K4, g.Gamma3, float(dt)).native_config(),
        }

    def signals(self) -> dict[str, np.ndarray]:
        """The logged signals: mode_estimate (0 double, 1 left, 2 right support), tau_d,
        u_cmd, F_Ld (4 each, cylinder order), x_m (4: back x, y, swing ankle x, y; the foot's
        last value in double support), z2 (4), weight_share (the leading leg's share s, 0 in
        single support) and internal_force (N, the allocation's, 0 in single support), friction_ratio (2: the stance
        sole's friction ratio |lambda_t| / lambda_n the middle level's force asked and the one
        kept within ``friction_limit``, :mod:`.friction`; 0 in double support)."""
        return {k: np.array(v) for k, v in self._signals.items()}


def walking_set(
    name: str,
    model: Any,
    hydraulics: HydraulicParams,
    gains: WalkingGains,
    back_stiffness: float,
    foot_stiffness: float,
) -> WalkingARC:
    """The controller set ``name`` (:data:`WALKING_SETS`)."""
    high, middle = WALKING_SETS[name]
    return WalkingARC(
        model, hydraulics, gains, high, middle, back_stiffness, foot_stiffness, name=name
    )
