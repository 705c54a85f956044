"""Many runs: the executor (:class:`~sim.batch.engine.Engine`), the one run task
(:class:`~sim.batch.tasks.RunTask`, :func:`~sim.batch.tasks.execute`,
:class:`~sim.batch.tasks.RunRecord`), sweeps, the layers study, gain optimisation and the
Ziegler-Nichols experiment."""

from __future__ import annotations

from sim.batch.engine import Engine, TaskFailure, default_workers
from sim.batch.tasks import (
    METRIC_COLUMNS,
    SATURATION_FRACTION,
    STATUSES,
    RunRecord,
    RunTask,
    execute,
    execute_all,
)

__all__ = [
    "METRIC_COLUMNS",
    "SATURATION_FRACTION",
    "STATUSES",
    "Engine",
    "RunRecord",
    "RunTask",
    "TaskFailure",
    "default_workers",
    "execute",
    "execute_all",
]
