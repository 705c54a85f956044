"""Walking phases as constraint sets on the one walking model (docs/design.md §10.1).

Contact modes: :data:`DOUBLE` (both soles welded), :data:`LEFT` / :data:`RIGHT` (single
support on that foot). A welded sole is a flat-foot weld, 3 rows (sole x, y, angle against its
anchor pose). The wearer holds the back angle x_ez always and the swing sole's angle in single
support, each a rheonomic row phi(q) = phi_ref(t). Rows, in order: each welded sole's
(x, y, angle), left first; the back angle; in single support, the swing sole's angle. So
double support leaves 9 - 6 - 1 = 2 DOF, single support 9 - 3 - 2 = 4 DOF.

Dynamics (sign convention M a + h = tau + J^T lambda)::

    [M  J^T] [  a    ]   [tau - h]
    [J   0 ] [-lambda] = [ gamma ],
    gamma = -dJ/dt v + a_ref - 2 w (J v - v_ref) - w^2 (phi - phi_ref)

(Baumgarte drift correction with a critically damped error e'' + 2 w e' + w^2 e = 0; w = 0
imposes J a + dJ/dt v = a_ref alone). The rows are the LOCAL_WORLD_ALIGNED frame Jacobian of
each sole and back frame, so each constraint imposes the CLASSICAL acceleration of the frame's
origin, and lambda of a weld is the wrench (force x, force y, moment) that the ground applies at
the sole point in world axes, lambda of a held angle the pure torque that the wearer applies to
that body.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..checks import as_vector
from ..errors import ModelError, ParameterError
from .model import LEGS, WalkingModel, WalkingTerms, wrap_angle

__all__ = [
    "DOUBLE",
    "LEFT",
    "RIGHT",
    "MODE_NAMES",
    "DEFAULT_BAUMGARTE",
    "welded_feet",
    "swing_foot",
    "constraint_frames",
    "HeldAngles",
    "Anchors",
    "ConstraintSet",
    "constraint_set",
    "kkt_solve",
    "PhaseDynamics",
    "phase_dynamics",
    "phase_dynamics_elimination",
    "Impact",
    "impact",
    "friction_ratio",
]

DOUBLE, LEFT, RIGHT = 0, 1, 2
MODE_NAMES = ("double support", "left support", "right support")
#: Baumgarte rate w (rad/s): the constraint error decays as (1 + w t) exp(-w t), a time constant
#: of 50 ms, far slower than the RK4 step (5e-5 s, stable for w dt << 1) and than the hydraulic
#: modes (30-190 rad/s and up), so the correction never stiffens the step, yet fast enough to
#: remove the integrator's drift within a double support (0.12 s).
DEFAULT_BAUMGARTE = 20.0
_WELD_ROWS = ("x", "y", "angle")


def _check_mode(mode: int) -> int:
    if mode not in (DOUBLE, LEFT, RIGHT) or isinstance(mode, bool):
        raise ParameterError(
            f"contact mode = {mode!r}; allowed 0 (double support), 1 (left support), "
            "2 (right support)"
        )
    return int(mode)


def welded_feet(mode: int) -> tuple[str, ...]:
    """The welded feet of a mode: ("left", "right"), ("left",) or ("right",)."""
    return (LEGS, ("left",), ("right",))[_check_mode(mode)]


def swing_foot(mode: int) -> str | None:
    """The foot off the ground: None in double support, else the other foot."""
    return (None, "right", "left")[_check_mode(mode)]


def constraint_frames(mode: int) -> tuple[str, ...]:
    """The frames whose terms :func:`constraint_set` reads in that mode."""
    swing = swing_foot(mode)
    soles = tuple(f"{foot}_sole" for foot in welded_feet(mode))
    return (*soles, "back_contact") + ((f"{swing}_sole",) if swing else ())


def _triple(value: object, name: str) -> np.ndarray:
    arr = as_vector(value, 3, name)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class HeldAngles:
    """The wearer's held angles at one instant: (angle, rate, acceleration) (rad, rad/s, rad/s^2).

    ``back``: the back angle x_ez's target; ``foot``: the swing sole's angle target (ignored in
    double support).
    """

    back: np.ndarray
    foot: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "back", _triple(self.back, "HeldAngles.back"))
        object.__setattr__(self, "foot", _triple(self.foot, "HeldAngles.foot"))


@dataclass(frozen=True)
class Anchors:
    """Weld pose (x, y, angle) of each sole (m, m, rad); a foot's entry is used while welded."""

    left: np.ndarray
    right: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "left", _triple(self.left, "Anchors.left"))
        object.__setattr__(self, "right", _triple(self.right, "Anchors.right"))

    def of(self, foot: str) -> np.ndarray:
        """The anchor of ``foot`` ("left" or "right")."""
        if foot not in LEGS:
            raise ParameterError(f"foot = {foot!r}; allowed: {', '.join(LEGS)}")
        return self.left if foot == "left" else self.right

    @classmethod
    def at(cls, model: WalkingModel, q: np.ndarray) -> Anchors:
        """Both soles' poses at q: the anchors of a weld made there."""
        return cls(model.frame_pose(q, "left_sole"), model.frame_pose(q, "right_sole"))


