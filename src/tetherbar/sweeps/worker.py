"""The task of every worker: simulate a chunk of runs of a sweep and reduce each to one row.

:func:`run_chunk` is the one function that the local process pool, the in-process loop and a
Dask cluster all run (:func:`run_task` runs one run alone). A worker builds the controller's
CasADi functions once per *structure* (parameters and gains) and keeps them for every run that
differs only in its initial state; the runs of a chunk that share a structure are flown by one
call of :func:`tetherbar.simulate_many` (the same numbers as one :func:`tetherbar.simulate`
per run, without its per-run overhead).
"""

from __future__ import annotations

import atexit
import contextlib
import json
import math
import multiprocessing
import multiprocessing.util
import threading
import time
import warnings
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.controller import Controller
from ..params import Gains, SystemParams
from ..sim.batch import simulate_many
from ..sim.loops import closed_loop
from ..sim.result import SimulationResult
from ..sim.simulate import simulate
from ..symbolic.backend import cache_lock
from .axes import Axis
from .perturb import initial_state, load_base, structure

__all__ = [
    "RESULT_COLUMNS",
    "CERTIFICATE_COLUMNS",
    "CERTIFY_STARTS",
    "result_columns",
    "ERROR_STATUS",
    "Worker",
    "RunStart",
    "build_lock",
    "run_chunk",
    "run_task",
    "atexit_in_child",
]

#: Columns of a row after the run id and the inputs: (name, SQLite type). Each is named as in
#: :meth:`tetherbar.sim.result.SimulationResult.summary` (``stats_steps`` and ``stats_nfev``
#: from its solver statistics), but ``wellposedness_slack``, the controller's, and
#: ``wall_time_s``, the run's whole cost in its worker (its structure and initial state, its
#: share of its chunk's batched integration and evaluation, its row).
RESULT_COLUMNS: tuple[tuple[str, str], ...] = (
    ("status", "TEXT"),
    ("t_event_s", "REAL"),
    ("t_final_s", "REAL"),
    ("final_position_error_m", "REAL"),
    ("peak_position_error_m", "REAL"),
    ("final_theta_deg", "REAL"),
    ("tension_min_N", "REAL"),
    ("min_T_cl_norm_N", "REAL"),
    ("min_n_dot_r", "REAL"),
    ("max_constraint_drift", "REAL"),
    ("wellposedness_slack", "REAL"),
    ("stats_steps", "INTEGER"),
    ("stats_nfev", "INTEGER"),
    ("wall_time_s", "REAL"),
    ("message", "TEXT"),
)
#: Columns added when the sweep file asks for the certificate (``[simulation] certify = true``):
#: ``certified`` is 1 when ``V4(0) < level`` at a start inside the domain, ``entry_time_s`` the
#: first sample time of the run in that set (null: never), ``certificate_level`` the level of
#: the run's controller (docs/certificate.md).
CERTIFICATE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("certified", "INTEGER"),
    ("entry_time_s", "REAL"),
    ("certificate_level", "REAL"),
)
#: IPOPT starts per boundary problem of a sweep's certificate (``[simulation] certify_starts``).
CERTIFY_STARTS = 2


def result_columns(simulation: Mapping[str, Any]) -> tuple[tuple[str, str], ...]:
    """The result columns of a sweep with this ``[simulation]`` table: :data:`RESULT_COLUMNS`,
    then :data:`CERTIFICATE_COLUMNS` when it has ``certify = true``."""
    extra = CERTIFICATE_COLUMNS if simulation.get("certify", False) else ()
    return RESULT_COLUMNS + extra


#: Status of a run whose simulation raised (the exception's text is the row's message).
ERROR_STATUS = "ERROR"


