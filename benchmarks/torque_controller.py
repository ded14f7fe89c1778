"""Cost of step 5's torque-level law (issue 11's goals), as ratios against step 4 in the same run.

Run: ``.venv/bin/python benchmarks/torque_controller.py [--accuracy | --structure]`` (needs
gcc for the C figures). With ``--accuracy``, the rigid and point-mass runs at ``rtol = atol``
of 1e-10, 1e-9 and 1e-8, each compared with the same run at 1e-13: their cost at equal accuracy.

Figures (each the median of 5 repetitions, cycling over 16 seeded admissible states):

- ``TorqueController.torque_command`` per call, CasADi's interpreter and ``compiled=True``;
  reference: ``Controller.vehicle_command`` (step 4) in the same mode;
- the exported C (``export_c`` of the TorqueController) per call, a C timing loop with
  ``clock_gettime`` at ``-O2`` (as benchmarks/c_latency.py); reference: step 4's exported
  ``vehicle_command``;
- the compiled closed loop per call, the function the integrator calls: the rigid vehicles'
  (``TorqueController.closed_loop``, 48 states) against the point-mass vehicles' (the closed
  loop of ``tb.sim.loops.closed_loop``, 30 states);
- 30-s runs of the paper's circle, compiled, at the presets' tolerances (DOP853,
  ``rtol = atol = 1e-10``): the preset ``paper-circle-rigid``'s system on the ideal rigid plant
  (``rotors.enabled=false``) and on its rotor plant, against the preset ``paper-circle``
  (today's point-mass vehicles, ``tb.Controller``). With each run its steps and right-hand side
  evaluations: the wall-time ratio is the ratio of evaluations times the ratio of the cost of
  one evaluation (the closed loop's C and the integrator's work per evaluation).

With ``--structure``: one compile per structure. The 30-s ``paper-circle-rigid`` on the ideal
torques and on its rotor plant, compiled engine, with the numbers an input of the code (the
default) and folded in (``fold_numbers=True``, as every compiled TorqueController was before),
alternately, CPU time; then the second scenario: a TorqueController with new numbers (gains,
masses and inertias, the circle, a constant heading, drawn at random so that no disk cache
spares the compiler), its construction and first 30-s run on the ideal torques, the structure
already compiled (the default) and with its numbers folded in (which compiles its own
libraries).

Goals: compiled ``torque_command`` <= 50 us from Python, <= 5 us as C; the 30-s rigid run
<= 3x the point-mass one. Compilation (cached on disk) is outside every figure. The machine is
shared: the figures are noisy (each ratio is of two figures measured in the same run).
"""

from __future__ import annotations

import dataclasses
import shutil
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np
from _machine import describe
from _timing import c_per_call_us, per_call_us

import tetherbar as tb
import tetherbar.sim.loops
from tetherbar.config import load_scenario
from tetherbar.rigid import rigid_state, zbar_of
from tetherbar.state import XR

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


def run_wall_s(scenario: Any) -> tuple[float, float, Any, Any]:
    """Median wall time and median CPU time of this process over 3 runs of the scenario (after
    a 1-s warm-up run), s, and the last result. On a shared machine the CPU time is the steadier
    figure: the wall time also counts the time other processes held the cores. Also returns
    the controller."""
    ctrl = scenario.controller(compiled=True)
    scenario.with_overrides(["duration=1.0"]).simulate(controller=ctrl)
    walls, cpus, res = [], [], None
    for _ in range(3):
        c0 = time.process_time()
        res = scenario.simulate(controller=ctrl)
        cpus.append(time.process_time() - c0)
        walls.append(res.wall_time_s)
    return statistics.median(walls), statistics.median(cpus), res, ctrl


