r"""Middle levels of the walking sets on a phase's task model (docs/design.md §10.3; Eq. 17-21
and Eq. 35 on the n task coordinates of :mod:`.task_model`).

Both give the task force F_c (n,) that :class:`.controller.WalkingARC` turns into cylinder
torques (B_X^-1 F_c in single support, the allocation in double support). Their states are kept
per task coordinate (4: back x, y, swing ankle x, y), so that a phase change keeps the back's
and starts the foot's (:meth:`start`).

C2 / C3 (Eq. 17-19):

    z2 = X - x_m_hat,  dX_r = dx_m_hat - K2 z2,  z3 = dX - dX_r,
    F_c = f0 + Y beta_hat - Delta_3an_hat - K3 z3,
    d beta_hat/dt = Proj(-Gamma_beta Y^T z3),  d Delta_3an_hat/dt = Proj(Gamma2 z3),

with f0 + Y beta = M_X ddX_r + n_X (:meth:`.task_model.WalkingTaskModel.regressor`). C3 is C2
without adaptation.

C1 (Eq. 35 with the model's gravity in place of the integral's initial value G_ea(q0), a
choice: the pose changes over a stride and a constant cannot hold it):

    F_c = G_X(q) - Kp z2 - Ki int z2 dt - Kd dz2/dt.
"""

from __future__ import annotations

import numpy as np

from ..projection import Projection
from .gains import WalkingGains
from .task_model import TaskModel, WalkingTaskModel

__all__ = ["TaskARC", "TaskPID", "block_gains"]


def block_gains(gains: WalkingGains, prefix: str, mode_is_double: bool) -> np.ndarray:
    """A per-task-coordinate gain vector of a phase: (2,) in double support, (4,) in single."""
    if mode_is_double:
        g = getattr(gains, f"{prefix}_double_back")
        return np.array([g, g])
    b, f = getattr(gains, f"{prefix}_single_back"), getattr(gains, f"{prefix}_single_foot")
    return np.array([b, b, f, f])


class _TaskLevel:
    """What C1 and C2/C3 share: the logged errors z2, z3 per task coordinate (4), their start
    on a phase change, and the tracking errors z2 = X - x_m_hat, dz2/dt of Eq. (17)."""

    def __init__(self) -> None:
        self.z2 = np.zeros(4)
        self.z3 = np.zeros(4)

    def _reset(self, axes: slice) -> None:  # the level's own states of ``axes``
        raise NotImplementedError

    def start(self, axes: slice) -> None:
        """Start the task coordinates ``axes`` (the swing foot's at lift-off) at zero."""
        self._reset(axes)
        self.z2[axes] = 0.0
        self.z3[axes] = 0.0

    @staticmethod
    def _errors(
        tm: TaskModel, x_m: np.ndarray, dx_m: np.ndarray
    ) -> tuple[int, bool, np.ndarray, np.ndarray]:
        n = tm.size
        return n, n == 2, tm.X - x_m[:n], tm.dX - dx_m[:n]


class TaskPID(_TaskLevel):
    """C1 on the task coordinates (module docstring)."""

    def __init__(self, gains: WalkingGains, dt: float) -> None:
        super().__init__()
        self.gains = gains
        self.dt = float(dt)
        self.integral = np.zeros(4)  # Ki int z2 dt per task coordinate, N

    def _reset(self, axes: slice) -> None:
        self.integral[axes] = 0.0

    def force(
        self,
        tm: TaskModel,
        x_m: np.ndarray,
        dx_m: np.ndarray,
        ddx_m: np.ndarray,
        commit: bool = True,
    ) -> np.ndarray:
        """F_c (n, N) of Eq. (35) at the task model ``tm``; ``commit=False`` leaves the state."""
        n, double, z2, dz2 = self._errors(tm, x_m, dx_m)
        kp = block_gains(self.gains, "Kp", double)
        ki = block_gains(self.gains, "Ki", double)
        kd = block_gains(self.gains, "Kd", double)
        assert tm.gravity is not None, "C1 needs the task model's gravity term"
        F = tm.gravity - kp * z2 - self.integral[:n] - kd * dz2
        if commit:
            self.integral[:n] += ki * z2 * self.dt
            self.z2[:n], self.z3[:n] = z2, dz2
        return F


class TaskARC(_TaskLevel):
    """C2 (``adaptive=True``) or C3 on the task coordinates (module docstring).

    theta = [beta (4: m, m c_x, m c_y, I_zz of the back body), Delta_3an (4)]; beta_hat stays
    within [beta0 / 2, 2 beta0] (an entry of nominal 0 within +-5), |Delta_3an_hat| <=
    ``delta3_max``. beta is not adapted by default (its rate 0, as the stance sets' C2)."""

    def __init__(
        self,
        tasks: WalkingTaskModel,
        gains: WalkingGains,
        dt: float,
        adaptive: bool = True,
        beta_rate: float = 0.0,
    ) -> None:
        super().__init__()
        self.tasks = tasks
        self.gains = gains
        self.dt = float(dt)
        self.adaptive = adaptive
        self.beta_rate = float(beta_rate) if adaptive else 0.0
        b0 = tasks.beta_nominal
        blo = np.where(b0 > 0, b0 / 2.0, np.where(b0 < 0, b0 * 2.0, -5.0))
        bhi = np.where(b0 > 0, b0 * 2.0, np.where(b0 < 0, b0 / 2.0, 5.0))
        dmax = gains.delta3_max
        self.proj = Projection(
            lower=np.concatenate([blo, [-dmax] * 4]),
            upper=np.concatenate([bhi, [dmax] * 4]),
            rate=np.ones(8),
        )
        self.theta = np.concatenate([b0, np.zeros(4)])

    def _reset(self, axes: slice) -> None:  # Delta_3an_hat of the axes
        self.theta[4:][axes] = 0.0

    def force(
        self,
        tm: TaskModel,
        x_m: np.ndarray,
        dx_m: np.ndarray,
        ddx_m: np.ndarray,
        commit: bool = True,
    ) -> np.ndarray:
        """F_c (n, N) of Eq. (17)-(19) at the task model ``tm``; ``commit=False`` leaves the
        estimates and the logged errors unchanged."""
        n, double, z2, dz2 = self._errors(tm, x_m, dx_m)  # Eq. (17)
        K2 = self.gains.K2 if double else np.array([self.gains.K2] * 2 + [self.gains.K2_foot] * 2)
        K3 = block_gains(self.gains, "K3", double)
        dX_r = dx_m[:n] - K2 * z2
        ddX_r = ddx_m[:n] - K2 * dz2
        z3 = tm.dX - dX_r
        f0, Y = self.tasks.regressor(tm, ddX_r)
        beta, d3 = self.theta[:4], self.theta[4 : 4 + n]
        F = f0 + Y @ beta - d3 - K3 * z3  # Eq. (19)
        if commit:
            if self.adaptive:
                rates = block_gains(self.gains, "Gamma2", double)
                tau = np.zeros(8)
                tau[:4] = -self.beta_rate * (Y.T @ z3)
                tau[4 : 4 + n] = rates * z3
                self.theta = self.proj.step(self.theta, tau, self.dt)
            self.z2[:n], self.z3[:n] = z2, z3
        return F
