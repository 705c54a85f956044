"""Where many independent runs execute: in process, on a local Dask cluster, or on a user's.

docs/design.md §9: a sweep (and the gain optimiser) is many independent runs, grouped into
tasks that each last well over 0.1 s. :class:`Engine` runs a function over a list of such tasks
and yields each result as it completes, with the task's index:

- ``workers=1`` (and no scheduler): no cluster; the tasks run in this process, in order, so a
  sweep can be debugged with a debugger or ``print``;
- ``workers=N``: a ``distributed.LocalCluster(n_workers=N, threads_per_worker=1,
  processes=True)`` started for the engine and closed with it;
- ``scheduler="tcp://host:8786"``: a client of an existing Dask scheduler (the cluster is the
  user's and is left running).

The tasks must be picklable plain data (parameters and file paths, never a Pinocchio object):
each worker rebuilds its model from them. Use the engine as a context manager so that the
client and the cluster are closed even on an error or Ctrl-C.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator, Sequence
from types import TracebackType
from typing import Any

from exodyn.errors import ParameterError
from sim.runtime.shutdown import deferred_signals, workers_start_deaf

__all__ = ["Engine", "TaskFailure", "default_workers"]


def default_workers() -> int:
    """The machine's cores (the CPUs this process may use)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class TaskFailure:
    """A task that raised (in process) or was lost (a worker died): its message."""

    def __init__(self, message: str) -> None:
        self.message = message

    def __repr__(self) -> str:
        return f"TaskFailure({self.message!r})"


class Engine:
    """Runs tasks in process or on Dask distributed.

    Args:
        workers: Number of worker processes of a local cluster; 1 runs in process (no cluster);
            None means :func:`default_workers`. Ignored with ``scheduler``.
        scheduler: Address of an existing Dask scheduler (e.g. ``tcp://host:8786``).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        if workers is not None and (
            isinstance(workers, bool) or int(workers) != workers or workers < 1
        ):
            raise ParameterError(f"workers = {workers!r} must be an integer >= 1")
        if scheduler is not None and not str(scheduler).strip():
            raise ParameterError("scheduler address is empty")
        self.scheduler = scheduler
        self.workers = default_workers() if workers is None else int(workers)
        self._client: Any = None
        self._cluster: Any = None

    @property
    def in_process(self) -> bool:
        """True when the tasks run in this process, in order."""
        return self.scheduler is None and self.workers == 1

    @property
    def description(self) -> str:
        if self.scheduler is not None:
            return f"Dask scheduler {self.scheduler}"
        if self.in_process:
            return "in process (1 worker, no cluster)"
        return f"Dask LocalCluster, {self.workers} worker processes"

    def worker_count(self) -> int:
        """Workers the tasks are shared among: 1 in process, N for a local cluster, the workers
        connected to a user's scheduler now (at least 1)."""
        if self.in_process:
            return 1
        if self.scheduler is None:
            return self.workers
        if self._client is None:
            self.start()
        return max(1, len(self._client.nthreads()))

    def start(self) -> Engine:
        if self.in_process or self._client is not None:
            return self
        if self.scheduler is not None:
            from distributed import Client

            self._client = Client(self.scheduler, timeout="20s")
        else:
            from distributed import Client, LocalCluster

            # a terminal's Ctrl-C reaches this process alone, which closes the cluster, instead
            # of every worker printing a traceback: the workers start with SIGINT blocked
            # (sim.runtime.shutdown) and then ignore it (sim.runtime.dask_worker); one during the start is held
            # until the cluster is up
            with deferred_signals(), workers_start_deaf():
                self._cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # any free port (8787 may be taken)
                    silence_logs=logging.ERROR,
                    preload=["sim.runtime.dask_worker"],
                )
                self._client = Client(self._cluster)
        return self

    def close(self) -> None:
        """Close the client and the local cluster (idempotent)."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        try:
            if client is not None:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()

    def __enter__(self) -> Engine:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def map(self, fn: Callable[[Any], Any], tasks: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index, fn(tasks[index]))`` as each task completes (in order in process).

        A task that raises gives a :class:`TaskFailure` in place of its result; it never stops
        the others."""
        if self.in_process:
            for i, task in enumerate(tasks):
                try:
                    yield i, fn(task)
                except Exception as exc:  # noqa: BLE001 - reported as the task's result
                    yield i, TaskFailure(f"{type(exc).__name__}: {exc}")
            return
        if self._client is None:
            self.start()
        from distributed import as_completed

        futures = {self._client.submit(fn, task, pure=False): i for i, task in enumerate(tasks)}
        try:
            for future in as_completed(list(futures)):
                i = futures[future]
                if future.status == "finished":
                    yield i, future.result()
                else:
                    exc = future.exception()
                    yield i, TaskFailure(f"{type(exc).__name__}: {exc}")
        finally:
            for future in futures:
                if not future.done():
                    future.cancel()
