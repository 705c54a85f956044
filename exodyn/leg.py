"""The 3-DOF stance leg: URDF -> Pinocchio -> Cartesian form (Eq. 3) -> constrained form (Eq. 7).

Coordinates (docs/design.md §1): sagittal plane, x forward, y up, joints about +z, gravity along
-y. Joints q = [q1 ankle (passive), q2 knee, q3 hip] in rad. Back pose
x_e = [x_ex, x_ey, x_ez]: position of the back contact point (m) and x_ez = th3 - pi (rad),
with th3 = q1 + q2 + q3 the absolute angle of the back segment.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from .checks import as_vector
from .config import from_mapping, not_a_file, param, read_toml, validate_instance
from .errors import KinematicsError, ModelError, ParameterError
from .urdf import CONTACT_FRAME, JOINT_NAMES, MeshFile, MeshWarning, usable_visual_urdf
from .urdf import validate_leg_urdf as _validate_leg_urdf

__all__ = [
    "LegParams",
    "StanceLeg",
    "CartesianDynamics",
    "ConstrainedDynamics",
    "load_leg",
    "load_leg_params",
    "default_urdf_path",
    "leg_urdf_path",
    "LEG_NAMES",
    "SINGULAR_SIN_Q2",
    "JOINT_NAMES",
    "CONTACT_FRAME",
    "MeshFile",
    "MeshWarning",
]

#: The packaged leg models (urdf/NAME.urdf): the default leg of docs/design.md §2 and a taller
#: leg with a heavier back frame (urdf/tall_leg.urdf, its numbers in the file's header).
LEG_NAMES = ("stance_leg", "tall_leg")
#: |sin q2| below which the knee counts as straight (or fully folded) and J as singular
#: (det J = l1 l2 sin q2, docs/design.md §1); the inverse kinematics uses the same bound.
SINGULAR_SIN_Q2 = 1e-6
_PKG = Path(__file__).parent
_PARAMS_DIR = _PKG / "params"


def _packaged_urdf(name: str) -> Path:
    for cand in (_PKG / "_data" / "urdf" / f"{name}.urdf", _PKG.parent / "urdf" / f"{name}.urdf"):
        if cand.is_file():
            return cand
    raise ModelError(
        f"the packaged URDF {name}.urdf was not found (looked in exodyn/_data/urdf and urdf/)"
    )


def default_urdf_path() -> Path:
    """The packaged default leg model (installed copy first, then the source checkout)."""
    return _packaged_urdf("stance_leg")


def leg_urdf_path(name_or_file: str | Path) -> Path:
    """Resolve a packaged leg name (:data:`LEG_NAMES`) or the path of a URDF file of one's own.

    A name wins over a file of the same name in the working directory; anything else must be
    an existing file (its content is validated when the leg is loaded)."""
    s = str(name_or_file)
    if s in LEG_NAMES:
        return _packaged_urdf(s)
    p = Path(name_or_file)
    if p.is_file():
        return p
    raise ModelError(
        not_a_file(p, "a URDF file")
        or f"unknown leg '{s}': not a packaged leg ({', '.join(LEG_NAMES)}) nor an existing URDF file"
    )


@dataclass(frozen=True)
class LegParams:
    """Rigid-body parameters that the URDF does not carry (docs/design.md §§1-2)."""

    gravity: float = param(9.81, lo=0.0, hi=100.0, unit="m/s^2")
    damping: tuple[float, float, float] = param(
        (0.5, 1.0, 1.0), lo=0.0, hi=1e4, unit="N m s/rad", size=3
    )
    added_payload_mass: float = param(0.0, lo=0.0, hi=1e3, unit="kg")

    def __post_init__(self) -> None:
        validate_instance(self, "LegParams")


def load_leg_params(path: str | Path | None = None) -> LegParams:
    """Load :class:`LegParams` from a TOML file with a ``[leg]`` table (default: packaged)."""
    p = Path(path) if path is not None else _PARAMS_DIR / "leg.toml"
    data = read_toml(p)
    extra = set(data) - {"leg"}
    if extra:
        raise ParameterError(f"{p}: unknown table(s) {sorted(extra)}; allowed: [leg]")
    if "leg" not in data:
        raise ParameterError(f"{p}: missing table [leg]")
    return from_mapping(LegParams, data["leg"], str(p), "leg")


class CartesianDynamics(NamedTuple):
    """Eq. (3): M_x ddx_e + C_x dx_e + G_x + B_x dx_e = J^-T [0; tau_act] + F_hm."""

    M_x: np.ndarray  # (3, 3) kg, kg m, kg m^2 blocks
    C_x: np.ndarray  # (3, 3)
    G_x: np.ndarray  # (3,)
    B_x: np.ndarray  # (3, 3)
    J: np.ndarray  # (3, 3)
    J_inv: np.ndarray  # (3, 3)


class ConstrainedDynamics(NamedTuple):
    """Partition of Eq. (3) with x_ea = [x_ex, x_ey] and x_ez prescribed (Eq. 7).

    a-rows: M_ea ddx_ea + M_az ddx_ez + (C_ea + B_xea) dx_ea + (C_az + B_az) dx_ez + G_ea
            = B_ea tau_act + F_hm,xy
    z-row:  tau_ez = M_za ddx_ea + M_zz ddx_ez + (C_za + B_za) dx_ea + (C_zz + B_zz) dx_ez + G_ez
            - B_ez tau_act
    """

    M_ea: np.ndarray  # (2, 2)
    C_ea: np.ndarray  # (2, 2)
    G_ea: np.ndarray  # (2,)
    B_xea: np.ndarray  # (2, 2)
    B_ea: np.ndarray  # (2, 2) maps [tau_knee, tau_hip] to Cartesian force
    cart: CartesianDynamics


class StanceLeg:
    """A planar 3-joint stance leg loaded from a URDF into Pinocchio.

    Pinocchio supplies M(q), C(q, dq), G(q) (joint space, Eq. 1) and the frame Jacobian of the
    back contact; this class maps them to the Cartesian form of Eq. (3) and the constrained
    2-DOF form of Eq. (7).

    The URDF is validated by :func:`exodyn.urdf.validate_leg_urdf` (standard-library XML, no
    mesh library). Its visual meshes are checked once, here: :attr:`meshes` lists every one
    (:class:`MeshFile`, with ``problem`` None when usable), :attr:`links_without_mesh` the
    links whose every visual mesh is unusable (drawn as a primitive), each of which gave a
    :class:`MeshWarning`; :meth:`visual_urdf` is the URDF text holding only the usable meshes.
    """

    def __init__(self, urdf: str | Path | None = None, params: LegParams | None = None) -> None:
        """``urdf``: a URDF file of one's own, a packaged leg name (:data:`LEG_NAMES`) or None
        for the default leg; ``params``: :class:`LegParams` (None: the packaged leg.toml)."""
        if urdf is None:
            self.urdf_path = default_urdf_path()
        elif str(urdf) in LEG_NAMES:
            self.urdf_path = leg_urdf_path(urdf)
        else:
            self.urdf_path = Path(urdf)
        self.params = params if params is not None else load_leg_params()
        checked = _validate_leg_urdf(self.urdf_path)
        self.link_lengths: tuple[float, float, float] = checked.link_lengths
        self.meshes: tuple[MeshFile, ...] = checked.meshes
        usable = {m.link for m in self.meshes if m.usable}
        self.links_without_mesh: tuple[str, ...] = tuple(
            dict.fromkeys(m.link for m in self.meshes if m.link not in usable)
        )
        for m in self.meshes:
            if not m.usable:
                warnings.warn(
                    f"{self.urdf_path}: link '{m.link}': mesh '{m.filename}' {m.problem}; "
                    "the view draws the link without it (the dynamics do not use meshes)",
                    MeshWarning,
                    stacklevel=1,  # one location: shown once per process and message
                )
        try:
            model = pin.buildModelFromUrdf(str(self.urdf_path))
        except Exception as exc:
            raise ModelError(
                f"{self.urdf_path}: Pinocchio could not build the model: {exc}"
            ) from exc
        if model.nq != 3 or list(model.names)[1:] != list(JOINT_NAMES):
            raise ModelError(
                f"{self.urdf_path}: expected joints {JOINT_NAMES} in a chain, "
                f"Pinocchio found {list(model.names)[1:]}"
            )
        model.gravity.linear[:] = [0.0, -self.params.gravity, 0.0]
        model.damping[:] = np.asarray(self.params.damping)
        if self.params.added_payload_mass > 0.0:
            hip = model.getJointId("hip")
            extra = pin.Inertia(
                self.params.added_payload_mass,
                np.array([self.link_lengths[2], 0.0, 0.0]),
                np.zeros((3, 3)),
            )
            model.inertias[hip] = model.inertias[hip] + extra
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(CONTACT_FRAME)
        self.damping = np.asarray(self.params.damping, dtype=float)
        self._B = np.diag(self.damping)
        # angle offset of the back segment at q = 0 (zero for the default URDF)
        pin.framesForwardKinematics(model, self.data, np.zeros(3))
        R = self.data.oMf[self.frame_id].rotation
        self._angle_offset = math.atan2(R[1, 0], R[0, 0])

    # ------------------------------------------------------------------ kinematics
    def back_pose(self, q: np.ndarray) -> np.ndarray:
        """x_e(q) = [x_ex, x_ey, x_ez] of the back contact (m, m, rad), via Pinocchio FK."""
        q = as_vector(q, 3, "q")
        pin.framesForwardKinematics(self.model, self.data, q)
        p = self.data.oMf[self.frame_id].translation
        return np.array([p[0], p[1], q.sum() + self._angle_offset - math.pi])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J = d x_e / d q (3x3): rows x, y (linear) and z (angular) of the frame Jacobian."""
        q = as_vector(q, 3, "q")
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        J6 = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
        return J6[[0, 1, 5], :].copy()

    def jacobian_dot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """dJ/dt (3x3) along (q, dq), Eq. (2): ddx_e = dJ/dt dq + J ddq."""
        q = as_vector(q, 3, "q")
        dq = as_vector(dq, 3, "dq")
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, dq)
        pin.updateFramePlacements(self.model, self.data)
        dJ6 = pin.getFrameJacobianTimeVariation(
            self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        return dJ6[[0, 1, 5], :].copy()

    def inverse_kinematics(self, x_e: np.ndarray) -> np.ndarray:
        """q = invkine(x_e), analytic, knee branch q2 > 0 (docs/design.md §1)."""
        x_e = as_vector(x_e, 3, "x_e")
        return self.inverse_kinematics_unchecked(x_e)

    def inverse_kinematics_unchecked(self, x_e: np.ndarray) -> np.ndarray:
        """:meth:`inverse_kinematics` without the argument check (``x_e`` a float array of
        shape (3,)): the plant's hot path. Raises :class:`KinematicsError` out of reach."""
        l1, l2, l3 = self.link_lengths
        th3 = x_e[2] + math.pi - self._angle_offset
        hx = x_e[0] - l3 * math.cos(th3)
        hy = x_e[1] - l3 * math.sin(th3)
        r2 = hx * hx + hy * hy
        r = math.sqrt(r2)
        reach_max, reach_min = l1 + l2, abs(l1 - l2)
        if r > reach_max or r < reach_min:
            raise KinematicsError(
                f"back pose x_e = {np.array2string(x_e, precision=6)} is unreachable: the hip would "
                f"be {r:.6f} m from the ankle, reach is [{reach_min:.6f}, {reach_max:.6f}] m"
            )
        c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        c2 = min(1.0, max(-1.0, c2))
        q2 = math.acos(c2)
        s2 = math.sin(q2)
        if s2 < SINGULAR_SIN_Q2:
            raise KinematicsError(
                f"back pose x_e = {np.array2string(x_e, precision=6)} needs a straight (or fully "
                f"folded) knee, q2 = {q2:.3e} rad: the Jacobian is singular (det J = l1 l2 sin q2)"
            )
        q1 = math.atan2(hy, hx) - math.atan2(l2 * s2, l1 + l2 * c2)
        q3 = th3 - q1 - q2
        return np.array([q1, q2, q3])

    # ------------------------------------------------------------------ dynamics
    def joint_dynamics(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M, C, G) of Eq. (1) from Pinocchio: M ddq + C dq + G + B dq = [0; tau_act] + J^T F_hm."""
        q = as_vector(q, 3, "q")
        dq = as_vector(dq, 3, "dq")
        return self._joint_dynamics(q, dq)

    def _joint_dynamics(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        M = pin.crba(self.model, self.data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()
        G = pin.computeGeneralizedGravity(self.model, self.data, q).copy()
        return M, C, G

    def jacobian_and_rate_unchecked(
        self, q: np.ndarray, dq: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(J, dJ/dt) of :meth:`jacobian` and :meth:`jacobian_dot` in one Pinocchio pass, without
        the argument checks (float arrays (3,)); Eq. (2). Like :meth:`jacobians` it raises the
        KinematicsError of a singular pose (:meth:`check_regular`), since its callers invert J."""
        return self._kin(q, dq)

    def jacobians(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J, dJ/dt) at (q, dq) for a caller that inverts J (Eq. 2-3): raises the
        :class:`KinematicsError` of the inverse kinematics if the knee is straight (or fully
        folded), |sin q2| < :data:`SINGULAR_SIN_Q2`, where det J = l1 l2 sin q2 vanishes."""
        q = as_vector(q, 3, "q")
        dq = as_vector(dq, 3, "dq")
        return self._kin(q, dq)

    def check_regular(self, q: np.ndarray) -> None:
        """Raise :class:`KinematicsError` if J(q) is singular: det J = l1 l2 sin q2 = 0, a
        straight (or fully folded) knee (docs/design.md §1), |sin q2| < SINGULAR_SIN_Q2."""
        if abs(math.sin(q[1])) < SINGULAR_SIN_Q2:
            raise KinematicsError(
                f"joint angles q = {np.array2string(np.asarray(q), precision=6)} have a straight "
                f"(or fully folded) knee, q2 = {q[1]:.3e} rad: the Jacobian is singular "
                "(det J = l1 l2 sin q2)"
            )

    def _kin(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.check_regular(q)
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, dq)
        pin.updateFramePlacements(self.model, self.data)
        rf = pin.LOCAL_WORLD_ALIGNED
        J = pin.getFrameJacobian(self.model, self.data, self.frame_id, rf)[[0, 1, 5], :]
        dJ = pin.getFrameJacobianTimeVariation(self.model, self.data, self.frame_id, rf)[
            [0, 1, 5], :
        ]
        return J, dJ

    def cartesian_dynamics(self, q: np.ndarray, dq: np.ndarray) -> CartesianDynamics:
        """Eq. (3): M_x = J^-T M J^-1, C_x = J^-T (C - M J^-1 dJ/dt) J^-1, G_x = J^-T G,
        B_x = J^-T B J^-1."""
        q = as_vector(q, 3, "q")
        dq = as_vector(dq, 3, "dq")
        return self._cartesian(q, dq)

    def _cartesian(self, q: np.ndarray, dq: np.ndarray) -> CartesianDynamics:
        M, C, G = self._joint_dynamics(q, dq)
        J, dJ = self._kin(q, dq)
        Ji = np.linalg.inv(J)
        JiT = Ji.T
        M_x = JiT @ M @ Ji
        C_x = JiT @ (C - M @ Ji @ dJ) @ Ji
        G_x = JiT @ G
        B_x = JiT @ self._B @ Ji
        return CartesianDynamics(M_x, C_x, G_x, B_x, J, Ji)

    def constrained_dynamics(self, q: np.ndarray, dq: np.ndarray) -> ConstrainedDynamics:
        """The 2-DOF partition of Eq. (7): M_ea, C_ea, G_ea, B_xea, B_ea (docs/design.md §4)."""
        q = as_vector(q, 3, "q")
        dq = as_vector(dq, 3, "dq")
        return self.constrained_dynamics_unchecked(q, dq)

    def constrained_dynamics_unchecked(self, q: np.ndarray, dq: np.ndarray) -> ConstrainedDynamics:
        """:meth:`constrained_dynamics` without the argument checks (float arrays (3,))."""
        cd = self._cartesian(q, dq)
        JiT = cd.J_inv.T
        return ConstrainedDynamics(
            cd.M_x[:2, :2], cd.C_x[:2, :2], cd.G_x[:2], cd.B_x[:2, :2], JiT[:2, 1:3], cd
        )

    def constrained_acceleration(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        tau_act: np.ndarray,
        force_xy: np.ndarray,
        ddx_ez: float,
    ) -> tuple[np.ndarray, float]:
        """Eq. (7): (ddx_ea, tau_ez) with the posture held, ddx_ez prescribed, damping included.

        ddx_ea = M_ea^-1 (B_ea tau_act + F_hm,xy - (C_x + B_x)[a, :] dx_e - G_ea - M_az ddx_ez),
        tau_ez = M_za ddx_ea + M_zz ddx_ez + (C_x + B_x)[z, :] dx_e + G_ez - (J^-T)[z, 1:3] tau_act.
        Units: m/s², N m.
        """
        q = as_vector(q, 3, "q")
        dq = as_vector(dq, 3, "dq")
        tau_act = as_vector(tau_act, 2, "tau_act")
        force_xy = as_vector(force_xy, 2, "force_xy")
        ddx_ez = float(as_vector([ddx_ez], 1, "ddx_ez")[0])
        return self.constrained_acceleration_unchecked(q, dq, tau_act, force_xy, ddx_ez)

    def constrained_acceleration_unchecked(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        tau_act: np.ndarray,
        force_xy: np.ndarray,
        ddx_ez: float,
    ) -> tuple[np.ndarray, float]:
        """:meth:`constrained_acceleration` without the argument checks (q, dq float arrays
        (3,), tau_act and force_xy (2,), ddx_ez a float): the plant's hot path."""
        cd = self._cartesian(q, dq)
        dx_e = cd.J @ dq
        JiT = cd.J_inv.T
        gen = JiT[:, 1:3] @ tau_act
        h = (cd.C_x + cd.B_x) @ dx_e + cd.G_x
        M = cd.M_x
        rhs = gen[:2] + force_xy - h[:2] - M[:2, 2] * ddx_ez
        ddx_ea = np.linalg.solve(M[:2, :2], rhs)
        tau_ez = float(M[2, :2] @ ddx_ea + M[2, 2] * ddx_ez + h[2] - gen[2])
        return ddx_ea, tau_ez

    def joint_state(self, x_e: np.ndarray, dx_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, dq) from the Cartesian back state: q = invkine(x_e), dq = J^-1 dx_e (Eq. 2)."""
        x_e = as_vector(x_e, 3, "x_e")
        dx_e = as_vector(dx_e, 3, "dx_e")
        q = self.inverse_kinematics_unchecked(x_e)
        J = self.jacobian(q)
        return q, np.linalg.solve(J, dx_e)

    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """T = 1/2 dq^T M dq, J."""
        M, _, _ = self.joint_dynamics(q, dq)
        return 0.5 * float(dq @ M @ dq)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy from Pinocchio, J (zero at y = 0)."""
        q = as_vector(q, 3, "q")
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def visual_urdf(self) -> str:
        """The URDF text with the unusable visual meshes dropped and the usable ones made
        absolute (:func:`exodyn.urdf.usable_visual_urdf`): the input for
        ``pinocchio.buildGeomFromUrdfString``, which then opens only meshes checked here."""
        return usable_visual_urdf(self.urdf_path, self.meshes)

    def with_params(self, **changes: float) -> StanceLeg:
        """A copy of this leg with some :class:`LegParams` fields changed (e.g. added payload)."""
        current = {f.name: getattr(self.params, f.name) for f in fields(self.params)}
        current.update(changes)
        return StanceLeg(self.urdf_path, LegParams(**current))


def load_leg(
    urdf: str | Path | None = None, params: LegParams | str | Path | None = None
) -> StanceLeg:
    """Load a stance leg, the public way to use a leg of one's own.

    ``urdf``: the path of a URDF file (validated: joints, chain, geometry and the physical
    consistency of every mass and inertia, errors are :class:`ModelError` naming the file, the
    link and the value), a packaged leg name (:data:`LEG_NAMES`) or None for the default leg.
    ``params``: :class:`LegParams`, the path of a TOML file with a ``[leg]`` table, or None for
    the packaged ``leg.toml`` (gravity, joint damping, added payload; the damping given there
    replaces the URDF's ``<dynamics damping>``).
    """
    if params is None or isinstance(params, str | Path):
        params = load_leg_params(params)
    elif not isinstance(params, LegParams):
        raise ParameterError(
            f"params must be LegParams or a TOML path, got {type(params).__name__}"
        )
    return StanceLeg(urdf, params)
