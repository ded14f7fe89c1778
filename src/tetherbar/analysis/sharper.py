"""A sharper taut-cable certificate: a reweighted Lyapunov function of the same cascade
(docs/certificate.md, "A sharper condition").

The certificate of :mod:`.certificate` rests on ``dV4/dt = W4 <= 0``. At its argmins the bar's
term ``V1`` is nearly all of ``V4``, while the heavily weighted cable and thrust terms make up
most of ``V4`` at a typical start. This module weighs the layers of the cascade differently:

    V_ag = (alpha - 1) V1 + (1 - gamma) V2 + gamma V4
         = alpha V1 + (V2 - V1) + gamma (V4 - V2),        alpha >= 1, 0 < gamma <= 1,

so that the cable rates and the thrust directions cost ``gamma / alpha`` of what they cost in
``V4`` (relative to the bar). Along the closed loop (exact mode, cascade throttle), from
Identities 1b, 2 and 4 of theory §5:

    dV_ag/dt = W_ag := (alpha - 1) (W1 - sum_i |T_icl| e_gamma,i . q_i)
                       + (1 - gamma) (W2 + k_Vgamma sum_i e_gamma,i . (omega_i - omega_icl))
                       + gamma W4 .

The cross terms do not cancel; they are bounded instead (docs/certificate.md, the proof):
``W_ag <= 0`` wherever ``rho(t, x1) (alpha - 1)^2 / alpha <= 4 A(gamma)``, with

    rho = sum_i |T_icl|^2 |G_i|^2 / (-W1),   A(gamma) = k_Vgamma k_gamma
          - (1 - gamma)^2 k_Vgamma^2 / (4 gamma k_Vomega k_omega),

``G_i`` the vector with ``q_i = -n_i x G_i``. :func:`certify_weighted` bounds ``rho`` on the
bar's set ``{V1 <= bar_level}`` (IPOPT, multi-start: a numerical estimate of the supremum,
used with a safety factor), takes the largest ``alpha`` the bound allows, and minimises
``V_ag`` on the boundaries of the domain as :func:`.certificate.certify` does for ``V4``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.controller import Controller
from ..params import Gains
from ..state import ZBAR_SIZE, X, check_number, check_vector, z_of
from ..symbolic import cascade as cascade_sym
from ..transforms import to_cascade
from .certificate import (
    ANALYTIC,
    NUMERICAL,
    Certificate,
    boundary_levels,
    check_certifiable,
    search_boundaries,
    time_window,
)

__all__ = [
    "DEFAULT_GAMMA",
    "DEFAULT_BAR_LEVEL",
    "RATIO_MARGIN",
    "WeightedCertificate",
    "certify_weighted",
    "coupling_budget",
    "admissible_alpha",
    "weighted_graph",
    "ratio_graph",
    "ratio_supremum",
]

#: The default weight of the cable-rate and thrust terms relative to ``V4``'s.
DEFAULT_GAMMA = 0.05
#: The default bound on ``V1`` in the certified set (the level of ``V_ag`` is capped at
#: ``alpha`` times it, so that ``rho`` is bounded where it is used).
DEFAULT_BAR_LEVEL = 9.0
#: The supremum of ``rho`` found by IPOPT is multiplied by this before ``alpha`` is chosen:
#: a larger local maximum that no start found is covered up to this factor.
RATIO_MARGIN = 2.0
RATIO = "numerical supremum of rho found by IPOPT, times the safety factor"


def coupling_budget(gains: Gains, gamma: float) -> float:
    """``A(gamma) = k_Vgamma k_gamma - (1 - gamma)^2 k_Vgamma^2 / (4 gamma k_Vomega k_omega)``:
    what is left of the cable-direction damping once it has paid for the step-2/step-3 cross
    term that ``gamma < 1`` leaves (docs/certificate.md)."""
    G = gains
    return G.k_Vgamma * G.k_gamma - (1.0 - gamma) ** 2 * G.k_Vgamma**2 / (
        4.0 * gamma * G.k_Vomega * G.k_omega
    )


def admissible_alpha(gains: Gains, gamma: float, ratio: float) -> float:
    """The largest ``alpha >= 1`` with ``ratio (alpha - 1)^2 / alpha <= 4 A(gamma)``, for
    ``ratio`` an upper bound of ``rho`` (already multiplied by any safety factor); ``1`` when
    ``A(gamma) <= 0``, ``inf`` when ``ratio <= 0``."""
    budget = coupling_budget(gains, gamma)
    if budget <= 0.0:
        return 1.0
    if ratio <= 0.0:
        return math.inf
    K = 4.0 * budget / ratio
    return 1.0 + K / 2.0 + math.sqrt(K + K * K / 4.0)


def weighted_graph(controller: Controller, alpha: float, gamma: float) -> ca.Function:
    """``(t, zbar) -> (V_ag, W_ag, rho, cross_q, cross_w)``: the weighted function, its designed
    derivative along the closed loop (the module docstring), the bar's ratio ``rho``, and the
    two cross terms ``sum_i |T_icl| e_gamma,i . q_i`` and
    ``sum_i e_gamma,i . (omega_i - omega_icl)``."""
    P, G, graphs = controller.params, controller.gains, controller.graphs
    t, zb = ca.SX.sym("t"), ca.SX.sym("zbar", ZBAR_SIZE)
    x = cascade_sym.to_cascade(P, zb[: ZBAR_SIZE - 6])
    ly = graphs.lyapunov(t=t, zbar=zb)
    V, W = ly["V"], ly["W"]
    c = graphs.cascade(t=t, x=x)
    s1 = graphs.step1(t=t, x1=x[X.x1])
    ns, ws = (x[X.n1], x[X.n2]), (x[X.omega1], x[X.omega2])
    cross_q = cross_w = 0.0
    for i in range(2):
        nc, q, w_cl = c["nc"][3 * i : 3 * i + 3], c["q"][3 * i : 3 * i + 3], c["omega_cl"][
            3 * i : 3 * i + 3]  # fmt: skip
        e_gamma = ca.cross(nc, ns[i])
        u = s1["u1"] if i == 0 else s1["u2"]
        cross_q = cross_q + ca.norm_2(u) * ca.dot(e_gamma, q)
        cross_w = cross_w + ca.dot(e_gamma, ws[i] - w_cl)
    V_ag = (alpha - 1.0) * V[0] + (1.0 - gamma) * V[1] + gamma * V[3]
    W_ag = ((alpha - 1.0) * (W[0] - cross_q) + (1.0 - gamma) * (W[1] + G.k_Vgamma * cross_w)
            + gamma * W[3])  # fmt: skip
    return ca.Function(
        "weighted", [t, zb], [V_ag, W_ag, _ratio(controller, t, x[X.x1]), cross_q, cross_w],
        ["t", "zbar"], ["V", "W", "rho", "cross_q", "cross_w"],
    )  # fmt: skip


def _ratio(controller: Controller, t: Any, x1: Any) -> Any:
    """``rho(t, x1) = sum_i |T_icl|^2 |G_i|^2 / (-W1)``, with ``q_i = -n_i x G_i`` (theory §5.1:
    ``G_i = (k_xi/m) dV_xi/dv - (k_theta d_i/J) n x dV_theta/domega``)."""
    P, G = controller.params, controller.gains
    s1 = controller.graphs.step1(t=t, x1=x1)
    n = x1[X.n]
    num = 0.0
    for u, d in ((s1["u1"], P.d1), (s1["u2"], P.d2)):
        Gi = (G.k_xi / P.m) * s1["dVxi_dv"] - (G.k_theta * d / P.J) * ca.cross(n, s1["dVth_dw"])
        num = num + ca.dot(u, u) * ca.dot(Gi, Gi)
    return num / (-s1["W1"])


def ratio_graph(controller: Controller) -> ca.Function:
    """``(t, x1) -> (rho, V1)`` on the bar's cascade coordinates."""
    t, x1 = ca.SX.sym("t"), ca.SX.sym("x1", 12)
    V1 = controller.graphs.step1(t=t, x1=x1)["V1"]
    return ca.Function("rho", [t, x1], [_ratio(controller, t, x1), V1], ["t", "x1"],
                       ["rho", "V1"])  # fmt: skip


