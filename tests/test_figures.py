"""Publication figures: no text clipped, PNG/PDF/SVG through one writer, the house style.

The clipping check draws each figure with the Agg renderer, records every text the renderer
actually draws (``RendererAgg.draw_text`` is given the Text artist), and asserts that each
one's window extent lies inside the figure's canvas. A test shows that the check fails on a
label pushed off the canvas on purpose.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text
from matplotlib.transforms import Bbox

import tetherbar as tb
from tetherbar.analysis import maps as map_data
from tetherbar.viz import figures, maps, robustness, side_by_side, style, trajectory

#: Half a pixel either way: extents are rounded to the pixel grid by the renderer.
TOLERANCE_PX = 0.5


@pytest.fixture(scope="module")
def runs() -> dict[str, tb.SimulationResult]:
    """Short runs of both modes (0.4 s each): every panel has data, on both sides."""
    out = {}
    for mode in ("paper", "exact"):
        s = tb.paper.setup(mode)
        ctrl = tb.Controller(s.params, s.gains, s.reference, mode=s.mode)
        out[f"{mode} mode"] = tb.simulate(s.params, ctrl, s.zbar0, 0.4)
    return out


@pytest.fixture(scope="module")
def authors() -> dict[str, Any]:
    return tb.paper.load_authors_run()


def clipped_texts(fig: Figure) -> list[tuple[str, Bbox]]:
    """The texts drawn on ``fig`` whose extent is not inside the canvas, with that extent."""
    canvas = FigureCanvasAgg(fig)
    renderer = canvas.get_renderer()
    drawn: list[tuple[Text, Bbox | None]] = []
    draw_text = renderer.draw_text

    def record(gc: Any, x: float, y: float, s: str, prop: Any, angle: float,
               ismath: Any = False, mtext: Text | None = None) -> None:  # fmt: skip
        if mtext is not None and s.strip():
            drawn.append((mtext, gc.get_clip_rectangle()))
        draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)

    renderer.draw_text = record  # type: ignore[method-assign]
    fig.draw(renderer)  # runs the layout engine first
    canvas_box = fig.bbox
    out = []
    for text, clip in drawn:
        extent = text.get_window_extent(renderer)
        if clip is not None:  # a text clipped to its axes on purpose shows only that part
            inside = Bbox.intersection(extent, clip)
            if inside is None:
                continue
            extent = inside
        if (extent.x0 < canvas_box.x0 - TOLERANCE_PX or extent.y0 < canvas_box.y0 - TOLERANCE_PX
                or extent.x1 > canvas_box.x1 + TOLERANCE_PX
                or extent.y1 > canvas_box.y1 + TOLERANCE_PX):  # fmt: skip
            out.append((text.get_text(), extent))
    assert drawn, "nothing was drawn: the check would pass on anything"
    return out


def _draw(make: Callable[[], Figure]) -> Figure:
    with style.style():
        return make()


# --- the check itself can fail ----------------------------------------------------------------


def test_check_finds_a_label_pushed_off_the_canvas() -> None:
    fig = Figure(figsize=(3.5, 2.5), layout="constrained")
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_ylabel("force (N)")
    assert clipped_texts(fig) == []
    fig.set_layout_engine("none")  # keep the axes where the layout put them
    ax.yaxis.set_label_coords(-0.5, 0.5)  # left of the canvas: cut off in the file
    assert [name for name, _ in clipped_texts(fig)] == ["force (N)"]


def test_check_finds_a_title_wider_than_the_canvas() -> None:
    fig = Figure(figsize=(2.0, 2.0), layout="constrained")
    fig.add_subplot().set_title("a title far wider than a two-inch figure can ever hold")
    assert [name for name, _ in clipped_texts(fig)] == [
        "a title far wider than a two-inch figure can ever hold"
    ]


# --- every figure the package draws -----------------------------------------------------------


@pytest.mark.parametrize("stem, fn", [(stem, fn) for stem, fn, _ in figures.PANELS],
                         ids=[stem for stem, _, _ in figures.PANELS])  # fmt: skip
def test_fig4_panel_has_no_clipped_text(
    stem: str, fn: Any, runs: dict[str, tb.SimulationResult], authors: dict[str, Any]
) -> None:
    fig = _draw(lambda: figures.panel_figure(fn, runs, authors=authors))
    assert clipped_texts(fig) == [], stem


def test_fig4_overview_has_no_clipped_text(
    runs: dict[str, tb.SimulationResult], authors: dict[str, Any]
) -> None:
    fig = _draw(lambda: figures.overview_figure(runs, authors=authors))
    assert clipped_texts(fig) == []


@pytest.mark.parametrize("fn", [figures.plot_trajectory, figures.plot_trajectory_top,
                                figures.plot_margins, figures.plot_angular_velocities],
                         ids=lambda f: f.__name__)  # fmt: skip
def test_side_by_side_panel_has_no_clipped_text(
    fn: Any, runs: dict[str, tb.SimulationResult], authors: dict[str, Any]
) -> None:
    fig = _draw(lambda: side_by_side.side_by_side_figure(fn, runs, authors=authors))
    assert clipped_texts(fig) == []


def _sweep_rows() -> list[dict[str, Any]]:
    rows = []
    for k, (a, b) in enumerate((a, b) for a in (0.0, 10.0, 20.0) for b in (0.0, 0.5)):
        rows.append({"run_id": k, "attitude_error_deg": a, "cable_rate_rad_s": b,
                     "status": "SUCCESS" if a < 20 else "CABLE_SLACK",
                     "final_position_error_m": 0.001 * (1 + a), "final_theta_deg": 0.1,
                     "tension_min_N": 2.0 - 0.1 * a})  # fmt: skip
    return rows


def test_sweep_map_has_no_clipped_text() -> None:
    rows = _sweep_rows()
    fig = _draw(lambda: maps.sweep_figure(rows, "attitude_error_deg", "cable_rate_rad_s",
                                          title="tetherbar sweep 'test': 6 runs"))  # fmt: skip
    assert clipped_texts(fig) == []
    # the computing side gave the drawing side what it drew
    assert map_data.outcome(rows[-1]) == "CABLE_SLACK"


def test_robustness_figure_has_no_clipped_text() -> None:
    cases = (("noise", "0.01", "SUCCESS", 1e-3), ("wind", "2 m/s", "CABLE_SLACK", 0.2),
             ("nominal", "-", "SUCCESS", 0.0))  # fmt: skip
    rows = [{"group": g, "level": lv, "status": st, "final_position_error_m": e}
            for g, lv, st, e in cases]  # fmt: skip
    fig = _draw(lambda: robustness.robustness_figure(rows))
    assert clipped_texts(fig) == []
    heights = [p.get_height() for p in fig.axes[0].patches]
    assert heights[-1] == robustness.FLOOR_M  # a zero error sits on the log scale's floor


# --- the house style --------------------------------------------------------------------------


def test_no_uav_and_units_on_every_axis(
    runs: dict[str, tb.SimulationResult], authors: dict[str, Any]
) -> None:
    for _, fn, _ in figures.PANELS:
        fig = _draw(lambda fn=fn: figures.panel_figure(fn, runs, authors=authors))
        texts = [t.get_text() for t in fig.findobj(Text)]
        assert not any("UAV" in t for t in texts), fn.__name__
        for ax in fig.axes:
            # a twin axes (the margins' right axis) shares the x axis and hides it
            labels = [ax.get_xlabel()] if ax.xaxis.get_visible() else []
            labels.append(ax.get_ylabel())
            if ax.name == "3d":
                labels.append(ax.get_zlabel())  # type: ignore[attr-defined]
            for label in labels:
                assert label and "(" in label and label.endswith(")"), (fn.__name__, label)


def test_legends_stand_outside_the_data(
    runs: dict[str, tb.SimulationResult], authors: dict[str, Any]
) -> None:
    for _, fn, is_3d in figures.PANELS:
        if is_3d:
            continue
        fig = _draw(lambda fn=fn: figures.panel_figure(fn, runs, authors=authors))
        renderer = FigureCanvasAgg(fig).get_renderer()
        fig.draw(renderer)
        plot_area = fig.axes[0].get_window_extent(renderer)
        legends = [a.get_legend() for a in fig.axes if a.get_legend() is not None]
        assert legends, fn.__name__
        for leg in legends:
            box = leg.get_window_extent(renderer)
            assert not box.overlaps(plot_area), fn.__name__


def test_snapshots_carry_their_times(runs: dict[str, tb.SimulationResult]) -> None:
    res = runs["exact mode"]
    for fn in figures.TRAJECTORY_PANELS:
        fig = _draw(lambda fn=fn: figures.panel_figure(fn, {"exact mode": res}))
        times = sorted(t.get_text().strip() for t in fig.axes[0].texts)
        expected = sorted(f"{res.t[k]:.3g} s" for k in
                          trajectory.snapshot_indices(len(res.t), 6))  # fmt: skip
        assert times == expected


def test_trajectory_figures_are_a_column_wide() -> None:
    assert figures.TRAJECTORY_SIZE_IN[0] == style.COLUMN_WIDTH_IN == 3.5


# --- save_figure ------------------------------------------------------------------------------


def test_save_figure_writes_each_format(tmp_path: Path) -> None:
    fig = Figure(figsize=(2, 2))
    fig.add_subplot().plot([0, 1], [1, 0])
    files = style.save_figure(fig, tmp_path / "sub" / "f", ("png", "pdf", "svg"), dpi=50)
    assert [f.name for f in files] == ["f.png", "f.pdf", "f.svg"]
    assert files[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert files[1].read_bytes()[:5] == b"%PDF-"
    assert b"<svg" in files[2].read_bytes()[:2000]
    from matplotlib.image import imread

    assert imread(files[0]).shape[:2] == (100, 100)  # 2 in at 50 dpi
    # a suffix is the format when none is given, and is replaced when some are
    assert style.save_figure(fig, tmp_path / "map.svg") == [tmp_path / "map.svg"]
    assert style.save_figure(fig, tmp_path / "map.png", "pdf") == [tmp_path / "map.pdf"]


@pytest.mark.parametrize("kwargs, name", [
    ({"formats": ("gif",)}, "formats"),
    ({"formats": ()}, "formats"),
    ({"formats": "png,jpeg"}, "formats"),
    ({"dpi": 0}, "dpi"),
    ({"dpi": 5000}, "dpi"),
    ({"dpi": "150"}, "dpi"),
    ({"dpi": float("nan")}, "dpi"),
])  # fmt: skip
def test_save_figure_rejects_bad_arguments(
    tmp_path: Path, kwargs: dict[str, Any], name: str
) -> None:
    fig = Figure(figsize=(1, 1))
    with pytest.raises(ValueError, match=name):
        style.save_figure(fig, tmp_path / "f", **kwargs)
    assert not list(tmp_path.iterdir())


def test_fig4_writes_pdf_and_svg(runs: dict[str, tb.SimulationResult], tmp_path: Path) -> None:
    """Through the same writer as fig4 (one panel and no overview: PDF and SVG are slow)."""
    files = side_by_side.fig4_side_by_side(runs, tmp_path, panels=["fig4_h_tensions"],
                                           overview=False, fmt="pdf,svg")  # fmt: skip
    assert [f.name for f in files] == ["fig4_h_tensions.pdf", "fig4_h_tensions.svg"]
    assert all(f.stat().st_size > 1000 for f in files)
    # SVG text stays text (svg.fonttype none): a reader can search the figure
    assert "time (s)" in (tmp_path / "fig4_h_tensions.svg").read_text()


# --- the command line: --format and --dpi on every command that draws -------------------------

#: Bad figure options: (arguments, exit status, what the message must name).
BAD_FIGURE_OPTIONS = [
    (["simulate", "hover-step", "--format", "gif"], 2, "--format/--figures 'gif'"),
    (["simulate", "hover-step", "--figures", "png,jpeg"], 2, "--format/--figures"),
    (["simulate", "hover-step", "--format", ""], 2, "--format/--figures"),
    (["simulate", "hover-step", "--dpi", "0"], 2, "--dpi"),
    (["simulate", "hover-step", "--dpi", "72.5"], 2, "--dpi"),
    (["paper", "--format", "tiff"], 2, "--format/--figures 'tiff'"),
    (["paper", "--dpi", "5000"], 2, "--dpi"),
    (["reproduce", "--format", "png,bmp"], 2, "--format/--figures"),
    (["robustness", "hover-step", "--format", "x" * 200], 2, "--format/--figures"),
    (["robustness", "hover-step", "--dpi", "nan"], 2, "--dpi"),
    (["sweep", "plot", "no-such-dir", "--dpi", "-1"], 2, "--dpi"),
]


@pytest.mark.parametrize("argv, code, named", BAD_FIGURE_OPTIONS,
                         ids=[" ".join(a)[:40] for a, _, _ in BAD_FIGURE_OPTIONS])  # fmt: skip
def test_bad_figure_options(
    argv: list[str], code: int, named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tetherbar import cli

    assert (
        cli.main([*argv, *(["--out", str(tmp_path / "o")] if argv[0] != "sweep" else [])]) == code
    )
    err = capsys.readouterr().err
    assert named in err and "Traceback" not in err
    assert "x" * 100 not in err  # a long value is shortened
    assert not (tmp_path / "o").exists()  # refused before anything ran or was written


def test_simulate_writes_the_formats_asked_for(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from matplotlib.image import imread

    from tetherbar import cli

    out = tmp_path / "run"
    argv = ["simulate", "hover-step", "--set", "duration=0.1", "--out", str(out), "--quiet"]
    assert cli.main([*argv, "--format", "svg,png", "--dpi", "40"]) == 0
    names = {p.name for p in out.iterdir()}
    stems = [stem for stem, _, _ in figures.PANELS] + ["fig4_overview"]
    assert {f"{s}.svg" for s in stems} <= names and {f"{s}.png" for s in stems} <= names
    assert not any(n.endswith(".pdf") for n in names)
    height, width = imread(out / "fig4_h_tensions.png").shape[:2]
    assert (width, height) == (
        round(figures.SERIES_SIZE_IN[0] * 40),
        round(figures.SERIES_SIZE_IN[1] * 40),
    )
    # a rerun in another format removes the earlier figures
    assert cli.main([*argv, "--format", "pdf"]) == 0
    names = {p.name for p in out.iterdir()}
    assert not any(n.endswith((".svg", ".png")) for n in names)
    assert {f"{s}.pdf" for s in stems} <= names


def test_viz_never_imports_pyplot(runs: dict[str, tb.SimulationResult]) -> None:
    """No module of tetherbar.viz imports pyplot; a panel drawn without ``ax`` gets a new
    Figure's axes and leaves pyplot's figure list alone."""
    import ast

    import matplotlib.pyplot as plt

    folder = Path(figures.__file__).parent
    for source in folder.glob("*.py"):
        tree = ast.parse(source.read_text(encoding="utf-8"))
        names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        assert not [m for m in names if "pyplot" in m], source.name
    before = plt.get_fignums()
    res = runs["exact mode"]
    for _, fn, _ in figures.PANELS:
        ax = fn(res)
        assert isinstance(ax.figure, Figure), fn.__name__
    assert plt.get_fignums() == before
