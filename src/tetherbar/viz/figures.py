"""The panels of the paper's Fig. 4, drawn from a :class:`~tetherbar.SimulationResult`.

Every ``plot_*`` function takes a result (and optionally an ``ax`` to draw into), draws, and
returns the axes; none simulates. Calling a function again on the same axes overlays another
run: each quantity keeps its colour, each run gets its own line style (the authors' stored run,
passed as ``authors=tb.paper.load_authors_run()``, is always dashed), and the legend lists
both. :func:`fig4` writes every panel, and an overview of all of them, to files.

The time-series panels are rows of one table, :data:`SERIES_PANELS` (file stem, title, y label
with its unit, the function of the result that gives the data, the legend, the authors'
columns); :func:`draw_panel` draws any row. Panels, lettered as in the paper's Fig. 4:

- (a) :func:`plot_trajectory`: bar, vehicles and reference in 3-D, with snapshots;
- (b) :func:`plot_trajectory_top`: the same seen from above;
- (c) :func:`plot_position_error`: ``e_p = p - p*``, m;
- (d) :func:`plot_attitude_error`: ``theta``, ``gamma_1``, ``gamma_2``, deg;
- (e) :func:`plot_vehicle_forces`: ``u_i = U_i r_i``, N;
- (f) :func:`plot_throttles`: ``U_1``, ``U_2``, N;
- (g) :func:`plot_angular_velocities`: ``omega_r1``, ``omega_r2``, rad/s;
- (h) :func:`plot_tensions`: ``T_1``, ``T_2``, N;
- :func:`plot_lyapunov`: ``V_1 .. V_4``, log scale;
- :func:`plot_margins`: distances to the edges of the model's and the law's domain.

The figures are written by :func:`tetherbar.viz.style.save_figure` in the house style
(:func:`tetherbar.viz.style.style`): PNG, PDF or SVG.

Examples
--------
>>> from matplotlib.figure import Figure
>>> import tetherbar as tb
>>> from tetherbar.viz import plot_position_error
>>> s = tb.paper.setup("paper")
>>> ctrl = tb.Controller(s.params, s.gains, s.reference, mode=s.mode)
>>> res = tb.simulate(s.params, ctrl, s.zbar0, 0.2)
>>> ax = plot_position_error(res, Figure().add_subplot(), authors=tb.paper.load_authors_run(),
...                          label="paper mode")
>>> ax.get_ylabel(), len(ax.get_lines())  # x, y, z of the run and of the authors' run
('position error (m)', 6)
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypedDict, Unpack

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..params import SystemParams
from ..sim.result import SimulationResult
from .legend import AUTHORS_LABEL, AUTHORS_STYLE, RUN_STYLES, legend, next_style, run_label
from .style import COLUMN_WIDTH_IN, DEFAULT_DPI, PAGE_WIDTH_IN, new_axes, save_figure, style
from .trajectory import figure_3d, plot_trajectory, plot_trajectory_top

__all__ = [
    "PANELS",
    "Overlay",
    "RUN_STYLES",
    "RunOptions",
    "SERIES_BY_STEM",
    "SERIES_PANELS",
    "SeriesPanel",
    "draw_panel",
    "fig4",
    "overview_figure",
    "panel_figure",
    "plot_angular_velocities",
    "plot_attitude_error",
    "plot_lyapunov",
    "plot_margins",
    "plot_position_error",
    "plot_tensions",
    "plot_throttles",
    "plot_trajectory",
    "plot_trajectory_top",
    "plot_vehicle_forces",
]

Authors = Mapping[str, NDArray[np.float64]]
Array = NDArray[np.float64]
OptAxes = Axes | None
TIME_LABEL = "time (s)"

# The right-hand axes of plot_margins, so that an overlay reuses it.
_TWINS: weakref.WeakKeyDictionary[Axes, Axes] = weakref.WeakKeyDictionary()


class Overlay(TypedDict, total=False):
    """What a whole figure of runs may add: the authors' run and the system's parameters."""

    #: ``tb.paper.load_authors_run()``, overlaid dashed on the first run's panels.
    authors: Authors | None
    #: For the attachment points in the trajectory panels (default: the paper's).
    params: SystemParams | None


class RunOptions(TypedDict, total=False):
    """Keyword arguments of every time-series panel function."""

    #: ``tb.paper.load_authors_run()``: its columns of the panel overlaid dashed.
    authors: Authors | None
    #: Name of the run in the legend.
    label: str | None
    #: Line style of this run; default: the next of :data:`RUN_STYLES` for this axes.
    linestyle: Any | None


def _require(result: SimulationResult, name: str) -> Array:
    value = getattr(result, name)
    if value is None:
        raise ValueError(
            f"result.{name} is None: this panel needs a run of the underactuated vehicles "
            "(tb.simulate), not of the fully actuated loop (tb.simulate_fully_actuated)"
        )
    out: Array = np.asarray(value, dtype=float)
    return out


def _attitude(r: SimulationResult) -> Array:
    out: Array = np.degrees(np.column_stack([r.theta, _require(r, "gamma")]))
    return out


def _omega_r(r: SimulationResult) -> Array:
    return _require(r, "omega_r").reshape(len(r.t), 6)


def _float(name: str) -> Callable[[SimulationResult], Array]:
    def get(r: SimulationResult) -> Array:
        return _require(r, name)

    return get


@dataclass(frozen=True)
class SeriesPanel:
    """One row of :data:`SERIES_PANELS`: a panel of quantities against time."""

    #: File stem of the panel's figure (``fig4_c_position_error``).
    stem: str
    title: str
    #: y label with its unit.
    ylabel: str
    #: The panel's data from a result, shape (N, len(legend)).
    data: Callable[[SimulationResult], Array]
    #: Names of the columns (colour ``C0``, ``C1``, ... in order).
    legend: tuple[str, ...]
    #: Columns of the authors' stored run with the same quantities, or None.
    authors: tuple[str, ...] | None = None
    log: bool = False


_XYZ = ("x", "y", "z")

#: The time-series panels of Fig. 4, in the paper's order, then the Lyapunov functions.
SERIES_PANELS: tuple[SeriesPanel, ...] = (
    SeriesPanel("fig4_c_position_error", "(c) Bar position error $e_p = p - p^*$",
                "position error (m)", _float("e_p"), _XYZ, ("ex_m", "ey_m", "ez_m")),
    SeriesPanel("fig4_d_attitude_error", "(d) Bar and vehicle attitude errors", "angle (deg)",
                _attitude, ("θ", "γ1", "γ2"), ("theta_deg", "gamma1_deg", "gamma2_deg")),
    SeriesPanel("fig4_e_vehicle_forces", "(e) Vehicle forces $u_i = U_i r_i$", "force (N)",
                _float("u"), tuple(f"u{i} {c}" for i in (1, 2) for c in _XYZ)),
    SeriesPanel("fig4_f_throttles", "(f) Vehicle throttles $U_i$", "thrust (N)", _float("U"),
                ("U1", "U2"), ("U1_N", "U2_N")),
    SeriesPanel("fig4_g_angular_velocities", "(g) Vehicle angular velocities $\\omega_{ri}$",
                "angular velocity (rad/s)", _omega_r,
                tuple(f"ω{i} {c}" for i in (1, 2) for c in _XYZ),
                ("wr1x", "wr1y", "wr1z", "wr2x", "wr2y", "wr2z")),
    SeriesPanel("fig4_h_tensions", "(h) Cable tensions $T_i$", "tension (N)",
                _float("tensions"), ("T1", "T2"), ("T1_N", "T2_N")),
    SeriesPanel("fig4_lyapunov", "Lyapunov functions of the steps", "V (dimensionless)",
                _float("V"), ("V1", "V2", "V3", "V4"), log=True),
)  # fmt: skip
#: The rows of :data:`SERIES_PANELS` by file stem.
SERIES_BY_STEM = {row.stem: row for row in SERIES_PANELS}


def draw_panel(
    row: SeriesPanel, result: SimulationResult, ax: Axes | None = None, **run: Unpack[RunOptions]
) -> Axes:
    """Draw the panel ``row`` of :data:`SERIES_PANELS` for ``result``; the axes.

    One line per column (colour = quantity, line style = run: ``run`` takes the keywords of
    :class:`RunOptions`), then the authors' columns dashed when ``authors`` is given and the
    row has them. NaN in the authors' run marks samples their plots clipped: gaps.
    """
    ax = new_axes() if ax is None else ax
    values = row.data(result)
    names = row.legend[: values.shape[1]]
    linestyle = next_style(ax, run.get("linestyle"))
    for k, name in enumerate(names):
        ax.plot(result.t, values[:, k], color=f"C{k}", linestyle=linestyle, gid=name,
                label=run_label(run.get("label")))  # fmt: skip
    authors = run.get("authors")
    if authors is not None and row.authors is not None:
        ta = np.asarray(authors["t_s"], dtype=float)
        for k, (name, col) in enumerate(zip(names, row.authors, strict=True)):
            ax.plot(ta, np.asarray(authors[col], dtype=float), color=f"C{k}",
                    linestyle=AUTHORS_STYLE, lw=0.9, gid=name, label=AUTHORS_LABEL)  # fmt: skip
    if row.log:
        ax.set_yscale("log")
    ax.set_title(row.title)
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(row.ylabel)
    ax.grid(True, alpha=0.3)
    legend(ax)
    return ax


# --- the panels, one public function each -----------------------------------------------------
# RunOptions: authors, label, linestyle (see draw_panel).


def plot_position_error(
    result: SimulationResult, ax: OptAxes = None, **run: Unpack[RunOptions]
) -> Axes:
    """Fig. 4(c): the bar's position error ``e_p = p - p*`` (x, y, z), m.

    ``authors`` (``tb.paper.load_authors_run()``) overlays its ``ex_m, ey_m, ez_m`` dashed;
    ``label`` names the run, ``linestyle`` sets its style (:class:`RunOptions`).
    """
    return draw_panel(SERIES_BY_STEM["fig4_c_position_error"], result, ax, **run)


def plot_attitude_error(
    result: SimulationResult, ax: OptAxes = None, **run: Unpack[RunOptions]
) -> Axes:
    """Fig. 4(d): the bar's attitude error ``theta`` and the vehicles' ``gamma_1, gamma_2``, deg.

    ``gamma_i`` is measured against the equilibrium thrust directions (theory §8).
    """
    return draw_panel(SERIES_BY_STEM["fig4_d_attitude_error"], result, ax, **run)


def plot_vehicle_forces(
    result: SimulationResult, ax: OptAxes = None, **run: Unpack[RunOptions]
) -> Axes:
    """Fig. 4(e): the forces the vehicles apply, ``u_i = U_i r_i`` (6 components), N.

    The paper's panel (e) shows the desired forces ``ucl``; the authors' stored run has no
    forces, so ``authors`` draws nothing here.
    """
    return draw_panel(SERIES_BY_STEM["fig4_e_vehicle_forces"], result, ax, **run)


def plot_throttles(result: SimulationResult, ax: OptAxes = None, **run: Unpack[RunOptions]) -> Axes:
    """Fig. 4(f): the vehicles' throttles ``U_1, U_2``, N."""
    return draw_panel(SERIES_BY_STEM["fig4_f_throttles"], result, ax, **run)


