"""The paper-mode run against the authors' stored run, and exact mode against paper mode.

Plain numbers, no drawing: :func:`authors_columns` puts a result in the columns of the authors'
CSV (``tb.paper.load_authors_run()``), :func:`deviation_from_authors` gives the largest
deviation per column, :func:`comparison` the headline numbers of several runs side by side and
:func:`comparison_markdown` both as Markdown tables (``tetherbar paper``, ``tetherbar
reproduce``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..sim.result import SimulationResult

__all__ = [
    "AUTHORS_END_S",
    "authors_columns",
    "comparison",
    "comparison_markdown",
    "deviation_from_authors",
]

#: The time the authors' run ends, s: where exact mode is compared with it.
AUTHORS_END_S = 12.99


def authors_columns(result: SimulationResult) -> dict[str, NDArray[np.float64]]:
    """A vehicle-loop result as the columns of the authors' CSV (``paper_fig4_run.csv``).

    Errors in m and deg (theory §10.2), throttles and tensions in N, angular velocities in rad/s.
    """
    if result.gamma is None or result.U is None or result.omega_r is None:
        raise ValueError("authors_columns needs a run of the vehicle loop (tb.simulate)")
    cols: dict[str, NDArray[np.float64]] = {"t_s": result.t}
    cols.update({f"e{c}_m": result.e_p[:, j] for j, c in enumerate("xyz")})
    cols["theta_deg"] = np.degrees(result.theta)
    cols["gamma1_deg"], cols["gamma2_deg"] = np.degrees(result.gamma).T
    cols["U1_N"], cols["U2_N"] = result.U.T
    for i in range(2):
        cols.update({f"wr{i + 1}{c}": result.omega_r[:, i, j] for j, c in enumerate("xyz")})
    cols["T1_N"], cols["T2_N"] = result.tensions.T
    return cols


def deviation_from_authors(
    result: SimulationResult, authors: Mapping[str, NDArray[np.float64]]
) -> dict[str, Any]:
    """Largest absolute deviation of ``result`` from the authors' run, per column.

    Compared over the samples both have (a run that stopped early is compared up to its end)
    and, per column, over the authors' finite entries (``nan`` marks clipped samples).

    Returns
    -------
    dict
        ``max_abs_deviation`` and ``max_abs_value`` (the authors', for scale) by column,
        ``finite_samples`` by column, and ``samples`` (how many were compared).
    """
    ours = authors_columns(result)
    n = min(len(result.t), len(authors["t_s"]))
    t_gap = float(np.max(np.abs(ours["t_s"][:n] - authors["t_s"][:n]))) if n else 0.0
    if t_gap > 1e-9:
        raise ValueError(
            f"the run's sample times differ from the authors' by up to {t_gap:g} s; compare a "
            "paper-mode run (tb.paper.setup('paper'), Euler step 0.01 s)"
        )
    dev: dict[str, float | None] = {}
    scale: dict[str, float | None] = {}
    finite: dict[str, int] = {}
    for name, theirs in authors.items():
        if name == "t_s" or name not in ours:
            continue
        a = np.asarray(theirs[:n], dtype=float)
        ok = np.isfinite(a)
        finite[name] = int(ok.sum())
        dev[name] = float(np.max(np.abs(ours[name][:n][ok] - a[ok]))) if ok.any() else None
        scale[name] = float(np.max(np.abs(a[ok]))) if ok.any() else None
    return {
        "samples": n,
        "max_abs_deviation": dev,
        "max_abs_value": scale,
        "finite_samples": finite,
    }


def _at(t: NDArray[np.float64], values: NDArray[np.float64], when: float) -> float | None:
    """``values`` at time ``when`` (linear interpolation), or None if the run ended before."""
    if len(t) == 0 or when > t[-1] + 1e-9 or when < t[0]:
        return None
    return float(np.interp(when, t, values))


def comparison(
    results: Mapping[str, SimulationResult], authors: Mapping[str, Any]
) -> dict[str, dict[str, Any]]:
    """Exact vs paper mode (and the authors' run where it has the number), as plain numbers."""
    ta = np.asarray(authors["t_s"], dtype=float)
    ep_a = np.linalg.norm(np.column_stack([authors[c] for c in ("ex_m", "ey_m", "ez_m")]), axis=1)
    tens_a = np.column_stack([authors["T1_N"], authors["T2_N"]])
    rows: dict[str, dict[str, Any]] = {
        "authors": {
            "t_final_s": float(ta[-1]),
            "final_position_error_m": float(ep_a[-1]),
            "position_error_at_12.99_s_m": float(ep_a[-1]),
            "theta_at_12.99_s_deg": float(authors["theta_deg"][-1]),
            "final_theta_deg": float(authors["theta_deg"][-1]),
            "tension_min_N": float(np.nanmin(tens_a)),
            "tension_max_N": float(np.nanmax(tens_a)),
        }
    }
    for label, res in results.items():
        ep = np.linalg.norm(res.e_p, axis=1)
        theta = np.degrees(res.theta)
        rows[label] = {
            "status": res.status.name,
            "t_final_s": float(res.t[-1]),
            "final_position_error_m": float(ep[-1]),
            "position_error_at_12.99_s_m": _at(res.t, ep, AUTHORS_END_S),
            "theta_at_12.99_s_deg": _at(res.t, theta, AUTHORS_END_S),
            "final_theta_deg": float(theta[-1]),
            "tension_min_N": float(res.tensions.min()),
            "tension_max_N": float(res.tensions.max()),
            "min_n_dot_r": None if res.n_dot_r is None else float(res.n_dot_r.min()),
            "max_constraint_drift": float(res.constraint_drift.max()),
            "wall_time_s": float(res.wall_time_s),
        }
    return rows


# --- Markdown ---------------------------------------------------------------------------------


def _fmt(x: Any, spec: str = ".4g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, str):
        return x
    return format(x, spec)


def comparison_markdown(deviation: Mapping[str, Any], rows: Mapping[str, Mapping[str, Any]]) -> str:
    lines = [
        "## Paper mode vs the authors' run",
        "",
        f"Largest absolute deviation over {deviation['samples']} samples "
        "(the authors' finite entries).",
        "",
        "| column | max abs deviation | max abs value (authors) | finite samples |",
        "|---|---:|---:|---:|",
    ]
    for name, dev in deviation["max_abs_deviation"].items():
        lines.append(
            f"| {name} | {_fmt(dev, '.2e')} | {_fmt(deviation['max_abs_value'][name])} "
            f"| {deviation['finite_samples'][name]} |"
        )
    labels = list(rows)
    lines += [
        "",
        "## Exact mode vs paper mode",
        "",
        "| | " + " | ".join(labels) + " |",
        "|---|" + "---:|" * len(labels),
    ]

    def row(title: str, key: str, spec: str = ".4g") -> None:
        lines.append(
            f"| {title} | " + " | ".join(_fmt(rows[c].get(key), spec) for c in labels) + " |"
        )

    row("status", "status")
    row("duration (s)", "t_final_s")
    row("\\|e_p\\| at 12.99 s (m)", "position_error_at_12.99_s_m", ".3g")
    row("final \\|e_p\\| (m)", "final_position_error_m", ".3g")
    row("theta at 12.99 s (deg)", "theta_at_12.99_s_deg")
    row("final theta (deg)", "final_theta_deg")
    lines.append(
        "| tension range (N) | "
        + " | ".join(
            f"{_fmt(rows[c]['tension_min_N'])} to {_fmt(rows[c]['tension_max_N'])}" for c in labels
        )
        + " |"
    )
    row("min n_i . r_i", "min_n_dot_r")
    row("max constraint drift", "max_constraint_drift", ".2g")
    row("wall time (s)", "wall_time_s", ".2f")
    return "\n".join(lines) + "\n"
