"""Step 5 and the yaw law: torque inputs for rigid vehicles, exact mode (theory §9).

The law is built once as a CasADi graph on ``(t, x)``, ``x`` the 48-entry rigid-vehicle state
(:mod:`tetherbar.rigid`). It takes step 4's exact law (a :class:`Controller` in exact mode) as
the desired motion of the thrust axes, adds a yaw rate that steers each vehicle's heading axis
to a desired heading, and backsteps once more to body torques. Every time derivative is a
directional derivative (``jtimes``) of the graph along the closed loop itself.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import warnings
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..params import Gains, SystemParams
from ..reference import PoseReference
from ..rigid import VehicleParams
from ..state import X_RIGID_SIZE, XR, ZBAR, check_vector, pair, shorten
from ..symbolic import dynamics as dyn
from ..symbolic.backend import FastFunction
from ..symbolic.geometry import cross, dot, norm, nrm, proj, row_major, skew, sqnorm
from .controller import (
    DOMAIN_TOLERANCE,
    MARGIN_FORCES,
    MARGIN_N_DOT_R,
    Controller,
)
from .errors import IllPosedError, NonFiniteError
from .graphs import ControllerGraphs, GraphRecord

__all__ = ["TorqueController", "TorqueGraphs", "RigidParametric", "HEADING_CHECK_ORDER"]

Sym = Any
#: Derivative order of ``psi*_i`` checked finite on construction: the law uses ``psi*''``.
HEADING_CHECK_ORDER = 2

HeadingFunction = Callable[[Any], Sequence[Any] | Any]


@dataclass(frozen=True)
class RigidParametric:
    """A rigid-vehicle law's graphs with its numbers as inputs (one compile per structure).

    ``graphs`` (the law's), ``step4`` (step 4's) are built on ``reference`` and ``vehicles``
    and the symbols ``symbols``; every controller of one ``structure`` shares them, and
    ``values`` are this controller's numbers in the order of ``symbols``.
    """

    graphs: Any
    step4: ControllerGraphs
    reference: PoseReference
    vehicles: VehicleParams
    symbols: Any
    values: NDArray[np.float64]
    structure: Hashable


#: The parametric graphs of each structure built in this process (a few per program).
_STRUCTURES: dict[Hashable, RigidParametric] = {}
_STRUCTURES_LOCK = threading.Lock()


def _call_quietly(f: HeadingFunction, t: Any) -> Any:
    # NumPy's ufuncs on CasADi symbols forward to CasADi (as references rely on); CasADi >= 3.7
    # warns about that legacy path on first use
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return f(t)


def _heading_column(heading: HeadingFunction | None, t: Sym) -> Sym:
    """``(psi*_1(t), psi*_2(t))`` as a CasADi (2, 1) expression of ``t``."""
    if heading is None:
        return ca.DM.zeros(2)
    try:
        value = _call_quietly(heading, t)
        if isinstance(value, ca.SX | ca.MX | ca.DM):
            col = ca.vec(value)
        else:
            col = ca.vertcat(*[ca.SX(c) if not isinstance(c, ca.SX) else c for c in value])
    except Exception as exc:  # noqa: BLE001 - any failure means "not usable on a symbol"
        raise ValueError(
            "heading must be a callable t -> (psi1, psi2) in rad that accepts a CasADi symbol: "
            "use arithmetic, np.sin/np.cos/... or casadi's functions, not math.* or Python "
            f"branching on t ({type(exc).__name__}: {shorten(str(exc))})"
        ) from exc
    if col.shape != (2, 1):
        raise ValueError(f"heading must return 2 angles (psi1, psi2) in rad, got shape {col.shape}")
    return col


@dataclass(frozen=True)
class TorqueGraphs(GraphRecord):
    """The CasADi functions of step 5 and the yaw law, one field per graph.

    Attributes
    ----------
    heading : casadi.Function
        ``t -> (psi1*, psi2*)``, the desired headings, rad.
    torque : casadi.Function
        ``(t, x) -> (U, tau, margins, heading_margin)``: thrusts, body torques (6,), step 4's
        margins (6,) and ``|Pi(r_i) c_i|`` (2,).
    closed_loop : casadi.Function
        ``(t, x) -> x_dot``: the closed loop of the rigid vehicles.
    lyapunov : casadi.Function
        ``(t, x) -> (V, W)``: ``V1..V5`` and ``W1..W5``.
    desired_rate : casadi.Function
        ``(t, x) -> omega_d``: the desired world-frame angular velocities (6,), rad/s.
    diagnostics : casadi.Function
        ``(t, x) ->`` everything the law computes (see :meth:`TorqueController.diagnostics`).
    equilibrium : casadi.Function
        ``t -> x_star``: the 48-state on the reference.
    """

    heading: ca.Function
    torque: ca.Function
    closed_loop: ca.Function
    lyapunov: ca.Function
    desired_rate: ca.Function
    diagnostics: ca.Function
    equilibrium: ca.Function


class TorqueController:
    """Step 5 with the yaw law (theory §9): thrusts and body torques for rigid vehicles.

    Parameters
    ----------
    params : SystemParams
        The model the controller is designed for.
    vehicles : VehicleParams
        The vehicles' inertias.
    gains : Gains
        Steps 1 to 4 (step 4's ``k_r`` and ``k_Vr`` included) and step 5's ``k_w``, ``k_Vw``,
        ``k_psi``, ``k_Vpsi`` (see :class:`~tetherbar.Gains` for their meaning and the
        defaults' reasons); :meth:`Gains.check_step5` must hold (``k_w > k_r``).
    reference : PoseReference
        The desired bar pose.
    heading : callable, optional
        ``t -> (psi*_1, psi*_2)``, the desired headings in rad, written like a reference (it is
        evaluated on a CasADi symbol and differentiated exactly). Default: both zero.
    compiled : bool
        Evaluate the law and the closed loop as compiled C (as :class:`Controller`): once per
        structure, the numbers (the parameters, gains, reference coefficients, inertias and a
        constant heading) an input of the code (:meth:`parametric`), so that a controller with
        other numbers compiles nothing.
    fold_numbers : bool
        With ``compiled``: compile the numbers into the code, one compile per controller
        (as :class:`Controller`'s ``fold_numbers``).

    Raises
    ------
    ParamsError (a ValueError)
        ``gains.k_w <= gains.k_r`` (:meth:`Gains.check_step5`).

    Notes
    -----
    With ``zbar = (z, r_1, r_2)``, ``r_i = R_i e3``, ``b_i = R_i e1`` and ``varpi_i = R_i Omega_i``
    (theory §9.1 to §9.5)::

        omega_di = omega_ricl + s_i r_i,   s_i = r_i . (h_i x h_i^0') + k_psi sin(phi_i)
        Delta_i = varpi_i - omega_di
        varpi_i'_des = omega_di' - k_w Delta_i + (k_Vr/k_Vw)(r_i x rc_i)
                       + (k_Vpsi/k_Vw) sin(phi_i)(r_i - a_i)
        tau_i = J_i R_i^T varpi_i'_des + Omega_i x J_i Omega_i

    ``omega_ricl`` and the throttle ``U_i`` are step 4's exact law at ``zbar``; ``omega_di'`` is
    the derivative of ``omega_di(t, z, R_1, R_2)`` along the closed loop (it uses the current
    ``Omega_j``, not ``Omega_j'``). Then ``dV5/dt = W5`` (theory §9.5, Identity 5) with::

        V5 = V4 + k_Vpsi sum_i (1 - cos phi_i) + (k_Vw/2) sum_i |Delta_i|^2
        W5 = W4 - k_Vpsi k_psi sum_i sin^2 phi_i - k_Vw k_w sum_i |Delta_i|^2

    Examples
    --------
    >>> import numpy as np, tetherbar as tb
    >>> s = tb.paper.setup("exact")
    >>> tc = tb.TorqueController(s.params, tb.VehicleParams(), s.gains, s.reference)
    >>> x = tc.equilibrium(0.0)
    >>> U, tau = tc.torque_command(0.0, x)
    >>> U.shape, tau.shape
    ((2,), (2, 3))
    >>> bool(tc.diagnostics(0.0, x)["V"][4] < 1e-12)
    True
    """

    def __init__(
        self,
        params: SystemParams,
        vehicles: VehicleParams,
        gains: Gains,
        reference: PoseReference,
        heading: HeadingFunction | None = None,
        compiled: bool = False,
        *,
        fold_numbers: bool = False,
        _cancel_step4: bool = True,
        _cancel_yaw: bool = True,
        _feedforward: bool = True,
        _yaw_feedforward: bool = True,
    ) -> None:
        if not isinstance(vehicles, VehicleParams):
            raise TypeError(
                f"vehicles must be a tetherbar.VehicleParams, got {type(vehicles).__name__}"
            )
        if heading is not None and not callable(heading):
            raise TypeError(
                f"heading must be a callable t -> (psi1, psi2) or None, got {shorten(heading)}"
            )
        if isinstance(gains, Gains):  # else step 4 refuses it, naming the argument
            gains.check_step5()
        # step 4 in exact mode checks params, gains and reference (and warns on well-posedness)
        self.step4 = Controller(params, gains, reference, mode="exact",
                                fold_numbers=fold_numbers)  # fmt: skip
        self.fold_numbers = bool(fold_numbers)
        self.params, self.vehicles, self.gains = params, vehicles, gains
        self.reference = reference
        self.heading = heading
        self._switches = {
            "cancel_step4": bool(_cancel_step4),
            "cancel_yaw": bool(_cancel_yaw),
            "feedforward": bool(_feedforward),
            "yaw_feedforward": bool(_yaw_feedforward),
        }
        #: The CasADi graphs of the law (:class:`TorqueGraphs`).
        t = ca.SX.sym("t")
        psi = ca.Function("heading", [t], [_heading_column(self.heading, t)])
        self.graphs: TorqueGraphs = self._build(params, vehicles, gains, self.step4.graphs, psi)
        self._check_heading(np.linspace(0.0, 30.0, 41))
        self.compiled = bool(compiled)
        self._fast = self.graphs.fast_functions()
        if self.compiled:
            self._fast.update(self.compiled_functions(("torque", "closed_loop")))

    def compiled_functions(self, names: tuple[str, ...]) -> dict[str, FastFunction]:
        """The graphs ``names`` as compiled C (as :meth:`Controller.compiled_functions`): one
        library per structure bound to this controller's numbers (:meth:`parametric`), or
        with the numbers folded in."""
        par = self.parametric()
        if par is None:
            return self.graphs.fast_functions(names)
        return par.graphs.bound_functions(names, par.structure, par.symbols, par.values)

    # ------------------------------------------------------------------------------------
    # graph construction

    @staticmethod
    def _heading_functions(psi_fn: ca.Function, opts: dict[str, Any]) -> list[ca.Function]:
        """Per vehicle: ``(t, r, w) -> (h, h^0', a, |Pi(r) c|)`` of theory §9.2 and §9.3.

        ``h^0'`` is the derivative of ``h(t, r)`` in ``t`` and along ``r' = w x r``; ``a`` is the
        vector with ``a . v = r . (h x D_r h[v x r])`` for every ``v`` (a Jacobian: the
        expression is linear in ``v``).
        """
        out = []
        for i in range(2):
            t, r, w, v = ca.SX.sym("t"), ca.SX.sym("r", 3), ca.SX.sym("w", 3), ca.SX.sym("v", 3)
            psi = psi_fn(t)[i]
            c = ca.vertcat(ca.cos(psi), ca.sin(psi), 0)
            pc = proj(r, c)
            h = nrm(pc)
            h0_dot = ca.jtimes(h, ca.vertcat(t, r), ca.vertcat(1, cross(w, r)))
            Dh = ca.jtimes(h, r, cross(v, r))
            a = ca.jacobian(dot(r, cross(h, Dh)), v).T
            out.append(
                ca.Function(f"heading{i + 1}", [t, r, w], [h, h0_dot, a, norm(pc)],
                            ["t", "r", "w"], ["h", "h0_dot", "a", "margin"], opts)
            )  # fmt: skip
        return out

    def parametric(self) -> RigidParametric | None:
        """The law's graphs with its numbers as inputs, shared by every controller of the same
        structure (step 4's :meth:`Controller.parametric` structure, the nonzero pattern of
        the inertias, the switches, and the heading: none or constant, whose two angles are
        numbers, or the heading function itself); None for a reference without coefficients
        or with ``fold_numbers``.

        ``symbols`` are step 4's, then the inertias' and their inverses' entries
        (:meth:`VehicleParams.symbolic_copy`), then a constant heading's two angles."""
        par = self.step4.parametric()
        if par is None:
            return None
        _, _, vehicle_values, pattern = self.vehicles.symbolic_copy()
        t = ca.SX.sym("t")
        column = ca.SX(_heading_column(self.heading, t))
        constant = not ca.depends_on(column, t)
        heading_values = np.asarray(ca.evalf(column) if constant else [], dtype=float).ravel()
        structure = ("torque", par.structure, pattern, tuple(sorted(self._switches.items())),
                     "constant" if constant else self.heading)  # fmt: skip
        values = np.concatenate([par.values, vehicle_values, heading_values])
        with _STRUCTURES_LOCK:
            built = _STRUCTURES.get(structure)
            if built is None:
                vehicles, vehicle_syms, _, _ = self.vehicles.symbolic_copy()
                heading_syms = ca.SX.sym("heading.psi", 2) if constant else ca.SX(0, 1)
                psi = ca.Function("heading", [t], [heading_syms if constant else column],
                                  {"allow_free": True})  # fmt: skip
                numbers = par.numbers
                graphs = self._build(numbers.params, vehicles, numbers.gains, par.graphs, psi,
                                     {"allow_free": True})  # fmt: skip
                symbols = ca.vertcat(numbers.symbols, vehicle_syms, heading_syms)
                built = _STRUCTURES[structure] = RigidParametric(
                    graphs, par.graphs, numbers.reference, vehicles, symbols, values, structure
                )
        return dataclasses.replace(built, values=values)

    def _build(
        self,
        P: SystemParams,
        V: VehicleParams,
        G: Gains,
        F4: Any,
        psi_fn: ca.Function,
        opts: dict[str, Any] | None = None,
    ) -> TorqueGraphs:
        """The graphs on the numbers ``P``, ``V``, ``G`` (numbers, or symbols with ``opts``
        ``allow_free``), step 4's graphs ``F4`` and the heading ``psi_fn``."""
        sw = self._switches
        opts = opts or {}
        fns: dict[str, ca.Function] = {}
        t = ca.SX.sym("t")
        fns["heading"] = psi_fn
        heading_fns = self._heading_functions(psi_fn, opts)

        x = ca.SX.sym("x", X_RIGID_SIZE)
        tx = ca.vertcat(t, x)
        zbar = dyn.zbar_of(x)
        veh = F4.vehicle(t=t, zbar=zbar)
        lyap = F4.lyapunov(t=t, zbar=zbar)
        rc_all = F4.diagnostics(t=t, zbar=zbar)["rc"]  # (6,): rc_1, rc_2 stacked
        U = veh["U"]
        Rs = [dyn.rotation(x, i) for i in range(2)]
        rs = [R[:, 2] for R in Rs]
        bs = [R[:, 0] for R in Rs]
        Oms = [x[XR.Omega[i]] for i in range(2)]
        varpis = [ca.mtimes(Rs[i], Oms[i]) for i in range(2)]

        omega_d, hs, sin_phi, cos_phi, a_s, margins_h, s_rate = ([] for _ in range(7))
        for i in range(2):
            w_ricl = pair(veh["omega_r"])[i]
            hf = heading_fns[i](t=t, r=rs[i], w=w_ricl)
            h, h0_dot = hf["h"], hf["h0_dot"]
            sp = dot(rs[i], cross(bs[i], h))
            cp = dot(bs[i], h)
            s_i = G.k_psi * sp
            if sw["yaw_feedforward"]:
                s_i = dot(rs[i], cross(h, h0_dot)) + s_i
            omega_d.append(w_ricl + s_i * rs[i])
            hs.append(h)
            sin_phi.append(sp)
            cos_phi.append(cp)
            a_s.append(hf["a"])
            margins_h.append(hf["margin"])
            s_rate.append(s_i)
        Deltas = [varpis[i] - omega_d[i] for i in range(2)]

        # d/dt along the loop of anything that depends on (t, z, R_1, R_2), not on Omega_i
        u_applied = ca.vertcat(U[0] * rs[0], U[1] * rs[1])
        along = ca.vertcat(
            1.0,
            dyn.vector_field(P, x[XR.z], u_applied),
            *[row_major(ca.mtimes(Rs[i], skew(Oms[i]))) for i in range(2)],
            ca.DM.zeros(6),
        )
        omega_d_vec = ca.vertcat(*omega_d)
        omega_d_dot = ca.jtimes(omega_d_vec, tx, along)
        if not sw["feedforward"]:
            omega_d_dot = ca.DM.zeros(6)

        taus, acc = [], []
        for i in range(2):
            rc = pair(rc_all)[i]
            a_i = pair(omega_d_dot)[i] - G.k_w * Deltas[i]
            if sw["cancel_step4"]:
                a_i = a_i + (G.k_Vr / G.k_Vw) * cross(rs[i], rc)
            if sw["cancel_yaw"]:
                a_i = a_i + (G.k_Vpsi / G.k_Vw) * sin_phi[i] * (rs[i] - a_s[i])
            J = V.J_array(i)
            J = J if isinstance(J, ca.SX) else ca.DM(J)
            tau = ca.mtimes(J, ca.mtimes(Rs[i].T, a_i)) + cross(Oms[i], ca.mtimes(J, Oms[i]))
            taus.append(tau)
            acc.append(a_i)
        tau_vec = ca.vertcat(*taus)
        margins = veh["margins"]
        heading_margin = ca.vertcat(*margins_h)

        V4, W4 = lyap["V"][3], lyap["W"][3]
        # 1 - cos phi_i = |b_i - h_i|^2/2 for unit b_i, h_i: the same on SO(3), and never
        # negative by rounding (b_i . h_i can exceed 1 by an ulp, which k_Vpsi would magnify)
        V_yaw = 0.5 * G.k_Vpsi * (sqnorm(bs[0] - hs[0]) + sqnorm(bs[1] - hs[1]))
        W_yaw = -G.k_Vpsi * G.k_psi * (sin_phi[0] ** 2 + sin_phi[1] ** 2)
        V_rate = 0.5 * G.k_Vw * (sqnorm(Deltas[0]) + sqnorm(Deltas[1]))
        W_rate = -G.k_Vw * G.k_w * (sqnorm(Deltas[0]) + sqnorm(Deltas[1]))
        V5 = ca.vertcat(lyap["V"], V4 + V_yaw + V_rate)
        W5 = ca.vertcat(lyap["W"], W4 + W_yaw + W_rate)

        x_dot = dyn.vector_field_rigid(P, V, x, U, tau_vec)
        # Step 4's graphs are inlined here three times (its vehicle law, its Lyapunov terms,
        # its diagnostics for rc_i), each with repeated subexpressions of its own, and the jtimes
        # of omega_d differentiates them as they are. Merging structurally identical
        # subexpressions (casadi.cse: the same operations on the same operands, hence the same
        # values) shrinks the torque graph from about 42500 to 14000 instructions.
        U, tau_vec, margins, heading_margin, x_dot, V5, W5 = ca.cse(
            [U, tau_vec, margins, heading_margin, x_dot, V5, W5]
        )
        fns["torque"] = ca.Function(
            "torque", [t, x], [U, tau_vec, margins, heading_margin],
            ["t", "x"], ["U", "tau", "margins", "heading_margin"], opts,
        )  # fmt: skip
        fns["closed_loop"] = ca.Function(
            "closed_loop_rigid", [t, x], [x_dot], ["t", "x"], ["x_dot"], opts
        )
        fns["lyapunov"] = ca.Function(
            "lyapunov_rigid", [t, x], [V5, W5], ["t", "x"], ["V", "W"], opts
        )
        fns["desired_rate"] = ca.Function(
            "desired_rate", [t, x], [omega_d_vec], ["t", "x"], ["omega_d"], opts
        )
        diag = {
            "V": V5,
            "W": W5,
            "phi": ca.vertcat(*[ca.atan2(sin_phi[i], cos_phi[i]) for i in range(2)]),
            "Delta": ca.vertcat(*Deltas),
            "omega_d": omega_d_vec,
            "omega_d_dot": omega_d_dot,
            "yaw_rate": ca.vertcat(*s_rate),
            "h": ca.vertcat(*hs),
            "a": ca.vertcat(*a_s),
            "rc": rc_all,
            "U": U,
            "tau": tau_vec,
            "angular_acceleration": ca.vertcat(*acc),
            "margins": margins,
            "heading_margin": heading_margin,
            "psi_ref": psi_fn(t),
        }
        fns["diagnostics"] = ca.Function(
            "diagnostics_rigid", [t, x], list(diag.values()), ["t", "x"], list(diag), opts
        )

        # The equilibrium trajectory: step 4's, the heading axes on the desired ones (phi = 0),
        # and the body rates that make Delta_i = 0.
        zbar_star = F4.equilibrium(t=t)["zbar_star"]
        r_star = (zbar_star[ZBAR.r1], zbar_star[ZBAR.r2])
        psi = psi_fn(t)
        R_star = [
            dyn.rotation_from_thrust(r_star[i], ca.vertcat(ca.cos(psi[i]), ca.sin(psi[i]), 0))
            for i in range(2)
        ]
        x_rest = ca.vertcat(zbar_star[ZBAR.z], row_major(R_star[0]), row_major(R_star[1]),
                            ca.DM.zeros(6))  # fmt: skip
        w_star = pair(fns["desired_rate"](t, x_rest))
        Om_star = [ca.mtimes(R_star[i].T, w_star[i]) for i in range(2)]
        fns["equilibrium"] = ca.Function(
            "equilibrium_rigid",
            [t],
            [ca.vertcat(x_rest[XR.pose], *Om_star)],
            ["t"],
            ["x_star"],
            opts,
        )
        return TorqueGraphs(**fns)

    def _check_heading(self, times: NDArray[np.float64]) -> None:
        if self.heading is None:
            return
        t = ca.SX.sym("t")
        derivs = [self.graphs.heading(t)]
        for _ in range(HEADING_CHECK_ORDER):
            derivs.append(ca.jacobian(derivs[-1], t))
        f = ca.Function("heading_derivatives", [t], [ca.horzcat(*derivs)])
        for tk in times:
            values = np.asarray(f(float(tk)), dtype=float)
            if not np.all(np.isfinite(values)):
                raise ValueError(
                    f"heading: psi* or one of its first {HEADING_CHECK_ORDER} derivatives is not "
                    f"finite at t = {tk:g} s (got {shorten(values.tolist())}); the law needs "
                    "psi*'' (math.* functions turn symbols into nan: use np.* or casadi.*)"
                )

    # ------------------------------------------------------------------------------------
    # evaluation

    @staticmethod
    def _check_time(t: float) -> float:
        tf = float(t)
        if not math.isfinite(tf):
            raise NonFiniteError(0.0, f"t must be finite, got {shorten(t)}")
        return tf

    @staticmethod
    def _state(t: float, x: ArrayLike) -> NDArray[np.float64]:
        if type(x) is np.ndarray and x.shape == (X_RIGID_SIZE,) and np.isfinite(x).all():
            return x
        try:
            return check_vector("x", x, X_RIGID_SIZE)
        except ValueError as exc:
            if "finite" in str(exc):
                raise NonFiniteError(t, str(exc)) from exc
            raise

    @staticmethod
    def check_margins(
        t: float, margins: NDArray[np.float64], heading_margin: NDArray[np.float64]
    ) -> None:
        """Raise as step 4 does (``n_i . r_i``, ``|T_icl|``, ``|ucl_i|``), and when a desired
        heading axis is undefined (``Pi(r_i) c_i = 0``, theory §9.6)."""
        Controller.check_margins(t, margins)
        for i in range(2):
            if not heading_margin[i] > DOMAIN_TOLERANCE:
                raise IllPosedError(
                    t,
                    f"the desired heading axis of vehicle {i + 1} is undefined (|Pi(r{i + 1}) "
                    f"c{i + 1}| = {heading_margin[i]:.3g}): its thrust axis is horizontal and "
                    "along the desired heading",
                )

    def torque_command(
        self, t: float, x: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Thrusts and body torques of the vehicles (theory §9.5).

        Parameters
        ----------
        t : float
            Time, s.
        x : ndarray, shape (48,)
            The rigid-vehicle state (:data:`tetherbar.state.XR`).

        Returns
        -------
        U : ndarray, shape (2,)
            Thrusts along ``r_i = R_i e3``, N (step 4's throttle).
        tau : ndarray, shape (2, 3)
            Body-frame torques, N m.

        Raises
        ------
        ThrottleUndefinedError
            ``n_i . r_i <= 0``.
        IllPosedError
            ``|T_icl|`` or ``|ucl_i|`` vanishes, or the desired heading axis is undefined.
        NonFiniteError
            Non-finite input or result.
        """
        tf = self._check_time(t)
        xx = self._state(tf, x)
        U, tau, margins, heading_margin = self._fast["torque"](tf, xx)
        if not (
            margins[MARGIN_N_DOT_R].min() > 0.0
            and margins[MARGIN_FORCES].min() > DOMAIN_TOLERANCE
            and heading_margin.min() > DOMAIN_TOLERANCE
        ):
            self.check_margins(tf, margins, heading_margin)
        if not (np.isfinite(U).all() and np.isfinite(tau).all()):
            raise NonFiniteError(tf, f"torque command is not finite: U={U}, tau={tau}")
        return U, tau.reshape(2, 3)

    def margins(self, t: float, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Step 4's domain margins ``(n_i . r_i, |T_icl|, |ucl_i|)`` (6,) and the heading
        margins ``|Pi(r_i) c_i|`` (2,), without raising."""
        tf = self._check_time(t)
        _, _, m, hm = self._fast["torque"](tf, self._state(tf, x))
        return m, hm

    def closed_loop(self, t: float, x: ArrayLike) -> NDArray[np.float64]:
        """``x'`` of the rigid vehicles under this law, shape (48,), for integrators.

        No domain checks (a simulator reads :meth:`margins`); outside the domain the result may
        be non-finite.
        """
        return self._fast["closed_loop"](float(t), x)[0]

    def lyapunov(self, t: float, x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(V1..V5, W1..W5)``, each shape (5,)."""
        tf = self._check_time(t)
        V, W = self._fast["lyapunov"](tf, self._state(tf, x))
        return V, W

    def diagnostics(self, t: float, x: ArrayLike) -> Mapping[str, Any]:
        """Everything the law computes at ``(t, x)``, by name.

        Keys: ``V``, ``W`` (5,) (``V1..V5``, ``W1..W5``); ``phi`` (2,), the yaw errors, rad;
        ``Delta``, ``omega_d``, ``omega_d_dot``, ``h``, ``a``, ``rc``, ``tau``,
        ``angular_acceleration`` (2, 3); ``yaw_rate`` (2,), ``s_i`` in rad/s; ``U`` (2,);
        ``margins`` (6,) and ``heading_margin`` (2,) (see :meth:`margins`); ``psi_ref`` (2,),
        rad. Computed even outside the domain (values may be non-finite there).
        """
        tf = self._check_time(t)
        out = self.graphs.diagnostics(t=tf, x=self._state(tf, x))
        d: dict[str, Any] = {k: np.asarray(out[k], dtype=float).ravel() for k in out}
        for k in ("Delta", "omega_d", "omega_d_dot", "h", "a", "rc", "tau",
                  "angular_acceleration"):  # fmt: skip
            d[k] = d[k].reshape(2, 3)
        return d

    def equilibrium(self, t: float) -> NDArray[np.float64]:
        """The 48-state on the reference at ``t``: step 4's ``zbar*(t)``, ``R_i`` with thrust
        axis ``r_i*`` and the desired heading (``phi_i = 0``), and ``Omega_i`` with
        ``Delta_i = 0``. ``V5`` vanishes there and the closed loop keeps it on the trajectory."""
        tf = self._check_time(t)
        return self._fast["equilibrium"](tf)[0]

    def __repr__(self) -> str:
        return (
            f"TorqueController(k_w={self.gains.k_w!r}, k_Vw={self.gains.k_Vw!r}, "
            f"k_psi={self.gains.k_psi!r}, k_Vpsi={self.gains.k_Vpsi!r}, "
            f"compiled={self.compiled}, reference={self.reference!r})"
        )
