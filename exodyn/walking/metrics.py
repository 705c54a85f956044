"""What a walking run reports (docs/design.md §10.4): per phase (double, left and right support)
and per stride the L2 norm and the peak of the back and swing-foot interaction forces, the
landing errors, the force spikes at the transitions, the energy drawn from the supply, the
phase estimate's disagreement with the true phase, valve saturation and the contact figures.

With a phase's samples k in P (the true contact mode) and the sample intervals dt_k (each
sample stands for the interval to the next one, the last for none):
L2[F] = sqrt(sum_P |F_k|² dt_k / sum_P dt_k) (N) and max_P |F_k| (N), |F| the Euclidean norm
of the (x, y) force. The swing foot is the right foot in left support and the left foot in
right support; double support has none (its ``force_foot`` figures are None).

Strides are delimited by the plant's touch-downs of the left foot (the true events): stride i
runs over [t_i, t_(i+1)) and holds the samples in it; the time before the first and after the
last left touch-down is in no stride.

Energy drawn from the supply (J, docs/design.md §10.4): E = integral of P_s Q_s dt summed over
the four cylinders, Q_s the flow from the supply port into the cylinder through its valve
(:func:`supply_flow`, the plant's own orifice law :func:`exodyn.hydraulics.orifice_flows`:
Q_s = Q1 = kq x_v s(P_s - P1) for x_v >= 0, Q_s = Q2 = -kq x_v s(P_s - P2) for x_v < 0, with
the spool position x_v, the command u without spool dynamics), from the logged P1, P2 and
x_v or u. Over a sample interval the trapezoid of the zero-order hold:
(Q_s(x_v,k, P_k) + Q_s(x_v,k+1, P_k+1)) / 2 dt_k with the spool, and with u held
(Q_s(u_k, P_k) + Q_s(u_k, P_k+1)) / 2 dt_k without it; a stride's energy is the cumulative
energy's difference between its ends (linear within a sample interval). A negative Q_s (a
chamber above P_s pushing oil back) counts negative.

Transition spikes: for each event at t_e, with k_0 the last sample before t_e, the change of
|F_back| and of the event foot's strap force |F_f| (the foot that lands or lifts: the swing
foot about the event) on the samples in [t_e, t_e + 50 ms] against their value at k_0: the
change of the largest magnitude, with its sign (N).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from ..config import from_mapping
from ..errors import NonFiniteError, ShapeError
from ..hydraulics import SATURATION_FRACTION, CylinderMount, HydraulicParams, orifice_flows

__all__ = [
    "PHASES",
    "SPIKE_WINDOW",
    "ForceFigures",
    "WalkingMetrics",
    "supply_energy",
    "supply_flow",
    "walking_metrics",
]

#: The phases, by contact mode 0, 1, 2.
PHASES: tuple[str, ...] = ("double", "left", "right")
#: The window after an event in which its force spike is sought, s.
SPIKE_WINDOW = 0.05
_SWING_SIGNAL = {1: "F_foot_right", 2: "F_foot_left"}


@dataclass(frozen=True)
class ForceFigures:
    """L2 (N) and peak (N) of an interaction force over a phase; None when the phase has no
    sample (or no such force: the swing foot in double support)."""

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


def supply_flow(valve: float, p1: float, p2: float, hydraulics: HydraulicParams) -> float:
    """Q_s, m³/s: the flow from the supply port into one cylinder through its valve at spool
    position ``valve`` (V) and chamber pressures p1, p2 (Pa): Q1 of
    :func:`exodyn.hydraulics.orifice_flows` for x_v >= 0 (supply to the cap side), Q2 for
    x_v < 0 (supply to the rod side) (docs/design.md §3)."""
    q1, q2 = orifice_flows(valve, p1, p2, hydraulics)
    return q1 if valve >= 0.0 else q2


def supply_energy(
    t: np.ndarray,
    p1: np.ndarray,
    p2: np.ndarray,
    valve: np.ndarray,
    hydraulics: HydraulicParams,
    held: bool,
) -> np.ndarray:
    """The cumulative energy drawn from the supply at each sample time, J (module docstring):
    E(t_0) = 0, E(t_k+1) = E(t_k) + P_s (sum_i Q_s,i(k) + Q_s,i(k+1)^-) / 2 dt_k over the
    cylinders i, with Q_s,i(k+1)^- at the valve of sample k (``held``: the command u held
    over the period) or of sample k + 1 (the spool's position x_v, continuous).

    Args:
        t: Sample times (N,), s. p1, p2: Chamber pressures (N, 4), Pa.
        valve: The command u (``held``) or the spool positions x_v (N, 4), V.
        hydraulics: The plant's hydraulic parameters (supply pressure, flow gain, ...).
    """
    n, m = p1.shape
    start = np.empty((n, m))
    end = np.empty((n - 1, m))
    for k in range(n):
        for i in range(m):
            start[k, i] = supply_flow(
                float(valve[k, i]), float(p1[k, i]), float(p2[k, i]), hydraulics
            )
    for k in range(n - 1):
        for i in range(m):
            x = float(valve[k, i]) if held else float(valve[k + 1, i])
            end[k, i] = supply_flow(x, float(p1[k + 1, i]), float(p2[k + 1, i]), hydraulics)
    flow = 0.5 * (start[:-1].sum(axis=1) + end.sum(axis=1))
    return np.concatenate([[0.0], np.cumsum(hydraulics.supply_pressure * flow * np.diff(t))])


@dataclass(frozen=True)
class WalkingMetrics:
    """Metrics of a walking run (metrics.json, docs/design.md §10.4).

    Attributes:
        phases: phase -> {"force_back": ForceFigures, "force_foot": ForceFigures (its l2 and
            max None in double support), "time": s spent in it}.
        touch_downs: number of touch-downs; lift_offs: number of lift-offs.
        landing_error_max: max |x_sole - x_human sole| at the touch-downs, m (None: none).
        landing_delay_max: max |t - t_human| of the touch-downs against the human's, s.
        impact_loss: total energy lost in the impacts, J.
        normal_force_min: smallest ground normal force of a welded foot, N.
        friction_ratio_max: largest |lambda_t| / lambda_n of a welded foot.
        drift_max: largest constraint residual, m or rad.
        tau_wearer_max: peak |tau| of the wearer's (back, swing foot) torques, N m.
        u_max: max |u|, V.
        saturated: the fraction of samples with any |u_cmd| above the valve limit exceeds
            :data:`exodyn.hydraulics.SATURATION_FRACTION` (None without u_cmd or a limit).
        status: the run's status; duration (s); samples.
        gait: the gait's source and, for the normative one, its adjustment (rad per joint).
        per_stride: per stride {"start", "end" (s), "double", "left", "right" (as
            ``phases``), "landing_error" (max |error| of the touch-downs in (start, end], m)}.
        landing_error: {"max", "mean" (of |error|, m), "touch_downs": [{"time", "foot",
            "error" (m, signed)}]}.
        transition_spikes: per event {"time", "kind", "foot", "force_back", "force_foot"}
            (N, module docstring; None without a sample before or after it).
        energy_per_stride: the energy drawn from the supply in each stride of ``per_stride``,
            J; supply_energy: over the whole run, J (None without the hydraulic parameters).
        phase_disagreement: {"fraction" (of the time mode_estimate != mode), "longest" (s),
            "intervals"}; None when the controller logs no mode_estimate.
        saturation_fraction: the fraction of samples with any |u_cmd| > the valve limit.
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
    per_stride: list[dict[str, Any]] | None = None
    landing_error: dict[str, Any] | None = None
    transition_spikes: list[dict[str, Any]] | None = None
    energy_per_stride: list[float] | None = None
    supply_energy: float | None = None
    phase_disagreement: dict[str, Any] | None = None
    saturation_fraction: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a plain dict (metrics.json)."""
        return asdict(self)

    def table(self) -> str:
        """A fixed-width text table: one row per phase, then the contact, stride, spike,
        energy, phase-estimate and saturation figures."""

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
        rows.append(self._stride_row())
        rows.append(self._control_row())
        if self.gait and self.gait.get("adjustment"):
            adj = ", ".join(f"{k} {v:.3f}" for k, v in self.gait["adjustment"].items())
            rows.append(f"gait: {self.gait['source']}, adjusted by at most {adj} rad")
        return "\n".join(rows)

    def _stride_row(self) -> str:
        strides = self.per_stride or []
        energy = self.energy_per_stride or []
        text = f"strides {len(strides)}"
        if energy:
            text += f", supply energy per stride {np.mean(energy):.1f} J (mean)"
        if self.supply_energy is not None:
            text += f", {self.supply_energy:.1f} J over the run"
        spikes = self.transition_spikes or []
        for key, label in (("force_back", "F_b"), ("force_foot", "F_f")):
            values = [abs(s[key]) for s in spikes if s[key] is not None]
            if values:
                text += f", max spike |d{label}| {max(values):.1f} N"
        return text

    def _control_row(self) -> str:
        d = self.phase_disagreement
        if d is None:
            text = "phase estimate: not logged"
        else:
            text = (
                f"phase estimate off {100 * d['fraction']:.2f} % of the time "
                f"({d['intervals']} intervals, longest {d['longest']:.3f} s)"
            )
        if self.saturation_fraction is not None:
            text += (
                f", valves saturated on {100 * self.saturation_fraction:.2f} % of the samples"
                f"{' (saturated)' if self.saturated else ''}"
            )
        return text


def _array(signals: Mapping[str, np.ndarray], name: str, n: int) -> np.ndarray:
    a = np.asarray(signals[name], dtype=float).reshape(n, -1)
    if not np.all(np.isfinite(a)):
        raise NonFiniteError(f"{name} must be finite for the metrics (a diverged run?)")
    return a


def _phase_table(
    signals: Mapping[str, np.ndarray], n: int, mode: np.ndarray, dt: np.ndarray, within: Any
) -> dict[str, dict[str, Any]]:
    """{phase: {"time", "force_back", "force_foot"}} over the samples where ``within``."""
    Fb = _array(signals, "F_back", n)
    phases: dict[str, dict[str, Any]] = {}
    for m, name in enumerate(PHASES):
        mask = (mode == m) & within
        foot = ForceFigures(None, None)
        if m in _SWING_SIGNAL:
            foot = _figures(_array(signals, _SWING_SIGNAL[m], n), dt, mask)
        phases[name] = {
            "time": float(np.sum(dt[mask])),
            "force_back": asdict(_figures(Fb, dt, mask)),
            "force_foot": asdict(foot),
        }
    return phases


def _hydraulics(parameters: Mapping[str, Any] | None) -> HydraulicParams | None:
    """The plant's hydraulic parameters from a run's recorded parameters (None without)."""
    plant = (parameters or {}).get("plant", {})
    data = plant.get("hydraulics") if isinstance(plant, Mapping) else None
    if not isinstance(data, Mapping):
        return None
    src = "the run's parameters"
    main = {k: v for k, v in data.items() if k not in ("knee", "hip")}
    params = from_mapping(HydraulicParams, main, src, "plant.hydraulics")
    mounts = {
        k: from_mapping(CylinderMount, data[k], src, f"plant.hydraulics.{k}")
        for k in ("knee", "hip")
        if k in data
    }
    return replace(params, **mounts)


def _spike(t: np.ndarray, mag: np.ndarray, te: float) -> float | None:
    """The change of ``mag`` of largest magnitude (signed) on [te, te + SPIKE_WINDOW] against
    its value at the last sample before te; None without both."""
    before = np.flatnonzero(t < te)
    after = np.flatnonzero((t >= te) & (t <= te + SPIKE_WINDOW))
    if before.size == 0 or after.size == 0:
        return None
    change = mag[after] - mag[before[-1]]
    return float(change[np.argmax(np.abs(change))])


def _runs(bad: np.ndarray, dt: np.ndarray) -> list[float]:
    """Durations (s) of the runs of consecutive True samples of ``bad`` (each sample its dt)."""
    out: list[float] = []
    k = 0
    while k < bad.size:
        if bad[k]:
            j = k
            while j < bad.size and bad[j]:
                j += 1
            out.append(float(np.sum(dt[k:j])))
            k = j
        else:
            k += 1
    return out


def _disagreement(
    signals: Mapping[str, np.ndarray], n: int, mode: np.ndarray, dt: np.ndarray
) -> dict[str, Any] | None:
    if "mode_estimate" not in signals:
        return None
    estimate = np.rint(_array(signals, "mode_estimate", n)[:, 0]).astype(int)
    bad = estimate != mode
    runs = _runs(bad, dt)
    total = float(np.sum(dt))
    return {
        "fraction": float(np.sum(dt[bad]) / total) if total > 0 else float(np.mean(bad)),
        "longest": max(runs) if runs else 0.0,
        "intervals": len(runs),
    }


def walking_metrics(
    signals: Mapping[str, np.ndarray],
    *,
    valve_limit: float | None = None,
    parameters: Mapping[str, Any] | None = None,
    status: str = "complete",
    events: Sequence[Mapping[str, Any]] | None = None,
) -> WalkingMetrics:
    """The metrics of a walking run from its signals and events (docs/design.md §10.4; the
    module docstring gives each figure's formula). ``parameters``: the run's recorded
    parameters (the plant's hydraulics give the supply energy, its gait the gait's entry)."""
    t = np.asarray(signals["t"], dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ShapeError(f"t must have shape (N,) with N >= 2, got {t.shape}")
    n = t.size
    mode = np.rint(_array(signals, "mode", n)[:, 0]).astype(int)
    # each sample stands for the interval to the next one (the last for none)
    dt = np.append(np.diff(t), 0.0)
    everywhere = np.ones(n, dtype=bool)
    phases = _phase_table(signals, n, mode, dt, everywhere)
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
    landings = [e for e in ev if e["kind"] == "touch-down" and e.get("landing_error") is not None]
    landing = [abs(float(e["landing_error"])) for e in landings]
    delays = [abs(float(e["landing_delay"])) for e in ev if e.get("landing_delay") is not None]
    u = _array(signals, "u", n)
    saturated, fraction = None, None
    if valve_limit is not None and "u_cmd" in signals:
        u_cmd = _array(signals, "u_cmd", n)
        fraction = float(np.mean(np.any(np.abs(u_cmd) > valve_limit, axis=1)))
        saturated = fraction > SATURATION_FRACTION
    tw = _array(signals, "tau_wearer", n)
    energy = _energy(signals, n, t, _hydraulics(parameters))
    bounds = [float(e["time"]) for e in ev if e["kind"] == "touch-down" and e["foot"] == "left"]
    strides = []
    for start, end in zip(bounds[:-1], bounds[1:], strict=True):
        inside = (t >= start) & (t < end)
        errors = [abs(float(e["landing_error"])) for e in landings if start < e["time"] <= end]
        strides.append(
            {
                "start": start,
                "end": end,
                **_phase_table(signals, n, mode, dt, inside),
                "landing_error": max(errors) if errors else None,
            }
        )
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
        per_stride=strides,
        landing_error={
            "max": max(landing) if landing else None,
            "mean": float(np.mean(landing)) if landing else None,
            "touch_downs": [
                {"time": float(e["time"]), "foot": e["foot"], "error": float(e["landing_error"])}
                for e in landings
            ],
        },
        transition_spikes=_spikes(signals, n, t, ev),
        energy_per_stride=(
            None
            if energy is None
            else [
                float(np.interp(b, t, energy) - np.interp(a, t, energy))
                for a, b in zip(bounds[:-1], bounds[1:], strict=True)
            ]
        ),
        supply_energy=None if energy is None else float(energy[-1]),
        phase_disagreement=_disagreement(signals, n, mode, dt),
        saturation_fraction=fraction,
    )


def _energy(
    signals: Mapping[str, np.ndarray], n: int, t: np.ndarray, hydraulics: HydraulicParams | None
) -> np.ndarray | None:
    """The cumulative supply energy at the sample times (J), None without the hydraulics."""
    if hydraulics is None or "P1" not in signals or "P2" not in signals:
        return None
    spool = "x_v" in signals and hydraulics.has_spool
    valve = _array(signals, "x_v" if spool else "u", n)
    p1, p2 = _array(signals, "P1", n), _array(signals, "P2", n)
    return supply_energy(t, p1, p2, valve, hydraulics, held=not spool)


def _spikes(
    signals: Mapping[str, np.ndarray], n: int, t: np.ndarray, events: list
) -> list[dict[str, Any]]:
    """Per event the spikes of |F_back| and of its foot's |F_f| (module docstring)."""
    back = np.linalg.norm(_array(signals, "F_back", n), axis=1)
    straps = {
        f: np.linalg.norm(_array(signals, f"F_foot_{f}", n), axis=1) for f in ("left", "right")
    }
    out = []
    for e in events:
        te = float(e["time"])
        out.append(
            {
                "time": te,
                "kind": e["kind"],
                "foot": e["foot"],
                "force_back": _spike(t, back, te),
                "force_foot": _spike(t, straps[e["foot"]], te) if e["foot"] in straps else None,
            }
        )
    return out


def _gait_info(parameters: Mapping[str, Any] | None) -> dict | None:
    """The gait's source and adjustment (rad per joint) from a run's parameters."""
    plant = (parameters or {}).get("plant", {})
    if not isinstance(plant, Mapping) or "gait_source" not in plant:
        return None
    return {"source": plant["gait_source"], "adjustment": plant.get("gait_adjustment", {})}
