"""``tetherbar sweep``: many closed-loop runs of one scenario, streamed into SQLite.

::

    tetherbar sweep SWEEP.toml [--workers N] [--scheduler ADDRESS] [--out DIR] [--quiet]
    tetherbar sweep export DIR [--format csv|parquet] [--out FILE]
    tetherbar sweep plot DIR [--x AXIS] [--y AXIS] [--where AXIS=VALUE] [--out FILE]

``SWEEP.toml`` is a sweep file (:mod:`tetherbar.sweeps` documents the format) or a
preset shipped with tetherbar (``tension-map``, ``k-map``, ``cable-map``). The runs go to a
local process pool of ``N`` workers (default: the CPUs available) or, with ``--scheduler``, to
a Dask distributed cluster; each row is committed to ``DIR/runs.sqlite`` as its run finishes,
next to ``DIR/sweep.toml`` (the resolved sweep file). Running the same sweep again with the
same ``--out`` resumes it. A progress bar is drawn on stderr when it is a terminal. When the
sweep file has a ``[plot]`` table (the presets do), ``DIR/map.png`` is written at the end.

Exit status: 0 when every run was stored (a run that leaves the model's domain is a result,
not an error; a map that cannot be drawn is a warning: ``tetherbar sweep plot`` draws it
later), 2 on bad usage (a sweep file with an unknown axis or an empty grid, another sweep in
``DIR``...), 3 when some runs raised (their rows say why; rerun to retry them) or the sweep
stopped (a worker died): an unexpected error, reported as :func:`tetherbar.cli.internal_error`
does, with the rows stored so far kept.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from ... import sweeps as _sweep
from ..exits import EXIT_OK, UsageError, internal_error, one_line, output_dir, shorten, show_path
from ._shared import FIGURE_DPI, Command, add_figure_arguments, figure_formats, number

__all__ = ["COMMAND", "arguments", "run", "MAX_WORKERS"]

#: The most local worker processes ``--workers`` asks for.
MAX_WORKERS = 256

_USAGE = """tetherbar sweep SWEEP.toml [--workers N] [--scheduler ADDRESS] [--out DIR] [--quiet]
       tetherbar sweep export DIR [--format csv|parquet] [--out FILE]
       tetherbar sweep plot DIR [--x AXIS] [--y AXIS] [--where AXIS=VALUE] [--out FILE]"""


COMMAND = Command(
    name="sweep",
    usage=_USAGE,
    help="run many simulations (a sweep file), export or plot their results",
    description="Run the runs of a sweep file in a process pool or on a Dask cluster, "
    "each row committed to DIR/runs.sqlite as it finishes (rerun to resume); or export "
    f"those rows (CSV, Parquet), or draw their map. Presets: {', '.join(_sweep.presets())}.",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar sweep``."""
    p.add_argument("target", metavar="SWEEP.toml | export | plot",
                   help="a sweep file or preset, or the word export or plot")  # fmt: skip
    p.add_argument("directory", nargs="?", metavar="DIR",
                   help="the output directory of a sweep (export, plot)")  # fmt: skip
    run_opts = p.add_argument_group("running a sweep")
    run_opts.add_argument("--workers", type=number(0, MAX_WORKERS, integer=True), metavar="N",
                          help="local worker processes, 0 to 256 (default: the CPUs available; "
                          "0: run in this process)")  # fmt: skip
    run_opts.add_argument("--scheduler", metavar="ADDRESS",
                          help="a Dask scheduler (tcp://host:8786): run on that cluster; "
                          "give its workers one thread each")  # fmt: skip
    run_opts.add_argument("--no-plot", action="store_true",
                          help="do not write map.png at the end")  # fmt: skip
    p.add_argument("--out", metavar="DIR | FILE",
                   help="sweep: output directory (default: out/sweep-NAME); export, plot: the "
                   "file to write (default: DIR/runs.FORMAT, DIR/map.png)")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--format", metavar="FORMAT",
                   help="export: csv (default) or parquet; plot: figure formats png, pdf, svg, "
                   "comma-separated (default: the suffix of --out, or png)")  # fmt: skip
    add_figure_arguments(p, formats=False)
    plot = p.add_argument_group("plot")
    plot.add_argument("--x", metavar="AXIS", help="horizontal axis (default: [plot] x)")
    plot.add_argument("--y", metavar="AXIS", help="vertical axis (default: [plot] y)")
    plot.add_argument("--where", action="append", default=[], metavar="AXIS=VALUE",
                      help="fix another axis (repeatable)")  # fmt: skip


