"""Closed loops as CasADi functions: the controller's graph composed with a plant model.

The plant's parameters may differ from the controller's (parameter mismatch); by default they
are the same. Each loop is built once per (controller, plant) and kept as long as the
controller lives (:func:`tetherbar.sim.protocol.cached`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..control.controller import Controller
from ..control.graphs import ControllerGraphs
from ..params import SystemParams
from ..reference import PoseReference
from ..state import Z_SIZE, ZBAR, ZBAR_SIZE, Z, pair
from ..symbolic.backend import FastFunction, compile_function
from ..symbolic.dynamics import constraint_residual as _constraint_residual
from ..symbolic.dynamics import project as _project
from ..symbolic.dynamics import tensions as _tensions
from ..symbolic.dynamics import vector_field as _vector_field
from .protocol import StructureFunctions, cached

__all__ = [
    "Loop", "LoopKind", "closed_loop", "parametric_loop", "sample_outputs",
]  # fmt: skip

LoopKind = Literal["vehicle", "fully_actuated"]


@dataclass
class Loop:
    """The functions a simulator needs for one closed loop.

    ``rhs(t, s) -> s'``; ``monitor(t, s) -> margins`` (:data:`tetherbar.sim.margins.MARGINS`);
    ``sample(t, s) -> outputs`` (named; with ``ref_p``, ``ref_n``, the reference ``p*(t)``,
    ``n*(t)``); ``euler(t, s, dt) -> (s_next, margins)`` (paper
    mode: one Euler step followed by the projection onto the manifold, theory §2.3).
    """

    kind: LoopKind
    size: int
    rhs: ca.Function
    monitor: ca.Function
    sample: ca.Function
    euler: ca.Function
    fast_rhs: FastFunction
    fast_monitor: FastFunction
    fast_euler: FastFunction


def closed_loop(controller: Controller, plant: SystemParams, kind: LoopKind) -> Loop:
    """The closed loop of ``controller`` on the model with parameters ``plant``."""
    return cached(controller, "loops", (plant, kind), lambda: _build(controller, plant, kind))


def _functions(
    graphs: ControllerGraphs,
    reference: PoseReference,
    plant: SystemParams,
    kind: LoopKind,
    extra: list[Any],
) -> dict[str, ca.Function]:
    """``rhs``, ``monitor``, ``sample`` and ``euler`` of the loop of ``graphs`` (on
    ``reference``) and the model with parameters ``plant``; ``extra`` are further inputs
    after ``(t, s)`` (the numbers' symbols of a parametric loop, input ``p``)."""
    t = ca.SX.sym("t")
    dt = ca.SX.sym("dt")
    names = ["p"] if extra else []
    if kind == "vehicle":
        s = ca.SX.sym("zbar", ZBAR_SIZE)
        z = s[ZBAR.z]
        d = graphs.diagnostics(t=t, zbar=s)
        u = ca.vertcat(d["U"][0] * s[ZBAR.r1], d["U"][1] * s[ZBAR.r2])
        om1, om2 = pair(d["omega_r"])
        s_dot = ca.vertcat(
            _vector_field(plant, z, u), ca.cross(om1, s[ZBAR.r1]), ca.cross(om2, s[ZBAR.r2])
        )
        margins_dom = d["n_dot_r"]
        outputs = {
            "U": d["U"], "omega_r": d["omega_r"], "u": u, "V": d["V"], "W": d["W"],
            "e_p": d["e_p"], "cos_theta": d["cos_theta"], "cos_gamma": d["cos_gamma"],
            "T_cl_norm": d["T_cl_norm"], "n_dot_r": d["n_dot_r"],
        }  # fmt: skip
        ucl_norm = ca.vertcat(*(ca.norm_2(u_i) for u_i in pair(d["ucl"])))
        T_cl_norm = d["T_cl_norm"]
    else:
        s = ca.SX.sym("z", Z_SIZE)
        z = s
        u = graphs.ucl(t, z)
        s_dot = _vector_field(plant, z, u)
        lyap_zbar = ca.vertcat(z, ca.DM([0, 0, 1, 0, 0, 1]))
        lyap = graphs.lyapunov(t=t, zbar=lyap_zbar)  # V1..V3 do not depend on r_i
        x1 = ca.vertcat(z[Z.p], z[Z.v], z[Z.n], z[Z.omega])
        s1 = graphs.step1(t=t, x1=x1)
        T_cl_norm = ca.vertcat(ca.norm_2(s1["u1"]), ca.norm_2(s1["u2"]))
        margins_dom = ca.DM([1.0, 1.0])
        outputs = {
            "u": u, "V": lyap["V"][0:3], "W": lyap["W"][0:3], "e_p": s1["e_p"],
            "cos_theta": s1["cos_theta"], "T_cl_norm": T_cl_norm,
        }  # fmt: skip
        ucl_norm = ca.vertcat(*(ca.norm_2(u_i) for u_i in pair(u)))
    tensions = _tensions(plant, z, u)
    monitor = ca.vertcat(tensions, margins_dom, T_cl_norm, ucl_norm)
    outputs["tensions"] = tensions
    # the reference the law reads, checked at every sample (construction checks a few times)
    outputs["ref_p"] = reference.position(t)
    outputs["ref_n"] = reference.direction(t)
    residual = _constraint_residual(plant, s)
    outputs["drift"] = ca.mmax(ca.fabs(residual))
    ins, in_names = [t, s, *extra], ["t", "s", *names]
    s_next = _project(plant, s + dt * s_dot)
    # the samples' outputs are evaluated afterwards, mapped over all of them (``sample``)
    return {
        "rhs": ca.Function("rhs", ins, [s_dot], in_names, ["s_dot"]),
        "monitor": ca.Function("monitor", ins, [monitor], in_names, ["margins"]),
        "sample": ca.Function("sample", ins, list(outputs.values()), in_names, list(outputs)),
        "euler": ca.Function(
            "euler", [t, s, dt, *extra], [s_next, monitor], ["t", "s", "dt", *names],
            ["s_next", "margins"],
        ),
    }  # fmt: skip


def _build(controller: Controller, plant: SystemParams, kind: LoopKind) -> Loop:
    fns = _functions(controller.graphs, controller.reference, plant, kind, [])
    fast: dict[str, ca.Function] = fns
    if controller.compiled:
        form = parametric_loop(controller, plant, kind)
        if form is None:  # a custom reference: its numbers folded in
            fast = {name: compile_function(fn) for name, fn in fns.items()}
        else:  # one library per structure, bound to these numbers
            fast = {name: form.bound(name) for name in form.functions}
    return Loop(
        kind=kind,
        size=int(fns["rhs"].nnz_in(1)),
        rhs=fns["rhs"],
        monitor=fns["monitor"],
        sample=fast["sample"],
        euler=fns["euler"],
        fast_rhs=FastFunction(fast["rhs"]),
        fast_monitor=FastFunction(fast["monitor"]),
        fast_euler=FastFunction(fast["euler"]),
    )


def parametric_loop(
    controller: Controller, plant: SystemParams, kind: LoopKind
) -> StructureFunctions | None:
    """The closed loop of ``controller`` on the model with parameters ``plant``, with every
    number an input: ``rhs(t, s, p)``, ``monitor(t, s, p)``, ``sample(t, s, p)``,
    ``euler(t, s, dt, p)``, ``p`` the controller's :meth:`~tetherbar.Controller.parametric`
    values, then the plant's fields (:class:`~tetherbar.sim.protocol.StructureFunctions`); or None
    when the controller has no parametric form (a custom reference)."""
    return StructureFunctions.of_controller(
        controller, plant, ("loop", kind),
        lambda par, sym_plant, p: _functions(par.graphs, par.numbers.reference, sym_plant, kind, p),
    )  # fmt: skip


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