def _finite(x: Any) -> float | None:
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def result_row(
    res: SimulationResult | Mapping[str, Any], wellposedness_slack: float
) -> dict[str, Any]:
    """The result columns of a run's row (all but ``wall_time_s``) from its result or its
    summary (:meth:`SimulationResult.summary`, :meth:`tetherbar.sim.batch.BatchResult.summary`):
    plain numbers, ``None`` for a quantity that does not exist or is not finite."""
    base = res.summary() if isinstance(res, SimulationResult) else res
    summary = dict(base) | {"wellposedness_slack": wellposedness_slack}
    row: dict[str, Any] = {}
    for name, sql_type in RESULT_COLUMNS:
        if name == "wall_time_s":
            continue
        value = summary.get(name)
        if sql_type == "REAL":
            row[name] = _finite(value)
        elif sql_type == "INTEGER":
            row[name] = int(value or 0)
        else:
            row[name] = value
    return row


@contextlib.contextmanager
def build_lock(key: str | None) -> Iterator[None]:
    """Serialise the compilation of one structure across this user's processes.

    Two workers that start on the same structure would otherwise both compile it (about 15 s
    of CPU each); with the lock the second one waits and loads the first one's shared
    libraries from the disk cache. The lock file is in the user's cache directory
    (``tetherbar.symbolic.backend.cache_lock``), not in a shared temporary directory.
    """
    if key is None:
        yield
        return
    with cache_lock("sweep-build\0" + key):
        yield


_atexit_registered = False


def atexit_in_child() -> None:
    """Run this process's ``atexit`` handlers when it ends, if it is a ``multiprocessing``
    child (a pool's or a Dask nanny's worker).

    Such a child ends with ``os._exit`` after its ``multiprocessing`` finalizers, skipping its
    ``atexit`` handlers; among them the removal of the private directory the compiled mode
    falls back to when the cache cannot be used: without this, every worker left one in the
    temporary directory (about 0.5 MB each).
    """
    global _atexit_registered
    if _atexit_registered or multiprocessing.parent_process() is None:
        return
    _atexit_registered = True
    multiprocessing.util.Finalize(None, atexit._run_exitfuncs, exitpriority=0)


