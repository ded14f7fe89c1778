"""Where the runs of a sweep execute: a local process pool, a Dask cluster, or this process.

Each executor takes the sweep's payload and the runs to do, cuts them into chunks of
consecutive runs (:func:`chunk_size`: at most :data:`CHUNK_RUNS`, and small enough that every
worker gets several), submits :func:`run_chunk` for each (a bounded window of chunks at a
time: memory flat in the number of runs) and yields the rows as the chunks finish. The local
pool's workers exit when the sweep's main process dies.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import itertools
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from typing import Any

from .errors import SweepError
from .worker import run_chunk

__all__ = [
    "CHUNK_RUNS",
    "WATCHDOG_PERIOD_S",
    "chunk_size",
    "chunks",
    "pool_rows",
    "dask_rows",
    "serial_rows",
    "default_workers",
]

#: The runs to do: ``(run_id, inputs)``.
Runs = Iterable[tuple[int, dict[str, float]]]
Chunk = list[tuple[int, dict[str, float]]]

#: Most runs per chunk: about 0.2 s of a worker's time for 15-s runs of the paper's system
#: (the rows of a chunk are stored together when it ends; a chunk cut short by a kill is run
#: again on resume).
CHUNK_RUNS = 32


def chunk_size(n_runs: int | None, slots: int) -> int:
    """Runs per chunk for ``n_runs`` runs on ``slots`` workers: :data:`CHUNK_RUNS`, or fewer so
    that each worker gets at least four chunks (a short sweep stays spread over the workers)."""
    if n_runs is None:
        return CHUNK_RUNS
    return max(1, min(CHUNK_RUNS, math.ceil(n_runs / (4 * max(slots, 1)))))


def chunks(todo: Runs, size: int) -> Iterator[Chunk]:
    """``todo`` in lists of ``size`` consecutive runs (the last one shorter)."""
    it = iter(todo)
    while chunk := list(itertools.islice(it, size)):
        yield chunk


def _start_method() -> str:
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


#: How often a pool worker checks that the sweep's main process is alive, s.
WATCHDOG_PERIOD_S = 0.5
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _exit_with_parent(main_pid: int) -> None:
    """Pool initializer: this worker exits when the sweep's main process dies.

    Without it, a ``SIGKILL``, ``SIGTERM`` or ``SIGHUP`` of the main process leaves the workers
    waiting forever on their task queue (each holds its own end of it), with stdout open. On
    Linux the kernel kills a worker when its parent dies (``prctl(PR_SET_PDEATHSIG)``): the
    main process with ``spawn``; with ``forkserver`` the parent is the fork server, which
    outlives the main process as long as a worker holds its liveness pipe, so everywhere a
    daemon thread also checks every :data:`WATCHDOG_PERIOD_S` that the parent is the same and
    the main process still runs (not a zombie), and ends the worker otherwise.
    """
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if not _alive(main_pid):  # died before the prctl took effect
        os._exit(1)
    threading.Thread(
        target=_watchdog, args=(parent, main_pid), name="tetherbar-watchdog", daemon=True
    ).start()


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs. A zombie does not: it has exited and waits for its parent
    to read its status, which a parent blocked reading the sweep's output never does (and
    the workers, holding that output open, would wait for it forever)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            data = f.read()
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel, which cannot tell a zombie
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # another user's process: the pid was reused
            return False
        return True
    state = data[data.rindex(b")") + 2 :][:1]
    return state not in (b"Z", b"X")


def _watchdog(parent: int, main_pid: int) -> None:
    while True:
        time.sleep(WATCHDOG_PERIOD_S)
        if os.getppid() != parent or not _alive(main_pid):
            os._exit(1)


def pool_rows(
    payload: str,
    todo: Runs,
    workers: int,
    start_method: str | None,
    n_runs: int | None = None,
) -> Iterator[dict[str, Any]]:
    """The rows of ``todo`` (``n_runs`` of them, if known) from a local pool of ``workers``."""
    method = start_method or _start_method()
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        # workers fork from a server that has imported tetherbar already (fast start)
        ctx.set_forkserver_preload([run_chunk.__module__])
    pool = cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_exit_with_parent,
        initargs=(os.getpid(),),
    )
    window = 2 * workers + 2
    it = chunks(todo, chunk_size(n_runs, workers))
    pending: set[cf.Future[list[dict[str, Any]]]] = set()
    try:
        for chunk in it:
            pending.add(pool.submit(run_chunk, payload, chunk))
            if len(pending) >= window:
                break
        while pending:
            done, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                yield from fut.result()
            for chunk in it:
                pending.add(pool.submit(run_chunk, payload, chunk))
                if len(pending) >= window:
                    break
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def dask_rows(
    payload: str,
    digest: str,
    todo: Runs,
    scheduler: Any,
    n_runs: int | None = None,
) -> Iterator[dict[str, Any]]:
    """The rows of ``todo`` from the Dask cluster of ``scheduler`` (an address or a client)."""
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise SweepError(
            "--scheduler needs Dask distributed: pip install 'tetherbar[dask]'"
        ) from exc
    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--scheduler {scheduler!r}: cannot connect ({exc})") from exc
    else:
        client = scheduler
    try:
        nthreads = sum(client.nthreads().values()) or 1
        window = 2 * nthreads + 2
        it = chunks(todo, chunk_size(n_runs, nthreads))
        queue = as_completed()

        def submit(chunk: Chunk) -> None:
            key = f"tetherbar-sweep-{digest[:12]}-{chunk[0][0]}-{len(chunk)}"
            queue.add(client.submit(run_chunk, payload, chunk, key=key, pure=False))

        for n, chunk in enumerate(it, 1):
            submit(chunk)
            if n >= window:
                break
        for fut in queue:
            rows: list[dict[str, Any]] = fut.result()
            fut.release()
            yield from rows
            nxt = next(it, None)
            if nxt is not None:
                submit(nxt)
    finally:
        if own:
            client.close()


def serial_rows(payload: str, todo: Runs, n_runs: int | None = None) -> Iterator[dict[str, Any]]:
    """The rows of ``todo`` in this process, a chunk at a time."""
    for chunk in chunks(todo, chunk_size(n_runs, 1)):
        yield from run_chunk(payload, chunk)


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1
