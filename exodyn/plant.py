"""The plant: constrained stance leg + two valve-controlled cylinders + interface (Eq. 1, 7, 11-12).

State vector (Eq. 11, 10 entries, SI units):

====  =================  ======================================================
idx   symbol             meaning
====  =================  ======================================================
0-1   x_1a               integral of F_hm,xy (N s)
2-3   x_2a = x_ea        back contact position [x_ex, x_ey] (m)
4-5   x_3a = dx_ea/dt    back contact velocity (m/s)
6-7   x_4a = P1          cap-side pressures [knee, hip] (Pa)
8-9   x_5a = P2          rod-side pressures [knee, hip] (Pa)
====  =================  ======================================================

With the servo-valve spool modelled (``valve_bandwidth`` > 0, docs/design.md §7) four entries
follow, and the first 10 never change:

====  =================  ======================================================
10-11 x_v                spool positions [knee, hip] (V, the command's unit)
12-13 dx_v/dt            spool velocities [knee, hip] (V/s)
====  =================  ======================================================

d²x_v/dt² = omega_v² (u - x_v) - 2 zeta_v omega_v dx_v/dt with u the saturated command, and the
orifice law uses x_v in place of u. The spool starts at rest at the command of the first control
period (x_v(0) = u(0), the controller's first step; sim/loop.py sets it), so that a run starts
in the same state as the ideal plant's. :meth:`Plant.initial_state` takes that command as
``valve_command`` (default 0: closed valve).

The back posture x_ez(t) is not a state: the wearer holds it on its prescribed trajectory
(Eq. 5) with the torque tau_ez of Eq. (7), an output of the plant.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .checks import as_vector
from .errors import ParameterError, SimulationError
from .hydraulics import Cylinder, HydraulicParams
from .interface import InterfaceParams
from .leg import StanceLeg
from .trajectory import Trajectory

__all__ = [
    "Plant",
    "PlantOutputs",
    "STATE_SIZE",
    "STATE_SIZE_WITH_SPOOL",
    "STATE_NAMES",
    "VALVE_STATE_NAMES",
    "STATE_SLICES",
]

#: Entries of the plant state without spool dynamics (the ideal plant).
STATE_SIZE = 10
#: Entries with the spool modelled: the 10 of the ideal plant, then x_v (2) and dx_v/dt (2).
STATE_SIZE_WITH_SPOOL = 14
STATE_SLICES = {
    "x1a": slice(0, 2),
    "x_ea": slice(2, 4),
    "dx_ea": slice(4, 6),
    "P1": slice(6, 8),
    "P2": slice(8, 10),
}
STATE_NAMES = (
    "int_F_x",
    "int_F_y",
    "x_ex",
    "x_ey",
    "dx_ex",
    "dx_ey",
    "P1_knee",
    "P1_hip",
    "P2_knee",
    "P2_hip",
)
VALVE_STATE_NAMES = ("x_v_knee", "x_v_hip", "dx_v_knee", "dx_v_hip")


class PlantOutputs(NamedTuple):
    """Everything a sensor or a logger sees at one instant."""

    x_e: np.ndarray  # (3,) back pose
    dx_e: np.ndarray  # (3,)
    q: np.ndarray  # (3,)
    dq: np.ndarray  # (3,)
    x_h: np.ndarray  # (2,)
    dx_h: np.ndarray  # (2,)
    force_xy: np.ndarray  # (2,) F_hm,xy
    tau_ez: float  # wearer torque, N m
    p1: np.ndarray  # (2,)
    p2: np.ndarray  # (2,)
    cylinder_force: np.ndarray  # (2,) F_L
    piston_position: np.ndarray  # (2,) x_L
    ddx_ez: float
    friction_force: np.ndarray  # (2,) F_f, N (zero without friction), docs/design.md §7
    valve_position: np.ndarray  # (2,) x_v, V (= u without spool dynamics)


class Plant:
    """Time derivative of the plant state from time, state and valve commands (Eq. 1, 7, 12)."""

    def __init__(
        self,
        leg: StanceLeg,
        hydraulics: HydraulicParams,
        interface: InterfaceParams,
        human: Trajectory,
        posture: Trajectory,
    ) -> None:
        if human.dim != 2:
            raise ParameterError(f"human trajectory must be 2-dimensional (x, y), got {human.dim}")
        if posture.dim != 1:
            raise ParameterError(f"posture trajectory must be 1-dimensional, got {posture.dim}")
        self.leg = leg
        self.hydraulics = hydraulics
        self.interface = interface
        self.human = human
        self.posture = posture
        self.cylinders = (
            Cylinder(hydraulics.knee, hydraulics, "knee"),
            Cylinder(hydraulics.hip, hydraulics, "hip"),
        )
        self._K = np.asarray(interface.stiffness, dtype=float)
        self._Bhm = np.asarray(interface.damping, dtype=float)
        self._spool = hydraulics.has_spool
        self._friction = hydraulics.has_friction
        self.state_size = STATE_SIZE_WITH_SPOOL if self._spool else STATE_SIZE
        self.state_names = STATE_NAMES + (VALVE_STATE_NAMES if self._spool else ())

    @property
    def error_scale_floor(self) -> np.ndarray | None:
        """The full scale of each state entry below which an error-controlled integrator
        measures its error against that scale instead of the entry's magnitude (docs/design.md
        §6): None for the ideal plant (no floor); with the spool, 0 for the 10 entries of the
        ideal plant and the spool's full scales, u_max = ``valve_limit`` (V) for x_v and
        omega_v u_max (V/s) for dx_v/dt."""
        if not self._spool:
            return None
        hp = self.hydraulics
        u_max = hp.valve_limit
        return np.array([0.0] * STATE_SIZE + [u_max] * 2 + [hp.valve_bandwidth * u_max] * 2)

    # ------------------------------------------------------------------ core
    def _evaluate(self, t: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, PlantOutputs]:
        leg = self.leg
        xz, dxz, ddxz = self.posture.evaluate(t)
        xh, dxh, _ = self.human.evaluate(t)
        x_e = np.array([x[2], x[3], xz[0]])
        dx_e = np.array([x[4], x[5], dxz[0]])
        q = leg.inverse_kinematics_unchecked(x_e)
        J = leg.jacobian(q)
        dq = np.linalg.solve(J, dx_e)
        F = self._K * (xh - x_e[:2]) + self._Bhm * (dxh - dx_e[:2])
        spool = self._spool
        dstate = np.empty(self.state_size)
        tau = np.empty(2)
        FL = np.empty(2)
        xL = np.empty(2)
        Ff = np.zeros(2)
        for i, cyl in enumerate(self.cylinders):
            qi, dqi = q[i + 1], dq[i + 1]
            arm = cyl.moment_arm(qi)
            xl = cyl.length(qi) - cyl.l_retracted
            dxl = arm * dqi
            p1, p2 = x[6 + i], x[8 + i]
            # the orifice law sees the spool position x_v (docs/design.md §7), u without spool
            xv = float(x[10 + i]) if spool else float(u[i])
            dp1, dp2 = cyl.pressure_rates(xl, dxl, p1, p2, xv)
            dstate[6 + i] = dp1
            dstate[8 + i] = dp2
            FL[i] = cyl.A1 * p1 - cyl.A2 * p2
            if self._friction:
                # the seals' friction opposes the piston motion: tau = (F_L - F_f) dl/dq (§7)
                Ff[i] = cyl.friction_force(dxl)
                tau[i] = (FL[i] - Ff[i]) * arm
            else:
                tau[i] = FL[i] * arm
            xL[i] = xl
        if spool:
            # d²x_v/dt² = omega_v² (u - x_v) - 2 zeta_v omega_v dx_v/dt (docs/design.md §7)
            hp = self.hydraulics
            w = hp.valve_bandwidth
            zw2 = 2.0 * hp.valve_damping * w
            w2 = w * w
            for i in range(2):
                dstate[10 + i] = x[12 + i]
                dstate[12 + i] = w2 * (float(u[i]) - x[10 + i]) - zw2 * x[12 + i]
            xv_out = x[10:12].copy()
        else:
            xv_out = np.array(u, dtype=float)
        ddx_ea, tau_ez = leg.constrained_acceleration_unchecked(q, dq, tau, F, float(ddxz[0]))
        dstate[0:2] = F
        dstate[2:4] = x[4:6]
        dstate[4:6] = ddx_ea
        out = PlantOutputs(
            x_e,
            dx_e,
            q,
            dq,
            xh,
            dxh,
            F,
            tau_ez,
            x[6:8].copy(),
            x[8:10].copy(),
            FL,
            xL,
            float(ddxz[0]),
            Ff,
            xv_out,
        )
        return dstate, out

    def rk4_step(self, t: float, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of length h (s) from state x at time t with u held (ZOH).

        No input checks: this is the step loop's hot path (``x`` is the loop's own state).
        """
        k1 = self._evaluate(t, x, u)[0]
        k2 = self._evaluate(t + 0.5 * h, x + 0.5 * h * k1, u)[0]
        k3 = self._evaluate(t + 0.5 * h, x + 0.5 * h * k2, u)[0]
        k4 = self._evaluate(t + h, x + h * k3, u)[0]
        return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def derivatives_unchecked(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`derivatives` without the input checks (``x`` a float array of shape
        (:attr:`state_size`,), ``u`` of shape (2,)): the hot path of integrators that own their state."""
        return self._evaluate(t, x, u)[0]

    def evaluate_unchecked(
        self, t: float, x: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, PlantOutputs]:
        """(d(state)/dt, outputs) at (t, x, u) in one evaluation, without input checks."""
        return self._evaluate(t, x, u)

    def with_leg(self, leg: StanceLeg) -> Plant:
        """A new plant with the same hydraulics, interface and trajectories and another leg
        (e.g. after a payload change); this plant is not changed."""
        return Plant(leg, self.hydraulics, self.interface, self.human, self.posture)

    def derivatives(self, t: float, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d(state)/dt at time t (s) for valve commands u = [u_knee, u_hip] (V); see module doc.

        ``state`` has :attr:`state_size` entries (10, or 14 with the spool modelled)."""
        state = as_vector(state, self.state_size, "state")
        u = as_vector(u, 2, "u")
        return self._evaluate(float(t), state, u)[0]

    def outputs(self, t: float, state: np.ndarray, u: np.ndarray | None = None) -> PlantOutputs:
        """Measured and logged quantities at (t, state); tau_ez depends on the valve commands only
        through the pressures, so ``u`` defaults to closed valves."""
        state = as_vector(state, self.state_size, "state")
        u = np.zeros(2) if u is None else as_vector(u, 2, "u")
        return self._evaluate(float(t), state, u)[1]

    # ------------------------------------------------------------------ set-up and checks
    def initial_state(
        self,
        t0: float = 0.0,
        rod_pressure: float | None = None,
        valve_command: np.ndarray | None = None,
    ) -> np.ndarray:
        """State at rest at x_e(t0) = [x_h(t0), x_ezd(t0)] with zero interaction force, chamber
        pressures at static equilibrium: P2 = Ps/2, P1 from the required cylinder force
        (docs/design.md §6). The cylinder torques make ddx_ea = 0 at t0.

        With the spool modelled, the spool rests at ``valve_command`` (V, default 0): x_v =
        valve_command, dx_v/dt = 0 (docs/design.md §7; the loop passes the first command)."""
        hp = self.hydraulics
        p2 = hp.supply_pressure / 2.0 if rod_pressure is None else float(rod_pressure)
        if not (hp.tank_pressure <= p2 <= hp.supply_pressure):
            raise ParameterError(
                f"rod_pressure = {p2:.6g} Pa is out of range; allowed "
                f"[{hp.tank_pressure:g}, {hp.supply_pressure:g}] Pa (tank to supply)"
            )
        xh, _, _ = self.human.evaluate(t0)
        xz, _, ddxz = self.posture.evaluate(t0)
        x_e = np.array([xh[0], xh[1], xz[0]])
        q = self.leg.inverse_kinematics(x_e)
        cd = self.leg.constrained_dynamics_unchecked(q, np.zeros(3))
        M = cd.cart.M_x
        # B_ea tau = G_ea + M_az ddx_ez (at rest, F = 0, ddx_ea = 0), Eq. (7)
        tau = np.linalg.solve(cd.B_ea, cd.G_ea + M[:2, 2] * ddxz[0])
        x = np.zeros(self.state_size)
        if self._spool and valve_command is not None:
            x[10:12] = as_vector(valve_command, 2, "valve_command")
        x[2:4] = x_e[:2]
        for i, cyl in enumerate(self.cylinders):
            arm = cyl.moment_arm(q[i + 1])
            F = tau[i] / arm
            p1 = (F + cyl.A2 * p2) / cyl.A1
            if not (hp.tank_pressure <= p1 <= hp.supply_pressure):
                raise ParameterError(
                    f"initial {cyl.name} cap pressure P1 = {p1:.6g} Pa for a holding force of "
                    f"{F:.6g} N is outside [{hp.tank_pressure:g}, {hp.supply_pressure:g}] Pa"
                )
            x[6 + i] = p1
            x[8 + i] = p2
        self.check_state(t0, x)
        return x

    def check_state(self, t: float, state: np.ndarray, pressure_margin: float = 1.0e6) -> None:
        """Raise :class:`SimulationError` naming the time and the signal if the state is not
        physical: NaN/inf, a piston outside its stroke, a pressure outside [0, Ps + margin]."""
        names = self.state_names
        bad = ~np.isfinite(state)
        if np.any(bad):
            which = [names[i] for i in np.flatnonzero(bad)]
            raise SimulationError(f"t = {t:.6f} s: non-finite state {which}")
        hp = self.hydraulics
        hi = hp.supply_pressure + pressure_margin
        for k in range(6, 10):
            if not (0.0 <= state[k] <= hi):
                raise SimulationError(
                    f"t = {t:.6f} s: pressure {names[k]} = {state[k]:.6g} Pa outside [0, {hi:.6g}] Pa"
                )
        xz, _, _ = self.posture.evaluate(t)
        try:
            q = self.leg.inverse_kinematics_unchecked(np.array([state[2], state[3], xz[0]]))
        except Exception as exc:
            raise SimulationError(f"t = {t:.6f} s: back pose left the workspace: {exc}") from exc
        for i, cyl in enumerate(self.cylinders):
            xl = cyl.piston_position(q[i + 1])
            if not (0.0 <= xl <= hp.stroke):
                raise SimulationError(
                    f"t = {t:.6f} s: {cyl.name} piston at x_L = {xl:.6g} m is past its end stop "
                    f"(stroke [0, {hp.stroke:g}] m)"
                )

    @staticmethod
    def fluid_energy(p: float, v: float, p0: float, v0: float, bulk_modulus: float) -> float:
        """Compression energy of a closed chamber taken from (p0, v0) to volume v, J.

        With dP = -beta_e dV / V, P(V) = p0 - beta_e ln(V/v0); E = -int_{v0}^{v} P dV
        = -p0 (v - v0) + beta_e (v ln(v/v0) - v + v0).
        """
        return -p0 * (v - v0) + bulk_modulus * (v * math.log(v / v0) - v + v0)