def _reject(args: argparse.Namespace, mode: str, options: Mapping[str, Any]) -> None:
    for flag, value in options.items():
        if value not in (None, False, []):
            raise UsageError(f"{flag} is not an option of 'tetherbar sweep {mode}'")


def run(args: argparse.Namespace) -> int:
    """Dispatch ``tetherbar sweep`` to running, exporting or plotting."""
    try:
        if args.target == "export":
            _reject(args, "export", {"--workers": args.workers, "--scheduler": args.scheduler,
                                     "--x": args.x, "--y": args.y, "--where": args.where,
                                     "--no-plot": args.no_plot})  # fmt: skip
            return _export(args)
        if args.target == "plot":
            _reject(args, "plot", {"--workers": args.workers, "--scheduler": args.scheduler,
                                   "--no-plot": args.no_plot})  # fmt: skip
            return _plot(args)
        if args.directory is not None:
            raise UsageError(
                f"unexpected argument {args.directory!r}: the output directory is --out DIR"
            )
        _reject(args, "SWEEP.toml", {"--format": args.format, "--x": args.x, "--y": args.y,
                                     "--where": args.where})  # fmt: skip
        return _run(args)
    except _sweep.SweepError as exc:
        raise UsageError(str(exc)) from exc


# --- running ----------------------------------------------------------------------------------


