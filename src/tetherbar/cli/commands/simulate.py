"""``tetherbar simulate SCENARIO|PRESET [--set KEY=VALUE ...] [--out DIR] [--quiet]``.

Runs one scenario and writes to ``DIR``; the default is ``out/<STEM>`` for a scenario file
``STEM.toml`` (``mine.toml``: ``out/mine``; a copy of a run's ``scenario.toml`` does not write
over that run) and ``out/<PRESET>`` for a preset:

- ``scenario.toml``: the scenario fully resolved (every key with its value; run it again with
  ``tetherbar simulate DIR/scenario.toml``);
- ``summary.json``: status and message, final and peak errors, tension range, margins,
  well-posedness slacks, constraint drift, wall time;
- ``trajectory.csv``: one row per sample, named columns with units
  (:func:`tetherbar.analysis.trajectory.trajectory_columns`);
- ``result.npz``: the whole result (:func:`tetherbar.results.load_result` reads it);
- the Fig. 4 panels of the run (``--format png`` by default; any of
  ``png,pdf,svg``, or ``none``; ``--dpi`` for the PNG files).

If ``DIR`` exists, the files this command writes (:data:`WRITES`: the four above and
``fig4_*.png``, ``fig4_*.pdf``) are removed from it once the run is done, just before the new
ones are written, so that no figure of an earlier run stays beside the new results; other
files are left alone.

A run that leaves the model's domain keeps everything up to that time, prints what happened,
when, and what to try, and exits with status 1.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ... import __version__
from ...analysis.trajectory import trajectory_columns, write_csv
from ...config import Scenario
from ...control import ControlDomainError
from ...results import save_result
from ...sim.result import SimulationResult
from ..exits import (
    EXIT_DOMAIN,
    EXIT_OK,
    UsageError,
    clear_outputs,
    one_line,
    output_dir,
    show_path,
)
from ._shared import (
    FIGURE_DPI,
    Command,
    ProgressBar,
    add_figure_arguments,
    add_out_dir,
    add_scenario_arguments,
    figure_formats,
    jsonable,
    load,
    say_warnings,
    summary_lines,
    use_agg,
)

__all__ = [
    "COMMAND",
    "arguments",
    "run",
    "run_summary",
    "write_run",
    "default_out",
    "DATA_FILES",
    "WRITES",
]

#: The files every run writes (the figures come after them).
DATA_FILES = ("scenario.toml", "summary.json", "trajectory.csv", "result.npz")
#: Everything a run may write (patterns): removed from an existing output directory first.
WRITES = (*DATA_FILES, "fig4_*.png", "fig4_*.pdf", "fig4_*.svg")
PROG = "tetherbar simulate"


COMMAND = Command(
    name="simulate",
    help="run a scenario file or a preset; write its summary, trajectory and figures",
    description="Run a scenario (a TOML file or a preset) and write DIR/scenario.toml (fully "
    "resolved), DIR/summary.json, DIR/trajectory.csv, DIR/result.npz and the Fig. 4 panels.",
    epilog="If DIR exists, the files this command writes (scenario.toml, summary.json, "
    "trajectory.csv, result.npz, fig4_*.png, fig4_*.pdf) are removed from it before the "
    "new ones are written, so that no figure of an earlier run stays beside the new "
    "results; other files are kept. "
    "Exit status: 0 success, 1 the run left the model's domain (the files up to that "
    "time are written), 2 bad usage or a bad scenario, 3 a bug (see tetherbar --help). "
    "Example: tetherbar simulate hover-step --set gains.kp=2.0 --out out/kp2",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar simulate``."""
    add_scenario_arguments(p)
    add_out_dir(p, None, "output directory (default: out/STEM for a scenario file STEM.toml, "
                "out/PRESET for a preset)")  # fmt: skip
    add_figure_arguments(p)
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.")[:100] or "run"


def default_out(spec: str) -> Path:
    """The default output directory of ``tetherbar simulate SPEC``: ``out/STEM`` for a scenario
    file ``STEM.toml``, ``out/PRESET`` for a preset (names reduced to ``[A-Za-z0-9._-]``).

    >>> default_out("scenarios/mine.toml"), default_out("hover-step")
    (PosixPath('out/mine'), PosixPath('out/hover-step'))
    """
    path = Path(spec)
    return Path("out") / _slug(path.stem if path.suffix.lower() == ".toml" or path.is_file()
                               else spec)  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """The ``simulate`` command: 0 success, 1 outside the domain; :class:`UsageError` else."""
    scenario = load(args)
    formats = figure_formats(args.figures)
    target = args.out if args.out is not None else str(default_out(args.scenario))
    out = output_dir(target)
    bar = ProgressBar.for_terminal(scenario.duration, quiet=args.quiet)
    try:
        with say_warnings(args.quiet, PROG):
            controller = scenario.controller()
            result = scenario.simulate(controller=controller, progress=bar)
    except ControlDomainError as exc:
        clear_outputs(out, WRITES)
        _write(out / "scenario.toml", scenario.to_toml())
        print(f"{PROG}: {scenario.name}: the control law is undefined {exc}", file=sys.stderr)
        return EXIT_DOMAIN
    finally:
        bar.close()
    clear_outputs(out, WRITES)  # now that there is a run to write in their place
    files = write_run(
        out, scenario, result, reference=controller.reference, formats=formats, dpi=args.dpi
    )
    if not args.quiet:
        print(_report(scenario, result, out, files))
    if not result.success:
        print(
            f"{PROG}: {scenario.name} ended outside the domain: {result.message}", file=sys.stderr
        )
        return EXIT_DOMAIN
    return EXIT_OK


