"""Helpers shared by the scenario commands: loading, warnings, progress, JSON, figures."""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ...config import Scenario, ScenarioError, load_scenario
from ..exits import UsageError, shorten, show_path

__all__ = [
    "Command",
    "add_out_dir",
    "add_out_file",
    "FIGURE_DPI",
    "FIGURE_FORMATS",
    "ProgressBar",
    "add_figure_arguments",
    "add_scenario_arguments",
    "add_set_argument",
    "figure_formats",
    "jsonable",
    "load",
    "number",
    "output_file",
    "say_warnings",
    "use_agg",
]


@dataclass(frozen=True)
class Command:
    """How a subcommand presents itself on the command line.

    Each public module of :mod:`tetherbar.cli.commands` defines ``COMMAND`` (a ``Command``),
    ``arguments(parser)``, which adds its options, and ``run(args) -> int``, which returns the
    exit status and raises :class:`~tetherbar.cli.exits.UsageError` for a user's mistake.
    """

    name: str
    help: str
    description: str
    epilog: str | None = None
    usage: str | None = None
    aliases: tuple[str, ...] = ()


#: What ``--format`` accepts (tetherbar.viz.style.FORMATS; not imported: it loads matplotlib).
FIGURE_FORMATS = ("png", "pdf", "svg")
#: Default of ``--dpi`` (tetherbar.viz.style.DEFAULT_DPI) and its bounds.
FIGURE_DPI = 150
FIGURE_DPI_RANGE = (10, 1200)


def add_figure_arguments(parser: argparse.ArgumentParser, *, formats: bool = True) -> None:
    """``--format png,pdf,svg`` (also spelt ``--figures``; ``none``: no figures), ``--dpi N``.

    The formats land in ``args.figures`` (parse them with :func:`figure_formats`), the
    resolution in ``args.dpi``. ``formats=False`` adds ``--dpi`` only (a command whose
    ``--format`` means something else).
    """
    group = parser.add_argument_group("figures")
    if formats:
        group.add_argument("--format", "--figures", dest="figures", default="png",
                           metavar="FORMATS",
                           help="figure formats, comma-separated: png (default), pdf, svg, "
                           "e.g. png,pdf,svg; or none")  # fmt: skip
    lo, hi = FIGURE_DPI_RANGE
    group.add_argument("--dpi", type=number(lo, hi, integer=True), default=FIGURE_DPI,
                       metavar="N", help=f"resolution of the PNG figures, {lo} to {hi} dots per "
                       f"inch (default {FIGURE_DPI}; PDF and SVG are vector graphics)")  # fmt: skip


def add_out_dir(parser: argparse.ArgumentParser, default: str | None, help: str = "") -> None:
    """``--out DIR``, the command's output directory (created; ``""`` is refused)."""
    text = help or f"output directory (default: {default})"
    parser.add_argument("--out", default=default, metavar="DIR", help=text)


def add_out_file(parser: argparse.ArgumentParser, name: str, kinds: str = "") -> None:
    """``--out FILE`` of a command that reads a run (:func:`add_source_arguments`): by default
    ``name`` in the run's directory, or in the current one for a scenario simulated here."""
    what = f"the file to write{', ' + kinds if kinds else ''}"
    parser.add_argument("--out", metavar="FILE",
                        help=f"{what} (default: DIR/{name}, or {name} for a scenario)")  # fmt: skip


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``SCENARIO|PRESET`` argument and ``--set KEY=VALUE`` (repeatable)."""
    parser.add_argument(
        "scenario",
        metavar="SCENARIO|PRESET",
        help="a scenario file (.toml) or the name of a preset (tetherbar presets lists them)",
    )
    add_set_argument(parser)


def add_set_argument(parser: argparse.ArgumentParser, when: str = "") -> None:
    """``--set KEY=VALUE`` (repeatable), into ``args.overrides``; ``when`` says when it applies."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help=f"override a key of the scenario{when}, the value written as in TOML, e.g. "
        "--set gains.kp=2.0 --set duration=5 --set reference.end=[1,0,1] (repeatable)",
    )


def load(args: argparse.Namespace, *, check_well_posedness: bool = True) -> Scenario:
    """The scenario named on the command line, or :class:`UsageError` saying what is wrong."""
    try:
        return load_scenario(
            args.scenario, args.overrides, check_well_posedness=check_well_posedness
        )
    except ScenarioError as exc:
        raise UsageError(str(exc)) from None


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    integer: bool = False,
) -> Callable[[str], Any]:
    """An argparse ``type``: a finite number (an integer with ``integer``) in ``[lo, hi]``
    (``(lo, hi]`` with ``lo_open``); argparse prefixes the message with the option's name.

    >>> number(1, 240)("30")
    30.0
    """

    def show(x: float) -> str:
        return str(int(x)) if integer else f"{x:g}"

    if lo is None:
        bounds = f"at most {show(hi)}" if hi is not None else ""
    elif hi is None:
        bounds = f"{'>' if lo_open else '>='} {show(lo)}"
    else:
        bounds = (
            f"{'>' if lo_open else 'from'} {show(lo)} {'and <=' if lo_open else 'to'} {show(hi)}"
        )
    what = ("an integer" if integer else "a number") + (f" {bounds}" if bounds else "")

    def parse(text: str) -> Any:
        try:
            value: Any = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {shorten(text)}") from None
        ok = math.isfinite(value) and (
            lo is None or (value > lo if lo_open else value >= lo)
        ) and (hi is None or value <= hi)  # fmt: skip
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {what}, got {shorten(text)}")
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse


