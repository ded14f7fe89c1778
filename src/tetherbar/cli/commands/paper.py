"""``tetherbar paper [--out DIR]`` (also ``tetherbar reproduce``): the paper's Fig. 4, the main job.

Runs the presets ``paper-fig4`` (paper mode: the authors' scheme, 12.99 s) and
``paper-circle`` (exact mode, 30 s), compares paper mode with the authors' stored run, and
writes to ``DIR`` (default ``out``):

- ``fig4_a_trajectory.png`` ... ``fig4_h_tensions.png``, ``fig4_lyapunov.png``,
  ``fig4_margins.png`` and ``fig4_overview.png``: with ``--layout overlay`` (the default) both
  runs and the authors' data on one set of axes; with ``--layout side-by-side`` paper mode and
  the authors' run on the left, exact mode on the right, on the same scales;
- ``summary.json``: both runs' :meth:`~tetherbar.SimulationResult.summary`, the paper-mode
  run's largest deviation from the authors' data, per column, and the comparison table;
- ``summary.md``: the same as two Markdown tables, also printed to stdout;
- ``result.npz`` and ``scenario.toml``: the exact-mode run and its scenario, so that
  ``tetherbar report DIR`` and ``tetherbar animate DIR`` work on ``DIR``;
  ``paper-fig4.npz`` and ``paper-fig4.toml``: the paper-mode run and its scenario;
- ``report.html`` and ``flight.mp4``: the exact-mode run as an interactive report and a video
  (not with ``--no-video``).

If ``DIR`` exists, the files this command writes (:data:`WRITES`) are removed from it once
both runs are done, before the new ones are written; other files are left alone.

Exit status: 0 on success, 1 if a run left the model's domain, 2 on bad usage, 3 on a bug.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ...analysis.compare import comparison, comparison_markdown, deviation_from_authors
from ...config import load_scenario
from ...paper import load_authors_run
from ...results import save_result
from ...sim.result import SimulationResult
from ..exits import EXIT_DOMAIN, EXIT_OK, UsageError, clear_outputs, output_dir, show_path
from ._shared import (
    Command,
    ProgressBar,
    add_figure_arguments,
    add_out_dir,
    figure_formats,
    jsonable,
    say_warnings,
    use_agg,
)

__all__ = ["COMMAND", "arguments", "run", "RUNS", "WRITES", "PAPER_LABEL", "EXACT_LABEL"]

PROG = "tetherbar paper"
PAPER_LABEL, EXACT_LABEL = "paper mode", "exact mode"
#: The two runs, by label: the preset and overrides of each (tests shorten exact mode here).
RUNS: dict[str, tuple[str, tuple[str, ...]]] = {
    PAPER_LABEL: ("paper-fig4", ()),
    EXACT_LABEL: ("paper-circle", ()),
}
#: What the command writes (patterns): removed from an existing ``--out`` before writing.
WRITES = ("fig4_*.png", "fig4_*.pdf", "fig4_*.svg", "summary.json", "summary.md",
          "result.npz", "scenario.toml", "paper-fig4.npz", "paper-fig4.toml", "report.html",
          "flight.mp4")  # fmt: skip
LAYOUTS = ("overlay", "side-by-side")


COMMAND = Command(
    name="paper",
    aliases=("reproduce",),
    help="the paper's Fig. 4: paper mode against the authors' run, and exact mode",
    description="Run the paper's scenario in paper mode (12.99 s, the authors' scheme) and "
    "in exact mode (30 s), compare paper mode with the authors' stored run, and write the "
    "Fig. 4 panels, summary.json and summary.md, both runs (result.npz and scenario.toml "
    "are the exact-mode run: tetherbar report DIR and tetherbar animate DIR read them) "
    "and, unless --no-video, the exact-mode run as a video (flight.mp4) and an "
    "interactive HTML report (report.html). 'tetherbar reproduce' is the same command.",
    epilog="If DIR exists, the files listed above (fig4_*.png/.pdf/.svg, summary.json, "
    "summary.md, result.npz, scenario.toml, paper-fig4.npz, paper-fig4.toml, report.html, "
    "flight.mp4) are removed from it once both runs are done, before the new ones are "
    "written; other files are kept. Exit status: 0 success, 1 a run left the model's "
    "domain, 2 bad usage or an unwritable DIR, 3 a bug (see tetherbar --help).",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar paper``."""
    add_out_dir(p, "out")
    p.add_argument("--layout", choices=LAYOUTS, default="overlay",
                   help="the Fig. 4 panels: both runs on one set of axes (overlay, the "
                   "default) or side by side on the same scales")  # fmt: skip
    p.add_argument("--no-video", action="store_true",
                   help="skip the exact-mode flight video and HTML report")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_figure_arguments(p)


