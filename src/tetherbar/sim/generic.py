"""Any controller on the paper's plant: the engine's Python-callable path.

A controller that is not a :class:`tetherbar.Controller` has no CasADi graphs to compose with
the plant: its ``vehicle_command(t, zbar)`` (:class:`~tetherbar.sim.protocol.VehicleController`)
is called from inside the vector field, and the plant (vector field, tensions, ``n_i . r_i``,
manifold residual) is one compiled CasADi function of ``(zbar, U, omega_r)``. The adaptive
solver, the events and the result are those of every other engine.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..control.errors import ControlDomainError
from ..params import SystemParams
from ..reference import PoseReference
from ..state import ZBAR, ZBAR_SIZE, bar_direction, bar_position, pair
from ..symbolic.backend import FastFunction
from ..symbolic.dynamics import cable_directions_flat, constraint_residual, tensions, vector_field
from ..symbolic.geometry import cross, dot
from .events import Probe, Supervision
from .margins import N_POINT_MASS
from .result import Integration, SimulationResult, assemble

__all__ = ["CallablePlant"]

#: The value of the controller's margins (``|T_icl|``, ``|ucl_i|``) for a controller that does
#: not expose them: finite and never at an edge.
UNMONITORED = 1e300


@functools.lru_cache(maxsize=16)
def _plant(params: SystemParams) -> FastFunction:
    """``(zbar, U, omega_r) -> (zbar', margins (T1, T2, n1.r1, n2.r2), u, drift)``."""
    zb = ca.SX.sym("zbar", ZBAR_SIZE)
    U = ca.SX.sym("U", 2)
    om = ca.SX.sym("omega_r", 6)
    z, r1, r2 = zb[ZBAR.z], zb[ZBAR.r1], zb[ZBAR.r2]
    u = ca.vertcat(U[0] * r1, U[1] * r2)
    om1, om2 = pair(om)
    s_dot = ca.vertcat(vector_field(params, z, u), cross(om1, r1), cross(om2, r2))
    n_i = cable_directions_flat(params, z)
    n1, n2 = pair(n_i)
    n_dot_r = ca.vertcat(dot(n1, r1), dot(n2, r2))
    margins = ca.vertcat(tensions(params, z, u), n_dot_r)
    drift = ca.mmax(ca.fabs(constraint_residual(params, zb)))
    fn = ca.Function("callable_plant", [zb, U, om], [s_dot, margins, u, drift])
    return FastFunction(fn)


class _NoReference:
    """Stands for the reference of a controller that has none (the probe asks it)."""

    name = "none"

    def non_finite_at(self, t: float) -> None:
        return None


class _Command:
    """The controller's command at ``(t, zbar)``, remembered for the last point (the solver
    asks the vector field and the monitor at the same point) and made NaN when the controller
    raises :class:`~tetherbar.control.errors.ControlDomainError` (then kept in ``error``)."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.key: tuple[float, bytes] | None = None
        self.value: tuple[NDArray[np.float64], NDArray[np.float64]] = (np.zeros(2), np.zeros(6))
        self.error: ControlDomainError | None = None

    def __call__(self, t: float, s: NDArray[np.float64]) -> tuple[Any, Any]:
        zbar = s[:ZBAR_SIZE]
        key = (float(t), zbar.tobytes())
        if key != self.key:
            try:
                U, w = self.controller.vehicle_command(t, zbar.copy())
                U = np.asarray(U, dtype=float).reshape(2)
                w = np.asarray(w, dtype=float).reshape(6)
            except ControlDomainError as exc:
                self.error = self.error or exc
                U, w = np.full(2, np.nan), np.full(6, np.nan)
            self.key, self.value = key, (U, w)
        return self.value


@dataclass(frozen=True)
class CallablePlant:
    """The paper's model flown by any :class:`~tetherbar.sim.protocol.VehicleController`
    through its Python ``vehicle_command`` (adaptive solvers only)."""

    params: SystemParams

    def fly(self, controller: Any, zbar0: NDArray[np.float64], args: Any) -> SimulationResult:
        wall0 = time.perf_counter()
        plant = _plant(self.params)
        command = _Command(controller)
        n_ctrl = N_POINT_MASS - 4  # |T_icl|, |ucl_i|: not computed by a Python controller
        unmonitored = np.full(n_ctrl, UNMONITORED)

        def rhs(t: float, s: NDArray[np.float64]) -> tuple[Any]:
            U, w = command(t, s)
            return (plant(s, U, w)[0],)

        def monitor(t: float, s: NDArray[np.float64]) -> tuple[Any]:
            U, w = command(t, s)
            return (np.concatenate([plant(s, U, w)[1], unmonitored]),)

        ref = getattr(controller, "reference", None)
        reference = ref if isinstance(ref, PoseReference) else None
        name = type(controller).__name__
        stages = [
            (f"the vehicle command (U, omega_r) of the {name}",
             lambda t, s: np.concatenate(command(t, s))),
            ("the cable tensions (T1, T2)", lambda t, s: monitor(t, s)[0][:2]),
            ("the state derivative", lambda t, s: rhs(t, s)[0]),
        ]  # fmt: skip
        probe = Probe(reference or _NoReference(), stages, ZBAR_SIZE)
        run = args.adaptive().integrate(
            rhs, monitor, zbar0, args.t_final, Supervision(args.budget(), probe, args.progress)
        )
        if command.error is not None and not run.status.ok:
            run.message += f" The {name} raised {type(command.error).__name__}: {command.error}"
        run.stats["controller"] = name
        outputs = _outputs(plant, command, reference, run)
        mode = getattr(controller, "mode", "custom")
        return assemble(
            run, outputs, vehicle=True, mode=mode if isinstance(mode, str) else "custom",
            wall0=wall0, reference=reference, d_i=(self.params.d1, self.params.d2),
        )  # fmt: skip


def _outputs(
    plant: FastFunction, command: _Command, reference: PoseReference | None, run: Integration
) -> dict[str, NDArray[np.float64]]:
    """The monitored quantities at the samples: errors against the reference (or the initial
    pose), the command, tensions, ``n_i . r_i`` and drift; no Lyapunov functions or desired
    forces (``V``, ``W`` with 0 columns, ``T_cl_norm`` and ``cos_gamma`` NaN)."""
    n = len(run.t)
    U, w, u, margins, drift = (np.zeros((n, k)) for k in (2, 6, 6, 4, 1))
    for k, (t, s) in enumerate(zip(run.t, run.states, strict=True)):
        U[k], w[k] = command(t, s)
        _, margins[k], u[k], drift[k] = plant(s, U[k], w[k])
    p, nb = bar_position(run.states), bar_direction(run.states)
    if reference is not None:
        t = ca.SX.sym("t")
        pose = ca.Function("reference", [t], [reference.position(t), reference.direction(t)])
        both = pose.map(max(n, 1))(ca.DM(run.t).T if n else ca.DM.zeros(1, 1))
        ref_p, ref_n = (np.asarray(x, dtype=float).T[:n] for x in both)
    else:
        ref_p = np.broadcast_to(p[:1], p.shape).copy()
        ref_n = np.broadcast_to(nb[:1], nb.shape).copy()
    out = {
        "U": U, "omega_r": w, "u": u, "tensions": margins[:, :2], "n_dot_r": margins[:, 2:],
        "e_p": p - ref_p, "cos_theta": np.sum(nb * ref_n, axis=1, keepdims=True),
        "cos_gamma": np.full((n, 2), np.nan), "V": np.zeros((n, 0)), "W": np.zeros((n, 0)),
        "T_cl_norm": np.full((n, 2), np.nan), "drift": drift,
    }  # fmt: skip
    if reference is not None:
        out.update(ref_p=ref_p, ref_n=ref_n)
    return out
