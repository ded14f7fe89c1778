"""A 3-D animation of a run: bar, cables, vehicles, thrust arrows and the reference pose.

:func:`animate` draws every frame with one matplotlib figure (Agg, no display) and writes an
MP4 (H.264, ``-pix_fmt yuv420p``, through imageio-ffmpeg) or a GIF (with Pillow alone: no
ffmpeg needed), chosen by the file's extension. The scene's static parts (axes, the reference
path, the legend) are drawn once; each frame redraws only the moving artists over a copy of
that background (blitting), so a 30-s run at 30 frames per second (901 frames) takes a few
seconds.

What a frame shows, at time ``t`` (linear interpolation between the result's samples):

- the bar (black, ``p +- (max|d_i| + 0.05) n``) and its centre's path so far (blue);
- the cables (grey) from the attachment points ``p + d_i n`` to the vehicles ``p_i``;
- the vehicles (orange, green) as crosses in the plane normal to their thrust direction
  ``r_i``, and their thrust ``U_i r_i`` as red arrows (the scale is in the legend);
- the reference: the path ``p*`` (light grey) and, as a ghost, the bar at ``p*(t)`` along
  ``n*(t)`` when the reference is given (otherwise a ghost marker at ``p*(t)``);
- the time stamp, and the run's status.

Examples
--------
>>> import tempfile, pathlib, tetherbar as tb
>>> from tetherbar.viz.animation import animate, frame_times
>>> s = tb.paper.setup("exact", t_final=0.2)
>>> res = tb.simulate(s.params, tb.Controller(s.params, s.gains, s.reference), s.zbar0, 0.2)
>>> path = animate(res, pathlib.Path(tempfile.mkdtemp()) / "flight.gif", params=s.params,
...                reference=s.reference, fps=10, dpi=40)
>>> path.suffix, len(frame_times(res, fps=10))
('.gif', 3)
"""

from __future__ import annotations

import math
from collections.abc import Generator
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import NDArray

from .. import state
from ..params import SystemParams
from ..reference import PoseReference
from ..sim.result import SimulationResult

__all__ = [
    "animate",
    "frame_times",
    "attachment_distances",
    "gif_delays",
    "FORMATS",
    "MAX_FRAMES",
    "MAX_PIXELS",
    "GIF_MAX_FPS",
]

#: File extensions :func:`animate` writes.
FORMATS = (".mp4", ".gif")

# Colours, as in the Fig. 4 trajectory panels.
_BAR, _PATH, _REF, _CABLE, _THRUST = "k", "C0", "0.55", "0.45", "C3"
_VEHICLE = ("C1", "C2")

Array = NDArray[np.float64]


def frame_times(result: SimulationResult, fps: float = 30.0, speed: float = 1.0) -> Array:
    """Times of the animation's frames, s: every ``speed / fps`` seconds from the first sample
    to the last (both included when the duration is a whole number of frame steps).

    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> frame_times(SimpleNamespace(t=np.array([0.0, 1.0])), fps=4)
    array([0.  , 0.25, 0.5 , 0.75, 1.  ])
    """
    _check_positive("fps", fps)
    _check_positive("speed", speed)
    t = np.asarray(result.t, dtype=float)
    if t.size == 0:
        raise ValueError("the result has no samples: nothing to animate")
    step = speed / fps
    frames = math.floor((t[-1] - t[0]) / step + 1e-9) + 1 if np.isfinite(t[[0, -1]]).all() else 0
    if not 1 <= frames <= MAX_FRAMES:
        raise ValueError(
            f"fps = {fps:g} and speed = {speed:g} give {frames:.3g} frames for "
            f"{t[-1] - t[0]:g} s: an animation has 1 to {MAX_FRAMES} frames; lower fps or "
            "raise speed"
        )
    count = int(frames)
    out: Array = t[0] + step * np.arange(count)
    return out


