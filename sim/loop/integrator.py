"""Plant integrators of the step loop over one control period (zero-order hold on u).

``rk4``
    Fixed-step classical RK4, ``substeps`` equal steps per period (:meth:`Plant.rk4_step`).
``rk45``
    Dormand-Prince 5(4) (Dormand & Prince 1980, the pair of MATLAB's ode45; FSAL: 6 plant
    evaluations per step plus one at the start of each period) with error control inside each
    period, docs/design.md §6. The command is constant over a period, so the plant is smooth
    there and a step may span the whole period; where the dynamics are fast (a wide-open valve
    near the end of stroke) the steps shrink automatically.
``radau``
    scipy's solve_ivp (Radau, tight tolerances) over each period: slow, Python only, the bound
    on the discretisation error.

Step-size control of ``rk45`` (the same decisions on both backends, native/integrator.hpp):
the step is h = dt / 2^L at a level L in [0, max_level], so every step ends on the binary grid
of the period and the period's end is hit exactly. With the 5th-order solution x5, the
embedded 4th-order one x4 and, per state entry i,

    err = max_i |x5_i - x4_i| / (atol + rtol max(|x_i|, |x5_i|, f_i))

(f_i: the plant's full scale of entry i, :attr:`exodyn.plant.Plant.error_scale_floor`: the
spool's entries are measured against the valve's full scale, u_max and omega_v u_max, not
against their own magnitude, which passes through zero with every change of the command; the
ideal plant has no floor and the term is left out, docs/design.md §6)

a step with err <= 1 is accepted (x <- x5, the last stage reused as the next first stage);
err > 1 rejects it and halves the step (L + 1), unless L = max_level, where it is accepted as
it is (never coarser than the rk4 reference's dt / 20) and counted as ``forced``. After an
accepted step with err <= 2^-6 (the error of a step twice as long, ~32 err, stays below 1/2) the
next step doubles (L - 1) when the time reached lies on the coarser grid. L carries over from one
period to the next. The max norm needs no summation, so the decisions do not depend on an
order of additions; every stage is formed with the same operations in the same order in both
backends.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from exodyn.errors import ParameterError

__all__ = [
    "INTEGRATORS",
    "DEFAULT_INTEGRATOR",
    "AdaptiveTolerances",
    "DEFAULT_TOLERANCES",
    "IntegratorStats",
    "Rk45",
]

#: Every plant integrator of the step loop (``simulate(integrator=...)``, ``--integrator``).
INTEGRATORS: tuple[str, ...] = ("rk45", "rk4", "radau")
#: The integrator used when none is named.
DEFAULT_INTEGRATOR = "rk45"

# Dormand-Prince 5(4) tableau: nodes C, stages A, 5th-order weights B (= the 7th stage row:
# FSAL), error weights E = B - B_hat (B_hat: the embedded 4th-order weights).
C2, C3, C4, C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = (
    9017.0 / 3168.0,
    -355.0 / 33.0,
    46732.0 / 5247.0,
    49.0 / 176.0,
    -5103.0 / 18656.0,
)
B1, B3, B4, B5, B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4, E5, E6, E7 = (
    71.0 / 57600.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
)
#: err at or below this lets the next step double (2^5 err <= 1/2).
COARSEN_BELOW = 1.0 / 64.0


@dataclass(frozen=True)
class AdaptiveTolerances:
    """Error control of ``rk45``: ``rtol`` (-), ``atol`` (state units: one value for every entry,
    so any state length works), ``max_level`` (smallest step dt / 2^max_level)."""

    rtol: float = 1.0e-10
    atol: float = 1.0e-12
    max_level: int = 10

    def __post_init__(self) -> None:
        if not (0.0 < self.rtol < 1.0):
            raise ParameterError(f"rk45 rtol = {self.rtol!r} must be in (0, 1)")
        if not (self.atol > 0.0):
            raise ParameterError(f"rk45 atol = {self.atol!r} must be > 0")
        if not (isinstance(self.max_level, int) and 0 <= self.max_level <= 30):
            raise ParameterError(
                f"rk45 max_level = {self.max_level!r} must be an integer in [0, 30]"
            )

    def as_dict(self) -> dict:
        return {"rtol": self.rtol, "atol": self.atol, "max_level": self.max_level}


DEFAULT_TOLERANCES = AdaptiveTolerances()


@dataclass
class IntegratorStats:
    """Counters of one run: plant evaluations by the integrator, accepted, rejected and forced
    (accepted at max_level with err > 1) steps."""

    evaluations: int = 0
    accepted: int = 0
    rejected: int = 0
    forced: int = 0
    level_histogram: list[int] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "evaluations": self.evaluations,
            "accepted": self.accepted,
            "rejected": self.rejected,
            "forced": self.forced,
        }


class Rk45:
    """Dormand-Prince 5(4) over control periods, with the step control of the module doc.

    ``f(t, x)`` is the plant derivative with the period's command held; ``scale_floor``: the
    full scale f_i of each state entry in the error norm (None: none)."""

    def __init__(
        self,
        tolerances: AdaptiveTolerances = DEFAULT_TOLERANCES,
        scale_floor: np.ndarray | None = None,
    ) -> None:
        self.tol = tolerances
        self.level = 0
        self.stats = IntegratorStats()
        self.scale_floor = None if scale_floor is None else np.asarray(scale_floor, dtype=float)
        if self.scale_floor is not None and not (
            self.scale_floor.ndim == 1 and np.all(self.scale_floor >= 0.0)
        ):
            raise ParameterError(
                f"rk45 scale_floor must be a vector of entries >= 0, got {scale_floor!r}"
            )

    def period(
        self, f: Callable[[float, np.ndarray], np.ndarray], t0: float, x: np.ndarray, dt: float
    ) -> np.ndarray:
        """The state at t0 + dt from x at t0."""
        tol = self.tol
        n_grid = 1 << tol.max_level
        h_min = dt / n_grid
        rtol, atol = tol.rtol, tol.atol
        floor = self.scale_floor
        st = self.stats
        pos = 0
        t = t0
        k1 = f(t, x)
        st.evaluations += 1
        while pos < n_grid:
            level = self.level
            span = 1 << (tol.max_level - level)
            h = dt / (1 << level)
            t_next = t0 + (pos + span) * h_min
            k2 = f(t + C2 * h, x + h * (A21 * k1))
            k3 = f(t + C3 * h, x + h * (A31 * k1 + A32 * k2))
            k4 = f(t + C4 * h, x + h * (A41 * k1 + A42 * k2 + A43 * k3))
            k5 = f(t + C5 * h, x + h * (A51 * k1 + A52 * k2 + A53 * k3 + A54 * k4))
            k6 = f(t + h, x + h * (A61 * k1 + A62 * k2 + A63 * k3 + A64 * k4 + A65 * k5))
            x5 = x + h * (B1 * k1 + B3 * k3 + B4 * k4 + B5 * k5 + B6 * k6)
            k7 = f(t_next, x5)
            st.evaluations += 6
            e = h * (E1 * k1 + E3 * k3 + E4 * k4 + E5 * k5 + E6 * k6 + E7 * k7)
            if floor is None:
                scale = atol + rtol * np.maximum(np.abs(x), np.abs(x5))
            else:
                scale = atol + rtol * np.maximum(np.maximum(np.abs(x), np.abs(x5)), floor)
            err = float(np.max(np.abs(e) / scale))
            if not (err <= 1.0):
                if level < tol.max_level and err == err:
                    self.level = level + 1
                    st.rejected += 1
                    continue
                st.forced += 1
            st.accepted += 1
            x = x5
            k1 = k7
            pos += span
            t = t_next
            if err <= COARSEN_BELOW and level > 0 and pos % (2 * span) == 0:
                self.level = level - 1
        return x