class Worker:
    """A worker's state for one sweep: its base scenario and controllers by structure."""

    #: Controllers kept per worker (least recently used dropped first).
    MAX_CONTROLLERS = 8

    def __init__(self, payload: Mapping[str, Any]) -> None:
        atexit_in_child()
        d = payload["definition"]
        sw = d["sweep"]
        self.base = load_base(
            sw["scenario"], sw.get("overrides", []), payload.get("scenario_text"), "worker"
        )
        self.t_final = float(sw["t_final"])
        self.simulation = d["simulation"]
        self.initial = d["initial"]
        self.axes = [Axis(name, spec) for name, spec in d["axes"].items()]
        self.controllers: OrderedDict[tuple[Any, ...], Controller] = OrderedDict()
        self.columns = result_columns(self.simulation)
        self.certificates: OrderedDict[tuple[Any, ...], Any] = OrderedDict()

    def certificate(self, params: SystemParams, gains: Gains, ctrl: Controller) -> Any:
        """The certificate of the controller of ``(params, gains)``, computed once per worker
        (its level depends on the controller only, not on the initial state)."""
        from ..analysis.certificate import certify

        key = (params, gains)
        if key in self.certificates:
            self.certificates.move_to_end(key)
            return self.certificates[key]
        starts = int(self.simulation.get("certify_starts", CERTIFY_STARTS))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cert = certify(ctrl, seed=0, horizon=self.t_final, starts=starts)
        self.certificates[key] = cert
        while len(self.certificates) > self.MAX_CONTROLLERS:
            self.certificates.popitem(last=False)
        return cert

    def controller(self, params: SystemParams, gains: Gains, plant: SystemParams) -> Controller:
        key = (params, gains, plant)
        if key in self.controllers:
            self.controllers.move_to_end(key)
            return self.controllers[key]
        b = self.base
        compiled = bool(self.simulation["compiled"])
        # one structure for the whole sweep: its numbers folded into the code (about a fifth
        # faster per run than the numbers as an input, for one compile either way)
        fold = compiled and all(a.group == "state" for a in self.axes)
        with build_lock(repr((key, b.reference, b.mode, b.throttle)) if compiled else None):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # well-posedness: reported in the row instead
                ctrl = Controller(
                    params,
                    gains,
                    b.reference,
                    mode=b.mode,
                    throttle=b.throttle,
                    compiled=compiled,
                    fold_numbers=fold,
                )
                closed_loop(ctrl, plant, "vehicle")  # compile (or load) now, under the lock
        self.controllers[key] = ctrl
        while len(self.controllers) > self.MAX_CONTROLLERS:
            self.controllers.popitem(last=False)
        return ctrl

    def start(self, run_id: int, inputs: Mapping[str, float]) -> RunStart:
        """A run's row (its id and inputs), structure, controller and initial state."""
        b = self.base
        row: dict[str, Any] = {"run_id": int(run_id)}
        row.update({a.column: float(inputs[a.name]) for a in self.axes})
        params, gains, plant = structure(b, self.axes, inputs)
        ctrl = self.controller(params, gains, plant)
        if b.initial_kind == "equilibrium":
            start, start_params = np.asarray(ctrl.equilibrium(0.0), dtype=float), params
        else:
            start, start_params = b.zbar0, b.params
        zbar0 = initial_state(start_params, start, b.reference, plant, self.initial, inputs)
        return RunStart(row, params, gains, plant, ctrl, zbar0)

    def simulate_options(self) -> dict[str, Any]:
        """The keywords of this sweep's runs for :func:`tetherbar.simulate`."""
        sim, b = self.simulation, self.base
        return {
            "rtol": sim["rtol"], "atol": sim["atol"], "sample_dt": sim["sample_dt"],
            **{k: b.options[k] for k in ("method", "dt", "max_step")},
        }  # fmt: skip

    def _finish(self, st: RunStart, summary: Any, res: SimulationResult | None) -> dict[str, Any]:
        """The row of a run from its summary (and its result, for the certificate)."""
        row = st.row
        row.update(result_row(summary, st.ctrl.well_posedness.rigorous_slack))
        if len(self.columns) > len(RESULT_COLUMNS):
            assert res is not None
            cert = self.certificate(st.params, st.gains, st.ctrl)
            entry = cert.entry_time(res)
            row.update(
                certified=int(cert.certifies(0.0, st.zbar0)),
                entry_time_s=entry,
                certificate_level=_finite(cert.level),
            )
            # for the store's meta table (not a column)
            row["certificate"] = {
                k: v for k, v in cert.to_dict().items() if k not in ("minima", "argmins")
            }
        return row

    def _error(self, row: dict[str, Any], exc: Exception) -> dict[str, Any]:
        row.update({name: None for name, _ in self.columns})
        row.pop("certificate", None)
        row.update(status=ERROR_STATUS, message=f"{type(exc).__name__}: {exc}")
        return row

    def run(self, run_id: int, inputs: Mapping[str, float]) -> dict[str, Any]:
        """One run's row, by :func:`tetherbar.simulate`."""
        wall0 = time.perf_counter()
        row: dict[str, Any] = {"run_id": int(run_id)}
        row.update({a.column: float(inputs[a.name]) for a in self.axes})
        try:
            st = self.start(run_id, inputs)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = simulate(st.plant, st.ctrl, st.zbar0, self.t_final, **self.simulate_options())
            row = self._finish(st, res, res)
        except Exception as exc:  # noqa: BLE001 - a run's failure is data, kept in its row
            row = self._error(row, exc)
        row["wall_time_s"] = time.perf_counter() - wall0
        return row

    def run_chunk(self, runs: Sequence[tuple[int, Mapping[str, float]]]) -> list[dict[str, Any]]:
        """The rows of a chunk of runs, in order: those of one structure flown by one call of
        :func:`tetherbar.simulate_many`. A run whose structure or initial state cannot be
        built is an ``ERROR`` row; if the batch raises, its runs are flown one by one
        (:meth:`run`), so that each failure is kept in its own row."""
        rows: list[dict[str, Any] | None] = [None] * len(runs)
        groups: dict[tuple[Any, ...], list[tuple[int, RunStart, float]]] = {}
        for k, (run_id, inputs) in enumerate(runs):
            wall0 = time.perf_counter()
            try:
                st = self.start(run_id, inputs)
            except Exception as exc:  # noqa: BLE001 - a run's failure is data
                row: dict[str, Any] = {"run_id": int(run_id)}
                row.update({a.column: float(inputs[a.name]) for a in self.axes})
                row = self._error(row, exc)
                row["wall_time_s"] = time.perf_counter() - wall0
                rows[k] = row
                continue
            key = (st.params, st.gains, st.plant)
            groups.setdefault(key, []).append((k, st, time.perf_counter() - wall0))
        keep = len(self.columns) > len(RESULT_COLUMNS)  # the certificate reads the samples
        for members in groups.values():
            first = members[0][1]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    batch = simulate_many(
                        first.plant, first.ctrl, np.stack([st.zbar0 for _, st, _ in members]),
                        self.t_final, results=keep, **self.simulate_options(),
                    )  # fmt: skip
            except Exception:  # noqa: BLE001 - each run again, alone, keeps its own error
                for k, st, _ in members:
                    rows[k] = self.run(int(st.row["run_id"]), runs[k][1])
                continue
            for j, (k, st, prep_s) in enumerate(members):
                wall0 = time.perf_counter()
                res = batch.results[j] if batch.results is not None else None
                try:
                    row = self._finish(st, batch.summary(j), res)
                except Exception as exc:  # noqa: BLE001 - a run's failure is data
                    row = self._error(st.row, exc)
                spent = float(batch.metrics["wall_time_s"][j])
                row["wall_time_s"] = prep_s + spent + (time.perf_counter() - wall0)
                rows[k] = row
        return [r for r in rows if r is not None]


