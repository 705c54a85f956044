"""Valve-controlled double-acting cylinders (paper Eq. 1 and Eq. 12-13; docs/design.md §3).

One cylinder drives each actuated joint (knee, hip). Chamber 1 is the cap side (area A1),
chamber 2 the rod side (area A2). A positive cylinder force F_L = A1 P1 - A2 P2 extends the
cylinder. In the paper's (``ideal``) plant the valve has no dynamics (spool position x_v = u,
in V). docs/design.md §7 adds four effects, each switched on by its parameters (zero = off, and
then the arithmetic is exactly the ideal plant's): a second-order servo-valve spool, cylinder
friction (Coulomb, Stribeck, viscous, smoothed), internal leakage from cap to rod chamber, and
entrained air (a pressure-dependent bulk modulus). The spool's states live in the plant
(exodyn/plant.py); the other effects are evaluated here. The controllers' model (Eq. 12-13) keeps
the ideal plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import from_mapping, not_a_file, param, read_toml, validate_instance
from .errors import ParameterError

__all__ = [
    "CylinderMount",
    "HydraulicParams",
    "Cylinder",
    "signed_root",
    "orifice_flows",
    "load_hydraulic_params",
    "HYDRAULIC_PRESETS",
    "EFFECT_PARAMETERS",
    "AIR_REFERENCE_PRESSURE",
    "AIR_POLYTROPIC_INDEX",
    "SATURATION_FRACTION",
    "effective_bulk_modulus",
    "friction_force",
]

_PARAMS_DIR = Path(__file__).parent / "params"

#: Packaged parameter files by preset name (docs/design.md §7): ``ideal`` is the paper's plant.
HYDRAULIC_PRESETS: dict[str, str] = {
    "ideal": "hydraulics.toml",
    "realistic": "hydraulics_realistic.toml",
}

#: The parameters that switch the effects of docs/design.md §7 on (all zero: the ideal plant).
EFFECT_PARAMETERS: tuple[str, ...] = (
    "valve_bandwidth",
    "coulomb_friction",
    "static_friction",
    "viscous_friction",
    "internal_leakage",
    "air_fraction",
)

# every field of docs/design.md §7 (magnitudes and shapes), reset to its default by ideal()
_EFFECT_FIELDS = (
    *EFFECT_PARAMETERS,
    "valve_damping",
    "stribeck_velocity",
    "friction_smoothing_velocity",
)

#: p0, Pa: the pressure at which ``air_fraction`` is the free-air volume fraction (§7).
AIR_REFERENCE_PRESSURE = 1.0e5
#: n: polytropic index of the entrained air (adiabatic, diatomic gas) (§7).
AIR_POLYTROPIC_INDEX = 1.4
#: A run is ``saturated`` when a valve sits at its limit longer than this fraction of it (design
#: §7): the stance leg's run records (:mod:`sim.results.metrics`) and the walking metrics
#: (:mod:`exodyn.walking.metrics`) share it.
SATURATION_FRACTION: float = 0.05


@dataclass(frozen=True)
class CylinderMount:
    """Mount geometry of one cylinder about its joint.

    The cylinder spans a triangle with sides ``a`` and ``b`` about the joint, enclosing the angle
    ``q + phi0``: ``l(q) = sqrt(a² + b² - 2 a b cos(q + phi0))``.
    """

    a: float = param(lo=0.0, hi=2.0, lo_open=True, unit="m")
    b: float = param(lo=0.0, hi=2.0, lo_open=True, unit="m")
    phi0: float = param(lo=-2 * math.pi, hi=2 * math.pi, unit="rad")
    q_mid: float = param(lo=-2 * math.pi, hi=2 * math.pi, unit="rad")

    def __post_init__(self) -> None:
        validate_instance(self, "CylinderMount")


@dataclass(frozen=True)
class HydraulicParams:
    """Parameters of the hydraulic actuation (docs/design.md §3), SI units."""

    supply_pressure: float = param(10.0e6, lo=0.0, hi=1e9, lo_open=True, unit="Pa")
    tank_pressure: float = param(0.1e6, lo=0.0, hi=1e9, unit="Pa")
    bulk_modulus: float = param(7.0e8, lo=0.0, hi=1e11, lo_open=True, unit="Pa")
    bore_diameter: float = param(0.020, lo=0.0, hi=1.0, lo_open=True, unit="m")
    rod_diameter: float = param(0.010, lo=0.0, hi=1.0, lo_open=True, unit="m")
    stroke: float = param(0.10, lo=0.0, hi=2.0, lo_open=True, unit="m")
    dead_volume: float = param(2.0e-6, lo=0.0, hi=1.0, lo_open=True, unit="m^3")
    flow_gain: float = param(2.0e-9, lo=0.0, hi=1.0, lo_open=True, unit="m^3/(s V Pa^0.5)")
    laminar_pressure_drop: float = param(1.0e5, lo=0.0, hi=1e8, lo_open=True, unit="Pa")
    valve_limit: float = param(10.0, lo=0.0, hi=1e6, lo_open=True, unit="V")
    # --- docs/design.md §7: zero = off -------------------------------------------------------
    valve_bandwidth: float = param(0.0, lo=0.0, hi=1e6, unit="rad/s", doc="spool omega_v")
    valve_damping: float = param(0.7, lo=0.0, hi=10.0, unit="-", doc="spool zeta_v")
    coulomb_friction: float = param(0.0, lo=0.0, hi=1e6, unit="N", doc="F_c")
    static_friction: float = param(0.0, lo=0.0, hi=1e6, unit="N", doc="F_s >= F_c")
    stribeck_velocity: float = param(0.0, lo=0.0, hi=10.0, unit="m/s", doc="v_s")
    friction_smoothing_velocity: float = param(0.0, lo=0.0, hi=10.0, unit="m/s", doc="v_t")
    viscous_friction: float = param(0.0, lo=0.0, hi=1e8, unit="N s/m", doc="b_v")
    internal_leakage: float = param(0.0, lo=0.0, hi=1e-6, unit="m^3/(s Pa)", doc="C_li")
    air_fraction: float = param(0.0, lo=0.0, hi=0.5, unit="-", doc="epsilon at p0")
    knee: CylinderMount = field(
        default_factory=lambda: CylinderMount(a=0.06, b=0.28, phi0=-2.10, q_mid=0.78)
    )
    hip: CylinderMount = field(
        default_factory=lambda: CylinderMount(a=0.06, b=0.28, phi0=1.84, q_mid=-0.43)
    )

    def __post_init__(self) -> None:
        validate_instance(self, "HydraulicParams")
        if self.rod_diameter >= self.bore_diameter:
            raise ParameterError(
                f"rod_diameter = {self.rod_diameter} m must be smaller than "
                f"bore_diameter = {self.bore_diameter} m"
            )
        if self.tank_pressure >= self.supply_pressure:
            raise ParameterError(
                f"tank_pressure = {self.tank_pressure} Pa must be below "
                f"supply_pressure = {self.supply_pressure} Pa"
            )
        if self.static_friction < self.coulomb_friction:
            raise ParameterError(
                f"static_friction = {self.static_friction} N must be >= "
                f"coulomb_friction = {self.coulomb_friction} N"
            )
        if self.static_friction > 0.0 and self.friction_smoothing_velocity <= 0.0:
            raise ParameterError(
                f"friction_smoothing_velocity = {self.friction_smoothing_velocity} m/s must be "
                f"> 0 when static_friction = {self.static_friction} N > 0 (tanh(v/v_t))"
            )
        if self.static_friction > self.coulomb_friction and self.stribeck_velocity <= 0.0:
            raise ParameterError(
                f"stribeck_velocity = {self.stribeck_velocity} m/s must be > 0 when "
                f"static_friction = {self.static_friction} N > coulomb_friction = "
                f"{self.coulomb_friction} N (exp(-(v/v_s)^2))"
            )

    @property
    def has_spool(self) -> bool:
        """The spool is modelled (valve_bandwidth > 0): the plant state has 14 entries."""
        return self.valve_bandwidth > 0.0

    @property
    def has_friction(self) -> bool:
        """Cylinder friction is on (static_friction > 0 or viscous_friction > 0)."""
        return self.static_friction > 0.0 or self.viscous_friction > 0.0

    @property
    def is_ideal(self) -> bool:
        """Every effect of docs/design.md §7 is off: the paper's plant."""
        return all(getattr(self, name) == 0.0 for name in EFFECT_PARAMETERS)

    def ideal(self) -> HydraulicParams:
        """The same cylinders and valve with every field of docs/design.md §7 at its default,
        every effect off (the controllers' nominal model, Eq. 12-13)."""
        from dataclasses import fields, replace

        reset = {f.name: f.default for f in fields(self) if f.name in _EFFECT_FIELDS}
        return replace(self, **reset)

    @property
    def cap_area(self) -> float:
        """A1 = pi bore² / 4, m²."""
        return math.pi * self.bore_diameter**2 / 4.0

    @property
    def rod_side_area(self) -> float:
        """A2 = pi (bore² - rod²) / 4, m²."""
        return math.pi * (self.bore_diameter**2 - self.rod_diameter**2) / 4.0