def accuracy(scenario: Any, ctrl: Any) -> list[tuple[str, int, float, float, float]]:
    """The scenario at ``rtol = atol`` of 1e-10, 1e-9 and 1e-8: per tolerance, its evaluations,
    CPU time (s), and largest error over the samples in ``z`` and, for rigid vehicles, in the
    body rates (rad/s), against the same run at ``rtol = atol = 1e-13``."""
    ref = scenario.with_overrides(["integrator.rtol=1e-13", "integrator.atol=1e-13"]).simulate(
        controller=ctrl
    )
    rates = np.r_[XR.Omega1, XR.Omega2]
    rows = []
    for tol in ("1e-10", "1e-9", "1e-8"):
        run = scenario.with_overrides([f"integrator.rtol={tol}", f"integrator.atol={tol}"])
        run.simulate(controller=ctrl)
        c0 = time.process_time()
        res = run.simulate(controller=ctrl)
        cpu = time.process_time() - c0
        z_err = float(np.abs(res.state[:, : XR.z.stop] - ref.state[:, : XR.z.stop]).max())
        w_err = float("nan")
        if res.rigid_state is not None:
            w_err = float(np.abs(res.rigid_state[:, rates] - ref.rigid_state[:, rates]).max())
        rows.append((tol, res.stats["nfev"], cpu, z_err, w_err))
    return rows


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

    # the closed loops the integrators call, compiled, on the same states
    point_loop = tb.sim.loops.closed_loop(step4[True], s.params, "vehicle")
    loop_rigid = per_call_us(tc[True].closed_loop, cases, 5000)
    loop_point = per_call_us(point_loop.fast_rhs, zcases, 5000)
    rows.append(("closed loop per call, compiled, from Python (us)", loop_rigid, loop_point, ""))

    duration = [f"duration={T_RUN}", "compiled=true"]
    runs = {
        "rigid": load_scenario("paper-circle-rigid", [*duration, "rotors.enabled=false"]),
        "rotors": load_scenario("paper-circle-rigid", duration),
        "point": load_scenario("paper-circle", duration),
    }
    walls, cpus, results, ctrls = {}, {}, {}, {}
    for key, scenario in runs.items():
        walls[key], cpus[key], results[key], ctrls[key] = run_wall_s(scenario)
    for what, times in (("wall", walls), ("CPU", cpus)):
        label = f"paper circle, {T_RUN:g} s run, {{}} plant, compiled, {what} time (s)"
        rows.append((label.format("rigid"), times["rigid"], times["point"], "<= 3x"))
        rows.append((label.format("rotor"), times["rotors"], times["point"], ""))

    print("\nreference: step 4 (tb.Controller, exact mode, point-mass vehicles) in the same "
          f"mode; {STATES} states cycled; the exported step-5 C has its common subexpressions "
          "merged (casadi.cse), step 4's export does not\n")  # fmt: skip
    print("| figure | step 5 (torque) | step 4 reference | ratio | goal |")
    print("|---|---:|---:|---:|---|")
    for label, value, ref, goal in rows:
        print(f"| {label} | {value:.3g} | {ref:.3g} | {value / ref:.2f}x | {goal} |")

    print("\n| 30-s run (rtol = atol = 1e-10) | status | steps | evaluations | "
          "CPU us per evaluation | CPU (s) |")  # fmt: skip
    print("|---|---|---:|---:|---:|---:|")
    for key, res in results.items():
        nfev = res.stats["nfev"]
        print(f"| {key} | {res.status.name} | {res.stats['steps']} | {nfev} | "
              f"{cpus[key] / nfev * 1e6:.1f} | {cpus[key]:.3f} |")  # fmt: skip
    r, p = results["rigid"].stats, results["point"].stats
    print(
        f"\nrigid against point mass (CPU): {cpus['rigid'] / cpus['point']:.2f}x = "
        f"{r['nfev'] / p['nfev']:.2f}x the evaluations ({r['steps'] / p['steps']:.2f}x the "
        f"steps) times {cpus['rigid'] / r['nfev'] / (cpus['point'] / p['nfev']):.2f}x the "
        f"cost of one evaluation; SO(3) drift {r.get('rotation_drift', float('nan')):.2g}"
    )
    if "--accuracy" in sys.argv[1:]:
        print("\n| 30-s run | rtol = atol | evaluations | CPU (s) | largest error in z | "
              "in Omega_i (rad/s) |\n|---|---:|---:|---:|---:|---:|")  # fmt: skip
        for key in ("rigid", "point"):
            for tol, nfev, cpu, z_err, w_err in accuracy(runs[key], ctrls[key]):
                print(f"| {key} | {tol} | {nfev} | {cpu:.3f} | {z_err:.2g} | {w_err:.2g} |")


