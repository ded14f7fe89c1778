"""The Fig. 4 panels of several runs side by side: one column per run, on the same scales.

``tetherbar reproduce`` draws paper mode (with the authors' stored run overlaid) on the left and
exact mode on the right. Drawing only: the runs are given.

Examples
--------
>>> import tempfile, tetherbar as tb
>>> s = tb.paper.setup("paper", t_final=0.2)
>>> res = tb.simulate(s.params, tb.Controller(s.params, s.gains, s.reference, mode="paper"),
...                   s.zbar0, s.t_final)
>>> files = fig4_side_by_side({"paper mode": res, "again": res}, tempfile.mkdtemp(),
...                           panels=["fig4_c_position_error"], overview=False)
>>> [f.name for f in files]
['fig4_c_position_error.png']
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Unpack

from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..params import SystemParams
from ..sim.result import SimulationResult
from . import figures
from .figures import (
    PANELS,
    SERIES_SIZE_IN,
    TRAJECTORY_SIZE_IN,
    Authors,
    Overlay,
    clip_like_authors,
)
from .style import DEFAULT_DPI, save_figure, style
from .trajectory import figure_3d

__all__ = ["draw_side_by_side", "fig4_side_by_side", "side_by_side_figure", "side_by_side_overview"]

_TRAJECTORY = figures.TRAJECTORY_PANELS
#: Panels on which the authors' stored run is overlaid (their rows have the authors' columns).
_WITH_AUTHORS = tuple(fn for stem, fn, _ in PANELS
                      if getattr(figures.SERIES_BY_STEM.get(stem), "authors", None))  # fmt: skip


def draw_side_by_side(
    fn: Any,
    axes: Sequence[Axes],
    results: Mapping[str, SimulationResult],
    *,
    authors: Authors | None = None,
    params: SystemParams | None = None,
    share_y: bool = True,
) -> None:
    """Draw panel ``fn`` of each run into its own axes; the authors' run on the first.

    2-D panels get a common y range (``share_y``), so that the columns compare at a glance;
    panel (g) is drawn on the authors' range (their plot clipped the first samples' peaks),
    with a note giving each run's peak.
    """
    if len(axes) != len(results):
        raise ValueError(f"need one axes per run: {len(axes)} axes for {len(results)} runs")
    for k, ((label, res), ax) in enumerate(zip(results.items(), axes, strict=True)):
        kwargs: dict[str, Any] = {"label": label, "authors": authors if k == 0 else None}
        if fn in _TRAJECTORY:
            kwargs.update(params=params, snapshots=6)
        fn(res, ax, **kwargs)
        if fn is figures.plot_angular_velocities and authors is not None:
            clip_like_authors(ax, {label: res}, authors)
        with_authors = k == 0 and authors is not None and fn in _WITH_AUTHORS
        # the run on a line of its own: a column is too narrow for both
        ax.set_title(f"{ax.get_title()}\n{label}" + (" and the authors'" if with_authors else ""))
    if share_y and fn not in _TRAJECTORY and len(axes) > 1:
        lows, highs = zip(*(ax.get_ylim() for ax in axes), strict=True)
        for ax in axes:
            ax.set_ylim(min(lows), max(highs))


def fig4_side_by_side(
    results: Mapping[str, SimulationResult],
    out_dir: str | Path,
    *,
    authors: Authors | None = None,
    params: SystemParams | None = None,
    panels: Sequence[str] | None = None,
    overview: bool = True,
    fmt: str | Sequence[str] = ("png",),
    dpi: int = DEFAULT_DPI,
) -> list[Path]:
    """Write each Fig. 4 panel with the runs side by side, and an overview of them all.

    Parameters
    ----------
    results : dict of str to SimulationResult
        Runs by label, one column each, left to right.
    out_dir : str or Path
        Created if missing.
    authors : dict, optional
        ``tb.paper.load_authors_run()``, overlaid on the first column.
    params : SystemParams, optional
        For the attachment points in the trajectory panels.
    panels : sequence of str, optional
        Stems of :data:`~tetherbar.viz.figures.PANELS` to draw (default: all).
    overview : bool
        Also write ``fig4_overview.<fmt>``: every panel, one row each.
    fmt : str or sequence of str
        Some of ``"png"``, ``"pdf"``, ``"svg"``.
    dpi : int
        Resolution of the PNG files.

    Returns
    -------
    list of Path
        ``<stem>.<fmt>`` for each panel, then ``fig4_overview.<fmt>``.
    """
    if not results:
        raise ValueError("fig4_side_by_side needs at least one result, got an empty mapping")
    chosen = [p for p in PANELS if panels is None or p[0] in panels]
    unknown = set(panels or ()) - {p[0] for p in PANELS}
    if unknown:
        raise ValueError(f"unknown panels {sorted(unknown)}; known: {[p[0] for p in PANELS]}")
    out = Path(out_dir)
    written: list[Path] = []
    with style():
        for stem, fn, _ in chosen:
            fig = side_by_side_figure(fn, results, authors=authors, params=params)
            written += save_figure(fig, out / stem, fmt, dpi)
        if overview and chosen:
            fig = side_by_side_overview([fn for _, fn, _ in chosen], results, authors=authors,
                                        params=params)  # fmt: skip
            written += save_figure(fig, out / "fig4_overview", fmt, dpi)
    return written


def side_by_side_figure(
    fn: Any, results: Mapping[str, SimulationResult], **overlay: Unpack[Overlay]
) -> Figure:
    """Panel ``fn`` of :data:`~tetherbar.viz.figures.PANELS`, one column per run."""
    cols = len(results)
    w, h = TRAJECTORY_SIZE_IN if fn in _TRAJECTORY else SERIES_SIZE_IN
    # the trajectories a column wide per run; the other panels a page wide for two runs
    width = w * cols if fn in _TRAJECTORY else w * max(1.0, cols / 2)
    if fn is figures.plot_trajectory:
        fig, axes = figure_3d((width, h), cols)
    else:
        fig = Figure(figsize=(width, h), layout="constrained")
        axes = [fig.add_subplot(1, cols, k + 1) for k in range(cols)]
    draw_side_by_side(fn, axes, results, **overlay)
    return fig


def side_by_side_overview(
    fns: Sequence[Any], results: Mapping[str, SimulationResult], **overlay: Unpack[Overlay]
) -> Figure:
    """The panels ``fns``, one row each, one column per run."""
    cols = len(results)
    heights = [1.5 if fn is figures.plot_trajectory else 1.0 for fn in fns]
    fig = Figure(figsize=(5.5 * cols, 3.0 * sum(heights)), layout="constrained")
    grid = fig.add_gridspec(len(fns), cols, height_ratios=heights)
    for row, fn in enumerate(fns):
        is_3d = fn is figures.plot_trajectory
        axes = [fig.add_subplot(grid[row, k], projection="3d" if is_3d else None)
                for k in range(cols)]  # fmt: skip
        draw_side_by_side(fn, axes, results, **overlay)
    fig.suptitle("Fig. 4, side by side: " + ", ".join(results))
    return fig