@dataclass(frozen=True)
class ConstraintSet:
    """The m rows of a mode at (q, v): phi(q) = phi_ref(t).

    ``J`` (m, 9), ``drift`` dJ/dt v (m,), ``position_residual`` phi - phi_ref (angles wrapped
    into (-pi, pi]), ``velocity_residual`` J v - v_ref, ``velocity_reference`` v_ref,
    ``acceleration_reference`` a_ref (0 for welds), ``names`` e.g. ("left_x", "left_y",
    "left_angle", "back_angle", "foot_angle").
    """

    J: np.ndarray
    drift: np.ndarray
    position_residual: np.ndarray
    velocity_residual: np.ndarray
    velocity_reference: np.ndarray
    acceleration_reference: np.ndarray
    names: tuple[str, ...]
    mode: int

    @property
    def size(self) -> int:
        """m, the number of rows."""
        return len(self.names)

    def gamma(self, baumgarte: float = DEFAULT_BAUMGARTE) -> np.ndarray:
        """J a = gamma: -dJ/dt v + a_ref - 2 w (J v - v_ref) - w^2 (phi - phi_ref)."""
        w = _check_baumgarte(baumgarte)
        return (
            -self.drift
            + self.acceleration_reference
            - 2.0 * w * self.velocity_residual
            - w * w * self.position_residual
        )


def _check_baumgarte(w: float) -> float:
    if not (math.isfinite(w) and w >= 0.0):
        raise ParameterError(f"baumgarte = {w!r} rad/s; allowed range [0, inf) rad/s")
    return float(w)


def _terms(model: WalkingModel, state: WalkingTerms | tuple, mode: int) -> WalkingTerms:
    frames = constraint_frames(mode)
    if isinstance(state, WalkingTerms):
        missing = [f for f in frames if f not in state.J]
        if missing:
            raise ModelError(
                f"the terms lack frame(s) {missing} that {MODE_NAMES[mode]} needs; "
                f"compute them with model.terms(q, v, {frames})"
            )
        return state
    try:
        q, v = state
    except (TypeError, ValueError):
        raise ParameterError(
            f"state must be WalkingTerms or a pair (q, v), got {type(state).__name__}"
        ) from None
    return model.terms(q, v, frames)


