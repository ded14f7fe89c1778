"""The slack-cable hybrid model: cables that go slack and snap taut again.

While taut, a cable is the rigid constraint of the model; when its tension reaches zero it goes
slack, and its vehicle and the bar's end fly freely of it (the other cable may still hold). A
slack cable becomes taut again when its length reaches ``l_i`` while the ends move apart: an
inelastic impact along the cable, by impulses ``Lambda >= 0`` on every taut cable that stop the
ends separating, ``M_T Lambda = m w`` (``w_j`` the separation speeds; the same matrix that maps
tensions to relative accelerations maps impulses to relative velocity changes, theory §2).
Energy is conserved in free flight (up to the inputs' work) and lost only at re-tension.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.integrate import DOP853

from ..control.controller import Controller
from ..params import SystemParams
from ..state import Z_SIZE, ZBAR, ZBAR_SIZE, Z, pair, vehicle_positions
from ..symbolic.backend import FastFunction
from ..symbolic.dynamics import cable_offsets as _cable_offsets
from ..symbolic.dynamics import energy as _energy
from ..symbolic.dynamics import project as _project
from ..symbolic.dynamics import tension_matrix as _tension_matrix
from ..symbolic.dynamics import tensions as _tensions
from ..symbolic.dynamics import vector_field as _vector_field
from ..symbolic.geometry import cross, norm
from .events import (
    Budget,
    NonFiniteTime,
    Probe,
    Watch,
    all_finite,
    crossing_time,
    domain_message,
    failure,
    first_non_finite_time,
    quiet,
    vehicle_stages,
)
from .loops import closed_loop, sample_outputs
from .margins import CONTROLLER_MARGINS, MARGIN_STATUS, N_POINT_MASS, THRESHOLDS
from .protocol import cached, graph
from .result import Integration, SimulationResult, Status, assemble

__all__ = ["HybridRun", "HybridPlant", "fly_open_loop_hybrid", "retension_impulse"]

Mode = tuple[bool, bool]
MODES: tuple[Mode, ...] = ((True, True), (False, True), (True, False), (False, False))


class HybridRun:
    """Samples and switching events of a hybrid run (used by both front ends)."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.state: list[NDArray[np.float64]] = []
        self.mode: list[Mode] = []
        self.events: list[dict[str, Any]] = []


def _mode_functions(
    params: SystemParams, inputs: Callable[[Any, Any], tuple[Any, Any, Any]]
) -> dict[Mode, dict[str, FastFunction]]:
    """Per mode: ``rhs(t, zbar)``, ``switch(t, zbar)`` (2 margins), ``tensions(t, zbar)``.

    ``inputs(t, zbar) -> (u (6,), omega_r (6,), domain margins)``: the vehicles' forces and
    thrust-direction rates, and the controller's domain margins (or ones).
    """
    t = ca.SX.sym("t")
    zb = ca.SX.sym("zbar", ZBAR_SIZE)
    z = zb[ZBAR.z]
    u, omega_r, margins = inputs(t, zb)
    a1, a2 = _cable_offsets(params, z)
    out = {}
    for mode in MODES:
        z_dot = _vector_field(params, z, u, None, mode)
        w1, w2 = pair(omega_r)
        rhs = ca.vertcat(z_dot, cross(w1, zb[ZBAR.r1]), cross(w2, zb[ZBAR.r2]))
        T = _tensions(params, z, u, None, mode)
        # taut: the tension (slack at 0); slack: l_i - |a_i| (taut again at 0)
        sw = ca.vertcat(
            T[0] if mode[0] else params.l1 - norm(a1),
            T[1] if mode[1] else params.l2 - norm(a2),
        )
        fns = {
            "rhs": ca.Function("hyb_rhs", [t, zb], [rhs]),
            "switch": ca.Function("hyb_switch", [t, zb], [ca.vertcat(sw, margins)]),
            "tensions": ca.Function("hyb_tensions", [t, zb], [T, u]),
        }
        out[mode] = {k: FastFunction(f) for k, f in fns.items()}
    return out


