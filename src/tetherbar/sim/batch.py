"""Many closed-loop runs per call: :func:`simulate_many`.

A run of :func:`tetherbar.simulate` checks its arguments, looks up its closed loop and compiled
engine, integrates, evaluates every output at every sample and assembles a
:class:`~tetherbar.sim.result.SimulationResult`. Over many runs of one structure (one
controller, one plant) :func:`simulate_many` checks the arguments and looks the loop up once,
integrates each run in the compiled engine (:mod:`tetherbar.sim.compiled`), evaluates the
samples of many runs in one mapped call of the loop's ``sample`` function (blocks of
:data:`BLOCK` samples), and keeps of each
run its status, message, event time, solver statistics and the run metrics
(:data:`tetherbar.sim.metrics.METRICS`), computed from the same samples as
:func:`tetherbar.simulate`'s, so the same numbers; the whole result only when asked
(``results=True``). Memory is then flat in the number of runs but for these few numbers.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.controller import Controller
from ..control.rate_loop import RateLoopController
from ..control.torque import TorqueController
from ..model import check_admissible
from ..params import SystemParams
from ..state import ZBAR, ZBAR_SIZE, Z
from ..symbolic.backend import (
    FastFunction,
    bind,
    compile_function,
    compile_structure,
)
from ..symbolic.dynamics import constraint_residual
from .compiled import evaluate_samples, fast_loop
from .events import Supervision
from .loops import Loop, closed_loop, parametric_loop, sample_outputs
from .margins import MARGIN_NAMES
from .metrics import METRICS
from .protocol import PlantSpec, VehicleController, cached
from .result import Integration, SimulationResult, Status, assemble, reference_edge
from .simulate import _arguments, loop_probe, simulate

__all__ = ["BLOCK", "BatchResult", "sample_blocks", "simulate_many"]

#: Samples evaluated per mapped call of the loop's ``sample`` function: the samples of many
#: runs are packed into blocks of this size (the rest in powers of two), so a dozen mapped
#: functions serve runs of any length.
BLOCK = 2048

#: The metrics whose value is one number per vehicle (the others are one number per run).
_PER_VEHICLE = ("final_gamma_deg",)

#: The solver statistics kept per run, as in ``SimulationResult.stats``.
_STATS = ("steps", "nfev", "rejected", "accepted")
#: Statistics that are times of a run (not kept: its share is the metric ``wall_time_s``).
_TIMES = ("integration_s",)


@dataclass
class BatchResult:
    """How each run of :func:`simulate_many` ended, in the order of its initial states.

    Attributes
    ----------
    status : list of Status
    message : list of str
    t_event : ndarray, shape (n,)
        Time each run ended early, s; NaN after ``SUCCESS`` (``SimulationResult.t_event`` is
        None then).
    metrics : dict of str to ndarray
        The run metrics of :data:`tetherbar.sim.metrics.METRICS` by name: shape (n,), or
        (n, 2) for ``final_gamma_deg``; NaN where a metric is None or does not apply.
    stats : dict of str to ndarray
        Solver statistics per run (``steps``, ``nfev``, ``rejected``, ``accepted``; -1 where
        the solver does not report one).
    engine : list of str
        The engine of each run (``stats["engine"]`` of its result: ``"compiled"``,
        ``"scipy"``, ``"python"``).
    settings : list of dict
        The other statistics of each run's result that are not counts or times (``method``,
        ``rtol``, ``atol``, ``engine``...; one dict shared by the runs that have the same).
    mode : list of str
        Each run's controller mode.
    results : list of SimulationResult or None
        Each run's whole result (``results=True``), else None.
    structures : int
        Distinct groups of runs (a controller and the plant's parameters): closed loops looked
        up once each.
    wall_time_s : float
        Wall-clock time of the whole call, s (each run's share is ``metrics["wall_time_s"]``).
    """

    status: list[Status]
    message: list[str]
    t_event: NDArray[np.float64]
    metrics: dict[str, NDArray[np.float64]]
    stats: dict[str, NDArray[np.int64]]
    engine: list[str]
    mode: list[str]
    settings: list[dict[str, Any]]
    results: list[SimulationResult] | None = None
    structures: int = 0
    wall_time_s: float = 0.0

    def __len__(self) -> int:
        return len(self.status)

    def summary(self, i: int) -> dict[str, Any]:
        """Run ``i`` as :meth:`SimulationResult.summary` names it: status, message, mode, the
        metrics (None where NaN), the statistics as ``stats_<name>``."""
        out: dict[str, Any] = {
            "status": self.status[i].name,
            "message": self.message[i],
            "mode": self.mode[i],
        }
        for m in METRICS:
            v = self.metrics[m.name][i]
            if m.name in _PER_VEHICLE:
                out[m.name] = None if np.isnan(v).any() else [float(x) for x in v]
            else:
                out[m.name] = None if math.isnan(v) else float(v)
        for k, v in self.stats.items():
            if v[i] >= 0:
                out[f"stats_{k}"] = int(v[i])
        out.update({f"stats_{k}": v for k, v in self.settings[i].items()})
        return out


def _per_run(value: Any, n: int, name: str, kind: type, what: str) -> list[Any]:
    """``value`` for every run: one of ``kind`` for all, or a sequence of ``n`` of them."""
    if isinstance(value, kind):
        return [value] * n
    if isinstance(value, Sequence) and not isinstance(value, str):
        items = list(value)
        if len(items) != n:
            raise ValueError(
                f"{name} must be one {what} or a sequence of one per initial state ({n}), got "
                f"a sequence of {len(items)}"
            )
        for i, item in enumerate(items):
            if not isinstance(item, kind):
                raise TypeError(f"{name}[{i}] must be a {what}, got {type(item).__name__}")
        return items
    raise TypeError(
        f"{name} must be a {what} or a sequence of them (one per initial state), got "
        f"{type(value).__name__}"
    )


def _initial_states(initial_states: Any) -> list[Any]:
    if isinstance(initial_states, np.ndarray):
        if initial_states.ndim != 2:
            raise ValueError(
                "initial_states must be an array of shape (n, 30) (one state per row) or a "
                f"sequence of states, got an array of shape {initial_states.shape}"
            )
        return list(initial_states)
    if isinstance(initial_states, (str, bytes)) or not isinstance(initial_states, Sequence):
        raise TypeError(
            "initial_states must be an array of shape (n, 30) or a sequence of states, got "
            f"{type(initial_states).__name__}"
        )
    return list(initial_states)


@dataclass
class _Pending:
    """Runs integrated whose samples are not yet evaluated."""

    runs: list[tuple[int, Integration, float, Any, SystemParams]] = field(default_factory=list)
    samples: int = 0


def simulate_many(
    params: SystemParams | Sequence[SystemParams],
    controller: Controller | VehicleController | Sequence[Controller | VehicleController],
    initial_states: ArrayLike | Sequence[ArrayLike],
    t_final: float,
    *,
    results: bool = False,
    progress: Callable[[int, int], None] | None = None,
    **options: Any,
) -> BatchResult:
    """Fly many runs, each as :func:`tetherbar.simulate` would, and keep how each ended.

    Parameters
    ----------
    params : SystemParams or sequence of SystemParams
        The plant of every run, or one per run (parameter mismatch).
    controller : Controller or VehicleController, or a sequence of them
        The controller of every run, or one per run.
    initial_states : array_like, shape (n, 30), or sequence of n states
        Each run's initial ``zbar``, on the manifold of its plant (checked, all of them before
        any run starts; the message names the index).
    t_final : float
        Duration of every run, s.
    results : bool
        Keep each run's whole :class:`~tetherbar.sim.result.SimulationResult` too
        (:attr:`BatchResult.results`); memory then grows with the number of runs and samples.
    progress : callable, optional
        ``progress(done, n)`` after each run.
    **options
        Any keyword of :func:`tetherbar.simulate` but ``progress`` (``method``, ``rtol``,
        ``atol``, ``sample_dt``, ``dt``, ``max_step``, ``plant``, ``max_steps``,
        ``max_wall_time``, ``engine``), the same for every run.

    Returns
    -------
    BatchResult
        Statuses, messages, event times, metrics and statistics by run, in order.

    Notes
    -----
    Runs are grouped by controller and plant parameters: the closed loop of each group is
    looked up once, and its runs share it. With ``compiled=True`` the generated code takes the
    numbers (parameters, gains, the reference's coefficients) as an input, so groups that
    differ only in their numbers share one compiled library per structure (mode, throttle,
    reference class: :func:`tetherbar.sim.loops.parametric_loop`): a sequence of
    ``SystemParams`` or of controllers compiles nothing after the first, and a group of such
    a structure binds its functions to its numbers (:func:`batch_loop`) instead of building its
    own closed loop (about 5 ms per controller instead of 40). A custom reference,
    or ``Controller(..., fold_numbers=True)``, keeps its numbers in the code: one compile per
    controller and plant then (cached on disk). :attr:`BatchResult.structures` counts the
    groups.

    The batched path (one argument check, samples of many runs evaluated in one mapped call,
    no whole result unless asked) is that of the compiled engine on the paper's plant (a
    :class:`tetherbar.Controller` with ``compiled=True``, method DOP853, no plant options);
    every other run (``engine="scipy"``, plant options, the Euler scheme, another controller,
    a rigid vehicles' law, which compiles once per structure too) is one call of
    :func:`tetherbar.simulate`. Either way each run's status, message, event
    time and metrics are those :func:`tetherbar.simulate` gives it (the same samples, the same
    arithmetic), wall time excepted: a run's ``wall_time_s`` is its integration and its share
    of the batched evaluation.

    Examples
    --------
    >>> import numpy as np, tetherbar as tb
    >>> p = tb.SystemParams.paper()
    >>> ctrl = tb.Controller(p, tb.Gains.paper(p), tb.reference.Circle())
    >>> starts = np.stack([ctrl.equilibrium(0.0)] * 2)
    >>> batch = tb.simulate_many(p, ctrl, starts, 0.5)
    >>> [s.name for s in batch.status], batch.metrics["tension_min_N"].shape
    (['SUCCESS', 'SUCCESS'], (2,))
    """
    wall0 = time.perf_counter()
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a function of (done, n) or None, got "
                        f"{type(progress).__name__}")  # fmt: skip
    starts = _initial_states(initial_states)
    n = len(starts)
    plants = _per_run(params, n, "params", SystemParams, "tetherbar.SystemParams")
    if isinstance(controller, Sequence) and not isinstance(controller, str):
        ctrls = list(controller)
        if len(ctrls) != n:
            raise ValueError(
                "controller must be one controller or a sequence of one per initial state "
                f"({n}), got a sequence of {len(ctrls)}"
            )
    else:
        ctrls = [controller] * n
    groups: dict[tuple[int, SystemParams], list[int]] = {}
    for i in range(n):
        groups.setdefault((id(ctrls[i]), plants[i]), []).append(i)
    out = _Collector(n, results)
    done = 0
    # every argument and every initial state is checked before any run starts
    plans = [_plan(plants[idx[0]], ctrls[idx[0]], t_final, options) for idx in groups.values()]
    checked = {
        i: check_admissible(plants[i], f"initial_states[{i}]", starts[i], ZBAR_SIZE)
        for i in range(n)
        if _zbar_start(ctrls[i], options)
    }
    for idx, plan in zip(groups.values(), plans, strict=True):
        ctrl, plant = ctrls[idx[0]], plants[idx[0]]
        if plan is None:
            for i in idx:
                t0 = time.perf_counter()
                res = simulate(plant, ctrl, checked.get(i, starts[i]), t_final, **options)
                out.add(i, res, time.perf_counter() - t0)
                done += 1
                if progress is not None:
                    progress(done, n)
            continue
        pending = _Pending()
        for i in idx:
            t0 = time.perf_counter()
            run = plan.integrate(checked[i])
            pending.runs.append((i, run, time.perf_counter() - t0, ctrl, plant))
            pending.samples += len(run.t)
            if pending.samples >= BLOCK:
                done += _flush(plan, pending, out, progress, done, n)
        done += _flush(plan, pending, out, progress, done, n)
    return out.result(len(groups), time.perf_counter() - wall0)


@dataclass
class _Plan:
    """One structure's closed loop on the compiled engine, its arguments checked once."""

    loop: Any
    probe: Any
    fast: Any
    args: Any
    #: :func:`metrics_function` of the structure, compiled
    metrics: Any
    reference: Any

    def integrate(self, s0: NDArray[np.float64]) -> Integration:
        args = self.args
        supervision = Supervision(args.budget(), self.probe, None)
        return args.adaptive().integrate(
            self.loop.fast_rhs, self.loop.fast_monitor, s0, args.t_final, supervision, self.fast
        )


#: :func:`tetherbar.simulate`'s keyword arguments and their defaults (``progress`` excepted).
_DEFAULTS: dict[str, Any] = {
    name: p.default
    for name, p in inspect.signature(simulate).parameters.items()
    if p.kind is inspect.Parameter.KEYWORD_ONLY and name != "progress"
}


def _zbar_start(ctrl: Any, options: dict[str, Any]) -> bool:
    """Whether a run's initial state is a ``zbar`` that ``simulate`` checks on the manifold
    (not a rigid vehicle's 48-state, nor a :class:`PlantSpec`'s own)."""
    return not isinstance(ctrl, (TorqueController, RateLoopController)) and not isinstance(
        options.get("plant"), PlantSpec
    )


def _plan(plant: SystemParams, ctrl: Any, t_final: float, options: dict[str, Any]) -> _Plan | None:
    """The batched plan of a structure, or None when its runs go through ``simulate``."""
    for k in options:
        if k not in _DEFAULTS:
            raise TypeError(
                f"simulate_many got an unexpected keyword argument {k!r:.40}: expected one of "
                f"{', '.join(_DEFAULTS)}, results or progress"
            )
    kw = _DEFAULTS | {k: v for k, v in options.items() if k != "engine"}
    kw.pop("engine")
    args = _arguments(plant, ctrl, t_final, progress=None, engine_arg=options.get("engine"), **kw)
    if (args.engine != "compiled" or args.plant_kind != "loop" or args.method != "DOP853"
            or not isinstance(ctrl, Controller)):  # fmt: skip
        return None  # a rigid vehicles' law among them: simulate's rigid plant
    loop = cached(ctrl, "batch-loop", plant, lambda: batch_loop(ctrl, plant))
    fast = fast_loop(ctrl, ("loop", plant, "vehicle"), loop.rhs, loop.monitor, args,
                     parametric=lambda: parametric_loop(ctrl, plant, "vehicle"))  # fmt: skip
    if fast is None:  # no compiler: simulate's fallback, and its one warning
        return None
    metrics = cached(ctrl, "batch-metrics", plant, lambda: metrics_function(ctrl, plant, loop))
    return _Plan(loop, loop_probe(ctrl, loop, "vehicle"), fast, args, metrics, ctrl.reference)


def batch_loop(ctrl: Controller, plant: SystemParams) -> Loop:
    """The vehicle loop of ``ctrl`` on ``plant`` for a batch: where its numbers are an input
    (:func:`tetherbar.sim.loops.parametric_loop`), the structure's compiled functions bound to
    this controller's and plant's numbers, without the loop's graphs with the numbers folded
    in (which :func:`~tetherbar.sim.loops.closed_loop` builds, about 35 ms per controller on
    the paper's loop: most of a batch's cost per controller over varying gains); otherwise the
    closed loop itself. The functions are those :func:`tetherbar.simulate` calls (the same
    libraries, the same numbers), so the runs are the same."""
    form = parametric_loop(ctrl, plant, "vehicle")
    if form is None:
        return closed_loop(ctrl, plant, "vehicle")
    bound = {name: form.bound(name) for name in form.functions}
    return Loop(
        kind="vehicle", size=ZBAR_SIZE, rhs=bound["rhs"], monitor=bound["monitor"],
        sample=bound["sample"], euler=bound["euler"], fast_rhs=FastFunction(bound["rhs"]),
        fast_monitor=FastFunction(bound["monitor"]), fast_euler=FastFunction(bound["euler"]),
    )  # fmt: skip


#: The outputs of the loop's ``sample`` function that the run metrics read at every sample (the
#: others only at a run's last one).
METRIC_OUTPUTS = ("tensions", "n_dot_r", "T_cl_norm", "e_p", "ref_p", "ref_n", "drift")


def metrics_function(ctrl: Controller, plant: SystemParams, loop: Loop) -> ca.Function:
    """The outputs :data:`METRIC_OUTPUTS` of the loop's ``sample`` function, compiled (a
    fifth of ``sample``'s cost: measured 1.4 against 6.3 us per sample on the paper's loop, most
    of ``sample`` being the Lyapunov functions, which no metric reads).

    Where the loop's numbers are an input (:func:`tetherbar.sim.loops.parametric_loop`) it is
    compiled once per structure and process and bound to this controller's and plant's
    numbers, as the loop's own functions are; otherwise (a custom reference, ``fold_numbers``)
    it is built from the same formulas (the loop's ``monitor``, the reference, the residual)
    with the numbers folded in. Either way its values are ``sample``'s to rounding (the same
    operations, their common subexpressions shared); the metrics of a run's last sample (final
    errors and angles) are read from ``sample`` itself, so they are the same to the bit."""
    form = parametric_loop(ctrl, plant, "vehicle")
    if form is not None:
        sample = form.functions["sample"]
        shared = compile_structure((form.structure, "batch_metrics"), lambda: _picked(sample))
        return bind(shared, form.values)
    t = ca.SX.sym("t")
    s = ca.SX.sym("zbar", ZBAR_SIZE)
    margins = loop.monitor(t, s)
    index = {name: k for k, name in enumerate(MARGIN_NAMES)}
    ref_p = ctrl.reference.position(t)
    outputs = {
        "tensions": margins[index["T1"] : index["T2"] + 1],
        "n_dot_r": margins[index["n1_dot_r1"] : index["n2_dot_r2"] + 1],
        "T_cl_norm": margins[index["T1cl_norm"] : index["T2cl_norm"] + 1],
        "e_p": s[ZBAR.z][Z.p] - ref_p,
        "ref_p": ref_p,
        "ref_n": ctrl.reference.direction(t),
        "drift": ca.mmax(ca.fabs(constraint_residual(plant, s))),
    }
    values = [outputs[k] for k in METRIC_OUTPUTS]
    shared_values = ca.cse(values) if hasattr(ca, "cse") else values
    fn = ca.Function("batch_metrics", [t, s], shared_values, ["t", "s"], list(METRIC_OUTPUTS))
    return compile_function(fn)


def _picked(sample: ca.Function) -> ca.Function:
    """``sample`` with only the outputs :data:`METRIC_OUTPUTS`, its common subexpressions
    computed once."""
    ins = sample.sx_in()
    outs = dict(zip(sample.name_out(), sample.call(ins), strict=True))
    values = [outs[k] for k in METRIC_OUTPUTS]
    shared = ca.cse(values) if hasattr(ca, "cse") else values
    return ca.Function("batch_metrics", ins, shared, sample.name_in(), list(METRIC_OUTPUTS))


def sample_blocks(total: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of the mapped calls over ``total`` samples: blocks of :data:`BLOCK`,
    then the rest in powers of two (no padding; at most a dozen sizes of mapped function, each
    built once)."""
    out = []
    start = 0
    while total - start >= BLOCK:
        out.append((start, start + BLOCK))
        start += BLOCK
    size = BLOCK // 2
    while start < total:
        if total - start >= size:
            out.append((start, start + size))
            start += size
        size //= 2
    return out


def _evaluate(
    function: Any, ts: NDArray[np.float64], states: NDArray[np.float64], loop: Loop
) -> dict[str, NDArray[np.float64]]:
    """``function``'s named outputs at every sample, in blocks (:func:`sample_blocks`)."""
    parts = [evaluate_samples(function, ts[a:b], states[a:b]) for a, b in sample_blocks(len(ts))]
    found = [q for q in parts if q is not None]
    if len(found) < len(parts):  # a sparse output: simulate's own sampling
        return sample_outputs(loop, ts, states)
    return {k: np.concatenate([q[k] for q in found]) for k in found[0]}


def _flush(
    plan: _Plan,
    pending: _Pending,
    out: _Collector,
    progress: Callable[[int, int], None] | None,
    done: int,
    n: int,
) -> int:
    """Evaluate the samples of the pending runs, blocks of :data:`BLOCK` at a time, and keep
    each run's numbers; returns how many runs were kept.

    Without whole results the samples go through :func:`metrics_function` and only each run's
    last sample through the loop's ``sample`` (the other outputs of the result assembled to
    compute the metrics are NaN and never returned): what the metrics read is there."""
    if not pending.runs:
        return 0
    t0 = time.perf_counter()
    runs = pending.runs
    ts = np.concatenate([run.t for _, run, _, _, _ in runs])
    states = np.concatenate([run.states for _, run, _, _, _ in runs])
    ends = np.cumsum([len(run.t) for _, run, _, _, _ in runs])
    light = out.results is None and plan.metrics is not None
    if light:
        final = _evaluate(plan.loop.sample, ts[ends - 1], states[ends - 1], plan.loop)
        every = _evaluate(plan.metrics, ts, states, plan.loop)
    else:
        every = _evaluate(plan.loop.sample, ts, states, plan.loop)
    share = (time.perf_counter() - t0) / len(ts)
    kept = 0
    for j, (i, run, integration_s, ctrl, plant) in enumerate(runs):
        a0 = time.perf_counter()
        start, stop = int(ends[j] - len(run.t)), int(ends[j])
        if light:
            outputs = _light_outputs(final, every, j, start, stop)
            if reference_edge(plan.reference, run.t, outputs, run.t_event) is not None:
                # the result stops before the last sample: every output of its samples
                outputs = _evaluate(plan.loop.sample, run.t, run.states, plan.loop)
        else:
            outputs = {k: v[start:stop] for k, v in every.items()}
        res = assemble(
            run, outputs, vehicle=True, mode=ctrl.mode, wall0=a0, reference=ctrl.reference,
            d_i=(plant.d1, plant.d2),
        )  # fmt: skip
        out.add(i, res, integration_s + share * len(run.t) + (time.perf_counter() - a0))
        kept += 1
        if progress is not None:
            progress(done + kept, n)
    pending.runs.clear()
    pending.samples = 0
    return kept


def _light_outputs(
    final: dict[str, NDArray[np.float64]],
    every: dict[str, NDArray[np.float64]],
    j: int,
    start: int,
    stop: int,
) -> dict[str, NDArray[np.float64]]:
    """Run ``j``'s outputs: those of :func:`metrics_function` at each sample, every output of
    ``sample`` at its last one, NaN elsewhere."""
    outputs = {}
    for k, last in final.items():
        if k in every:
            arr = every[k][start:stop].copy()
        else:
            arr = np.full((stop - start, last.shape[1]), np.nan)
        arr[-1] = last[j]
        outputs[k] = arr
    return outputs


class _Collector:
    """The numbers kept of each run, by index."""

    def __init__(self, n: int, keep: bool) -> None:
        self.status: list[Status | None] = [None] * n
        self.message = [""] * n
        self.engine = [""] * n
        self.mode = [""] * n
        self.t_event = np.full(n, np.nan)
        self.metrics = {
            m.name: np.full((n, 2) if m.name in _PER_VEHICLE else n, np.nan) for m in METRICS
        }
        self.stats = {k: np.full(n, -1, dtype=np.int64) for k in _STATS}
        self.settings: list[dict[str, Any]] = [{}] * n
        self._shared: dict[Any, dict[str, Any]] = {}
        self.results: list[SimulationResult | None] | None = [None] * n if keep else None

    def add(self, i: int, res: SimulationResult, wall_time_s: float) -> None:
        res.wall_time_s = wall_time_s
        self.status[i], self.message[i], self.mode[i] = res.status, res.message, res.mode
        self.engine[i] = str(res.stats.get("engine", ""))
        if res.t_event is not None:
            self.t_event[i] = res.t_event
        for m in METRICS:
            if m.applies(res):
                value = m.value(res)
                if value is not None:
                    self.metrics[m.name][i] = value
        other = {}
        for k, v in res.stats.items():
            if k in _STATS:
                self.stats[k][i] = int(v)
            elif k not in _TIMES:
                other[k] = v
        key = repr(sorted(other.items()))
        self.settings[i] = self._shared.setdefault(key, other)
        if self.results is not None:
            self.results[i] = res

    def result(self, structures: int, wall_time_s: float) -> BatchResult:
        assert all(s is not None for s in self.status)
        results = None
        if self.results is not None:
            results = [r for r in self.results if r is not None]
        return BatchResult(
            status=[s for s in self.status if s is not None],
            message=self.message,
            t_event=self.t_event,
            metrics=self.metrics,
            stats=self.stats,
            engine=self.engine,
            mode=self.mode,
            settings=self.settings,
            results=results,
            structures=structures,
            wall_time_s=wall_time_s,
        )
