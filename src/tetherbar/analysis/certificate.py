"""A Lyapunov sublevel-set certificate of taut cables (docs/certificate.md; theory §5-§7).

In exact mode ``dV4/dt = W4 <= 0`` (theory §5.5, Identity 4), so a run that starts with
``V4 < c`` stays in ``{V4 < c}`` while it is defined. If no state of that set is on a boundary
of the domain (theory §6.4) the run never leaves the domain. :func:`certify` computes, for
each boundary, a level below which ``{V4 < c}`` holds no boundary state:

- ``"slack"``: a commanded tension ``n_i . T_icl = |T_icl| n_i . nc_i`` vanishes. Then
  ``1 - n_i . nc_i >= 1`` and ``V4 >= k_Vgamma``: analytic.
- ``"throttle"``: ``n_i . r_i = 0``. ``V4`` minimised with IPOPT over admissible states and
  reference times on that boundary, multi-start: a numerical upper estimate of the infimum.
- ``"force"``: ``T_icl = 0`` (then ``V4 >= V1``: ``V1`` is minimised over that set) or
  ``ucl_i = 0`` (then ``V4 >= V3``: ``V3`` is minimised): numerical as well.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.controller import DOMAIN_TOLERANCE, Controller
from ..state import ZBAR_SIZE, X, check_number, check_vector
from ..symbolic import cascade as cascade_sym
from ..transforms import to_cascade

__all__ = [
    "Certificate",
    "LocalMinimum",
    "boundary_levels",
    "certify",
    "check_certifiable",
    "search_boundaries",
    "time_window",
    "BOUNDARIES",
    "TERMS",
]

#: The boundaries of the domain, in the order of :attr:`Certificate.levels`.
BOUNDARIES = ("slack", "throttle", "force")
ANALYTIC = "analytic"
NUMERICAL = "numerical upper estimate of the infimum"
#: On the throttle boundary the desired forces are kept above this norm, N, so that V4 is
#: defined; the force boundary is treated on its own.
FORCE_FLOOR = 1e-3
#: Two local minima of one kind are the same if their values agree to this relative tolerance
#: (a symmetric reference, such as the circle, gives one minimum at every reference time).
SAME_VALUE = 1e-6
#: The terms of V4 (theory §5): V1, V2 - V1, V3 - V2, V4 - V3.
TERMS = ("bar", "cable directions", "cable rates", "thrust directions")


@dataclass(frozen=True)
class LocalMinimum:
    """One local minimum found on a boundary.

    Attributes
    ----------
    boundary : str
        ``"throttle"`` or ``"force"``.
    kind : str
        What vanishes: ``"n1.r1"``, ``"n2.r2"``, ``"T1cl"``, ``"T2cl"``, ``"ucl1"``, ``"ucl2"``.
    value : float
        The minimised function there (``V4``; ``V1`` for ``T_icl``, ``V3`` for ``ucl_i``).
    V4 : float
        ``V4`` at the state (``nan`` where it is undefined, on the force boundary).
    t : float
        Reference time, s.
    zbar : ndarray, shape (30,)
    terms : dict
        The terms of ``V4`` there, by name (:data:`TERMS`): those of the minimised function
        only (``"bar"`` for ``T_icl``; all but ``"thrust directions"`` for ``ucl_i``).
    """

    boundary: str
    kind: str
    value: float
    V4: float
    t: float
    zbar: NDArray[np.float64]
    terms: Mapping[str, float] = field(default_factory=dict)

    @property
    def dominant(self) -> str:
        """The name of the largest term of the minimised function at this minimum."""
        return max(self.terms, key=lambda k: self.terms[k])

    @property
    def shares(self) -> dict[str, float]:
        """Each term's share of the minimised function at this minimum (they sum to 1)."""
        total = sum(self.terms.values())
        return {k: (v / total if total > 0 else math.nan) for k, v in self.terms.items()}


