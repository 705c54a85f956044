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
from sim.batch.sweep import RunTask, run_chunk, scenario_definition
from sim.results.result import check_can_write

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
) -> tuple[float, str, str]:
    """Cost (module docstring), worst status and messages of one candidate's runs.

    ``rows`` are :func:`sim.batch.sweep.execute_run` rows with a ``scenario`` key; ``reference`` maps
    each scenario to the rule's (L2[F_x], L2[F_y]), N."""
    failed = [r for r in rows if r["status"] != "complete"]
    if failed:
        msg = "; ".join(f"{r['scenario']}: {r['status']}: {r['message']}" for r in failed)
        return DIVERGED_COST, failed[0]["status"], msg
    ratios = [
        0.5 * (r["l2_x"] / reference[r["scenario"]][0] + r["l2_y"] / reference[r["scenario"]][1])
        for r in rows
    ]
    cost = float(np.mean(ratios))
    if not math.isfinite(cost):
        return DIVERGED_COST, "error", "non-finite metrics"
    if any(r["saturated"] for r in rows):
        sat = ", ".join(r["scenario"] for r in rows if r["saturated"])
        return cost + SATURATED_PENALTY, "saturated", f"valve saturated > 5 % of the run: {sat}"
    return cost, "complete", ""


def _check_folder(folder: Path, force: bool) -> None:
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"{folder} exists and is not a folder")
    check_can_write(folder, "optimisation folder", inside=True)  # OutputFolderError: not writable
    if folder.is_dir() and any(folder.iterdir()) and not force:
        raise ParameterError(f"{folder} is not empty; choose a new folder (or force)")