def load_hydraulic_params(path: str | Path | None = None) -> HydraulicParams:
    """Load :class:`HydraulicParams` from a preset name or a TOML file.

    ``path``: None or ``"ideal"`` (the paper's plant, exodyn/params/hydraulics.toml),
    ``"realistic"`` (docs/design.md §7, exodyn/params/hydraulics_realistic.toml), or the path of
    a TOML file with the tables [hydraulics], [knee] and [hip]. A preset name wins over a file
    of the same name (write ``./realistic`` for the file).
    """
    if path is None:
        path = "ideal"
    if isinstance(path, str) and path in HYDRAULIC_PRESETS:
        p = _PARAMS_DIR / HYDRAULIC_PRESETS[path]
    else:
        p = Path(path)
        if not p.is_file():
            raise ParameterError(
                (not_a_file(p) or f"parameter file not found: {p}")
                + f" (nor a hydraulic preset: {', '.join(HYDRAULIC_PRESETS)})"
            )
    data = read_toml(p)
    allowed = {"hydraulics", "knee", "hip"}
    for key in data:
        if key not in allowed:
            raise ParameterError(
                f"{p}: unknown table [{key}]; allowed tables: {', '.join(sorted(allowed))}"
            )
    for key in allowed:
        if key not in data:
            raise ParameterError(f"{p}: missing table [{key}]")
    knee = from_mapping(CylinderMount, data["knee"], str(p), "knee")
    hip = from_mapping(CylinderMount, data["hip"], str(p), "hip")
    if not isinstance(data["hydraulics"], dict):
        raise ParameterError(f"{p}: [hydraulics] must be a table, got {data['hydraulics']!r}")
    main = dict(data["hydraulics"])
    for key in ("knee", "hip"):  # fields of HydraulicParams, but set only by their own tables
        if key in main:
            raise ParameterError(
                f"{p}: unknown key 'hydraulics.{key}'; the {key} mount is the table [{key}]"
            )
    params = from_mapping(HydraulicParams, main, str(p), "hydraulics")
    return HydraulicParams(**{**_fields(params), "knee": knee, "hip": hip})


