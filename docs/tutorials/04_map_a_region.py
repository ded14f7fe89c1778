"""Tutorial 4: map a region of initial states with a sweep, in this process.

Run: python docs/tutorials/04_map_a_region.py [OUT_DIR]
(default: $TETHERBAR_TUTORIAL_OUT, else out/tutorials/04_map_a_region)
"""

import os
import sys
from collections import Counter
from pathlib import Path

from tetherbar import sweeps
from tetherbar.viz import save_figure
from tetherbar.viz.maps import sweep_figure

default = os.environ.get("TETHERBAR_TUTORIAL_OUT", "out/tutorials/04_map_a_region")
out = Path(sys.argv[1] if len(sys.argv) > 1 else default)

# --8<-- [start:load]
# The sweep file sits next to this script; load_sweep validates it and resolves its runs.
definition = sweeps.load_sweep(Path(__file__).with_name("04_small_map.toml"))
print(definition.name, "-", definition.n_runs, "runs")
# --8<-- [end:load]

# --8<-- [start:run]
# workers=0: every run in this process (no pool). Rows are committed to out/sweep/runs.sqlite
# as each run ends; running again with the same folder skips the runs already stored.
report = sweeps.run_sweep(definition, out / "sweep", workers=0)
print(f"{report.completed} runs in {report.wall_time_s:.1f} s ({report.skipped} already stored)")
# --8<-- [end:run]

# --8<-- [start:rows]
# One row of plain numbers per run: its axes' values, status, errors, margins, wall time.
rows = sweeps.read_rows(out / "sweep")
print(Counter(row["status"] for row in rows))
worst = min(rows, key=lambda row: row["tension_min_N"])
print(
    f"smallest tension {worst['tension_min_N']:.2f} N at cable angle "
    f"{worst['cable_angle_deg']:g} deg, rate {worst['cable_rate_rad_s']:g} rad/s"
)
# --8<-- [end:rows]

# --8<-- [start:map]
fig = sweep_figure(rows, "cable_angle_deg", "cable_rate_rad_s", title=definition.name)
save_figure(fig, out / "map.png")
print("map in", out / "map.png")
# --8<-- [end:map]
