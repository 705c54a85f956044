r"""Gain optimisation: CMA-ES over the design inputs of the gain rule of Eq. (34).

docs/design.md §9: the search space is the rule's design inputs, the bandwidths
:math:`\omega_{d1}, \omega_{d2}, \omega_{d3}` (rad/s) and damping ratios
:math:`\xi_{d1}, \xi_{d2}, \xi_{d3}`, in log space; the rule (:func:`arc.tune_gains`, through
:func:`arc.gains_file.gains_from_design`) turns each candidate into gains, so every candidate
keeps the structure the stability proof needs. The search coordinates are
:math:`[\ln\omega_{d1}, \ln(\omega_{d2}/\omega_{d1}), \ln(\omega_{d3}/\omega_{d2}),
\ln\xi_{d1}, \ln\xi_{d2}, \ln\xi_{d3}]` (:func:`to_search`), in a box (:func:`search_box`):
:math:`\omega_{d1}` and the damping ratios within the packaged inputs times [1/4, 4] and
[1/3, 3], and each bandwidth ratio in [5, 4 times its packaged value], so that every candidate
keeps the bandwidth ordering of Sec. 3.6 (inner >= 5 x middle >= 25 x outer).

Cost of a candidate, over the scenarios :math:`s = 1..S` (each run with the candidate's gains):

.. math::

    J = \frac{1}{S} \sum_s \frac{1}{2} \left(
        \frac{L_2[F_x]_s}{L_2[F_x]_s^\mathrm{rule}} + \frac{L_2[F_y]_s}{L_2[F_y]_s^\mathrm{rule}}
    \right),

relative to the same runs with the rule's packaged inputs (so the rule's own cost is 1). A run
that diverges or fails makes the cost :data:`DIVERGED_COST`; a valve at its limit for more than
5 % of a run adds :data:`SATURATED_PENALTY` (docs/design.md §7): penalised, never dropped.

Candidates are evaluated in parallel on :class:`sim.batch.engine.Engine` (one task per candidate, its
runs over every scenario). ``optimise`` writes, in its output folder: ``gains.toml`` (the best
design inputs, the format of ``arc/params/gains.toml``, read by
:func:`arc.gains_file.load_gains`), ``history.csv`` (every candidate, with its cost and status),
and ``convergence.png``. With the same seed a run repeats exactly.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arc.tuning import MIN_BANDWIDTH_RATIO
from exodyn.errors import ParameterError
from sim.batch.engine import Engine, TaskFailure
from sim.batch.tasks import (
    SATURATION_FRACTION,
    RunTask,
    check_batch_size,
    execute_all,
    task_scenario,
)
from sim.results.result import check_can_write
from sim.runtime.shutdown import deferred_signals

__all__ = [
    "DESIGN_NAMES",
    "DIVERGED_COST",
    "SATURATED_PENALTY",
    "OptimiseResult",
    "candidate_cost",
    "from_search",
    "optimise",
    "search_box",
    "to_search",
]

#: The searched design inputs of Eq. (34), in this order (rad/s, rad/s, rad/s, -, -, -).
DESIGN_NAMES: tuple[str, ...] = ("w_d1", "w_d2", "w_d3", "xi_d1", "xi_d2", "xi_d3")
#: Cost of a candidate with a diverged or failed run (the rule's cost is 1).
DIVERGED_COST: float = 1.0e3
#: Added to the cost of a candidate that saturates a valve (> 5 % of a run).
SATURATED_PENALTY: float = 1.0e2
#: Search box factors: w_d1 and each bandwidth ratio x [1/4, 4] (the ratios at least 5), damping
#: ratios x [1/3, 3], around the packaged inputs (:func:`search_box`).
BOX_FACTORS: tuple[float, ...] = (4.0, 4.0, 4.0, 3.0, 3.0, 3.0)


@dataclass(frozen=True)
class OptimiseResult:
    """The outcome: best design inputs and cost, the rule's, the history (pandas), files."""

    best_design: dict
    best_cost: float
    rule_cost: float
    reference: dict
    history: Any
    folder: Path
    evaluations: int
    wall_time: float
    engine: str

    @property
    def best_inputs(self) -> dict[str, float]:
        r = self.best_design["rule"]
        return dict(zip(DESIGN_NAMES, [*r["bandwidth"], *r["damping"]], strict=True))


