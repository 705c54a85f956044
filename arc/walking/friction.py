r"""Single support within the stance foot's friction cone (docs/design.md §10.3,
docs/walking_control.md "Friction-compatible single support").

In single support B_X is square: the middle level's task force F_c (4,) fixes the four cylinder
torques tau = B_X^-1 F_c and, through the dynamics, the stance sole's ground force. With the
task model (:mod:`.task_model`)

    M_X ddX + n_X = B_X tau + F,      lambda = lambda_c0 + Lambda_cx ddX - B_c tau,

and the measured interaction forces F (4,) (the back strap and the swing foot's strap), the
ground force is affine in F_c:

    lambda(F_c) = lambda_0 + P F_c,
    P = Lambda_cx M_X^-1 - B_c B_X^-1,   lambda_0 = lambda_c0 + Lambda_cx M_X^-1 (F - n_X).

The stance sole's rows (tangential lambda_t, normal lambda_n) must stay inside the friction cone
|lambda_t| <= mu_s lambda_n with a margin mu_s < mu (the model is the controller's nominal one),
and the normal force above lambda_min:

    (+-e_t - mu_s e_n)^T lambda(F_c) <= 0,      -e_n^T lambda(F_c) <= -lambda_min.

Where F_c violates them, it is replaced by the closest force that satisfies them in the metric
of the task inertia, ||F_c' - F_c||^2_{M_X}: a change of the light swing foot's force costs less
than one of the heavy back's, so the swing foot gives way first and the back keeps its loop (the
opposite weighting, Gauss's ||.||^2_{M_X^-1}, would hold the foot and push the back off the
wearer's). With the active rows a_i^T F_c <= b_i (a_i = P^T c_i) stacked as A, b and
W = M_X^-1, the projection onto their intersection is

    F_c' = F_c - W A^T (A W A^T)^-1 (A F_c - b),

with the active set grown from the violated rows until none is violated (at most three rows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .task_model import TaskModel

__all__ = ["FrictionLimit", "friction_compatible_force"]


@dataclass(frozen=True)
class FrictionLimit:
    """The result of :func:`friction_compatible_force`: the task force ``force`` (4, N), the
    predicted stance ground force before (``ratio_asked``: |lambda_t| / lambda_n of F_c) and
    after (``ratio``, ``normal`` N), and ``active`` (the number of rows that were active: 0 when
    F_c was kept)."""

    force: np.ndarray
    ratio_asked: float
    ratio: float
    normal: float
    active: int


def _ratio(lam: np.ndarray) -> float:
    t, n = float(lam[0]), float(lam[1])
    return abs(t) / n if n > 0.0 else np.inf


def friction_compatible_force(
    tm: TaskModel,
    force: np.ndarray,
    interaction: np.ndarray,
    stance: str,
    mu: float,
    normal_min: float,
) -> FrictionLimit:
    """The task force closest to ``force`` (F_c, 4, N) whose predicted ground force on the
    ``stance`` sole ("left" or "right") satisfies |lambda_t| <= ``mu`` lambda_n and lambda_n >=
    ``normal_min`` (N), at the measured interaction forces ``interaction`` (F, 4, N: back x, y,
    swing ankle x, y) (module docstring)."""
    F_c = np.asarray(force, dtype=float)
    rows = [tm.row(f"{stance}_x"), tm.row(f"{stance}_y")]
    Minv = np.linalg.inv(tm.M)
    Lcx = tm.constraint_M_x[rows]
    P = Lcx @ Minv - tm.constraint_B[rows] @ np.linalg.inv(tm.B)
    lam0 = tm.constraint_rest[rows] + Lcx @ Minv @ (np.asarray(interaction, float) - tm.rest)
    # c^T lambda <= d per row: lambda = [lambda_t, lambda_n]
    C = np.array([[1.0, -mu], [-1.0, -mu], [0.0, -1.0]])
    d = np.array([0.0, 0.0, -normal_min])
    A_all = C @ P
    b_all = d - C @ lam0
    lam = lam0 + P @ F_c
    asked = _ratio(lam)
    active: list[int] = []
    out = F_c
    for _ in range(3):
        violated = [i for i in range(3) if i not in active and A_all[i] @ out > b_all[i] + 1e-9]
        if not violated:
            break
        active.append(max(violated, key=lambda i: A_all[i] @ out - b_all[i]))
        A, b = A_all[active], b_all[active]
        G = A @ Minv @ A.T
        out = F_c - Minv @ A.T @ np.linalg.solve(G, A @ F_c - b)
    lam = lam0 + P @ out
    return FrictionLimit(
        force=out, ratio_asked=asked, ratio=_ratio(lam), normal=float(lam[1]), active=len(active)
    )
