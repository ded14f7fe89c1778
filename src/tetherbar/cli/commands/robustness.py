"""``tetherbar robustness SCENARIO|PRESET [--out DIR] [--duration S] [--quick]``.

Runs the default robustness grid (:func:`tetherbar.analysis.robustness.default_grid`) and the
baselines on one scenario, and writes ``robustness.csv``/``.md``, ``baselines.csv``/``.md`` and
``robustness.png`` (``--format png,pdf,svg``, ``--dpi``) to ``DIR``. If ``DIR`` exists, those
files (:data:`WRITES`) are removed from it once the grid has run, before the new ones are
written; other files are left alone.
A figure that cannot be drawn is a warning: the tables are the result.

``--duration S`` is ``--set duration=S``: checked as the scenario's ``duration`` key is.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ...analysis import robustness as rb
from ...config import ScenarioError, load_scenario
from ..exits import EXIT_OK, UsageError, clear_outputs, one_line, output_dir, show_path
from ._shared import Command, add_figure_arguments, add_out_dir, figure_formats, number

__all__ = ["COMMAND", "arguments", "load_setup", "WRITES", "MAX_SEED"]

#: What the command writes, removed from an existing output directory first.
WRITES = (
    "robustness.csv",
    "robustness.md",
    "robustness.png",
    "robustness.pdf",
    "robustness.svg",
    "baselines.csv",
    "baselines.md",
)
#: The largest seed (the noise and wind generators take any seed from 0 to this).
MAX_SEED = 2**63 - 1
PROG = "tetherbar robustness"


def load_setup(name: str, overrides: list[str]) -> Any:
    """A scenario's (params, gains, reference, zbar0, t_final), from a preset or a file."""
    try:
        return load_scenario(name, overrides).setup()
    except ValueError as exc:
        raise UsageError(str(exc)) from exc


def _setup(args: argparse.Namespace) -> Any:
    overrides = list(args.set or [])
    if args.duration is None:
        return load_setup(args.scenario, overrides)
    try:
        return load_scenario(args.scenario, [*overrides, f"duration={args.duration!r}"]).setup()
    except ScenarioError as exc:
        if exc.key == "duration":
            raise UsageError(f"--duration {args.duration:g}: {exc}") from None
        raise UsageError(str(exc)) from None
    except ValueError as exc:
        raise UsageError(str(exc)) from exc


def run(args: argparse.Namespace) -> int:
    formats = figure_formats(args.figures)
    s = _setup(args)
    duration = s.t_final
    cases = rb.default_grid(seed=args.seed)
    if args.quick:
        cases = [c for c in cases if c.level in ("-", "0.01", "50", "+30%", "0.5", "18", "0.05")]
    out = output_dir(args.out)

    def progress(k: int, n: int, case: rb.Case) -> None:
        if not args.quiet:
            print(f"[{k + 1}/{n}] {case.group}: {case.level}", file=sys.stderr)

    rows = rb.robustness_grid(s.params, s.gains, s.reference, s.zbar0, duration, cases=cases,
                              progress=progress)  # fmt: skip
    clear_outputs(out, WRITES)
    try:
        rb.write_table(rows, out / "robustness")
        if not args.no_baselines:
            base = rb.baselines(s.params, s.gains, s.reference, s.zbar0, duration)
            rb.write_table(base, out / "baselines")
    except OSError as exc:
        raise UsageError(
            f"--out {show_path(args.out)}: cannot write ({exc.strerror or exc})"
        ) from exc
    try:
        if formats:
            from ...viz.robustness import robustness_figure
            from ...viz.style import save_figure, style

            with style():
                save_figure(robustness_figure(rows), out / "robustness", formats, args.dpi)
    except Exception as exc:  # noqa: BLE001 - a figure is not worth the tables
        print(f"{PROG}: warning: robustness.png not drawn ({type(exc).__name__}: "
              f"{one_line(str(exc))}); the tables are written", file=sys.stderr)  # fmt: skip
    if not args.quiet:
        print((out / "robustness.md").read_text(), end="")
        if not args.no_baselines:
            print((out / "baselines.md").read_text(), end="")
    return EXIT_OK


COMMAND = Command(
    name="robustness",
    help="run the robustness grid and the baselines on a scenario",
    description="Vary one plant option at a time (noise, control rate, mismatch, wind, "
    "thrust limit, attitude lag; a documented seeded grid) and compare the paper's design "
    "choices with their alternatives; write CSV and Markdown tables and a figure.",
    epilog="If DIR exists, the files this command writes (robustness.csv, robustness.md, "
    "robustness.png/.pdf/.svg, baselines.csv, baselines.md) are removed from it before the "
    "new ones are written; other files are kept. Exit status: 0 success, 2 bad usage, 3 a "
    "bug (see tetherbar --help).",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar robustness``."""
    p.add_argument("scenario", metavar="SCENARIO|PRESET")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a key")
    add_out_dir(p, "robustness")
    p.add_argument("--duration", type=number(0.0, lo_open=True), default=None, metavar="S",
                   help="seconds per run (default: the scenario's duration)")  # fmt: skip
    p.add_argument("--seed", type=number(0, MAX_SEED, integer=True), default=0,
                   help="seed of the noise and wind (an integer >= 0; default 0)")  # fmt: skip
    p.add_argument("--quick", action="store_true", help="one level per option")
    p.add_argument("--no-baselines", action="store_true")
    p.add_argument("--quiet", action="store_true")
    add_figure_arguments(p)