def plot_angular_velocities(
    result: SimulationResult, ax: OptAxes = None, **run: Unpack[RunOptions]
) -> Axes:
    """Fig. 4(g): the vehicles' angular velocity inputs ``omega_r1, omega_r2``, rad/s."""
    return draw_panel(SERIES_BY_STEM["fig4_g_angular_velocities"], result, ax, **run)


def plot_tensions(result: SimulationResult, ax: OptAxes = None, **run: Unpack[RunOptions]) -> Axes:
    """Fig. 4(h): the cable tensions ``T_1, T_2``, N (positive: the cables are taut)."""
    return draw_panel(SERIES_BY_STEM["fig4_h_tensions"], result, ax, **run)


def plot_lyapunov(result: SimulationResult, ax: OptAxes = None, **run: Unpack[RunOptions]) -> Axes:
    """The Lyapunov functions ``V_1 .. V_4`` of the four steps (``V_1 .. V_3`` for the fully
    actuated loop), log scale; ``V_4`` bounds the whole closed loop's error."""
    return draw_panel(SERIES_BY_STEM["fig4_lyapunov"], result, ax, **run)


def plot_margins(
    result: SimulationResult,
    ax: Axes | None = None,
    *,
    authors: Authors | None = None,
    label: str | None = None,
    linestyle: Any | None = None,
) -> Axes:
    """How far the run stays from the edges of its domain (every edge is at 0).

    Left axis, N: the smaller tension ``min_i T_i`` (a cable goes slack at 0) and the smaller
    desired cable force ``min_i |T_icl|`` (the law is ill-posed at 0). Right axis: the smaller
    ``n_i . r_i`` (the throttle law is undefined at 0); omitted for the fully actuated loop.
    Returns the left axes.
    """
    del authors
    ax = new_axes() if ax is None else ax
    style_ = next_style(ax, linestyle)
    run = run_label(label)
    ax.plot(result.t, np.min(result.tensions, axis=1), color="C0", linestyle=style_,
            gid="min T_i (N)", label=run)  # fmt: skip
    ax.plot(result.t, np.min(result.T_cl_norm, axis=1), color="C1", linestyle=style_, lw=1.0,
            gid="min |T_icl| (N)", label=run)  # fmt: skip
    extra: list[Axes] = []
    if result.n_dot_r is not None:
        if ax not in _TWINS:
            _TWINS[ax] = ax.twinx()
        right = _TWINS[ax]
        right.plot(result.t, np.min(result.n_dot_r, axis=1), color="C2", linestyle=style_,
                   gid="min n_i·r_i (right)", label=run)  # fmt: skip
        right.set_ylabel("$n_i \\cdot r_i$ (dimensionless)")
        extra.append(right)
    ax.set_title("Domain margins (each edge at 0)")
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("force (N)")
    ax.grid(True, alpha=0.3)
    legend(ax, extra=extra, host=extra[0] if extra else ax)
    if extra:
        # right of the twin's tick labels, so that the legend covers no label
        lg = extra[0].get_legend()
        if lg is not None:
            lg.set_bbox_to_anchor((1.14, 1.0))
    return ax


