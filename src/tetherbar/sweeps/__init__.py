"""Sweeps: many closed-loop runs of one scenario, streamed into SQLite.

A *sweep file* (TOML) names a base scenario and the *axes* along which runs differ: grids
(``linspace``, ``geomspace``, ``values``) and seeded random samples (``uniform``, ``normal``)
over the initial bar position and attitude, the initial cable angles and angular velocities,
the gains, ``k`` and the parameters. Every combination is one *run*, numbered deterministically
from the sweep definition, simulated as :func:`tetherbar.simulate` does (by
:func:`tetherbar.simulate_many`, a chunk of runs at a time) and reduced to one *row* of
plain numbers (status, final and peak errors, minimum tension, minimum ``|T_icl|``, minimum
``n_i . r_i``, wall time). Rows are committed to ``runs.sqlite`` in the output directory as each
run finishes, next to ``sweep.toml`` (the resolved sweep file); running a sweep again with the
same output directory skips the runs already stored.

The runs execute in a local process pool (:func:`run_sweep` with ``workers``) or on a Dask
distributed cluster (``scheduler``): the same task function, :func:`run_chunk`, either way,
on chunks of consecutive runs. A worker builds the controller's CasADi functions once per
*structure* (parameters and gains) and keeps them for every run that differs only in its
initial state; the runs of a chunk that share a structure are flown by one call of
:func:`tetherbar.simulate_many`.

Sweep file
----------
::

    [sweep]
    name = "tension-map"            # optional; default: the file's stem
    scenario = "paper-circle"       # a preset or a scenario file (relative to this file)
    t_final = 15.0                  # s; default: the scenario's

    [simulation]                    # optional; method, dt and max_step are the scenario's
    rtol = 1e-6                     # tolerances of the adaptive integrator
    atol = 1e-6
    sample_dt = 0.05                # s: minima and peaks are taken over these samples
    compiled = "auto"               # true, false, or "auto" (compile when a structure has
                                    # at least COMPILE_THRESHOLD runs)

    [initial]                       # optional: what the state axes mean
    relative_to = "reference"       # offsets from p*(0), n*(0); or "scenario": from its z(0)
    velocity = "scenario"           # bar velocity of the scenario; or "reference": p*'(0)...
    position_direction = [0, 0, 1]  # direction of position_offset_m
    attitude_axis = [0, 0, 1]       # axis of attitude_error_deg
    cable_axis = [0, 1, 0]          # axis of the cable angles
    cable_rate_axis = [0, 1, 0]     # axis of the cable angular velocities
    thrust = "scenario"             # thrust directions of the scenario; or "cable": r_i = n_i

    [axes]
    attitude_error_deg = { linspace = [0.0, 180.0, 10] }
    position_offset_m = { values = [-1.0, 0.0, 1.0] }
    k = { geomspace = [1.0, 30.0, 5] }
    cable1_rate_rad_s = { uniform = [-2.0, 2.0] }
    gains.kp = { values = [1.0, 1.44] }     # any Gains field; params.<f> and plant.<f> too

    [random]                        # required when an axis is random
    samples = 100
    seed = 1

    [plot]                          # optional: the map drawn at the end (tetherbar sweep)
    x = "attitude_error_deg"
    y = "position_offset_m"

The simulation defaults trade accuracy that a map does not need for speed (about 3 ms of CPU
per 15-s run of the paper's system on the compiled engine, instead of 10 ms at the scenario's
1e-10 and 0.01-s samples): the domain is still
checked at every accepted step and an event located by root finding, so statuses do not depend
on ``sample_dt``; against ``rtol = atol = 1e-10`` and 0.01-s samples, on the 81 runs of a
coarse cable map, every status was the same, event times agreed to 1e-5 s and minimum tensions
to 0.01 N.

Runs enumerate the grid axes' Cartesian product in file order (the first axis varies slowest)
and, within each grid point, the random samples: sample ``j`` has the same random draws at every

Modules
-------
:mod:`~tetherbar.sweeps.axes`
    The axes: names, kinds, values.
:mod:`~tetherbar.sweeps.keys`
    The sweep file's keys as rows of the scenario schema's ``Key`` (type, unit, bounds,
    default, meaning), checked by ``tetherbar.config.check.check_value``; ``rtol``, ``atol``,
    ``sample_dt`` and ``t_final`` take the bounds of the scenario's integrator and duration.
:mod:`~tetherbar.sweeps.definition`
    The sweep file: loading, validation, the runs' numbering and digest; the resolved file is
    written by ``tetherbar.config.toml.dumps``, each key with its meaning as a comment.
:mod:`~tetherbar.sweeps.perturb`
    The base scenario, and a run's gains, parameters and initial state.
:mod:`~tetherbar.sweeps.worker`
    :func:`run_chunk`, the task of every worker: a chunk of runs, one row each.
:mod:`~tetherbar.sweeps.store`
    ``runs.sqlite``: schema, resume, foreign files refused, the directory lock; export.
:mod:`~tetherbar.sweeps.executors`
    The local process pool (its workers die with the main process), Dask, in process.
:mod:`~tetherbar.sweeps.run`
    :func:`run_sweep`: lock, resume, execute, store, report.
"""

from __future__ import annotations

from .axes import AXES, Axis
from .definition import COMPILE_THRESHOLD, SweepDefinition, load_sweep, parse_sweep, presets
from .errors import SweepBusyError, SweepError
from .executors import default_workers
from .perturb import initial_state
from .run import RESOLVED_NAME, Progress, SweepReport, run_sweep
from .store import (
    DB_NAME,
    LOCK_NAME,
    export_rows,
    iter_rows,
    outcome_counts,
    read_definition,
    read_rows,
)
from .worker import ERROR_STATUS, RESULT_COLUMNS, run_chunk, run_task

__all__ = [
    "AXES",
    "COMPILE_THRESHOLD",
    "DB_NAME",
    "ERROR_STATUS",
    "LOCK_NAME",
    "RESOLVED_NAME",
    "RESULT_COLUMNS",
    "SweepError",
    "SweepBusyError",
    "SweepDefinition",
    "SweepReport",
    "Progress",
    "Axis",
    "load_sweep",
    "parse_sweep",
    "presets",
    "run_sweep",
    "run_chunk",
    "run_task",
    "iter_rows",
    "read_rows",
    "read_definition",
    "export_rows",
    "outcome_counts",
    "initial_state",
    "default_workers",
]
