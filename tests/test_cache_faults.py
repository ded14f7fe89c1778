"""Faults of the compiled-mode cache (tetherbar.symbolic.backend.compile_function): a temporary
directory on another filesystem, a read-only cache, a truncated or corrupted library (or
checksum file), a library with its right checksum that cannot be loaded, the work directories
of killed compiles, two processes compiling the same graph at once, the key (the graph, the
flags, the compiler), and ``$CC`` with arguments. Compiled mode without a compiler is tested
in ``test_doctor.py``.

Each fault runs in a child process where it could crash (a bus error from loading a truncated
library kills the process that loads it): the child compiles a tiny CasADi function (about
0.2 s) and prints, as JSON, the class of what it got (``External``: compiled C; ``SXFunction``:
CasADi's interpreter) and its values at a fixed point. The parent compares those values with
CasADi's interpreter: the compiled C evaluates the same expression with the same libm, so they
agree to rounding (``rtol = 1e-14``).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from tetherbar.symbolic import backend

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

POINT = [0.1, 0.2, 0.3]

CHILD = r"""
import json, sys, time, warnings
import casadi as ca
from tetherbar.symbolic.backend import compile_function

warnings.simplefilter("always")
start = float(sys.argv[1]) if len(sys.argv) > 1 else 0.0
while time.time() < start:  # a common start time: concurrent children compile together
    time.sleep(0.001)
x = ca.SX.sym("x", 3)
names = sys.argv[2:] or ["tb_tiny"]
out = []
for k, name in enumerate(names):
    f = ca.Function(name, [x], [ca.sin(x) * 2 + x**2 + k])
    t0 = time.time()
    g = compile_function(f)
    t1 = time.time()
    values = [float(v) for v in g(POINT).full().ravel()]
    out.append({"k": k, "cls": g.class_name(), "values": values, "t0": t0, "t1": t1})
print(json.dumps(out))
""".replace("POINT", repr(POINT))


def expected(k: int = 0) -> np.ndarray:
    x = ca.SX.sym("x", 3)
    f = ca.Function("ref", [x], [ca.sin(x) * 2 + x**2 + k])
    return np.asarray(f(POINT)).ravel()


def run_child(
    cache: Path,
    *args: str,
    prefix: tuple[str, ...] = (),
    env: dict[str, str] | None = None,
    timeout: float = 60.0,
) -> tuple[list[dict], str]:
    """Run the child with ``TETHERBAR_CACHE=cache``; returns its JSON and its stderr."""
    full_env = {k: v for k, v in os.environ.items() if k != "CC"}  # gcc unless env says
    full_env.update({"TETHERBAR_CACHE": str(cache), **(env or {})})
    proc = subprocess.run(
        [*prefix, sys.executable, "-c", CHILD, *args],
        capture_output=True,
        text=True,
        env=full_env,
        timeout=timeout,
    )
    assert proc.returncode == 0, (
        f"child exited with {proc.returncode} (negative: killed by that signal, -7 is SIGBUS)\n"
        f"{proc.stderr[-2000:]}"
    )
    assert "Traceback" not in proc.stderr, proc.stderr
    return json.loads(proc.stdout), proc.stderr


def assert_compiled_and_right(results: list[dict]) -> None:
    for r in results:
        assert r["cls"] == "External", r  # compiled C, not the interpreter
        np.testing.assert_allclose(r["values"], expected(r["k"]), rtol=1e-14, atol=0)


def libraries(cache: Path) -> list[Path]:
    return sorted(cache.glob("*.so"))


def assert_cache_consistent(cache: Path, count: int = 1) -> None:
    """``count`` libraries, each with a matching checksum file, and no temporary leftovers."""
    libs = libraries(cache)
    assert len(libs) == count, sorted(p.name for p in cache.iterdir())
    for lib in libs:
        recorded = Path(str(lib) + backend.CHECKSUM_SUFFIX).read_text().strip()
        assert recorded == backend._sha256_file(lib)
    leftovers = [p.name for p in cache.iterdir() if p.name.startswith(".")]
    assert leftovers == []


# --- cross-device ---------------------------------------------------------------------------


def test_temporary_directory_on_another_filesystem(tmp_path: Path) -> None:
    """TMPDIR on a tmpfs (/dev/shm), the cache on the disk: the rename into the cache must not
    cross filesystems (it failed with EXDEV when the library was built in TMPDIR)."""
    shm = Path("/dev/shm")
    cache = tmp_path / "cache"
    if not shm.is_dir() or os.stat(shm).st_dev == os.stat(tmp_path).st_dev:
        pytest.skip("no tmpfs on another device than the test's temporary directory")
    tmpdir = Path(shm) / f"tetherbar-test-{os.getpid()}"
    tmpdir.mkdir()
    try:
        results, err = run_child(cache, env={"TMPDIR": str(tmpdir)})
        assert "Warning" not in err, err
        assert_compiled_and_right(results)
        assert_cache_consistent(cache)
        assert list(tmpdir.iterdir()) == []  # nothing built or left in TMPDIR
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def test_rename_across_devices_is_never_attempted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Simulated in-process (for machines without a second filesystem): every rename whose
    source is outside the cache directory raises EXDEV, as the kernel would if the source
    were on another device."""
    cache = (tmp_path / "cache").resolve()
    real_replace = os.replace

    def replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        if cache not in Path(src).resolve().parents:
            raise OSError(errno.EXDEV, "Invalid cross-device link", str(src), None, str(dst))
        real_replace(src, dst)

    monkeypatch.setenv("TETHERBAR_CACHE", str(cache))
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # the old code built in TMPDIR
    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(os, "rename", replace)
    monkeypatch.setattr("tempfile.tempdir", None)
    x = ca.SX.sym("x", 3)
    g = backend.compile_function(ca.Function("tb_xdev", [x], [ca.sin(x) * 2 + x**2]))
    assert g.class_name() == "External"
    np.testing.assert_allclose(np.asarray(g(POINT)).ravel(), expected(), rtol=1e-14)
    assert_cache_consistent(cache)