def attachment_distances(
    result: SimulationResult, params: SystemParams | None = None
) -> tuple[float, float]:
    """The distances ``d_1, d_2`` (m) from the bar's centre to the cables' attachment points.

    From ``params`` when given. Otherwise estimated from the trajectory: the cable constraint
    ``|p_i - p - d_i n| = l_i`` is linear in ``(d_i, l_i^2 - d_i^2)`` given
    ``|p_i - p|^2 = 2 d_i n.(p_i - p) + l_i^2 - d_i^2``, solved by least squares over the
    samples; where the samples do not determine it (a run at rest with the cables normal to the
    bar) the paper's values are used.
    """
    if params is not None:
        return float(params.d1), float(params.d2)
    paper = SystemParams.paper()
    z = np.asarray(result.state, dtype=float)
    p, n = state.bar_position(z), state.bar_direction(z)
    p_veh = state.vehicle_positions(z)
    out = []
    for i, fallback in ((1, paper.d1), (2, paper.d2)):
        q = p_veh[:, i - 1] - p
        a = np.einsum("ij,ij->i", n, q)
        b = np.einsum("ij,ij->i", q, q)
        if a.size < 2 or np.ptp(a) < 1e-6:
            out.append(float(fallback))
            continue
        A = np.column_stack([2 * a, np.ones_like(a)])
        (d, c), *_ = np.linalg.lstsq(A, b, rcond=None)
        residual = float(np.max(np.abs(A @ (d, c) - b)))
        out.append(float(d) if residual < 1e-6 * (1.0 + float(b.max())) else float(fallback))
    return out[0], out[1]


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive number, got {value!r}")


def _unit(a: Array) -> Array:
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    out: Array = a / np.where(norm > 0, norm, 1.0)
    return out


def _interp(t_new: Array, t: Array, values: Array) -> Array:
    flat = values.reshape(len(t), -1)
    cols = [np.interp(t_new, t, flat[:, j]) for j in range(flat.shape[1])]
    out: Array = np.stack(cols, axis=1).reshape((len(t_new), *values.shape[1:]))
    return out


def _scene(
    result: SimulationResult,
    times: Array,
    params: SystemParams | None,
    reference: PoseReference | None,
) -> dict[str, Any]:
    """Everything drawn, at the frame times: positions, directions, segments (frames, 2, 3)."""
    t = np.asarray(result.t, dtype=float)
    z = _interp(times, t, np.asarray(result.state, dtype=float))
    p, n = state.bar_position(z), _unit(state.bar_direction(z))
    vehicles = list(state.vehicle_positions(z).transpose(1, 0, 2))
    d = attachment_distances(result, params)
    half = max(abs(d[0]), abs(d[1])) + 0.05
    p_ref = p - _interp(times, t, np.asarray(result.e_p, dtype=float))
    full_ref = state.bar_position(np.asarray(result.state, dtype=float)) - np.asarray(
        result.e_p, dtype=float
    )
    n_ref = None
    if reference is not None:
        n_ref = np.array([reference.evaluate(float(tk), order=0)["n"][0] for tk in times])
    if z.shape[1] >= state.ZBAR_SIZE and result.U is not None:
        r = [_unit(d) for d in state.thrust_directions(z).transpose(1, 0, 2)]
        U = _interp(times, t, np.asarray(result.U, dtype=float))
        forces = [U[:, [i]] * r[i] for i in range(2)]
    else:  # the fully actuated loop: the forces are ucl, no thrust directions in the state
        u = _interp(times, t, np.asarray(result.u, dtype=float))
        forces = list(state.pair(u))
        r = [_unit(f) for f in forces]
    bar_length = max(abs(d[0] - d[1]), 2 * half, 0.3)
    arm = 0.12 * bar_length
    typical = float(np.median(np.linalg.norm(np.concatenate(forces), axis=1)))
    scale = 0.35 * bar_length / typical if typical > 0 else 0.0  # m per N

    def seg(a: Array, b: Array) -> Array:
        return np.stack([a, b], axis=1)

    s: dict[str, Any] = {
        "p": p,
        "bar": seg(p - half * n, p + half * n),
        "ref_path": full_ref,
        "p_ref": p_ref,
        "ghost": None if n_ref is None else seg(p_ref - half * n_ref, p_ref + half * n_ref),
        "cables": [seg(vehicles[i], p + d[i] * n) for i in range(2)],
        "vehicles": vehicles,
        "thrust": [seg(vehicles[i], vehicles[i] + scale * forces[i]) for i in range(2)],
        "scale_N_per_m": 1.0 / scale if scale > 0 else float("nan"),
        "arms": [],
    }
    for i in range(2):
        # A cross in the plane normal to r_i, one arm pair turned by the bar's direction.
        helper = np.where(np.abs(np.einsum("ij,ij->i", n, r[i]))[:, None] < 0.9, n, [[0, 0, 1.0]])
        e_a = _unit(np.cross(r[i], helper))
        e_b = np.cross(r[i], e_a)
        u1, u2 = (e_a + e_b) / math.sqrt(2), (e_a - e_b) / math.sqrt(2)
        c = vehicles[i]
        s["arms"].append(
            [seg(c - arm * u1, c + arm * u1), seg(c - arm * u2, c + arm * u2)]
        )  # fmt: skip
    return s


