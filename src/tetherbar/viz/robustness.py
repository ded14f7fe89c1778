"""The robustness figure: each plant variation's final position error, coloured by status.

Drawing only: the rows come from :func:`tetherbar.analysis.robustness.robustness_grid`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .style import PAGE_WIDTH_IN, new_axes

__all__ = ["STATUS_COLORS", "plot_robustness", "robustness_figure"]

#: Colour of each status in the figure (any other status is grey).
STATUS_COLORS = {
    "SUCCESS": "tab:green",
    "CABLE_SLACK": "tab:red",
    "THROTTLE_UNDEFINED": "tab:orange",
    "ILL_POSED": "tab:purple",
    "INTEGRATOR_FAILURE": "black",
}
#: Floor of the log scale, m: a zero error is drawn at this height.
FLOOR_M = 1e-12


def plot_robustness(rows: Sequence[Mapping[str, Any]], ax: Axes | None = None) -> Axes:
    """Final position error per case (log scale), coloured by status; the axes.

    Each row needs ``group``, ``level``, ``status`` and ``final_position_error_m``.
    """
    ax = new_axes() if ax is None else ax
    labels = [f"{r['group']}\n{r['level']}" for r in rows]
    values = [max(float(r["final_position_error_m"]), FLOOR_M) for r in rows]
    ax.bar(range(len(rows)), values, color=[STATUS_COLORS.get(r["status"], "grey") for r in rows])
    ax.set_yscale("log")
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels(labels, rotation=70, fontsize=6)
    ax.set_ylabel("final $|e_p|$ (m)")
    ax.set_title("Robustness: one plant option varied at a time (colour: status)")
    handles = [Rectangle((0, 0), 1, 1, color=c, label=s) for s, c in STATUS_COLORS.items()]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return ax


def robustness_figure(rows: Sequence[Mapping[str, Any]]) -> Figure:
    """The figure ``tetherbar robustness`` writes (``robustness.png``)."""
    fig = Figure(figsize=(PAGE_WIDTH_IN, 3.8), layout="constrained")
    plot_robustness(rows, fig.add_subplot())
    return fig