def run(args: argparse.Namespace) -> int:
    """The ``paper`` command."""
    formats = figure_formats(args.figures)
    scenarios = {label: load_scenario(preset, overrides)
                 for label, (preset, overrides) in RUNS.items()}  # fmt: skip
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

    clear_outputs(out, WRITES)
    authors = load_authors_run()
    deviation = deviation_from_authors(results[PAPER_LABEL], authors)
    rows = comparison(results, authors)
    markdown = comparison_markdown(deviation, rows)
    params = scenarios[PAPER_LABEL].params
    exact, exact_scenario = results[EXACT_LABEL], scenarios[EXACT_LABEL]
    try:
        # the exact-mode run and its scenario first: what report and animate read
        save_result(exact, out / "result.npz")
        (out / "scenario.toml").write_text(exact_scenario.to_toml(), encoding="utf-8")
        paper_name = scenarios[PAPER_LABEL].name
        save_result(results[PAPER_LABEL], out / f"{paper_name}.npz")
        (out / f"{paper_name}.toml").write_text(scenarios[PAPER_LABEL].to_toml(), encoding="utf-8")
        figures = []
        if formats:
            use_agg()
            if args.layout == "overlay":
                from ...viz.figures import fig4 as draw
            else:
                from ...viz.side_by_side import fig4_side_by_side as draw
            figures = draw(results, out, authors=authors, params=params, fmt=formats,
                           dpi=args.dpi)  # fmt: skip
        (out / "summary.md").write_text("# tetherbar paper: Fig. 4\n\n" + markdown,
                                        encoding="utf-8")  # fmt: skip
        summary = {
            "runs": {label: res.summary() for label, res in results.items()},
            "scenarios": {label: s.name for label, s in scenarios.items()},
            "paper_mode_vs_authors": deviation,
            "comparison": rows,
            "files": [p.name for p in figures],
        }
        (out / "summary.json").write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    except OSError as exc:
        raise UsageError(f"--out {show_path(args.out)}: cannot write ({exc})") from exc
    say(f"wrote {len(figures)} figures, summary.json, summary.md and both runs (result.npz and "
        f"scenario.toml: exact mode) to {out}")  # fmt: skip
    if not args.no_video:
        _video_and_report(exact, exact_scenario, params, out, args, say)
    if not args.quiet:
        print(markdown, end="")
    failed = [(label, res) for label, res in results.items() if not res.success]
    for label, res in failed:
        print(f"{PROG}: {label} ended outside the domain: {res.message}", file=sys.stderr)
    return EXIT_DOMAIN if failed else EXIT_OK


def _video_and_report(
    exact: SimulationResult, scenario: Any, params: Any, out: Any, args: Any, say: Any
) -> None:
    from ...viz.animation import animate
    from ...viz.report import write_report

    reference = scenario.build_reference()
    try:
        write_report(exact, out / "report.html", reference=reference, params=params,
                     title="tetherbar: the paper's circle, exact mode", summary=exact.summary(),
                     scenario_text=scenario.to_toml())  # fmt: skip
        say(f"wrote report.html (exact mode, open it in a browser) to {out}")
        animate(exact, out / "flight.mp4", params=params, reference=reference, fps=20)
        say(f"wrote flight.mp4 (exact mode, 20 fps) to {out}")
    except ImportError as exc:  # imageio-ffmpeg is an optional extra
        print(f"{PROG}: warning: no video ({exc}); pip install 'tetherbar[video]'",
              file=sys.stderr)  # fmt: skip
    except OSError as exc:
        raise UsageError(f"--out {show_path(args.out)}: cannot write ({exc})") from exc
