"""``tetherbar reproduce [--out DIR] [--quiet]``: the paper's Fig. 4, paper mode beside exact mode.

Runs the presets ``paper-fig4`` (paper mode: the authors' scheme, 12.99 s) and
``paper-circle`` (exact mode, 30 s), and writes to ``DIR`` (default ``out/reproduce``):

- ``fig4_a_trajectory.png`` ... ``fig4_h_tensions.png``, ``fig4_lyapunov.png``,
  ``fig4_margins.png``: each panel with paper mode and the authors' stored run on the left,
  exact mode on the right, on the same scales; ``fig4_overview.png``: all of them;
- ``comparison.md``: how paper mode deviates from the authors' run (largest deviation per
  column) and how exact mode differs from paper mode, also printed to stdout;
- ``summary.json``: both runs' summaries and the numbers of both tables;
- ``paper-fig4.toml``, ``paper-circle.toml``: the two scenarios, resolved; ``paper-fig4.npz``,
  ``paper-circle.npz``: the two results.

If ``DIR`` exists, the files this command writes (:data:`WRITES`: ``fig4_*.png``,
``fig4_*.pdf``, ``fig4_*.svg``, the four scenario and result files, ``comparison.md``,
``summary.json``) are removed from it once both runs are done, before the new ones are
written; other files are left alone.

Exit status: 0 on success, 1 if a run left the model's domain, 2 on bad usage, 3 on a bug.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..analysis.compare import comparison, comparison_markdown, deviation_from_authors
from ..cli import EXIT_DOMAIN, EXIT_OK, UsageError, clear_outputs, output_dir, shorten
from ..config import load_scenario
from ..paper import load_authors_run
from ..results import save_result
from ..sim.result import SimulationResult
from ._shared import (
    ProgressBar,
    add_figure_arguments,
    figure_formats,
    jsonable,
    say_warnings,
    use_agg,
)

__all__ = ["register", "run", "RUNS", "WRITES"]

PROG = "tetherbar reproduce"
#: The two runs, by label: the preset and overrides of each (tests shorten exact mode here).
RUNS: dict[str, tuple[str, tuple[str, ...]]] = {
    "paper mode": ("paper-fig4", ()),
    "exact mode": ("paper-circle", ()),
}
#: What the command writes besides ``NAME.toml`` and ``NAME.npz`` of each run (patterns).
WRITES = ("fig4_*.png", "fig4_*.pdf", "fig4_*.svg", "comparison.md", "summary.json")


def register(subparsers: Any) -> None:
    """Add the ``reproduce`` command."""
    p = subparsers.add_parser(
        "reproduce",
        help="the paper's Fig. 4: paper mode with the authors' data, exact mode beside it",
        description="Run the paper's scenario in paper mode (the authors' scheme, 12.99 s) and "
        "in exact mode (30 s); draw each Fig. 4 panel with paper mode and the authors' stored "
        "run on the left and exact mode on the right; print how they differ.",
        epilog="If DIR exists, the files this command writes (fig4_*.png, fig4_*.pdf, fig4_*.svg, "
        "paper-fig4.toml, paper-fig4.npz, paper-circle.toml, paper-circle.npz, comparison.md, "
        "summary.json) are removed from it before the new ones are written; other files are "
        "kept. Exit status: 0 success, 1 a run left the model's domain, 2 bad usage, 3 a bug "
        "(see tetherbar --help).",
    )
    p.add_argument(
        "--out", default="out/reproduce", metavar="DIR", help="output directory "
        "(default: out/reproduce)"
    )  # fmt: skip
    add_figure_arguments(p)
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """The ``reproduce`` command."""
    formats = figure_formats(args.figures)
    scenarios = {label: load_scenario(preset, overrides)
                 for label, (preset, overrides) in RUNS.items()}  # fmt: skip
    names = [f"{s.name}{ext}" for s in scenarios.values() for ext in (".toml", ".npz")]
    out = output_dir(args.out)

    def say(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr)

    results: dict[str, SimulationResult] = {}
    for label, (preset, _) in RUNS.items():
        scenario = scenarios[label]
        bar = ProgressBar.for_terminal(scenario.duration, quiet=args.quiet, label=label)
        try:
            with say_warnings(args.quiet, PROG):
                results[label] = scenario.simulate(progress=bar)
        finally:
            bar.close()
        res = results[label]
        say(f"{label} ({preset}): {res.status.name}, {res.t[-1]:g} s simulated in "
            f"{res.wall_time_s:.2f} s")  # fmt: skip

    clear_outputs(out, (*WRITES, *names))
    authors = load_authors_run()
    deviation = deviation_from_authors(results["paper mode"], authors)
    rows = comparison(results, authors)
    markdown = comparison_markdown(deviation, rows)
    params = scenarios["paper mode"].params
    try:
        figures = []
        if formats:
            use_agg()
            from ..viz.side_by_side import fig4_side_by_side

            figures = fig4_side_by_side(
                results, out, authors=authors, params=params, fmt=formats, dpi=args.dpi
            )
        data_files = []
        for label, scenario in scenarios.items():
            toml = out / f"{scenario.name}.toml"
            toml.write_text(scenario.to_toml(), encoding="utf-8")
            data_files += [toml, save_result(results[label], out / f"{scenario.name}.npz")]
        (out / "comparison.md").write_text(
            "# tetherbar reproduce: Fig. 4, paper mode and exact mode\n\n" + markdown,
            encoding="utf-8",
        )
        summary = {
            "runs": {label: res.summary() for label, res in results.items()},
            "scenarios": {label: s.name for label, s in scenarios.items()},
            "paper_mode_vs_authors": deviation,
            "comparison": rows,
            "files": [p.name for p in figures + data_files] + ["comparison.md", "summary.json"],
        }
        (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    except OSError as exc:
        raise UsageError(
            f"--out {shorten(args.out)}: cannot write ({exc.strerror or exc})"
        ) from exc
    say(f"wrote {len(figures)} figures, comparison.md, summary.json and both runs to {out}")
    if not args.quiet:
        print(markdown, end="")
    failed = [(label, res) for label, res in results.items() if not res.success]
    for label, res in failed:
        print(f"{PROG}: {label} ended outside the domain: {res.message}", file=sys.stderr)
    return EXIT_DOMAIN if failed else EXIT_OK
