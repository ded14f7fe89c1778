"""``tetherbar report DIR|RESULT.npz|SCENARIO [--out report.html]``.

One self-contained HTML file (:func:`tetherbar.viz.report.write_report`) that works offline:
the flight in 3-D (play, pause, scrub, rotate, zoom), the Fig. 4 panels as interactive plots,
the summary and the resolved scenario. ``DIR`` is an output directory of ``tetherbar
simulate`` (``result.npz``; ``scenario.toml`` and ``summary.json`` when present); a scenario
file or preset is simulated first. The default output is ``DIR/report.html`` (``report.html``
in the current directory for a scenario).

Exit status: 0 on success, 1 if a scenario simulated here left the model's domain (the report
of the partial run is still written), 2 on bad usage (a missing directory or file, a malformed
result file).
"""

from __future__ import annotations

import argparse
import sys

from ..exits import UsageError, show_path
from ._shared import Command, add_out_file, number, output_file
from ._source import add_source_arguments, load_source

__all__ = ["COMMAND", "arguments", "run"]

PREFIX = "tetherbar report"


COMMAND = Command(
    name="report",
    help="one self-contained, interactive HTML report of a run",
    description="Write one HTML file that works offline: the flight in 3-D with play, "
    "pause, scrub and camera control, the Fig. 4 panels as interactive plots, the summary "
    "and the resolved scenario. DIR is an output directory of 'tetherbar simulate'; a "
    "scenario file or preset is simulated first.",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar report``."""
    add_source_arguments(p)
    add_out_file(p, "report.html")
    p.add_argument("--title", default=None, help="the report's title")
    p.add_argument(
        "--max-samples",
        type=number(2, integer=True),
        default=2000,
        metavar="N",
        help="largest number of samples embedded (default 2000)",
    )


def run(args: argparse.Namespace) -> int:
    """Write the report; the exit status."""
    from ...viz.report import write_report

    out_arg = None if args.out is None else output_file("--out", args.out)
    source = load_source(args, PREFIX)
    if len(source.result.t) == 0:
        return source.status
    out = out_arg if out_arg is not None else source.out_dir / "report.html"
    title = args.title or f"tetherbar: {source.name or source.label}"
    try:
        write_report(source.result, out, scenario_text=source.scenario_text,
                     reference=source.reference, params=source.params, title=title,
                     summary=source.summary, max_samples=args.max_samples)  # fmt: skip
    except OSError as exc:
        raise UsageError(f"--out {show_path(out)}: cannot write ({exc.strerror or exc})") from None
    if not args.quiet:
        print(f"wrote {out}", file=sys.stderr)
    return source.status
