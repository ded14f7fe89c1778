"""How a run ends: the domain's edges, non-finite values and budgets, with their messages.

Every simulator (adaptive, Euler, sampled-data, hybrid) stops through the functions here, so a
status means the same thing and reads the same way whichever engine produced it.

- **Domain edges** (the table of :mod:`tetherbar.sim.margins`): a margin reaching its
  threshold is located on the dense output (:func:`locate`); an integrator failure next to an
  edge names that edge (:func:`failure`).
- **Non-finite values**: the first non-finite evaluation is recorded (:class:`Watch`) and
  explained (:class:`Probe`): the first quantity that is not finite, in causal order (the
  state, the reference, the controller's desired forces and inputs, the tensions, the state
  derivative), so that a NaN in the reference is not reported as a slack cable.
- **Budgets** (:class:`Budget`): integrator steps and wall-clock time.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..state import ZBAR, ZBAR_SIZE
from .margins import MARGIN_NAMES, MARGINS, THRESHOLDS
from .protocol import graph
from .result import REFERENCE_ADVICE, Status

__all__ = [
    "ILL_POSED_TIE",
    "NEAR_EDGE",
    "DEFAULT_STEPS",
    "STEPS_PER_SECOND",
    "MAX_SAMPLES",
    "first_dip",
    "Budget",
    "Watch",
    "Probe",
    "Supervision",
]

#: A tension reaching zero with ``|T_icl|`` below this (N) is reported as ``ILL_POSED``.
ILL_POSED_TIE = 1e-6
#: On an integrator failure, a margin below this fraction of its initial value names the edge.
NEAR_EDGE = 0.05

#: Step budget of the adaptive integrators when ``max_steps`` is not given: this many steps,
#: plus :data:`STEPS_PER_SECOND` per simulated second reached. The paper's circle takes 36
#: steps per simulated second at ``rtol = 1e-10`` (73 at ``1e-12``): a run slower than that by
#: two orders of magnitude, or one that makes no progress (a stiff problem: a vehicle of
#: ``1e-9`` kg takes steps of ``4e-10`` s), stops after a few seconds of wall time.
DEFAULT_STEPS = 5_000
#: See :data:`DEFAULT_STEPS`.
STEPS_PER_SECOND = 10_000
#: Most samples a result may hold (checked before anything is allocated): about 0.5 GB of
#: result arrays (65 numbers per sample), e.g. 10^4 s sampled every 10 ms.
MAX_SAMPLES = 1_000_000


# --- domain edges --------------------------------------------------------------------------


_ZEROS: dict[int, NDArray[np.float64]] = {}
F = TypeVar("F", bound=Callable[..., Any])
#: ``monitor(t, s)[0]``: the margins of :data:`tetherbar.sim.margins.MARGINS` at ``(t, s)``
#: (a compiled CasADi function or a Python callable).
Monitor = Callable[..., Any]


def quiet(fn: F) -> F:
    """Run ``fn`` without NumPy's floating-point warnings: a run reports its non-finite values
    in its status (``inf * 0`` in :func:`all_finite` is how they are found)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with np.errstate(invalid="ignore", over="ignore"):
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def all_finite(values: NDArray[np.float64]) -> bool:
    """True when every entry is finite: ``values . 0`` is 0 then, NaN otherwise (one dot
    product, cheap on the hot path, and it cannot overflow)."""
    n = values.shape[0]
    zeros = _ZEROS.get(n)
    if zeros is None:
        zeros = _ZEROS[n] = np.zeros(n)
    return values.dot(zeros) == 0.0


def violation(margins: NDArray[np.float64]) -> int | None:
    """Index of the first margin at or past its threshold (or non-finite), else None."""
    bad = ~(margins > THRESHOLDS[: len(margins)])
    return int(np.flatnonzero(bad)[0]) if bad.any() else None