def _fields(obj: HydraulicParams) -> dict:
    from dataclasses import fields

    return {f.name: getattr(obj, f.name) for f in fields(obj)}


def signed_root(dp: float | np.ndarray, laminar_dp: float) -> float | np.ndarray:
    """Signed square root with a linear (laminar) zone, Eq. (1) orifice law (docs/design.md §3).

    ``s(dp) = sign(dp) sqrt(|dp|)`` for ``|dp| >= dp0`` and ``s(dp) = dp / sqrt(dp0)`` inside,
    continuous at ``|dp| = dp0`` (units: Pa^0.5 for dp in Pa).
    """
    dp_arr = np.asarray(dp, dtype=float)
    out = np.where(
        np.abs(dp_arr) >= laminar_dp,
        np.sign(dp_arr) * np.sqrt(np.abs(dp_arr)),
        dp_arr / math.sqrt(laminar_dp),
    )
    return float(out) if out.ndim == 0 else out


def _sroot(dp: float, dp0: float) -> float:
    if dp >= dp0:
        return math.sqrt(dp)
    if dp <= -dp0:
        return -math.sqrt(-dp)
    return dp / math.sqrt(dp0)


def effective_bulk_modulus(p: float, params: HydraulicParams) -> float:
    """Bulk modulus of oil with entrained air at pressure P, Pa (docs/design.md §7).

    beta(P) = beta_e / (1 + eps (p0/P)^(1/n) (beta_e/(n P) - 1)), with eps = ``air_fraction``
    (free-air volume fraction at p0), p0 = 1e5 Pa, n = 1.4 (adiabatic air), and beta = 0 for
    P <= 0 (the air takes the volume: the pressure cannot fall below zero). Without air,
    beta = beta_e.
    """
    eps = params.air_fraction
    be = params.bulk_modulus
    if eps == 0.0:
        return be
    if p <= 0.0:
        return 0.0
    n = AIR_POLYTROPIC_INDEX
    return be / (1.0 + eps * (AIR_REFERENCE_PRESSURE / p) ** (1.0 / n) * (be / (n * p) - 1.0))


