"""Tutorial 5: export the controller to C, call it from a C program, compare with Python.

Needs gcc (or $CC). Run: python docs/tutorials/05_export_to_c.py [OUT_DIR]
(default: $TETHERBAR_TUTORIAL_OUT, else out/tutorials/05_export_to_c)
"""

import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import tetherbar as tb
from tetherbar.export import C_FLAGS, export_c
from tetherbar.viz import save_figure

default = os.environ.get("TETHERBAR_TUTORIAL_OUT", "out/tutorials/05_export_to_c")
out = Path(sys.argv[1] if len(sys.argv) > 1 else default)
cc = shlex.split(os.environ.get("CC", "gcc"))
if shutil.which(cc[0]) is None:
    sys.exit(f"05_export_to_c.py: the C compiler {cc[0]!r} is not on PATH (set CC)")

# --8<-- [start:export]
# The paper's circle in exact mode: its parameters, gains and reference become constants of
# the generated C (export again to change any of them).
scenario = tb.config.load_scenario("paper-circle", ["duration=4.0"])
ctrl = scenario.controller()
files = export_c(ctrl, out / "c")
print("exported:", ", ".join(p.name for p in files))
# --8<-- [end:export]

# --8<-- [start:compile]
# The driver (05_driver.c, next to this script) and the exported files, compiled together
# with the flags the generated code is tested with: no warning may appear.
driver = out / "c" / "driver.c"
shutil.copyfile(Path(__file__).with_name("05_driver.c"), driver)
sources = [str(driver)] + [str(p) for p in files if p.suffix == ".c"]
exe = out / "c" / "driver"
subprocess.run([*cc, *C_FLAGS, "-I", str(out / "c"), *sources, "-o", str(exe), "-lm"], check=True)
# --8<-- [end:compile]

# --8<-- [start:states]
# States to hand the C program: every 0.2 s of a 4-s Python run, and one state outside the
# law's domain, vehicle 2 thrusting against its cable (n2 . r2 < 0).
run = scenario.simulate(controller=ctrl)
times, states = run.t[::20], run.state[::20]
up, down = [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]
star = ctrl.equilibrium(0.0)
p_star, n_star = tb.state.bar_position(star), tb.state.bar_direction(star)
bad = tb.transforms.admissible_state(ctrl.params, p_star, n_star, up, up, r=[up, down])
lines = [" ".join(repr(float(x)) for x in (t, *z)) for t, z in zip(times, states, strict=True)]
lines.append("0.0 " + " ".join(repr(float(x)) for x in bad))
(out / "c" / "states.txt").write_text("\n".join(lines) + "\n")
# --8<-- [end:states]

# --8<-- [start:call]
printed = subprocess.run(
    [str(exe), str(out / "c" / "states.txt")], check=True, capture_output=True, text=True
).stdout
rows = np.array([[float(v) for v in line.split()] for line in printed.splitlines()])
codes, U_c, omega_c = rows[:, 0].astype(int), rows[:, 1:3], rows[:, 3:9]
print(
    "return codes:",
    codes[:-1].max(),
    "inside the domain;",
    codes[-1],
    "for the bad state",
    "(TETHERBAR_CONTROLLER_THROTTLE_2 = 2)",
)
# --8<-- [end:call]

# --8<-- [start:compare]
# The same states through the Python controller.
commands = [ctrl.vehicle_command(t, z) for t, z in zip(times, states, strict=True)]
U_py = np.array([U for U, _ in commands])
omega_py = np.array([omega_r.ravel() for _, omega_r in commands])
rel_U = np.abs(U_c[:-1] - U_py).max() / np.abs(U_py).max()
rel_w = np.abs(omega_c[:-1] - omega_py).max() / np.abs(omega_py).max()
print(f"C against Python: U {rel_U:.1e}, omega_r {rel_w:.1e} (largest difference, relative)")
# --8<-- [end:compare]

# --8<-- [start:figure]
fig = Figure(figsize=(7.0, 2.8), layout="constrained")
ax = fig.add_subplot()
for i, colour in enumerate(("C1", "C2")):
    ax.plot(run.t, run.U[:, i], color=colour, label=f"$U_{i + 1}$, Python run")
    ax.plot(times, U_c[:-1, i], "o", color=colour, mfc="none", label=f"$U_{i + 1}$, C")
ax.set_xlabel("time (s)")
ax.set_ylabel("thrust (N)")
ax.set_title("The exported C controller on the states of a Python run")
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
ax.grid(True, alpha=0.3)
save_figure(fig, out / "c_vs_python.png")
print("figure in", out / "c_vs_python.png")
# --8<-- [end:figure]
