"""The animation (tetherbar.viz.animation), the HTML report (tetherbar.viz.report) and the
``animate`` and ``report`` commands.

One short exact-mode run (1 s of the paper's scenario) is shared by the module. The animation
is read back with imageio (frame count, codec, pixel format, content); the report is opened in
a real headless browser (Debian's chromium) with no network, which must draw the 3-D view and
every plot without a JavaScript error, survive scripted interaction (rotate, zoom, scrub,
hover, click, play), and produce a screenshot that is not blank.
"""

from __future__ import annotations

import dataclasses
import html.parser
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import matplotlib.image
import numpy as np
import pytest

import tetherbar as tb
from tetherbar import cli
from tetherbar.viz import animation, report


def _video() -> tuple[Any, Any]:
    """imageio.v3 and imageio_ffmpeg (the ``video`` extra), or skip the animation test."""
    reason = "the video extra (imageio, imageio-ffmpeg) is not installed: pip install '.[video]'"
    return (pytest.importorskip("imageio.v3", reason=reason),
            pytest.importorskip("imageio_ffmpeg", reason=reason))  # fmt: skip


CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome")
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
    "--disable-quic",
    "--disable-extensions",
    "--disable-default-apps",
    "--mute-audio",
    # Any request that escapes the page's own offline policy goes nowhere.
    "--proxy-server=127.0.0.1:9",
    "--proxy-bypass-list=<-loopback>",
)


@pytest.fixture(scope="module")
def setup() -> tb.config.Setup:
    return tb.paper.setup("exact", t_final=1.0)


@pytest.fixture(scope="module")
def run(setup: tb.config.Setup) -> tb.SimulationResult:
    ctrl = tb.Controller(setup.params, setup.gains, setup.reference, mode=setup.mode)
    res = tb.simulate(setup.params, ctrl, setup.zbar0, setup.t_final)
    assert res.success, res.message
    return res


# --- frames, attachment points ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("duration", "fps", "speed", "expected"),
    [(1.0, 30, 1.0, 31), (1.0, 10, 1.0, 11), (1.0, 30, 2.0, 16), (1.0, 4, 0.5, 9), (0.0, 30, 1, 1)],
)
def test_frame_times(duration: float, fps: float, speed: float, expected: int) -> None:
    t = np.linspace(0.0, duration, 101)
    times = animation.frame_times(_fake(t), fps, speed)
    assert len(times) == expected
    assert times[0] == 0.0 and times[-1] <= duration + 1e-12
    np.testing.assert_allclose(np.diff(times), speed / fps, rtol=1e-12)


def _fake(t: np.ndarray) -> Any:  # frame_times only reads .t
    return SimpleNamespace(t=t)


@pytest.mark.parametrize(("name", "value"), [("fps", 0), ("speed", -1.0), ("fps", float("nan"))])
def test_frame_times_rejects_bad_rates(name: str, value: float) -> None:
    kwargs = {"fps": 30.0, "speed": 1.0, name: value}
    with pytest.raises(ValueError, match=name):
        animation.frame_times(_fake(np.linspace(0, 1, 5)), **kwargs)


def test_attachment_distances_recovered_from_the_trajectory(
    run: tb.SimulationResult, setup: tb.config.Setup
) -> None:
    # The constraint |p_i - p - d_i n| = l_i holds to the integrator's tolerance (1e-10), and
    # the bar's swing in the first second makes n.(p_i - p) vary by centimetres: d_i to 1e-6.
    d1, d2 = animation.attachment_distances(run)
    assert d1 == pytest.approx(setup.params.d1, abs=1e-6)
    assert d2 == pytest.approx(setup.params.d2, abs=1e-6)
    assert animation.attachment_distances(run, setup.params) == (setup.params.d1, setup.params.d2)


# --- the animation ---------------------------------------------------------------------------


def _frame_stats(frame: np.ndarray) -> tuple[float, int]:
    """Pixel variance, and the number of clearly coloured (not grey) pixels."""
    rgb = frame[..., :3].astype(int)
    chroma = rgb.max(axis=-1) - rgb.min(axis=-1)
    return float(rgb.var()), int((chroma > 60).sum())


