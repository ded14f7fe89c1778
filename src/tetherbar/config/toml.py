"""TOML in and out: the one reader and the one writer of scenario files.

Reading is the standard library's ``tomllib`` (:func:`loads`, :func:`read_text`: size cap,
UTF-8 with an optional byte order mark, every failure a :class:`ScenarioError` naming the key
when it can); writing is the maintained ``tomli-w`` (:func:`value_text` for one value,
:func:`dumps` for a resolved scenario or sweep file, each key followed by its meaning from
the schema as a comment). Vectors are written on one line (``[0.0, 0.0, 0.5]``: tomli-w
would spread them over five), their items by tomli-w. :func:`show` writes a value for a
message, at most about :data:`~tetherbar.config.schema.SHOW_CHARS` characters of it.

>>> print(value_text([0.0, 0.5]), value_text(float("inf")), value_text('a "b"'))
[0.0, 0.5] inf "a \\"b\\""
"""

from __future__ import annotations

import codecs
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import tomli_w

from ..params import count_digits
from .schema import MAX_FILE_BYTES, SCHEMA, SHOW_CHARS, TABLES, Key, ScenarioError

__all__ = ["value_text", "dumps", "loads", "read_text", "show", "show_name"]


def value_text(value: Any) -> str:
    """``value`` (bool, int, float, str, or a list of those) as a TOML value, by tomli-w.

    Raises
    ------
    TypeError
        ``value`` has no TOML value (a table, None, an object).
    """
    if isinstance(value, list | tuple):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    if isinstance(value, Mapping) or value is None:
        raise TypeError(f"no TOML value for {value!r} of type {type(value).__name__}")
    return tomli_w.dumps({"v": value})[len("v = ") : -1]


def _key_text(name: str) -> str:
    """A key as TOML writes it: bare, or quoted when it must be."""
    return tomli_w.dumps({name: 0}).rpartition(" = ")[0]


def dumps(
    values: Mapping[str, Any],
    header: Sequence[str] = (),
    schema: Mapping[str, Key] = SCHEMA,
    tables: Sequence[str] = TABLES,
) -> str:
    """A resolved file (every key by dotted path, in ``schema``'s order) as TOML: the ``header``
    comment lines, the top-level keys, then each table of ``tables`` that has keys; each key of
    ``schema`` with its meaning and unit as a comment, on its line when the line stays within
    100 characters, else on the line before. A key's name is what follows its table's name
    (``axes.gains.kp`` is ``"gains.kp"`` of ``[axes]``); a table value is written inline
    (``{ linspace = [0.0, 1.0, 5] }``). A scenario by default; a sweep file with the sweep's
    schema and tables."""
    lines = [f"# {line}" for line in header]

    def emit(key: str, name: str, value: Any) -> None:
        line = f"{_key_text(name)} = {_inline(value)}"
        spec = schema.get(key)
        if spec is None:
            lines.append(line)
            return
        doc = spec.doc + (f", {spec.unit}" if spec.unit else "")
        if len(line) + len(doc) + 4 <= 100:
            lines.append(f"{line}  # {doc}")
        else:
            lines.extend([f"# {doc}", line])

    for key, value in values.items():
        if "." not in key:
            emit(key, key, value)
    for table in tables:
        body = [(k, v) for k, v in values.items() if k.startswith(table + ".")]
        if body:
            lines += ["", f"[{table}]"]
        for key, value in body:
            emit(key, key[len(table) + 1 :], value)
    return "\n".join(lines) + "\n"


def _inline(value: Any) -> str:
    """A value as :func:`value_text` writes it; a table as an inline table."""
    if isinstance(value, Mapping):
        items = ", ".join(f"{_key_text(k)} = {_inline(v)}" for k, v in value.items())
        return "{ " + items + " }"
    return value_text(value)


def show(value: Any, limit: int = SHOW_CHARS) -> str:
    """A value as it would be written in the file, for messages: at most about ``limit``
    characters of it (a longer string says its length, a longer list its number of items, an
    integer too long to print its number of digits; nesting is cut at 3 levels).

    >>> show("x" * 40_000_000, limit=10)
    '"xxxxxxxxxx..." (40000000 characters)'
    >>> show([[[[[[1.0]]]]]])
    '[[[[...]]]]'
    """
    text = _render(value, limit, 0)
    return text if len(text) <= limit + 40 else text[:limit] + "..."


def _render(value: Any, limit: int, depth: int) -> str:
    if isinstance(value, str):
        if len(value) <= limit:
            return value_text(value)
        return value_text(value[:limit])[:-1] + f'..." ({len(value)} characters)'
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
        text = value_text(value)
    except TypeError:
        text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def show_name(text: str) -> str:
    """A key, a file name or a preset name for messages: itself, or its start and length."""
    if len(text) <= SHOW_CHARS:
        return text
    return f"{text[:SHOW_CHARS]}... ({len(text)} characters)"


def read_text(path: Path, shown: str) -> str:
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


def loads(text: str, source: str) -> dict[str, Any]:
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
            return show_name(f"{table}.{name}" if table else name)
    return None
