r"""Parameter sweeps and Monte Carlo studies: many runs from one spec, on Dask or in process.

A sweep spec (TOML, docs/design.md §9)::

    scenario = "set1"                       # base scenario: packaged name or file (relative to
                                            # the spec file)
    controllers = ["farc-c2-l1", "fsmc-c3-l1"]
    interface = "paper"                     # interface preset
    duration = 11.0                         # s (optional: the scenario's)
    metrics_from = 1.0                      # s (optional, default 0): metrics over t >= this
    seed = 0                                # sweep seed (sensor-noise seeds derive from it)
    backend = "native"                      # optional: the default backend
    hydraulics = "realistic"                # optional: the true plant's hydraulics preset
    sensors = "realistic"                   # optional: the sensor preset
    [grid]                                  # cartesian product of these lists
    "human.omega" = {geomspace = [0.628, 18.85, 25]}   # or a list, or {linspace = [lo, hi, n]}
    "plant.added_payload_mass" = [0.0, 2.72]
    [random]                                # n draws (seeded) of these distributions
    n = 100
    seed = 1
    "plant.bulk_modulus" = {uniform = [5e8, 9e8]}     # or {normal = [mean, std]},
                                                       # {loguniform = [lo, hi]}
    [summary.crossover]                     # optional: where two controllers' metric curves cross
    parameter = "human.omega"
    metric = ["max_x", "max_y"]
    controllers = ["farc-c2-l1", "fsmc-c3-l1"]

With both tables every grid point is combined with every random draw; point index
``i = i_grid * n + i_random``.

Dotted paths (``name[i]`` selects an entry of a list; a scalar given for a list is written to
every entry):

- ``gains.<field>[.<field>]`` overrides a field of :class:`arc.gains.ControllerGains`, e.g.
  ``gains.high.K1``, ``gains.low.K4``, ``gains.observer_bandwidth`` (checked by the gain
  dataclasses);
- ``design.<table>.<key>`` overrides a design input of the rule of Eq. (34) (the tables of
  ``arc/params/gains.toml``), e.g. ``design.rule.bandwidth[0]``;
- any other path is a key of the base scenario's TOML definition (``human.omega``,
  ``plant.bulk_modulus``, ``sensors.force.noise``, ...). Every point's scenario is built and
  validated by the scenario loader itself before any run starts, so a key the loader does not
  know, or a value out of its range, is refused naming the path and the allowed range; a key the
  loader learns later is reached without a change here.

``hydraulics`` and ``sensors`` as ``[grid]`` paths sweep the presets (one per point). A walking
base scenario (``family = "walking"``, docs/walking_studies.md) makes a walking sweep: walking
controllers (default :data:`sim.report.walking.WALKING_CONTROLLERS`), the path
``walking_speed`` (m/s: ``gait.step_length`` = v T / 2 at the point's stride period), each run
a :class:`sim.batch.sweep.walking.WalkingTask`, a gait the leg cannot reach that point's
``error`` rows, the walking metric columns (:attr:`SweepSpec.metric_columns`) and the walking
summary (:mod:`sim.batch.sweep.walking_summary`).

Output folder: ``runs.csv`` and ``runs.parquet`` (one row per point and controller, sorted by
point index then controller in the spec's order), ``spec.toml`` (a copy), ``sweep.json`` (what
identifies the sweep, for ``resume``), ``summary.md``, figures (``*.png``), and ``parts/``
(results written atomically chunk by chunk as they complete: a killed sweep loses at most the
chunks in flight, and ``resume=True`` runs only the missing rows). :func:`load_sweep` returns
the table as a pandas DataFrame.

Columns: ``point``, one per dotted path (named by the path; list values as JSON text),
``controller``, ``status`` (``complete``, ``diverged``, ``error``; :data:`sim.batch.tasks.STATUSES`,
an ``interrupted`` run is left out of the table and run again by ``resume``), ``saturated`` (bool: a valve
command at its limit for more than :data:`SATURATION_FRACTION` (5 %) of the run, docs/design.md §7, also for a complete run),
``message``, the metrics per axis (see :data:`METRIC_COLUMNS`: interaction force ``l2``,
``max``, ``final`` in N, valve peak ``u_max`` in V, tracking error ``e_l2``/``e_max`` in m),
``saturation_fraction``, ``seed`` and ``wall_time`` (s, the only column that differs between
two executions of the same spec).
"""

from __future__ import annotations

from sim.batch.overrides import apply_gain_overrides, parse_path, set_path
from sim.batch.sweep.points import SweepPoint, expand_points, point_label, point_seed
from sim.batch.sweep.run import CHUNK_SECONDS, SweepOutcome, record_row, run_sweep, sweep_tasks
from sim.batch.sweep.spec import (
    SweepSpec,
    load_spec,
    packaged_specs,
    scenario_definition,
    spec_path,
)
from sim.batch.sweep.storage import load_sweep
from sim.batch.tasks import METRIC_COLUMNS, SATURATION_FRACTION, STATUSES, run_metrics

__all__ = [
    "CHUNK_SECONDS",
    "METRIC_COLUMNS",
    "SATURATION_FRACTION",
    "STATUSES",
    "SweepOutcome",
    "SweepPoint",
    "SweepSpec",
    "apply_gain_overrides",
    "expand_points",
    "load_spec",
    "load_sweep",
    "packaged_specs",
    "parse_path",
    "point_label",
    "point_seed",
    "record_row",
    "run_metrics",
    "run_sweep",
    "scenario_definition",
    "set_path",
    "spec_path",
    "sweep_tasks",
]
