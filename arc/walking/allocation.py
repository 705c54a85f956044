r"""Torque allocation of the over-actuated double support (docs/design.md §10.3).

In double support the closed chain has 2 task coordinates (the back point) and 4 cylinders. The
middle level asks for the back-frame force F_c (2,) (B_X tau = F_c, :mod:`.task_model`); the
remaining two directions of tau move no coordinate but set the ground forces, i.e. the closed
chain's internal force and how the weight is shared. The allocation takes

    minimise  sum_i (tau_i / tau_avail,i)^2
    subject to  B_X tau = F_c,                                   (the back force)
                (1 - s) lambda_n,lead - s lambda_n,trail = 0,      (the weight share)

and, by default, the same share of the tangential force,

                (1 - s) lambda_t,lead - s lambda_t,trail = 0,      (the friction share)

so that both feet work at the same friction ratio and the trailing foot's tangential force goes
to zero with its normal force (at a share of 1 a trailing foot that still carries a tangential
force slips; measured on ``walk``: without this row the first double support slipped at 0.092 s
with lambda_t 11 N on lambda_n 14 N). With it the four rows fix the four torques and the
weighting has nothing left to choose; ``friction_row=False`` leaves the three rows and the
weighted least squares choosing the internal force. Here
lambda = lambda_0 - B_c tau are the ground forces (affine in tau at the commanded acceleration,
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
    friction_row: bool = True,
) -> Allocation:
    """The torques (4,) that give the back-frame force ``force`` (2, N) in double support with
    the leading foot ``leading`` ("left" or "right") carrying the share ``share`` of the
    weight, at the commanded task acceleration ``ddX`` (2, m/s^2); ``available``: tau_avail
    (4, N m); ``friction_row``: also give the leading foot the share s of the tangential force
    (module docstring)."""
    if tm.size != 2:
        raise ModelError(f"the allocation is for double support (2 task rows), got {tm.size}")
    if leading not in ("left", "right"):
        raise ParameterError(f"leading = {leading!r}; allowed: left, right")
    s = float(np.clip(share, 0.0, 1.0))
    trail = "right" if leading == "left" else "left"
    lam0 = tm.constraint_rest + tm.constraint_M_x @ ddX
    rows = [tm.B]
    rhs = [np.asarray(force, dtype=float)]
    for axis in ("y", "x") if friction_row else ("y",):
        # (1 - s) lambda_lead - s lambda_trail = 0, with lambda = lambda_0 - B_c tau
        c = np.zeros(len(tm.names))
        c[tm.row(f"{leading}_{axis}")], c[tm.row(f"{trail}_{axis}")] = 1.0 - s, -s
        rows.append((c @ tm.constraint_B)[None, :])
        rhs.append(np.array([c @ lam0]))
    A = np.vstack(rows)
    b = np.concatenate(rhs)
    tau = weighted_least_norm(A, b, np.asarray(available, dtype=float) ** 2)
    lam = lam0 - tm.constraint_B @ tau
    normal = {f: float(lam[tm.row(f"{f}_y")]) for f in ("left", "right")}
    tangential = {f: float(lam[tm.row(f"{f}_x")]) for f in ("left", "right")}
    internal = 0.5 * (tangential[leading] - tangential[trail])
    return Allocation(tau, s, normal, tangential, internal)
