"""Faults around a running sweep (tetherbar.sweeps): the main process killed under its
workers, two sweeps started into one directory, the lock files, and the temporary files
a worker must not leave.

The processes are real: a sweep's main process is started as a child, its workers are found
through ``/proc`` (Linux) by their parent pids before it is killed, and their exit is watched.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tetherbar import sweeps as sw
from tetherbar.sweeps import store, worker
from tetherbar.symbolic import backend

LONG = """
[sweep]
name = "long"
scenario = "paper-circle"
t_final = 5.0

[axes]
attitude_error_deg = {{ linspace = [0.0, 180.0, {n}] }}
"""

MAIN = r"""
import sys
from tetherbar import sweeps as sw
sw.run_sweep(sw.load_sweep(sys.argv[1]), sys.argv[2], workers=int(sys.argv[3]),
             start_method=sys.argv[4])
"""

linux_only = pytest.mark.skipif(
    not Path("/proc/self/stat").exists(), reason="finds processes through /proc (Linux)"
)


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, or None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return fields[0], int(fields[1])


def _descendants(root: int) -> set[int]:
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (st := _stat(int(entry.name))) is not None:
            parents[int(entry.name)] = st[1]
    found: set[int] = set()
    frontier = {root}
    while frontier:
        frontier = {pid for pid, ppid in parents.items() if ppid in frontier} - found
        found |= frontier
    return found


def _running(pids: set[int]) -> set[int]:
    """The pids that are still processes (a zombie has exited: it only waits to be reaped)."""
    return {pid for pid in pids if (st := _stat(pid)) is not None and st[0] != "Z"}


def _stored(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1.0) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
    except sqlite3.OperationalError:  # being created
        return 0


def _wait_for(condition, timeout: float, what: str, proc: subprocess.Popen) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the sweep ended before {what}: {proc.returncode}\n{err[-2000:]}")
        if time.monotonic() > deadline:
            pytest.fail(f"no {what} within {timeout:.0f} s")
        time.sleep(0.05)


# --- the main process dies: its workers follow ---------------------------------------------------


@linux_only
@pytest.mark.parametrize(
    ("sig", "method"),
    [
        (signal.SIGKILL, "forkserver"),
        # the same death of the main process; spawn: the workers are its own children
        pytest.param(signal.SIGTERM, "forkserver", marks=pytest.mark.slow),
        pytest.param(signal.SIGHUP, "forkserver", marks=pytest.mark.slow),
        pytest.param(signal.SIGKILL, "spawn", marks=pytest.mark.slow),
    ],
    ids=lambda v: v.name if isinstance(v, signal.Signals) else v,
)
def test_workers_exit_when_the_main_process_dies(
    tmp_path: Path, sig: signal.Signals, method: str
) -> None:
    """Kill only the main process (not its process group): the workers, the fork server and
    the resource tracker must all exit within a few seconds, and nothing may hold the main
    process's stdout and stderr open (before: two workers of about 150 MB each stayed,
    blocked on their task queue, forever). The main process is not reaped until its pipes
    close, as a parent reading its output would do: the workers must see it die even as a
    zombie."""
    path = tmp_path / "long.toml"
    path.write_text(LONG.format(n=2000))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-c", MAIN, str(path), str(out), "2", method],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    children: set[int] = set()
    try:
        # busy workers: one row stored, so both workers exist and have run tasks
        _wait_for(lambda: _stored(out / sw.DB_NAME) >= 1, 120.0, "stored row", proc)
        children = _descendants(proc.pid)
        assert len(children) >= 2, f"expected the pool's processes under {proc.pid}: {children}"
        os.kill(proc.pid, sig)  # the main process only
        try:
            proc.communicate(timeout=15.0)  # returns once no process holds the pipes
        except subprocess.TimeoutExpired:
            pytest.fail(f"stdout/stderr still open 15 s after {sig.name}: {_running(children)}")
        assert proc.returncode == -sig
        deadline = time.monotonic() + 10.0
        while _running(children) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _running(children), f"still running after {sig.name}: {_running(children)}"
    finally:
        for pid in _running(children):  # ours: do not leave them behind if the test failed
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


# --- two sweeps into one directory ---------------------------------------------------------------


def test_second_sweep_into_a_busy_directory_is_refused(tmp_path: Path) -> None:
    """Two identical sweeps into one directory: the second one exits at once (code 2) with a
    message naming the directory and the process that holds it, instead of running every
    simulation a second time; after the first one dies, the directory is free again."""
    path = tmp_path / "long.toml"
    path.write_text(LONG.format(n=2000))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "tetherbar", "sweep", str(path), "--out", str(out),
           "--workers", "0", "--quiet", "--no-plot"]  # fmt: skip
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: _stored(out / sw.DB_NAME) >= 1, 120.0, "stored row", first)
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert first.poll() is None, "the first sweep ended: the second one was not concurrent"
        assert second.returncode == 2, second.stderr
        assert "in use by another sweep" in second.stderr, second.stderr
        assert str(out) in second.stderr and f"process {first.pid}" in second.stderr
        assert "Traceback" not in second.stderr
    finally:
        first.kill()
        first.communicate()
    # the kernel released the lock with the process: the lock file (and its stale pid) does
    # not block the next sweep
    assert (out / sw.LOCK_NAME).exists()
    with store.directory_lock(out):
        assert (out / sw.LOCK_NAME).read_text().strip() == str(os.getpid())


def test_run_sweep_refuses_a_locked_directory(tmp_path: Path) -> None:
    path = tmp_path / "long.toml"
    path.write_text(LONG.format(n=2))
    d = sw.load_sweep(path)
    out = tmp_path / "out"
    out.mkdir()
    with store.directory_lock(out):
        with pytest.raises(sw.SweepBusyError, match=f"process {os.getpid()} holds runs.lock"):
            sw.run_sweep(d, out, workers=0)
    assert not (out / sw.DB_NAME).exists()  # refused before anything was opened
    assert (out / sw.LOCK_NAME).stat().st_mode & 0o777 == 0o600


def test_lock_file_that_is_a_symlink_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "long.toml"
    path.write_text(LONG.format(n=2))
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "elsewhere"
    (out / sw.LOCK_NAME).symlink_to(target)
    with pytest.raises(sw.SweepError, match="symbolic link"):
        sw.run_sweep(sw.load_sweep(path), out, workers=0)
    assert not target.exists()  # not created through the link


# --- the build lock --------------------------------------------------------------------------


def test_build_lock_is_in_the_cache_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Not a predictable name in the shared /tmp: a 0600 file under the user's cache."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("TETHERBAR_CACHE", str(cache))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr("tempfile.tempdir", None)
    with worker.build_lock("some structure"):
        (lock,) = (cache / "locks").iterdir()
        assert lock.stat().st_mode & 0o777 == 0o600
        assert (cache / "locks").stat().st_mode & 0o777 == 0o700
    assert list((tmp_path / "tmp").iterdir()) == []


def test_build_lock_does_not_follow_a_planted_symlink(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "cache"
    monkeypatch.setenv("TETHERBAR_CACHE", str(cache))
    with worker.build_lock("k"):
        (lock,) = (cache / "locks").iterdir()
    lock.unlink()
    victim = tmp_path / "victim"
    lock.symlink_to(victim)
    with worker.build_lock("k"):  # no lock rather than a file created through the link
        pass
    assert not victim.exists()


def test_cache_lock_excludes_another_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("TETHERBAR_CACHE", str(tmp_path))
    # the other process says when it has imported tetherbar and is about to take the lock
    # (importing can take seconds on a loaded machine: the wait is timed from there on)
    probe = (
        "import sys, time; from tetherbar.symbolic import backend\n"
        "print('ready', flush=True); t0 = time.monotonic()\n"
        "with backend.cache_lock('shared'): print(time.monotonic() - t0)\n"
    )
    with backend.cache_lock("shared"):
        other = subprocess.Popen([sys.executable, "-c", probe], stdout=subprocess.PIPE,
                                 text=True, env={**os.environ})  # fmt: skip
        assert other.stdout is not None
        assert other.stdout.readline().strip() == "ready"
        time.sleep(1.0)
        assert other.poll() is None  # waiting for the lock
    waited = float(other.communicate(timeout=30)[0])
    assert waited > 0.5


# --- temporary files of a worker ----------------------------------------------------------------


def test_worker_leaves_no_temporary_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker that cannot read the scenario's path (another machine) parses the shipped
    text from memory: nothing is written to the temporary directory."""
    scenario = tmp_path / "mine.toml"
    scenario.write_text('mode = "exact"\nduration = 2.0\n')
    path = tmp_path / "s.toml"
    path.write_text(
        '[sweep]\nscenario = "mine.toml"\n[axes]\nattitude_error_deg = { values = [0.0] }\n'
    )
    payload = json.loads(sw.load_sweep(path).payload())
    payload["definition"]["sweep"]["scenario"] = str(tmp_path / "gone" / "mine.toml")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))
    monkeypatch.setattr("tempfile.tempdir", None)
    w = worker.Worker(payload)
    assert w.base.t_final == 2.0  # the shipped text, not the default 30 s
    assert list(tmp.iterdir()) == []