def _limits(s: dict[str, Any]) -> tuple[Array, Array]:
    pts = [s["bar"].reshape(-1, 3), s["ref_path"], *[v for v in s["vehicles"]]]
    pts += [th.reshape(-1, 3) for th in s["thrust"]]
    if s["ghost"] is not None:
        pts.append(s["ghost"].reshape(-1, 3))
    xyz = np.concatenate(pts)
    xyz = xyz[np.all(np.isfinite(xyz), axis=1)]
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    span = np.maximum(hi - lo, 0.2) * 1.08
    # A vertical extent of at least 40 % of the widest keeps a flat flight from looking squashed
    # (the box aspect follows the spans: a metre is a metre along every axis).
    span[2] = max(span[2], 0.4 * span.max())
    mid = (lo + hi) / 2
    return mid - span / 2, mid + span / 2


_EMPTY = np.zeros((0, 3))


def _joined(*segments: Array) -> Array:
    """Segments (2, 3) as one polyline with a nan point between them (a break in the line)."""
    gap = np.full((1, 3), np.nan)
    parts: list[Array] = []
    for k, seg in enumerate(segments):
        parts += [gap, seg] if k else [seg]
    out: Array = np.concatenate(parts)
    return out


def _even(pixels: float) -> int:
    return max(2, int(round(pixels / 2)) * 2)


