"""The paper's scenario (section VII) and the authors' stored data.

The scenario itself is two presets, the one place its numbers are written:
``paper-fig4`` (the authors' run, paper mode) and ``paper-circle`` (the same task in exact
mode). :func:`setup` loads one of them.

>>> import tetherbar as tb
>>> setup = tb.paper.setup("paper")
>>> setup.t_final, setup.reference.rate == tb.paper.AUTHORS_RATE
(12.99, True)
"""

from __future__ import annotations

import json
import math
from importlib import resources
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .config.scenario import Setup, load_scenario, paper_state
from .params import SystemParams

__all__ = [
    "AUTHORS_RATE",
    "PAPER_RATE",
    "PRESETS",
    "initial_state",
    "setup",
    "load_authors_run",
    "load_point_checks",
    "AUTHORS_FINAL_THETA_DEG",
]

#: The circle's rate in the authors' run, ``2 * 3.14/15`` rad/s (theory §10.3).
AUTHORS_RATE = 2 * 3.14 / 15
#: The rate the paper's text states, ``2 pi/15`` rad/s.
PAPER_RATE = 2 * math.pi / 15
#: The authors' attitude error at the end of their run (t = 12.99 s), deg (theory §10.5).
AUTHORS_FINAL_THETA_DEG = 3.73
#: The preset of each mode: the authors' run, and the same task as the text states it.
PRESETS = {"paper": "paper-fig4", "exact": "paper-circle"}


def initial_state(params: SystemParams) -> NDArray[np.float64]:
    """The paper's initial state on the manifold (theory §10.3): ``p = 0``, ``n = e1``,
    ``p_i = d_i e1 + l_i e3`` (cables vertical), at rest, ``r1 = r2 = e3``."""
    return paper_state(params)


def setup(mode: Literal["exact", "paper"] = "paper", t_final: float | None = None) -> Setup:
    """The paper's scenario: the preset of ``mode`` (:data:`PRESETS`), built.

    ``mode="paper"``: the authors' run (``w = 2*3.14/15``, 12.99 s, Euler). ``mode="exact"``:
    the same task with the rate the text states (``w = 2 pi/15``) and 30 s. ``t_final``
    replaces the preset's duration.
    """
    if mode not in PRESETS:
        raise ValueError(f"mode must be one of {sorted(PRESETS)}, got {mode!r}")
    overrides = [] if t_final is None else [f"duration={float(t_final)!r}"]
    return load_scenario(PRESETS[mode], overrides).setup()


def _data_text(name: str) -> str:
    return resources.files("tetherbar").joinpath("data", name).read_text()


def parse_run_csv(text: str) -> dict[str, NDArray[np.float64]]:
    """Columns of one of the authors' CSV files (``#`` comment lines, ``nan`` kept)."""
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    header = lines[0].strip().split(",")
    rows = np.array([[float(v) for v in ln.strip().split(",")] for ln in lines[1:]])
    return {name: rows[:, i] for i, name in enumerate(header)}


def load_authors_run(which: Literal["fig4", "fully_actuated"] = "fig4") -> dict[str, Any]:
    """The authors' stored closed-loop run (shipped with the package; see its README)."""
    name = {"fig4": "paper_fig4_run.csv", "fully_actuated": "paper_fully_actuated_run.csv"}
    return parse_run_csv(_data_text(name[which]))


def load_point_checks() -> dict[str, Any]:
    """Single values the authors' notebook printed (``paper_point_checks.json``)."""
    result: dict[str, Any] = json.loads(_data_text("paper_point_checks.json"))
    return result
