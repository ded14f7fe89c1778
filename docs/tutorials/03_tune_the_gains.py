"""Tutorial 3: tune the gains and read the Lyapunov and margin panels.

Run: python docs/tutorials/03_tune_the_gains.py [OUT_DIR]
(default: $TETHERBAR_TUTORIAL_OUT, else out/tutorials/03_tune_the_gains)
"""

import os
import sys
import warnings
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import tetherbar as tb
from tetherbar.viz import plot_lyapunov, plot_margins, plot_position_error, save_figure

default = os.environ.get("TETHERBAR_TUTORIAL_OUT", "out/tutorials/03_tune_the_gains")
out = Path(sys.argv[1] if len(sys.argv) > 1 else default)

# --8<-- [start:runs]
# The step response of the hover-step preset, 8 s, with three position gains kp (1/s^2); kv
# follows as 2 zeta sqrt(kp) with zeta = 0.71, the authors' ratio.
CASES = {"kp = 1.44 (paper)": 1.44, "kp = 4": 4.0, "kp = 25 (too aggressive)": 25.0}
runs, slack = {}, {}
for label, kp in CASES.items():
    overrides = ["duration=8.0", f"gains.kp={kp}", f"gains.kv={2 * 0.71 * np.sqrt(kp):.4f}"]
    # kp = 25 fails the well-posedness check, which load_scenario enforces by default: turn
    # the check off to see what such gains do.
    scenario = tb.config.load_scenario("hover-step", overrides, check_well_posedness=False)
    slack[label] = scenario.well_posedness().rigorous_slack
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the controller warns about the ill-posed gains too
        runs[label] = scenario.simulate()
# --8<-- [end:runs]

# --8<-- [start:table]
for label, run in runs.items():
    print(
        f"{label:26s} {run.status.name:18s} ends {run.t[-1]:5.2f} s  "
        f"well-posedness slack {slack[label]:6.2f} m/s^2  "
        f"min n.r {run.n_dot_r.min():.3f}  min |T_cl| {run.T_cl_norm.min():.2f} N  "
        f"V4: {run.V[0, 3]:.2g} -> {run.V[-1, 3]:.2g}"
    )
print(runs["kp = 25 (too aggressive)"].message)
# --8<-- [end:table]

# --8<-- [start:figures]
for name, draw in (
    ("position_error", plot_position_error),
    ("lyapunov", plot_lyapunov),
    ("margins", plot_margins),
):
    fig = Figure(figsize=(7.0, 2.8), layout="constrained")
    ax = fig.add_subplot()
    for (label, run), dash in zip(runs.items(), ("-", "-.", ":"), strict=True):
        draw(run, ax, label=label, linestyle=dash)  # one axes: the runs overlaid
    save_figure(fig, out / f"gains_{name}.png")
print("figures in", out)
# --8<-- [end:figures]