def retension_impulse(
    params: SystemParams, z: NDArray[np.float64], involved: Mode
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The state after the inelastic impact of the ``involved`` cables, and the impulses (N s).

    ``M Lambda = m w`` over the involved cables (``M`` the corresponding block of ``M_T``,
    ``w_j = n_j . (v_j - v - d_j omega x n)`` their separation speeds); negative impulses
    are dropped (a cable cannot push) and the rest solved again.
    """
    z = z.copy()
    p, n, v, omega = z[Z.p], z[Z.n], z[Z.v], z[Z.omega]
    ds, ms = (params.d1, params.d2), (params.m1, params.m2)
    ps, vs = (Z.p1, Z.p2), (Z.v1, Z.v2)
    dirs, w = [], np.zeros(2)
    for j in range(2):
        a = z[ps[j]] - p - ds[j] * n
        dirs.append(a / np.linalg.norm(a))
        w[j] = dirs[j] @ (z[vs[j]] - v - ds[j] * np.cross(omega, n))
    M = np.asarray(ca.DM(_tension_matrix(params, ca.DM(z))))
    active = [j for j in range(2) if involved[j]]
    lam = np.zeros(2)
    while active:
        sub = np.ix_(active, active)
        sol = np.linalg.solve(M[sub], params.m * w[active])
        if np.all(sol >= 0.0):
            lam[active] = sol
            break
        active = [j for j, s in zip(active, sol, strict=True) if s >= 0.0]
    for j in range(2):
        if lam[j] == 0.0:
            continue
        z[vs[j]] -= lam[j] * dirs[j] / ms[j]
        z[Z.v] += lam[j] * dirs[j] / params.m
        z[Z.omega] += ds[j] * lam[j] * np.cross(n, dirs[j]) / params.J
    return z, lam


def _margin(switch: FastFunction, dense: Any, k: int, thr: float) -> Callable[[float], float]:
    def g(t: float) -> float:
        return float(switch(t, dense(t))[0][k] - thr)

    return g


def _project_mode(params: SystemParams, zbar: NDArray[np.float64], mode: Mode) -> Any:
    out = np.asarray(ca.DM(_project(params, ca.DM(zbar))), dtype=float).ravel()
    for j, (ps, vs) in enumerate(((Z.p1, Z.v1), (Z.p2, Z.v2))):
        if not mode[j]:  # a slack cable has no length constraint: keep its vehicle as it is
            out[ps], out[vs] = zbar[ps], zbar[vs]
    return out


@dataclass
class Outcome:
    """How a hybrid run ended: ``kind`` is ``"end"``, ``"domain"`` (the controller's margin
    ``index`` reached its edge), ``"edge"`` (the integrator failed next to that edge),
    ``"non_finite"``, ``"failure"`` or ``"budget"``; ``t`` the time; ``message`` a ready
    message (edge, non-finite, failure, budget)."""

    kind: str
    t: float | None = None
    index: int | None = None
    message: str = ""
    status: Any = None


#: The controller's margins among a mode's switching functions (``switch[2:]``).
_CONTROLLER_EDGES = range(N_POINT_MASS - len(CONTROLLER_MARGINS), N_POINT_MASS)


@quiet
def _run(
    params: SystemParams,
    fns: dict[Mode, dict[str, FastFunction]],
    zbar0: NDArray[np.float64],
    t_final: float,
    rtol: float,
    atol: float,
    sample_dt: float,
    max_step: float = math.inf,
    budget: Budget | None = None,
    progress: Callable[[float], None] | None = None,
    probe: Callable[[Mode], Probe] | None = None,
) -> tuple[HybridRun, Outcome]:
    """Integrate mode by mode; returns the samples and how the run ended."""
    budget = budget or Budget(None, None)
    run = HybridRun()
    grid = np.arange(int(math.floor(t_final / sample_dt + 1e-9)) + 1) * sample_dt
    mode: Mode = (True, True)
    t, y = 0.0, zbar0.copy()
    run.t.append(0.0)
    run.state.append(y.copy())
    run.mode.append(mode)
    next_sample = 1
    steps = 0
    watch = Watch()
    m0 = fns[mode]["switch"](0.0, y)[0]

    def non_finite(t_bad: float, y_bad: Any, t_kept: float, mode: Mode) -> Outcome:
        message = (probe(mode).message(t_bad, y_bad, t_kept) if probe is not None
                   else f"NON_FINITE at t = {t_bad:.4f} s")  # fmt: skip
        return Outcome("non_finite", t_bad, message=message, status=Status.NON_FINITE)

    if not all_finite(m0):
        return run, non_finite(0.0, y, 0.0, mode)
    while t < t_final - 1e-12:
        f = fns[mode]

        def fun(tt: float, yy: NDArray[np.float64], f: Any = f) -> NDArray[np.float64]:
            out = f["rhs"](tt, yy)[0]
            if not all_finite(out):
                watch.seen(tt, yy)
            return out

        watch.reset()
        try:
            solver = DOP853(fun, t, y, t_final, rtol=rtol, atol=atol, max_step=max_step)
        except NonFiniteTime:
            return run, non_finite(t, y, t, mode)
        if not all_finite(solver.f):  # the vector field is not finite where this mode starts
            return run, non_finite(t, y, t, mode)
        switched = False
        while solver.status == "running":
            t_old, y_old = solver.t, solver.y.copy()
            msg, broken = watch.step(solver)
            steps += 1
            if broken or solver.status == "failed":
                if run.t[-1] < t_old:
                    run.t.append(t_old)
                    run.state.append(y_old)
                    run.mode.append(mode)
                edge = failure(f["switch"], m0, t_old, y_old, msg, _CONTROLLER_EDGES)
                if edge is not None:
                    return run, Outcome("edge", t_old, message=edge[1], status=edge[0])
                if watch.t is not None:
                    return run, non_finite(watch.t, watch.y, t_old, mode)
                return run, Outcome("failure", t_old, message=f"the integrator stopped: {msg}")
            if progress is not None:
                progress(solver.t)
            m = f["switch"](solver.t, solver.y)[0]
            bad = np.flatnonzero(~(m > THRESHOLDS[: len(m)]))
            t_stop = solver.t
            dense = None
            over = None
            if bad.size and not all_finite(m):
                dense = solver.dense_output()

                def finite_at(tt: float, dense: Any = dense, f: Any = f) -> bool:
                    return all_finite(f["switch"](tt, dense(tt))[0])

                t_ok, t_bad = first_non_finite_time(finite_at, t_old, solver.t)
                m_ok = f["switch"](t_ok, dense(t_ok))[0]
                bad_ok = np.flatnonzero(~(m_ok > THRESHOLDS[: len(m_ok)]))
                if not bad_ok.size:
                    while next_sample < len(grid) and grid[next_sample] <= t_ok + 1e-12:
                        run.t.append(float(grid[next_sample]))
                        run.state.append(dense(grid[next_sample]))
                        run.mode.append(mode)
                        next_sample += 1
                    if run.t[-1] < t_ok:
                        run.t.append(t_ok)
                        run.state.append(dense(t_ok))
                        run.mode.append(mode)
                    return run, non_finite(t_bad, dense(t_bad), t_ok, mode)
                bad = bad_ok  # an edge is crossed before the values turn non-finite
            if bad.size:
                dense = dense or solver.dense_output()
                first, k_first = t_stop, int(bad[0])
                for k in bad:
                    thr = float(THRESHOLDS[k])
                    g = _margin(f["switch"], dense, int(k), thr)
                    tk = crossing_time(g, t_old, solver.t) if g(t_old) > 0 else t_old
                    if tk < first:
                        first, k_first = tk, int(k)
                t_stop = first
            else:
                over = budget.exceeded(steps, solver.t, solver.t - t_old)
            while next_sample < len(grid) and grid[next_sample] <= t_stop + 1e-12:
                dense = dense or solver.dense_output()
                run.t.append(float(grid[next_sample]))
                run.state.append(dense(grid[next_sample]))
                run.mode.append(mode)
                next_sample += 1
            if over is not None:
                if run.t[-1] < solver.t:
                    run.t.append(solver.t)
                    run.state.append(solver.y.copy())
                    run.mode.append(mode)
                return run, Outcome("budget", solver.t, message=over,
                                    status=Status.BUDGET_EXCEEDED)  # fmt: skip
            if not bad.size:
                continue
            y_stop = dense(t_stop) if dense is not None else solver.y
            if k_first >= 2:  # the controller left its domain
                run.t.append(t_stop)
                run.state.append(y_stop)
                run.mode.append(mode)
                value = float(f["switch"](t_stop, y_stop)[0][k_first])
                return run, Outcome("domain", t_stop, index=k_first,
                                    message=domain_message(k_first, t_stop, value))  # fmt: skip
            j = k_first
            if mode[j]:  # a taut cable's tension reached zero: it goes slack
                mode = (False, mode[1]) if j == 0 else (mode[0], False)
                run.events.append({"t": t_stop, "cable": j + 1, "event": "slack"})
                y = y_stop
            else:  # a slack cable reached its length: inelastic re-tension
                mode = (True, mode[1]) if j == 0 else (mode[0], True)
                z_new, lam = retension_impulse(params, y_stop[:Z_SIZE], mode)
                y = np.concatenate([z_new, y_stop[Z_SIZE:]])
                run.events.append({"t": t_stop, "cable": j + 1, "event": "taut",
                                   "impulse_Ns": lam.tolist()})  # fmt: skip
            y = _project_mode(params, y, mode)
            t = t_stop
            switched = True
            break
        if not switched:
            break
    return run, Outcome("end")


@dataclass(frozen=True)
class HybridPlant:
    """The model with cables that go slack and snap taut again (``PlantOptions(slack=
    "hybrid")``): DOP853 mode by mode. The result's ``stats["events"]`` lists the switches
    (time, cable, ``"slack"`` or ``"taut"`` with the impulses) and ``stats["slack_fraction"]``
    the share of samples with a slack cable. Tensions of slack cables are 0."""

    params: SystemParams

    def fly(
        self, controller: Controller, zbar0: NDArray[np.float64], args: Any
    ) -> SimulationResult:
        return _fly_hybrid(self.params, controller, zbar0, args)


def _fly_hybrid(
    params: SystemParams, controller: Controller, zbar0: NDArray[np.float64], args: Any
) -> SimulationResult:
    wall0 = time.perf_counter()
    veh = graph(controller, "vehicle")

    def inputs(t: Any, zb: Any) -> tuple[Any, Any, Any]:
        c = veh(t=t, zbar=zb)
        u = ca.vertcat(c["U"][0] * zb[ZBAR.r1], c["U"][1] * zb[ZBAR.r2])
        return u, c["omega_r"], c["margins"]

    fns = cached(controller, "hybrid", params, lambda: _mode_functions(params, inputs))

    def probe(mode: Mode) -> Probe:
        f = fns[mode]
        stages = vehicle_stages(controller, lambda t, s: f["tensions"](t, s)[0],
                                lambda t, s: f["rhs"](t, s)[0])  # fmt: skip
        return Probe(controller.reference, stages, ZBAR_SIZE)

    run, end = _run(params, fns, np.asarray(zbar0, float), args.t_final, args.rtol, args.atol,
                    args.sample_dt, args.max_step, args.budget(), args.progress,
                    probe)  # fmt: skip
    ts, states = np.array(run.t), np.array(run.state)
    per_sample = [fns[m]["tensions"](t, s) for t, s, m in
                  zip(run.t, run.state, run.mode, strict=True)]  # fmt: skip
    tensions = np.array([T for T, _ in per_sample])
    u = np.array([f for _, f in per_sample])
    outputs = sample_outputs(closed_loop(controller, params, "vehicle"), ts, states)
    t_event = end.t
    if end.kind == "end":
        status, message = Status.SUCCESS, "reached t_final"
    elif end.kind == "domain":
        assert end.index is not None
        status, message = MARGIN_STATUS[end.index], end.message
    elif end.kind == "failure":
        status = Status.INTEGRATOR_FAILURE
        message = f"INTEGRATOR_FAILURE at t = {t_event:.4f} s: {end.message}"
        if not all(run.mode[-1]):
            slack_ids = [str(j + 1) for j in range(2) if not run.mode[-1][j]]
            message += (
                f" while cable {' and '.join(slack_ids)} was slack: the control law assumes taut "
                "cables (it reads n_i = (p_i - p - d_i n)/l_i, no longer unit), and degenerates "
                "in free flight"
            )
        message += f"; the trajectory up to that time is kept. Try: {status.advice}."
    else:
        status, message = end.status, end.message
    if end.kind in ("domain", "edge") and not all(run.mode[-1]):
        slack_cables = " and ".join(str(j + 1) for j in range(2) if not run.mode[-1][j])
        message = message.replace(
            "; the trajectory up to that time is kept",
            f" (cable {slack_cables} slack at the time: the law reads n_i = (p_i - p - d_i n)/l_i, "
            "shorter than a unit vector in free flight); the trajectory up to that time is kept",
            1,
        )
    slack = np.array([not all(m) for m in run.mode])
    if run.events:
        message += f" ({len(run.events)} cable switches; slack in {slack.mean():.1%} of samples)"
    applied = {"U": outputs["U"], "omega_r": outputs["omega_r"], "u": u, "tensions": tensions}
    stats = {"method": "DOP853-hybrid", "events": run.events, "slack_fraction": float(slack.mean())}
    record = Integration(ts, states, status, message, t_event, stats, applied)
    return assemble(record, outputs, vehicle=True, mode=controller.mode, wall0=wall0,
                    reference=controller.reference, d_i=(params.d1, params.d2))  # fmt: skip


def fly_open_loop_hybrid(
    params: SystemParams,
    z0: NDArray[np.float64],
    forces: NDArray[np.float64],
    t_final: float,
    *,
    rtol: float = 1e-11,
    atol: float = 1e-11,
    sample_dt: float = 0.001,
) -> tuple[HybridRun, NDArray[np.float64]]:
    """Constant vehicle forces ``forces`` (6,) on the hybrid model; returns the run and the
    energy balance ``E(t) - E(0) - sum_i u_i . (p_i(t) - p_i(0))`` at each sample (constant
    in free flight, dropping at each re-tension)."""
    u_const = ca.DM(np.asarray(forces, dtype=float))

    def inputs(t: Any, zb: Any) -> tuple[Any, Any, Any]:
        return u_const, ca.DM.zeros(6), ca.DM.ones(6)

    fns = _mode_functions(params, inputs)
    zbar0 = np.concatenate([np.asarray(z0, float), [0, 0, 1, 0, 0, 1]])
    run, _ = _run(params, fns, zbar0, t_final, rtol, atol, sample_dt)
    energy = ca.Function("E", [s := ca.SX.sym("z", Z_SIZE)], [_energy(params, s)])
    E = np.array([float(energy(x[:Z_SIZE])) for x in run.state])
    f = np.asarray(forces, dtype=float).reshape(2, 3)
    p_i0 = vehicle_positions(zbar0)
    work = np.array([np.sum(f * (vehicle_positions(x) - p_i0)) for x in run.state])
    return run, E - E[0] - work