#: ``V1`` is kept above this in the search of ``rho`` (``rho`` is 0/0 where ``W1 = 0``; its
#: limit there is a ratio of quadratic forms, approached from above this floor).
V1_FLOOR = 1e-9


def ratio_supremum(
    controller: Controller,
    bar_level: float,
    window: tuple[float, float],
    starts: int,
    rng: np.random.Generator,
    *,
    max_iter: int = 1000,
) -> tuple[float, float, NDArray[np.float64]]:
    """The largest ``rho`` IPOPT finds on ``{(t, x1): V1 <= bar_level}``, ``t`` in
    ``window``, from ``starts`` seeded starts (at least 4): ``(rho, t, x1)``. A numerical
    estimate from below of the supremum."""
    P = controller.params
    w = ca.SX.sym("w", 13)
    t, x1 = w[0], w[1:13]
    rho_V1 = ratio_graph(controller)(t, x1)
    n, om = x1[X.n], x1[X.omega]
    g = ca.vertcat(ca.dot(n, n) - 1.0, ca.dot(n, om), rho_V1[1])
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": 1e-10}  # fmt: skip
    solver = ca.nlpsol("rho_sup", "ipopt", {"x": w, "f": -rho_V1[0], "g": g}, opts)
    evaluate = ratio_graph(controller)
    lbx, ubx = np.r_[window[0], np.full(12, -np.inf)], np.r_[window[1], np.full(12, np.inf)]
    best: tuple[float, float, NDArray[np.float64]] = (0.0, window[0], np.zeros(12))
    for k in range(max(4, starts)):
        tk = float(rng.uniform(*window))
        x_star = np.asarray(to_cascade(P, z_of(controller.equilibrium(tk))), dtype=float).ravel()
        x0 = x_star[:12] + [0.01, 0.1, 0.3, 1.0][k % 4] * rng.standard_normal(12)
        nn = x0[X.n] / np.linalg.norm(x0[X.n])
        x0[X.n] = nn
        x0[X.omega] = x0[X.omega] - nn * (nn @ x0[X.omega])
        sol = solver(x0=np.r_[tk, x0], lbx=lbx, ubx=ubx, lbg=[0.0, 0.0, V1_FLOOR],
                     ubg=[0.0, 0.0, bar_level])  # fmt: skip
        if not solver.stats()["success"]:
            continue
        wk = np.asarray(sol["x"], dtype=float).ravel()
        wk[0] = min(max(wk[0], window[0]), window[1])
        rho, v1 = (float(v) for v in evaluate(wk[0], wk[1:]))
        if math.isfinite(rho) and v1 <= bar_level * (1 + 1e-6) and rho > best[0]:
            best = (rho, float(wk[0]), wk[1:])
    return best


