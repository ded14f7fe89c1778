"""``tetherbar doctor`` (tetherbar.cli.commands.doctor), and compiled mode without a compiler
(tetherbar.symbolic.backend.compile_function: one warning per process, naming the fallback's
measured cost).

The machine's own setup is changed through the environment the checks read: ``PATH`` (an
empty directory: no compiler), ``CC`` (a program that does not exist, or ``false``: a compiler
that fails) and ``TETHERBAR_CACHE`` (below a regular file: no cache). The command is called
in-process through ``main([...])``; the fallback warning, which is once per process, in a child.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from tetherbar.cli import main
from tetherbar.cli.commands import doctor
from tetherbar.symbolic import backend

HAS_GCC = shutil.which("gcc") is not None or shutil.which("cc") is not None
needs_compiler = pytest.mark.skipif(not HAS_GCC, reason="needs gcc or cc")

NAMES = ["C compiler", "cache", "test compile", "Python", "NumPy", "SciPy", "CasADi",
         "mujoco", "rotorpy", "dask", "imageio-ffmpeg"]  # fmt: skip


@pytest.fixture
def env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A cache of the test's own and no ``$CC``: the checks see this machine's compiler."""
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv("CC", raising=False)
    return tmp_path


def doctor_json(capsys: pytest.CaptureFixture[str]) -> tuple[int, dict]:
    code = main(["doctor", "--json"])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err, err
    doc = json.loads(out)
    assert doc["exit_status"] == code
    assert doc["compiled_mode_works"] is (code == 0)
    assert [c["name"] for c in doc["checks"]] == NAMES
    assert all(c["status"] in doctor.STATUSES for c in doc["checks"])
    return code, {c["name"]: c for c in doc["checks"]}


# --- a working setup ------------------------------------------------------------------------


@needs_compiler
def test_works_here(env: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["doctor"])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert out.startswith("tetherbar doctor: compiled mode works here\n"), out
    assert "Traceback" not in out + err and err == ""
    for name in NAMES:
        assert f" {name} " in out, name
    assert f"{env / 'cache'}: writable, 0 libraries" in out  # the test's empty cache


