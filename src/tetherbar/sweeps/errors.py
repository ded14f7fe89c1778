"""The errors of a sweep, and the refusal of a sweep file's unknown keys (its values are checked
against :data:`tetherbar.sweeps.keys.SWEEP_SCHEMA`)."""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from typing import Any

from ..state import shorten

__all__ = ["SweepError", "SweepBusyError", "fail", "did_you_mean", "check_keys"]


class SweepError(ValueError):
    """A sweep file or output directory that cannot be used; the message says which and why."""


class SweepBusyError(SweepError):
    """Another sweep is running into the same output directory (it holds the lock)."""


def fail(source: str, what: str) -> SweepError:
    """The error of sweep file ``source`` (a path, ``preset 'name'`` or ``<dict>``)."""
    return SweepError(f"sweep file {source}: {what}")


def did_you_mean(name: str, known: Sequence[str]) -> str:
    """`` (did you mean 'x'?)`` with the known name closest to ``name``, or ``""``."""
    close = difflib.get_close_matches(name, known, n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_keys(source: str, table: str, got: Mapping[str, Any], allowed: Sequence[str]) -> None:
    """Refuse a key of ``[table]`` that is not ``allowed``, suggesting the closest one."""
    for key in got:
        if key not in allowed:
            raise fail(
                source,
                f"unknown key {shorten(key)} in [{table}]{did_you_mean(key, allowed)}; expected "
                f"one of {', '.join(allowed)}",
            )
