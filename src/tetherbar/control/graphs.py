"""The controller's CasADi graphs (theory §5, §6, §8): one builder per step, one record of all.

:func:`build_graphs` assembles a :class:`ControllerGraphs` from

- :func:`build_step1`: the bounded bar laws and the desired cable forces on ``(t, x1)``
  (theory §4.3-§4.4, §5.1);
- :func:`build_cascade`: steps 2 and 3 on ``(t, x)``, the cascade coordinates (theory §5.2-§5.3);
- :func:`build_fully_actuated`: the fully actuated law ``ucl`` on ``(t, z)`` (theory §5.4);
- :func:`build_step4`: the vehicle commands on ``(t, zbar)`` (theory §5.5, §6);
- :func:`build_equilibrium`: the equilibrium trajectory ``zbar*(t)`` (theory §10.1);
- :func:`build_diagnostics`: everything the controller computes, by name.

In exact mode every time derivative along the closed loop is a directional derivative
(``jtimes``) of the graph itself; in paper mode the derivatives the authors took by finite
differences are taken the same way (theory §8.1-§8.2), and everything else is shared.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Iterator
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..params import Gains, SystemParams
from ..reference import PoseReference
from ..state import X_SIZE, Z_SIZE, ZBAR, ZBAR_SIZE, X, pair
from ..symbolic import cascade as cascade_sym
from ..symbolic import dynamics as dyn
from ..symbolic.backend import FastFunction, compile_bound, compile_function
from ..symbolic.geometry import cross, dot, norm, nrm, proj, sqnorm
from . import bounded, cable, vehicle

__all__ = [
    "GraphRecord",
    "ControllerGraphs",
    "DIAGNOSTIC_NAMES",
    "Step4Expressions",
    "build_graphs",
    "build_step1",
    "build_cascade",
    "build_fully_actuated",
    "build_step4",
    "build_equilibrium",
    "build_diagnostics",
    "Numbers",
    "symbolic_numbers",
    "number_values",
    "symbolic_copy",
    "field_values",
]

Sym = Any

#: The outputs of :attr:`ControllerGraphs.diagnostics`, in order.
DIAGNOSTIC_NAMES = (
    "V", "W", "T_cl", "T_cl_norm", "nc", "rc", "T_cmd", "tensions", "n_dot_r", "e_p",
    "cos_theta", "cos_gamma", "U", "omega_r", "ucl", "omega_cl", "a_cl", "tau_cl", "ucl_dot",
)  # fmt: skip


def _function(
    name: str, ins: list[Sym], outs: list[Sym], names_in: list[str], names_out: list[str]
) -> ca.Function:
    """A graph of the law. Its numbers may be CasADi symbols (:func:`symbolic_numbers`): the
    graph is then only composed into a closed loop whose inputs they are, never evaluated
    (CasADi refuses to evaluate a function with free symbols, so a slip cannot go unnoticed;
    :func:`build_graphs` checks that graphs of numbers have none)."""
    return ca.Function(name, ins, outs, names_in, names_out, {"allow_free": True})


def symbolic_copy(obj: Any, prefix: str) -> tuple[Any, list[Sym], list[float], list[str]]:
    """A copy of the frozen dataclass ``obj`` (:class:`SystemParams`, :class:`Gains`) with a
    CasADi symbol in every field, built without its checks (the numbers were checked in
    ``obj``); with the symbols, the values and the names ``prefix.field``, in field order."""
    copy = object.__new__(type(obj))
    syms, names = [], []
    for f in fields(obj):
        name = f"{prefix}.{f.name}"
        sym = ca.SX.sym(name)
        object.__setattr__(copy, f.name, sym)
        syms.append(sym)
        names.append(name)
    return copy, syms, field_values(obj), names


def field_values(obj: Any) -> list[float]:
    """The numbers of the frozen dataclass ``obj``, in field order (the values of
    :func:`symbolic_copy`'s symbols)."""
    return [float(getattr(obj, f.name)) for f in fields(obj)]


@dataclass(frozen=True)
class Numbers:
    """The numbers of a controller's graphs as CasADi symbols: the graphs built on
    ``params``, ``gains`` and ``reference`` take them as the input ``symbols`` (one compile per
    structure), whose value for the numeric objects is ``values``."""

    params: SystemParams
    gains: Gains
    reference: PoseReference
    symbols: Sym
    values: NDArray[np.float64]
    names: tuple[str, ...]
    #: the reference's structure (:meth:`~tetherbar.reference.PoseReference.structure`) and
    #: the layout of ``symbols``
    structure: Hashable


def number_values(
    params: SystemParams, gains: Gains, reference: PoseReference
) -> tuple[NDArray[np.float64], Hashable] | None:
    """The values of :func:`symbolic_numbers`'s symbols and the structure, without building
    them (None for a reference without coefficients)."""
    coefficients = reference.coefficients()
    if coefficients is None:
        return None
    values = [float(getattr(params, f.name)) for f in fields(params)]
    values += [float(getattr(gains, f.name)) for f in fields(gains)]
    layout = [f"params.{f.name}" for f in fields(params)]
    layout += [f"gains.{f.name}" for f in fields(gains)]
    for key, numbers in coefficients.items():
        values += [float(x) for x in numbers]
        layout += [f"reference.{key}[{i}]" for i in range(len(numbers))]
    return np.array(values), (tuple(layout), reference.structure())


def symbolic_numbers(
    params: SystemParams, gains: Gains, reference: PoseReference, prefix: str = ""
) -> Numbers | None:
    """The fields of ``params`` and ``gains`` and the reference's coefficients as symbols, or
    None when the reference has no coefficients (a custom reference)."""
    coefficients = reference.coefficients()
    if coefficients is None:
        return None
    sym_params, p_syms, values, names = symbolic_copy(params, prefix + "params")
    sym_gains, g_syms, g_values, g_names = symbolic_copy(gains, prefix + "gains")
    values, names = values + g_values, names + g_names
    ref_syms = {}
    for key, numbers in coefficients.items():
        name = f"{prefix}reference.{key}"
        ref_syms[key] = ca.SX.sym(name, len(numbers))
        values += [float(x) for x in numbers]
        names += [f"{name}[{i}]" for i in range(len(numbers))]
    symbols = ca.vertcat(*p_syms, *g_syms, *ref_syms.values())
    return Numbers(
        params=sym_params, gains=sym_gains, reference=reference.with_coefficients(ref_syms),
        symbols=symbols, values=np.array(values), names=tuple(names),
        structure=(tuple(n.removeprefix(prefix) for n in names), reference.structure()),
    )  # fmt: skip


class GraphRecord:
    """What a frozen record of CasADi graphs (one dataclass field per graph) offers."""

    def items(self) -> Iterator[tuple[str, ca.Function]]:
        """``(name, function)`` for every graph, in field order."""
        for f in fields(self):  # type: ignore[arg-type]
            yield f.name, getattr(self, f.name)

    def fast_functions(self, compiled: Iterable[str] = ()) -> dict[str, FastFunction]:
        """A :class:`FastFunction` of every graph by name; those named in ``compiled`` are
        first compiled to C (:func:`~tetherbar.symbolic.backend.compile_function`)."""
        chosen = set(compiled)
        return {
            name: FastFunction(compile_function(f) if name in chosen else f)
            for name, f in self.items()
        }

    def bound_functions(
        self, names: Iterable[str], structure: Hashable, symbols: Sym, values: Any
    ) -> dict[str, FastFunction]:
        """The graphs ``names``, built on the number symbols ``symbols``, compiled once per
        ``structure`` and process with those symbols as a last input ``p``
        (:func:`~tetherbar.symbolic.backend.compile_bound`), bound to ``values``."""
        out = {}
        for name in names:
            graph = getattr(self, name)

            def build(graph: ca.Function = graph) -> ca.Function:
                ins = graph.sx_in()
                return ca.Function(
                    graph.name(), [*ins, symbols], graph.call(ins), [*graph.name_in(), "p"],
                    graph.name_out(),
                )  # fmt: skip

            out[name] = FastFunction(compile_bound((structure, name), build, values))
        return out


@dataclass(frozen=True)
class ControllerGraphs(GraphRecord):
    """The controller's CasADi functions, one field per graph (inputs -> named outputs).

    Attributes
    ----------
    step1 : casadi.Function
        ``(t, x1) -> (u1, u2, V1, W1, dVxi_dv, dVth_dw, a_cl, tau_cl, e_p, cos_theta)``:
        step 1, the desired cable forces ``T_icl`` (theory §5.1).
    cascade : casadi.Function
        ``(t, x) -> (T, tau, omega_cl, nc, u_dot, u_ddot, V, W, q, q_dot, omega_cl_dot)``:
        steps 2 and 3 on the cascade coordinates; ``V``, ``W`` are ``(V1, V2, V3)``.
    ucl : casadi.Function
        ``(t, z) -> ucl``: the fully actuated law, vehicle forces (6,), N.
    ucl_checked : casadi.Function
        ``(t, z) -> (ucl, T_cl_norm)``: with ``|T_icl|`` (2,), for the domain check.
    fully_actuated_loop : casadi.Function
        ``(t, z) -> z_dot``: the fully actuated closed loop.
    vehicle : casadi.Function
        ``(t, zbar) -> (U, omega_r, margins)``: step 4; ``margins`` (6,) is
        ``(n_i . r_i, |T_icl|, |ucl_i|)``.
    lyapunov : casadi.Function
        ``(t, zbar) -> (V, W)``: ``V1..V4`` and ``W1..W4``.
    equilibrium : casadi.Function
        ``t -> (zbar_star, ucl_star)``: the equilibrium trajectory and its forces.
    diagnostics : casadi.Function
        ``(t, zbar) ->`` the outputs :data:`DIAGNOSTIC_NAMES`.
    """

    step1: ca.Function
    cascade: ca.Function
    ucl: ca.Function
    ucl_checked: ca.Function
    fully_actuated_loop: ca.Function
    vehicle: ca.Function
    lyapunov: ca.Function
    equilibrium: ca.Function
    diagnostics: ca.Function


@dataclass(frozen=True)
class Step4Expressions:
    """The symbols of step 4 on ``(t, zbar)`` that the diagnostics read."""

    t: Sym
    zbar: Sym
    V: Sym
    W: Sym
    s1z: Any
    cz: Any
    rcs: list[Sym]
    n_dot_r: list[Sym]
    U: Sym
    omega_r: Sym
    ucl: Sym
    ucl_dot: Sym
    T_cl: Sym
    T_cl_norm: Sym
    tensions: Sym


def build_step1(params: SystemParams, gains: Gains, reference: PoseReference) -> ca.Function:
    """Step 1 on ``(t, x1)``: bounded position and attitude laws, desired cable forces."""
    P, G = params, gains
    t = ca.SX.sym("t")
    x1 = ca.SX.sym("x1", 12)
    p, v, n, omega = x1[X.p], x1[X.v], x1[X.n], x1[X.omega]
    ref = reference.signals(t)
    e_p, e_v = p - ref["p"], v - ref["p_dot"]
    a_cl = bounded.position_law(G, e_p, e_v, ref["p_ddot"])
    V_xi, dVxi_dv, W_xi = bounded.position_lyapunov(G, e_p, e_v)
    omega_d, tau_d = bounded.attitude_reference(ref["n"], ref["n_dot"], ref["n_ddot"])
    tau_cl = bounded.attitude_law(G, n, omega, ref["n"], omega_d, tau_d)
    V_th, dVth_dw, W_th = bounded.attitude_lyapunov(G, n, omega, ref["n"], omega_d)
    u1, u2 = bounded.desired_cable_forces(P, G, n, a_cl, tau_cl)
    return _function(
        "step1",
        [t, x1],
        [u1, u2, G.k_xi * V_xi + G.k_theta * V_th, G.k_xi * W_xi + G.k_theta * W_th,
         dVxi_dv, dVth_dw, a_cl, tau_cl, e_p, dot(n, ref["n"]) / norm(n)],
        ["t", "x1"],
        ["u1", "u2", "V1", "W1", "dVxi_dv", "dVth_dw", "a_cl", "tau_cl", "e_p", "cos_theta"],
    )  # fmt: skip


def build_cascade(
    params: SystemParams,
    gains: Gains,
    step1: ca.Function,
    *,
    exact: bool,
    fd_step: float,
    backstepping_q: bool,
) -> ca.Function:
    """Steps 2 and 3 on ``(t, x)``: desired cable directions, rates and accelerations."""
    P, G, h = params, gains, fd_step
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", X_SIZE)
    x1 = x[X.x1]
    n = x[X.n]
    ns = (x[X.n1], x[X.n2])
    ws = (x[X.omega1], x[X.omega2])
    s1 = step1(t=t, x1=x1)
    us = (s1["u1"], s1["u2"])
    T_cmd = [dot(ns[i], us[i]) for i in range(2)]
    x1_dot = cascade_sym.bar_field(P, x1, ns[0], ns[1], T_cmd[0], T_cmd[1])
    tx = ca.vertcat(t, x)
    # d/dt along the loop of anything that depends on (t, x1, n1, n2) (not on tau_i)
    along_y = ca.vertcat(1.0, x1_dot, cross(ws[0], ns[0]), cross(ws[1], ns[1]), ca.DM.zeros(6))

    if exact:
        u_dots = [ca.jtimes(u, tx, along_y) for u in us]
        u_ddots = [ca.jtimes(ud, tx, along_y) for ud in u_dots]
    else:
        fwd = step1(t=t + h, x1=x1 + h * x1_dot)
        bwd = step1(t=t - h, x1=x1 - h * x1_dot)
        u_dots = [(fwd[k] - us[i]) / h for i, k in enumerate(("u1", "u2"))]
        u_ddots = [(fwd[k] - 2.0 * us[i] + bwd[k]) / h**2 for i, k in enumerate(("u1", "u2"))]

    omega_cl, tau_cl_cables, ncs, qs, q_dots, omega_cl_dots = ([] for _ in range(6))
    V2_terms, W2_terms, V3_terms, W3_terms = ([] for _ in range(4))
    for i, d_i in enumerate((P.d1, P.d2)):
        n_i, w_i, u, ud, udd = ns[i], ws[i], us[i], u_dots[i], u_ddots[i]
        nc, w_nc, tau_nc = cable.desired_direction_rates(u, ud, udd)
        q = cable.backstepping_vector(P, G, d_i, n_i, n, s1["dVxi_dv"], s1["dVth_dw"])
        if not backstepping_q:
            q = ca.DM.zeros(3)
        q_dot = ca.jtimes(q, tx, along_y)  # exact in both modes (theory §8.2)
        w_cl = cable.cable_velocity_law(G, nc, w_nc, n_i, u, q)
        w_cl_dot = cable.cable_velocity_law_rate(G, nc, w_nc, tau_nc, n_i, w_i, u, ud, q, q_dot)
        tau_i = cable.cable_acceleration_law(G, n_i, nc, w_i, w_cl, w_cl_dot)
        omega_cl.append(w_cl)
        qs.append(q)
        q_dots.append(q_dot)
        omega_cl_dots.append(w_cl_dot)
        tau_cl_cables.append(tau_i)
        ncs.append(nc)
        e_w = cross(n_i, w_i - w_cl)
        V2_terms.append(G.k_Vgamma * (1.0 - dot(n_i, nc)))
        W2_terms.append(-G.k_Vgamma * G.k_gamma * sqnorm(cross(n_i, nc)))
        V3_terms.append(0.5 * G.k_Vomega * sqnorm(e_w))
        W3_terms.append(-G.k_Vomega * G.k_omega * sqnorm(e_w))
    V2 = s1["V1"] + V2_terms[0] + V2_terms[1]
    W2 = s1["W1"] + W2_terms[0] + W2_terms[1]
    V3 = V2 + V3_terms[0] + V3_terms[1]
    W3 = W2 + W3_terms[0] + W3_terms[1]
    return _function(
        "cascade",
        [t, x],
        [ca.vertcat(*T_cmd), ca.vertcat(*tau_cl_cables), ca.vertcat(*omega_cl),
         ca.vertcat(*ncs), ca.vertcat(*u_dots), ca.vertcat(*u_ddots),
         ca.vertcat(s1["V1"], V2, V3), ca.vertcat(s1["W1"], W2, W3),
         ca.vertcat(*qs), ca.vertcat(*q_dots), ca.vertcat(*omega_cl_dots)],
        ["t", "x"],
        ["T", "tau", "omega_cl", "nc", "u_dot", "u_ddot", "V", "W", "q", "q_dot",
         "omega_cl_dot"],
    )  # fmt: skip


def build_fully_actuated(
    params: SystemParams, step1: ca.Function, cascade: ca.Function
) -> tuple[ca.Function, ca.Function, ca.Function]:
    """The fully actuated law on ``(t, z)``: ``ucl``, ``ucl_checked`` and the closed loop."""
    P = params
    t = ca.SX.sym("t")
    z = ca.SX.sym("z", Z_SIZE)
    cz = cascade(t=t, x=cascade_sym.to_cascade(P, z))
    ucl = cascade_sym.input_map(P, z, cz["T"], cz["tau"])
    ucl_fn = _function("ucl", [t, z], [ucl], ["t", "z"], ["ucl"])
    s1_of_z = step1(t=t, x1=cascade_sym.to_cascade(P, z)[X.x1])
    ucl_checked = _function(
        "ucl_checked", [t, z], [ucl, ca.vertcat(norm(s1_of_z["u1"]), norm(s1_of_z["u2"]))],
        ["t", "z"], ["ucl", "T_cl_norm"],
    )  # fmt: skip
    loop = _function(
        "fully_actuated_loop", [t, z], [dyn.vector_field(P, z, ucl)], ["t", "z"], ["z_dot"]
    )
    return ucl_fn, ucl_checked, loop


def build_step4(
    params: SystemParams,
    gains: Gains,
    step1: ca.Function,
    cascade: ca.Function,
    ucl_fn: ca.Function,
    *,
    exact: bool,
    fd_step: float,
    throttle: str,
    backstepping_zeta: bool,
) -> tuple[ca.Function, ca.Function, Step4Expressions]:
    """Step 4 on ``(t, zbar)``: the ``vehicle`` and ``lyapunov`` functions and their symbols."""
    P, G, h = params, gains, fd_step
    t = ca.SX.sym("t")
    zb = ca.SX.sym("zbar", ZBAR_SIZE)
    zz = zb[ZBAR.z]
    rs = (zb[ZBAR.r1], zb[ZBAR.r2])
    x_z = cascade_sym.to_cascade(P, zz)
    cz = cascade(t=t, x=x_z)
    ucl = cascade_sym.input_map(P, zz, cz["T"], cz["tau"])
    ucls = pair(ucl)
    nz = dyn.cable_directions(P, zz)
    n_dot_r = [dot(nz[i], rs[i]) for i in range(2)]
    if throttle == "cascade":
        U = [vehicle.throttle(nz[i], rs[i], ucls[i]) for i in range(2)]
    else:
        U = [vehicle.naive_throttle(rs[i], ucls[i]) for i in range(2)]
    u_applied = ca.vertcat(U[0] * rs[0], U[1] * rs[1])
    z_dot = dyn.vector_field(P, zz, u_applied)
    if exact:
        ucl_dot = ca.jtimes(ucl, ca.vertcat(t, zb), ca.vertcat(1.0, z_dot, ca.DM.zeros(6)))
    else:
        ucl_dot = (ucl_fn(t + h, zz + h * z_dot) - ucl) / h
    omega_r, rcs, V4_terms, W4_terms = [], [], [], []
    masses, lengths = (P.m1, P.m2), (P.l1, P.l2)
    w_cl_z = pair(cz["omega_cl"])
    ucl_dots = pair(ucl_dot)
    for i in range(2):
        extra = None
        if exact and backstepping_zeta:
            w_i = x_z[X.omega1] if i == 0 else x_z[X.omega2]
            zeta = G.k_Vomega * proj(nz[i], w_i - w_cl_z[i])
            extra = -norm(ucls[i]) * zeta / (G.k_Vr * masses[i] * lengths[i] * n_dot_r[i])
        w_r, rc, _ = vehicle.vehicle_rate_law(
            rs[i], ucls[i], ucl_dots[i], k_r=G.k_r, backstepping=extra, remove_yaw=exact,
        )  # fmt: skip
        omega_r.append(w_r)
        rcs.append(rc)
        r_unit = nrm(rs[i])
        V4_terms.append(G.k_Vr * (1.0 - dot(r_unit, rc)))
        W4_terms.append(-G.k_Vr * G.k_r * sqnorm(cross(r_unit, rc)))
    V = ca.vertcat(cz["V"], cz["V"][2] + V4_terms[0] + V4_terms[1])
    W = ca.vertcat(cz["W"], cz["W"][2] + W4_terms[0] + W4_terms[1])
    U_vec, omega_r_vec = ca.vertcat(*U), ca.vertcat(*omega_r)
    s1z = step1(t=t, x1=x_z[X.x1])
    T_cl = ca.vertcat(s1z["u1"], s1z["u2"])
    T_cl_norm = ca.vertcat(norm(s1z["u1"]), norm(s1z["u2"]))
    ucl_norm = ca.vertcat(norm(ucls[0]), norm(ucls[1]))
    margins = ca.vertcat(*n_dot_r, T_cl_norm, ucl_norm)
    vehicle_fn = _function(
        "vehicle", [t, zb], [U_vec, omega_r_vec, margins],
        ["t", "zbar"], ["U", "omega_r", "margins"],
    )  # fmt: skip
    lyapunov = _function("lyapunov", [t, zb], [V, W], ["t", "zbar"], ["V", "W"])
    expressions = Step4Expressions(
        t=t, zbar=zb, V=V, W=W, s1z=s1z, cz=cz, rcs=rcs, n_dot_r=n_dot_r, U=U_vec,
        omega_r=omega_r_vec, ucl=ucl, ucl_dot=ucl_dot, T_cl=T_cl, T_cl_norm=T_cl_norm,
        tensions=dyn.tensions(P, zz, u_applied),
    )  # fmt: skip
    return vehicle_fn, lyapunov, expressions


def build_equilibrium(
    params: SystemParams, reference: PoseReference, step1: ca.Function, ucl_fn: ca.Function
) -> ca.Function:
    """``t -> (zbar*(t), ucl*(t))``: the bar on its reference, the cables along the desired
    forces, the vehicles' thrust along ``ucl`` (theory §10.1)."""
    t = ca.SX.sym("t")
    ref = reference.signals(t)
    x1_star = ca.vertcat(ref["p"], ref["p_dot"], ref["n"], cross(ref["n"], ref["n_dot"]))
    s1_star = step1(t=t, x1=x1_star)
    mus = [nrm(s1_star["u1"]), nrm(s1_star["u2"])]
    mu_omegas = [cross(mu, ca.jacobian(mu, t)) for mu in mus]
    z_star = cascade_sym.from_cascade(params, ca.vertcat(x1_star, *mus, *mu_omegas))
    ucl_star = ucl_fn(t, z_star)
    u1_star, u2_star = pair(ucl_star)
    r_star = ca.vertcat(nrm(u1_star), nrm(u2_star))
    return _function(
        "equilibrium", [t], [ca.vertcat(z_star, r_star), ucl_star], ["t"],
        ["zbar_star", "ucl_star"],
    )  # fmt: skip


def build_diagnostics(step4: Step4Expressions, equilibrium: ca.Function) -> ca.Function:
    """``(t, zbar) ->`` every quantity of :data:`DIAGNOSTIC_NAMES`."""
    t, zb = step4.t, step4.zbar
    rs = (zb[ZBAR.r1], zb[ZBAR.r2])
    zbar_star = equilibrium(t=t)["zbar_star"]
    r_star = (zbar_star[ZBAR.r1], zbar_star[ZBAR.r2])
    s1z, cz = step4.s1z, step4.cz
    diag_out = {
        "V": step4.V,
        "W": step4.W,
        "T_cl": step4.T_cl,
        "T_cl_norm": step4.T_cl_norm,
        "nc": cz["nc"],
        "rc": ca.vertcat(*step4.rcs),
        "T_cmd": cz["T"],
        "tensions": step4.tensions,
        "n_dot_r": ca.vertcat(*step4.n_dot_r),
        "e_p": s1z["e_p"],
        "cos_theta": s1z["cos_theta"],
        "cos_gamma": ca.vertcat(dot(nrm(rs[0]), r_star[0]), dot(nrm(rs[1]), r_star[1])),
        "U": step4.U,
        "omega_r": step4.omega_r,
        "ucl": step4.ucl,
        "omega_cl": cz["omega_cl"],
        "a_cl": s1z["a_cl"],
        "tau_cl": s1z["tau_cl"],
        "ucl_dot": step4.ucl_dot,
    }
    assert tuple(diag_out) == DIAGNOSTIC_NAMES
    return _function("diagnostics", [t, zb], list(diag_out.values()), ["t", "zbar"], list(diag_out))


def build_graphs(
    params: SystemParams,
    gains: Gains,
    reference: PoseReference,
    *,
    exact: bool,
    fd_step: float,
    throttle: str,
    backstepping_q: bool,
    backstepping_zeta: bool,
) -> ControllerGraphs:
    """Every graph of the controller, step by step."""
    step1 = build_step1(params, gains, reference)
    cascade = build_cascade(
        params, gains, step1, exact=exact, fd_step=fd_step, backstepping_q=backstepping_q
    )
    ucl, ucl_checked, loop = build_fully_actuated(params, step1, cascade)
    vehicle_fn, lyapunov, step4 = build_step4(
        params, gains, step1, cascade, ucl, exact=exact, fd_step=fd_step, throttle=throttle,
        backstepping_zeta=backstepping_zeta,
    )  # fmt: skip
    equilibrium = build_equilibrium(params, reference, step1, ucl)
    graphs = ControllerGraphs(
        step1=step1,
        cascade=cascade,
        ucl=ucl,
        ucl_checked=ucl_checked,
        fully_actuated_loop=loop,
        vehicle=vehicle_fn,
        lyapunov=lyapunov,
        equilibrium=equilibrium,
        diagnostics=build_diagnostics(step4, equilibrium),
    )
    if not isinstance(params.m, ca.SX):  # graphs of numbers: nothing may be left free
        free = [name for name, f in graphs.items() if f.has_free()]
        if free:
            raise AssertionError(f"graphs of numbers with free symbols: {free}")
    return graphs
