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
from typing import Any

import numpy as np
from _machine import describe
from _timing import c_per_call_us, per_call_us

import tetherbar as tb
from tetherbar.rigid import rigid_state, zbar_of

STATES = 16
T_RUN = 30.0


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
        call_torque, call_ref = (
            "tq_torque_command(t, x, a, b, m)",
            "vc_vehicle_command(t, x, a, b, m)",
        )
        c_torque = c_per_call_us(tc[False], "tq", call_torque, 48, cases)[0]
        c_ref = c_per_call_us(step4[False], "vc", call_ref, 30, zcases)[0]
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
