"""Batch simulation: many closed-loop runs of one scenario, streamed into SQLite (issue 6).

A *sweep file* (TOML) names a base scenario and the *axes* along which runs differ: grids
(``linspace``, ``geomspace``, ``values``) and seeded random samples (``uniform``, ``normal``)
over the initial bar position and attitude, the initial cable angles and angular velocities,
the gains, ``k`` and the parameters. Every combination is one *run*, numbered deterministically
from the sweep definition, simulated by :func:`tetherbar.simulate` and reduced to one *row* of
plain numbers (status, final and peak errors, minimum tension, minimum ``|T_icl|``, minimum
``n_i . r_i``, wall time). Rows are committed to ``runs.sqlite`` in the output directory as each
run finishes, next to ``sweep.toml`` (the resolved sweep file); running a sweep again with the
same output directory skips the runs already stored.

The runs execute in a local process pool (:func:`run_sweep` with ``workers``) or on a Dask
distributed cluster (``scheduler``): the same task function, :func:`run_task`, either way. A
worker builds the controller's CasADi functions once per *structure* (parameters and gains)
and keeps them for every run that differs only in its initial state.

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

The simulation defaults trade accuracy that a map does not need for speed (about 0.05 s per
15-s run of the paper's system instead of 0.2 s at the scenario's 1e-10): the domain is still
checked at every accepted step and an event located by root finding, so statuses do not depend
on ``sample_dt``; against ``rtol = atol = 1e-10`` and 0.01-s samples, on the 81 runs of a
coarse cable map, every status was the same, event times agreed to 1e-5 s and minimum tensions
to 0.01 N.

Runs enumerate the grid axes' Cartesian product in file order (the first axis varies slowest)
and, within each grid point, the random samples: sample ``j`` has the same random draws at every
grid point (common random numbers), so grid points are compared on the same initial states.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import csv
import ctypes
import dataclasses
import difflib
import errno
import hashlib
import json
import math
import multiprocessing
import os
import re
import signal
import sqlite3
import stat
import sys
import tempfile
import threading
import time
import tomllib
import warnings
from collections import Counter, OrderedDict
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..control.controller import Controller
from ..params import Gains, SystemParams
from ..reference import PoseReference
from ..sim.loops import closed_loop
from ..sim.simulate import simulate
from ..symbolic.backend import cache_lock, cache_problem
from ..transforms import admissible_state, to_cascade

__all__ = [
    "AXES",
    "COMPILE_THRESHOLD",
    "DB_NAME",
    "RESOLVED_NAME",
    "RESULT_COLUMNS",
    "SweepError",
    "SweepBusyError",
    "SweepDefinition",
    "SweepReport",
    "Axis",
    "load_sweep",
    "parse_sweep",
    "presets",
    "run_sweep",
    "run_task",
    "read_rows",
    "read_definition",
    "export_rows",
    "initial_state",
]

#: The database of a sweep's rows and the resolved sweep file, in the output directory.
DB_NAME = "runs.sqlite"
RESOLVED_NAME = "sweep.toml"
#: The lock file a running sweep holds in its output directory (its pid inside).
LOCK_NAME = "runs.lock"
#: ``compiled = "auto"`` compiles the closed loop to C when a structure (parameters and gains)
#: has at least this many runs: compiling costs about 15 s of one core once per structure (then
#: cached on disk), and saves about 0.3 s per 15-s run of the paper's system (0.07 s compiled
#: against 0.35 s interpreted, at the sweep's tolerances).
COMPILE_THRESHOLD = 50
#: Bump when the row layout changes: a database of another version is not resumed.
SCHEMA_VERSION = 1

#: The state axes: name -> meaning (unit in the name).
AXES: dict[str, str] = {
    "position_offset_m": "initial bar position offset along [initial].position_direction, m",
    "position_offset_x_m": "initial bar position offset along x, m",
    "position_offset_y_m": "initial bar position offset along y, m",
    "position_offset_z_m": "initial bar position offset along z, m",
    "attitude_error_deg": "rotation of the initial bar direction about [initial].attitude_axis, "
    "deg",
    "cable_angle_deg": "rotation of both initial cable directions about [initial].cable_axis, deg",
    "cable1_angle_deg": "rotation of cable 1's initial direction about [initial].cable_axis, deg",
    "cable2_angle_deg": "rotation of cable 2's initial direction about [initial].cable_axis, deg",
    "cable_rate_rad_s": "initial angular velocity of both cables about [initial].cable_rate_axis, "
    "rad/s",
    "cable1_rate_rad_s": "initial angular velocity of cable 1 about [initial].cable_rate_axis, "
    "rad/s",
    "cable2_rate_rad_s": "initial angular velocity of cable 2 about [initial].cable_rate_axis, "
    "rad/s",
    "k": "the separation degree of freedom k of the gains, 1/s^2",
}
_GAIN_FIELDS = tuple(f.name for f in dataclasses.fields(Gains))
_PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(SystemParams))
_GROUPS = {"gains": _GAIN_FIELDS, "params": _PARAM_FIELDS, "plant": _PARAM_FIELDS}

#: Columns of a row after the run id and the inputs: (name, SQLite type).
RESULT_COLUMNS: tuple[tuple[str, str], ...] = (
    ("status", "TEXT"),
    ("t_event_s", "REAL"),
    ("t_end_s", "REAL"),
    ("final_position_error_m", "REAL"),
    ("peak_position_error_m", "REAL"),
    ("final_theta_deg", "REAL"),
    ("min_tension_N", "REAL"),
    ("min_T_cl_norm_N", "REAL"),
    ("min_n_dot_r", "REAL"),
    ("max_constraint_drift", "REAL"),
    ("wellposedness_slack", "REAL"),
    ("steps", "INTEGER"),
    ("nfev", "INTEGER"),
    ("wall_time_s", "REAL"),
    ("message", "TEXT"),
)
#: Status of a run whose simulation raised (the exception's text is the row's message).
ERROR_STATUS = "ERROR"

_TOP_KEYS = ("sweep", "simulation", "initial", "axes", "random", "plot")
_SWEEP_KEYS = ("name", "scenario", "t_final", "overrides", "description")
_SIMULATION_DEFAULTS: dict[str, Any] = {
    "rtol": 1e-6,
    "atol": 1e-6,
    "sample_dt": 0.05,
    "compiled": "auto",
}
_INITIAL_DEFAULTS: dict[str, Any] = {
    "relative_to": "reference",
    "velocity": "scenario",
    "position_direction": [0.0, 0.0, 1.0],
    "attitude_axis": [0.0, 0.0, 1.0],
    "cable_axis": [0.0, 1.0, 0.0],
    "cable_rate_axis": [0.0, 1.0, 0.0],
    "thrust": "scenario",
}
_INITIAL_CHOICES = {
    "relative_to": ("reference", "scenario"),
    "velocity": ("scenario", "reference"),
    "thrust": ("scenario", "cable"),
}
_GRID_KINDS = ("linspace", "geomspace", "values")
_RANDOM_KINDS = ("uniform", "normal")


class SweepError(ValueError):
    """A sweep file or output directory that cannot be used; the message says which and why."""


class SweepBusyError(SweepError):
    """Another sweep is running into the same output directory (it holds the lock)."""


#: A sweep name: it becomes part of a directory name (``out/sweep-NAME``) and of comments.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


def _safe_name(stem: str) -> str:
    """A file stem made into a sweep name: other characters become ``-`` (``my sweep`` ->
    ``my-sweep``)."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "-", stem).lstrip("._-")[:64].replace("..", "-")
    return name or "sweep"