def domain_message(index: int, t: float, value: float) -> str:
    """The message of a run that reached the edge ``MARGIN_NAMES[index]`` at ``t``."""
    margin = MARGINS[index]
    return (
        f"{margin.status.name} at t = {t:.4f} s: {margin.message} ({margin.name} = "
        f"{value:.3g}); the trajectory up to that time is kept. Try: {margin.advice}."
    )


def failure(
    monitor: Monitor,
    m0: NDArray[np.float64],
    t: float,
    y: NDArray[np.float64],
    msg: str | None,
    edges: Iterable[int] | None = None,
) -> tuple[Status, str] | None:
    """The domain edge next to which the integrator failed after ``(t, y)``, or None.

    The solution of the closed loop ceases to exist where the law leaves its domain (e.g.
    ``U_i = (n_i . ucl_i)/(n_i . r_i)`` grows without bound as ``n_i . r_i -> 0``): the
    integrator then fails just before the edge. A margin among ``edges`` (default: every
    margin the monitor returns) already below :data:`NEAR_EDGE` of its initial value is
    reported as the cause.
    """
    margins = monitor(t, y)[0]
    n = len(margins)
    thresholds = THRESHOLDS[:n]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = (margins - thresholds) / (m0 - thresholds)
    candidates = [
        k for k in (range(n) if edges is None else edges) if k < n and ratio[k] < NEAR_EDGE
    ]
    if not candidates:
        return None
    j = min(candidates, key=lambda k: ratio[k])
    margin = MARGINS[j]
    name = margin.name
    text = (
        f"{margin.status.name} at t = {t:.4f} s: {margin.message}: the solution ceases to "
        f"exist as {name} -> 0 ({name} = {margins[j]:.3g} at the last accepted step, "
        f"{ratio[j]:.1%} of its initial value; the integrator stopped: {msg})"
    )
    return margin.status, f"{text}; the trajectory up to that time is kept. Try: {margin.advice}."


def failure_message(t: float, msg: str | None, monitor: Monitor, y: Any) -> str:
    """The message of an integrator failure away from every edge."""
    margins = monitor(t, y)[0]
    names = MARGIN_NAMES[: len(margins)]
    detail = ", ".join(f"{n} = {v:.3g}" for n, v in zip(names, margins, strict=True))
    return (
        f"INTEGRATOR_FAILURE at t = {t:.4f} s: {msg or 'the step failed'} ({detail}); the "
        f"trajectory up to that time is kept. Try: {Status.INTEGRATOR_FAILURE.advice}."
    )


#: Root finding in time to the last bit: an absolute ``xtol`` (as 1e-12 was) is coarse on the
#: short steps an integrator takes next to a singular edge, where the margin moves fast: a step
#: of 5e-11 s left ``n . r`` at 4.6e-5 instead of zero.
CROSSING_XTOL, CROSSING_RTOL = 1e-300, 4.0 * float(np.finfo(float).eps)


def crossing_time(
    g: Callable[..., float], t_old: float, t_new: float, args: tuple[Any, ...] = ()
) -> float:
    """The time in ``[t_old, t_new]`` at which ``g`` changes sign, to machine precision."""
    return float(brentq(g, t_old, t_new, args=args, xtol=CROSSING_XTOL, rtol=CROSSING_RTOL))


def locate(monitor: Monitor, dense: Any, t_old: float, t_new: float, j: int) -> tuple[float, int]:
    """Earliest time in ``(t_old, t_new]`` at which some margin crosses its threshold (the
    margins the monitor returns: a prefix of :data:`tetherbar.sim.margins.MARGINS`)."""

    def g(t: float, k: int) -> float:
        value = monitor(t, dense(t))[0][k] - THRESHOLDS[k]
        return float(value) if np.isfinite(value) else -1.0

    best_t, best_j = t_new, j
    for k in range(len(monitor(t_new, dense(t_new))[0])):
        if g(t_new, k) > 0.0:
            continue
        if g(t_old, k) <= 0.0:
            t_k = t_old
        else:
            t_k = crossing_time(g, t_old, t_new, args=(k,))
        if t_k < best_t:
            best_t, best_j = t_k, k
    if best_j in (0, 1):
        # a tension T_i = n_i . T_icl also reaches zero when T_icl itself vanishes: that is
        # the desired force leaving the law's domain, not the cable alone going slack
        cl_norm = float(monitor(best_t, dense(best_t))[0][4 + best_j])
        if cl_norm <= ILL_POSED_TIE:
            best_j = 4 + best_j
    return best_t, best_j


