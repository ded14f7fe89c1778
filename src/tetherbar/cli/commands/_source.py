"""What ``tetherbar animate`` and ``tetherbar report`` draw: a run, read or simulated.

``SOURCE`` is, in this order:

1. an output directory of ``tetherbar simulate``: ``DIR/result.npz`` (required) and, when
   present, ``DIR/scenario.toml`` (for the parameters, the reference's direction ``n*`` and
   the report's scenario section) and ``DIR/summary.json`` (more rows for the report's
   summary);
2. a result file written by :func:`tetherbar.results.save_result` (``.npz``), with a
   ``scenario.toml`` and ``summary.json`` beside it used as above;
3. a scenario file or a preset, simulated first (:mod:`tetherbar.config`).

``tetherbar paper --out DIR`` writes ``DIR/result.npz`` and ``DIR/scenario.toml`` (its
exact-mode run), so its directory is a source too; its ``summary.json`` describes both runs
(a ``runs`` table) and is not used for the report's summary (the result's own is).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ... import config
from ...params import SystemParams
from ...reference import PoseReference
from ...results import load_result
from ...sim.result import SimulationResult
from ..exits import EXIT_DOMAIN, EXIT_OK, UsageError, show_path
from ._shared import add_set_argument, say_warnings

__all__ = ["Source", "add_source_arguments", "load_source", "RESULT_FILE"]

RESULT_FILE = "result.npz"
SCENARIO_FILE = "scenario.toml"
SUMMARY_FILE = "summary.json"


@dataclass
class Source:
    """A run and what is known about it."""

    result: SimulationResult
    #: Where it came from, for messages.
    label: str
    #: Default directory for the output file.
    out_dir: Path
    params: SystemParams | None = None
    reference: PoseReference | None = None
    scenario_text: str | None = None
    summary: dict[str, Any] | None = None
    #: The scenario's name, where known.
    name: str | None = None
    #: The exit status of the command: 1 when a run simulated here left the model's domain.
    status: int = EXIT_OK


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """``SOURCE``, ``--set KEY=VALUE`` and ``--quiet``."""
    parser.add_argument(
        "source",
        metavar="DIR|RESULT.npz|SCENARIO",
        help="an output directory of 'tetherbar simulate' (with result.npz), a result .npz, "
        "or a scenario file or preset to simulate first",
    )
    add_set_argument(parser, " (only with a SCENARIO)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")


def _read_result(path: Path) -> SimulationResult:
    """:func:`tetherbar.results.load_result`, its errors as :class:`UsageError` (it names the
    file and the field)."""
    try:
        return load_result(path)
    except OSError as exc:
        raise UsageError(f"{show_path(path)}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _beside(source: Source, folder: Path, prefix: str, quiet: bool) -> None:
    """Read ``scenario.toml`` and ``summary.json`` next to a result, where present."""
    scenario_path = folder / SCENARIO_FILE
    if scenario_path.is_file():
        try:
            source.scenario_text = scenario_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"{scenario_path}: cannot read ({exc})") from None
        try:
            with say_warnings(True, prefix):
                scn = config.load_scenario(scenario_path, check_well_posedness=False)
                source.params = scn.params
                source.reference = scn.build_reference()
                source.name = scn.name
        except Exception as exc:  # noqa: BLE001 - the drawing still works without them
            if not quiet:
                print(f"{prefix}: note: {scenario_path}: not used for the drawing "
                      f"({exc})", file=sys.stderr)  # fmt: skip
    summary_path = folder / SUMMARY_FILE
    if summary_path.is_file():
        try:
            data = json.loads(summary_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            if not quiet:
                print(f"{prefix}: note: {summary_path}: ignored ({exc})", file=sys.stderr)
        else:
            # one run's summary (simulate); a paper or reproduce summary holds several runs
            one_run = isinstance(data, dict) and not isinstance(data.get("runs"), dict)
            source.summary = data if one_run else None


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError as exc:  # a name too long for the file system, ...
        raise UsageError(f"{show_path(path)}: {exc.strerror or exc}") from None


def _kind(path: Path) -> str:
    """``"dir"``, ``"npz"`` (an existing ``.npz`` file) or ``"other"``."""
    try:
        if path.is_dir():
            return "dir"
        if path.is_file() and path.suffix.lower() == ".npz":
            return "npz"
    except OSError as exc:
        raise UsageError(f"{show_path(path)}: {exc.strerror or exc}") from None
    return "other"


def _simulate(spec: str, overrides: list[str], prefix: str, quiet: bool) -> Source:
    presets = list(config.preset_names())
    if not _exists(Path(spec)) and spec not in presets:
        raise UsageError(
            f"{show_path(spec)}: no such directory, result file, scenario file or preset "
            "(expected an output directory of 'tetherbar simulate', a result .npz, a scenario "
            f".toml, or one of the presets {', '.join(presets)})"
        )
    try:
        scn = config.load_scenario(spec, overrides)
    except config.ScenarioError as exc:
        raise UsageError(str(exc)) from None
    if not quiet:
        print(f"{prefix}: simulating {scn.source} ({scn.duration:g} s)", file=sys.stderr)
    with say_warnings(quiet, prefix):
        # a ControlDomainError (the control law undefined at the start) goes up: exit 1
        result = scn.simulate()
        reference = scn.build_reference()
    source = Source(
        result=result,
        label=scn.source,
        out_dir=Path("."),
        params=scn.params,
        reference=reference,
        scenario_text=scn.to_toml(),
        name=scn.name,
    )
    if not result.success:
        print(f"{prefix}: the run ended outside the model's domain: {result.message}",
              file=sys.stderr)  # fmt: skip
        source.status = EXIT_DOMAIN
    if len(result.t) == 0:
        print(f"{prefix}: the run has no sample inside the domain: nothing to draw",
              file=sys.stderr)  # fmt: skip
    return source


def load_source(args: argparse.Namespace, prefix: str) -> Source:
    """The run that ``args.source`` names, or :class:`UsageError` naming what is missing."""
    spec = str(args.source)
    path = Path(spec)
    overrides = list(getattr(args, "overrides", []) or [])
    quiet = bool(getattr(args, "quiet", False))
    kind = _kind(path)
    if kind == "dir":
        result_path = path / RESULT_FILE
        if _kind(result_path) != "npz":
            raise UsageError(
                f"{show_path(result_path)}: no such file (DIR must be an output directory of "
                "'tetherbar simulate SCENARIO --out DIR' or 'tetherbar paper --out DIR')"
            )
        folder = path
    elif kind == "npz":
        result_path, folder = path, path.parent
    else:
        return _simulate(spec, overrides, prefix, quiet)
    if overrides:
        raise UsageError(
            f"--set applies to a scenario, not to the stored result {result_path}; "
            "simulate again with 'tetherbar simulate SCENARIO --set ...'"
        )
    label = str(path) if path.is_dir() else str(result_path)
    source = Source(result=_read_result(result_path), label=label, out_dir=folder)
    if len(source.result.t) == 0:
        raise UsageError(
            f"{show_path(result_path)}: the run has no sample (its state at t = 0 was "
            f"already outside the model's domain: {source.result.status.name}): nothing to draw"
        )
    _beside(source, folder, prefix, quiet)
    return source