def _check_name(source: str, name: Any) -> str:
    if not isinstance(name, str) or not _NAME.fullmatch(name) or ".." in name:
        shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
        raise _fail(
            source,
            f"[sweep] name must be 1 to 64 letters, digits, '.', '_' or '-', starting with a "
            f"letter or digit and without '..' (it names the output directory), got {shown}",
        )
    return name


# --- the definition -------------------------------------------------------------------------


@dataclass(frozen=True)
class Axis:
    """One axis of a sweep: a grid of values or a random distribution.

    Attributes
    ----------
    name : str
        As in the sweep file (``attitude_error_deg``, ``k``, ``gains.kp``...).
    spec : dict
        The axis as written: one of ``linspace = [start, stop, num]``,
        ``geomspace = [start, stop, num]``, ``values = [...]``, ``uniform = [low, high]``,
        ``normal = [mean, std]``.
    """

    name: str
    spec: Mapping[str, Any]

    @property
    def kind(self) -> str:
        return next(iter(self.spec))

    @property
    def is_random(self) -> bool:
        return self.kind in _RANDOM_KINDS

    @property
    def column(self) -> str:
        """The database column: the name with ``.`` replaced by ``_``."""
        return self.name.replace(".", "_")

    @property
    def group(self) -> str:
        """``"state"``, ``"gains"``, ``"params"`` or ``"plant"``."""
        if self.name == "k":
            return "gains"
        head = self.name.split(".", 1)[0]
        return head if head in _GROUPS and "." in self.name else "state"

    @property
    def field(self) -> str:
        """The Gains or SystemParams field set by a gains/params/plant axis."""
        return "k" if self.name == "k" else self.name.split(".", 1)[-1]

    def values(self) -> NDArray[np.float64]:
        """The grid's values (grid axes only)."""
        kind, arg = self.kind, self.spec[self.kind]
        if kind == "values":
            return np.asarray(arg, dtype=float)
        start, stop, num = arg
        fn = np.linspace if kind == "linspace" else np.geomspace
        return np.asarray(fn(float(start), float(stop), int(num)), dtype=float)

    def draw(self, rng: np.random.Generator, samples: int) -> NDArray[np.float64]:
        """``samples`` seeded draws (random axes only)."""
        a, b = (float(v) for v in self.spec[self.kind])
        if self.kind == "uniform":
            return rng.uniform(a, b, samples)
        return rng.normal(a, b, samples)


@dataclass(frozen=True)
class SweepDefinition:
    """A resolved sweep: everything that decides which runs there are and what they compute.

    Build it with :func:`load_sweep` (from a file or a preset) or :func:`parse_sweep` (from a
    dict). :attr:`digest` identifies the runs: two definitions with the same digest have the
    same runs with the same ids (the name, description and plot settings do not enter it).
    """

    name: str
    scenario: str
    scenario_sha256: str | None
    overrides: tuple[str, ...]
    t_final: float
    simulation: Mapping[str, Any]
    initial: Mapping[str, Any]
    axes: tuple[Axis, ...]
    samples: int | None
    seed: int | None
    description: str = ""
    plot: Mapping[str, Any] = field(default_factory=dict)
    #: The scenario file's text, shipped to workers that cannot read its path (not hashed).
    scenario_text: str | None = None

    def __post_init__(self) -> None:
        _check_name("<definition>", self.name)

    # -- identity ------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The resolved sweep file as nested dicts (what :attr:`to_toml` writes)."""
        sweep: dict[str, Any] = {"name": self.name, "scenario": self.scenario}
        if self.scenario_sha256:
            sweep["scenario_sha256"] = self.scenario_sha256
        sweep["t_final"] = self.t_final
        if self.description:
            sweep["description"] = self.description
        if self.overrides:
            sweep["overrides"] = list(self.overrides)
        out: dict[str, Any] = {
            "sweep": sweep,
            "simulation": dict(self.simulation),
            "initial": dict(self.initial),
            "axes": {a.name: dict(a.spec) for a in self.axes},
        }
        if self.samples is not None:
            out["random"] = {"samples": self.samples, "seed": self.seed}
        if self.plot:
            out["plot"] = dict(self.plot)
        return out

    @property
    def digest(self) -> str:
        """SHA-256 of what decides the runs (canonical JSON)."""
        d = self.to_dict()
        for key in ("name", "description"):
            d["sweep"].pop(key, None)
        d.pop("plot", None)
        text = json.dumps(d, separators=(",", ":"), allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()

    def to_toml(self) -> str:
        """The resolved sweep file: a sweep file that :func:`load_sweep` reads back unchanged."""
        header = (
            f"# Resolved sweep file of tetherbar sweep '{self.name}' ({self.n_runs} runs).\n"
            f"# digest {self.digest}\n"
        )
        return header + _toml_dumps(self.to_dict())

    def payload(self) -> str:
        """What a worker needs to run any of this sweep's runs (JSON)."""
        return json.dumps(
            {"definition": self.to_dict(), "scenario_text": self.scenario_text},
            separators=(",", ":"),
        )

    # -- the runs ------------------------------------------------------------------------

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.is_random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.is_random)

    @property
    def columns(self) -> tuple[str, ...]:
        """Input columns of a row, in axis order."""
        return tuple(a.column for a in self.axes)

    @property
    def n_runs(self) -> int:
        n = math.prod(len(a.values()) for a in self.grid_axes)
        return n * (self.samples or 1)

    @property
    def n_structures(self) -> int:
        """How many distinct (parameters, gains, plant) the runs have: controllers to build."""
        grid = math.prod(len(a.values()) for a in self.grid_axes if a.group != "state")
        random_structure = any(a.group != "state" for a in self.random_axes)
        return grid * ((self.samples or 1) if random_structure else 1)

    def runs(self) -> Iterator[tuple[int, dict[str, float]]]:
        """``(run_id, inputs)`` of every run, lazily (memory flat in the number of runs)."""
        grid = self.grid_axes
        randoms = self.random_axes
        draws: NDArray[np.float64] = np.zeros((self.samples or 1, 0))
        if randoms:
            rng = np.random.default_rng(self.seed)
            draws = np.column_stack([a.draw(rng, int(self.samples or 0)) for a in randoms])
        per_point = len(draws)
        order = [a.name for a in self.axes]
        for i, point in enumerate(product(*(a.values().tolist() for a in grid))):
            for j in range(per_point):
                values = {a.name: float(v) for a, v in zip(grid, point, strict=True)}
                values.update({a.name: float(draws[j, q]) for q, a in enumerate(randoms)})
                yield i * per_point + j, {name: values[name] for name in order}


# --- TOML out (the subset a sweep file uses) ------------------------------------------------


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML: {v!r}")


def _toml_key(k: str) -> str:
    bare = k.replace("_", "").replace("-", "").isalnum() and k.isascii()
    return k if bare else json.dumps(k)


def _toml_dumps(doc: Mapping[str, Mapping[str, Any]]) -> str:
    parts = []
    for table, body in doc.items():
        lines = [f"[{table}]"]
        lines += [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in body.items()]
        parts.append("\n".join(lines))
    return "\n\n".join(parts) + "\n"


# --- reading and validating a sweep file ----------------------------------------------------


def presets() -> dict[str, str]:
    """The sweep files shipped with tetherbar: name -> TOML text."""
    root = resources.files("tetherbar").joinpath("data", "sweeps")
    return {
        p.name.removesuffix(".toml"): p.read_text()
        for p in sorted(root.iterdir(), key=lambda q: q.name)
        if p.name.endswith(".toml")
    }