def candidate_cost(
    rows: Sequence[dict], reference: dict[str, tuple[float, float]]
) -> tuple[float, str, str, bool]:
    """Cost (module docstring), worst status, messages and saturation of one candidate's runs.

    ``rows`` hold, per scenario, ``scenario``, ``status`` (:data:`sim.batch.tasks.STATUSES`),
    ``message``, ``saturated``, ``l2_x`` and ``l2_y`` (N); ``reference`` maps each scenario to
    the rule's (L2[F_x], L2[F_y]), N."""
    failed = [r for r in rows if r["status"] != "complete"]
    if failed:
        msg = "; ".join(f"{r['scenario']}: {r['status']}: {r['message']}" for r in failed)
        return DIVERGED_COST, failed[0]["status"], msg, False
    ratios = [
        0.5 * (r["l2_x"] / reference[r["scenario"]][0] + r["l2_y"] / reference[r["scenario"]][1])
        for r in rows
    ]
    cost = float(np.mean(ratios))
    if not math.isfinite(cost):
        return DIVERGED_COST, "error", "non-finite metrics", False
    if any(r["saturated"] for r in rows):
        sat = ", ".join(r["scenario"] for r in rows if r["saturated"])
        return (
            cost + SATURATED_PENALTY,
            "complete",
            f"valve saturated > {100 * SATURATION_FRACTION:g} % of the run: {sat}",
            True,
        )
    return cost, "complete", "", False


def _rows(records: Any, names: Sequence[str]) -> list[dict]:
    """The cost's rows of one candidate's records (one per scenario, in order)."""
    return [
        {
            "scenario": name,
            "status": r.status,
            "message": r.message,
            "saturated": r.saturated,
            "l2_x": r.metrics["l2_x"],
            "l2_y": r.metrics["l2_y"],
        }
        for name, r in zip(names, records, strict=True)
    ]


def _check_folder(folder: Path, force: bool) -> None:
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"{folder} exists and is not a folder")
    check_can_write(folder, "optimisation folder", inside=True)  # OutputFolderError: not writable
    if folder.is_dir() and any(folder.iterdir()) and not force:
        raise ParameterError(f"{folder} is not empty; choose a new folder (or force)")


def _tasks(
    design: dict,
    scenarios: Sequence[str],
    controller: str,
    interface: str,
    backend: str,
    duration: float | None,
) -> list[RunTask]:
    return [
        RunTask(
            s,
            controller,
            interface,
            duration=duration,
            backend=backend,
            design_inputs=design,
            label=f"scenario {s}",
        )
        for s in scenarios
    ]


def to_search(inputs: Sequence[float]) -> np.ndarray:
    """Search coordinates of the design inputs (w_d1, w_d2, w_d3, xi_d1, xi_d2, xi_d3):
    [ln w_d1, ln(w_d2/w_d1), ln(w_d3/w_d2), ln xi_d1, ln xi_d2, ln xi_d3]."""
    v = np.asarray(inputs, dtype=float)
    return np.log(np.array([v[0], v[1] / v[0], v[2] / v[1], *v[3:]]))


def from_search(z: Sequence[float]) -> np.ndarray:
    """The design inputs (w_d1, w_d2, w_d3, xi_d1, xi_d2, xi_d3) of search coordinates."""
    e = np.exp(np.asarray(z, dtype=float))
    return np.array([e[0], e[0] * e[1], e[0] * e[1] * e[2], *e[3:]])


