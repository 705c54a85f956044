"""Progress bars for long runs: a tqdm bar behind the step loop's ``progress(k, n)`` callback.

:func:`sim.loop.simulate` calls ``progress(k, n)`` after each control period ``k`` of ``n``.
:class:`ProgressBar` turns those calls into a tqdm bar, created on the first call (when ``n`` is
known) and drawn only once the run has lasted :data:`DISPLAY_DELAY` seconds, so that short runs
print nothing. :func:`progress_bar` decides from the expected wall time whether a run gets a bar
at all (never with ``--quiet``).
"""

from __future__ import annotations

import math
from types import TracebackType
from typing import IO

from tqdm import tqdm

__all__ = [
    "DISPLAY_DELAY",
    "MIN_EXPECTED_WALL_TIME",
    "WALL_TIME_PER_SIMULATED_SECOND",
    "ProgressBar",
    "expected_wall_time",
    "progress_bar",
]

#: A bar is drawn only after the run has lasted this long, s.
DISPLAY_DELAY: float = 1.0

#: A run expected to take less wall time than this gets no bar at all, s.
MIN_EXPECTED_WALL_TIME: float = 1.0

#: Rough wall time per simulated second, by backend, s/s (the Python reference step costs about
#: 10-30 s per simulated second). A backend not listed here is assumed slow enough for a bar;
#: the display delay still hides the bar of a run that ends quickly.
WALL_TIME_PER_SIMULATED_SECOND: dict[str, float] = {"python": 10.0, "native": 0.25}


def expected_wall_time(duration: float, backend: str = "python") -> float:
    """Rough wall time of a run, s: ``duration`` times the backend's cost per simulated second.

    Args:
        duration: Simulated duration, s.
        backend: Simulation backend name.

    Returns:
        The estimate in s, or ``inf`` for a backend whose cost is not known.
    """
    cost = WALL_TIME_PER_SIMULATED_SECOND.get(backend)
    return math.inf if cost is None else float(duration) * cost


class ProgressBar:
    """A ``progress(k, n)`` callback that draws a tqdm bar of control periods.

    Use it as a context manager so that the bar is closed even when the run fails::

        with ProgressBar("set1 farc-c2-l1") as progress:
            result = simulate("set1", progress=progress)

    Args:
        description: Text in front of the bar.
        enabled: When False the callback does nothing (``--quiet``).
        delay: Draw the bar only after this many seconds, s.
        leave: Keep the finished bar on screen.
        file: Stream to draw on (tqdm's default, stderr, when None).
    """

    def __init__(
        self,
        description: str = "",
        *,
        enabled: bool = True,
        delay: float = DISPLAY_DELAY,
        leave: bool = True,
        file: IO[str] | None = None,
    ) -> None:
        self.description = description
        self.enabled = enabled
        self.delay = delay
        self.leave = leave
        self.file = file
        self._bar: tqdm | None = None

    def __call__(self, k: int, n: int) -> None:
        """Report that ``k`` of ``n`` control periods are done."""
        if not self.enabled:
            return
        if self._bar is None:
            self._bar = tqdm(
                total=n,
                desc=self.description,
                unit="step",
                delay=self.delay,
                leave=self.leave,
                file=self.file,
                dynamic_ncols=True,
            )
        step = k - self._bar.n
        if step > 0:
            self._bar.update(step)

    @property
    def count(self) -> int:
        """Control periods reported so far (0 before the first call or when disabled)."""
        return 0 if self._bar is None else int(self._bar.n)

    def close(self) -> None:
        """Close the bar (idempotent)."""
        if self._bar is not None:
            self._bar.close()

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


def progress_bar(
    description: str,
    *,
    duration: float,
    backend: str = "python",
    quiet: bool = False,
    leave: bool = True,
    file: IO[str] | None = None,
) -> ProgressBar:
    """The progress callback of one run: a bar unless ``quiet`` or the run is expected short.

    Args:
        description: Text in front of the bar, e.g. ``"set1 farc-c2-l1"``.
        duration: Simulated duration of the run, s.
        backend: Simulation backend (sets the expected cost, see
            :data:`WALL_TIME_PER_SIMULATED_SECOND`).
        quiet: No bar at all.
        leave: Keep the finished bar on screen.
        file: Stream to draw on (stderr when None).

    Returns:
        A :class:`ProgressBar`, disabled when no bar is wanted.
    """
    enabled = not quiet and expected_wall_time(duration, backend) > MIN_EXPECTED_WALL_TIME
    return ProgressBar(description, enabled=enabled, leave=leave, file=file)