def load_sweep(path_or_preset: str | os.PathLike[str]) -> SweepDefinition:
    """Read, validate and resolve a sweep file, or a preset by name (``tension-map``).

    Parameters
    ----------
    path_or_preset : str or path
        A TOML file, or the name of a shipped preset (:func:`presets`), with or without
        ``.toml``.

    Returns
    -------
    SweepDefinition

    Raises
    ------
    SweepError
        The file does not exist or is not TOML, a table or key is unknown (an unknown axis is
        named), a grid is empty, a value is of the wrong kind, or the base scenario cannot be
        loaded.

    Examples
    --------
    >>> d = load_sweep("tension-map")
    >>> d.n_runs, [a.name for a in d.axes]
    (323, ['attitude_error_deg', 'position_offset_m'])
    """
    path = Path(path_or_preset)
    if path.is_file():
        text = _read_text(path, "sweep file")
        source, base_dir, stem = str(path), path.resolve().parent, _safe_name(path.stem)
    elif path.exists():
        raise SweepError(f"sweep file {str(path)!r} is not a file (expected a sweep .toml file)")
    else:
        name = str(path_or_preset).removesuffix(".toml")
        shipped = presets()
        if name not in shipped:
            raise SweepError(
                f"sweep file {str(path_or_preset)!r} does not exist and is not a preset; "
                f"presets: {', '.join(shipped) or 'none'}"
            )
        text, source, base_dir, stem = shipped[name], f"preset {name!r}", None, name
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file {source}: not valid TOML ({exc})") from exc
    return parse_sweep(doc, base_dir=base_dir, default_name=stem, source=source)


def _fail(source: str, what: str) -> SweepError:
    return SweepError(f"sweep file {source}: {what}")


