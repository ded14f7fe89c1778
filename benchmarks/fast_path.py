"""The compiled engine against SciPy's DOP853 (issue 13's fast path), in the same run.

Run: ``.venv/bin/python benchmarks/fast_path.py`` (needs a C compiler).

The paper's 30-s exact circle (``tb.SystemParams.paper()``, ``tb.Gains.paper(p)``,
``tb.reference.Circle()``, the paper's initial state, ``compiled=True``, DOP853 at
``rtol = atol = 1e-10``) flown by ``tb.simulate(..., engine="scipy")`` and by
``engine="compiled"``, alternately, 7 times each after one warm-up run (compilation, cached on
disk, is outside every figure). For each engine: the median wall time of the whole
``tb.simulate`` call, its CPU time (``time.process_time``, less sensitive to the other
processes of a shared machine) and the integration alone (``stats["integration_s"]``); the
ratio of the SciPy figure to the compiled one; the real-time factor (30 s over the wall time);
the steps and evaluations of each; the largest difference between the two runs' samples.

Goals: the compiled run in at most 30 ms (real-time factor 1000) and within 1e-9 of SciPy's on
every sample. The machine is shared: wall times are noisy, the ratios less so.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np
from _machine import describe

import tetherbar as tb

REPEATS = 7
T_FINAL = 30.0


def _time(run: Any) -> tuple[float, float, float, tb.SimulationResult]:
    wall0, cpu0 = time.perf_counter(), time.process_time()
    res = run()
    return time.perf_counter() - wall0, time.process_time() - cpu0, res.stats["integration_s"], res


def main() -> None:
    p = tb.SystemParams.paper()
    ctrl = tb.Controller(p, tb.Gains.paper(p), tb.reference.Circle(), compiled=True)
    zbar0 = tb.paper.initial_state(p)
    runs = {
        engine: (lambda engine=engine: tb.simulate(p, ctrl, zbar0, T_FINAL, engine=engine))
        for engine in ("scipy", "compiled")
    }
    figures: dict[str, list[tuple[float, float, float]]] = {e: [] for e in runs}
    results: dict[str, tb.SimulationResult] = {}
    for run in runs.values():
        run()  # compile (or load from the cache) and warm up
    for _ in range(REPEATS):
        for engine, run in runs.items():
            wall, cpu, integration, results[engine] = _time(run)
            figures[engine].append((wall, cpu, integration))
    med = {e: [statistics.median(f[i] for f in figs) for i in range(3)]
           for e, figs in figures.items()}  # fmt: skip
    ref, fast = results["scipy"], results["compiled"]
    assert ref.success and fast.success, (ref.message, fast.message)
    diff = float(np.abs(fast.state - ref.state).max())
    print(f"machine: {describe()}")
    print(f"\nthe paper's {T_FINAL:g}-s exact circle, rtol = atol = 1e-10, median of {REPEATS}:\n")
    print("| engine | wall (ms) | CPU (ms) | integration (ms) | real-time factor | steps | "
          "evaluations |\n|---|---|---|---|---|---|---|")  # fmt: skip
    for engine, res in results.items():
        wall, cpu, integration = med[engine]
        stats = res.stats
        print(f"| {engine} | {wall * 1e3:.1f} | {cpu * 1e3:.1f} | {integration * 1e3:.1f} | "
              f"{T_FINAL / wall:.0f} | {stats['accepted']} | {stats['nfev']} |")  # fmt: skip
    ratios = [med["scipy"][i] / med["compiled"][i] for i in range(3)]
    print(f"| ratio scipy / compiled | {ratios[0]:.1f} | {ratios[1]:.1f} | {ratios[2]:.1f} | | | |")
    print(f"\nlargest difference between the two runs' samples: {diff:.2g} (goal: 1e-9)")
    print(f"compiled run: {med['compiled'][0] * 1e3:.1f} ms wall, {med['compiled'][1] * 1e3:.1f} "
          "ms CPU (goal: 30 ms)")  # fmt: skip


if __name__ == "__main__":
    main()
