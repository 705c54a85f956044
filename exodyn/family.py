"""Plant families: one definition of every signal a run of a plant logs (docs/design.md §11).

A :class:`PlantFamily` names a plant, declares its signal schema (a tuple of :class:`Signal`:
name, shape per sample, unit, description, who logs it and the condition under which it is
logged), the signals its metrics need, its metrics, the panels of its plot and the primitive
scene the 3-D view draws of it (primitive bodies, or its URDF with markers, force arrows and the
ground: :class:`UrdfScene`). The step loops, results, metrics, plots and the view read the
family of a run (``scenario["family"]``, default ``"stance"``) from :func:`get_family` instead
of naming signals. Two families ship: ``stance`` (the exoskeleton's stance leg, the paper's
plant) and ``cylinder_mass`` (one cylinder pushing a mass on a spring,
:mod:`exodyn.cylinder_mass`). :func:`register_family` adds one (docs/architecture.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import ParameterError

__all__ = [
    "ALWAYS",
    "STANCE",
    "SOURCES",
    "Arrow",
    "LinkStyle",
    "Marker",
    "Panel",
    "PlantFamily",
    "SceneBody",
    "Signal",
    "UrdfScene",
    "family_names",
    "get_family",
    "register_family",
    "result_family",
]

#: Who logs a signal: the plant's outputs, the applied command, or the controller's own.
SOURCES: tuple[str, ...] = ("plant", "command", "controller")
#: The condition of a signal logged in every run.
ALWAYS = ""


@dataclass(frozen=True)
class Signal:
    """One logged signal of a family's schema.

    Attributes:
        name: Its name in results (an identifier; a key of ``signals.npz``).
        shape: Shape of one sample (``()`` a scalar, logged as (N,); ``(2,)`` logged as
            (N, 2)); None for a size fixed per run but not by the family (e.g. ``theta_q``,
            the number of middle-level parameters).
        unit: SI unit (one per column, comma-separated, when they differ).
        description: What it is.
        source: ``"plant"`` (an output of the plant), ``"command"`` (the applied command u) or
            ``"controller"`` (what the family's own controllers log; a user's controller
            logs its own signals beside these).
        condition: ``""`` (:data:`ALWAYS`) or the condition under which the loop logs it
            (:attr:`PlantFamily.conditions` of the plant says which hold), e.g. ``"friction"``.
        columns: CSV column suffixes of a vector signal (``("knee", "hip")`` gives
            ``P1_knee``, ``P1_hip``); empty: 1-based indices.
    """

    name: str
    shape: tuple[int, ...] | None
    unit: str
    description: str
    source: str = "plant"
    condition: str = ALWAYS
    columns: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ParameterError(
                f"signal {self.name!r}: source must be one of {SOURCES}, got {self.source!r}"
            )
        if self.columns and self.shape is not None and self.shape != (len(self.columns),):
            raise ParameterError(
                f"signal {self.name!r}: {len(self.columns)} column names for shape {self.shape}"
            )


@dataclass(frozen=True)
class Panel:
    """One panel of a family's plot: the signals drawn on it against t (s).

    ``values(signals) -> (N, k)`` gives the plotted columns (default: the first signal's
    columns, times ``scale``); the panel is drawn only when every signal in ``signals`` is
    in the result, so a plot never has an empty panel. ``labels``: one per column (default:
    the signal's column names). ``dashed``: further signals drawn dashed on the same axes
    when present (e.g. the command before saturation)."""

    title: str
    unit: str
    signals: tuple[str, ...]
    labels: tuple[str, ...] = ()
    scale: float = 1.0
    values: Callable[[Mapping[str, np.ndarray]], np.ndarray] | None = None
    dashed: tuple[str, ...] = ()


@dataclass(frozen=True)
class SceneBody:
    """One primitive body of the view's scene of a family without a URDF (m, in the x-y
    plane of the view, x to the right).

    ``shape``: ``"box"`` (``size`` = its three edge lengths) or ``"sphere"`` (``size[0]`` its
    radius). ``origin``: where the body's centre is when ``moves_with`` is 0 (m).
    ``moves_with``: a scalar signal (m) by which the body moves along x (None: fixed).
    ``stretches_to``: a scalar signal (m): the body spans along x from ``origin[0] -
    size[0] / 2`` to the moving end ``origin[0] + size[0] / 2 + value`` (a spring, a rod).
    ``color``: 0xRRGGBB; ``opacity`` in (0, 1]."""

    name: str
    shape: str
    size: tuple[float, float, float]
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: int = 0x808080
    opacity: float = 1.0
    moves_with: str | None = None
    stretches_to: str | None = None


#: Root joints of a :class:`UrdfScene`: Pinocchio's JointModelPlanar (x, y, angle in the x-y
#: plane; q holds x, y, cos, sin) or the URDF's root link fixed to the world.
URDF_ROOTS: tuple[str, ...] = ("planar", "fixed")

SignalMap = Mapping[str, np.ndarray]


def _columns(value: Any, n: int, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.ndim != 2 or v.shape != (n, 2):
        raise ParameterError(f"{what}: expected shape ({n}, 2), got {v.shape}")
    return v


@dataclass(frozen=True)
class Marker:
    """A point of the view's x-y plane drawn as a sphere: the logged signal ``signal`` (N, 2)
    (m, world x and y). ``radius`` m, ``color`` 0xRRGGBB; ``label`` what the legend calls it
    (markers with the same label and colour share a line)."""

    name: str
    signal: str
    label: str = ""
    color: int = 0x2CA02C
    radius: float = 0.02

    def positions(self, signals: SignalMap) -> np.ndarray:
        """(N, 2) world positions (m) of every sample."""
        n = len(np.asarray(signals["t"]))
        return _columns(signals[self.signal], n, f"marker {self.name!r} ({self.signal})")


@dataclass(frozen=True)
class Arrow:
    """A force drawn as an arrow from the URDF frame ``frame`` (its origin, at every sample)
    to ``anchor + scale * F`` (m), with ``F`` (N, 2) the world force (N): the logged signal
    ``force`` (a name), or ``force(signals) -> (N, 2)`` of the signals ``needs``. Drawn only
    where ``F`` is non-zero, and not at all when the result lacks a needed signal or ``F`` is
    zero throughout. ``scale`` m/N; ``color`` 0xRRGGBB; ``label`` its legend entry (arrows
    with the same label and colour share a line)."""

    name: str
    frame: str
    force: str | Callable[[SignalMap], np.ndarray]
    scale: float
    needs: tuple[str, ...] = ()
    label: str = ""
    color: int = 0xD62728

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and self.scale > 0.0):
            raise ParameterError(f"arrow {self.name!r}: scale must be > 0 m/N, got {self.scale}")
        if not isinstance(self.force, str) and not self.needs:
            raise ParameterError(
                f"arrow {self.name!r}: a force given as a function must name the signals it needs"
            )

    @property
    def signals(self) -> tuple[str, ...]:
        """The signals the arrow reads."""
        return (self.force,) if isinstance(self.force, str) else self.needs

    def vectors(self, signals: SignalMap) -> np.ndarray:
        """(N, 2) world force (N) of every sample."""
        n = len(np.asarray(signals["t"]))
        value = signals[self.force] if isinstance(self.force, str) else self.force(signals)
        return _columns(value, n, f"arrow {self.name!r}")


@dataclass(frozen=True)
class LinkStyle:
    """How the visuals of the links whose name starts with ``prefix`` are drawn: moved by
    ``depth`` (m) along their joint frame's +z (for a planar model the world's, towards the
    camera: e.g. one leg in front of the other) and their URDF colour's red, green and blue
    multiplied by ``shade`` in [0, 1] (e.g. the leg behind darker). Drawing only: the
    kinematics is unchanged."""

    prefix: str
    depth: float = 0.0
    shade: float = 1.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.shade <= 1.0):
            raise ParameterError(
                f"link style {self.prefix!r}: shade must be in [0, 1], got {self.shade}"
            )


@dataclass(frozen=True)
class UrdfScene:
    """The view's scene of a family drawn from a URDF (``sim/view/urdf_scene.py``).

    Attributes:
        urdf: ``urdf(parameters) -> str``: the model file of a run from its recorded
            parameters (``result.parameters``: ``{"family", "plant": plant.parameters(),
            ...}``).
        configuration: ``configuration(signals) -> (N, nq)``: the Pinocchio configuration of
            every sample.
        needs: The signals ``configuration`` reads (the view cuts a run at the first sample
            where one of them is not finite).
        root: ``"planar"`` (Pinocchio's JointModelPlanar root: q starts x, y, cos, sin) or
            ``"fixed"``.
        markers: Points drawn as spheres (:class:`Marker`).
        arrows: Forces drawn as arrows at URDF frames (:class:`Arrow`).
        ground: Draw the ground line y = 0 (m) under the whole run.
        follow: With a planar root, the view follows the root's x (the model stays in the
            middle, the ground slides by); else it shows the whole run.
        link_styles: Per-link drawing offsets and colours (:class:`LinkStyle`).
        description: One line for the legend (what is drawn).
    """

    urdf: Callable[[Mapping[str, Any]], str]
    configuration: Callable[[SignalMap], np.ndarray]
    needs: tuple[str, ...]
    root: str = "fixed"
    markers: tuple[Marker, ...] = ()
    arrows: tuple[Arrow, ...] = ()
    ground: bool = False
    follow: bool = True
    link_styles: tuple[LinkStyle, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if self.root not in URDF_ROOTS:
            raise ParameterError(f"urdf scene root must be one of {URDF_ROOTS}, got {self.root!r}")
        names = [m.name for m in self.markers] + [a.name for a in self.arrows]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ParameterError(f"urdf scene: marker/arrow names {dup} used twice")


MetricsFunction = Callable[..., Any]


@dataclass(frozen=True)
class PlantFamily:
    """A plant family: its name, its signal schema and what reads it (docs/design.md §11).

    Attributes:
        name: The family's name (``family = "..."`` in a scenario file).
        description: One line.
        schema: Every signal a run logs (:class:`Signal`), in the order results hold them.
        required: The signals a result of this family must hold (its metrics need them).
        conditions: ``conditions(plant) -> frozenset`` of the conditions that hold for a
            plant (which optional signals the loop logs); default none.
        metrics: ``metrics(signals, valve_limit=..., parameters=..., status=...)`` -> an
            object with ``as_dict()`` and ``table()``; None: the paper's indexes of
            :func:`sim.results.metrics.compute_metrics` (the stance leg's).
        panels: The panels of ``result.plot()`` (each drawn when its signals are logged);
            the controller's own signals outside the schema get a panel each.
        scene: The bodies of the view's primitive scene; None: the leg drawn from the run's
            URDF (the stance leg's scene, :mod:`sim.view.scene`) unless ``urdf_scene`` is set.
        urdf_scene: The view's scene of a family drawn from its own URDF
            (:class:`UrdfScene`: the model at every sample, markers, force arrows, the
            ground); it takes precedence over ``scene``.
        command_size: Entries of the command u (V).
        state_names: Names of the plant's state entries (the native loop's state vector).
        native_plant: ``native_plant(setup, integrator="rk45")`` -> the compiled plant of a
            run (``derivatives(t, x, u)``, ``period(t, x, u, dt)``, docs/architecture.md);
            None: no compiled plant of this family (the stance leg's native loop is
            :mod:`sim.backends.native`'s own).
    """

    name: str
    description: str
    schema: tuple[Signal, ...]
    required: tuple[str, ...]
    conditions: Callable[[Any], frozenset[str]] = field(default=lambda plant: frozenset())
    metrics: MetricsFunction | None = None
    panels: tuple[Panel, ...] = ()
    scene: tuple[SceneBody, ...] | None = None
    command_size: int = 2
    state_names: tuple[str, ...] = ()
    native_plant: Callable[..., Any] | None = None
    urdf_scene: UrdfScene | None = None

    def __post_init__(self) -> None:
        names = [s.name for s in self.schema]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ParameterError(f"family {self.name!r}: signals {dup} declared twice")
        unknown = [n for n in self.required if n not in names]
        if unknown:
            raise ParameterError(f"family {self.name!r}: required signals {unknown} not declared")

    @property
    def names(self) -> tuple[str, ...]:
        """Every signal name of the schema, in its order."""
        return tuple(s.name for s in self.schema)

    def signal(self, name: str) -> Signal | None:
        """The schema's entry ``name`` (None if it declares none)."""
        for s in self.schema:
            if s.name == name:
                return s
        return None

    def names_of(self, *sources: str) -> tuple[str, ...]:
        """The schema's names logged by ``sources`` (``"plant"``, ``"command"``, ...)."""
        return tuple(s.name for s in self.schema if s.source in sources)

    def logged(self, plant: Any, *sources: str) -> tuple[str, ...]:
        """The names a run of ``plant`` logs of ``sources`` (default plant and command):
        those always logged, then those whose condition holds for ``plant``."""
        sources = sources or ("plant", "command")
        held = self.conditions(plant)
        always = [s.name for s in self.schema if s.source in sources and not s.condition]
        extra = [s.name for s in self.schema if s.source in sources and s.condition in held]
        return tuple(always + extra)


_REGISTRY: dict[str, PlantFamily] = {}


def register_family(family: PlantFamily) -> PlantFamily:
    """Register (or replace) ``family`` under its name."""
    if not isinstance(family, PlantFamily):
        raise ParameterError(f"expected a PlantFamily, got {type(family).__name__}")
    _REGISTRY[family.name] = family
    return family


def family_names() -> tuple[str, ...]:
    """Every registered family, in registration order."""
    return tuple(_REGISTRY)


def get_family(name: str) -> PlantFamily:
    """The registered family ``name``; :class:`ParameterError` naming the known ones."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ParameterError(
            f"unknown plant family {name!r}; known families: {', '.join(_REGISTRY)}"
        ) from None


def result_family(scenario: Mapping[str, Any] | None) -> PlantFamily:
    """The family of a run from its scenario definition (key ``family``, default stance)."""
    name = scenario.get("family", STANCE.name) if isinstance(scenario, Mapping) else STANCE.name
    return get_family(name)


# --------------------------------------------------------------------------------------------
# The stance leg (docs/design.md §8: what the loop logs)
# --------------------------------------------------------------------------------------------

_XY = ("x", "y")
_VALVES = ("knee", "hip")


def _stance_conditions(plant: Any) -> frozenset[str]:
    """docs/design.md §7: F_f with friction, x_v with the spool modelled."""
    hp = plant.hydraulics
    return frozenset(
        (("friction",) if hp.has_friction else ()) + (("spool",) if hp.has_spool else ())
    )


def _tracking_error(s: Mapping[str, np.ndarray]) -> np.ndarray:
    return s["x_h"] - s["x_e"][:, :2]


def _theta_q_change(s: Mapping[str, np.ndarray]) -> np.ndarray:
    theta = s["theta_q"]
    return theta - theta[0]


_C = "controller"
STANCE = register_family(
    PlantFamily(
        name="stance",
        description="the exoskeleton's stance leg (paper Eq. 1-13, docs/design.md §1-8)",
        schema=(
            Signal("t", (), "s", "sample time t_k = k t_s", "plant"),
            Signal("x_h", (2,), "m", "human back target x_h", columns=_XY),
            Signal("x_e", (3,), "m, m, rad", "back pose x_e", columns=("x", "y", "z")),
            Signal("F_hm", (2,), "N", "interaction force F_hm,xy", columns=_XY),
            Signal("tau_ez", (), "N m", "wearer torque tau_ez"),
            Signal("q", (3,), "rad", "joint angles [ankle, knee, hip]"),
            Signal("dq", (3,), "rad/s", "joint velocities"),
            Signal("P1", (2,), "Pa", "cap-side pressures", columns=_VALVES),
            Signal("P2", (2,), "Pa", "rod-side pressures", columns=_VALVES),
            Signal("F_L", (2,), "N", "cylinder forces A1 P1 - A2 P2", columns=_VALVES),
            Signal("u", (2,), "V", "applied valve voltages", "command", columns=_VALVES),
            Signal("u_cmd", (2,), "V", "command before saturation", _C, columns=_VALVES),
            Signal("theta_F", (4,), "m/N, m/N, m, m", "high-level estimates (Eq. 16)", _C),
            Signal("theta_q", None, "parameter unit", "middle-level estimates (Eq. 19)", _C),
            Signal("theta_u", (4,), "parameter unit", "low-level estimates (Eq. 26)", _C),
            Signal("z1a", (2,), "N s", "high-level error", _C, columns=_XY),
            Signal("z2", (2,), "m", "middle-level error", _C, columns=_XY),
            Signal("z3", (2,), "m/s", "middle-level velocity error", _C, columns=_XY),
            Signal("z4", (2,), "N", "low-level force error", _C, columns=_VALVES),
            Signal("x_m", (2,), "m", "reference model x_m", _C, columns=_XY),
            Signal("dx_m", (2,), "m/s", "reference model velocity", _C, columns=_XY),
            Signal("tau_actd", (2,), "N m", "desired joint torques", _C, columns=_VALVES),
            Signal("F_Ld", (2,), "N", "desired cylinder forces", _C, columns=_VALVES),
            Signal("x_L", (2,), "m", "piston positions from the cap end [knee, hip]"),
            Signal("F_f", (2,), "N", "cylinder friction force (§7)", condition="friction"),
            Signal("x_v", (2,), "V", "spool position (§7)", condition="spool"),
        ),
        required=("t", "F_hm", "u", "x_h", "x_e"),
        conditions=_stance_conditions,
        panels=(
            Panel("Interaction force $F_{hm}$", "N", ("F_hm",), ("x", "y")),
            Panel(
                "Tracking error $x_h - x_e$",
                "m",
                ("x_h", "x_e"),
                ("x", "y"),
                values=_tracking_error,
            ),
            Panel("Valve voltage", "V", ("u",), ("u knee", "u hip"), dashed=("u_cmd",)),
            Panel(
                "Cylinder pressures",
                "MPa",
                ("P1", "P2"),
                ("P1 knee", "P1 hip", "P2 knee", "P2 hip"),
                values=lambda s: np.column_stack([s["P1"], s["P2"]]) * 1e-6,
            ),
            Panel("Wearer torque $\\tau_{ez}$", "N m", ("tau_ez",), ("$\\tau_{ez}$",)),
            Panel(
                "Estimates of 1/K",
                "m/N",
                ("theta_F",),
                ("1/Kx", "1/Ky"),
                values=lambda s: s["theta_F"][:, 0:2],
            ),
            Panel(
                "Estimates of $\\Delta_{1an}$",
                "m",
                ("theta_F",),
                ("$\\Delta_{1an,x}$", "$\\Delta_{1an,y}$"),
                values=lambda s: s["theta_F"][:, 2:4],
            ),
            Panel(
                "Middle-level estimates $\\theta_q - \\theta_q(0)$",
                "parameter unit",
                ("theta_q",),
                values=_theta_q_change,
            ),
        ),
        scene=None,
        command_size=2,
    )
)
