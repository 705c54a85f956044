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
each worker rebuilds its model from them (:class:`sim.batch.tasks.RunTask`, run by
:func:`sim.batch.tasks.execute`). Use the engine as a context manager so that the client and
the cluster are closed even on an error or Ctrl-C.

API: :meth:`Engine.map` yields ``(index, result)`` as tasks complete; :meth:`Engine.run`
returns the results in the order of the tasks (with an optional ``progress(done, n)``).

Interruption (Ctrl-C, or SIGTERM inside :func:`sim.runtime.shutdown.sigterm_as_interrupt`):
the workers of a local cluster ignore SIGINT (:mod:`sim.runtime.dask_worker`); the main process
takes the :class:`KeyboardInterrupt` out of :meth:`Engine.map`, cancels the tasks not finished
and, leaving the ``with`` block, closes the cluster (which ends the running ones); what had been
yielded before is the caller's to keep. In process, a task whose result has ``status ==
"interrupted"`` (a :class:`~sim.batch.tasks.RunRecord` that caught the Ctrl-C, keeping its
partial result) is yielded, then the :class:`KeyboardInterrupt` (a
:class:`~sim.runtime.shutdown.Terminated` for SIGTERM) is raised: no later task starts.

A local cluster listens on 127.0.0.1 only (scheduler, nannies, workers) and has no dashboard
unless ``dashboard=True`` (then on 127.0.0.1, any free port). A scheduler address is checked
(``tcp://host:port`` or ``tls://host:port``) before connecting, and a connection that fails
within :data:`CONNECT_TIMEOUT` is one :class:`~exodyn.errors.ParameterError` naming the address.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import signal
from collections.abc import Callable, Iterator, Sequence
from types import TracebackType
from typing import Any

from exodyn.errors import ExodynError, ParameterError
from sim.runtime.shutdown import Terminated, deferred_signals, last_signal, workers_start_deaf

__all__ = ["CONNECT_TIMEOUT", "Engine", "TaskFailure", "check_scheduler_address", "default_workers"]

#: Seconds to wait for a user's scheduler to answer.
CONNECT_TIMEOUT: float = 5.0
#: Schemes of a Dask scheduler address.
SCHEMES: tuple[str, ...] = ("tcp", "tls")
_ADDRESS = re.compile(
    r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(?P<port>[0-9]+)$"
)


def check_scheduler_address(address: str) -> str:
    """A Dask scheduler address ``tcp://host:port`` (or ``tls://``, or ``host:port``),
    stripped; :class:`ParameterError` naming it and what is wrong otherwise."""
    text = str(address).strip()
    if not text:
        raise ParameterError("scheduler address is empty; expected tcp://host:port")
    m = _ADDRESS.match(text)
    if m is None:
        scheme = text.split("://", 1)[0] if "://" in text else None
        if scheme is not None and scheme not in SCHEMES:
            raise ParameterError(
                f"scheduler {text!r}: scheme {scheme!r} is not a Dask scheduler's; expected "
                f"{' or '.join(s + '://host:port' for s in SCHEMES)}"
            )
        raise ParameterError(f"scheduler {text!r} is not an address; expected tcp://host:port")
    if m.group("scheme") is not None and m.group("scheme") not in SCHEMES:
        raise ParameterError(
            f"scheduler {text!r}: scheme {m.group('scheme')!r} is not a Dask scheduler's; "
            f"expected {' or '.join(s + '://host:port' for s in SCHEMES)}"
        )
    port = int(m.group("port"))
    if not 1 <= port <= 65535:
        raise ParameterError(f"scheduler {text!r}: port {port} is out of range; allowed [1, 65535]")
    return text if m.group("scheme") else f"tcp://{text}"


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
        scheduler: Address of an existing Dask scheduler (e.g. ``tcp://host:8786``), checked
            here (:func:`check_scheduler_address`).
        dashboard: Start a local cluster's Dask dashboard (on 127.0.0.1, any free port).
    """

    def __init__(
        self, workers: int | None = None, scheduler: str | None = None, dashboard: bool = False
    ) -> None:
        if workers is not None and (
            isinstance(workers, bool)
            or not isinstance(workers, int | float)
            or int(workers) != workers
            or workers < 1
        ):
            raise ParameterError(f"workers = {workers!r} must be an integer >= 1")
        self.scheduler = None if scheduler is None else check_scheduler_address(scheduler)
        self.workers = default_workers() if workers is None else int(workers)
        self.dashboard = bool(dashboard)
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

            try:
                self._client = Client(self.scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ParameterError(
                    f"scheduler {self.scheduler!r}: cannot connect within "
                    f"{CONNECT_TIMEOUT:g} s ({reason})"
                ) from None
        else:
            from distributed import Client, LocalCluster

            # a terminal's Ctrl-C reaches this process alone, which closes the cluster, instead
            # of every worker printing a traceback: the workers start with SIGINT blocked
            # (sim.runtime.shutdown) and then ignore it (sim.runtime.dask_worker); one during the start is held
            # until the cluster is up
            with deferred_signals(), workers_start_deaf(), _one_error(self.description):
                self._cluster = LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",  # scheduler, nannies and workers: loopback only
                    dashboard_address="127.0.0.1:0" if self.dashboard else None,
                    # without the dashboard the scheduler still serves /health on an HTTP
                    # port: any free one on loopback (not 8787, which may be taken)
                    scheduler_kwargs={
                        "dashboard": self.dashboard,
                        "dashboard_address": "127.0.0.1:0",
                    },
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
        the others. Interruption: module docstring."""
        if self.in_process:
            for i, task in enumerate(tasks):
                try:
                    out = fn(task)
                except Exception as exc:  # noqa: BLE001 - reported as the task's result
                    out = TaskFailure(f"{type(exc).__name__}: {exc}")
                yield i, out
                if _interrupted(out):
                    raise _interruption()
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

    def run(
        self,
        fn: Callable[[Any], Any],
        tasks: Sequence[Any],
        progress: Callable[[int, int], None] | None = None,
    ) -> list[Any]:
        """``[fn(t) for t in tasks]`` on the engine, in the order of ``tasks``;
        ``progress(done, n)`` after each completes. An interruption raises out of it (module
        docstring)."""
        out: list[Any] = [None] * len(tasks)
        for done, (i, result) in enumerate(self.map(fn, tasks), start=1):
            out[i] = result
            if progress is not None:
                progress(done, len(tasks))
        return out


@contextlib.contextmanager
def _one_error(what: str) -> Iterator[None]:
    """A local cluster that fails to start is one error naming it, not Dask's traceback."""
    try:
        yield
    except (OSError, RuntimeError, TimeoutError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ExodynError(f"cannot start the {what}: {reason}") from None


def _interrupted(result: Any) -> bool:
    """A result that says its run was interrupted: a record, or a list of them (a chunk)."""
    if isinstance(result, list | tuple):
        return any(_interrupted(r) for r in result)
    return getattr(result, "status", None) == "interrupted"


def _interruption() -> KeyboardInterrupt:
    if last_signal() == signal.SIGTERM:
        return Terminated("terminated by SIGTERM")
    return KeyboardInterrupt()
