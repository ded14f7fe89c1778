"""Exit codes, the user's mistakes and the bugs, and the messages that report them: the one
place the command line's outcomes are defined (see :mod:`tetherbar.cli`).

>>> shorten("x" * 40_000_000, limit=10)
"'xxxxxxxxxx...' (40000000 characters)"
"""

from __future__ import annotations

import datetime
import fnmatch
import os
import platform
import re
import sys
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .. import __version__
from ..control import ControlDomainError
from ..state import PATH_CHARS, show_path

__all__ = [
    "EXIT_OK",
    "EXIT_DOMAIN",
    "EXIT_USAGE",
    "EXIT_BUG",
    "EXIT_INTERRUPTED",
    "UsageError",
    "shorten",
    "show_path",
    "one_line",
    "output_dir",
    "clear_outputs",
    "crash_log_dir",
    "internal_error",
    "input_error",
]

#: Exit statuses (see the module's docstring).
EXIT_OK, EXIT_DOMAIN, EXIT_USAGE, EXIT_BUG = 0, 1, 2, 3
EXIT_INTERRUPTED = 130
#: The most characters of a value that a message repeats (:func:`shorten`).
VALUE_CHARS = 80
#: The longest message printed; longer ones are cut in the middle (a safety net: values in
#: messages are shortened where the message is written).
MESSAGE_CHARS = 1000


class UsageError(Exception):
    """A mistake of the user's: reported in one line, exit status 2, no traceback."""


# --- messages ---------------------------------------------------------------------------------


def shorten(value: Any, limit: int = VALUE_CHARS) -> str:
    """``repr(value)`` (``str`` of a non-string), at most about ``limit`` characters: a longer
    one keeps its start and says how long it was.

    >>> shorten("x" * 40_000_000, limit=10)
    "'xxxxxxxxxx...' (40000000 characters)"
    >>> shorten("gains.kp")
    "'gains.kp'"
    """
    text = repr(value) if isinstance(value, str) else str(value)
    if len(text) <= limit + 2:
        return text
    size = len(value) if isinstance(value, str | bytes | list | tuple) else len(text)
    head = text[: limit + 1] + "..." + (text[0] if isinstance(value, str) else "")
    return f"{head} ({size} characters)"


def _long_words(text: str) -> str:
    """Every run of more than :data:`PATH_CHARS` non-blank characters shortened (a value that
    was not shortened where the message was written; a path is shown whole)."""
    return re.sub(
        rf"\S{{{PATH_CHARS + 1},}}",
        lambda m: m.group(0)[:VALUE_CHARS] + f"... ({len(m.group(0))} characters)",
        text,
    )


def one_line(message: str) -> str:
    """A message as one line of at most about :data:`MESSAGE_CHARS` characters."""
    text = " ".join(str(message).split())
    text = _long_words(text)
    if len(text) > MESSAGE_CHARS:
        cut = len(text) - MESSAGE_CHARS
        text = (
            text[: MESSAGE_CHARS // 2]
            + f" ... ({cut} characters) ... "
            + text[-MESSAGE_CHARS // 2 :]
        )
    return text


# --- output directories -----------------------------------------------------------------------


def output_dir(out: str, option: str = "--out") -> Path:
    """Create ``out`` (and parents) or raise :class:`UsageError` naming ``option``.

    An empty name is refused (it is not the current directory).
    """
    if not str(out).strip():
        raise UsageError(f"{option} {out!r}: expected a directory name, got an empty one "
                         "(write --out . for the current directory)")  # fmt: skip
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(
            f"{option} {show_path(out)}: cannot create the directory ({exc.strerror or exc})"
        ) from exc
    return path


def clear_outputs(path: Path, patterns: Iterable[str], option: str = "--out") -> None:
    """Remove the files in ``path`` matching ``patterns`` (what the command writes, e.g.
    ``fig4_*.png``), so that none of an earlier run's stays beside the new ones. Other files,
    and directories, are left alone. Commands call it once their results are computed, just
    before writing them: an interrupted or failed run leaves the earlier results in place."""
    patterns = tuple(patterns)
    try:
        entries = list(os.scandir(path))
    except OSError as exc:
        raise UsageError(
            f"{option} {show_path(path)}: cannot list ({exc.strerror or exc})"
        ) from exc
    for entry in entries:
        if not any(fnmatch.fnmatchcase(entry.name, pat) for pat in patterns):
            continue
        if entry.is_dir(follow_symlinks=False):
            continue
        try:
            os.unlink(entry.path)
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise UsageError(f"{option} {show_path(path)}: cannot remove the earlier "
                             f"{entry.name} ({exc.strerror or exc})") from exc  # fmt: skip


# --- unexpected errors ------------------------------------------------------------------------


def crash_log_dir() -> Path:
    """Where the tracebacks of unexpected errors go: ``logs`` in the user's cache directory
    (``$TETHERBAR_CACHE``, else ``$XDG_CACHE_HOME/tetherbar``, else ``~/.cache/tetherbar``)."""
    root = os.environ.get("TETHERBAR_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "tetherbar"
    )
    return Path(root) / "logs"


def _write_log(text: str) -> Path:
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%SZ")
    name = f"error-{stamp}-{os.getpid()}.log"
    errors = []
    for folder in (crash_log_dir(), Path(tempfile.gettempdir())):
        try:
            folder.mkdir(parents=True, exist_ok=True, mode=0o700)
            path = folder / (name if folder.name == "logs" else f"tetherbar-{name}")
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                         0o600)  # fmt: skip
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            return path
        except OSError as exc:
            errors.append(f"{folder}: {exc.strerror or exc}")
    raise OSError("; ".join(errors))


def internal_error(summary: str, details: str, argv: Sequence[str] | None = None) -> int:
    """Report an unexpected error: one line on stderr, ``details`` (a traceback) in a log file
    (:func:`crash_log_dir`); returns :data:`EXIT_BUG`."""
    args = list(sys.argv[1:] if argv is None else argv)
    header = (
        f"tetherbar {__version__}, Python {platform.python_version()}, {platform.platform()}\n"
        f"argv: [{', '.join(shorten(a) for a in args)}]\n"
        f"cwd: {os.getcwd()}\n\n"
    )
    line = (
        f"tetherbar: internal error: {one_line(summary).rstrip('.')}. "
        "This is a bug, please report it"
    )
    try:
        log = _write_log(header + details)
    except OSError as exc:
        print(f"{line}; the traceback could not be written to a log ({exc}), here it is:",
              file=sys.stderr)  # fmt: skip
        print(details, file=sys.stderr)
    else:
        print(f"{line}; the traceback is in {log}", file=sys.stderr)
    return EXIT_BUG


def input_error(exc: BaseException) -> bool:
    """A library exception that reports bad input: a ``ValueError`` carrying the offending
    ``key`` (:class:`tetherbar.config.ScenarioError`, :class:`tetherbar.results.ResultFileError`)
    or a sweep file's :class:`~tetherbar.sweeps.SweepError`."""
    if not isinstance(exc, ValueError) or isinstance(exc, ControlDomainError):
        return False
    if hasattr(exc, "key"):
        return True
    sweep = sys.modules.get("tetherbar.sweeps")
    return sweep is not None and isinstance(exc, getattr(sweep, "SweepError", ()))
