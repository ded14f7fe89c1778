"""Keys and values of a scenario file checked against the schema, and ``--set`` overrides.

:func:`check_value` checks one value against its :class:`~tetherbar.config.schema.Key`;
:func:`flatten` turns the file's tables into dotted keys, refusing unknown ones with the
closest known key; :func:`parse_override` and :func:`apply_override` read and apply
``--set key.path=value``. Every refusal is a :class:`ScenarioError` whose ``key`` attribute is
the dotted key.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from collections.abc import Mapping
from typing import Any

from ..params import in_bounds
from .schema import (
    MAX_OVERRIDE_CHARS,
    MIN_DIRECTION,
    MOVED,
    SCHEMA,
    SHOW_CHARS,
    TABLES,
    Key,
    ScenarioError,
)
from .toml import show, show_name

__all__ = [
    "SELECTORS",
    "check_value",
    "flatten",
    "parse_override",
    "apply_override",
    "drop_other_kind",
    "not_for",
]

_TYPE_NAMES = {
    bool: "a boolean",
    int: "an integer",
    float: "a number",
    str: "a string",
    list: "an array",
    dict: "a table",
}


def _type_name(value: Any) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _finite(value: int | float) -> bool:
    """A Python integer of any size is finite (``math.isfinite`` would overflow on it)."""
    return isinstance(value, int) or math.isfinite(value)


def check_value(key: str, spec: Key, value: Any, note: str = "") -> Any:
    """``value`` checked against ``spec`` (numbers of a float key returned as floats);
    ``note`` follows the value in a message (``" (from --set)"``)."""

    def fail(problem: str = "", why: bool = False) -> ScenarioError:
        got = f", got {problem}" if problem else ""
        if problem.startswith("did you mean"):
            got = f"; {problem}"
        reason = f": {spec.why}" if why and spec.why else ""
        return ScenarioError(
            f"{key} = {show(value)}{note}: expected {spec.expected()}{got}{reason}", key
        )

    if spec.kind == "bool":
        if not isinstance(value, bool) and not (isinstance(value, str) and value in spec.choices):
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
    if spec.kind == "inertia":
        rows = (
            value if isinstance(value, list) and all(isinstance(v, list) for v in value) else None
        )
        if (
            not isinstance(value, list)
            or len(value) != 3
            or (rows is None and any(isinstance(v, list) for v in value))
        ):
            raise fail(_type_name(value) if not isinstance(value, list) else "another shape")
        flat_values = [v for row in rows for v in row] if rows is not None else value
        if rows is not None and any(len(row) != 3 for row in rows):
            raise fail("a row that is not 3 numbers")
        if not all(_is_number(v) and _finite(v) for v in flat_values):
            raise fail("an entry that is not a finite number")
        moments = [rows[k][k] for k in range(3)] if rows is not None else flat_values
        if spec.bounds is not None and not all(in_bounds(v, *spec.bounds) for v in moments):
            raise fail(why=True)
        if rows is not None:
            return [[float(v) for v in row] for row in rows]
        return [float(v) for v in value]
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
    if spec.kind == "int":
        return value
    try:
        return float(value)
    except OverflowError:  # an integer beyond float64, in a key without bounds
        raise fail() from None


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
            f"--set {show(text)}: expected KEY=VALUE with a dotted key, e.g. --set gains.kp=2.0 "
            "or --set reference.kind=hover"
        )
    raw = raw.strip()
    expected = SCHEMA[key].expected() if key in SCHEMA else "a TOML value"
    if not raw:
        raise ScenarioError(f"--set {show(text)}: the value of {key} is empty", key)
    if "\n" in raw or "\r" in raw:
        raise ScenarioError(
            f"--set {key}={show(raw)}: the value has a line break; expected one value on one "
            "line (give each key its own --set)",
            key,
        )
    if len(raw) > MAX_OVERRIDE_CHARS:
        raise ScenarioError(
            f"--set {key}={show(raw)}: expected a value of at most {MAX_OVERRIDE_CHARS} "
            f"characters ({expected})",
            key,
        )
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    except RecursionError:
        raise ScenarioError(
            f"--set {key}={show(raw)}: arrays nested too deeply to read; expected {expected}",
            key,
        ) from None
    except ValueError:  # an integer of more than 4300 digits (sys.get_int_max_str_digits)
        raise ScenarioError(
            f"--set {key}={show(raw)}: a number too long to read; expected {expected}", key
        ) from None
    return key, value


def apply_override(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    table = data
    for i, part in enumerate(parts[:-1]):
        child = table.setdefault(part, {})
        if not isinstance(child, dict):
            path = ".".join(parts[: i + 1])
            raise ScenarioError(f"--set {key}: {path} is a value, not a table", key)
        table = child
    table[parts[-1]] = value


#: The keys that choose which other keys of their table exist.
SELECTORS = ("reference.kind", "initial.kind", "vehicles.law")


def drop_other_kind(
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


def not_for(key: str, selector: str, resolved: Mapping[str, Any], note: str) -> str:
    value = resolved[selector]
    takes = [
        k
        for k, s in SCHEMA.items()
        if s.only_for is not None and s.only_for[0] == selector and value in s.only_for[1]
    ]
    return (
        f"{key}{note}: not a key of {selector} = {show(value)} (that one takes "
        f"{', '.join(takes) if takes else 'no further keys'})"
    )


def flatten(raw: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted keys of the file's values; unknown tables and keys rejected."""
    flat: dict[str, Any] = {}
    for top, value in raw.items():
        if top in TABLES:
            if not isinstance(value, dict):
                raise ScenarioError(
                    f"{top} = {show(value)}: expected a table ([{top}] with its keys)", top
                )
            for name, v in value.items():
                key = f"{top}.{name}"
                if isinstance(v, dict):
                    shown = show_name(key)
                    raise ScenarioError(f"{shown}: unknown table (expected a value)", shown)
                if key in MOVED:
                    raise ScenarioError(_moved(key, v), key)
                if key not in SCHEMA:
                    raise ScenarioError(_unknown(key), show_name(key))
                flat[key] = v
        elif isinstance(value, dict):
            raise ScenarioError(_unknown(top, table=True), show_name(top))
        elif top not in SCHEMA:
            raise ScenarioError(_unknown(top), show_name(top))
        else:
            flat[top] = value
    return flat


def _moved(key: str, value: Any) -> str:
    new = MOVED[key]
    table, _, name = new.rpartition(".")
    return (
        f"{key} = {show(value)}: moved to {new} (step 5's gains are gains like the others); "
        f"expected {name} = ... in the [{table}] table, or --set {new}=..."
    )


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
    return f"{show_name(key)}: unknown {'table' if table else 'key'}{hint} ({known})"
