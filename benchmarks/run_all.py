"""Controller call latency and closed-loop run time (issue 3's targets). Prints figures.

Run: ``make bench`` (or ``.venv/bin/python benchmarks/run_all.py``). Each figure is the median
of several repetitions; compiled figures exclude the one-time compilation (cached on disk).
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import fast_path
import mujoco_rigid
import numpy as np
import rotorpy_crosscheck
import torque_controller
from _machine import cpu_model

import tetherbar as tb


def machine() -> str:
    cpu = cpu_model()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def per_call_us(fn, *args, n: int = 2000) -> float:
    fn(*args)
    reps = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn(*args)
        reps.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(reps)


def run_s(setup, compiled: bool, **kw) -> tuple[float, tb.SimulationResult]:
    ctrl = tb.Controller(setup.params, setup.gains, setup.reference, mode=setup.mode,
                         compiled=compiled)  # fmt: skip
    tb.simulate(setup.params, ctrl, setup.zbar0, min(setup.t_final, 0.5), **kw)  # build, cache
    walls = []
    for _ in range(3):
        res = tb.simulate(setup.params, ctrl, setup.zbar0, setup.t_final, **kw)
        walls.append(res.wall_time_s)
    return statistics.median(walls), res


def main() -> None:
    print(f"machine: {machine()}")
    exact = tb.paper.setup("exact")
    paper = tb.paper.setup("paper")
    zbar = exact.zbar0
    print("\n| figure | interpreted | compiled | target |\n|---|---|---|---|")
    for name, target in (("fully_actuated", "40 us"), ("vehicle_command", "100 us")):
        vals = []
        for compiled in (False, True):
            ctrl = tb.Controller(exact.params, exact.gains, exact.reference, compiled=compiled)
            fn = getattr(ctrl, name)
            vals.append(per_call_us(fn, 0.1, zbar[:24] if name == "fully_actuated" else zbar))
        print(f"| `{name}` per call, exact mode (us) | {vals[0]:.1f} | {vals[1]:.1f} | {target} |")
    for label, setup, kw, target in (
        ("paper-fig4 run, 1300 Euler steps (s)", paper, {}, "0.15 s"),
        ("paper circle, exact mode, 30 s, rtol 1e-8 (s)", exact, {"rtol": 1e-8, "atol": 1e-8},
         "0.5 s"),
        ("paper circle, exact mode, 30 s, rtol 1e-10 (default) (s)", exact, {}, ""),
    ):  # fmt: skip
        vals = []
        for compiled in (False, True):
            wall, res = run_s(setup, compiled, **kw)
            vals.append(wall)
        rtf = res.t[-1] / vals[1]
        nfev = res.stats.get("nfev", res.stats.get("steps"))
        print(f"| {label} | {vals[0]:.3f} | {vals[1]:.3f} (real-time x{rtf:.0f}) | {target} |"
              f"  <!-- {nfev} evaluations -->")  # fmt: skip
    _ = np
    print("\n## step 5, the torque-level law (benchmarks/torque_controller.py)\n")
    torque_controller.main()
    mujoco_rigid.main(t_final=10.0, quick=True)  # prints a skip without mujoco
    print("\n## RotorPy's quadrotors on the bar (benchmarks/rotorpy_crosscheck.py)\n")
    rotorpy_crosscheck.main([])
    print("\n## the compiled engine (benchmarks/fast_path.py)\n")
    fast_path.main()


if __name__ == "__main__":
    main()
