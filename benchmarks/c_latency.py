"""Per-call time of the exported C controller (``tetherbar export-c``) against Python's.

Run: ``.venv/bin/python benchmarks/c_latency.py`` (needs gcc). Exports the exact-mode
controller of ``paper-circle``, compiles it with a timing driver (``-std=c99 -O2``, and
``-O3 -march=native`` for comparison), and times many calls of
``tetherbar_controller_vehicle_command`` and ``tetherbar_controller_fully_actuated`` with
``clock_gettime(CLOCK_MONOTONIC)``, cycling over admissible states near the reference. Python's
figures are ``Controller.vehicle_command`` and ``Controller.fully_actuated`` per call, with
CasADi's interpreter and with ``compiled=True`` (the same generated code, called through
CasADi's buffer interface). Each figure is the median of 5 repetitions.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess

import numpy as np
from _machine import cpu_model
from _timing import CALLS, c_per_call_us, per_call_us

import tetherbar as tb

STATES = 16


def machine() -> str:
    cpu = cpu_model()
    cc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}, {cc.splitlines()[0] if cc else 'gcc ?'}"
    )


def states(ctrl: tb.Controller) -> list[tuple[float, np.ndarray]]:
    """Admissible states near the reference (seeded), all inside the law's domain."""
    rng = np.random.default_rng(7)
    out: list[tuple[float, np.ndarray]] = []
    while len(out) < STATES:
        t = float(rng.uniform(0.0, 30.0))
        star = ctrl.equilibrium(t)
        zbar = star.copy() if len(out) % 2 == 0 else None
        if zbar is None:
            e3 = np.array([0.0, 0.0, 1.0])
            n1 = e3 + 0.2 * rng.normal(size=3)
            n2 = e3 + 0.2 * rng.normal(size=3)
            n1, n2 = n1 / np.linalg.norm(n1), n2 / np.linalg.norm(n2)
            zbar = tb.transforms.admissible_state(
                ctrl.params, star[0:3] + 0.2 * rng.normal(size=3), star[3:6], n1, n2,
                v=0.2 * rng.normal(size=3), r=np.array([n1, n2]),
            )  # fmt: skip
        try:
            ctrl.vehicle_command(t, zbar)
        except tb.ControlDomainError:
            continue
        out.append((t, zbar))
    return out


def c_timings(ctrl: tb.Controller, cases: list[tuple[float, np.ndarray]], flags: list[str]) -> dict:
    """The exported C's per-call times (us) of both entry points, and the compile time (s)."""
    vehicle, compile_s = c_per_call_us(
        ctrl, "tetherbar_controller", "tetherbar_controller_vehicle_command(t, x, a, b, m)",
        30, cases, flags,
    )  # fmt: skip
    ucl, _ = c_per_call_us(
        ctrl, "tetherbar_controller", "tetherbar_controller_fully_actuated(t, x, b, NULL)",
        30, cases, flags,
    )  # fmt: skip
    return {"vehicle": vehicle, "ucl": ucl, "compile_s": compile_s}


def main() -> None:
    if shutil.which("gcc") is None:
        raise SystemExit("c_latency.py needs gcc on PATH")
    print(f"machine: {machine()}")
    s = tb.paper.setup("exact")
    ctrl = tb.Controller(s.params, s.gains, s.reference, mode="exact")
    cases = states(ctrl)
    c_o2 = c_timings(ctrl, cases, ["-O2"])
    c_native = c_timings(ctrl, cases, ["-O3", "-march=native"])
    fast = tb.Controller(s.params, s.gains, s.reference, mode="exact", compiled=True)
    py = {
        "vehicle": (per_call_us(ctrl.vehicle_command, cases, 2000),
                    per_call_us(fast.vehicle_command, cases, 5000)),
        "ucl": (per_call_us(lambda t, x: ctrl.fully_actuated(t, x[:24]), cases, 2000),
                per_call_us(lambda t, x: fast.fully_actuated(t, x[:24]), cases, 5000)),
    }  # fmt: skip
    print(f"\nexact-mode controller of paper-circle; {CALLS} C calls per repetition, "
          f"{STATES} states cycled\n")  # fmt: skip
    print("| per call (us) | C, gcc -O2 | C, gcc -O3 -march=native | Python, interpreted "
          "| Python, compiled=True |")  # fmt: skip
    print("|---|---:|---:|---:|---:|")
    for key, label in (("vehicle", "vehicle command (U, omega_r, margins)"),
                       ("ucl", "fully actuated law ucl")):  # fmt: skip
        print(f"| {label} | {c_o2[key]:.2f} | {c_native[key]:.2f} | {py[key][0]:.1f} "
              f"| {py[key][1]:.1f} |")  # fmt: skip
    print(f"\ncompile time of the exported C (driver included): {c_o2['compile_s']:.1f} s (-O2), "
          f"{c_native['compile_s']:.1f} s (-O3 -march=native)")  # fmt: skip


if __name__ == "__main__":
    main()
