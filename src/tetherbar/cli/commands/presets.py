"""``tetherbar presets``: the scenarios shipped with the package, one line each."""

from __future__ import annotations

import argparse

from ...config import load_scenario, preset_names
from ..exits import EXIT_OK
from ._shared import Command

__all__ = ["COMMAND", "arguments", "run", "preset_lines"]


COMMAND = Command(
    name="presets",
    help="list the preset scenarios",
    description="List the preset scenarios shipped with tetherbar: name, mode, duration "
    "and what each shows. Run one with: tetherbar simulate NAME; copy one with: "
    "tetherbar simulate NAME --out DIR (DIR/scenario.toml is the preset, resolved).",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """``tetherbar presets`` takes no argument."""


def preset_lines() -> list[str]:
    """``name  mode  duration  description`` for each preset."""
    rows = []
    for name in preset_names():
        s = load_scenario(name, check_well_posedness=False)
        rows.append((name, s.mode, f"{s.duration:g} s", s.description))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    return [
        f"{n.ljust(widths[0])}  {m.ljust(widths[1])}  {d.rjust(widths[2])}  {text}"
        for n, m, d, text in rows
    ]


def run(args: argparse.Namespace) -> int:
    """The ``presets`` command."""
    del args
    print("\n".join(preset_lines()))
    return EXIT_OK
