r"""The layer study: which control layer sets the interaction force, beyond the ideal plant
(docs/realistic_plant.md, docs/design.md §7-8).

**The ladder** (:func:`ladder`). Every controller set (FARC/FSMC x C1/C2/C3 x L1,
:data:`arc.controller_set.CONTROLLER_NAMES`) runs under seven plant conditions. Each rung but the
last adds *one* effect of the ``realistic`` presets to the ideal plant with ideal sensors; the
rungs are not cumulative:

============  =================================================================================
``ideal``     the paper's plant (``ideal`` hydraulics), ideal sensors
``valve``     + the servo-valve spool of ``realistic`` (``valve_bandwidth``, ``valve_damping``)
``friction``  + the cylinder friction of ``realistic`` (``coulomb_friction``, ``static_friction``,
              ``stribeck_velocity``, ``friction_smoothing_velocity``, ``viscous_friction``)
``leakage``   + the internal leakage of ``realistic`` (``internal_leakage``)
``air``       + the entrained air of ``realistic`` (``air_fraction``)
``sensors``   ideal hydraulics, ``realistic`` sensors (sim/model/sensors.py)
``all``       ``realistic`` hydraulics and ``realistic`` sensors together
============  =================================================================================

The scenario's own trajectories, payload and ``[plant]`` overrides apply in every rung; its
``[noise]``/``[sensors]`` tables are replaced by the rung's sensors.

**A clean run** completes and no valve sits at its limit for more than
:data:`SATURATION_FRACTION` (5 %) of the run (docs/design.md §7: a limit cycle is not a
success). A run that diverges is kept (its partial metrics) and marked ``diverged``; one that
completes saturated is marked ``saturated``.

**Which level sets the force** (:func:`layer_spreads`): per condition and axis, the spread of
L2[F] (max / min) across the middle levels under one high level, against the spread across the
high levels under one middle level. C1 runs with the paper's own high-level gains under FARC
(docs/design.md §5), so the spread between C2 and C3 (same high-level gains) is reported too.

**The spool bandwidth a controller set needs** (:func:`bandwidth_search`): bisection in
log(omega_v) on ``valve_bandwidth`` (ideal plant plus the spool, ``valve_damping`` of
``realistic``) between :data:`BANDWIDTH_RANGE` for the slowest spool at which the run is clean,
assuming one boundary (clean above, not clean below). Beside it, :func:`linear_bandwidth_estimate`:
the L1 loop of one cylinder linearised with the nominal model inverted exactly, discrete at
t_s with zero-order hold (docs/realistic_plant.md derives it):

.. math::

    L(z) = \Big(K_4 \frac{\beta_e}{\beta_{e,min}} + \frac{\Gamma_{3,\Delta} t_s}{z - 1}\Big)
        P(z), \qquad P(z) = \mathcal{Z}\Big\{\frac{1 - e^{-s t_s}}{s}
        \frac{\omega_v^2}{s (s^2 + 2\zeta_v\omega_v s + \omega_v^2)}\Big\}

(P(z) = t_s / (z - 1) without the spool); the estimate is the omega_v at which L's phase margin
vanishes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from arc.controller_set import CONTROLLER_NAMES, parse_controller_name
from exodyn.errors import ExodynError, ParameterError, SimulationError
from exodyn.hydraulics import HydraulicParams, load_hydraulic_params
from sim.model.sensors import SensorSuite, load_sensors
from sim.report import AXES, closed_form_prediction, controller_label, format_value, ranking_holds
from sim.runtime.shutdown import deferred_signals, interruptible_worker, workers_start_deaf

__all__ = [
    "BANDWIDTH_RANGE",
    "BANDWIDTH_STEPS",
    "CONDITIONS",
    "CONDITION_LABELS",
    "CLOSED_FORM_TOLERANCE",
    "EFFECT_FIELDS",
    "PAPER_RANKING",
    "SATURATION_FRACTION",
    "BandwidthSearch",
    "Condition",
    "LoopMargins",
    "RunRecord",
    "StudyCase",
    "bandwidth_search",
    "bisect_bandwidth",
    "gain_factor_for_valve",
    "l1_closed_loop_radius",
    "l1_loop_margins",
    "l1_loop_response",
    "ladder",
    "layer_spreads",
    "closed_form_ratios",
    "linear_bandwidth_estimate",
    "run_case",
    "run_cases",
    "run_study",
    "plot_study",
    "linear_summary",
    "StudyResult",
    "study_report",
    "study_table",
]

#: The paper's ranking in L2[F], smallest first (C2 < C3 < C1).
PAPER_RANKING: tuple[str, ...] = ("farc-c2-l1", "fsmc-c3-l1", "farc-c1-l1")
#: The rungs of the ladder, in order.
CONDITIONS: tuple[str, ...] = ("ideal", "valve", "friction", "leakage", "air", "sensors", "all")
CONDITION_LABELS: dict[str, str] = {
    "ideal": "ideal",
    "valve": "+ valve dynamics",
    "friction": "+ friction",
    "leakage": "+ leakage",
    "air": "+ entrained air",
    "sensors": "+ realistic sensors",
    "all": "all together",
}
#: The hydraulic parameters each single-effect rung takes from the ``realistic`` preset.
EFFECT_FIELDS: dict[str, tuple[str, ...]] = {
    "valve": ("valve_bandwidth", "valve_damping"),
    "friction": (
        "coulomb_friction",
        "static_friction",
        "stribeck_velocity",
        "friction_smoothing_velocity",
        "viscous_friction",
    ),
    "leakage": ("internal_leakage",),
    "air": ("air_fraction",),
}
#: A run whose valve sits at its limit for more than this fraction of its duration is
#: ``saturated`` (docs/design.md §7).
SATURATION_FRACTION = 0.05
#: A run whose L2[F] is within this fraction of the high level's closed form (x_e = x_m) has its
#: force set by the high level (docs/design.md §6).
CLOSED_FORM_TOLERANCE = 0.05
#: The spool bandwidths the bisection searches between, rad/s (2 pi 50 Hz, 2 pi 2 kHz).
BANDWIDTH_RANGE: tuple[float, float] = (2 * math.pi * 50.0, 2 * math.pi * 2000.0)
#: Bisection steps: the ratio of the final bracket is 40^(1/2^steps) (1.4 % for 8).
BANDWIDTH_STEPS = 8


# --------------------------------------------------------------------------------------------
# The ladder
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Condition:
    """One rung: the true plant's hydraulics and the sensors (the controllers keep the nominal,
    ideal model)."""

    name: str
    label: str
    hydraulics: HydraulicParams
    sensors: SensorSuite


def ladder(
    realistic: HydraulicParams | None = None,
    sensors: SensorSuite | None = None,
    ideal: HydraulicParams | None = None,
) -> tuple[Condition, ...]:
    """The seven rungs of :data:`CONDITIONS` (module doc), from the ``realistic`` hydraulics,
    the ``realistic`` sensors and the ``ideal`` hydraulics (the packaged presets by default)."""
    real_h = realistic if realistic is not None else load_hydraulic_params("realistic")
    real_s = sensors if sensors is not None else load_sensors("realistic")
    ideal_h = ideal if ideal is not None else load_hydraulic_params("ideal")
    exact = SensorSuite()
    rungs = [Condition("ideal", CONDITION_LABELS["ideal"], ideal_h, exact)]
    for name, names in EFFECT_FIELDS.items():
        hp = replace(ideal_h, **{k: getattr(real_h, k) for k in names})
        rungs.append(Condition(name, CONDITION_LABELS[name], hp, exact))
    rungs.append(Condition("sensors", CONDITION_LABELS["sensors"], ideal_h, real_s))
    rungs.append(Condition("all", CONDITION_LABELS["all"], real_h, real_s))
    return tuple(rungs)


# --------------------------------------------------------------------------------------------
# One run
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyCase:
    """One run of the study; picklable, so it can go to a worker process."""

    condition: str
    controller: str
    scenario: str
    interface: str
    hydraulics: HydraulicParams
    sensors: SensorSuite
    duration: float | None = None
    backend: str | None = None


@dataclass(frozen=True)
class RunRecord:
    """What came of one run, without its signals.

    Attributes:
        status: ``complete``, ``saturated`` (completed, a valve at its limit more than
            :data:`SATURATION_FRACTION` of the time), ``diverged`` or ``error`` (could not run).
        message: Why, for a status other than ``complete``.
        saturation_fraction: Largest time at the limit of the two valves over the run's
            duration (None without metrics).
        metrics: ``{"x": {"max", "final", "l2", "u_max"}, "y": {...}}`` (N, N, N, V) of the run
            (of the part computed for a diverged run); None when none could be computed.
        hydraulics: The run's hydraulic metrics (``low_pressure_time``, ...) when reported.
        duration: Simulated time reached, s.
        wall_time: s.
        closed_form: ``{"x": {"max", "final", "l2"}, "y": ...}`` (N) of the force the high
            level alone predicts with x_e = x_m (docs/design.md §6,
            :func:`sim.report.closed_form_prediction`) over the same samples.
    """

    status: str
    message: str = ""
    saturation_fraction: float | None = None
    metrics: dict[str, dict[str, float]] | None = None
    hydraulics: dict[str, Any] | None = None
    duration: float = 0.0
    wall_time: float = 0.0
    closed_form: dict[str, dict[str, float]] | None = None

    @property
    def clean(self) -> bool:
        """Completed without sitting at the valve limit (a limit cycle is not a success)."""
        return self.status == "complete"

    def as_dict(self) -> dict[str, Any]:
        """``{"status", "message", "saturated", "saturation_fraction", "x", "y", "hydraulics",
        "duration", "wall_time"}`` (``x``/``y`` None without metrics)."""
        m = self.metrics or {}
        return {
            "status": self.status,
            "message": self.message,
            "saturated": self.saturation_fraction is not None
            and self.saturation_fraction > SATURATION_FRACTION,
            "saturation_fraction": self.saturation_fraction,
            "x": m.get("x"),
            "y": m.get("y"),
            "hydraulics": self.hydraulics,
            "closed_form": self.closed_form,
            "duration": self.duration,
            "wall_time": self.wall_time,
        }


def _record(result: Any, status: str, message: str) -> RunRecord:
    metrics = hyd = frac = closed = None
    duration = 0.0
    if result is not None:
        try:
            closed = closed_form_prediction(result)
        except ExodynError:
            closed = None
        t = result.signals.get("t")
        duration = float(t[-1] - t[0]) if t is not None and len(t) else 0.0
        try:
            m = result.metrics(valve_limit=result.meta.get("valve_limit"))
        except ExodynError:
            m = None
        if m is not None:
            d = m.as_dict()
            metrics = {axis: d[axis] for axis in AXES}
            hyd = d.get("hydraulics")
            sat = [s for s in m.saturation_time if s is not None]
            if sat and m.duration > 0:
                frac = max(sat) / m.duration
    if status == "complete" and frac is not None and frac > SATURATION_FRACTION:
        status = "saturated"
        message = (
            f"a valve sits at its limit {100 * frac:.1f} % of the time (more than "
            f"{100 * SATURATION_FRACTION:g} %)"
        )
    wall = float(result.meta.get("wall_time", 0.0)) if result is not None else 0.0
    return RunRecord(status, message, frac, metrics, hyd, duration, wall, closed)


#: The study integrates with fixed-step RK4 (20 substeps per period) on every rung, the same
#: integrator on every rung whether the spool is modelled or not; its reported numbers were
#: obtained with it. (rk45 with the 600 Hz spool takes about 20 steps per 1 ms period, 1.5x the
#: plant evaluations of RK4-20, docs/design.md §6.)
STUDY_INTEGRATOR = "rk4"


def run_case(case: StudyCase) -> RunRecord:
    """Run one case and say what came of it; never raises for a run that fails."""
    from sim.api import simulate

    try:
        result = simulate(
            case.scenario,
            case.controller,
            case.interface,
            case.duration,
            backend=case.backend,
            hydraulics=case.hydraulics,
            sensors=case.sensors,
            integrator=STUDY_INTEGRATOR,
        )
    except SimulationError as exc:
        return _record(getattr(exc, "result", None), "diverged", str(exc))
    except ExodynError as exc:
        return RunRecord("error", str(exc))
    return _record(result, result.status, str(result.meta.get("message", "")))


def run_cases(
    cases: Sequence[StudyCase],
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
    runner: Callable[[StudyCase], RunRecord] = run_case,
) -> list[RunRecord]:
    """Run ``cases`` (in ``jobs`` worker processes when > 1), in order; ``progress(done, n)``
    after each."""
    return _map(runner, cases, jobs, progress)


def _map(fn: Callable, items: Sequence, jobs: int, progress: Callable | None) -> list:
    n = len(items)
    out: list = []
    if jobs <= 1 or n <= 1:
        for i, item in enumerate(items):
            out.append(fn(item))
            if progress is not None:
                progress(i + 1, n)
        return out
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(
        max_workers=min(jobs, n), mp_context=ctx, initializer=interruptible_worker
    )
    try:
        # the workers start with Ctrl-C blocked (sim.runtime.shutdown): none prints a traceback when a
        # terminal's Ctrl-C comes while it imports; a Ctrl-C during its run interrupts the run.
        # Here a Ctrl-C is held until every run is submitted (another thread may take it, and
        # one raised while a worker is being started leaves that worker without its data)
        with deferred_signals(), workers_start_deaf():
            futures = [pool.submit(fn, item) for item in items]
        for i, future in enumerate(futures):
            out.append(future.result())
            if progress is not None:
                progress(i + 1, n)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)  # no queued run starts after Ctrl-C
        raise
    pool.shutdown(wait=True)
    return out


# --------------------------------------------------------------------------------------------
# Spool bandwidth: bisection on the simulation, and the linear estimate
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BandwidthSearch:
    """The slowest clean spool of one controller set (rad/s).

    Attributes:
        controller: The controller set.
        lowest_clean: The slowest bandwidth found clean (None: not clean even at the top of the
            range).
        highest_failing: The fastest bandwidth found not clean (None: clean even at the bottom).
        evaluations: ``(bandwidth, status)`` of every run, in order.
    """

    controller: str
    lowest_clean: float | None
    highest_failing: float | None
    evaluations: tuple[tuple[float, str], ...] = field(default_factory=tuple)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict, bandwidths in rad/s and Hz."""
        hz = lambda w: None if w is None else w / (2 * math.pi)  # noqa: E731
        return {
            "controller": self.controller,
            "lowest_clean": self.lowest_clean,
            "lowest_clean_hz": hz(self.lowest_clean),
            "highest_failing": self.highest_failing,
            "highest_failing_hz": hz(self.highest_failing),
            "evaluations": [[w, s] for w, s in self.evaluations],
        }


