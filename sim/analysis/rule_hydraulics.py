"""The gain rule's L1 assumptions checked on given hydraulics (``exodyn tune --hydraulics``).

The rule of Eq. (34) does not read the hydraulic parameters: its inner loop is set by
omega_d3, xi_d3 and beta_e/beta_emin alone (docs/gain_tuning.md). Two of its assumptions do
depend on the hydraulics, and this module checks them for a tuned :class:`arc.tuning.GainSet`:

1. **The bulk modulus bound of Eq. (25).** L1 keeps beta_e_hat >= beta_emin = beta_e /
   (beta_e/beta_emin), assuming the true bulk modulus never falls below it. With entrained air
   (docs/design.md §7) the effective bulk modulus beta(P) falls with the pressure; its lowest
   value over the pressures the valve can impose, [P_t, P_s] (tank to supply), is compared
   with beta_emin. beta(P) increases with P, so the lowest is at P_t; it is taken over a grid
   all the same, with the end points included.
2. **The valve's speed.** The linear L1 loop (docs/realistic_plant.md, :class:`sim.analysis.l1_loop.L1Loop`):
   proportional gain K4 beta_e/beta_emin, the Delta_4an adaptation Gamma3 as an integral, the
   force integrator with zero-order hold at t_s, behind the spool's second-order lag
   (omega_v, zeta_v; none when ``valve_bandwidth`` is 0). Reported: the largest closed-loop
   pole radius (< 1 stable), the crossover and phase margin, the slowest spool this loop
   tolerates and, when the given spool is too slow, the largest omega_d3 that is stable with
   it (K4 scales with omega_d3 and Gamma3 with omega_d3², so a factor f on omega_d3 is the
   factor f on K4 with f² on Gamma3 of :meth:`sim.analysis.l1_loop.L1Loop.gain_factor_for_valve`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arc.tuning import GainSet
from exodyn.errors import ParameterError
from exodyn.hydraulics import HydraulicParams, effective_bulk_modulus
from sim.analysis.l1_loop import L1Loop

__all__ = ["HydraulicCheck", "check_rule_on_hydraulics", "format_hydraulic_check"]

#: Pressures per decade of [P_t, P_s] at which the effective bulk modulus is evaluated.
_GRID = 400


@dataclass(frozen=True)
class HydraulicCheck:
    """How the rule's L1 assumptions hold on a set of hydraulic parameters (module docstring).

    Attributes:
        bulk_modulus: beta_e, the nominal bulk modulus, Pa.
        beta_emin: beta_e / (beta_e/beta_emin), the lower bound L1 assumes, Pa.
        lowest_bulk_modulus: min of the effective bulk modulus beta(P) over [P_t, P_s], Pa.
        lowest_at: the pressure P where it is lowest, Pa.
        valve_bandwidth: omega_v, rad/s (0: an ideal valve, no spool lag).
        valve_damping: zeta_v.
        dt: t_s, the control period, s.
        pole_radius: largest |z| of the linear L1 closed loop's poles (< 1: stable).
        crossover: gain crossover of the loop, rad/s (None when unstable).
        phase_margin_deg: phase margin there, degrees (None when unstable).
        slowest_stable_valve: omega_v below which this loop is unstable, rad/s.
        stable_inner_bandwidth: the largest omega_d3 (rad/s, <= the rule's) stable with this
            spool; the rule's omega_d3 when it is; None when no omega_d3 > 0 is.
        warnings: what does not hold, with the numbers and a remedy.
    """

    bulk_modulus: float
    beta_emin: float
    lowest_bulk_modulus: float
    lowest_at: float
    valve_bandwidth: float
    valve_damping: float
    dt: float
    pole_radius: float
    crossover: float | None
    phase_margin_deg: float | None
    slowest_stable_valve: float
    stable_inner_bandwidth: float | None
    warnings: tuple[str, ...] = ()

    @property
    def stable(self) -> bool:
        """The linear L1 loop is stable with this spool."""
        return self.pole_radius < 1.0

    def as_dict(self) -> dict[str, object]:
        """Plain dict of the attributes (``warnings`` as a list), for JSON."""
        out: dict[str, object] = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["warnings"] = list(self.warnings)
        out["stable"] = self.stable
        return out


def lowest_bulk_modulus(params: HydraulicParams) -> tuple[float, float]:
    """(min beta(P), argmin P) over [P_t, P_s], Pa (beta(P) of docs/design.md §7), on a
    geometric grid that includes both ends."""
    lo, hi = params.tank_pressure, params.supply_pressure
    decades = max(math.log10(hi / lo), 1.0)
    grid = np.geomspace(lo, hi, int(_GRID * decades) + 1)
    values = np.array([effective_bulk_modulus(float(p), params) for p in grid])
    i = int(np.argmin(values))
    return float(values[i]), float(grid[i])


def check_rule_on_hydraulics(
    gains: GainSet, params: HydraulicParams, dt: float = 1e-3
) -> HydraulicCheck:
    """Check the L1 assumptions of ``gains`` (the rule of Eq. (34)) on ``params`` at the
    control period ``dt`` (s); see the module docstring."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ParameterError(f"dt = {dt!r} s must be > 0 and finite")
    warnings: list[str] = []
    be = params.bulk_modulus
    beta_emin = be / gains.beta_ratio
    low, at = lowest_bulk_modulus(params)
    if low < beta_emin:
        warnings.append(
            f"with air_fraction = {params.air_fraction:g} the effective bulk modulus falls to "
            f"{low:.4g} Pa at P = {at:.4g} Pa, below beta_emin = beta_e/(beta_e/beta_emin) = "
            f"{be:.4g}/{gains.beta_ratio:g} = {beta_emin:.4g} Pa, the bound L1 assumes "
            f"(Eq. 25); beta_e/beta_emin >= {be / low:.4g} covers it (--beta-ratio)"
        )
    wv = params.valve_bandwidth
    loop = L1Loop(
        gains.K4, gains.beta_ratio, gains.Gamma3, dt, wv if wv > 0.0 else None,
        params.valve_damping,
    )  # fmt: skip
    radius = loop.pole_radius()
    slowest = loop.slowest_stable_valve()
    crossover = margin = None
    w3 = gains.bandwidth[2]
    if radius < 1.0:
        margins = loop.margins()
        crossover, margin = margins.crossover, margins.phase_margin_deg
        inner: float | None = w3
    else:
        factor = loop.gain_factor_for_valve(wv)
        inner = None if factor is None else factor * w3
        remedy = (
            f"omega_d3 <= {inner:.4g} rad/s keeps it stable (--bandwidth W1 W2 {inner:.4g})"
            if inner is not None
            else "no omega_d3 > 0 keeps it stable"
        )
        warnings.append(
            f"with the spool omega_v = {wv:g} rad/s, zeta_v = {params.valve_damping:g} the "
            f"linear L1 loop of these gains is unstable at t_s = {dt:g} s (pole radius "
            f"{radius:.4f}; it needs omega_v >= {slowest:.4g} rad/s); {remedy}"
        )
    return HydraulicCheck(
        bulk_modulus=be,
        beta_emin=beta_emin,
        lowest_bulk_modulus=low,
        lowest_at=at,
        valve_bandwidth=wv,
        valve_damping=params.valve_damping,
        dt=dt,
        pole_radius=radius,
        crossover=crossover,
        phase_margin_deg=margin,
        slowest_stable_valve=slowest,
        stable_inner_bandwidth=inner,
        warnings=tuple(warnings),
    )


def format_hydraulic_check(check: HydraulicCheck, source: str = "") -> str:
    """Plain-text lines of a :class:`HydraulicCheck` (what ``exodyn tune --hydraulics``
    prints after the gains table)."""
    valve = (
        f"omega_v = {check.valve_bandwidth:g} rad/s, zeta_v = {check.valve_damping:g}"
        if check.valve_bandwidth > 0.0
        else "ideal (no spool lag)"
    )
    if check.stable:
        loop = (
            f"stable, pole radius {check.pole_radius:.4f}, crossover {check.crossover:.4g} "
            f"rad/s, phase margin {check.phase_margin_deg:.1f} deg"
        )
    else:
        loop = f"UNSTABLE, pole radius {check.pole_radius:.4f}"
    title = f"hydraulics{f' ({source})' if source else ''}: the rule's L1 assumptions"
    lines = [
        "",
        title,
        f"  bulk modulus: beta_e = {check.bulk_modulus:.4g} Pa, beta_emin = "
        f"{check.beta_emin:.4g} Pa; lowest effective {check.lowest_bulk_modulus:.4g} Pa at "
        f"P = {check.lowest_at:.4g} Pa"
        + (" (OK)" if check.lowest_bulk_modulus >= check.beta_emin else " (BELOW beta_emin)"),
        f"  valve: {valve}",
        f"  linear L1 loop at t_s = {check.dt:g} s: {loop}",
        f"  slowest spool this loop tolerates: omega_v = {check.slowest_stable_valve:.4g} rad/s "
        f"({check.slowest_stable_valve / (2 * math.pi):.4g} Hz)",
    ]
    return "\n".join(lines)
