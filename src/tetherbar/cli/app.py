"""The ``tetherbar`` command line: ``main(argv) -> int``, thin over the library.

The commands are the modules of :mod:`tetherbar.cli.commands`, found at start-up.

Exit status (every command; :data:`EXIT_OK` ... :data:`EXIT_BUG`):

- 0: success;
- 1: a run left the model's domain (a cable went slack, ``n_i . r_i`` reached 0, a desired
  cable force vanished...); what was computed up to then is written, and the message says
  what happened, when and what to try; ``tetherbar doctor`` exits with 1 when compiled mode
  does not work here. Nothing else exits with 1;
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
import importlib
import pkgutil
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from .. import __version__
from ..control import ControlDomainError
from .exits import (
    EXIT_DOMAIN,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    UsageError,
    input_error,
    internal_error,
    one_line,
    show_path,
)

__all__ = ["main", "command_modules"]


#: The subcommands are the public modules of :mod:`tetherbar.cli.commands`, found at start-up
#: (no list to keep in step). Each defines ``COMMAND`` (a
#: :class:`~tetherbar.cli.commands._shared.Command`: name, help, description), ``arguments(p)``
#: and ``run(args) -> int``, which returns the exit status and raises :class:`UsageError` for a
#: user's mistake.
def command_modules() -> list[str]:
    """The subcommand modules, in name order."""
    from . import commands

    return [
        f"{commands.__name__}.{info.name}"
        for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name)
        if not info.name.startswith("_")
    ]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose error messages never repeat a huge value."""

    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {one_line(message)}\n")


_EPILOG = """\
exit status:
  0    success
  1    a run left the model's domain (slack cable, n_i . r_i = 0, ...): the files up to
       that time are written and the message says what happened and what to try;
       `tetherbar doctor`: compiled mode does not work here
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
    for module in command_modules():
        command = importlib.import_module(module)
        spec = command.COMMAND
        p = sub.add_parser(
            spec.name,
            aliases=list(spec.aliases),
            usage=spec.usage,
            help=spec.help,
            description=spec.description,
            epilog=spec.epilog,
        )
        command.arguments(p)
        p.set_defaults(run=command.run)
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
        where = f"{show_path(exc.filename)}: " if exc.filename is not None else ""
        print(f"{prog}: error: {where}{one_line(exc.strerror or str(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as exc:
        if input_error(exc):
            print(f"{prog}: error: {one_line(str(exc))}", file=sys.stderr)
            return EXIT_USAGE
        summary = f"{prog}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return internal_error(summary, traceback.format_exc(), argv)
    return status