# --- the whole figure -------------------------------------------------------------------------

#: File stem, plotting function and whether it needs a 3-D axes, in the order of the overview.
PANELS: tuple[tuple[str, Any, bool], ...] = (
    ("fig4_a_trajectory", plot_trajectory, True),
    ("fig4_b_trajectory_top", plot_trajectory_top, False),
    ("fig4_c_position_error", plot_position_error, False),
    ("fig4_d_attitude_error", plot_attitude_error, False),
    ("fig4_e_vehicle_forces", plot_vehicle_forces, False),
    ("fig4_f_throttles", plot_throttles, False),
    ("fig4_g_angular_velocities", plot_angular_velocities, False),
    ("fig4_h_tensions", plot_tensions, False),
    ("fig4_lyapunov", plot_lyapunov, False),
    ("fig4_margins", plot_margins, False),
)
TRAJECTORY_PANELS = (plot_trajectory, plot_trajectory_top)
#: Sizes of one panel's figure, inches: the trajectories a column wide, the others a page wide.
TRAJECTORY_SIZE_IN = (COLUMN_WIDTH_IN, 3.9)
SERIES_SIZE_IN = (PAGE_WIDTH_IN, 2.8)


def clip_like_authors(ax: Axes, results: Mapping[str, SimulationResult], authors: Authors) -> None:
    """Panel (g) on the authors' range: their plot clipped the first samples' peaks (stored as
    ``nan``), which would otherwise flatten the rest. The note says what is off the chart."""
    cols = SERIES_BY_STEM["fig4_g_angular_velocities"].authors or ()
    theirs = np.concatenate([np.asarray(authors[c], dtype=float) for c in cols])
    theirs = theirs[np.isfinite(theirs)]
    # Largest |omega_r| of each run, and when.
    peaks = {
        label: (float(w.max()), float(r.t[int(np.argmax(w))]))
        for label, r in results.items()
        if r.omega_r is not None and len(r.t)
        for w in [np.abs(np.asarray(r.omega_r)).max(axis=(1, 2))]
    }
    if theirs.size == 0 or not peaks:
        return
    limit = 1.15 * float(np.max(np.abs(theirs)))
    label, (peak, when) = max(peaks.items(), key=lambda item: item[1][0])
    if peak <= limit:
        return
    ax.set_ylim(-limit, limit)
    ax.text(0.99, 0.02, f"clipped to the authors' range;\npeak {peak:.3g} rad/s "
            f"({label}, t = {when:.2f} s)", transform=ax.transAxes, ha="right",
            va="bottom", fontsize="small", color="0.3")  # fmt: skip