POOL_CHILD = r"""
import atexit, concurrent.futures as cf, multiprocessing, os, shutil, sys, tempfile


def task(register):
    from tetherbar.sweeps import worker

    if register:
        worker.atexit_in_child()
    # what the compiled mode does when the cache cannot be used: a private directory removed
    # by an atexit handler
    path = tempfile.mkdtemp(prefix="tetherbar-cache-")
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


if __name__ == "__main__":
    ctx = multiprocessing.get_context(sys.argv[1])
    with cf.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        path = pool.submit(task, sys.argv[2] == "register").result()
    print(path)
"""


@pytest.fixture
def short_tmp() -> Iterator[Path]:
    """A temporary directory with a short path, for ``TMPDIR``: the forkserver's socket lives
    there, and a Unix socket's path is limited to 108 bytes, which pytest's own ``tmp_path``
    exceeds under xdist."""
    path = Path(tempfile.mkdtemp(prefix="tb", dir="/tmp"))
    yield path
    shutil.rmtree(path, ignore_errors=True)


@pytest.mark.parametrize(
    ("method", "register"),
    [("forkserver", True), ("spawn", True), ("forkserver", False)],
    ids=["forkserver", "spawn", "forkserver-unregistered"],
)
def test_pool_worker_runs_its_atexit_handlers(
    tmp_path: Path, short_tmp: Path, method: str, register: bool
) -> None:
    """A forked pool worker ends with os._exit, which skips atexit: with
    :func:`~tetherbar.sweeps.worker.atexit_in_child` (called by every sweep worker) the handler
    that removes the compiled mode's private directory still runs; without it, the directory
    stays (the check can fail; a spawned worker ends with sys.exit, which runs them)."""
    script = tmp_path / "child.py"
    script.write_text(POOL_CHILD)
    tmp = short_tmp
    env = {**os.environ, "TMPDIR": str(tmp)}
    cmd = [sys.executable, str(script), method, "register" if register else "no"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stderr
    path = Path(out.stdout.strip())
    assert path.parent == tmp  # the worker created it there
    assert list(tmp.iterdir()) == ([] if register else [path])


@pytest.mark.slow
def test_compiled_sweep_leaves_no_temporary_directory(tmp_path: Path, short_tmp: Path) -> None:
    """Compiled mode with an unusable cache (writable by every user): each worker compiles into
    a private directory; once the sweep's process has ended, the temporary directory is empty
    (about 20 s: two compilations; before, two directories of 0.5 MB stayed)."""
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o777)
    tmp = short_tmp
    path = tmp_path / "compiled.toml"
    path.write_text(LONG.format(n=4).replace("[axes]", "[simulation]\ncompiled = true\n\n[axes]"))
    assert sw.load_sweep(path).simulation["compiled"] is True
    env = {**os.environ, "TETHERBAR_CACHE": str(cache), "TMPDIR": str(tmp)}
    cmd = [sys.executable, "-c", MAIN, str(path), str(tmp_path / "out"), "2", "forkserver"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert out.returncode == 0, out.stderr
    assert "cannot be used" in out.stderr  # the workers did compile into private directories
    assert _stored(tmp_path / "out" / sw.DB_NAME) == 4
    assert list(tmp.iterdir()) == []


# --- a fault inside a chunk of runs --------------------------------------------------------------

CHUNK = """
[sweep]
scenario = "paper-circle"
t_final = 1.0

[simulation]
compiled = true

[axes]
attitude_error_deg = { values = [0.0, 45.0, 90.0, 135.0] }
"""


def _chunk_worker(tmp_path: Path) -> tuple[worker.Worker, list[tuple[int, dict[str, float]]]]:
    path = tmp_path / "chunk.toml"
    path.write_text(CHUNK)
    d = sw.load_sweep(path)
    return worker.Worker(json.loads(d.payload())), list(d.runs())


def _no_wall(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_a_run_that_cannot_start_is_an_error_row_of_its_chunk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    w, runs = _chunk_worker(tmp_path)
    good = w.run_chunk(runs)
    real = worker.initial_state

    def broken(*args: object, **kw: object) -> object:
        inputs = args[-1]
        assert isinstance(inputs, dict)
        if inputs["attitude_error_deg"] == 90.0:
            raise ValueError("planted: no initial state for 90 deg")
        return real(*args, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(worker, "initial_state", broken)
    rows = w.run_chunk(runs)
    assert [r["run_id"] for r in rows] == [0, 1, 2, 3]
    assert rows[2]["status"] == sw.ERROR_STATUS
    assert rows[2]["message"] == "ValueError: planted: no initial state for 90 deg"
    assert rows[2]["tension_min_N"] is None and rows[2]["wall_time_s"] >= 0
    assert _no_wall(rows[:2] + rows[3:]) == _no_wall(good[:2] + good[3:])


def test_a_batch_that_raises_is_flown_run_by_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """If ``simulate_many`` raises, each run of the group is flown alone by ``simulate``: the
    rows are those of single runs, none an error."""
    w, runs = _chunk_worker(tmp_path)
    single = [w.run(rid, inputs) for rid, inputs in runs]

    def broken(*args: object, **kw: object) -> object:
        raise RuntimeError("planted: the batch failed")

    monkeypatch.setattr(worker, "simulate_many", broken)
    rows = w.run_chunk(runs)
    assert all(r["status"] == "SUCCESS" for r in rows)
    assert _no_wall(rows) == _no_wall(single)
