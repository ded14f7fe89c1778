"""Sweep throughput and memory (issue 13's targets). Prints figures with the machine described.

What is timed: the tension-map sweep of the paper's system (exact mode, 15-s runs of the
circle, the compiled closed loop, the sweep defaults: tolerances 1e-6, samples every 0.05 s)
over seeded random initial bar attitude errors (0 to 180 deg about the vertical) and position
offsets (-4 to 4 m), every row committed to SQLite.

1. Compilation: the closed loop compiled to C once (cached on disk; later runs load it).
2. Per run, in this process, on the first ``--reference-runs`` runs of the sweep: the reference
   path (``tb.simulate(..., engine="scipy")``, SciPy's DOP853 stepping in Python), the compiled
   engine through ``tb.simulate`` one run at a time, and ``tb.simulate_many`` (what the sweep
   worker calls); the reference extrapolated to ``--runs`` runs on 2 workers (half the runs
   each), the ratio against the measured sweep.
3. The sweep of ``--runs`` runs on a local process pool of 2 workers, end to end (pool start
   included; goal: 10,000 runs in 1 min, 100,000 in 10 min), then the same on a Dask
   ``LocalCluster`` of 2 single-threaded worker processes (``--no-dask`` to skip).
4. Memory: the resident memory of this (the sweep's main) process and of the largest worker,
   sampled every 0.2 s with psutil, when a quarter of the runs are stored and at the end: flat
   means the two agree.

The machine is shared with other jobs: the load average is printed before and after, and
timings are noisy; the ratios come from the same run.

Run: ``.venv/bin/python benchmarks/sweep_throughput.py [--runs N] [--no-dask]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import threading
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from _machine import cpu_model

SWEEP = """
[sweep]
name = "throughput"
scenario = "paper-circle"
t_final = {t_final}

[simulation]
compiled = true

[initial]
relative_to = "reference"
attitude_axis = [0.0, 0.0, 1.0]
position_direction = [-2.0, 0.0, -0.5]

[axes]
attitude_error_deg = {{ uniform = [0.0, 180.0] }}
position_offset_m = {{ uniform = [-4.0, 4.0] }}