def draw_runs(
    fn: Any,
    ax: Axes,
    results: Mapping[str, SimulationResult],
    authors: Authors | None,
    params: SystemParams | None,
) -> None:
    """Panel ``fn`` of every run overlaid on ``ax``; the authors' run with the first."""
    for k, (label, res) in enumerate(results.items()):
        kwargs: dict[str, Any] = {"label": label, "authors": authors if k == 0 else None}
        if fn in TRAJECTORY_PANELS:
            # Snapshots of the first run only: more would hide the paths.
            kwargs.update(params=params, snapshots=6 if k == 0 else 0)
        fn(res, ax, **kwargs)
    if fn is plot_angular_velocities and authors is not None:
        clip_like_authors(ax, results, authors)


def fig4(
    results: Mapping[str, SimulationResult],
    out_dir: str | Path,
    *,
    authors: Authors | None = None,
    params: SystemParams | None = None,
    fmt: str | Sequence[str] = ("png",),
    dpi: int = DEFAULT_DPI,
) -> list[Path]:
    """Write the panels of Fig. 4, every run overlaid, and an overview of them all.

    Parameters
    ----------
    results : dict of str to SimulationResult
        Runs by legend label, e.g. ``{"paper mode": ..., "exact mode": ...}``; the first gets
        the solid line style, the authors' overlay and the trajectory snapshots.
    out_dir : str or Path
        Created if missing.
    authors : dict, optional
        ``tb.paper.load_authors_run()``, overlaid dashed on panels (c), (d), (f), (g), (h);
        panel (g) is then drawn on the authors' range, as theirs was (the first samples' peaks
        are off the chart and a note gives the largest).
    params : SystemParams, optional
        For the attachment points in the trajectory panels (default: the paper's).
    fmt : str or sequence of str
        Some of ``"png"``, ``"pdf"``, ``"svg"``.
    dpi : int
        Resolution of the PNG files.

    Returns
    -------
    list of Path
        The files written: ``fig4_a_trajectory.<fmt>``, ..., ``fig4_h_tensions.<fmt>``,
        ``fig4_lyapunov.<fmt>``, ``fig4_margins.<fmt>``, then ``fig4_overview.<fmt>``.
    """
    if not results:
        raise ValueError("fig4 needs at least one result, got an empty mapping")
    out = Path(out_dir)
    written: list[Path] = []
    with style():
        for stem, fn, _ in PANELS:
            fig = panel_figure(fn, results, authors=authors, params=params)
            written += save_figure(fig, out / stem, fmt, dpi)
        fig = overview_figure(results, authors=authors, params=params)
        written += save_figure(fig, out / "fig4_overview", fmt, dpi)
    return written