def friction_force(v: float, params: HydraulicParams) -> float:
    """Cylinder friction force at piston velocity v (m/s), N (docs/design.md §7).

    F_f(v) = [F_c + (F_s - F_c) exp(-(v/v_s)^2)] tanh(v/v_t) + b_v v (Armstrong-Helouvry's
    Stribeck curve, smoothed through zero velocity by tanh); it opposes the motion, so the joint
    torque is (F_L - F_f) dl/dq. Zero when friction is off.
    """
    fc, fs = params.coulomb_friction, params.static_friction
    f = 0.0
    if fs > 0.0:
        level = fc
        if fs > fc:
            r = v / params.stribeck_velocity
            level = fc + (fs - fc) * math.exp(-(r * r))
        f = level * math.tanh(v / params.friction_smoothing_velocity)
    return f + params.viscous_friction * v


def orifice_flows(u: float, p1: float, p2: float, params: HydraulicParams) -> tuple[float, float]:
    """Flows into chambers 1 and 2 through the valve, m³/s (Eq. 1, corrected in docs/design.md §3).

    u >= 0: Q1 = kq u s(Ps - P1), Q2 = -kq u s(P2 - Pr);
    u <  0: Q1 = kq u s(P1 - Pr), Q2 = -kq u s(Ps - P2).
    """
    kq, ps, pr, dp0 = (
        params.flow_gain,
        params.supply_pressure,
        params.tank_pressure,
        params.laminar_pressure_drop,
    )
    if u >= 0.0:
        return kq * u * _sroot(ps - p1, dp0), -kq * u * _sroot(p2 - pr, dp0)
    return kq * u * _sroot(p1 - pr, dp0), -kq * u * _sroot(ps - p2, dp0)


