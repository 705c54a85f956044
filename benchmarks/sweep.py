"""Sweep throughput and engine overhead: ``python -m benchmarks.sweep [--quick] [--out DIR]``.

The same runs (Set 1, FARC+C2+L1 and FSMC+C3+L1 over a grid of the wearer's frequency, native
backend) are timed six ways, in one process, side by side:

1. ``back to back``: :func:`sim.batch.tasks.execute` on each run in a loop, no engine, no files
   (the floor: what the runs themselves cost);
2. ``simulate loop``: :func:`sim.simulate` in a loop (what a script without the sweep would do;
   it recomputes the rule's gains for every run, which the sweep does once per process);
3. ``sweep, 1 worker``: :func:`sim.batch.sweep.run_sweep` with ``workers=1`` (in process: spec
   checks, chunks, parts written atomically, the table, the summary; no figures);
4. ``sweep, Dask 1 worker`` and ``sweep, Dask 2 workers``: the same on a 1- and a 2-worker
   ``LocalCluster`` started beforehand (by its scheduler address), so the cost of Dask itself
   shows;
5. ``sweep, 2 workers``: ``workers=2`` (the engine starts and closes its own LocalCluster; its
   start-up is included).

Throughput is in runs per hour; the wall overhead of a way is
``1 - (floor / N) / wall`` with N workers; the CPU overhead is the CPU time of the way (this
process, and for a cluster started beforehand its workers and scheduler) over the floor's, - 1. Wall times, not CPU times: on a shared machine
they are noisy, so each figure is the minimum over ``--repeats`` interleaved repeats.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import tempfile
import time
from pathlib import Path

__all__ = ["measure", "markdown", "main"]

DEFAULT_OUT = Path(__file__).resolve().parent / "results"


def _spec(n_freq: int, duration: float) -> dict:
    return {
        "scenario": "set1",
        "controllers": ["farc-c2-l1", "fsmc-c3-l1"],
        "interface": "paper",
        "duration": duration,
        "backend": "native",
        "grid": {"human.omega": {"geomspace": [2.0, 12.0, n_freq]}},
    }


def _tasks(spec):
    from sim.batch import sweep

    tasks, _ = sweep.sweep_tasks(spec, sweep.expand_points(spec), "native")
    return tasks


def measure(n_freq: int = 8, duration: float = 2.0, repeats: int = 2) -> dict:
    """Time the six ways (module docstring); returns the numbers as a dict."""
    from distributed import LocalCluster

    import sim
    from sim.batch import sweep
    from sim.batch.tasks import execute

    spec = sweep.load_spec(_spec(n_freq, duration))
    tasks = _tasks(spec)
    n = len(tasks)
    execute(tasks[0])  # warm: imports, the native module, the gains cache
    best: dict[str, float] = {}
    best_cpu: dict[str, float] = {}

    def keep(name: str, seconds: float, cpu: float | None = None) -> None:
        best[name] = min(best.get(name, float("inf")), seconds)
        if cpu is not None:
            best_cpu[name] = min(best_cpu.get(name, float("inf")), cpu)

    def cpu_now(clients: list) -> float:
        """CPU seconds of this process, and of the workers and scheduler of ``clients``."""
        total = time.process_time()
        for c in clients:
            total += sum(c.run(time.process_time).values())
            total += c.run_on_scheduler(time.process_time)
        return total

    tmp = Path(tempfile.mkdtemp(prefix="exodyn-sweep-bench-"))

    def local(n: int) -> LocalCluster:
        return LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )

    from distributed import Client

    cluster, cluster2 = local(1), local(2)
    clients = {
        cluster.scheduler_address: Client(cluster.scheduler_address),
        cluster2.scheduler_address: Client(cluster2.scheduler_address),
    }
    try:
        for r in range(repeats):
            t, c = time.perf_counter(), time.process_time()
            for task in tasks:
                execute(task)
            keep("back to back", time.perf_counter() - t, time.process_time() - c)
            t, c = time.perf_counter(), time.process_time()
            for task in tasks:
                sim.simulate(
                    sim.load_scenario(task.scenario, task.label, task.scenario_dir),
                    task.controller,
                    "paper",
                    backend="native",
                )
            keep("simulate loop", time.perf_counter() - t, time.process_time() - c)
            for name, kw in (
                ("sweep, 1 worker", {"workers": 1}),
                ("sweep, Dask 1 worker", {"scheduler": cluster.scheduler_address}),
                ("sweep, Dask 2 workers", {"scheduler": cluster2.scheduler_address}),
                ("sweep, 2 workers", {"workers": 2}),
            ):
                out = tmp / f"{r}-{name.replace(' ', '_').replace(',', '')}"
                watched = [clients[kw["scheduler"]]] if "scheduler" in kw else []
                measurable = "workers" not in kw or kw["workers"] == 1
                c0 = cpu_now(watched)
                t = time.perf_counter()
                sweep.run_sweep(spec, out, quiet=True, figures=False, **kw)
                wall = time.perf_counter() - t
                keep(name, wall, cpu_now(watched) - c0 if measurable else None)
    finally:
        for c in clients.values():
            c.close()
        cluster.close()
        cluster2.close()
        shutil.rmtree(tmp, ignore_errors=True)
    floor = best["back to back"]
    workers = {
        "back to back": 1,
        "simulate loop": 1,
        "sweep, 1 worker": 1,
        "sweep, Dask 1 worker": 1,
        "sweep, Dask 2 workers": 2,
        "sweep, 2 workers": 2,
    }
    ways = {
        name: {
            "wall": s,
            "runs_per_hour": 3600.0 * n / s,
            "per_run": s / n,
            "workers": workers[name],
            "overhead": 1.0 - (floor / workers[name]) / s,
            "cpu_per_run": best_cpu[name] / n if name in best_cpu else None,
            "cpu_overhead": best_cpu[name] / best_cpu["back to back"] - 1.0
            if name in best_cpu
            else None,
        }
        for name, s in best.items()
    }
    return {
        "runs": n,
        "duration": duration,
        "repeats": repeats,
        "cpus": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "ways": ways,
    }


def markdown(results: dict) -> str:
    load = results.get("load_average")
    load_text = f", load {load[0]:.2f}" if load else ""
    lines = [
        f"# Sweep throughput ({results['runs']} runs of {results['duration']:g} s, native, "
        f"minimum of {results['repeats']} repeats; {results['cpus']} CPUs{load_text})",
        "",
        "| way | workers | wall (s) | per run (s) | runs/hour | wall overhead | CPU s per run | "
        "CPU overhead |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, w in results["ways"].items():
        lines.append(
            f"| {name} | {w['workers']} | {w['wall']:.2f} | {w['per_run']:.3f} | "
            f"{w['runs_per_hour']:.0f} | {100 * w['overhead']:+.1f} % | "
            + ("-" if w["cpu_per_run"] is None else f"{w['cpu_per_run']:.3f}")
            + " | "
            + ("-" if w["cpu_overhead"] is None else f"{100 * w['cpu_overhead']:+.1f} %")
            + " |"
        )
    lines += [
        "",
        "Overhead: 1 - (back-to-back wall / workers) / wall. The 'Dask N workers' rows use a "
        "cluster started beforehand (its address given as the scheduler); '2 workers' includes "
        "the start and close of its own LocalCluster. CPU: this process plus, for the Dask rows, "
        "the workers' and the scheduler's CPU time (process_time), against back to back: on a "
        "shared machine the wall times carry the other processes' load, the CPU times much "
        "less.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.sweep", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--quick", action="store_true", help="8 runs of 1 s, one repeat")
    ap.add_argument("--runs", type=int, default=None, help="frequencies (2 runs each)")
    ap.add_argument("--duration", type=float, default=None, help="s per run")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    n_freq = args.runs or (4 if args.quick else 8)
    duration = args.duration or (1.0 if args.quick else 2.0)
    repeats = args.repeats or (1 if args.quick else 2)
    results = measure(n_freq, duration, repeats)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep.json").write_text(json.dumps(results, indent=1))
    md = markdown(results)
    (args.out / "sweep.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