def _gif_palette(first: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """256 colours for every frame of a GIF: a grey ramp, the artists' colours blended with
    white at 16 levels (their anti-aliased edges), and the first frame's median-cut colours
    for the rest. One palette for all frames is much faster to apply than one per frame."""
    from matplotlib.colors import to_rgb
    from PIL import Image

    greys = np.repeat(np.linspace(0.0, 1.0, 64)[:, None], 3, axis=1)
    levels = np.linspace(1 / 16, 1.0, 16)
    colours = (_PATH, *_VEHICLE, _THRUST)
    blends = [1.0 + a * (np.array(to_rgb(c)) - 1.0) for c in colours for a in levels]
    fixed = np.round(255 * np.vstack([greys, blends])).astype(np.uint8)
    rest = 256 - len(fixed)
    quantized = Image.fromarray(np.ascontiguousarray(first[..., :3])).quantize(
        colors=rest, method=Image.Quantize.MEDIANCUT
    )
    extra = np.array(quantized.getpalette() or [], dtype=np.uint8)[: 3 * rest].reshape(-1, 3)
    palette = np.vstack([fixed, extra])
    padded = np.vstack([palette, np.repeat(palette[:1], 256 - len(palette), axis=0)])
    out: NDArray[np.uint8] = padded.reshape(16, 16, 3)
    return out


class _Mp4Writer:
    """Frames (H, W, 4) RGBA uint8 to an MP4 (libx264, yuv420p), streamed through ffmpeg
    (imageio-ffmpeg's binary): nothing but the current frame is held in memory."""

    def __init__(self, path: Path, first: NDArray[np.uint8], fps: float) -> None:
        import imageio_ffmpeg

        size = (first.shape[1], first.shape[0])
        self._gen: Generator[Any, Any, None] = imageio_ffmpeg.write_frames(
            str(path), size, pix_fmt_in="rgba", fps=fps, macro_block_size=1,
            ffmpeg_log_level="error", codec="libx264", pix_fmt_out="yuv420p", quality=7,
            output_params=["-movflags", "+faststart"],
        )  # fmt: skip
        self._gen.send(None)

    def write(self, frame: NDArray[np.uint8]) -> None:
        self._gen.send(np.ascontiguousarray(frame))

    def close(self) -> None:
        self._gen.close()


def _gif_tick(k: int, fps: float) -> int:
    """When frame ``k`` starts, in hundredths of a second (a GIF's unit), rounded."""
    return int(round(100.0 * k / fps))


def gif_delays(count: int, fps: float) -> list[int]:
    """The delays of ``count`` GIF frames at ``fps``, in hundredths of a second: rounded on the
    cumulative clock, so that frame ``k`` starts within 5 ms of ``k / fps``.

    >>> gif_delays(6, 30.0)
    [3, 4, 3, 3, 4, 3]
    """
    return [_gif_tick(k + 1, fps) - _gif_tick(k, fps) for k in range(count)]


class _GifWriter:
    """Frames (H, W, 4) RGBA uint8 to a looping GIF with Pillow (no ffmpeg), one frame at a
    time: one palette for all frames (:func:`_gif_palette`), each frame mapped to it without
    dithering and LZW-compressed by Pillow's encoder (``PIL.GifImagePlugin.getdata``) as it
    comes, so that memory stays one frame whatever the length."""

    def __init__(self, path: Path, first: NDArray[np.uint8], fps: float) -> None:
        from PIL import Image

        self._fps = fps
        self._count = 0
        palette = _gif_palette(first).reshape(-1, 3)
        self._palette = Image.new("P", (1, 1))
        self._palette.putpalette(palette.tobytes())
        height, width = first.shape[:2]
        self._file = open(path, "wb")  # noqa: SIM115 - closed in close()
        le16 = _le16
        self._file.write(
            b"GIF89a" + le16(width) + le16(height)
            + bytes([0xF7, 0, 0])  # a global table of 256 colours; background 0; square pixels
            + palette.astype(np.uint8).tobytes()
            + b"!\xff\x0bNETSCAPE2.0\x03\x01" + le16(0) + b"\x00"  # loop for ever
        )  # fmt: skip

    def write(self, frame: NDArray[np.uint8]) -> None:
        from PIL import GifImagePlugin, Image

        k = self._count
        self._count += 1
        delay_cs = _gif_tick(k + 1, self._fps) - _gif_tick(k, self._fps)  # gif_delays
        rgb = Image.fromarray(np.ascontiguousarray(frame[..., :3]))
        indexed = rgb.quantize(palette=self._palette, dither=Image.Dither.NONE)
        for chunk in GifImagePlugin.getdata(indexed, duration=10 * delay_cs):
            self._file.write(chunk)

    def close(self) -> None:
        try:
            self._file.write(b";")
        finally:
            self._file.close()


def _le16(value: int) -> bytes:
    return int(value).to_bytes(2, "little")


#: The most frames an animation may have (about 11 minutes at 30 frames per second).
MAX_FRAMES = 20_000
#: The largest frame, pixels per side.
MAX_PIXELS = 8192
#: The highest frame rate of a GIF: its delays are whole hundredths of a second, and viewers
#: slow down delays under 0.02 s.
GIF_MAX_FPS = 50.0


def animate(
    result: SimulationResult,
    path: str | Path,
    *,
    params: SystemParams | None = None,
    reference: PoseReference | None = None,
    fps: float = 30,
    speed: float = 1.0,
    dpi: float = 100,
    size: tuple[float, float] = (8.0, 6.0),
    elev: float = 24.0,
    azim: float = -60.0,
) -> Path:
    """Write a 3-D animation of ``result`` to ``path`` (``.mp4`` or ``.gif``).

    Parameters
    ----------
    result : SimulationResult
        A run of the vehicle loop (``tb.simulate``) or of the fully actuated loop (then the
        arrows are the forces ``ucl`` and the vehicles are drawn normal to them).
    path : str or Path
        The file to write; its extension chooses the format (:data:`FORMATS`). Parent
        directories are created.
    params : SystemParams, optional
        For the attachment points ``p + d_i n``; estimated from the trajectory if omitted
        (:func:`attachment_distances`).
    reference : PoseReference, optional
        The run's reference, for the ghost bar along ``n*(t)``; without it the ghost is a
        marker at ``p*(t) = p - e_p``.
    fps : float
        Frames per second of the file.
    speed : float
        Simulated seconds per second of video (2.0: twice as fast as real time).
    dpi : float
        Pixels per inch; the frame is ``size`` inches, rounded to even pixel counts (H.264 in
        yuv420p needs them). Default 800 x 600.
    size : (float, float)
        Frame width and height, inches.
    elev, azim : float
        The camera's elevation and azimuth, deg.

    Returns
    -------
    Path
        ``path``. The file has ``len(frame_times(result, fps, speed))`` frames.

    Raises
    ------
    ValueError
        An unknown extension, or a non-positive ``fps``, ``speed`` or ``dpi``.
    """
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ValueError(
            f"animate writes {' or '.join(FORMATS)} files, got {path.name!r}; "
            "name the file flight.mp4 or flight.gif"
        )
    _check_positive("dpi", dpi)
    for v in size:
        _check_positive("size", v)
    gif = path.suffix.lower() == ".gif"
    if gif and fps > GIF_MAX_FPS:
        raise ValueError(
            f"fps must be at most {GIF_MAX_FPS:g} for a GIF (its frame delays are whole "
            f"hundredths of a second), got {fps!r}; write an .mp4 for more"
        )
    width, height = _even(size[0] * dpi), _even(size[1] * dpi)
    if max(width, height) > MAX_PIXELS:
        raise ValueError(
            f"dpi = {dpi:g} and size = {tuple(size)} in give {width} x {height} pixels: "
            f"at most {MAX_PIXELS} per side; lower dpi"
        )
    times = frame_times(result, fps, speed)
    s = _scene(result, times, params, reference)

    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    canvas = FigureCanvasAgg(fig)
    ax: Any = fig.add_axes((0.0, 0.0, 1.0, 0.96), projection="3d")
    lo, hi = _limits(s)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo), zoom=1.15)
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.tick_params(labelsize="small")

    # Static: the reference path.
    ref = s["ref_path"]
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="0.7", lw=1.0)
    title = f"{result.mode} mode: {result.status.name}"
    if result.t_event is not None:
        title += f" at t = {result.t_event:.3g} s"
    fig.text(0.01, 0.985, title, va="top", fontsize="medium",
             color="k" if result.success else "C3")  # fmt: skip
    handles = [
        Line2D([], [], color=_BAR, lw=3, label="bar"),
        Line2D([], [], color=_REF, lw=3, alpha=0.6, label="reference pose p*, n*"),
        Line2D([], [], color=_PATH, lw=1.5, label="bar centre path"),
        Line2D([], [], color="0.7", lw=1.0, label="reference path"),
        Line2D([], [], color=_CABLE, lw=1, label="cables"),
        Line2D([], [], color=_VEHICLE[0], lw=2, label="vehicle 1"),
        Line2D([], [], color=_VEHICLE[1], lw=2, label="vehicle 2"),
        Line2D([], [], color=_THRUST, lw=1.5,
               label=f"thrust U_i r_i (1 m = {s['scale_N_per_m']:.3g} N)"),
    ]  # fmt: skip
    fig.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(0.0, 0.955),
        fontsize="x-small",
        frameon=False,
    )

    # Moving artists: drawn by hand over the background.
    def line(**kw: Any) -> Any:
        (artist,) = ax.plot([], [], [], animated=True, **kw)
        return artist

    a_path = line(color=_PATH, lw=1.2)
    a_ghost = line(color=_REF, lw=5, alpha=0.45, solid_capstyle="round")
    a_ghost_pt = line(color=_REF, marker="o", markersize=6, ls="None", alpha=0.8)
    a_cables = line(color=_CABLE, lw=1.0)
    a_bar = line(color=_BAR, lw=3.5, solid_capstyle="round")
    a_centre = line(color=_BAR, marker="o", markersize=3, ls="None")
    a_arms = [line(color=_VEHICLE[i], lw=2.2) for i in range(2)]
    a_hubs = [line(color=_VEHICLE[i], marker="o", markersize=4, ls="None") for i in range(2)]
    a_thrust = line(color=_THRUST, lw=1.6)
    a_tips = line(color=_THRUST, marker="^", markersize=4, ls="None")
    a_time = fig.text(0.99, 0.985, "", ha="right", va="top", fontsize="medium",
                      family="monospace", animated=True)  # fmt: skip
    # Back to front; several segments share one artist, separated by nan (fewer draw calls).
    moving = [
        (a_path, lambda k: s["p"][: k + 1]),
        (a_ghost, lambda k: s["ghost"][k] if s["ghost"] is not None else _EMPTY),
        (a_ghost_pt, lambda k: s["p_ref"][k : k + 1]),
        (a_cables, lambda k: _joined(s["cables"][0][k], s["cables"][1][k])),
        (a_bar, lambda k: s["bar"][k]),
        (a_centre, lambda k: s["p"][k : k + 1]),
        *[(a_arms[i], lambda k, i=i: _joined(*(a[k] for a in s["arms"][i]))) for i in range(2)],
        *[(a_hubs[i], lambda k, i=i: s["vehicles"][i][k : k + 1]) for i in range(2)],
        (a_thrust, lambda k: _joined(s["thrust"][0][k], s["thrust"][1][k])),
        (a_tips, lambda k: np.stack([s["thrust"][0][k][1], s["thrust"][1][k][1]])),
    ]

    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)

    def render(k: int) -> NDArray[np.uint8]:
        canvas.restore_region(background)
        for artist, points in moving:
            pts = points(k)
            artist.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
            ax.draw_artist(artist)
        a_time.set_text(f"t = {times[k]:6.2f} s")
        fig.draw_artist(a_time)
        frame: NDArray[np.uint8] = np.asarray(canvas.buffer_rgba())[:height, :width]
        return frame

    path.parent.mkdir(parents=True, exist_ok=True)
    writer = (_GifWriter if gif else _Mp4Writer)(path, render(0), fps)
    try:
        writer.write(render(0))
        for k in range(1, len(times)):
            writer.write(render(k))
    finally:
        writer.close()
    return path
