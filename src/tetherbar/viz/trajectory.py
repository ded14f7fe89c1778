"""Fig. 4(a) and (b): the flight in 3-D and seen from above, with timed snapshots.

Drawing only: the result is given. A snapshot is the bar, both cables and both vehicles at one
sample, labelled with its time.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypedDict, Unpack

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from matplotlib.transforms import ScaledTranslation
from numpy.typing import NDArray

from .. import state
from ..params import SystemParams
from ..sim.result import SimulationResult
from .legend import legend, next_style, run_label
from .style import new_axes

__all__ = [
    "TrajectoryOptions",
    "figure_3d",
    "plot_trajectory",
    "plot_trajectory_top",
    "snapshot_indices",
]

#: The smallest span of an axis of the 3-D view, as a share of the largest: a flight that
#: hardly moves along one axis still gets a box that can be read.
MIN_SPAN_SHARE = 0.3

Array = NDArray[np.float64]


class TrajectoryOptions(TypedDict, total=False):
    """Keyword arguments of :func:`plot_trajectory` and :func:`plot_trajectory_top`."""

    authors: Mapping[str, Array] | None
    label: str | None
    params: SystemParams | None
    snapshots: int
    linestyle: Any | None


# Colours of the trajectory panels: quantity -> colour.
_TRAJ = {"bar centre p": "C0", "vehicle 1": "C1", "vehicle 2": "C2", "reference p*": "0.55"}


def figure_3d(size_in: tuple[float, float], cols: int = 1) -> tuple[Figure, list[Axes]]:
    """A figure of ``cols`` 3-D axes side by side, laid out by hand: a layout engine does not
    see the labels of a 3-D axes, and would let them fall off the canvas. The bottom fifth is
    left for the legend."""
    fig = Figure(figsize=size_in)
    fig.subplots_adjust(left=0.0, right=0.9, bottom=0.2, top=0.93, wspace=0.15)
    axes = [fig.add_subplot(1, cols, k + 1, projection="3d") for k in range(cols)]
    return fig, axes


def snapshot_indices(n_samples: int, snapshots: int) -> NDArray[np.intp]:
    """``snapshots`` sample indices evenly spaced over ``n_samples`` (first and last included)."""
    if snapshots <= 0 or n_samples == 0:
        return np.zeros(0, dtype=np.intp)
    return np.unique(np.linspace(0, n_samples - 1, snapshots).round().astype(np.intp))


def _geometry(result: SimulationResult, params: SystemParams | None) -> dict[str, Array]:
    """Bar centre, vehicles, reference, and the points the cables hang from."""
    z = np.asarray(result.state, dtype=float)
    p, n = state.bar_position(z), state.bar_direction(z)
    p_veh = state.vehicle_positions(z)
    prm = SystemParams.paper() if params is None else params
    d1, d2 = prm.d1, prm.d2
    half = max(abs(d1), abs(d2)) + 0.05
    return {
        "p": p,
        "p1": p_veh[:, 0],
        "p2": p_veh[:, 1],
        "p_ref": p - np.asarray(result.e_p, dtype=float),  # p* = p - e_p, no re-evaluation
        "a1": p + d1 * n,
        "a2": p + d2 * n,
        "end_plus": p + half * n,
        "end_minus": p - half * n,
    }


def _draw_configuration(ax: Axes, g: Mapping[str, Array], k: int, t: float, dims: int) -> None:
    """One snapshot: the bar, both cables and both vehicles at sample ``k`` (time ``t``)."""

    def seg(a: Array, b: Array) -> list[Array]:
        return [np.array([a[k, j], b[k, j]]) for j in range(dims)]

    ax.plot(*seg(g["end_minus"], g["end_plus"]), color="k", lw=2.2, gid="bar (snapshots)",
            label="_snapshot")  # fmt: skip
    for i in (1, 2):
        ax.plot(*seg(g[f"p{i}"], g[f"a{i}"]), color="0.4", lw=0.7, gid="cables",
                label="_snapshot")  # fmt: skip
        ax.plot(*[g[f"p{i}"][k : k + 1, j] for j in range(dims)], color=_TRAJ[f"vehicle {i}"],
                marker="o", markersize=4, linestyle="None", gid=f"vehicle {i}",
                label="_snapshot")  # fmt: skip
    # The time beside the vehicle that flies higher, where it does not sit on the bar.
    top = max((1, 2), key=lambda i: g[f"p{i}"][k, 2])
    where = [float(g[f"p{top}"][k, j]) for j in range(dims)]
    target: Any = ax  # Axes.text takes (x, y), Axes3D.text (x, y, z)
    target.text(*where, f" {t:.3g} s", fontsize=6, color="0.2", ha="left", va="bottom",
            clip_on=True)  # fmt: skip


def _trajectory(ax: Axes, result: SimulationResult, options: TrajectoryOptions, dims: int) -> None:
    # the authors' stored run has no positions: options["authors"] draws nothing here
    g = _geometry(result, options.get("params"))
    linestyle = next_style(ax, options.get("linestyle"))
    label = options.get("label")
    snapshots = options.get("snapshots", 6)
    for name, key in (("reference p*", "p_ref"), ("bar centre p", "p"), ("vehicle 1", "p1"),
                      ("vehicle 2", "p2")):  # fmt: skip
        lw = 0.9 if key == "p_ref" else 1.2
        ax.plot(*[g[key][:, j] for j in range(dims)], color=_TRAJ[name], linestyle=linestyle,
                lw=lw, gid=name, label=run_label(label))  # fmt: skip
    for k in snapshot_indices(len(result.t), snapshots):
        _draw_configuration(ax, g, int(k), float(result.t[k]), dims)


def _equal_aspect_3d(ax: Any) -> None:
    """Limits and box aspect so that a metre is a metre along every axis (an axis spans at
    least :data:`MIN_SPAN_SHARE` of the largest span)."""
    pts = [np.asarray(line.get_data_3d(), dtype=float) for line in ax.get_lines()]
    if not pts:
        return
    xyz = np.concatenate(pts, axis=1)
    lo, hi = np.nanmin(xyz, axis=1), np.nanmax(xyz, axis=1)
    span = np.maximum(hi - lo, 0.1)
    span = np.maximum(span, MIN_SPAN_SHARE * span.max())
    mid = (lo + hi) / 2
    ax.set_xlim(mid[0] - span[0] / 2, mid[0] + span[0] / 2)
    ax.set_ylim(mid[1] - span[1] / 2, mid[1] + span[1] / 2)
    ax.set_zlim(mid[2] - span[2] / 2, mid[2] + span[2] / 2)
    # zoom < 1 leaves room for the z label inside the figure.
    ax.set_box_aspect(tuple(span), zoom=0.9)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))


def plot_trajectory(
    result: SimulationResult, ax: Axes | None = None, **options: Unpack[TrajectoryOptions]
) -> Axes:
    """Fig. 4(a): the bar centre, the vehicles and the reference ``p*`` in 3-D.

    Parameters
    ----------
    result : SimulationResult
        A run of the vehicle loop (``state`` of shape (N, 30)) or of the fully actuated loop.
    ax : Axes, optional
        A 3-D axes (``projection="3d"``); a new figure if omitted.

    Other Parameters
    ----------------
    authors : dict, optional
        Accepted for a uniform signature; the authors' run stores no trajectory.
    label : str, optional
        Name of the run in the legend (e.g. ``"exact mode"``).
    params : SystemParams, optional
        For the attachment points ``p + d_i n`` the cables hang from and the bar's drawn length
        (``max |d_i| + 0.05`` either side). Default: the paper's parameters.
    snapshots : int
        How many configurations (bar, cables, vehicles) to draw, evenly spaced in time, each
        labelled with its time.
    linestyle : optional
        Line style of this run; default: the next of the run styles for this axes.

    Returns
    -------
    Axes
    """
    if ax is None:
        ax = new_axes("3d")
    if ax.name != "3d":
        raise ValueError(
            f"plot_trajectory needs a 3-D axes, got a {ax.name!r} axes; create it with "
            "fig.add_subplot(projection='3d'), or use plot_trajectory_top for a 2-D view"
        )
    _trajectory(ax, result, options, 3)
    _equal_aspect_3d(ax)
    ax3: Any = ax
    ax.set_title("(a) Trajectory")
    ax.set_xlabel("x (m)", labelpad=2)
    ax.set_ylabel("y (m)", labelpad=2)
    ax3.set_zlabel("z (m)", labelpad=0)
    ax.tick_params(pad=0)
    _bottom_legend(ax)
    return ax


def _bottom_legend(ax: Axes) -> None:
    """The trajectory panels' legend below the axes: they are drawn a column wide."""
    legend(ax)
    old = ax.get_legend()
    if old is None:
        return
    handles = old.legend_handles
    old.remove()
    # Below the x tick labels and label of a 2-D axes (a 3-D axes holds its labels inside).
    drop = 0.0 if ax.name == "3d" else -0.36
    anchor = ax.transAxes + ScaledTranslation(0.0, drop, ax.figure.dpi_scale_trans)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0),
              bbox_transform=anchor, ncols=3, borderaxespad=0.0, columnspacing=1.0,
              handlelength=1.5)  # fmt: skip


def plot_trajectory_top(
    result: SimulationResult, ax: Axes | None = None, **options: Unpack[TrajectoryOptions]
) -> Axes:
    """Fig. 4(b): the trajectory seen from above (x-y plane); see :func:`plot_trajectory`."""
    if ax is None:
        ax = new_axes()
    _trajectory(ax, result, options, 2)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("(b) Trajectory (top view)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    _bottom_legend(ax)
    return ax