def _read_text(path: Path, what: str) -> str:
    """A text file as UTF-8 (a leading byte-order mark is accepted and dropped)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SweepError(f"{what} {str(path)!r}: cannot read it ({exc.strerror})") from exc
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SweepError(
            f"{what} {str(path)!r} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start}); expected a TOML file saved as UTF-8"
        ) from exc


def _check_keys(source: str, table: str, got: Mapping[str, Any], allowed: Sequence[str]) -> None:
    for key in got:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise _fail(
                source,
                f"unknown key {key!r} in [{table}]{hint}; expected one of {', '.join(allowed)}",
            )


def _number(source: str, where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(source, f"{where} must be a finite number, got {v!r}")
    return float(v)


def _vector(source: str, where: str, v: Any) -> list[float]:
    if not isinstance(v, list) or len(v) != 3:
        raise _fail(source, f"{where} must be a list of 3 numbers, got {v!r}")
    vec = [_number(source, where, x) for x in v]
    if math.hypot(*vec) == 0.0:
        raise _fail(source, f"{where} must be a non-zero vector, got {v!r}")
    return vec


def _flatten_axes(axes: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """``gains.kp = {...}`` (a TOML dotted key, i.e. a nested table) -> ``("gains.kp", {...})``."""
    flat: list[tuple[str, Any]] = []
    for name, spec in axes.items():
        if name in _GROUPS and isinstance(spec, Mapping) and not (set(spec) & _axis_kinds()):
            for sub, sub_spec in spec.items():
                flat.append((f"{name}.{sub}", sub_spec))
        else:
            flat.append((name, spec))
    return flat


def _axis_kinds() -> set[str]:
    return set(_GRID_KINDS) | set(_RANDOM_KINDS)


def _known_axes() -> list[str]:
    names = list(AXES)
    for group, fields_ in _GROUPS.items():
        names += [f"{group}.{f}" for f in fields_]
    return names


def _parse_axis(source: str, name: str, spec: Any) -> Axis:
    known = _known_axes()
    if name not in known:
        close = difflib.get_close_matches(name, known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise _fail(
            source,
            f"unknown axis {name!r}{hint}; axes: {', '.join(AXES)}, gains.<field>, "
            "params.<field>, plant.<field>",
        )
    where = f"axis {name!r}"
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in _axis_kinds():
        raise _fail(
            source,
            f"{where} must be a table with exactly one of {', '.join(sorted(_axis_kinds()))}, "
            f"e.g. {name} = {{ linspace = [0.0, 1.0, 5] }}; got {spec!r}",
        )
    kind, arg = next(iter(spec.items()))
    if kind == "values":
        if not isinstance(arg, list):
            raise _fail(source, f"{where}: values must be a list of numbers, got {arg!r}")
        if not arg:
            raise _fail(source, f"{where} has an empty grid (values = []); give at least one value")
        clean: Any = [_number(source, f"{where} values", v) for v in arg]
    elif kind in ("linspace", "geomspace"):
        if not (isinstance(arg, list) and len(arg) == 3):
            raise _fail(source, f"{where}: {kind} must be [start, stop, num], got {arg!r}")
        start, stop = (_number(source, f"{where} {kind}", v) for v in arg[:2])
        num = arg[2]
        if isinstance(num, bool) or not isinstance(num, int):
            raise _fail(source, f"{where}: {kind} num must be an integer, got {num!r}")
        if num < 1:
            raise _fail(source, f"{where} has an empty grid ({kind} num = {num}); use num >= 1")
        if kind == "geomspace" and not (start * stop > 0):
            raise _fail(
                source, f"{where}: geomspace needs start and stop of the same sign, non-zero"
            )
        clean = [start, stop, num]
    else:
        if not (isinstance(arg, list) and len(arg) == 2):
            raise _fail(source, f"{where}: {kind} must be [a, b], got {arg!r}")
        a, b = (_number(source, f"{where} {kind}", v) for v in arg)
        if kind == "uniform" and not a < b:
            raise _fail(source, f"{where}: uniform needs low < high, got [{a!r}, {b!r}]")
        if kind == "normal" and not b > 0:
            raise _fail(source, f"{where}: normal needs a standard deviation > 0, got {b!r}")
        clean = [a, b]
    return Axis(name=name, spec={kind: clean})


def parse_sweep(
    doc: Mapping[str, Any],
    *,
    base_dir: Path | None = None,
    default_name: str = "sweep",
    source: str = "<dict>",
) -> SweepDefinition:
    """Validate and resolve a sweep given as nested dicts (the parsed TOML); see :func:`load_sweep`.

    ``base_dir`` resolves a relative scenario path; the base scenario is loaded once here to
    check it and the values of the gains and parameter axes.
    """
    _check_keys(source, "top level", doc, _TOP_KEYS)
    for key in _TOP_KEYS:
        if key in doc and not isinstance(doc[key], Mapping):
            raise _fail(source, f"[{key}] must be a table, got {doc[key]!r}")
    sw = doc.get("sweep", {})
    _check_keys(source, "sweep", sw, (*_SWEEP_KEYS, "scenario_sha256"))
    if "scenario" not in sw:
        raise _fail(source, '[sweep] needs scenario = "paper-circle" (a preset or a file)')
    scenario = sw["scenario"]
    if not isinstance(scenario, str) or not scenario:
        raise _fail(source, f"[sweep] scenario must be a string, got {scenario!r}")
    name = _check_name(source, sw.get("name", _safe_name(default_name)))
    description = sw.get("description", "")
    if not isinstance(description, str):
        raise _fail(source, f"[sweep] description must be a string, got {description!r}")
    overrides = _overrides(source, sw.get("overrides", []))

    scenario_text: str | None = None
    scenario_sha: str | None = None
    spath = Path(scenario) if base_dir is None else base_dir / scenario
    if _looks_like_file(scenario) or spath.is_file():
        if not spath.is_file():
            raise _fail(source, f"[sweep] scenario {scenario!r}: no such file ({spath})")
        try:
            scenario_text = _read_text(spath, "scenario file")
        except SweepError as exc:
            raise _fail(source, f"[sweep] scenario {scenario!r}: {exc}") from exc
        scenario_sha = hashlib.sha256(scenario_text.encode()).hexdigest()
        scenario = str(spath.resolve())
        recorded = sw.get("scenario_sha256")
        if recorded is not None and recorded != scenario_sha:
            raise _fail(
                source,
                f"[sweep] scenario {scenario!r} has changed since this sweep was resolved "
                f"(sha256 {scenario_sha[:12]}, recorded {str(recorded)[:12]}): restore it or "
                "drop scenario_sha256 and use a new output directory",
            )
    base = _load_base(scenario, overrides, scenario_text, source)

    t_final = sw.get("t_final", base.t_final)
    t_final = _number(source, "[sweep] t_final", t_final)
    if t_final <= 0:
        raise _fail(source, f"[sweep] t_final must be > 0 s, got {t_final!r}")

    sim = dict(_SIMULATION_DEFAULTS)
    _check_keys(source, "simulation", doc.get("simulation", {}), tuple(_SIMULATION_DEFAULTS))
    sim.update(doc.get("simulation", {}))
    for key in ("rtol", "atol", "sample_dt"):
        sim[key] = _number(source, f"[simulation] {key}", sim[key])
        if sim[key] <= 0:
            raise _fail(source, f"[simulation] {key} must be > 0, got {sim[key]!r}")
    if sim["compiled"] not in (True, False, "auto"):
        got = sim["compiled"]
        raise _fail(source, f'[simulation] compiled must be true, false or "auto", got {got!r}')

    init = dict(_INITIAL_DEFAULTS)
    _check_keys(source, "initial", doc.get("initial", {}), tuple(_INITIAL_DEFAULTS))
    init.update(doc.get("initial", {}))
    for key, choices in _INITIAL_CHOICES.items():
        if init[key] not in choices:
            raise _fail(
                source, f"[initial] {key} must be one of {', '.join(choices)}, got {init[key]!r}"
            )
    for key in ("position_direction", "attitude_axis", "cable_axis", "cable_rate_axis"):
        init[key] = _vector(source, f"[initial] {key}", init[key])

    raw_axes = doc.get("axes", {})
    if not raw_axes:
        raise _fail(source, "[axes] is missing or empty: name at least one axis")
    axes = tuple(_parse_axis(source, n, s) for n, s in _flatten_axes(raw_axes))
    columns = [a.column for a in axes]
    if "k" in [a.name for a in axes] and "gains.k" in [a.name for a in axes]:
        raise _fail(source, "axes 'k' and 'gains.k' are the same axis: keep one")
    if len(set(columns)) != len(columns):
        raise _fail(source, f"an axis is given twice: {columns}")
    both = {"cable_angle_deg", "cable1_angle_deg", "cable2_angle_deg"} & set(columns)
    if "cable_angle_deg" in both and len(both) > 1:
        raise _fail(source, "cable_angle_deg sets both cables: do not combine it with cable1/2")
    rates = {"cable_rate_rad_s", "cable1_rate_rad_s", "cable2_rate_rad_s"} & set(columns)
    if "cable_rate_rad_s" in rates and len(rates) > 1:
        raise _fail(source, "cable_rate_rad_s sets both cables: do not combine it with cable1/2")
    if {"params", "plant"} <= {a.group for a in axes}:
        raise _fail(source, "params.* sets the plant too: do not combine params.* and plant.*")

    rnd = doc.get("random", {})
    _check_keys(source, "random", rnd, ("samples", "seed"))
    samples: int | None = None
    seed: int | None = None
    if any(a.is_random for a in axes):
        samples, seed = rnd.get("samples"), rnd.get("seed", 0)
        for key, v in (("samples", samples), ("seed", seed)):
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "samples" else 0):
                raise _fail(
                    source,
                    f"[random] {key} must be an integer >= {1 if key == 'samples' else 0} "
                    f"(random axes: {', '.join(a.name for a in axes if a.is_random)}), got {v!r}",
                )
    elif rnd:
        raise _fail(source, "[random] is given but no axis is random (uniform or normal)")

    plot = dict(doc.get("plot", {}))
    _check_keys(source, "plot", plot, ("x", "y", "position_tol_m", "theta_tol_deg"))
    for key in ("x", "y"):
        if key in plot and plot[key] not in [a.name for a in axes] + columns:
            raise _fail(source, f"[plot] {key} = {plot[key]!r} is not an axis of this sweep")

    _check_axis_values(source, base, axes)
    if init["relative_to"] == "reference" and "attitude_error_deg" in columns:
        n_ref = base.reference.evaluate(0.0, order=0)["n"][0]
        if np.linalg.norm(np.cross(init["attitude_axis"], n_ref)) < 1e-9 * np.linalg.norm(
            init["attitude_axis"]
        ):
            raise _fail(
                source,
                f"[initial] attitude_axis {init['attitude_axis']} is along the bar's "
                f"reference direction n*(0) = {n_ref.tolist()}: rotating about it changes "
                "nothing; choose an axis normal to the bar",
            )

    definition = SweepDefinition(
        name=name,
        scenario=scenario,
        scenario_sha256=scenario_sha,
        overrides=tuple(overrides),
        t_final=t_final,
        simulation=sim,
        initial=init,
        axes=axes,
        samples=samples,
        seed=seed,
        description=description,
        plot=plot,
        scenario_text=scenario_text,
    )
    if sim["compiled"] == "auto":
        per = definition.n_runs / max(definition.n_structures, 1)
        sim["compiled"] = bool(per >= COMPILE_THRESHOLD)
    return definition


def _looks_like_file(name: str) -> bool:
    return name.endswith((".toml", ".json")) or os.sep in name or "/" in name


def _check_axis_values(source: str, base: _Base, axes: Sequence[Axis]) -> None:
    """Gains and parameters are validated on construction: try every grid value (and the
    bounds of a uniform axis) once here, so that a bad value is a usage error, not a row."""
    for a in axes:
        if a.group == "state":
            continue
        obj: Gains | SystemParams = base.gains if a.group == "gains" else base.params
        probe = a.values().tolist() if not a.is_random else (
            list(a.spec["uniform"]) if a.kind == "uniform" else []
        )  # fmt: skip
        for v in probe:
            try:
                obj.replace(**{a.field: v})
            except (TypeError, ValueError) as exc:
                raise _fail(source, f"axis {a.name!r}: value {v!r} is not allowed ({exc})") from exc


# --- the base scenario ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Base:
    """What a sweep needs of its base scenario."""

    params: SystemParams
    gains: Gains
    reference: PoseReference
    zbar0: NDArray[np.float64]
    t_final: float
    mode: str
    throttle: str = "cascade"
    #: ``simulate`` options of the scenario that the sweep keeps (method, dt, max_step).
    sim_options: Mapping[str, Any] = field(default_factory=dict)
    #: The initial state is the controller's equilibrium: it depends on the gains.
    equilibrium_start: bool = False


def _load_base(
    scenario: str, overrides: Sequence[str], scenario_text: str | None, source: str
) -> _Base:
    """The base scenario, through :func:`tetherbar.scenario.load_scenario`."""
    from .. import scenario as _scenario

    with contextlib.ExitStack() as stack:
        target: Any = scenario
        if scenario_text is not None and not Path(scenario).is_file():
            # a worker on another machine: the file travels with the sweep (removed after)
            tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="tetherbar-")))
            target = tmp / Path(scenario).name
            target.write_text(scenario_text, encoding="utf-8")
        try:
            sc = _scenario.load_scenario(target, list(overrides))
        except (OSError, ValueError) as exc:
            raise _fail(source, f"[sweep] scenario {scenario!r}: {exc}") from exc
        return _adapt(sc)


def _adapt(sc: Any) -> _Base:
    """A :class:`tetherbar.scenario.Scenario` as a :class:`_Base`."""
    equilibrium = sc.initial.get("kind") == "equilibrium"
    opts = sc.simulate_options()
    return _Base(
        params=sc.params,
        gains=sc.gains,
        reference=sc.build_reference(),
        zbar0=np.asarray(sc.initial_state(), dtype=float),
        t_final=float(sc.duration),
        mode=sc.mode,
        throttle=sc.throttle,
        sim_options={k: opts[k] for k in ("method", "dt", "max_step") if k in opts},
        equilibrium_start=equilibrium,
    )


def _overrides(source: str, raw: Any) -> list[str]:
    """``[sweep] overrides``: a list of ``"key.path=value"`` or a table of them."""
    if isinstance(raw, list) and all(isinstance(x, str) for x in raw):
        return list(raw)
    if isinstance(raw, Mapping):
        flat: list[str] = []

        def walk(prefix: str, table: Mapping[str, Any]) -> None:
            for k, v in table.items():
                if isinstance(v, Mapping):
                    walk(f"{prefix}{k}.", v)
                else:
                    flat.append(f"{prefix}{k}={_toml_value(v)}")

        walk("", raw)
        return flat
    raise _fail(source, f'[sweep] overrides must be a list of "key=value" or a table, got {raw!r}')


# --- one run ------------------------------------------------------------------------------


def _rotate(v: NDArray[np.float64], axis: Sequence[float], angle: float) -> NDArray[np.float64]:
    """Rodrigues' rotation of ``v`` about the unit ``axis`` by ``angle`` (rad)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(v * c + np.cross(a, v) * s + a * (a @ v) * (1.0 - c), dtype=float)


