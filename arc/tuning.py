r"""Gain tuning rule of Eq. (34) (Sec. 3.6), with the paper's worked example of Sec. 4.1.

The closed-loop error dynamics of Eq. (33) are three second-order loops (an integral term comes
from the adaptation). Eq. (34) places each at a desired bandwidth :math:`\omega_{di}` and damping
ratio :math:`\xi_{di}`:

.. math::

    \frac{\beta_e}{\beta_{e\min}} \lambda_{\min}(K_4) = 2 \xi_{d3} \omega_{d3}, \qquad
    \lambda_{\min}(\phi_4^T \Gamma_3 \phi_4) = \omega_{d3}^2,

    K_2 = \omega_{d2} I, \qquad
    \frac{\lambda_{\min}(K_3)}{\sup_t \lambda_{\max}(M_{ea})} = 2 \xi_{d2} \omega_{d2}, \qquad
    \frac{\lambda_{\min}(\phi_3^T \Gamma_2 \phi_3)}{\sup_t \lambda_{\max}(M_{ea})}
        = \omega_{d2}^2,

    \frac{\lambda_{\min}(K_1)}{\sup_t \lambda_{\max}(K_f)} = 2 \xi_{d1} \omega_{d1}, \qquad
    \frac{\lambda_{\min}(Y_{\theta F} \Gamma_1 Y_{\theta F}^T)}{\sup_t \lambda_{\max}(K_f)}
        = \omega_{d1}^2.

With diagonal gains of one common value each (and one common rate on the adapted entries of
each Gamma, the others 0) this gives the closed forms computed by :func:`tune_gains`; see
``docs/gain_tuning.md`` for the symbols, units and the worked example.

The bounds (``m_ea_max`` ... ``phi4_min``) are inputs here. The second entry point,
:func:`arc.gains.tune_gains_for_leg` (and :func:`arc.gains.rule_inputs_for_leg`), computes
``m_ea_max`` from a leg model over a box of back poses, which :func:`arc.gains.gain_workspace`
derives from a scenario (docs/gain_tuning.md, "Which workspace").
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
from types import MappingProxyType

from exodyn.errors import ParameterError

__all__ = [
    "GainRuleWarning",
    "GainSet",
    "PAPER_INPUTS",
    "MIN_BANDWIDTH_RATIO",
    "tune_gains",
    "format_table",
    "to_json",
]

#: Inputs of the paper's worked example (Sec. 4.1): omega_d = (10, 60, 500) rad/s,
#: xi_d = (1, 1.414, 1), sup lambda_max(M_ea) = 56 kg, sup lambda_max(K_f) = 1 m/N (K = 1 N/m),
#: beta_e / beta_emin = 10, lambda_min(phi_3^T phi_3) = 180, lambda_min(Y Y^T) = 1,
#: lambda_min(phi_4^T phi_4) = 1.
PAPER_INPUTS: Mapping[str, object] = MappingProxyType(
    {
        "bandwidth": (10.0, 60.0, 500.0),
        "damping": (1.0, 1.414, 1.0),
        "m_ea_max": 56.0,
        "kf_max": 1.0,
        "beta_ratio": 10.0,
        "phi3_min": 180.0,
        "yf_min": 1.0,
        "phi4_min": 1.0,
    }
)

#: Sec. 3.6: omega_d3 > (5 ~ 10) omega_d2 and omega_d2 > (5 ~ 10) omega_d1. Below this ratio
#: the loops are not separated enough for the cascade argument; a GainRuleWarning is emitted.
MIN_BANDWIDTH_RATIO = 5.0

_SCALAR_INPUTS = ("m_ea_max", "kf_max", "beta_ratio", "phi3_min", "yf_min", "phi4_min")

# (attribute, formula) in table order.
_FORMULAS = (
    ("K1", "2 xi_d1 w_d1 kf_max"),
    ("K2", "w_d2"),
    ("K3", "2 xi_d2 w_d2 m_ea_max"),
    ("K4", "2 xi_d3 w_d3 / beta_ratio"),
    ("Gamma1", "w_d1^2 kf_max / yf_min"),
    ("Gamma2", "w_d2^2 m_ea_max / phi3_min"),
    ("Gamma3", "w_d3^2 / phi4_min"),
)


class GainRuleWarning(UserWarning):
    """The inputs of the gain rule of Eq. (34) break the bandwidth ordering of Sec. 3.6."""


@dataclass(frozen=True)
class GainSet:
    """Gains of Eq. (34): the common diagonal value of each gain matrix and adaptation rate.

    Attributes:
        K1: high-level feedback gain of Eq. (14), m/(N·s) (x_ms = K1 z_1a, z_1a in N·s).
        K2: middle-level gain of Eq. (17), 1/s.
        K3: middle-level feedback gain of Eq. (19), N·s/m (Cartesian force per m/s).
        K4: low-level force-loop gain of Eq. (23), 1/s.
        Gamma1: rate of the adapted entries of Gamma_1 (Eq. (14)); m/(N·s²) for the
            Delta_1an entries.
        Gamma2: rate of the adapted entries of Gamma_2 (Eq. (19)); N/m for the Delta_3an
            entries.
        Gamma3: rate of the adapted entries of Gamma_3 (Eq. (23)); 1/s² for the Delta_4an
            entries.
        bandwidth: (omega_d1, omega_d2, omega_d3), rad/s: outer, middle and inner loop.
        damping: (xi_d1, xi_d2, xi_d3), dimensionless.
        m_ea_max: sup_t lambda_max(M_ea(t)), kg.
        kf_max: sup_t lambda_max(K_f(t)), m/N.
        beta_ratio: beta_e / beta_emin, dimensionless.
        phi3_min: lower bound of lambda_min(phi_3^T phi_3) (adapted entries).
        yf_min: lower bound of lambda_min(Y_thetaF Y_thetaF^T).
        phi4_min: lower bound of lambda_min(phi_4^T phi_4).
        warnings: messages about broken bandwidth ordering (empty when the rule's
            requirements hold).
    """

    K1: float
    K2: float
    K3: float
    K4: float
    Gamma1: float
    Gamma2: float
    Gamma3: float
    bandwidth: tuple[float, float, float]
    damping: tuple[float, float, float]
    m_ea_max: float
    kf_max: float
    beta_ratio: float
    phi3_min: float
    yf_min: float
    phi4_min: float
    warnings: tuple[str, ...] = ()

    def inputs(self) -> dict[str, object]:
        """The inputs of the rule, as keyword arguments of :func:`tune_gains`."""
        result: dict[str, object] = {
            "bandwidth": list(self.bandwidth),
            "damping": list(self.damping),
        }
        for name in _SCALAR_INPUTS:
            result[name] = getattr(self, name)
        return result

    def as_dict(self) -> dict[str, object]:
        """Plain dict: the seven gains at top level, then ``inputs`` and ``warnings``."""
        result: dict[str, object] = {name: getattr(self, name) for name, _ in _FORMULAS}
        result["inputs"] = self.inputs()
        result["warnings"] = list(self.warnings)
        return result


def _positive(value: object, name: str) -> float:
    """Return ``value`` as a float, or raise ParameterError unless it is finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ParameterError(f"{name} must be a number > 0, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or number <= 0.0:
        raise ParameterError(f"{name} must be > 0 and finite, got {number!r}")
    return number


def _triple(value: object, name: str, symbol: str, unit: str) -> tuple[float, float, float]:
    """Return three positive floats from a sequence (list, tuple, numpy array)."""
    try:
        if isinstance(value, str | bytes):
            raise TypeError
        items = list(value)  # type: ignore[call-overload]
    except TypeError:
        raise ParameterError(
            f"{name} must be a sequence of 3 numbers ({symbol}1, {symbol}2, {symbol}3), "
            f"got {value!r}"
        ) from None
    if len(items) != 3:
        raise ParameterError(
            f"{name} must have 3 entries ({symbol}1, {symbol}2, {symbol}3), got {len(items)}"
        )
    first, second, third = (
        _positive(item, f"{name}[{i}] ({symbol}{i + 1}{unit})") for i, item in enumerate(items)
    )
    return first, second, third


def _ratio_text(ratio: float) -> str:
    """Shortest of 3..17 significant digits that still reads below the limit when it is."""
    for digits in range(3, 18):
        text = f"{ratio:.{digits}g}"
        if float(text) < MIN_BANDWIDTH_RATIO:
            return text
    return repr(ratio)


def _ordering_warnings(w1: float, w2: float, w3: float) -> tuple[str, ...]:
    """Sec. 3.6 bandwidth ordering: inner >= 5x middle and middle >= 5x outer."""
    messages = []
    limit = f"{MIN_BANDWIDTH_RATIO:g}"
    for label, fast, slow, fast_name, slow_name in (
        ("inner/middle", w3, w2, "w3", "w2"),
        ("middle/outer", w2, w1, "w2", "w1"),
    ):
        ratio = fast / slow
        if ratio < MIN_BANDWIDTH_RATIO:
            messages.append(
                f"{label} bandwidth ratio {_ratio_text(ratio)} < {limit} "
                f"({fast_name} = {fast:g} rad/s, {slow_name} = {slow:g} rad/s); "
                f"Sec. 3.6 asks for {fast_name} >= (5 to 10) x {slow_name}"
            )
    return tuple(messages)


def tune_gains(
    *,
    bandwidth: Sequence[float],
    damping: Sequence[float],
    m_ea_max: float,
    kf_max: float,
    beta_ratio: float,
    phi3_min: float,
    yf_min: float,
    phi4_min: float,
) -> GainSet:
    r"""Controller gains and adaptation rates from the rule of Eq. (34).

    .. math::

        K_4 = \frac{2 \xi_{d3} \omega_{d3}}{\beta_e / \beta_{e\min}}, \quad
        \Gamma_3 = \frac{\omega_{d3}^2}{\phi_{4\min}}, \quad
        K_2 = \omega_{d2}, \quad
        K_3 = 2 \xi_{d2} \omega_{d2} M_{ea,\max}, \quad
        \Gamma_2 = \frac{\omega_{d2}^2 M_{ea,\max}}{\phi_{3\min}},

        K_1 = 2 \xi_{d1} \omega_{d1} K_{f,\max}, \quad
        \Gamma_1 = \frac{\omega_{d1}^2 K_{f,\max}}{Y_{F\min}}.

    Args:
        bandwidth: (omega_d1, omega_d2, omega_d3), rad/s, of the outer (high-level force),
            middle (motion) and inner (cylinder force) loops.
        damping: (xi_d1, xi_d2, xi_d3), dimensionless damping ratios.
        m_ea_max: sup_t lambda_max(M_ea(t)), kg, the largest eigenvalue of the constrained
            Cartesian inertia over the workspace.
        kf_max: sup_t lambda_max(K_f(t)), m/N, with K_f = K_xy^-1 the interface compliance.
        beta_ratio: beta_e / beta_emin, dimensionless (the nominal bulk modulus over the lower
            bound used in Eq. (23)).
        phi3_min: lower bound of lambda_min(phi_3^T phi_3) over the workspace (adapted
            entries of theta_q); 1 for the Delta_3an entries, where phi_3 = I.
        yf_min: lower bound of lambda_min(Y_thetaF Y_thetaF^T); 1 for the Delta_1an entries.
        phi4_min: lower bound of lambda_min(phi_4^T phi_4); 1 for the Delta_4an entries.

    Returns:
        A :class:`GainSet` holding the seven gains, the inputs and the ordering warnings.

    Raises:
        ParameterError: if an input is not a finite number > 0 (the message names it).

    Warns:
        GainRuleWarning: if omega_d3 / omega_d2 < 5 or omega_d2 / omega_d1 < 5 (Sec. 3.6); the
            same message, with the numbers, is stored in ``GainSet.warnings``.
    """
    w1, w2, w3 = _triple(bandwidth, "bandwidth", "w", ", rad/s")
    xi1, xi2, xi3 = _triple(damping, "damping", "xi", "")
    scalars = {
        name: _positive(value, name)
        for name, value in (
            ("m_ea_max", m_ea_max),
            ("kf_max", kf_max),
            ("beta_ratio", beta_ratio),
            ("phi3_min", phi3_min),
            ("yf_min", yf_min),
            ("phi4_min", phi4_min),
        )
    }
    m_max = scalars["m_ea_max"]
    kf = scalars["kf_max"]
    messages = _ordering_warnings(w1, w2, w3)
    for message in messages:
        warnings.warn(message, GainRuleWarning, stacklevel=2)
    return GainSet(
        K1=2.0 * xi1 * w1 * kf,
        K2=w2,
        K3=2.0 * xi2 * w2 * m_max,
        K4=2.0 * xi3 * w3 / scalars["beta_ratio"],
        Gamma1=w1**2 * kf / scalars["yf_min"],
        Gamma2=w2**2 * m_max / scalars["phi3_min"],
        Gamma3=w3**2 / scalars["phi4_min"],
        bandwidth=(w1, w2, w3),
        damping=(xi1, xi2, xi3),
        warnings=messages,
        **scalars,
    )


def format_table(gains: GainSet) -> str:
    """Plain-text table of the gains (gain, value, formula), then the inputs used."""
    rows = [("gain", "value", "formula")]
    rows += [(name, f"{getattr(gains, name):.6g}", formula) for name, formula in _FORMULAS]
    widths = [max(len(row[i]) for row in rows) for i in range(2)]
    lines = [f"{a:<{widths[0]}}  {b:>{widths[1]}}  {c}" for a, b, c in rows]
    lines.insert(1, "-" * len(lines[0]))
    w = ", ".join(f"{v:g}" for v in gains.bandwidth)
    xi = ", ".join(f"{v:g}" for v in gains.damping)
    lines.append("")
    lines.append(f"inputs: w_d = ({w}) rad/s, xi_d = ({xi}),")
    lines.append(
        f"        m_ea_max = {gains.m_ea_max:g} kg, kf_max = {gains.kf_max:g} m/N, "
        f"beta_ratio = {gains.beta_ratio:g},"
    )
    lines.append(
        f"        phi3_min = {gains.phi3_min:g}, yf_min = {gains.yf_min:g}, "
        f"phi4_min = {gains.phi4_min:g}"
    )
    return "\n".join(lines)


def to_json(gains: GainSet, indent: int | None = 2) -> str:
    """JSON text of :meth:`GainSet.as_dict`."""
    return json.dumps(gains.as_dict(), indent=indent)
