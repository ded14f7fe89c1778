"""What a map of a sweep shows: each run's outcome, the rows chosen, the cells of the grid.

Computing only (the drawing is :mod:`tetherbar.viz.maps`): the rows come from the sweep's
``read_rows`` (or any sequence of mappings with the same columns); nothing here simulates or
draws.

A run's outcome (:func:`outcome`):

- ``converged``: the run reached ``t_final`` with the cables taut and the throttle law defined
  throughout, and ended within ``position_tol_m`` and ``theta_tol_deg`` of the reference;
- ``taut, not converged``: reached ``t_final`` inside the domain, but not yet that close;
- ``CABLE_SLACK``: a tension reached zero;
- ``THROTTLE_UNDEFINED``: ``n_i . r_i`` reached zero;
- ``ILL_POSED``: a desired cable (or vehicle) force vanished;
- ``failure``: the integrator failed or the run raised (``ERROR``).

With the certificate's columns (a sweep with ``[simulation] certify = true``), a run's class
(:func:`certificate_class`, docs/certificate.md):

- ``certified at t = 0``: ``V4(0) < level`` at a start inside the domain;
- ``certified after entry``: not at the start, but the run entered ``{V4 < level}``;
- ``taut, never certified``: reached ``t_final`` inside the domain without entering the set;
- ``left the domain``: a tension, the throttle law or a desired force failed (or the run
  failed otherwise).

Rows of a sweep without those columns (or of an older store) have no class (``None``).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "OUTCOMES",
    "POSITION_TOL_M",
    "THETA_TOL_DEG",
    "CERTIFICATE_CLASSES",
    "axis_label",
    "certificate_class",
    "has_certificate",
    "column_name",
    "grid_cells",
    "outcome",
    "select_rows",
]

#: Outcomes in legend order.
OUTCOMES = (
    "converged",
    "taut, not converged",
    "CABLE_SLACK",
    "THROTTLE_UNDEFINED",
    "ILL_POSED",
    "failure",
)
#: Classes of :func:`certificate_class`, in legend order.
CERTIFICATE_CLASSES = (
    "certified at t = 0",
    "certified after entry",
    "taut, never certified",
    "left the domain",
)
#: Default tolerances of "converged": final ``|e_p|`` (m) and final ``theta`` (deg).
POSITION_TOL_M = 0.01
THETA_TOL_DEG = 1.0

Row = Mapping[str, Any]


def outcome(
    row: Row, position_tol_m: float = POSITION_TOL_M, theta_tol_deg: float = THETA_TOL_DEG
) -> str:
    """The outcome of one run (see the module docstring)."""
    status = row.get("status")
    if status == "SUCCESS":
        ep, th = row.get("final_position_error_m"), row.get("final_theta_deg")
        close = ep is not None and th is not None and ep <= position_tol_m and th <= theta_tol_deg
        return "converged" if close else "taut, not converged"
    if status in ("CABLE_SLACK", "THROTTLE_UNDEFINED", "ILL_POSED"):
        return str(status)
    return "failure"


def certificate_class(row: Row) -> str | None:
    """The certificate class of one run (see the module docstring); ``None`` when the row has
    no certificate (a sweep without ``certify = true``, an old store, a run that raised)."""
    certified = row.get("certified")
    if certified is None:
        return None
    if certified:
        return "certified at t = 0"
    if row.get("entry_time_s") is not None:
        return "certified after entry"
    if row.get("status") == "SUCCESS":
        return "taut, never certified"
    return "left the domain"


def has_certificate(rows: Sequence[Row]) -> bool:
    """Whether any row carries the certificate's columns (with a value)."""
    return any(r.get("certified") is not None for r in rows)


def column_name(name: str) -> str:
    """The rows' column of an axis: ``gains.kp`` -> ``gains_kp``."""
    return name.replace(".", "_")


_UNITS = (("_rad_s", "rad/s"), ("_deg", "deg"), ("_m", "m"), ("_N", "N"), ("_s", "s"))


def axis_label(column: str) -> str:
    """An axis label with its unit, from the column's suffix: ``final_theta_deg`` ->
    ``final theta (deg)`` (``tension_min_N``: ``min tension (N)``)."""
    if column in ("k", "gains_k"):
        return "k (1/s^2)"
    if column == "tension_min_N":
        return "min tension (N)"
    for suffix, unit in _UNITS:
        if column.endswith(suffix):
            return f"{column[: -len(suffix)].replace('_', ' ')} ({unit})"
    return column.replace("_", " ")


def select_rows(
    rows: Sequence[Row], x: str, y: str, where: Mapping[str, float] | None
) -> list[Row]:
    """The rows with the other axes at ``where``; ValueError unless each (x, y) is one run."""
    xs, ys = column_name(x), column_name(y)
    if not rows:
        raise ValueError("no rows to draw (has the sweep stored any run yet?)")
    for c in (xs, ys, *(where or {})):
        if column_name(c) not in rows[0]:
            inputs = [k for k in rows[0] if k != "run_id" and k not in _RESULT_NAMES]
            raise ValueError(f"{c!r} is not a column of these rows; axes: {', '.join(inputs)}")
    chosen = [
        r
        for r in rows
        if all(math.isclose(r[column_name(k)], v, rel_tol=1e-12, abs_tol=1e-12)
               for k, v in (where or {}).items())
    ]  # fmt: skip
    seen: Counter[tuple[float, float]] = Counter((r[xs], r[ys]) for r in chosen)
    if seen and max(seen.values()) > 1:
        others = [
            k
            for k in rows[0]
            if k not in ("run_id", xs, ys, *_RESULT_NAMES) and len({r[k] for r in chosen}) > 1
        ]
        raise ValueError(
            f"several runs share each ({x}, {y}): the axes {', '.join(others)} vary too; "
            "fix them with where={...} (tetherbar sweep plot --where AXIS=VALUE)"
        )
    return chosen


_RESULT_NAMES = (
    "status", "t_event_s", "t_final_s", "final_position_error_m", "peak_position_error_m",
    "final_theta_deg", "tension_min_N", "min_T_cl_norm_N", "min_n_dot_r",
    "max_constraint_drift", "wellposedness_slack", "stats_steps", "stats_nfev", "wall_time_s",
    "message",
    "certified", "entry_time_s", "certificate_level",
)  # fmt: skip


def grid_cells(
    rows: Sequence[Row], xs: str, ys: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[tuple[float, float], Row]] | None:
    """Cell edges when the rows fill a rectangular grid in (x, y), else None."""
    xv = np.unique([r[xs] for r in rows])
    yv = np.unique([r[ys] for r in rows])
    if len(xv) * len(yv) != len(rows) or len(xv) < 2 or len(yv) < 2:
        return None

    def edges(v: NDArray[np.float64]) -> NDArray[np.float64]:
        mid = (v[1:] + v[:-1]) / 2
        return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])

    return edges(xv), edges(yv), {(r[xs], r[ys]): r for r in rows}
