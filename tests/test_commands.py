"""The scenario commands through ``tetherbar.cli.main([...])``, in-process: simulate, check,
presets, reproduce.

Every preset is run for 0.5 s (``--set duration=0.5``). Drawing the eleven Fig. 4 files takes
about 5 s of CPU per run, so one preset draws them (the drawing itself is tested in
test_viz_cli.py) and the others run with ``--figures none``; the files each run lists in its
summary are checked to exist either way.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import tetherbar as tb
from tetherbar import config as sc
from tetherbar.analysis.trajectory import read_csv
from tetherbar.cli import main
from tetherbar.cli.commands import paper as paper_command
from tetherbar.viz.figures import PANELS

PRESETS = sc.preset_names()
DATA_FILES = ["scenario.toml", "summary.json", "trajectory.csv", "result.npz"]
FIGURES = [f"{stem}.png" for stem, _, _ in PANELS] + ["fig4_overview.png"]
#: The preset whose run also draws the figures.
DRAWN = "paper-fig4"
#: A swing that the vehicle loop cannot follow: cable 1 at 80 deg from vertical swinging down
#: (away from the bar) at 6 rad/s; vehicle 1 thrusts along its cable and cannot turn fast
#: enough, so n1 . r1 reaches 0 after about 35 ms (THROTTLE_UNDEFINED).
SWING = """
name = "swing"
duration = 2.0