def initial_state(
    base_params: SystemParams,
    zbar0: NDArray[np.float64],
    reference: PoseReference,
    plant: SystemParams,
    initial: Mapping[str, Any],
    inputs: Mapping[str, float],
) -> NDArray[np.float64]:
    """The initial ``zbar`` of one run: the scenario's state moved along the state axes.

    Parameters
    ----------
    base_params : SystemParams
        Parameters ``zbar0`` is admissible for (its cable directions and rates are read with
        them).
    zbar0 : ndarray, shape (30,)
        The base scenario's initial state.
    reference : PoseReference
    plant : SystemParams
        Parameters of the plant of this run: the result is admissible for them.
    initial : mapping
        The ``[initial]`` table (see the module docstring).
    inputs : mapping
        The run's axis values (only the state axes are read).

    Returns
    -------
    ndarray, shape (30,)

    Notes
    -----
    With ``relative_to = "reference"`` the bar starts at ``p*(0) + offset`` with direction
    ``R(attitude_axis, attitude_error) n*(0)``: a zero offset and error put the bar on its
    reference. With ``"scenario"`` the same moves apply to the scenario's ``p(0), n(0)``. Cable
    directions are the scenario's turned by the cable angles about ``cable_axis``; their
    angular velocities are the scenario's plus the rates about ``cable_rate_axis``. The state
    is rebuilt by ``g3^{-1}`` (:func:`tetherbar.transforms.admissible_state`), so it is on the
    manifold.
    """
    x = np.asarray(to_cascade(base_params, zbar0[:24]), dtype=float)
    p, v, n, omega = x[0:3], x[3:6], x[6:9], x[9:12]
    ns = [x[12:15], x[15:18]]
    ws = [x[18:21], x[21:24]]
    r = zbar0[24:30].reshape(2, 3)
    if initial["relative_to"] == "reference" or initial["velocity"] == "reference":
        ref = reference.evaluate(0.0, order=1)
        if initial["relative_to"] == "reference":
            p, n = ref["p"][0], ref["n"][0]
        if initial["velocity"] == "reference":
            v, omega = ref["p"][1], np.cross(ref["n"][0], ref["n"][1])
    get = inputs.get
    direction = np.asarray(initial["position_direction"], dtype=float)
    offset = get("position_offset_m", 0.0) * direction / np.linalg.norm(direction)
    offset = offset + [get(f"position_offset_{c}_m", 0.0) for c in "xyz"]
    p = p + offset
    n = _rotate(n, initial["attitude_axis"], math.radians(get("attitude_error_deg", 0.0)))
    both_angle, both_rate = get("cable_angle_deg", 0.0), get("cable_rate_rad_s", 0.0)
    rate_axis = np.asarray(initial["cable_rate_axis"], dtype=float)
    rate_axis = rate_axis / np.linalg.norm(rate_axis)
    for i in range(2):
        angle = get(f"cable{i + 1}_angle_deg", 0.0) + both_angle
        ns[i] = _rotate(ns[i], initial["cable_axis"], math.radians(angle))
        ws[i] = ws[i] + (get(f"cable{i + 1}_rate_rad_s", 0.0) + both_rate) * rate_axis
    if initial["thrust"] == "cable":
        r = np.stack(ns)
    return admissible_state(plant, p, n, ns[0], ns[1], v, omega, ws[0], ws[1], r=r)


def _finite(x: Any) -> float | None:
    v = float(x)
    return v if math.isfinite(v) else None


@contextlib.contextmanager
def _build_lock(key: str | None) -> Iterator[None]:
    """Serialise the compilation of one structure across this user's processes.

    Two workers that start on the same structure would otherwise both compile it (about 15 s
    of CPU each); with the lock the second one waits and loads the first one's shared
    libraries from the disk cache. The lock file is in the user's cache directory
    (:func:`tetherbar.symbolic.backend.cache_lock`), not in a shared temporary directory.
    """
    if key is None:
        yield
        return
    with cache_lock("sweep-build\0" + key):
        yield


