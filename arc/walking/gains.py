r"""Gains of the walking controller sets by the rule of Eq. (34), per phase (docs/design.md
§10.3, docs/walking_control.md).

The rule (:func:`arc.tune_gains`, docs/gain_tuning.md) places each loop at a bandwidth
omega_di and damping ratio xi_di from bounds of the model. On the walking exoskeleton the
middle level's bound sup lambda_max(M_ea) becomes, per phase and per block of the task
coordinates (the back point, the swing ankle), a bound over the gait's workspace of that block
of M_X (:mod:`.task_model`), so that the swing foot's few kilograms get their own gains instead
of the back's tens: sup lambda_max for the back (its block nearly isotropic, 31 to 48 kg), inf
lambda_min for the swing foot, whose block is anisotropic (about 1.6 to 9.6 kg): with its
lambda_max the light direction's loop would run six times faster than omega_d2, beyond what
1 ms sampling and L1 sustain (a choice, docs/walking_control.md):

    K_1 = 2 xi_d1 omega_d1 / K_min,         Gamma_1 = omega_d1^2 / K_min          (per strap)
    K_2 = omega_d2,  K_3 = 2 xi_d2 omega_d2 M_max,  Gamma_2 = omega_d2^2 M_max    (per block)
    K_4 = 2 xi_d3 omega_d3 / (beta_e / beta_emin),  Gamma_3 = omega_d3^2          (Eq. 34)

and C1's PID on the same block (no Ziegler-Nichols experiment on this plant; a choice):
K_p = omega_d2^2 M_max, K_d = 2 xi_d2 omega_d2 M_max, K_i = omega_d2 K_p / 10.

The workspace: the human's gait over one stride (:meth:`exodyn.gait.Gait.sample`), the
exoskeleton on the human's pose (inverse kinematics with the exoskeleton's segments), each
sample in the gait's own phase.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from exodyn.config import param, validate_instance
from exodyn.errors import ParameterError
from exodyn.walking.constraints import DOUBLE

from .task_model import WalkingTaskModel

__all__ = [
    "PhaseBounds",
    "WalkingGains",
    "WalkingRuleInputs",
    "controller_gains",
    "double_support_time",
    "phase_bounds",
    "walking_gains",
]


@dataclass(frozen=True)
class WalkingRuleInputs:
    """The rule's design inputs (arc/params/gains.toml's [rule] values by default)."""

    bandwidth: tuple[float, float, float] = param(
        (40.0, 120.0, 500.0), lo=0.0, lo_open=True, size=3, unit="rad/s"
    )
    damping: tuple[float, float, float] = param((1.0, 1.414, 1.0), lo=0.0, lo_open=True, size=3)
    foot_bandwidth: tuple[float, float] = param(
        (40.0, 120.0),
        lo=0.0,
        lo_open=True,
        size=2,
        unit="rad/s",
        doc="omega_d1, omega_d2 of the swing foot's high and middle levels",
    )
    beta_ratio: float = param(10.0, lo=1.0)
    samples: int = param(60, lo=4, hi=10000, kind="integer", doc="gait samples per stride")

    def __post_init__(self) -> None:
        validate_instance(self, "WalkingRuleInputs")


@dataclass(frozen=True)
class PhaseBounds:
    """Bounds of the task inertia's blocks over the gait (kg): sup lambda_max of the back's
    ``single_back`` (single support) and ``double_back`` (double support), inf lambda_min of
    the swing foot's ``single_foot`` (module docstring), and the samples' count per phase."""

    single_back: float
    single_foot: float
    double_back: float
    samples_single: int
    samples_double: int


@dataclass(frozen=True)
class WalkingGains:
    """Gains of ``walk-farc-c1``, ``walk-farc-c2``, ``walk-fsmc-c3`` (SI units).

    High level (Eq. 14, per strap): ``K1_back``, ``K1_foot`` (m/(N s)), ``Gamma1_back``,
    ``Gamma1_foot`` (rate of Delta_1an_hat, m/(N s^2); the compliance estimates are not
    adapted), ``delta_range`` (m: Delta_1an_hat's bound around its start; the back and the
    feet travel with the gait, so the bound is the run's reach, not the stance sets' 0.2 m). Middle level: ``K2`` (1/s); C2/C3's ``K3_*`` (N s/m) and
    ``Gamma2_*`` (rate of Delta_3an_hat, N/(m s)) per phase and block; C1's ``Kp_*`` (N/m),
    ``Ki_*`` (N/(m s)), ``Kd_*`` (N s/m). ``observer_bandwidth`` (rad/s). Low level L1:
    ``K4`` (1/s), ``Gamma3`` (1/s^2). Switching: ``blend_time`` (s) over which the desired
    torques pass from the last ones of the previous phase to the new phase's;
    ``double_support_time`` (s), the ramp of the leading leg's weight share from its measured
    value at touch-down to ``share_max`` (the trailing foot keeps the rest until the wearer
    lifts it: at zero normal force any tangential force would leave the friction cone).
    Phase estimate: ``contact_on``, ``contact_off`` (N), the foot force thresholds.
    Single support within the friction cone (:mod:`.friction`): ``friction_limit`` mu_s, the
    friction ratio the task force may ask of the stance sole (below the plant's mu), and
    ``normal_min`` (N), the least normal force it may leave there; ``friction_limit = 0`` turns
    the limit off.
    """

    K1_back: float = param(2.0e-3, lo=0.0, lo_open=True, unit="m/(N s)")
    K1_foot: float = param(2.0e-3, lo=0.0, lo_open=True, unit="m/(N s)")
    Gamma1_back: float = param(1.0e-2, lo=0.0, unit="m/(N s^2)")
    Gamma1_foot: float = param(1.0e-2, lo=0.0, unit="m/(N s^2)")
    delta_range: float = param(1.0e3, lo=0.0, lo_open=True, unit="m")
    K2: float = param(60.0, lo=0.0, lo_open=True, unit="1/s")
    K2_foot: float = param(60.0, lo=0.0, lo_open=True, unit="1/s")
    K3_single_back: float = param(8000.0, lo=0.0, lo_open=True, unit="N s/m")
    K3_single_foot: float = param(1500.0, lo=0.0, lo_open=True, unit="N s/m")
    K3_double_back: float = param(8000.0, lo=0.0, lo_open=True, unit="N s/m")
    Gamma2_single_back: float = param(1.7e5, lo=0.0, unit="N/(m s)")
    Gamma2_single_foot: float = param(3.2e4, lo=0.0, unit="N/(m s)")
    Gamma2_double_back: float = param(1.7e5, lo=0.0, unit="N/(m s)")
    Kp_single_back: float = param(1.7e5, lo=0.0, lo_open=True, unit="N/m")
    Kp_single_foot: float = param(3.2e4, lo=0.0, lo_open=True, unit="N/m")
    Kp_double_back: float = param(1.7e5, lo=0.0, lo_open=True, unit="N/m")
    Ki_single_back: float = param(1.0e6, lo=0.0, unit="N/(m s)")
    Ki_single_foot: float = param(1.9e5, lo=0.0, unit="N/(m s)")
    Ki_double_back: float = param(1.0e6, lo=0.0, unit="N/(m s)")
    Kd_single_back: float = param(8000.0, lo=0.0, unit="N s/m")
    Kd_single_foot: float = param(1500.0, lo=0.0, unit="N s/m")
    Kd_double_back: float = param(8000.0, lo=0.0, unit="N s/m")
    delta3_max: float = param(2000.0, lo=0.0, lo_open=True, unit="N")
    observer_bandwidth: float = param(300.0, lo=0.0, lo_open=True, unit="rad/s")
    K4: float = param(100.0, lo=0.0, lo_open=True, hi=1e6, unit="1/s")
    Gamma3: float = param(2.5e5, lo=0.0, hi=1e12, unit="1/s^2")
    blend_time: float = param(0.01, lo=0.0, hi=1.0, unit="s")
    double_support_time: float = param(0.1, lo=0.0, lo_open=True, hi=10.0, unit="s")
    share_max: float = param(0.95, lo=0.0, hi=1.0)
    contact_on: float = param(30.0, lo=0.0, hi=1e4, unit="N")
    contact_off: float = param(10.0, lo=0.0, hi=1e4, unit="N")
    friction_limit: float = param(0.75, lo=0.0, hi=10.0)
    normal_min: float = param(30.0, lo=0.0, hi=1e4, unit="N")

    def __post_init__(self) -> None:
        validate_instance(self, "WalkingGains")
        if self.contact_off > self.contact_on:
            raise ParameterError(
                f"contact_off = {self.contact_off} N > contact_on = {self.contact_on} N: the "
                f"hysteresis needs contact_off <= contact_on"
            )

    def as_dict(self) -> dict[str, float]:
        """The gains as a plain dict."""
        return asdict(self)


def phase_bounds(model: object, gait: object, samples: int = 60) -> PhaseBounds:
    """sup lambda_max of the blocks of M_X over one stride of ``gait`` (module docstring):
    the exoskeleton on the human's pose at ``samples`` instants of the first stride."""
    tasks = WalkingTaskModel(model)
    T = float(gait.period)  # type: ignore[attr-defined]
    sb = db = 0.0
    sf = np.inf
    n_single = n_double = 0
    for k in range(samples):
        t = (k + 0.5) * T / samples
        g = gait.sample(t)  # type: ignore[attr-defined]
        angles = gait.joint_angles(t)  # type: ignore[attr-defined]
        rates = gait.joint_rates(t)  # type: ignore[attr-defined]
        joints = np.concatenate([angles["left"], angles["right"]])
        joint_rates = np.concatenate([rates["left"], rates["right"]])
        q9 = np.concatenate([g.back[0], joints])
        v9 = np.concatenate([g.back[1], joint_rates])
        tm = tasks.evaluate(q9, v9, g.mode, gravity=False)
        if g.mode == DOUBLE:
            db = max(db, float(np.linalg.eigvalsh(tm.M).max()))
            n_double += 1
        else:
            sb = max(sb, float(np.linalg.eigvalsh(tm.M[:2, :2]).max()))
            sf = min(sf, float(np.linalg.eigvalsh(tm.M[2:, 2:]).min()))
            n_single += 1
    if n_single == 0 or n_double == 0:
        raise ParameterError(
            f"the gait sampled {samples} times over a stride has {n_single} single- and "
            f"{n_double} double-support samples; raise the samples"
        )
    return PhaseBounds(sb, sf, db, n_single, n_double)


def walking_gains(
    bounds: PhaseBounds,
    back_stiffness: float,
    foot_stiffness: float,
    double_support_time: float,
    inputs: WalkingRuleInputs | None = None,
) -> WalkingGains:
    """The rule's gains (module docstring) from the phase bounds (kg), the straps' smallest
    stiffnesses K_min (N/m) and the gait's double-support duration (s)."""
    inputs = inputs if inputs is not None else WalkingRuleInputs()
    w1, w2, w3 = inputs.bandwidth
    x1, x2, x3 = inputs.damping
    for name, value in (("back_stiffness", back_stiffness), ("foot_stiffness", foot_stiffness)):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(f"{name} = {value!r} N/m; expected > 0")
    kb, kf = 1.0 / back_stiffness, 1.0 / foot_stiffness
    blocks = {
        "single_back": bounds.single_back,
        "single_foot": bounds.single_foot,
        "double_back": bounds.double_back,
    }
    w1f, w2f = inputs.foot_bandwidth
    middle: dict[str, float] = {}
    for block, M in blocks.items():
        w = w2f if block == "single_foot" else w2
        Kp = w**2 * M
        middle[f"K3_{block}"] = 2.0 * x2 * w * M
        middle[f"Gamma2_{block}"] = w**2 * M
        middle[f"Kp_{block}"] = Kp
        middle[f"Ki_{block}"] = w * Kp / 10.0
        middle[f"Kd_{block}"] = 2.0 * x2 * w * M
    return WalkingGains(
        K1_back=2.0 * x1 * w1 * kb,
        K1_foot=2.0 * x1 * w1f * kf,
        Gamma1_back=w1**2 * kb,
        Gamma1_foot=w1f**2 * kf,
        K2=w2,
        K2_foot=w2f,
        K4=2.0 * x3 * w3 / inputs.beta_ratio,
        Gamma3=w3**2,
        double_support_time=double_support_time,
        **middle,
    )


def double_support_time(gait: object) -> float:
    """One double support of the gait (s): (duty factor - 1/2) T (docs/design.md §10.2)."""
    params = gait.params  # type: ignore[attr-defined]
    return (float(params.duty_factor) - 0.5) * float(gait.period)  # type: ignore[attr-defined]


_CACHE: dict[tuple, WalkingGains] = {}


def controller_gains(
    model: object, gait: object, back_stiffness: float, foot_stiffness: float
) -> WalkingGains:
    """The rule's gains for a walking model and gait (:func:`phase_bounds`,
    :func:`walking_gains`; the double support time (duty factor - 1/2) T from the gait),
    cached by the model's file, payload and the gait's parameters."""
    params = gait.params  # type: ignore[attr-defined]
    pm = model.model  # type: ignore[attr-defined]
    key = (
        str(model.urdf_path),  # type: ignore[attr-defined]
        tuple(np.asarray(pm.inertias[1].toDynamicParameters()).round(12)),
        type(gait).__name__,
        repr(params),
        float(back_stiffness),
        float(foot_stiffness),
    )
    if key not in _CACHE:
        bounds = phase_bounds(model, gait)
        _CACHE[key] = walking_gains(
            bounds, back_stiffness, foot_stiffness, double_support_time(gait)
        )
    return _CACHE[key]