@needs_compiler
def test_json_report(env: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, checks = doctor_json(capsys)
    assert code == 0
    cc = checks["C compiler"]
    assert cc["status"] == "ok" and cc["facts"]["path"] == shutil.which(cc["facts"]["command"][0])
    assert cc["facts"]["version"] != "unknown"
    timing = checks["test compile"]["facts"]
    assert checks["test compile"]["status"] == "ok"
    assert 0 < timing["compile_s"] < 60 and 0 < timing["call_us"] < 1e4
    assert checks["cache"]["facts"] == {
        "path": str(env / "cache"), "writable": True, "libraries": 0, "bytes": 0
    }  # fmt: skip
    assert checks["NumPy"]["facts"]["version"] == np.__version__
    assert checks["CasADi"]["facts"]["version"] == ca.__version__
    assert checks["Python"]["facts"]["executable"] == sys.executable


def test_cache_size_counts_libraries_and_bytes(env: Path) -> None:
    cache = env / "cache"
    (cache / "locks").mkdir(parents=True)
    (cache / "a_1.so").write_bytes(b"x" * 1000)
    (cache / "a_1.so.sha256").write_bytes(b"y" * 65)
    (cache / "locks" / "k.lock").write_bytes(b"")
    (cache / "logs").mkdir()
    (cache / "logs" / "b.so").write_bytes(b"z" * 10)  # not a library of the cache
    check = doctor.check_cache()
    assert check.status == "ok"
    assert check.facts["libraries"] == 1 and check.facts["bytes"] == 1075
    assert "1 library, 0.0 MB" in check.detail


# --- what fails, and what it says to do -------------------------------------------------------

#: (case, environment: None removes the variable, "EMPTY" an empty directory, "BELOW_FILE" a
#: path below a regular file, "FALSE" the absolute path of false(1); the exit status; the
#: expected status of each named check; text the report must contain).
CASES = [
    ("no compiler on PATH", {"PATH": "EMPTY"}, 1,
     {"C compiler": "failed", "test compile": "skipped"},
     ["no C compiler found (looked for gcc, cc on PATH)", "apt install gcc",
      "conda install c-compiler", "does NOT work here", "times slower"]),
    ("CC names a missing program", {"CC": "/nonexistent/bin/gcc-99 -O1"}, 1,
     {"C compiler": "failed", "test compile": "skipped"},
     ["CC='/nonexistent/bin/gcc-99 -O1' was not found", "set CC to one"]),
    ("CC cannot be split", {"CC": 'gcc "-O2'}, 1,
     {"C compiler": "failed"}, ["cannot be split into a command", "set CC to a command line"]),
    ("a compiler that fails", {"CC": "FALSE"}, 1,
     {"C compiler": "ok", "test compile": "failed"},
     ["exited with 1", "apt install build-essential"]),
    ("a cache that cannot be created", {"TETHERBAR_CACHE": "BELOW_FILE"}, 0,
     {"cache": "warning", "C compiler": "ok", "test compile": "ok"},
     ["cannot be used", "Not a directory", "set TETHERBAR_CACHE to a directory of yours"]),
]  # fmt: skip


@pytest.mark.parametrize(
    "setting, code, statuses, texts", [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_failing_items_say_what_to_do(
    env: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    setting: dict[str, str],
    code: int,
    statuses: dict[str, str],
    texts: list[str],
) -> None:
    if not HAS_GCC and code == 0:
        pytest.skip("needs gcc or cc")
    for name, value in setting.items():
        if value == "EMPTY":
            (env / "empty").mkdir()
            value = str(env / "empty")
        elif value == "BELOW_FILE":
            (env / "file").write_text("")
            value = str(env / "file" / "cache")
        elif value == "FALSE":
            value = shutil.which("false") or pytest.skip("no false(1)")
        monkeypatch.setenv(name, value)
    assert main(["doctor"]) == code
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err and err == "", err
    for text in texts:
        assert text in out, (text, out)
    got, checks = doctor_json(capsys)
    assert got == code
    for name, status in statuses.items():
        assert checks[name]["status"] == status, checks[name]
        assert (checks[name]["fix"] != "") is (status in ("failed", "warning")), checks[name]


def test_optional_engine_missing_or_broken(
    env: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """A missing engine says which extra installs it; one that is installed but fails to
    import (no OpenGL, a broken wheel) says so. Neither makes compiled mode fail."""
    (tmp_path / "tb_broken_engine.py").write_text("raise ImportError('libGL.so.1: cannot open')")
    (tmp_path / "tb_needs_dep.py").write_text("import tb_no_such_dependency")
    monkeypatch.syspath_prepend(str(tmp_path))
    missing = doctor.check_engine("ghost", "tb_no_such_engine.sub", "x", "ghost", "nothing")
    assert missing.status == "missing" and missing.fix == "pip install 'tetherbar[ghost]'"
    assert "not installed" in missing.detail
    broken = doctor.check_engine("broken", "tb_broken_engine", "x", "video", "nothing")
    assert broken.status == "warning" and "libGL.so.1" in broken.detail
    dep = doctor.check_engine("dep", "tb_needs_dep", "x", "video", "nothing")
    assert dep.status == "warning" and "tb_no_such_dependency" in dep.detail


def test_required_package_that_does_not_import_fails(
    env: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = (*doctor.REQUIRED[:2], ("CasADi", "tb_no_such_casadi", "casadi"))
    monkeypatch.setattr(doctor, "REQUIRED", rows)
    monkeypatch.setenv("PATH", "")  # and no compiler: the test compile is not needed here
    code, checks = doctor_json(capsys)
    assert code == 1
    assert checks["CasADi"]["status"] == "failed"
    assert "does not import" in checks["CasADi"]["detail"]


def test_wrong_values_fail(env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A compiler whose code computes something else (here: another graph) fails the test."""
    if not HAS_GCC:
        pytest.skip("needs gcc or cc")
    real = backend.compile_uncached

    def other(function: ca.Function, directory: Path) -> ca.Function:
        x = ca.SX.sym("x", 3)
        return real(ca.Function(function.name(), [x], [x * 2]), directory)

    monkeypatch.setattr(doctor, "compile_uncached", other)
    check = doctor.check_test_compile(backend.find_compiler())
    assert check.status == "failed" and "differ from the interpreter's" in check.detail


def test_the_cli_page_lists_doctor() -> None:
    """The docs' command-line page is generated from the parser (docs/hooks/build_hooks.py)."""
    pytest.importorskip("mkdocs")
    hooks = Path(__file__).resolve().parents[1] / "docs" / "hooks" / "build_hooks.py"
    spec = importlib.util.spec_from_file_location("tb_build_hooks", hooks)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    page = module.cli_markdown()
    assert "tetherbar doctor" in page
    assert "Exit status: 0 compiled mode works; 1 it does not" in " ".join(page.split())


# --- compiled mode without a compiler: one warning per process --------------------------------

CHILD = r"""
import json, warnings
import casadi as ca
from tetherbar.symbolic.backend import compile_function

warnings.simplefilter("always")
x = ca.SX.sym("x", 3)
out = []
for k in range(3):
    g = compile_function(ca.Function(f"tb_nocc_{k}", [x], [x * (k + 2)]))
    out.append({"cls": g.class_name(), "values": [float(v) for v in g([1, 2, 3]).full().ravel()]})
print(json.dumps(out))
"""


@pytest.mark.parametrize(
    "setting, says",
    [
        ({"PATH": "EMPTY"}, "no C compiler found (looked for gcc, cc on PATH): "),
        ({"CC": "/nonexistent/cc"}, "the C compiler CC='/nonexistent/cc' was not found"),
        ({"CC": "FALSE"}, "could not compile tb_nocc_0 with "),
    ],
    ids=["no compiler on PATH", "CC missing", "CC fails"],
)
def test_without_a_compiler_one_line_once(
    tmp_path: Path, setting: dict[str, str], says: str
) -> None:
    """Three graphs, one warning: the reason, the fallback and its measured cost, the fix."""
    full = {k: v for k, v in os.environ.items() if k != "CC"}
    full["TETHERBAR_CACHE"] = str(tmp_path / "cache")
    for name, value in setting.items():
        if value == "EMPTY":
            (tmp_path / "empty").mkdir()
            value = str(tmp_path / "empty")
        elif value == "FALSE":
            value = shutil.which("false") or pytest.skip("no false(1)")
        full[name] = value
    proc = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                          env=full, timeout=60)  # fmt: skip
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    results = json.loads(proc.stdout)
    for k, r in enumerate(results):
        assert r["cls"] == "SXFunction"  # CasADi's interpreter, the same numbers
        np.testing.assert_array_equal(r["values"], np.multiply([1, 2, 3], k + 2))
    warning_lines = [line for line in proc.stderr.splitlines() if "Warning" in line]
    assert len(warning_lines) == 1, proc.stderr
    (line,) = warning_lines
    assert "<string>" in line  # shown at the caller's line, not a line of tetherbar
    assert says in line
    assert f"compiled=True falls back to CasADi's interpreter, {backend.FALLBACK_SPEED}" in line
    assert "apt install gcc" in line and "tetherbar doctor" in line


def test_find_compiler_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """gcc first, then cc, on PATH; ``$CC`` wins, split as a shell would."""
    for name in ("gcc", "cc"):
        exe = tmp_path / name
        exe.write_text("#!/bin/sh\nexit 0\n")
        exe.chmod(0o755)
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert backend.find_compiler() == ("gcc",)
    (tmp_path / "gcc").unlink()
    assert backend.find_compiler() == ("cc",)
    monkeypatch.setenv("CC", f"'{tmp_path / 'cc'}' -O1")
    assert backend.find_compiler() == (str(tmp_path / "cc"), "-O1")
    (tmp_path / "cc").unlink()
    monkeypatch.delenv("CC")
    with pytest.raises(backend.NoCompilerError, match="looked for gcc, cc on PATH"):
        backend.find_compiler()


def test_compiler_problem_for_a_process_that_does_not_compile(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What a sweep's main process can report once: the same line as the warning."""
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    problem = backend.compiler_problem()
    assert problem is not None
    assert problem.startswith("no C compiler found (looked for gcc, cc on PATH): compiled=True")
    assert backend.FALLBACK_SPEED in problem and "\n" not in problem
    if HAS_GCC:
        monkeypatch.undo()
        monkeypatch.delenv("CC", raising=False)
        assert backend.compiler_problem() is None