def bisect_bandwidth(
    status_at: Callable[[float], str],
    controller: str = "",
    bounds: tuple[float, float] = BANDWIDTH_RANGE,
    steps: int = BANDWIDTH_STEPS,
) -> BandwidthSearch:
    """Bisection in log(omega_v) for the slowest bandwidth at which ``status_at(omega_v)`` is
    ``"complete"`` (a clean run), assuming clean above one boundary and not clean below it.

    Both ends are tried first: clean at the bottom gives ``highest_failing = None``, not clean
    at the top ``lowest_clean = None``; else ``steps`` halvings of the bracket follow."""
    lo, hi = float(bounds[0]), float(bounds[1])
    if not (0.0 < lo < hi and math.isfinite(hi)):
        raise ParameterError(f"bandwidth bounds must satisfy 0 < lo < hi, got {bounds}")
    evals: list[tuple[float, str]] = []

    def clean(w: float) -> bool:
        s = status_at(w)
        evals.append((w, s))
        return s == "complete"

    if not clean(hi):
        return BandwidthSearch(controller, None, hi, tuple(evals))
    if clean(lo):
        return BandwidthSearch(controller, lo, None, tuple(evals))
    for _ in range(int(steps)):
        mid = math.sqrt(lo * hi)
        if clean(mid):
            hi = mid
        else:
            lo = mid
    return BandwidthSearch(controller, hi, lo, tuple(evals))


