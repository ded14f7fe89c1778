"""The compiled engine: SciPy's DOP853 in C around a generated closed loop, no Python per step.

:class:`CompiledLoop` generates C for a loop's ``rhs(t, s) -> s_dot`` and ``monitor(t, s) ->
margins`` (CasADi's code generator), compiles it with the DOP853 driver ``dop853.c`` (a port of
``scipy.integrate.DOP853``: the same step-size control, error estimate and dense output) into
one shared library, kept in the compile cache
(:func:`tetherbar.symbolic.backend.compile_library`), and loads it with ctypes.
:meth:`CompiledLoop.start` returns a :class:`CompiledRun`, which advances in C from one return
to the next: the end of the run, a margin at or past its threshold at the end of a step (the
step's dense output is then handed back, for :func:`tetherbar.sim.events.locate`), a budget, a
failed step, or a chunk of steps (for ``progress`` and ``max_wall_time``); resuming after a
chunk continues the same sequence of steps.

The events, statuses and messages stay those of :mod:`tetherbar.sim.solvers`, which drives a
run (``Adaptive.integrate(..., compiled=loop)``).

Why a port rather than SUNDIALS: CasADi's CVODES on the same compiled closed loop (Adams,
functional iteration, the Jacobian never used: the external function is loaded with
``enable_fd`` rather than given a compiled Jacobian) runs the paper's 30-s circle in about
8 ms, but 7.3e-9 away from SciPy's DOP853 at ``rtol = 1e-10`` (1.1e-11 at ``rtol = 1e-12``,
9 ms); BDF with Newton iteration, 13-17 ms and 4e-7 away. It takes other steps than the
reference, so no sample or event can be compared step by step; it has no hook at each
accepted step (the margins), no dense output of the step to locate an event on to machine
precision, and resuming it for a progress report restarts it at order 1. The port keeps all
of that and the reference's trajectory (2e-13 to 6e-13 on every sample of the paper's circle,
the same 1078 steps), at about 20 ms of CPU.
"""

from __future__ import annotations

import ctypes
import functools
import math
import platform
import threading
from collections.abc import Callable, Hashable
from importlib import resources
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..symbolic.backend import compile_library, densified, reciprocal_form
from ..symbolic.backend import shared_subexpressions as _shared_subexpressions
from .margins import THRESHOLDS
from .protocol import cached

__all__ = [
    "CompileError", "CompiledLoop", "BoundLoop", "CompiledRun", "DenseStep", "Code", "fast_loop",
    "evaluate_samples", "hoisted",
]  # fmt: skip

#: ``scipy.integrate``'s message of a step below ten spacings of ``t``.
TOO_SMALL_STEP = "Required step size is less than spacing between numbers."


#: Compiler flags of the library: ``-march=native`` halves the time of the generated closed loop
#: (measured: 1.3 against 2.4 us per call of the paper's closed loop, mostly from FMA), so the
#: library is built for this CPU (its model is part of the source, hence of the cache key);
#: ``-O3`` takes 10% off the paper's 30-s circle (15.5 against 17.3 ms of CPU) for 0.7 s more
#: of compilation, once (2.5 s against 1.8 s). A compiler that refuses them gets ``-O2``.
#: Where the CPU cannot be told apart (no /proc/cpuinfo), no ``-march=native``: a cache
#: shared by two machines must not hand one the other's instructions.
FLAGS = ("-O3", "-march=native")


class CompileError(RuntimeError):
    """The closed loop and the DOP853 driver could not be compiled or loaded."""


class Code:
    """What ``tb_init`` and ``tb_run`` return (the ``TB_*`` of ``dop853.c``)."""

    STARTED, DONE, CHUNK, EDGE, BUDGET, SMALL, BROKEN, Y_BAD, F0_BAD = range(9)


