"""Write ``tests/data/preset_numbers.json``: each shipped preset's numbers, for
``tests/test_presets_unchanged.py``.

Run it only to pin the numbers of a deliberate change of behaviour, and say so in the commit:

    .venv/bin/python tests/data/make_preset_numbers.py
    .venv/bin/python tests/data/make_preset_numbers.py --only NAME [NAME ...]

``--only`` recomputes the named presets (a new one, say) and keeps every other preset's pinned
numbers as they are in the file. For each preset it records how the run ended and, once a
second on the sample grid, the state, the thrusts and the tensions (for rigid vehicles also the
48-entry state), plus the summary's errors and margins.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path
from typing import Any

import numpy as np

import tetherbar as tb
from tetherbar.config import load_scenario, preset_names

OUT = Path(__file__).with_name("preset_numbers.json")
SUMMARY_KEYS = ("final_position_error_m", "peak_position_error_m", "final_theta_deg",
                "tension_min_N", "tension_max_N", "min_T_cl_norm_N", "min_n_dot_r")  # fmt: skip


def numbers(name: str) -> dict[str, Any]:
    """The numbers of one preset's run."""
    scenario = load_scenario(name)
    res = scenario.simulate()
    every = np.flatnonzero(np.isclose(np.mod(res.t + 1e-9, 1.0), 0.0, atol=1e-6))
    summary = res.summary()
    return {
        "mode": scenario.mode,
        "rtol": scenario.integrator["rtol"],
        "status": res.status.name,
        "t_event_s": res.t_event,
        "n_samples": int(res.t.size),
        "t": res.t[every].tolist(),
        "state": res.state[every].tolist(),
        "U": None if res.U is None else res.U[every].tolist(),
        **({} if res.rigid_state is None else {"rigid_state": res.rigid_state[every].tolist()}),
        "tensions": res.tensions[every].tolist(),
        "summary": {k: summary[k] for k in SUMMARY_KEYS if k in summary},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        choices=preset_names(),
        help="recompute these presets only, keep the others' pinned numbers",
    )
    args = parser.parse_args()
    if args.only:
        data = json.loads(OUT.read_text())
        data["presets"].update({name: numbers(name) for name in args.only})
        data["presets"] = dict(sorted(data["presets"].items()))
    else:
        data = {
            "made_by": "tests/data/make_preset_numbers.py",
            "tetherbar": tb.__version__,
            "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
            "presets": {name: numbers(name) for name in preset_names()},
        }
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
