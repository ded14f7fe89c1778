"""The Fig. 4 panels (tetherbar.viz.figures) and the command line (tetherbar.cli).

The panels are drawn from a short exact-mode run (0.5 s of the paper's scenario); the
``paper`` command runs once for the whole module (about 10 s: both simulations and eleven
figures) and its outputs are checked by several tests.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.figure import Figure

import tetherbar as tb
from tetherbar import cli
from tetherbar.viz import figures

PANELS_2D = [fn for _, fn, is_3d in figures.PANELS if not is_3d]
#: Panels that overlay the authors' stored run (the others have no such columns).
WITH_AUTHORS = {
    figures.plot_position_error: 3,
    figures.plot_attitude_error: 3,
    figures.plot_throttles: 2,
    figures.plot_angular_velocities: 6,
    figures.plot_tensions: 2,
}
EXPECTED_FILES = [f"{stem}.png" for stem, _, _ in figures.PANELS] + ["fig4_overview.png"]


@pytest.fixture(scope="module")
def short_run() -> tb.SimulationResult:
    s = tb.paper.setup("exact")
    ctrl = tb.Controller(s.params, s.gains, s.reference, mode=s.mode)
    res = tb.simulate(s.params, ctrl, s.zbar0, 0.5)
    assert res.success, res.message
    return res


@pytest.fixture(scope="module")
def authors() -> dict[str, Any]:
    return tb.paper.load_authors_run()


def _nonempty_lines(ax: Axes) -> list[Any]:
    return [ln for ln in ax.get_lines() if np.asarray(ln.get_xdata()).size > 0]


# --- panels -----------------------------------------------------------------------------------


@pytest.mark.parametrize("plot", PANELS_2D, ids=lambda f: f.__name__)
def test_panel_draws_into_given_axes(plot: Any, short_run: tb.SimulationResult) -> None:
    ax = Figure().add_subplot()
    out = plot(short_run, ax, label="exact mode")
    assert out is ax
    assert _nonempty_lines(ax)
    assert ax.get_title()
    assert ax.get_xlabel() == "time (s)" or plot is figures.plot_trajectory_top
    assert "(" in ax.get_ylabel()  # a unit, or "(dimensionless)"
    legends = [a.get_legend() for a in ax.figure.axes if a.get_legend() is not None]
    texts = {t.get_text() for leg in legends for t in leg.get_texts()}
    assert "exact mode" in texts


def test_trajectory_3d_draws_into_given_axes(short_run: tb.SimulationResult) -> None:
    ax = Figure().add_subplot(projection="3d")
    out = figures.plot_trajectory(short_run, ax, params=tb.SystemParams.paper(), snapshots=3)
    assert out is ax
    lines = _nonempty_lines(ax)
    # reference, bar centre, two vehicles, and per snapshot a bar, two cables, two vehicles
    assert len(lines) == 4 + 3 * 5
    assert "z (m)" in ax.get_zlabel()  # type: ignore[attr-defined]


def test_trajectory_snapshot_geometry(short_run: tb.SimulationResult) -> None:
    """The bar is drawn from p - 0.6 n to p + 0.6 n (paper: |d_i| <= 0.55), the cables end at
    the attachment points p + d_i n."""
    ax = Figure().add_subplot(projection="3d")
    figures.plot_trajectory(short_run, ax, snapshots=1)
    z = short_run.state[0]
    p, n = z[0:3], z[3:6]
    bar = [ln for ln in ax.get_lines() if ln.get_gid() == "bar (snapshots)"]
    cables = [ln for ln in ax.get_lines() if ln.get_gid() == "cables"]
    ends = np.asarray(bar[0].get_data_3d()).T
    np.testing.assert_allclose(ends, [p - 0.6 * n, p + 0.6 * n], atol=1e-12)
    for cable, d, i in zip(cables, (0.45, -0.55), (6, 9), strict=True):
        pts = np.asarray(cable.get_data_3d()).T
        np.testing.assert_allclose(pts, [z[i : i + 3], p + d * n], atol=1e-12)


def test_trajectory_rejects_2d_axes(short_run: tb.SimulationResult) -> None:
    with pytest.raises(ValueError, match="3-D axes"):
        figures.plot_trajectory(short_run, Figure().add_subplot())


@pytest.mark.parametrize("plot", list(WITH_AUTHORS), ids=lambda f: f.__name__)
def test_authors_overlay_is_dashed_with_gaps(
    plot: Any, short_run: tb.SimulationResult, authors: dict[str, Any]
) -> None:
    ax = Figure().add_subplot()
    plot(short_run, ax, authors=authors, label="exact mode")
    theirs = [ln for ln in ax.get_lines() if ln.get_label() == "authors"]
    assert len(theirs) == WITH_AUTHORS[plot]
    assert all(ln.get_linestyle() == "--" for ln in theirs)
    ours = [ln for ln in ax.get_lines() if ln.get_label() == "exact mode"]
    assert all(ln.get_linestyle() == "-" for ln in ours)
    # The authors' clipped samples stay NaN (drawn as gaps), not dropped or filled.
    t = np.concatenate([np.asarray(ln.get_xdata(), dtype=float) for ln in theirs])
    assert t.size == WITH_AUTHORS[plot] * len(authors["t_s"])


def test_overlay_gives_each_run_a_style(short_run: tb.SimulationResult) -> None:
    ax = Figure().add_subplot()
    figures.plot_tensions(short_run, ax, label="first")
    figures.plot_tensions(short_run, ax, label="second")
    styles = {ln.get_label(): ln.get_linestyle() for ln in ax.get_lines()}
    assert styles["first"] != styles["second"]
    legend = ax.get_legend()
    assert legend is not None
    assert [t.get_text() for t in legend.get_texts()] == ["T1", "T2", "first", "second"]


def test_panels_need_the_vehicle_loop(short_run: tb.SimulationResult) -> None:
    no_vehicles = dataclasses.replace(short_run, gamma=None, U=None, omega_r=None)
    for plot in (figures.plot_attitude_error, figures.plot_throttles,
                 figures.plot_angular_velocities):  # fmt: skip
        with pytest.raises(ValueError, match="fully actuated"):
            plot(no_vehicles, Figure().add_subplot())
    # The margins panel drops n_i . r_i instead.
    ax = figures.plot_margins(dataclasses.replace(short_run, n_dot_r=None), Figure().add_subplot())
    assert len(_nonempty_lines(ax)) == 2


# --- the paper command ------------------------------------------------------------------------


#: The exact-mode run of ``paper_run``, s: shortened from the preset's 30 s so that the default
#: suite stays fast (the paper-mode run is the authors' whole 12.99 s);
#: ``test_the_full_paper_command`` (slow) runs the command as ``make run`` does.
EXACT_S = 3.0


def _paper(out: Path, exact_s: float | None) -> dict[str, Any]:
    from tetherbar.cli.commands import paper

    stdout, stderr = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        if exact_s is not None:
            mp.setitem(paper.RUNS, "exact mode", ("paper-circle", (f"duration={exact_s}",)))
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = cli.main(["paper", "--out", str(out)])
    return {"code": code, "out": out, "stdout": stdout.getvalue(), "stderr": stderr.getvalue()}


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _paper(tmp_path_factory.mktemp("paper"), EXACT_S)


@pytest.mark.slow
def test_the_full_paper_command(tmp_path: Path) -> None:
    """``make run``: both runs in full (about 40 s with the video)."""
    run = _paper(tmp_path, None)
    assert run["code"] == 0, run["stderr"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["runs"]["exact mode"]["t_final_s"] == pytest.approx(30.0)
    assert summary["runs"]["exact mode"]["final_position_error_m"] < 1e-6
    assert tb.results.load_result(tmp_path / "result.npz").t[-1] == pytest.approx(30.0)
    assert (tmp_path / "flight.mp4").stat().st_size > 100_000


def test_paper_command_succeeds(paper_run: dict[str, Any]) -> None:
    assert paper_run["code"] == 0, paper_run["stderr"]


def test_paper_command_writes_the_figures(paper_run: dict[str, Any]) -> None:
    out: Path = paper_run["out"]
    for name in EXPECTED_FILES:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", name
        assert len(data) > 20_000, f"{name} is only {len(data)} bytes"


def test_paper_command_writes_the_video_and_the_report(paper_run: dict[str, Any]) -> None:
    """The main job also gives the exact-mode flight as a video and an offline report."""
    out: Path = paper_run["out"]
    video = (out / "flight.mp4").read_bytes()
    assert video[4:8] == b"ftyp" and len(video) > 100_000
    html = (out / "report.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html") and "http://" not in html


def test_paper_output_is_a_source_for_report_and_animate(
    paper_run: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``make run`` (tetherbar paper --out out) leaves the exact-mode run and its scenario, so
    that ``tetherbar report out`` and ``tetherbar animate out`` work on its directory."""
    from PIL import Image

    from tetherbar import config as sc

    out: Path = paper_run["out"]
    res = tb.results.load_result(out / "result.npz")
    assert res.success and res.mode == "exact" and res.t[-1] == pytest.approx(EXACT_S)
    expected = sc.load_scenario("paper-circle", [f"duration={EXACT_S}"])
    assert sc.load_scenario(out / "scenario.toml") == expected
    page = tmp_path / "report.html"
    assert cli.main(["report", str(out), "--out", str(page), "--quiet"]) == 0
    text = page.read_text()
    assert "paper-circle" in text and "runs.paper mode" not in text  # paper's summary unused
    assert '"n_ref":[' in text  # the reference read from scenario.toml: the ghost bar
    gif = tmp_path / "flight.gif"
    assert cli.main(["animate", str(out), "--out", str(gif), "--fps", "1", "--dpi", "20",
                     "--quiet"]) == 0  # fmt: skip
    with Image.open(gif) as im:
        assert im.n_frames == int(EXACT_S) + 1  # one frame per second
    assert capsys.readouterr().err == ""


