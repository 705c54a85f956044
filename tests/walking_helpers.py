"""Shared by the walking compare and sweep tests: a controller set that stops a run on purpose.

``STOPPING`` is walk-pd whose command turns NaN from ``T_STOP`` on (the run diverges there);
:func:`stopping_set_registered` registers it with the walking family's builder for the
duration of a ``with`` block.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator

import numpy as np

from sim.model.families import family_builder, register_family_builder

STOPPING = "walk-test-stop"
T_STOP = 0.3  # s


class StoppingController:
    """walk-pd until T_STOP, then a non-finite command."""

    name = STOPPING

    def __init__(self, inner: object) -> None:
        self.inner = inner

    def initialise(self, m, **kwargs):
        return self.inner.initialise(m, **kwargs) if kwargs else self.inner.initialise(m)

    def step(self, m):
        u = self.inner.step(m)
        return u * np.nan if m.t >= T_STOP else u

    def signals(self):
        return self.inner.signals()


@contextlib.contextmanager
def stopping_set_registered() -> Iterator[str]:
    """The walking family's builder with STOPPING (built on walk-pd) added; restored after."""
    base = family_builder("walking")

    def make(name, options, setup):
        if name != STOPPING:
            return base.make_controller(name, options, setup)
        return StoppingController(base.make_controller("walk-pd", options, setup))

    register_family_builder(
        dataclasses.replace(base, controllers=(*base.controllers, STOPPING), make_controller=make)
    )
    try:
        yield STOPPING
    finally:
        register_family_builder(base)
