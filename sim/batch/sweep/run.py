"""Running a sweep: :func:`run_sweep` turns every missing (point, controller) into a
:class:`sim.batch.tasks.RunTask`, groups them into chunks that each last well over 0.1 s
(docs/design.md §9), runs the chunks on :class:`sim.batch.engine.Engine` and writes each
chunk's rows as a part as soon as it completes (:mod:`sim.batch.sweep.storage`).

Nothing is written before the engine has started: a sweep whose cluster or scheduler cannot be
reached leaves no folder behind. A Ctrl-C (or SIGTERM) keeps every part written; the chunks in
flight are lost and run again by ``resume``.
"""

from __future__ import annotations

import functools
import math
import sys
import time
import uuid
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim.batch.engine import Engine, TaskFailure
from sim.batch.sweep import storage
from sim.batch.sweep.points import SweepPoint, expand_points, point_label, value_text
from sim.batch.sweep.spec import SweepSpec, load_spec
from sim.batch.sweep.walking import WalkingTask, execute_walking_all
from sim.batch.tasks import (
    RunRecord,
    RunTask,
    estimate_run_seconds,
    execute_all,
    nan_metrics,
    save_into,
)

__all__ = ["CHUNK_SECONDS", "SweepOutcome", "chunk_sizes", "record_row", "run_sweep", "sweep_tasks"]

#: Target wall time of one engine task (a chunk of runs), s: well over 0.1 s (design §9).
CHUNK_SECONDS = 1.0


@dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did: the table, the folder, counts, wall time (s), and notes
    (a damaged part moved aside, ...)."""

    table: Any
    folder: Path
    ran: int
    skipped: int
    failed: int
    wall_time: float
    engine: str
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class _Slot:
    """What the table row of one task holds besides its record."""

    point: SweepPoint
    controller: str


def record_row(
    point: SweepPoint,
    controller: str,
    record: RunRecord | None,
    message: str = "",
    *,
    as_recorded: bool = False,
) -> dict[str, Any]:
    """The table row of one run: its point's values, the record's status, flag, message and
    metrics (a diverged run's metrics are NaN: the run did not reach its end; with
    ``as_recorded``, a walking run's, the record's own, which says so itself), or the row of a
    run lost with its worker (``record`` None, status ``error``)."""
    row: dict[str, Any] = {"point": point.index}
    row.update({p: value_text(v) for p, v in point.values.items()})
    row["controller"] = controller
    if record is None:
        row.update(status="error", saturated=False, message=f"the task was lost: {message}")
        row.update(nan_metrics(), saturation_fraction=math.nan, wall_time=math.nan)
    else:
        row.update(status=record.status, saturated=record.saturated, message=record.message)
        stopped = record.status == "diverged" and not as_recorded
        row.update(nan_metrics() if stopped else dict(record.metrics))
        row.update(saturation_fraction=record.saturation_fraction, wall_time=record.wall_time)
    row["seed"] = point.seed
    return row


def sweep_tasks(
    spec: SweepSpec,
    points: Sequence[SweepPoint],
    backend: str,
    have: set[tuple[int, str]] = frozenset(),  # type: ignore[assignment]
    save_dir: Path | None = None,
) -> tuple[list[RunTask] | list[WalkingTask], list[_Slot]]:
    """The run tasks of the (point, controller) pairs not in ``have``, with their slots: a
    :class:`~sim.batch.tasks.RunTask` each for the stance leg, a
    :class:`~sim.batch.sweep.walking.WalkingTask` each for a walking scenario."""
    tasks: list = []
    slots = []
    for p in points:
        label = point_label(spec, p)
        presets = spec.point_presets(p.presets)
        for c in spec.controllers:
            if (p.index, c) in have:
                continue
            if spec.family == "walking":
                save_to = None if save_dir is None else str(save_dir / f"{p.index:06d}-{c}")
                tasks.append(
                    WalkingTask(
                        p.definition,
                        c,
                        backend=backend,
                        hydraulics=presets.get("hydraulics"),
                        sensors=presets.get("sensors"),
                        metrics_from=spec.metrics_from,
                        label=label,
                        scenario_dir=spec.base_dir,
                        save_to=save_to,
                    )
                )
                slots.append(_Slot(p, c))
                continue
            extra = None
            if save_dir is not None:
                extra = functools.partial(save_into, str(save_dir / f"{p.index:06d}-{c}"))
            tasks.append(
                RunTask(
                    p.definition,
                    c,
                    spec.interface,
                    backend=backend,
                    hydraulics=presets.get("hydraulics"),
                    sensors=presets.get("sensors"),
                    design=p.design,
                    gain_overrides=p.gains,
                    metrics_from=spec.metrics_from,
                    label=label,
                    scenario_dir=spec.base_dir,
                    extra=extra,
                )
            )
            slots.append(_Slot(p, c))
    return tasks, slots


def chunk_sizes(n: int, duration: float, backend: str, workers: int) -> int:
    """Runs per chunk: about :data:`CHUNK_SECONDS` of work, small enough to share ``n`` runs
    among the workers twice over, never a chunk much under 0.1 s."""
    per_run = estimate_run_seconds(duration, backend)
    size_min = max(1, math.ceil(CHUNK_SECONDS / per_run))
    size_balance = max(1, math.ceil(n / (2 * max(1, workers))))
    size = max(1, min(size_min, size_balance) if workers > 1 else size_min)
    return max(size, math.ceil(0.2 / per_run))


def run_sweep(
    spec: SweepSpec | str | Path,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    quiet: bool = False,
    save_runs: bool = False,
    limit: int | None = None,
    figures: bool = True,
    file: Any = None,
    dashboard: bool = False,
) -> SweepOutcome:
    """Run a sweep into the folder ``out`` and return its table (:mod:`sim.batch.sweep`).

    Args:
        spec: A :class:`SweepSpec` or a spec file.
        out: Output folder (created; a non-empty one only with ``resume`` and the same spec).
        workers: Worker processes (None: the machine's cores; 1: in process, in order).
        scheduler: Address of an existing Dask scheduler (then ``workers`` is ignored).
        resume: Skip the runs already saved in ``out`` (a damaged part is moved aside and its
            runs are run again; ``notes`` says so).
        quiet: No progress bar.
        save_runs: Also save every run's signals under ``out/runs/``.
        limit: Run at most this many of the missing runs (the rest stay missing; ``resume``
            continues). For tests and for trying a spec.
        figures: Draw the figures.
        file: Stream of the progress bar and the notes (stderr when None).
        dashboard: Start the local cluster's Dask dashboard (127.0.0.1).
    """
    from sim.backends import default_backend

    t0 = time.perf_counter()
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    folder = Path(out)
    storage.check_folder(folder, spec, resume)
    points = expand_points(spec)  # every point's scenario checked before the engine starts
    engine = Engine(workers, scheduler, dashboard=dashboard)  # the address is checked here
    backend = spec.backend or default_backend()
    notes: list[str] = []
    stream = file if file is not None else sys.stderr

    def damaged(part: Path) -> None:
        dest = storage.move_damaged(part)
        notes.append(
            f"part {part.name} is damaged (not a readable table): moved to "
            f"{dest.parent.name}/, its runs are run again"
        )
        print(f"exodyn sweep: {notes[-1]}", file=stream)

    done = storage.read_parts(folder, damaged) if folder.is_dir() else None
    have = set() if done is None else set(zip(done["point"], done["controller"], strict=True))
    save_dir = folder / "runs" if save_runs else None
    tasks, slots = sweep_tasks(spec, points, backend, have, save_dir)
    skipped = len(have)
    if limit is not None:
        tasks, slots = tasks[: max(0, int(limit))], slots[: max(0, int(limit))]
    failed = ran = 0

    def prepare() -> None:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "parts").mkdir(exist_ok=True)
        storage.write_spec_files(folder, spec, backend)

    if tasks:
        with engine:  # started first: nothing is written for a sweep that cannot start
            prepare()
            ran, failed = _run_chunks(engine, spec, tasks, slots, backend, folder, quiet, file)
    else:
        prepare()
    return _finish(spec, folder, figures, ran, skipped, failed, t0, engine, notes)


def _run_chunks(
    engine: Engine,
    spec: SweepSpec,
    tasks: list[RunTask] | list[WalkingTask],
    slots: list[_Slot],
    backend: str,
    folder: Path,
    quiet: bool,
    file: Any,
) -> tuple[int, int]:
    from tqdm import tqdm

    size = chunk_sizes(len(tasks), spec.run_duration, backend, engine.worker_count())
    starts = range(0, len(tasks), size)
    chunks = [tasks[i : i + size] for i in starts]
    chunk_slots = [slots[i : i + size] for i in starts]
    ran = failed = 0
    bar = tqdm(
        total=len(tasks), desc="sweep", unit="run", disable=quiet, file=file, dynamic_ncols=True
    )
    try:
        execute = execute_walking_all if spec.family == "walking" else execute_all
        for i, records in engine.map(execute, chunks):
            if isinstance(records, TaskFailure):
                rows = [
                    record_row(s.point, s.controller, None, records.message) for s in chunk_slots[i]
                ]
            else:
                # an interrupted run is left out: its point stays missing and resume runs it
                walking = spec.family == "walking"
                rows = [
                    record_row(s.point, s.controller, r, as_recorded=walking)
                    for s, r in zip(chunk_slots[i], records, strict=False)
                    if r.status != "interrupted"
                ]
            if rows:
                df = storage.frame(rows, spec)
                storage.atomic_write(
                    folder / "parts" / f"part-{uuid.uuid4().hex}.parquet",
                    lambda p, df=df: df.to_parquet(p, index=False),
                )
                ran += len(rows)
                failed += int((df["status"] != "complete").sum())
            bar.set_postfix(complete=ran - failed, failed=failed, refresh=False)
            bar.update(len(chunk_slots[i]))
    finally:
        bar.close()
    return ran, failed


def _finish(
    spec: SweepSpec,
    folder: Path,
    figures: bool,
    ran: int,
    skipped: int,
    failed: int,
    t0: float,
    engine: Engine,
    notes: list[str],
) -> SweepOutcome:
    from sim.batch.sweep import summary

    table = storage.read_parts(folder)
    table = (
        storage.frame([], spec)
        if table is None
        else storage.sorted_table(storage.frame(table.to_dict("records"), spec), spec.controllers)
    )
    storage.atomic_write(folder / "runs.parquet", lambda p: table.to_parquet(p, index=False))
    storage.atomic_write(folder / "runs.csv", lambda p: table.to_csv(p, index=False))
    complete_table = len(table) == spec.n_points * len(spec.controllers)
    # medians of empty groups, logs of zeros: the table carries the numbers, not the terminal
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        text = summary.summary_markdown(table, spec, complete=complete_table)
        storage.atomic_write(folder / "summary.md", lambda p: p.write_text(text))
        if figures and len(table):
            summary.draw_figures(table, spec, folder)
    return SweepOutcome(
        table=table,
        folder=folder,
        ran=ran,
        skipped=skipped,
        failed=failed,
        wall_time=time.perf_counter() - t0,
        engine=engine.description,
        notes=tuple(notes),
    )