def first_dip(
    g: Callable[[float], float], t_old: float, t_new: float, threshold: float, rate: float
) -> float | None:
    """The earliest time in ``(t_old, t_new]`` at which ``g`` reaches ``threshold``, to machine
    precision, or None; ``g(t_old)`` is above it and ``rate`` bounds ``|g'|`` on the interval.

    For a margin that is a norm (``|Pi(r_i) c_i|``): it does not change sign where its vector
    passes through zero, it touches zero and rises again, often inside one step, so a check at
    the ends of the steps misses it. Branch and bound: an interval whose end values ``g_a``,
    ``g_b`` leave no room for a dip (``(g_a + g_b - rate (b - a)) / 2`` above ``threshold``)
    is dropped, any other is halved, the earlier half first, down to the spacing of the floats;
    the first point at or below ``threshold`` brackets the crossing, found by
    :func:`crossing_time`. Exact when ``rate`` is a bound. Two evaluations for an interval far
    from the edge; near it, a few per halving level (the halves within about ``rate`` times
    their width of the dip survive), about 30 levels from a step of 1e-3 s to the dip.
    """

    def h(t: float) -> float:
        value = g(t) - threshold
        return value if math.isfinite(value) else -1.0

    if not math.isfinite(rate):
        raise ValueError(f"rate must be a finite bound on |g'|, got {rate!r:.80}")
    eps = float(np.finfo(float).eps)
    stack = [(t_old, h(t_old), t_new, h(t_new))]
    while stack:
        a, ha, b, hb = stack.pop()
        if hb <= 0.0:
            return crossing_time(h, a, b)
        if 0.5 * (ha + hb - rate * (b - a)) > 0.0 or b - a <= 4.0 * eps * max(abs(a), abs(b)):
            continue
        m = 0.5 * (a + b)
        hm = h(m)
        if hm <= 0.0:
            return crossing_time(h, a, m)
        stack.append((m, hm, b, hb))  # the later half after the earlier one
        stack.append((a, ha, m, hm))
    return None