def search_box(inputs: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the search coordinates (module docstring): w_d1 and the damping ratios within
    the packaged values x [1/4, 4] and x [1/3, 3]; each bandwidth ratio in [5, 4 x its packaged
    value] (Sec. 3.6 asks for w_d3 >= 5 w_d2 and w_d2 >= 5 w_d1)."""
    z0 = to_search(inputs)
    f = np.log(np.array(BOX_FACTORS))
    lo, hi = z0 - f, z0 + f
    floor = math.log(MIN_BANDWIDTH_RATIO)
    lo[1:3] = np.minimum(floor, z0[1:3])
    hi[1:3] = np.maximum(z0[1:3], floor) + f[1:3]
    return lo, hi


def _candidate(base: dict, inputs: Sequence[float]) -> dict:
    from arc.gains_file import with_rule

    v = [float(x) for x in inputs]
    return with_rule(base, bandwidth=v[:3], damping=v[3:])


def optimise(
    scenarios: Sequence[str],
    controller: str,
    budget: int,
    out: str | Path,
    *,
    duration: float | None = None,
    interface: str = "paper",
    workers: int | None = None,
    scheduler: str | None = None,
    seed: int = 0,
    backend: str | None = None,
    sigma0: float = 0.3,
    popsize: int | None = None,
    quiet: bool = False,
    force: bool = False,
    file: Any = None,
    dashboard: bool = False,
) -> OptimiseResult:
    """Search the design inputs of Eq. (34) with CMA-ES (module docstring).

    ``history.csv`` is written as each generation's candidates finish; on Ctrl-C or SIGTERM the
    best design inputs found so far are written to ``gains.toml`` with a header saying the
    search was interrupted (and after how many candidates), then the interruption goes on.

    Args:
        scenarios: Scenario names or files (the cost is the mean over them); each once.
        controller: Controller set, e.g. ``"farc-c2-l1"``.
        budget: Candidates evaluated (the rule's reference runs are not counted): whole
            CMA-ES generations of ``popsize``, the last one cut to what the budget leaves.
        out: Output folder (new or empty unless ``force``).
        duration: Run duration, s (default: each scenario's).
        interface: Interface preset.
        workers, scheduler, dashboard: The engine (:class:`sim.batch.engine.Engine`).
        seed: Seed of CMA-ES (the same seed repeats the search).
        backend: Simulation backend (default: :func:`sim.backends.default_backend`).
        sigma0: Initial step size in log space (0.3: about 35 %).
        popsize: Candidates per generation (default: CMA-ES's 4 + 3 ln 6 = 9, at most budget).
    """
    import cma

    from arc.controller_set import parse_controller_name
    from arc.gains_file import design_inputs
    from exodyn.interface import INTERFACE_PRESETS
    from sim.backends import default_backend
    from sim.model.scenario import scenario_path

    t0 = time.perf_counter()
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 2:
        raise ParameterError(f"budget = {budget!r} must be an integer >= 2 (candidates)")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed = {seed!r} must be an integer >= 0")
    if not scenarios:
        raise ParameterError("optimise needs at least one scenario")
    names = [str(s) for s in scenarios]
    files = [scenario_path(s).resolve() for s in names]
    twice = [n for n, f in zip(names, files, strict=True) if files.count(f) > 1]
    if twice:
        raise ParameterError(
            f"a scenario is given twice ({', '.join(twice)}: the same file); give each once"
        )
    parse_controller_name(controller)
    if interface not in INTERFACE_PRESETS:
        raise ParameterError(f"interface = {interface!r}; allowed: {', '.join(INTERFACE_PRESETS)}")
    if not (math.isfinite(sigma0) and sigma0 > 0):
        raise ParameterError(f"sigma0 = {sigma0!r} must be > 0")
    folder = Path(out)
    _check_folder(folder, force)
    backend = backend or default_backend()
    probe = _tasks({}, names, controller, interface, backend, duration)
    loaded = {t.scenario: task_scenario(t) for t in probe}  # validated, with the duration
    longest = max(sc.duration for sc in loaded.values())
    check_batch_size((budget + 1) * len(names), longest, backend, f"optimise --budget {budget}")
    gains_files = {name: sc.gains for name, sc in loaded.items()}
    if len(set(gains_files.values())) > 1:
        named = ", ".join(f"{n}: {g or 'default'}" for n, g in gains_files.items())
        raise ParameterError(
            f"the scenarios name different gains files ({named}); one search needs one set of "
            f"design inputs: optimise them separately"
        )
    # the candidates replace the rule's bandwidths and damping ratios of the scenarios' gains
    # file (the packaged one when they name none); its other tables ([c1], ...) are kept
    base = design_inputs(next(iter(gains_files.values())))
    rule = base["rule"]
    inputs0 = np.array([*rule["bandwidth"], *rule["damping"]], dtype=float)
    x0 = to_search(inputs0)
    lo, hi = search_box(inputs0)
    width = float(np.max(hi - lo))
    if sigma0 > width:
        raise ParameterError(
            f"sigma0 = {sigma0!r} is wider than the search box (its widest side is {width:.3g} "
            f"in log space); allowed (0, {width:.3g}]"
        )
    if popsize is not None and popsize > budget:
        raise ParameterError(
            f"popsize = {popsize!r} candidates per generation is more than the budget "
            f"({budget} candidates); allowed [2, {budget}]"
        )
    pop = popsize if popsize is not None else 4 + int(3 * math.log(len(x0)))
    pop = max(2, min(int(pop), budget))
    es = cma.CMAEvolutionStrategy(
        x0.tolist(),
        float(sigma0),
        {
            "seed": seed + 1,  # cma treats seed 0 as "from the clock"
            "popsize": pop,
            "bounds": [lo.tolist(), hi.tolist()],
            "verbose": -9,
        },
    )
    run = _Search(folder, names, controller, interface, backend, duration, base, seed, budget, pop)
    engine = Engine(workers, scheduler, dashboard=dashboard)
    with engine:  # started first: nothing is written for a search that cannot start
        folder.mkdir(parents=True, exist_ok=True)
        try:
            run.search(engine, es, inputs0, quiet, file)
        except KeyboardInterrupt:
            with deferred_signals():  # the best so far is saved whole before the exit
                run.save(interrupted=True)
            raise
    history = run.save(interrupted=False)
    best_i = int(history["cost"].idxmin())
    return OptimiseResult(
        best_design=run.best_design(history),
        best_cost=float(history["cost"].iloc[best_i]),
        rule_cost=float(history["cost"].iloc[0]),
        reference=run.reference,
        history=history,
        folder=folder,
        evaluations=len(history) - 1,
        wall_time=time.perf_counter() - t0,
        engine=engine.description,
    )


class _Search:
    """The state of one search: its records so far, and the files written from them."""

    def __init__(
        self,
        folder: Path,
        names: list[str],
        controller: str,
        interface: str,
        backend: str,
        duration: float | None,
        base: dict,
        seed: int,
        budget: int,
        pop: int,
    ) -> None:
        self.folder, self.names, self.controller = folder, names, controller
        self.interface, self.backend, self.duration = interface, backend, duration
        self.base, self.seed, self.budget, self.pop = base, seed, budget, pop
        self.records: list[dict] = []
        self.reference: dict[str, tuple[float, float]] = {}

    def tasks(self, design: dict) -> list[RunTask]:
        return _tasks(
            design, self.names, self.controller, self.interface, self.backend, self.duration
        )

    def search(self, engine: Engine, es: Any, inputs0: np.ndarray, quiet: bool, file: Any) -> None:
        from tqdm import tqdm

        ((_, ref),) = list(engine.map(execute_all, [self.tasks(self.base)]))
        if isinstance(ref, TaskFailure):
            raise ParameterError(f"the rule's reference runs failed: {ref.message}")
        ref_rows = _rows(ref, self.names)
        bad = [r for r in ref_rows if r["status"] != "complete"]
        if bad:
            raise ParameterError(
                "the rule's own gains do not complete "
                + "; ".join(f"{r['scenario']}: {r['status']}: {r['message']}" for r in bad)
                + ": no reference for the cost"
            )
        self.reference = {r["scenario"]: (r["l2_x"], r["l2_y"]) for r in ref_rows}
        self.records.append(
            _record(0, 0, inputs0, *candidate_cost(ref_rows, self.reference), "rule")
        )
        self.save_history()
        bar = tqdm(total=self.budget, desc="optimise", unit="cand", disable=quiet, file=file)
        try:
            g = 0
            while len(self.records) - 1 < self.budget:
                g += 1
                zs = es.ask()
                # the last generation is cut to the budget left; it is not told (the end)
                left = self.budget - (len(self.records) - 1)
                n = min(len(zs), left)
                designs = [_candidate(self.base, from_search(z)) for z in zs[:n]]
                found: list[tuple] = [(DIVERGED_COST, "error", "not evaluated", False)] * n
                for i, records in engine.map(execute_all, [self.tasks(d) for d in designs]):
                    if isinstance(records, TaskFailure):
                        found[i] = (DIVERGED_COST, "error", records.message, False)
                    elif any(r.status == "interrupted" for r in records):
                        continue  # the engine raises the interruption next (Ctrl-C, SIGTERM)
                    else:
                        found[i] = candidate_cost(_rows(records, self.names), self.reference)
                    bar.update(1)
                if n == len(zs):
                    es.tell(zs, [f[0] for f in found])
                for i in range(n):
                    self.records.append(
                        _record(len(self.records), g, from_search(zs[i]), *found[i], "cma-es")
                    )
                self.save_history()
                bar.set_postfix(best=min(r["cost"] for r in self.records), refresh=False)
        finally:
            bar.close()

    def history(self) -> Any:
        import pandas as pd

        history = pd.DataFrame(self.records)
        history["best_so_far"] = history["cost"].cummin()
        return history

    def save_history(self) -> None:
        from sim.batch.files import atomic_write

        history = self.history()
        atomic_write(self.folder / "history.csv", lambda p: history.to_csv(p, index=False))

    def best_design(self, history: Any) -> dict:
        best_i = int(history["cost"].idxmin())
        if best_i == 0:
            return self.base
        best = history.iloc[best_i]
        return _candidate(self.base, [best[n] for n in DESIGN_NAMES])

    def save(self, interrupted: bool) -> Any:
        """history.csv, gains.toml (the best so far) and convergence.png; the history."""
        from arc.gains_file import save_gains

        if not self.records:  # interrupted during the reference runs: nothing to keep
            return None
        self.save_history()
        history = self.history()
        best = history.iloc[int(history["cost"].idxmin())]
        done = len(self.records) - 1
        state = (
            f"INTERRUPTED after {done} of {self.budget} candidate(s): the best found so far.\n"
            if interrupted
            else ""
        )
        header = (
            f"{state}Design inputs of the gain rule of Eq. (34) found by exodyn optimise (CMA-ES, "
            f"seed {self.seed},\nbudget {self.budget}, generations of {self.pop}) for "
            f"{self.controller} on {', '.join(self.names)},\ninterface {self.interface}, "
            f"duration {self.duration if self.duration is not None else 'of each scenario'} s, "
            f"backend {self.backend}.\nCost (mean L2[F] relative to the rule's packaged inputs): "
            f"{best['cost']:.6g}; the rule's: {self.records[0]['cost']:.6g}.\n"
            f"Read by arc.gains_file.load_gains (exodyn simulate --gains)."
        )
        save_gains(self.folder / "gains.toml", copy.deepcopy(self.best_design(history)), header)
        _convergence_figure(history, self.folder / "convergence.png", self.controller)
        return history


def _record(
    n: int,
    g: int,
    v: Sequence[float],
    cost: float,
    status: str,
    msg: str,
    saturated: bool,
    kind: str,
) -> dict:
    return {
        "evaluation": n,
        "generation": g,
        "kind": kind,
        **{name: float(x) for name, x in zip(DESIGN_NAMES, v, strict=True)},
        "cost": float(cost),
        "status": status,
        "saturated": bool(saturated),
        "message": msg,
    }


def _convergence_figure(history: Any, path: Path, controller: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.subplots()
    cand = history[history["kind"] != "rule"]
    ok = (cand["status"] == "complete") & ~cand["saturated"].astype(bool)
    ax.semilogy(cand["evaluation"][ok], cand["cost"][ok], ".", label="candidate")
    if (~ok).any():
        ax.semilogy(cand["evaluation"][~ok], cand["cost"][~ok], "x", label="penalised")
    ax.semilogy(history["evaluation"], history["best_so_far"], "-", label="best so far")
    ax.axhline(history["cost"].iloc[0], color="k", lw=0.8, ls="--", label="rule's gains")
    ax.set_xlabel("candidate")
    ax.set_ylabel("cost (L2[F] relative to the rule's)")
    ax.set_title(f"CMA-ES over the design inputs of Eq. (34), {controller}")
    ax.legend(fontsize="small")
    ax.grid(True, which="both", alpha=0.3)
    fig.savefig(path, dpi=90)