class _Worker:
    """A worker's state for one sweep: its base scenario and controllers by structure."""

    #: Controllers kept per worker (least recently used dropped first).
    MAX_CONTROLLERS = 8

    def __init__(self, payload: Mapping[str, Any]) -> None:
        d = payload["definition"]
        sw = d["sweep"]
        self.base = _load_base(
            sw["scenario"], sw.get("overrides", []), payload.get("scenario_text"), "worker"
        )
        self.t_final = float(sw["t_final"])
        self.simulation = d["simulation"]
        self.initial = d["initial"]
        self.axes = [Axis(name, spec) for name, spec in d["axes"].items()]
        self.controllers: OrderedDict[tuple[Any, ...], Controller] = OrderedDict()

    def controller(self, params: SystemParams, gains: Gains, plant: SystemParams) -> Controller:
        key = (params, gains, plant)
        if key in self.controllers:
            self.controllers.move_to_end(key)
            return self.controllers[key]
        b = self.base
        compiled = bool(self.simulation["compiled"])
        with _build_lock(repr((key, b.reference, b.mode, b.throttle)) if compiled else None):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # well-posedness: reported in the row instead
                ctrl = Controller(params, gains, b.reference, mode=b.mode,  # type: ignore[arg-type]
                                  throttle=b.throttle,  # type: ignore[arg-type]
                                  compiled=compiled)  # fmt: skip
                closed_loop(ctrl, plant, "vehicle")  # compile (or load) now, under the lock
        self.controllers[key] = ctrl
        while len(self.controllers) > self.MAX_CONTROLLERS:
            self.controllers.popitem(last=False)
        return ctrl

    def run(self, run_id: int, inputs: Mapping[str, float]) -> dict[str, Any]:
        b = self.base
        wall0 = time.perf_counter()
        row: dict[str, Any] = {"run_id": int(run_id)}
        row.update({a.column: float(inputs[a.name]) for a in self.axes})
        try:
            changes: dict[str, dict[str, float]] = {"gains": {}, "params": {}, "plant": {}}
            for a in self.axes:
                if a.group != "state":
                    changes[a.group][a.field] = float(inputs[a.name])
            gains = b.gains.replace(**changes["gains"]) if changes["gains"] else b.gains
            params = b.params.replace(**changes["params"]) if changes["params"] else b.params
            plant = params.replace(**changes["plant"]) if changes["plant"] else params
            ctrl = self.controller(params, gains, plant)
            if b.equilibrium_start:
                start, start_params = np.asarray(ctrl.equilibrium(0.0), dtype=float), params
            else:
                start, start_params = b.zbar0, b.params
            zbar0 = initial_state(start_params, start, b.reference, plant, self.initial, inputs)
            sim = self.simulation
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = simulate(plant, ctrl, zbar0, self.t_final, rtol=sim["rtol"],
                               atol=sim["atol"], sample_dt=sim["sample_dt"],
                               **b.sim_options)  # fmt: skip
            ep = np.linalg.norm(res.e_p, axis=1)
            row.update(
                status=res.status.name,
                t_event_s=None if res.t_event is None else float(res.t_event),
                t_end_s=float(res.t[-1]),
                final_position_error_m=_finite(ep[-1]),
                peak_position_error_m=_finite(np.max(ep)),
                final_theta_deg=_finite(np.degrees(res.theta[-1])),
                min_tension_N=_finite(np.min(res.tensions)),
                min_T_cl_norm_N=_finite(np.min(res.T_cl_norm)),
                min_n_dot_r=None if res.n_dot_r is None else _finite(np.min(res.n_dot_r)),
                max_constraint_drift=_finite(np.max(res.constraint_drift)),
                wellposedness_slack=_finite(ctrl.well_posedness.rigorous_slack),
                steps=int(res.stats.get("steps", 0)),
                nfev=int(res.stats.get("nfev", 0)),
                message=res.message,
            )
        except Exception as exc:  # noqa: BLE001 - a run's failure is data, kept in its row
            row.update({name: None for name, _ in RESULT_COLUMNS})
            row.update(status=ERROR_STATUS, message=f"{type(exc).__name__}: {exc}")
        row["wall_time_s"] = time.perf_counter() - wall0
        return row


_LOCAL = threading.local()


def run_task(payload: str, run_id: int, inputs: Mapping[str, float]) -> dict[str, Any]:
    """Simulate one run of a sweep and return its row: the task of every worker.

    Parameters
    ----------
    payload : str
        :meth:`SweepDefinition.payload` (JSON). Each worker (each thread, as CasADi's buffers
        are not thread-safe) parses it once and keeps the controllers it builds.
    run_id : int
    inputs : mapping
        The run's axis values, by axis name.

    Returns
    -------
    dict
        ``run_id``, the inputs by column and :data:`RESULT_COLUMNS`.
    """
    cache: OrderedDict[str, _Worker] | None = getattr(_LOCAL, "workers", None)
    if cache is None:
        cache = _LOCAL.workers = OrderedDict()
    worker = cache.get(payload)
    if worker is None:
        worker = cache[payload] = _Worker(json.loads(payload))
        while len(cache) > 2:
            cache.popitem(last=False)
    return worker.run(run_id, inputs)


# --- the store ---------------------------------------------------------------------------------


class _Store:
    """``runs.sqlite``: one row per run, committed as it arrives; the definition in ``meta``."""

    def __init__(self, path: Path, definition: SweepDefinition) -> None:
        self.path = path
        self.columns = ["run_id", *definition.columns, *(n for n, _ in RESULT_COLUMNS)]
        _check_sqlite_file(path, missing_ok=True)
        try:
            self.db = sqlite3.connect(path)
        except sqlite3.DatabaseError as exc:
            raise SweepError(f"{path}: cannot open the sweep database ({exc})") from exc
        try:
            # checked before anything is written: a foreign database is left as it was
            fresh = _check_tables(self.db, path, empty_ok=True)
            self.db.execute("PRAGMA journal_mode=WAL")
            # WAL with synchronous=NORMAL: a committed row survives the process being killed
            self.db.execute("PRAGMA synchronous=NORMAL")
            self._init(definition, fresh)
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise _not_a_sweep(path, str(exc)) from exc
        except SweepError:
            self.db.close()
            raise
        marks = ", ".join("?" for _ in self.columns)
        names = ", ".join(_quote(c) for c in self.columns)
        self._insert = f"INSERT OR REPLACE INTO runs ({names}) VALUES ({marks})"

    def _init(self, definition: SweepDefinition, fresh: bool) -> None:
        db = self.db
        if not fresh:
            meta = dict(db.execute("SELECT key, value FROM meta"))
            if meta.get("schema_version") != str(SCHEMA_VERSION):
                raise SweepError(
                    f"{self.path} was written by another version of tetherbar (schema "
                    f"{meta.get('schema_version')}, expected {SCHEMA_VERSION}); use a new --out"
                )
            if meta.get("digest") != definition.digest:
                try:
                    old = json.loads(meta["definition"])["sweep"]["name"]
                except (TypeError, ValueError, KeyError):
                    old = "?"
                raise SweepError(
                    f"{self.path.parent} holds the runs of another sweep ({old!r}, digest "
                    f"{str(meta.get('digest'))[:12]}; this one is {definition.digest[:12]}): "
                    "a sweep resumes only with the same definition; use a new --out"
                )
            stored = [r[1] for r in db.execute("PRAGMA table_info(runs)")]
            if stored != self.columns:
                raise _not_a_sweep(self.path, "its table runs has other columns than this sweep's")
            return
        cols = [f"{_quote(c)} REAL" for c in definition.columns]
        cols += [f"{_quote(n)} {t}" for n, t in RESULT_COLUMNS]
        with db:
            db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
            db.execute(f"CREATE TABLE runs (run_id INTEGER PRIMARY KEY, {', '.join(cols)})")
            db.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [
                    ("schema_version", str(SCHEMA_VERSION)),
                    ("digest", definition.digest),
                    ("definition", json.dumps(definition.to_dict())),
                    ("n_runs", str(definition.n_runs)),
                    ("columns", json.dumps(list(definition.columns))),
                ],
            )

    def done(self) -> set[int]:
        """Run ids already stored (runs that raised are done again)."""
        q = "SELECT run_id FROM runs WHERE status IS NOT ?"
        return {r[0] for r in self.db.execute(q, (ERROR_STATUS,))}

    def insert(self, row: Mapping[str, Any]) -> None:
        with self.db:
            self.db.execute(self._insert, [row.get(c) for c in self.columns])

    def close(self) -> None:
        # back to a rollback journal: the WAL is folded in and removed, one file remains
        with contextlib.suppress(sqlite3.DatabaseError):
            self.db.execute("PRAGMA journal_mode=DELETE")
        self.db.close()


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


_SQLITE_MAGIC = b"SQLite format 3\x00"


def _not_a_sweep(path: Path, detail: str) -> SweepError:
    return SweepError(
        f"{path}: not a tetherbar sweep database ({detail}); expected the {DB_NAME} that "
        "tetherbar sweep writes (tables meta and runs): move it away or use another --out"
    )


