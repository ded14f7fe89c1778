"""Closed-loop simulation: the controller flying the model (spec 8).

Exact mode: an adaptive, high-order, tolerance-controlled integrator (SciPy's DOP853) with the
controller evaluated inside the vector field, samples on a uniform grid from the dense output,
and the domain monitored at every accepted step (an event is located by root finding on the
dense output). Paper mode: the authors' explicit Euler scheme with projection (spec 8).

Either way a run that leaves the model's domain, meets a non-finite value or uses up its budget
stops with a :class:`Status` saying what, when and why, and keeps the trajectory up to that
point (:mod:`tetherbar.sim.events`). Every argument is checked before anything runs, whichever
engine the options select.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import DOP853, RK45, Radau

from .._backend import FastFunction, compile_function
from ..control.controller import Controller
from ..model import check_admissible
from ..params import SystemParams
from ..reference import UNIT_TOLERANCE
from ..state import Z_SIZE, ZBAR_SIZE, check_number
from .events import (
    ILL_POSED_TIE,
    MARGIN_STATUS,
    MAX_SAMPLES,
    NEAR_EDGE,
    REFERENCE_ADVICE,
    Budget,
    NonFiniteTime,
    Probe,
    Stage,
    Watch,
    all_finite,
    controller_stages,
    domain_message,
    failure,
    failure_message,
    first_non_finite_time,
    locate,
    quiet,
    vehicle_stages,
    violation,
)
from .loops import Loop, LoopKind, closed_loop
from .plant import PlantOptions, initial_extended_state, noisy, plant_functions
from .result import THRUST_LIMIT_ADVICE, THRUST_ZERO_ADVICE, SimulationResult, Status

__all__ = ["simulate", "simulate_fully_actuated", "PAPER_DT", "METHODS"]

# re-exported: part of this module's interface before the events had their own module
__all__ += ["ILL_POSED_TIE", "NEAR_EDGE"]

#: The authors' Euler step, s (spec 8).
PAPER_DT = 0.01

_SOLVERS = {"DOP853": DOP853, "RK45": RK45, "Radau": Radau}
#: The values of ``method``.
METHODS = (*_SOLVERS, "euler")


@dataclass(frozen=True)
class _Arguments:
    """The arguments of one run, checked."""

    t_final: float
    method: str
    rtol: float
    atol: float
    sample_dt: float
    dt: float
    max_step: float
    plant: PlantOptions | None
    progress: Callable[[float], None] | None
    max_steps: int | None
    max_wall_time: float | None

    @property
    def engine(self) -> str:
        """``"hybrid"``, ``"plant"`` (realistic plant) or ``"loop"`` (the paper's plant)."""
        if self.plant is not None and self.plant.slack == "hybrid":
            return "hybrid"
        if self.plant is not None and not self.plant.ideal:
            return "plant"
        return "loop"

    def budget(self) -> Budget:
        return Budget(self.max_steps, self.max_wall_time)


def _check_samples(count: float, what: str) -> None:
    if not count <= MAX_SAMPLES:
        raise ValueError(
            f"{what} gives {count:.4g} samples, more than the limit of {MAX_SAMPLES:,} (about "
            "0.5 GB of results): sample less often or shorten t_final"
        )


def _arguments(
    params: Any,
    controller: Any,
    t_final: Any,
    *,
    method: Any,
    rtol: Any,
    atol: Any,
    sample_dt: Any,
    dt: Any,
    max_step: Any,
    plant: Any,
    progress: Any,
    max_steps: Any,
    max_wall_time: Any,
) -> _Arguments:
    """Check every argument of a run, whatever engine it selects; raise naming the first bad
    one (TypeError for a wrong type, ValueError for a wrong value)."""
    if not isinstance(params, SystemParams):
        raise TypeError(f"params must be a tetherbar.SystemParams, got {type(params).__name__}")
    if not isinstance(controller, Controller):
        raise TypeError(
            f"controller must be a tetherbar.Controller, got {type(controller).__name__}"
        )
    if plant is not None and not isinstance(plant, PlantOptions):
        raise TypeError(
            f"plant must be a tetherbar.PlantOptions or None, got {type(plant).__name__}"
        )
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a function of t or None, got {type(progress).__name__}")
    args = _Arguments(
        t_final=check_number("t_final", t_final),
        method="",
        rtol=check_number("rtol", rtol),
        atol=check_number("atol", atol),
        sample_dt=check_number("sample_dt", sample_dt),
        dt=check_number("dt", dt),
        max_step=check_number("max_step", max_step, allow_inf=True),
        plant=plant,
        progress=progress,
        max_steps=check_number("max_steps", max_steps, integer=True, optional=True),
        max_wall_time=check_number("max_wall_time", max_wall_time, optional=True),
    )
    if method is not None and (not isinstance(method, str) or method not in METHODS):
        allowed = ", ".join(repr(m) for m in METHODS)
        raise ValueError(
            f"method must be one of {allowed} or None (the mode's default), got {method!r:.80}"
        )
    engine = args.engine
    if engine != "loop" and method not in (None, "DOP853"):
        raise ValueError(
            f"method = {method!r} cannot be used with these plant options: the realistic and "
            "hybrid plants are integrated by DOP853 (or by fixed-step RK4 with "
            "PlantOptions.control_rate); omit method"
        )
    chosen = method or ("euler" if controller.mode == "paper" and engine == "loop" else "DOP853")
    args = dataclasses.replace(args, method=chosen)
    budget = args.budget()
    if engine == "loop" and chosen == "euler":
        steps = args.t_final / args.dt
        _check_samples(steps + 1, f"t_final / dt = {args.t_final:g} s / {args.dt:g} s")
        budget.check_fixed(
            int(steps + 1e-9) + 1, args.t_final, f"the Euler scheme with dt = {args.dt:g} s"
        )
    elif engine == "plant" and args.plant is not None and args.plant.control_rate is not None:
        plant = args.plant
        periods = args.t_final * plant.control_rate
        _check_samples(periods + 1, f"t_final * PlantOptions.control_rate = {args.t_final:g} s * "
                       f"{plant.control_rate:g} Hz")  # fmt: skip
        if periods < 1.0 - 1e-9:
            raise ValueError(
                f"PlantOptions.control_rate = {plant.control_rate:g} Hz holds each command for "
                f"{1.0 / plant.control_rate:g} s, longer than t_final = {args.t_final:g} s: "
                "expected at least one control period in the run"
            )
        period = 1.0 / plant.control_rate
        n_sub = max(1, math.ceil(period / plant.max_substep - 1e-9))
        budget.check_fixed(
            int(math.floor(args.t_final / period + 1e-9)) * n_sub, args.t_final,
            f"sampled-data control at PlantOptions.control_rate = {plant.control_rate:g} Hz with "
            f"RK4 substeps of at most PlantOptions.max_substep = {plant.max_substep:g} s",
        )  # fmt: skip
    else:
        _check_samples(
            args.t_final / args.sample_dt + 1,
            f"t_final / sample_dt = {args.t_final:g} s / {args.sample_dt:g} s",
        )
    return args


def simulate(
    params: SystemParams,
    controller: Controller,
    zbar0: ArrayLike,
    t_final: float,
    *,
    method: Literal["DOP853", "RK45", "Radau", "euler"] | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    sample_dt: float = 0.01,
    dt: float = PAPER_DT,
    max_step: float = math.inf,
    plant: PlantOptions | None = None,
    progress: Callable[[float], None] | None = None,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
) -> SimulationResult:
    """Fly the underactuated vehicles with ``controller`` on the model with ``params``.

    Parameters
    ----------
    params : SystemParams
        The plant (may differ from ``controller.params``: parameter mismatch).
    controller : Controller
    zbar0 : ndarray, shape (30,)
        Initial state, on the manifold of ``params`` (checked, see
        :func:`tetherbar.model.check_admissible`; use :func:`tetherbar.model.project`
        otherwise).
    t_final : float
        Duration, s. In paper mode the last sample is at the last multiple of ``dt`` not after
        ``t_final`` (the authors' run: ``t_final = 12.99``, 1300 samples).
    method : {"DOP853", "RK45", "Radau", "euler"}, optional
        Default: ``"DOP853"`` in exact mode, ``"euler"`` (spec 8) in paper mode. With plant
        options (other than none) only ``"DOP853"`` (or None).
    rtol, atol : float
        Tolerances of the adaptive integrators.
    sample_dt : float
        Sampling interval of the result for the adaptive integrators, s.
    dt : float
        Step of the Euler scheme, s; every step is sampled.
    max_step : float
        Largest step of the adaptive integrators, s.
    plant : PlantOptions, optional
        Thrust limits, actuator lags, sampled-data control, measurement noise, wind
        (:mod:`tetherbar.sim.plant`). The result's ``U``, ``omega_r``, ``u`` and ``tensions``
        are then what the plant applied and produced; ``V``, ``W``, errors and margins are the
        controller's functions of the true state.
    progress : callable, optional
        ``progress(t)`` is called with the time reached after each accepted step (each Euler
        step, each control period), e.g. to draw a progress bar; it must be cheap.
    max_steps : int, optional
        Most integrator steps the run may take (adaptive steps, Euler steps or RK4 substeps).
        Default: 5,000 plus 10,000 per simulated second (``DEFAULT_STEPS`` and
        ``STEPS_PER_SECOND`` of :mod:`tetherbar.sim.events`): an adaptive run that needs more
        (a stiff or nearly singular problem) ends with ``BUDGET_EXCEEDED``; a fixed-step run
        that would is refused before it starts.
    max_wall_time : float, optional
        Most wall-clock seconds the integration may take; then ``BUDGET_EXCEEDED``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    TypeError, ValueError
        A bad argument (the message names it): a state off the manifold, a non-positive or
        non-finite number, an unknown method, more than ``MAX_SAMPLES`` (10^6) samples.

    Examples
    --------
    >>> import tetherbar as tb
    >>> p = tb.SystemParams.paper()
    >>> ctrl = tb.Controller(p, tb.Gains.paper(p), tb.reference.Circle())
    >>> res = tb.simulate(p, ctrl, ctrl.equilibrium(0.0), 1.0)
    >>> res.status.name, res.state.shape
    ('SUCCESS', (101, 30))
    """
    args = _arguments(
        params, controller, t_final, method=method, rtol=rtol, atol=atol, sample_dt=sample_dt,
        dt=dt, max_step=max_step, plant=plant, progress=progress, max_steps=max_steps,
        max_wall_time=max_wall_time,
    )  # fmt: skip
    s0 = check_admissible(params, "zbar0", zbar0, ZBAR_SIZE)
    if args.engine == "hybrid":
        from .hybrid import run_hybrid

        return run_hybrid(params, controller, s0, args)
    if args.engine == "plant":
        assert args.plant is not None
        return _run_plant(params, controller, s0, args.plant, args)
    return _run(params, controller, s0, "vehicle", args)


def simulate_fully_actuated(
    params: SystemParams,
    controller: Controller,
    z0: ArrayLike,
    t_final: float,
    *,
    method: Literal["DOP853", "RK45", "Radau", "euler"] | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    sample_dt: float = 0.01,
    dt: float = PAPER_DT,
    max_step: float = math.inf,
    progress: Callable[[float], None] | None = None,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
) -> SimulationResult:
    """Fly fully actuated vehicles (``u = ucl(t, z)`` applied directly); see :func:`simulate`.

    ``z0`` has shape (24,); the result's ``U``, ``omega_r``, ``gamma`` and ``n_dot_r`` are
    ``None`` and ``V``, ``W`` hold ``V1..V3``, ``W1..W3``.
    """
    args = _arguments(
        params, controller, t_final, method=method, rtol=rtol, atol=atol, sample_dt=sample_dt,
        dt=dt, max_step=max_step, plant=None, progress=progress, max_steps=max_steps,
        max_wall_time=max_wall_time,
    )  # fmt: skip
    s0 = check_admissible(params, "z0", z0, Z_SIZE)
    return _run(params, controller, s0, "fully_actuated", args)


# --- the paper's plant --------------------------------------------------------------------------


def loop_probe(controller: Controller, loop: Loop, kind: LoopKind) -> Probe:
    """The probe that names the first non-finite quantity of a closed loop."""

    def tensions(t: float, s: NDArray[np.float64]) -> Any:
        return loop.fast_monitor(t, s)[0][:2]

    def rhs(t: float, s: NDArray[np.float64]) -> Any:
        return loop.fast_rhs(t, s)[0]

    if kind == "vehicle":
        stages = vehicle_stages(controller, tensions, rhs)
    else:
        checked = controller.functions["ucl_checked"]
        stages = [
            ("the desired cable force magnitudes (|T1cl|, |T2cl|)",
             lambda t, s: checked(t, s)[1]),
            ("the desired vehicle forces ucl", lambda t, s: checked(t, s)[0]),
            ("the cable tensions (T1, T2)", tensions),
            ("the state derivative", rhs),
        ]  # fmt: skip
    return Probe(controller.reference, stages, loop.size)


def _run(
    params: SystemParams,
    controller: Controller,
    s0: NDArray[np.float64],
    kind: LoopKind,
    args: _Arguments,
) -> SimulationResult:
    wall0 = time.perf_counter()
    loop = closed_loop(controller, params, kind)
    probe = loop_probe(controller, loop, kind)
    budget = args.budget()
    if args.method == "euler":
        ts, states, status, message, t_event, stats = _run_euler(
            loop, s0, args.t_final, args.dt, args.progress, budget, probe
        )
    else:
        ts, states, status, message, t_event, stats = _run_adaptive(
            loop.fast_rhs, loop.fast_monitor, s0, args.t_final, _SOLVERS[args.method],
            args.rtol, args.atol, args.sample_dt, args.max_step, args.progress, budget, probe,
        )  # fmt: skip
        stats.update({"method": args.method, "rtol": args.rtol, "atol": args.atol})
    outputs = sample_outputs(loop, ts, states)
    return assemble(
        controller, kind, ts, states, outputs, None, status, message, t_event, wall0, stats
    )


def sample_outputs(
    loop: Loop, ts: NDArray[np.float64], states: NDArray[np.float64]
) -> dict[str, Any]:
    """Evaluate the loop's named outputs at every sample in one mapped call."""
    n = len(ts)
    f = loop.sample
    if n == 0:
        return {f.name_out(i): np.zeros((0, f.size1_out(i))) for i in range(f.n_out())}
    mapped = f.map(n)
    res = mapped(ca.DM(ts).T, ca.DM(states.T))
    return {f.name_out(i): np.asarray(ca.densify(res[i])).T for i in range(f.n_out())}


_sample = sample_outputs  # the name the hybrid model used


def _reference_edge(
    controller: Controller,
    ts: NDArray[np.float64],
    outputs: dict[str, Any],
    t_event: float | None,
) -> tuple[int, Status, str, float] | None:
    """The first sample at which the reference is not finite or ``n*`` not unit, if any.

    The controller evaluates ``p*(t)`` and ``n*(t)`` at every sample anyway; construction
    checks them only at the reference's ``check_times``. Returns the number of samples to
    keep, the status, the message and the time.
    """
    p, n = outputs["ref_p"], outputs["ref_n"]
    finite = np.isfinite(p).all(axis=1) & np.isfinite(n).all(axis=1)
    with np.errstate(invalid="ignore"):
        unit = np.abs(np.linalg.norm(n, axis=1) - 1.0) <= UNIT_TOLERANCE
    bad = np.flatnonzero(~(finite & unit))
    if bad.size == 0:
        return None
    k = int(bad[0])
    t = float(ts[k])
    if t_event is not None and t > t_event:
        return None
    keep = max(k, 1)
    ref = controller.reference
    kept = f"the trajectory up to t = {ts[keep - 1]:.4f} s is kept"
    if not finite[k]:
        what = ref.non_finite_at(t) or f"p*(t) = {p[k]}, n*(t) = {n[k]}"
        return keep, Status.NON_FINITE, (
            f"NON_FINITE at t = {t:.4f} s: the first quantity that is not finite is the "
            f"reference {ref.name!r}: {what}; {kept}. Try: {REFERENCE_ADVICE}."
        ), t  # fmt: skip
    return keep, Status.ILL_POSED, (
        f"ILL_POSED at t = {t:.4f} s: the reference {ref.name!r} left its domain: n*(t) must "
        f"be a unit vector, got |n*| = {np.linalg.norm(n[k]):.10g} (construction checks it "
        f"only at its check_times); {kept}. Try: normalise n*(t) in the reference's "
        "direction function."
    ), t  # fmt: skip


def assemble(
    controller: Controller,
    kind: LoopKind,
    ts: NDArray[np.float64],
    states: NDArray[np.float64],
    outputs: dict[str, Any],
    applied: dict[str, Any] | None,
    status: Status,
    message: str,
    t_event: float | None,
    wall0: float,
    stats: dict[str, Any],
) -> SimulationResult:
    """The result of a run from its samples, the loop's outputs there and what the plant
    applied (``U``, ``omega_r``, ``u``, ``tensions``; default: the loop's own)."""
    edge = _reference_edge(controller, ts, outputs, t_event)
    if edge is not None:
        keep, status, message, t_event = edge
        ts, states = ts[:keep], states[:keep]
        outputs = {k: v[:keep] for k, v in outputs.items()}
        applied = None if applied is None else {k: v[:keep] for k, v in applied.items()}
    vehicle = kind == "vehicle"
    src = applied if applied is not None else outputs
    return SimulationResult(
        t=ts,
        state=states,
        U=src["U"] if vehicle else None,
        omega_r=src["omega_r"].reshape(-1, 2, 3) if vehicle else None,
        u=src["u"],
        tensions=src["tensions"],
        e_p=outputs["e_p"],
        theta=np.arccos(np.clip(outputs["cos_theta"][:, 0], -1.0, 1.0)),
        gamma=np.arccos(np.clip(outputs["cos_gamma"], -1.0, 1.0)) if vehicle else None,
        V=outputs["V"],
        W=outputs["W"],
        T_cl_norm=outputs["T_cl_norm"],
        n_dot_r=outputs["n_dot_r"] if vehicle else None,
        constraint_drift=outputs["drift"][:, 0],
        status=status,
        message=message,
        t_event=t_event,
        wall_time_s=time.perf_counter() - wall0,
        mode=controller.mode,
        stats=stats,
    )


@quiet
def _run_euler(
    loop: Loop,
    s0: NDArray[np.float64],
    t_final: float,
    dt: float,
    progress: Callable[[float], None] | None,
    budget: Budget,
    probe: Probe,
) -> tuple[NDArray[np.float64], NDArray[np.float64], Status, str, float | None, dict[str, Any]]:
    """The authors' scheme: ``s_{k+1} = Proj(s_k + dt F(t_k, s_k))``, sampled every step."""
    n = int(math.floor(t_final / dt + 1e-9)) + 1
    states = np.empty((n, loop.size))
    step = loop.fast_euler
    probe.stages.append(
        ("the Euler step and projection", lambda t, s: loop.fast_euler(t, s, dt)[0])
    )
    s = s0.copy()
    status, message, t_event = Status.SUCCESS, "reached t_final", None
    count = n
    for k in range(n):
        t = k * dt
        s_next, margins = step.call_into(t, s, dt)[:2]
        states[k] = s
        j = violation(margins)
        if j is not None:
            t_event = t
            if all_finite(margins):
                status, count = MARGIN_STATUS[j], k + 1
                message = domain_message(j, t, float(margins[j]))
            else:  # the samples kept have finite outputs (the initial one is always kept)
                status, count = Status.NON_FINITE, max(k, 1)
                message = probe.message(t, s.copy(), (count - 1) * dt)
            break
        if not all_finite(s_next):
            status, t_event, count = Status.NON_FINITE, t, k + 1
            message = probe.message(t, s.copy(), t)
            break
        s = s_next.copy()
        if progress is not None:
            progress(t)
        if budget.max_wall_time is not None:
            over = budget.wall_exceeded(k + 1, t)
            if over is not None:
                status, message, t_event, count = Status.BUDGET_EXCEEDED, over, t, k + 1
                break
    ts = np.arange(count, dtype=float) * dt
    stats: dict[str, Any] = {"method": "euler", "dt": dt, "steps": count}
    return ts, states[:count], status, message, t_event, stats


@quiet
def _run_adaptive(
    rhs: FastFunction,
    monitor: FastFunction,
    s0: NDArray[np.float64],
    t_final: float,
    solver_cls: Any,
    rtol: float,
    atol: float,
    sample_dt: float,
    max_step: float,
    progress: Callable[[float], None] | None,
    budget: Budget,
    probe: Probe,
) -> tuple[NDArray[np.float64], NDArray[np.float64], Status, str, float | None, dict[str, Any]]:
    n_grid = int(math.floor(t_final / sample_dt + 1e-9)) + 1
    grid = np.arange(n_grid) * sample_dt
    if grid[-1] < t_final - 1e-12:
        grid = np.append(grid, t_final)
    counter = {"nfev": 0}
    watch = Watch()

    def fun(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        counter["nfev"] += 1
        out = rhs(t, y)[0]
        if not all_finite(out):
            watch.seen(t, y)
        return out

    ts: list[float] = [0.0]
    states: list[NDArray[np.float64]] = [s0.copy()]
    m0 = monitor(0.0, s0)[0]
    j = violation(m0)
    stats: dict[str, Any] = {"steps": 0}
    if j is not None:
        if not all_finite(m0):
            message = probe.message(0.0, s0, 0.0)
            return np.array(ts), np.array(states), Status.NON_FINITE, message, 0.0, stats
        return (np.array(ts), np.array(states), MARGIN_STATUS[j],
                domain_message(j, 0.0, float(m0[j])), 0.0, stats)  # fmt: skip
    try:
        solver = solver_cls(fun, 0.0, s0, t_final, rtol=rtol, atol=atol, max_step=max_step)
    except NonFiniteTime:
        solver = None
    if solver is None or not all_finite(np.asarray(solver.f, dtype=float)):
        # the vector field is not finite at the initial state: no step can succeed
        stats["nfev"] = counter["nfev"]
        message = probe.message(0.0, s0, 0.0)
        return np.array(ts), np.array(states), Status.NON_FINITE, message, 0.0, stats
    next_sample = 1
    status, message, t_event = Status.SUCCESS, "reached t_final", None
    while solver.status == "running":
        t_old, y_old = solver.t, solver.y.copy()
        watch.reset()
        try:
            msg = solver.step()
            broken = False
        except NonFiniteTime as exc:
            msg, broken = str(exc), True
        stats["steps"] += 1
        if broken or solver.status == "failed" or not np.all(np.isfinite(solver.y)):
            # the last accepted state is kept; a failure next to a domain edge is that edge
            status, message, t_event = _failure(monitor, m0, t_old, y_old, msg, watch, probe)
            if ts[-1] < t_old:
                ts.append(t_old)
                states.append(y_old)
            break
        t_new = solver.t
        if progress is not None:
            progress(t_new)
        margins = monitor(t_new, solver.y)[0]
        j = violation(margins)
        dense = None
        t_stop = t_new
        stop = None
        if j is not None:
            dense = solver.dense_output()
            if all_finite(margins):
                t_stop, j = locate(monitor, dense, t_old, t_new, j)
                y_stop = dense(t_stop)
                value = float(monitor(t_stop, y_stop)[0][j])
                stop = (MARGIN_STATUS[j], domain_message(j, t_stop, value), t_stop)
            else:
                t_stop, y_stop, stop = _non_finite_in_step(monitor, dense, t_old, t_new, probe)
        else:
            over = budget.exceeded(stats["steps"], t_new, t_new - t_old)
            if over is not None:
                y_stop = solver.y.copy()
                stop = (Status.BUDGET_EXCEEDED, over, t_new)
        while next_sample < len(grid) and grid[next_sample] <= t_stop + 1e-12:
            if grid[next_sample] == t_new:
                y_s = solver.y.copy()
            else:
                dense = dense or solver.dense_output()
                y_s = dense(grid[next_sample])
            ts.append(float(grid[next_sample]))
            states.append(y_s)
            next_sample += 1
        if stop is not None:
            status, message, t_event = stop
            if ts[-1] < t_stop:
                ts.append(t_stop)
                states.append(y_stop)
            break
    stats["nfev"] = counter["nfev"]
    return np.array(ts), np.array(states), status, message, t_event, stats


def _failure(
    monitor: FastFunction,
    m0: NDArray[np.float64],
    t: float,
    y: NDArray[np.float64],
    msg: str | None,
    watch: Watch,
    probe: Probe,
) -> tuple[Status, str, float]:
    """Status, message and time of an integrator failure after the accepted step ``(t, y)``:
    a domain edge next to it, else the first non-finite evaluation, else the failure."""
    edge = failure(monitor, m0, t, y, msg)
    if edge is not None:
        return edge[0], edge[1], t
    if watch.t is not None and watch.y is not None:
        return Status.NON_FINITE, probe.message(watch.t, watch.y, t), watch.t
    return Status.INTEGRATOR_FAILURE, failure_message(t, msg, monitor, y), t


def _non_finite_in_step(
    monitor: FastFunction, dense: Any, t_old: float, t_new: float, probe: Probe
) -> tuple[float, NDArray[np.float64], tuple[Status, str, float]]:
    """An accepted step whose end has non-finite margins: a domain edge crossed before the
    values turn non-finite, else ``NON_FINITE`` where they do."""

    def finite_at(t: float) -> bool:
        return all_finite(monitor(t, dense(t))[0])

    t_ok, t_bad = first_non_finite_time(finite_at, t_old, t_new)
    m_ok = monitor(t_ok, dense(t_ok))[0]
    j = violation(m_ok)
    if j is not None:
        t_stop, j = locate(monitor, dense, t_old, t_ok, j)
        y_stop = dense(t_stop)
        value = float(monitor(t_stop, y_stop)[0][j])
        return t_stop, y_stop, (MARGIN_STATUS[j], domain_message(j, t_stop, value), t_stop)
    y_ok = dense(t_ok)
    return t_ok, y_ok, (Status.NON_FINITE, probe.message(t_bad, dense(t_bad), t_ok), t_bad)


# --- the realistic plant ------------------------------------------------------------------------


def _plant_functions(
    controller: Controller, params: SystemParams, options: PlantOptions
) -> dict[str, Any]:
    cache = controller.__dict__.setdefault("_plants", {})
    key = (params, options)
    if key not in cache:
        fns = plant_functions(controller, params, options)
        build = compile_function if controller.compiled else (lambda fn: fn)
        built = {name: build(fn) for name, fn in fns.items()}
        cache[key] = {name: FastFunction(fn) for name, fn in built.items()}
        cache[key]["_cont_outputs_fn"] = built["cont_outputs"]  # mapped over the samples
    result: dict[str, Any] = cache[key]
    return result


def _run_plant(
    params: SystemParams,
    controller: Controller,
    zbar0: NDArray[np.float64],
    options: PlantOptions,
    args: _Arguments,
) -> SimulationResult:
    """The realistic plant: continuous (adaptive) or sampled-data (ZOH, RK4 substeps)."""
    wall0 = time.perf_counter()
    fns = _plant_functions(controller, params, options)
    s0 = initial_extended_state(controller, zbar0, options)
    budget = args.budget()
    if options.control_rate is None:
        probe = Probe(
            controller.reference,
            vehicle_stages(controller, lambda t, s: fns["monitor"](t, s)[0][:2],
                           lambda t, s: fns["rhs"](t, s)[0]),
            ZBAR_SIZE,
        )  # fmt: skip
        ts, states, status, message, t_event, stats = _run_adaptive(
            fns["rhs"], fns["monitor"], s0, args.t_final, DOP853, args.rtol, args.atol,
            args.sample_dt, args.max_step, args.progress, budget, probe,
        )  # fmt: skip
        stats.update({"method": "DOP853", "rtol": args.rtol, "atol": args.atol})
        f = fns["_cont_outputs_fn"]
        if len(ts):
            res = f.map(len(ts))(ca.DM(ts).T, ca.DM(states.T))
            applied = {f.name_out(i): np.asarray(res[i]).T for i in range(f.n_out())}
        else:
            applied = {f.name_out(i): np.zeros((0, f.size1_out(i))) for i in range(f.n_out())}
    else:
        ts, states, applied, status, message, t_event, stats = _run_sampled(
            controller, fns, s0, args.t_final, options, args.progress, budget
        )
    loop = closed_loop(controller, params, "vehicle")
    outputs = sample_outputs(loop, ts, states[:, :30])
    if options.thrust_max is not None and len(ts):
        U = applied["U"]
        sat = (U >= options.thrust_max - 1e-12) | (U <= 0.0)
        stats["thrust_saturated_fraction"] = float(sat.any(axis=1).mean())
        if status is Status.CABLE_SLACK:
            message = _thrust_limit_advice(message, U[-1], options.thrust_max)
        if sat.any():
            message += (
                f" Thrust saturated (0 or thrust_max = {options.thrust_max:g} N) in "
                f"{stats['thrust_saturated_fraction']:.1%} of the samples."
            )
    stats["plant"] = repr(options)
    return assemble(
        controller, "vehicle", ts, states, outputs, applied, status, message, t_event, wall0,
        stats,
    )  # fmt: skip


def _thrust_limit_advice(message: str, U: NDArray[np.float64], thrust_max: float) -> str:
    """A slack cable while a vehicle's thrust was clipped: the limit, not the law, is why."""
    at_max = [i + 1 for i in range(2) if U[i] >= thrust_max - 1e-12]
    at_zero = [i + 1 for i in range(2) if U[i] <= 0.0]
    if not (at_max or at_zero):
        return message
    head, sep, _ = message.rpartition(" Try: ")
    if not sep:
        head = message.rstrip(".")
    parts = []
    if at_max:
        who = " and ".join(f"U{i} = thrust_max = {thrust_max:g} N" for i in at_max)
        parts.append(
            f"the thrust limit was reached ({who} when the cable went slack): {THRUST_LIMIT_ADVICE}"
        )
    if at_zero:
        who = " and ".join(f"U{i} = 0 N" for i in at_zero)
        parts.append(
            f"a thrust was clipped at 0 ({who} when the cable went slack: the vehicle would "
            f"have had to push downwards): {THRUST_ZERO_ADVICE}"
        )
    return f"{head} Try: {'; '.join(parts)}."


def _at_state(
    fn: Callable[[float, NDArray[np.float64]], Any], z: NDArray[np.float64]
) -> Callable[[float, NDArray[np.float64]], Any]:
    """``fn`` evaluated at the state ``z`` whatever state it is given."""
    return lambda t, s: fn(t, z)


@quiet
def _run_sampled(
    controller: Controller,
    fns: dict[str, Any],
    s0: NDArray[np.float64],
    t_final: float,
    options: PlantOptions,
    progress: Callable[[float], None] | None,
    budget: Budget,
) -> tuple[Any, ...]:
    """Zero-order hold at ``control_rate``; the plant integrated by RK4 substeps."""
    assert options.control_rate is not None
    period = 1.0 / options.control_rate
    n_steps = int(math.floor(t_final / period + 1e-9))
    n_sub = max(1, math.ceil(period / options.max_substep - 1e-9))
    h = period / n_sub
    rng = np.random.default_rng(options.noise.seed) if options.noise else None
    command, outputs, rk4, project = fns["command"], fns["outputs"], fns["rk4"], fns["project"]
    ts: list[float] = []
    states: list[NDArray[np.float64]] = []
    rec: dict[str, list[NDArray[np.float64]]] = {"U": [], "omega_r": [], "u": [], "tensions": []}
    status, message, t_event = Status.SUCCESS, "reached t_final", None
    s = s0.copy()
    held: dict[str, Any] = {}

    def probe(zmeas: NDArray[np.float64]) -> Probe:
        """The controller's quantities are those of the measured state; the plant's are
        those of the true state under the held command."""
        stages: list[Stage] = [("the measured state", lambda t, s: zmeas)]
        stages += [(label, _at_state(fn, zmeas)) for label, fn in controller_stages(controller)]
        stages += [
            ("the cable tensions (T1, T2)", lambda t, s: outputs(t, s, held["U"], held["w"])[3]),
            ("the RK4 substep", lambda t, s: rk4(t, s, held["U"], held["w"], h)[0]),
        ]
        return Probe(controller.reference, stages, ZBAR_SIZE)

    for k in range(n_steps + 1):
        t = k * period
        zmeas = s[:30]
        if rng is not None and options.noise is not None:
            zmeas = project(noisy(zmeas, options.noise, rng))[0]
        U, w, margins = command(t, zmeas)
        U_app, w_app, u, tensions = outputs(t, s, U, w)
        held.update(U=U, w=w)
        ts.append(t)
        states.append(s.copy())
        for name, value in zip(rec, (U_app, w_app, u, tensions), strict=True):
            rec[name].append(value)
        both = np.concatenate([tensions, margins])
        j = violation(both)
        finite = all_finite(both) and all_finite(U) and all_finite(w)
        if not finite:
            status, t_event = Status.NON_FINITE, t
            message = probe(zmeas).message(t, s, ts[max(k - 1, 0)])
            if k > 0:  # the samples kept have finite outputs (the initial one is always kept)
                ts.pop()
                states.pop()
                for values in rec.values():
                    values.pop()
            break
        if j is not None:
            status, t_event = MARGIN_STATUS[j], t
            message = domain_message(j, t, float(both[j]))
            break
        if k == n_steps:
            break
        over = budget.wall_exceeded(k + 1, t)
        if over is not None:
            status, message, t_event = Status.BUDGET_EXCEEDED, over, t
            break
        for i in range(n_sub):
            s_new = rk4(t + i * h, s, U, w, h)[0]
            if not all_finite(s_new):
                status, t_event = Status.NON_FINITE, t + i * h
                message = probe(zmeas).message(t + i * h, s, t)
                break
            s = s_new
        if status is not Status.SUCCESS:
            break
        if progress is not None:
            progress(t + period)
    applied = {name: np.array(values) for name, values in rec.items()}
    stats = {"method": "zoh-rk4", "control_rate_hz": options.control_rate, "substeps": n_sub,
             "steps": len(ts)}  # fmt: skip
    return np.array(ts), np.array(states), applied, status, message, t_event, stats
