"""Contacts and events of the walking plant, located inside the integrator's step
(docs/design.md §10.1).

One control period is integrated by RK4 with ``substeps`` fixed steps within the current
contact mode. After each step the event functions are evaluated at its end:

* **touch-down** of a foot in the air: its sole height y_s (m) crosses 0 moving down;
* **lift-off** of a welded foot in double support: its ground force leaves the friction cone,
  g = mu lambda_n - |lambda_t| crosses 0 (N), after the human has lifted that foot (the
  gait's schedule): the unloading foot that the strap lifts lets go when the ground can no
  longer hold it, by its normal force reaching 0 or by the friction it needs exceeding
  mu lambda_n (docs/walking.md);
* before the human lifts the foot, the same crossing is a **pull** (lambda_n < 0) or a
  **slip** (|lambda_t| / lambda_n > mu). A pull in double support opens the contact (a
  lift-off flagged ``pull``; the run goes on and ends with the status ``"pull"`` and a
  message); a pull on the only support or a slip stops the run with that status and a
  message naming the time, the foot and the value (:class:`ContactError`).

An event's time is the root of its function along the RK4 step from the step's start,
``g(rk4(t_a, x_a, u, s))``, found by bisection on s to 1e-13 s. At a touch-down the plastic
impact (restitution 0, :func:`exodyn.walking.constraints.impact`) gives the velocity after it
with the new weld at the sole's pose then, its energy loss 1/2 dv^T M dv (J) is recorded; a
lift-off only changes the mode. The rest of the step is integrated in the new mode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import SimulationError
from .constraints import DOUBLE, LEFT, RIGHT, impact
from .model import LEGS as FEET

#: Height (m) a sole must rise to after its lift-off before a touch-down can be detected
#: (docs/walking.md): a foot let go at the edge of its friction cone may dip by rounding.
TOUCHDOWN_CLEARANCE = 1e-3

__all__ = ["TOUCHDOWN_CLEARANCE", "ContactError", "Event", "HybridStepper"]

_TIME_TOLERANCE = 1e-13
_SUPPORT_AFTER_LIFT = {"left": RIGHT, "right": LEFT}
_SWING = {LEFT: "right", RIGHT: "left"}


def x_armed(plant: Any, x: np.ndarray, foot: str) -> bool:
    """Whether the touch-down of ``foot`` is armed in state x."""
    return bool(x[plant.i_armed + FEET.index(foot)] > 0.5)


class ContactError(SimulationError):
    """A contact the model cannot hold (docs/design.md §10.1): ``status`` is ``"pull"`` (a
    normal force that would pull before the human lifts the foot) or ``"slip"`` (a friction
    ratio above mu)."""

    def __init__(self, message: str, status: str) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Event:
    """One contact event of a run (events.json): time (s), kind (``"touch-down"``,
    ``"lift-off"``), foot, impact_loss (J, 0 at a lift-off), and for a touch-down the landing
    error (m, the sole's x less the human's sole x then) and delay (s, its time less the human's
    nearest touch-down of that foot); ``flag`` ``"pull"`` on a lift-off of
    a foot the human still had down (the contact opened as its normal force would pull)."""

    time: float
    kind: str
    foot: str
    impact_loss: float
    landing_error: float | None = None
    landing_delay: float | None = None
    flag: str | None = None

    def as_dict(self) -> dict[str, Any]:
        d = {
            "time": self.time,
            "kind": self.kind,
            "foot": self.foot,
            "impact_loss": self.impact_loss,
        }
        if self.landing_error is not None:
            d["landing_error"] = self.landing_error
        if self.landing_delay is not None:
            d["landing_delay"] = self.landing_delay
        if self.flag is not None:
            d["flag"] = self.flag
        return d


@dataclass
class HybridStepper:
    """One run's integration of a :class:`~exodyn.walking.plant.WalkingPlant` across its
    events: ``period(t, x, u)`` advances one control period of ``dt`` with ``substeps`` RK4
    steps; :attr:`events` holds what happened."""

    base: Any
    dt: float
    substeps: int
    events: list[Event] = field(default_factory=list)
    #: (status, message) of the first flagged event (a pull), None when none.
    flag: tuple[str, str] | None = None

    def __post_init__(self) -> None:
        self.plant = self.base  # the plant of the current period (payload schedule)

    def period(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state one control period after (t, x) with u held (zero-order hold)."""
        h = self.dt / self.substeps
        x = np.array(x, dtype=float)
        at = getattr(self.base, "plant_at", None)
        self.plant = self.base if at is None else at(t)
        for j in range(self.substeps):
            ta, tb = t + j * h, t + (j + 1) * h
            x = self._step(ta, tb, x, u)
        return x

    # ------------------------------------------------------------------ one step with events
    def _step(self, ta: float, tb: float, xa: np.ndarray, u: np.ndarray) -> np.ndarray:
        plant = self.plant
        for _ in range(8):  # at most a few events per step
            xb = plant.rk4_step(ta, xa, u, tb - ta)
            found = self._first_event(ta, tb, xa, xb, u)
            if found is None:
                return xb
            te, kind, foot = found
            xe = plant.rk4_step(ta, xa, u, te - ta) if te > ta else np.array(xa)
            xa = self._apply(te, xe, u, kind, foot)
            ta = te
            if tb - ta <= _TIME_TOLERANCE:
                return xa
        raise SimulationError(f"t = {ta:.6f} s: more than 8 contact events in one step")

    def _first_event(
        self, ta: float, tb: float, xa: np.ndarray, xb: np.ndarray, u: np.ndarray
    ) -> tuple[float, str, str] | None:
        """The earliest event in (ta, tb] from the step xa -> xb: (time, kind, foot)."""
        plant = self.plant
        mode = plant.mode(xa)
        found: list[tuple[float, str, str]] = []
        # touch-down of the swing foot: its sole height crosses 0 downward
        swing = _SWING.get(mode)
        armed = swing is not None and x_armed(plant, xa, swing)
        if swing is not None and not armed:
            # armed once the sole has risen above the clearance since its lift-off
            if self._sole_height(xb, f"{swing}_sole") > TOUCHDOWN_CLEARANCE:
                xb[plant.i_armed + FEET.index(swing)] = 1.0
        if armed:
            frame = f"{swing}_sole"
            ya = self._sole_height(xa, frame)
            yb = self._sole_height(xb, frame)
            if ya > 0.0 >= yb:
                te = self._root(ta, tb, xa, u, lambda t, x, f=frame: self._sole_height(x, f))
                found.append((te, "touch-down", swing))
        # the welded feet: the friction cone g = mu lambda_n - |lambda_t| (< 0 when the
        # normal force pulls or the foot would slip)
        mu = plant.friction_limit
        out = plant.evaluate(tb, xb, u)
        for foot, wf in out.weld_force.items():
            lam_t, lam_n = float(wf[0]), float(wf[1])
            if mu * lam_n - abs(lam_t) >= 0.0:
                continue
            te = self._root(ta, tb, xa, u, lambda t, x, f=foot: self._cone(t, x, u, f))
            if mode == DOUBLE and plant.lift_allowed(te, xa, foot):
                found.append((te, "lift-off", foot))
            elif mode == DOUBLE and lam_n < 0.0:
                # the exoskeleton lifts a foot the human still has down: the contact opens
                # (it cannot pull), the run goes on and ends with the status "pull"
                found.append((te, "pull", foot))
            elif lam_n < 0.0:
                raise ContactError(
                    f"t = {te:.6f} s: the {foot} foot's ground normal force would pull "
                    f"({lam_n:.4g} N at t = {tb:.6f} s) on the only support",
                    "pull",
                )
            else:
                raise ContactError(
                    f"t = {te:.6f} s: the {foot} foot slips: friction ratio "
                    f"|lambda_t|/lambda_n = {abs(lam_t) / lam_n:.4g} > mu = {mu:g} "
                    f"(lambda_t = {lam_t:.4g} N, lambda_n = {lam_n:.4g} N at t = {tb:.6f} s)",
                    "slip",
                )
        if not found:
            return None
        return min(found)

    def _root(self, ta: float, tb: float, xa: np.ndarray, u: np.ndarray, g: Any) -> float:
        """The time in (ta, tb] where g(ta + s, rk4(ta, xa, u, s)) changes sign (bisection;
        g > 0 on the left, g <= 0 on the right)."""
        lo, hi = 0.0, tb - ta
        plant = self.plant
        while hi - lo > _TIME_TOLERANCE:
            mid = 0.5 * (lo + hi)
            if g(ta + mid, plant.rk4_step(ta, xa, u, mid)) > 0.0:
                lo = mid
            else:
                hi = mid
        return ta + hi

    def _sole_height(self, x: np.ndarray, frame: str) -> float:
        q, _ = self.plant.pinocchio_state(x)
        return float(self.plant.model.frame_pose(q, frame)[1])

    def _cone(self, t: float, x: np.ndarray, u: np.ndarray, foot: str) -> float:
        """mu lambda_n - |lambda_t| of a welded foot (N): >= 0 inside the friction cone."""
        wf = self.plant.evaluate(t, x, u).weld_force[foot]
        return self.plant.friction_limit * float(wf[1]) - abs(float(wf[0]))

    def _apply(self, t: float, x: np.ndarray, u: np.ndarray, kind: str, foot: str) -> np.ndarray:
        """The state right after the event at t."""
        plant = self.plant
        model = plant.model
        x = np.array(x)
        if kind in ("lift-off", "pull"):
            x[plant.i_mode] = _SUPPORT_AFTER_LIFT[foot]
            x[plant.i_armed + FEET.index(foot)] = 0.0
            flag = None
            if kind == "pull":
                flag = "pull"
                if self.flag is None:
                    self.flag = (
                        "pull",
                        f"t = {t:.6f} s: the {foot} foot's ground normal force would pull "
                        f"before the human lifts it: the contact opened (events.json: the "
                        f"lift-offs flagged pull)",
                    )
            self.events.append(Event(t, "lift-off", foot, 0.0, flag=flag))
            return x
        # touch-down: weld at the sole's pose, plastic impact into double support
        q, v = plant.pinocchio_state(x)
        pose = model.frame_pose(q, f"{foot}_sole")
        a = plant.i_anchor + (0 if foot == "left" else 3)
        x[a : a + 3] = pose
        x[plant.i_mode] = DOUBLE
        x[plant.i_weld_time + FEET.index(foot)] = t
        held = plant.held_angles(t, DOUBLE)
        imp = impact(model, q, v, DOUBLE, plant.anchors(x), held)
        x[9:12] = model.back_rate(q, imp.v_plus)
        x[12:18] = imp.v_plus[3:9]
        human = plant.gait.sample(t).sole[foot][0]
        landings = [
            time
            for time, kind, f in plant.gait.events(t + plant.gait.period)
            if kind == "touch-down" and f == foot
        ]
        delay = min((t - time for time in landings), key=abs) if landings else None
        self.events.append(
            Event(t, "touch-down", foot, float(imp.energy_loss), float(pose[0] - human[0]), delay)
        )
        return x
