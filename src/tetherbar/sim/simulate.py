"""Closed-loop simulation: one entry point, :func:`simulate`, whatever the plant and solver.

:func:`simulate` checks every argument, picks the plant (:class:`IdealPlant`, the paper's
model; :class:`RealisticPlant`, with :class:`~tetherbar.sim.plant.PlantOptions`;
:class:`~tetherbar.sim.hybrid.HybridPlant`, cables that go slack; or
:class:`~tetherbar.sim.generic.CallablePlant` for a controller that is not a
:class:`tetherbar.Controller`) and the solver (:mod:`tetherbar.sim.solvers`: adaptive DOP853,
the authors' Euler scheme in paper mode, or a zero-order hold), and returns the result
assembled by :func:`tetherbar.sim.result.assemble`.

Either way a run that leaves the model's domain, meets a non-finite value or uses up its budget
stops with a :class:`Status` saying what, when and why, and keeps the trajectory up to that
point (:mod:`tetherbar.sim.events`). An option an engine cannot honour is refused before
anything runs, with a message naming it.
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

from ..control.controller import Controller
from ..control.rate_loop import RateLoopController
from ..control.torque import TorqueController
from ..model import check_admissible
from ..params import SystemParams
from ..state import Z_SIZE, ZBAR_SIZE, check_number
from ..symbolic.backend import FastFunction
from .compiled import evaluate_samples, fast_loop
from .events import MAX_SAMPLES, Budget, Probe, Supervision, vehicle_stages
from .generic import CallablePlant
from .hybrid import HybridPlant
from .loops import Loop, LoopKind, closed_loop, parametric_loop, sample_outputs
from .plant import (
    PlantOptions,
    compiled_plant_functions,
    initial_extended_state,
    parametric_plant,
    plant_functions,
)
from .protocol import Plant, PlantSpec, VehicleController, cached, graph, is_symbolic
from .result import THRUST_LIMIT_ADVICE, THRUST_ZERO_ADVICE, SimulationResult, Status, assemble
from .rigid import RigidPlant, check_rigid_state
from .rotors import RotorOptions
from .solvers import SOLVERS, Adaptive, Euler, ZeroOrderHold

__all__ = [
    "simulate",
    "simulate_fully_actuated",
    "PAPER_DT",
    "METHODS",
    "IdealPlant",
    "RealisticPlant",
    "plant_for",
]

#: The authors' Euler step, s (the paper's Section 8).
PAPER_DT = 0.01

#: The values of ``method``.
METHODS = (*SOLVERS, "euler")

#: The values of ``engine``.
ENGINES = ("compiled", "scipy")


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
    plant: PlantOptions | PlantSpec | None
    progress: Callable[[float], None] | None
    max_steps: int | None
    max_wall_time: float | None
    #: ``"compiled"`` (the fast path, :mod:`tetherbar.sim.compiled`) or ``"scipy"``, as chosen
    engine: str = "scipy"
    #: the ``engine`` argument as given (None: the default)
    engine_requested: str | None = None

    def adaptive(self) -> Adaptive:
        return Adaptive(self.method, self.rtol, self.atol, self.sample_dt, self.max_step)

    @property
    def plant_kind(self) -> str:
        """``"hybrid"``, ``"plant"`` (realistic plant), ``"loop"`` (the paper's plant) or
        ``"spec"`` (a plant of a :class:`~tetherbar.sim.protocol.PlantSpec`, e.g. MuJoCo)."""
        if isinstance(self.plant, PlantSpec):
            return "spec"
        if self.plant is not None and self.plant.slack == "hybrid":
            return "hybrid"
        if self.plant is not None and not self.plant.ideal:
            return "plant"
        return "loop"

    def budget(self) -> Budget:
        return Budget(self.max_steps, self.max_wall_time)


def _refusal(why: str) -> str:
    return (
        f"engine = 'compiled' cannot be used here: {why}; pass engine='scipy' (SciPy's "
        "DOP853, the reference path) or omit engine (the fastest engine available)"
    )


def _no_fast_path(controller: Any, args: _Arguments) -> str | None:
    """Why the compiled engine cannot fly this run (checked arguments), or None if it can."""
    if isinstance(controller, RateLoopController) and controller.rate_hz is not None:
        return (
            f"the rate loop sampled at rate_hz = {controller.rate_hz:g} Hz is flown by fixed-step "
            "RK4 under a zero-order hold"
        )
    rigid = isinstance(controller, (TorqueController, RateLoopController))
    if not rigid and not isinstance(controller, Controller):
        return (
            f"a controller of type {type(controller).__name__} is called from Python at every "
            "step; the compiled engine needs a tetherbar.Controller(..., compiled=True)"
        )
    if not controller.compiled:
        return (
            f"the controller has compiled=False; build it with {type(controller).__name__}(..., "
            "compiled=True)"
        )
    if args.plant_kind == "hybrid":
        return "the hybrid plant (PlantOptions(slack='hybrid')) switches models in Python"
    if isinstance(args.plant, PlantOptions) and args.plant.control_rate is not None:
        return (
            "sampled-data control (PlantOptions.control_rate) is flown by fixed-step RK4 under "
            "a zero-order hold"
        )
    if args.method == "euler":
        return "the Euler scheme (method='euler', paper mode's default) steps in Python"
    if args.method != "DOP853":
        return f"method = {args.method!r}: the compiled engine is SciPy's DOP853 only"
    return None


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
    engine_arg: Any = None,
) -> _Arguments:
    """Check every argument of a run, whatever engine it selects; raise naming the first bad
    one (TypeError for a wrong type, ValueError for a wrong value)."""
    if not isinstance(params, SystemParams):
        raise TypeError(f"params must be a tetherbar.SystemParams, got {type(params).__name__}")
    rigid = isinstance(controller, (TorqueController, RateLoopController))
    if not rigid and (
        not isinstance(controller, VehicleController)
        or not callable(getattr(controller, "vehicle_command", None))
    ):
        raise TypeError(
            "controller must be a tetherbar.Controller, a tetherbar.TorqueController, a "
            "tetherbar.control.RateLoopController or an object with a method "
            "vehicle_command(t, zbar) -> (U, omega_r), got "
            f"{type(controller).__name__}"
        )
    if plant is not None and not isinstance(plant, (PlantOptions, PlantSpec)):
        raise TypeError(
            "plant must be a tetherbar.PlantOptions, a PlantSpec (tetherbar.sim.RotorOptions, "
            "tetherbar.crosscheck.MujocoOptions, MujocoRigidOptions, RotorpyOptions) or None, "
            f"got {type(plant).__name__}"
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
    engine = args.plant_kind
    if rigid:
        law = type(controller).__name__
        if plant is not None and not (
            (isinstance(plant, PlantOptions) and plant.ideal) or isinstance(plant, PlantSpec)
        ):
            raise ValueError(
                f"plant = {plant!r:.80} cannot be used with a {law}: the rigid vehicles are "
                "flown on the ideal plant, on rotors (tetherbar.sim.RotorOptions) or by another "
                "engine (tetherbar.crosscheck.MujocoRigidOptions, RotorpyOptions); omit plant "
                "or pass one of those"
            )
        if method == "euler":
            raise ValueError(
                f"method = 'euler' cannot be used with a {law} (the rigid vehicles are flown by "
                "the adaptive integrators); pass method='DOP853', 'RK45' or 'Radau'"
            )
    elif not is_symbolic(controller):
        if engine != "loop" or (isinstance(plant, PlantOptions) and not plant.ideal):
            raise ValueError(
                f"plant = {plant!r:.80} needs a tetherbar.Controller (its CasADi graphs): a "
                f"controller of type {type(controller).__name__} is flown on the paper's "
                "plant only; omit plant"
            )
        if method == "euler":
            raise ValueError(
                "method = 'euler' needs a tetherbar.Controller (the Euler scheme is compiled "
                f"with its graphs): a controller of type {type(controller).__name__} is flown "
                "by the adaptive integrators; pass method='DOP853', 'RK45' or 'Radau'"
            )
    if engine_arg is not None and (not isinstance(engine_arg, str) or engine_arg not in ENGINES):
        allowed = ", ".join(repr(e) for e in ENGINES)
        raise ValueError(f"engine must be one of {allowed} or None (the fastest available), got "
                         f"{engine_arg!r:.80}")  # fmt: skip
    if isinstance(plant, PlantSpec) and not isinstance(plant, RotorOptions):
        if engine_arg == "compiled":
            raise ValueError(_refusal(f"plant = {plant!r:.60} runs its own engine"))
        plant.check_run(controller, method, args)
        return dataclasses.replace(args, method=method or "", engine_requested=engine_arg)
    if isinstance(plant, RotorOptions):  # tetherbar's own rigid plant, on rotors
        plant.check_run(controller, method, args)
    elif not rigid and engine != "loop" and method not in (None, "DOP853"):
        raise ValueError(
            f"method = {method!r} cannot be used with these plant options: the realistic and "
            "hybrid plants are integrated by DOP853 (or by fixed-step RK4 with "
            "PlantOptions.control_rate); omit method"
        )
    paper = isinstance(controller, Controller) and controller.mode == "paper"
    chosen = method or ("euler" if paper and engine == "loop" else "DOP853")
    args = dataclasses.replace(args, method=chosen, engine_requested=engine_arg)
    why_not = _no_fast_path(controller, args)
    if engine_arg == "compiled" and why_not is not None:
        raise ValueError(_refusal(why_not))
    if why_not is None and engine_arg != "scipy":
        args = dataclasses.replace(args, engine="compiled")
    budget = args.budget()
    if engine == "loop" and chosen == "euler":
        steps = args.t_final / args.dt
        _check_samples(steps + 1, f"t_final / dt = {args.t_final:g} s / {args.dt:g} s")
        budget.check_fixed(
            int(steps + 1e-9) + 1, args.t_final, f"the Euler scheme with dt = {args.dt:g} s"
        )
    elif (
        engine == "plant"
        and isinstance(args.plant, PlantOptions)
        and args.plant.control_rate is not None
    ):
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
    controller: Controller | VehicleController,
    zbar0: ArrayLike,
    t_final: float,
    *,
    method: Literal["DOP853", "RK45", "Radau", "euler"] | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    sample_dt: float = 0.01,
    dt: float = PAPER_DT,
    max_step: float = math.inf,
    plant: PlantOptions | PlantSpec | None = None,
    progress: Callable[[float], None] | None = None,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
    engine: Literal["compiled", "scipy"] | None = None,
) -> SimulationResult:
    """Fly the underactuated vehicles with ``controller`` on the model with ``params``.

    Parameters
    ----------
    params : SystemParams
        The plant (may differ from ``controller.params``: parameter mismatch).
    controller : Controller or VehicleController
        A :class:`tetherbar.Controller`, or any object with a method
        ``vehicle_command(t, zbar) -> (U, omega_r)`` (see
        :class:`tetherbar.sim.protocol.VehicleController`: such a controller is flown on the
        paper's plant by the adaptive integrators, through its Python method). A
        :class:`tetherbar.TorqueController` (step 5, theory §9) flies rigid vehicles
        (:class:`tetherbar.sim.rigid.RigidPlant`, adaptive integrators, no plant options):
        the result then also holds ``rigid_state`` (N, 48), ``torques`` (N, 2, 3) and
        ``rotation_drift`` (N,).
    zbar0 : ndarray, shape (30,) or (48,)
        Initial state, on the manifold of ``params`` (checked, see
        :func:`tetherbar.model.check_admissible`; use :func:`tetherbar.model.project`
        otherwise); for a :class:`tetherbar.TorqueController` the 48-state
        ``(z, R1, R2, Omega1, Omega2)``, its rotations on SO(3) (to 1e-9).
    t_final : float
        Duration, s. In paper mode the last sample is at the last multiple of ``dt`` not after
        ``t_final`` (the authors' run: ``t_final = 12.99``, 1300 samples).
    method : {"DOP853", "RK45", "Radau", "euler"}, optional
        Default: ``"DOP853"`` in exact mode, ``"euler"`` (the paper's Section 8) in paper
        mode. With plant options (other than none) only ``"DOP853"`` (or None).
    rtol, atol : float
        Tolerances of the adaptive integrators.
    sample_dt : float
        Sampling interval of the result for the adaptive integrators, s.
    dt : float
        Step of the Euler scheme, s; every step is sampled.
    max_step : float
        Largest step of the adaptive integrators, s.
    plant : PlantOptions or MujocoOptions, optional
        Thrust limits, actuator lags, sampled-data control, measurement noise, wind
        (:mod:`tetherbar.sim.plant`). The result's ``U``, ``omega_r``, ``u`` and ``tensions``
        are then what the plant applied and produced; ``V``, ``W``, errors and margins are the
        controller's functions of the true state. A
        :class:`tetherbar.crosscheck.MujocoOptions` flies the MuJoCo model of the system
        instead (optional extra ``tetherbar[mujoco]``; any
        :class:`~tetherbar.sim.protocol.PlantSpec`).
    progress : callable, optional
        ``progress(t)`` is called with the time reached after each accepted step (each Euler
        step, each control period; with the compiled engine, every 500 steps or 0.5 s of
        simulated time and at the end), e.g. to draw a progress bar; it must be cheap.
    max_steps : int, optional
        Most integrator steps the run may take (adaptive steps, Euler steps or RK4 substeps).
        Default: 5,000 plus 10,000 per simulated second (``DEFAULT_STEPS`` and
        ``STEPS_PER_SECOND`` of :mod:`tetherbar.sim.events`): an adaptive run that needs more
        (a stiff or nearly singular problem) ends with ``BUDGET_EXCEEDED``; a fixed-step run
        that would is refused before it starts.
    max_wall_time : float, optional
        Most wall-clock seconds the integration may take; then ``BUDGET_EXCEEDED`` (checked
        after each step, or with the compiled engine every 500 steps or 0.5 s simulated).
    engine : {"compiled", "scipy"}, optional
        ``"compiled"``: DOP853 stepped in C with the closed loop
        (:mod:`tetherbar.sim.compiled`, a port of SciPy's DOP853: the same steps, samples,
        events and statuses; the paper's 30-s circle about 8 times faster); ``"scipy"``:
        SciPy's DOP853 stepping in Python, the reference. Default: the compiled engine where
        it applies (a :class:`tetherbar.Controller` with ``compiled=True``, method DOP853, the
        ideal plant or continuous plant options), else the other engines.
        ``stats["engine"]`` says which ran.

    Returns
    -------
    SimulationResult

    Raises
    ------
    TypeError, ValueError
        A bad argument (the message names it): a state off the manifold, a non-positive or
        non-finite number, an unknown method, more than ``MAX_SAMPLES`` (10^6) samples,
        ``engine="compiled"`` where it does not apply (the message says why).
    RuntimeError
        ``engine="compiled"`` without a working C compiler.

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
        max_wall_time=max_wall_time, engine_arg=engine,
    )  # fmt: skip
    if isinstance(args.plant, PlantSpec):
        s0 = args.plant.initial_state(params, zbar0)
    elif isinstance(controller, (TorqueController, RateLoopController)):
        s0 = check_rigid_state(params, "zbar0", zbar0)
    else:
        s0 = check_admissible(params, "zbar0", zbar0, ZBAR_SIZE)
    result = plant_for(params, controller, args).fly(controller, s0, args)
    if isinstance(args.plant, PlantSpec):  # e.g. MujocoOptions: "mujoco"
        result.stats.setdefault("engine", type(args.plant).__name__.removesuffix("Options").lower())
    else:  # the hybrid plant steps SciPy's DOP853 between its events
        result.stats.setdefault("engine", "scipy")
    return result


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
    engine: Literal["compiled", "scipy"] | None = None,
) -> SimulationResult:
    """Fly fully actuated vehicles (``u = ucl(t, z)`` applied directly); see :func:`simulate`.

    ``z0`` has shape (24,); the result's ``U``, ``omega_r``, ``gamma`` and ``n_dot_r`` are
    ``None`` and ``V``, ``W`` hold ``V1..V3``, ``W1..W3``.
    """
    args = _arguments(
        params, controller, t_final, method=method, rtol=rtol, atol=atol, sample_dt=sample_dt,
        dt=dt, max_step=max_step, plant=None, progress=progress, max_steps=max_steps,
        max_wall_time=max_wall_time, engine_arg=engine,
    )  # fmt: skip
    if not isinstance(controller, Controller):
        raise TypeError(
            "simulate_fully_actuated needs a tetherbar.Controller (its law ucl), got "
            f"{type(controller).__name__}"
        )
    s0 = check_admissible(params, "z0", z0, Z_SIZE)
    return IdealPlant(params, "fully_actuated").fly(controller, s0, args)


# --- the plants -----------------------------------------------------------------------------


def plant_for(params: SystemParams, controller: Any, args: _Arguments) -> Plant:
    """The plant a run with these (checked) arguments flies."""
    if isinstance(args.plant, PlantSpec):
        return args.plant.build(params)
    if isinstance(controller, (TorqueController, RateLoopController)):
        return RigidPlant(params)
    if not is_symbolic(controller):
        return CallablePlant(params)
    if args.plant_kind == "hybrid":
        return HybridPlant(params)
    if args.plant_kind == "plant":
        assert isinstance(args.plant, PlantOptions)
        return RealisticPlant(params, args.plant)
    return IdealPlant(params, "vehicle")


def loop_probe(controller: Controller, loop: Loop, kind: LoopKind) -> Probe:
    """The probe that names the first non-finite quantity of a closed loop."""

    def tensions(t: float, s: NDArray[np.float64]) -> Any:
        return loop.fast_monitor(t, s)[0][:2]

    def rhs(t: float, s: NDArray[np.float64]) -> Any:
        return loop.fast_rhs(t, s)[0]

    if kind == "vehicle":
        stages = vehicle_stages(controller, tensions, rhs)
    else:
        checked = graph(controller, "ucl_checked")
        stages = [
            ("the desired cable force magnitudes (|T1cl|, |T2cl|)",
             lambda t, s: checked(t, s)[1]),
            ("the desired vehicle forces ucl", lambda t, s: checked(t, s)[0]),
            ("the cable tensions (T1, T2)", tensions),
            ("the state derivative", rhs),
        ]  # fmt: skip
    return Probe(controller.reference, stages, loop.size)


@dataclass(frozen=True)
class IdealPlant:
    """The paper's model with parameters ``params``: the controller's graphs composed with it
    into one closed loop (:func:`tetherbar.sim.loops.closed_loop`) of ``kind``."""

    params: SystemParams
    kind: LoopKind = "vehicle"

    def fly(self, controller: Controller, s0: NDArray[np.float64], args: Any) -> SimulationResult:
        wall0 = time.perf_counter()
        loop = closed_loop(controller, self.params, self.kind)
        probe = loop_probe(controller, loop, self.kind)
        supervision = Supervision(args.budget(), probe, args.progress)
        if args.method == "euler":
            run = Euler(args.dt).integrate(loop, s0, args.t_final, supervision)
        else:
            fast = fast_loop(controller, ("loop", self.params, self.kind), loop.rhs,
                             loop.monitor, args, parametric=lambda: parametric_loop(
                                 controller, self.params, self.kind))  # fmt: skip
            run = args.adaptive().integrate(
                loop.fast_rhs, loop.fast_monitor, s0, args.t_final, supervision, fast
            )
        outputs = _sampled(loop, run.t, run.states)
        return assemble(
            run, outputs, vehicle=self.kind == "vehicle", mode=controller.mode, wall0=wall0,
            reference=controller.reference, d_i=(self.params.d1, self.params.d2),
        )  # fmt: skip


def _sampled(loop: Loop, ts: NDArray[np.float64], states: NDArray[np.float64]) -> dict[str, Any]:
    """The loop's named outputs at the samples: through the buffers (the same numbers, a third
    of the time), else :func:`~tetherbar.sim.loops.sample_outputs`."""
    fast = evaluate_samples(loop.sample, ts, states)
    return fast if fast is not None else sample_outputs(loop, ts, states)


def _plant_functions(
    controller: Controller, params: SystemParams, options: PlantOptions
) -> tuple[dict[str, Any], ca.Function, dict[str, ca.Function]]:

    def build() -> tuple[dict[str, Any], ca.Function, dict[str, ca.Function]]:
        fns = plant_functions(controller, params, options)
        compiled = controller.compiled
        built = compiled_plant_functions(controller, params, options) if compiled else fns
        fast: dict[str, Any] = {name: FastFunction(fn) for name, fn in built.items()}
        return fast, built["cont_outputs"], fns  # the 2nd mapped over the samples

    return cached(controller, "plants", (params, options), build)


@dataclass(frozen=True)
class RealisticPlant:
    """The model with thrust limits, actuator lags, wind (continuous: the adaptive solver) or
    sampled-data control and noise (:class:`~tetherbar.sim.solvers.ZeroOrderHold`)."""

    params: SystemParams
    options: PlantOptions

    def fly(
        self, controller: Controller, zbar0: NDArray[np.float64], args: Any
    ) -> SimulationResult:
        wall0 = time.perf_counter()
        params, options = self.params, self.options
        fns, cont_outputs, graphs = _plant_functions(controller, params, options)
        s0 = initial_extended_state(controller, zbar0, options)
        budget = args.budget()
        if options.control_rate is None:
            probe = Probe(
                controller.reference,
                vehicle_stages(controller, lambda t, s: fns["monitor"](t, s)[0][:2],
                               lambda t, s: fns["rhs"](t, s)[0]),
                ZBAR_SIZE,
            )  # fmt: skip
            supervision = Supervision(budget, probe, args.progress)
            fast = fast_loop(controller, ("plant", params, options), graphs["rhs"],
                             graphs["monitor"], args, parametric=lambda: parametric_plant(
                                 controller, params, options))  # fmt: skip
            run = args.adaptive().integrate(
                fns["rhs"], fns["monitor"], s0, args.t_final, supervision, fast
            )
            f = cont_outputs
            fast_outputs = evaluate_samples(f, run.t, run.states)
            if fast_outputs is not None:
                applied = fast_outputs
            elif len(run.t):
                res = f.map(len(run.t))(ca.DM(run.t).T, ca.DM(run.states.T))
                applied = {f.name_out(i): np.asarray(res[i]).T for i in range(f.n_out())}
            else:
                applied = {f.name_out(i): np.zeros((0, f.size1_out(i))) for i in range(f.n_out())}
            run.applied = applied
        else:
            hold = ZeroOrderHold(options.control_rate, options.max_substep, options.noise)
            run = hold.integrate(controller, fns, s0, args.t_final, args.progress, budget)
            assert run.applied is not None
            applied = run.applied
        loop = closed_loop(controller, params, "vehicle")
        outputs = _sampled(loop, run.t, run.states[:, :ZBAR_SIZE])
        stats = run.stats
        if options.thrust_max is not None and len(run.t):
            U = applied["U"]
            sat = (U >= options.thrust_max - 1e-12) | (U <= 0.0)
            stats["thrust_saturated_fraction"] = float(sat.any(axis=1).mean())
            if run.status is Status.CABLE_SLACK:
                run.message = thrust_limit_advice(run.message, U[-1], options.thrust_max)
            if sat.any():
                run.message += (
                    f" Thrust saturated (0 or thrust_max = {options.thrust_max:g} N) in "
                    f"{stats['thrust_saturated_fraction']:.1%} of the samples."
                )
        stats["plant"] = repr(options)
        return assemble(
            run, outputs, vehicle=True, mode=controller.mode, wall0=wall0,
            reference=controller.reference, d_i=(params.d1, params.d2),
        )  # fmt: skip


def thrust_limit_advice(message: str, U: NDArray[np.float64], thrust_max: float) -> str:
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
