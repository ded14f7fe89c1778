"""tetherbar's rigid vehicles against MuJoCo's: open-loop error against the step, and step 5
flying MuJoCo on the paper's circle.

Run: ``.venv/bin/python benchmarks/mujoco_rigid.py [--t-final 30] [--quick]`` (needs
``pip install 'tetherbar[mujoco]'``). Prints:

1. open loop, inputs held over 0.01 s (both engines apply the same piecewise-constant thrusts
   and torques, :func:`tetherbar.crosscheck.rigid_plant.wobbling_inputs`, 0.5 s from a tilted,
   turning start): the largest position, rotation and tension differences between MuJoCo (RK4
   at ``dt``) and ``tb.model.vector_field_rigid`` (DOP853, rtol = atol = 1e-13), and the
   observed order ``log2(e(2 dt) / e(dt))``. Good: 4 (RK4's) down to a floor near 1e-12 m.
2. open loop, smooth inputs (MuJoCo holds them at each step's midpoint; tetherbar applies them
   continuously). Good: order 2 (the hold's).
3. closed loop: the preset ``paper-circle-rigid``'s law and start (step 5 and the yaw law) on
   tetherbar's ideal rigid plant (``tb.simulate``, DOP853) and on MuJoCo (law at 1 kHz or
   10 kHz, held; rigid cables, and slack ones with the vehicles on free joints); final
   ``|e_p|`` and yaw error, minimum tension, the largest ``|e_p|`` difference along the run,
   and the wall time as a ratio to tetherbar's run measured in the same process (the machine
   is shared: the absolute times are noisy, the ratios less so).
4. the same on rotors: tetherbar's rotor plant (``plant=RotorOptions``) and MuJoCo's vehicles
   on their four rotors (the same allocation and motor lag, the thrusts at the rotor sites).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

import tetherbar as tb

sys.path.insert(0, str(Path(__file__).resolve().parent))


def open_loop(held: bool, steps: tuple[float, ...]) -> None:
    from tetherbar.crosscheck.rigid_plant import rigid_open_loop_agreement, wobbling_inputs

    p, v = tb.SystemParams.paper(), tb.VehicleParams()
    x0, inputs = wobbling_inputs(p, v)
    what = "held over 0.01 s" if held else "smooth (MuJoCo: held at each step's midpoint)"
    print(f"\n### open loop, inputs {what}, 0.5 s\n")
    print("| dt (s) | max position diff (m) | order | max rotation diff | max tension diff (N) "
          "| tetherbar R drift | wall MuJoCo / tetherbar |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    prev = None
    for dt in steps:
        hold = 0.01 if held else None
        r = rigid_open_loop_agreement(p, v, x0, inputs, 0.5, dt, input_dt=hold, rtol=1e-13,
                                      atol=1e-13)  # fmt: skip
        e = r.max_position_difference
        order = "" if prev is None else f"{math.log2(prev[1] / e) / math.log2(prev[0] / dt):.2f}"
        ratio = r.wall_time_mujoco_s / r.wall_time_tetherbar_s
        print(f"| {dt:.3g} | {e:.2e} | {order} | {r.max_rotation_difference:.2e} | "
              f"{r.max_tension_difference:.2e} | {r.rotation_drift:.1e} | "
              f"{ratio:.2f} |")  # fmt: skip
        prev = (dt, e)


def closed_loop(t_final: float, configs: tuple[tuple[float, float], ...], slack: bool) -> None:
    from tetherbar.crosscheck import fly_rigid_mujoco

    sc = tb.config.load_scenario("paper-circle-rigid")
    tc = sc.controller()
    x0 = sc.initial_state(tc)
    P = sc.params
    tb.simulate(P, tc, x0, 0.2)  # build the closed loop once (cached on the controller)
    t0 = time.perf_counter()
    ref = tb.simulate(P, tc, x0, t_final)
    wall_ref = time.perf_counter() - t0

    def row(label: str, res: tb.SimulationResult, wall: float) -> None:
        phi = tc.diagnostics(res.t[-1], res.rigid_state[-1])["phi"]
        n = min(len(res.t), len(ref.t))
        diff = np.linalg.norm(res.e_p[:n] - ref.e_p[:n], axis=1).max()
        print(f"| {label} | {res.status.name} | {np.linalg.norm(res.e_p[-1]):.2e} | "
              f"{np.abs(phi).max():.1e} | {res.tensions.min():.4f} | {diff:.1e} | "
              f"{wall:.1f} | {wall / wall_ref:.2f} |")  # fmt: skip

    print(f"\n### closed loop: paper-circle-rigid's law, ideal rigid vehicles, {t_final:g} s\n")
    print("| plant | status | final \\|e_p\\| (m) | final yaw error (rad) | min tension (N) | "
          "max \\|e_p\\| diff to tetherbar (m) | wall (s) | wall / tetherbar's |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    row("tetherbar (DOP853, rtol 1e-10)", ref, wall_ref)
    for dt, control_dt in configs:
        t0 = time.perf_counter()
        res = fly_rigid_mujoco(P, tc, x0, t_final, dt=dt, control_dt=control_dt)
        row(f"MuJoCo, RK4 at {dt:g} s, law at {1 / control_dt:g} Hz", res,
            time.perf_counter() - t0)  # fmt: skip
    if slack:
        t0 = time.perf_counter()
        res = fly_rigid_mujoco(P, tc, x0, t_final, dt=1e-4, control_dt=1e-3, cables="slack")
        stretch = res.stats["max_cable_stretch_m"]
        label = f"MuJoCo, slack cables (stretch {stretch:.1e} m), RK4 at 1e-4 s, law at 1000 Hz"
        row(label, res, time.perf_counter() - t0)


def rotors_loop(t_final: float, configs: tuple[tuple[float, float], ...]) -> None:
    from tetherbar.crosscheck import fly_rigid_mujoco

    sc = tb.config.load_scenario("paper-circle-rigid")
    tc, rotors = sc.controller(), sc.rotor_options()
    x0 = sc.initial_state(tc)
    tb.simulate(sc.params, tc, x0, 0.2, plant=rotors)  # build once
    t0 = time.perf_counter()
    ref = tb.simulate(sc.params, tc, x0, t_final, plant=rotors)
    wall_ref = time.perf_counter() - t0
    print(f"\n### closed loop on rotors (the preset paper-circle-rigid), {t_final:g} s\n")
    print("| plant | status | final \\|e_p\\| (m) | min tension (N) | yaw cut (samples) | "
          "max \\|e_p\\| diff (m) | wall (s) | wall / tetherbar's |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    runs = [("tetherbar's rotor plant (DOP853)", ref, wall_ref)]
    for dt, control_dt in configs:
        t0 = time.perf_counter()
        res = fly_rigid_mujoco(sc.params, tc, x0, t_final, dt=dt, control_dt=control_dt,
                               rotors=rotors)  # fmt: skip
        runs.append((f"MuJoCo rotors, RK4 at {dt:g} s, law at {1 / control_dt:g} Hz", res,
                     time.perf_counter() - t0))  # fmt: skip
    for label, res, wall in runs:
        diff = np.linalg.norm(res.e_p - ref.e_p, axis=1).max()
        print(f"| {label} | {res.status.name} | {np.linalg.norm(res.e_p[-1]):.2e} | "
              f"{res.tensions.min():.3f} | {res.stats['yaw_saturated_fraction']:.2%} | "
              f"{diff:.1e} | {wall:.1f} | {wall / wall_ref:.2f} |")  # fmt: skip


def main(t_final: float = 30.0, quick: bool = False) -> None:
    print("\n## MuJoCo with rigid vehicles (benchmarks/mujoco_rigid.py)")
    if importlib.util.find_spec("mujoco") is None:
        print("\nskipped: mujoco is not installed (pip install 'tetherbar[mujoco]')")
        return
    import mujoco

    print(f"\nMuJoCo {mujoco.__version__}")
    open_loop(True, (1e-2, 5e-3, 2.5e-3, 1.25e-3) if quick else
              (1e-2, 5e-3, 2.5e-3, 1.25e-3, 6.25e-4, 1e-4))  # fmt: skip
    open_loop(False, (2e-3, 1e-3) if quick else (2e-3, 1e-3, 5e-4, 1e-4))
    configs = ((5e-4, 1e-3),) if quick else ((5e-4, 1e-3), (1e-4, 1e-3), (1e-4, 1e-4))
    closed_loop(t_final, configs, slack=not quick)
    rotors_loop(t_final, ((5e-4, 1e-3),) if quick else ((5e-4, 1e-3), (2.5e-4, 2.5e-4)))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=30.0, help="closed-loop duration, s")
    parser.add_argument("--quick", action="store_true", help="fewer steps and configurations")
    a = parser.parse_args()
    main(a.t_final, a.quick)
