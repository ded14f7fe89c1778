"""Bad command-line inputs, as a table: each case is an ``argv``, the exit status it must end
with, and what its message on stderr must name (the option, the scenario's dotted key, the
file or the field). No case may print a traceback, and no message may repeat more than about
80 characters of a value (some cases pass 40-MB values; the ``--set`` one 4 MB, as the
scenario's parser takes about a second per 10 MB).

Exit statuses (``tetherbar --help``): 0 success, 1 the run left the model's domain, 2 bad
input, 3 an unexpected error (a bug; the traceback goes to a log file).

The malformed result files are checked twice: through :func:`tetherbar.results.load_result`
(a :class:`~tetherbar.results.ResultFileError` whose ``key`` is the field) and through
``tetherbar report DIR``. The scenario values are validated by :mod:`tetherbar.config`.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import tetherbar as tb
from tetherbar import cli, results
from tetherbar import config as sc
from tetherbar.cli.commands import simulate as simulate_command

HUGE = "9" * 40_000_000  # a 40-MB value
LONG = "x" * 5000


@dataclass(frozen=True)
class Case:
    """One bad input. ``{run}`` in ``argv`` is a valid output directory of a short run,
    ``{tmp}`` the test's own directory (also the current directory)."""

    id: str
    argv: tuple[str, ...]
    code: int
    names: tuple[str, ...]
    #: The usage printed above the message (argparse errors): that of this command.
    usage: str | None = None
    files: dict[str, bytes] = field(default_factory=dict)


def C(id: str, argv: str | tuple[str, ...], code: int, *names: str, **kw: Any) -> Case:
    args = tuple(argv.split()) if isinstance(argv, str) else argv
    return Case(id, args, code, names, **kw)