class _State(ctypes.Structure):
    """``tb_dop853`` of ``dop853.c``, field by field (its size is checked on loading)."""

    _fields_ = [
        ("rtol", ctypes.c_double),
        ("atol", ctypes.c_double),
        ("max_step", ctypes.c_double),
        ("t_bound", ctypes.c_double),
        ("max_steps", ctypes.c_longlong),
        ("default_steps", ctypes.c_longlong),
        ("steps_per_second", ctypes.c_double),
        ("chunk_steps", ctypes.c_longlong),
        ("chunk_t", ctypes.c_double),
        ("grid", ctypes.c_void_p),
        ("n_grid", ctypes.c_longlong),
        ("next_sample", ctypes.c_longlong),
        ("samples", ctypes.c_void_p),
        ("t", ctypes.c_double),
        ("t_old", ctypes.c_double),
        ("h_abs", ctypes.c_double),
        ("h_previous", ctypes.c_double),
        ("y", ctypes.c_void_p),
        ("y_old", ctypes.c_void_p),
        ("f", ctypes.c_void_p),
        ("y_new", ctypes.c_void_p),
        ("K", ctypes.c_void_p),
        ("F", ctypes.c_void_p),
        ("margins", ctypes.c_void_p),
        ("thresholds", ctypes.c_void_p),
        ("steps", ctypes.c_longlong),
        ("nfev", ctypes.c_longlong),
        ("rejected", ctypes.c_longlong),
        ("dense", ctypes.c_longlong),
        ("edge", ctypes.c_longlong),
        ("watch_set", ctypes.c_longlong),
        ("watch_t", ctypes.c_double),
        ("watch_y", ctypes.c_void_p),
        ("w", ctypes.c_void_p),
        ("iw", ctypes.c_void_p),
        ("p", ctypes.c_void_p),
    ]


