"""Tutorial 2: write your own reference (a PoseReference subclass) and fly it.

Run: python docs/tutorials/02_your_own_reference.py [OUT_DIR]
(default: $TETHERBAR_TUTORIAL_OUT, else out/tutorials/02_your_own_reference)
"""

import os
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import tetherbar as tb
from tetherbar.viz import plot_attitude_error, plot_position_error, plot_trajectory, save_figure

default = os.environ.get("TETHERBAR_TUTORIAL_OUT", "out/tutorials/02_your_own_reference")
out = Path(sys.argv[1] if len(sys.argv) > 1 else default)


# --8<-- [start:reference]
class Helix(tb.reference.PoseReference):
    """A climbing helix, the bar along the path: ``p*(t) = (r cos wt, r sin wt, h + c t)``.

    Written with arithmetic and ``np.sin``/``np.cos`` only, so that the same functions work on
    floats and on CasADi symbols: the controller differentiates them exactly.
    """

    def __init__(
        self, radius: float = 1.5, rate: float = 0.4, height: float = 0.5, climb: float = 0.05
    ) -> None:
        self.radius, self.rate, self.height, self.climb = radius, rate, height, climb
        super().__init__(
            position=lambda t: [
                radius * np.cos(rate * t),
                radius * np.sin(rate * t),
                height + climb * t,
            ],
            # the unit tangent of the horizontal circle: |n*| = 1 for every t
            direction=lambda t: [-np.sin(rate * t), np.cos(rate * t), 0.0 * t],
            name="helix",
        )

    def describe(self) -> dict[str, float | str]:
        return {
            "kind": "helix",
            "radius": self.radius,
            "rate": self.rate,
            "height": self.height,
            "climb": self.climb,
        }


helix = Helix()
# --8<-- [end:reference]

# --8<-- [start:derivatives]
# Exact derivatives: p*, p*', ..., p*^(3) at t = 2 s, against the formula of p*'.
d = helix.evaluate(2.0, order=3)
w, r = helix.rate, helix.radius
by_hand = np.array([-r * w * np.sin(w * 2.0), r * w * np.cos(w * 2.0), helix.climb])
print("p*'(2) =", d["p"][1], " |error| =", f"{np.abs(d['p'][1] - by_hand).max():.1e}")
# --8<-- [end:derivatives]

# --8<-- [start:fly]
# Fly it: the paper's system and gains, exact mode, from the reference's equilibrium at t = 0
# moved 0.3 m below it, so that the controller has an error to remove.
params = tb.SystemParams.paper()
ctrl = tb.Controller(params, tb.Gains.paper(params), helix, mode="exact")
pose = helix.evaluate(0.0, order=0)
up = [0.0, 0.0, 1.0]  # cables vertical, thrusts along the cables, everything at rest
start = tb.transforms.admissible_state(
    params, pose["p"][0] - [0.0, 0.0, 0.3], pose["n"][0], up, up, r=[up, up]
)
run = tb.simulate(params, ctrl, start, 12.0)
print(
    run.status.name,
    f"|e_p| {np.linalg.norm(run.e_p[0]):.2f} m -> "
    f"{np.linalg.norm(run.e_p[-1]):.1e} m in {run.t[-1]:.0f} s",
)
# --8<-- [end:fly]

# --8<-- [start:figures]
fig = Figure(figsize=(4.0, 3.9), layout="constrained")
plot_trajectory(run, fig.add_subplot(projection="3d"), params=params, label="helix")
save_figure(fig, out / "helix_trajectory.png")
fig = Figure(figsize=(7.0, 4.8), layout="constrained")
top, bottom = fig.subplots(2, 1, sharex=True)
plot_position_error(run, top, label="helix")
plot_attitude_error(run, bottom, label="helix")
save_figure(fig, out / "helix_errors.png")
print("figures in", out)
# --8<-- [end:figures]
