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

The compiled engine takes the controller's and the plant's numbers as an input of its
generated code (one compile per structure); a third row, ``compiled, folded``, runs the same
controller with ``fold_numbers=True`` (the numbers compiled in as constants), alternately with
the other two, for the cost of the input per run. Then the second scenario: a controller whose
gains and circle are new (random, so that no cache holds them), its construction and first
run, once with the structure already compiled (the default) and once with
``fold_numbers=True`` (which compiles its own libraries).
"""

from __future__ import annotations

import dataclasses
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
    folded = tb.Controller(p, tb.Gains.paper(p), tb.reference.Circle(), compiled=True,
                           fold_numbers=True)  # fmt: skip
    zbar0 = tb.paper.initial_state(p)
    runs = {
        engine: (lambda engine=engine: tb.simulate(p, ctrl, zbar0, T_FINAL, engine=engine))
        for engine in ("scipy", "compiled")
    }
    runs["compiled, folded"] = lambda: tb.simulate(p, folded, zbar0, T_FINAL, engine="compiled")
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
    f_cpu, p_cpu = med["compiled, folded"][1], med["compiled"][1]
    f_int, p_int = med["compiled, folded"][2], med["compiled"][2]
    print(
        f"numbers as an input against folded in: x{p_cpu / f_cpu:.2f} CPU per run, "
        f"x{p_int / f_int:.2f} integration"
    )
    diff_f = float(np.abs(results["compiled, folded"].state - fast.state).max())
    print(f"largest difference between the folded and parametric runs: {diff_f:.2g}")
    second_scenario(p, zbar0)


def second_scenario(p: tb.SystemParams, zbar0: Any) -> None:
    """A new controller's construction and first 30-s run, the structure compiled or not."""
    rng = np.random.default_rng(time.time_ns())
    gains = tb.Gains.paper(p)
    print("\nsecond scenario (new gains and circle; the paper's structure already compiled):\n")
    print("| numbers | construction (s) | first run (s) | second run (s) |\n|---|---|---|---|")
    for fold in (False, True):
        factor = {f.name: 1.0 + 0.02 * rng.random() for f in dataclasses.fields(gains)}
        g = gains.replace(**{k: getattr(gains, k) * v for k, v in factor.items()})
        ref = tb.reference.Circle(radius=2.0 + 0.1 * rng.random(), rate=0.4 + 0.01 * rng.random())
        t0 = time.perf_counter()
        ctrl = tb.Controller(p, g, ref, compiled=True, fold_numbers=fold)
        t1 = time.perf_counter()
        tb.simulate(p, ctrl, zbar0, T_FINAL)
        t2 = time.perf_counter()
        tb.simulate(p, ctrl, zbar0, T_FINAL)
        t3 = time.perf_counter()
        what = "folded in (fold_numbers=True)" if fold else "an input (the default)"
        print(f"| {what} | {t1 - t0:.2f} | {t2 - t1:.2f} | {t3 - t2:.3f} |")


if __name__ == "__main__":
    main()