@functools.lru_cache(maxsize=1)
def _cpu() -> str:
    """This CPU (its model and flags, where /proc/cpuinfo says): ``-march=native`` code is
    only for it, so it is part of the source, hence of the cache key."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            lines = [ln for ln in f if ln.startswith(("model name", "flags", "Features"))]
        info = "".join(dict.fromkeys(lines))  # once each (every core repeats them)
    except OSError:
        info = ""
    return f"{platform.machine()} {platform.processor()} {info}".strip()


def _driver_source() -> str:
    return resources.files("tetherbar.sim").joinpath("dop853.c").read_text(encoding="utf-8")


def _source(rhs: ca.Function, monitor: ca.Function) -> str:
    """The generated C of both functions, the sizes the driver reads, then the driver."""
    gen = ca.CodeGenerator("tetherbar_loop.c", {"with_header": False})
    gen.add(rhs)
    gen.add(monitor)
    sizes = {
        "TB_N": rhs.nnz_in(1),
        "TB_NM": monitor.nnz_out(0),
        "TB_NP": rhs.nnz_in(2) if rhs.n_in() > 2 else 0,
        "TB_SZ_ARG": max(rhs.sz_arg(), monitor.sz_arg()),
        "TB_SZ_RES": max(rhs.sz_res(), monitor.sz_res()),
    }
    defines = "\n".join(f"#define {k} {v}" for k, v in sizes.items())
    cpu = _cpu().replace("*/", "* /")
    return (
        f"/* built for: {cpu} */\n{gen.dump()}\n/* --- the DOP853 driver --- */\n{defines}\n"
        f"#define TB_RHS {rhs.name()}\n#define TB_MONITOR {monitor.name()}\n#define TB_EXPORT\n"
        f"{_driver_source()}"
    )


def _check_signature(fn: ca.Function, what: str) -> None:
    if fn.n_in() not in (2, 3) or fn.nnz_in(0) != 1 or fn.n_out() < 1:
        raise ValueError(f"{what} must be a CasADi Function of (t, s) or (t, s, p), got "
                         f"{fn!s:.80}")  # fmt: skip


class CompiledLoop:
    """``rhs`` and ``monitor`` (CasADi Functions of ``(t, s)``, or both of ``(t, s, p)``: ``p``
    the loop's numbers, passed to :meth:`start`) compiled with the DOP853 driver.

    Raises
    ------
    CompileError
        No working C compiler, or the library does not build or load (the message says why).
    """

    def __init__(self, rhs: ca.Function, monitor: ca.Function) -> None:
        _check_signature(rhs, "rhs")
        _check_signature(monitor, "monitor")
        rhs, monitor = densified(rhs), densified(monitor)
        self.size = int(rhs.nnz_in(1))
        self.n_margins = int(monitor.nnz_out(0))
        if not 1 <= self.n_margins <= len(THRESHOLDS):
            raise ValueError(
                f"monitor must return 1 to {len(THRESHOLDS)} margins (tetherbar.sim.margins), "
                f"got {self.n_margins}"
            )
        if rhs.nnz_out(0) != self.size or monitor.nnz_in(1) != self.size:
            raise ValueError(
                f"rhs and monitor must take and return states of one size, got rhs "
                f"{rhs!s:.80} and monitor {monitor!s:.80}"
            )
        #: the size of the input ``p`` (0: functions of ``(t, s)``)
        self.n_params = int(rhs.nnz_in(2)) if rhs.n_in() > 2 else 0
        if monitor.n_in() != rhs.n_in() or (
            self.n_params and int(monitor.nnz_in(2)) != self.n_params
        ):
            raise ValueError(
                f"rhs and monitor must take the same inputs, got rhs {rhs!s:.80} and monitor "
                f"{monitor!s:.80}"
            )
        rhs, monitor = _shared_subexpressions(rhs), _shared_subexpressions(monitor)
        source = _source(rhs, monitor)
        try:
            try:
                flags = FLAGS if "flags" in _cpu() or "Features" in _cpu() else ("-O3",)
                path = compile_library(f"dop853_{rhs.name()}", source, flags)
            except RuntimeError:  # a compiler without -march=native
                path = compile_library(f"dop853_{rhs.name()}", source, ("-O2",))
            lib = ctypes.CDLL(str(path))
        except (RuntimeError, OSError) as exc:
            raise CompileError(f"the compiled engine is not available here: {exc}") from exc
        lib.tb_struct_size.restype = ctypes.c_longlong
        if lib.tb_struct_size() != ctypes.sizeof(_State):
            raise CompileError(f"{path} does not match tetherbar.sim.compiled (another version?)")
        for name in ("tb_init", "tb_run"):
            fn = getattr(lib, name)
            fn.argtypes = [ctypes.POINTER(_State)]
            fn.restype = ctypes.c_int
        self._lib = lib
        self._sz_w = max(rhs.sz_w(), monitor.sz_w(), 1)
        self._sz_iw = max(rhs.sz_iw(), monitor.sz_iw(), 1)

    def start(
        self,
        s0: NDArray[np.float64],
        t_final: float,
        grid: NDArray[np.float64],
        *,
        rtol: float,
        atol: float,
        max_step: float,
        max_steps: int | None,
        default_steps: int,
        steps_per_second: float,
        p: NDArray[np.float64] | None = None,
    ) -> CompiledRun:
        """A run from ``(0, s0)`` to ``t_final``, sampled on ``grid`` (``grid[0] = 0``), with
        the loop's numbers ``p`` (:attr:`n_params` of them; None for none)."""
        return CompiledRun(self, s0, t_final, grid, rtol, atol, max_step, max_steps,
                           default_steps, steps_per_second, p)  # fmt: skip


class BoundLoop:
    """A :class:`CompiledLoop` of ``(t, s, p)`` with the numbers ``p`` of one controller and
    plant: what :func:`fast_loop` hands to the solver, with :class:`CompiledLoop`'s
    :meth:`start` (the loop itself is shared by every controller of its structure)."""

    def __init__(self, loop: CompiledLoop, p: NDArray[np.float64]) -> None:
        p = np.ascontiguousarray(p, dtype=float)
        if p.shape != (loop.n_params,):
            raise ValueError(f"p must have {loop.n_params} numbers, got shape {p.shape}")
        self.loop, self.p = loop, p
        self.size, self.n_margins = loop.size, loop.n_margins

    def start(self, s0: NDArray[np.float64], t_final: float, grid: NDArray[np.float64],
              **options: Any) -> CompiledRun:  # fmt: skip
        """:meth:`CompiledLoop.start` with this loop's numbers."""
        return self.loop.start(s0, t_final, grid, p=self.p, **options)


class CompiledRun:
    """The state of one compiled run (its buffers are NumPy arrays owned here)."""

    def __init__(
        self,
        loop: CompiledLoop,
        s0: NDArray[np.float64],
        t_final: float,
        grid: NDArray[np.float64],
        rtol: float,
        atol: float,
        max_step: float,
        max_steps: int | None,
        default_steps: int,
        steps_per_second: float,
        p: NDArray[np.float64] | None = None,
    ) -> None:
        n = loop.size
        self._loop = loop
        if loop.n_params:
            if p is None or np.shape(p) != (loop.n_params,):
                raise ValueError(
                    f"p must have {loop.n_params} numbers, got {None if p is None else np.shape(p)}"
                )
            self.p = np.array(p, dtype=float)  # owned: the C code reads it at every call
        else:
            self.p = np.zeros(1)
        self.grid = np.ascontiguousarray(grid, dtype=float)
        self.samples = np.empty((len(self.grid), n))
        self.samples[0] = s0
        self.y = np.array(s0, dtype=float)
        self.y_old = self.y.copy()
        self.F = np.zeros((7, n))
        self.margins = np.zeros(loop.n_margins)
        self.watch_y = np.zeros(n)
        self._scratch = {
            "f": np.zeros(n), "y_new": np.zeros(n), "K": np.zeros((16, n)),
            "w": np.zeros(loop._sz_w), "iw": np.zeros(loop._sz_iw, dtype=np.int64),
            "thresholds": np.ascontiguousarray(THRESHOLDS[: loop.n_margins], dtype=float),
        }  # fmt: skip
        st = _State()
        st.rtol, st.atol, st.max_step, st.t_bound = rtol, atol, max_step, t_final
        st.max_steps = -1 if max_steps is None else max_steps
        st.default_steps, st.steps_per_second = default_steps, steps_per_second
        st.chunk_steps, st.chunk_t = 0, math.inf
        st.n_grid, st.next_sample = len(self.grid), 1
        st.t = st.t_old = 0.0
        for name, arr in (("grid", self.grid), ("samples", self.samples), ("y", self.y),
                          ("y_old", self.y_old), ("F", self.F), ("margins", self.margins),
                          ("watch_y", self.watch_y), ("p", self.p),
                          *self._scratch.items()):  # fmt: skip
            setattr(st, name, arr.ctypes.data)
        self._st = st
        self._ref = ctypes.byref(st)

    def init(self) -> int:
        """The derivative at the initial state and the first step size: :attr:`Code.STARTED`,
        or :attr:`Code.F0_BAD` when the derivative is not finite."""
        return int(self._loop._lib.tb_init(self._ref))

    def advance(self, chunk_steps: int = 0, chunk_t: float = math.inf) -> int:
        """Step until the run ends or stops (a :class:`Code`), or for at most ``chunk_steps``
        steps (0: no limit) and past ``chunk_t`` at most (:attr:`Code.CHUNK`)."""
        self._st.chunk_steps, self._st.chunk_t = chunk_steps, chunk_t
        return int(self._loop._lib.tb_run(self._ref))

    @property
    def t(self) -> float:
        return float(self._st.t)

    @property
    def t_old(self) -> float:
        return float(self._st.t_old)

    @property
    def next_sample(self) -> int:
        return int(self._st.next_sample)

    @property
    def edge(self) -> int:
        return int(self._st.edge)

    @property
    def watched(self) -> tuple[float, NDArray[np.float64]] | None:
        """The earliest non-finite evaluation of the last step, if any."""
        return (float(self._st.watch_t), self.watch_y.copy()) if self._st.watch_set else None

    @property
    def broken_time(self) -> float:
        return float(self._st.watch_t)

    def counts(self) -> dict[str, int]:
        """Steps (calls of one step, as SciPy's ``solver.step``), evaluations, rejected
        attempts, dense outputs computed."""
        st = self._st
        return {"steps": int(st.steps), "nfev": int(st.nfev), "rejected": int(st.rejected),
                "dense": int(st.dense)}  # fmt: skip

    def dense(self) -> DenseStep:
        """The dense output of the last accepted step (after :attr:`Code.EDGE`)."""
        return DenseStep(self.t_old, self.t, self.y_old.copy(), self.F.copy())


class DenseStep:
    """The 7th-order dense output of one DOP853 step over ``[t_old, t]``: the arithmetic of
    SciPy's ``Dop853DenseOutput``, operation by operation (the same values as ``dop853.c``)."""

    def __init__(
        self, t_old: float, t: float, y_old: NDArray[np.float64], F: NDArray[np.float64]
    ) -> None:
        self.t_old, self.t = t_old, t
        self.h = t - t_old
        self.y_old = y_old
        self.F = F

    def __call__(self, t: Any) -> NDArray[np.float64]:
        x = (np.asarray(t, dtype=float) - self.t_old) / self.h
        y = np.zeros_like(self.y_old)
        for i, f in enumerate(reversed(self.F)):
            y += f
            if i % 2 == 0:
                y *= x
            else:
                y *= 1 - x
        y += self.y_old
        return y


def hoisted(rhs: ca.Function, monitor: ca.Function) -> tuple[ca.Function, ca.Function, ca.Function]:
    """``rhs`` and ``monitor`` of ``(t, s, p)`` with every division by a quantity of ``p``
    alone made a product by its reciprocal, computed once per ``p``
    (:func:`~tetherbar.symbolic.backend.reciprocal_form` of both at once, after their shared
    subexpressions): ``(rhs_q, monitor_q, derive)``, functions of ``(t, s, q)`` and
    ``q = derive(p)``."""
    t, s, p = rhs.sx_in()
    both = _shared_subexpressions(
        ca.Function(
            "loop",
            [t, s, p],
            [rhs(t, s, p), monitor(t, s, p)],
            ["t", "s", "p"],
            ["s_dot", "margins"],
        )  # fmt: skip
    )
    loop, derive = reciprocal_form(both)
    t, s, q = loop.sx_in()
    out = loop(t, s, q)
    return (
        ca.Function(rhs.name(), [t, s, q], [out[0]], rhs.name_in(), rhs.name_out()),
        ca.Function(monitor.name(), [t, s, q], [out[1]], monitor.name_in(), monitor.name_out()),
        derive,
    )


#: The compiled loops of ``(t, s, p)`` of this process, by structure (a few per program).
_BY_STRUCTURE: dict[Hashable, tuple[CompiledLoop, ca.Function] | CompileError] = {}
_BY_STRUCTURE_LOCK = threading.Lock()
#: How many libraries this process has built or loaded for :func:`fast_loop` (for tests).
LOADS = {"count": 0}


def _compiled(rhs: ca.Function, monitor: ca.Function) -> CompiledLoop | CompileError:
    LOADS["count"] += 1
    try:
        return CompiledLoop(rhs, monitor)
    except CompileError as exc:
        return exc


def _compiled_hoisted(
    rhs: ca.Function, monitor: ca.Function
) -> tuple[CompiledLoop, ca.Function] | CompileError:
    rhs_q, monitor_q, derive = hoisted(rhs, monitor)
    loop = _compiled(rhs_q, monitor_q)
    return loop if isinstance(loop, CompileError) else (loop, derive)


def fast_loop(
    controller: Any,
    key: Any,
    rhs: ca.Function,
    monitor: ca.Function,
    args: Any,
    *,
    parametric: Callable[[], Any] | None = None,
) -> CompiledLoop | BoundLoop | None:
    """The compiled engine's loop of ``rhs`` and ``monitor`` if the run takes it
    (``args.engine == "compiled"``, as :func:`tetherbar.simulate` chose it), compiled once per
    controller and ``key`` (the plant's parameters and options), else None. Without a working
    compiler the default falls back to SciPy, once per controller and ``key``; an explicit
    ``engine="compiled"`` raises RuntimeError.

    With ``parametric``, a function called only when the run takes the compiled engine and
    returning a loop whose numbers are an input
    (:class:`~tetherbar.sim.protocol.StructureFunctions`: ``rhs``, ``monitor`` of
    ``(t, s, p)``, ``values``, ``structure``) or None, its functions
    are compiled instead, once per structure and process, and bound to its ``values``
    (:class:`BoundLoop`): controllers and plants that differ only in their numbers share one
    library; ``rhs`` and ``monitor`` are then unused.
    """
    if args.engine != "compiled":
        return None
    built: CompiledLoop | BoundLoop | CompileError
    form = None if parametric is None else parametric()
    if form is not None:
        with _BY_STRUCTURE_LOCK:
            found = _BY_STRUCTURE.get(form.structure)
            if found is None:
                found = _BY_STRUCTURE[form.structure] = _compiled_hoisted(form.rhs, form.monitor)
        if isinstance(found, CompileError):
            built = found
        else:
            q = np.asarray(found[1](form.values), dtype=float).ravel()
            built = BoundLoop(found[0], q)
    else:
        built = cached(controller, "compiled", key, lambda: _compiled(rhs, monitor))
    if isinstance(built, CompileError):
        if args.engine_requested == "compiled":
            raise RuntimeError(f"engine = 'compiled': {built}; pass engine='scipy'") from built
        return None
    return built


@functools.lru_cache(maxsize=32)
def _mapped(function: ca.Function, n: int) -> ca.Function:
    """``function.map(n)``, kept: building it costs about 13 ms for the paper's loop."""
    return function.map(n)


def evaluate_samples(
    function: ca.Function, ts: NDArray[np.float64], states: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]] | None:
    """The named outputs of ``function(t, s)`` at every sample, each of shape ``(n, size)``, in
    one mapped call through CasADi's buffer interface, or None when an output is not dense.

    A ``(size, n)`` CasADi matrix is stored column by column: exactly the bytes of a row-major
    ``(n, size)`` array, so the samples go in and the outputs come out without conversion (the
    DM round trip of :func:`tetherbar.sim.loops.sample_outputs` costs more than the call).
    """
    n = len(ts)
    if n == 0 or not all(function.sparsity_out(i).is_dense() for i in range(function.n_out())):
        return None
    mapped = _mapped(function, n)
    args = [np.ascontiguousarray(ts, dtype=float), np.ascontiguousarray(states, dtype=float)]
    outs = {
        function.name_out(i): np.empty((n, function.nnz_out(i))) for i in range(function.n_out())
    }
    buffer, trigger = mapped.buffer()
    for i, a in enumerate(args):
        buffer.set_arg(i, memoryview(a))  # type: ignore[arg-type]
    for i, r in enumerate(outs.values()):
        buffer.set_res(i, memoryview(r))  # type: ignore[arg-type]
    trigger()
    return outs
