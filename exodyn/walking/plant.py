"""The walking exoskeleton as one plant: the two-legged model, its phase constraints, the
wearer, the interaction springs and the four cylinders (docs/design.md §10.1).

State (:data:`STATE_NAMES`, SI): the generalised coordinates q = [x_b, y_b, theta_b, left hip,
knee, ankle, right hip, knee, ankle] (m, m, rad, rad...: the back contact point, the back
angle x_ez and the joint angles in the stance convention), their rates v = dq/dt (world
frame), the chamber pressures P1, P2 of the four cylinders (Pa, order left knee, left hip,
right knee, right hip), the spool positions and rates with the spool modelled (docs/design.md
§7), then the discrete part: the contact mode (0 double support, 1 left support, 2 right
support), each sole's weld pose (x, y, angle) (m, m, rad) and, per foot, whether its
touch-down is armed (1 once its sole has risen
:data:`exodyn.walking.events.TOUCHDOWN_CLEARANCE` above the ground
after a lift-off) and the time its weld began (s). The discrete entries have zero rate; the events of
:mod:`exodyn.walking.events` change them.

Dynamics in a phase (docs/design.md §10.1): M(q) a + h(q, v) = tau + J_c^T lambda with tau the
cylinders' torques, the joints' viscous damping -B v and the interaction forces
J_b^T F_b + sum_feet J_a^T F_f (LOCAL_WORLD_ALIGNED frame Jacobians), and the constraint set of
the mode (the welds, the wearer's back angle, the swing foot's angle) holding J_c a = gamma
with a Baumgarte drift correction (:func:`exodyn.walking.constraints.phase_dynamics`). The
interaction forces are springs with dampers (docs/design.md §4):
F_b = K_b (x_hb - x_b) + B_b (dx_hb - dx_b) at the back contact point and
F_f = K_f (x_hf - x_f) + B_f (dx_hf - dx_f) at each foot's strap (the ankle), at every time.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..config import as_plain_dict
from ..errors import ParameterError, SimulationError
from ..hydraulics import HydraulicParams
from ..interface import InterfaceParams
from .actuators import CYLINDERS, WalkingActuators
from .constraints import (
    DOUBLE,
    LEFT,
    RIGHT,
    Anchors,
    HeldAngles,
    constraint_set,
    phase_dynamics,
)
from .model import JOINTS, WalkingModel

__all__ = [
    "FEET",
    "STATE_NAMES",
    "WalkingMeasurement",
    "WalkingOutputs",
    "WalkingPlant",
    "mode_name",
]

FEET: tuple[str, ...] = ("left", "right")
_COORDS = ("x_b", "y_b", "theta_b") + JOINTS
_BASE_NAMES = (
    _COORDS
    + tuple(f"d{c}" for c in _COORDS)
    + tuple(f"P1_{c}" for c in CYLINDERS)
    + tuple(f"P2_{c}" for c in CYLINDERS)
)
_SPOOL_NAMES = tuple(f"x_v_{c}" for c in CYLINDERS) + tuple(f"dx_v_{c}" for c in CYLINDERS)
_DISCRETE_NAMES = (
    ("mode",)
    + tuple(f"anchor_{f}_{a}" for f in FEET for a in ("x", "y", "angle"))
    + tuple(f"armed_{f}" for f in FEET)
    + tuple(f"weld_time_{f}" for f in FEET)
)
#: The state entries of the ideal plant (the spool's eight entries follow P2 with it modelled).
STATE_NAMES: tuple[str, ...] = _BASE_NAMES + _DISCRETE_NAMES
_MODE_NAMES = {DOUBLE: "double", LEFT: "left", RIGHT: "right"}


def _stroke_range(cyl: Any, stroke: float) -> tuple[float, float]:
    """The joint angles (rad) at x_L = 0 and x_L = stroke of a cylinder (a scan near its
    mid-stroke angle: l(q) is monotonic within the mount's half-turn)."""
    qm = cyl.mount.q_mid
    qs = np.linspace(qm - 1.5, qm + 1.5, 3001)
    xl = np.array([cyl.length(a) - cyl.l_retracted for a in qs])
    inside = qs[(xl >= 0.0) & (xl <= stroke)]
    return float(inside.min()), float(inside.max())


def mode_name(mode: int) -> str:
    """``"double"``, ``"left"`` or ``"right"`` (support) for a contact mode 0, 1, 2."""
    return _MODE_NAMES[int(mode)]


class WalkingMeasurement(NamedTuple):
    """What a walking controller measures at one sample (exact sensors), SI units."""

    t: float
    q: np.ndarray  # (9,) generalised coordinates
    v: np.ndarray  # (9,) their rates
    p1: np.ndarray  # (4,) cap-side pressures, Pa
    p2: np.ndarray  # (4,) rod-side pressures, Pa
    force_back: np.ndarray  # (2,) F_b at the back contact, N
    force_foot: dict  # foot -> (2,) strap force F_f, N
    foot_force: np.ndarray  # (2,) ground normal force per foot (left, right), N
    tau_wearer: np.ndarray  # (2,) wearer torques (back, swing foot), N m


class WalkingOutputs(NamedTuple):
    """Everything the plant computes at one (t, x, u): the state rate and the logged
    outputs (SI units)."""

    rate: np.ndarray
    mode: int
    force_back: np.ndarray  # (2,)
    force_foot: dict  # foot -> (2,)
    weld_force: dict  # foot -> (3,) ground force on the sole (tangential, normal, moment)
    tau_wearer: np.ndarray  # (2,) back, swing foot
    actuators: Any  # exodyn.walking.actuators.ActuatorState
    drift: float  # max |position residual| of the active constraints (m or rad)
    human_back: np.ndarray  # (2,) x_hb
    human_ankle: dict  # foot -> (2,) x_hf


class WalkingPlant:
    """The walking plant for the step loops (docs/architecture.md's plant interface) and the
    hybrid stepper of :mod:`exodyn.walking.events`.

    Args:
        model: The rigid-body model (:class:`exodyn.walking.model.WalkingModel`).
        gait: The wearer's gait (:mod:`exodyn.gait`): ``sample(t)`` gives the human's back and
            feet (pose, rate, acceleration) and which feet the human has on the ground.
        hydraulics: The cylinders and valves (presets ``ideal``, ``realistic``).
        back_interface, foot_interface: The straps' stiffness and damping (docs/design.md §4;
            the ``cuff`` preset by default in the packaged scenarios).
        baumgarte: Drift-correction rate omega of the constraints (1/s).
        friction_limit: mu: a welded foot whose |lambda_t| / lambda_n exceeds it stops the run.
        joint_damping: The joints' viscous damping B (9, N m s/rad, 0 on the root); None: the
            model's (its URDF).
    """

    error_scale_floor = None

    def __init__(
        self,
        model: WalkingModel,
        gait: Any,
        hydraulics: HydraulicParams,
        back_interface: InterfaceParams,
        foot_interface: InterfaceParams,
        baumgarte: float = 50.0,
        friction_limit: float = 0.8,
        joint_damping: np.ndarray | None = None,
    ) -> None:
        if not (math.isfinite(baumgarte) and baumgarte >= 0.0):
            raise ParameterError(f"baumgarte must be a rate >= 0 (1/s), got {baumgarte!r}")
        if not (math.isfinite(friction_limit) and friction_limit > 0.0):
            raise ParameterError(f"friction_limit mu must be > 0, got {friction_limit!r}")
        self.model = model
        self.gait = gait
        self.hydraulics = hydraulics
        self.back_interface = back_interface
        self.foot_interface = foot_interface
        self.baumgarte = float(baumgarte)
        self.friction_limit = float(friction_limit)
        self.actuators = WalkingActuators(hydraulics, tuple(JOINTS.index(c) for c in CYLINDERS))
        self.spool = hydraulics.has_spool
        n = len(_BASE_NAMES)
        self.i_spool = n
        self.i_mode = n + (8 if self.spool else 0)
        self.i_anchor = self.i_mode + 1
        self.i_armed = self.i_anchor + 6
        self.i_weld_time = self.i_armed + 2
        self.state_names = _BASE_NAMES + (_SPOOL_NAMES if self.spool else ()) + _DISCRETE_NAMES
        self.state_size = len(self.state_names)
        self._Kb = np.asarray(back_interface.stiffness, dtype=float)
        self._Bb = np.asarray(back_interface.damping, dtype=float)
        self._Kf = np.asarray(foot_interface.stiffness, dtype=float)
        self._Bf = np.asarray(foot_interface.damping, dtype=float)
        damping = model.damping if joint_damping is None else joint_damping
        self._damping = np.array(damping, dtype=float).reshape(model.nv)
        if not np.all(np.isfinite(self._damping)) or np.any(self._damping < 0.0):
            raise ParameterError(f"joint_damping must be 9 finite values >= 0, got {damping!r}")

    # ------------------------------------------------------------------ state helpers
    def mode(self, x: np.ndarray) -> int:
        """The contact mode held in the state."""
        return int(round(float(x[self.i_mode])))

    def anchors(self, x: np.ndarray) -> Anchors:
        """The welds' sole poses held in the state."""
        a = self.i_anchor
        return Anchors(left=np.array(x[a : a + 3]), right=np.array(x[a + 3 : a + 6]))

    def pinocchio_state(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's (q (10,), v (9,)) of the state's coordinates and world-frame rates."""
        q = self.model.configuration(x[0:3], x[3:9])
        v = self.model.velocity(q, x[9:12], x[12:18])
        return q, v

    def held_angles(self, t: float, mode: int) -> HeldAngles:
        """The wearer's held angles at t (docs/design.md §10.1): the back angle always, the
        swing foot's sole angle in single support, each (angle, rate, acceleration)."""
        return self.held_angles_from(self.gait.sample(t), mode)

    # ------------------------------------------------------------------ dynamics
    def evaluate(self, t: float, x: np.ndarray, u: np.ndarray) -> WalkingOutputs:
        """State rate and outputs at (t, x, u) in the state's contact mode (docs/design.md
        §10.1)."""
        model = self.model
        mode = self.mode(x)
        q, v = self.pinocchio_state(x)
        terms = model.terms(q, v)
        g = self.gait.sample(t)
        # interaction springs (docs/design.md §4): back contact point and each ankle strap
        xb, vb = terms.poses["back_contact"][:2], terms.J["back_contact"][:2] @ v
        hb = g.back[0, :2]
        Fb = self._Kb * (hb - xb) + self._Bb * (g.back[1, :2] - vb)
        Ff = {}
        for foot in FEET:
            frame = f"{foot}_ankle"
            xa, va = terms.poses[frame][:2], terms.J[frame][:2] @ v
            Ff[foot] = self._Kf * (g.ankle[foot][0] - xa) + self._Bf * (g.ankle[foot][1] - va)
        # the cylinders (docs/design.md §3, §7)
        i1, i2 = 18, 22
        p1, p2 = x[i1 : i1 + 4], x[i2 : i2 + 4]
        valve = x[self.i_spool : self.i_spool + 4] if self.spool else u
        act = self.actuators.evaluate(x[3:9], x[12:18], p1, p2, valve)
        tau = np.zeros(model.nv)
        tau[3:9] = self.actuators.joint_torques(act)
        tau -= self._damping * v
        tau += terms.J["back_contact"][:2].T @ Fb
        for foot in FEET:
            tau += terms.J[f"{foot}_ankle"][:2].T @ Ff[foot]
        held = self.held_angles_from(g, mode)
        anchors = self.anchors(x)
        pd = phase_dynamics(
            model, q, v, tau, mode, anchors, held, baumgarte=self.baumgarte, terms=terms
        )
        cs = pd.constraints
        rate = np.zeros(self.state_size)
        rate[0:9] = x[9:18]
        rate[9:18] = self._world_acceleration(x, pd.a)
        rate[i1 : i1 + 4] = act.dp1
        rate[i2 : i2 + 4] = act.dp2
        if self.spool:
            s = self.i_spool
            rate[s : s + 8] = self.actuators.spool_rates(u, x[s : s + 4], x[s + 4 : s + 8])
        drift = float(np.max(np.abs(cs.position_residual))) if cs.position_residual.size else 0.0
        return WalkingOutputs(
            rate=rate,
            mode=mode,
            force_back=Fb,
            force_foot=Ff,
            weld_force=dict(pd.weld_force),
            tau_wearer=np.asarray(pd.wearer_torque, dtype=float),
            actuators=act,
            drift=drift,
            human_back=np.array(hb),
            human_ankle={f: np.array(g.ankle[f][0]) for f in FEET},
        )

    def held_angles_from(self, g: Any, mode: int) -> HeldAngles:
        """:meth:`held_angles` from a gait sample already taken."""
        swing = {LEFT: "right", RIGHT: "left"}.get(mode)
        foot = g.sole[swing][:, 2] if swing is not None else np.zeros(3)
        return HeldAngles(back=np.array(g.back[:, 2]), foot=np.array(foot))

    @staticmethod
    def _world_acceleration(x: np.ndarray, a: np.ndarray) -> np.ndarray:
        """d/dt of the world-frame rates from Pinocchio's acceleration a (the planar root's
        linear part is in the root frame): with nu = R(theta) v_lin,
        dnu/dt = R a_lin + omega R S v_lin = R a_lin + omega S nu, S the rotation by pi/2."""
        th, om = float(x[2]), float(x[11])
        c, s = math.cos(th), math.sin(th)
        nux, nuy = float(x[9]), float(x[10])
        out = np.array(a, dtype=float)
        out[0] = c * a[0] - s * a[1] - om * nuy
        out[1] = s * a[0] + c * a[1] + om * nux
        return out

    def derivatives_unchecked(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d(state)/dt at (t, x, u) within the state's phase (no event handling)."""
        return self.evaluate(t, x, u).rate

    def derivatives(self, t: float, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d(state)/dt at time t (s) for valve commands u (4, V) in the state's phase."""
        x = np.asarray(state, dtype=float)
        uu = np.asarray(u, dtype=float).reshape(-1)
        if x.shape != (self.state_size,) or uu.shape != (4,):
            raise ParameterError(
                f"state must have shape ({self.state_size},) and u shape (4,), got {x.shape} "
                f"and {uu.shape}"
            )
        return self.derivatives_unchecked(float(t), x, uu)

    def rk4_step(self, t: float, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of length h (s) within the state's phase, u held."""
        f = self.derivatives_unchecked
        k1 = f(t, x, u)
        k2 = f(t + h / 2.0, x + h / 2.0 * k1, u)
        k3 = f(t + h / 2.0, x + h / 2.0 * k2, u)
        k4 = f(t + h, x + h * k3, u)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    # ------------------------------------------------------------------ start
    def check_gait(self, where: str = "gait") -> None:
        """Refuse, before any run, a gait whose joint angles take a piston past its stroke
        (each cylinder's x_L over the gait's joint range must stay in [0, stroke],
        docs/design.md §3): a :class:`ParameterError` naming the joint, the angle range and
        the angles the stroke allows."""
        ranges = self.gait.joint_range()
        stroke = self.hydraulics.stroke
        for cyl, name in zip(self.actuators.cylinders, CYLINDERS, strict=True):
            foot, joint = name.split("_")
            lo, hi = ranges[f"{foot}.{joint}"]
            xl = [cyl.length(a) - cyl.l_retracted for a in (lo, hi)]
            if min(xl) < 0.0 or max(xl) > stroke:
                allowed = _stroke_range(cyl, stroke)
                raise ParameterError(
                    f"{where}: the {foot} {joint} moves over [{lo:.3f}, {hi:.3f}] rad, past its "
                    f"cylinder's stroke (x_L from {min(xl):.4f} to {max(xl):.4f} m, allowed "
                    f"[0, {stroke:g}] m: about [{allowed[0]:.3f}, {allowed[1]:.3f}] rad)"
                )

    def check_start(self, t0: float, x: np.ndarray) -> None:
        """Refuse a start with any point of the exoskeleton below the ground (y < 0 beyond
        1e-9 m): a :class:`ParameterError` naming the frame, its height and the time."""
        q, _ = self.pinocchio_state(x)
        for name, height in self.model.frame_heights(q).items():
            if height < -1e-9:
                raise ParameterError(
                    f"the start at t = {t0:.4f} s is below the ground: frame {name!r} at "
                    f"y = {height:.4f} m (the gait's pose with this model)"
                )

    def initial_state(self, t0: float = 0.0) -> np.ndarray:
        """The exoskeleton on the human's pose and velocity at t0 in the gait's contact mode
        (docs/design.md §10.2), the soles welded where the human's are; chamber pressures
        holding the least-norm joint torques (P2 = Ps/2) that give the human's back
        acceleration with zero interaction force."""
        g = self.gait.sample(t0)
        mode = int(g.mode)
        model = self.model
        q = model.inverse_kinematics(g.back[0], g.sole["left"][0], g.sole["right"][0])
        x = np.zeros(self.state_size)
        x[0:3] = model.back_pose(q)
        x[3:9] = model.joints(q)
        x[self.i_mode] = mode
        a = self.i_anchor
        x[a : a + 3] = g.sole["left"][0]
        x[a + 3 : a + 6] = g.sole["right"][0]
        # both welds began before the start (the gait's lift-offs after t0 release them)
        x[self.i_weld_time : self.i_weld_time + 2] = t0 - 1.0
        self.check_start(t0, x)
        x[9:18] = self._consistent_rates(t0, x, g)
        torques = self._initial_torques(t0, x, g)
        p1, p2 = self.actuators.holding_pressures(x[3:9], torques)
        hp = self.hydraulics
        for i, c in enumerate(CYLINDERS):
            if not hp.tank_pressure <= p1[i] <= hp.supply_pressure:
                raise ParameterError(
                    f"the start at t = {t0:.4f} s needs {torques[i]:.1f} N m at the "
                    f"{c.replace('_', ' ')}: a cap-side pressure of {p1[i]:.4g} Pa, outside "
                    f"[{hp.tank_pressure:g}, {hp.supply_pressure:g}] Pa"
                )
        x[18:22], x[22:26] = p1, p2
        if self.spool:  # the spools where the cylinders' forces are steady, at rest
            x[self.i_spool : self.i_spool + 4] = self.actuators.steady_spools(
                x[3:9], x[12:18], p1, p2
            )
        self.check_state(t0, x)
        return x

    def _consistent_rates(self, t: float, x: np.ndarray, g: Any) -> np.ndarray:
        """The rates of q with the back at the human's back rate and every active constraint's
        velocity satisfied (least-norm joint rates)."""
        mode = self.mode(x)
        q, _ = self.pinocchio_state(x)
        held = self.held_angles_from(g, mode)
        anchors = self.anchors(x)
        target = np.array(g.back[1])
        # unknowns: the joint rates; J_c [nu_b; rates] = v_ref with the back's rate given
        w = np.zeros(9)
        w[0:3] = target
        x2 = np.array(x)
        x2[9:18] = w
        qp, vp = self.pinocchio_state(x2)
        cs = constraint_set(self.model, (qp, vp), mode, anchors, held)
        # J_c maps Pinocchio's v; build the map from world rates by columns
        cols = np.empty((cs.J.shape[0], 9))
        for k in range(9):
            e = np.zeros(9)
            e[k] = 1.0
            cols[:, k] = cs.J @ self.model.velocity(q, e[0:3], e[3:9])
        rhs = cs.velocity_reference - cols[:, 0:3] @ target
        rates, *_ = np.linalg.lstsq(cols[:, 3:9], rhs, rcond=None)
        w[3:9] = rates
        return w

    def _initial_torques(self, t: float, x: np.ndarray, g: Any) -> np.ndarray:
        """Least-norm cylinder torques (4) giving the human's back acceleration (x, y) with
        the state's constraints (the interaction forces are zero on the human's pose)."""
        zero = np.zeros(4)

        def back_acc(torques: np.ndarray) -> np.ndarray:
            p1, p2 = self.actuators.holding_pressures(x[3:9], torques)
            xx = np.array(x)
            xx[18:22], xx[22:26] = p1, p2
            return self.evaluate(t, xx, zero).rate[9:11]

        a0 = back_acc(zero)
        A = np.column_stack([back_acc(np.eye(4)[i]) - a0 for i in range(4)])
        torques, *_ = np.linalg.lstsq(A, g.back[2, :2] - a0, rcond=None)
        return torques

    # ------------------------------------------------------------------ loop interface
    def _observe(self, t: float, x: np.ndarray) -> WalkingOutputs:
        """The outputs at (t, x): forces, ground forces, wearer torques, cylinders, drift. None
        of them depends on the valve command (u only enters the pressure and spool rates), so
        the loop's measurement and its logged sample of one instant share one evaluation (the
        last one is kept)."""
        key = (float(t), x.tobytes())
        if self._last is None or self._last[0] != key:
            self._last = (key, self.evaluate(t, x, np.zeros(4)))
        return self._last[1]

    _last: tuple | None = None

    def measure(self, t: float, x: np.ndarray) -> WalkingMeasurement:
        """The controller's (exact) measurement at (t, x)."""
        o = self._observe(t, x)
        return WalkingMeasurement(
            float(t),
            np.array(x[0:9]),
            np.array(x[9:18]),
            np.array(x[18:22]),
            np.array(x[22:26]),
            o.force_back,
            o.force_foot,
            np.array([o.weld_force.get(f, np.zeros(3))[1] for f in FEET]),
            o.tau_wearer,
        )

    def log_sample(self, t: float, x: np.ndarray, u: np.ndarray) -> dict[str, Any]:
        """The logged plant and command signals of one sample (docs/design.md §10.4)."""
        o = self._observe(t, x)
        grf = {}
        for f in FEET:
            wf = o.weld_force.get(f)
            grf[f] = np.zeros(2) if wf is None else np.array([wf[1], wf[0]])
        act = o.actuators
        s = self.i_spool
        return {
            "t": t,
            "q": np.array(x[0:9]),
            "v": np.array(x[9:18]),
            "P1": np.array(x[18:22]),
            "P2": np.array(x[22:26]),
            "u": np.array(u, dtype=float),
            "F_back": o.force_back,
            "F_foot_left": o.force_foot["left"],
            "F_foot_right": o.force_foot["right"],
            "grf_left": grf["left"],
            "grf_right": grf["right"],
            "mode": float(o.mode),
            "tau_wearer": o.tau_wearer,
            "drift": o.drift,
            "x_h_back": o.human_back,
            "x_h_foot_left": o.human_ankle["left"],
            "x_h_foot_right": o.human_ankle["right"],
            "F_L": np.array(act.force),
            "x_L": np.array(act.x_l),
            "F_f": np.array(act.friction),
            "x_v": np.array(x[s : s + 4]) if self.spool else np.array(u, dtype=float),
        }

    def check_state(self, t: float, state: np.ndarray, pressure_margin: float = 1.0e6) -> None:
        """Raise :class:`SimulationError` naming the time and the signal outside the physical
        range: NaN/inf, a pressure outside [0, Ps + margin], a piston past its end stop."""
        names = self.state_names
        bad = ~np.isfinite(state)
        if np.any(bad):
            which = [names[i] for i in np.flatnonzero(bad)]
            raise SimulationError(f"t = {t:.6f} s: non-finite state {which}")
        hp = self.hydraulics
        hi = hp.supply_pressure + pressure_margin
        for k in range(18, 26):
            if not (0.0 <= state[k] <= hi):
                raise SimulationError(
                    f"t = {t:.6f} s: pressure {names[k]} = {state[k]:.6g} Pa outside "
                    f"[0, {hi:.6g}] Pa"
                )
        xl = self.actuators.piston_positions(state[3:9])
        for i, c in enumerate(CYLINDERS):
            if not (0.0 <= xl[i] <= hp.stroke):
                raise SimulationError(
                    f"t = {t:.6f} s: {c} piston at x_L = {xl[i]:.6g} m is past its end stop "
                    f"(stroke [0, {hp.stroke:g}] m)"
                )

    def parameters(self) -> dict[str, Any]:
        """The parameters a result records."""
        return {
            "hydraulics": as_plain_dict(self.hydraulics),
            "back_interface": as_plain_dict(self.back_interface),
            "foot_interface": as_plain_dict(self.foot_interface),
            "gait": as_plain_dict(self.gait.params),
            "gait_source": getattr(self.gait, "source", "parametric"),
            "gait_adjustment": dict(getattr(self.gait, "adjustment", {})),
            "baumgarte": self.baumgarte,
            "friction_limit": self.friction_limit,
            "total_mass": self.model.total_mass(),
            "urdf": str(self.model.urdf_path),
        }

    def lift_allowed(self, t: float, x: np.ndarray, foot: str) -> bool:
        """Whether the wearer lets ``foot`` go at t: the human's foot is in the air at t, or
        the human has lifted it since the exoskeleton's foot was welded (a lift-off of that
        foot in the gait's schedule in (weld time, t])."""
        if not self.gait.on_ground(t)[foot]:
            return True
        since = float(x[self.i_weld_time + FEET.index(foot)])
        return any(
            kind == "lift-off" and f == foot and since < time <= t + 1e-12
            for time, kind, f in self.gait.events(t)
        )

    # ------------------------------------------------------------------ runs
    def stepper(self, dt: float, substeps: int) -> Any:
        """A run's integrator across the events (:class:`exodyn.walking.events.HybridStepper`):
        ``period(t, x, u)``, ``events``."""
        from .events import HybridStepper

        return HybridStepper(self, float(dt), int(substeps))

    def with_payload(self, payload_mass: float) -> WalkingPlant:
        """The same plant with the back's payload point mass set to ``payload_mass`` (kg)."""
        return WalkingPlant(
            WalkingModel(self.model.urdf_path, payload_mass=payload_mass),
            self.gait,
            self.hydraulics,
            self.back_interface,
            self.foot_interface,
            baumgarte=self.baumgarte,
            friction_limit=self.friction_limit,
        )

    def with_payload_schedule(self, changes: tuple) -> WalkingPlant:
        """This plant with payload changes ``(time, payload_mass)`` (s, kg): from each time on,
        :meth:`plant_at` gives the plant carrying that payload."""
        out = WalkingPlant(
            self.model,
            self.gait,
            self.hydraulics,
            self.back_interface,
            self.foot_interface,
            baumgarte=self.baumgarte,
            friction_limit=self.friction_limit,
        )
        out._schedule = tuple((float(t), self.with_payload(float(m))) for t, m in sorted(changes))
        return out

    _schedule: tuple = ()

    @property
    def payload_times(self) -> tuple[float, ...]:
        """The times (s) of the payload changes of :meth:`with_payload_schedule` (none: ())."""
        return tuple(t for t, _ in self._schedule)

    def plant_at(self, t: float) -> WalkingPlant:
        """The plant of the control period starting at t (the last payload change at or
        before t, this plant before the first)."""
        plant = self
        for time, changed in self._schedule:
            if t >= time - 1e-12:
                plant = changed
        return plant