@dataclass(frozen=True)
class WeightedCertificate(Certificate):
    """The certificate of ``V_ag = (alpha - 1) V1 + (1 - gamma) V2 + gamma V4``.

    Everything of :class:`.certificate.Certificate`, with :meth:`value` ``V_ag`` instead of
    ``V4``, the minima and argmins of ``V_ag``, and a fourth level ``"bar"``:
    ``alpha * bar_level``, below which ``V1 <= bar_level`` and the bound on ``rho`` holds.

    Attributes
    ----------
    alpha, gamma : float
        The weights.
    bar_level : float
        The bound on ``V1`` on which ``rho`` was bounded.
    ratio_found : float
        The largest ``rho`` IPOPT found on ``{V1 <= bar_level}``.
    ratio_margin : float
        The safety factor: ``alpha`` is chosen for ``ratio_found * ratio_margin``.
    ratio_argmax : tuple
        ``(t, x1)`` where ``ratio_found`` is reached.
    """

    alpha: float
    gamma: float
    bar_level: float
    ratio_found: float
    ratio_margin: float
    ratio_argmax: tuple[float, NDArray[np.float64]]

    def value(self, t: float, zbar: ArrayLike) -> float:
        """``V_ag(t, zbar)``."""
        zb = check_vector("zbar", zbar, ZBAR_SIZE)
        V = np.asarray(self.controller.graphs.lyapunov(float(t), zb)[0], dtype=float).ravel()
        return weighted_value(V, self.alpha, self.gamma)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready numbers: those of :meth:`Certificate.to_dict` and the weights."""
        out = super().to_dict()
        out.update(
            function="(alpha - 1) V1 + (1 - gamma) V2 + gamma V4", alpha=self.alpha,
            gamma=self.gamma, bar_level=self.bar_level, ratio_found=self.ratio_found,
            ratio_margin=self.ratio_margin,
            ratio_argmax={"t": self.ratio_argmax[0], "x1": self.ratio_argmax[1].tolist()},
        )  # fmt: skip
        return out


def weighted_value(V: ArrayLike, alpha: float, gamma: float) -> float:
    """``(alpha - 1) V1 + (1 - gamma) V2 + gamma V4`` from ``V = (V1, V2, V3, V4)``."""
    v = np.asarray(V, dtype=float).ravel()
    return float((alpha - 1.0) * v[0] + (1.0 - gamma) * v[1] + gamma * v[3])


def certify_weighted(
    controller: Controller,
    gamma: float = DEFAULT_GAMMA,
    bar_level: float = DEFAULT_BAR_LEVEL,
    seed: int = 0,
    horizon: float | None = None,
    starts: int = 8,
    *,
    ratio_margin: float = RATIO_MARGIN,
    max_iter: int = 3000,
) -> WeightedCertificate:
    """The certificate of the weighted function ``V_ag`` (docs/certificate.md).

    Parameters
    ----------
    controller : Controller
        As for :func:`.certificate.certify`: exact mode, cascade throttle, both backstepping
        terms.
    gamma : float
        In (0, 1]: the weight of the cable-rate and thrust terms relative to ``V4``'s.
    bar_level : float
        > 0: the bound on ``V1`` on which ``rho`` is bounded.
    seed, horizon, starts, max_iter
        As for :func:`.certificate.certify`; ``starts`` also seeds the search of ``rho``
        (``4 * starts`` starts there).
    ratio_margin : float
        >= 1: the safety factor on the supremum of ``rho`` found.

    Returns
    -------
    WeightedCertificate
        With ``alpha`` the largest weight the bound on ``rho`` admits (``1`` and ``gamma = 1``
        give ``V4``'s certificate, but with the cap ``"bar"``).

    Raises
    ------
    ValueError
        The controller cannot be certified (as for :func:`.certificate.certify`), or
        ``gamma``, ``bar_level`` or ``ratio_margin`` is out of range (TypeError: not a
        number).
    """
    check_certifiable(controller, starts, seed)
    gamma = check_number("gamma", gamma, maximum=1.0)
    bar_level = check_number("bar_level", bar_level)
    ratio_margin = check_number("ratio_margin", ratio_margin, minimum=1.0, inclusive=True)
    window, periodic = time_window(controller, horizon)
    rng = np.random.default_rng(seed)
    rho, t_rho, x1_rho = ratio_supremum(controller, bar_level, window, 4 * starts, rng)
    alpha = admissible_alpha(controller.gains, gamma, rho * ratio_margin)
    if not math.isfinite(alpha):
        raise ValueError(f"no positive rho found on V1 <= bar_level = {bar_level!r}: raise starts")
    found = search_boundaries(controller, window, starts, rng, (alpha, gamma), max_iter=max_iter)
    levels, argmins = boundary_levels(controller, found)
    levels["bar"] = alpha * bar_level
    argmins["bar"] = None
    labels = {"slack": ANALYTIC, "throttle": NUMERICAL, "force": NUMERICAL, "bar": RATIO}
    return WeightedCertificate(
        level=min(levels.values()), levels=levels, labels=labels, argmins=argmins,
        minima=tuple(found), time_window=window, periodic=periodic, starts=starts, seed=seed,
        controller=controller, alpha=alpha, gamma=gamma, bar_level=bar_level,
        ratio_found=rho, ratio_margin=ratio_margin, ratio_argmax=(t_rho, x1_rho),
    )  # fmt: skip
