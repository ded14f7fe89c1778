"""Timing helpers shared by the benchmarks: Python per-call time, and the exported C's per-call
time measured by a C driver (``clock_gettime(CLOCK_MONOTONIC)``), each the median of 5
repetitions cycling over a list of ``(t, state)`` cases."""

from __future__ import annotations

import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tetherbar.export import export_c

#: C calls per repetition.
CALLS = 20000

#: The driver: ``CALL(t, x, a, b, m)`` is defined by :func:`c_per_call_us` as the entry point
#: to time (``a``: 2 doubles, ``b``: 6, ``m``: 8), ``SIZE`` the state's length, ``NS`` the
#: number of states cycled.
DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "NAME.h"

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


def per_call_us(fn: Callable[..., Any], cases: Sequence[tuple[float, np.ndarray]], n: int) -> float:
    """Median time of one call ``fn(t, x)`` from Python, us (after one pass as warm-up)."""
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


def c_per_call_us(
    ctrl: Any,
    name: str,
    call: str,
    size: int,
    cases: Sequence[tuple[float, np.ndarray]],
    flags: Sequence[str] = ("-O2",),
) -> tuple[float, float]:
    """Export ``ctrl`` as ``name``, compile it with the driver and ``flags``, and time ``call``
    (a C expression of ``t, x, a, b, m``, e.g. ``NAME_vehicle_command(t, x, a, b, m)``).

    Returns the median time per call, us, and the compile time, s. Every case must be inside
    the law's domain (the driver's return codes are checked)."""
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        export_c(ctrl, tmp, name=name)
        macro = (f"#define NS {len(cases)}\n#define SIZE {size}\n"
                 f"#define CALL(t, x, a, b, m) {call}\n")  # fmt: skip
        (tmp / "driver.c").write_text(macro + DRIVER.replace("NAME", name))
        exe = tmp / "bench"
        sources = [tmp / "driver.c", tmp / f"{name}.c", tmp / f"{name}_casadi.c"]
        t0 = time.perf_counter()
        subprocess.run(["gcc", "-std=c99", *flags, "-I", str(tmp), *map(str, sources), "-o",
                        str(exe), "-lm"], check=True)  # fmt: skip
        compile_s = time.perf_counter() - t0
        data = tmp / "states.txt"
        data.write_text("".join(f"{t!r} " + " ".join(map(repr, map(float, x))) + "\n"
                                for t, x in cases))  # fmt: skip
        lines = subprocess.run([str(exe), str(data), str(CALLS)], capture_output=True,
                               text=True, check=True).stdout.split()  # fmt: skip
    assert lines[-2:] == ["codes", "0"], f"a benchmark state left the domain: {lines[-2:]}"
    return statistics.median(float(v) * 1e6 for v in lines[:-2]), compile_s
