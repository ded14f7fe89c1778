"""Cost of step 5's torque-level law (issue 11's goals), as ratios against step 4 in the same run.

Run: ``.venv/bin/python benchmarks/torque_controller.py`` (needs gcc for the C figures).

Figures (each the median of 5 repetitions, cycling over 16 seeded admissible states):

- ``TorqueController.torque_command`` per call, CasADi's interpreter and ``compiled=True``;
  reference: ``Controller.vehicle_command`` (step 4) in the same mode;
- the exported C (``export_c`` of the TorqueController) per call, a C timing loop with
  ``clock_gettime`` at ``-O2`` (as benchmarks/c_latency.py); reference: step 4's exported
  ``vehicle_command``;
- a 30-s run of the paper's circle with rigid vehicles (``tb.simulate`` with the
  TorqueController, compiled), reference: today's point-mass vehicles (``tb.Controller``, exact
  mode, compiled), both with the default tolerances.

Goals: compiled ``torque_command`` <= 50 us from Python, <= 5 us as C; the 30-s rigid run
<= 3x the point-mass one. Compilation (cached on disk) is outside every figure.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from _machine import describe

import tetherbar as tb
from tetherbar.export import export_c
from tetherbar.rigid import rigid_state, zbar_of

CALLS = 20000
STATES = 16
T_RUN = 30.0

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "NAME.h"

#define NS 16

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv) {
  static double t[NS], x[NS][SIZE];
  double a[2], b[6], m[8], t0;
  volatile double sink = 0.0;
  int i, k, rep, calls, codes = 0;
  FILE *f;
  if (argc != 3 || (f = fopen(argv[1], "r")) == NULL) return 2;
  calls = atoi(argv[2]);
  for (k = 0; k < NS; ++k) {
    if (fscanf(f, "%lf", &t[k]) != 1) return 3;
    for (i = 0; i < SIZE; ++i) if (fscanf(f, "%lf", &x[k][i]) != 1) return 3;
  }
  fclose(f);
  for (rep = 0; rep < 5; ++rep) {
    t0 = now();
    for (i = 0; i < calls; ++i) {
      codes |= CALL(t[i % NS], x[i % NS], a, b, m);
      sink += a[0] + b[5];
    }
    printf("%.6g\n", (now() - t0) / calls);
  }
  printf("codes %d\n", codes);
  return 0;
}
"""


def rigid_states(tc: tb.TorqueController) -> list[tuple[float, np.ndarray]]:
    """Seeded admissible 48-states near the reference, inside the law's domain."""
    rng = np.random.default_rng(11)
    e3 = np.array([0.0, 0.0, 1.0])

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.linalg.norm(v)

    out: list[tuple[float, np.ndarray]] = []
    while len(out) < STATES:
        t = float(rng.uniform(0.0, 30.0))
        star = tc.step4.equilibrium(t)
        n1, n2 = unit(e3 + 0.2 * rng.normal(size=3)), unit(e3 + 0.2 * rng.normal(size=3))
        zbar = tb.transforms.admissible_state(
            tc.params, star[0:3] + 0.2 * rng.normal(size=3), star[3:6], n1, n2,
            v=0.2 * rng.normal(size=3), r=np.array([n1, n2]),
        )  # fmt: skip
        x = rigid_state(zbar, rng.uniform(-0.5, 0.5, size=2), 0.3 * rng.normal(size=(2, 3)))
        try:
            tc.torque_command(t, x)
        except tb.ControlDomainError:
            continue
        out.append((t, x))
    return out


def per_call_us(fn: Callable[..., Any], cases: list[tuple[float, np.ndarray]], n: int) -> float:
    for t, x in cases:
        fn(t, x)
    reps = []
    for _ in range(5):
        t0 = time.perf_counter()
        for i in range(n):
            t, x = cases[i % len(cases)]
            fn(t, x)
        reps.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(reps)


