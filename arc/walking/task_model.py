r"""The walking exoskeleton's Cartesian task model per phase, from Pinocchio (docs/design.md
§10.3; the partition of Eq. 7 generalised).

A phase's constraint rows (the welded soles, the wearer's back angle and, in single support, the
swing sole's angle; :mod:`exodyn.walking.constraints`) J_c (m, 9) and the task rows J_x (n, 9)
stack into a square K = [J_c; J_x] (9 x 9), regular away from a straight knee:

    single support: X = [x_b, y_b, x_f, y_f] (the back contact point and the swing ankle, the
                    strap point), m = 3 + 2 = 5, n = 4;
    double support: X = [x_b, y_b], m = 3 + 3 + 1 = 7, n = 2.

With the model M(q) a + h(q, v) + B v = S tau + J_c^T lambda + J_x^T F (B the joint damping,
S the cylinders' columns, F the interaction forces at the task points) and K^-T J_c^T = [I; 0],
K^-T J_x^T = [0; I], the task rows of K^-T (...) give, with the constrained coordinates'
accelerations taken as zero (the welds' exactly, the held angles' as the controller's model:
the wearer's intent is not measured) and a = K^-1 [-dJ_c v; ddX - dJ_x v]:

    M_X ddX + n_X = B_X tau + F                                             (Eq. 7 generalised)
    M_X = [K^-T M K^-1]_xx,   B_X = [K^-T S]_x,
    n_X = [K^-T (M a_0 + h + B v)]_x,  a_0 = K^-1 [-dJ_c v; -dJ_x v],

and the constraint forces (the ground's on the soles, the wearer's torques) are affine in tau:

    lambda = [K^-T (M a + h + B v)]_c - [K^-T S]_c tau.

C2's regressor (as docs/design.md §5, Property 3): the rows of K^-T Y_pin(q, v, a_r) for the
back body's planar parameters beta = [m, m c_x, m c_y, I_zz] (Pinocchio's joint-torque regressor
of the planar root's body, which carries the payload), a_r the acceleration of the reference
ddX_r; the velocity terms at the measured v (Pinocchio's regressor takes one velocity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exodyn.errors import KinematicsError, ModelError
from exodyn.walking.constraints import DOUBLE, LEFT, RIGHT

__all__ = ["BETA_NAMES", "CYLINDERS", "TaskModel", "WalkingTaskModel", "task_axes"]

#: The cylinders' order of the walking plant's commands and torques.
CYLINDERS = ("left_knee", "left_hip", "right_knee", "right_hip")
#: The back body's planar dynamic parameters adapted by C2 (Pinocchio's indices 0, 1, 2, 9).
BETA_NAMES = ("m_back", "mcx_back", "mcy_back", "Izz_back")
_BETA_INDICES = [0, 1, 2, 9]
#: v index of each cylinder's joint (left hip 3, knee 4, ankle 5, right hip 6, knee 7, ...).
_CYLINDER_V = [4, 3, 7, 6]
_FRAMES = ("back_contact", "left_sole", "right_sole", "left_ankle", "right_ankle")
#: Condition number of K above which the pose counts as singular (a straight knee).
_CONDITION_LIMIT = 1e9


def task_axes(mode: int) -> tuple[str, ...]:
    """The task coordinates of a mode: ("back_x", "back_y") in double support, plus
    ("foot_x", "foot_y") of the swing ankle in single support."""
    return ("back_x", "back_y") if mode == DOUBLE else ("back_x", "back_y", "foot_x", "foot_y")


def _swing(mode: int) -> str | None:
    return {DOUBLE: None, LEFT: "right", RIGHT: "left"}[mode]


@dataclass(frozen=True)
class TaskModel:
    """The task model of one phase at one measured state (module docstring), SI units.

    ``X``, ``dX`` (n,): task positions (m) and rates (m/s); ``M`` (n, n) M_X (kg); ``rest``
    (n,) n_X (N); ``gravity`` (n,) n_X at rest (v = 0) (N; None when not asked for); ``B`` (n, 4) B_X (1/m, cylinder
    order :data:`CYLINDERS`); ``constraint_rest`` (m,) and ``constraint_B`` (m, 4): lambda =
    constraint_rest + constraint_M_x ddX - constraint_B tau with ``constraint_M_x`` (m, n);
    ``Kinv`` (9, 9); ``a0`` (9,); ``names``: the constraint rows (as
    :func:`exodyn.walking.constraint_set`).
    """

    mode: int
    X: np.ndarray
    dX: np.ndarray
    M: np.ndarray
    rest: np.ndarray
    gravity: np.ndarray | None
    B: np.ndarray
    constraint_rest: np.ndarray
    constraint_M_x: np.ndarray
    constraint_B: np.ndarray
    Kinv: np.ndarray
    a0: np.ndarray
    names: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray

    @property
    def size(self) -> int:
        """n, the number of task coordinates."""
        return int(self.X.shape[0])

    def acceleration(self, ddX: np.ndarray) -> np.ndarray:
        """a (9,) = a_0 + K^-1 [0; ddX] (Pinocchio's velocity space)."""
        n = self.size
        return self.a0 + self.Kinv[:, -n:] @ np.asarray(ddX, dtype=float)

    def multipliers(self, ddX: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """lambda (m,) at the task acceleration ddX and the cylinder torques tau (4, N m)."""
        return self.constraint_rest + self.constraint_M_x @ ddX - self.constraint_B @ tau

    def row(self, name: str) -> int:
        """Index of the constraint row ``name`` (e.g. "left_y", the left sole's normal force)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ModelError(f"no constraint row {name!r} in {self.names}") from None


class WalkingTaskModel:
    """The task model of :class:`exodyn.walking.model.WalkingModel` (module docstring).

    ``model``: the controller's own walking model (its Pinocchio data is used here).
    """

    def __init__(self, model: object) -> None:
        self.model = model
        pm = model.model  # type: ignore[attr-defined]
        self._regressor_data = pm.createData()
        self._gravity_data = pm.createData()
        self.beta_nominal = np.asarray(pm.inertias[1].toDynamicParameters())[_BETA_INDICES]
        S = np.zeros((pm.nv, 4))
        for k, j in enumerate(_CYLINDER_V):
            S[j, k] = 1.0
        self._S = S

    def state(self, q9: np.ndarray, v9: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinocchio's (q (10,), v (9,)) from the world coordinates and rates (9 each)."""
        m = self.model
        q = m.configuration(q9[0:3], q9[3:9])  # type: ignore[attr-defined]
        return q, m.velocity(q, v9[0:3], v9[3:9])  # type: ignore[attr-defined]

    def evaluate(
        self, q9: np.ndarray, v9: np.ndarray, mode: int, gravity: bool = True
    ) -> TaskModel:
        """The task model of ``mode`` (0 double, 1 left, 2 right support) at the measured
        world coordinates q9 and rates v9 (9 each); ``gravity=False`` skips n_X at rest
        (``TaskModel.gravity`` None: only C1 reads it)."""
        model = self.model
        q, v = self.state(np.asarray(q9, dtype=float), np.asarray(v9, dtype=float))
        t = model.terms_unchecked(q, v, _FRAMES)  # type: ignore[attr-defined]
        swing = _swing(mode)
        feet = (
            ("left", "right") if swing is None else (("right",) if swing == "left" else ("left",))
        )
        rows, drift, names = [], [], []
        for f in feet:
            rows.append(t.J[f"{f}_sole"])
            drift.append(t.drift[f"{f}_sole"])
            names.extend(f"{f}_{r}" for r in ("x", "y", "angle"))
        rows.append(t.J["back_contact"][2:3])
        drift.append(t.drift["back_contact"][2:3])
        names.append("back_angle")
        if swing is not None:
            rows.append(t.J[f"{swing}_sole"][2:3])
            drift.append(t.drift[f"{swing}_sole"][2:3])
            names.append("foot_angle")
        m_c = len(names)
        task = [("back_contact", t.poses["back_contact"][:2])]
        if swing is not None:
            task.append((f"{swing}_ankle", t.poses[f"{swing}_ankle"][:2]))
        for frame, _ in task:
            rows.append(t.J[frame][:2])
            drift.append(t.drift[frame][:2])
        K = np.vstack(rows)
        try:
            Kinv = np.linalg.inv(K)
        except np.linalg.LinAlgError:
            Kinv = None
        # 1-norm condition number ||K||_1 ||K^-1||_1 (no SVD on the control step's path)
        if Kinv is None or np.linalg.norm(K, 1) * np.linalg.norm(Kinv, 1) > _CONDITION_LIMIT:
            raise KinematicsError(
                f"the task model of mode {mode} is singular at q = {np.round(q9, 4).tolist()} "
                f"(a straight knee?)"
            )
        KT = Kinv.T
        a0 = -Kinv @ np.concatenate(drift)
        damping = model.damping * v  # type: ignore[attr-defined]
        full = KT @ (t.M @ a0 + t.h + damping)
        Lam = KT @ t.M @ Kinv
        KS = KT @ self._S
        rest_g = None
        if gravity:
            g = pin.computeGeneralizedGravity(model.model, self._gravity_data, q)  # type: ignore[attr-defined]
            rest_g = (KT @ g)[m_c:]
        X = np.concatenate([p for _, p in task])
        dX = K[m_c:] @ v
        return TaskModel(
            mode=int(mode),
            X=X,
            dX=dX,
            M=Lam[m_c:, m_c:],
            rest=full[m_c:],
            gravity=rest_g,
            B=KS[m_c:],
            constraint_rest=full[:m_c],
            constraint_M_x=Lam[:m_c, m_c:],
            constraint_B=KS[:m_c],
            Kinv=Kinv,
            a0=a0,
            names=tuple(names),
            q=q,
            v=v,
        )

    def regressor(self, tm: TaskModel, ddX_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f0 (n,), Y (n, 4)) with M_X ddX_r + n_X = f0 + Y beta at the reference task
        acceleration ddX_r, beta = [m, m c_x, m c_y, I_zz] of the back body (module docstring)."""
        model = self.model
        a_r = tm.acceleration(ddX_r)
        Yp = pin.computeJointTorqueRegressor(
            model.model,
            self._regressor_data,
            tm.q,
            tm.v,
            a_r,  # type: ignore[attr-defined]
        )
        n = tm.size
        KT = tm.Kinv.T
        Y = (KT @ Yp[:, _BETA_INDICES])[-n:]
        total = tm.M @ np.asarray(ddX_r, dtype=float) + tm.rest
        return total - Y @ self.beta_nominal, Y
