r"""Torque allocation of the over-actuated double support (docs/design.md §10.3).

In double support the closed chain has 2 task coordinates (the back point) and 4 cylinders. The
middle level asks for the back-frame force F_c (2,) (B_X tau = F_c, :mod:`.task_model`); the
remaining two directions of tau move no coordinate but set the ground forces, i.e. the closed
chain's internal force and how the weight is shared. The allocation takes

    minimise  sum_i (tau_i / tau_avail,i)^2
    subject to  B_X tau = F_c,                                   (the back force)
                (1 - s) lambda_n,lead - s lambda_n,trail = 0,      (the weight share)

with lambda = lambda_0 - B_c tau the ground forces (affine in tau at the commanded acceleration,
:meth:`TaskModel.multipliers`), s in [0, 1] the share of the weight carried by the leading leg
(the one that touched down last), ramping 0 -> 1 over the double support, and tau_avail the
torque each cylinder can give at its pose (|h_i(q)| A_1 (P_s - P_t), N m). With A tau = b the
three rows and W = diag(tau_avail^2), the weighted least-norm solution in closed form is

    tau = W A^T (A W A^T)^-1 b.

The internal force of the chain, half the difference of the two feet's tangential ground forces
(lambda_t,lead - lambda_t,trail) / 2 (N), is what this choice leaves; it is logged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exodyn.errors import ModelError, ParameterError

from .task_model import TaskModel

__all__ = ["Allocation", "allocate_double_support", "weighted_least_norm"]


@dataclass(frozen=True)
class Allocation:
    """One allocation: ``torques`` (4, N m, cylinder order), ``share`` s, the predicted ground
    normal forces ``normal`` {foot: N} and tangential forces ``tangential`` {foot: N}, and the
    ``internal_force`` (N) of the closed chain (module docstring)."""

    torques: np.ndarray
    share: float
    normal: dict[str, float]
    tangential: dict[str, float]
    internal_force: float


def weighted_least_norm(A: np.ndarray, b: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """argmin x^T W^-1 x subject to A x = b, W = diag(weights) (> 0): x = W A^T (A W A^T)^-1 b."""
    w = np.asarray(weights, dtype=float)
    if np.any(~np.isfinite(w)) or np.any(w <= 0.0):
        raise ParameterError(f"allocation weights must be finite and > 0, got {w.tolist()}")
    AW = A * w
    G = AW @ A.T
    try:
        y = np.linalg.solve(G, b)
    except np.linalg.LinAlgError:
        raise ModelError(
            f"the allocation's rows are dependent (rank {np.linalg.matrix_rank(A)} of {A.shape[0]})"
        ) from None
    return AW.T @ y


def allocate_double_support(
    tm: TaskModel,
    force: np.ndarray,
    ddX: np.ndarray,
    share: float,
    leading: str,
    available: np.ndarray,
) -> Allocation:
    """The torques (4,) that give the back-frame force ``force`` (2, N) in double support with
    the leading foot ``leading`` ("left" or "right") carrying the share ``share`` of the
    weight, at the commanded task acceleration ``ddX`` (2, m/s^2); ``available``: tau_avail
    (4, N m) (module docstring)."""
    if tm.size != 2:
        raise ModelError(f"the allocation is for double support (2 task rows), got {tm.size}")
    if leading not in ("left", "right"):
        raise ParameterError(f"leading = {leading!r}; allowed: left, right")
    s = float(np.clip(share, 0.0, 1.0))
    trail = "right" if leading == "left" else "left"
    i_lead, i_trail = tm.row(f"{leading}_y"), tm.row(f"{trail}_y")
    lam0 = tm.constraint_rest + tm.constraint_M_x @ ddX
    c = np.zeros(len(tm.names))
    c[i_lead], c[i_trail] = 1.0 - s, -s
    A = np.vstack([tm.B, c @ tm.constraint_B])
    b = np.concatenate([np.asarray(force, dtype=float), [c @ lam0]])
    tau = weighted_least_norm(A, b, np.asarray(available, dtype=float) ** 2)
    lam = lam0 - tm.constraint_B @ tau
    normal = {f: float(lam[tm.row(f"{f}_y")]) for f in ("left", "right")}
    tangential = {f: float(lam[tm.row(f"{f}_x")]) for f in ("left", "right")}
    internal = 0.5 * (tangential[leading] - tangential[trail])
    return Allocation(tau, s, normal, tangential, internal)