class _Bar:
    """A one-line progress bar on a terminal: runs done, outcomes, runs/s, time left."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.already: int | None = None  # rows stored before this invocation
        self.t0 = time.perf_counter()
        self.last = 0.0
        self.left_domain = 0

    def __call__(self, done: int, total: int, row: Mapping[str, Any]) -> None:
        if self.already is None:
            self.already = done - 1
        if row["status"] != "SUCCESS":
            self.left_domain += 1
        now = time.perf_counter()
        if now - self.last < 0.1 and done < total:
            return
        self.last = now
        fresh = done - self.already
        rate = fresh / (now - self.t0) if now > self.t0 else 0.0
        eta = (total - done) / rate if rate > 0 else float("nan")
        width = 28
        filled = int(width * done / max(total, 1))
        bar = "#" * filled + "." * (width - filled)
        eta_text = f"{eta:5.0f} s left" if eta == eta else "      "
        self.stream.write(
            f"\r[{bar}] {done}/{total} runs, {self.left_domain} left the domain, "
            f"{rate:5.1f} runs/s, {eta_text} "
        )
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def _run(args: argparse.Namespace) -> int:
    definition = _sweep.load_sweep(args.target)
    if args.scheduler is not None and args.workers is not None:
        raise UsageError("--workers and --scheduler exclude each other (the cluster has its own)")
    out = output_dir(args.out if args.out is not None else f"out/sweep-{definition.name}")
    say = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    bar: _Bar | None = None
    if not args.quiet and sys.stderr.isatty():
        bar = _Bar(sys.stderr)
    say(
        f"sweep {definition.name!r}: {definition.n_runs} runs of {definition.t_final:g} s, "
        f"{definition.n_structures} controller structure(s), "
        f"{'compiled' if definition.simulation['compiled'] else 'interpreted'}; results in {out}"
    )
    try:
        report = _sweep.run_sweep(
            definition, out, workers=args.workers, scheduler=args.scheduler, progress=bar
        )
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        say("interrupted: the rows stored so far are kept; run the same command to resume")
        raise
    except Exception as exc:  # a worker died: what was stored is kept
        if isinstance(exc, _sweep.SweepError):
            raise
        if bar is not None:
            bar.close()
        print(
            f"tetherbar sweep: the sweep stopped: {type(exc).__name__}: {one_line(str(exc))}; "
            "the rows stored so far are kept, run the same command to resume",
            file=sys.stderr,
        )
        return internal_error(f"tetherbar sweep: {type(exc).__name__}: {exc}",
                              traceback.format_exc())  # fmt: skip
    if bar is not None:
        bar.close()
    counts = _sweep.outcome_counts(out)
    say(
        f"{report.completed} runs in {report.wall_time_s:.1f} s ({report.runs_per_s:.2f} runs/s, "
        f"{report.workers}); {report.skipped} were stored already. All {sum(counts.values())} "
        f"stored: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
    )
    plot = dict(definition.plot)
    if not args.no_plot and "x" in plot and "y" in plot:
        try:
            path = _write_map(out, plot["x"], plot["y"], {}, out / "map.png", plot,
                              definition.name, dpi=args.dpi)  # fmt: skip
        except Exception as exc:  # noqa: BLE001 - the rows are the result, the map a view
            why = str(exc) if isinstance(exc, UsageError) else f"{type(exc).__name__}: {exc}"
            print(f"tetherbar sweep: warning: map.png not drawn ({one_line(why)}); the rows are "
                  f"stored: tetherbar sweep plot {out} --x AXIS --y AXIS draws it",
                  file=sys.stderr)  # fmt: skip
        else:
            say(f"wrote {path}")
    if report.errors:
        print(
            f"tetherbar sweep: {report.errors} runs raised (status ERROR; rerun to retry them); "
            f"first: {one_line(str(report.first_error))}",
            file=sys.stderr,
        )
        return internal_error(
            f"tetherbar sweep: {report.errors} runs raised",
            f"{report.errors} runs raised; the first: {report.first_error}\n"
            f"(each row's message in {out / _sweep.DB_NAME} says why)\n",
        )
    return EXIT_OK


# --- export and plot ----------------------------------------------------------------------------


def _directory(args: argparse.Namespace, mode: str) -> Path:
    if args.directory is None:
        raise UsageError(f"'tetherbar sweep {mode}' needs the sweep's output directory DIR")
    if args.out is not None and not args.out.strip():
        raise UsageError(f"--out {args.out!r}: expected a file name, got an empty one")
    return Path(args.directory)


def _export(args: argparse.Namespace) -> int:
    directory = _directory(args, "export")
    path = _sweep.export_rows(directory, args.format or "csv", args.out)
    if not args.quiet:
        print(f"wrote {path}", file=sys.stderr)
    return EXIT_OK


def _parse_where(items: list[str]) -> dict[str, float]:
    where: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            x = float(value)
            if not math.isfinite(x):
                raise ValueError
            where[name.strip()] = x
        except ValueError:
            raise UsageError(
                f"--where {shorten(item)}: expected AXIS=NUMBER, a finite number"
            ) from None
    return where


def _plot(args: argparse.Namespace) -> int:
    directory = _directory(args, "plot")
    where = _parse_where(args.where)
    definition = _sweep.read_definition(directory)
    plot = dict(definition.get("plot", {}))
    axes = list(definition.get("axes", {}))
    x = args.x or plot.get("x") or (axes[0] if axes else None)
    y = args.y or plot.get("y") or (axes[1] if len(axes) > 1 else None)
    if x is None or y is None:
        raise UsageError("the map needs two axes: pass --x AXIS --y AXIS")
    target = Path(args.out) if args.out else directory / "map.png"
    name = definition.get("sweep", {}).get("name", "sweep")
    formats = None if args.format is None else figure_formats(args.format, "--format")
    if formats == ():
        raise UsageError("--format none: 'tetherbar sweep plot' draws a map; give png, pdf or svg")
    path = _write_map(directory, x, y, where, target, plot, name, formats, args.dpi)
    if not args.quiet:
        print(f"wrote {path}", file=sys.stderr)
    return EXIT_OK


def _write_map(
    directory: Path,
    x: str,
    y: str,
    where: dict[str, float],
    target: Path,
    plot: Mapping[str, Any],
    name: str,
    formats: tuple[str, ...] | None = None,
    dpi: int = FIGURE_DPI,
) -> str:
    """Draw the map and write it (one file per format); the files' names, for a message."""
    from ...analysis.maps import POSITION_TOL_M, THETA_TOL_DEG
    from ...viz.maps import sweep_figure
    from ...viz.style import save_figure, style

    rows = _sweep.read_rows(directory)
    try:
        with style():
            fig = sweep_figure(
                rows, x, y, where=where or None,
                position_tol_m=float(plot.get("position_tol_m", POSITION_TOL_M)),
                theta_tol_deg=float(plot.get("theta_tol_deg", THETA_TOL_DEG)),
                title=f"tetherbar sweep {name!r}: {len(rows)} runs",
            )  # fmt: skip
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    try:
        return ", ".join(str(f) for f in save_figure(fig, target, formats, dpi))
    except OSError as exc:
        raise UsageError(f"cannot write {target} ({exc})") from exc
    except ValueError as exc:  # --out with a suffix that is not a figure format
        raise UsageError(f"--out {show_path(target)}: {exc}") from exc
