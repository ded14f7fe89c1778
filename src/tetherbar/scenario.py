"""Scenario files: everything that defines one run, in TOML, validated against one schema.

A scenario file names the system's parameters, the gains, the reference, the initial state,
the controller's mode, the duration and the integrator's options; every key is optional and
has the default :data:`SCHEMA` gives it (the paper's system, the authors' gains, the paper's
circle, the paper's initial state, exact mode, 30 s). :func:`load_scenario` reads a file or a
preset shipped with the package, applies ``--set key.path=value`` overrides and checks every
key: an unknown key, a value of the wrong type or out of its bounds, parameters the model rejects
(``d1 == d2``), gains that violate the well-posedness condition badly, and a run that would
store more than :data:`MAX_SAMPLES` samples raise a :class:`ScenarioError` naming the key's dotted
path, the value (shortened: never more than about 80 characters of it) and what is expected, in
one line. Every number has bounds, with the reason in :attr:`Key.why`; those of ``[params]`` and
``[gains]`` are the fields' own (:func:`tetherbar.params.bounds`).
:meth:`Scenario.to_toml` writes the fully resolved scenario back (every key with its value);
loading that text gives the same scenario.

A minimal file::

    mode = "exact"
    duration = 20.0

    [gains]
    kp = 2.0                  # the other gains: the authors'

    [reference]
    kind = "figure-eight"
    size = 1.2

Examples
--------
>>> s = load_scenario("paper-circle", ["duration=0.5", "gains.kp=2.0"])
>>> s.mode, s.duration, s.gains.kp, s.reference["kind"]
('exact', 0.5, 2.0, 'circle')
>>> parse_scenario(tomllib.loads(s.to_toml())) == s
True
>>> try:
...     load_scenario("paper-circle", ["params.m=-1"])
... except ScenarioError as exc:
...     print(exc.key, "|", exc)  # doctest: +NORMALIZE_WHITESPACE
params.m | preset paper-circle: params.m = -1 (from --set):
    expected a number in [0.001, 1000] (bar mass, kg)
"""

from __future__ import annotations

import codecs
import dataclasses
import difflib
import math
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from . import __version__
from .control import Controller
from .control.wellposedness import WellPosedness, well_posedness
from .params import Gains, SystemParams, count_digits, in_bounds, paper_separation
from .reference import Circle, FigureEight, Hover, PointToPoint, PoseReference, ReferenceError_
from .sim.result import SimulationResult

if TYPE_CHECKING:
    from .sim.plant import PlantOptions

__all__ = [
    "SCHEMA",
    "TABLES",
    "MAX_SAMPLES",
    "MAX_DURATION",
    "Key",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "preset_names",
    "preset_descriptions",
    "preset_text",
]

#: Tables of a scenario file, in the order they are resolved and written.
TABLES = ("params", "gains", "reference", "initial", "integrator", "plant")
REFERENCE_KINDS = ("circle", "figure-eight", "hover", "point-to-point")
INITIAL_KINDS = ("paper", "equilibrium", "pose")
METHODS = ("DOP853", "RK45", "Radau", "euler")

#: Longest simulated time, s (the simulator's step budget and the result grow with it).
MAX_DURATION = 1e4
#: Most samples a run may store (``duration / sample_dt``, or ``duration / dt`` for Euler),
#: checked before anything runs: a result holds 65 numbers per sample, so about 0.5 GB (e.g.
#: 1e4 s sampled every 10 ms). ``tetherbar.sim`` refuses the same number at its own level.
MAX_SAMPLES = 1_000_000
#: Most control periods of a sampled-data run (``control_rate * duration``): each period is one
#: segment of the integrator, at least one step.
MAX_CONTROL_PERIODS = 1_000_000
#: Largest gain ``k_Vomega / (k_Vr m_i l_i)`` of the step-4 correction, 1/(kg m). The correction
#: ``|ucl_i| zeta_i / (k_Vr m_i l_i n_i.r_i)`` (theory §5.5) speeds the vehicle attitude loop up:
#: measured on the paper's circle, DOP853 at rtol 1e-10 takes about 50 times this gain steps per
#: simulated second (the paper's values: 0.067; 1e-9 kg vehicles: 7e7, a run that never ends).
MAX_STEP4_GAIN = 100.0
#: Longest value of a ``--set`` (no key takes more than a few hundred characters).
MAX_OVERRIDE_CHARS = 10_000
#: Largest scenario file, bytes (a resolved scenario is about 5 kB).
MAX_FILE_BYTES = 1_000_000
#: Most characters of a value that a message repeats.
SHOW_CHARS = 80
#: Shortest direction vector (normalised where it is used).
MIN_DIRECTION = 1e-6


class ScenarioError(ValueError):
    """A scenario that cannot be run: the message names the key, the value and what is expected.

    Attributes
    ----------
    key : str or None
        Dotted path of the offending key (``"params.d2"``), None for the file as a whole.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


# --- the schema -------------------------------------------------------------------------------

_REQUIRED: Any = object()
Resolved = Mapping[str, Any]


@dataclass(frozen=True)
class Key:
    """One key of the schema: its type, range, default and meaning.

    ``kind`` is ``"float"``, ``"int"``, ``"str"``, ``"bool"``, ``"vec3"`` (3 finite numbers) or
    ``"direction"`` (3 finite numbers, not all zero; normalised where it is used). ``default`` is a
    value, or a function of the keys resolved so far (``default_doc`` then says what it is).
    ``only_for = (selector, values)`` makes the key valid only when the selector key (e.g.
    ``reference.kind``) has one of ``values``.

    ``gt``, ``ge``, ``nonzero`` and ``allow_inf`` say what a value means (the sign a mass must
    have); ``bounds = (lo, hi)`` is the closed range a run needs, with the reason in ``why``:
    of ``|value|`` with ``magnitude``, of each entry of a vector, and besides 0 (off) with
    ``off``. ``max_chars`` bounds a string, which must also be one line.
    """

    kind: Literal["float", "int", "str", "bool", "vec3", "direction"]
    doc: str
    default: Any = _REQUIRED
    default_doc: str | None = None
    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    nonzero: bool = False
    allow_inf: bool = False
    choices: tuple[str, ...] = ()
    only_for: tuple[str, tuple[str, ...]] | None = None
    bounds: tuple[float, float] | None = None
    magnitude: bool = False
    off: bool = False
    why: str = ""
    max_chars: int | None = None

    def expected(self) -> str:
        """What a valid value is and what it means, in words (for messages)."""
        what = self.doc + (f", {self.unit}" if self.unit else "")
        return f"{self.type_text(bounds=True)} ({what})"

    def type_text(self, bounds: bool = False) -> str:
        """What a valid value is: its type and sign, and with ``bounds`` the range a run needs."""
        if self.kind == "str":
            text = (
                "one of " + ", ".join(f'"{c}"' for c in self.choices)
                if self.choices
                else "a string"
            )
            if bounds and self.max_chars is not None:
                text += f" of at most {self.max_chars} characters, on one line"
        elif self.kind == "bool":
            text = "true or false"
        elif self.kind in ("vec3", "direction"):
            text = "a list of 3 numbers"
            if bounds and self.bounds is not None:
                text += f" in [{_num(self.bounds[0])}, {_num(self.bounds[1])}]"
            if self.kind == "direction":
                text += ", not all zero"
        elif bounds and self.bounds is not None:
            lo, hi = self.bounds
            text = "an integer" if self.kind == "int" else "a number"
            if self.off:
                text = "0 or " + text
            if self.magnitude:
                text += f" with |value| in [{_num(lo)}, {_num(hi)}]"
            elif self.gt is not None and self.gt >= lo:
                text += f" > {_num(self.gt)} and <= {_num(hi)}"
            else:
                text += f" in [{_num(lo)}, {_num(hi)}]"
            if self.allow_inf:
                text += ", or inf"
        else:
            text = "an integer" if self.kind == "int" else "a number"
            if self.gt is not None:
                text += f" > {self.gt:g}"
            if self.ge is not None:
                text += f" >= {self.ge:g}"
            if self.nonzero:
                text += ", non-zero"
            if self.allow_inf:
                text += ", inf allowed"
        return text


def _num(x: float) -> str:
    """A bound as messages write it: integers exactly, other numbers with ``:g``."""
    if isinstance(x, int) or (float(x).is_integer() and abs(x) < 1e6):
        return str(int(x))
    return f"{x:g}"


def _paper_gain(name: str) -> Callable[[Resolved], float]:
    """The authors' gain ``name``; ``k`` follows the scenario's parameters (and is checked with
    the other gains, so that a default out of bounds is named as one)."""

    def default(r: Resolved) -> float:
        if name == "k":
            return paper_separation(SystemParams(**{k: r[f"params.{k}"] for k in _PARAM_NAMES}))
        value: float = getattr(_PAPER_GAINS, name)
        return value

    return default


_PAPER = SystemParams.paper()
_PAPER_GAINS = Gains.paper()
_PARAM_NAMES = tuple(f.name for f in dataclasses.fields(SystemParams))
_GAIN_NAMES = tuple(f.name for f in dataclasses.fields(Gains))


def _field_key(cls: type, name: str, default: Any, default_doc: str | None = None) -> Key:
    """The key of a field of :class:`SystemParams` or :class:`Gains`: its meaning, unit, bounds
    and their reason are the field's metadata (``> 0`` where the lower bound is positive)."""
    md = {f.name: f for f in dataclasses.fields(cls)}[name].metadata
    lo = md["bounds"][0]
    return Key("float", md["doc"], default=default, default_doc=default_doc, unit=md["unit"],
               gt=0.0 if lo > 0 else None, bounds=md["bounds"], why=md["why"])  # fmt: skip


