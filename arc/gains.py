"""Default gains of every controller, derived by the rule of Eq. (34) from this leg's bounds.

The rule needs sup lambda_max(M_ea) over the workspace of the scenario (Eq. 34 middle row) and
sup lambda_max(K_f) = 1/min(K) of the interface (Eq. 34 last row); :func:`leg_bounds` computes
the first on the leg model over a box of back poses. The other inputs (bandwidths, damping
ratios, beta_e/beta_emin and the regressor bounds) are design inputs stored in
``arc/params/gains.toml``.

Which box (docs/gain_tuning.md, "Which workspace"): :func:`gain_workspace` samples the back
poses a scenario's human trajectory and posture reach over its duration; if they lie inside
:data:`PAPER_WORKSPACE` (the union of the paper's Sets 1-4) the box is that one, so that every
scenario inside it shares the packaged gains; otherwise the box of the scenario's own poses,
widened by :data:`WORKSPACE_MARGIN`.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exodyn.config import from_mapping, not_a_file, param, read_toml, validate_instance
from exodyn.errors import KinematicsError, ParameterError
from exodyn.interface import InterfaceParams
from exodyn.leg import StanceLeg

from .high_level import HighLevelGains
from .low_level import ForceTrackingGains
from .middle_level import THETA_Q_NAMES, MotionARCGains, PIDGains

__all__ = [
    "Workspace",
    "PAPER_WORKSPACE",
    "leg_bounds",
    "leg_fingerprint",
    "ControllerGains",
    "default_gains",
    "load_design_inputs",
    "GAINS_PRESETS",
    "gains_path",
    "DESIGN_TABLES",
    "RuleInputs",
    "ObserverInputs",
    "FarcC1Inputs",
    "C1Inputs",
    "L1Inputs",
    "workspace_from_scenario",
    "gain_workspace",
    "WORKSPACE_MARGIN",
    "WORKSPACE_SAMPLES",
    "rule_inputs_for_leg",
    "tune_gains_for_leg",
]

_PARAMS = Path(__file__).parent / "params"
_GAINS_FILE = _PARAMS / "gains.toml"
#: Packaged gains files by name (``--gains NAME``, a scenario's ``gains`` key), in
#: ``arc/params/``: ``default`` (gains.toml: C1 tuned on the default leg) and ``tall_leg``
#: (gains_tall_leg.toml: the same design inputs, C1 tuned on urdf/tall_leg.urdf at
#: ``tall_set1``, docs/c1_tuning.md).
GAINS_PRESETS: dict[str, str] = {"default": "gains.toml", "tall_leg": "gains_tall_leg.toml"}


def gains_path(name_or_file: str | Path | None = None) -> Path:
    """The gains file of a packaged name (:data:`GAINS_PRESETS`; None: ``default``) or a path;
    a name wins over a file of the same name (write ``./tall_leg`` for the file).

    Raises:
        ParameterError: not a packaged name nor an existing file.
    """
    if name_or_file is None:
        return _GAINS_FILE
    if isinstance(name_or_file, str) and name_or_file in GAINS_PRESETS:
        return _PARAMS / GAINS_PRESETS[name_or_file]
    p = Path(name_or_file)
    if not p.is_file():
        raise ParameterError(
            (not_a_file(p) or f"gains file not found: {p}")
            + f" (packaged gains: {', '.join(GAINS_PRESETS)})"
        )
    return p


@dataclass(frozen=True)
class Workspace:
    """A box of back poses: x and y of the back contact (m) and the posture x_ez (rad)."""

    x: tuple[float, float]
    y: tuple[float, float]
    posture: tuple[float, float]

    def contains(self, other: Workspace, tol: float = 1e-9) -> bool:
        """True if ``other`` lies inside this box (each bound within ``tol``, m or rad)."""
        return all(
            lo - tol <= o_lo and o_hi <= hi + tol
            for (lo, hi), (o_lo, o_hi) in (
                (self.x, other.x),
                (self.y, other.y),
                (self.posture, other.posture),
            )
        )

    def widened(self, margin: float, posture_margin: float = 0.0) -> Workspace:
        """The box grown by ``margin`` (m) in x and y and ``posture_margin`` (rad) on each side."""
        return Workspace(
            x=(self.x[0] - margin, self.x[1] + margin),
            y=(self.y[0] - margin, self.y[1] + margin),
            posture=(self.posture[0] - posture_margin, self.posture[1] + posture_margin),
        )


# Union of the paper's Sets 1-4: x_h = (-0.0499, 1.0869) +- 0.01 m, x_ez in [-1.759, -1.359].
PAPER_WORKSPACE = Workspace(x=(-0.0599, -0.0399), y=(1.0769, 1.0969), posture=(-1.759, -1.359))

#: Position margin (m) added on each side of a scenario's own box of x_h(t) (docs/gain_tuning.md):
#: the back contact x_e follows x_h only through the interaction-force loop, so it leaves the
#: target's box by the tracking error. Measured (native backend, 10 s, both interfaces): worst
#: |x_e - x_h| = 0.24 mm with FARC-C2-L1, 0.78 mm with FSMC-C3-L1, 9.1 mm with FARC-C1-L1 on
#: Sets 1-4, and 0.24 mm with FARC-C2-L1 on tall_set1. 10 mm covers all of them; on the tall
#: leg it raises sup lambda_max(M_ea) by 3 % over the bare box. The posture x_ez is prescribed
#: (not a state), so it needs no margin.
WORKSPACE_MARGIN = 0.01
#: Samples of x_h(t) and x_ezd(t) over the scenario's duration (at least one per control period
#: up to this many; a sinusoid's extreme is then missed by < 1e-7 m for the packaged ones).
WORKSPACE_SAMPLES = 20001


def leg_bounds(
    leg: StanceLeg, workspace: Workspace = PAPER_WORKSPACE, n: int = 7, cache: bool = True
) -> dict[str, float]:
    """sup/inf of lambda(M_ea) over a grid of n points per axis of the workspace box (kg); an
    axis whose bounds are equal (e.g. a constant posture) is sampled once.

    Grid poses the leg cannot take (out of reach, or a straight knee) are skipped: the back
    cannot be there (a run that goes there stops with a KinematicsError). A box with no
    reachable grid pose raises :class:`ParameterError` naming the first pose out of reach.

    The result is cached by value (``cache=False`` computes it afresh): the key is the leg's
    :func:`leg_fingerprint` (URDF path and content, :class:`~exodyn.leg.LegParams`, the
    model's inertias and joint placements), the workspace and ``n``; a leg of another class
    than :class:`~exodyn.leg.StanceLeg` is never cached."""
    fingerprint = leg_fingerprint(leg) if cache else None
    if fingerprint is None:
        return _compute_leg_bounds(leg, workspace, n)
    return dict(
        _cached(
            _LEG_BOUNDS_CACHE, (fingerprint, workspace, n), _compute_leg_bounds, leg, workspace, n
        )
    )


def _compute_leg_bounds(leg: StanceLeg, workspace: Workspace, n: int) -> dict[str, float]:
    def axis(bounds: tuple[float, float]) -> np.ndarray:
        return np.linspace(bounds[0], bounds[1], n if bounds[1] > bounds[0] else 1)

    lam_max, lam_min = 0.0, np.inf
    first_error: KinematicsError | None = None
    for x, y, z in itertools.product(axis(workspace.x), axis(workspace.y), axis(workspace.posture)):
        try:
            q = leg.inverse_kinematics(np.array([x, y, z]))
        except KinematicsError as exc:
            first_error = first_error or exc
            continue
        ev = np.linalg.eigvalsh(leg.constrained_dynamics(q, np.zeros(3)).M_ea)
        lam_max = max(lam_max, float(ev[-1]))
        lam_min = min(lam_min, float(ev[0]))
    if not math.isfinite(lam_min):
        raise ParameterError(
            f"workspace {workspace} leaves the leg's reach: {first_error}"
        ) from first_error
    return {"m_ea_max": lam_max, "m_ea_min": lam_min}


#: Cached leg bounds (:func:`leg_bounds`), scenario boxes (:func:`workspace_from_scenario`) and
#: design inputs (:func:`load_design_inputs`), at most this many entries each (the oldest
#: dropped first).
_CACHE_SIZE = 64
_LEG_BOUNDS_CACHE: dict[tuple, dict[str, float]] = {}
_WORKSPACE_CACHE: dict[tuple, Workspace] = {}
_DESIGN_CACHE: dict[tuple, dict] = {}


def _cached(store: dict, key: tuple, compute, *args):
    """``compute(*args)`` through ``store`` under ``key`` (computed afresh when the key is not
    hashable, e.g. a workspace given as lists)."""
    try:
        hit = store.get(key)
    except TypeError:
        return compute(*args)
    if hit is None:
        hit = compute(*args)
        if len(store) >= _CACHE_SIZE:
            store.pop(next(iter(store)))
        store[key] = hit
    return hit


def leg_fingerprint(leg: object) -> tuple | None:
    """A hashable value that determines a :class:`~exodyn.leg.StanceLeg`'s kinematics and mass
    model: its URDF path and the SHA-256 of the file's content, its
    :class:`~exodyn.leg.LegParams`, link lengths, and the bytes of the Pinocchio model's
    inertias (mass, centre of mass, rotational inertia) and joint placements, so that a leg
    whose model was changed in place gets another value. None for an object of another class
    (a subclass may override the dynamics) or a URDF that can no longer be read."""
    if type(leg) is not StanceLeg:
        return None
    try:
        content = hashlib.sha256(Path(leg.urdf_path).read_bytes()).hexdigest()
    except OSError:
        return None
    model = leg.model
    inertias = np.concatenate([np.asarray(i.toDynamicParameters()) for i in model.inertias])
    placements = np.concatenate([np.asarray(p.homogeneous).ravel() for p in model.jointPlacements])
    return (
        str(Path(leg.urdf_path).resolve()),
        content,
        leg.params,
        tuple(float(v) for v in leg.link_lengths),
        inertias.tobytes(),
        placements.tobytes(),
    )


@dataclass(frozen=True)
class RuleInputs:
    """[rule] of gains.toml: the design inputs of the gain rule, Eq. (34)."""

    bandwidth: tuple[float, float, float] = param(
        lo=0.0, hi=1e6, lo_open=True, unit="rad/s", size=3
    )
    damping: tuple[float, float, float] = param(lo=0.0, hi=100.0, lo_open=True, size=3)
    beta_ratio: float = param(lo=1.0, hi=1e6, lo_open=True)
    phi4_min: float = param(lo=0.0, hi=1e12, lo_open=True)
    phi3_min: float = param(lo=0.0, hi=1e12, lo_open=True)
    yf_min: float = param(lo=0.0, hi=1e12, lo_open=True)

    def __post_init__(self) -> None:
        validate_instance(self, "RuleInputs")


@dataclass(frozen=True)
class ObserverInputs:
    """[observer] of gains.toml: omega_o of the output differential observer."""

    bandwidth: float = param(lo=0.0, hi=1e6, lo_open=True, unit="rad/s")

    def __post_init__(self) -> None:
        validate_instance(self, "ObserverInputs")


@dataclass(frozen=True)
class FarcC1Inputs:
    """[farc_c1] of gains.toml: the paper's high-level gains for C1 at K = 1 N/m."""

    K1: tuple[float, float] = param(lo=0.0, hi=1e9, size=2)
    Gamma1: tuple[float, float, float, float] = param(lo=0.0, hi=1e12, size=4)

    def __post_init__(self) -> None:
        validate_instance(self, "FarcC1Inputs")


@dataclass(frozen=True)
class C1Inputs:
    """[c1] of gains.toml: the measured ultimate gain and period and C1's gains, Eq. (35)."""

    Ku: tuple[float, float] = param(lo=0.0, hi=1e12, lo_open=True, unit="N/m", size=2)
    Tu: tuple[float, float] = param(lo=0.0, hi=10.0, lo_open=True, unit="s", size=2)
    Kp: tuple[float, float] = param(lo=0.0, hi=1e12, lo_open=True, unit="N/m", size=2)
    Ki: tuple[float, float] = param(lo=0.0, hi=1e15, unit="N/(m s)", size=2)
    Kd: tuple[float, float] = param(lo=0.0, hi=1e9, unit="N s/m", size=2)
    Vf: tuple[float, float] = param(lo=0.0, hi=1e9, unit="N s/m", size=2)

    def __post_init__(self) -> None:
        validate_instance(self, "C1Inputs")


@dataclass(frozen=True)
class L1Inputs:
    """[l1] of gains.toml: the bandwidth of L1's filtered derivative of F_Ld."""

    derivative_bandwidth: float = param(lo=0.0, hi=1e6, lo_open=True, unit="rad/s")

    def __post_init__(self) -> None:
        validate_instance(self, "L1Inputs")


#: The tables of gains.toml and the dataclass each is validated by.
DESIGN_TABLES: dict[str, type] = {
    "rule": RuleInputs,
    "observer": ObserverInputs,
    "farc_c1": FarcC1Inputs,
    "c1": C1Inputs,
    "l1": L1Inputs,
}


def load_design_inputs(path: str | Path | None = None) -> dict:
    """The design inputs of a gains file (a packaged name or a path, :func:`gains_path`) as
    read, every table checked first by
    :func:`exodyn.config.from_mapping` against its dataclass (:data:`DESIGN_TABLES`): an
    unknown or missing table or key, a wrong type or a value out of range raises
    :class:`ParameterError` naming the file, the key and the allowed range. A file read and
    checked once is cached by its path and the SHA-256 of its content (each call gets its own
    copy)."""
    p = gains_path(path)
    try:
        key = (str(p.resolve()), hashlib.sha256(p.read_bytes()).hexdigest())
    except OSError:
        return _read_design_inputs(p)  # raises the loader's error
    return copy.deepcopy(_cached(_DESIGN_CACHE, key, _read_design_inputs, p))


def _read_design_inputs(p: Path) -> dict:
    data = read_toml(p)
    allowed = set(DESIGN_TABLES)
    extra = set(data) - allowed
    if extra:
        raise ParameterError(f"{p}: unknown table(s) {sorted(extra)}; allowed: {sorted(allowed)}")
    for name, cls in DESIGN_TABLES.items():
        if name not in data:
            raise ParameterError(f"{p}: missing table [{name}]")
        from_mapping(cls, data[name], str(p), name)
    return data


@dataclass(frozen=True)
class ControllerGains:
    """Every gain of one controller set (the ones its levels do not use are still filled)."""

    high: HighLevelGains
    high_c1: HighLevelGains
    observer_bandwidth: float
    arc: MotionARCGains
    pid: PIDGains
    low: ForceTrackingGains
    rule: dict

    def as_dict(self) -> dict:
        from exodyn.config import as_plain_dict

        return {
            "high": as_plain_dict(self.high),
            "high_c1": as_plain_dict(self.high_c1),
            "observer_bandwidth": self.observer_bandwidth,
            "arc": as_plain_dict(self.arc),
            "pid": as_plain_dict(self.pid),
            "low": as_plain_dict(self.low),
            "rule": self.rule,
        }


def default_gains(
    leg: StanceLeg,
    interface: InterfaceParams,
    workspace: Workspace = PAPER_WORKSPACE,
    design_path: str | Path | None = None,
) -> ControllerGains:
    """Gains by the rule of Eq. (34) with this leg's sup lambda_max(M_ea) over ``workspace`` and
    the interface's sup lambda_max(K_f) = 1 / min(K); C1's by Ziegler-Nichols (stored),
    FARC-for-C1 the paper's. For a scenario pass ``workspace=gain_workspace(scenario)`` (what
    :func:`sim.build_setup` does); the default is the paper's box."""
    from .tuning import tune_gains

    d = load_design_inputs(design_path)
    rule = d["rule"]
    bounds = leg_bounds(leg, workspace)
    inputs = rule_inputs_for_leg(leg, interface, workspace, design_path)
    kf_max = inputs["kf_max"]
    g = tune_gains(**inputs)
    high = HighLevelGains(K1=(g.K1, g.K1), Gamma1=(0.0, 0.0, g.Gamma1, g.Gamma1))
    fc1 = d["farc_c1"]
    high_c1 = HighLevelGains(
        K1=tuple(k * kf_max for k in fc1["K1"]), Gamma1=tuple(k * kf_max for k in fc1["Gamma1"])
    )
    rates = [0.0] * len(THETA_Q_NAMES)
    rates[-2:] = [g.Gamma2, g.Gamma2]  # only Delta_3an adapted (phi3 = I on those entries)
    arc = MotionARCGains(K2=(g.K2, g.K2), K3=(g.K3, g.K3), Gamma2=tuple(rates))
    c1 = d["c1"]
    pid = PIDGains(Kp=tuple(c1["Kp"]), Ki=tuple(c1["Ki"]), Kd=tuple(c1["Kd"]), Vf=tuple(c1["Vf"]))
    low = ForceTrackingGains(
        K4=(g.K4, g.K4),
        Gamma3=(0.0, 0.0, g.Gamma3, g.Gamma3),
        beta_ratio=rule["beta_ratio"],
        derivative_bandwidth=d["l1"]["derivative_bandwidth"],
    )
    info = {
        **bounds,
        "kf_max": kf_max,
        **{k: float(getattr(g, k)) for k in ("K1", "K2", "K3", "K4", "Gamma1", "Gamma2", "Gamma3")},
    }
    return ControllerGains(high, high_c1, float(d["observer"]["bandwidth"]), arc, pid, low, info)


def workspace_from_scenario(scenario: object, samples: int = 801, margin: float = 0.0) -> Workspace:
    """The box of back poses a scenario visits: x_h(t) and x_ezd(t) sampled over its duration.

    ``scenario`` is a :class:`sim.model.scenario.Scenario` (anything with ``human``, ``posture`` and
    ``duration``); ``samples`` instants from 0 to the duration; ``margin`` (m) widens the
    position box on each side. The box is cached by value when both trajectories are frozen
    dataclasses (e.g. :class:`~exodyn.trajectory.SinusoidTrajectory`): the key is the two
    trajectories, the duration, ``samples`` and ``margin``.
    """
    human, posture = scenario.human, scenario.posture  # type: ignore[attr-defined]
    if not (_frozen(human) and _frozen(posture)):
        return _scenario_box(scenario, samples, margin)
    key = (human, posture, float(scenario.duration), int(samples), float(margin))  # type: ignore[attr-defined]
    return _cached(_WORKSPACE_CACHE, key, _scenario_box, scenario, samples, margin)


def _frozen(value: object) -> bool:
    """True for an instance of a frozen dataclass (compared and hashed by its fields)."""
    params = getattr(type(value), "__dataclass_params__", None)
    return bool(params is not None and params.frozen)


def _scenario_box(scenario: object, samples: int, margin: float) -> Workspace:
    t = np.linspace(0.0, float(scenario.duration), samples)  # type: ignore[attr-defined]
    xh = np.array([scenario.human.evaluate(tk)[0] for tk in t])  # type: ignore[attr-defined]
    xz = np.array([scenario.posture.evaluate(tk)[0][0] for tk in t])  # type: ignore[attr-defined]
    box = Workspace(
        x=(float(xh[:, 0].min()), float(xh[:, 0].max())),
        y=(float(xh[:, 1].min()), float(xh[:, 1].max())),
        posture=(float(xz.min()), float(xz.max())),
    )
    return box.widened(margin) if margin else box


def gain_workspace(
    scenario: object,
    margin: float = WORKSPACE_MARGIN,
    reference: Workspace = PAPER_WORKSPACE,
) -> Workspace:
    """The box over which the gain rule takes sup lambda_max(M_ea) for ``scenario``.

    The scenario's own poses, x_h(t) and x_ezd(t) sampled densely over its duration (one sample
    per control period ``scenario.dt``, at most :data:`WORKSPACE_SAMPLES`): if that box lies
    inside ``reference`` (the paper's Sets 1-4) the result is ``reference`` itself, so every
    scenario within the paper's workspace gets the packaged gains; otherwise it is the
    scenario's own box widened by ``margin`` (m) in x and y (docs/gain_tuning.md).
    """
    duration = float(scenario.duration)  # type: ignore[attr-defined]
    dt = float(getattr(scenario, "dt", 1e-3))
    samples = int(min(WORKSPACE_SAMPLES, max(2, math.ceil(duration / dt) + 1)))
    own = workspace_from_scenario(scenario, samples=samples)
    if reference.contains(own):
        return reference
    return own.widened(margin)


def rule_inputs_for_leg(
    leg: StanceLeg,
    interface: InterfaceParams,
    workspace: Workspace = PAPER_WORKSPACE,
    design_path: str | Path | None = None,
) -> dict:
    """The inputs of :func:`arc.tune_gains` for this leg (the second entry point of Eq. 34).

    ``m_ea_max`` = sup lambda_max(M_ea) over the workspace (from the leg model),
    ``kf_max`` = sup lambda_max(K_f) = 1/min(K); the rest from ``gains.toml`` [rule].
    """
    rule = load_design_inputs(design_path)["rule"]
    return {
        "bandwidth": tuple(float(v) for v in rule["bandwidth"]),
        "damping": tuple(float(v) for v in rule["damping"]),
        "m_ea_max": leg_bounds(leg, workspace)["m_ea_max"],
        "kf_max": 1.0 / min(interface.stiffness),
        "beta_ratio": float(rule["beta_ratio"]),
        "phi3_min": float(rule["phi3_min"]),
        "yf_min": float(rule["yf_min"]),
        "phi4_min": float(rule["phi4_min"]),
    }


def tune_gains_for_leg(
    leg: StanceLeg,
    interface: InterfaceParams,
    workspace: Workspace = PAPER_WORKSPACE,
    design_path: str | Path | None = None,
):
    """Eq. (34) with the bounds computed from the leg model over ``workspace`` (for a scenario:
    ``gain_workspace(scenario)``)."""
    from .tuning import tune_gains

    return tune_gains(**rule_inputs_for_leg(leg, interface, workspace, design_path))