def constraint_set(
    model: WalkingModel,
    state: WalkingTerms | tuple,
    mode: int,
    anchors: Anchors,
    held: HeldAngles,
) -> ConstraintSet:
    """The rows of ``mode`` (docs/design.md §10.1) at ``state`` = :class:`WalkingTerms` (with
    the frames of :func:`constraint_frames`) or a pair (q, v)."""
    mode = _check_mode(mode)
    t = _terms(model, state, mode)
    feet = welded_feet(mode)
    swing = swing_foot(mode)
    n_weld = 3 * len(feet)
    m = n_weld + (1 if swing is None else 2)
    J = np.empty((m, t.v.shape[0]))
    drift, pos = np.empty(m), np.empty(m)
    v_ref, a_ref = np.zeros(m), np.zeros(m)
    names: list[str] = []
    for k, foot in enumerate(feet):
        frame = f"{foot}_sole"
        rows = slice(3 * k, 3 * k + 3)
        J[rows] = t.J[frame]
        drift[rows] = t.drift[frame]
        pos[rows] = t.poses[frame] - anchors.of(foot)
        pos[3 * k + 2] = wrap_angle(pos[3 * k + 2])
        names.extend(f"{foot}_{row}" for row in _WELD_ROWS)
    held_rows = [("back_contact", held.back, "back_angle")]
    if swing is not None:
        held_rows.append((f"{swing}_sole", held.foot, "foot_angle"))
    for k, (frame, target, name) in enumerate(held_rows, start=n_weld):
        J[k] = t.J[frame][2]
        drift[k] = t.drift[frame][2]
        pos[k] = wrap_angle(t.poses[frame][2] - target[0])
        v_ref[k], a_ref[k] = target[1], target[2]
        names.append(name)
    return ConstraintSet(
        J=J,
        drift=drift,
        position_residual=pos,
        velocity_residual=J @ t.v - v_ref,
        velocity_reference=v_ref,
        acceleration_reference=a_ref,
        names=tuple(names),
        mode=mode,
    )


