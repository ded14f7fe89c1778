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
    CERTIFICATE_CLASSES,
    OUTCOMES,
    POSITION_TOL_M,
    THETA_TOL_DEG,
    Row,
    axis_label,
    certificate_class,
    column_name,
    grid_cells,
    has_certificate,
    outcome,
    select_rows,
)
from .style import PAGE_WIDTH_IN, new_axes

__all__ = [
    "CERTIFICATE_COLORS",
    "OUTCOME_COLORS",
    "certificate_map",
    "outcome_map",
    "quantity_map",
    "sweep_figure",
]

#: Colour of each outcome (:data:`tetherbar.analysis.maps.OUTCOMES`).
OUTCOME_COLORS = {
    "converged": "#2ca02c",
    "taut, not converged": "#b5d99c",
    "CABLE_SLACK": "#d62728",
    "THROTTLE_UNDEFINED": "#ff7f0e",
    "ILL_POSED": "#9467bd",
    "failure": "#7f7f7f",
}

#: Colour of each certificate class (:data:`tetherbar.analysis.maps.CERTIFICATE_CLASSES`).
CERTIFICATE_COLORS = {
    "certified at t = 0": "#1f77b4",
    "certified after entry": "#9ecae1",
    "taut, never certified": "#fdd49e",
    "left the domain": "#d62728",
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
    _classes(ax, chosen, xs, ys, names, {o: OUTCOME_COLORS[o] for o in OUTCOMES})
    ax.set_title(title or f"outcome of {len(chosen)} runs")
    return ax


def _classes(
    ax: Axes,
    chosen: Sequence[Row],
    xs: str,
    ys: str,
    names: Sequence[str],
    colors: Mapping[str, str],
) -> None:
    """Draw each run's class (``names``, in the order of ``chosen``) as cells or dots, with a
    legend of the classes that occur and their counts."""
    order = list(colors)
    index = {name: i for i, name in enumerate(order)}
    cmap = ListedColormap([colors[o] for o in order])
    norm = BoundaryNorm(np.arange(len(order) + 1) - 0.5, cmap.N)
    grid = grid_cells(chosen, xs, ys)
    if grid is not None:
        xe, ye, _ = grid
        code = {(r[xs], r[ys]): index[n] for r, n in zip(chosen, names, strict=True)}
        xv, yv = np.unique([r[xs] for r in chosen]), np.unique([r[ys] for r in chosen])
        codes = np.array([[code[(a, b)] for a in xv] for b in yv])
        ax.pcolormesh(xe, ye, codes, cmap=cmap, norm=norm, edgecolors="white", linewidth=0.3)
    else:
        ax.scatter(
            [r[xs] for r in chosen], [r[ys] for r in chosen], c=[index[n] for n in names],
            cmap=cmap, norm=norm, s=18, edgecolors="none",
        )  # fmt: skip
    counts = Counter(names)
    handles = [Patch(facecolor=colors[o], label=f"{o} ({counts[o]})") for o in order if counts[o]]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small",
              frameon=False)  # fmt: skip
    ax.set_xlabel(axis_label(xs))
    ax.set_ylabel(axis_label(ys))


def certificate_map(
    rows: Sequence[Row],
    x: str,
    y: str,
    *,
    ax: Axes | None = None,
    where: Mapping[str, float] | None = None,
    title: str | None = None,
) -> Axes:
    """Each run's :func:`~tetherbar.analysis.maps.certificate_class` over axes ``x`` and
    ``y``: certified at t = 0, certified after entry, taut but never certified, left the
    domain (docs/certificate.md). The rows need the certificate's columns (a sweep with
    ``[simulation] certify = true``); a row without them (a run that raised) is left out.

    Parameters and return value as for :func:`outcome_map`.
    """
    ax, xs, ys, chosen = _start(ax, rows, x, y, where)
    if not has_certificate(chosen):
        raise ValueError(
            "these rows have no certificate columns (certified, entry_time_s): run the sweep "
            "with [simulation] certify = true"
        )
    kept = [r for r in chosen if certificate_class(r) is not None]
    names = [str(certificate_class(r)) for r in kept]
    _classes(ax, kept, xs, ys, names, {c: CERTIFICATE_COLORS[c] for c in CERTIFICATE_CLASSES})
    ax.set_title(title or "V4 sublevel-set certificate")
    return ax


def quantity_map(
    rows: Sequence[Row],
    x: str,
    y: str,
    column: str = "tension_min_N",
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
    writes as ``map.png``); with the certificate's columns, the certificate map
    (:func:`certificate_map`) between them."""
    certified = has_certificate(select_rows(rows, x, y, where))
    if certified:
        fig = Figure(figsize=(1.5 * PAGE_WIDTH_IN, 3.0), layout="constrained")
        a, c, b = fig.subplots(1, 3)
        certificate_map(rows, x, y, ax=c, where=where)
    else:
        fig = Figure(figsize=(PAGE_WIDTH_IN, 3.0), layout="constrained")
        a, b = fig.subplots(1, 2)
    outcome_map(rows, x, y, ax=a, where=where, position_tol_m=position_tol_m,
                theta_tol_deg=theta_tol_deg)  # fmt: skip
    quantity_map(rows, x, y, "tension_min_N", ax=b, where=where,
                 title="minimum tension over the run")  # fmt: skip
    if title:
        fig.suptitle(title)
    return fig
