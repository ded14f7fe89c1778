"""Rigid vehicles flown by step 5's torques (theory §9): the 48-state plant of the one engine.

:class:`RigidPlant` flies a :class:`tetherbar.TorqueController` on the model with rigid
vehicles (:func:`tetherbar.symbolic.dynamics.vector_field_rigid`) with the plant's parameters
(which may differ from the controller's) and the controller's vehicles. The law's CasADi graph
(``torque``) is composed with the plant into one closed loop, integrated by the adaptive solver
with the events, statuses and budgets of every other engine (:mod:`tetherbar.sim.events`).

The margins are step 4's (the tensions, ``n_i . r_i``, ``|T_icl|``, ``|ucl_i|``, monitored at
every accepted step) and the heading margins ``|Pi(r_i) c_i|`` of the yaw law (theory §9.6),
checked at every sample: a run whose desired heading axis becomes undefined ends there with
``ILL_POSED`` and keeps its trajectory up to the sample before.

The rotations are integrated as 3x3 matrices in the state (no projection between steps): at
the default tolerances (``rtol = atol = 1e-10``) their distance from SO(3),
``max |R_i^T R_i - I|``, stays near 1e-10 over a 30-s run. It is measured at every sample and
reported in ``stats["rotation_drift"]`` (the largest) and ``SimulationResult.rotation_drift``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..control.controller import DOMAIN_TOLERANCE
from ..control.rate_loop import RateLoopController
from ..control.torque import TorqueController
from ..model import check_admissible
from ..params import SystemParams
from ..rigid import orthogonality_drift, zbar_of
from ..state import X_RIGID_SIZE, XR, ZBAR, ZBAR_SIZE, check_vector, pair
from ..symbolic import dynamics as dyn
from ..symbolic.backend import FastFunction, compile_function
from ..symbolic.geometry import row_major
from .events import Probe, Stage, Supervision
from .protocol import cached
from .result import Integration, SimulationResult, Status, assemble
from .rotors import N_ROTORS, RotorOptions, allocate, allocation_matrix
from .solvers import Adaptive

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
    initial: FastFunction | None = None


def _rotor_plant(rotors: RotorOptions, w: Any, U: Any, tau: Any) -> Any:
    """What the rotors apply and how their speeds move: ``(U, tau, w', w_c, alpha, beta)``."""
    assert rotors.rotors is not None
    U_app, tau_app, w_dot, w_cmd, alphas, betas = [], [], [], [], [], []
    for i, rot in enumerate(rotors.rotors):
        f_des, alpha, beta = allocate(rot, U[i], pair(tau)[i])
        wc = ca.sqrt(f_des / rot.k_f)
        wi = w[4 * i : 4 * i + 4]
        applied = ca.mtimes(ca.DM(allocation_matrix(rot)), rot.k_f * wi**2)
        U_app.append(applied[0])
        tau_app.append(applied[1:4])
        w_dot.append((wc - wi) / rot.motor_time_constant)
        w_cmd.append(wc)
        alphas.append(alpha)
        betas.append(beta)
    return (ca.vertcat(*U_app), ca.vertcat(*tau_app), ca.vertcat(*w_dot), ca.vertcat(*w_cmd),
            ca.vertcat(*alphas), ca.vertcat(*betas))  # fmt: skip


def _build(
    controller: TorqueController | RateLoopController,
    params: SystemParams,
    rotors: RotorOptions | None,
) -> _RigidLoop:
    """``rhs``, ``monitor`` (the 8 margins of :data:`tetherbar.sim.margins.MARGINS`),
    ``torque`` (``U``, ``tau``) and the named ``sample`` outputs of the closed loop; with
    ``rotors``, the state is extended by the 8 rotor speeds and ``initial(t, x)`` gives the
    speeds commanded at ``x``."""
    t = ca.SX.sym("t")
    size = X_RIGID_SIZE + (N_ROTORS if rotors is not None else 0)
    s = ca.SX.sym("s", size)
    x = s[:X_RIGID_SIZE]
    law = controller.graphs.torque(t=t, x=x)
    U, tau = law["U"], law["tau"]
    extra: dict[str, Any] = {}
    initial = None
    w_dot = None
    if rotors is not None:
        w = s[X_RIGID_SIZE:]
        U, tau, w_dot, w_cmd, alpha, beta = _rotor_plant(rotors, w, U, tau)
        extra = {"rotor_speeds": w, "alpha": alpha, "beta": beta}
        initial = FastFunction(ca.Function("rotor_initial", [t, s], [w_cmd]))
    x_dot = dyn.vector_field_rigid(params, controller.vehicles, x, U, tau)
    if w_dot is not None:
        x_dot = ca.vertcat(x_dot, w_dot)
    zbar = dyn.zbar_of(x)
    z = x[XR.z]
    u = ca.vertcat(U[0] * zbar[ZBAR.r1], U[1] * zbar[ZBAR.r2])
    d4 = controller.step4.graphs.diagnostics(t=t, zbar=zbar)
    V, W = controller.graphs.lyapunov(t, x)
    tensions = dyn.tensions(params, z, u)
    monitor = ca.vertcat(tensions, law["margins"])
    Rs = [dyn.rotation(x, i) for i in range(2)]
    varpi = ca.vertcat(*[ca.mtimes(Rs[i], x[XR.Omega[i]]) for i in range(2)])
    gram = [ca.mtimes(R.T, R) - ca.DM.eye(3) for R in Rs]
    outputs = {
        "U": U, "omega_r": varpi, "u": u, "tensions": tensions, "V": V, "W": W,
        "e_p": d4["e_p"], "cos_theta": d4["cos_theta"], "cos_gamma": d4["cos_gamma"],
        "T_cl_norm": d4["T_cl_norm"], "n_dot_r": d4["n_dot_r"], "tau": tau,
        "heading_margin": law["heading_margin"],
        "ref_p": controller.reference.position(t), "ref_n": controller.reference.direction(t),
        "drift": ca.mmax(ca.fabs(dyn.constraint_residual(params, zbar))),
        "rotation_drift": ca.mmax(ca.fabs(ca.vertcat(row_major(gram[0]), row_major(gram[1])))),
        **extra,
    }  # fmt: skip
    fast = compile_function if controller.compiled else (lambda fn: fn)
    rhs = ca.Function("rigid_rhs", [t, s], [x_dot], ["t", "x"], ["x_dot"])
    mon = ca.Function("rigid_monitor", [t, s], [monitor], ["t", "x"], ["margins"])
    torque = ca.Function("rigid_torque", [t, s], [U, tau], ["t", "x"], ["U", "tau"])
    sample = ca.Function("rigid_sample", [t, s], list(outputs.values()), ["t", "x"], list(outputs))
    return _RigidLoop(
        rhs=FastFunction(fast(rhs)),
        monitor=FastFunction(fast(mon)),
        torque=FastFunction(torque),
        sample=fast(sample),
        initial=initial,
    )


def _loop(
    controller: TorqueController | RateLoopController,
    params: SystemParams,
    rotors: RotorOptions | None,
) -> _RigidLoop:
    return cached(controller, "rigid", (params, rotors), lambda: _build(controller, params, rotors))


def _sample(loop: _RigidLoop, run: Integration) -> dict[str, Any]:
    f, n = loop.sample, len(run.t)
    if n == 0:
        return {f.name_out(i): np.zeros((0, f.size1_out(i))) for i in range(f.n_out())}
    res = f.map(n)(ca.DM(run.t).T, ca.DM(run.states.T))
    return {f.name_out(i): np.asarray(ca.densify(res[i])).T for i in range(f.n_out())}


def heading_edge(
    ts: NDArray[np.float64], margin: NDArray[np.float64], t_event: float | None
) -> tuple[int, str, float] | None:
    """The first sample where a desired heading axis is undefined, if any: the samples to
    keep, the message and the time."""
    with np.errstate(invalid="ignore"):
        bad = np.flatnonzero(~(margin > DOMAIN_TOLERANCE).all(axis=1))
    if bad.size == 0 or (t_event is not None and ts[bad[0]] > t_event):
        return None
    k = int(bad[0])
    i = int(np.flatnonzero(~(margin[k] > DOMAIN_TOLERANCE))[0])
    keep = max(k, 1)
    return keep, (
        f"ILL_POSED at t = {ts[k]:.4f} s: the desired heading axis of vehicle {i + 1} is "
        f"undefined (|Pi(r{i + 1}) c{i + 1}| = {margin[k, i]:.3g}): its thrust axis is "
        f"horizontal and along the desired heading; the trajectory up to t = "
        f"{ts[keep - 1]:.4f} s is kept. Try: {Status.ILL_POSED.advice}."
    ), float(ts[k])  # fmt: skip


@dataclass(frozen=True)
class RigidPlant:
    """The rigid vehicles with parameters ``params`` (theory §9.1) flown by a
    :class:`~tetherbar.control.torque.TorqueController` (adaptive solvers only), or by
    step 4 behind a body-rate loop (:class:`~tetherbar.control.rate_loop.RateLoopController`,
    whose ``V``, ``W`` are step 4's ``V1..V4``, ``W1..W4``).

    The result's ``state`` is ``zbar = (z, r_1, r_2)`` (so every metric, figure and file of a
    point-mass run applies), ``rigid_state`` the 48-state, ``omega_r`` the vehicles'
    world-frame angular velocities ``R_i Omega_i``, ``torques`` the body torques; ``V``, ``W``
    hold ``V1..V5``, ``W1..W5``.
    """

    params: SystemParams
    rotors: RotorOptions | None = None

    def fly(
        self,
        controller: TorqueController | RateLoopController,
        x0: NDArray[np.float64],
        args: Any,
    ) -> SimulationResult:
        wall0 = time.perf_counter()
        loop = _loop(controller, self.params, self.rotors)
        if loop.initial is not None:  # the motors start at the speeds commanded at x0
            w0 = loop.initial(0.0, np.concatenate([x0, np.zeros(N_ROTORS)]))[0]
            x0 = np.concatenate([x0, w0])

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
        run = adaptive.integrate(loop.rhs, loop.monitor, x0, args.t_final, supervision)
        outputs = _sample(loop, run)
        edge = heading_edge(run.t, outputs["heading_margin"], run.t_event)
        if edge is not None:
            keep, run.message, run.t_event = edge
            run.status = Status.ILL_POSED
            run.t, run.states = run.t[:keep], run.states[:keep]
            outputs = {k: v[:keep] for k, v in outputs.items()}
        rigid_states = run.states[:, :X_RIGID_SIZE]
        rot = outputs["rotation_drift"][:, 0]
        if self.rotors is not None and len(run.t):
            cut = {"roll_pitch": outputs["alpha"] < 1.0 - 1e-12,
                   "yaw": outputs["beta"] < 1.0 - 1e-12}  # fmt: skip
            for name, mask in cut.items():
                run.stats[f"{name}_saturated_fraction"] = float(mask.any(axis=1).mean())
            run.stats["plant"] = "rotors: " + repr(self.rotors)
        run.stats["rotation_drift"] = float(rot.max()) if len(rot) else 0.0
        run.stats.setdefault("plant", "rigid")
        run.states = zbar_of(rigid_states) if len(rigid_states) else np.zeros((0, ZBAR_SIZE))
        result = assemble(
            run, outputs, vehicle=True, mode="exact", wall0=wall0,
            reference=controller.reference, d_i=(self.params.d1, self.params.d2),
        )  # fmt: skip
        keep = len(result.t)
        result.rigid_state = rigid_states[:keep]
        result.torques = outputs["tau"][:keep].reshape(-1, 2, 3)
        result.rotation_drift = rot[:keep]
        if self.rotors is not None:
            result.rotor_speeds = outputs["rotor_speeds"][:keep].reshape(-1, 2, 4)
        result.wall_time_s = time.perf_counter() - wall0
        return result
