"""The axes of a sweep: their names, their kinds (grids and seeded random samples), their values.

A state axis (:data:`AXES`) moves the initial state
(:func:`tetherbar.sweeps.perturb.initial_state`); ``k``, ``gains.<field>``, ``params.<field>``
and ``plant.<field>`` set a field of the gains, of the parameters (controller and plant) or of
the plant's parameters only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..params import Gains, SystemParams
from ..state import shorten
from .errors import did_you_mean, fail
from .keys import AXIS_POINT, check

__all__ = ["AXES", "GROUPS", "Axis", "flatten_axes", "parse_axis"]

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
#: The groups of structure axes (``gains.kp``...) and the fields each may set.
GROUPS = {"gains": _GAIN_FIELDS, "params": _PARAM_FIELDS, "plant": _PARAM_FIELDS}

_GRID_KINDS = ("linspace", "geomspace", "values")
_RANDOM_KINDS = ("uniform", "normal")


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
        return head if head in GROUPS and "." in self.name else "state"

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


def flatten_axes(axes: Mapping[str, Any]) -> list[tuple[str, Any]]:
    """``gains.kp = {...}`` (a TOML dotted key, i.e. a nested table) -> ``("gains.kp", {...})``."""
    flat: list[tuple[str, Any]] = []
    for name, spec in axes.items():
        if name in GROUPS and isinstance(spec, Mapping) and not (set(spec) & _axis_kinds()):
            for sub, sub_spec in spec.items():
                flat.append((f"{name}.{sub}", sub_spec))
        else:
            flat.append((name, spec))
    return flat


def _axis_kinds() -> set[str]:
    return set(_GRID_KINDS) | set(_RANDOM_KINDS)


def _known_axes() -> list[str]:
    names = list(AXES)
    for group, fields_ in GROUPS.items():
        names += [f"{group}.{f}" for f in fields_]
    return names


def parse_axis(source: str, name: str, spec: Any) -> Axis:
    known = _known_axes()
    if name not in known:
        raise fail(
            source,
            f"unknown axis {shorten(name)}{did_you_mean(name, known)}; axes: "
            f"{', '.join(AXES)}, gains.<field>, params.<field>, plant.<field>",
        )
    where = f"axis {name!r}"
    if not isinstance(spec, Mapping) or len(spec) != 1 or next(iter(spec)) not in _axis_kinds():
        raise fail(
            source,
            f"{where} must be a table with exactly one of {', '.join(sorted(_axis_kinds()))}, "
            f"e.g. {name} = {{ linspace = [0.0, 1.0, 5] }}; got {shorten(spec)}",
        )
    kind, arg = next(iter(spec.items()))
    if kind == "values":
        if not isinstance(arg, list):
            raise fail(source, f"{where}: values must be a list of numbers, got {shorten(arg)}")
        if not arg:
            raise fail(source, f"{where} has an empty grid (values = []); give at least one value")
        clean: Any = [
            check(source, f"{where} values[{i}]", AXIS_POINT, v) for i, v in enumerate(arg)
        ]
    elif kind in ("linspace", "geomspace"):
        if not (isinstance(arg, list) and len(arg) == 3):
            raise fail(source, f"{where}: {kind} must be [start, stop, num], got {shorten(arg)}")
        start, stop = (check(source, f"{where} {kind}[{i}]", AXIS_POINT, arg[i]) for i in (0, 1))
        num = arg[2]
        if isinstance(num, bool) or not isinstance(num, int):
            raise fail(source, f"{where}: {kind} num must be an integer, got {shorten(num)}")
        if num < 1:
            raise fail(source, f"{where} has an empty grid ({kind} num = {num}); use num >= 1")
        if kind == "geomspace" and not (start * stop > 0):
            raise fail(
                source, f"{where}: geomspace needs start and stop of the same sign, non-zero"
            )
        clean = [start, stop, num]
    else:
        if not (isinstance(arg, list) and len(arg) == 2):
            raise fail(source, f"{where}: {kind} must be [a, b], got {shorten(arg)}")
        a, b = (check(source, f"{where} {kind}[{i}]", AXIS_POINT, arg[i]) for i in (0, 1))
        if kind == "uniform" and not a < b:
            raise fail(source, f"{where}: uniform needs low < high, got [{a!r}, {b!r}]")
        if kind == "normal" and not b > 0:
            raise fail(source, f"{where}: normal needs a standard deviation > 0, got {b!r}")
        clean = [a, b]
    return Axis(name=name, spec={kind: clean})