[initial]
kind = "pose"
n1 = [0.984807753012208, 0.0, 0.17364817766693041]  # 80 deg from vertical
omega1 = [0.0, 6.0, 0.0]                             # swinging down
"""


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def preset_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    root = tmp_path_factory.mktemp("presets")
    runs = {}
    for name in PRESETS:
        out = root / name
        figures = "png" if name == DRAWN else "none"
        code = main(["simulate", name, "--set", "duration=0.5", "--out", str(out),
                     "--figures", figures, "--quiet"])  # fmt: skip
        runs[name] = {"code": code, "out": out}
    return runs


# --- simulate: every preset -------------------------------------------------------------------


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_runs_and_writes_its_files(
    name: str, preset_runs: dict[str, dict[str, Any]]
) -> None:
    run = preset_runs[name]
    assert run["code"] == 0
    out: Path = run["out"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "SUCCESS", summary["message"]
    assert summary["scenario"] == name
    expected = DATA_FILES + (FIGURES if name == DRAWN else [])
    assert summary["files"] == expected
    for file in expected:
        assert (out / file).stat().st_size > 0, file
    if name == DRAWN:
        for file in FIGURES:
            assert (out / file).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("name", PRESETS)
def test_summary_agrees_with_the_trajectory(
    name: str, preset_runs: dict[str, dict[str, Any]]
) -> None:
    """summary.json says what trajectory.csv (written with 12 digits) and result.npz hold."""
    out: Path = preset_runs[name]["out"]
    s = json.loads((out / "summary.json").read_text())
    cols = read_csv(out / "trajectory.csv")

    def close(x: Any) -> Any:
        return pytest.approx(x, rel=1e-10, abs=1e-12)

    assert s["samples"] == len(cols["t_s"]) == 51
    assert s["t_final_s"] == close(cols["t_s"][-1]) == 0.5
    assert s["final_position_error_m"] == close(cols["e_norm_m"][-1])
    assert s["peak_position_error_m"] == close(cols["e_norm_m"].max())
    assert s["final_theta_deg"] == close(cols["theta_deg"][-1])
    assert s["peak_theta_deg"] == close(cols["theta_deg"].max())
    assert s["final_gamma_deg"] == close([cols["gamma1_deg"][-1], cols["gamma2_deg"][-1]])
    tensions = np.concatenate([cols["T1_N"], cols["T2_N"]])
    assert s["tension_min_N"] == close(tensions.min())
    assert s["tension_max_N"] == close(tensions.max())
    margins = np.concatenate([cols["n1_dot_r1"], cols["n2_dot_r2"]])
    assert s["min_n_dot_r"] == close(margins.min())
    cl = np.concatenate([cols["T1cl_norm_N"], cols["T2cl_norm_N"]])
    assert s["min_T_cl_norm_N"] == close(cl.min())
    assert s["max_constraint_drift"] == pytest.approx(cols["constraint_drift"].max(), rel=1e-10)
    wp = s["well_posedness"]
    assert wp["authors_slack_m_s2"] > wp["rigorous_slack_m_s2"] > 0.0
    assert s["wall_time_s"] > 0.0
    res = tb.results.load_result(out / "result.npz")
    np.testing.assert_allclose(res.t, cols["t_s"], rtol=1e-11)
    np.testing.assert_allclose(res.tensions[:, 0], cols["T1_N"], rtol=1e-11)
    np.testing.assert_allclose(res.state[:, 0:3], np.column_stack(
        [cols["p_x_m"], cols["p_y_m"], cols["p_z_m"]]), rtol=1e-11, atol=1e-14)  # fmt: skip


def test_trajectory_columns_are_named_with_units_and_consistent(
    preset_runs: dict[str, dict[str, Any]],
) -> None:
    """Named columns with units; the cable and reference columns agree with the state (the
    vehicles hang at p + d_i n + l_i n_i, and p_ref = p - e_p)."""
    cols = read_csv(preset_runs["point-to-point"]["out"] / "trajectory.csv")
    for name in ["t_s", "p_x_m", "n_x", "v_x_m_s", "omega_x_rad_s", "p1_x_m", "r1_z", "n2_y",
                 "p_ref_x_m", "n_ref_x", "e_x_m", "theta_deg", "gamma1_deg", "gamma2_deg",
                 "U1_N", "U2_N", "u1_x_N", "wr1x_rad_s", "wr2z_rad_s", "T1_N", "T2_N",
                 "T1cl_norm_N", "n1_dot_r1", "V1", "V4", "W4", "constraint_drift"]:  # fmt: skip
        assert name in cols, name
    xyz = "xyz"

    def vec(prefix: str, unit: str = "") -> np.ndarray:
        return np.column_stack([cols[f"{prefix}_{c}{unit}"] for c in xyz])

    p, n = vec("p", "_m"), vec("n")
    params = tb.SystemParams.paper()
    for i, (d, length) in enumerate(zip(params.attachments, params.cable_lengths, strict=True)):
        ni = vec(f"n{i + 1}")
        np.testing.assert_allclose(np.linalg.norm(ni, axis=1), 1.0, atol=1e-9)
        np.testing.assert_allclose(vec(f"p{i + 1}", "_m"), p + d * n + length * ni, atol=1e-10)
        r = vec(f"r{i + 1}")
        np.testing.assert_allclose(np.sum(ni * r, axis=1), cols[f"n{i + 1}_dot_r{i + 1}"],
                                   atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(vec("p_ref", "_m"), p - vec("e", "_m"), atol=1e-10)
    # theta = arccos(n . n*): compared as cosines (arccos amplifies the CSV's rounding near 0)
    np.testing.assert_allclose(np.sum(n * vec("n_ref"), axis=1), np.cos(np.radians(
        cols["theta_deg"])), atol=1e-10)  # fmt: skip


def test_scenario_toml_is_the_resolved_scenario(preset_runs: dict[str, dict[str, Any]]) -> None:
    out: Path = preset_runs["hover-step"]["out"]
    again = sc.load_scenario(out / "scenario.toml")
    assert again == sc.load_scenario("hover-step", ["duration=0.5"])
    assert again.duration == 0.5


# --- simulate: overrides, and a changed copy of a preset ----------------------------------------


def test_set_override_is_reflected_in_scenario_toml(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], preset_runs: dict[str, dict[str, Any]]
) -> None:
    out = tmp_path / "kp"
    code, stdout, _ = run_cli(["simulate", "hover-step", "--set", "duration=0.5", "--set",
                               "gains.kp=2.5", "--figures", "none", "--out", str(out)],
                              capsys)  # fmt: skip
    assert code == 0
    text = (out / "scenario.toml").read_text()
    assert re.search(r"^kp = 2\.5  #", text, re.M)
    assert re.search(r"^duration = 0\.5  #", text, re.M)
    assert sc.load_scenario(out / "scenario.toml").gains.kp == 2.5
    assert "status            SUCCESS" in stdout and str(out) in stdout
    ours = json.loads((out / "summary.json").read_text())
    base = json.loads((preset_runs["hover-step"]["out"] / "summary.json").read_text())
    assert ours["final_position_error_m"] != base["final_position_error_m"]


def test_change_a_gain_in_a_copy_of_a_preset(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], preset_runs: dict[str, dict[str, Any]]
) -> None:
    """The README's second step: copy a preset (here the resolved scenario.toml of a run of it),
    change a gain in the copy, run the copy, and see the difference. The copy keeps
    ``name = "hover-step"``, but its default directory is named after the file (out/mine), so
    the earlier run in out/hover-step is not overwritten."""
    base_dir: Path = preset_runs["hover-step"]["out"]
    earlier = Path("out") / "hover-step"  # the preset's default directory, in the test's cwd
    shutil.copytree(base_dir, earlier)
    before = {p.name: p.read_bytes() for p in earlier.iterdir()}
    copy = tmp_path / "mine.toml"
    text = (earlier / "scenario.toml").read_text()
    assert re.search(r'^name = "hover-step"', text, re.M)
    copy.write_text(re.sub(r"^kv = .*$", "kv = 3.0", text, count=1, flags=re.M))
    code, _, _ = run_cli(["simulate", str(copy), "--figures", "none", "--quiet"], capsys)
    assert code == 0
    out = Path("out") / "mine"  # the file's stem gives the default directory
    mine = json.loads((out / "summary.json").read_text())
    base = json.loads((base_dir / "summary.json").read_text())
    assert sc.load_scenario(out / "scenario.toml").gains.kv == 3.0
    assert mine["source"] == str(copy) and mine["scenario"] == "hover-step"
    assert mine["peak_position_error_m"] == base["peak_position_error_m"]  # same start
    assert mine["final_position_error_m"] != pytest.approx(base["final_position_error_m"])
    assert {p.name: p.read_bytes() for p in earlier.iterdir()} == before  # untouched


def test_default_output_directory_of_a_preset(capsys: pytest.CaptureFixture[str]) -> None:
    code, stdout, _ = run_cli(["simulate", "hover-step", "--set", "duration=0.1", "--figures",
                               "none"], capsys)  # fmt: skip
    assert code == 0
    assert (Path("out") / "hover-step" / "result.npz").is_file()
    assert str(Path("out") / "hover-step") in stdout


def test_rerun_removes_only_the_files_the_command_writes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A rerun into the same directory leaves no figure of the earlier run beside the new
    results (here: png figures, then none), and keeps the user's own files."""
    out = tmp_path / "again"
    args = ["simulate", "hover-step", "--set", "duration=0.1", "--out", str(out), "--quiet"]
    assert run_cli([*args, "--figures", "png"], capsys)[0] == 0
    assert sorted(out.glob("fig4_*.png"))
    (out / "notes.txt").write_text("mine")
    (out / "fig4_old.pdf").write_text("a figure of an earlier run")
    (out / "subdir").mkdir()
    assert run_cli([*args, "--figures", "none"], capsys)[0] == 0
    assert sorted(p.name for p in out.iterdir()) == sorted([*DATA_FILES, "notes.txt", "subdir"])
    assert (out / "notes.txt").read_text() == "mine"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"] == DATA_FILES


