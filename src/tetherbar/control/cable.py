"""Steps 2 and 3: cable angular velocity and acceleration laws (theory §5.2-§5.3).

Functions of CasADi column vectors for one cable ``i``; the derivatives ``u_i'``, ``u_i''`` and
``q_i'`` are arguments, so that exact mode (automatic differentiation) and paper mode (the
authors' finite differences) share every formula.
"""

from __future__ import annotations

from typing import Any

from ..params import Gains, SystemParams
from ..symbolic.geometry import cross, dot, norm, proj

__all__ = [
    "desired_direction_rates",
    "backstepping_vector",
    "cable_velocity_law",
    "cable_velocity_law_rate",
    "cable_acceleration_law",
]

Sym = Any


def desired_direction_rates(u: Sym, u_dot: Sym, u_ddot: Sym) -> tuple[Sym, Sym, Sym]:
    """``nc = u/|u|``, its angular velocity ``w_nc = nc x u'/|u|`` and its derivative ``tau_nc``.

    ``tau_nc = nc x (u''/|u| - 2 (u' . u)/|u|^2 u'/|u|)`` (theory §1.3, §5.2).
    """
    un = norm(u)
    nc = u / un
    w_nc = cross(nc, u_dot) / un
    tau_nc = cross(nc, u_ddot / un - 2.0 * dot(u_dot, u) / un**2 * u_dot / un)
    return nc, w_nc, tau_nc


def backstepping_vector(
    params: SystemParams, gains: Gains, d_i: float, n_i: Sym, n: Sym, dVxi_dv: Sym, dVth_dw: Sym
) -> Sym:
    """``q_i = -(k_xi/m) n_i x dV_xi/dv + (k_theta d_i/J) n_i x (n x dV_theta/domega)``.

    Companion eq. (39) with the factor ``S(n)`` the publication lost (theory §8.4.1); the paper's
    ``delta_i = -|u_i| q_i``.
    """
    return -(gains.k_xi / params.m) * cross(n_i, dVxi_dv) + (
        gains.k_theta * d_i / params.J
    ) * cross(n_i, cross(n, dVth_dw))


def cable_velocity_law(gains: Gains, nc: Sym, w_nc: Sym, n_i: Sym, u: Sym, q: Sym) -> Sym:
    """``omega_icl = w_nc - k_gamma nc x n_i + (|u_i|/k_Vgamma) q_i``, companion eq. (41)."""
    return w_nc - gains.k_gamma * cross(nc, n_i) + (norm(u) / gains.k_Vgamma) * q


def cable_velocity_law_rate(
    gains: Gains,
    nc: Sym,
    w_nc: Sym,
    tau_nc: Sym,
    n_i: Sym,
    omega_i: Sym,
    u: Sym,
    u_dot: Sym,
    q: Sym,
    q_dot: Sym,
) -> Sym:
    """``omega_icl'``, the time derivative of eq. (41) along the loop (theory §5.3, expanded).

    ``tau_nc - k_gamma (w_nc x nc) x n_i - k_gamma nc x (omega_i x n_i)
    + ((u . u')/|u| q + |u| q')/k_Vgamma``.
    """
    un = norm(u)
    return (
        tau_nc
        - gains.k_gamma * cross(cross(w_nc, nc), n_i)
        - gains.k_gamma * cross(nc, cross(omega_i, n_i))
        + (dot(u, u_dot) / un * q + un * q_dot) / gains.k_Vgamma
    )


def cable_acceleration_law(
    gains: Gains, n_i: Sym, nc: Sym, omega_i: Sym, omega_icl: Sym, omega_icl_dot: Sym
) -> Sym:
    """``tau_icl``, companion eq. (43) with the coupling sign corrected (theory §8.4.2).

    ``Pi(n_i)[omega_icl' + (omega_icl . n_i)(n_i x omega_icl) - k_omega (omega_i - omega_icl)
    + (k_Vgamma/k_Vomega) n_i x nc_i]``.
    """
    return proj(
        n_i,
        omega_icl_dot
        + dot(omega_icl, n_i) * cross(n_i, omega_icl)
        - gains.k_omega * (omega_i - omega_icl)
        + (gains.k_Vgamma / gains.k_Vomega) * cross(n_i, nc),
    )
