"""tetherbar against MuJoCo: open-loop agreement and the closed loop on the MuJoCo plant.

Run: ``.venv/bin/python benchmarks/mujoco_crosscheck.py [--t-final 30] [--variant slack]``
(needs ``pip install 'tetherbar[mujoco]'``). Prints:

1. open loop, rigid cables: the same force history (hover forces plus sinusoids on every axis)
   on tetherbar's model (DOP853, rtol = atol = 1e-12) and on MuJoCo (RK4, 1e-4 s), from rest
   at hover and from a tilted, moving state; the largest position and tension differences over
   2 s. Good: below the issue's 1e-7 m and 1e-4 N.
2. a slack cable: vehicle 1 pushed down at 15 N for 0.2 s; when its cable goes slack and what
   the rigid model says instead (a negative tension).
3. closed loop: tetherbar's controller (exact mode, compiled) flying the paper's circle
   (``tb.paper.setup("exact")``) on its own plant and on MuJoCo; final ``|e_p|``, ``theta``,
   tension range, the largest differences along the run, wall times. The MuJoCo loop holds
   each command over its step (zero-order hold at 1e-4 s); tetherbar's is continuous.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import tetherbar as tb
from tetherbar import crosscheck as mp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run_all import machine  # noqa: E402


def moving_state(params: tb.SystemParams) -> np.ndarray:
    """The tilted, moving state of ``tests/test_mujoco.py``."""
    n1 = np.array([0.3, 0.2, 0.9])
    n2 = np.array([-0.2, 0.1, 0.95])
    return tb.transforms.admissible_state(
        params, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], n1 / np.linalg.norm(n1),
        n2 / np.linalg.norm(n2), v=[0.3, -0.2, 0.1], omega=[0.0, 0.5, -0.4],
        omega1=[0.4, -0.3, 0.0], omega2=[-0.2, 0.6, 0.1],
    )  # fmt: skip


def open_loop() -> None:
    p = tb.SystemParams.paper()
    forces = mp.perturbed_hover_forces(p)
    print("1. Open loop, rigid cables, 2 s, hover forces + sinusoids (amplitude 1.5 N)")
    print(f"   {'start':<14}{'dt (s)':>8}{'max |dx| (m)':>15}{'max |dT| (N)':>15}"
          f"{'T range (N)':>16}{'wall tb/mj (s)':>17}")  # fmt: skip
    for label, z0 in (("hover", tb.transforms.hover_state(p)), ("tilted, moving", moving_state(p))):
        for dt in (1e-3, 1e-4):
            r = mp.open_loop_agreement(p, z0, forces, t_final=2.0, dt=dt)
            lo, hi = r.tension_range
            print(f"   {label:<14}{dt:>8.0e}{r.max_position_difference:>15.2e}"
                  f"{r.max_tension_difference:>15.2e}{f'{lo:.2f}-{hi:.2f}':>16}"
                  f"{f'{r.wall_time_tetherbar_s:.1f}/{r.wall_time_mujoco_s:.1f}':>17}")  # fmt: skip


def slack_demo() -> None:
    p = tb.SystemParams.paper()
    u0 = tb.transforms.hover_forces(p)

    def push(t: float) -> np.ndarray:
        u = u0.copy()
        if t < 0.2:
            u[2] = -15.0
        return u

    z0 = tb.transforms.hover_state(p)
    slack = mp.run_open_loop(p, z0, push, 0.15, variant="slack")
    rigid = mp.run_open_loop(p, z0, push, 0.15, variant="rigid")
    first = slack.slack[0]
    print("\n2. Vehicle 1 pushed down at 15 N from hover (0.15 s)")
    print(f"   slack variant: cable {first.cable} slack from t = {first.t_start * 1e3:.1f} ms, "
          f"shortest {first.min_length:.3f} m (l1 = {p.l1} m), T1 at 0.1 s = "
          f"{slack.tensions[10, 0]:.2g} N")  # fmt: skip
    print(
        f"   rigid variant (tetherbar's model): T1 at 0.1 s = {rigid.tensions[10, 0]:.3f} N "
        f"(tetherbar: {tb.model.tensions(p, rigid.state[10], rigid.u[10])[0]:.3f} N)"
    )


def closed_loop(t_final: float, variant: str) -> None:
    s = tb.paper.setup("exact")
    ctrl = tb.Controller(s.params, s.gains, s.reference, mode="exact", compiled=True)
    own = tb.simulate(s.params, ctrl, s.zbar0, t_final)
    wall0 = time.perf_counter()
    options = mp.MujocoOptions(cables=variant)  # type: ignore[arg-type]
    mj = tb.simulate(s.params, ctrl, s.zbar0, t_final, plant=options)
    wall = time.perf_counter() - wall0
    n = min(len(own.t), len(mj.t))
    dep = np.linalg.norm(mj.e_p[:n] - own.e_p[:n], axis=1)
    dth = np.degrees(np.abs(mj.theta[:n] - own.theta[:n]))
    after = mj.t[:n] >= 0.1
    dT = np.abs(mj.tensions[:n] - own.tensions[:n])
    print(f"\n3. Closed loop, paper circle (exact mode), {t_final:g} s, MuJoCo '{variant}' "
          f"cables, RK4 + control at 1e-4 s")  # fmt: skip
    print(f"   {'plant':<12}{'final |e_p| (m)':>17}{'final theta (deg)':>19}"
          f"{'tension range (N)':>20}{'status':>14}{'wall (s)':>10}")  # fmt: skip
    for label, r, w in (("tetherbar", own, own.wall_time_s), ("MuJoCo", mj, wall)):
        print(f"   {label:<12}{np.linalg.norm(r.e_p[-1]):>17.3e}{np.degrees(r.theta[-1]):>19.4e}"
              f"{f'{r.tensions.min():.4f}-{r.tensions.max():.4f}':>20}{r.status.name:>14}"
              f"{w:>10.1f}")  # fmt: skip
    print(f"   largest difference along the run: |e_p| {dep.max():.2e} m, theta {dth.max():.2e} "
          f"deg, tensions {dT[after].max():.2e} N after 0.1 s ({dT.max():.2e} N at t = 0, the "
          f"soft cables taking up the load)")  # fmt: skip
    if variant == "slack":
        print(f"   slack intervals: {len(mj.stats['slack_intervals'])}; largest cable stretch "
              f"{mj.stats['max_cable_stretch_m']:.1e} m")  # fmt: skip
    print(f"   MuJoCo loop: {t_final / wall:.2f} x real time ({wall / t_final * 1e3:.0f} ms "
          f"per simulated second)")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=30.0, help="closed-loop duration, s")
    parser.add_argument("--variant", choices=("slack", "rigid"), default="slack")
    args = parser.parse_args()
    import mujoco

    print(f"{machine()}; MuJoCo {mujoco.__version__}\n")
    open_loop()
    slack_demo()
    closed_loop(args.t_final, args.variant)


if __name__ == "__main__":
    main()