_CIRCLE, _EIGHT, _HOVER, _P2P = ({"circle"}, {"figure-eight"}, {"hover"}, {"point-to-point"})


def _ref(kinds: set[str]) -> tuple[str, tuple[str, ...]]:
    return ("reference.kind", tuple(k for k in REFERENCE_KINDS if k in kinds))


_POSE = ("initial.kind", ("pose",))
_ZERO3 = [0.0, 0.0, 0.0]

# Bounds of the keys outside [params] and [gains], with their reasons (those two tables have
# the fields' own, from tetherbar.params).
_POSITION = (-1e4, 1e4)
_POSITION_WHY = "farther than 10 km is beyond any tethered flight (and 1e300 overflows)"
_TIME = (0.0, MAX_DURATION)
_TIME_WHY = "the longest run is 1e4 s: its step budget and its result grow with the duration"
_DIRECTION = (-1e6, 1e6)
_DIRECTION_WHY = "normalised where used: entries over 1e6 overflow, a length under 1e-6 is noise"
_SPEED = (-1e2, 1e2)
_SPEED_WHY = "100 m/s is faster than any multirotor flies"
_SPIN = (-1e2, 1e2)
_SPIN_WHY = "100 rad/s (16 turns a second) is beyond any swing of a cable or spin of a bar"
_FORCE = (-1e4, 1e4)
_FORCE_WHY = "1e4 N (a tonne-force) is beyond what any vehicle within the mass bounds resists"
_LAG = (1e-3, 10.0)
_LAG_WHY = "0 is no lag; a lag under 1 ms makes the run stiff, over 10 s the vehicles never respond"
_NOISE_WHY = "noise larger than that is not a measurement"
_SEED = (0, 2**63 - 1)
_SEED_WHY = "a seed of at most 64 bits"
_MISMATCH = (-1.0, 10.0)
_MISMATCH_WHY = "a plant over 11 times the controller's is not a mismatch"

