"""The house style of the figures and the one function that writes them to files.

Every figure the package draws goes through :func:`save_figure` (PNG, PDF or SVG) and is drawn
inside :func:`style` (one font size, one set of sizes): the vehicles are "vehicle 1" and
"vehicle 2", every axis has its unit, legends stand outside the data.

Examples
--------
>>> import tempfile, pathlib
>>> from matplotlib.figure import Figure
>>> with style():
...     fig = Figure(figsize=(COLUMN_WIDTH_IN, 2.5), layout="constrained")
...     ax = fig.add_subplot()
...     _ = ax.plot([0, 1], [0, 1])
...     files = save_figure(fig, pathlib.Path(tempfile.mkdtemp()) / "line", ("png", "svg"))
>>> [f.name for f in files]
['line.png', 'line.svg']
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.axes import Axes
from matplotlib.figure import Figure

__all__ = [
    "COLUMN_WIDTH_IN",
    "DEFAULT_DPI",
    "FORMATS",
    "PAGE_WIDTH_IN",
    "RC",
    "check_dpi",
    "check_formats",
    "new_axes",
    "outside_legend",
    "save_figure",
    "style",
]

#: File formats :func:`save_figure` writes.
FORMATS = ("png", "pdf", "svg")
#: Resolution of PNG files unless told otherwise, dots per inch.
DEFAULT_DPI = 150
#: Width of one column of a two-column journal page, and of the whole page, inches.
COLUMN_WIDTH_IN = 3.5
PAGE_WIDTH_IN = 7.0
#: Bounds of ``dpi``.
DPI_RANGE = (10, 1200)

#: matplotlib settings of every figure: text readable once printed at a column's width.
RC: dict[str, Any] = {
    "font.size": 8.0,
    "axes.titlesize": 9.0,
    "axes.labelsize": 8.0,
    "legend.fontsize": 7.0,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "figure.titlesize": 11.0,
    "lines.linewidth": 1.2,
    "grid.alpha": 0.3,  # the panels turn their grid on; the maps keep theirs off
    "legend.framealpha": 0.9,
    "svg.fonttype": "none",  # SVG text stays text
    "pdf.fonttype": 42,  # TrueType in PDF, editable
}


@contextmanager
def style() -> Iterator[None]:
    """Draw inside this block to get the house style (:data:`RC`)."""
    rc: Any = RC  # matplotlib types rc_context's keys as a Literal of every rc name
    with matplotlib.rc_context(rc):
        yield


def check_formats(formats: str | Sequence[str], name: str = "formats") -> tuple[str, ...]:
    """``formats`` as a tuple of lower-case extensions, each one of :data:`FORMATS`.

    >>> check_formats("png,PDF")
    ('png', 'pdf')
    """
    items = formats.split(",") if isinstance(formats, str) else list(formats)
    out = tuple(dict.fromkeys(str(f).strip().lower().lstrip(".") for f in items))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        shown = ",".join(str(f) for f in items)[:80]
        raise ValueError(f"{name}: expected some of {', '.join(FORMATS)}, got {shown!r}")
    return out


def check_dpi(dpi: Any, name: str = "dpi") -> int:
    """``dpi`` as an integer in :data:`DPI_RANGE`."""
    lo, hi = DPI_RANGE
    if isinstance(dpi, bool) or not isinstance(dpi, int | float) or not lo <= dpi <= hi:
        raise ValueError(f"{name}: expected a number of dots per inch from {lo} to {hi}, "
                         f"got {str(dpi)[:80]!r}")  # fmt: skip
    return int(round(dpi))


def save_figure(
    fig: Figure,
    path: str | Path,
    formats: str | Sequence[str] | None = None,
    dpi: int = DEFAULT_DPI,
) -> list[Path]:
    """Write ``fig`` once per format; the files written.

    Parameters
    ----------
    fig : Figure
    path : str or Path
        ``out/fig4_c`` (the formats' suffixes are added) or ``out/map.png`` (with ``formats``
        omitted, the suffix is the format; with ``formats``, it is replaced by each of them).
        The parent directory is created.
    formats : str or sequence of str, optional
        Some of ``"png"``, ``"pdf"``, ``"svg"`` (a comma-separated string too). Default: the
        suffix of ``path``, or PNG.
    dpi : int
        Resolution of the PNG files, 10 to 1200 (the PDF and SVG files are vector graphics).
    """
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if formats is None:
        formats = (suffix,) if suffix else ("png",)
    chosen = check_formats(formats)
    resolution = check_dpi(dpi)
    stem = path.with_suffix("") if suffix in FORMATS else path
    stem.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for ext in chosen:
        target = stem.with_name(f"{stem.name}.{ext}")
        fig.savefig(target, dpi=resolution, format=ext)
        written.append(target)
    return written


def new_axes(projection: str | None = None) -> Axes:
    """The axes of a new :class:`~matplotlib.figure.Figure` (not pyplot: nothing global is
    created), for a drawing function called without ``ax``; ``ax.figure`` is the figure (a
    notebook shows it, ``ax.figure.savefig`` writes it)."""
    size = (6.4, 4.0) if projection is None else (COLUMN_WIDTH_IN, 3.9)
    ax: Axes = Figure(figsize=size, layout="constrained").add_subplot(projection=projection)
    return ax


def outside_legend(ax: Any, handles: Sequence[Any], host: Any | None = None) -> None:
    """A legend right of the axes, so that it covers no data."""
    ncols = 2 if len(handles) > 12 else 1
    (host or ax).legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                        borderaxespad=0.0, ncols=ncols)  # fmt: skip