def panel_figure(
    fn: Any, results: Mapping[str, SimulationResult], **overlay: Unpack[Overlay]
) -> Figure:
    """One panel of :data:`PANELS` (its function ``fn``), every run overlaid, as a figure.

    The trajectories are a column wide (:data:`TRAJECTORY_SIZE_IN`), the other panels a page
    wide (:data:`SERIES_SIZE_IN`). A :class:`~matplotlib.figure.Figure`, not pyplot: nothing
    global is created or left open.
    """
    if fn is plot_trajectory:
        fig, (ax,) = figure_3d(TRAJECTORY_SIZE_IN)
    else:
        size = TRAJECTORY_SIZE_IN if fn in TRAJECTORY_PANELS else SERIES_SIZE_IN
        fig = Figure(figsize=size, layout="constrained")
        ax = fig.add_subplot()
    draw_runs(fn, ax, results, overlay.get("authors"), overlay.get("params"))
    return fig


def overview_figure(results: Mapping[str, SimulationResult], **overlay: Unpack[Overlay]) -> Figure:
    """Every panel of :data:`PANELS` in one figure (``fig4_overview``)."""
    fig = Figure(figsize=(15.0, 16.0), layout="constrained")
    grid = fig.add_gridspec(4, 3, height_ratios=(1.5, 1.0, 1.0, 1.0))
    cells = [grid[0, 0:2], grid[0, 2], grid[1, 0], grid[1, 1], grid[1, 2], grid[2, 0],
             grid[2, 1], grid[2, 2], grid[3, 0], grid[3, 1:3]]  # fmt: skip
    for cell, (_, fn, is_3d) in zip(cells, PANELS, strict=True):
        ax = fig.add_subplot(cell, projection="3d" if is_3d else None)
        draw_runs(fn, ax, results, overlay.get("authors"), overlay.get("params"))
    theirs = f" and the {AUTHORS_LABEL}' run" if overlay.get("authors") is not None else ""
    fig.suptitle("Fig. 4: " + ", ".join(results) + theirs)
    return fig