[random]
samples = {samples}
seed = {seed}
"""


def machine() -> str:
    cpu = cpu_model()
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return f"{cpu}, {os.cpu_count()} cores ({usable} usable), Python {platform.python_version()}"


def load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def write_sweep(tmp: Path, samples: int, t_final: float, seed: int) -> Path:
    path = tmp / f"sweep-{samples}-{seed}.toml"
    path.write_text(SWEEP.format(samples=samples, t_final=t_final, seed=seed))
    return path


def per_run(tmp: Path, n: int, t_final: float) -> dict[str, float]:
    """CPU seconds per run of the first ``n`` runs of the sweep, by path, in this process."""
    import numpy as np

    import tetherbar as tb
    from tetherbar import sweeps as sw
    from tetherbar.sweeps.worker import Worker

    d = sw.load_sweep(write_sweep(tmp, n, t_final, seed=1))
    worker = Worker(json.loads(d.payload()))
    starts = [worker.start(rid, inputs) for rid, inputs in d.runs()]
    opts = worker.simulate_options()
    first = starts[0]
    tb.simulate(first.plant, first.ctrl, first.zbar0, 1.0, **opts)  # build, load
    tb.simulate_many(first.plant, first.ctrl, [first.zbar0], 1.0, **opts)

    def cpu(fn: Callable[[], Any]) -> float:
        t0 = time.process_time()
        fn()
        return time.process_time() - t0

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scipy_s = cpu(lambda: [tb.simulate(s.plant, s.ctrl, s.zbar0, t_final, engine="scipy",
                                           **opts) for s in starts])  # fmt: skip
        reps = []
        for _ in range(3):
            one = cpu(lambda: [tb.simulate(s.plant, s.ctrl, s.zbar0, t_final, **opts)
                               for s in starts])  # fmt: skip
            many = cpu(lambda: tb.simulate_many(first.plant, first.ctrl,
                                                np.stack([s.zbar0 for s in starts]), t_final,
                                                **opts))  # fmt: skip
            reps.append((one, many))
    return {
        "scipy": scipy_s / n,
        "compiled": statistics.median(r[0] for r in reps) / n,
        "many": statistics.median(r[1] for r in reps) / n,
    }


class Memory:
    """Peak resident memory of this process and of its largest descendant (a worker), MiB,
    sampled every 0.2 s; :meth:`mark` keeps the peaks so far under a label. Also the CPU
    seconds of the descendants (the last seen of each), to tell how much of the machine the
    workers had."""

    def __init__(self) -> None:
        import psutil

        self._proc = psutil.Process()
        self.main = 0.0
        self.worker = 0.0
        self._cpu: dict[int, float] = {}
        self._main_cpu0 = sum(self._proc.cpu_times()[:2])
        self.main_cpu = 0.0
        self.marks: dict[str, tuple[float, float]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _sample(self) -> None:
        import psutil

        try:
            self.main = max(self.main, self._proc.memory_info().rss / 2**20)
            self.main_cpu = sum(self._proc.cpu_times()[:2]) - self._main_cpu0
            for child in self._proc.children(recursive=True):
                try:
                    self.worker = max(self.worker, child.memory_info().rss / 2**20)
                    self._cpu[child.pid] = sum(child.cpu_times()[:2])
                except psutil.Error:
                    pass
        except psutil.Error:
            pass

    def _run(self) -> None:
        while not self._stop.wait(0.2):
            self._sample()

    def __enter__(self) -> Memory:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self._sample()

    @property
    def workers_cpu(self) -> float:
        """CPU seconds of the descendants, as last seen (a worker's last 0.2 s may be missed)."""
        return sum(self._cpu.values())

    def mark(self, label: str) -> None:
        self._sample()
        self.marks[label] = (self.main, self.worker)


def sweep(tmp: Path, label: str, runs: int, t_final: float, **where: Any) -> dict[str, Any]:
    """Run the sweep of ``runs`` runs (``where``: ``workers=2`` or ``scheduler=...``)."""
    from tetherbar import sweeps as sw

    d = sw.load_sweep(write_sweep(tmp, runs, t_final, seed=2))
    out = tmp / label
    quarter = max(runs // 4, 1)
    with Memory() as mem:

        def progress(done: int, total: int, row: Any) -> None:
            if done == quarter:
                mem.mark("quarter")

        t0 = time.perf_counter()
        report = sw.run_sweep(d, out, progress=progress, **where)
        wall = time.perf_counter() - t0
    assert report.completed == runs, report
    return {
        "wall_s": wall,
        "runs_per_s": runs / wall,
        "outcomes": dict(report.outcomes),
        "quarter": mem.marks.get("quarter", (float("nan"), float("nan"))),
        "end": (mem.main, mem.worker),
        "db_MiB": (out / "runs.sqlite").stat().st_size / 2**20,
        "workers_cpu_s": mem.workers_cpu,
        "main_cpu_s": mem.main_cpu,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=10_000, help="runs of each sweep (10,000)")
    parser.add_argument("--reference-runs", type=int, default=20,
                        help="runs timed on each path in this process (20)")  # fmt: skip
    parser.add_argument("--t-final", type=float, default=15.0, help="run length, s (15)")
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster")
    parser.add_argument("--no-pool", action="store_true", help="skip the process pool")
    args = parser.parse_args(argv)
    print(f"machine: {machine()}; load average before: {load()} (shared with other jobs)")
    with tempfile.TemporaryDirectory(prefix="tetherbar-bench-") as tmp_name:
        tmp = Path(tmp_name)
        from tetherbar import sweeps as sw

        t0 = time.perf_counter()
        sw.run_sweep(sw.load_sweep(write_sweep(tmp, 1, 1.0, seed=0)), tmp / "warm", workers=0)
        print(f"compile (or load from the disk cache) and one 1-s run: "
              f"{time.perf_counter() - t0:.1f} s")  # fmt: skip

        n_ref = args.reference_runs
        cost = per_run(tmp, n_ref, args.t_final)
        print(f"\nCPU per {args.t_final:g}-s run in one process ({n_ref} runs of the sweep):\n")
        print("| path | ms per run | ratio to the reference |\n|---|---:|---:|")
        for key, name in (("scipy", "reference: tb.simulate(engine='scipy')"),
                          ("compiled", "tb.simulate, compiled engine, one run per call"),
                          ("many", "tb.simulate_many (the sweep worker's call)")):  # fmt: skip
            print(f"| {name} | {cost[key] * 1e3:.2f} | {cost['scipy'] / cost[key]:.1f}x |")
        ref_wall = cost["scipy"] * args.runs / 2
        print(f"\nreference path, {args.runs:,} runs on 2 workers, extrapolated: "
              f"{ref_wall / 60:.1f} min")  # fmt: skip

        results = {}
        where: list[tuple[str, dict[str, Any]]] = []
        if not args.no_pool:
            where.append(("process pool, 2 workers", {"workers": 2}))
        cluster = None
        if not args.no_dask:
            from distributed import LocalCluster

            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   dashboard_address=None)  # fmt: skip
            where.append(("Dask LocalCluster, 2 workers", {"scheduler": cluster.scheduler_address}))
        try:
            for label, kw in where:
                results[label] = sweep(tmp, label.split(",")[0].replace(" ", "-"), args.runs,
                                       args.t_final, **kw)  # fmt: skip
        finally:
            if cluster is not None:
                cluster.close()
        goal = 1.0 if args.runs <= 10_000 else 10.0 * args.runs / 100_000
        print(f"\n{args.runs:,} runs of {args.t_final:g} s (goal: {goal:g} min):\n")
        print(
            "| where | wall | runs/s | speed-up on the reference (extrapolated) | workers' CPU "
            "per run | share of 2 cores the workers had | main process CPU | outcomes |"
        )
        print("|---|---:|---:|---:|---:|---:|---:|---|")
        for label, r in results.items():
            outcomes = ", ".join(f"{k} {v}" for k, v in sorted(r["outcomes"].items()))
            share = r["workers_cpu_s"] / (2 * r["wall_s"])
            cpu_ms = r["workers_cpu_s"] / args.runs * 1e3
            print(f"| {label} | {r['wall_s'] / 60:.2f} min | {r['runs_per_s']:.0f} | "
                  f"{ref_wall / r['wall_s']:.1f}x | {cpu_ms:.2f} ms | {share:.0%} | "
                  f"{r['main_cpu_s']:.1f} s | {outcomes} |")  # fmt: skip
        print(
            "\nresident memory (MiB), peak when a quarter of the runs were stored / at the end:\n"
        )
        print("| where | main process | largest worker | runs.sqlite (MiB) |\n|---|---:|---:|---:|")
        for label, r in results.items():
            (qm, qw), (em, ew) = r["quarter"], r["end"]
            print(f"| {label} | {qm:.0f} / {em:.0f} | {qw:.0f} / {ew:.0f} | {r['db_MiB']:.1f} |")
    print(f"\nload average after: {load()}")


if __name__ == "__main__":
    main()
