"""``walk-pd``: the walking plant's baseline controller set (docs/design.md §10.3).

A joint-space PD with gravity compensation on the human's joint angles, its torques turned into
valve commands by the low level L1 of each cylinder (Eq. 22-26, :mod:`arc.low_level`):

    tau_d = tau_g(q, contact) + K_p (q_h - q) + K_d (dq_h/dt - dq/dt)      (knee and hip, 4)

q_h: the human's joint angles seen from the exoskeleton (:meth:`WalkPD.targets`: a leg on the
ground by inverse kinematics from the human's back to the exoskeleton's sole, a leg in the air
from the exoskeleton's back to the human's sole); dq_h/dt: the human's joint rates
(:meth:`exodyn.gait.Gait.joint_rates`). tau_g: the least-norm cylinder torques that hold the
measured pose at rest under the estimated contact (welded soles, the wearer's held angles as
constraints with free multipliers): with A = [S^T, J_c^T] the static balance
S^T tau + J_c^T lambda = g(q), and N a basis of the left null space of J_c^T,
tau_g = argmin |tau| subject to N^T S^T tau = N^T g(q). The PD's torques are replaced by the
least-norm torques with the same effect on the constrained model, (N^T S)^+ (N^T S) tau_pd:
in double support the closed chain's internal force is not driven by the two legs' PDs
fighting each other (in single support N^T S is square and nothing changes). The contact is
estimated from the ground normal force sensors: a foot is on the ground above
``contact_threshold``; when the estimate changes, the desired torques pass linearly from the
previous contact's allocation to the new one over ``transfer_time``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from exodyn.config import param, validate_instance
from exodyn.hydraulics import HydraulicParams

from .walking.legs_l1 import WalkingL1

__all__ = ["WALK_PD", "WalkPD", "WalkPDGains"]

#: The controller set's name.
WALK_PD = "walk-pd"
#: Index of each cylinder's joint in the six joints (left hip, knee, ankle, right hip, ...).
_JOINT = {"left_knee": 1, "left_hip": 0, "right_knee": 4, "right_hip": 3}
_ORDER = ("left_knee", "left_hip", "right_knee", "right_hip")
#: The model's actuated joints (the columns of its actuation matrix).
_ACT = ("left_hip", "left_knee", "right_hip", "right_knee")


@dataclass(frozen=True)
class WalkPDGains:
    """Gains of ``walk-pd``: K_p (N m/rad) and K_d (N m s/rad) per joint kind, the contact
    threshold (N; 15 N, 7.5 sigma of the realistic foot load cell's noise, docs/walking.md
    "Sensors"), the transfer time (s) over which the torques pass from one contact's
    allocation to the next, the share of the model's feedforward of the human's motion
    (0: gravity compensation only, 1: the full feedforward, module docstring), the depth
    (m) below the ground a foot still in the air aims for once the human's has landed, and
    L1's K4 (1/s) and Gamma3 (the stance leg's rule values)."""

    kp_hip: float = param(600.0, lo=0.0, hi=1e6, unit="N m/rad")
    kd_hip: float = param(40.0, lo=0.0, hi=1e5, unit="N m s/rad")
    kp_knee: float = param(600.0, lo=0.0, hi=1e6, unit="N m/rad")
    kd_knee: float = param(40.0, lo=0.0, hi=1e5, unit="N m s/rad")
    contact_threshold: float = param(15.0, lo=0.0, hi=1e4, unit="N")
    transfer_time: float = param(0.06, lo=0.0, hi=1.0, unit="s")
    feedforward: float = param(1.0, lo=0.0, hi=1.0)
    landing_depth: float = param(0.01, lo=0.0, hi=0.1, unit="m")
    K4: float = param(100.0, lo=0.0, hi=1e6, lo_open=True, unit="1/s")
    Gamma3: float = param(2.5e5, lo=0.0, hi=1e12)

    def __post_init__(self) -> None:
        validate_instance(self, "WalkPDGains")


class WalkPD:
    """The ``walk-pd`` controller (an :class:`arc.Controller`) for the walking plant.

    Args:
        model: A :class:`exodyn.walking.model.WalkingModel` (the controller's own; its
            Pinocchio data is not shared with the plant's).
        gait: The wearer's gait (``joint_angles(t)``, ``joint_rates(t)``).
        hydraulics: The nominal hydraulics L1 is designed with.
        gains: :class:`WalkPDGains`.
    """

    def __init__(
        self,
        model: Any,
        gait: Any,
        hydraulics: HydraulicParams,
        gains: WalkPDGains | None = None,
    ) -> None:
        self.model = model
        self.gait = gait
        self.hydraulics = hydraulics
        self.gains = gains if gains is not None else WalkPDGains()
        g = self.gains
        self._kp = np.array([g.kp_knee, g.kp_hip, g.kp_knee, g.kp_hip])
        self._kd = np.array([g.kd_knee, g.kd_hip, g.kd_knee, g.kd_hip])
        self._l1: WalkingL1 | None = None
        self._signals: dict[str, np.ndarray] = {}
        self._feet: tuple[str, ...] | None = None
        self._previous: tuple[str, ...] | None = None
        self._switched = -np.inf

    def initialise(self, measurement: Any, dt: float = 1e-3) -> None:
        """Fresh L1 and contact states for a run sampled at ``dt`` (s)."""
        self._feet, self._previous, self._switched = None, None, -np.inf
        g = self.gains
        self._l1 = WalkingL1(self.hydraulics, g.K4, g.Gamma3, dt)
        self._l1.initialise(self._desired_torques(measurement), measurement.q)

    def contact(self, measurement: Any) -> tuple[str, ...]:
        """The feet the controller treats as on the ground: those whose normal force sensor
        reads above ``contact_threshold`` and those the human has on the ground (the gait's
        schedule: a foot the human has put down is planted, so that the leg pushes it onto
        the ground instead of holding it up)."""
        thr = self.gains.contact_threshold
        human = self.gait.sample(measurement.t).on_ground
        forces = zip(("left", "right"), measurement.foot_force, strict=True)
        feet = tuple(f for f, n in forces if n > thr or human[f])
        return feet or ("left", "right")

    def support(
        self, m: Any, feet: tuple[str, ...], dynamic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) of the support's balance on the cylinder torques tau (module docstring):
        A tau = b with A = N^T S ((9 - m) x 4, the torques' share that moves the constrained
        model) and b = N^T (M a_h + h(q, v) + B v), a_h the acceleration that gives the
        human's back (x, y) and swing-sole (x, y) accelerations under the contact's
        constraints (the feedforward); ``dynamic=False``: b = N^T g(q) (at rest)."""
        model = self.model
        q9 = np.asarray(m.q)
        q = model.configuration(q9[0:3], q9[3:9])
        v = model.velocity(q, np.asarray(m.v)[0:3], np.asarray(m.v)[3:9]) if dynamic else None
        terms = model.terms(q, v if dynamic else np.zeros(model.nv))
        g = self.gait.sample(m.t)
        rows, refs = [], []
        for f in feet:
            rows.append(terms.J[f"{f}_sole"])
            refs.append(-terms.drift[f"{f}_sole"])
        back = np.zeros((1, model.nv))
        back[0, 2] = 1.0  # the wearer holds the back angle (the root's rotation rate)
        rows.append(back)
        refs.append(g.back[2, 2:3])
        swing = None
        if len(feet) == 1:
            swing = "right" if feet[0] == "left" else "left"
            rows.append(terms.J[f"{swing}_sole"][2:3])
            refs.append(g.sole[swing][2, 2:3] - terms.drift[f"{swing}_sole"][2:3])
        Jc = np.vstack(rows)
        # left null space of J_c^T: N^T J_c^T = 0
        _, s, vt = np.linalg.svd(Jc)
        rank = int(np.sum(s > 1e-10 * s[0]))
        N = vt[rank:].T
        S = model.actuation_matrix()[:, [_ACT.index(n) for n in _ORDER]]
        if not dynamic:
            return N.T @ S, N.T @ model.gravity_torques(q)
        # the human's accelerations as tasks: the back point and the swing sole (x, y)
        tasks = [terms.J["back_contact"][:2]]
        task_refs = [g.back[2, :2] - terms.drift["back_contact"][:2]]
        if swing is not None:
            tasks.append(terms.J[f"{swing}_sole"][:2])
            task_refs.append(g.sole[swing][2, :2] - terms.drift[f"{swing}_sole"][:2])
        K = np.vstack([Jc, *tasks])
        a_h, *_ = np.linalg.lstsq(K, np.concatenate([*refs, *task_refs]), rcond=None)
        force = terms.M @ a_h + terms.h + model.damping * v
        return N.T @ S, N.T @ force

    def targets(self, m: Any, feet: tuple[str, ...]) -> np.ndarray:
        """The human's knee and hip angles (4, cylinder order) seen from the exoskeleton:
        a leg on the ground from the human's back pose to the exoskeleton's sole, a leg in
        the air from the exoskeleton's back pose to the human's sole (inverse kinematics
        with the exoskeleton's segments), so that neither strap is fought by the PD."""
        model = self.model
        g = self.gait.sample(m.t)
        q9 = np.asarray(m.q)
        q = model.configuration(q9[0:3], q9[3:9])
        out = np.empty(4)
        for leg, foot in enumerate(("left", "right")):
            if foot in feet:
                back, sole = g.back[0], model.frame_pose(q, f"{foot}_sole")
            else:
                back, sole = q9[0:3], np.array(g.sole[foot][0])
                if g.on_ground[foot]:
                    # the human has landed: reach for the ground (no hovering above it)
                    sole[1] -= self.gains.landing_depth
            hip, knee, _ = model.leg_inverse_kinematics(back, sole, foot)
            out[2 * leg], out[2 * leg + 1] = knee, hip
        return out

    def _desired_torques(self, m: Any) -> np.ndarray:
        rate = self.gait.joint_rates(m.t)
        dq_h = np.array([rate["left"][1], rate["left"][0], rate["right"][1], rate["right"][0]])
        idx = [3 + _JOINT[n] for n in _ORDER]
        q, dq = np.asarray(m.q)[idx], np.asarray(m.v)[idx]
        feet = self.contact(m)
        q_h = self.targets(m, feet)
        if feet != self._feet:
            self._previous, self._feet, self._switched = self._feet, feet, float(m.t)
        tau_pd = self._kp * (q_h - q) + self._kd * (dq_h - dq)
        tau_g, tau = self._allocation(m, feet, tau_pd)
        # a contact change passes from the previous contact's allocation to the new one
        # linearly over transfer_time (no step in the desired torques)
        T = self.gains.transfer_time
        alpha = 1.0 if T <= 0.0 else min(1.0, (float(m.t) - self._switched) / T)
        if alpha < 1.0 and self._previous is not None:
            g_prev, tau_prev = self._allocation(m, self._previous, tau_pd)
            tau_g = alpha * tau_g + (1.0 - alpha) * g_prev
            tau = alpha * tau + (1.0 - alpha) * tau_prev
        self._signals["tau_g"] = tau_g
        self._signals["mode_estimate"] = np.array(
            [0.0 if len(feet) == 2 else (1.0 if feet[0] == "left" else 2.0)]
        )
        return tau

    def _allocation(
        self, m: Any, feet: tuple[str, ...], tau_pd: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(tau_g, tau_g + the PD's least-norm equivalent) under the contact ``feet``: without
        internal force, the least-norm torques that move the support as the PD's do (in double
        support the closed chain ignores torques in the null space of A)."""
        share = self.gains.feedforward
        A, b = self.support(m, feet, dynamic=share > 0.0)
        if 0.0 < share < 1.0:
            b = share * b + (1.0 - share) * self.support(m, feet, dynamic=False)[1]
        pinv = np.linalg.pinv(A)
        tau_g = pinv @ b
        return tau_g, tau_g + pinv @ (A @ tau_pd)

    def step(self, measurement: Any) -> np.ndarray:
        """Valve commands u (4, V) from one measurement."""
        m = measurement
        tau = self._desired_torques(m)
        assert self._l1 is not None
        u = self._l1.step(tau, m)
        self._signals["tau_d"] = tau
        self._signals["F_Ld"] = self._l1.F_Ld.copy()
        self._signals["u_cmd"] = self._l1.u_cmd.copy()
        return u

    def native_config(self) -> dict[str, Any]:
        """The dict ``exodyn._native.WalkPD`` is built from (native/walk_pd.hpp, the compiled
        twin): the gains (K_p, K_d per cylinder, N m/rad, N m s/rad; the contact threshold N,
        transfer time s, feedforward share, landing depth m), the controller's model (URDF,
        payload kg, gravity m/s^2, joint damping N m s/rad) and its leg geometry (m), the
        gait's parameters and segment lengths (m), the nominal u_max (V) and L1's constants
        (:class:`arc.low_level.ForceTrackingController`: K4 1/s, the projection's bounds and
        rates, the derivative filter's bandwidth rad/s, beta_emin Pa)."""
        from exodyn.native_config import float_array
        from exodyn.walking.native import GAIT_KEYS, model_config

        g = self.gains
        geo = self.model.geometry
        gp = self.gait.params
        return {
            "kp": float_array(self._kp),
            "kd": float_array(self._kd),
            "contact_threshold": float(g.contact_threshold),
            "transfer_time": float(g.transfer_time),
            "feedforward": float(g.feedforward),
            "landing_depth": float(g.landing_depth),
            "back_length": float(geo.back_length),
            "thigh_length": float(geo.thigh_length),
            "shank_length": float(geo.shank_length),
            "ankle_height": float(geo.ankle_height),
            "gait_shank_length": float(gp.shank_length),
            "gait_thigh_length": float(gp.thigh_length),
            "valve_limit": float(self.hydraulics.valve_limit),
            "model": model_config(self.model),
            "gait": {k: float(getattr(gp, k)) for k in GAIT_KEYS},
            "low": WalkingL1(self.hydraulics, g.K4, g.Gamma3, 1e-3).native_config(),
        }

    def signals(self) -> dict[str, np.ndarray]:
        """The controller's logged signals: u_cmd, tau_d, tau_g, F_Ld (4 each),
        mode_estimate."""
        return {k: np.array(v) for k, v in self._signals.items()}
