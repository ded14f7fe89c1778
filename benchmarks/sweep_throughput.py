"""Sweep throughput and memory (issue 6's targets). Prints figures with the machine described.

What is timed: ``tetherbar sweep`` on the paper's system (exact mode, 15-s runs, the compiled
closed loop, the sweep defaults: tolerances 1e-6, samples every 0.05 s) over seeded random
initial bar attitude errors (0 to 180 deg about the vertical) and position offsets (-4 to 4 m),
as in the tension map; every row committed to SQLite as it finishes.

1. Compilation: the closed loop compiled to C once (cached on disk; later runs load it).
2. Throughput: runs per second with 1 and 2 workers, end to end (pool start included), and
   the 10,000-run time that extrapolates to on 2 workers (target: under 10 minutes).
3. Memory: peak resident memory of the sweep process and of its largest worker while a
   sweep of ``--runs`` runs executes in a subprocess (sampled every 0.2 s with psutil where
   it is installed, and ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss``), for a quarter of
   the runs and for all of them: flat means the two agree.

Run: ``.venv/bin/python benchmarks/sweep_throughput.py [--runs N] [--throughput-runs M]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _machine import cpu_model

SWEEP = """
[sweep]
name = "throughput"
scenario = "paper-circle"
t_final = {t_final}

[simulation]
compiled = true

[initial]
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


def write_sweep(tmp: Path, samples: int, t_final: float, seed: int) -> Path:
    path = tmp / f"sweep-{samples}-{seed}.toml"
    path.write_text(SWEEP.format(samples=samples, t_final=t_final, seed=seed))
    return path


def throughput(tmp: Path, samples: int, t_final: float, workers: int) -> tuple[float, float]:
    """(runs/s end to end, mean run wall time in the workers, s)."""
    from tetherbar import sweeps as sw

    d = sw.load_sweep(write_sweep(tmp, samples, t_final, seed=workers))
    out = tmp / f"tp-{workers}"
    t0 = time.perf_counter()
    report = sw.run_sweep(d, out, workers=workers)
    wall = time.perf_counter() - t0
    rows = sw.read_rows(out)
    assert report.completed == samples, report
    return samples / wall, sum(r["wall_time_s"] for r in rows) / len(rows)


def _tree_rss(pid: int) -> tuple[int, int]:
    """(RSS of ``pid``, largest RSS among its descendants), bytes; psutil required."""
    import psutil

    try:
        proc = psutil.Process(pid)
        own = proc.memory_info().rss
        kids = [c.memory_info().rss for c in proc.children(recursive=True)]
    except psutil.Error:
        return 0, 0
    return own, max(kids, default=0)


def memory(tmp: Path, samples: int, t_final: float) -> dict[str, float]:
    """Run a sweep of ``samples`` runs on 2 workers in a subprocess; peak memory in MiB."""
    path = write_sweep(tmp, samples, t_final, seed=100 + samples)
    out = tmp / f"mem-{samples}"
    cmd = [sys.executable, "-m", "tetherbar", "sweep", str(path), "--out", str(out),
           "--workers", "2", "--quiet", "--no-plot"]  # fmt: skip
    peaks = {"main": 0, "worker": 0}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    stop = threading.Event()

    def sample() -> None:
        try:
            import psutil  # noqa: F401
        except ImportError:
            return
        while not stop.wait(0.2):
            own, worker = _tree_rss(proc.pid)
            peaks["main"] = max(peaks["main"], own)
            peaks["worker"] = max(peaks["worker"], worker)

    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    code = proc.wait()
    stop.set()
    thread.join()
    wall = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"the sweep failed with exit status {code}")
    maxrss_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {
        "runs": samples,
        "wall_s": wall,
        "psutil_main_MiB": peaks["main"] / 2**20,
        "psutil_worker_MiB": peaks["worker"] / 2**20,
        "children_maxrss_MiB": maxrss_kib / 1024,
        "db_MiB": (out / "runs.sqlite").stat().st_size / 2**20,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=400,
                        help="runs of the memory sweep (default 400)")  # fmt: skip
    parser.add_argument("--throughput-runs", type=int, default=40,
                        help="runs per throughput measurement (default 40)")  # fmt: skip
    parser.add_argument("--t-final", type=float, default=15.0, help="run length, s (15)")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory(prefix="tetherbar-bench-") as tmp_name:
        tmp = Path(tmp_name)
        from tetherbar import sweeps as sw

        t0 = time.perf_counter()
        sw.run_sweep(sw.load_sweep(write_sweep(tmp, 1, 1.0, seed=0)), tmp / "warm", workers=0)
        print(f"compile (or load from the disk cache) and one 1-s run: "
              f"{time.perf_counter() - t0:.1f} s")  # fmt: skip

        print("\n| workers | runs | runs/s (end to end) | mean run wall time (s) |")
        print("|---:|---:|---:|---:|")
        rates = {}
        for workers in (1, 2):
            rate, mean = throughput(tmp, args.throughput_runs, args.t_final, workers)
            rates[workers] = rate
            print(f"| {workers} | {args.throughput_runs} | {rate:.2f} | {mean:.3f} |")
        print(f"\nspeed-up 2 vs 1 worker: {rates[2] / rates[1]:.2f}x")
        ten_k = 10_000 / rates[2]
        print(f"10,000 runs of {args.t_final:g} s on 2 workers, extrapolated: {ten_k / 60:.1f} min "
              f"(target < 10 min)")  # fmt: skip

        print("\n| runs | wall (s) | sweep process peak (MiB) | largest worker peak (MiB) "
              "| RUSAGE_CHILDREN maxrss (MiB) | runs.sqlite (MiB) |")  # fmt: skip
        print("|---:|---:|---:|---:|---:|---:|")
        for n in sorted({max(args.runs // 4, 1), args.runs}):
            m = memory(tmp, n, args.t_final)
            print(f"| {n} | {m['wall_s']:.1f} | {m['psutil_main_MiB']:.0f} | "
                  f"{m['psutil_worker_MiB']:.0f} | {m['children_maxrss_MiB']:.0f} | "
                  f"{m['db_MiB']:.2f} |")  # fmt: skip


if __name__ == "__main__":
    main()