def c_per_call_us(ctrl: Any, name: str, call: str, size: int,
                  cases: list[tuple[float, np.ndarray]]) -> float:  # fmt: skip
    """Export ``ctrl``, compile it with the timing driver at -O2, and time ``call``."""
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        export_c(ctrl, tmp, name=name)
        driver = DRIVER.replace("NAME", name).replace("CALL", f"{name}_{call}")
        (tmp / "driver.c").write_text(driver.replace("SIZE", str(size)))
        exe = tmp / "bench"
        sources = [tmp / "driver.c", tmp / f"{name}.c", tmp / f"{name}_casadi.c"]
        subprocess.run(["gcc", "-std=c99", "-O2", "-I", str(tmp), *map(str, sources), "-o",
                        str(exe), "-lm"], check=True)  # fmt: skip
        data = tmp / "states.txt"
        data.write_text("".join(f"{t!r} " + " ".join(map(repr, map(float, x))) + "\n"
                                for t, x in cases))  # fmt: skip
        lines = subprocess.run([str(exe), str(data), str(CALLS)], capture_output=True,
                               text=True, check=True).stdout.split()  # fmt: skip
    assert lines[-2:] == ["codes", "0"], f"a benchmark state left the domain: {lines[-2:]}"
    return statistics.median(float(v) * 1e6 for v in lines[:-2])


def run_wall_s(params: tb.SystemParams, ctrl: Any, x0: np.ndarray) -> tuple[float, Any]:
    """Median wall time of 3 runs of ``T_RUN`` s (after a 1-s warm-up run)."""
    tb.simulate(params, ctrl, x0, 1.0)
    walls, res = [], None
    for _ in range(3):
        res = tb.simulate(params, ctrl, x0, T_RUN)
        walls.append(res.wall_time_s)
    return statistics.median(walls), res


def main() -> None:
    cc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout
    have_gcc = shutil.which("gcc") is not None
    print(f"machine: {describe()}, {cc.splitlines()[0] if cc else 'no gcc'}")
    s = tb.paper.setup("exact")
    vehicles = tb.VehicleParams.for_system(s.params)
    tc = {c: tb.TorqueController(s.params, vehicles, s.gains, s.reference, compiled=c)
          for c in (False, True)}  # fmt: skip
    step4 = {c: tb.Controller(s.params, s.gains, s.reference, mode="exact", compiled=c)
             for c in (False, True)}  # fmt: skip
    cases = rigid_states(tc[False])
    zcases = [(t, zbar_of(x)) for t, x in cases]

    rows = []
    for c, label, n in ((False, "interpreted", 500), (True, "compiled=True", 5000)):
        torque = per_call_us(tc[c].torque_command, cases, n)
        ref = per_call_us(step4[c].vehicle_command, zcases, n)
        goal = "<= 50 us" if c else ""
        rows.append((f"`torque_command` per call, Python, {label} (us)", torque, ref, goal))
    if have_gcc:
        c_torque = c_per_call_us(tc[False], "tq", "torque_command", 48, cases)
        c_ref = c_per_call_us(step4[False], "vc", "vehicle_command", 30, zcases)
        rows.append(("exported C per call, gcc -O2 (us)", c_torque, c_ref, "<= 5 us"))
    else:
        print("gcc not found on PATH: the C figures are skipped")

    x0 = rigid_state(s.zbar0)
    try:
        rigid_wall, rigid_res = run_wall_s(s.params, tc[True], x0)
    except TypeError as exc:  # a tb.simulate that does not run a TorqueController yet
        if "TorqueController" in str(exc):
            raise
        rigid_wall, rigid_res = float("nan"), None
        print(f"rigid run skipped: {exc}")
    point_wall, point_res = run_wall_s(s.params, step4[True], s.zbar0)
    rows.append((f"paper circle, {T_RUN:g} s run, compiled, default tolerances (s)",
                 rigid_wall, point_wall, "<= 3x"))  # fmt: skip

    print("\nreference: step 4 (tb.Controller, exact mode, point-mass vehicles) in the same "
          f"mode; {STATES} states cycled; the exported step-5 C has its common subexpressions "
          "merged (casadi.cse), step 4's export does not\n")  # fmt: skip
    print("| figure | step 5 (torque) | step 4 reference | ratio | goal |")
    print("|---|---:|---:|---:|---|")
    for label, value, ref, goal in rows:
        print(f"| {label} | {value:.3g} | {ref:.3g} | {value / ref:.2f}x | {goal} |")
    if rigid_res is not None:
        print(f"\nrigid run: {rigid_res.status.name}, {rigid_res.stats.get('nfev')} evaluations, "
              f"SO(3) drift {rigid_res.stats.get('rotation_drift', float('nan')):.2g}; "
              f"point-mass run: {point_res.status.name}, {point_res.stats.get('nfev')} "
              "evaluations")  # fmt: skip


if __name__ == "__main__":
    main()
