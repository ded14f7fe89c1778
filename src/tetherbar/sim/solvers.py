"""Solvers: the adaptive integrator, the authors' Euler scheme and sampled-data control.

Each solver is a small frozen object holding its settings, with an ``integrate`` method that
returns an :class:`~tetherbar.sim.result.Integration` record (the samples and how the run
ended). They stop through :mod:`tetherbar.sim.events`, so a status reads the same whichever
solver produced it.

- :class:`Adaptive`: SciPy's DOP853 (or RK45, Radau), tolerance-controlled, sampled on a
  uniform grid from the dense output, the domain monitored at every accepted step (an event is
  located by root finding on the dense output); DOP853 also steps in C, the same steps, when
  it is given the loop compiled by :mod:`tetherbar.sim.compiled` (the compiled engine).
- :class:`Euler`: ``s_{k+1} = Proj(s_k + dt F(t_k, s_k))`` (the paper's Section 8), sampled
  every step.
- :class:`ZeroOrderHold`: the controller's command held for each period, the plant integrated
  by RK4 substeps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import DOP853, RK45, Radau

from ..state import ZBAR_SIZE
from .compiled import TOO_SMALL_STEP, BoundLoop, Code, CompiledLoop
from .events import (
    DEFAULT_STEPS,
    STEPS_PER_SECOND,
    Budget,
    NonFiniteTime,
    Probe,
    Stage,
    Supervision,
    Watch,
    all_finite,
    controller_stages,
    domain_message,
    failure,
    failure_message,
    first_non_finite_time,
    locate,
    quiet,
    violation,
)
from .margins import MARGIN_STATUS
from .plant import Noise, noisy
from .result import Integration, Status

__all__ = ["SOLVERS", "Adaptive", "Euler", "ZeroOrderHold"]

#: The adaptive integrators, by the name ``method`` takes.
SOLVERS: dict[str, Any] = {"DOP853": DOP853, "RK45": RK45, "Radau": Radau}

Fn = Callable[..., Any]

#: SciPy raises a smaller ``rtol`` to this (with a warning): the compiled engine does the same.
SCIPY_MIN_RTOL = 100 * float(np.finfo(float).eps)


@dataclass(frozen=True)
class Euler:
    """The authors' scheme: ``s_{k+1} = Proj(s_k + dt F(t_k, s_k))``, sampled every step.

    ``dt`` : the step, s.
    """

    dt: float

    @quiet
    def integrate(
        self, loop: Any, s0: NDArray[np.float64], t_final: float, supervision: Supervision
    ) -> Integration:
        """Integrate the closed loop ``loop`` (its ``fast_euler(t, s, dt) -> (s_next,
        margins)`` and ``size``) from ``s0`` to ``t_final``."""
        return _euler(loop, s0, t_final, self.dt, supervision)


def _euler(
    loop: Any, s0: NDArray[np.float64], t_final: float, dt: float, supervision: Supervision
) -> Integration:
    progress, budget, probe = supervision.progress, supervision.budget, supervision.probe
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
    stats: dict[str, Any] = {"method": "euler", "dt": dt, "steps": count, "engine": "python"}
    return Integration(ts, states[:count], status, message, t_event, stats)


@dataclass(frozen=True)
class Adaptive:
    """A tolerance-controlled integrator of SciPy (``method`` a key of :data:`SOLVERS`),
    sampled every ``sample_dt`` (s) from its dense output, steps at most ``max_step`` (s)."""

    method: str
    rtol: float
    atol: float
    sample_dt: float
    max_step: float = math.inf

    @quiet
    def integrate(
        self,
        rhs: Fn,
        monitor: Fn,
        s0: NDArray[np.float64],
        t_final: float,
        supervision: Supervision,
        compiled: CompiledLoop | BoundLoop | None = None,
    ) -> Integration:
        """Integrate ``s' = rhs(t, s)[0]`` from ``s0``, watching ``monitor(t, s)[0]`` (the
        margins of :data:`tetherbar.sim.margins.MARGINS`, the first ones or all).

        With ``compiled`` (the same ``rhs`` and ``monitor`` compiled with SciPy's DOP853 in C,
        :class:`~tetherbar.sim.compiled.CompiledLoop`) and ``method = "DOP853"``, the steps
        run in C (``stats["engine"] = "compiled"``); else SciPy steps (``"scipy"``). Events,
        statuses and messages are the same either way. ``stats["integration_s"]`` is the
        wall time of the integration alone, s."""
        wall0 = time.perf_counter()
        if compiled is not None and self.method == "DOP853":
            run = _adaptive_compiled(
                compiled, monitor, s0, t_final, self.rtol, self.atol, self.sample_dt,
                self.max_step, supervision,
            )  # fmt: skip
            engine = "compiled"
        else:
            run = _adaptive(
                rhs, monitor, s0, t_final, SOLVERS[self.method], self.rtol, self.atol,
                self.sample_dt, self.max_step, supervision,
            )  # fmt: skip
            engine = "scipy"
        elapsed = time.perf_counter() - wall0
        run.stats.update({"method": self.method, "rtol": self.rtol, "atol": self.atol,
                          "engine": engine, "integration_s": elapsed})  # fmt: skip
        return run


def _grid(t_final: float, sample_dt: float) -> NDArray[np.float64]:
    """The sample times: every ``sample_dt`` from 0, and ``t_final``."""
    n_grid = int(math.floor(t_final / sample_dt + 1e-9)) + 1
    grid: NDArray[np.float64] = np.arange(n_grid, dtype=float) * sample_dt
    if grid[-1] < t_final - 1e-12:
        grid = np.append(grid, t_final)
    return grid


def _initial_stop(
    monitor: Fn, s0: NDArray[np.float64], probe: Probe
) -> tuple[NDArray[np.float64], tuple[Status, str] | None]:
    """The margins at the initial state, and how the run ends there, if it does."""
    m0 = monitor(0.0, s0)[0]
    j = violation(m0)
    if j is None:
        return m0, None
    if not all_finite(m0):
        return m0, (Status.NON_FINITE, probe.message(0.0, s0, 0.0))
    return m0, (MARGIN_STATUS[j], domain_message(j, 0.0, float(m0[j])))


def _failed_step(
    monitor: Fn,
    m0: NDArray[np.float64],
    t_old: float,
    y_old: NDArray[np.float64],
    msg: str | None,
    watched: tuple[float, NDArray[np.float64]] | None,
    probe: Probe,
) -> tuple[Status, str, float]:
    """A step that failed (or reached a non-finite state) after ``(t_old, y_old)``: a domain
    edge next to it, else the first non-finite evaluation, else the integrator's failure."""
    edge = failure(monitor, m0, t_old, y_old, msg)
    if edge is not None:
        return edge[0], edge[1], t_old
    if watched is not None:
        return Status.NON_FINITE, probe.message(watched[0], watched[1], t_old), watched[0]
    return Status.INTEGRATOR_FAILURE, failure_message(t_old, msg, monitor, y_old), t_old