# --- read-only cache ------------------------------------------------------------------------


def _read_only_prefix(cache: Path) -> tuple[str, ...]:
    """A command prefix under which ``cache`` is read-only for the child.

    Not root: ``chmod 0500`` is enough (done here). Root ignores the mode bits, so the child
    runs in its own mount namespace where ``cache`` is bind-mounted read-only (EROFS on any
    write, as on a read-only disk); skip where that is not permitted.
    """
    if os.geteuid() != 0:
        cache.chmod(0o500)
        return ()
    unshare = shutil.which("unshare")
    if unshare is None:
        pytest.skip("root, and no unshare(1) to make a read-only mount: cannot test")
    script = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" "$0" && exec "$@"'
    probe = subprocess.run(
        [unshare, "-m", "sh", "-c", script + " 2>&1", str(cache), "sh", "-c", f"touch '{cache}/x'"],
        capture_output=True,
        text=True,
    )
    if "Read-only file system" not in probe.stdout + probe.stderr:
        pytest.skip(f"root, and no read-only mount possible here: {probe.stdout + probe.stderr}")
    return (unshare, "-m", "sh", "-c", script, str(cache))


def test_read_only_empty_cache_falls_back_with_one_warning(tmp_path: Path) -> None:
    """Nothing cached, cache not writable: the graphs compile into a private temporary
    directory (removed at exit), with one warning for the two graphs, not a crash."""
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    prefix = _read_only_prefix(cache)
    try:
        results, err = run_child(
            cache, "0", "tb_ro_a", "tb_ro_b", prefix=prefix, env={"TMPDIR": str(tmpdir)}
        )
    finally:
        cache.chmod(0o700)
    assert_compiled_and_right(results)
    assert err.count("RuntimeWarning") == 1, err
    assert "not writable" in err and str(cache) in err
    assert list(cache.iterdir()) == []
    assert list(tmpdir.iterdir()) == []  # the private directory is removed at exit