def test_empty_out_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["simulate", "hover-step", "--out", ""], capsys)
    assert code == 2 and "--out ''" in err
    assert list(tmp_path.iterdir()) == []  # nothing written to the current directory


@pytest.fixture(autouse=True)
def _in_tmp_cwd(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Default output directories (out/...) land in the test's own directory."""
    monkeypatch.chdir(tmp_path)


# --- simulate: bad scenarios and runs outside the domain ----------------------------------------

BAD_FILES = [
    ("unknown key", "[gains]\nkp = 1.0\nk_p = 2.0\n", "gains.k_p"),
    ("wrong type", '[params]\nm = "heavy"\n', "params.m"),
    ("negative mass", "[params]\nm1 = -1.2\n", "params.m1"),
    ("d1 == d2", "[params]\nd1 = 0.5\nd2 = 0.5\n", "params.d2"),
    ("gains violating well-posedness badly", "[gains]\nkp_n = 40.0\nkd_n = 20.0\n",
     "gains.kd_n"),
    ("not TOML", "[gains\nkp = 1\n", "not valid TOML"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "text", "key"), BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_bad_scenario_files_exit_2_naming_the_key(
    what: str, text: str, key: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out-bad"
    code, stdout, err = run_cli(["simulate", str(path), "--out", str(out)], capsys)
    assert code == 2
    assert err.startswith(f"tetherbar simulate: error: {path}: ")
    assert key in err, err
    assert stdout == "" and not out.exists()


def test_bad_override_and_usage_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv, text in [
        (["simulate", "hover-step", "--set", "gains.kp=-1"], "gains.kp = -1 (from --set)"),
        (["simulate", "hover-step", "--set", "gains.kp"], "expected KEY=VALUE"),
        (["simulate", "no-such-preset"], "neither a scenario file nor a preset"),
        (["simulate", "hover-step", "--figures", "gif"], "--figures 'gif'"),
        (["simulate"], "usage:"),
        (["check", "hover-step", "--set", "reference.radius=2"], "reference.radius"),
    ]:
        code, _, err = run_cli(argv, capsys)
        assert code == 2, argv
        assert text in err, (argv, err)
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run_cli(["simulate", "hover-step", "--out", str(blocker / "x")], capsys)
    assert code == 2 and "--out" in err


def test_run_that_leaves_the_domain_exits_1_and_keeps_its_trajectory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "swing.toml"
    path.write_text(SWING)
    out = tmp_path / "swing"
    code, stdout, err = run_cli(["simulate", str(path), "--out", str(out), "--figures", "none"],
                                capsys)  # fmt: skip
    assert code == 1
    assert "THROTTLE_UNDEFINED at t = 0.03" in err and "Try:" in err
    assert "n1 . r1 reached 0" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "THROTTLE_UNDEFINED"
    assert 0.0 < summary["t_event_s"] < 0.1
    cols = read_csv(out / "trajectory.csv")
    assert len(cols["t_s"]) == summary["samples"] >= 3
    assert cols["t_s"][-1] == pytest.approx(summary["t_final_s"])
    assert cols["n1_dot_r1"][0] == pytest.approx(1.0) and cols["n1_dot_r1"][-1] < 1e-3
    assert tb.results.load_result(out / "result.npz").status is tb.Status.THROTTLE_UNDEFINED
    assert sc.load_scenario(out / "scenario.toml").initial["omega1"] == [0.0, 6.0, 0.0]
    assert "THROTTLE_UNDEFINED" in stdout


def test_run_that_goes_slack_exits_1_and_keeps_its_trajectory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # cable 1 starts 120 deg from vertical (its vehicle below the bar's end): slack at once.
    # With the cascade-preserving throttle the tensions are the commanded ones, and in every
    # case tried a run reaches n_i . r_i = 0 before a taut cable goes slack (see README).
    path = tmp_path / "below.toml"
    path.write_text(
        'name = "below"\nduration = 1.0\n[initial]\nkind = "pose"\n'
        "n1 = [0.8660254037844387, 0.0, -0.5]\nr1 = [0.8660254037844387, 0.0, 0.5]\n"
    )
    out = tmp_path / "below"
    code, _, err = run_cli(["simulate", str(path), "--out", str(out), "--figures", "none"],
                           capsys)  # fmt: skip
    assert code == 1
    assert "CABLE_SLACK at t = 0.0000 s" in err and "cable 1 went slack" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "CABLE_SLACK"
    cols = read_csv(out / "trajectory.csv")
    assert len(cols["t_s"]) == summary["samples"] == 1 and cols["T1_N"][0] <= 0.0
    # the same start with the slack-cable hybrid model flies on past t = 0
    code, _, err = run_cli(["simulate", str(path), "--out", str(tmp_path / "hybrid"), "--set",
                            "plant.slack=hybrid", "--figures", "none"], capsys)  # fmt: skip
    hybrid = json.loads((tmp_path / "hybrid" / "summary.json").read_text())
    assert hybrid["t_final_s"] > 0.0


# --- check and presets ------------------------------------------------------------------------


def test_check_prints_both_slacks(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(["check", "paper-fig4"], capsys)
    assert code == 0
    # the authors' figure for their run (theory §7): 4.449282090735885 m/s^2
    assert "slack (m/s^2)     4.44928209073" in out
    assert "authors" in out and "rigorous" in out and out.rstrip().splitlines()[-1].startswith("OK")


def test_check_refuses_badly_ill_posed_gains(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(["check", "paper-circle", "--set", "gains.k=60"], capsys)
    assert code == 2
    assert "slack (m/s^2)" in out  # the table is still printed
    assert "REFUSED" in out and "gains.k = 60" in out
    code, out, _ = run_cli(["check", "paper-circle", "--set", "gains.kp=12"], capsys)
    assert code == 0 and "WARNING: the rigorous slack is -" in out


def test_presets_lists_one_line_each(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_cli(["presets"], capsys)
    assert code == 0
    lines = out.strip().splitlines()
    assert [line.split()[0] for line in lines] == PRESETS
    assert "paper  12.99 s" in lines[PRESETS.index("paper-fig4")]
    assert all(len(line.split()) > 3 for line in lines)


# --- paper (also: reproduce) ---------------------------------------------------------------


def test_reproduce(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``reproduce`` is ``paper``: paper mode over the authors' 12.99 s, exact mode shortened
    to 1 s here; both tables; ``--layout side-by-side`` draws two panels only here
    (test_viz_cli.py draws all of them)."""
    monkeypatch.setitem(paper_command.RUNS, "exact mode", ("paper-circle", ("duration=1.0",)))
    from tetherbar.viz import side_by_side

    drawn: dict[str, Any] = {}
    real = side_by_side.fig4_side_by_side

    def fewer_panels(results: Any, out: Any, **kwargs: Any) -> Any:
        drawn.update(kwargs, labels=list(results))
        return real(results, out, panels=["fig4_c_position_error", "fig4_h_tensions"],
                    overview=False, **kwargs)  # fmt: skip

    monkeypatch.setattr(side_by_side, "fig4_side_by_side", fewer_panels)
    out = tmp_path / "rep"
    argv = ["reproduce", "--out", str(out), "--layout", "side-by-side", "--no-video"]
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    assert drawn["labels"] == ["paper mode", "exact mode"] and drawn["authors"] is not None
    assert "## Paper mode vs the authors' run" in stdout and "## Exact mode vs paper mode" in stdout
    assert stdout in (out / "summary.md").read_text()
    summary = json.loads((out / "summary.json").read_text())
    dev = summary["paper_mode_vs_authors"]
    assert dev["samples"] == 1300
    # the data's precision, as in test_paper_reproduction.py (the rounding floor of paper mode's
    # nested finite differences, ~3e-8 in omega_r, moves with the CPU and the CasADi build)
    assert max(v for k, v in dev["max_abs_deviation"].items() if k != "theta_deg") <= 1e-6
    assert summary["comparison"]["exact mode"]["t_final_s"] == pytest.approx(1.0)
    for name in [
        "fig4_c_position_error.png",
        "fig4_h_tensions.png",
        "paper-fig4.toml",
        "scenario.toml",
        "paper-fig4.npz",
        "result.npz",
        "summary.md",
    ]:
        assert (out / name).stat().st_size > 0, name  # fmt: skip
    assert sc.load_scenario(out / "paper-fig4.toml") == sc.load_scenario("paper-fig4")
    assert math.isclose(summary["runs"]["paper mode"]["t_final_s"], 12.99)


# --- sweep: the data's exit status stands -----------------------------------------------------

TINY_SWEEP = """
[sweep]
name = "tiny"
scenario = "hover-step"
t_final = 0.1

[axes]
k = { values = [0.0] }
attitude_error_deg = { values = [0.0, 10.0] }

[plot]
x = "attitude_error_deg"
y = "k"
"""


def test_sweep_whose_map_cannot_be_drawn_exits_0_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from tetherbar.cli import UsageError
    from tetherbar.cli.commands import sweep as sweep_command

    def no_map(*args: Any, **kwargs: Any) -> Any:
        raise UsageError("the map needs two axes with several values")

    monkeypatch.setattr(sweep_command, "_write_map", no_map)
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_SWEEP)
    out = tmp_path / "sweep"
    code, _, err = run_cli(["sweep", str(path), "--out", str(out), "--workers", "0"], capsys)
    assert code == 0, err
    assert "warning: map.png not drawn (the map needs two axes" in err
    assert f"tetherbar sweep plot {out}" in err
    assert len(sweep_command._sweep.read_rows(out)) == 2  # the rows are stored


def test_sweep_whose_runs_raised_exits_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from collections import Counter

    from tetherbar import sweeps as sw

    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path / "cache"))
    real = sw.run_sweep

    def with_errors(*args: Any, **kwargs: Any) -> Any:
        report = real(*args, **kwargs)
        report.outcomes = Counter({sw.ERROR_STATUS: 1, **report.outcomes})
        report.first_error = "run 1: ZeroDivisionError: division by zero"
        return report

    monkeypatch.setattr(sw, "run_sweep", with_errors)
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_SWEEP)
    code, _, err = run_cli(["sweep", str(path), "--out", str(tmp_path / "s"), "--workers", "0",
                            "--no-plot", "--quiet"], capsys)  # fmt: skip
    assert code == 3
    assert "1 runs raised" in err and "ZeroDivisionError" in err
    assert "This is a bug, please report it; the traceback is in " + str(tmp_path / "cache") in err
    log = next((tmp_path / "cache" / "logs").glob("*.log")).read_text()
    assert "run 1: ZeroDivisionError: division by zero" in log


def test_robustness_and_reproduce_clear_their_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Both commands remove the files they write from an existing directory once their runs
    are done, before writing (here the writing is replaced by a refusal, and the runs by a
    short one)."""
    from tetherbar.analysis import robustness as rb
    from tetherbar.cli import UsageError

    def stop(*args: Any, **kwargs: Any) -> Any:
        raise UsageError("stopped after the directory was cleared")

    short = sc.load_scenario("hover-step", ["duration=0.1"]).simulate()
    monkeypatch.setattr(rb, "robustness_grid", lambda *args, **kwargs: [])
    monkeypatch.setattr(rb, "write_table", stop)
    monkeypatch.setattr(sc.Scenario, "simulate", lambda self, **kwargs: short)
    monkeypatch.setattr(paper_command, "comparison_markdown", stop)
    for argv, stale in [
        (["robustness", "hover-step", "--out", "r"], ["robustness.png", "baselines.md"]),
        (["reproduce", "--out", "p"], ["fig4_c_position_error.pdf", "paper-fig4.npz"]),
    ]:
        folder = tmp_path / argv[-1]
        folder.mkdir()
        for name in [*stale, "keep.txt"]:
            (folder / name).write_text("old")
        code, _, err = run_cli(argv, capsys)
        assert code == 2 and "stopped after" in err
        assert [p.name for p in folder.iterdir()] == ["keep.txt"]


def test_an_interrupted_run_leaves_the_earlier_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run"
    args = ["simulate", "hover-step", "--set", "duration=0.1", "--out", str(out), "--quiet",
            "--figures", "none"]  # fmt: skip
    assert run_cli(args, capsys)[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupt(self: Any, **kwargs: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(sc.Scenario, "simulate", interrupt)
    code, _, err = run_cli(args, capsys)
    assert code == 130 and "interrupted" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