#: The schema: every key of a scenario file, by dotted path, in the order of resolution.
SCHEMA: dict[str, Key] = {
    "name": Key("str", "the scenario's name, used in reports", default_doc="the file's stem",
                max_chars=100),
    "description": Key("str", "one line on what the scenario shows", default="", max_chars=300),
    "mode": Key("str", "controller mode: exact (as published) or paper (the authors' scheme)",
                default="exact", choices=("exact", "paper")),
    "duration": Key("float", "simulated time", default=30.0, unit="s", gt=0.0, bounds=_TIME,
                    why=_TIME_WHY),
    "throttle": Key("str", "throttle law: cascade (eq. 45) or naive (r_i . ucl_i, a baseline)",
                    default="cascade", choices=("cascade", "naive")),
    "compiled": Key("bool", "evaluate the law as compiled C (needs a C compiler)", default=False),
    **{f"params.{n}": _field_key(SystemParams, n, getattr(_PAPER, n)) for n in _PARAM_NAMES},
    **{
        f"gains.{n}": _field_key(Gains, n, _paper_gain(n),
                                 "0.25 m g d1 / J" if n == "k" else "the authors'")
        for n in _GAIN_NAMES
    },
    "reference.kind": Key("str", "the desired bar pose", default="circle", choices=REFERENCE_KINDS),
    "reference.radius": Key("float", "circle radius", default=2.0, unit="m", gt=0.0,
                            only_for=_ref(_CIRCLE), bounds=(0.0, _POSITION[1]),
                            why=_POSITION_WHY),
    "reference.size": Key("float", "half the eight's length", default=1.5, unit="m", gt=0.0,
                          only_for=_ref(_EIGHT), bounds=(0.0, _POSITION[1]), why=_POSITION_WHY),
    "reference.rate": Key("float", "angular rate w (one lap takes 2 pi/|w|)", unit="rad/s",
                          default=lambda r: 2 * math.pi / (15 if r["reference.kind"] == "circle"
                                                           else 20),
                          default_doc="2 pi/15 (circle), 2 pi/20 (figure-eight)", nonzero=True,
                          only_for=_ref(_CIRCLE | _EIGHT), bounds=(1e-6, 1e2), magnitude=True,
                          why="a lap takes from 63 ms to 72 days: the reference's 4th "
                              "derivative grows as w^4"),
    "reference.height": Key("float", "height of the path", default=0.5, unit="m",
                            only_for=_ref(_CIRCLE | _EIGHT), bounds=_POSITION,
                            why=_POSITION_WHY),
    "reference.position": Key("vec3", "hover position", default=[0.0, 0.0, 0.5], unit="m",
                              only_for=_ref(_HOVER), bounds=_POSITION, why=_POSITION_WHY),
    "reference.direction": Key("direction", "hover bar direction", default=[1.0, 0.0, 0.0],
                               only_for=_ref(_HOVER), bounds=_DIRECTION, why=_DIRECTION_WHY),
    "reference.start": Key("vec3", "start position", default=[0.0, 0.0, 0.0], unit="m",
                           only_for=_ref(_P2P), bounds=_POSITION, why=_POSITION_WHY),
    "reference.end": Key("vec3", "end position", default=[1.0, 0.0, 0.5], unit="m",
                         only_for=_ref(_P2P), bounds=_POSITION, why=_POSITION_WHY),
    "reference.t_start": Key("float", "start of the move", default=1.0, unit="s", ge=0.0,
                             only_for=_ref(_P2P), bounds=_TIME, why=_TIME_WHY),
    "reference.duration": Key("float", "duration of the move", default=5.0, unit="s", gt=0.0,
                              only_for=_ref(_P2P), bounds=(1e-2, MAX_DURATION),
                              why="a move under 10 ms asks for derivatives beyond any vehicle "
                                  "(the 4th grows as 1/duration^4); at most the longest run"),
    "reference.direction_start": Key("direction", "bar direction at the start",
                                     default=[1.0, 0.0, 0.0], only_for=_ref(_P2P),
                                     bounds=_DIRECTION, why=_DIRECTION_WHY),
    "reference.direction_end": Key("direction", "bar direction at the end (not opposite)",
                                   default=lambda r: r["reference.direction_start"],
                                   default_doc="direction_start", only_for=_ref(_P2P),
                                   bounds=_DIRECTION, why=_DIRECTION_WHY),
    "reference.order": Key("int", "continuity order of the move's smoothstep", default=5, ge=5,
                           only_for=_ref(_P2P), bounds=(5, 10),
                           why="above 10 the smoothstep's binomial coefficients cancel in "
                               "float64: it overshoots by 1e-8 at order 10, 2e-4 at 15"),
    "initial.kind": Key("str", "paper (cables vertical, at rest), equilibrium (on the reference) "
                        "or pose (the keys below)", default="paper",
                        choices=INITIAL_KINDS),
    "initial.p": Key("vec3", "bar position", default=_ZERO3, unit="m", only_for=_POSE,
                     bounds=_POSITION, why=_POSITION_WHY),
    "initial.n": Key("direction", "bar direction", default=[1.0, 0.0, 0.0], only_for=_POSE,
                     bounds=_DIRECTION, why=_DIRECTION_WHY),
    "initial.n1": Key("direction", "cable 1 direction, bar to vehicle", default=[0.0, 0.0, 1.0],
                      only_for=_POSE, bounds=_DIRECTION, why=_DIRECTION_WHY),
    "initial.n2": Key("direction", "cable 2 direction, bar to vehicle", default=[0.0, 0.0, 1.0],
                      only_for=_POSE, bounds=_DIRECTION, why=_DIRECTION_WHY),
    "initial.v": Key("vec3", "bar velocity", default=_ZERO3, unit="m/s", only_for=_POSE,
                     bounds=_SPEED, why=_SPEED_WHY),
    "initial.omega": Key("vec3", "bar angular velocity (the part along n is dropped)",
                         default=_ZERO3, unit="rad/s", only_for=_POSE, bounds=_SPIN,
                         why=_SPIN_WHY),
    "initial.omega1": Key("vec3", "cable 1 angular velocity (the part along n1 is dropped)",
                          default=_ZERO3, unit="rad/s", only_for=_POSE, bounds=_SPIN,
                          why=_SPIN_WHY),
    "initial.omega2": Key("vec3", "cable 2 angular velocity (the part along n2 is dropped)",
                          default=_ZERO3, unit="rad/s", only_for=_POSE, bounds=_SPIN,
                          why=_SPIN_WHY),
    "initial.r1": Key("direction", "thrust direction of vehicle 1",
                      default=lambda r: r["initial.n1"], default_doc="n1", only_for=_POSE,
                      bounds=_DIRECTION, why=_DIRECTION_WHY),
    "initial.r2": Key("direction", "thrust direction of vehicle 2",
                      default=lambda r: r["initial.n2"], default_doc="n2", only_for=_POSE,
                      bounds=_DIRECTION, why=_DIRECTION_WHY),
    "integrator.method": Key("str", "integrator", choices=METHODS,
                             default=lambda r: "euler" if r["mode"] == "paper" else "DOP853",
                             default_doc='"euler" in paper mode, "DOP853" in exact mode'),
    "integrator.rtol": Key("float", "relative tolerance (adaptive methods)", default=1e-10, gt=0.0,
                           bounds=(1e-13, 1e-2),
                           why="an integrator cannot meet less than 100 float64 epsilons "
                               "(2.2e-14); looser than 1e-2 the run does not solve the model"),
    "integrator.atol": Key("float", "absolute tolerance (adaptive methods)", default=1e-10, gt=0.0,
                           bounds=(1e-15, 1.0),
                           why="in the state's units (m, m/s, rad/s, of order 1): below 1e-15 is "
                               "below float64 resolution, above 1 the run does not solve the "
                               "model"),
    "integrator.sample_dt": Key("float", "sampling interval of the result (adaptive methods)",
                                default=0.01, unit="s", gt=0.0, bounds=(1e-4, 10.0),
                                why="finer than 0.1 ms resolves nothing the gains allow (time "
                                    "constants >= 1 ms); coarser than 10 s shows nothing"),
    "integrator.dt": Key("float", "step of the Euler scheme, every step sampled", default=0.01,
                         unit="s", gt=0.0, bounds=(1e-4, 0.1),
                         why="Euler is unstable above 2/k_r = 0.1 s for the paper's k_r; "
                             "finer than 0.1 ms resolves nothing the gains allow"),
    "integrator.max_step": Key("float", "largest step (adaptive methods)", default=math.inf,
                               unit="s", gt=0.0, allow_inf=True, bounds=(1e-3, MAX_DURATION),
                               why="a limit under 1 ms forces 1000 steps per simulated second "
                                   "for no time constant the gains allow (inf: no limit)"),
    "plant.slack": Key("str", "a cable whose tension reaches 0: stop the run, or fly on with the "
                       "slack-cable hybrid model", default="stop", choices=("stop", "hybrid")),
    "plant.thrust_max": Key("float", "thrust limit 0 <= U_i <= thrust_max (inf: none)",
                            default=math.inf, unit="N", gt=0.0, allow_inf=True,
                            bounds=(0.0, 1e6),
                            why="1e6 N is beyond any vehicle within the mass bounds (inf: no "
                                "limit)"),
    "plant.tau_att": Key("float", "lag of the vehicles' angular velocity (0: none)", default=0.0,
                         unit="s", ge=0.0, bounds=_LAG, off=True, why=_LAG_WHY),
    "plant.tau_thrust": Key("float", "lag of the thrust magnitude (0: none)", default=0.0,
                            unit="s", ge=0.0, bounds=_LAG, off=True, why=_LAG_WHY),
    "plant.control_rate": Key("float", "sampled-data control with zero-order hold (0: "
                              "continuous)", default=0.0, unit="Hz", ge=0.0, bounds=(1.0, 1e3),
                              off=True,
                              why="each period is one integration segment; 1 kHz is the "
                                  "fastest flight-control loop"),
    "plant.noise_position": Key("float", "measurement noise std on p, p_i", default=0.0,
                                unit="m", ge=0.0, bounds=(0.0, 10.0), why=_NOISE_WHY),
    "plant.noise_direction": Key("float", "measurement noise std on n, r_i", default=0.0,
                                 unit="rad", ge=0.0, bounds=(0.0, 1.0), why=_NOISE_WHY),
    "plant.noise_velocity": Key("float", "measurement noise std on v, v_i", default=0.0,
                                unit="m/s", ge=0.0, bounds=(0.0, 10.0), why=_NOISE_WHY),
    "plant.noise_angular_velocity": Key("float", "measurement noise std on omega", default=0.0,
                                        unit="rad/s", ge=0.0, bounds=(0.0, 10.0),
                                        why=_NOISE_WHY),
    "plant.noise_seed": Key("int", "seed of the measurement noise", default=0, ge=0,
                            bounds=_SEED, why=_SEED_WHY),
    "plant.wind_bar": Key("vec3", "steady wind force on the bar", default=_ZERO3, unit="N",
                          bounds=_FORCE, why=_FORCE_WHY),
    "plant.wind_vehicle1": Key("vec3", "steady wind force on vehicle 1", default=_ZERO3,
                               unit="N", bounds=_FORCE, why=_FORCE_WHY),
    "plant.wind_vehicle2": Key("vec3", "steady wind force on vehicle 2", default=_ZERO3,
                               unit="N", bounds=_FORCE, why=_FORCE_WHY),
    "plant.gust": Key("float", "gust force std on every body and axis", default=0.0, unit="N",
                      ge=0.0, bounds=(0.0, _FORCE[1]), why=_FORCE_WHY),
    "plant.gust_bandwidth": Key("float", "highest gust frequency", default=1.0, unit="Hz",
                                gt=0.0, bounds=(0.1, 100.0),
                                why="gusts are sinusoids from 0.05 Hz up to it: above 100 Hz the "
                                    "integrator must resolve them, below 0.1 Hz the band is "
                                    "empty"),
    "plant.wind_seed": Key("int", "seed of the gusts", default=0, ge=0, bounds=_SEED,
                           why=_SEED_WHY),
    **{
        f"plant.mismatch_{n}": Key("float", f"the plant's {n} is (1 + this) times the "
                                   "controller's (parameter mismatch)", default=0.0, gt=-1.0,
                                   bounds=_MISMATCH, why=_MISMATCH_WHY)
        for n in ("m", "J", "m1", "m2", "d1", "d2", "l1", "l2")
    },
}  # fmt: skip


