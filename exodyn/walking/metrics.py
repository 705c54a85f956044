"""What a walking run reports (docs/design.md §10.4): per phase (double, left and right support)
the L2 norm and the peak of the back and swing-foot interaction forces, and the run's contact
figures.

With a phase's samples k in P (the true contact mode) and the sample intervals dt_k:
L2[F] = sqrt(sum_P |F_k|² dt_k / sum_P dt_k) (N) and max_P |F_k| (N), |F| the Euclidean norm
of the (x, y) force. The swing foot is the right foot in left support and the left foot in
right support; double support has none.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..errors import NonFiniteError, ShapeError

__all__ = ["PHASES", "ForceFigures", "WalkingMetrics", "walking_metrics"]

#: The phases, by contact mode 0, 1, 2.
PHASES: tuple[str, ...] = ("double", "left", "right")
_SWING_SIGNAL = {1: "F_foot_right", 2: "F_foot_left"}


@dataclass(frozen=True)
class ForceFigures:
    """L2 (N) and peak (N) of an interaction force over a phase; None when the phase has no
    sample."""

    l2: float | None
    max: float | None


def _figures(force: np.ndarray, dt: np.ndarray, mask: np.ndarray) -> ForceFigures:
    if not np.any(mask):
        return ForceFigures(None, None)
    mag = np.linalg.norm(force[mask], axis=1)
    w = dt[mask]
    total = float(np.sum(w))
    l2 = float(np.sqrt(np.sum(mag**2 * w) / total)) if total > 0 else float(mag[0])
    return ForceFigures(l2, float(np.max(mag)))


@dataclass(frozen=True)
class WalkingMetrics:
    """Metrics of a walking run (metrics.json).

    Attributes:
        phases: phase -> {"force_back": ForceFigures, "force_foot": ForceFigures (None in
            double support), "time": s spent in it}.
        touch_downs: number of touch-downs; lift_offs: number of lift-offs.
        landing_error_max: max |x_sole - x_human sole| at the touch-downs, m (None: none).
        landing_delay_max: max |t - t_human| of the touch-downs against the human's, s.
        impact_loss: total energy lost in the impacts, J.
        normal_force_min: smallest ground normal force of a welded foot, N.
        friction_ratio_max: largest |lambda_t| / lambda_n of a welded foot.
        drift_max: largest constraint residual, m or rad.
        tau_wearer_max: peak |tau| of the wearer's (back, swing foot) torques, N m.
        u_max: max |u|, V; saturated: whether the command exceeded the valve limit.
        status: the run's status; duration (s); samples.
        gait: the gait's source and, for the normative one, its adjustment (rad per joint).
    """

    phases: dict[str, dict[str, Any]]
    touch_downs: int
    lift_offs: int
    landing_error_max: float | None
    landing_delay_max: float | None
    impact_loss: float
    normal_force_min: float | None
    friction_ratio_max: float | None
    drift_max: float
    tau_wearer_max: tuple[float, float]
    u_max: float
    saturated: bool | None
    status: str
    duration: float
    samples: int
    gait: dict | None = None

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a plain dict (metrics.json)."""
        return asdict(self)

    def table(self) -> str:
        """A fixed-width text table: one row per phase, then the contact figures."""

        def f(v: float | None, spec: str = "10.3f") -> str:
            return f"{'-':>10}" if v is None else format(v, spec)

        rows = [
            f"{'phase':<8} {'time (s)':>9} {'L2 F_b':>10} {'max F_b':>10} {'L2 F_f':>10} "
            f"{'max F_f':>10}   (N)"
        ]
        for name in PHASES:
            p = self.phases[name]
            fb, ff = p["force_back"], p["force_foot"]
            rows.append(
                f"{name:<8} {p['time']:9.3f} {f(fb['l2'])} {f(fb['max'])} "
                f"{f(ff['l2'] if ff else None)} {f(ff['max'] if ff else None)}"
            )
        rows.append(
            f"touch-downs {self.touch_downs}, lift-offs {self.lift_offs}, landing error max "
            f"{'-' if self.landing_error_max is None else f'{self.landing_error_max:.4f} m'} "
            f"and {'-' if self.landing_delay_max is None else f'{self.landing_delay_max:.3f} s'}, "
            f"impact loss {self.impact_loss:.3f} J"
        )
        rows.append(
            f"min normal force {f(self.normal_force_min, '.1f').strip()} N, max friction ratio "
            f"{f(self.friction_ratio_max, '.3f').strip()}, drift max {self.drift_max:.2e}, "
            f"u max {self.u_max:.3f} V, status {self.status}"
        )
        if self.gait and self.gait.get("adjustment"):
            adj = ", ".join(f"{k} {v:.3f}" for k, v in self.gait["adjustment"].items())
            rows.append(f"gait: {self.gait['source']}, adjusted by at most {adj} rad")
        return "\n".join(rows)