def test_animation_mp4_is_playable_with_the_expected_frames(
    run: tb.SimulationResult, setup: tb.config.Setup, tmp_path: Path
) -> None:
    imageio, imageio_ffmpeg = _video()
    path = animation.animate(run, tmp_path / "sub" / "flight.mp4", params=setup.params,
                             reference=setup.reference, fps=15, dpi=50)  # fmt: skip
    expected = len(animation.frame_times(run, 15))
    assert expected == 16
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))  # decodes every frame
    assert frames == expected
    assert seconds == pytest.approx(expected / 15, abs=0.07)
    meta = imageio_ffmpeg.read_frames(str(path)).__next__()
    assert meta["codec"] == "h264"
    assert meta["pix_fmt"].startswith("yuv420p")
    assert meta["size"] == (400, 300)
    last = imageio.imread(path, index=expected - 1, plugin="FFMPEG")
    variance, coloured = _frame_stats(last)
    assert variance > 100 and coloured > 200  # the scene, not a blank frame


def _gif_frames(path: Path) -> tuple[list[np.ndarray], list[int], Any]:
    """The frames (RGB), their durations (ms) and the loop count of a GIF, read with Pillow."""
    from PIL import Image

    with Image.open(path) as im:
        frames, durations = [], []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
            durations.append(im.info["duration"])
        return frames, durations, im.info.get("loop")


def test_animation_gif_frames_and_odd_sizes(run: tb.SimulationResult, tmp_path: Path) -> None:
    # 3.33 x 2.21 in at 100 dpi is 333 x 221 px: rounded to even sizes, as MP4 needs too.
    path = animation.animate(run, tmp_path / "flight.gif", fps=8, speed=0.5, dpi=100,
                             size=(3.33, 2.21))  # fmt: skip
    frames, durations, loop = _gif_frames(path)
    assert len(frames) == len(animation.frame_times(run, 8, 0.5)) == 17
    assert loop == 0  # plays for ever
    # 8 fps: 12.5 hundredths of a second a frame, rounded on the cumulative clock
    assert durations == [10 * d for d in animation.gif_delays(17, 8)]
    assert set(durations) == {120, 130} and sum(durations) == 10 * round(100 * 17 / 8)
    h, w = frames[0].shape[:2]
    assert h % 2 == 0 and w % 2 == 0 and abs(w - 333) <= 1 and abs(h - 221) <= 1
    first, last = frames[0], frames[-1]
    assert not np.array_equal(first, last)  # the bar moves, the time stamp changes
    variance, coloured = _frame_stats(last)
    assert variance > 100 and coloured > 50


@pytest.mark.parametrize("fps", [1.0, 7.0, 24.0, 29.97, 30.0, 50.0])
def test_gif_delays_keep_the_clock(fps: float) -> None:
    delays = animation.gif_delays(1000, fps)
    assert sum(delays) == round(100 * 1000 / fps)  # no drift over 1000 frames
    assert min(delays) >= 2 and max(delays) - min(delays) <= 1


def test_gif_needs_no_ffmpeg(
    run: tb.SimulationResult,
    setup: tb.config.Setup,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """With imageio-ffmpeg and every ffmpeg binary out of reach, a GIF is still written (by
    the API and by the command), and an MP4 is refused with a message saying what to install."""
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import imageio_ffmpeg fails
    monkeypatch.setenv("PATH", str(tmp_path / "empty-path"))
    monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(tmp_path / "no-ffmpeg"))
    with pytest.raises(ImportError):
        animation.animate(run, tmp_path / "flight.mp4", fps=5, dpi=20)
    path = animation.animate(run, tmp_path / "flight.gif", params=setup.params,
                             reference=setup.reference, fps=10, dpi=30)  # fmt: skip
    frames, durations, _ = _gif_frames(path)
    assert len(frames) == len(animation.frame_times(run, 10)) == 11 and set(durations) == {100}
    assert _frame_stats(frames[-1])[0] > 100

    folder = tmp_path / "run"
    folder.mkdir()
    tb.results.save_result(run, folder / "result.npz")
    out = tmp_path / "cli.gif"
    assert cli.main(["animate", str(folder), "--out", str(out), "--fps", "5", "--dpi", "20"]) == 0
    assert len(_gif_frames(out)[0]) == 6 and "6 frames" in capsys.readouterr().err
    assert cli.main(["animate", str(folder)]) == 2  # flight.mp4
    err = capsys.readouterr().err
    assert "imageio-ffmpeg" in err and "GIF" in err and "Traceback" not in err