def test_paper_rerun_removes_its_earlier_files(
    short_run: tb.SimulationResult,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A rerun (here --no-video) leaves no video, report or figure of the earlier run beside
    the new results; the user's own files stay."""
    monkeypatch.setattr(tb.config.Scenario, "simulate", lambda self, **kwargs: short_run)
    monkeypatch.setattr(figures, "fig4", lambda *args, **kwargs: [])  # drawing tested above
    # every format --format can write is the command's own, PDF and SVG included
    stale = ["flight.mp4", "report.html", "fig4_a_trajectory.png", "fig4_a_trajectory.pdf",
             "fig4_overview.svg", "summary.md"]  # fmt: skip
    for name in [*stale, "notes.txt", "fig4_notes.txt"]:
        (tmp_path / name).write_text("from an earlier run")
    assert cli.main(["paper", "--out", str(tmp_path), "--quiet", "--no-video"]) == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {"notes.txt", "fig4_notes.txt", "summary.json", "summary.md", "result.npz",
                     "scenario.toml", "paper-fig4.npz", "paper-fig4.toml"}  # fmt: skip
    assert (tmp_path / "summary.md").read_text() != "from an earlier run"
    assert tb.results.load_result(tmp_path / "result.npz").t[-1] == short_run.t[-1]


def test_paper_command_summary_json(paper_run: dict[str, Any]) -> None:
    summary = json.loads((paper_run["out"] / "summary.json").read_text())
    runs = summary["runs"]
    assert {label: r["status"] for label, r in runs.items()} == {
        "paper mode": "SUCCESS",
        "exact mode": "SUCCESS",
    }
    assert runs["paper mode"]["t_final_s"] == pytest.approx(12.99)
    assert runs["exact mode"]["t_final_s"] == pytest.approx(EXACT_S)
    assert summary["files"] == EXPECTED_FILES

    vs = summary["paper_mode_vs_authors"]
    assert vs["samples"] == 1300
    dev = vs["max_abs_deviation"]
    columns = [c for c in tb.paper.load_authors_run() if c != "t_s"]
    assert sorted(dev) == sorted(columns)
    # The authors' data carry about 10 significant digits. theta starts at 180 deg, where
    # arccos turns a rounding of n . n* into a larger angle: its deviation is ~1e-6 deg.
    assert dev["theta_deg"] <= 2e-6
    others = {c: v for c, v in dev.items() if c != "theta_deg"}
    # Paper mode's nested finite differences amplify rounding (a 1e-15 change of z(0) moves
    # omega_r by 3e-8): another CPU or CasADi build may differ by ~1e-7. Bound: the data's 1e-6.
    assert max(others.values()) <= 1e-6, others


def test_paper_command_prints_the_markdown_table(paper_run: dict[str, Any]) -> None:
    printed = paper_run["stdout"]
    assert "## Paper mode vs the authors' run" in printed
    assert "## Exact mode vs paper mode" in printed
    assert "| theta_deg |" in printed
    assert "| final theta (deg) |" in printed
    assert printed in (paper_run["out"] / "summary.md").read_text()
    assert "Traceback" not in paper_run["stderr"]


def test_run_outside_the_domain_returns_1(
    short_run: tb.SimulationResult,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A run that stops early still gets its files; the exit status is 1 and the run's message
    is printed."""
    slack = dataclasses.replace(
        short_run, status=tb.Status.CABLE_SLACK, message="cable 1 went slack at t = 0.5 s"
    )
    monkeypatch.setattr(tb.config.Scenario, "simulate", lambda self, **kwargs: slack)
    monkeypatch.setattr(figures, "fig4", lambda *args, **kwargs: [])  # drawing tested above
    assert cli.main(["paper", "--out", str(tmp_path), "--quiet"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""  # --quiet
    assert "cable 1 went slack at t = 0.5 s" in captured.err
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["runs"]["paper mode"]["status"] == "CABLE_SLACK"
    assert summary["paper_mode_vs_authors"]["samples"] == len(short_run.t)


def test_controller_domain_error_returns_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise tb.IllPosedError(0.0, "the desired force of cable 1 vanished")

    monkeypatch.setattr(tb.config.Scenario, "simulate", refuse)
    assert cli.main(["paper", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "cable 1 vanished" in err and "Traceback" not in err


# --- usage errors -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv", [["frobnicate"], [], ["paper", "--no-such-option"], ["paper", "--out"]]
)
def test_bad_usage_returns_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "usage:" in err
    assert "Traceback" not in err


def test_unwritable_output_dir_returns_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("")
    assert cli.main(["paper", "--out", str(not_a_dir / "sub")]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err


def test_help_returns_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["paper", "--help"]) == 0
    assert "--out DIR" in capsys.readouterr().out
    assert cli.main(["--help"]) == 0
    text = capsys.readouterr().out
    assert "exit status:" in text and "a bug" in text and "output directories:" in text


def test_a_bad_option_prints_the_subcommands_usage(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["paper", "--no-such-option"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: tetherbar paper [-h]")
    assert err.strip().splitlines()[-1] == (
        "tetherbar paper: error: unrecognized arguments: --no-such-option"
    )


def test_python_dash_m() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "tetherbar", "--version"], capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("tetherbar ")


def test_importing_tetherbar_does_not_import_matplotlib() -> None:
    code = "import sys, tetherbar, tetherbar.cli; print('matplotlib' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.stdout.strip() == "False", done.stderr
