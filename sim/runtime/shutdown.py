"""Signals that end a run or a save: SIGTERM handled like Ctrl-C, saves that finish first.

- :func:`sigterm_as_interrupt`: while active, SIGTERM raises :class:`Terminated`, a
  :class:`KeyboardInterrupt`, so that a run stopped by ``kill`` (or a job scheduler) ends as one
  stopped by Ctrl-C does: the loop keeps what it computed, with status ``interrupted``.
- :func:`deferred_signals`: while active, SIGINT and SIGTERM are held; when the block ends the
  handlers that were in place act on them (Ctrl-C raises :class:`KeyboardInterrupt`, SIGTERM
  ends the process or raises :class:`Terminated`). Saving a result runs in such a block, so an
  interruption never leaves a half-written folder or a hidden temporary behind and never loses
  a result that was already computed.

- :func:`workers_start_deaf`: while active, SIGINT is blocked in this process, so that worker
  processes started in the block start with it blocked too (a blocked mask survives fork and
  exec); each worker calls :func:`ignore_sigint` first thing, which discards a Ctrl-C that
  reached it while it was still importing (a terminal sends Ctrl-C to the whole process
  group: without this, a worker interrupted during its imports printed a traceback). When the
  block ends, a Ctrl-C that came meanwhile reaches this process. Use it inside
  :func:`deferred_signals`: the mask holds only the calling thread, and another thread of the
  process may take the signal, whose handler then runs in the main thread at once.

Signal handlers can only be installed from the main thread; elsewhere these are no-ops.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

__all__ = [
    "Terminated",
    "deferred_signals",
    "exit_code_of",
    "ignore_sigint",
    "interruptible_worker",
    "workers_start_deaf",
    "interrupted_by",
    "last_signal",
    "sigterm_as_interrupt",
]

#: The signals held by :func:`deferred_signals`.
HELD_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)

_last_signal: list[int] = []


class Terminated(KeyboardInterrupt):
    """SIGTERM received while :func:`sigterm_as_interrupt` was active (handled as Ctrl-C)."""


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def last_signal() -> int | None:
    """The signal that raised the last :class:`Terminated` (``SIGTERM``), or None."""
    return _last_signal[-1] if _last_signal else None


def forget_last_signal() -> None:
    """Forget the signal of an earlier :class:`Terminated`: a run calls this when it starts, so
    that its own interruption is named by what happened during it."""
    _last_signal.clear()


def interrupted_by() -> str:
    """Who interrupted a run, for its message: ``"SIGTERM"`` when a :class:`Terminated` was
    raised in the current :func:`sigterm_as_interrupt` block, else ``"the user"`` (Ctrl-C)."""
    return "SIGTERM" if last_signal() == signal.SIGTERM else "the user"


def exit_code_of(exc: BaseException) -> int:
    """The shell's exit code for an interruption: 128 + the signal number (130 for Ctrl-C,
    143 for SIGTERM)."""
    return 128 + (signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT)


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    _last_signal.append(signum)
    raise Terminated(f"terminated by {signal.Signals(signum).name}")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`Terminated` (a :class:`KeyboardInterrupt`)."""
    if not _in_main_thread():
        yield
        return
    _last_signal.clear()
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the block ends, then let the previous handlers act on
    each signal received (once per signal)."""
    if not _in_main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        if signum not in pending:
            pending.append(signum)

    previous = {s: signal.signal(s, hold) for s in HELD_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for s in pending:
            handler = previous[signal.Signals(s)]
            if callable(handler):
                handler(s, None)
            elif handler != signal.SIG_IGN:  # SIG_DFL, or a handler not set from Python
                signal.raise_signal(s)


@contextlib.contextmanager
def workers_start_deaf() -> Iterator[None]:
    """Block SIGINT while worker processes are started (see the module docstring); a no-op
    where the platform has no signal masks or outside the main thread."""
    if not hasattr(signal, "pthread_sigmask") or not _in_main_thread():
        yield
        return
    # multiprocessing's resource tracker, when it starts, unblocks SIGINT in the thread that
    # starts it (resource_tracker.ensure_running): started here first, it cannot undo the block
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def ignore_sigint() -> None:
    """In a worker process: ignore SIGINT, then unblock it (a Ctrl-C pending since the worker
    started is discarded, POSIX: a pending signal set to SIG_IGN is dropped)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def interruptible_worker() -> None:
    """In a worker process (a pool's initializer): drop a Ctrl-C pending since it started, as
    :func:`ignore_sigint`, then let the next one raise KeyboardInterrupt (which a run turns
    into a partial result with status ``interrupted``)."""
    ignore_sigint()
    signal.signal(signal.SIGINT, signal.default_int_handler)
