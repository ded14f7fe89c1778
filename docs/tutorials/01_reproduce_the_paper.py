"""Tutorial 1: reproduce the paper (Fig. 4), in paper mode and in exact mode.

Run: python docs/tutorials/01_reproduce_the_paper.py [OUT_DIR]
(default: $TETHERBAR_TUTORIAL_OUT, else out/tutorials/01_reproduce_the_paper)
"""

import os
import sys
from pathlib import Path

import numpy as np

import tetherbar as tb
from tetherbar.analysis.compare import deviation_from_authors
from tetherbar.viz import fig4

default = os.environ.get("TETHERBAR_TUTORIAL_OUT", "out/tutorials/01_reproduce_the_paper")
out = Path(sys.argv[1] if len(sys.argv) > 1 else default)

# --8<-- [start:paper]
# The authors' run: paper mode (their finite differences), explicit Euler at 10 ms, 12.99 s.
paper = tb.config.load_scenario("paper-fig4")
paper_run = paper.simulate()
print(paper.name, paper.mode, paper_run.status.name, f"{paper_run.t[-1]:.2f} s")
# --8<-- [end:paper]

# --8<-- [start:compare]
# The authors' stored run, sample for sample: the largest deviation in each column.
authors = tb.paper.load_authors_run()
dev = deviation_from_authors(paper_run, authors)
print(f"{dev['samples']} samples compared; largest |ours - theirs| per column:")
for column, value in dev["max_abs_deviation"].items():
    print(f"  {column:10s} {value:.1e}  (their largest |value| {dev['max_abs_value'][column]:.3g})")
worst = max(value for value in dev["max_abs_deviation"].values() if value is not None)
print(f"largest deviation {worst:.1e}")
# --8<-- [end:compare]

# --8<-- [start:exact]
# The same task in exact mode (every derivative exact, DOP853 at rtol 1e-10), cut to the
# authors' 12.99 s so that the panels share their time axis.
exact = tb.config.load_scenario("paper-circle", ["duration=12.99"])
exact_run = exact.simulate()
for label, run in (("paper mode", paper_run), ("exact mode", exact_run)):
    e_p, theta = np.linalg.norm(run.e_p[-1]), np.degrees(run.theta[-1])
    print(f"{label}: |e_p| = {e_p:.3g} m, theta = {theta:.3g} deg at t = {run.t[-1]:.2f} s")
# --8<-- [end:exact]

# --8<-- [start:figures]
# Fig. 4: every panel, both runs overlaid, the authors' run dashed.
written = fig4(
    {"paper mode": paper_run, "exact mode": exact_run},
    out,
    authors=authors,
    params=paper.params,
)
print(f"{len(written)} figures in {out}")
# --8<-- [end:figures]