def _tasks(
    design: dict,
    definitions: dict[str, dict],
    controller: str,
    interface: str,
    backend: str,
) -> list[RunTask]:
    return [
        RunTask(
            point=0,
            controller=controller,
            definition=definition,
            interface=interface,
            backend=backend,
            design_inputs=design,
            values={"scenario": name},
            label=f"scenario {name}",
        )
        for name, definition in definitions.items()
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
) -> OptimiseResult:
    """Search the design inputs of Eq. (34) with CMA-ES (module docstring).

    Args:
        scenarios: Scenario names or files (the cost is the mean over them).
        controller: Controller set, e.g. ``"farc-c2-l1"``.
        budget: Maximum number of candidates evaluated (whole CMA-ES generations; the rule's
            reference runs are not counted).
        out: Output folder (new or empty unless ``force``).
        duration: Run duration, s (default: each scenario's).
        interface: Interface preset.
        workers, scheduler: The engine (:class:`sim.batch.engine.Engine`).
        seed: Seed of CMA-ES (the same seed repeats the search).
        backend: Simulation backend (default: :func:`sim.backends.default_backend`).
        sigma0: Initial step size in log space (0.3: about 35 %).
        popsize: Candidates per generation (default: CMA-ES's 4 + 3 ln 6 = 9, at most budget).
    """
    import cma
    import pandas as pd
    from tqdm import tqdm

    from arc.controller_set import parse_controller_name
    from arc.gains_file import design_inputs, save_gains
    from exodyn.interface import INTERFACE_PRESETS
    from sim.backends import default_backend

    t0 = time.perf_counter()
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 2:
        raise ParameterError(f"budget = {budget!r} must be an integer >= 2 (candidates)")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed = {seed!r} must be an integer >= 0")
    if not scenarios:
        raise ParameterError("optimise needs at least one scenario")
    if len(set(scenarios)) != len(scenarios):
        raise ParameterError(f"a scenario is named twice: {list(scenarios)}")
    parse_controller_name(controller)
    if interface not in INTERFACE_PRESETS:
        raise ParameterError(f"interface = {interface!r}; allowed: {', '.join(INTERFACE_PRESETS)}")
    if not (math.isfinite(sigma0) and sigma0 > 0):
        raise ParameterError(f"sigma0 = {sigma0!r} must be > 0")
    folder = Path(out)
    _check_folder(folder, force)
    backend = backend or default_backend()
    definitions = {}
    for s in scenarios:
        definition, _ = scenario_definition(s, Path.cwd())
        if duration is not None:
            definition["duration"] = float(duration)
        definitions[str(s)] = definition
    from sim.batch.sweep import scenario_from_definition

    gains_files = {
        name: scenario_from_definition(definition, f"scenario {name}").gains  # validated
        for name, definition in definitions.items()
    }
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
    generations = budget // pop
    records: list[dict] = []
    bar = tqdm(total=generations * pop, desc="optimise", unit="cand", disable=quiet, file=file)
    engine = Engine(workers, scheduler)
    try:
        with engine:
            ((_, ref_rows),) = list(
                engine.map(run_chunk, [_tasks(base, definitions, controller, interface, backend)])
            )
            if isinstance(ref_rows, TaskFailure):
                raise ParameterError(f"the rule's reference runs failed: {ref_rows.message}")
            ref_rows = [{**r, "scenario": r["scenario"]} for r in ref_rows]
            bad = [r for r in ref_rows if r["status"] != "complete"]
            if bad:
                raise ParameterError(
                    "the rule's own gains do not complete "
                    + "; ".join(f"{r['scenario']}: {r['status']}: {r['message']}" for r in bad)
                    + ": no reference for the cost"
                )
            reference = {r["scenario"]: (r["l2_x"], r["l2_y"]) for r in ref_rows}
            cost, status, msg = candidate_cost(ref_rows, reference)
            records.append(_record(0, 0, inputs0, cost, status, msg, "rule"))
            for g in range(1, generations + 1):
                zs = es.ask()
                designs = [_candidate(base, from_search(z)) for z in zs]
                tasks = [_tasks(d, definitions, controller, interface, backend) for d in designs]
                costs = [math.nan] * len(zs)
                found: list[tuple[str, str]] = [("", "")] * len(zs)
                for i, rows in engine.map(run_chunk, tasks):
                    if isinstance(rows, TaskFailure):
                        costs[i], found[i] = DIVERGED_COST, ("error", rows.message)
                    else:
                        c, s, m = candidate_cost(rows, reference)
                        costs[i], found[i] = c, (s, m)
                    bar.update(1)
                es.tell(zs, costs)
                for i, z in enumerate(zs):
                    records.append(
                        _record(len(records), g, from_search(z), costs[i], *found[i], "cma-es")
                    )
                bar.set_postfix(best=min(r["cost"] for r in records), refresh=False)
    finally:
        bar.close()
    history = pd.DataFrame(records)
    history["best_so_far"] = history["cost"].cummin()
    best_i = int(history["cost"].idxmin())
    best = history.iloc[best_i]
    best_design = base if best_i == 0 else _candidate(base, [best[n] for n in DESIGN_NAMES])
    folder.mkdir(parents=True, exist_ok=True)
    history.to_csv(folder / "history.csv", index=False)
    header = (
        f"Design inputs of the gain rule of Eq. (34) found by exodyn optimise (CMA-ES, seed {seed},\n"
        f"budget {budget}, {generations} generation(s) of {pop}) for {controller} on "
        f"{', '.join(definitions)},\ninterface {interface}, duration "
        f"{duration if duration is not None else 'of each scenario'} s, backend {backend}.\n"
        f"Cost (mean L2[F] relative to the rule's packaged inputs): {best['cost']:.6g}; the rule's: "
        f"{records[0]['cost']:.6g}.\nRead by arc.gains_file.load_gains (exodyn simulate --gains)."
    )
    save_gains(folder / "gains.toml", copy.deepcopy(best_design), header)
    _convergence_figure(history, folder / "convergence.png", controller)
    return OptimiseResult(
        best_design=best_design,
        best_cost=float(best["cost"]),
        rule_cost=float(records[0]["cost"]),
        reference=reference,
        history=history,
        folder=folder,
        evaluations=len(records) - 1,
        wall_time=time.perf_counter() - t0,
        engine=engine.description,
    )


def _record(
    n: int, g: int, v: Sequence[float], cost: float, status: str, msg: str, kind: str
) -> dict:
    return {
        "evaluation": n,
        "generation": g,
        "kind": kind,
        **{name: float(x) for name, x in zip(DESIGN_NAMES, v, strict=True)},
        "cost": float(cost),
        "status": status,
        "message": msg,
    }


def _convergence_figure(history: Any, path: Path, controller: str) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.subplots()
    cand = history[history["kind"] != "rule"]
    ok = cand["status"] == "complete"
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
