"""The numbers that summarise a run: one table of name, unit, meaning and function of a result.

:meth:`tetherbar.SimulationResult.summary` returns them under these names (after the status,
message and mode). A metric whose ``applies`` is false for a result (``gamma`` and
``n_i . r_i`` in the fully actuated loop, ``|T_icl|`` for a controller that does not expose
it) is left out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .result import SimulationResult

__all__ = ["Metric", "METRICS", "metric"]


def _always(res: SimulationResult) -> bool:
    return True


@dataclass(frozen=True)
class Metric:
    """One number of a run's summary.

    Attributes
    ----------
    name : str
        Key in :meth:`~tetherbar.SimulationResult.summary`.
    unit : str
        ``"m"``, ``"deg"``, ``"N"``, ``"s"``, ``"-"``.
    doc : str
        What it is, in one line.
    value : callable
        ``value(result)``: the number (a float, None, or a list of floats per vehicle).
    applies : callable
        ``applies(result)``: whether the result has what the metric needs.
    """

    name: str
    unit: str
    doc: str
    value: Callable[[SimulationResult], Any]
    applies: Callable[[SimulationResult], bool] = _always


def _position_error(res: SimulationResult) -> Any:
    return np.linalg.norm(res.e_p, axis=1)


def _real_time_factor(res: SimulationResult) -> float | None:
    return float(res.t[-1] / res.wall_time_s) if res.wall_time_s else None


def _has_gamma(res: SimulationResult) -> bool:
    return res.gamma is not None and bool(np.isfinite(res.gamma[-1]).all())


def _final_gamma(res: SimulationResult) -> list[float]:
    assert res.gamma is not None
    out: list[float] = np.degrees(res.gamma[-1]).tolist()
    return out


def _min_n_dot_r(res: SimulationResult) -> float:
    assert res.n_dot_r is not None
    return float(res.n_dot_r.min())


#: The table, in the order of the summary.
METRICS: tuple[Metric, ...] = (
    Metric("t_final_s", "s", "time of the last sample", lambda r: float(r.t[-1])),
    Metric("t_event_s", "s", "time the run ended early (None after SUCCESS)",
           lambda r: r.t_event),
    Metric("final_position_error_m", "m", "|p - p*| at the last sample",
           lambda r: float(_position_error(r)[-1])),
    Metric("peak_position_error_m", "m", "largest |p - p*| over the run",
           lambda r: float(_position_error(r).max())),
    Metric("final_theta_deg", "deg", "attitude error arccos(n . n*) at the last sample",
           lambda r: float(np.degrees(r.theta[-1]))),
    Metric("tension_min_N", "N", "smallest cable tension over the run",
           lambda r: float(r.tensions.min())),
    Metric("tension_max_N", "N", "largest cable tension over the run",
           lambda r: float(r.tensions.max())),
    Metric("min_T_cl_norm_N", "N", "smallest |T_icl|: how near the desired cable forces came "
           "to vanishing", lambda r: float(r.T_cl_norm.min()),
           lambda r: bool(np.isfinite(r.T_cl_norm).any())),
    Metric("max_constraint_drift", "-", "largest manifold residual over the run",
           lambda r: float(r.constraint_drift.max())),
    Metric("wall_time_s", "s", "wall-clock time of the run", lambda r: r.wall_time_s),
    Metric("real_time_factor", "-", "simulated seconds per wall-clock second",
           _real_time_factor),
    Metric("final_gamma_deg", "deg", "vehicle attitude errors at the last sample, per vehicle",
           _final_gamma, _has_gamma),
    Metric("min_n_dot_r", "-", "smallest n_i . r_i: how near the throttle law came to its "
           "edge", _min_n_dot_r, lambda r: r.n_dot_r is not None),
)  # fmt: skip


def metric(name: str) -> Metric:
    """The metric called ``name``."""
    for m in METRICS:
        if m.name == name:
            return m
    known = ", ".join(m.name for m in METRICS)
    raise KeyError(f"no run metric {name!r:.80}: expected one of {known}")