# --- presets ----------------------------------------------------------------------------------


def _preset_dir() -> Any:
    return resources.files("tetherbar").joinpath("data", "presets")


def preset_names() -> list[str]:
    """Names of the presets shipped with the package, sorted."""
    return sorted(
        p.name[: -len(".toml")] for p in _preset_dir().iterdir() if p.name.endswith(".toml")
    )


def preset_text(name: str) -> str:
    """The TOML text of a preset."""
    if name not in preset_names():
        raise ScenarioError(_not_found(name))
    text: str = _preset_dir().joinpath(f"{name}.toml").read_text(encoding="utf-8")
    return text


def preset_descriptions() -> dict[str, str]:
    """Each preset's ``description`` key, by name."""
    return {
        name: str(tomllib.loads(preset_text(name)).get("description", ""))
        for name in preset_names()
    }


def _not_found(what: str) -> str:
    names = preset_names()
    close = difflib.get_close_matches(what, names, n=1) if len(what) < 100 else []
    hint = f"; did you mean {close[0]}?" if close else ""
    return (
        f"{_show(what)} is neither a scenario file nor a preset{hint} (presets: "
        f"{', '.join(names)}; tetherbar presets lists them)"
    )


# --- values -----------------------------------------------------------------------------------


def toml_value(value: Any) -> str:
    """``value`` (bool, int, float, str, list) as a TOML value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML value for {value!r} of type {type(value).__name__}")


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}  # fmt: skip


def _toml_string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _show(value: Any, limit: int = SHOW_CHARS) -> str:
    """A value as it would be written in the file, for messages: at most about ``limit``
    characters of it (a longer string says its length, a longer list its number of items, an
    integer too long to print its number of digits; nesting is cut at 3 levels).

    >>> _show("x" * 40_000_000, limit=10)
    '"xxxxxxxxxx..." (40000000 characters)'
    >>> _show([[[[[[1.0]]]]]])
    '[[[[...]]]]'
    """
    text = _render(value, limit, 0)
    return text if len(text) <= limit + 40 else text[:limit] + "..."


def _render(value: Any, limit: int, depth: int) -> str:
    if isinstance(value, str):
        if len(value) <= limit:
            return _toml_string(value)
        return _toml_string(value[:limit])[:-1] + f'..." ({len(value)} characters)'
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        return f"<an integer of {count_digits(value)} digits>"
    if isinstance(value, list | tuple):
        if depth >= 3:
            return "[...]"
        parts: list[str] = []
        size = 0
        for item in value:
            if size > limit:
                return "[" + ", ".join(parts) + f", ...] ({len(value)} items)"
            parts.append(_render(item, limit, depth + 1))
            size += len(parts[-1]) + 2
        return "[" + ", ".join(parts) + "]"
    if isinstance(value, dict):
        return "{...}"
    try:
        text = toml_value(value)
    except TypeError:
        text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _show_name(text: str) -> str:
    """A key, a file name or a preset name for messages: itself, or its start and length."""
    if len(text) <= SHOW_CHARS:
        return text
    return f"{text[:SHOW_CHARS]}... ({len(text)} characters)"


_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
               list: "an array", dict: "a table"}  # fmt: skip


def _type_name(value: Any) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _finite(value: int | float) -> bool:
    """A Python integer of any size is finite (``math.isfinite`` would overflow on it)."""
    return isinstance(value, int) or math.isfinite(value)


def _check(key: str, spec: Key, value: Any, note: str) -> Any:
    """``value`` checked against ``spec`` (numbers of a float key returned as floats)."""

    def fail(problem: str = "", why: bool = False) -> ScenarioError:
        got = f", got {problem}" if problem else ""
        if problem.startswith("did you mean"):
            got = f"; {problem}"
        reason = f": {spec.why}" if why and spec.why else ""
        return ScenarioError(
            f"{key} = {_show(value)}{note}: expected {spec.expected()}{got}{reason}", key
        )

    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise fail(_type_name(value))
        return value
    if spec.kind == "str":
        if not isinstance(value, str):
            raise fail(_type_name(value))
        if spec.choices and value not in spec.choices:
            close = difflib.get_close_matches(value, spec.choices, n=1) if len(value) < 40 else []
            raise fail(f'did you mean "{close[0]}"?' if close else "")
        if spec.max_chars is not None and len(value) > spec.max_chars:
            raise fail("" if len(value) > SHOW_CHARS else f"{len(value)} characters")
        if any(ord(c) < 0x20 or ord(c) == 0x7F for c in value):
            raise fail("a line break or another control character")
        return value
    if spec.kind in ("vec3", "direction"):
        if not isinstance(value, list) or len(value) != 3:
            raise fail(_type_name(value) if not isinstance(value, list) else f"{len(value)} items")
        if not all(_is_number(v) and _finite(v) for v in value):
            raise fail("an entry that is not a finite number")
        if spec.bounds is not None and not all(in_bounds(v, *spec.bounds) for v in value):
            raise fail(why=True)
        vec = [float(v) for v in value]
        if spec.kind == "direction":
            length = math.sqrt(sum(v * v for v in vec))
            if length == 0.0:
                raise fail("the zero vector")
            if length < MIN_DIRECTION:
                raise fail(f"a vector of length {length:.3g}", why=True)
        return vec
    if spec.kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise fail(_type_name(value))
    elif not _is_number(value):
        raise fail(_type_name(value))
    if not _finite(value):
        if math.isnan(value) or not (spec.allow_inf and value > 0):
            raise fail()
        return value
    if (spec.gt is not None and not value > spec.gt) or (spec.ge is not None and value < spec.ge):
        raise fail()
    if spec.nonzero and value == 0:
        raise fail()
    if spec.bounds is not None and not (spec.off and value == 0):
        if not in_bounds(abs(value) if spec.magnitude else value, *spec.bounds):
            raise fail(why=True)
    return value if spec.kind == "int" else float(value)


# --- overrides --------------------------------------------------------------------------------

_KEY_PATH = re.compile(r"^[A-Za-z0-9_-]+(\.[A-Za-z0-9_-]+)*$")


def parse_override(text: str) -> tuple[str, Any]:
    """``"key.path=value"`` as ``(key, value)``; the value is read as a TOML value, or taken as
    a string when it is not one (``mode=paper`` is ``mode = "paper"``).

    Refused, naming the key: a value with a line break (one key per ``--set``), longer than
    :data:`MAX_OVERRIDE_CHARS`, with arrays nested deeper than the TOML reader can follow, or
    an integer of more digits than Python reads (4300).
    """
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or len(key) > 200 or not _KEY_PATH.match(key):
        raise ScenarioError(
            f"--set {_show(text)}: expected KEY=VALUE with a dotted key, e.g. --set gains.kp=2.0 "
            "or --set reference.kind=hover"
        )
    raw = raw.strip()
    expected = SCHEMA[key].expected() if key in SCHEMA else "a TOML value"
    if not raw:
        raise ScenarioError(f"--set {_show(text)}: the value of {key} is empty", key)
    if "\n" in raw or "\r" in raw:
        raise ScenarioError(
            f"--set {key}={_show(raw)}: the value has a line break; expected one value on one "
            "line (give each key its own --set)",
            key,
        )
    if len(raw) > MAX_OVERRIDE_CHARS:
        raise ScenarioError(
            f"--set {key}={_show(raw)}: expected a value of at most {MAX_OVERRIDE_CHARS} "
            f"characters ({expected})",
            key,
        )
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    except RecursionError:
        raise ScenarioError(
            f"--set {key}={_show(raw)}: arrays nested too deeply to read; expected {expected}",
            key,
        ) from None
    except ValueError:  # an integer of more than 4300 digits (sys.get_int_max_str_digits)
        raise ScenarioError(
            f"--set {key}={_show(raw)}: a number too long to read; expected {expected}", key
        ) from None
    return key, value


def _apply_override(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    table = data
    for i, part in enumerate(parts[:-1]):
        child = table.setdefault(part, {})
        if not isinstance(child, dict):
            path = ".".join(parts[: i + 1])
            raise ScenarioError(f"--set {key}: {path} is a value, not a table", key)
        table = child
    table[parts[-1]] = value


# --- the scenario -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """One run, fully resolved: every key of :data:`SCHEMA` has its value.

    Attributes
    ----------
    name, description : str
    mode : {"exact", "paper"}
    duration : float
        s.
    throttle : {"cascade", "naive"}
    compiled : bool
    params : SystemParams
    gains : Gains
    reference : dict
        The ``[reference]`` table: ``kind`` and that kind's parameters.
    initial : dict
        The ``[initial]`` table: ``kind`` and, for ``"pose"``, the pose and rates.
    integrator : dict
        ``method``, ``rtol``, ``atol``, ``sample_dt``, ``dt``, ``max_step``.
    plant : dict
        The ``[plant]`` table: thrust limit, lags, sampled-data control, noise, wind,
        parameter mismatch, slack-cable handling (all off by default).
    source : str
        Where the scenario was read from (not part of its value).
    """

    name: str
    description: str
    mode: Literal["exact", "paper"]
    duration: float
    throttle: Literal["cascade", "naive"]
    compiled: bool
    params: SystemParams
    gains: Gains
    reference: dict[str, Any]
    initial: dict[str, Any]
    integrator: dict[str, Any]
    plant: dict[str, Any] = field(default_factory=dict)
    source: str = field(default="", compare=False)

    # -- values ----------------------------------------------------------------------------

    def values(self) -> dict[str, Any]:
        """Every key by dotted path (the resolved file, flat)."""
        out: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "mode": self.mode,
            "duration": self.duration,
            "throttle": self.throttle,
            "compiled": self.compiled,
        }
        out.update({f"params.{k}": getattr(self.params, k) for k in _PARAM_NAMES})
        out.update({f"gains.{k}": getattr(self.gains, k) for k in _GAIN_NAMES})
        for table in ("reference", "initial", "integrator", "plant"):
            out.update({f"{table}.{k}": v for k, v in getattr(self, table).items()})
        return out

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as nested tables (what :meth:`to_toml` writes)."""
        nested: dict[str, Any] = {}
        for key, value in self.values().items():
            if "." not in key:
                nested[key] = value
        for t in TABLES:
            nested[t] = {}
        for key, value in self.values().items():
            table, _, name = key.rpartition(".")
            if table:
                nested[table][name] = list(value) if isinstance(value, list) else value
        return nested

    def to_toml(self) -> str:
        """The fully resolved scenario as TOML, each key with its meaning as a comment."""
        lines = [
            f"# tetherbar {__version__} scenario, fully resolved: every key has its value.",
            "# Run it with: tetherbar simulate scenario.toml   (keys: docs/scenario-files.md)",
        ]
        values = self.values()

        def emit(key: str, value: Any) -> None:
            name = key.rpartition(".")[2]
            spec = SCHEMA[key]
            doc = spec.doc + (f", {spec.unit}" if spec.unit else "")
            line = f"{_toml_key(name)} = {toml_value(value)}"
            if len(line) + len(doc) + 4 <= 100:
                lines.append(f"{line}  # {doc}")
            else:
                lines.extend([f"# {doc}", line])

        for key, value in values.items():
            if "." not in key:
                emit(key, value)
        for table in TABLES:
            lines += ["", f"[{table}]"]
            for key, value in values.items():
                if key.startswith(table + "."):
                    emit(key, value)
        return "\n".join(lines) + "\n"

    # -- objects ---------------------------------------------------------------------------

    def build_reference(self) -> PoseReference:
        """The reference the ``[reference]`` table describes."""
        return _build_reference(self.reference)

    def controller(self, *, compiled: bool | None = None) -> Controller:
        """The controller: ``params``, ``gains``, the reference, ``mode`` and ``throttle``."""
        return Controller(
            self.params,
            self.gains,
            self.build_reference(),
            mode=self.mode,
            throttle=self.throttle,
            compiled=self.compiled if compiled is None else compiled,
        )

    def initial_state(self, controller: Controller | None = None) -> NDArray[np.float64]:
        """``zbar0`` (30,): the ``[initial]`` table's state (``equilibrium`` needs the controller,
        built here if not given)."""
        kind = self.initial["kind"]
        if kind == "paper":
            from .paper import initial_state

            return initial_state(self.params)
        if kind == "equilibrium":
            ctrl = controller if controller is not None else self.controller()
            return np.asarray(ctrl.equilibrium(0.0), dtype=float).copy()
        return _pose_state(self.params, self.initial)

    def setup(self) -> Any:
        """The scenario as a :class:`tetherbar.paper.Setup` (params, gains, the reference
        object, ``zbar0``, ``t_final``, mode), for code written against ``tb.paper.setup``."""
        from .paper import Setup

        return Setup(
            params=self.params,
            gains=self.gains,
            reference=self.build_reference(),  # type: ignore[arg-type]
            zbar0=self.initial_state(),
            t_final=self.duration,
            mode=self.mode,
        )

    def plant_options(self) -> PlantOptions | None:
        """The ``[plant]`` table as :class:`~tetherbar.sim.PlantOptions` (``None``: the
        paper's plant)."""
        from .sim.plant import Noise, PlantOptions, Wind

        p = self.plant
        noise = None
        if any(p[f"noise_{k}"] > 0 for k in ("position", "direction", "velocity",
                                             "angular_velocity")):  # fmt: skip
            noise = Noise(
                position=p["noise_position"],
                direction=p["noise_direction"],
                velocity=p["noise_velocity"],
                angular_velocity=p["noise_angular_velocity"],
                seed=p["noise_seed"],
            )
        wind = None
        forces = [tuple(float(x) for x in p[f"wind_{b}"]) for b in ("bar", "vehicle1", "vehicle2")]
        if p["gust"] > 0 or any(any(f) for f in forces):
            wind = Wind(bar=forces[0], vehicle1=forces[1], vehicle2=forces[2], gust=p["gust"],  # type: ignore[arg-type]
                        bandwidth=p["gust_bandwidth"], seed=p["wind_seed"])  # fmt: skip
        control_rate = p["control_rate"] or None
        if noise is not None and control_rate is None:
            raise ScenarioError(
                "plant.control_rate = 0: measurement noise is sampled at the control rate; "
                "expected a number > 0 (Hz) with plant.noise_*", "plant.control_rate",
            )  # fmt: skip
        try:
            options = PlantOptions(
                thrust_max=None if math.isinf(p["thrust_max"]) else p["thrust_max"],
                tau_att=p["tau_att"] or None, tau_thrust=p["tau_thrust"] or None,
                control_rate=control_rate, noise=noise, wind=wind, slack=p["slack"],
            )  # fmt: skip
        except ValueError as exc:
            raise ScenarioError(f"plant: {exc}", "plant.slack") from None
        return None if options.ideal else options

    def plant_params(self) -> SystemParams:
        """The plant's parameters: ``params`` with the ``plant.mismatch_*`` fractions applied."""
        from .sim.plant import mismatched

        fractions = {k[len("mismatch_"):]: v for k, v in self.plant.items()
                     if k.startswith("mismatch_") and v != 0.0}  # fmt: skip
        return mismatched(self.params, **fractions) if fractions else self.params

    def simulate_options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`tetherbar.simulate` from the ``[integrator]`` table."""
        opts = dict(self.integrator)
        return {
            "method": opts["method"],
            "rtol": opts["rtol"],
            "atol": opts["atol"],
            "sample_dt": opts["sample_dt"],
            "dt": opts["dt"],
            "max_step": opts["max_step"],
        }

    def simulate(
        self,
        *,
        controller: Controller | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> SimulationResult:
        """Run the scenario: :func:`tetherbar.simulate` with its controller, initial state,
        duration and integrator options, on the ``[plant]`` table's plant."""
        from .sim import simulate

        ctrl = controller if controller is not None else self.controller()
        options = self.simulate_options()
        plant = self.plant_options()
        if plant is not None:
            options.pop("method")
            options.pop("dt")
            options["plant"] = plant
        return simulate(
            self.plant_params(),
            ctrl,
            self.initial_state(ctrl),
            self.duration,
            progress=progress,
            **options,
        )

    def well_posedness(self) -> WellPosedness:
        """Both slacks of the well-posedness condition (spec 4) over ``[0, duration]``."""
        return _well_posedness(self.params, self.gains, self.reference, self.duration)

    def with_overrides(self, overrides: Sequence[str]) -> Scenario:
        """A copy with ``key.path=value`` overrides applied (validated again)."""
        return parse_scenario(self.to_dict(), overrides, source=self.source)