def output_file(option: str, value: str, suffixes: Sequence[str] = ()) -> Path:
    """``--out FILE`` checked: not empty, not a directory, one of ``suffixes`` (if given)."""
    if not value.strip():
        raise UsageError(f"{option} {value!r}: expected a file name, got an empty one")
    path = Path(value)
    if suffixes and path.suffix.lower() not in suffixes:
        raise UsageError(
            f"{option} {show_path(value)}: expected a file name ending in {' or '.join(suffixes)}"
        )
    try:
        is_dir = path.is_dir()
    except OSError as exc:
        raise UsageError(f"{option} {show_path(value)}: {exc.strerror or exc}") from None
    if is_dir:
        raise UsageError(f"{option} {show_path(value)}: is a directory, expected a file name")
    return path


def figure_formats(text: str, option: str = "--format/--figures") -> tuple[str, ...]:
    """``--format png,pdf`` as ``("png", "pdf")``; ``none`` as ``()``."""
    items = tuple(f.strip().lower().lstrip(".") for f in text.split(",") if f.strip())
    if items == ("none",):
        return ()
    bad = [f for f in items if f not in FIGURE_FORMATS]
    if bad or not items:
        raise UsageError(
            f"{option} {shorten(text)}: expected some of {', '.join(FIGURE_FORMATS)} "
            f"(comma-separated, e.g. png,pdf,svg) or none, "
            f"got {shorten(', '.join(bad)) if bad else shorten(text)}"
        )
    return tuple(dict.fromkeys(items))


@contextmanager
def say_warnings(quiet: bool, prefix: str) -> Iterator[None]:
    """Print warnings raised inside the block as one line each (``prefix: warning: ...``)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    if not quiet:
        seen: set[str] = set()
        for w in caught:
            text = str(w.message)
            if text not in seen:
                seen.add(text)
                print(f"{prefix}: warning: {text}", file=sys.stderr)


def use_agg() -> None:
    """Select matplotlib's Agg backend unless pyplot is already in use (figures to files)."""
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")


def jsonable(x: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays converted, non-finite floats as null."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple | np.ndarray):
        return [jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


class ProgressBar:
    """A one-line progress bar on a terminal, for runs longer than a second.

    Call it with the simulated time (``tb.simulate(..., progress=bar)``); it draws nothing
    during the first ``delay`` seconds of wall time, then redraws at most every ``interval``
    seconds. :meth:`close` erases the line. Off (every call returns at once) when ``enabled``
    is false.
    """

    def __init__(
        self,
        t_final: float,
        *,
        stream: TextIO | None = None,
        enabled: bool = True,
        label: str = "simulating",
        delay: float = 1.0,
        interval: float = 0.1,
        width: int = 30,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        self.t_final = float(t_final)
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.label = label
        self.width = width
        self.interval = interval
        self._clock = clock
        self._start = clock()
        self._next = self._start + delay
        self.drawn = False

    @classmethod
    def for_terminal(cls, t_final: float, *, quiet: bool, label: str = "simulating") -> ProgressBar:
        """On when stderr is a terminal and not ``quiet``."""
        stream = sys.stderr
        enabled = not quiet and bool(getattr(stream, "isatty", lambda: False)())
        return cls(t_final, stream=stream, enabled=enabled, label=label)

    def __call__(self, t: float) -> None:
        if not self.enabled:
            return
        now = self._clock()
        if now < self._next:
            return
        self._next = now + self.interval
        frac = min(max(t / self.t_final, 0.0), 1.0) if self.t_final > 0 else 1.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(
            f"\r{self.label} [{bar}] {t:7.2f}/{self.t_final:g} s {frac:4.0%}  "
            f"{now - self._start:5.1f} s wall"
        )
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        """Erase the bar (if it was drawn)."""
        if self.drawn:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.drawn = False


def summary_lines(items: Sequence[tuple[str, str]]) -> str:
    """``name: value`` lines, the names aligned."""
    width = max((len(k) for k, _ in items), default=0)
    return "\n".join(f"{k.ljust(width)}  {v}" for k, v in items)
