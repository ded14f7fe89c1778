"""Line styles of overlaid runs and the legend that names quantities and runs.

A line's colour says which quantity it shows and its ``gid`` names that quantity; its line style
says which run it belongs to and its ``label`` names that run (labels starting with ``_`` are
not listed). :func:`legend` rebuilds the legend from the lines each time, so an overlay updates
it; it stands right of the axes (:func:`tetherbar.viz.style.outside_legend`), so it hides no data.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from typing import Any

from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from .style import outside_legend

__all__ = ["AUTHORS_LABEL", "AUTHORS_STYLE", "RUN_STYLES", "legend", "next_style", "run_label"]

#: Line styles of successive runs drawn on one axes; the authors' run is always dashed.
RUN_STYLES: tuple[Any, ...] = ("-", "-.", (0, (1, 1)), (0, (5, 1, 1, 1, 1, 1)))
AUTHORS_STYLE = "--"
AUTHORS_LABEL = "authors"

# How many runs (not counting the authors') each axes has received, to pick the next style.
_RUNS_DRAWN: weakref.WeakKeyDictionary[Axes, int] = weakref.WeakKeyDictionary()


def next_style(ax: Axes, linestyle: Any | None) -> Any:
    """``linestyle``, or the next of :data:`RUN_STYLES` for ``ax``."""
    n = _RUNS_DRAWN.get(ax, 0)
    _RUNS_DRAWN[ax] = n + 1
    return RUN_STYLES[n % len(RUN_STYLES)] if linestyle is None else linestyle


def run_label(label: str | None) -> str:
    """The ``label`` of a run's lines (``"_run"``, not listed, when the run has no name)."""
    return "_run" if label is None else label


def _handle(line: Line2D, label: str) -> Line2D:
    solid = line.get_linestyle() != "None"
    return Line2D([], [], color=line.get_color(), marker=line.get_marker(),
                  markersize=line.get_markersize(), lw=line.get_linewidth(),
                  linestyle="-" if solid else "None", label=label)  # fmt: skip


def legend(ax: Axes, *, extra: Sequence[Axes] = (), host: Axes | None = None) -> None:
    """The quantities (colour) and the runs (line style) drawn on ``ax`` and ``extra``."""
    quantities: dict[str, Line2D] = {}
    runs: dict[str, Any] = {}
    for a in (ax, *extra):
        for line in a.get_lines():
            gid = line.get_gid()
            if gid is not None and gid not in quantities:
                quantities[gid] = line
            run = str(line.get_label())
            if not run.startswith("_") and run not in runs and line.get_linestyle() != "None":
                runs[run] = line.get_linestyle()
    handles = [_handle(line, gid) for gid, line in quantities.items()]
    handles += [Line2D([], [], color="0.35", linestyle=s, lw=1.5, label=r) for r, s in runs.items()]
    if handles:
        outside_legend(ax, handles, host=host)