def _toml_key(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else _toml_string(name)


def _build_reference(spec: Mapping[str, Any]) -> PoseReference:
    kind = spec["kind"]
    if kind == "circle":
        return Circle(radius=spec["radius"], rate=spec["rate"], height=spec["height"])
    if kind == "figure-eight":
        return FigureEight(size=spec["size"], rate=spec["rate"], height=spec["height"])
    if kind == "hover":
        return Hover(position=spec["position"], direction=spec["direction"])
    return PointToPoint(
        start=spec["start"],
        end=spec["end"],
        t_start=spec["t_start"],
        duration=spec["duration"],
        direction_start=spec["direction_start"],
        direction_end=spec["direction_end"],
        order=spec["order"],
    )


def _pose_state(params: SystemParams, spec: Mapping[str, Any]) -> NDArray[np.float64]:
    from .transforms import admissible_state

    def unit(name: str) -> NDArray[np.float64]:
        v = np.asarray(spec[name], dtype=float)
        return v / np.linalg.norm(v)

    return admissible_state(
        params, spec["p"], unit("n"), unit("n1"), unit("n2"), spec["v"], spec["omega"],
        spec["omega1"], spec["omega2"], r=[unit("r1"), unit("r2")],
    )  # fmt: skip


_WP_CACHE: dict[tuple[Any, ...], WellPosedness] = {}


def _well_posedness(
    params: SystemParams, gains: Gains, reference: Mapping[str, Any], duration: float
) -> WellPosedness:
    """The report of spec 4 on 601 samples of ``[0, duration]`` (as the controller's own),
    remembered: the suprema over the reference cost about 0.1 s."""
    key = (params, gains, tuple((k, toml_value(v)) for k, v in reference.items()), duration)
    if key not in _WP_CACHE:
        if len(_WP_CACHE) > 64:
            _WP_CACHE.clear()
        ref = _build_reference(reference)
        _WP_CACHE[key] = well_posedness(params, gains, ref, horizon=duration, samples=601)
    return _WP_CACHE[key]


# --- loading ----------------------------------------------------------------------------------


def load_scenario(
    path_or_preset: str | Path,
    overrides: Sequence[str] = (),
    *,
    check_well_posedness: bool = True,
) -> Scenario:
    """Read a scenario file or a preset, apply ``key.path=value`` overrides, validate.

    Parameters
    ----------
    path_or_preset : str or Path
        A TOML file, or the name of a preset (:func:`preset_names`).
    overrides : sequence of str
        ``"key.path=value"``, the value read as a TOML value (``gains.kp=2.0``,
        ``reference.end=[1, 0, 1]``) or, when it is not one, as a string (``mode=paper``).
    check_well_posedness : bool
        Reject gains that violate the well-posedness condition badly (even the authors'
        bookkeeping leaves no slack). ``tetherbar check`` turns this off to print the table.

    Raises
    ------
    ScenarioError
        The file cannot be read (missing, a directory, larger than :data:`MAX_FILE_BYTES`, not
        UTF-8: the message gives the byte offset) or parsed (not TOML, arrays nested too deeply,
        an integer too long), or a key is unknown, of the wrong type, out of its bounds, or
        rejected by the model (the message names the key's dotted path). A UTF-8 byte order
        mark is accepted.
    """
    path = Path(path_or_preset)
    shown = _show_name(str(path_or_preset))
    if _safely(path.is_file):
        text = _read_text(path, shown)
        source, name = shown, path.stem
    elif str(path_or_preset) in preset_names():
        name = str(path_or_preset)
        text, source = preset_text(name), f"preset {name}"
    elif _safely(path.exists):
        raise ScenarioError(f"{shown}: is not a file (expected a scenario .toml file or a preset)")
    else:
        raise ScenarioError(_not_found(str(path_or_preset)))
    data = _loads(text, source)
    return parse_scenario(
        data, overrides, source=source, name=name, check_well_posedness=check_well_posedness
    )


def _safely(test: Callable[[], bool]) -> bool:
    """``path.is_file()`` or ``path.exists()``, False for a name the system refuses (too long,
    a NUL byte)."""
    try:
        return test()
    except (OSError, ValueError):
        return False


def _read_text(path: Path, shown: str) -> str:
    """The file's text: at most :data:`MAX_FILE_BYTES`, UTF-8 (a byte order mark dropped)."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(
                f"{shown}: {size} bytes; expected a scenario file of at most {MAX_FILE_BYTES} "
                "bytes (a resolved scenario is about 5 kB)"
            )
        with path.open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{shown}: cannot read the scenario file ({exc.strerror})") from None
    skip = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    try:
        return data[skip:].decode("utf-8")
    except UnicodeDecodeError as exc:
        offset = skip + exc.start
        raise ScenarioError(
            f"{shown}: not UTF-8 text: byte 0x{data[offset]:02x} at offset {offset} cannot be "
            f"decoded as utf-8 ({exc.reason}); save the file as UTF-8"
        ) from None


def _loads(text: str, source: str) -> dict[str, Any]:
    """``tomllib.loads``, every failure a :class:`ScenarioError` (naming the key when it can)."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        key = _key_whose_value(text, _DEEP)
        problem = "arrays or inline tables nested too deeply to read"
    except ValueError:  # an integer of more than 4300 digits (sys.get_int_max_str_digits)
        key = _key_whose_value(text, _LONG_INT)
        problem = "an integer of more than 4300 digits"
    if key is None:
        raise ScenarioError(f"{source}: {problem}")
    expected = SCHEMA[key].expected() if key in SCHEMA else "a value of the schema"
    raise ScenarioError(f"{source}: {key}: {problem}; expected {expected}", key)


_HEADER = re.compile(r"[ \t]*\[[ \t]*([A-Za-z0-9_.-]+)[ \t]*\][ \t]*(#.*)?$")
_ASSIGN = re.compile(r"[ \t]*([A-Za-z0-9_.-]+)[ \t]*=[ \t]*")
_DEEP = re.compile(r"[\[{](?:[ \t]*[\[{]){40}")
_LONG_INT = re.compile(r"[+-]?[0-9_]{4300}")


def _key_whose_value(text: str, value: re.Pattern[str]) -> str | None:
    """The dotted key of the first line ``key = ...`` whose value starts with ``value``."""
    table = ""
    for line in text.splitlines():
        header = _HEADER.match(line)
        if header:
            table = header.group(1)
            continue
        assign = _ASSIGN.match(line)
        if assign and value.match(line, assign.end()):
            name = assign.group(1)
            return _show_name(f"{table}.{name}" if table else name)
    return None


def parse_scenario(
    data: Mapping[str, Any],
    overrides: Sequence[str] = (),
    *,
    source: str = "scenario",
    name: str = "scenario",
    check_well_posedness: bool = True,
) -> Scenario:
    """Validate a scenario given as nested tables (what ``tomllib`` returns); see
    :func:`load_scenario`. ``name`` is the default of the ``name`` key."""
    try:
        return _parse(data, overrides, name, check_well_posedness, source)
    except ScenarioError as exc:
        if str(exc).startswith(source + ":"):
            raise
        raise ScenarioError(f"{source}: {exc}", exc.key) from None


def _parse(
    data: Mapping[str, Any],
    overrides: Sequence[str],
    default_name: str,
    check_wp: bool,
    source: str,
) -> Scenario:
    raw: dict[str, Any] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    overridden: dict[str, str] = {}
    for text in overrides:
        key, value = parse_override(text)
        if key in _SELECTORS and isinstance(raw.get(key.partition(".")[0]), dict):
            _drop_other_kind(raw, key, value, overridden)
        _apply_override(raw, key, value)
        overridden[key] = text
    flat = _flatten(raw)
    given = {**{k: 1 for k in flat}, **{k: 2 for k in overridden}}

    def note(key: str) -> str:
        return " (from --set)" if key in overridden else ""

    resolved: dict[str, Any] = {}
    params: SystemParams | None = None
    gains: Gains | None = None
    for key, spec in SCHEMA.items():
        if key.startswith("gains.") and params is None:
            params = _make(SystemParams, "params", resolved, given)
        if key.startswith("reference.") and gains is None:
            gains = _make(Gains, "gains", resolved, given)
            _check_step4(params, gains, resolved, given, note)
        if spec.only_for is not None and resolved[spec.only_for[0]] not in spec.only_for[1]:
            if key in flat:
                raise ScenarioError(_not_for(key, spec.only_for[0], resolved, note(key)), key)
            continue
        if key in flat:
            resolved[key] = _check(key, spec, flat[key], note(key))
        elif key == "name":
            resolved[key] = default_name
        else:
            default = spec.default(resolved) if callable(spec.default) else spec.default
            resolved[key] = list(default) if isinstance(default, list) else default
    assert params is not None and gains is not None

    def table(prefix: str) -> dict[str, Any]:
        return {k[len(prefix) + 1 :]: v for k, v in resolved.items() if k.startswith(prefix + ".")}

    reference = table("reference")
    try:
        _build_reference(reference)
    except ReferenceError_ as exc:
        key = _reference_key(str(exc), reference)
        raise ScenarioError(f"{key} = {_show(resolved[key])}{note(key)}: {exc}", key) from None
    initial = table("initial")
    if initial["kind"] == "pose":
        _check_pose(initial)
    if check_wp:
        wp = _well_posedness(params, gains, reference, resolved["duration"])
        _check_well_posed(wp, params, gains, resolved, note)
    scenario = Scenario(
        name=resolved["name"],
        description=resolved["description"],
        mode=resolved["mode"],
        duration=resolved["duration"],
        throttle=resolved["throttle"],
        compiled=resolved["compiled"],
        params=params,
        gains=gains,
        reference=reference,
        initial=initial,
        integrator=table("integrator"),
        plant=table("plant"),
        source=source,
    )
    _check_run_size(scenario, given, note)
    return scenario


def _given(keys: Sequence[str], given: Mapping[str, int], default: str) -> str:
    """The key to name of ``keys``: the last one given with --set, else the last one the file
    gives, else ``default`` (``given``: 2 for a key from --set, 1 for one from the file)."""
    rank = max((given.get(k, 0) for k in keys), default=0)
    if rank == 0:
        return default
    return [k for k in keys if given.get(k, 0) == rank][-1]


def _check_step4(
    params: SystemParams | None,
    gains: Gains,
    resolved: Mapping[str, Any],
    given: Mapping[str, int],
    note: Callable[[str], str],
) -> None:
    """Refuse a step-4 correction so strong that the run is stiff (:data:`MAX_STEP4_GAIN`)."""
    assert params is not None
    for i, (m_i, l_i) in enumerate(zip(params.vehicle_masses, params.cable_lengths, strict=True)):
        gain = gains.k_Vomega / (gains.k_Vr * m_i * l_i)
        if gain <= MAX_STEP4_GAIN:
            continue
        key = _given(
            (f"params.m{i + 1}", f"params.l{i + 1}", "gains.k_Vomega", "gains.k_Vr"),
            given,
            "gains.k_Vr",
        )
        need = gains.k_Vomega / (MAX_STEP4_GAIN * m_i * l_i)
        raise ScenarioError(
            f"{key} = {_show(resolved[key])}{note(key)}: k_Vomega/(k_Vr m{i + 1} l{i + 1}) = "
            f"{gain:.3g} 1/(kg m), the gain of the step-4 correction, exceeds "
            f"{MAX_STEP4_GAIN:g}: the run would be stiff (about 50 steps per simulated second "
            f"per unit); expected gains.k_Vr >= {need:.3g}",
            key,
        )


def _check_run_size(
    scenario: Scenario, given: Mapping[str, int], note: Callable[[str], str]
) -> None:
    """The ``[plant]`` table as a whole, the plant's parameters, and what the run will hold:
    at most :data:`MAX_SAMPLES` samples and :data:`MAX_CONTROL_PERIODS` control periods."""
    plant = scenario.plant_options()  # validates the [plant] table as a whole
    try:
        scenario.plant_params()
    except ValueError as exc:
        named = re.findall(r"SystemParams\.(\w+)", str(exc))
        keys = [f"plant.mismatch_{n}" for n in named]
        key = _given(keys, given, keys[-1] if keys else "plant.mismatch_m")
        value = scenario.plant.get(key.partition(".")[2], 0.0)
        raise ScenarioError(
            f"{key} = {_show(value)}{note(key)}: the plant's parameters are out of bounds: {exc}",
            key,
        ) from None
    duration, opts = scenario.duration, scenario.integrator
    euler = opts["method"] == "euler" and plant is None
    step_key = "integrator.dt" if euler else "integrator.sample_dt"
    step = opts["dt"] if euler else opts["sample_dt"]
    if euler and step > duration:
        key = _given(("duration", step_key), given, step_key)
        raise ScenarioError(
            f"{key} = {_show(scenario.values()[key])}{note(key)}: expected the Euler step "
            f"integrator.dt = {step:g} s no longer than duration = {duration:g} s (the run "
            "takes whole steps)",
            key,
        )
    samples = duration / step
    if samples > MAX_SAMPLES:
        key = _given(("duration", step_key), given, "duration")
        raise ScenarioError(
            f"{key} = {_show(scenario.values()[key])}{note(key)}: duration/"
            f"{step_key.partition('.')[2]} = {samples:.3g} samples; expected at most "
            f"{MAX_SAMPLES:.0e} (a result holds 65 numbers per sample: "
            f"{samples * 65 * 8 / 2**30:.3g} GiB); shorten the run or sample it less often",
            key,
        )
    rate = scenario.plant["control_rate"]
    if rate * duration > MAX_CONTROL_PERIODS:
        key = _given(("duration", "plant.control_rate"), given, "plant.control_rate")
        raise ScenarioError(
            f"{key} = {_show(scenario.values()[key])}{note(key)}: control_rate*duration = "
            f"{rate * duration:.3g} control periods; expected at most {MAX_CONTROL_PERIODS:.0e} "
            "(each is an integration segment)",
            key,
        )


_SELECTORS = ("reference.kind", "initial.kind")


def _drop_other_kind(
    raw: dict[str, Any], selector: str, kind: Any, overridden: Mapping[str, str]
) -> None:
    """``--set reference.kind=hover`` on a file with a circle: the file's circle keys go (the
    keys given with --set stay, and are checked against the new kind)."""
    table_name = selector.partition(".")[0]
    table = dict(raw[table_name])
    for name in list(table):
        key = f"{table_name}.{name}"
        spec = SCHEMA.get(key)
        if (
            spec is not None
            and spec.only_for is not None
            and spec.only_for[0] == selector
            and kind not in spec.only_for[1]
            and key not in overridden
        ):
            del table[name]
    raw[table_name] = table


def _not_for(key: str, selector: str, resolved: Mapping[str, Any], note: str) -> str:
    value = resolved[selector]
    takes = [k for k, s in SCHEMA.items() if s.only_for is not None
             and s.only_for[0] == selector and value in s.only_for[1]]  # fmt: skip
    return (
        f"{key}{note}: not a key of {selector} = {_show(value)} (that one takes "
        f"{', '.join(takes) if takes else 'no further keys'})"
    )


def _flatten(raw: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys of the file's values; unknown tables and keys rejected."""
    flat: dict[str, Any] = {}
    for top, value in raw.items():
        if top in TABLES:
            if not isinstance(value, dict):
                raise ScenarioError(
                    f"{top} = {_show(value)}: expected a table ([{top}] with its keys)", top
                )
            for name, v in value.items():
                key = f"{top}.{name}"
                if isinstance(v, dict):
                    shown = _show_name(key)
                    raise ScenarioError(f"{shown}: unknown table (expected a value)", shown)
                if key not in SCHEMA:
                    raise ScenarioError(_unknown(key), _show_name(key))
                flat[key] = v
        elif isinstance(value, dict):
            raise ScenarioError(_unknown(top, table=True), _show_name(top))
        elif top not in SCHEMA:
            raise ScenarioError(_unknown(top), _show_name(top))
        else:
            flat[top] = value
    return flat


def _unknown(key: str, table: bool = False) -> str:
    short = len(key) < 100  # difflib takes quadratic time
    if table:
        close = difflib.get_close_matches(key, TABLES, n=1) if short else []
        known = "tables: " + ", ".join(f"[{t}]" for t in TABLES)
    else:
        prefix = key.partition(".")[0] if "." in key and key.partition(".")[0] in TABLES else ""
        candidates = [k for k in SCHEMA if k.rpartition(".")[0] == prefix]
        close = difflib.get_close_matches(key, candidates, n=1) if short else []
        known = ("keys of [" + prefix + "]: " if prefix else "top-level keys: ") + ", ".join(
            k.rpartition(".")[2] for k in candidates
        )
    hint = f"; did you mean {close[0]}?" if close else ""
    return f"{_show_name(key)}: unknown {'table' if table else 'key'}{hint} ({known})"


def _make(cls: Any, table: str, resolved: Mapping[str, Any], given: Mapping[str, int]) -> Any:
    """``SystemParams`` or ``Gains`` from the table, their own checks naming the key (the one
    given in the file or with --set, of those the message names)."""
    names = _PARAM_NAMES if cls is SystemParams else _GAIN_NAMES
    try:
        return cls(**{n: resolved[f"{table}.{n}"] for n in names})
    except (TypeError, ValueError) as exc:
        named = [f"{table}.{n}" for n in re.findall(rf"{cls.__name__}\.(\w+)", str(exc))]
        key = _given(named, given, named[-1] if named else f"{table}.{names[0]}")
        how = " (from --set)" if given.get(key) == 2 else ""
        if key not in given:
            how = f" (the default, {SCHEMA[key].default_doc or 'the paper'})"
        raise ScenarioError(f"{key} = {_show(resolved[key])}{how}: {exc}", key) from None


def _reference_key(message: str, spec: Mapping[str, Any]) -> str:
    for name in sorted(spec, key=len, reverse=True):
        if name != "kind" and re.search(rf"\b{name}\b", message):
            return f"reference.{name}"
    if "opposite" in message:
        return "reference.direction_end"
    return "reference.kind"


def _check_pose(initial: Mapping[str, Any]) -> None:
    """Thrust directions on the cables' side, cables not along the bar."""
    n = np.asarray(initial["n"])
    for i in (1, 2):
        if float(np.asarray(initial[f"r{i}"]) @ np.asarray(initial[f"n{i}"])) <= 0.0:
            key = f"initial.r{i}"
            raise ScenarioError(
                f"{key} = {_show(initial[f'r{i}'])}: expected a thrust direction with "
                f"n{i} . r{i} > 0 (the throttle law is undefined otherwise; n{i} = "
                f"{_show(initial[f'n{i}'])})",
                key,
            )
        if abs(float(np.asarray(initial[f"n{i}"]) @ n)) > 1.0 - 1e-12:
            key = f"initial.n{i}"
            raise ScenarioError(
                f"{key} = {_show(initial[f'n{i}'])}: expected a cable direction not along the "
                f"bar (initial.n = {_show(initial['n'])})",
                key,
            )


def _check_well_posed(
    wp: WellPosedness,
    params: SystemParams,
    gains: Gains,
    resolved: Mapping[str, Any],
    note: Callable[[str], str],
) -> None:
    """Reject gains for which even the authors' bookkeeping of spec 4 leaves no slack."""
    if wp.authors_slack >= 0.0:
        return
    lever = params.J / (params.m * min(abs(params.d1), abs(params.d2)))
    G = gains
    terms = {
        "gains.kp": (G.kp * G.sp, "kp sp"),
        "gains.kv": (G.kv * G.sv, "kv sv"),
        "gains.kp_n": (lever * G.kp_n, "J/(m min|d_i|) kp_n"),
        "gains.kd_n": (lever * G.kd_n * G.sd, "J/(m min|d_i|) kd_n sd"),
        "gains.k": (lever * abs(G.k), "J/(m min|d_i|) |k|"),
        "reference.kind": (
            wp.sup_p_ref_ddot + lever * wp.sup_tau_ref_authors,
            "the reference's sup|p*''| + J/(m min|d_i|) sup|tau*|",
        ),
    }
    ranked = sorted(terms.items(), key=lambda kv: -kv[1][0])
    key = ranked[0][0]
    listing = ", ".join(f"{text} = {value:.3g}" for _, (value, text) in ranked[:3])
    raise ScenarioError(
        f"{key} = {_show(resolved[key])}{note(key)}: the gains violate the well-posedness "
        f"condition (spec 4, eq. 32) badly: even the authors' bookkeeping leaves slack "
        f"{wp.authors_slack:.3g} m/s^2 (rigorous: {wp.rigorous_slack:.3g}); g = {params.g:g} "
        f"m/s^2 must exceed the sum of the terms, the largest {listing} m/s^2. Lower {key}"
        f"{' (slow the reference down)' if key == 'reference.kind' else ''}; "
        "tetherbar check SCENARIO prints the table",
        key,
    )