def first_non_finite_time(
    finite_at: Callable[[float], bool], t_old: float, t_new: float
) -> tuple[float, float]:
    """``(t_ok, t_bad)``: bisection of ``(t_old, t_new]`` for where values turn non-finite
    (``finite_at(t_old)`` is true, ``finite_at(t_new)`` false), to 1e-12 relative."""
    lo, hi = t_old, t_new
    while hi - lo > 1e-12 * max(1.0, abs(hi)):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        if finite_at(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


# --- non-finite values ------------------------------------------------------------------------


class NonFiniteTime(Exception):
    """Raised from inside a vector field called at a non-finite time: the integrator's step
    size went non-finite, no step can succeed, and SciPy would loop forever."""


class Watch:
    """Records the earliest non-finite evaluation of a vector field since the last reset.

    Call :meth:`seen` when an evaluation at ``(t, y)`` returned a non-finite value.
    """

    def __init__(self) -> None:
        self.t: float | None = None
        self.y: NDArray[np.float64] | None = None

    def reset(self) -> None:
        self.t = self.y = None

    def seen(self, t: float, y: NDArray[np.float64]) -> None:
        if not math.isfinite(t):
            raise NonFiniteTime(f"the integrator's step reached t = {t}")
        if self.t is None or t < self.t:
            self.t, self.y = float(t), np.array(y, dtype=float)

    def step(self, solver: Any) -> tuple[str | None, bool]:
        """Reset, then take one step of the SciPy ``solver``: ``(its message, broken)``, broken
        when the step reached a non-finite time (:class:`NonFiniteTime`)."""
        self.reset()
        try:
            return solver.step(), False
        except NonFiniteTime as exc:
            return str(exc), True


Stage = tuple[str, Callable[[float, NDArray[np.float64]], Any]]


def _fmt(values: NDArray[np.float64]) -> str:
    return np.array2string(values, precision=4, threshold=12, edgeitems=3)


_STATE_NAMES = ("p", "n", "p1", "p2", "v", "omega", "v1", "v2", "r1", "r2")


def _state_detail(s: NDArray[np.float64], size: int) -> str | None:
    bad = ~np.isfinite(s)
    if not bad.any():
        return None
    names = [
        n for n in _STATE_NAMES if getattr(ZBAR, n).stop <= size and bad[getattr(ZBAR, n)].any()
    ]
    if bad[ZBAR_SIZE:].any():
        names.append("the actuator states")
    return f"non-finite in {', '.join(names)}"


class Probe:
    """Names the first non-finite quantity at ``(t, s)``, in causal order.

    Parameters
    ----------
    reference : PoseReference
    stages : list of (label, function)
        After the state and the reference: ``function(t, s)`` returns the values of the
        quantity called ``label`` (evaluated only when the earlier ones are finite).
    state_size : int
        Length of the layout ``s`` starts with (30 for ``zbar``, 24 for ``z``).
    """

    def __init__(
        self,
        reference: Any,
        stages: list[Stage],
        state_size: int,
    ) -> None:
        self.reference = reference
        self.stages = stages
        self.state_size = state_size

    def explain(self, t: float, s: NDArray[np.float64]) -> tuple[str, bool]:
        """``(what, is_reference)``: the first quantity that is not finite and its values."""
        detail = _state_detail(np.asarray(s, dtype=float), self.state_size)
        if detail is not None:
            return f"the state ({detail})", False
        ref = self.reference.non_finite_at(t) if math.isfinite(t) else f"t = {t}"
        if ref is not None:
            return f"the reference {self.reference.name!r}: {ref}", True
        for label, fn in self.stages:
            values = np.asarray(fn(t, s), dtype=float).ravel()
            if not np.all(np.isfinite(values)):
                return f"{label} = {_fmt(values)}", False
        return "a value inside the integrator's step (every quantity is finite at the probe)", False

    def message(self, t: float, s: NDArray[np.float64], t_kept: float) -> str:
        """The message of a run that met a non-finite value at ``(t, s)``."""
        what, is_reference = self.explain(t, s)
        tip = REFERENCE_ADVICE if is_reference else Status.NON_FINITE.advice
        return (
            f"NON_FINITE at t = {t:.4f} s: the first quantity that is not finite is {what}; "
            f"the trajectory up to t = {t_kept:.4f} s is kept. Try: {tip}."
        )


def controller_stages(controller: Any) -> list[Stage]:
    """Probe stages of the vehicle controller at ``(t, zbar)``, in the order it computes them:
    desired cable forces, desired vehicle forces, thrusts, thrust-direction rates."""
    diag = graph(controller, "diagnostics")
    cache: dict[tuple[float, bytes], Any] = {}

    def d(t: float, s: NDArray[np.float64], key: str) -> Any:
        k = (t, s[:ZBAR_SIZE].tobytes())
        if k not in cache:
            cache.clear()
            cache[k] = diag(t=t, zbar=s[:ZBAR_SIZE])
        return np.asarray(cache[k][key], dtype=float)

    return [
        ("the desired cable forces (T1cl, T2cl)", lambda t, s: d(t, s, "T_cl")),
        ("the desired vehicle forces ucl", lambda t, s: d(t, s, "ucl")),
        ("the thrusts U", lambda t, s: d(t, s, "U")),
        ("the thrust-direction rates omega_r", lambda t, s: d(t, s, "omega_r")),
    ]


def vehicle_stages(
    controller: Any, tensions: Callable[[float, Any], Any], rhs: Callable[[float, Any], Any]
) -> list[Stage]:
    """Probe stages of a vehicle loop: the controller's quantities, then the plant's."""
    return [
        *controller_stages(controller),
        ("the cable tensions (T1, T2)", tensions),
        ("the state derivative", rhs),
    ]


# --- budgets -----------------------------------------------------------------------------------


class Budget:
    """Integrator steps and wall-clock time a run may use.

    ``max_steps=None``: :data:`DEFAULT_STEPS` plus :data:`STEPS_PER_SECOND` per simulated
    second reached (adaptive integrators) or ``t_final`` (fixed steps, checked before the run).
    """

    def __init__(self, max_steps: int | None, max_wall_time: float | None) -> None:
        self.max_steps = max_steps
        self.max_wall_time = max_wall_time
        self.wall0 = time.perf_counter()

    def allowed(self, t: float) -> int:
        if self.max_steps is not None:
            return self.max_steps
        return DEFAULT_STEPS + math.ceil(STEPS_PER_SECOND * t)

    def _what(self, t: float) -> str:
        if self.max_steps is not None:
            return f"max_steps = {self.max_steps:,}"
        return (
            f"the default max_steps budget, {self.allowed(t):,} at t = {t:.4g} s "
            f"({DEFAULT_STEPS:,} + {STEPS_PER_SECOND:,} per simulated second)"
        )

    def steps_exceeded(self, steps: int, t: float, h: float | None = None) -> str | None:
        """The message if ``steps`` steps to time ``t`` exceed the step budget, else None."""
        if steps <= self.allowed(t):
            return None
        last = f"; the last step was {h:.3g} s long" if h is not None else ""
        return (
            f"BUDGET_EXCEEDED at t = {t:.6g} s: {steps:,} integrator steps, more than "
            f"{self._what(t)}{last}; the trajectory up to that time is kept. Try: "
            f"{Status.BUDGET_EXCEEDED.advice}."
        )

    def wall_exceeded(self, steps: int, t: float) -> str | None:
        """The message if the run has used more than ``max_wall_time``, else None."""
        if self.max_wall_time is None:
            return None
        elapsed = time.perf_counter() - self.wall0
        if elapsed <= self.max_wall_time:
            return None
        return (
            f"BUDGET_EXCEEDED at t = {t:.6g} s: {elapsed:.3g} s of wall-clock time, more than "
            f"max_wall_time = {self.max_wall_time:g} s (steps taken: {steps:,}); the "
            f"trajectory up to that time is kept. Try: {Status.BUDGET_EXCEEDED.advice}."
        )

    def exceeded(self, steps: int, t: float, h: float | None = None) -> str | None:
        """:meth:`steps_exceeded` or :meth:`wall_exceeded`."""
        return self.steps_exceeded(steps, t, h) or self.wall_exceeded(steps, t)

    def check_fixed(self, steps: int, t_final: float, what: str) -> None:
        """Refuse a fixed-step run of ``steps`` steps over the budget, before it starts."""
        if steps > self.allowed(t_final):
            raise ValueError(
                f"{what} takes {steps:,} steps over t_final = {t_final:g} s, more than "
                f"{self._what(t_final)}: pass max_steps={steps} to allow them, or take "
                "fewer, longer steps"
            )


@dataclass(frozen=True)
class Supervision:
    """What watches an integration besides its vector field: the ``budget`` of steps and wall
    time, the ``probe`` that explains a non-finite value, and ``progress(t)``, if any."""

    budget: Budget
    probe: Probe
    progress: Callable[[float], None] | None = None