def _array(signals: Mapping[str, np.ndarray], name: str, n: int) -> np.ndarray:
    a = np.asarray(signals[name], dtype=float).reshape(n, -1)
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{name} must be finite for the metrics (a diverged run?)")
    return a


def walking_metrics(
    signals: Mapping[str, np.ndarray],
    *,
    valve_limit: float | None = None,
    parameters: Mapping[str, Any] | None = None,
    status: str = "complete",
    events: Sequence[Mapping[str, Any]] | None = None,
) -> WalkingMetrics:
    """The metrics of a walking run from its signals and events (docs/design.md §10.4)."""
    t = np.asarray(signals["t"], dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ShapeError(f"t must have shape (N,) with N >= 2, got {t.shape}")
    n = t.size
    mode = np.rint(_array(signals, "mode", n)[:, 0]).astype(int)
    # each sample stands for the interval to the next one (the last for none)
    dt = np.append(np.diff(t), 0.0)
    Fb = _array(signals, "F_back", n)
    phases: dict[str, dict[str, Any]] = {}
    for m, name in enumerate(PHASES):
        mask = mode == m
        entry: dict[str, Any] = {
            "time": float(np.sum(dt[mask])),
            "force_back": asdict(_figures(Fb, dt, mask)),
            "force_foot": None,
        }
        if m in _SWING_SIGNAL:
            Ff = _array(signals, _SWING_SIGNAL[m], n)
            entry["force_foot"] = asdict(_figures(Ff, dt, mask))
        phases[name] = entry
    normal, ratio = [], []
    for foot in ("left", "right"):
        g = _array(signals, f"grf_{foot}", n)
        on = mode != (2 if foot == "left" else 1)
        if np.any(on):
            normal.append(float(np.min(g[on, 0])))
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.abs(g[on, 1]) / g[on, 0]
            r = r[np.isfinite(r)]
            if r.size:
                ratio.append(float(np.max(r)))
    ev = list(events or ())
    landing = [abs(float(e["landing_error"])) for e in ev if e.get("landing_error") is not None]
    delays = [abs(float(e["landing_delay"])) for e in ev if e.get("landing_delay") is not None]
    u = _array(signals, "u", n)
    saturated = None
    if valve_limit is not None and "u_cmd" in signals:
        u_cmd = _array(signals, "u_cmd", n)
        saturated = bool(np.any(np.abs(u_cmd) > valve_limit))
    tw = _array(signals, "tau_wearer", n)
    return WalkingMetrics(
        phases=phases,
        touch_downs=sum(1 for e in ev if e["kind"] == "touch-down"),
        lift_offs=sum(1 for e in ev if e["kind"] == "lift-off"),
        landing_error_max=max(landing) if landing else None,
        landing_delay_max=max(delays) if delays else None,
        impact_loss=float(sum(float(e["impact_loss"]) for e in ev)),
        normal_force_min=min(normal) if normal else None,
        friction_ratio_max=max(ratio) if ratio else None,
        drift_max=float(np.max(np.abs(_array(signals, "drift", n)))),
        tau_wearer_max=(float(np.max(np.abs(tw[:, 0]))), float(np.max(np.abs(tw[:, 1])))),
        u_max=float(np.max(np.abs(u))),
        saturated=saturated,
        status=status,
        duration=float(t[-1] - t[0]),
        samples=int(n),
        gait=_gait_info(parameters),
    )


def _gait_info(parameters: Mapping[str, Any] | None) -> dict | None:
    """The gait's source and adjustment (rad per joint) from a run's parameters."""
    plant = (parameters or {}).get("plant", {})
    if not isinstance(plant, Mapping) or "gait_source" not in plant:
        return None
    return {"source": plant["gait_source"], "adjustment": plant.get("gait_adjustment", {})}
