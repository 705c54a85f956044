"""Many runs: the executor (:class:`~sim.batch.engine.Engine`), sweeps, the layers study, gain
optimisation and the Ziegler-Nichols experiment."""

from __future__ import annotations
