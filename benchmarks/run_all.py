"""Every benchmark of the project, each figure beside its reference path in the same run.

Run: ``make bench`` (or ``.venv/bin/python benchmarks/run_all.py``). Each figure is the median
of several repetitions; compiled figures exclude the one-time compilation (cached on disk).
The first table times the point-mass controller and its runs on three paths, in one process:

- interpreted: ``compiled=False`` (CasADi's virtual machine), SciPy's DOP853 in Python;
- compiled, SciPy path: ``compiled=True``, ``engine="scipy"`` (the reference integrator);
- compiled engine: ``compiled=True``, the default engine (DOP853 in C with the closed loop).

Then where the time goes: the public ``vehicle_command`` from Python against the compiled
function alone (CasADi's buffer call, no argument copies) and one evaluation of the closed loop
inside the compiled engine; SciPy's own stepping per accepted step (the SciPy path's
integration time less its evaluations of the compiled right-hand side, over its steps).
"""

from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Any

import fast_path
import mujoco_rigid
import rotorpy_crosscheck
import sweep_throughput
import torque_controller
from _machine import cpu_model

import tetherbar as tb
from tetherbar.sim.loops import closed_loop


def machine() -> str:
    cpu = cpu_model()
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def per_call_us(fn: Any, *args: Any, n: int = 2000) -> float:
    fn(*args)
    reps = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn(*args)
        reps.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(reps)


def run_s(setup: Any, ctrl: tb.Controller, **kw: Any) -> tuple[float, tb.SimulationResult]:
    """The median wall time of three runs of ``setup`` (after one short run that builds and
    loads everything), and the last result."""
    tb.simulate(setup.params, ctrl, setup.zbar0, min(setup.t_final, 0.5), **kw)
    walls, res = [], None
    for _ in range(3):
        t0 = time.perf_counter()
        res = tb.simulate(setup.params, ctrl, setup.zbar0, setup.t_final, **kw)
        walls.append(time.perf_counter() - t0)
    assert res is not None
    return statistics.median(walls), res


def main() -> None:
    print(f"machine: {machine()}")
    exact = tb.paper.setup("exact")
    paper = tb.paper.setup("paper")
    zbar = exact.zbar0

    def controller(setup: Any, compiled: bool) -> tb.Controller:
        return tb.Controller(setup.params, setup.gains, setup.reference, mode=setup.mode,
                             compiled=compiled)  # fmt: skip

    interp, comp = controller(exact, False), controller(exact, True)
    print("\n## the point-mass controller\n")
    print("| per call from Python | interpreted | compiled | ratio |\n|---|---|---|---|")
    for name in ("fully_actuated", "vehicle_command"):
        arg = zbar[:24] if name == "fully_actuated" else zbar
        a, b = (per_call_us(getattr(c, name), 0.1, arg) for c in (interp, comp))
        print(f"| `{name}`, exact mode (us) | {a:.1f} | {b:.1f} | x{a / b:.1f} |")
    fast = comp._fast["vehicle"]
    fast(0.1, zbar)
    alone = per_call_us(fast._trigger)
    print(f"| the compiled vehicle function alone (CasADi's buffer call, us) | | {alone:.2f} | |")

    print(
        "\n| run (wall time, s) | interpreted | compiled, SciPy path | compiled engine "
        "| compiled engine vs SciPy path | target |\n|---|---|---|---|---|---|"
    )
    paper_i, paper_c = controller(paper, False), controller(paper, True)
    a, _ = run_s(paper, paper_i)
    b, _ = run_s(paper, paper_c)
    print(f"| paper-fig4, 1300 Euler steps | {a:.3f} | {b:.3f} | (Euler: no engine) | | 0.15 |")
    scipy_run = None
    for label, kw, target in (
        ("paper circle, exact, 30 s, rtol 1e-8", {"rtol": 1e-8, "atol": 1e-8}, "0.5"),
        ("paper circle, exact, 30 s, rtol 1e-10 (default)", {}, "0.03"),
    ):
        a, _ = run_s(exact, interp, **kw)
        b, scipy_run = run_s(exact, comp, engine="scipy", **kw)
        c, res = run_s(exact, comp, engine="compiled", **kw)
        print(
            f"| {label} | {a:.3f} | {b:.3f} | {c:.4f} (real time x{res.t[-1] / c:.0f}) "
            f"| x{b / c:.1f} | {target} |"
        )
    assert scipy_run is not None
    loop = closed_loop(comp, exact.params, "vehicle")
    rhs_us = per_call_us(loop.fast_rhs, 0.1, zbar)
    st = scipy_run.stats
    stepping = (st["integration_s"] - st["nfev"] * rhs_us * 1e-6) / st["steps"] * 1e6
    in_c = res.stats["integration_s"] / res.stats["nfev"] * 1e6
    print(
        f"\nWhere the time goes (rtol 1e-10): SciPy's DOP853 in Python costs {stepping:.0f} us "
        f"per accepted step beyond its {st['nfev'] / st['steps']:.1f} evaluations of the "
        f"compiled right-hand side ({rhs_us:.1f} us each from Python); the compiled engine "
        f"spends {in_c:.2f} us per evaluation, stepping included."
    )
    print("\n## step 5, the torque-level law (benchmarks/torque_controller.py)\n")
    torque_controller.main()
    mujoco_rigid.main(t_final=10.0, quick=True)  # prints a skip without mujoco
    print("\n## RotorPy's quadrotors on the bar (benchmarks/rotorpy_crosscheck.py)\n")
    rotorpy_crosscheck.main([])
    print("\n## the compiled engine (benchmarks/fast_path.py)\n")
    fast_path.main()
    print("\n## sweeps (benchmarks/sweep_throughput.py, 2,000 runs; --runs 100000 for more)\n")
    sweep_throughput.main(["--runs", "2000"])


if __name__ == "__main__":
    main()