def test_read_only_cache_with_the_library_loads_it_silently(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    assert_compiled_and_right(run_child(cache)[0])  # fills the cache, writable
    before = {p.name: p.stat().st_mtime_ns for p in cache.iterdir()}
    prefix = _read_only_prefix(cache)
    try:
        results, err = run_child(cache, prefix=prefix)
    finally:
        cache.chmod(0o700)
    assert_compiled_and_right(results)
    assert "Warning" not in err, err  # loaded from the cache: nothing had to be written
    assert {p.name: p.stat().st_mtime_ns for p in cache.iterdir()} == before


def test_cache_that_cannot_be_created_falls_back(tmp_path: Path) -> None:
    """``TETHERBAR_CACHE`` below a regular file: the directory cannot exist at all."""
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    results, err = run_child(blocker / "cache", "0", "tb_nc_a", "tb_nc_b")
    assert_compiled_and_right(results)
    assert err.count("RuntimeWarning") == 1, err
    assert "cannot be used" in err


def test_cache_writable_by_everyone_is_not_trusted(tmp_path: Path) -> None:
    """Anyone could plant a library (with a matching checksum) in a world-writable cache."""
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o777)
    results, err = run_child(cache)
    assert_compiled_and_right(results)
    assert err.count("RuntimeWarning") == 1 and "writable by every user" in err, err
    assert list(cache.iterdir()) == []


# --- a truncated or corrupted library ---------------------------------------------------------


