"""Solvers: the adaptive integrator, the authors' Euler scheme and sampled-data control.

Each solver is a small frozen object holding its settings, with an ``integrate`` method that
returns an :class:`~tetherbar.sim.result.Integration` record (the samples and how the run
ended). They stop through :mod:`tetherbar.sim.events`, so a status reads the same whichever
solver produced it.

- :class:`Adaptive`: SciPy's DOP853 (or RK45, Radau), tolerance-controlled, sampled on a
  uniform grid from the dense output, the domain monitored at every accepted step (an event is
  located by root finding on the dense output).
- :class:`Euler`: ``s_{k+1} = Proj(s_k + dt F(t_k, s_k))`` (the paper's Section 8), sampled
  every step.
- :class:`ZeroOrderHold`: the controller's command held for each period, the plant integrated
  by RK4 substeps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import DOP853, RK45, Radau

from ..state import ZBAR_SIZE
from .events import (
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
    stats: dict[str, Any] = {"method": "euler", "dt": dt, "steps": count}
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
    ) -> Integration:
        """Integrate ``s' = rhs(t, s)[0]`` from ``s0``, watching ``monitor(t, s)[0]`` (the
        margins of :data:`tetherbar.sim.margins.MARGINS`, the first ones or all)."""
        run = _adaptive(
            rhs, monitor, s0, t_final, SOLVERS[self.method], self.rtol, self.atol,
            self.sample_dt, self.max_step, supervision,
        )  # fmt: skip
        run.stats.update({"method": self.method, "rtol": self.rtol, "atol": self.atol})
        return run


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
            return Integration(np.array(ts), np.array(states), Status.NON_FINITE, message, 0.0,
                               stats)  # fmt: skip
        return Integration(np.array(ts), np.array(states), MARGIN_STATUS[j],
                           domain_message(j, 0.0, float(m0[j])), 0.0, stats)  # fmt: skip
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
    while solver.status == "running":
        t_old, y_old = solver.t, solver.y.copy()
        msg, broken = watch.step(solver)
        stats["steps"] += 1
        if broken or solver.status == "failed" or not np.all(np.isfinite(solver.y)):
            # the last accepted state is kept; the cause is a domain edge next to it, else the
            # first non-finite evaluation, else the integrator's own failure
            edge = failure(monitor, m0, t_old, y_old, msg)
            if edge is not None:
                status, message, t_event = edge[0], edge[1], t_old
            elif watch.t is not None and watch.y is not None:
                status, t_event = Status.NON_FINITE, watch.t
                message = probe.message(watch.t, watch.y, t_old)
            else:
                status, t_event = Status.INTEGRATOR_FAILURE, t_old
                message = failure_message(t_old, msg, monitor, y_old)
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
    return Integration(np.array(ts), np.array(states), status, message, t_event, stats)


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
                 "steps": len(ts)}  # fmt: skip
        return Integration(np.array(ts), np.array(states), status, message, t_event, stats, applied)
