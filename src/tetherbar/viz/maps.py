"""Maps of a sweep: each run's outcome over two of its axes (the tension-positivity map).

Drawing only: the outcomes and the rows chosen come from :mod:`tetherbar.analysis.maps`;
nothing here simulates. Each function takes an optional ``ax`` and returns what it drew on, in
the manner of python-control's ``*_plot``; :func:`sweep_figure` is what ``tetherbar sweep``
writes as ``map.png`` (through :func:`tetherbar.viz.style.save_figure`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ..analysis.maps import (
    OUTCOMES,
    POSITION_TOL_M,
    THETA_TOL_DEG,
    Row,
    axis_label,
    column_name,
    grid_cells,
    outcome,
    select_rows,
)
from .style import PAGE_WIDTH_IN, new_axes

__all__ = ["OUTCOME_COLORS", "outcome_map", "quantity_map", "sweep_figure"]

#: Colour of each outcome (:data:`tetherbar.analysis.maps.OUTCOMES`).
OUTCOME_COLORS = {
    "converged": "#2ca02c",
    "taut, not converged": "#b5d99c",
    "CABLE_SLACK": "#d62728",
    "THROTTLE_UNDEFINED": "#ff7f0e",
    "ILL_POSED": "#9467bd",
    "failure": "#7f7f7f",
}


def _start(
    ax: Axes | None, rows: Sequence[Row], x: str, y: str, where: Mapping[str, float] | None
) -> tuple[Axes, str, str, list[Row]]:
    """The axes (a new figure's if None), the two columns and the rows to draw."""
    ax = new_axes() if ax is None else ax
    return ax, column_name(x), column_name(y), select_rows(rows, x, y, where)


def outcome_map(
    rows: Sequence[Row],
    x: str,
    y: str,
    *,
    ax: Axes | None = None,
    where: Mapping[str, float] | None = None,
    position_tol_m: float = POSITION_TOL_M,
    theta_tol_deg: float = THETA_TOL_DEG,
    title: str | None = None,
) -> Axes:
    """Each run's :func:`outcome` over axes ``x`` and ``y``, as colored cells (a grid) or dots.

    Parameters
    ----------
    rows : sequence of mapping
        A sweep's rows (:func:`tetherbar.sweeps.read_rows`).
    x, y : str
        Axis names or columns (``attitude_error_deg``, ``gains.kp``...).
    ax : matplotlib Axes, optional
        Drawn on a new figure's axes if not given.
    where : mapping, optional
        Values of the other axes, when the sweep has more than two.
    position_tol_m, theta_tol_deg : float
        What "converged" means at ``t_final``.
    title : str, optional

    Returns
    -------
    matplotlib Axes
    """
    ax, xs, ys, chosen = _start(ax, rows, x, y, where)
    names = [outcome(r, position_tol_m, theta_tol_deg) for r in chosen]
    index = {name: i for i, name in enumerate(OUTCOMES)}
    cmap = ListedColormap([OUTCOME_COLORS[o] for o in OUTCOMES])
    norm = BoundaryNorm(np.arange(len(OUTCOMES) + 1) - 0.5, cmap.N)
    grid = grid_cells(chosen, xs, ys)
    if grid is not None:
        xe, ye, cells = grid
        xv, yv = np.unique([r[xs] for r in chosen]), np.unique([r[ys] for r in chosen])
        codes = np.array(
            [[index[outcome(cells[(a, b)], position_tol_m, theta_tol_deg)] for a in xv]
             for b in yv]
        )  # fmt: skip
        ax.pcolormesh(xe, ye, codes, cmap=cmap, norm=norm, edgecolors="white", linewidth=0.3)
    else:
        ax.scatter(
            [r[xs] for r in chosen], [r[ys] for r in chosen], c=[index[n] for n in names],
            cmap=cmap, norm=norm, s=18, edgecolors="none",
        )  # fmt: skip
    counts = Counter(names)
    handles = [
        Patch(facecolor=OUTCOME_COLORS[o], label=f"{o} ({counts[o]})")
        for o in OUTCOMES
        if counts[o]
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small",
              frameon=False)  # fmt: skip
    ax.set_xlabel(axis_label(xs))
    ax.set_ylabel(axis_label(ys))
    ax.set_title(title or f"outcome of {len(chosen)} runs")
    return ax


def quantity_map(
    rows: Sequence[Row],
    x: str,
    y: str,
    column: str = "min_tension_N",
    *,
    ax: Axes | None = None,
    where: Mapping[str, float] | None = None,
    cmap: str = "viridis",
    title: str | None = None,
) -> Axes:
    """A row quantity (default: the minimum tension over the run) over axes ``x`` and ``y``.

    Runs that left the domain are marked with a black ``x`` (their minimum is taken up to the
    event, and is negative for a run that starts with a slack cable); missing values are left
    blank. Parameters as for :func:`outcome_map`.

    Returns
    -------
    matplotlib Axes
    """
    ax, xs, ys, chosen = _start(ax, rows, x, y, where)
    if chosen and column not in chosen[0]:
        raise ValueError(f"{column!r} is not a column of these rows")

    def value(r: Row) -> float:
        v = r.get(column)
        return float("nan") if v is None else float(v)

    grid = grid_cells(chosen, xs, ys)
    if grid is not None:
        xe, ye, cells = grid
        xv, yv = np.unique([r[xs] for r in chosen]), np.unique([r[ys] for r in chosen])
        z = np.ma.masked_invalid([[value(cells[(a, b)]) for a in xv] for b in yv])
        mesh: Any = ax.pcolormesh(xe, ye, z, cmap=cmap, shading="flat")
    else:
        mesh = ax.scatter([r[xs] for r in chosen], [r[ys] for r in chosen],
                          c=[value(r) for r in chosen], cmap=cmap, s=18)  # fmt: skip
    bad = [r for r in chosen if r.get("status") != "SUCCESS"]
    if bad:
        ax.scatter([r[xs] for r in bad], [r[ys] for r in bad], marker="x", s=14, c="black",
                   linewidths=0.8)  # fmt: skip
    ax.figure.colorbar(mesh, ax=ax, label=axis_label(column))
    ax.set_xlabel(axis_label(xs))
    ax.set_ylabel(axis_label(ys))
    note = "\n(x: left the domain)" if bad else ""
    ax.set_title((title or axis_label(column)) + note)
    return ax


def sweep_figure(
    rows: Sequence[Row],
    x: str,
    y: str,
    *,
    where: Mapping[str, float] | None = None,
    position_tol_m: float = POSITION_TOL_M,
    theta_tol_deg: float = THETA_TOL_DEG,
    title: str | None = None,
) -> Figure:
    """The outcome map and the minimum-tension map side by side (what ``tetherbar sweep``
    writes as ``map.png``)."""
    fig = Figure(figsize=(PAGE_WIDTH_IN, 3.0), layout="constrained")
    a, b = fig.subplots(1, 2)
    outcome_map(rows, x, y, ax=a, where=where, position_tol_m=position_tol_m,
                theta_tol_deg=theta_tol_deg)  # fmt: skip
    quantity_map(rows, x, y, "min_tension_N", ax=b, where=where,
                 title="minimum tension over the run")  # fmt: skip
    if title:
        fig.suptitle(title)
    return fig
