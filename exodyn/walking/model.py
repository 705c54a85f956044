"""The walking exoskeleton's rigid-body model: one planar tree, every phase a constraint set on it.

docs/design.md §10.1. The back frame is the root, on Pinocchio's planar joint; two identical legs
hang from one hip point (urdf/walking_exo.urdf). Coordinates (docs/design.md §1): x forward, y
up, gravity along -y, angles counter-clockwise from +x, SI units.

Configuration and velocity (nq = 10, nv = 9)::

    q = [x, y, cos th, sin th, q_lh, q_lk, q_la, q_rh, q_rk, q_ra]
    v = [vx_loc, vy_loc, omega, dq_lh, dq_lk, dq_la, dq_rh, dq_rk, dq_ra]

(x, y, th) is the back pose x_e of the stance leg: the back contact point (m) and the angle of
the segment pointing from the back contact point down to the hip (rad; upright th = -pi/2).
The joint coordinates are the stance convention's angles: hip = q3, knee = q2 (> 0 with the
knee in front), ankle = q1 (the shank's absolute angle when the foot is flat). Pinocchio's
planar joint takes its LINEAR velocity in the LOCAL (back) frame:
(vx_loc, vy_loc) = R(th)^T (dx/dt, dy/dt); :meth:`WalkingModel.velocity` and
:meth:`WalkingModel.back_rate` convert to and from the world-frame back rate.

Frame quantities are planar triples in the world: pose (x, y, angle), Jacobian rows (world x,
world y, angle) of Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian (rows 0, 1, 5), and the drift
dJ/dt v, the frame's classical acceleration at zero generalised acceleration.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..checks import as_vector
from ..errors import KinematicsError, ModelError, ParameterError
from ..urdf import check_urdf

__all__ = [
    "LEGS",
    "FRAMES",
    "JOINTS",
    "ACTUATED_JOINTS",
    "WalkingGeometry",
    "WalkingTerms",
    "WalkingModel",
    "walking_urdf_path",
    "wrap_angle",
]

LEGS = ("left", "right")
FRAMES = ("back_contact", "hip", "left_ankle", "right_ankle", "left_sole", "right_sole")
JOINTS = ("left_hip", "left_knee", "left_ankle", "right_hip", "right_knee", "right_ankle")
#: The hydraulic joints (docs/design.md §10.1); the ankles are passive.
ACTUATED_JOINTS = ("left_hip", "left_knee", "right_hip", "right_knee")
_PKG = Path(__file__).resolve().parents[1]
_ROWS = np.array(
    [0, 1, 5]
)  # world x, world y, rotation about z of a 6-D LOCAL_WORLD_ALIGNED vector
_LOWER = np.tril_indices(9, -1)
_UPPER = (_LOWER[1], _LOWER[0])
_BACK_FRAMES = ("back_contact", "hip")
_PAYLOAD_FRAME = "payload_mount"


def walking_urdf_path() -> Path:
    """The packaged walking model (installed copy exodyn/_data/urdf first, then urdf/)."""
    name = "walking_exo.urdf"
    for cand in (_PKG / "_data" / "urdf" / name, _PKG.parent / "urdf" / name):
        if cand.is_file():
            return cand
    raise ModelError(
        f"the packaged URDF {name} was not found (looked in exodyn/_data/urdf and urdf/)"
    )


def wrap_angle(angle: float) -> float:
    """The angle (rad) brought into (-pi, pi]."""
    a = math.remainder(angle, 2.0 * math.pi)
    return math.pi if a == -math.pi else a


def _back_angle(c: float, s: float) -> float:
    """The back angle th = atan2(s, c) in (-3pi/2, pi/2]: continuous around upright (-pi/2)."""
    return -0.5 * math.pi + wrap_angle(math.atan2(s, c) + 0.5 * math.pi)


@dataclass(frozen=True)
class WalkingGeometry:
    """Lengths read from the loaded model (m), docs/design.md §10.1.

    ``back_length``: back contact to hip; ``thigh_length``: hip to knee; ``shank_length``: knee
    to ankle; ``ankle_height``: ankle above the sole; ``heel`` and ``toe``: their x coordinates
    along the sole in the foot frame, measured from the point below the ankle (heel < 0 < toe).
    """

    back_length: float
    thigh_length: float
    shank_length: float
    ankle_height: float
    heel: float
    toe: float

    @property
    def foot_length(self) -> float:
        """toe - heel (m)."""
        return self.toe - self.heel


@dataclass(frozen=True)
class WalkingTerms:
    """Everything one Pinocchio pass gives at (q, v), for every integrator stage.

    M a + h = tau + sum_k J_k^T lambda_k (M (9, 9) kg / kg m / kg m^2, h = C v + g (9,));
    per frame: ``poses`` (x, y, angle), ``J`` (3, 9) world rows, ``drift`` dJ/dt v (3,)
    (m/s^2, m/s^2, rad/s^2).
    """

    q: np.ndarray
    v: np.ndarray
    M: np.ndarray
    h: np.ndarray
    poses: dict[str, np.ndarray]
    J: dict[str, np.ndarray]
    drift: dict[str, np.ndarray]


class WalkingModel:
    """The walking exoskeleton of docs/design.md §10.1 in Pinocchio (planar root, two legs).

    ``urdf``: the model file (None: the packaged urdf/walking_exo.urdf); ``payload_mass``
    replaces the mass of the payload point at the back contact (kg, None keeps the file's);
    ``gravity``: g (m/s^2) along -y. :attr:`damping` (9,) holds each joint's viscous damping
    (N m s/rad, 0 on the root); the dynamics here never apply it: the caller adds
    ``-damping * v`` to the generalised force (as it does actuators and interface springs).
    """

    def __init__(
        self,
        urdf: str | Path | None = None,
        payload_mass: float | None = None,
        gravity: float = 9.81,
    ) -> None:
        self.urdf_path = walking_urdf_path() if urdf is None else Path(urdf)
        if not self.urdf_path.is_file():
            raise ModelError(f"walking model URDF not found: {self.urdf_path}")
        if not (math.isfinite(gravity) and 0.0 <= gravity <= 100.0):
            raise ParameterError(f"gravity = {gravity!r} m/s^2; allowed range [0, 100] m/s^2")
        check_urdf(self.urdf_path)  # well-formed, joints and links, physical numbers
        try:
            model = pin.buildModelFromUrdf(str(self.urdf_path), pin.JointModelPlanar())
        except Exception as exc:
            raise ModelError(
                f"{self.urdf_path}: Pinocchio could not build the model: {exc}"
            ) from exc
        self._check_feet(model)
        names = list(model.names)[2:]
        if model.nq != 10 or model.nv != 9 or names != list(JOINTS):
            raise ModelError(
                f"{self.urdf_path}: expected a planar root and joints {JOINTS}, "
                f"Pinocchio found nq = {model.nq}, joints {names}"
            )
        for frame in (*FRAMES, "left_heel", "right_heel", "left_toe", "right_toe"):
            if not model.existFrame(frame):
                raise ModelError(f"{self.urdf_path}: missing frame '{frame}'")
        model.gravity.linear[:] = [0.0, -gravity, 0.0]
        if payload_mass is not None:
            self._set_payload(model, payload_mass)
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.damping = np.array(model.damping, dtype=float)
        self.damping[:3] = 0.0
        self._fid = {f.name: i for i, f in enumerate(model.frames)}
        self.geometry = self._read_geometry()
        self._check_conventions()

    # ------------------------------------------------------------------ construction
    def _check_feet(self, model: pin.Model) -> None:
        """Two feet, each a leaf: frames ``left_sole`` and ``right_sole`` on the ankle joints
        ``left_ankle`` and ``right_ankle``, and no joint below an ankle (ModelError naming
        the file and what is missing)."""
        src = self.urdf_path
        missing = [f for f in ("left_sole", "right_sole") if not model.existFrame(f)]
        if missing:
            raise ModelError(
                f"{src}: a walking model needs two feet: frame(s) {', '.join(missing)} missing "
                f"(the sole point of each foot, docs/design.md §10.1)"
            )
        for foot in ("left", "right"):
            name = f"{foot}_ankle"
            if not model.existJointName(name):
                raise ModelError(f"{src}: the {foot} foot hangs on no joint {name!r}")
            ankle = model.getJointId(name)
            sole = model.frames[model.getFrameId(f"{foot}_sole")]
            if sole.parentJoint != ankle:
                raise ModelError(
                    f"{src}: frame '{foot}_sole' is not on the joint {name!r} (its foot)"
                )
            below = [model.names[j] for j in range(1, model.njoints) if model.parents[j] == ankle]
            if below:
                raise ModelError(
                    f"{src}: the {foot} foot is not a leaf: joint(s) {', '.join(below)} below "
                    f"its ankle"
                )

    def _set_payload(self, model: pin.Model, mass: float) -> None:
        if not (math.isfinite(mass) and 0.0 <= mass <= 1e3):
            raise ParameterError(f"payload_mass = {mass!r} kg; allowed range [0, 1000] kg")
        if not model.existFrame(_PAYLOAD_FRAME):
            raise ModelError(f"{self.urdf_path}: no '{_PAYLOAD_FRAME}' fixed joint for the payload")
        frame = model.frames[model.getFrameId(_PAYLOAD_FRAME)]
        old = frame.inertia
        lever = frame.placement.act(old.lever)
        unit = pin.Inertia(1.0, lever, np.zeros((3, 3))).toDynamicParameters()
        # the file's payload is a point mass; dynamic parameters are linear in the mass
        params = model.inertias[frame.parentJoint].toDynamicParameters()
        params = params + (mass - old.mass) * unit
        model.inertias[frame.parentJoint] = pin.Inertia.FromDynamicParameters(params)
        frame.inertia = pin.Inertia(mass, old.lever, np.zeros((3, 3)))
        model.frames[model.getFrameId(_PAYLOAD_FRAME)] = frame

    def _check_conventions(self) -> None:
        """The analytic inverse kinematics assumes the joint conventions of the module
        docstring (axes -z, ankle frame turned by pi); a file that breaks them fails here."""
        g = self.geometry
        back = np.array([0.0, g.ankle_height + 0.9 * (g.thigh_length + g.shank_length), -1.67])
        back[1] += g.back_length * 0.995
        soles = {"left": np.array([-0.05, 0.0, 0.0]), "right": np.array([0.05, 0.03, 0.2])}
        try:
            q = self.inverse_kinematics(back, soles["left"], soles["right"])
        except KinematicsError as exc:
            raise ModelError(f"{self.urdf_path}: reference pose unreachable: {exc}") from None
        for leg, pose in soles.items():
            got = self.frame_pose(q, f"{leg}_sole")
            err = max(np.abs(got[:2] - pose[:2]).max(), abs(wrap_angle(got[2] - pose[2])))
            if err > 1e-9:
                raise ModelError(
                    f"{self.urdf_path}: the {leg} leg does not follow the walking model's joint "
                    f"conventions (docs/design.md §10.1: axes -z, ankle frame turned by pi): "
                    f"inverse then forward kinematics misses the sole by {err:.3e}"
                )

    def _read_geometry(self) -> WalkingGeometry:
        m = self.model
        values = {}
        for leg in LEGS:
            hip = m.jointPlacements[m.getJointId(f"{leg}_hip")].translation
            knee = m.jointPlacements[m.getJointId(f"{leg}_knee")].translation
            ankle = m.jointPlacements[m.getJointId(f"{leg}_ankle")].translation
            sole = m.frames[self._fid[f"{leg}_sole"]].placement.translation
            heel = m.frames[self._fid[f"{leg}_heel"]].placement.translation
            toe = m.frames[self._fid[f"{leg}_toe"]].placement.translation
            for name, vec in (("thigh", knee), ("shank", ankle)):
                if abs(vec[1]) > 1e-12 or abs(vec[2]) > 1e-12 or vec[0] <= 0.0:
                    raise ModelError(
                        f"{self.urdf_path}: the {leg} {name} must lie along its link's +x axis, "
                        f"found offset {vec.tolist()} m"
                    )
            values[leg] = (
                float(np.linalg.norm(hip)),
                float(knee[0]),
                float(ankle[0]),
                float(-sole[1]),
                float(heel[0] - sole[0]),
                float(toe[0] - sole[0]),
            )
        if not np.allclose(values["left"], values["right"], rtol=0.0, atol=1e-12):
            raise ModelError(
                f"{self.urdf_path}: the legs differ: left {values['left']}, right {values['right']}"
            )
        hip_frame = m.frames[self._fid["hip"]].placement.translation
        if not np.allclose(hip_frame, m.jointPlacements[m.getJointId("left_hip")].translation):
            raise ModelError(f"{self.urdf_path}: the 'hip' frame is not at the hip joints")
        return WalkingGeometry(*values["left"])

    # ------------------------------------------------------------------ coordinates
    def configuration(self, back_pose: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """q (10,) from the back pose (x, y, th) (m, m, rad) and the joint angles (6,) (rad)."""
        b = as_vector(back_pose, 3, "back_pose")
        j = as_vector(joints, 6, "joints")
        return np.concatenate(([b[0], b[1], math.cos(b[2]), math.sin(b[2])], j))

    def back_pose(self, q: np.ndarray) -> np.ndarray:
        """(x, y, th) of the back contact (m, m, rad), th in (-3pi/2, pi/2]."""
        q = as_vector(q, self.nq, "q")
        return np.array([q[0], q[1], _back_angle(q[2], q[3])])

    def joints(self, q: np.ndarray) -> np.ndarray:
        """The joint angles (6,) in :data:`JOINTS` order (rad)."""
        return as_vector(q, self.nq, "q")[4:].copy()

    def velocity(self, q: np.ndarray, back_rate: np.ndarray, joint_rates: np.ndarray) -> np.ndarray:
        """v (9,) from the world-frame back rate (dx/dt, dy/dt, dth/dt) and the joint rates (6,).

        v[:2] = R(th)^T (dx/dt, dy/dt) (Pinocchio's planar joint: local linear velocity),
        v[2] = dth/dt, v[3:] = joint rates.
        """
        q = as_vector(q, self.nq, "q")
        b = as_vector(back_rate, 3, "back_rate")
        j = as_vector(joint_rates, 6, "joint_rates")
        c, s = q[2], q[3]
        return np.concatenate(([c * b[0] + s * b[1], -s * b[0] + c * b[1], b[2]], j))

    def back_rate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """World-frame (dx/dt, dy/dt, dth/dt) of the back contact: (R(th) v[:2], v[2])."""
        q = as_vector(q, self.nq, "q")
        v = as_vector(v, self.nv, "v")
        c, s = q[2], q[3]
        return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """World minimal coordinates p = [x, y, th, joints] (9,) of q (th as :meth:`back_pose`).

        A Euclidean state for an explicit integrator: R^2 x R^7 is a vector space, so RK4 on
        (p, dp/dt) keeps its 4th order, whereas RK4 stages combined by pin.integrate on the
        planar root (local velocities taken at different poses) fall to 2nd order once the
        back turns (tests/test_walking_constraints.py measures both)."""
        q = as_vector(q, self.nq, "q")
        return np.concatenate(([q[0], q[1], _back_angle(q[2], q[3])], q[4:]))

    def coordinate_rates(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """dp/dt = [back_rate(q, v), joint rates] (9,), world frame."""
        return np.concatenate((self.back_rate(q, v), as_vector(v, self.nv, "v")[3:]))

    def coordinate_acceleration(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """d^2p/dt^2 (9,) from Pinocchio's (v, a = dv/dt):
        d/dt (R v_lin) = R a_lin + omega R S v_lin with S = [[0, -1], [1, 0]], then a[2:]."""
        q = as_vector(q, self.nq, "q")
        v = as_vector(v, self.nv, "v")
        a = as_vector(a, self.nv, "a")
        c, s, w = q[2], q[3], v[2]
        return np.concatenate(
            (
                [
                    c * a[0] - s * a[1] - w * (s * v[0] + c * v[1]),
                    s * a[0] + c * a[1] + w * (c * v[0] - s * v[1]),
                ],
                a[2:],
            )
        )

    def integrate(self, q: np.ndarray, v: np.ndarray, dt: float = 1.0) -> np.ndarray:
        """q (+) v dt on the configuration manifold (pin.integrate; the root moves on SE(2))."""
        q = as_vector(q, self.nq, "q")
        v = as_vector(v, self.nv, "v")
        return pin.integrate(self.model, q, v * dt)

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """The tangent vector (9,) that takes q0 to q1 in unit time (pin.difference)."""
        return pin.difference(
            self.model, as_vector(q0, self.nq, "q0"), as_vector(q1, self.nq, "q1")
        )

    def leg_velocity_indices(self, leg: str) -> slice:
        """The v indices of a leg's (hip, knee, ankle) rates: 3:6 left, 6:9 right."""
        return slice(3, 6) if _leg_index(leg) == 0 else slice(6, 9)

    def actuation_matrix(self) -> np.ndarray:
        """S^T (9, 4): tau = S^T [tau_lh, tau_lk, tau_rh, tau_rk] (N m, :data:`ACTUATED_JOINTS`)."""
        S = np.zeros((self.nv, len(ACTUATED_JOINTS)))
        for k, name in enumerate(ACTUATED_JOINTS):
            S[3 + JOINTS.index(name), k] = 1.0
        return S

    # ------------------------------------------------------------------ frames
    def _frame_id(self, frame: str) -> int:
        try:
            return self._fid[frame]
        except KeyError:
            raise ModelError(
                f"unknown frame '{frame}'; frames are {', '.join(FRAMES)} (and the model's links)"
            ) from None

    def _pose_of(self, frame: str, fid: int) -> np.ndarray:
        M = self.data.oMf[fid]
        p, R = M.translation, M.rotation
        if frame in _BACK_FRAMES:
            angle = _back_angle(R[0, 0], R[1, 0])
        else:
            angle = math.atan2(R[1, 0], R[0, 0])
        return np.array([p[0], p[1], angle])

    def frame_pose(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World (x, y, angle) of a frame (m, m, rad); angle in (-pi, pi], except the back
        frames (back_contact, hip) whose angle is the back angle, in (-3pi/2, pi/2]."""
        q = as_vector(q, self.nq, "q")
        fid = self._frame_id(frame)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, fid)
        return self._pose_of(frame, fid)

    def frame_jacobian(self, q: np.ndarray, frame: str) -> np.ndarray:
        """J (3, 9) with J v = world (dx/dt, dy/dt, dangle/dt) of the frame's origin."""
        q = as_vector(q, self.nq, "q")
        fid = self._frame_id(frame)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED).take(
            _ROWS, axis=0
        )

    def frame_velocity(self, q: np.ndarray, v: np.ndarray, frame: str) -> np.ndarray:
        """J v (3,): the frame origin's world velocity and its angular rate (m/s, rad/s)."""
        return self.frame_jacobian(q, frame) @ as_vector(v, self.nv, "v")

    def frame_drift(self, q: np.ndarray, v: np.ndarray, frame: str) -> np.ndarray:
        """dJ/dt v (3,): the frame origin's classical acceleration at a = 0 (m/s^2, rad/s^2),
        so that d^2/dt^2 (x, y, angle) = J a + dJ/dt v."""
        q = as_vector(q, self.nq, "q")
        v = as_vector(v, self.nv, "v")
        fid = self._frame_id(frame)
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.nv))
        pin.updateFramePlacement(self.model, self.data, fid)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED)
        return acc.vector.take(_ROWS)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (9, 9), symmetric positive definite (CRBA)."""
        q = as_vector(q, self.nq, "q")
        return _symmetric(pin.crba(self.model, self.data, q))

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, v) = C(q, v) v + g(q) (9,) (RNEA at a = 0; no damping)."""
        q = as_vector(q, self.nq, "q")
        v = as_vector(v, self.nv, "v")
        return pin.nonLinearEffects(self.model, self.data, q, v).copy()

    def gravity_torques(self, q: np.ndarray) -> np.ndarray:
        """g(q) = dV/dq (9,), the generalised gravity force (N, N, N m, N m ...)."""
        q = as_vector(q, self.nq, "q")
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """T = 1/2 v^T M v (J)."""
        q = as_vector(q, self.nq, "q")
        v = as_vector(v, self.nv, "v")
        return float(pin.computeKineticEnergy(self.model, self.data, q, v))

    def potential_energy(self, q: np.ndarray) -> float:
        """V = sum m_i g y_i (J, zero at y = 0)."""
        q = as_vector(q, self.nq, "q")
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def total_mass(self) -> float:
        """Sum of every body's mass (kg)."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def frame_heights(self, q: np.ndarray) -> dict[str, float]:
        """The height y (m) of every frame of the model at q (joints, links, soles, heels,
        toes), by name."""
        q = as_vector(q, self.nq, "q")
        pin.framesForwardKinematics(self.model, self.data, q)
        return {
            f.name: float(self.data.oMf[i].translation[1])
            for i, f in enumerate(self.model.frames)
            if f.name != "universe"
        }

    def center_of_mass(self, q: np.ndarray) -> np.ndarray:
        """World (x, y) of the centre of mass (m)."""
        q = as_vector(q, self.nq, "q")
        return pin.centerOfMass(self.model, self.data, q)[:2].copy()

    def terms(self, q: np.ndarray, v: np.ndarray, frames: Iterable[str] = FRAMES) -> WalkingTerms:
        """M, h and every listed frame's pose, Jacobian and drift from one Pinocchio pass.

        pin.computeAllTerms (CRBA, RNEA at a = 0, joint Jacobians, kinematics with a = 0), then
        the frame placements, LOCAL_WORLD_ALIGNED Jacobians and classical accelerations.
        """
        q = as_vector(q, self.nq, "q")
        v = as_vector(v, self.nv, "v")
        frames = tuple(frames)
        for frame in frames:
            self._frame_id(frame)
        return self.terms_unchecked(q, v, frames)

    def terms_unchecked(
        self, q: np.ndarray, v: np.ndarray, frames: Iterable[str] = FRAMES
    ) -> WalkingTerms:
        """:meth:`terms` without the argument checks (q (10,), v (9,) finite float arrays,
        frames known): the plant's hot path."""
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        poses, jac, drift = {}, {}, {}
        lwa = pin.LOCAL_WORLD_ALIGNED
        fids = self._fid
        for frame in frames:
            fid = fids[frame]
            poses[frame] = self._pose_of(frame, fid)
            jac[frame] = pin.getFrameJacobian(model, data, fid, lwa).take(_ROWS, axis=0)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa)
            drift[frame] = acc.vector.take(_ROWS)
        return WalkingTerms(
            q.copy(), v.copy(), _symmetric(data.M), data.nle.copy(), poses, jac, drift
        )

    # ------------------------------------------------------------------ inverse kinematics
    def leg_inverse_kinematics(
        self, back_pose: np.ndarray, sole_pose: np.ndarray, leg: str
    ) -> np.ndarray:
        """[hip, knee, ankle] (rad) that put the leg's sole at ``sole_pose`` (x, y, angle).

        Analytic 2-link solution, knee branch q2 > 0 (docs/design.md §1): ankle point
        a = s + R(phi) (0, h_a), hip point p = b + R(th) (l_b, 0); with r = |p - a|,
        cos q2 = (r^2 - l_s^2 - l_t^2) / (2 l_s l_t), shank angle
        q1 = atan2(p - a) - atan2(l_t sin q2, l_s + l_t cos q2), hip q3 = th + pi - q1 - q2,
        ankle = q1 - phi (hip and ankle wrapped into (-pi, pi]). Raises KinematicsError when
        r is outside [|l_s - l_t|, l_s + l_t].
        """
        _leg_index(leg)
        b = as_vector(back_pose, 3, "back_pose")
        s = as_vector(sole_pose, 3, "sole_pose")
        g = self.geometry
        ax = s[0] - g.ankle_height * math.sin(s[2])
        ay = s[1] + g.ankle_height * math.cos(s[2])
        hx = b[0] + g.back_length * math.cos(b[2]) - ax
        hy = b[1] + g.back_length * math.sin(b[2]) - ay
        l1, l2 = g.shank_length, g.thigh_length
        r2 = hx * hx + hy * hy
        r = math.sqrt(r2)
        reach_min, reach_max = abs(l1 - l2), l1 + l2
        if r > reach_max * (1.0 + 1e-12) or r < reach_min * (1.0 - 1e-12):
            raise KinematicsError(
                f"{leg} leg: back pose {np.array2string(b, precision=6)} with sole pose "
                f"{np.array2string(s, precision=6)} is unreachable: the hip would be {r:.6f} m "
                f"from the ankle, reach is [{reach_min:.6f}, {reach_max:.6f}] m"
            )
        c2 = min(1.0, max(-1.0, (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)))
        q2 = math.acos(c2)
        q1 = math.atan2(hy, hx) - math.atan2(l2 * math.sin(q2), l1 + l2 * c2)
        q3 = b[2] + math.pi - q1 - q2
        return np.array([wrap_angle(q3), q2, wrap_angle(q1 - s[2])])

    def inverse_kinematics(
        self, back_pose: np.ndarray, left_sole: np.ndarray, right_sole: np.ndarray
    ) -> np.ndarray:
        """q (10,) with the back at ``back_pose`` and each sole at its pose (x, y, angle)."""
        joints = np.concatenate(
            (
                self.leg_inverse_kinematics(back_pose, left_sole, "left"),
                self.leg_inverse_kinematics(back_pose, right_sole, "right"),
            )
        )
        return self.configuration(back_pose, joints)


def _symmetric(upper: np.ndarray) -> np.ndarray:
    """The symmetric matrix whose upper triangle Pinocchio's CRBA filled."""
    M = upper.copy()
    M[_LOWER] = M[_UPPER]
    return M


def _leg_index(leg: str) -> int:
    if leg not in LEGS:
        raise ParameterError(f"leg = {leg!r}; allowed: {', '.join(LEGS)}")
    return LEGS.index(leg)