def structure() -> None:
    """The figures of ``--structure`` (module docstring)."""
    print("\n30-s paper-circle-rigid, compiled engine, CPU time, median of 3 alternating "
          "runs:\n")  # fmt: skip
    print("| plant | numbers | evaluations | CPU (s) | ratio |\n|---|---|---:|---:|---:|")
    for plant, extra in (("ideal torques", ["rotors.enabled=false"]), ("rotors", [])):
        base = load_scenario("paper-circle-rigid", [f"duration={T_RUN}", "compiled=true",
                                                    *extra])  # fmt: skip
        law = base.controller(compiled=True)
        folded = tb.TorqueController(law.params, law.vehicles, law.gains, law.reference,
                                     law.heading, compiled=True, fold_numbers=True)  # fmt: skip
        laws = {"an input (the default)": law, "folded in (fold_numbers=True)": folded}
        for ctrl in laws.values():
            base.with_overrides(["duration=1.0"]).simulate(controller=ctrl)
        cpus: dict[str, list[float]] = {k: [] for k in laws}
        nfev = {}
        for _ in range(3):
            for key, ctrl in laws.items():
                c0 = time.process_time()
                res = base.simulate(controller=ctrl)
                cpus[key].append(time.process_time() - c0)
                assert res.success and res.stats["engine"] == "compiled", res.message
                nfev[key] = res.stats["nfev"]
        ref_cpu = statistics.median(cpus["folded in (fold_numbers=True)"])
        for key, values in cpus.items():
            print(f"| {plant} | {key} | {nfev[key]} | {statistics.median(values):.3f} | "
                  f"{statistics.median(values) / ref_cpu:.3f}x |")  # fmt: skip

    rng = np.random.default_rng(time.time_ns())
    print("\nsecond scenario (new gains, masses and inertias, circle, constant heading; ideal "
          "torques; the structure already compiled):\n")  # fmt: skip
    print("| numbers | construction (s) | first 30-s run (s) | second run (s) |\n"
          "|---|---:|---:|---:|")  # fmt: skip
    for fold in (False, True):
        p = law.params.replace(m1=1.2 + 0.1 * rng.random(), m2=1.5 + 0.1 * rng.random())
        g = law.gains.replace(**{f.name: getattr(law.gains, f.name) * (1 + 0.02 * rng.random())
                                 for f in dataclasses.fields(law.gains)})  # fmt: skip
        ref = tb.reference.Circle(radius=2.0 + 0.1 * rng.random(), rate=0.4 + 0.01 * rng.random())
        psi = (0.2 * rng.random(), -0.2 * rng.random())
        t0 = time.perf_counter()
        vehicles = tb.VehicleParams.for_system(p)
        ctrl = tb.TorqueController(p, vehicles, g, ref, lambda t, psi=psi: psi, compiled=True,
                                   fold_numbers=fold)  # fmt: skip
        t1 = time.perf_counter()
        x = rigid_state(tb.paper.initial_state(p), psi)
        first = tb.simulate(p, ctrl, x, T_RUN, engine="compiled")
        t2 = time.perf_counter()
        tb.simulate(p, ctrl, x, T_RUN, engine="compiled")
        t3 = time.perf_counter()
        assert first.stats["engine"] == "compiled", first.message
        what = "folded in (fold_numbers=True)" if fold else "an input (the default)"
        print(f"| {what} | {t1 - t0:.2f} | {t2 - t1:.2f} | {t3 - t2:.3f} |")


if __name__ == "__main__":
    if "--structure" in sys.argv[1:]:
        structure()
    else:
        main()