class Cylinder:
    """Geometry and chamber dynamics of one cylinder (Eq. 1 and docs/design.md §3).

    Symbols: l cylinder length (m), x_L = l - l_retracted piston position in [0, stroke] (m),
    V1 = V_dead + A1 x_L, V2 = V_dead + A2 (stroke - x_L) chamber volumes (m³).
    """

    def __init__(self, mount: CylinderMount, params: HydraulicParams, name: str = "") -> None:
        self.mount = mount
        self.params = params
        self.name = name
        self.A1 = params.cap_area
        self.A2 = params.rod_side_area
        self._ab = mount.a * mount.b
        self._a2b2 = mount.a**2 + mount.b**2
        self.l_retracted = self.length(mount.q_mid) - params.stroke / 2.0
        # no leakage and no air: the chamber ODEs in the ideal plant's exact operation order
        self._ideal_chambers = params.internal_leakage == 0.0 and params.air_fraction == 0.0
        if self.l_retracted <= 0.0:
            raise ParameterError(
                f"cylinder {name}: retracted length {self.l_retracted:g} m <= 0; "
                "the stroke is too long for the mount geometry"
            )

    @property
    def ab(self) -> float:
        """a b of the mount triangle, m² (the constant the length l(q) is computed with)."""
        return self._ab

    @property
    def a2b2(self) -> float:
        """a² + b² of the mount triangle, m² (the constant the length l(q) is computed with)."""
        return self._a2b2

    def length(self, q: float) -> float:
        """l(q) = sqrt(a² + b² - 2ab cos(q + phi0)), m."""
        return math.sqrt(self._a2b2 - 2.0 * self._ab * math.cos(q + self.mount.phi0))

    def moment_arm(self, q: float) -> float:
        """dl/dq = ab sin(q + phi0) / l, m/rad; tau = F_L dl/dq (Eq. 1)."""
        return self._ab * math.sin(q + self.mount.phi0) / self.length(q)

    def piston_position(self, q: float) -> float:
        """x_L = l(q) - l_retracted, m (in [0, stroke] inside the stroke)."""
        return self.length(q) - self.l_retracted

    def in_stroke(self, q: float) -> bool:
        x = self.piston_position(q)
        return 0.0 <= x <= self.params.stroke

    def volumes(self, x_l: float) -> tuple[float, float]:
        """V1 = V_dead + A1 x_L, V2 = V_dead + A2 (stroke - x_L), m³."""
        p = self.params
        return p.dead_volume + self.A1 * x_l, p.dead_volume + self.A2 * (p.stroke - x_l)

    def force(self, p1: float, p2: float) -> float:
        """F_L = A1 P1 - A2 P2, N."""
        return self.A1 * p1 - self.A2 * p2

    def pressure_rates(
        self, x_l: float, dx_l: float, p1: float, p2: float, u: float
    ) -> tuple[float, float]:
        """dP1/dt = beta_e/V1 (-A1 dx_L/dt + Q1), dP2/dt = beta_e/V2 (A2 dx_L/dt + Q2), Pa/s (Eq. 1).

        ``u`` is the spool position x_v (V; x_v = u without spool dynamics). With internal
        leakage or entrained air (docs/design.md §7): dP1/dt = beta(P1)/V1 (-A1 dx_L/dt + Q1 -
        Q_li), dP2/dt = beta(P2)/V2 (A2 dx_L/dt + Q2 + Q_li), Q_li = C_li (P1 - P2).
        """
        v1, v2 = self.volumes(x_l)
        q1, q2 = orifice_flows(u, p1, p2, self.params)
        if self._ideal_chambers:
            be = self.params.bulk_modulus
            return be / v1 * (-self.A1 * dx_l + q1), be / v2 * (self.A2 * dx_l + q2)
        p = self.params
        b1, b2 = effective_bulk_modulus(p1, p), effective_bulk_modulus(p2, p)
        q_li = p.internal_leakage * (p1 - p2)
        return b1 / v1 * (-self.A1 * dx_l + q1 - q_li), b2 / v2 * (self.A2 * dx_l + q2 + q_li)

    def leakage_flow(self, p1: float, p2: float) -> float:
        """Internal leakage from cap to rod chamber Q_li = C_li (P1 - P2), m³/s (§7)."""
        return self.params.internal_leakage * (p1 - p2)

    def friction_force(self, dx_l: float) -> float:
        """F_f at piston velocity dx_L/dt (m/s), N; see :func:`friction_force`."""
        return friction_force(dx_l, self.params)

    # --- controller-side quantities, Eq. (12)-(13) -------------------------------------------
    def load_flow_gain(self, x_l: float, p1: float, p2: float, sign: float) -> float:
        """Gain g with Q_L = g u for a command of the given sign, Eq. (13)/(26).

        g = kq (A1/V1 s(dp1) + A2/V2 s(dp2)), with dp1 = Ps - P1, dp2 = P2 - Pr for u >= 0 and
        dp1 = P1 - Pr, dp2 = Ps - P2 for u < 0. Unit m²/(s V), since Q_L is in m²/s.
        """
        p = self.params
        v1, v2 = self.volumes(x_l)
        dp0 = p.laminar_pressure_drop
        if sign >= 0.0:
            s1, s2 = _sroot(p.supply_pressure - p1, dp0), _sroot(p2 - p.tank_pressure, dp0)
        else:
            s1, s2 = _sroot(p1 - p.tank_pressure, dp0), _sroot(p.supply_pressure - p2, dp0)
        return p.flow_gain * (self.A1 / v1 * s1 + self.A2 / v2 * s2)

    def load_flow(self, x_l: float, p1: float, p2: float, u: float) -> float:
        """Q_L = (A1/V1) Q1 - (A2/V2) Q2, Eq. (13), m²/s (so that dF_L/dt = beta_e Q_L - ...)."""
        v1, v2 = self.volumes(x_l)
        q1, q2 = orifice_flows(u, p1, p2, self.params)
        return self.A1 / v1 * q1 - self.A2 / v2 * q2

    def velocity_coefficient(self, x_l: float) -> float:
        """q_v = A1²/V1 + A2²/V2, Eq. (13), m; dF_L/dt = beta_e (Q_L - q_v dl/dt) (Eq. 12)."""
        v1, v2 = self.volumes(x_l)
        return self.A1**2 / v1 + self.A2**2 / v2
