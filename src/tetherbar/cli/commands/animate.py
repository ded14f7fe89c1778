"""``tetherbar animate DIR|RESULT.npz|SCENARIO [--out flight.mp4|flight.gif]``.

A 3-D animation of a run (:func:`tetherbar.viz.animation.animate`): bar, cables, vehicles,
thrust arrows and the reference pose as a ghost. ``DIR`` is an output directory of
``tetherbar simulate`` (``result.npz``, and ``scenario.toml`` for the parameters and the
reference); a scenario file or preset is simulated first. The default output is
``DIR/flight.mp4`` (``flight.mp4`` in the current directory for a scenario); a ``.gif`` name
writes a GIF.

A GIF is written with Pillow alone (no ffmpeg); an MP4 needs imageio-ffmpeg (the ``video``
extra).

Bounds: ``--fps`` 1 to 240 (at most 50 for a GIF, whose delays are whole hundredths of a
second), ``--speed`` up to 1000, ``--dpi`` 10 to 400, and at most
:data:`~tetherbar.viz.animation.MAX_FRAMES` frames.

Exit status: 0 on success, 1 if a scenario simulated here left the model's domain (the
animation of the partial run is still written), 2 on bad usage (a missing directory or file,
a malformed result file, an unknown extension, a value out of range, imageio-ffmpeg not
installed for an MP4).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time

from ..exits import UsageError, show_path
from ._shared import Command, add_out_file, number, output_file
from ._source import add_source_arguments, load_source

__all__ = ["COMMAND", "arguments", "run", "FPS_RANGE", "DPI_RANGE", "MAX_SPEED"]

PREFIX = "tetherbar animate"
#: The frame rates, pixels per inch and speeds the command accepts.
FPS_RANGE = (1.0, 240.0)
DPI_RANGE = (10.0, 400.0)
MAX_SPEED = 1000.0


COMMAND = Command(
    name="animate",
    help="a 3-D animation of a run (MP4 or GIF)",
    description="Animate a run in 3-D: the bar, the cables, the vehicles with their thrust "
    "arrows, and the reference pose as a ghost. DIR is an output directory of 'tetherbar "
    "simulate' or 'tetherbar paper'; a scenario file or preset is simulated first.",
    epilog="A .gif is written without ffmpeg; an .mp4 needs imageio-ffmpeg "
    "(pip install 'tetherbar[video]'). Exit status: 0 success, 1 a scenario simulated here "
    "left the model's domain, 2 bad usage, 3 a bug (see tetherbar --help).",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar animate``."""
    add_source_arguments(p)
    add_out_file(p, "flight.mp4", ".mp4 or .gif")
    p.add_argument(
        "--fps",
        type=number(*FPS_RANGE),
        default=30.0,
        help="frames per second, 1 to 240 (at most 50 for a GIF; default 30)",
    )
    p.add_argument(
        "--speed",
        type=number(0.0, MAX_SPEED, lo_open=True),
        default=1.0,
        help="simulated seconds per second of video (default 1)",
    )
    p.add_argument(
        "--dpi",
        type=number(*DPI_RANGE),
        default=100.0,
        help="pixels per inch of the 8 x 6 in frame, 10 to 400 (default 100)",
    )


def run(args: argparse.Namespace) -> int:
    """Write the animation; the exit status."""
    from ...viz.animation import FORMATS, GIF_MAX_FPS, animate, frame_times

    out_arg = None if args.out is None else output_file("--out", args.out, FORMATS)
    suffix = ".mp4" if out_arg is None else out_arg.suffix.lower()
    if suffix == ".gif" and args.fps > GIF_MAX_FPS:
        raise UsageError(
            f"--fps {args.fps:g}: at most {GIF_MAX_FPS:g} for a GIF (its frame delays are whole "
            "hundredths of a second); write an .mp4 for more"
        )
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise UsageError(
            "an .mp4 needs imageio-ffmpeg, which is not installed: pip install "
            "'tetherbar[video]', or write a GIF (--out flight.gif), which needs no ffmpeg"
        )
    source = load_source(args, PREFIX)
    if len(source.result.t) == 0:
        return source.status
    out = out_arg if out_arg is not None else source.out_dir / "flight.mp4"
    try:
        frames = len(frame_times(source.result, args.fps, args.speed))
    except ValueError as exc:
        raise UsageError(f"--fps {args.fps:g} --speed {args.speed:g}: {exc}") from None
    start = time.perf_counter()
    try:
        animate(source.result, out, params=source.params, reference=source.reference,
                fps=args.fps, speed=args.speed, dpi=args.dpi)  # fmt: skip
    except OSError as exc:
        raise UsageError(f"--out {show_path(out)}: cannot write ({exc})") from None
    except (BrokenPipeError, RuntimeError) as exc:  # ffmpeg refused the output
        raise UsageError(f"--out {show_path(out)}: ffmpeg could not write it ({exc})") from None
    if not args.quiet:
        print(f"wrote {out} ({frames} frames, {frames / args.fps:.1f} s at {args.fps:g} fps) "
              f"in {time.perf_counter() - start:.1f} s", file=sys.stderr)  # fmt: skip
    return source.status
