"""Valve-controlled double-acting cylinders (paper Eq. 1 and Eq. 12-13; DESIGN section 3).

One cylinder drives each actuated joint (knee, hip). Chamber 1 is the cap side (area A1),
chamber 2 the rod side (area A2). A positive cylinder force F_L = A1 P1 - A2 P2 extends the
cylinder. The valve has no dynamics (spool position x_v = u, in V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .config import from_mapping, param, read_toml, validate_instance
from .errors import ParameterError

__all__ = [
    "CylinderMount",
    "HydraulicParams",
    "Cylinder",
    "signed_root",
    "orifice_flows",
    "load_hydraulic_params",
]

_PARAMS_DIR = Path(__file__).parent / "params"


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
    """Parameters of the hydraulic actuation (DESIGN section 3), SI units."""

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

    @property
    def cap_area(self) -> float:
        """A1 = pi bore² / 4, m²."""
        return math.pi * self.bore_diameter**2 / 4.0

    @property
    def rod_side_area(self) -> float:
        """A2 = pi (bore² - rod²) / 4, m²."""
        return math.pi * (self.bore_diameter**2 - self.rod_diameter**2) / 4.0


def load_hydraulic_params(path: str | Path | None = None) -> HydraulicParams:
    """Load :class:`HydraulicParams` from a TOML file (default: the packaged one)."""
    p = Path(path) if path is not None else _PARAMS_DIR / "hydraulics.toml"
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
    """Signed square root with a linear (laminar) zone, Eq. (1) orifice law (DESIGN section 3).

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


def orifice_flows(u: float, p1: float, p2: float, params: HydraulicParams) -> tuple[float, float]:
    """Flows into chambers 1 and 2 through the valve, m³/s (Eq. 1, corrected in DESIGN section 3).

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
    """Geometry and chamber dynamics of one cylinder (Eq. 1 and DESIGN section 3).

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
        """dP1/dt = beta_e/V1 (-A1 dx_L/dt + Q1), dP2/dt = beta_e/V2 (A2 dx_L/dt + Q2), Pa/s (Eq. 1)."""
        v1, v2 = self.volumes(x_l)
        q1, q2 = orifice_flows(u, p1, p2, self.params)
        be = self.params.bulk_modulus
        return be / v1 * (-self.A1 * dx_l + q1), be / v2 * (self.A2 * dx_l + q2)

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