def kkt_solve(
    M: np.ndarray, force: np.ndarray, J: np.ndarray, gamma: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(a, lambda) of M a = force + J^T lambda, J a = gamma (``force`` = tau - h).

    One dense LU solve of [M J^T; J 0] [a; -lambda] = [force; gamma]; a ModelError names the
    rows' rank when J loses rank (redundant or singular constraints).
    """
    n, m = M.shape[0], J.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = M
    K[:n, n:] = J.T
    K[n:, :n] = J
    try:
        sol = np.linalg.solve(K, np.concatenate((force, gamma)))
    except np.linalg.LinAlgError:
        raise ModelError(
            f"the constraint rows are singular: rank {np.linalg.matrix_rank(J)} of {m} rows"
        ) from None
    return sol[:n], -sol[n:]


@dataclass(frozen=True)
class PhaseDynamics:
    """The constrained dynamics of one mode at (q, v, tau).

    ``a`` (9,) generalised acceleration; ``weld_force`` {foot: (force x, force y = normal,
    moment about the sole point)} that the ground applies on that sole (N, N, N m, world);
    ``wearer_torque`` (tau_back, tau_foot) the wearer applies to the back and the swing foot
    (N m; tau_foot = 0 in double support); ``multipliers`` lambda (m,) in the rows' order;
    ``constraints`` the rows (their residuals are the drift to report).
    """

    a: np.ndarray
    weld_force: dict[str, np.ndarray]
    wearer_torque: np.ndarray
    multipliers: np.ndarray
    constraints: ConstraintSet


def _phase_result(cs: ConstraintSet, a: np.ndarray, lam: np.ndarray) -> PhaseDynamics:
    feet = welded_feet(cs.mode)
    weld = {foot: lam[3 * k : 3 * k + 3].copy() for k, foot in enumerate(feet)}
    k = 3 * len(feet)
    wearer = np.array([lam[k], lam[k + 1] if cs.size > k + 1 else 0.0])
    return PhaseDynamics(a, weld, wearer, lam, cs)


def _setup(
    model: WalkingModel,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    mode: int,
    anchors: Anchors,
    held: HeldAngles,
    terms: WalkingTerms | None,
) -> tuple[WalkingTerms, ConstraintSet, np.ndarray]:
    tau = as_vector(tau, model.nv, "tau")
    mode = _check_mode(mode)
    if terms is None:
        terms = model.terms(q, v, constraint_frames(mode))
    return terms, constraint_set(model, terms, mode, anchors, held), tau


def phase_dynamics(
    model: WalkingModel,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    mode: int,
    anchors: Anchors,
    held: HeldAngles,
    baumgarte: float = DEFAULT_BAUMGARTE,
    terms: WalkingTerms | None = None,
) -> PhaseDynamics:
    """KKT solution of a mode (module docstring; docs/design.md §10.1).

    ``tau`` (9,): the generalised force of everything but gravity, the velocity terms and the
    constraints (actuators, joint damping -B v, interface springs), N and N m. ``terms``: a
    :meth:`WalkingModel.terms` of the same (q, v) to reuse (then q and v are not read).
    """
    t, cs, tau = _setup(model, q, v, tau, mode, anchors, held, terms)
    a, lam = kkt_solve(t.M, tau - t.h, cs.J, cs.gamma(baumgarte))
    return _phase_result(cs, a, lam)


def phase_dynamics_elimination(
    model: WalkingModel,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    mode: int,
    anchors: Anchors,
    held: HeldAngles,
    baumgarte: float = DEFAULT_BAUMGARTE,
    terms: WalkingTerms | None = None,
) -> PhaseDynamics:
    """:func:`phase_dynamics` by null-space elimination (a second formulation, an oracle).

    With J = U S V^T, a = a_p + N z where a_p = J^+ gamma and N = null(J) (the last 9 - m
    columns of V); the minimal coordinates obey (N^T M N) z = N^T (tau - h - M a_p), and
    lambda = (J J^T)^-1 J (M a + h - tau).
    """
    t, cs, tau = _setup(model, q, v, tau, mode, anchors, held, terms)
    J, gamma = cs.J, cs.gamma(baumgarte)
    m = cs.size
    U, S, Vt = np.linalg.svd(J)
    if S[-1] <= 1e-10 * S[0]:
        raise ModelError(f"the constraint rows are singular: singular values {S.tolist()}")
    a_p = Vt[:m].T @ ((U.T @ gamma) / S)
    N = Vt[m:].T
    z = np.linalg.solve(N.T @ t.M @ N, N.T @ (tau - t.h - t.M @ a_p))
    a = a_p + N @ z
    lam = np.linalg.solve(J @ J.T, J @ (t.M @ a + t.h - tau))
    return _phase_result(cs, a, lam)


@dataclass(frozen=True)
class Impact:
    """A plastic impact (restitution 0) into a mode.

    ``v_plus`` (9,); ``impulse`` Lambda (m,) in the rows' order (N s, N m s), with
    M (v+ - v-) = J^T Lambda; ``impulse_on_sole`` {foot: (x, y, moment)} that the ground gives
    each welded sole; ``energy_loss`` 1/2 (v+ - v-)^T M (v+ - v-) (J).
    """

    v_plus: np.ndarray
    impulse: np.ndarray
    impulse_on_sole: dict[str, np.ndarray]
    energy_loss: float


def impact(
    model: WalkingModel,
    q: np.ndarray,
    v_minus: np.ndarray,
    mode_after: int,
    anchors: Anchors,
    held: HeldAngles,
) -> Impact:
    """The velocity jump into ``mode_after`` at q (docs/design.md §10.1, touch-down).

    [M J^T; J 0] [v+; -Lambda] = [M v-; b], b = v_ref of the rows after the impact (0 for the
    welds, the held angles' rates), so J v+ = b exactly.
    """
    mode_after = _check_mode(mode_after)
    v_minus = as_vector(v_minus, model.nv, "v_minus")
    t = model.terms(q, v_minus, constraint_frames(mode_after))
    cs = constraint_set(model, t, mode_after, anchors, held)
    v_plus, lam = kkt_solve(t.M, t.M @ v_minus, cs.J, cs.velocity_reference)
    dv = v_plus - v_minus
    feet = welded_feet(mode_after)
    on_sole = {foot: lam[3 * k : 3 * k + 3].copy() for k, foot in enumerate(feet)}
    return Impact(v_plus, lam, on_sole, 0.5 * float(dv @ t.M @ dv))


def friction_ratio(weld_force: np.ndarray) -> float:
    """|lambda_t| / lambda_n of a weld force (tangential x, normal y, moment); inf when
    lambda_n <= 0 (the weld would pull)."""
    f = as_vector(weld_force, 3, "weld_force")
    return abs(float(f[0])) / float(f[1]) if f[1] > 0.0 else math.inf
