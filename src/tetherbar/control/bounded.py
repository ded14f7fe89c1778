"""Step 1: bounded laws for the bar and the desired cable forces (theory §4.3-§4.4, §5.1).

Functions of CasADi column vectors; ``gains`` is a :class:`tetherbar.Gains`.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from ..params import Gains, SystemParams
from ..symbolic.geometry import E3, cross, dot, proj, proj_unnormalised, sat, sat_prime, sqnorm

__all__ = [
    "position_law",
    "position_lyapunov",
    "attitude_law",
    "attitude_lyapunov",
    "desired_cable_forces",
    "attitude_reference",
]

Sym = Any


def position_law(gains: Gains, e_p: Sym, e_v: Sym, p_ref_ddot: Sym) -> Sym:
    """``a_cl = p*'' - kp sigma(e_p, sp) - kv sigma(e_v, sv)``, componentwise saturation."""
    return p_ref_ddot - gains.kp * sat(e_p, gains.sp) - gains.kv * sat(e_v, gains.sv)


def position_lyapunov(gains: Gains, e_p: Sym, e_v: Sym) -> tuple[Sym, Sym, Sym]:
    """``V_xi``, ``dV_xi/dv`` and ``W_xi`` (its derivative along ``v' = a_cl``), theory §4.3."""
    kp, kv, sp, sv, beta = gains.kp, gains.kv, gains.sp, gains.sv, gains.beta
    s_p, s_v = sat(e_p, sp), sat(e_v, sv)
    V = ca.sum1(kp * (sp * ca.sqrt(e_p**2 + sp**2) - sp**2) + beta * s_p * s_v + e_v**2 / 2)
    ds_v = sat_prime(e_v, sv)
    dV_dv = beta * ds_v * s_p + e_v
    # W = -sum_j [s_j, e_vj] M_j [s_j, e_vj]^T, expanded
    c = sv / ca.sqrt(e_v**2 + sv**2)
    W = -ca.sum1(
        kp * beta * ds_v * s_p**2
        + c * beta * kv * ds_v * s_p * e_v
        + c * (kv - beta * sat_prime(e_p, sp)) * e_v**2
    )
    return V, dV_dv, W


def attitude_reference(n_ref: Sym, n_ref_dot: Sym, n_ref_ddot: Sym) -> tuple[Sym, Sym]:
    """``omega_d = n* x n*'`` and ``tau_d = n* x n*''`` for a unit ``n*``."""
    return cross(n_ref, n_ref_dot), cross(n_ref, n_ref_ddot)


def attitude_law(gains: Gains, n: Sym, omega: Sym, n_d: Sym, omega_d: Sym, tau_d: Sym) -> Sym:
    """Unit-vector double-integrator law ``tau_cl`` (theory §4.4).

    ``tau_cl = Pi(n) tau_d + (n . omega_d)(n x omega) - kp_n n_d x n - kd_n y/sqrt(sd^2 + |y|^2)``
    with ``y = Pi(n)(omega - omega_d)``.
    """
    y = proj(n, omega - omega_d)
    tau_ff = proj(n, tau_d) + dot(n, omega_d) * cross(n, omega)
    return tau_ff - gains.kp_n * cross(n_d, n) - gains.kd_n * y / ca.sqrt(gains.sd**2 + sqnorm(y))


def attitude_lyapunov(
    gains: Gains, n: Sym, omega: Sym, n_d: Sym, omega_d: Sym
) -> tuple[Sym, Sym, Sym]:
    """``V_theta``, ``dV_theta/domega`` and ``W_theta``, theory §4.4.

    ``dV_theta/domega`` is written ``(n . n) w - n (n . w)`` (``= Pi(n) w`` on the manifold),
    the form the authors evaluated off the manifold (theory §8.3).
    """
    w = omega - omega_d
    e_w = cross(n, w)
    V = gains.kp_n * (1.0 - dot(n, n_d)) + sqnorm(e_w) / 2
    dV_domega = proj_unnormalised(n, w)
    W = -gains.kd_n * sqnorm(e_w) / ca.sqrt(gains.sd**2 + sqnorm(e_w))
    return V, dV_domega, W


def desired_cable_forces(
    params: SystemParams, gains: Gains, n: Sym, a_cl: Sym, tau_cl: Sym
) -> tuple[Sym, Sym]:
    """Desired cable force vectors ``T1cl, T2cl``, companion eq. (30).

    ``F = m (a_cl + g e3)``, ``Q = J (k n - n x tau_cl)``, ``T1cl = (-d2 F + Q)/(d1 - d2)``,
    ``T2cl = (d1 F - Q)/(d1 - d2)``: ``T1cl + T2cl = F`` and
    ``n x (d1 T1cl + d2 T2cl)/J = Pi(n) tau_cl``.
    """
    F = params.m * (a_cl + params.g * E3)
    Q = params.J * (gains.k * n - cross(n, tau_cl))
    dd = params.d1 - params.d2
    return (-params.d2 * F + Q) / dd, (params.d1 * F - Q) / dd