def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(
            f"--out {show_path(path.parent)}: cannot write {path.name} ({exc.strerror or exc})"
        ) from exc


def run_summary(scenario: Scenario, result: SimulationResult) -> dict[str, Any]:
    """What ``summary.json`` holds: the run's :meth:`~tetherbar.SimulationResult.summary`, the
    scenario, peak errors, the well-posedness slacks and the sample count."""
    wp = scenario.well_posedness()
    out: dict[str, Any] = {
        "tetherbar_version": __version__,
        "scenario": scenario.name,
        "description": scenario.description,
        "source": scenario.source,
        "duration_s": scenario.duration,
    }
    out["well_posedness"] = {
        "authors_slack_m_s2": wp.authors_slack,
        "rigorous_slack_m_s2": wp.rigorous_slack,
        "horizon_s": wp.horizon_s,
    }
    out["samples"] = int(len(result.t))
    if len(result.t) == 0:  # the state at t = 0 was already outside the domain
        out.update(status=result.status.name, message=result.message, mode=result.mode)
        return out
    out.update(result.summary())
    out["peak_theta_deg"] = float(np.degrees(result.theta.max()))
    if result.gamma is not None:
        out["peak_gamma_deg"] = np.degrees(result.gamma.max(axis=0)).tolist()
    return out


def write_run(
    out: Path,
    scenario: Scenario,
    result: SimulationResult,
    *,
    reference: Any = None,
    formats: tuple[str, ...] = ("png",),
    dpi: int = FIGURE_DPI,
) -> list[Path]:
    """Write the files of one run to ``out`` (see the module's docstring); returns them."""
    files = [out / name for name in DATA_FILES]
    _write(files[0], scenario.to_toml())
    summary = run_summary(scenario, result)
    figures: list[Path] = []
    try:
        write_csv(trajectory_columns(result, scenario.params, reference), files[2])
        save_result(result, files[3])
        if formats and len(result.t) >= 2:
            use_agg()
            from ...viz.figures import fig4

            try:
                figures = fig4(
                    {scenario.name: result}, out, params=scenario.params, fmt=formats, dpi=dpi
                )
            except (OSError, MemoryError):
                raise
            except Exception as exc:  # noqa: BLE001 - a figure is not worth the data
                why = f"{type(exc).__name__}: {one_line(str(exc))}"
                print(f"{PROG}: warning: the figures were not drawn ({why}); the data files "
                      "are written", file=sys.stderr)  # fmt: skip
    except OSError as exc:
        raise UsageError(f"--out {show_path(out)}: cannot write ({exc.strerror or exc})") from exc
    summary["files"] = [p.name for p in files + figures]
    _write(files[1], json.dumps(jsonable(summary), indent=2) + "\n")
    return files + figures


def _report(scenario: Scenario, result: SimulationResult, out: Path, files: list[Path]) -> str:
    s = run_summary(scenario, result)
    if not s["samples"]:
        return f"{scenario.name}: {s['status']} at t = 0 s: no sample inside the domain"
    wp = s["well_posedness"]
    method = result.stats.get("method", "")
    figures = len(files) - len(DATA_FILES)
    items = [
        ("scenario", f"{scenario.name} ({scenario.mode} mode, {method}): {scenario.description}"),
        ("status", f"{s['status']} at t = {s['t_final_s']:g} s of {scenario.duration:g} s, "
                   f"{s['wall_time_s']:.2f} s wall time"),
        ("final error", f"|e_p| = {s['final_position_error_m']:.3g} m, "
                        f"theta = {s['final_theta_deg']:.3g} deg"),
        ("peak error", f"|e_p| = {s['peak_position_error_m']:.3g} m, "
                       f"theta = {s['peak_theta_deg']:.3g} deg"),
        ("tensions", f"{s['tension_min_N']:.4g} to {s['tension_max_N']:.4g} N; "
                     f"min |T_icl| = {s['min_T_cl_norm_N']:.4g} N, "
                     f"min n_i . r_i = {s.get('min_n_dot_r', float('nan')):.3g}"),
        ("well-posedness", f"slack {wp['authors_slack_m_s2']:.3g} m/s^2 (authors'), "
                           f"{wp['rigorous_slack_m_s2']:.3g} m/s^2 (rigorous)"),
        ("constraint drift", f"{s['max_constraint_drift']:.2g}"),
        ("wrote", f"{', '.join(DATA_FILES)}"
                  + (f" and {figures} figures" if figures else "") + f" to {out}"),
    ]  # fmt: skip
    return summary_lines(items)
