r"""The layer study: which control layer sets the interaction force, beyond the ideal plant
(docs/realistic_plant.md, docs/design.md §7-8).

**The ladder** (:func:`ladder`). Every controller set (FARC/FSMC x C1/C2/C3 x L1,
:data:`arc.controller_set.CONTROLLER_NAMES`) runs under seven plant conditions. Each rung but the
last adds *one* effect of the ``realistic`` presets to the ideal plant with ideal sensors; the
rungs are not cumulative:

============  =================================================================================
``ideal``     the paper's plant (``ideal`` hydraulics), ideal sensors
``valve``     + the servo-valve spool of ``realistic`` (``valve_bandwidth``, ``valve_damping``)
``friction``  + the cylinder friction of ``realistic`` (``coulomb_friction``, ``static_friction``,
              ``stribeck_velocity``, ``friction_smoothing_velocity``, ``viscous_friction``)
``leakage``   + the internal leakage of ``realistic`` (``internal_leakage``)
``air``       + the entrained air of ``realistic`` (``air_fraction``)
``sensors``   ideal hydraulics, ``realistic`` sensors (sim/model/sensors.py)
``all``       ``realistic`` hydraulics and ``realistic`` sensors together
============  =================================================================================

The scenario's own trajectories, payload and ``[plant]`` overrides apply in every rung; its
``[noise]``/``[sensors]`` tables are replaced by the rung's sensors.

**A clean run** completes and no valve sits at its limit for more than
:data:`SATURATION_FRACTION` (5 %) of the run (docs/design.md §7: a limit cycle is not a
success). Every run is one :class:`sim.batch.tasks.RunTask` on the
:class:`sim.batch.engine.Engine` (in process, local workers or a Dask scheduler), with the
batch's status words (complete, diverged, interrupted, error) and its ``saturated`` flag; a run
that diverges is kept (its partial metrics), one that completes saturated is flagged (the tables
mark it ``sat.``). Ctrl-C or SIGTERM keeps the runs that finished.

**Which level sets the force** (:func:`sim.batch.study.report.layer_spreads`): per condition and
axis, the spread of L2[F] (max / min) across the middle levels under one high level, against the spread across the
high levels under one middle level. C1 runs with the paper's own high-level gains under FARC
(docs/design.md §5), so the spread between C2 and C3 (same high-level gains) is reported too.

**The spool bandwidth a controller set needs** (:func:`search_bandwidth`): bisection in
log(omega_v) on ``valve_bandwidth`` (ideal plant plus the spool, ``valve_damping`` of
``realistic``) between :data:`BANDWIDTH_RANGE` for the slowest spool at which the run is clean,
assuming one boundary (clean above, not clean below). Beside it, the linear estimate
(:meth:`sim.analysis.l1_loop.L1Loop.slowest_stable_valve`): the L1 loop of one cylinder linearised with the nominal model inverted exactly, discrete at
t_s with zero-order hold (docs/realistic_plant.md derives it):

.. math::

    L(z) = \Big(K_4 \frac{\beta_e}{\beta_{e,min}} + \frac{\Gamma_{3,\Delta} t_s}{z - 1}\Big)
        P(z), \qquad P(z) = \mathcal{Z}\Big\{\frac{1 - e^{-s t_s}}{s}
        \frac{\omega_v^2}{s (s^2 + 2\zeta_v\omega_v s + \omega_v^2)}\Big\}

(P(z) = t_s / (z - 1) without the spool, :class:`sim.analysis.l1_loop.L1Loop`); the estimate is
the omega_v at which L's phase margin vanishes.

The modules: :mod:`~sim.batch.study.ladder` (the rungs, one run and its record),
:mod:`~sim.batch.study.bandwidth` (the bisection over runs and the linear summary) and
:mod:`~sim.batch.study.run` (the whole study); its report, tables and figure are
:mod:`sim.batch.study.report`'s.
"""

from __future__ import annotations

from arc.controller_set import CONTROLLER_NAMES
from sim.analysis.l1_loop import L1Loop, LoopMargins
from sim.batch.study.bandwidth import (
    BandwidthSearch,
    SearchJob,
    bisect_bandwidth,
    linear_summary,
    search_bandwidth,
    search_jobs,
)
from sim.batch.study.ladder import (
    BANDWIDTH_RANGE,
    BANDWIDTH_STEPS,
    CLOSED_FORM_TOLERANCE,
    CONDITION_LABELS,
    CONDITIONS,
    EFFECT_FIELDS,
    PAPER_RANKING,
    SATURATION_FRACTION,
    STUDY_INTEGRATOR,
    Condition,
    as_record,
    execute_study,
    findings_minimum_duration,
    is_clean,
    ladder,
    run_word,
    study_entry,
    study_extra,
    study_task,
)
from sim.batch.study.run import StudyResult, run_study

__all__ = [
    "BANDWIDTH_RANGE",
    "BANDWIDTH_STEPS",
    "CLOSED_FORM_TOLERANCE",
    "CONDITIONS",
    "CONDITION_LABELS",
    "CONTROLLER_NAMES",
    "EFFECT_FIELDS",
    "PAPER_RANKING",
    "SATURATION_FRACTION",
    "STUDY_INTEGRATOR",
    "BandwidthSearch",
    "Condition",
    "L1Loop",
    "LoopMargins",
    "SearchJob",
    "StudyResult",
    "as_record",
    "execute_study",
    "bisect_bandwidth",
    "findings_minimum_duration",
    "is_clean",
    "ladder",
    "linear_summary",
    "run_study",
    "run_word",
    "search_bandwidth",
    "search_jobs",
    "study_entry",
    "study_extra",
    "study_task",
]