@dataclass(frozen=True)
class _SearchJob:
    controller: str
    scenario: str
    interface: str
    hydraulics: HydraulicParams
    duration: float | None
    backend: str | None
    bounds: tuple[float, float]
    steps: int


def _search(job: _SearchJob) -> BandwidthSearch:
    def status_at(w: float) -> str:
        hp = replace(job.hydraulics, valve_bandwidth=w)
        case = StudyCase(
            "valve", job.controller, job.scenario, job.interface, hp, SensorSuite(),
            job.duration, job.backend,
        )  # fmt: skip
        return run_case(case).status

    return bisect_bandwidth(status_at, job.controller, job.bounds, job.steps)


def bandwidth_search(
    controllers: Sequence[str],
    scenario: str,
    interface: str,
    hydraulics: HydraulicParams,
    duration: float | None = None,
    backend: str | None = None,
    bounds: tuple[float, float] = BANDWIDTH_RANGE,
    steps: int = BANDWIDTH_STEPS,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[BandwidthSearch]:
    """:func:`bisect_bandwidth` on simulated runs for each controller set: ``hydraulics`` (the
    ideal plant with the spool's damping) with ``valve_bandwidth`` set, ideal sensors; one
    controller set per worker when ``jobs`` > 1."""
    items = [
        _SearchJob(c, scenario, interface, hydraulics, duration, backend, bounds, steps)
        for c in controllers
    ]
    return _map(_search, items, jobs, progress)


@dataclass(frozen=True)
class LoopMargins:
    """Crossover frequency (rad/s) and phase margin (rad) of the linear L1 loop."""

    crossover: float
    phase_margin: float

    @property
    def phase_margin_deg(self) -> float:
        return math.degrees(self.phase_margin)


def _loop_polynomials(
    K4: float,
    beta_ratio: float,
    Gamma3: float,
    dt: float,
    valve_bandwidth: float | None,
    valve_damping: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator (in z, highest power first) of L(z) = C(z) P(z)."""
    if valve_bandwidth is None or valve_bandwidth <= 0.0:
        num_p, den_p = np.array([dt]), np.array([1.0, -1.0])
    else:
        from scipy.signal import cont2discrete

        w, zeta = float(valve_bandwidth), float(valve_damping)
        numd, den_p, _ = cont2discrete(
            ([w * w], [1.0, 2.0 * zeta * w, w * w, 0.0]), dt, method="zoh"
        )
        num_p = np.trim_zeros(np.atleast_1d(np.squeeze(numd)), "f")
    # C(z) = K4 beta_ratio + Gamma3 dt / (z - 1) = (kp z - kp + Gamma3 dt) / (z - 1)
    kp = K4 * beta_ratio
    num_c, den_c = np.array([kp, Gamma3 * dt - kp]), np.array([1.0, -1.0])
    return np.polymul(num_c, num_p), np.polymul(den_c, den_p)


def l1_loop_response(
    omega: np.ndarray | float,
    K4: float,
    beta_ratio: float,
    Gamma3: float,
    dt: float,
    valve_bandwidth: float | None = None,
    valve_damping: float = 0.7,
) -> np.ndarray:
    """L(e^{j omega t_s}) of the linear L1 loop (module doc): proportional gain
    K4 beta_e/beta_emin (1/s), the Delta_4an adaptation Gamma3 (1/s²) as an integral updated
    after its use, the force integrator with zero-order hold behind the spool (omega_v, zeta_v)
    when given."""
    num, den = _loop_polynomials(K4, beta_ratio, Gamma3, dt, valve_bandwidth, valve_damping)
    z = np.exp(1j * np.atleast_1d(np.asarray(omega, dtype=float)) * dt)
    return np.polyval(num, z) / np.polyval(den, z)


def l1_closed_loop_radius(
    K4: float,
    beta_ratio: float,
    Gamma3: float,
    dt: float,
    valve_bandwidth: float | None = None,
    valve_damping: float = 0.7,
) -> float:
    """Largest |z| of the closed loop's poles (roots of den + num of L): < 1 is stable."""
    num, den = _loop_polynomials(K4, beta_ratio, Gamma3, dt, valve_bandwidth, valve_damping)
    return float(np.max(np.abs(np.roots(np.polyadd(den, num)))))


def l1_loop_margins(
    K4: float,
    beta_ratio: float,
    Gamma3: float,
    dt: float,
    valve_bandwidth: float | None = None,
    valve_damping: float = 0.7,
) -> LoopMargins:
    """Crossover (the first |L| = 1 from low frequency below the Nyquist frequency pi/t_s,
    refined by bisection) and phase margin pi + arg L there (arg unwrapped from low
    frequency, where L is a double integrator: arg = -pi)."""
    args = (K4, beta_ratio, Gamma3, dt, valve_bandwidth, valve_damping)
    nyq = math.pi / dt
    grid = np.geomspace(nyq * 1e-4, nyq * 0.999, 4000)
    resp = l1_loop_response(grid, *args)
    below = np.nonzero(np.abs(resp) < 1.0)[0]
    if below.size == 0 or below[0] == 0:
        raise ParameterError("the L1 loop has no gain crossover below the Nyquist frequency")
    i = int(below[0])
    a, b = grid[i - 1], grid[i]
    for _ in range(60):
        m = math.sqrt(a * b)
        if abs(l1_loop_response(m, *args)[0]) >= 1.0:
            a = m
        else:
            b = m
    wc = math.sqrt(a * b)
    phase = np.unwrap(np.angle(np.append(resp[:i], l1_loop_response(wc, *args))))
    return LoopMargins(wc, math.pi + float(phase[-1]))


def linear_bandwidth_estimate(
    K4: float,
    beta_ratio: float,
    Gamma3: float,
    dt: float,
    valve_damping: float = 0.7,
    bounds: tuple[float, float] = (1.0, 1e6),
) -> float:
    """The spool bandwidth omega_v (rad/s) below which the linear L1 loop is unstable (a
    closed-loop pole reaches |z| = 1: the phase margin vanishes); bisection in log(omega_v)."""
    lo, hi = bounds

    def stable(w: float) -> bool:
        return l1_closed_loop_radius(K4, beta_ratio, Gamma3, dt, w, valve_damping) < 1.0

    if not stable(hi):
        raise ParameterError("the L1 loop is unstable even with the fastest spool")
    if stable(lo):
        return lo
    for _ in range(60):
        m = math.sqrt(lo * hi)
        if stable(m):
            hi = m
        else:
            lo = m
    return math.sqrt(lo * hi)


def gain_factor_for_valve(
    valve_bandwidth: float,
    K4: float,
    beta_ratio: float,
    Gamma3: float,
    dt: float,
    valve_damping: float = 0.7,
    scale_gamma: bool = True,
) -> float | None:
    """The largest factor f <= 1 that keeps the linear L1 loop stable with a spool of
    ``valve_bandwidth``: on K4 (equivalently on beta_e/beta_emin, which enters as a product
    with it) with Gamma3 scaled by f² (the same loop shape, its bandwidth scaled by f) when
    ``scale_gamma``; else on Gamma3 alone with K4 kept (None when no f > 0 is stable)."""

    def stable(f: float) -> bool:
        k, g = (K4 * f, Gamma3 * f * f) if scale_gamma else (K4, Gamma3 * f)
        return l1_closed_loop_radius(k, beta_ratio, g, dt, valve_bandwidth, valve_damping) < 1.0

    if stable(1.0):
        return 1.0
    lo, hi = 1e-6, 1.0
    if not stable(lo):
        return None
    for _ in range(60):
        m = math.sqrt(lo * hi)
        if stable(m):
            lo = m
        else:
            hi = m
    return lo


# --------------------------------------------------------------------------------------------
# Analysis and report
# --------------------------------------------------------------------------------------------


def _l2(metrics: Mapping[str, Any], controller: str, axis: str, clean_only: bool) -> float | None:
    rec = metrics.get(controller)
    if not rec or rec.get(axis) is None:
        return None
    if clean_only and rec.get("status") != "complete":
        return None
    v = rec[axis].get("l2")
    return float(v) if v is not None and math.isfinite(v) and v > 0 else None


def _spread(values: Iterable[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    if len(vals) < 2:
        return None
    return max(vals) / min(vals)


def layer_spreads(condition_metrics: Mapping[str, Any], axis: str) -> dict[str, Any]:
    """Spreads of L2[F] (max / min over clean runs) on ``axis`` under one condition:
    ``{"middle": {high: spread over C1..C3}, "middle_c2_c3": {high: C2 vs C3},
    "high": {middle: spread over FARC, FSMC}}`` (None where fewer than two clean runs)."""
    highs = sorted({parse_controller_name(c)[0] for c in condition_metrics})
    mids = sorted({parse_controller_name(c)[1] for c in condition_metrics})
    name = {parse_controller_name(c)[:2]: c for c in condition_metrics}

    def l2(h: str, m: str) -> float | None:
        c = name.get((h, m))
        return None if c is None else _l2(condition_metrics, c, axis, True)

    return {
        "middle": {h: _spread(l2(h, m) for m in mids) for h in highs},
        "middle_c2_c3": {h: _spread(l2(h, m) for m in ("c2", "c3")) for h in highs},
        "high": {m: _spread(l2(h, m) for h in highs) for m in mids},
    }


def _mark(rec: Mapping[str, Any] | None) -> str:
    if rec is None:
        return " (missing)"
    return {"complete": "", "saturated": " (sat.)", "diverged": " (div.)"}.get(
        rec.get("status", ""), f" ({rec.get('status')})"
    )


def study_table(metrics: Mapping[str, Any], controllers: Sequence[str] | None = None) -> str:
    """Markdown tables of L2[F] (N) per controller (rows) and condition (columns), x then y;
    ``(sat.)`` marks a saturated run, ``(div.)`` a diverged one (L2 of the part computed)."""
    conds = [c for c in CONDITIONS if c in metrics] + [c for c in metrics if c not in CONDITIONS]
    ctrls = list(controllers or next(iter(metrics.values()), {}).keys())
    out = []
    for axis in AXES:
        out.append(f"L2[F] on the {axis} axis, N\n")
        out.append("| controller | " + " | ".join(CONDITION_LABELS.get(c, c) for c in conds) + " |")
        out.append("|---|" + "---|" * len(conds))
        for ctrl in ctrls:
            cells = []
            for cond in conds:
                rec = metrics[cond].get(ctrl)
                v = None if rec is None or rec.get(axis) is None else rec[axis].get("l2")
                cells.append(format_value(v) + _mark(rec))
            out.append(f"| {controller_label(ctrl)} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def _fmt_spread(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4g}x"


def closed_form_ratios(condition_metrics: Mapping[str, Any], axis: str) -> dict[str, float | None]:
    """L2[F] of each run over the L2[F] the high level alone predicts (x_e = x_m, docs/design.md §6) on ``axis``: 1 when the middle and low levels add nothing to the force."""
    out: dict[str, float | None] = {}
    for c, rec in condition_metrics.items():
        v = _l2(condition_metrics, c, axis, False)
        cf = (rec.get("closed_form") or {}).get(axis) or {}
        ref = cf.get("l2")
        out[c] = v / ref if v is not None and ref else None
    return out


def _bandwidth_by_level(bandwidths: Sequence[Mapping[str, Any]]) -> str:
    # which level the spool requirement depends on: max / min of the slowest clean spool over
    # the middle levels under one high level, and over the high levels under one middle level
    found = {
        parse_controller_name(b["controller"])[:2]: b["lowest_clean"]
        for b in bandwidths
        if b.get("lowest_clean") is not None
    }
    highs = sorted({h for h, _ in found})
    mids = sorted({m for _, m in found})
    by_mid = {h: _spread(found.get((h, m)) for m in mids) for h in highs}
    by_high = {m: _spread(found.get((h, m)) for h in highs) for m in mids}
    mid_hz = ", ".join(
        f"{m.upper()} "
        + "/".join(f"{found[(h, m)] / (2 * math.pi):.0f}" for h in highs if (h, m) in found)
        + " Hz"
        for m in mids
    )
    text = (
        "Spread of the slowest clean spool across middle levels: "
        + ", ".join(f"{h.upper()} {_fmt_spread(v)}" for h, v in by_mid.items())
        + "; across high levels: "
        + ", ".join(f"{m.upper()} {_fmt_spread(v)}" for m, v in by_high.items())
        + f" (by middle level, {'/'.join(h.upper() for h in highs)}: {mid_hz})."
    )
    mid_vals = [v for v in by_mid.values() if v is not None]
    high_vals = [v for v in by_high.values() if v is not None]
    if mid_vals and high_vals:
        which = "middle" if max(mid_vals) > max(high_vals) else "high"
        text += f" The spool the loops need depends on the **{which} level**."
    return text


def study_report(
    metrics: Mapping[str, Any],
    bandwidths: Sequence[Mapping[str, Any]] | None = None,
    linear: Mapping[str, Any] | None = None,
    settings: Mapping[str, Any] | None = None,
) -> str:
    """The report: from the numbers, which level sets the force under which condition, where
    the paper's ranking C2 < C3 < C1 holds or breaks, and the spool bandwidth each controller
    set needs beside the linear estimate."""
    lines = ["# Which control layer sets the interaction force", ""]
    if settings:
        lines.append(", ".join(f"{k} {v}" for k, v in settings.items() if v is not None) + ".")
        lines.append("")
    lines += [
        "Two measures, both from L2[F]. *Closed-form ratio*: a run's L2[F] over the L2[F] the "
        "high level alone predicts with x_e = x_m (docs/design.md §6) from the same human motion "
        f"and the run's own high-level gains; within {100 * CLOSED_FORM_TOLERANCE:g} % of 1 the "
        "high level sets the force, above it the middle and low levels add their tracking "
        "error. *Spread*: max / min of L2[F] over clean runs, across the middle levels under one "
        "high level (C1 runs with the paper's own high-level gains, so C2 vs C3, with the same "
        "gains, is the clean comparison) and across the high levels under one middle level. A "
        "run that is not clean (saturated or diverged) is left out and named.",
        "",
        "## Which level sets the force",
        "",
    ]
    for cond in [c for c in CONDITIONS if c in metrics]:
        cm = metrics[cond]
        bad = [f"{controller_label(c)} {r.get('status')}" for c, r in cm.items() if r.get("status") != "complete"]  # fmt: skip
        clean = [c for c, r in cm.items() if r.get("status") == "complete"]
        parts = []
        high_sets: set[str] = set(clean)
        excess: dict[str, float] = {}
        for axis in AXES:
            ratios = closed_form_ratios(cm, axis)
            for c in clean:
                r = ratios.get(c)
                if r is None:
                    high_sets.discard(c)
                elif abs(r - 1.0) > CLOSED_FORM_TOLERANCE:
                    high_sets.discard(c)
                    excess[c] = max(excess.get(c, 0.0), r)
            s = layer_spreads(cm, axis)
            parts.append(
                f"{axis}: L2[F] / closed form "
                + ", ".join(
                    f"{controller_label(c)} {ratios[c]:.4f}" for c in clean if ratios.get(c)
                )
                + "; spread across middle levels "
                + ", ".join(f"{h.upper()} {_fmt_spread(v)}" for h, v in s["middle"].items())
                + " (C2 vs C3: "
                + ", ".join(f"{h.upper()} {_fmt_spread(v)}" for h, v in s["middle_c2_c3"].items())
                + "), across high levels "
                + ", ".join(f"{m.upper()} {_fmt_spread(v)}" for m, v in s["high"].items())
            )
        if not clean:
            verdict = "no clean run"
        elif not excess and high_sets:
            verdict = "the **high level** sets the force of every clean run"
        else:
            verdict = (
                "the **high level** sets the force of "
                + (", ".join(controller_label(c) for c in clean if c in high_sets) or "none")
                + "; the **middle and low levels** add to "
                + ", ".join(f"{controller_label(c)} (up to {r:.3g}x)" for c, r in excess.items())
            )
        lines.append(f"- **{CONDITION_LABELS.get(cond, cond)}**: {verdict}.")
        lines += [f"  - {p}." for p in parts]
        if bad:
            lines.append(f"  - Not clean: {', '.join(bad)}.")
    lines += ["", "## The paper's ranking FARC+C2+L1 < FSMC+C3+L1 < FARC+C1+L1 (L2[F])", ""]
    for cond in [c for c in CONDITIONS if c in metrics]:
        cm = metrics[cond]
        items = []
        for axis in AXES:
            holds = ranking_holds(cm, axis, order=PAPER_RANKING)
            word = {True: "holds", False: "breaks", None: "cannot be checked"}[holds]
            dirty = [c for c in PAPER_RANKING if cm.get(c, {}).get("status") != "complete"]
            if dirty and holds is not None:
                word += " (not clean: " + ", ".join(controller_label(c) for c in dirty) + ")"
            nums = " < ".join(format_value(_l2(cm, c, axis, False)) for c in PAPER_RANKING)
            items.append(f"{axis} {word} ({nums} N)")
        lines.append(f"- {CONDITION_LABELS.get(cond, cond)}: " + "; ".join(items) + ".")
    if bandwidths:
        lines += [
            "",
            "## The slowest spool each controller set runs clean with",
            "",
            "Bisection on `valve_bandwidth` (ideal plant plus the spool, ideal sensors), clean = "
            f"complete and no valve at its limit more than {100 * SATURATION_FRACTION:g} % of "
            "the time.",
            "",
            "| controller | slowest clean (Hz) | fastest not clean (Hz) | linear estimate (Hz) "
            "| runs |",
            "|---|---|---|---|---|",
        ]
        lin_hz = None if not linear else linear.get("boundary_hz")
        for b in bandwidths:
            lc = b.get("lowest_clean_hz")
            hf = b.get("highest_failing_hz")
            lines.append(
                f"| {controller_label(b['controller'])} | "
                + ("none up to the top of the range" if lc is None else f"{lc:.0f}")
                + " | "
                + ("none down to the bottom of the range" if hf is None else f"{hf:.0f}")
                + " | "
                + ("n/a" if lin_hz is None else f"{lin_hz:.0f}")
                + f" | {len(b.get('evaluations', []))} |"
            )
        lines += ["", _bandwidth_by_level(bandwidths)]
    if linear:
        lines += ["", "## Linear estimate from the L1 loop", ""]
        lines.append(linear["text"])
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# The whole study
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyResult:
    """Everything the study computed.

    Attributes:
        metrics: ``{condition: {controller: RunRecord.as_dict()}}`` (the shape of metrics.json).
        bandwidths: One :meth:`BandwidthSearch.as_dict` per controller set (empty if skipped).
        linear: The linear estimate (:func:`linear_summary`).
        settings: Scenario, interface, duration, backend, bisection range and steps.
    """

    metrics: dict[str, dict[str, dict[str, Any]]]
    bandwidths: list[dict[str, Any]]
    linear: dict[str, Any]
    settings: dict[str, Any]

    def report(self) -> str:
        """The report (:func:`study_report`)."""
        return study_report(self.metrics, self.bandwidths, self.linear, self.settings)

    def table(self) -> str:
        """The L2[F] tables (:func:`study_table`)."""
        return study_table(self.metrics)


def linear_summary(
    K4: float,
    beta_ratio: float,
    Gamma3: float,
    dt: float,
    valve_damping: float,
    simulated: Sequence[Mapping[str, Any]] = (),
    valves_hz: Sequence[float] = (100.0, 250.0),
) -> dict[str, Any]:
    """The linear L1 loop's numbers and a paragraph saying them: margins without a spool, the
    stability boundary omega_v, the factor on K4 (Gamma3 by its square) and on Gamma3 alone
    for each valve of ``valves_hz``, and, from the slowest clean spool of the simulation
    (``simulated``), the factor the same scaling would need there (f = omega_valve /
    omega_clean: the boundary scales with the loop's bandwidth)."""
    m0 = l1_loop_margins(K4, beta_ratio, Gamma3, dt)
    est = linear_bandwidth_estimate(K4, beta_ratio, Gamma3, dt, valve_damping)
    approx = 2.0 * valve_damping * m0.crossover / m0.phase_margin
    factors = {}
    for hz in valves_hz:
        w = 2 * math.pi * hz
        factors[f"{hz:g}"] = {
            "K4": gain_factor_for_valve(w, K4, beta_ratio, Gamma3, dt, valve_damping, True),
            "Gamma3_alone": gain_factor_for_valve(
                w, K4, beta_ratio, Gamma3, dt, valve_damping, False
            ),
        }
    slowest = [b["lowest_clean"] for b in simulated if b.get("lowest_clean") is not None]
    worst = max(slowest) if slowest else None
    text = [
        f"The L1 loop of one cylinder, linearised with the nominal model inverted exactly "
        f"(K4 = {K4:g} 1/s, beta_e/beta_emin = {beta_ratio:g}, Gamma3 = {Gamma3:g} 1/s² on "
        f"Delta_4an, t_s = {dt:g} s, zero-order hold), crosses over at "
        f"{m0.crossover:.0f} rad/s with {m0.phase_margin_deg:.1f}° of phase margin without a "
        f"spool. A spool with zeta_v = {valve_damping:g} adds about 2 zeta_v omega/omega_v of "
        f"lag there, so the margin vanishes near omega_v = 2 zeta_v omega_c / PM = "
        f"{approx:.0f} rad/s ({approx / (2 * math.pi):.0f} Hz); the closed loop's poles reach "
        f"the unit circle at omega_v = {est:.0f} rad/s ({est / (2 * math.pi):.0f} Hz), the "
        f"linear estimate.",
    ]
    if worst is not None:
        text.append(
            f"The simulation needs a faster spool than the linear loop: the slowest clean spool "
            f"of the most demanding controller set is {worst / (2 * math.pi):.0f} Hz, "
            f"{worst / est:.2f} times the linear estimate (the linear model leaves out the valve "
            f"limit, the flow law's square root and the load's motion)."
        )
    for hz, f in factors.items():
        k = f["K4"]
        g = f["Gamma3_alone"]
        line = f"For a {hz} Hz valve: "
        if k is not None and k >= 1.0:
            line += "the linear loop is stable with the rule's gains"
        elif k is not None:
            line += (
                f"K4 (or, the same in the loop, beta_e/beta_emin) times {k:.2f} with Gamma3 "
                f"times {k * k:.2f} puts the linear boundary there"
            )
        else:
            line += "no scaling of K4 makes the linear loop stable"
        if g is None:
            line += "; Gamma3 alone cannot (the proportional part is unstable by itself)"
        elif g < 1.0:
            line += f"; Gamma3 alone would need a factor {g:.2g}"
        if worst is not None:
            f_sim = min(1.0, 2 * math.pi * float(hz) / worst)
            line += (
                f"; scaling the loop's bandwidth with the simulation's boundary instead suggests "
                f"K4 times {f_sim:.2f} with Gamma3 times {f_sim * f_sim:.2f} (an extrapolation: "
                f"check it with a run)"
            )
        text.append(line + ".")
    return {
        "K4": K4,
        "beta_ratio": beta_ratio,
        "Gamma3": Gamma3,
        "dt": dt,
        "valve_damping": valve_damping,
        "crossover": m0.crossover,
        "phase_margin_deg": m0.phase_margin_deg,
        "boundary_approx": approx,
        "boundary": est,
        "boundary_hz": est / (2 * math.pi),
        "simulated_slowest_clean": worst,
        "factors": factors,
        "text": " ".join(text),
    }


def run_study(
    scenario: str = "set1",
    interface: str = "cuff",
    duration: float | None = None,
    backend: str | None = None,
    controllers: Sequence[str] = CONTROLLER_NAMES,
    jobs: int = 1,
    bandwidth: bool = True,
    bounds: tuple[float, float] = BANDWIDTH_RANGE,
    steps: int = BANDWIDTH_STEPS,
    progress: Callable[[str, int, int], None] | None = None,
) -> StudyResult:
    """Run the ladder for every controller set, then (with ``bandwidth``) the spool-bandwidth
    bisection, and the linear estimate. ``progress(stage, done, total)`` after each run
    (stage ``"ladder"``) and each finished bisection (stage ``"bandwidth"``)."""
    from arc.gains import default_gains
    from exodyn.interface import load_interface_params
    from exodyn.leg import load_leg
    from sim.model.scenario import load_scenario

    sc = load_scenario(scenario)
    rungs = ladder()
    cases = [
        StudyCase(r.name, c, scenario, interface, r.hydraulics, r.sensors, duration, backend)
        for r in rungs
        for c in controllers
    ]
    ladder_progress = None if progress is None else (lambda k, n: progress("ladder", k, n))
    records = run_cases(cases, jobs, ladder_progress)
    metrics: dict[str, dict[str, dict[str, Any]]] = {r.name: {} for r in rungs}
    for case, rec in zip(cases, records, strict=True):
        metrics[case.condition][case.controller] = rec.as_dict()
    realistic = load_hydraulic_params("realistic")
    searches: list[dict[str, Any]] = []
    if bandwidth:
        valve_h = replace(load_hydraulic_params("ideal"), valve_damping=realistic.valve_damping)
        bw_progress = None if progress is None else (lambda k, n: progress("bandwidth", k, n))
        found = bandwidth_search(
            controllers, scenario, interface, valve_h, duration, backend, bounds, steps, jobs,
            bw_progress,
        )  # fmt: skip
        searches = [b.as_dict() for b in found]
    low = default_gains(load_leg(), load_interface_params(interface)).low
    linear = linear_summary(
        low.K4[0], low.beta_ratio, low.Gamma3[2], sc.dt, realistic.valve_damping, searches
    )
    settings = {
        "scenario": scenario,
        "interface": interface,
        "duration": duration if duration is not None else sc.duration,
        "backend": backend,
        "bandwidth_range_hz": [round(b / (2 * math.pi), 6) for b in bounds] if bandwidth else None,
        "bisection_steps": steps if bandwidth else None,
    }
    return StudyResult(metrics, searches, linear, settings)


def plot_study(metrics: Mapping[str, Any], path: Any) -> Any:
    """L2[F] per controller set (bars) and condition (groups), log scale, one panel per axis;
    a hatched bar is a saturated run, a cross above its bar a diverged one."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conds = [c for c in CONDITIONS if c in metrics]
    ctrls = list(next(iter(metrics.values()), {}).keys())
    fig, axes = plt.subplots(len(AXES), 1, figsize=(11, 7), sharex=True)
    width = 0.8 / max(1, len(ctrls))
    values = [
        v
        for cond in conds
        for rec in metrics[cond].values()
        for axis in AXES
        if (v := ((rec or {}).get(axis) or {}).get("l2")) is not None and v > 0 and math.isfinite(v)
    ]
    for ax, axis in zip(axes, AXES, strict=True):
        for j, ctrl in enumerate(ctrls):
            xs, ys, hatch, div = [], [], [], []
            for i, cond in enumerate(conds):
                rec = metrics[cond].get(ctrl) or {}
                v = (rec.get(axis) or {}).get("l2")
                if v is None or not (v > 0 and math.isfinite(v)):
                    continue
                xs.append(i + (j - (len(ctrls) - 1) / 2) * width)
                ys.append(v)
                hatch.append(rec.get("status") == "saturated")
                div.append(rec.get("status") == "diverged")
            bars = ax.bar(xs, ys, width, label=controller_label(ctrl), color=f"C{j}")
            for bar, h, d in zip(bars, hatch, div, strict=True):
                if h:
                    bar.set_hatch("//")
                if d:
                    ax.plot(bar.get_x() + bar.get_width() / 2, bar.get_height() * 1.5, "kx")
        ax.set_yscale("log")
        if values:
            ax.set_ylim(min(values) / 3.0, max(values) * 4.0)
        ax.set_ylabel(f"L2[F] {axis} (N)")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    axes[-1].set_xticks(range(len(conds)), [CONDITION_LABELS.get(c, c) for c in conds])
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].set_title(
        "L2[F] per controller set and plant condition (hatched: saturated, x: diverged)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