CASES = [
    # --- options: a bad option gets the subcommand's usage ------------------------------------
    C("unknown-option", "simulate hover-step --bogus", 2, "--bogus", usage="tetherbar simulate"),
    C("unknown-option-animate", "animate {run} --bogus", 2, "--bogus", usage="tetherbar animate"),
    C("unknown-option-sweep", "sweep tension-map --bogus", 2, "--bogus", usage="tetherbar sweep"),
    C("unknown-option-top", "--bogus", 2, "--bogus", usage="tetherbar [-h]"),
    C("no-command", (), 2, "a command is required"),
    C("unknown-command", "frobnicate", 2, "frobnicate", usage="tetherbar [-h]"),
    C("missing-value", "paper --out", 2, "--out", usage="tetherbar paper"),
    # --- numeric options: nan, inf, negative, zero, huge -------------------------------------
    *[C(f"robustness-duration-{v[:8]}", ("robustness", "hover-step", "--duration", v), 2,
        "--duration", usage="tetherbar robustness")
      for v in ("nan", "inf", "-inf", "-1", "0", "abc", HUGE + ".5")],  # fmt: skip
    C("robustness-duration-1e9", "robustness hover-step --duration 1e9 --quick --no-baselines",
      2, "duration"),
    *[C(f"robustness-seed-{v[:8]}", ("robustness", "hover-step", "--seed", v), 2, "--seed",
        usage="tetherbar robustness") for v in ("-1", "1.5", "nan", HUGE)],  # fmt: skip
    *[C(f"animate-fps-{v}", ("animate", "{run}", "--fps", v), 2, "--fps",
        usage="tetherbar animate") for v in ("1e9", "nan", "inf", "0", "-30", "0.5", "241")],
    C("animate-fps-huge", ("animate", "{run}", "--fps", HUGE), 2, "--fps"),
    *[C(f"animate-speed-{v}", ("animate", "{run}", "--speed", v), 2, "--speed")
      for v in ("nan", "inf", "0", "-1", "1e9")],  # fmt: skip
    C("animate-too-many-frames", "animate {run} --speed 1e-6", 2, "--speed", "--fps", "frames"),
    *[C(f"animate-dpi-{v}", ("animate", "{run}", "--dpi", v), 2, "--dpi")
      for v in ("nan", "0", "-100", "1e9", "5")],  # fmt: skip
    C("animate-gif-fps", "animate {run} --out {tmp}/f.gif --fps 60", 2, "--fps", "GIF"),
    C("animate-out-empty", ("animate", "{run}", "--out", ""), 2, "--out"),
    C("animate-out-dir", "animate {run} --out {tmp}", 2, "--out"),
    C("animate-out-dir-gif", "animate {run} --out {tmp}/adir.gif", 2, "--out", "directory",
      files={"adir.gif/.keep": b""}),
    C("animate-out-avi", "animate {run} --out {tmp}/f.avi", 2, "--out", ".mp4 or .gif"),
    *[C(f"report-max-samples-{v[:8]}", ("report", "{run}", "--max-samples", v), 2,
        "--max-samples") for v in ("1", "-5", "nan", "2.5", HUGE)],  # fmt: skip
    C("report-out-empty", ("report", "{run}", "--out", ""), 2, "--out"),
    C("report-out-dir", "report {run} --out {tmp}", 2, "--out", "directory"),
    *[C(f"sweep-workers-{v[:8]}", ("sweep", "tension-map", "--workers", v), 2, "--workers")
      for v in ("-1", "nan", "1e9", "100000", "2.5", HUGE)],  # fmt: skip
    C("sweep-where-nan", "sweep plot {tmp} --where k=nan", 2, "--where"),
    C("sweep-where-inf", "sweep plot {tmp} --where k=inf", 2, "--where"),
    C("sweep-where-no-number", "sweep plot {tmp} --where k", 2, "--where"),
    C("simulate-figures", ("simulate", "hover-step", "--figures", "x" * 40_000_000), 2,
      "--figures"),
    # --- output directories -------------------------------------------------------------------
    *[C(f"out-empty-{'-'.join(c for c in cmd if '{' not in c)}", (*cmd, "--out", ""), 2, "--out")
      for cmd in [("simulate", "hover-step"), ("paper",), ("reproduce",),
                  ("robustness", "hover-step"), ("export-c", "hover-step"),
                  ("sweep", "tension-map"), ("sweep", "export", "{tmp}")]],  # fmt: skip
    C("out-blank", ("simulate", "hover-step", "--out", "  "), 2, "--out"),
    C("out-below-a-file", "simulate hover-step --out {run}/result.npz/sub", 2, "--out"),
    # --- paths: missing, directories where files are expected, names too long ----------------
    C("simulate-missing-file", "simulate {tmp}/no-such.toml", 2, "no-such.toml"),
    C("simulate-directory", "simulate {tmp}", 2, "is not a file"),
    C("simulate-long-name", ("simulate", LONG), 2, "(5000 characters)"),
    C("check-directory", "check {tmp}", 2, "is not a file"),
    C("report-missing", "report {tmp}/no-such-dir", 2, "no-such-dir"),
    C("animate-missing", "animate {tmp}/no-such-dir", 2, "no-such-dir"),
    C("report-long-name", ("report", LONG), 2, "(5000 characters)"),
    C("report-dir-without-result", "report {tmp}/empty", 2, "result.npz",
      files={"empty/.keep": b""}),
    C("report-result-is-a-directory", "report {tmp}/r", 2, "result.npz",
      files={"r/result.npz/.keep": b""}),
    C("report-npz-that-is-a-directory", "report {tmp}/d.npz", 2, "d.npz",
      files={"d.npz/.keep": b""}),
    C("sweep-missing-file", "sweep {tmp}/no-such-sweep.toml", 2, "no-such-sweep.toml"),
    C("sweep-export-not-a-sweep", "sweep export {tmp}", 2, "sweep"),
    C("stored-result-with-set", "report {run} --set gains.kp=2", 2, "--set"),
    # --- files with the wrong encoding ---------------------------------------------------------
    C("scenario-not-utf8", "simulate {tmp}/latin.toml --figures none", 2, "latin.toml", "utf-8",
      files={"latin.toml": 'name = "caf\xe9"\n'.encode("latin-1")}),
    C("scenario-utf8-bom", "simulate {tmp}/bom.toml --figures none --out {tmp}/o", 0,
      files={"bom.toml": b'\xef\xbb\xbfname = "bom"\nduration = 0.1\n'}),
    C("sweep-not-utf8", "sweep {tmp}/s.toml", 2, "s.toml", "UTF-8",
      files={"s.toml": b'[sweep]\nname = "caf\xe9"\n'}),
    # --- scenario values (tetherbar.config validates them) ----------------------------------
    *[C(f"set-{key}", ("simulate", "hover-step", "--figures", "none", "--out", "{tmp}/o",
                       "--set", f"{key}={value}"), 2, key)
      for key, value in [("params.m", "1e308"), ("duration", "1e9"),
                         ("integrator.sample_dt", "1e-300"), ("plant.control_rate", "1e9"),
                         ("params.l1", "1e300"), ("params.m1", "1e-9")]],
    C("set-newline", ("simulate", "hover-step", "--figures", "none", "--out", "{tmp}/o",
                      "--set", "gains.kp=1.0\nparams.m=2"), 2, "gains.kp"),
    C("set-long-integer", ("simulate", "hover-step", "--figures", "none", "--set",
                           "gains.kp=" + "9" * 5000), 2, "gains.kp"),
    C("set-nested-array", ("simulate", "hover-step", "--figures", "none", "--set",
                           "reference.end=" + "[" * 5000 + "]" * 5000),
      2, "reference.end"),  # fmt: skip
    C("set-huge-value", ("simulate", "hover-step", "--figures", "none", "--set",
                         "gains.kp=" + "x" * 4_000_000), 2, "gains.kp"),
    C("set-negative-gain", "simulate hover-step --set gains.kp=-1", 2, "gains.kp"),
    C("set-no-equals", "simulate hover-step --set gains.kp", 2, "KEY=VALUE"),
]  # fmt: skip


