"""Running a sweep: take its directory's lock, resume from its store, pick an executor, store
each row as it arrives, and report."""

from __future__ import annotations

import os
import time
import warnings
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..symbolic.backend import cache_problem, compiler_problem
from .definition import SweepDefinition
from .errors import SweepError
from .executors import dask_rows, default_workers, pool_rows, serial_rows
from .store import DB_NAME, Store, directory_lock
from .worker import ERROR_STATUS

__all__ = ["RESOLVED_NAME", "Progress", "SweepReport", "run_sweep"]

#: The resolved sweep file, written next to the database.
RESOLVED_NAME = "sweep.toml"


@dataclass
class SweepReport:
    """How a sweep ran: counts, outcomes and throughput of this invocation."""

    name: str
    out_dir: Path
    total: int
    skipped: int
    completed: int
    wall_time_s: float
    workers: str
    outcomes: Counter[str] = field(default_factory=Counter)
    first_error: str | None = None

    @property
    def runs_per_s(self) -> float:
        return self.completed / self.wall_time_s if self.wall_time_s > 0 else float("nan")

    @property
    def errors(self) -> int:
        return self.outcomes.get(ERROR_STATUS, 0)


Progress = Callable[[int, int, Mapping[str, Any]], None]


def run_sweep(
    definition: SweepDefinition,
    out_dir: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: Any = None,
    progress: Progress | None = None,
    start_method: str | None = None,
) -> SweepReport:
    """Run a sweep's missing runs, committing each row to ``out_dir/runs.sqlite`` as it ends.

    Parameters
    ----------
    definition : SweepDefinition
    out_dir : str or path
        Created if needed. ``sweep.toml`` (the resolved sweep file) and ``runs.sqlite`` are
        written there; runs already stored are skipped (resume), runs that raised are retried.
    workers : int, optional
        Processes of the local pool (default: the CPUs available); ``0`` runs in this process.
    scheduler : str or distributed.Client, optional
        A Dask scheduler's address (or a client): run on that cluster instead of a local pool.
        Give its workers one thread each (``--nthreads 1``): the runs are CPU-bound Python.
    progress : callable, optional
        ``progress(done, total, row)`` after each stored row (``done`` counts stored rows of
        this sweep, skipped ones included).
    start_method : {"forkserver", "spawn"}, optional
        Of the local pool (default: forkserver where available).

    Returns
    -------
    SweepReport

    Raises
    ------
    SweepError
        The directory holds another sweep, or the scheduler cannot be reached.
    SweepBusyError
        Another sweep is running into the same directory.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SweepError(f"cannot create the output directory {out} ({exc.strerror})") from exc
    with directory_lock(out):
        return _run_locked(definition, out, workers, scheduler, progress, start_method)


def _run_locked(
    definition: SweepDefinition,
    out: Path,
    workers: int | None,
    scheduler: Any,
    progress: Progress | None,
    start_method: str | None,
) -> SweepReport:
    store = Store(out / DB_NAME, definition)
    if definition.simulation.get("compiled") and (problem := cache_problem()) is not None:
        warnings.warn(problem, RuntimeWarning, stacklevel=3)  # the workers' are silenced
    if definition.simulation.get("compiled") and (problem := compiler_problem()) is not None:
        warnings.warn(problem, RuntimeWarning, stacklevel=3)  # no compiler: the interpreter
    try:
        (out / RESOLVED_NAME).write_text(definition.to_toml(), encoding="utf-8")
        done = store.done()
        total = definition.n_runs
        todo = ((rid, inputs) for rid, inputs in definition.runs() if rid not in done)
        n_todo = total - sum(1 for rid in done if 0 <= rid < total)
        payload = definition.payload()
        if scheduler is not None:
            rows = dask_rows(payload, definition.digest, todo, scheduler, n_todo)
            label = f"dask {scheduler if isinstance(scheduler, str) else 'client'}"
        elif workers == 0:
            rows, label = serial_rows(payload, todo, n_todo), "in process"
        else:
            n = workers or default_workers()
            if n < 0:
                raise SweepError(f"--workers must be >= 0, got {n}")
            rows, label = pool_rows(payload, todo, n, start_method, n_todo), f"{n} workers"
        report = SweepReport(definition.name, out, total, len(done), 0, 0.0, label)
        wall0 = time.perf_counter()
        count = len(done)
        try:
            for row in rows:
                store.insert(row)
                count += 1
                report.completed += 1
                report.outcomes[row["status"]] += 1
                if row["status"] == ERROR_STATUS and report.first_error is None:
                    report.first_error = f"run {row['run_id']}: {row['message']}"
                if progress is not None:
                    progress(count, total, row)
        finally:
            report.wall_time_s = time.perf_counter() - wall0
            close = getattr(rows, "close", None)
            if close is not None:
                close()
    finally:
        store.close()
    return report
