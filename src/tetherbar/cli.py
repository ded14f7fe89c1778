"""The ``tetherbar`` command line: ``main(argv) -> int``, thin over the library.

``tetherbar paper [--out DIR] [--quiet]`` reproduces the paper's Fig. 4: it runs the paper's
scenario in paper mode (the authors' scheme, 12.99 s) and in exact mode (30 s), compares the
paper-mode run with the authors' stored run, and writes to ``DIR`` (default ``out``):

- ``fig4_a_trajectory.png`` ... ``fig4_h_tensions.png``, ``fig4_lyapunov.png``,
  ``fig4_margins.png`` and ``fig4_overview.png`` (both runs and the authors' overlaid);
- ``summary.json``: both runs' :meth:`~tetherbar.SimulationResult.summary` and the paper-mode
  run's largest deviation from the authors' data, per column;
- ``summary.md``: the same as two Markdown tables, also printed to stdout;
- ``result.npz`` and ``scenario.toml``: the exact-mode run and its scenario (the preset
  ``paper-circle``), so that ``tetherbar report DIR`` and ``tetherbar animate DIR`` work on
  ``DIR``;
- ``report.html`` and ``flight.mp4``: the exact-mode run as an interactive report and a video
  (not with ``--no-video``).

The other commands are the modules of :mod:`tetherbar.commands`.

Exit status (every command; :data:`EXIT_OK` ... :data:`EXIT_BUG`):

- 0: success;
- 1: a run left the model's domain (a cable went slack, ``n_i . r_i`` reached 0, a desired
  cable force vanished...); what was computed up to then is written, and the message says
  what happened, when and what to try. Nothing else exits with 1;
- 2: bad input: an unknown command or option, a bad value (the message names the option or
  the scenario's dotted key), a file that cannot be read or written. One line on stderr (with
  the command's usage for a bad option), never a traceback;
- 3: an unexpected error, that is, a bug: ``tetherbar: internal error: ...`` on stderr, and
  the traceback in a log file under the user's cache directory (``$TETHERBAR_CACHE/logs``, or
  ``$XDG_CACHE_HOME/tetherbar/logs``, or ``~/.cache/tetherbar/logs``; the temporary directory
  if none of them can be written), whose path the message gives;
- 130: interrupted (Ctrl-C).

Output directories: a command that writes a directory (``paper``, ``simulate``,
``reproduce``, ``robustness``, ``export-c``) creates it if needed and, when it exists, first
removes the files it writes itself (its help lists them), so that no file of an earlier run
stays beside the new ones; other files are left alone. ``--out ""`` is an error.
``tetherbar sweep`` resumes instead (the rows of ``DIR/runs.sqlite`` are kept).

Examples
--------
>>> main(["--version"])  # doctest: +ELLIPSIS
tetherbar ...
0
>>> main(["no-such-command"])
2
"""

from __future__ import annotations

import argparse
import datetime
import fnmatch
import importlib
import json
import math
import os
import pkgutil
import platform
import re
import sys
import tempfile
import traceback
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from . import __version__
from . import paper as _paper
from .analysis.compare import AUTHORS_END_S as AUTHORS_END_S
from .analysis.compare import authors_columns, deviation_from_authors
from .analysis.compare import comparison as _comparison
from .analysis.compare import comparison_markdown as _markdown
from .control import ControlDomainError, Controller
from .results import save_result
from .sim import SimulationResult, simulate

__all__ = [
    "main",
    "authors_columns",
    "deviation_from_authors",
    "UsageError",
    "output_dir",
    "clear_outputs",
    "shorten",
    "internal_error",
    "crash_log_dir",
    "EXIT_OK",
    "EXIT_DOMAIN",
    "EXIT_USAGE",
    "EXIT_BUG",
]

#: Exit statuses (see the module's docstring).
EXIT_OK, EXIT_DOMAIN, EXIT_USAGE, EXIT_BUG = 0, 1, 2, 3
EXIT_INTERRUPTED = 130
PAPER_LABEL, EXACT_LABEL = "paper mode", "exact mode"
#: The preset that is the paper command's exact-mode run (same parameters, gains, reference,
#: initial state and duration as ``tetherbar.paper.setup("exact")``).
EXACT_PRESET = "paper-circle"
#: What ``tetherbar paper`` writes (patterns): removed from an existing ``--out`` before writing.
PAPER_FILES = ("fig4_*.png", "fig4_*.pdf", "fig4_*.svg", "summary.json", "summary.md",
               "result.npz", "scenario.toml", "report.html", "flight.mp4")  # fmt: skip

#: The most characters of a value that a message repeats (:func:`shorten`).
VALUE_CHARS = 80
#: The longest message printed; longer ones are cut in the middle (a safety net: values in
#: messages are shortened where the message is written).
MESSAGE_CHARS = 1000


class UsageError(Exception):
    """A mistake of the user's: reported in one line, exit status 2, no traceback."""


