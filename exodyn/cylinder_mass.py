"""The ``cylinder_mass`` plant family: one valve-controlled cylinder pushing a mass on a spring
(docs/design.md §11).

One double-acting cylinder (:class:`exodyn.hydraulics.HydraulicParams`, the stance leg's
cylinder and valve; the effects of §7 are not modelled here) pushes a mass m along x against a
spring k and a viscous damper c, horizontal, no gravity. State x = [x_p, v, P1, P2]: piston
position from mid-stroke (m), velocity (m/s), cap- and rod-side pressures (Pa). With
x_l = x_p + stroke/2 (from the cap end), the chamber volumes and flows of
:meth:`exodyn.hydraulics.Cylinder.pressure_rates` (Eq. 1, 12-13; Q1, Q2 the flows *into*
chambers 1 and 2, :func:`exodyn.hydraulics.orifice_flows`):

    dx_p/dt = v
    m dv/dt = A1 P1 - A2 P2 - k x_p - c v
    dP1/dt  = beta_e / V1 (Q1 - A1 v)
    dP2/dt  = beta_e / V2 (Q2 + A2 v)

The initial state is at rest at mid-stroke, P2 = Ps / 2, P1 = P2 A2 / A1 (no net force).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .config import as_plain_dict, from_mapping, param, read_toml, validate_instance
from .errors import ParameterError, SimulationError
from .family import Panel, PlantFamily, SceneBody, Signal, register_family
from .hydraulics import Cylinder, HydraulicParams

__all__ = [
    "CYLINDER_MASS",
    "CylinderMassMeasurement",
    "CylinderMassMetrics",
    "CylinderMassParams",
    "CylinderMassPlant",
    "STATE_NAMES",
    "cylinder_mass_metrics",
    "load_cylinder_mass_params",
    "native_plant",
]

_PARAMS_FILE = Path(__file__).parent / "params" / "cylinder_mass.toml"

#: The plant's state entries.
STATE_NAMES: tuple[str, ...] = ("x_p", "v", "P1", "P2")


@dataclass(frozen=True)
class CylinderMassParams:
    """The mechanical parameters of the family (docs/design.md §11), SI units."""

    mass: float = param(20.0, lo=0.0, hi=1e4, lo_open=True, unit="kg")
    spring_stiffness: float = param(2.0e4, lo=0.0, hi=1e8, unit="N/m")
    damping: float = param(400.0, lo=0.0, hi=1e6, unit="N s/m")

    def __post_init__(self) -> None:
        validate_instance(self, "CylinderMassParams")


def load_cylinder_mass_params(path: str | Path | None = None) -> CylinderMassParams:
    """Load :class:`CylinderMassParams` from a TOML file with a table ``[cylinder_mass]``
    (None: the packaged exodyn/params/cylinder_mass.toml); errors name file, key and range."""
    p = _PARAMS_FILE if path is None else Path(path)
    data = read_toml(p)
    unknown = [k for k in data if k != "cylinder_mass"]
    if unknown or "cylinder_mass" not in data:
        raise ParameterError(
            f"{p}: a cylinder_mass parameter file has exactly the table [cylinder_mass]"
            + (f"; unknown table(s) {', '.join(unknown)}" if unknown else "")
        )
    return from_mapping(CylinderMassParams, data["cylinder_mass"], str(p), "cylinder_mass")


class CylinderMassMeasurement(NamedTuple):
    """What the controller of the family measures at one sample (exact sensors), SI units."""

    t: float
    x_p: float  # m
    v: float  # m/s
    p1: float  # Pa
    p2: float  # Pa


class CylinderMassPlant:
    """The plant of the family: state derivatives, measurement, logged samples and the state
    check, for the Python reference loop and (with the same parameters) the native one."""

    state_names = STATE_NAMES
    state_size = len(STATE_NAMES)
    #: No full-scale floor in the rk45 error norm (docs/design.md §6): as the ideal stance plant.
    error_scale_floor = None

    def __init__(self, params: CylinderMassParams, hydraulics: HydraulicParams) -> None:
        if not isinstance(params, CylinderMassParams):
            raise ParameterError(f"expected CylinderMassParams, got {type(params).__name__}")
        if not hydraulics.is_ideal:
            raise ParameterError(
                "the cylinder_mass family models the ideal cylinder and valve (preset 'ideal'); "
                "the hydraulics given switch on effects of docs/design.md §7"
            )
        self.params = params
        self.hydraulics = hydraulics
        self.cylinder = Cylinder(hydraulics.knee, hydraulics, "cylinder")
        self.A1, self.A2 = self.cylinder.A1, self.cylinder.A2
        self.half_stroke = hydraulics.stroke / 2.0

    # ------------------------------------------------------------------ dynamics (§11)
    def derivatives_unchecked(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d(state)/dt at (t, x, u) without input checks (docs/design.md §11)."""
        p = self.params
        x_p, v, p1, p2 = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        dp1, dp2 = self.cylinder.pressure_rates(x_p + self.half_stroke, v, p1, p2, float(u[0]))
        force = self.A1 * p1 - self.A2 * p2
        dv = (force - p.spring_stiffness * x_p - p.damping * v) / p.mass
        return np.array([v, dv, dp1, dp2])

    def derivatives(self, t: float, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """d(state)/dt at time t (s) for the valve command u (V, shape (1,))."""
        x = np.asarray(state, dtype=float)
        uu = np.asarray(u, dtype=float).reshape(-1)
        if x.shape != (self.state_size,) or uu.shape != (1,):
            raise ParameterError(
                f"state must have shape (4,) and u shape (1,), got {x.shape} and {uu.shape}"
            )
        return self.derivatives_unchecked(float(t), x, uu)

    def rk4_step(self, t: float, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of length h (s), u held."""
        f = self.derivatives_unchecked
        k1 = f(t, x, u)
        k2 = f(t + h / 2.0, x + h / 2.0 * k1, u)
        k3 = f(t + h / 2.0, x + h / 2.0 * k2, u)
        k4 = f(t + h, x + h * k3, u)
        return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def initial_state(self, t0: float = 0.0) -> np.ndarray:
        """At rest at mid-stroke: x_p = 0, v = 0, P2 = Ps / 2, P1 = P2 A2 / A1."""
        p2 = self.hydraulics.supply_pressure / 2.0
        return np.array([0.0, 0.0, p2 * self.A2 / self.A1, p2])

    # ------------------------------------------------------------------ loop interface
    def measure(self, t: float, x: np.ndarray) -> CylinderMassMeasurement:
        """The controller's (exact) measurement at (t, x)."""
        return CylinderMassMeasurement(float(t), float(x[0]), float(x[1]), float(x[2]), float(x[3]))

    def log_sample(self, t: float, x: np.ndarray, u: np.ndarray) -> dict[str, Any]:
        """The logged plant and command signals of one sample, in the schema's order."""
        return {
            "t": t,
            "x_p": float(x[0]),
            "v": float(x[1]),
            "P1": float(x[2]),
            "P2": float(x[3]),
            "F_L": self.A1 * float(x[2]) - self.A2 * float(x[3]),
            "u": u.copy(),
        }

    def check_state(self, t: float, state: np.ndarray, pressure_margin: float = 1.0e6) -> None:
        """Raise :class:`SimulationError` naming time and signal outside the physical range:
        NaN/inf, |x_p| >= stroke/2 (an end stop), a pressure outside [0, Ps + margin]."""
        bad = ~np.isfinite(state)
        if np.any(bad):
            which = [STATE_NAMES[i] for i in np.flatnonzero(bad)]
            raise SimulationError(f"t = {t:.6f} s: non-finite state {which}")
        if not abs(state[0]) < self.half_stroke:
            raise SimulationError(
                f"t = {t:.6f} s: piston at x_p = {state[0]:.6g} m is at its end stop "
                f"(|x_p| < {self.half_stroke:g} m)"
            )
        hi = self.hydraulics.supply_pressure + pressure_margin
        for k in (2, 3):
            if not (0.0 <= state[k] <= hi):
                raise SimulationError(
                    f"t = {t:.6f} s: pressure {STATE_NAMES[k]} = {state[k]:.6g} Pa outside "
                    f"[0, {hi:.6g}] Pa"
                )

    def parameters(self) -> dict[str, Any]:
        """The parameters a result records."""
        return {
            "cylinder_mass": as_plain_dict(self.params),
            "hydraulics": as_plain_dict(self.hydraulics),
        }

    def native_config(self, integrator: str, substeps: int, dt: float) -> dict[str, Any]:
        """The config dict of ``exodyn._native.CylinderMassPlant`` (docs/architecture.md)."""
        from .native_config import hydraulics_config

        p = self.params
        return {
            "mass": p.mass,
            "spring_stiffness": p.spring_stiffness,
            "damping": p.damping,
            "hydraulics": hydraulics_config(self.hydraulics),
            "integrator": integrator,
            "substeps": int(substeps),
            "dt": float(dt),
        }

    # ------------------------------------------------------------------ closed forms (§11)
    def hydraulic_stiffness(self, x_p: float = 0.0) -> float:
        """Stiffness of the oil columns with the valve closed at x_p, N/m (docs/design.md §11):
        k_h = beta_e (A1² / V1 + A2² / V2)."""
        v1, v2 = self.cylinder.volumes(x_p + self.half_stroke)
        be = self.hydraulics.bulk_modulus
        return be * (self.A1**2 / v1 + self.A2**2 / v2)

    def natural_frequency(self, x_p: float = 0.0) -> float:
        """Undamped natural frequency with the valve closed, rad/s: sqrt((k + k_h) / m)."""
        p = self.params
        return math.sqrt((p.spring_stiffness + self.hydraulic_stiffness(x_p)) / p.mass)


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CylinderMassMetrics:
    """Metrics of a cylinder_mass run (docs/design.md §11).

    Attributes:
        error_max: max_k |e(t_k)|, m, e = x_ref - x_p (None without ``e``).
        error_l2: sqrt((1/T) int e² dt), m (trapezoidal rule; None without ``e``).
        u_max: max_k |u(t_k)|, V.
        saturation_time: time with |u_cmd| > valve_limit (held to the next sample), s (None
            without ``u_cmd`` or a limit).
        saturated: whether the valve saturated at any sample (None as saturation_time).
        status: the run's status.
        duration: T = t_{N-1} - t_0, s.
        samples: N.
    """

    error_max: float | None
    error_l2: float | None
    u_max: float
    saturation_time: float | None
    saturated: bool | None
    status: str
    duration: float
    samples: int

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a plain dict (metrics.json)."""
        return asdict(self)

    def table(self) -> str:
        """A fixed-width text table."""

        def f(v: float | None, spec: str) -> str:
            return "-" if v is None else format(v, spec)

        return (
            f"{'[e]_M (m)':>12} {'L2[e] (m)':>12} {'u_M (V)':>9} {'sat (s)':>9} status\n"
            f"{f(self.error_max, '12.3e')} {f(self.error_l2, '12.3e')} {self.u_max:9.3f} "
            f"{f(self.saturation_time, '9.3f')} {self.status}"
        )


def _finite(name: str, arr: np.ndarray) -> np.ndarray:
    from .errors import NonFiniteError

    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} must be finite for the metrics (a diverged run?)")
    return arr


def cylinder_mass_metrics(
    signals: Mapping[str, np.ndarray],
    *,
    valve_limit: float | None = None,
    parameters: Mapping[str, Any] | None = None,
    status: str = "complete",
) -> CylinderMassMetrics:
    """The metrics of a cylinder_mass run from its signals (``t``, ``u``; ``e`` and
    ``u_cmd`` when logged)."""
    from .errors import ShapeError

    t = _finite("t", np.asarray(signals["t"], dtype=float))
    if t.ndim != 1 or t.size < 2:
        raise ShapeError(f"t must have shape (N,) with N >= 2, got {t.shape}")
    n = t.size
    u = _finite("u", np.asarray(signals["u"], dtype=float).reshape(n, -1))
    duration = float(t[-1] - t[0])
    e_max = e_l2 = None
    if "e" in signals:
        e = _finite("e", np.asarray(signals["e"], dtype=float).reshape(n))
        e_max = float(np.max(np.abs(e)))
        e_l2 = float(np.sqrt(np.trapezoid(e**2, t) / duration))
    sat_time = saturated = None
    if valve_limit is not None and "u_cmd" in signals:
        u_cmd = _finite("u_cmd", np.asarray(signals["u_cmd"], dtype=float).reshape(n, -1))
        above = np.any(np.abs(u_cmd) > valve_limit, axis=1)
        sat_time = float(np.diff(t) @ above[:-1])
        saturated = bool(np.any(above))
    return CylinderMassMetrics(
        error_max=e_max,
        error_l2=e_l2,
        u_max=float(np.max(np.abs(u))),
        saturation_time=sat_time,
        saturated=saturated,
        status=status,
        duration=duration,
        samples=int(n),
    )


def native_plant(setup: Any, integrator: str = "rk45") -> Any:
    """The compiled plant of a run of ``setup`` (a setup of this family):
    ``exodyn._native.CylinderMassPlant(config)`` with the config of
    :meth:`CylinderMassPlant.native_config` (docs/architecture.md).

    Raises:
        BackendUnavailableError: The extension is not built or has no compiled plant of
            this family.
    """
    from .errors import BackendUnavailableError
    from .native_config import load_native

    cls = getattr(load_native(), "CylinderMassPlant", None)
    if cls is None:
        raise BackendUnavailableError(
            "this build of the native extension has no CylinderMassPlant (the cylinder_mass "
            "family's compiled plant); rebuild it or use backend='python'"
        )
    sc = setup.scenario
    return cls(setup.plant.native_config(integrator, sc.substeps, sc.dt))


_C = "controller"
CYLINDER_MASS = register_family(
    PlantFamily(
        name="cylinder_mass",
        description="one valve-controlled cylinder pushing a mass on a spring (§11)",
        schema=(
            Signal("t", (), "s", "sample time t_k = k t_s"),
            Signal("x_p", (), "m", "piston position from mid-stroke"),
            Signal("v", (), "m/s", "piston velocity"),
            Signal("P1", (), "Pa", "cap-side pressure"),
            Signal("P2", (), "Pa", "rod-side pressure"),
            Signal("F_L", (), "N", "cylinder force A1 P1 - A2 P2"),
            Signal("u", (1,), "V", "applied valve voltage", "command"),
            Signal("u_cmd", (1,), "V", "command before saturation", _C),
            Signal("x_ref", (), "m", "reference position", _C),
            Signal("e", (), "m", "tracking error x_ref - x_p", _C),
        ),
        required=("t", "x_p", "u"),
        metrics=cylinder_mass_metrics,
        panels=(
            Panel("Piston position", "m", ("x_p",), ("$x_p$",)),
            Panel("Tracking error", "m", ("e",), ("$e = x_{ref} - x_p$",)),
            Panel("Velocity", "m/s", ("v",), ("v",)),
            Panel(
                "Chamber pressures",
                "MPa",
                ("P1", "P2"),
                ("P1", "P2"),
                values=lambda s: np.column_stack([s["P1"], s["P2"]]) * 1e-6,
            ),
            Panel("Cylinder force", "N", ("F_L",), ("$F_L$",)),
            Panel("Valve voltage", "V", ("u",), ("u",), dashed=("u_cmd",)),
        ),
        scene=(
            SceneBody("wall", "box", (0.02, 0.2, 0.2), (-0.26, 0.0, 0.0), 0x505050),
            SceneBody(
                "spring",
                "box",
                (0.2, 0.015, 0.015),
                (-0.15, 0.0, 0.0),
                0xC8A000,
                stretches_to="x_p",
            ),
            SceneBody("mass", "box", (0.1, 0.1, 0.1), (0.0, 0.0, 0.0), 0x1F77B4, moves_with="x_p"),
            SceneBody(
                "rod", "box", (0.16, 0.012, 0.012), (0.13, 0.0, 0.0), 0xC0C4C8, moves_with="x_p"
            ),
            SceneBody("barrel", "box", (0.2, 0.04, 0.04), (0.26, 0.0, 0.0), 0x4A5A6A, 0.45),
        ),
        command_size=1,
        state_names=STATE_NAMES,
        native_plant=native_plant,
    )
)