def _edge_stop(
    monitor: Fn,
    dense: Any,
    t_old: float,
    t_new: float,
    margins: NDArray[np.float64],
    j: int,
    probe: Probe,
) -> tuple[float, NDArray[np.float64], tuple[Status, str, float]]:
    """A step whose end has margin ``j`` at or past its threshold: where the run stops, the
    state there, and how it ends."""
    if all_finite(margins):
        t_stop, j = locate(monitor, dense, t_old, t_new, j)
        y_stop = dense(t_stop)
        value = float(monitor(t_stop, y_stop)[0][j])
        return t_stop, y_stop, (MARGIN_STATUS[j], domain_message(j, t_stop, value), t_stop)
    return _non_finite_in_step(monitor, dense, t_old, t_new, probe)


def _adaptive(
    rhs: Fn,
    monitor: Fn,
    s0: NDArray[np.float64],
    t_final: float,
    solver_cls: Any,
    rtol: float,
    atol: float,
    sample_dt: float,
    max_step: float,
    supervision: Supervision,
) -> Integration:
    progress, budget, probe = supervision.progress, supervision.budget, supervision.probe
    grid = _grid(t_final, sample_dt)
    counter = {"nfev": 0, "dense": 0}
    watch = Watch()

    def fun(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
        counter["nfev"] += 1
        out = rhs(t, y)[0]
        if not all_finite(out):
            watch.seen(t, y)
        return out

    def dense_output() -> Any:
        counter["dense"] += 1
        return solver.dense_output()

    ts: list[float] = [0.0]
    states: list[NDArray[np.float64]] = [s0.copy()]
    stats: dict[str, Any] = {"steps": 0}
    m0, start = _initial_stop(monitor, s0, probe)
    if start is not None:
        return Integration(np.array(ts), np.array(states), start[0], start[1], 0.0, stats)
    try:
        solver = solver_cls(fun, 0.0, s0, t_final, rtol=rtol, atol=atol, max_step=max_step)
    except NonFiniteTime:
        solver = None
    if solver is None or not all_finite(np.asarray(solver.f, dtype=float)):
        # the vector field is not finite at the initial state: no step can succeed
        stats["nfev"] = counter["nfev"]
        message = probe.message(0.0, s0, 0.0)
        return Integration(np.array(ts), np.array(states), Status.NON_FINITE, message, 0.0, stats)
    next_sample = 1
    status, message, t_event = Status.SUCCESS, "reached t_final", None
    accepted = 0
    while solver.status == "running":
        t_old, y_old = solver.t, solver.y.copy()
        msg, broken = watch.step(solver)
        stats["steps"] += 1
        if broken or solver.status == "failed" or not np.all(np.isfinite(solver.y)):
            # the last accepted state is kept; the cause is a domain edge next to it, else the
            # first non-finite evaluation, else the integrator's own failure
            watched = (watch.t, watch.y) if watch.t is not None and watch.y is not None else None
            status, message, t_event = _failed_step(monitor, m0, t_old, y_old, msg, watched,
                                                    probe)  # fmt: skip
            if ts[-1] < t_old:
                ts.append(t_old)
                states.append(y_old)
            accepted += solver.status != "failed" and not broken
            break
        accepted += 1
        t_new = solver.t
        if progress is not None:
            progress(t_new)
        margins = monitor(t_new, solver.y)[0]
        j = violation(margins)
        dense = None
        t_stop = t_new
        stop = None
        if j is not None:
            dense = dense_output()
            t_stop, y_stop, stop = _edge_stop(monitor, dense, t_old, t_new, margins, j, probe)
        else:
            over = budget.exceeded(stats["steps"], t_new, t_new - t_old)
            if over is not None:
                y_stop = solver.y.copy()
                stop = (Status.BUDGET_EXCEEDED, over, t_new)
        while next_sample < len(grid) and grid[next_sample] <= t_stop + 1e-12:
            if grid[next_sample] == t_new:
                y_s = solver.y.copy()
            else:
                dense = dense or dense_output()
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
    if solver_cls is DOP853:
        # each attempt evaluates 12 stages; the first derivative, the first step's probe and
        # 3 stages per dense output are the other evaluations
        attempts = (counter["nfev"] - 2 - 3 * counter["dense"]) // 12
        stats["rejected"] = attempts - accepted
    stats["accepted"] = accepted
    return Integration(np.array(ts), np.array(states), status, message, t_event, stats)


#: The compiled engine returns to Python after this many steps, or this much simulated time
#: (s), when there is a ``progress`` to call or a ``max_wall_time`` to check; without them,
#: after :data:`INTERRUPT_STEPS` steps (about 0.1 s of CPU), so that Ctrl-C interrupts a run.
CHUNK_STEPS, CHUNK_TIME, INTERRUPT_STEPS = 500, 0.5, 5000


def _adaptive_compiled(
    loop: CompiledLoop | BoundLoop,
    monitor: Fn,
    s0: NDArray[np.float64],
    t_final: float,
    rtol: float,
    atol: float,
    sample_dt: float,
    max_step: float,
    supervision: Supervision,
) -> Integration:
    """:func:`_adaptive` with DOP853 stepped in C (:mod:`tetherbar.sim.compiled`): the same
    steps, samples, events and messages; ``progress`` and the wall-clock budget are served
    every :data:`CHUNK_STEPS` steps or :data:`CHUNK_TIME` of simulated time."""
    progress, budget, probe = supervision.progress, supervision.budget, supervision.probe
    grid = _grid(t_final, sample_dt)
    stats: dict[str, Any] = {"steps": 0}
    m0, start = _initial_stop(monitor, s0, probe)
    if start is not None:
        return Integration(np.array([0.0]), s0[None].copy(), start[0], start[1], 0.0, stats)
    run = loop.start(
        s0, t_final, grid, rtol=max(rtol, SCIPY_MIN_RTOL), atol=atol, max_step=max_step,
        max_steps=budget.max_steps, default_steps=DEFAULT_STEPS,
        steps_per_second=STEPS_PER_SECOND,
    )  # fmt: skip
    status, message, t_event = Status.SUCCESS, "reached t_final", None
    extra: tuple[float, NDArray[np.float64]] | None = None  # a last state off the grid
    filled: int | None = None  # samples written here after an event, else by the C code
    if run.init() != Code.STARTED:
        status, message, t_event = Status.NON_FINITE, probe.message(0.0, s0, 0.0), 0.0
        code = Code.F0_BAD
    else:
        chunked = progress is not None or budget.max_wall_time is not None
        chunk_steps, chunk_time = (CHUNK_STEPS, CHUNK_TIME) if chunked else (INTERRUPT_STEPS,
                                                                             math.inf)  # fmt: skip
        code = Code.CHUNK
    while code == Code.CHUNK:
        code = run.advance(chunk_steps, run.t + chunk_time)
        steps = run.counts()["steps"]
        if code in (Code.SMALL, Code.BROKEN, Code.Y_BAD):
            t_old, y_old = (run.t_old, run.y_old) if code == Code.Y_BAD else (run.t, run.y)
            msg = {Code.SMALL: TOO_SMALL_STEP, Code.Y_BAD: None}.get(
                code, f"the integrator's step reached t = {run.broken_time}"
            )
            status, message, t_event = _failed_step(monitor, m0, t_old, y_old.copy(), msg,
                                                    run.watched, probe)  # fmt: skip
            extra = (t_old, y_old.copy())
            break
        if progress is not None:
            progress(run.t)
        if code == Code.EDGE:
            dense = run.dense()
            t_stop, y_stop, stop = _edge_stop(monitor, dense, run.t_old, run.t, run.margins,
                                              run.edge, probe)  # fmt: skip
            k = run.next_sample
            while k < len(grid) and grid[k] <= t_stop + 1e-12:
                run.samples[k] = run.y if grid[k] == run.t else dense(grid[k])
                k += 1
            filled = k
            status, message, t_event = stop
            extra = (t_stop, y_stop)
        elif code == Code.BUDGET:
            over = budget.steps_exceeded(steps, run.t, run.t - run.t_old)
            status, message, t_event = Status.BUDGET_EXCEEDED, str(over), run.t
            extra = (run.t, run.y.copy())
        elif code == Code.CHUNK:
            over = budget.wall_exceeded(steps, run.t)
            if over is not None:
                status, message, t_event = Status.BUDGET_EXCEEDED, over, run.t
                extra = (run.t, run.y.copy())
                break
    n = run.next_sample if filled is None else filled
    ts, states = grid[:n].copy(), run.samples[:n].copy()
    if extra is not None and ts[-1] < extra[0]:
        ts = np.append(ts, extra[0])
        states = np.vstack([states, extra[1]])
    counts = run.counts()
    accepted = counts["steps"] - (code in (Code.SMALL, Code.BROKEN))
    stats.update(steps=counts["steps"], nfev=counts["nfev"], rejected=counts["rejected"],
                 accepted=accepted)  # fmt: skip
    return Integration(ts, states, status, message, t_event, stats)


def _non_finite_in_step(
    monitor: Fn, dense: Any, t_old: float, t_new: float, probe: Probe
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


def _at_state(
    fn: Callable[[float, NDArray[np.float64]], Any], z: NDArray[np.float64]
) -> Callable[[float, NDArray[np.float64]], Any]:
    """``fn`` evaluated at the state ``z`` whatever state it is given."""
    return lambda t, s: fn(t, z)


@dataclass(frozen=True)
class ZeroOrderHold:
    """Sampled-data control: the command held for each period of ``1 / control_rate`` (s),
    the plant integrated by RK4 substeps of at most ``max_substep`` (s); the controller reads
    the state through the measurement ``noise`` (seeded), if any."""

    control_rate: float
    max_substep: float
    noise: Noise | None = None

    @quiet
    def integrate(
        self,
        controller: Any,
        fns: dict[str, Any],
        s0: NDArray[np.float64],
        t_final: float,
        progress: Callable[[float], None] | None,
        budget: Budget,
    ) -> Integration:
        """Fly the plant functions ``fns`` (:func:`tetherbar.sim.plant.plant_functions`);
        the record's ``applied`` holds what the plant applied."""
        period = 1.0 / self.control_rate
        n_steps = int(math.floor(t_final / period + 1e-9))
        n_sub = max(1, math.ceil(period / self.max_substep - 1e-9))
        h = period / n_sub
        rng = np.random.default_rng(self.noise.seed) if self.noise else None
        command, outputs, rk4, project = fns["command"], fns["outputs"], fns["rk4"], fns["project"]
        ts: list[float] = []
        states: list[NDArray[np.float64]] = []
        rec: dict[str, list[NDArray[np.float64]]] = {
            "U": [],
            "omega_r": [],
            "u": [],
            "tensions": [],
        }
        status, message, t_event = Status.SUCCESS, "reached t_final", None
        s = s0.copy()
        held: dict[str, Any] = {}

        def probe(zmeas: NDArray[np.float64]) -> Probe:
            """The controller's quantities are those of the measured state; the plant's are
            those of the true state under the held command."""
            stages: list[Stage] = [("the measured state", lambda t, s: zmeas)]
            stages += [(label, _at_state(fn, zmeas)) for label, fn in controller_stages(controller)]
            stages += [
                (
                    "the cable tensions (T1, T2)",
                    lambda t, s: outputs(t, s, held["U"], held["w"])[3],
                ),
                ("the RK4 substep", lambda t, s: rk4(t, s, held["U"], held["w"], h)[0]),
            ]
            return Probe(controller.reference, stages, ZBAR_SIZE)

        for k in range(n_steps + 1):
            t = k * period
            zmeas = s[:ZBAR_SIZE]
            if rng is not None and self.noise is not None:
                zmeas = project(noisy(zmeas, self.noise, rng))[0]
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
        stats = {"method": "zoh-rk4", "control_rate_hz": self.control_rate, "substeps": n_sub,
                 "steps": len(ts), "engine": "python"}  # fmt: skip
        return Integration(np.array(ts), np.array(states), status, message, t_event, stats, applied)