#: Further subcommands are the public modules of :mod:`tetherbar.commands`, found at start-up
#: (no list to keep in step). Each defines ``register(subparsers)``, which adds its parser
#: with ``set_defaults(run=function)``; ``function(args) -> int`` returns the exit status and
#: raises :class:`UsageError` for a user's mistake.
def command_modules() -> list[str]:
    """The subcommand modules, in name order."""
    from . import commands

    return [
        f"{commands.__name__}.{info.name}"
        for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name)
        if not info.name.startswith("_")
    ]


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
    """Every run of more than :data:`VALUE_CHARS` non-blank characters shortened."""
    return re.sub(
        rf"\S{{{VALUE_CHARS + 20},}}",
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


class _Parser(argparse.ArgumentParser):
    """An argument parser whose error messages never repeat a huge value."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {one_line(message)}\n")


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
            f"{option} {shorten(str(out))}: cannot create the directory ({exc.strerror or exc})"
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
            f"{option} {shorten(str(path))}: cannot list ({exc.strerror or exc})"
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
            raise UsageError(f"{option} {shorten(str(path))}: cannot remove the earlier "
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


def _input_error(exc: BaseException) -> bool:
    """A library exception that reports bad input: a ``ValueError`` carrying the offending
    ``key`` (:class:`tetherbar.config.ScenarioError`, :class:`tetherbar.results.ResultFileError`)
    or a sweep file's :class:`~tetherbar.sweeps.SweepError`."""
    if not isinstance(exc, ValueError) or isinstance(exc, ControlDomainError):
        return False
    if hasattr(exc, "key"):
        return True
    sweep = sys.modules.get(f"{__package__}.sweeps")
    return sweep is not None and isinstance(exc, getattr(sweep, "SweepError", ()))


# --- commands ---------------------------------------------------------------------------------


def _jsonable(x: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays converted, non-finite floats as null."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple | np.ndarray):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _run_paper(args: argparse.Namespace) -> int:
    from .commands._shared import figure_formats
    from .config import load_scenario

    formats = figure_formats(args.figures)
    exact_scenario = load_scenario(EXACT_PRESET)
    out = output_dir(args.out)
    say = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))

    results: dict[str, SimulationResult] = {}
    setups = {PAPER_LABEL: _paper.setup("paper"), EXACT_LABEL: _paper.setup("exact")}
    for label, s in setups.items():
        try:
            ctrl = Controller(s.params, s.gains, s.reference, mode=s.mode)
            results[label] = simulate(s.params, ctrl, s.zbar0, s.t_final)
        except ControlDomainError as exc:
            print(f"tetherbar paper: {label}: {exc}", file=sys.stderr)
            return EXIT_DOMAIN
        res = results[label]
        say(f"{label}: {res.status.name}, {res.t[-1]:g} s simulated in {res.wall_time_s:.2f} s")
    params = setups[PAPER_LABEL].params
    authors = _paper.load_authors_run()
    clear_outputs(out, PAPER_FILES)

    # The figures need matplotlib; a GUI backend is never needed (fig4 draws on Figure
    # objects), but select Agg so that nothing tries to open a display.
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    from .viz.figures import fig4

    exact, exact_setup = results[EXACT_LABEL], setups[EXACT_LABEL]
    try:
        # The exact-mode run and its scenario first: what report and animate read.
        save_result(exact, out / "result.npz")
        (out / "scenario.toml").write_text(exact_scenario.to_toml(), encoding="utf-8")
        files = (
            fig4(results, out, authors=authors, params=params, fmt=formats, dpi=args.dpi)
            if formats
            else []
        )
        deviation = deviation_from_authors(results[PAPER_LABEL], authors)
        rows = _comparison(results, authors)
        summary = {
            "runs": {label: res.summary() for label, res in results.items()},
            "paper_mode_vs_authors": deviation,
            "comparison": rows,
            "files": [p.name for p in files],
        }
        markdown = _markdown(deviation, rows)
        (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=2) + "\n")
        (out / "summary.md").write_text("# tetherbar paper: Fig. 4\n\n" + markdown)
    except OSError as exc:
        raise UsageError(f"--out {shorten(args.out)}: cannot write ({exc})") from exc
    say(f"wrote {len(files)} figures, summary.json, summary.md, result.npz and scenario.toml "
        f"(the exact-mode run) to {out}")  # fmt: skip
    if not args.no_video:
        from .viz.animation import animate
        from .viz.report import write_report

        try:
            write_report(exact, out / "report.html", reference=exact_setup.reference,
                         params=params, title="tetherbar: the paper's circle, exact mode",
                         summary=exact.summary(),
                         scenario_text=exact_scenario.to_toml())  # fmt: skip
            say(f"wrote report.html (exact mode, open it in a browser) to {out}")
            animate(exact, out / "flight.mp4", params=params, reference=exact_setup.reference,
                    fps=20)  # fmt: skip
            say(f"wrote flight.mp4 (exact mode, 20 fps) to {out}")
        except ImportError as exc:  # imageio-ffmpeg is an optional extra
            print(f"tetherbar paper: warning: no video ({exc}); pip install 'tetherbar[video]'",
                  file=sys.stderr)  # fmt: skip
        except OSError as exc:
            raise UsageError(f"--out {shorten(args.out)}: cannot write ({exc})") from exc

    if not args.quiet:
        print(markdown, end="")
    failed = [(label, res) for label, res in results.items() if not res.success]
    for label, res in failed:
        print(f"tetherbar paper: {label} ended outside the domain: {res.message}", file=sys.stderr)
    return EXIT_DOMAIN if failed else EXIT_OK


