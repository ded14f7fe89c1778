"""Rigid vehicles flown by step 5's torques (theory §9): the 48-state plant of the one engine.

:class:`RigidPlant` flies a :class:`tetherbar.TorqueController` (or step 4 behind a body-rate
loop, :class:`tetherbar.control.RateLoopController`) on the model with rigid
vehicles (:func:`tetherbar.symbolic.dynamics.vector_field_rigid`) with the plant's parameters
(which may differ from the controller's) and the controller's vehicles. The law's CasADi graph
(``torque``) is composed with the plant into one closed loop, integrated by the adaptive solver
with the events, statuses and budgets of every other engine (:mod:`tetherbar.sim.events`).

The margins are every row of :data:`tetherbar.sim.margins.MARGINS`: step 4's (the tensions,
``n_i . r_i``, ``|T_icl|``, ``|ucl_i|``) and the heading margins ``|Pi(r_i) c_i|`` of the yaw
law (theory §9.6), monitored at every accepted step and located on the step's dense output like
every other edge: a run whose desired heading axis becomes undefined ends at that time with
``ILL_POSED`` and keeps its trajectory up to it. A heading margin is a norm, though: where a
thrust axis passes through ``c_i`` it touches zero and rises again, inside one step, and no
check at the ends of the steps sees it (the state after is inside the domain; the vehicle's own
heading axis is then opposite the law's). After the integration, the intervals between samples
where the margin could have dipped that far (its values there against a bound on its rate)
are integrated again and searched step by step on their dense output, and the run is cut at
the first touch (:func:`_heading_touch`); on the paper's circle no interval qualifies.

With ``compiled=True`` the continuous loop's compiled functions (the compiled engine's
``rhs`` and ``monitor``, and ``sample``, ``heading`` and the Python path's ``rhs`` and
``monitor``) take the numbers of the controller and the plant as an input ``p``
(:func:`parametric_rigid_loop`: the parameters, the gains with step 5's, the reference's
coefficients, the inertias, a constant heading, the plant's parameters, the rotors' numbers),
compiled once per structure and bound to each controller's and plant's numbers: a second
controller or rotor set with other numbers compiles nothing. A sampled rate loop's hold keeps its
numbers folded in (one compile per controller).

The rotations are integrated as 3x3 matrices in the state (no projection between steps): at
the default tolerances (``rtol = atol = 1e-10``) their distance from SO(3),
``max |R_i^T R_i - I|``, stays near 1e-10 over a 30-s run. It is measured at every sample and
reported in ``stats["rotation_drift"]`` (the largest) and ``SimulationResult.rotation_drift``.

A continuous rate loop's integral ``I_i' = e_i`` is integrated with the plant (after ``x``
and the rotor speeds). A **sampled** rate loop (``rate_hz``) is flown period by period: at
``t_k = k / rate_hz`` its command is computed from the state and the margins are checked, then
the plant is integrated to ``t_{k+1}`` under that command by RK4 substeps of at most
:data:`HOLD_SUBSTEP` (2 per period at 500 Hz), the command and the substeps of
:data:`PERIODS_PER_CALL` periods composed into one CasADi call. Fixed steps rather than the
adaptive integrator restarted at each sample: the held command makes the right-hand side smooth
inside each period (the fastest mode left is the 40-ms motor lag), so a fixed RK4 step resolves
it to 1e-8 over seconds (halving the substep changes the state 16 times less), whereas DOP853
would pay its start-up and error control again at every one of the 15,000 samples of a 30-s run
at 500 Hz. A domain edge (the heading margins included) is detected at the sample that first
sees it (within one period).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from ..control.graphs import field_values, symbolic_copy
from ..control.rate_loop import RateLoopController
from ..control.torque import TorqueController
from ..model import check_admissible
from ..params import SystemParams
from ..rigid import orthogonality_drift, zbar_of
from ..state import X_RIGID_SIZE, XR, ZBAR, ZBAR_SIZE, check_vector, pair
from ..symbolic import dynamics as dyn
from ..symbolic.backend import FastFunction, compile_function
from ..symbolic.geometry import row_major
from .compiled import fast_loop
from .events import (
    Probe,
    Stage,
    Supervision,
    all_finite,
    domain_message,
    first_dip,
    violation,
)
from .margins import HEADING_TOLERANCE, MARGIN_STATUS, N_POINT_MASS
from .protocol import StructureFunctions, cached
from .result import Integration, SimulationResult, Status, assemble_rigid
from .rotors import N_ROTORS, RotorOptions, allocate, rotor_matrices, symbolic_rotors
from .solvers import SCIPY_MIN_RTOL, Adaptive

__all__ = ["RigidPlant", "ROTATION_TOLERANCE", "check_rigid_state", "heading_edge"]

#: Largest ``max |R_i^T R_i - I|`` accepted in an initial state (use
#: :func:`tetherbar.rigid.project_rotations` to put a state on SO(3)).
ROTATION_TOLERANCE = 1e-9


def check_rigid_state(params: SystemParams, name: str, x: Any) -> NDArray[np.float64]:
    """The 48-state ``x`` as a float array if its ``z`` is on the manifold of ``params`` and
    its ``R_i`` on SO(3) (to :data:`ROTATION_TOLERANCE`), or raise ValueError naming ``name``."""
    arr = check_vector(name, x, X_RIGID_SIZE)
    drift = orthogonality_drift(arr)
    if not drift <= ROTATION_TOLERANCE:
        raise ValueError(
            f"{name} must hold rotation matrices R1, R2 (entries 24-41, row-major): "
            f"max |R_i^T R_i - I| = {drift:.3g}, expected at most {ROTATION_TOLERANCE:g}; use "
            "tetherbar.rigid.project_rotations"
        )
    dets = [float(np.linalg.det(arr[s].reshape(3, 3))) for s in XR.R]
    if not min(dets) > 0.0:
        raise ValueError(
            f"{name} must hold proper rotations R1, R2 (det +1), got determinants "
            f"{dets[0]:.3g}, {dets[1]:.3g}"
        )
    check_admissible(params, name, zbar_of(arr), ZBAR_SIZE)
    return arr


@dataclass
class _RigidLoop:
    rhs: FastFunction
    monitor: FastFunction
    torque: FastFunction
    sample: ca.Function
    #: the symbolic ``rhs`` and ``monitor``, for the compiled engine (:mod:`tetherbar.sim.compiled`)
    rhs_graph: ca.Function
    monitor_graph: ca.Function
    #: ``(t, s) -> (heading_margin, heading_speed)`` (2,) each, for :func:`_heading_touch`
    heading: FastFunction
    initial: FastFunction | None = None


Law = TorqueController | RateLoopController


@dataclass(frozen=True)
class _View:
    """What the closed loop reads of a controller: its graphs, step 4's, its reference and
    vehicles: numbers, or the symbols of its parametric form (:meth:`TorqueController.
    parametric`)."""

    graphs: Any
    step4: Any
    reference: Any
    vehicles: Any
    rate_loop: bool


def _view(controller: Law) -> _View:
    return _View(controller.graphs, controller.step4.graphs, controller.reference,
                 controller.vehicles, isinstance(controller, RateLoopController))  # fmt: skip


def _rotor_plant(rotors: Any, w: Any, U: Any, tau: Any) -> Any:
    """What the rotors apply and how their speeds move: ``(U, tau, w', w_c, alpha, beta)``."""
    assert rotors.rotors is not None
    U_app, tau_app, w_dot, w_cmd, alphas, betas = [], [], [], [], [], []
    for i, rot in enumerate(rotors.rotors):
        f_des, alpha, beta = allocate(rot, U[i], pair(tau)[i])
        wc = ca.sqrt(f_des / rot.k_f)
        wi = w[4 * i : 4 * i + 4]
        applied = ca.mtimes(rotor_matrices(rot)[0], rot.k_f * wi**2)
        U_app.append(applied[0])
        tau_app.append(applied[1:4])
        w_dot.append((wc - wi) / rot.motor_time_constant)
        w_cmd.append(wc)
        alphas.append(alpha)
        betas.append(beta)
    return (ca.vertcat(*U_app), ca.vertcat(*tau_app), ca.vertcat(*w_dot), ca.vertcat(*w_cmd),
            ca.vertcat(*alphas), ca.vertcat(*betas))  # fmt: skip


def memory_size(controller: Law) -> int:
    """Entries of the controller's own state after ``x`` and the rotor speeds (a rate loop's
    integrals and last errors, :attr:`RateLoopController.memory_size`)."""
    return controller.memory_size if isinstance(controller, RateLoopController) else 0


def _law(controller: _View, t: Any, x: Any, m: Any) -> dict[str, Any]:
    """``U``, ``tau``, ``margins``, ``heading_margin`` and ``m_out`` of the law at ``(t, x)``
    with memory ``m``."""
    if controller.rate_loop:
        return dict(controller.graphs.law(t=t, x=x, m=m))
    law = dict(controller.graphs.torque(t=t, x=x))
    law["m_out"] = ca.DM.zeros(0)
    return law


def _open_loop(
    controller: _View,
    params: SystemParams,
    rotors: Any,
    t: Any,
    s: Any,
    U: Any,
    tau: Any,
) -> tuple[Any, Any, dict[str, Any], Any]:
    """The plant under the commanded ``(U, tau)``: the derivative of ``(x, w)`` (``w``: the
    rotor speeds, with ``rotors``), the tensions, the named outputs of a sample (``U``,
    ``tau``, ``u``, ``tensions`` the applied ones) and the commanded rotor speeds."""
    x = s[:X_RIGID_SIZE]
    extra: dict[str, Any] = {}
    w_dot = w_cmd = None
    if rotors is not None:
        w = s[X_RIGID_SIZE : X_RIGID_SIZE + N_ROTORS]
        U, tau, w_dot, w_cmd, alpha, beta = _rotor_plant(rotors, w, U, tau)
        extra = {"rotor_speeds": w, "alpha": alpha, "beta": beta}
    x_dot = dyn.vector_field_rigid(params, controller.vehicles, x, U, tau)
    if w_dot is not None:
        x_dot = ca.vertcat(x_dot, w_dot)
    zbar = dyn.zbar_of(x)
    z = x[XR.z]
    u = ca.vertcat(U[0] * zbar[ZBAR.r1], U[1] * zbar[ZBAR.r2])
    d4 = controller.step4.diagnostics(t=t, zbar=zbar)
    V, W = controller.graphs.lyapunov(t, x)
    tensions = dyn.tensions(params, z, u)
    Rs = [dyn.rotation(x, i) for i in range(2)]
    varpi = ca.vertcat(*[ca.mtimes(Rs[i], x[XR.Omega[i]]) for i in range(2)])
    gram = [ca.mtimes(R.T, R) - ca.DM.eye(3) for R in Rs]
    outputs = {
        "U": U, "omega_r": varpi, "u": u, "tensions": tensions, "V": V, "W": W,
        "e_p": d4["e_p"], "cos_theta": d4["cos_theta"], "cos_gamma": d4["cos_gamma"],
        "T_cl_norm": d4["T_cl_norm"], "n_dot_r": d4["n_dot_r"], "tau": tau,
        "ref_p": controller.reference.position(t), "ref_n": controller.reference.direction(t),
        "drift": ca.mmax(ca.fabs(dyn.constraint_residual(params, zbar))),
        "rotation_drift": ca.mmax(ca.fabs(ca.vertcat(row_major(gram[0]), row_major(gram[1])))),
        **extra,
    }  # fmt: skip
    return x_dot, tensions, outputs, w_cmd


def _sizes(controller: Law, rotors: RotorOptions | None) -> tuple[int, int]:
    """The plant's state size (``x`` and the rotor speeds) and the whole state's."""
    plant = X_RIGID_SIZE + (N_ROTORS if rotors is not None else 0)
    return plant, plant + memory_size(controller)


def _functions(
    controller: _View,
    params: SystemParams,
    rotors: Any,
    sizes: tuple[int, int],
    extra: list[Any],
) -> dict[str, ca.Function]:
    """``rhs``, ``monitor`` (every margin of :data:`tetherbar.sim.margins.MARGINS`: the
    tensions, step 4's margins, the heading margins), ``torque`` (``U``, ``tau``), the named
    ``sample`` outputs and ``heading`` (for :func:`_heading_touch`) of the continuous closed
    loop, and with ``rotors`` ``initial`` (the speeds commanded at ``s``); the state is ``x``,
    then the 8 rotor speeds with ``rotors``, then the controller's memory; ``extra`` are further
    inputs after ``(t, s)`` (the numbers' symbols of a parametric loop, input ``p``)."""
    t = ca.SX.sym("t")
    n_plant, size = sizes
    s = ca.SX.sym("s", size)
    x = s[:X_RIGID_SIZE]
    law = _law(controller, t, x, s[n_plant:])
    x_dot, tensions, outputs, w_cmd = _open_loop(
        controller, params, rotors, t, s, law["U"], law["tau"]
    )
    x_dot = ca.vertcat(x_dot, law["m_out"])
    monitor = ca.vertcat(tensions, law["margins"], law["heading_margin"])
    outputs["heading_margin"] = law["heading_margin"]
    outputs["heading_speed"] = _heading_speed(controller, t, x, outputs["omega_r"])
    ins, names = [t, s, *extra], ["t", "x", *(["p"] if extra else [])]
    fns = {
        "rhs": ca.Function("rigid_rhs", ins, [x_dot], names, ["x_dot"]),
        "monitor": ca.Function("rigid_monitor", ins, [monitor], names, ["margins"]),
        "torque": ca.Function("rigid_torque", ins, [law["U"], law["tau"]], names, ["U", "tau"]),
        "sample": ca.Function("rigid_sample", ins, list(outputs.values()), names,
                              list(outputs)),
        "heading": ca.Function("rigid_heading", ins, [outputs["heading_margin"],
                               outputs["heading_speed"]], names, ["margin", "speed"]),
    }  # fmt: skip
    if w_cmd is not None:
        fns["initial"] = ca.Function("rotor_initial", ins, [w_cmd], names, ["w"])
    return fns


#: The functions of the continuous loop compiled for the compiled engine and the Python
#: path's calls (``torque`` and ``initial`` are called a few times per run, interpreted).
COMPILED = ("rhs", "monitor", "sample", "heading")


def _build(controller: Law, params: SystemParams, rotors: RotorOptions | None) -> _RigidLoop:
    """The continuous closed loop (:func:`_functions`); compiled, once per structure and
    bound to the numbers of the controller and plant (:func:`parametric_rigid_loop`), or with
    the numbers folded in when the controller has no parametric form."""
    fns = _functions(_view(controller), params, rotors, _sizes(controller, rotors), [])
    fast = dict(fns)
    if controller.compiled:
        form = parametric_rigid_loop(controller, params, rotors)
        if form is None:
            fast.update({name: compile_function(fns[name]) for name in COMPILED})
        else:
            fast.update({name: form.bound(name) for name in COMPILED})
    return _RigidLoop(
        rhs=FastFunction(fast["rhs"]),
        monitor=FastFunction(fast["monitor"]),
        torque=FastFunction(fns["torque"]),
        sample=fast["sample"],
        rhs_graph=fns["rhs"],
        monitor_graph=fns["monitor"],
        heading=FastFunction(fast["heading"]),
        initial=FastFunction(fns["initial"]) if "initial" in fns else None,
    )


def parametric_rigid_loop(
    controller: Law, params: SystemParams, rotors: RotorOptions | None
) -> StructureFunctions | None:
    """The continuous closed loop of ``controller`` on the rigid plant with parameters
    ``params`` (and ``rotors``), with every number an input (the controller's, ``params``'
    fields, then each vehicle's rotors' as :func:`~tetherbar.sim.rotors.symbolic_rotors`
    lists them), or None when the controller has no parametric form (a custom reference,
    ``fold_numbers``)."""
    par = controller.parametric()
    if par is None:
        return None
    sizes = _sizes(controller, rotors)
    structure = ("rigid", par.structure, rotors is not None, sizes)
    rotor_values: list[float] = []
    if rotors is not None and rotors.rotors is not None:
        for i, rot in enumerate(rotors.rotors):
            rotor_values += symbolic_rotors(rot, f"rotors{i + 1}")[2]

    def build() -> dict[str, ca.Function]:
        sym_plant, plant_syms, _, _ = symbolic_copy(params, "plant")
        view = _View(par.graphs, par.step4, par.reference, par.vehicles,
                     isinstance(controller, RateLoopController))  # fmt: skip
        sym_rotors, rotor_syms = None, []
        if rotors is not None and rotors.rotors is not None:
            pair_ = [symbolic_rotors(rot, f"rotors{i + 1}") for i, rot in
                     enumerate(rotors.rotors)]  # fmt: skip
            sym_rotors = _SymbolicRotorOptions((pair_[0][0], pair_[1][0]))
            rotor_syms = [*pair_[0][1], *pair_[1][1]]
        p = ca.vertcat(par.symbols, *plant_syms, *rotor_syms)
        return _functions(view, sym_plant, sym_rotors, sizes, [p])

    values = np.concatenate([par.values, field_values(params), rotor_values])
    return StructureFunctions.shared(structure, build, values)


@dataclass(frozen=True)
class _SymbolicRotorOptions:
    """A :class:`RotorOptions` whose rotors' numbers are symbols (:func:`symbolic_rotors`)."""

    rotors: tuple[Any, Any]


def _heading_speed(controller: _View, t: Any, x: Any, varpi: Any) -> Any:
    """``|r_i'| + |psi*_i'|`` (2,), 1/s, a bound on ``|d/dt Pi(r_i) c_i|`` at ``(t, x)``; zeros
    for a law without a heading.

    With ``v = Pi(r) c = c - (r . c) r``: ``v' = (c' - (r . c') r) - ((r' . c) r + (r . c) r')``;
    the first term is at most ``|c'| = |psi*'|``, and the second has the orthogonal components
    ``(r' . c) r`` and ``(r . c) r'`` (``r' = omega x r`` is normal to ``r``), of norm
    ``|r'| ((e . c)^2 + (r . c)^2)^(1/2) <= |r'|`` with ``e = r'/|r'|``."""
    if controller.rate_loop:
        return ca.DM.zeros(2)
    psi_dot = ca.jacobian(controller.graphs.heading(t), t)
    w = pair(varpi)
    rs = [dyn.rotation(x, i)[:, 2] for i in range(2)]
    return ca.vertcat(*[ca.norm_2(ca.cross(w[i], rs[i])) + ca.fabs(psi_dot[i]) for i in range(2)])


def _loop(controller: Law, params: SystemParams, rotors: RotorOptions | None) -> _RigidLoop:
    return cached(controller, "rigid", (params, rotors), lambda: _build(controller, params, rotors))


def _sample(loop: _RigidLoop, run: Integration) -> dict[str, Any]:
    f, n = loop.sample, len(run.t)
    if n == 0:
        return {f.name_out(i): np.zeros((0, f.size1_out(i))) for i in range(f.n_out())}
    res = f.map(n)(ca.DM(run.t).T, ca.DM(run.states.T))
    return {f.name_out(i): np.asarray(ca.densify(res[i])).T for i in range(f.n_out())}


# --- the sampled rate loop ------------------------------------------------------------------

#: Longest RK4 substep of the plant while a sampled rate loop's command is held, s.
HOLD_SUBSTEP = 1e-3
#: Control periods integrated per call of the compiled hold (the margins of each are checked
#: after the call; the periods after a violation are discarded).
PERIODS_PER_CALL = 50


@dataclass
class _SampledLoop:
    periods: ca.Function
    step: ca.Function
    sample: ca.Function
    initial: FastFunction | None
    substeps: int


def _build_sampled(
    controller: RateLoopController, params: SystemParams, rotors: RotorOptions | None
) -> _SampledLoop:
    """One control period as one CasADi function of ``(s, t)``: the rate loop's command at the
    sample (``U``, ``tau``, the margins with the tensions under it, the new memory), then the
    plant under that command over the period by RK4 substeps; ``periods`` is it accumulated over
    :data:`PERIODS_PER_CALL` periods, ``sample`` the named outputs of a sample under a held
    command ``(t, s, U, tau)``."""
    assert controller.rate_hz is not None
    period = 1.0 / controller.rate_hz
    n_sub = max(1, math.ceil(period / HOLD_SUBSTEP - 1e-9))
    h = period / n_sub
    n_plant, size = _sizes(controller, rotors)
    t, U_h, tau_h = ca.SX.sym("t"), ca.SX.sym("U", 2), ca.SX.sym("tau", 6)
    y = ca.SX.sym("y", n_plant)
    view = _view(controller)
    y_dot, tensions, outputs, w_cmd = _open_loop(view, params, rotors, t, y, U_h, tau_h)
    f = ca.Function("hold_rhs", [t, y, U_h, tau_h], [y_dot])
    tens = ca.Function("hold_tensions", [t, y, U_h, tau_h], [tensions])
    s = ca.SX.sym("s", size)
    law = _law(view, t, s[:X_RIGID_SIZE], s[n_plant:])
    U, tau = law["U"], law["tau"]
    yk = s[:n_plant]
    for i in range(n_sub):
        ti = t + i * h
        k1 = f(ti, yk, U, tau)
        k2 = f(ti + h / 2, yk + h / 2 * k1, U, tau)
        k3 = f(ti + h / 2, yk + h / 2 * k2, U, tau)
        k4 = f(ti + h, yk + h * k3, U, tau)
        yk = yk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    margins = ca.vertcat(tens(t, s[:n_plant], U, tau), law["margins"], law["heading_margin"])
    step = ca.Function(
        "rate_loop_period", [s, t], [ca.vertcat(yk, law["m_out"]), U, tau, margins],
        ["s", "t"], ["s_next", "U", "tau", "margins"],
    )  # fmt: skip
    sample = ca.Function(
        "hold_sample", [t, y, U_h, tau_h], list(outputs.values()), ["t", "y", "U_held", "tau_held"],
        list(outputs),
    )  # fmt: skip
    fast = compile_function if controller.compiled else (lambda fn: fn)
    step = fast(step)
    initial = None
    if w_cmd is not None:
        initial = FastFunction(ca.Function("rotor_initial", [t, y, U_h, tau_h], [w_cmd]))
    return _SampledLoop(
        periods=step.mapaccum("rate_loop_periods", PERIODS_PER_CALL),
        step=step,
        sample=fast(sample),
        initial=initial,
        substeps=n_sub,
    )


def _sampled_loop(
    controller: RateLoopController, params: SystemParams, rotors: RotorOptions | None
) -> _SampledLoop:
    return cached(controller, "rigid-sampled", (params, rotors),
                  lambda: _build_sampled(controller, params, rotors))  # fmt: skip


def _fly_sampled(
    controller: RateLoopController,
    loop: _SampledLoop,
    s0: NDArray[np.float64],
    args: Any,
) -> tuple[Integration, dict[str, Any]]:
    """The sampled rate loop from ``s0``: at each ``t_k = k / rate_hz`` the command is computed
    and the margins checked, then held while RK4 substeps integrate the plant to ``t_{k+1}``.
    The result is sampled at the first control instant on or after each multiple of
    ``sample_dt`` (every instant if ``sample_dt`` is shorter than the period); the run ends at
    the last control instant not after ``t_final``."""
    assert controller.rate_hz is not None
    rate = controller.rate_hz
    period = 1.0 / rate
    if args.method not in (None, "", "DOP853"):
        raise ValueError(
            f"method = {args.method!r:.80} cannot be used with a sampled rate loop (rate_hz = "
            f"{rate:g} Hz): the plant is integrated by RK4 substeps of at most "
            f"{HOLD_SUBSTEP:g} s while each command is held; omit method"
        )
    n_periods = int(math.floor(args.t_final * rate + 1e-9))
    if n_periods < 1:
        raise ValueError(
            f"rate_hz = {rate:g} Hz holds each command for {period:g} s, longer than t_final "
            f"= {args.t_final:g} s: expected at least one control period in the run"
        )
    budget = args.budget()
    budget.check_fixed(
        n_periods * loop.substeps, args.t_final,
        f"the sampled rate loop at rate_hz = {rate:g} Hz with {loop.substeps} RK4 substeps "
        "per period",
    )  # fmt: skip
    n_grid = int(math.floor(args.t_final / args.sample_dt + 1e-9)) + 1
    marks = np.ceil(np.arange(n_grid) * args.sample_dt * rate - 1e-6).astype(np.int64)
    record = np.zeros(n_periods + 1, dtype=bool)
    record[marks[marks <= n_periods]] = True
    record[n_periods] = True
    ts: list[float] = []
    states: list[NDArray[np.float64]] = []
    held: list[NDArray[np.float64]] = []
    status, message, t_event = Status.SUCCESS, "reached t_final", None
    s = s0.copy()
    k0 = 0
    while k0 <= n_periods and status is Status.SUCCESS:
        ks = np.arange(k0, k0 + PERIODS_PER_CALL)
        out = loop.periods(s, ca.DM(ks * period).T)
        after = np.asarray(out[0])
        pre = np.column_stack([s, after[:, :-1]])
        U, tau, margins = (np.asarray(v) for v in out[1:4])
        for j, k in enumerate(ks[: n_periods + 1 - k0]):
            t_k = float(k * period)
            command = np.concatenate([U[:, j], tau[:, j]])
            if not (all_finite(pre[:, j]) and all_finite(command) and all_finite(margins[:, j])):
                status, t_event = Status.NON_FINITE, t_k
                what = ("the state after the hold" if not all_finite(pre[:, j]) else
                        "the rate loop's command (U, tau) or the tensions under it")  # fmt: skip
                last = f"{ts[-1]:.4f}" if ts else "0"
                message = (
                    f"NON_FINITE at t = {t_k:.4f} s: {what} is not finite; the trajectory up "
                    f"to t = {last} s is kept. Try: {Status.NON_FINITE.advice}."
                )
                if not ts:  # the initial sample is always kept
                    ts.append(t_k)
                    states.append(pre[:, j].copy())
                    held.append(command)
                break
            edge = violation(margins[:, j])
            if record[k] or edge is not None:
                ts.append(t_k)
                states.append(pre[:, j].copy())
                held.append(command)
            if edge is not None:
                status, t_event = MARGIN_STATUS[edge], t_k
                message = domain_message(edge, t_k, float(margins[edge, j]))
                break
        k0 += PERIODS_PER_CALL
        s = after[:, -1].copy()
        if status is Status.SUCCESS and k0 <= n_periods:
            if args.progress is not None:
                args.progress(k0 * period)
            over = budget.wall_exceeded(k0 * loop.substeps, k0 * period)
            if over is not None:
                status, message, t_event = Status.BUDGET_EXCEEDED, over, k0 * period
    stats: dict[str, Any] = {"method": "zoh-rk4", "rate_hz": rate, "substeps": loop.substeps,
                             "steps": min(k0, n_periods) * loop.substeps}  # fmt: skip
    run = Integration(np.array(ts), np.array(states), status, message, t_event, stats)
    f, n = loop.sample, len(ts)
    hold = np.array(held)
    n_plant = f.size1_in(1)
    res = f.map(n)(ca.DM(run.t).T, ca.DM(run.states[:, :n_plant].T), ca.DM(hold[:, :2].T),
                   ca.DM(hold[:, 2:].T))  # fmt: skip
    outputs = {f.name_out(i): np.asarray(ca.densify(res[i])).T for i in range(f.n_out())}
    return run, outputs


def heading_edge(
    ts: NDArray[np.float64], margin: NDArray[np.float64], t_event: float | None
) -> tuple[int, str, float] | None:
    """The first sample where a desired heading axis is undefined, if any: the samples to
    keep, the message and the time.

    For a plant whose run can only be checked at its samples (the RotorPy plant, whose joint
    state is not this module's closed loop); :class:`RigidPlant` stops at the edge itself
    (the heading rows of its monitor and :func:`_heading_touch`)."""
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero(~(margin > HEADING_TOLERANCE).all(axis=1))
    if bad.size == 0 or (t_event is not None and ts[bad[0]] > t_event):
        return None
    k = int(bad[0])
    i = int(np.flatnonzero(~(margin[k] > HEADING_TOLERANCE))[0])
    keep = max(k, 1)
    return keep, (
        f"ILL_POSED at t = {ts[k]:.4f} s: the desired heading axis of vehicle {i + 1} is "
        f"undefined (|Pi(r{i + 1}) c{i + 1}| = {margin[k, i]:.3g}): its thrust axis is "
        f"horizontal and along the desired heading; the trajectory up to t = "
        f"{ts[keep - 1]:.4f} s is kept. Try: {Status.ILL_POSED.advice}."
    ), float(ts[k])  # fmt: skip


#: Safety factor on the bound :func:`_heading_speed` takes at the ends of an interval (two
#: samples, or one step of the search), for the rate of a heading margin inside it.
TOUCH_SAFETY = 2.0


def _room(m_a: Any, m_b: Any, rate: Any, width: Any) -> Any:
    """Whether a margin with values ``m_a``, ``m_b`` at the ends of an interval of ``width`` s
    and rate at most ``rate`` may reach :data:`HEADING_TOLERANCE` inside it (false for
    non-finite values: a run keeps only finite samples, nothing is searched past them)."""
    with np.errstate(invalid="ignore"):
        return (0.5 * (m_a + m_b - rate * width) <= HEADING_TOLERANCE) & np.isfinite(rate)


def _heading_touch(
    loop: _RigidLoop, run: Integration, outputs: dict[str, Any], args: Any
) -> tuple[float, int, NDArray[np.float64], int] | None:
    """Where a heading margin touches its edge between two samples, if it does: ``(t, i, s,
    k)``, the time located to machine precision, the vehicle, the state there and the sample
    before.

    ``|Pi(r_i) c_i|`` is a norm: where the thrust axis passes through ``c_i`` it touches zero
    and rises again (the law's ``h_i`` flips; the state after is inside the domain), usually
    inside one step, so the engines' checks at the ends of the steps cannot see it. An interval
    between samples may hold such a dip when its end values leave room for it under the bound
    on the margin's rate (:func:`_heading_speed` at its ends, times :data:`TOUCH_SAFETY`); it
    is then integrated again from the sample by SciPy's DOP853 at the run's tolerances, and each
    of its steps that leaves room under the same bound at the step's ends is searched on the
    dense output (:func:`tetherbar.sim.events.first_dip`)."""
    if len(run.t) < 2:
        return None
    margin, speed = outputs["heading_margin"], outputs["heading_speed"]
    rates = TOUCH_SAFETY * np.maximum(speed[:-1], speed[1:])
    room = _room(margin[:-1], margin[1:], rates, np.diff(run.t)[:, None])
    for k in np.flatnonzero(room.any(axis=1)):
        t0, t1 = float(run.t[k]), float(run.t[k + 1])
        sol = solve_ivp(lambda t, y: loop.rhs(t, y)[0], (t0, t1), run.states[k],
                        method="DOP853", rtol=max(args.rtol, SCIPY_MIN_RTOL), atol=args.atol,
                        max_step=args.max_step, dense_output=True)  # fmt: skip
        if sol.status != 0:
            continue  # the engine's own outcome stands
        dense = sol.sol
        ends = [loop.heading(float(t), y) for t, y in zip(sol.t, sol.y.T, strict=True)]
        for j in range(len(sol.t) - 1):
            a, b = float(sol.t[j]), float(sol.t[j + 1])
            (m_a, v_a), (m_b, v_b) = ends[j][:2], ends[j + 1][:2]
            found = []
            for i in range(2):
                rate = TOUCH_SAFETY * max(float(v_a[i]), float(v_b[i]))
                if not _room(float(m_a[i]), float(m_b[i]), rate, b - a):
                    continue

                def g(t: float, i: int = i, dense: Any = dense) -> float:
                    return float(loop.heading(t, dense(t))[0][i])

                t_i = first_dip(g, a, b, HEADING_TOLERANCE, rate)
                if t_i is not None:
                    found.append((t_i, i))
            if found:
                t_e, i = min(found)
                return t_e, i, np.asarray(dense(t_e), dtype=float), int(k)
    return None


@dataclass(frozen=True)
class RigidPlant:
    """The rigid vehicles with parameters ``params`` (theory §9.1) flown by a
    :class:`~tetherbar.control.torque.TorqueController` (adaptive solvers only), or by
    step 4 behind a body-rate loop (:class:`~tetherbar.control.rate_loop.RateLoopController`,
    whose ``V``, ``W`` are step 4's ``V1..V4``, ``W1..W4``; sampled, it is flown under a
    zero-order hold, module docstring), on the ideal torques or on ``rotors``.

    The result's ``state`` is ``zbar = (z, r_1, r_2)`` (so every metric, figure and file of a
    point-mass run applies), ``rigid_state`` the 48-state, ``omega_r`` the vehicles'
    world-frame angular velocities ``R_i Omega_i``, ``torques`` the body torques; ``V``, ``W``
    hold ``V1..V5``, ``W1..W5``.
    """

    params: SystemParams
    rotors: RotorOptions | None = None

    def fly(self, controller: Law, x0: NDArray[np.float64], args: Any) -> SimulationResult:
        wall0 = time.perf_counter()
        n_plant, size = _sizes(controller, self.rotors)
        s0 = np.zeros(size)
        s0[:X_RIGID_SIZE] = x0
        if isinstance(controller, RateLoopController) and controller.memory_size:
            s0[n_plant:] = np.asarray(controller.graphs.memory0(0.0, x0), dtype=float).ravel()
        if isinstance(controller, RateLoopController) and controller.rate_hz is not None:
            sampled = _sampled_loop(controller, self.params, self.rotors)
            if sampled.initial is not None:  # the motors start at the speeds commanded at x0
                U0, tau0 = (np.asarray(v, dtype=float).ravel()
                            for v in controller.graphs.law(0.0, x0, s0[n_plant:])[:2])  # fmt: skip
                s0[X_RIGID_SIZE:n_plant] = sampled.initial(0.0, s0[:n_plant], U0, tau0)[0]
            run, outputs = _fly_sampled(controller, sampled, s0, args)
        else:
            run, outputs = self._fly_continuous(controller, s0, args)
        rigid_states = run.states[:, :X_RIGID_SIZE]
        rot = outputs["rotation_drift"][:, 0]
        if self.rotors is not None and len(run.t):
            cut = {"roll_pitch": outputs["alpha"] < 1.0 - 1e-12,
                   "yaw": outputs["beta"] < 1.0 - 1e-12}  # fmt: skip
            for name, mask in cut.items():
                run.stats[f"{name}_saturated_fraction"] = float(mask.any(axis=1).mean())
            either = cut["roll_pitch"].any(axis=1) | cut["yaw"].any(axis=1)
            run.stats["rotor_saturated_fraction"] = float(either.mean())
            run.stats["plant"] = "rotors: " + repr(self.rotors)
        run.stats["rotation_drift"] = float(rot.max()) if len(rot) else 0.0
        run.stats.setdefault("plant", "rigid")
        run.states = zbar_of(rigid_states) if len(rigid_states) else np.zeros((0, ZBAR_SIZE))
        speeds = outputs["rotor_speeds"].reshape(-1, 2, 4) if self.rotors is not None else None
        return assemble_rigid(
            run, outputs, wall0=wall0, reference=controller.reference,
            d_i=(self.params.d1, self.params.d2), rigid_state=rigid_states,
            torques=outputs["tau"].reshape(-1, 2, 3), rotation_drift=rot, rotor_speeds=speeds,
        )  # fmt: skip

    def _fly_continuous(
        self, controller: Law, s0: NDArray[np.float64], args: Any
    ) -> tuple[Integration, dict[str, Any]]:
        loop = _loop(controller, self.params, self.rotors)
        if loop.initial is not None:  # the motors start at the speeds commanded at x0
            n_plant = _sizes(controller, self.rotors)[0]
            s0 = s0.copy()
            s0[X_RIGID_SIZE:n_plant] = loop.initial(0.0, s0)[0]

        def rotations(t: float, s: NDArray[np.float64]) -> Any:
            return s[XR.R1.start : XR.Omega2.stop]

        stages: list[Stage] = [
            ("the rotations and body rates (R1, R2, Omega1, Omega2)", rotations),
            ("the thrusts and torques (U, tau)",
             lambda t, s: np.concatenate(loop.torque(t, s)[:2])),
            ("the cable tensions (T1, T2)", lambda t, s: loop.monitor(t, s)[0][:2]),
            ("the state derivative", lambda t, s: loop.rhs(t, s)[0]),
        ]  # fmt: skip
        probe = Probe(controller.reference, stages, XR.z.stop)
        supervision = Supervision(args.budget(), probe, args.progress)
        adaptive = Adaptive(args.method or "DOP853", args.rtol, args.atol, args.sample_dt,
                            args.max_step)  # fmt: skip
        compiled = fast_loop(
            controller, ("rigid", self.params, self.rotors), loop.rhs_graph, loop.monitor_graph,
            args, parametric=lambda: parametric_rigid_loop(controller, self.params, self.rotors),
        )  # fmt: skip
        run = adaptive.integrate(loop.rhs, loop.monitor, s0, args.t_final, supervision, compiled)
        outputs = _sample(loop, run)
        touch = _heading_touch(loop, run, outputs, args)
        if touch is not None:
            t_e, i, s_e, k = touch
            row = N_POINT_MASS + i
            value = float(loop.monitor(t_e, s_e)[0][row])
            run.t = np.append(run.t[: k + 1], t_e)
            run.states = np.vstack([run.states[: k + 1], s_e])
            run.status, run.t_event = MARGIN_STATUS[row], t_e
            run.message = domain_message(row, t_e, value)
            outputs = _sample(loop, run)
        return run, outputs