def _check_sqlite_file(path: Path, *, missing_ok: bool) -> None:
    """Refuse, before SQLite touches it, a path that is not an SQLite file (empty is one)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if missing_ok:
            return
        raise SweepError(f"{str(path)!r}: no sweep database ({DB_NAME}) there") from None
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep database ({exc.strerror})") from exc
    if not stat.S_ISREG(st.st_mode):
        raise _not_a_sweep(path, "not a regular file")
    if st.st_size == 0:
        return
    try:
        with open(path, "rb") as f:
            head = f.read(len(_SQLITE_MAGIC))
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep database ({exc.strerror})") from exc
    if head != _SQLITE_MAGIC:
        raise _not_a_sweep(path, f"not an SQLite file: it starts with {head[:12]!r}")


def _check_tables(db: sqlite3.Connection, path: Path, *, empty_ok: bool) -> bool:
    """Check that ``db`` is a sweep's database; True when it is an empty one (``empty_ok``)."""
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    if not tables and empty_ok:
        return True
    if not {"meta", "runs"} <= tables:
        listed = ", ".join(sorted(tables))
        shown = listed if len(listed) <= 60 else listed[:57] + "..."
        raise _not_a_sweep(path, f"an SQLite database with tables: {shown or 'none'}")
    try:
        keys = {r[0] for r in db.execute("SELECT key FROM meta")}
    except sqlite3.DatabaseError as exc:
        raise _not_a_sweep(path, f"its table meta has no key column ({exc})") from exc
    missing = {"schema_version", "digest", "definition"} - keys
    if missing:
        raise _not_a_sweep(path, f"its table meta lacks {', '.join(sorted(missing))}")
    return False


def _db_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    db = p / DB_NAME if p.is_dir() else p
    if not db.exists():
        raise SweepError(f"{str(path)!r}: no sweep database ({DB_NAME}) there")
    return db


def _connect_ro(db: Path) -> sqlite3.Connection:
    _check_sqlite_file(db, missing_ok=False)
    try:
        # a file: URI (percent-encoded) so that '?' or '#' in the path are not URI syntax
        conn = sqlite3.connect(db.absolute().as_uri() + "?mode=ro", uri=True)
    except sqlite3.DatabaseError as exc:
        raise SweepError(f"{db}: cannot open the sweep database ({exc})") from exc
    try:
        _check_tables(conn, db, empty_ok=False)
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise _not_a_sweep(db, str(exc)) from exc
    except SweepError:
        conn.close()
        raise
    return conn


def iter_rows(path: str | os.PathLike[str]) -> Iterator[dict[str, Any]]:
    """The rows of a sweep (its directory or database), by run id, one at a time."""
    conn = _connect_ro(_db_path(path))
    try:
        cur = conn.execute("SELECT * FROM runs ORDER BY run_id")
        names = [d[0] for d in cur.description]
        for values in cur:
            yield dict(zip(names, values, strict=True))
    finally:
        conn.close()


