"""The keys of a sweep file, as rows of the scenario schema's :class:`~tetherbar.config.schema.Key`.

:data:`SWEEP_SCHEMA` maps each dotted key (``"simulation.rtol"``) to its type, unit, bounds,
default and meaning, in the order a resolved sweep file writes them; the integrator's
tolerances and the duration are the scenario schema's own rows with the sweep's defaults.
:func:`resolve_table` checks one table of a file with
:func:`tetherbar.config.check.check_value` (a message names the key as ``[simulation] rtol``).
The axes are not keys (their names are the axes'): :mod:`tetherbar.sweeps.axes` checks them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from ..config.check import check_value
from ..config.schema import REQUIRED, SCHEMA, Key, ScenarioError
from .errors import check_keys, fail

__all__ = ["SWEEP_SCHEMA", "SWEEP_TABLES", "AXIS_POINT", "check", "label", "resolve_table"]

#: Tables of a sweep file, in the order they are written.
SWEEP_TABLES = ("sweep", "simulation", "initial", "axes", "random", "plot")

_FROM_SCENARIO = "the scenario's"

#: The keys of a sweep file (the axes excepted), by dotted path.
SWEEP_SCHEMA: dict[str, Key] = {
    "sweep.name": Key("str", "the sweep's name: its output directory is out/sweep-NAME",
                      default_doc="the file's stem", max_chars=64),
    "sweep.scenario": Key("str", "the base scenario: a preset or a scenario file"),
    "sweep.scenario_sha256": Key("str", "SHA-256 of the scenario file when it was resolved",
                                 default=None, max_chars=64),
    "sweep.t_final": dataclasses.replace(SCHEMA["duration"], doc="simulated time of each run",
                                         default=None, default_doc=_FROM_SCENARIO + " duration"),
    "sweep.overrides": Key("str", 'changes to the scenario, "key.path=value" (a list or a table)',
                           default=[]),
    "sweep.description": Key("str", "one line on what the sweep shows", default="",
                             max_chars=300),
    "simulation.rtol": dataclasses.replace(SCHEMA["integrator.rtol"], default=1e-6),
    "simulation.atol": dataclasses.replace(SCHEMA["integrator.atol"], default=1e-6),
    "simulation.sample_dt": dataclasses.replace(SCHEMA["integrator.sample_dt"], default=0.05),
    "simulation.compiled": Key("bool", 'evaluate the law as compiled C; "auto": from 50 runs '
                               "per structure on", default="auto", choices=("auto",)),
    "simulation.certify": Key("bool", "add the columns certified (V4(0) < level) and "
                              "entry_time_s (docs/certificate.md)", default=None,
                              default_doc="false"),
    "simulation.certify_starts": Key("int", "IPOPT starts per boundary problem of the "
                                     "certificate (simulation.certify)", default=None,
                                     default_doc="2", ge=1),
    "initial.relative_to": Key("str", "what the state axes move away from", default="reference",
                               choices=("reference", "scenario")),
    "initial.velocity": Key("str", "the initial velocities", default="scenario",
                            choices=("scenario", "reference")),
    "initial.position_direction": Key("direction", "direction of position_offset_m",
                                      default=[0.0, 0.0, 1.0]),
    "initial.attitude_axis": Key("direction", "axis of attitude_error_deg",
                                 default=[0.0, 0.0, 1.0]),
    "initial.cable_axis": Key("direction", "axis of the cable angles", default=[0.0, 1.0, 0.0]),
    "initial.cable_rate_axis": Key("direction", "axis of the cable rates",
                                   default=[0.0, 1.0, 0.0]),
    "initial.thrust": Key("str", "the vehicles' initial thrust", default="scenario",
                          choices=("scenario", "cable")),
    "random.samples": Key("int", "draws of the random axes at each grid point", ge=1),
    "random.seed": Key("int", "seed of the random draws", default=0, ge=0),
    "plot.x": Key("str", "the map's horizontal axis (an axis of the sweep)", default=None),
    "plot.y": Key("str", "the map's vertical axis (an axis of the sweep)", default=None),
    "plot.position_tol_m": Key("float", "position error of a run that converged", default=None,
                               unit="m", gt=0.0),
    "plot.theta_tol_deg": Key("float", "attitude error of a run that converged", default=None,
                              unit="deg", gt=0.0),
}  # fmt: skip

#: A point of an axis (an entry of ``values``, the ends of a range or the arguments of a draw).
AXIS_POINT = Key("float", "a point of the axis")


def label(dotted: str) -> str:
    """``"simulation.rtol"`` as a sweep message names it: ``[simulation] rtol``."""
    table, _, name = dotted.partition(".")
    return f"[{table}] {name}"


def check(source: str, where: str, spec: Key, value: Any, note: str = "") -> Any:
    """``value`` checked by :func:`~tetherbar.config.check.check_value`, its refusal a
    :class:`~tetherbar.sweeps.SweepError` of sweep file ``source`` naming ``where``."""
    try:
        return check_value(where, spec, value, note)
    except ScenarioError as exc:
        raise fail(source, str(exc)) from None


def resolve_table(
    source: str, table: str, got: Mapping[str, Any], skip: tuple[str, ...] = (), note: str = ""
) -> dict[str, Any]:
    """The keys of ``[table]``: unknown ones refused, each given value checked, the others
    their defaults (a key without one is missing); ``skip`` names keys checked by the caller,
    and a key whose default is None is left out when it is not given."""
    keys = {k.partition(".")[2]: s for k, s in SWEEP_SCHEMA.items() if k.startswith(table + ".")}
    check_keys(source, table, got, tuple(keys))
    out: dict[str, Any] = {}
    for name, spec in keys.items():
        if name in skip:
            continue
        if name in got:
            out[name] = check(source, label(f"{table}.{name}"), spec, got[name], note)
        elif spec.default is REQUIRED:
            raise fail(source, f"{label(f'{table}.{name}')}{note}: missing; expected "
                       f"{spec.expected()}")  # fmt: skip
        elif spec.default is not None:
            out[name] = spec.default
    return out
