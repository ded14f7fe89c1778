"""Robustness grid and baselines: how the controller fares when the world is less kind.

Computing only: :func:`robustness_grid` and :func:`baselines` return rows (dicts of plain
numbers); :func:`write_table` writes them as CSV and Markdown. The figure is drawn by
:func:`tetherbar.viz.robustness.plot_robustness`.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control.controller import Controller
from ..params import Gains, SystemParams
from ..reference import PoseReference
from ..sim.plant import Noise, PlantOptions, Wind, mismatched
from ..sim.result import SimulationResult
from ..sim.simulate import simulate

__all__ = ["Case", "default_grid", "robustness_grid", "baselines", "row_of", "write_table"]


@dataclass(frozen=True)
class Case:
    """One plant variation: a group (what is varied), a level (shown), and what to change."""

    group: str
    level: str
    options: PlantOptions | None = None
    mismatch: tuple[tuple[str, float], ...] = ()


def default_grid(seed: int = 0) -> list[Case]:
    """The documented default grid (seeded): one option varied at a time.

    - noise (500 Hz sampling): std 0.002, 0.01, 0.03 in m, rad, m/s, rad/s alike;
    - control rate: 500, 100, 50, 20 Hz;
    - mismatch of the bar's mass and inertia (plant heavier than the controller believes):
      +10, +30, +50 %;
    - wind on the bar: 0.2, 0.5, 1.0 N steady along x plus a gust of 0.2 N std;
    - thrust limit: 25, 18, 16.5 N (vehicle 2 hovers near 17 N);
    - attitude lag: 0.02, 0.05, 0.1 s.
    """
    cases = [Case("nominal", "-")]
    for s in (0.002, 0.01, 0.03):
        noise = Noise(position=s, direction=s, velocity=s, angular_velocity=s, seed=seed)
        cases.append(Case("noise", f"{s:g}", PlantOptions(control_rate=500.0, noise=noise)))
    for rate in (500.0, 100.0, 50.0, 20.0):
        cases.append(Case("control rate (Hz)", f"{rate:g}", PlantOptions(control_rate=rate)))
    for frac in (0.1, 0.3, 0.5):
        cases.append(Case("mass and inertia mismatch", f"+{frac:.0%}", None,
                          (("m", frac), ("J", frac))))  # fmt: skip
    for force in (0.2, 0.5, 1.0):
        wind = Wind(bar=(force, 0.0, 0.0), gust=0.2, seed=seed)
        cases.append(Case("wind on bar (N)", f"{force:g}", PlantOptions(wind=wind)))
    for umax in (25.0, 18.0, 16.5):
        cases.append(Case("thrust limit (N)", f"{umax:g}", PlantOptions(thrust_max=umax)))
    for tau in (0.02, 0.05, 0.1):
        cases.append(Case("attitude lag (s)", f"{tau:g}", PlantOptions(tau_att=tau)))
    return cases


def row_of(result: SimulationResult, **labels: Any) -> dict[str, Any]:
    """The table row of one run: labels, status, final and peak errors, margins."""
    ep = np.linalg.norm(result.e_p, axis=1)
    half = result.t >= result.t[-1] / 2 if len(result.t) else np.zeros(0, bool)
    row: dict[str, Any] = dict(labels)
    row.update({
        "status": result.status.name,
        "t_final_s": float(result.t[-1]),
        "final_position_error_m": float(ep[-1]),
        "peak_position_error_second_half_m": float(ep[half].max()) if half.any() else math.nan,
        "final_theta_deg": float(np.degrees(result.theta[-1])),
        "tension_min_N": float(result.tensions.min()),
        "min_n_dot_r": float(result.n_dot_r.min()) if result.n_dot_r is not None else math.nan,
        "min_T_cl_norm_N": float(result.T_cl_norm.min()),
        "wall_time_s": round(result.wall_time_s, 3),
    })  # fmt: skip
    return row


def robustness_grid(
    params: SystemParams,
    gains: Gains,
    reference: PoseReference,
    zbar0: np.ndarray,
    t_final: float,
    *,
    cases: Sequence[Case] | None = None,
    compiled: bool = True,
    progress: Callable[[int, int, Case], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``cases`` (default :func:`default_grid`) on one scenario; one row per case."""
    ctrl = Controller(params, gains, reference, compiled=compiled)
    rows = []
    chosen = list(default_grid() if cases is None else cases)
    for k, case in enumerate(chosen):
        if progress is not None:
            progress(k, len(chosen), case)
        plant = mismatched(params, **dict(case.mismatch)) if case.mismatch else params
        res = simulate(plant, ctrl, zbar0, t_final, plant=case.options)
        rows.append(row_of(res, group=case.group, level=case.level))
    return rows


def baselines(
    params: SystemParams,
    gains: Gains,
    reference: PoseReference,
    zbar0: np.ndarray,
    t_final: float,
    *,
    compiled: bool = True,
) -> list[dict[str, Any]]:
    """The paper's design choices against their alternatives, on one scenario.

    - the cascade-preserving throttle ``U_i = (n_i . ucl_i)/(n_i . r_i)`` against the naive
      ``U_i = r_i . ucl_i``;
    - exact derivatives against the authors' finite differences (paper mode, same adaptive
      integrator, so only the law differs);
    - with and without the backstepping terms (``q_i`` of step 2, the step-4 ``zeta_i`` term).
    """
    variants: list[tuple[str, dict[str, Any]]] = [
        ("exact mode (the published law)", {}),
        ("naive throttle U = r . ucl", {"throttle": "naive"}),
        ("paper mode (finite differences, no step-4 term)", {"mode": "paper"}),
        ("without q_i (step 2)", {"backstepping_q": False}),
        ("without the zeta_i term (step 4)", {"backstepping_zeta": False}),
    ]
    rows = []
    for label, kw in variants:
        t0 = time.perf_counter()
        ctrl = Controller(params, gains, reference, compiled=compiled, **kw)
        res = simulate(params, ctrl, zbar0, t_final, method="DOP853")
        row = row_of(res, variant=label)
        row["wall_time_s"] = round(time.perf_counter() - t0, 3)
        rows.append(row)
    return rows


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def write_table(rows: Iterable[dict[str, Any]], stem: Path) -> tuple[Path, Path]:
    """Write ``rows`` to ``stem.csv`` and ``stem.md``; returns both paths."""
    rows = list(rows)
    columns = list(rows[0]) if rows else []
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in columns) + " |" for r in rows]
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path