def read_rows(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """All rows of a sweep (its directory or database), by run id."""
    return list(iter_rows(path))


def read_definition(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The resolved definition stored with a sweep's rows (as nested dicts)."""
    db = _db_path(path)
    conn = _connect_ro(db)
    try:
        meta = dict(conn.execute("SELECT key, value FROM meta"))
    except sqlite3.DatabaseError as exc:
        raise _not_a_sweep(db, str(exc)) from exc
    finally:
        conn.close()
    try:
        result = json.loads(meta["definition"])
    except (TypeError, ValueError) as exc:
        raise _not_a_sweep(db, f"its stored definition is not JSON ({exc})") from exc
    if not isinstance(result, dict):
        raise _not_a_sweep(db, "its stored definition is not a table")
    return result


def export_rows(
    path: str | os.PathLike[str], fmt: str = "csv", out: str | os.PathLike[str] | None = None
) -> Path:
    """Write a sweep's rows as CSV or Parquet (streamed: memory flat in the number of rows).

    Parameters
    ----------
    path : str or path
        The sweep's output directory (or its database).
    fmt : {"csv", "parquet"}
    out : str or path, optional
        Default: ``runs.csv`` or ``runs.parquet`` next to the database.

    Returns
    -------
    Path
        The file written. Missing values (a run that stopped before a quantity existed, or a
        non-finite one) are empty cells in CSV and nulls in Parquet.
    """
    db = _db_path(path)
    if fmt not in ("csv", "parquet"):
        raise SweepError(f"--format must be csv or parquet, got {fmt!r}")
    target = Path(out) if out is not None else db.parent / f"runs.{fmt}"
    conn = _connect_ro(db)
    try:
        cur = conn.execute("SELECT * FROM runs ORDER BY run_id")
        names = [d[0] for d in cur.description]
        types = {r[1]: r[2] for r in conn.execute("PRAGMA table_info(runs)")}
        if fmt == "csv":
            with open(target, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(names)
                for values in cur:
                    w.writerow(["" if v is None else repr(v) if isinstance(v, float) else v
                                for v in values])  # fmt: skip
        else:
            _write_parquet(cur, names, types, target)
    except OSError as exc:
        raise SweepError(f"cannot write {target} ({exc})") from exc
    finally:
        conn.close()
    return target


def _write_parquet(cur: Any, names: list[str], types: Mapping[str, str], target: Path) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise SweepError(
            "--format parquet needs pyarrow: pip install 'tetherbar[dask]' (or pyarrow)"
        ) from exc
    arrow = {"INTEGER": pa.int64(), "REAL": pa.float64(), "TEXT": pa.string()}
    schema = pa.schema(
        [(n, arrow.get(types.get(n, "").split(" ")[0], pa.float64())) for n in names]
    )
    with pq.ParquetWriter(target, schema) as writer:
        while batch := cur.fetchmany(4096):
            cols = list(zip(*batch, strict=True))
            writer.write_table(pa.table(
                [pa.array(c, type=schema.field(i).type) for i, c in enumerate(cols)],
                schema=schema,
            ))  # fmt: skip


# --- running a sweep ----------------------------------------------------------------------


@dataclass
class SweepReport:
    """How a sweep ran: counts, outcomes and throughput of this invocation."""

    name: str
    out_dir: Path
    total: int
    skipped: int
    completed: int
    wall_time_s: float
    workers: str
    outcomes: Counter[str] = field(default_factory=Counter)
    first_error: str | None = None

    @property
    def runs_per_s(self) -> float:
        return self.completed / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def errors(self) -> int:
        return self.outcomes.get(ERROR_STATUS, 0)


Progress = Callable[[int, int, Mapping[str, Any]], None]


def _start_method() -> str:
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


#: How often a pool worker checks that the sweep's main process is alive, s.
WATCHDOG_PERIOD_S = 0.5
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _exit_with_parent(main_pid: int) -> None:
    """Pool initializer: this worker exits when the sweep's main process dies.

    Without it, a ``SIGKILL``, ``SIGTERM`` or ``SIGHUP`` of the main process leaves the workers
    waiting forever on their task queue (each holds its own end of it), with stdout open. On
    Linux the kernel kills a worker when its parent dies (``prctl(PR_SET_PDEATHSIG)``): the
    main process with ``spawn``; with ``forkserver`` the parent is the fork server, which
    outlives the main process as long as a worker holds its liveness pipe, so everywhere a
    daemon thread also checks every :data:`WATCHDOG_PERIOD_S` that the parent is the same and
    the main process still runs (not a zombie), and ends the worker otherwise.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if not _alive(main_pid):  # died before the prctl took effect
        os._exit(1)
    threading.Thread(
        target=_watchdog, args=(parent, main_pid), name="tetherbar-watchdog", daemon=True
    ).start()


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs. A zombie does not: it has exited and waits for its parent
    to read its status, which a parent blocked reading the sweep's output never does (and
    the workers, holding that output open, would wait for it forever)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            data = f.read()
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel, which cannot tell a zombie
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # another user's process: the pid was reused
            return False
        return True
    state = data[data.rindex(b")") + 2 :][:1]
    return state not in (b"Z", b"X")


def _watchdog(parent: int, main_pid: int) -> None:
    while True:
        time.sleep(WATCHDOG_PERIOD_S)
        if os.getppid() != parent or not _alive(main_pid):
            os._exit(1)


def _pool_rows(
    payload: str,
    todo: Iterable[tuple[int, dict[str, float]]],
    workers: int,
    start_method: str | None,
) -> Iterator[dict[str, Any]]:
    method = start_method or _start_method()
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        # workers fork from a server that has imported tetherbar already (fast start)
        ctx.set_forkserver_preload(["tetherbar.analysis.sweep"])
    pool = cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_exit_with_parent,
        initargs=(os.getpid(),),
    )
    window = 2 * workers + 2
    it = iter(todo)
    pending: set[cf.Future[dict[str, Any]]] = set()
    try:
        for rid, inputs in it:
            pending.add(pool.submit(run_task, payload, rid, inputs))
            if len(pending) >= window:
                break
        while pending:
            done, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                yield fut.result()
            for rid, inputs in it:
                pending.add(pool.submit(run_task, payload, rid, inputs))
                if len(pending) >= window:
                    break
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_rows(
    payload: str,
    digest: str,
    todo: Iterable[tuple[int, dict[str, float]]],
    scheduler: Any,
) -> Iterator[dict[str, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise SweepError(
            "--scheduler needs Dask distributed: pip install 'tetherbar[dask]'"
        ) from exc
    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler!r}: cannot connect ({exc})") from exc
    else:
        client = scheduler
    try:
        nthreads = sum(client.nthreads().values()) or 1
        window = 2 * nthreads + 2
        it = iter(todo)
        queue = as_completed()

        def submit(rid: int, inputs: dict[str, float]) -> None:
            key = f"tetherbar-sweep-{digest[:12]}-{rid}"
            queue.add(client.submit(run_task, payload, rid, inputs, key=key, pure=False))

        for n, (rid, inputs) in enumerate(it, 1):
            submit(rid, inputs)
            if n >= window:
                break
        for fut in queue:
            row: dict[str, Any] = fut.result()
            fut.release()
            yield row
            nxt = next(it, None)
            if nxt is not None:
                submit(*nxt)
    finally:
        if own:
            client.close()


def _serial_rows(
    payload: str, todo: Iterable[tuple[int, dict[str, float]]]
) -> Iterator[dict[str, Any]]:
    for rid, inputs in todo:
        yield run_task(payload, rid, inputs)


@contextlib.contextmanager
def _directory_lock(out: Path) -> Iterator[None]:
    """Hold ``out/runs.lock`` (exclusive, not waiting) while a sweep writes into ``out``.

    The file is created with mode 0600 and opened with ``O_NOFOLLOW`` (a symbolic link there
    is refused); it holds the pid of the sweep that has it. Off POSIX nothing is locked.
    """
    try:
        import fcntl
    except ImportError:
        yield
        return
    path = out / LOCK_NAME
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags | os.O_NONBLOCK, 0o600)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise SweepError(
                f"{path} is a symbolic link: refusing to follow it; remove it (the lock file "
                "of a sweep is a regular file)"
            ) from exc
        raise SweepError(f"cannot create the lock file {path} ({exc.strerror})") from exc
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise SweepError(f"{path} is not a regular file: remove it (it is a sweep's lock)")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            who = f"process {holder}" if holder.isdigit() else "another process"
            raise SweepBusyError(
                f"{out} is in use by another sweep ({who} holds {LOCK_NAME}); wait for it to "
                "end, then run again to resume, or use another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock (so does the process's death)


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def run_sweep(
    definition: SweepDefinition,
    out_dir: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: Any = None,
    progress: Progress | None = None,
    start_method: str | None = None,
) -> SweepReport:
    """Run a sweep's missing runs, committing each row to ``out_dir/runs.sqlite`` as it ends.

    Parameters
    ----------
    definition : SweepDefinition
    out_dir : str or path
        Created if needed. ``sweep.toml`` (the resolved sweep file) and ``runs.sqlite`` are
        written there; runs already stored are skipped (resume), runs that raised are retried.
    workers : int, optional
        Processes of the local pool (default: the CPUs available); ``0`` runs in this process.
    scheduler : str or distributed.Client, optional
        A Dask scheduler's address (or a client): run on that cluster instead of a local pool.
        Give its workers one thread each (``--nthreads 1``): the runs are CPU-bound Python.
    progress : callable, optional
        ``progress(done, total, row)`` after each stored row (``done`` counts stored rows of
        this sweep, skipped ones included).
    start_method : {"forkserver", "spawn"}, optional
        Of the local pool (default: forkserver where available).

    Returns
    -------
    SweepReport

    Raises
    ------
    SweepError
        The directory holds another sweep, or the scheduler cannot be reached.
    SweepBusyError
        Another sweep is running into the same directory.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"cannot create the output directory {out} ({exc.strerror})") from exc
    with _directory_lock(out):
        return _run_locked(definition, out, workers, scheduler, progress, start_method)


def _run_locked(
    definition: SweepDefinition,
    out: Path,
    workers: int | None,
    scheduler: Any,
    progress: Progress | None,
    start_method: str | None,
) -> SweepReport:
    store = _Store(out / DB_NAME, definition)
    if definition.simulation.get("compiled") and (problem := cache_problem()) is not None:
        warnings.warn(problem, RuntimeWarning, stacklevel=3)  # the workers' are silenced
    try:
        (out / RESOLVED_NAME).write_text(definition.to_toml())
        done = store.done()
        total = definition.n_runs
        todo = ((rid, inputs) for rid, inputs in definition.runs() if rid not in done)
        payload = definition.payload()
        if scheduler is not None:
            rows = _dask_rows(payload, definition.digest, todo, scheduler)
            label = f"dask {scheduler if isinstance(scheduler, str) else 'client'}"
        elif workers == 0:
            rows, label = _serial_rows(payload, todo), "in process"
        else:
            n = workers or default_workers()
            if n < 0:
                raise SweepError(f"--workers must be >= 0, got {n}")
            rows, label = _pool_rows(payload, todo, n, start_method), f"{n} workers"
        report = SweepReport(definition.name, out, total, len(done), 0, 0.0, label)
        wall0 = time.perf_counter()
        count = len(done)
        try:
            for row in rows:
                store.insert(row)
                count += 1
                report.completed += 1
                report.outcomes[row["status"]] += 1
                if row["status"] == ERROR_STATUS and report.first_error is None:
                    report.first_error = f"run {row['run_id']}: {row['message']}"
                if progress is not None:
                    progress(count, total, row)
        finally:
            report.wall_time_s = time.perf_counter() - wall0
            close = getattr(rows, "close", None)
            if close is not None:
                close()
    finally:
        store.close()
    return report


def outcome_counts(path: str | os.PathLike[str]) -> Counter[str]:
    """How many stored runs ended with each status."""
    conn = _connect_ro(_db_path(path))
    try:
        return Counter(dict(conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status")))
    finally:
        conn.close()
