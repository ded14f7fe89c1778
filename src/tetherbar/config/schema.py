"""The scenario schema: every key of a scenario file, its type, unit, bounds, meaning and why.

:data:`SCHEMA` maps each dotted key (``"gains.kp"``) to its :class:`Key`, in the order the
loader resolves them and the writer writes them. The rows of ``[params]`` and ``[gains]`` are
derived from the fields' metadata in :mod:`tetherbar.params` (meaning, unit, bounds and their
reason), the one source of those; the other keys are defined here. :func:`markdown_table`
renders a table's keys as ``docs/scenario-files.md`` lists them.

>>> SCHEMA["params.m"].expected()
'a number in [0.001, 1000] (bar mass, kg)'
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

from ..params import STEP5_GAINS, Gains, SystemParams, paper_separation
from ..rigid import INERTIA_RANGE, VehicleParams
from ..sim.rotors import DEFAULT_DRAG_RATIO, DEFAULT_SPEED_MAX, RotorOptions, Rotors

__all__ = [
    "SCHEMA",
    "TABLES",
    "OPTIONAL_TABLES",
    "REFERENCE_KINDS",
    "LAWS",
    "INITIAL_KINDS",
    "METHODS",
    "MAX_DURATION",
    "MAX_SAMPLES",
    "MAX_CONTROL_PERIODS",
    "MAX_STEP4_GAIN",
    "MAX_OVERRIDE_CHARS",
    "MAX_FILE_BYTES",
    "SHOW_CHARS",
    "MIN_DIRECTION",
    "PARAM_NAMES",
    "GAIN_NAMES",
    "REQUIRED",
    "MOVED",
    "Key",
    "Resolved",
    "ScenarioError",
    "markdown_table",
]

#: Tables of a scenario file, in the order they are resolved and written.
TABLES = ("params", "gains", "reference", "initial", "integrator", "plant", "vehicles", "rotors")
#: The optional tables: resolved (and written) only when the file has them. ``[vehicles]`` makes
#: the vehicles rigid bodies flown by step 5 (``tetherbar.TorqueController``) or by step 4 behind
#: a body-rate loop (``vehicles.law = "rate-loop"``), ``[rotors]`` flies them on the rotor-level
#: plant.
OPTIONAL_TABLES = ("vehicles", "rotors")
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


# --- the keys -------------------------------------------------------------------------------

#: The default of a key that has none (``name``: the file's stem, given by the loader).
REQUIRED: Any = object()
Resolved = Mapping[str, Any]


@dataclass(frozen=True)
class Key:
    """One key of the schema: its type, range, default and meaning.

    ``kind`` is ``"float"``, ``"int"``, ``"str"``, ``"bool"``, ``"vec3"`` (3 finite numbers) or
    ``"direction"`` (3 finite numbers, not all zero; normalised where it is used), ``"inertia"``
    (3 principal moments, or a 3x3 matrix as 3 rows of 3 numbers). ``default`` is a
    value, or a function of the keys resolved so far (``default_doc`` then says what it is).
    ``only_for = (selector, values)`` makes the key valid only when the selector key (e.g.
    ``reference.kind``) has one of ``values``.

    ``gt``, ``ge``, ``nonzero`` and ``allow_inf`` say what a value means (the sign a mass must
    have); ``bounds = (lo, hi)`` is the closed range a run needs, with the reason in ``why``:
    of ``|value|`` with ``magnitude``, of each entry of a vector, and besides 0 (off) with
    ``off``. ``max_chars`` bounds a string, which must also be one line. The ``choices`` of a
    ``"bool"`` key are the strings it takes besides true and false (``"auto"``).
    """

    kind: Literal["float", "int", "str", "bool", "vec3", "direction", "inertia"]
    doc: str
    default: Any = REQUIRED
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
            if self.choices:
                text = "true, false or " + " or ".join(f'"{c}"' for c in self.choices)
        elif self.kind == "inertia":
            text = "a list of 3 numbers or 3 rows of 3 numbers"
            if bounds and self.bounds is not None:
                text += f", the moments in [{_num(self.bounds[0])}, {_num(self.bounds[1])}]"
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
            return paper_separation(SystemParams(**{k: r[f"params.{k}"] for k in PARAM_NAMES}))
        value: float = getattr(_PAPER_GAINS, name)
        return value

    return default


_PAPER = SystemParams.paper()
_PAPER_GAINS = Gains.paper()
PARAM_NAMES = tuple(f.name for f in dataclasses.fields(SystemParams))
GAIN_NAMES = tuple(f.name for f in dataclasses.fields(Gains))


def _field_key(cls: type, name: str, default: Any, default_doc: str | None = None) -> Key:
    """The key of a field of :class:`SystemParams` or :class:`Gains`: its meaning, unit, bounds
    and their reason are the field's metadata (``> 0`` where the lower bound is positive); a
    default of the project's own (not the paper's) is written with its reason."""
    field = {f.name: f for f in dataclasses.fields(cls)}[name]
    md = field.metadata
    if "default_why" in md:
        default_doc = f"{field.default!r}, {md['default_why']}"
    lo = md["bounds"][0]
    return Key(
        "float",
        md["doc"],
        default=default,
        default_doc=default_doc,
        unit=md["unit"],
        gt=0.0 if lo > 0 else None,
        bounds=md["bounds"],
        why=md["why"],
    )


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

_ROTORS = Rotors()
_RATE = (1e-3, 1e3)
_RATE_WHY = "as the other rates: under 1e-3 1/s nothing converges, over 1e3 1/s the run is stiff"
_HEADING = (-100.0, 100.0)
_HEADING_WHY = "an angle beyond 16 turns is a typo (degrees for radians)"
_INERTIA_WHY = (
    f"symmetric positive definite, a rigid body's (triangle inequality), the moments in "
    f"[{INERTIA_RANGE[0]:g}, {INERTIA_RANGE[1]:g}] kg m^2: a toy to a helicopter"
)


#: The vehicles' laws (``vehicles.law``).
LAWS = ("torque", "rate-loop")
_RATE_LOOP = ("vehicles.law", ("rate-loop",))
#: The rate loop's defaults: 500 Hz, k_rate = 50 1/s (2.5 times step 4's k_r), k_D = 0.5 (a
#: proportional loop oscillates behind the rotors' 40-ms lag; half the limit of a rigid body).
DEFAULT_RATE_HZ = 500.0
DEFAULT_RATE_GAIN = 50.0
DEFAULT_DERIVATIVE_GAIN = 0.5


def _derivative_default(r: Resolved) -> float:
    return DEFAULT_DERIVATIVE_GAIN if r["vehicles.rate_hz"] > 0 else 0.0


def _params(r: Resolved) -> SystemParams:
    return SystemParams(**{k: r[f"params.{k}"] for k in PARAM_NAMES})


def _inertia(i: int) -> Callable[[Resolved], list[float]]:
    """The default frame's principal moments for the scenario's vehicle mass ``m{i+1}``."""

    def default(r: Resolved) -> list[float]:
        J = VehicleParams.for_system(_params(r)).J(i)
        return [J[0][0], J[1][1], J[2][2]]

    return default


def _k_f(i: int) -> Callable[[Resolved], float]:
    """``k_f`` of vehicle ``i``: thrust to weight 2.2 (bar share included) at ``speed_max``."""

    def default(r: Resolved) -> float:
        k_f = RotorOptions.for_system(_params(r)).rotors[i].k_f  # type: ignore[index]
        return float(k_f * (DEFAULT_SPEED_MAX / r["rotors.speed_max"]) ** 2)

    return default


def _k_m(i: int) -> Callable[[Resolved], float]:
    def default(r: Resolved) -> float:
        return float(DEFAULT_DRAG_RATIO * r[f"rotors.k_f{i + 1}"])

    return default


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
    **{f"params.{n}": _field_key(SystemParams, n, getattr(_PAPER, n)) for n in PARAM_NAMES},
    **{
        f"gains.{n}": _field_key(Gains, n, _paper_gain(n),
                                 "0.25 m g d1 / J" if n == "k" else "the authors'")
        for n in GAIN_NAMES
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
    **{
        f"vehicles.inertia{i + 1}": Key("inertia", f"inertia J_{i + 1} of vehicle {i + 1} in its "
                                        "body frame (principal moments or a 3x3 matrix)",
                                        default=_inertia(i), unit="kg m^2",
                                        default_doc=f"a 450-mm quadrotor scaled to m{i + 1}",
                                        why=_INERTIA_WHY)
        for i in (0, 1)
    },
    "vehicles.law": Key("str", "the law: torque (step 5 and the yaw law) or rate-loop (step 4 "
                        "behind a body-rate PID)",
                        default="torque", choices=LAWS),
    "vehicles.rate_hz": Key("float", "rate loop: its rate, the command held between samples "
                            "(0: continuous)", default=DEFAULT_RATE_HZ, unit="Hz", ge=0.0,
                            only_for=_RATE_LOOP, bounds=(10.0, 1e4), off=True,
                            why="flight controllers run rate loops at 0.25 to 8 kHz; each "
                            "period is a step of the run"),
    "vehicles.rate_gain": Key("float", "rate loop: proportional gain k_rate (its bandwidth)",
                              default=DEFAULT_RATE_GAIN, unit="1/s", gt=0.0, only_for=_RATE_LOOP,
                              bounds=_RATE, why=_RATE_WHY),
    "vehicles.rate_integral_gain": Key("float", "rate loop: integral gain k_I (0: none)",
                                       default=0.0, unit="1/s^2", ge=0.0, only_for=_RATE_LOOP,
                                       bounds=(0.0, 1e5),
                                       why="k_I/k_rate is the integral's corner frequency: "
                                       "above 1e5 1/s^2 it is beyond any rate loop's bandwidth"),
    "vehicles.rate_derivative_gain": Key(
        "float", "rate loop: derivative gain k_D (0: none; sampled loops only)",
        default=_derivative_default,
        default_doc=f"{DEFAULT_DERIVATIVE_GAIN:g} (sampled), 0 (continuous)", ge=0.0,
        only_for=_RATE_LOOP, bounds=(0.0, 1.0),
        why="from k_D = 1 the sampled loop on a rigid body is unstable (a root at -k_D)"),
    "vehicles.psi1": Key("float", "desired heading psi*_1 of vehicle 1 (constant)", default=0.0,
                         unit="rad", bounds=_HEADING, why=_HEADING_WHY),
    "vehicles.psi2": Key("float", "desired heading psi*_2 of vehicle 2 (constant)", default=0.0,
                         unit="rad", bounds=_HEADING, why=_HEADING_WHY),
    "vehicles.initial_rates": Key("str", "initial body rates: zero or desired (omega_di, or "
                                  "the rate loop's command: no rate error at t = 0)",
                                  default="zero", choices=("zero", "desired")),
    "rotors.enabled": Key("bool", "fly the rotor-level plant (false: torques applied exactly)",
                          default=True),
    "rotors.arm_length": Key("float", "arm length, centre to each rotor (X frame)",
                             default=_ROTORS.arm_length, unit="m", gt=0.0, bounds=(1e-3, 10.0),
                             why="from a 2-mm toy to a 20-m frame"),
    "rotors.motor_time_constant": Key("float", "motor lag T_m: w' = (w_c - w)/T_m",
                                      default=_ROTORS.motor_time_constant, unit="s", gt=0.0,
                                      bounds=_LAG, why="a lag under 1 ms makes the run stiff, "
                                      "over 10 s the vehicles never respond"),
    "rotors.speed_max": Key("float", "largest rotor speed", default=_ROTORS.speed_max,
                            unit="rad/s", gt=0.0, bounds=(1.0, 1e5),
                            why="1e5 rad/s is beyond any motor"),
    "rotors.idle_fraction": Key("float", "smallest rotor speed (idle) as a fraction of "
                                "speed_max", default=_ROTORS.speed_min / _ROTORS.speed_max,
                                ge=0.0, bounds=(0.0, 0.9),
                                why="0 is a motor that stops; above 0.9 the rotors have no room "
                                "left to make torques"),
    **{
        f"rotors.k_f{i + 1}": Key("float", f"thrust coefficient of vehicle {i + 1}'s rotors: "
                                  "f = k_f w^2", default=_k_f(i), unit="N/(rad/s)^2", gt=0.0,
                                  default_doc="thrust to weight 2.2 with the bar's share, at "
                                  "speed_max", bounds=(1e-12, 1.0),
                                  why="k_f w_max^2 must lift the vehicle: out of this range no "
                                  "rotor of a multirotor is")
        for i in (0, 1)
    },
    **{
        f"rotors.k_m{i + 1}": Key("float", f"drag-torque coefficient of vehicle {i + 1}'s "
                                  "rotors", default=_k_m(i), unit="N m/(rad/s)^2", gt=0.0,
                                  default_doc="0.016 m times k_f", bounds=(1e-15, 1.0),
                                  why="the yaw torque a rotor's drag gives is a small fraction "
                                  "of its thrust times a metre")
        for i in (0, 1)
    },
}  # fmt: skip


#: Keys that moved to another table, by their old dotted path: a file that still has one is
#: refused with a message naming where it went. Step 5's gains were keys of ``[vehicles]``
#: until they became fields of :class:`Gains` (``[gains]``, like the other gains).
MOVED: dict[str, str] = {f"vehicles.{n}": f"gains.{n}" for n in STEP5_GAINS}


def markdown_table(table: str) -> str:
    """The keys of ``table`` (``""``: the top level) as the Markdown table of
    ``docs/scenario-files.md``: key, value (type and bounds), default, meaning, why."""
    rows = ["| key | value | default | meaning | why |", "|---|---|---|---|---|"]
    for key, spec in SCHEMA.items():
        prefix, _, name = key.rpartition(".")
        if prefix != table:
            continue
        if spec.default_doc is not None:
            default = spec.default_doc
        elif callable(spec.default) or spec.default is REQUIRED:
            default = ""
        else:
            default = f"`{_default_text(spec.default)}`"
        meaning = spec.doc + (f", {spec.unit}" if spec.unit else "") + "."
        if spec.only_for is not None:
            meaning += " Only for " + ", ".join(f"`{k}`" for k in spec.only_for[1]) + "."
        cells = [f"`{name}`", spec.type_text(bounds=True), default, meaning, spec.why]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


def _default_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_default_text(v) for v in value) + "]"
    return repr(value) if not (isinstance(value, float) and math.isinf(value)) else "inf"
