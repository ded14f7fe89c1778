"""The well-posedness condition of step 1 (theory §7, companion eq. 32).

``abar + J (taubar + |k|)/(m min|d_i|) < g`` keeps the desired cable forces away from zero,
with ``abar`` bounding ``|a_cl|`` and ``taubar`` bounding ``|tau_cl|``. Two bookkeepings:

- the authors' (their figure, ``4.449282090735885`` for the paper's case):
  ``abar = sup|p*''| + kp sp + kv sv`` and
  ``taubar = sup(|n* x n*''| + |n* x n*'|^2/2) + kp_n + kd_n sd``;
- the rigorous one: the componentwise saturation gives ``|a_cl - p*''| <= sqrt(3)(kp sp +
  kv sv)``, and the attitude law's terms are bounded by ``sup|n* x n*''| + kp_n + kd_n``. The
  feed-forward ``(n . omega_d)(n x omega)`` is not bounded in ``omega``: the condition is
  bookkeeping, not a guarantee, and every run also monitors ``min_i |T_icl|``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..params import Gains, SystemParams
from ..reference import PoseReference

__all__ = ["WellPosedness", "well_posedness"]


@dataclass(frozen=True)
class WellPosedness:
    """Both slacks of the well-posedness condition and the bounds behind them (SI units).

    A positive slack (m/s^2) is the margin left to gravity; a negative one says the desired
    cable forces may vanish.
    """

    authors_slack: float
    rigorous_slack: float
    sup_p_ref_ddot: float
    sup_tau_ref_authors: float
    sup_tau_ref: float
    abar_authors: float
    taubar_authors: float
    abar: float
    taubar: float
    horizon_s: float
    samples: int

    @property
    def ok(self) -> bool:
        """True when the rigorous slack is positive."""
        return self.rigorous_slack > 0.0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def table(self) -> str:
        """A plain-text table of both bookkeepings."""
        rows = [
            ("", "authors", "rigorous"),
            ("abar (m/s^2)", f"{self.abar_authors:.6g}", f"{self.abar:.6g}"),
            ("taubar (rad/s^2)", f"{self.taubar_authors:.6g}", f"{self.taubar:.6g}"),
            ("slack (m/s^2)", f"{self.authors_slack:.15g}", f"{self.rigorous_slack:.15g}"),
        ]
        widths = [max(len(r[i]) for r in rows) for i in range(3)]
        return "\n".join(
            "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows
        )


def well_posedness(
    params: SystemParams,
    gains: Gains,
    reference: PoseReference,
    *,
    horizon: float = 30.0,
    samples: int = 3001,
) -> WellPosedness:
    """The well-posedness report of theory §7.2-§7.3 for any gains and reference.

    The suprema over the reference are taken on ``samples`` uniform times in ``[0, horizon]``
    (exact for the shipped periodic and constant references once the grid covers a period).

    Examples
    --------
    >>> import tetherbar as tb
    >>> p = tb.SystemParams.paper()
    >>> ref = tb.reference.Circle(rate=tb.paper.AUTHORS_RATE)
    >>> round(well_posedness(p, tb.Gains.paper(p), ref).authors_slack, 12)
    4.449282090736
    """
    if not (math.isfinite(horizon) and horizon >= 0):
        raise ValueError(f"horizon must be a finite number of seconds >= 0, got {horizon!r}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples!r}")
    sup_a = sup_tau = sup_tau_auth = 0.0
    for t in np.linspace(0.0, horizon, samples):
        d = reference.evaluate(float(t), order=2)
        n, n_dot, n_ddot = d["n"]
        sup_a = max(sup_a, float(np.linalg.norm(d["p"][2])))
        tau = float(np.linalg.norm(np.cross(n, n_ddot)))
        sup_tau = max(sup_tau, tau)
        sup_tau_auth = max(sup_tau_auth, tau + float(np.linalg.norm(np.cross(n, n_dot))) ** 2 / 2)
    G = gains
    d_min = min(abs(params.d1), abs(params.d2))
    lever = params.J / (params.m * d_min) if d_min > 0 else math.inf
    abar_auth = sup_a + G.kp * G.sp + G.kv * G.sv
    taubar_auth = sup_tau_auth + G.kp_n + G.kd_n * G.sd
    abar = sup_a + math.sqrt(3.0) * (G.kp * G.sp + G.kv * G.sv)
    taubar = sup_tau + G.kp_n + G.kd_n
    return WellPosedness(
        authors_slack=params.g - (abar_auth + lever * (taubar_auth + abs(G.k))),
        rigorous_slack=params.g - (abar + lever * (taubar + abs(G.k))),
        sup_p_ref_ddot=sup_a,
        sup_tau_ref_authors=sup_tau_auth,
        sup_tau_ref=sup_tau,
        abar_authors=abar_auth,
        taubar_authors=taubar_auth,
        abar=abar,
        taubar=taubar,
        horizon_s=float(horizon),
        samples=int(samples),
    )