def test_animation_bounds(run: tb.SimulationResult, tmp_path: Path) -> None:
    long = _fake(np.linspace(0.0, 1e6, 11))
    with pytest.raises(ValueError, match=r"fps = 30 and speed = 1 give 3e\+07 frames"):
        animation.frame_times(long, 30.0)
    assert len(animation.frame_times(long, 1.0, speed=100.0)) == 10_001
    with pytest.raises(ValueError, match="at most 50 for a GIF"):
        animation.animate(run, tmp_path / "f.gif", fps=60)
    with pytest.raises(ValueError, match="pixels"):
        animation.animate(run, tmp_path / "f.gif", dpi=2000)
    assert not list(tmp_path.iterdir())  # refused before any file is opened


def test_animation_rejects_unknown_extensions(run: tb.SimulationResult, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.mp4 or \.gif"):
        animation.animate(run, tmp_path / "flight.avi")
    with pytest.raises(ValueError, match="dpi"):
        animation.animate(run, tmp_path / "flight.gif", dpi=0)


def test_fully_actuated_runs_are_drawn_too(setup: tb.config.Setup, tmp_path: Path) -> None:
    # No thrust directions nor throttles: the arrows are ucl, the throttle plots are left out.
    ctrl = tb.Controller(setup.params, setup.gains, setup.reference, mode="exact")
    res = tb.simulate_fully_actuated(setup.params, ctrl, setup.zbar0[:24], 0.3)
    assert res.U is None and res.state.shape[1] == 24
    path = animation.animate(res, tmp_path / "fa.gif", fps=10, dpi=30)
    assert len(_gif_frames(path)[0]) == 4
    data = _embedded(report.write_report(res, tmp_path / "fa.html").read_text())
    ids = {p["id"] for p in data["panels"]}
    assert "throttles" not in ids and "throttle_margin" not in ids and "tensions" in ids


# --- the report: content ---------------------------------------------------------------------


def _embedded(text: str) -> dict[str, Any]:
    m = re.search(r'<script type="application/json" id="tb-data">(.*?)</script>', text, re.S)
    assert m is not None
    data: dict[str, Any] = json.loads(m.group(1))
    return data


def test_report_is_self_contained(
    run: tb.SimulationResult, setup: tb.config.Setup, tmp_path: Path
) -> None:
    scenario = 'name = "a <test> & scenario"\nmode = "exact"\n'
    path = report.write_report(run, tmp_path / "r" / "report.html", scenario_text=scenario,
                               reference=setup.reference, params=setup.params,
                               max_samples=40)  # fmt: skip
    text = path.read_text(encoding="utf-8")
    # Nothing to fetch: no URL, no external script, style or image, and a policy forbidding it.
    assert not re.search(r"https?://|//cdn|<link|<img|\bsrc=", text)
    assert "default-src 'none'" in text
    assert "a &lt;test&gt; &amp; scenario" in text  # the scenario, escaped
    # its name in the header too (as for tetherbar paper's paper-circle), escaped as well
    assert "scenario <b>a &lt;test&gt; &amp; scenario</b>" in text
    assert "<test>" not in text
    data = _embedded(text)
    assert data["samples"] == {"embedded": 40, "total": len(run.t)}
    assert len(data["t"]) == 40 and data["t"][0] == 0.0 and data["t"][-1] == pytest.approx(1.0)
    ids = [p["id"] for p in data["panels"]]
    assert ids == ["position_error", "attitude_error", "vehicle_forces", "throttles",
                   "angular_velocities", "tensions", "lyapunov", "force_margins",
                   "throttle_margin"]  # fmt: skip
    for panel in data["panels"]:
        for s in panel["series"]:
            assert len(s["y"]) == 40
    assert len(data["scene"]["p"]) == 3 * 40 and len(data["scene"]["n_ref"]) == 3 * 40
    # The embedded position error is the result's, at the kept samples.
    kept = np.unique(np.linspace(0, len(run.t) - 1, 40).round().astype(int))
    ex = np.array(data["panels"][0]["series"][0]["y"])
    np.testing.assert_allclose(ex, run.e_p[kept, 0], rtol=1e-5, atol=1e-12)
    assert "max_constraint_drift" in text  # the summary table


def test_report_without_reference_nor_scenario(run: tb.SimulationResult, tmp_path: Path) -> None:
    text = report.write_report(run, tmp_path / "report.html").read_text()
    data = _embedded(text)
    assert data["scene"]["n_ref"] is None
    assert len(data["t"]) == len(run.t)  # 101 samples: none dropped
    assert "No scenario was given" in text


# --- the report in a browser -----------------------------------------------------------------


def _chromium() -> str:
    for name in CHROMIUM_CANDIDATES:
        found = shutil.which(name) if not os.path.isabs(name) else name
        if found and os.access(found, os.X_OK):
            return found
    pytest.skip("no chromium binary (/usr/bin/chromium, chromium, google-chrome) on this machine")


def _browser(page: Path, tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    profile = tmp_path / f"profile-{len(list(tmp_path.glob('profile-*')))}"
    cmd = [_chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args, page.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=90, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


class _Dom(html.parser.HTMLParser):
    """The ``<body>`` attributes and the text of ``#tb-errors`` of a dumped DOM."""

    def __init__(self) -> None:
        super().__init__()
        self.body: dict[str, str] = {}
        self.errors = ""
        self.errors_hidden = True
        self._in_errors = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "body":
            self.body = a
        if a.get("id") == "tb-errors":
            self._in_errors = True
            self.errors_hidden = "hidden" in a

    def handle_endtag(self, tag: str) -> None:
        self._in_errors = False

    def handle_data(self, data: str) -> None:
        if self._in_errors:
            self.errors += data


def _dom(text: str) -> _Dom:
    d = _Dom()
    d.feed(text)
    return d


#: Scripted use of the page: drag, wheel, views, follow, slider, hover, legend, click, play.
INTERACTION = """
<script>
(function () {
  const out = {};
  const scene = document.getElementById("tb-scene"), r = scene.getBoundingClientRect();
  const pointer = (type, x, y, extra) => scene.dispatchEvent(new PointerEvent(type, Object.assign(
    {clientX: r.left + x, clientY: r.top + y, pointerId: 7, bubbles: true, button: 0}, extra)));
  const image = () => scene.toDataURL();
  let before = image();
  pointer("pointerdown", 300, 200, {}); pointer("pointermove", 380, 240, {});
  pointer("pointerup", 380, 240, {});
  out.rotated = image() !== before; before = image();
  scene.dispatchEvent(new WheelEvent("wheel", {deltaY: -400, bubbles: true, cancelable: true}));
  out.zoomed = image() !== before; before = image();
  pointer("pointerdown", 300, 200, {shiftKey: true}); pointer("pointermove", 340, 200, {});
  pointer("pointerup", 340, 200, {});
  out.panned = image() !== before;
  for (const b of document.querySelectorAll("[data-view]")) b.click();
  document.getElementById("tb-follow").click();
  scene.dispatchEvent(new MouseEvent("dblclick", {bubbles: true}));
  const slider = document.getElementById("tb-slider");
  slider.value = 5000; slider.dispatchEvent(new Event("input"));
  out.scrubbed = document.getElementById("tb-time").textContent;
  const plot = document.querySelector("#plot-tensions canvas"), pr = plot.getBoundingClientRect();
  plot.dispatchEvent(new MouseEvent("mousemove", {clientX: pr.left + pr.width * 0.3,
    clientY: pr.top + pr.height * 0.6, bubbles: true}));
  out.tip = document.querySelector("#plot-tensions .tip").textContent;
  plot.dispatchEvent(new MouseEvent("click", {clientX: pr.left + pr.width * 0.3,
    clientY: pr.top + pr.height * 0.6, bubbles: true}));
  out.clicked = document.getElementById("tb-time").textContent;
  const play = document.getElementById("tb-play");
  play.click();
  out.playlabel = play.textContent;
  setTimeout(() => {
    out.played = document.getElementById("tb-time").textContent;
    play.click();
    for (const [k, v] of Object.entries(out)) document.body.dataset["ui" + k] = String(v);
    document.body.dataset.interaction = "done";
  }, 400);
})();
</script>
"""


@pytest.fixture(scope="module")
def report_page(
    run: tb.SimulationResult, setup: tb.config.Setup, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    folder = tmp_path_factory.mktemp("report")
    return report.write_report(run, folder / "report.html", scenario_text="mode = 'exact'\n",
                               reference=setup.reference, params=setup.params)  # fmt: skip


def test_report_draws_in_a_browser_without_errors(report_page: Path, tmp_path: Path) -> None:
    proc = _browser(report_page, tmp_path, "--dump-dom", "--virtual-time-budget=2000")
    dom = _dom(proc.stdout)
    assert dom.body.get("data-render") == "ok", (dom.body, dom.errors)
    assert dom.errors.strip() == "" and dom.errors_hidden
    assert int(dom.body["data-scene-pixels"]) > 3000  # bar, cables, vehicles, grid, paths
    assert dom.body["data-plots"] == "9"
    assert dom.body["data-plots-drawn"] == "9"  # every plot has coloured lines


def test_report_screenshot_is_not_blank(report_page: Path, tmp_path: Path) -> None:
    shot = tmp_path / "report.png"
    _browser(report_page, tmp_path, f"--screenshot={shot}", "--window-size=1400,1000",
             "--virtual-time-budget=2000")  # fmt: skip
    image = np.round(255 * matplotlib.image.imread(shot)).astype(np.uint8)
    assert image.shape[:2] == (1000, 1400)
    variance, coloured = _frame_stats(image)
    assert variance > 200
    assert coloured > 2000  # the status banner, the paths, the vehicles, the plots' lines


def test_report_survives_interaction(report_page: Path, tmp_path: Path) -> None:
    page = tmp_path / "interactive.html"
    page.write_text(report_page.read_text().replace("</body>", INTERACTION + "</body>"))
    proc = _browser(page, tmp_path, "--dump-dom", "--virtual-time-budget=3000")
    dom = _dom(proc.stdout)
    body = dom.body
    assert body.get("data-render") == "ok", (body, dom.errors)
    assert body.get("data-interaction") == "done", body
    assert body["data-uirotated"] == body["data-uizoomed"] == body["data-uipanned"] == "true"
    assert body["data-uiscrubbed"] == "0.50 s"
    assert "T1 = " in body["data-uitip"] and "T2 = " in body["data-uitip"]
    assert body["data-uiclicked"] != "0.50 s"  # a click on a plot moved the time
    assert "pause" in body["data-uiplaylabel"]
    assert body["data-uiplayed"] != body["data-uiclicked"]  # playback advanced the time


#: Measures each plot's title: an HTML heading that must fit inside its plot's box.
TITLES = """
<script>
window.addEventListener("load", () => setTimeout(() => {
  const heads = [...document.querySelectorAll("#tb-plots .plot h3.plot-title")];
  const cut = heads.filter((h) => {
    const box = h.parentElement.getBoundingClientRect(), r = h.getBoundingClientRect();
    return h.scrollWidth > h.clientWidth + 1 || r.left < box.left || r.right > box.right + 1;
  });
  document.body.dataset.titles = String(heads.length);
  document.body.dataset.titlesCut = cut.map((h) => h.textContent).join(" | ");
}, 100));
</script>
"""


@pytest.mark.parametrize("width", [1400, 500])
def test_report_plot_titles_are_not_cut_off(report_page: Path, tmp_path: Path, width: int) -> None:
    """The titles are headings above the plots (they wrap), not text drawn into the canvas
    (where the longest was cut off at the right edge); a narrow window included."""
    page = tmp_path / "titles.html"
    page.write_text(report_page.read_text().replace("</body>", TITLES + "</body>"))
    proc = _browser(page, tmp_path, "--dump-dom", f"--window-size={width},900",
                    "--virtual-time-budget=2000")  # fmt: skip
    body = _dom(proc.stdout).body
    assert body.get("data-render") == "ok", body
    assert body.get("data-titles") == "9"
    assert body.get("data-titles-cut") == "", body.get("data-titles-cut")


def test_report_template_draws_no_title_into_a_canvas() -> None:
    js = (Path(report.__file__).parent / "templates" / "report.js").read_text()
    assert "fillText(panel.title" not in js and "heading.textContent = panel.title" in js


def test_the_browser_test_catches_errors_and_network_use(report_page: Path, tmp_path: Path) -> None:
    # The checks above could not fail if the page's error capture did not work: a script error
    # and an attempt to load a remote image must both be reported.
    page = tmp_path / "broken.html"
    broken = '<img src="https://example.invalid/x.png"><script>notDefined();</script>'
    page.write_text(report_page.read_text().replace("</body>", broken + "</body>"))
    dom = _dom(_browser(page, tmp_path, "--dump-dom", "--virtual-time-budget=2000").stdout)
    assert dom.body.get("data-render") == "error"
    assert not dom.errors_hidden
    assert "notDefined" in dom.errors
    assert "blocked by the page's offline policy: https://example.invalid/x.png" in dom.errors


# --- the commands ----------------------------------------------------------------------------


@pytest.fixture()
def run_dir(run: tb.SimulationResult, tmp_path: Path) -> Path:
    folder = tmp_path / "run"
    folder.mkdir()
    tb.results.save_result(run, folder / "result.npz")
    (folder / "summary.json").write_text(json.dumps({"status": "SUCCESS", "extra_key": 1.5}))
    return folder


def test_report_command_on_a_directory(run_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["report", str(run_dir)]) == 0
    text = (run_dir / "report.html").read_text()
    assert "extra_key" in text  # summary.json's rows join the result's summary
    assert "wrote" in capsys.readouterr().err
    out = run_dir / "elsewhere" / "r.html"
    assert cli.main(["report", str(run_dir / "result.npz"), "--out", str(out), "--quiet",
                     "--title", "My run", "--max-samples", "20"]) == 0  # fmt: skip
    text = out.read_text()
    assert "<title>My run</title>" in text and _embedded(text)["samples"]["embedded"] == 20
    assert capsys.readouterr().err == ""


def test_animate_command_on_a_directory(
    run_dir: Path, run: tb.SimulationResult, capsys: pytest.CaptureFixture[str]
) -> None:
    out = run_dir / "flight.gif"
    args = ["animate", str(run_dir), "--out", str(out), "--fps", "6", "--dpi", "30"]
    assert cli.main(args) == 0
    assert len(_gif_frames(out)[0]) == len(animation.frame_times(run, 6)) == 7
    assert "7 frames" in capsys.readouterr().err


def test_commands_with_a_scenario_file_beside_the_result(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tb.config
    text = scenario.load_scenario("paper-circle", ["duration=1.0"]).to_toml()
    (run_dir / "scenario.toml").write_text(text)
    assert cli.main(["report", str(run_dir), "--quiet"]) == 0
    html_text = (run_dir / "report.html").read_text()
    assert _embedded(html_text)["scene"]["n_ref"] is not None  # the reference was read
    assert "fully resolved" in html_text or "[reference]" in html_text
    assert capsys.readouterr().err == ""


def test_commands_simulate_a_preset_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "preset.html"
    assert cli.main(["report", "paper-circle", "--set", "duration=0.2", "--out", str(out)]) == 0
    assert "simulating preset paper-circle" in capsys.readouterr().err
    assert _embedded(out.read_text())["scene"]["n_ref"] is not None


def test_a_scenario_that_leaves_the_domain_exits_1_and_keeps_the_file(
    run: tb.SimulationResult,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    scenario = tb.config
    slack = dataclasses.replace(run, status=tb.Status.CABLE_SLACK, t_event=1.0,
                                message="cable 2 went slack at t = 1 s")  # fmt: skip
    monkeypatch.setattr(scenario.Scenario, "simulate", lambda self, **kw: slack)
    out = tmp_path / "slack.html"
    assert cli.main(["report", "paper-circle", "--out", str(out), "--quiet"]) == 1
    assert "cable 2 went slack" in capsys.readouterr().err
    assert _embedded(out.read_text())["status"] == "CABLE_SLACK"


@pytest.mark.parametrize("command", ["animate", "report"])
def test_commands_bad_usage(
    command: str, run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "no-such-dir"
    assert cli.main([command, str(missing)]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "Traceback" not in err and len(err.strip().splitlines()) == 1

    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main([command, str(empty)]) == 2
    err = capsys.readouterr().err
    assert str(empty / "result.npz") in err and "Traceback" not in err

    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip file")
    assert cli.main([command, str(junk)]) == 2
    err = capsys.readouterr().err
    assert str(junk) in err and "not a result file" in err

    assert cli.main([command, str(run_dir), "--set", "gains.kp=2"]) == 2
    assert "--set" in capsys.readouterr().err


def test_animate_command_rejects_a_bad_extension(
    run_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["animate", str(run_dir), "--out", "flight.avi"]) == 2
    assert "flight.avi" in capsys.readouterr().err
    assert cli.main(["animate", str(run_dir), "--fps", "0"]) == 2
    assert "--fps" in capsys.readouterr().err