def _params(cases: list[Case]) -> list[Any]:
    return [pytest.param(case, id=case.id) for case in cases]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A valid output directory: a 0.2-s run, its scenario, its result."""
    folder = tmp_path_factory.mktemp("run")
    scenario = sc.load_scenario("hover-step", ["duration=0.2"])
    simulate_command.write_run(folder, scenario, scenario.simulate(), formats=())
    return folder


@pytest.fixture(autouse=True)
def _isolated(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Run in the test's directory; crash logs go there too."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path / "cache"))


def _expand(argv: tuple[str, ...], run: Path, tmp: Path) -> list[str]:
    return [a.replace("{run}", str(run)).replace("{tmp}", str(tmp)) for a in argv]


def _check_message(err: str, out: str) -> None:
    assert "Traceback" not in err and "Traceback" not in out
    for line in err.splitlines():
        assert len(line) < 1200, f"a line of {len(line)} characters: {line[:200]}..."
    assert not re.search(r"[x9]{200}", err), "a long value is repeated"


@pytest.mark.parametrize("case", _params(CASES))
def test_bad_input(
    case: Case, run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name, data in case.files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_bytes(data)
    before = sorted(p.name for p in run_dir.iterdir())
    code = cli.main(_expand(case.argv, run_dir, tmp_path))
    out, err = capsys.readouterr()
    _check_message(err, out)
    assert code == case.code, err
    for name in case.names:
        assert name in err, err[:2000]
    if case.code == 2:
        last = err.strip().splitlines()[-1]
        assert last.startswith("tetherbar"), err
        assert all(n in last for n in case.names), last  # the message is one line
        assert sorted(p.name for p in run_dir.iterdir()) == before  # nothing written
    if case.usage is not None:
        assert err.startswith(f"usage: {case.usage}"), err
    assert not (tmp_path / "cache" / "logs").exists()  # no bug report


# --- malformed result files -----------------------------------------------------------------


def _valid_arrays(run_dir: Path) -> dict[str, np.ndarray]:
    with np.load(run_dir / "result.npz") as data:
        return {k: data[k] for k in data.files}


def _replace(**changes: Any) -> Any:
    def build(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = dict(arrays)
        for key, value in changes.items():
            if value is None:
                del out[key]
            else:
                out[key] = value(out) if callable(value) else value
        return out

    return build


def _meta(**changes: Any) -> Any:
    def build(arrays: dict[str, np.ndarray]) -> np.ndarray:
        meta = json.loads(str(arrays["meta"]))
        meta.update(changes)
        return np.array(json.dumps(meta))

    return build


def _npy(header_shape: tuple[int, ...], data: bytes = b"") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_2_0(
        buf, {"descr": "<f8", "fortran_order": False, "shape": header_shape}
    )
    return buf.getvalue() + data


#: (id, how the valid arrays are changed, or raw bytes of the file; the field named or None)
MALFORMED: list[tuple[str, Any, str | None]] = [
    ("not-a-zip", b"this is not an npz archive", None),
    ("empty-file", b"", None),
    ("zip-without-meta", _replace(meta=None), "meta"),
    ("missing-state", _replace(state=None), "state"),
    ("missing-t", _replace(t=None), "t"),
    ("state-wrong-columns", _replace(state=lambda a: a["state"][:, :7]), "state"),
    ("state-wrong-length", _replace(state=lambda a: a["state"][:-1]), "state"),
    ("t-2d", _replace(t=lambda a: a["t"][:, None]), "t"),
    ("state-strings", _replace(state=lambda a: a["state"].astype(str)), "state"),
    ("state-complex", _replace(state=lambda a: a["state"].astype(complex)), "state"),
    ("state-bool", _replace(state=lambda a: a["state"] > 0), "state"),
    ("state-objects", _replace(state=lambda a: a["state"].astype(object)), "state"),
    ("t-nan", _replace(t=lambda a: np.where(np.arange(len(a["t"])) == 3, np.nan, a["t"])), "t"),
    ("t-decreasing", _replace(t=lambda a: a["t"][::-1].copy()), "t"),
    ("V-W-mismatch", _replace(V=lambda a: a["V"][:, :3], W=lambda a: a["W"][:, :3]), "V"),
    ("meta-not-json", _replace(meta=np.array("{not json")), "meta"),
    ("meta-not-text", _replace(meta=np.zeros(3)), "meta"),
    ("meta-list", _replace(meta=np.array("[1, 2]")), "meta"),
    ("meta-unknown-status", _replace(meta=_meta(status="EXPLODED")), "meta.status"),
    ("meta-huge-status", _replace(meta=_meta(status="S" * 1_000_000)), "meta.status"),
    ("meta-message-number", _replace(meta=_meta(message=3)), "meta.message"),
    ("meta-t-event-text", _replace(meta=_meta(t_event="soon")), "meta.t_event"),
    ("meta-stats-list", _replace(meta=_meta(stats=[1])), "meta.stats"),
]


def _write_malformed(run_dir: Path, folder: Path, build: Any) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "result.npz"
    if isinstance(build, bytes):
        path.write_bytes(build)
    else:
        np.savez(path, **build(_valid_arrays(run_dir)))
    return path


@pytest.mark.parametrize(("what", "build", "key"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_result_file(
    what: str,
    build: Any,
    key: str | None,
    run_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = _write_malformed(run_dir, tmp_path / what, build)
    with pytest.raises(results.ResultFileError) as info:
        results.load_result(path)
    assert info.value.key == key and info.value.path == path
    assert str(info.value).startswith(f"{path}: " + (f"{key}: " if key else ""))
    assert len(str(info.value)) < 400
    for command in ("report", "animate"):
        code = cli.main([command, str(path.parent), "--out", str(tmp_path / "x.gif")]
                        if command == "animate" else [command, str(path.parent)])  # fmt: skip
        out, err = capsys.readouterr()
        _check_message(err, out)
        assert code == 2, err
        assert str(path) in err and (key is None or key in err), err
        assert len(err.strip().splitlines()) == 1


def test_truncated_and_lying_archives(run_dir: Path, tmp_path: Path) -> None:
    """A cut archive, and an array whose header announces far more data than it holds (the
    shape is read before any data, and checked against the member's size)."""
    whole = (run_dir / "result.npz").read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(results.ResultFileError, match="cut.npz"):
        results.load_result(cut)
    lying = tmp_path / "lying.npz"
    with zipfile.ZipFile(run_dir / "result.npz") as src, zipfile.ZipFile(lying, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            dst.writestr(info.filename, _npy((10**12,)) if info.filename == "t.npy" else data)
    with pytest.raises(results.ResultFileError, match="truncated") as err:
        results.load_result(lying)
    assert err.value.key == "t"


def test_size_bound(run_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(results, "MAX_BYTES", 1000)
    with pytest.raises(results.ResultFileError, match="GiB"):
        results.load_result(run_dir / "result.npz")


def test_missing_file_is_an_os_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        results.load_result(tmp_path / "nope.npz")
    with pytest.raises(IsADirectoryError):
        results.load_result(tmp_path)


def _no_sample(res: tb.SimulationResult) -> tb.SimulationResult:
    """``res`` cut to no sample: a run whose state at t = 0 was outside the domain."""
    arrays = {k: getattr(res, k)[:0] for k in results._ARRAYS}
    return tb.SimulationResult(**arrays, status=tb.Status.CABLE_SLACK, message="at t = 0",
                               t_event=0.0, wall_time_s=0.0, mode="exact")  # fmt: skip


def test_valid_files_still_load(run_dir: Path, tmp_path: Path) -> None:
    """The checks accept what save_result writes: both loops, a run with no sample, and
    float32 arrays written by another tool."""
    res = results.load_result(run_dir / "result.npz")
    assert res.success and len(res.t) == 21
    s = tb.paper.setup("exact", t_final=0.05)
    fa = tb.simulate_fully_actuated(s.params, tb.Controller(s.params, s.gains, s.reference),
                                    s.zbar0[:24], 0.05)  # fmt: skip
    back = results.load_result(results.save_result(fa, tmp_path / "fa.npz"))
    assert back.U is None and back.state.shape == (6, 24) and back.V.shape == (6, 3)
    empty = _no_sample(res)
    assert len(results.load_result(results.save_result(empty, tmp_path / "e.npz")).t) == 0
    arrays = _valid_arrays(run_dir)
    np.savez(tmp_path / "f32.npz", **{k: (v.astype(np.float32) if k != "meta" else v)
                                      for k, v in arrays.items()})  # fmt: skip
    f32 = results.load_result(tmp_path / "f32.npz")
    assert f32.state.dtype == np.float64
    np.testing.assert_allclose(f32.state, res.state, rtol=1e-6, atol=1e-6)


def test_a_run_without_samples_has_nothing_to_draw(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    res = results.load_result(run_dir / "result.npz")
    empty = _no_sample(res)
    folder = tmp_path / "empty-run"
    folder.mkdir()
    results.save_result(empty, folder / "result.npz")
    assert cli.main(["report", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "no sample" in err and "CABLE_SLACK" in err and "Traceback" not in err


# --- unexpected errors ------------------------------------------------------------------------


def test_an_unexpected_error_exits_3_with_the_traceback_in_a_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tetherbar.cli.commands import presets

    def broken(args: Any) -> int:
        raise RuntimeError("the flux capacitor\nis empty")

    monkeypatch.setattr(presets, "run", broken)
    assert cli.main(["presets"]) == 3
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    line = err.strip()
    assert len(line.splitlines()) == 1
    m = re.fullmatch(
        r"tetherbar: internal error: tetherbar presets: RuntimeError: the flux capacitor\. "
        r"This is a bug, please report it; the traceback is in (.+\.log)",
        line,
    )
    assert m, line
    log = Path(m.group(1))
    assert log.parent == tmp_path / "cache" / "logs"
    text = log.read_text()
    assert (
        "Traceback (most recent call last)" in text and "RuntimeError: the flux capacitor" in text
    )
    assert "in broken" in text and "argv: ['presets']" in text
    assert log.stat().st_mode & 0o077 == 0  # the user's alone


def test_a_command_that_cannot_be_imported_is_a_bug(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = ["tetherbar.cli.commands.no_such_command"]
    monkeypatch.setattr(cli.app, "command_modules", lambda: missing)
    assert cli.main(["presets"]) == 3
    err = capsys.readouterr().err
    assert err.startswith("tetherbar: internal error: tetherbar: ModuleNotFoundError: ")
    assert "Traceback" not in err and str(tmp_path / "cache" / "logs") in err


def test_the_log_falls_back_to_the_temporary_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tetherbar.cli.commands import presets

    blocker = tmp_path / "not-a-dir"
    blocker.write_text("")
    monkeypatch.setenv("TETHERBAR_CACHE", str(blocker))  # logs cannot be created below a file
    monkeypatch.setattr(cli.exits.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    monkeypatch.setattr(presets, "run", lambda args: 1 // 0)
    assert cli.main(["presets"]) == 3
    err = capsys.readouterr().err
    assert "ZeroDivisionError" in err and str(tmp_path / "tmp" / "tetherbar-error-") in err
    assert "Traceback" not in err


def test_library_errors_that_name_a_key_exit_2(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A ValueError with a ``key`` (ScenarioError, ResultFileError) that reaches the top is bad
    input; a plain ValueError is a bug; a ControlDomainError is the domain's edge."""
    from tetherbar.cli.commands import presets

    def raising(exc: BaseException) -> Any:
        def run(args: Any) -> int:
            raise exc

        return run

    cases = [
        (sc.ScenarioError("gains.kp = -1: expected a number > 0", "gains.kp"), 2),
        (results.ResultFileError(Path("r.npz"), "missing array", "state"), 2),
        (ValueError("operands could not be broadcast"), 3),
        (tb.IllPosedError(0.0, "the desired force of cable 1 vanished"), 1),
        (OSError(28, "No space left on device", "out/x.csv"), 2),
        (KeyboardInterrupt(), 130),
    ]
    for exc, code in cases:
        monkeypatch.setattr(presets, "run", raising(exc))
        assert cli.main(["presets"]) == code, exc
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
        if code == 2:
            assert ("gains.kp" in err) or ("state" in err) or ("out/x.csv" in err), err


def test_version_and_help() -> None:
    import contextlib

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["--version"]) == 0
    assert out.getvalue() == f"tetherbar {tb.__version__}\n"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["--help"]) == 0
    text = out.getvalue()
    for code in ("0 ", "1 ", "2 ", "3 ", "130"):
        assert f"\n  {code}" in text, code
    assert "~/.cache/tetherbar/logs" in text and "output directories" in text