_EPILOG = """\
exit status:
  0    success
  1    a run left the model's domain (slack cable, n_i . r_i = 0, ...): the files up to
       that time are written and the message says what happened and what to try
  2    bad input: an unknown command or option, a bad value (the message names the
       option or the scenario's dotted key), a file that cannot be read or written
  3    an unexpected error (a bug): the traceback goes to a log file in
       ~/.cache/tetherbar/logs ($TETHERBAR_CACHE/logs, $XDG_CACHE_HOME/tetherbar/logs)
  130  interrupted

output directories: a command that writes a directory (paper, simulate, reproduce,
robustness, export-c) removes from it the files it writes itself (its help lists them)
before writing the new ones, so that no file of an earlier run stays beside them; other
files are kept.
tetherbar sweep resumes instead. Start with: tetherbar paper, or tetherbar presets."""


def _parser() -> tuple[argparse.ArgumentParser, Any]:
    parser = _Parser(
        prog="tetherbar",
        description="A rigid bar carried by two quadrotors on cables: the Pereira-Dimarogonas "
        "pose-tracking controller and its simulation.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"tetherbar {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    p = sub.add_parser(
        "paper",
        help="reproduce the paper's Fig. 4 (paper mode, exact mode, the authors' run)",
        description="Run the paper's scenario in paper mode (12.99 s, the authors' scheme) and "
        "in exact mode (30 s), compare paper mode with the authors' stored run, and write the "
        "Fig. 4 panels, summary.json and summary.md, the exact-mode run (result.npz, "
        "scenario.toml: tetherbar report DIR and tetherbar animate DIR read them) and, unless "
        "--no-video, that run as a video (flight.mp4) and an interactive HTML report "
        "(report.html).",
        epilog="If DIR exists, the files listed above (fig4_*.png, summary.json, summary.md, "
        "result.npz, scenario.toml, report.html, flight.mp4) are removed from it before the "
        "new ones are written; other files are kept. Exit status: 0 success, 1 a run left the "
        "model's domain, 2 bad usage or an unwritable DIR, 3 a bug (see tetherbar --help).",
    )
    p.add_argument("--out", default="out", metavar="DIR", help="output directory (default: out)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--no-video", action="store_true",
                   help="skip the exact-mode flight video and HTML report")  # fmt: skip
    from .commands._shared import add_figure_arguments

    add_figure_arguments(p)
    p.set_defaults(run=_run_paper)
    for module in command_modules():
        importlib.import_module(module).register(sub)
    return parser, sub


def _parse(argv: list[str]) -> argparse.Namespace:
    """Parse ``argv``; an unknown option is reported with the usage of the subcommand it was
    given to (argparse reports it with the top-level usage)."""
    parser, sub = _parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        target: argparse.ArgumentParser = parser
        command = getattr(args, "command", None)
        if command is not None and command in argv and argv.index(command) < argv.index(extra[0]):
            target = sub.choices[command]
        target.error("unrecognized arguments: " + " ".join(extra))
    if args.command is None:
        parser.print_usage(sys.stderr)
        print("tetherbar: error: a command is required (try: tetherbar paper, or tetherbar "
              "--help)", file=sys.stderr)  # fmt: skip
        raise SystemExit(EXIT_USAGE)
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``tetherbar`` command line with ``argv`` (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 1 if a simulation left the model's domain, 2 on bad input, 3 on an
        unexpected error (a bug; the traceback is in a log file), 130 when interrupted.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parse(argv)
    except SystemExit as exc:  # argparse has printed the usage, the help or the version
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    except KeyboardInterrupt:
        print("tetherbar: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # a command module that cannot be imported, ...
        summary = f"tetherbar: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return internal_error(summary, traceback.format_exc(), argv)
    prog = f"tetherbar {args.command}"
    try:
        status: int = args.run(args)
    except UsageError as exc:
        print(f"{prog}: error: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except ControlDomainError as exc:
        print(f"{prog}: the run left the model's domain: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_DOMAIN
    except KeyboardInterrupt:
        print("tetherbar: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:  # a file the command could not read or write
        where = f"{shorten(str(exc.filename))}: " if exc.filename is not None else ""
        print(f"{prog}: error: {where}{one_line(exc.strerror or str(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:
        if _input_error(exc):
            print(f"{prog}: error: {one_line(str(exc))}", file=sys.stderr)
            return EXIT_USAGE
        summary = f"{prog}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return internal_error(summary, traceback.format_exc(), argv)
    return status
