"""tetherbar against RotorPy: the preset paper-circle-rigid on RotorPy's quadrotors, with and
without aerodynamics, and the cost against tetherbar's own rotor plant.

Run: ``.venv/bin/python benchmarks/rotorpy_crosscheck.py [--t-final 30] [--wind 2 0 0]``
(needs ``pip install 'tetherbar[rotorpy]'``). Prints, for the preset's law (step 5 and the yaw
law, compiled) flown for ``t_final`` s from the paper's start:

1. the wall time of each run and its ratio to tetherbar's rotor plant (``tb.simulate`` with
   ``plant=RotorOptions``) measured in the same process (each figure one run: noisy on a shared
   machine; the ratio is the figure to read);
2. how far RotorPy without aerodynamics is from tetherbar's rotor plant (the same physics: good
   is the integration tolerance);
3. the tracking with aerodynamics off and on (and with a steady wind, ``--wind``): the final
   position error, its largest and RMS values over the second half of the run (after the
   transient from the paper's start), the largest cable-angle error there (the angle between
   ``n_i`` and the law's desired ``n_icl``), the minimum tension, the constraint drift.
"""

from __future__ import annotations

import argparse
import sys
import time

import casadi as ca
import numpy as np
from _machine import describe

import tetherbar as tb
from tetherbar.config import load_scenario


def cable_angle_errors(ctrl: tb.TorqueController, res: tb.SimulationResult) -> np.ndarray:
    """``arccos(n_i . n_icl)`` at each sample, rad, shape (N, 2)."""
    diag = ctrl.step4.graphs.diagnostics
    out = diag.map(len(res.t))(ca.DM(res.t).T, ca.DM(res.state.T))
    nc = np.asarray(out[diag.name_out().index("nc")]).T.reshape(-1, 2, 3)
    cos = np.einsum("nki,nki->nk", res.n_i, nc / np.linalg.norm(nc, axis=2, keepdims=True))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def tracking(ctrl: tb.TorqueController, res: tb.SimulationResult) -> dict[str, float]:
    """The figures of the aero table for one run."""
    late = res.t >= 0.5 * res.t[-1]
    e = np.linalg.norm(res.e_p, axis=1)
    return {
        "final position error (m)": float(e[-1]),
        "max position error, 2nd half (m)": float(e[late].max()),
        "RMS position error, 2nd half (m)": float(np.sqrt(np.mean(e[late] ** 2))),
        "max cable-angle error, 2nd half (deg)": float(
            np.degrees(cable_angle_errors(ctrl, res)[late].max())
        ),
        "final bar attitude error (deg)": float(np.degrees(res.theta[-1])),
        "min tension (N)": float(res.tensions.min()),
        "max constraint drift": float(res.constraint_drift.max()),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--t-final", type=float, default=30.0, help="simulated time, s")
    ap.add_argument("--wind", type=float, nargs=3, default=(2.0, 0.0, 0.0),
                    help="steady wind of the third RotorPy run, m/s (world frame)")  # fmt: skip
    args = ap.parse_args(argv)
    try:
        from tetherbar.crosscheck.rotorpy_plant import fly_rotorpy, rotorpy_version

        version = rotorpy_version()
    except ImportError as exc:
        print(f"RotorPy cross-check skipped: {exc}")
        return
    print(f"machine: {describe()}; RotorPy {version}")
    sc = load_scenario("paper-circle-rigid")
    ctrl = sc.controller(compiled=True)
    assert isinstance(ctrl, tb.TorqueController)
    x0 = sc.initial_state(ctrl)
    T = args.t_final
    # build and compile outside the timings (cached with the controller and on disk)
    tb.simulate(sc.plant_params(), ctrl, x0, 0.05, plant=sc.rotor_options())
    fly_rotorpy(sc.params, ctrl, x0, 0.05)

    t0 = time.perf_counter()
    ref = tb.simulate(sc.plant_params(), ctrl, x0, T, plant=sc.rotor_options())
    runs = {"tetherbar rotor plant": (ref, time.perf_counter() - t0)}
    for label, kw in (("RotorPy, aero off", {"aero": False}), ("RotorPy, aero on", {}),
                      (f"RotorPy, aero on, wind {tuple(args.wind)} m/s",
                       {"wind": tuple(args.wind)})):  # fmt: skip
        t0 = time.perf_counter()
        res = fly_rotorpy(sc.params, ctrl, x0, T, **kw)
        runs[label] = (res, time.perf_counter() - t0)
    ref_wall = runs["tetherbar rotor plant"][1]

    print(f"\n## wall time, {T:g} s of the preset paper-circle-rigid (compiled law)\n")
    print("| plant | status | wall (s) | ratio to the rotor plant | evaluations |")
    print("|---|---|---|---|---|")
    for label, (res, wall) in runs.items():
        print(f"| {label} | {res.status.name} | {wall:.2f} | {wall / ref_wall:.1f} | "
              f"{res.stats.get('nfev')} |")  # fmt: skip

    off = runs["RotorPy, aero off"][0]
    print("\n## RotorPy without aerodynamics against tetherbar's rotor plant (same physics)\n")
    if off.t.shape == ref.t.shape:
        print(f"- largest state difference: {np.abs(off.state - ref.state).max():.2e}")
        print(f"- largest rotor-speed difference: "
              f"{np.abs(off.rotor_speeds - ref.rotor_speeds).max():.2e} rad/s")  # fmt: skip
        print(f"- largest tension difference: {np.abs(off.tensions - ref.tensions).max():.2e} N")
    else:
        print(f"- the runs ended at different times: {off.message} / {ref.message}")

    print("\n## what the aerodynamics do to the tracking\n")
    labels = list(runs)
    table = {label: tracking(ctrl, runs[label][0]) for label in labels}
    print("| | " + " | ".join(labels) + " |")
    print("|---" * (len(labels) + 1) + "|")
    for key in table[labels[0]]:
        cells = " | ".join(f"{table[label][key]:.3g}" for label in labels)
        print(f"| {key} | {cells} |")
    sat = " | ".join(f"{runs[label][0].stats.get('yaw_saturated_fraction', 0.0):.3f}"
                     for label in labels)  # fmt: skip
    print(f"| yaw torque cut (fraction of samples) | {sat} |")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