@pytest.mark.parametrize(
    "fault", ["truncated", "bytes flipped", "checksum missing", "checksum garbage", "empty"]
)
def test_damaged_library_is_compiled_again(tmp_path: Path, fault: str) -> None:
    """A damaged cached library (a crash or a full disk while it was written, or a cache of
    an older tetherbar without checksums) is compiled again; loading it would kill the
    process (a truncated library: SIGBUS, every run)."""
    cache = tmp_path / "cache"
    assert_compiled_and_right(run_child(cache)[0])
    (lib,) = libraries(cache)
    good = lib.read_bytes()
    if fault == "truncated":
        lib.write_bytes(good[: len(good) // 2])
    elif fault == "bytes flipped":  # same size: only a checksum sees it
        middle = len(good) // 2
        lib.write_bytes(good[:middle] + bytes(b ^ 0xFF for b in good[middle : middle + 64])
                        + good[middle + 64 :])  # fmt: skip
    elif fault == "checksum missing":
        Path(str(lib) + backend.CHECKSUM_SUFFIX).unlink()
    elif fault == "checksum garbage":  # not even ASCII
        Path(str(lib) + backend.CHECKSUM_SUFFIX).write_bytes(b"\xff\xfe" * 40)
    else:
        lib.write_bytes(b"")
    assert lib.read_bytes() != good or fault.startswith("checksum")
    results, err = run_child(cache)
    assert_compiled_and_right(results)
    assert "Warning" not in err, err
    assert_cache_consistent(cache)
    assert lib.read_bytes() == good  # the same library again (deterministic build)


def test_unloadable_library_with_a_matching_checksum_is_replaced(tmp_path: Path) -> None:
    """A complete file with its right checksum that is no library (another machine's, or
    written by something else): one warning, compiled again in place, so that the next
    process loads it silently instead of compiling for itself every time."""
    cache = tmp_path / "cache"
    assert_compiled_and_right(run_child(cache)[0])
    (lib,) = libraries(cache)
    good = lib.read_bytes()
    lib.write_bytes(b"not an ELF file\n" * 64)
    Path(str(lib) + backend.CHECKSUM_SUFFIX).write_text(backend._sha256_file(lib) + "\n")
    results, err = run_child(cache)
    assert_compiled_and_right(results)
    assert err.count("RuntimeWarning") == 1 and "could not load" in err, err
    assert lib.read_bytes() == good  # rebuilt in the cache, not in a private directory
    assert_cache_consistent(cache)
    results, err = run_child(cache)
    assert_compiled_and_right(results)
    assert "Warning" not in err, err


def test_work_directories_of_killed_compiles_are_removed(tmp_path: Path) -> None:
    """A process killed while compiling leaves ``.NAME.so.PID.*/`` behind: the next build of
    that library removes those older than an hour and leaves a recent one (another process
    may be compiling in it)."""
    cache = tmp_path / "cache"
    assert_compiled_and_right(run_child(cache)[0])
    (lib,) = libraries(cache)
    old, recent = cache / f".{lib.name}.999999.old", cache / f".{lib.name}.999998.new"
    for work in (old, recent):
        work.mkdir()
        (work / "half.c").write_text("/* interrupted */")
    hours_ago = time.time() - 2 * 3600
    os.utime(old, (hours_ago, hours_ago))
    lib.unlink()  # the next process builds it again
    assert_compiled_and_right(run_child(cache)[0])
    assert not old.exists()
    assert (recent / "half.c").exists()
    shutil.rmtree(recent)
    assert_cache_consistent(cache)


# --- concurrent compiles --------------------------------------------------------------------


def test_concurrent_compiles_of_one_graph(tmp_path: Path) -> None:
    """Three processes compile the same graph into an empty cache at the same instant: each
    gets a complete library and the right numbers, the cache ends with one library."""
    cache = tmp_path / "cache"
    start = time.time() + 2.5  # after the children's imports
    env = {**os.environ, "TETHERBAR_CACHE": str(cache)}
    procs = [
        subprocess.Popen([sys.executable, "-c", CHILD, repr(start)], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(3)
    ]  # fmt: skip
    outs = [p.communicate(timeout=60) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert "Warning" not in err and "Traceback" not in err, err
    results = [json.loads(out)[0] for out, _ in outs]
    assert_compiled_and_right(results)
    # they did compile at the same time: each started before any other had finished
    assert max(r["t0"] for r in results) < min(r["t1"] for r in results), results
    assert_cache_consistent(cache)


# --- the key and the compiler -----------------------------------------------------------------


def test_key_is_the_graph_not_the_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 3)
    one = backend.compile_function(ca.Function("tb_same", [x], [x * 2]))
    two = backend.compile_function(ca.Function("tb_same", [x], [x * 3]))
    np.testing.assert_array_equal(np.asarray(one(POINT)).ravel(), np.multiply(POINT, 2))
    np.testing.assert_array_equal(np.asarray(two(POINT)).ravel(), np.multiply(POINT, 3))
    assert len(libraries(tmp_path)) == 2
    backend.compile_function(ca.Function("tb_same", [x], [x * 3]), flags=("-O1",))
    assert len(libraries(tmp_path)) == 3  # the flags are part of the key


def test_key_includes_the_compiler(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Another compiler command (or another version of it) builds its own library."""
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path))
    monkeypatch.delenv("CC", raising=False)
    x = ca.SX.sym("x", 3)
    f = ca.Function("tb_cc_key", [x], [x * 5])
    backend.compile_function(f)
    backend.compile_function(f)
    assert len(libraries(tmp_path)) == 1  # the same compiler: loaded, not built again
    monkeypatch.setenv("CC", "env gcc")
    g = backend.compile_function(f)
    assert g.class_name() == "External" and len(libraries(tmp_path)) == 2
    np.testing.assert_array_equal(np.asarray(g(POINT)).ravel(), np.multiply(POINT, 5))


@pytest.mark.parametrize("cc", ["env gcc", '"gcc" -O0', "env CCACHE_DISABLE=1 gcc"])
def test_cc_with_arguments_is_split(tmp_path: Path, cc: str) -> None:
    """``CC="ccache gcc"``: a compiler command with arguments, split as a shell would."""
    results, err = run_child(tmp_path / "cache", env={"CC": cc})
    assert "Warning" not in err, err
    assert_compiled_and_right(results)


def test_cc_that_cannot_be_split_falls_back_to_the_interpreter(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", CHILD],
        capture_output=True,
        text=True,
        env={**os.environ, "TETHERBAR_CACHE": str(tmp_path), "CC": 'gcc "-O2'},
        timeout=60,
    )
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    (result,) = json.loads(proc.stdout)
    assert result["cls"] == "SXFunction"
    np.testing.assert_allclose(result["values"], expected(), rtol=1e-14)
    assert proc.stderr.count("RuntimeWarning") == 1 and "CC=" in proc.stderr, proc.stderr


def test_cache_problem_says_why(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What a sweep's main process reports once (its workers' warnings are silenced)."""
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path / "good"))
    assert backend.cache_problem() is None
    assert list((tmp_path / "good").iterdir()) == []  # the probe is removed
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path / "file" / "cache"))
    problem = backend.cache_problem()
    assert problem is not None and "file/cache" in problem and "Not a directory" in problem
    (tmp_path / "open").mkdir(mode=0o777)
    (tmp_path / "open").chmod(0o777)
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path / "open"))
    problem = backend.cache_problem()
    assert problem is not None and "writable by every user" in problem