@dataclass(frozen=True)
class Certificate:
    """The levels of the sublevel-set certificate of one exact-mode controller.

    Attributes
    ----------
    level : float
        The minimum of :attr:`levels`: a state of the domain with ``V4 < level`` is certified.
    levels : dict
        ``{"slack", "throttle", "force"} -> level``.
    labels : dict
        For each boundary, ``"analytic"`` or ``"numerical upper estimate of the infimum"``.
    argmins : dict
        ``boundary -> (t, zbar)`` of the best minimum (``None`` for ``"slack"``, analytic);
        :attr:`argmin_shares` gives the share of each term of ``V4`` there.
    minima : tuple of LocalMinimum
        Every distinct local minimum found, best first.
    time_window : tuple of float
        The reference times searched, s: one period, or ``[0, horizon]``.
    periodic : bool
        Whether the window is one period of a periodic reference (then the level holds for all
        times); otherwise it holds only on ``[0, horizon]``.
    starts : int
        Starts per boundary problem; ``seed`` the seed of their generator.
    """

    level: float
    levels: Mapping[str, float]
    labels: Mapping[str, str]
    argmins: Mapping[str, tuple[float, NDArray[np.float64]] | None]
    minima: tuple[LocalMinimum, ...]
    time_window: tuple[float, float]
    periodic: bool
    starts: int
    seed: int
    controller: Controller = field(repr=False, compare=False)

    def best(self, boundary: str) -> LocalMinimum | None:
        """The lowest local minimum found on ``boundary`` (``None``: none, or ``"slack"``)."""
        return next((m for m in self.minima if m.boundary == boundary), None)

    @property
    def argmin_shares(self) -> dict[str, dict[str, float] | None]:
        """For each boundary, the share of each term of ``V4`` at its argmin (:data:`TERMS`;
        ``None`` for ``"slack"``, analytic): which term dominates where the set is widest."""
        out: dict[str, dict[str, float] | None] = {}
        for b in self.levels:
            m = self.best(b)
            out[b] = None if m is None else m.shares
        return out

    def value(self, t: float, zbar: ArrayLike) -> float:
        """``V4(t, zbar)`` of the certificate's controller."""
        zb = check_vector("zbar", zbar, ZBAR_SIZE)
        return float(np.asarray(self.controller.graphs.lyapunov(float(t), zb)[0])[3, 0])

    def in_domain(self, t: float, zbar: ArrayLike) -> bool:
        """Whether ``zbar`` is inside the law's domain (theory §6.4) with taut commanded
        tensions."""
        zb = check_vector("zbar", zbar, ZBAR_SIZE)
        d = self.controller.diagnostics(float(t), zb)
        margins = np.concatenate([d["T_cl_norm"], np.linalg.norm(d["ucl"].reshape(2, 3), axis=1)])
        return bool(
            d["n_dot_r"].min() > 0.0 and margins.min() > DOMAIN_TOLERANCE and d["T_cmd"].min() > 0
        )

    def certifies(self, t: float, zbar: ArrayLike) -> bool:
        """``V4(t, zbar) < level`` at a state inside the domain: the run from it stays in the
        domain for all time (for a periodic reference; on the window otherwise)."""
        v = self.value(t, zbar)
        return bool(math.isfinite(v) and v < self.level and self.in_domain(t, zbar))

    def entry_time(self, result: Any) -> float | None:
        """The first sample time of a simulated run at which it is certified (``None``:
        never); from then on the run stays in the domain."""
        for t, zb in zip(result.t, result.state, strict=True):
            if self.certifies(float(t), zb):
                return float(t)
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready numbers: levels, labels, argmins and every local minimum."""

        def arg(a: tuple[float, NDArray[np.float64]] | None) -> Any:
            return None if a is None else {"t": a[0], "zbar": a[1].tolist()}

        return {
            "level": self.level,
            "levels": dict(self.levels),
            "labels": dict(self.labels),
            "argmins": {k: arg(a) for k, a in self.argmins.items()},
            "argmin_shares": self.argmin_shares,
            "minima": [
                {
                    "boundary": m.boundary,
                    "kind": m.kind,
                    "value": m.value,
                    "V4": m.V4,
                    "t": m.t,
                    "terms": dict(m.terms),
                    "shares": m.shares,
                    "zbar": m.zbar.tolist(),
                }
                for m in self.minima
            ],  # fmt: skip
            "time_window_s": list(self.time_window),
            "periodic": self.periodic,
            "starts": self.starts,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class _Problem:
    kind: str
    boundary: str
    solver: Any
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    size: int


def _manifold(x: Any) -> list[Any]:
    """Unit ``n``, ``n_i`` and ``omega . n = 0``, ``omega_i . n_i = 0`` of cascade coordinates."""
    n, om = x[X.n], x[X.omega]
    out = [ca.dot(n, n) - 1.0, ca.dot(n, om)]
    if x.numel() > 12:
        for ni, wi in ((X.n1, X.omega1), (X.n2, X.omega2)):
            out += [ca.dot(x[ni], x[ni]) - 1.0, ca.dot(x[ni], x[wi])]
    return out


def _problems(
    ctrl: Controller, max_iter: int, weights: tuple[float, float] = (1.0, 1.0)
) -> list[_Problem]:
    """The six boundary problems. With ``weights = (alpha, gamma)`` the objective is the weighted
    function ``(alpha - 1) V1 + (1 - gamma) V2 + gamma V4`` (:mod:`.sharper`) on the throttle
    boundary, and the lower bound of it that is defined on the force boundary: ``alpha V1``
    where ``T_icl = 0``, ``V3`` in place of ``V4`` where ``ucl_i = 0``. ``(1, 1)``: ``V4``,
    ``V1`` and ``V3``."""
    P, graphs = ctrl.params, ctrl.graphs
    a, g_ = weights
    opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": 1e-9}  # fmt: skip
    w = ca.SX.sym("w", 31)  # (t, x (24), r1, r2)
    t, x, r1, r2 = w[0], w[1:25], w[25:28], w[28:31]
    zb = ca.vertcat(cascade_sym.from_cascade(P, x), r1, r2)
    V = graphs.lyapunov(t, zb)[0]
    f4 = _combine(a, g_, V[0], V[1], V[3])
    margins = graphs.vehicle(t, zb)[2]
    man = _manifold(x) + [ca.dot(r1, r1) - 1.0, ca.dot(r2, r2) - 1.0]
    problems = []
    for i in range(2):
        g = ca.vertcat(*man, margins[0], margins[1], margins[2:6])
        lb = np.r_[np.zeros(8), 0.0, 0.0, np.full(4, FORCE_FLOOR)]
        ub = np.r_[np.zeros(8), np.inf, np.inf, np.full(4, np.inf)]
        ub[8 + i] = 0.0
        solver = ca.nlpsol(f"throttle{i + 1}", "ipopt", {"x": w, "f": f4, "g": g}, opts)
        problems.append(_Problem(f"n{i + 1}.r{i + 1}", "throttle", solver, lb, ub, 31))
    # T_icl = 0: V4 >= V1(t, x1), so V1 is minimised on (t, x1)
    w1 = ca.SX.sym("w1", 13)
    s1 = graphs.step1(w1[0], w1[1:13])
    for i in range(2):
        g = ca.vertcat(*_manifold(w1[1:13]), s1[i])
        solver = ca.nlpsol(f"force{i + 1}", "ipopt", {"x": w1, "f": a * s1[2], "g": g}, opts)
        problems.append(_Problem(f"T{i + 1}cl", "force", solver, np.zeros(5), np.zeros(5), 13))
    # ucl_i = 0: V4 >= V3(t, z), minimised on (t, x)
    w3 = ca.SX.sym("w3", 25)
    z3 = cascade_sym.from_cascade(P, w3[1:25])
    ucl = graphs.ucl(w3[0], z3)
    V123 = graphs.cascade(w3[0], w3[1:25])[6]
    f3 = _combine(a, g_, V123[0], V123[1], V123[2])
    T_norm = graphs.ucl_checked(w3[0], z3)[1]
    for i in range(2):
        g = ca.vertcat(*_manifold(w3[1:25]), ucl[3 * i : 3 * i + 3], T_norm)
        lb = np.r_[np.zeros(9), np.full(2, FORCE_FLOOR)]
        ub = np.r_[np.zeros(9), np.full(2, np.inf)]
        solver = ca.nlpsol(f"vehicle_force{i + 1}", "ipopt", {"x": w3, "f": f3, "g": g}, opts)
        problems.append(_Problem(f"ucl{i + 1}", "force", solver, lb, ub, 25))
    return problems


def _combine(alpha: float, gamma: float, v1: Any, v2: Any, v_last: Any) -> Any:
    """``(alpha - 1) v1 + (1 - gamma) v2 + gamma v_last``; ``v_last`` itself for ``(1, 1)``."""
    if alpha == 1.0 and gamma == 1.0:
        return v_last
    return (alpha - 1.0) * v1 + (1.0 - gamma) * v2 + gamma * v_last


def _start(
    ctrl: Controller, rng: np.random.Generator, window: tuple[float, float], kind: str
) -> NDArray[np.float64]:
    """A start near the equilibrium at a random time, perturbed at a random scale."""
    t = float(rng.uniform(*window))
    zs = ctrl.equilibrium(t)
    x = np.asarray(to_cascade(ctrl.params, zs[:24]), dtype=float).ravel()
    scale = float(rng.choice([0.05, 0.2, 0.5, 1.0]))
    x = x + scale * rng.standard_normal(24)
    r = zs[24:].reshape(2, 3) + scale * rng.standard_normal((2, 3))
    if kind.startswith("n"):  # start on the throttle boundary: r_i in the plane normal to n_i
        i = int(kind[1]) - 1
        ni = x[X.n1] if i == 0 else x[X.n2]
        ni = ni / np.linalg.norm(ni)
        r[i] = r[i] - ni * (ni @ r[i])
    r = r / np.linalg.norm(r, axis=1)[:, None]
    if kind.startswith("T"):
        return np.r_[t, x[:12]]
    if kind.startswith("u"):
        return np.r_[t, x]
    return np.r_[t, x, r.ravel()]


def _zbar(ctrl: Controller, kind: str, w: NDArray[np.float64]) -> NDArray[np.float64]:
    from ..transforms import from_cascade

    if kind.startswith("T"):  # cables along the (vanishing) desired forces do not matter: V1
        x = np.r_[w[1:13], 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, np.zeros(6)]
        return np.r_[np.asarray(from_cascade(ctrl.params, x)).ravel(), 0, 0, 1, 0, 0, 1]
    z = np.asarray(from_cascade(ctrl.params, w[1:25])).ravel()
    if kind.startswith("u"):
        return np.r_[z, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]
    return np.r_[z, w[25:31]]


def certify(
    controller: Controller,
    seed: int = 0,
    horizon: float | None = None,
    starts: int = 8,
    *,
    max_iter: int = 3000,
) -> Certificate:
    """The sublevel-set certificate of an exact-mode controller (docs/certificate.md).

    Parameters
    ----------
    controller : Controller
        In exact mode with the cascade-preserving throttle and both backstepping terms (the
        identity ``dV4/dt = W4`` the certificate rests on holds only then).
    seed : int
        Seed of the multi-start generator.
    horizon : float, optional
        s, > 0: the reference times searched are ``[0, horizon]``. Required when the reference
        has no ``period``; ignored (one period is searched) when it has one.
    starts : int
        IPOPT starts per boundary problem (there are six: two throttles, two desired cable
        forces, two desired vehicle forces).
    max_iter : int
        IPOPT's iteration limit per start.

    Returns
    -------
    Certificate

    Raises
    ------
    ValueError
        The controller is not in exact mode with the cascade throttle and both backstepping
        terms, ``horizon`` is missing or not positive, or ``starts`` is below 1.
    """
    check_certifiable(controller, starts, seed)
    window, periodic = time_window(controller, horizon)
    rng = np.random.default_rng(seed)
    found = search_boundaries(controller, window, starts, rng, max_iter=max_iter)
    levels, argmins = boundary_levels(controller, found)
    labels = {"slack": ANALYTIC, "throttle": NUMERICAL, "force": NUMERICAL}
    return Certificate(
        level=min(levels.values()), levels=levels, labels=labels, argmins=argmins,
        minima=tuple(found), time_window=window, periodic=periodic, starts=starts, seed=seed,
        controller=controller,
    )  # fmt: skip


def check_certifiable(controller: Any, starts: Any, seed: Any) -> None:
    """ValueError (TypeError for a non-controller) unless ``controller`` is in exact mode with
    the cascade throttle and both backstepping terms, ``starts >= 1`` and ``seed`` an integer."""
    if not isinstance(controller, Controller):
        raise TypeError(
            f"controller must be a tetherbar.Controller, got {type(controller).__name__}"
        )
    if controller.mode != "exact":
        raise ValueError(
            f"controller.mode must be 'exact' for a certificate (dV4/dt = W4 holds only there), "
            f"got {controller.mode!r}"
        )
    if controller.throttle != "cascade" or not (
        controller.backstepping_q and controller.backstepping_zeta
    ):
        raise ValueError(
            "controller must use throttle='cascade', backstepping_q=True and "
            f"backstepping_zeta=True for a certificate, got throttle={controller.throttle!r}, "
            f"backstepping_q={controller.backstepping_q}, "
            f"backstepping_zeta={controller.backstepping_zeta}"
        )
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise ValueError(f"starts must be an integer >= 1, got {starts!r}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ValueError(f"seed must be an integer, got {seed!r}")


def time_window(controller: Controller, horizon: float | None) -> tuple[tuple[float, float], bool]:
    """The reference times to search, and whether they are one period of the reference."""
    period = controller.reference.period
    if period is not None:
        return (0.0, float(period)), True
    if horizon is None:
        raise ValueError(
            f"horizon is required: the reference {controller.reference.name!r} is not "
            "periodic, so the certificate holds only on [0, horizon] s"
        )
    return (0.0, float(check_number("horizon", horizon))), False


def boundary_levels(
    controller: Controller, found: list[LocalMinimum]
) -> tuple[dict[str, float], dict[str, tuple[float, NDArray[np.float64]] | None]]:
    """The level of each boundary of :data:`BOUNDARIES` and where it is reached: the slack
    boundary's ``k_Vgamma`` (analytic, no point), the throttle's and the force's the best of
    ``found`` (:func:`search_boundaries`, best first), ``inf`` and no point if none was found."""
    levels: dict[str, float] = {"slack": float(controller.gains.k_Vgamma)}
    argmins: dict[str, tuple[float, NDArray[np.float64]] | None] = {"slack": None}
    for b in ("throttle", "force"):
        best = next((m for m in found if m.boundary == b), None)
        levels[b] = math.inf if best is None else best.value
        argmins[b] = None if best is None else (best.t, best.zbar)
    return levels, argmins


def search_boundaries(
    controller: Controller,
    window: tuple[float, float],
    starts: int,
    rng: np.random.Generator,
    weights: tuple[float, float] = (1.0, 1.0),
    *,
    max_iter: int = 3000,
) -> list[LocalMinimum]:
    """Every distinct local minimum found on the throttle and force boundaries, best first.

    ``starts`` seeded IPOPT starts per problem, reference times in ``window``. The objective is
    ``V4`` (``V1``, ``V3`` on the force boundary) for ``weights = (1, 1)``, and the weighted
    function of :mod:`tetherbar.analysis.sharper` otherwise; the minima's terms are those of
    the minimised function (``alpha V1``, the cable directions, ``gamma`` times the cable rates
    and the thrust directions).
    """
    alpha, gamma = weights
    scale = np.array([alpha, 1.0, gamma, gamma])
    found: list[LocalMinimum] = []
    for prob in _problems(controller, max_iter, weights):
        n = prob.size
        lbx, ubx = np.full(n, -np.inf), np.full(n, np.inf)
        lbx[0], ubx[0] = window
        for _ in range(starts):
            w0 = _start(controller, rng, window, prob.kind)
            sol = prob.solver(x0=w0, lbx=lbx, ubx=ubx, lbg=prob.lbg, ubg=prob.ubg)
            if not prob.solver.stats()["success"]:
                continue
            w = np.asarray(sol["x"], dtype=float).ravel()
            w[0] = min(max(w[0], window[0]), window[1])  # IPOPT may overstep a bound by 1e-8
            zb = _zbar(controller, prob.kind, w)
            V = np.asarray(controller.graphs.lyapunov(w[0], zb)[0], dtype=float).ravel()
            count = {"n": 4, "u": 3, "T": 1}[prob.kind[0]]
            parts = (scale * np.diff(np.r_[0.0, V]))[:count]
            terms = dict(zip(TERMS[:count], parts.tolist(), strict=True))
            v4 = float(V[3]) if count == 4 else math.nan
            m = LocalMinimum(prob.boundary, prob.kind, float(sol["f"]), v4, float(w[0]), zb, terms)
            if not any(_same(m, o) for o in found):
                found.append(m)
    found.sort(key=lambda m: m.value)
    return found


def _same(a: LocalMinimum, b: LocalMinimum) -> bool:
    return a.kind == b.kind and abs(a.value - b.value) <= SAME_VALUE * max(1.0, abs(b.value))
