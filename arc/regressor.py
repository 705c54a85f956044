"""Regressor of the constrained dynamics, Property 3 / Eq. (8), computed from Pinocchio.

    M_ea(q) ddx_r + C_ea(q, dq) dx_r + G_ea(q) = f0(q, dq, dx_r, ddx_r) + Y(q, dq, dx_r, ddx_r) beta

M, C and G are linear in every body's dynamic parameters
pi = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] (Pinocchio's order; the
rotational inertia about the body frame origin). The adapted vector beta holds the planar
parameters of the back body (the back link with the payload merged in), i.e. the entries
``m, m c_x, m c_y, I_zz`` of the hip joint's body. By linearity a column of Y is the
constrained Cartesian expression evaluated with that parameter raised by one unit, minus the
nominal evaluation; f0 is the rest (docs/design.md §5).

The damping regressor Y_B (Eq. 18, ``B_xea x_3a = Y_B B_theta``) has column k equal to
``(J^-T e_k e_k^T J^-1)[a, :] dx_e``; the posture's part of dx_e is included.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from exodyn.leg import StanceLeg

__all__ = ["ConstrainedRegressor", "BETA_NAMES", "BETA_INDICES"]

BETA_NAMES = ("m_back", "mcx_back", "mcy_back", "Izz_back")
BETA_INDICES = (0, 1, 2, 9)


class ConstrainedRegressor:
    """Y, Y_B and f0 of Eq. (8) and Eq. (18) for a nominal leg model."""

    def __init__(self, leg: StanceLeg) -> None:
        self.leg = leg
        model = leg.model
        self.body = model.getJointId("hip")
        self.pi0 = np.asarray(model.inertias[self.body].toDynamicParameters()).copy()
        self.beta_nominal = self.pi0[list(BETA_INDICES)].copy()
        self._models = []
        for idx in BETA_INDICES:
            m = pin.Model(model)
            pi = self.pi0.copy()
            pi[idx] += 1.0
            m.inertias[self.body] = pin.Inertia.FromDynamicParameters(pi)
            self._models.append((m, m.createData()))
        self._data0 = model.createData()

    @staticmethod
    def _expr(model, data, q, dq, Ji, dJ, dx_r, ddx_r, dx_ez, ddx_ez) -> np.ndarray:
        """a-rows of M_x a + C_x v + G_x with a = [ddx_r, ddx_ez], v = [dx_r, dx_ez]."""
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, dq)
        G = pin.computeGeneralizedGravity(model, data, q)
        JiT = Ji.T
        M_x = JiT @ M @ Ji
        C_x = JiT @ (C - M @ Ji @ dJ) @ Ji
        G_x = JiT @ G
        return M_x[:2, :2] @ ddx_r + C_x[:2, :2] @ dx_r + G_x[:2]

    def evaluate(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        dx_r: np.ndarray,
        ddx_r: np.ndarray,
        J: np.ndarray | None = None,
        dJ: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(f0, Y, Y_B): f0 (2,), Y (2, 4) for beta, Y_B (2, 3) for the joint dampings.

        ``M_ea ddx_r + C_ea dx_r + G_ea = f0 + Y beta`` (Eq. 8) and
        ``(B_x dx_e)[a] = Y_B B_theta`` (Eq. 18, with the posture's velocity included), at the
        measured (q, dq).
        """
        leg = self.leg
        if J is None or dJ is None:
            J, dJ = leg.jacobian_and_rate_unchecked(q, dq)
        Ji = np.linalg.inv(J)
        base = self._expr(leg.model, self._data0, q, dq, Ji, dJ, dx_r, ddx_r, 0.0, 0.0)
        Y = np.empty((2, len(BETA_INDICES)))
        for k, (m, d) in enumerate(self._models):
            Y[:, k] = self._expr(m, d, q, dq, Ji, dJ, dx_r, ddx_r, 0.0, 0.0) - base
        f0 = base - Y @ self.beta_nominal
        dx_e = J @ dq
        JiT = Ji.T
        Y_B = np.empty((2, 3))
        for k in range(3):
            Y_B[:, k] = JiT[:2, k] * (Ji[k, :] @ dx_e)
        return f0, Y, Y_B