@dataclass
class RunStart:
    """What a run starts from: its row so far, its structure, controller and initial state."""

    row: dict[str, Any]
    params: SystemParams
    gains: Gains
    plant: SystemParams
    ctrl: Controller
    zbar0: Any


_LOCAL = threading.local()


def _worker(payload: str) -> Worker:
    """This thread's worker of the sweep ``payload`` (built once, the last two kept)."""
    cache: OrderedDict[str, Worker] | None = getattr(_LOCAL, "workers", None)
    if cache is None:
        cache = _LOCAL.workers = OrderedDict()
    worker = cache.get(payload)
    if worker is None:
        worker = cache[payload] = Worker(json.loads(payload))
        while len(cache) > 2:
            cache.popitem(last=False)
    return worker


def run_chunk(
    payload: str, runs: Sequence[tuple[int, Mapping[str, float]]]
) -> list[dict[str, Any]]:
    """Simulate a chunk of runs of a sweep and return their rows, in order: the task of every
    worker.

    Parameters
    ----------
    payload : str
        :meth:`SweepDefinition.payload` (JSON). Each worker (each thread, as CasADi's buffers
        are not thread-safe) parses it once and keeps the controllers it builds.
    runs : sequence of (int, mapping)
        Each run's id and axis values (by axis name).

    Returns
    -------
    list of dict
        Per run: ``run_id``, the inputs by column and :func:`result_columns` (with the
        certificate's columns, the key ``certificate``: its levels, for the store's meta
        table); ``wall_time_s`` is the run's share of the chunk's time.
    """
    return _worker(payload).run_chunk(runs)


def run_task(payload: str, run_id: int, inputs: Mapping[str, float]) -> dict[str, Any]:
    """:func:`run_chunk` of one run: its row."""
    return _worker(payload).run(run_id, inputs)
