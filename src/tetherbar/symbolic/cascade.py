"""The cascade transformations on CasADi symbols (theory §3, companion section IV).

``g3`` (:func:`to_cascade`) maps ``z`` to the cascade coordinates
``x = (p, v, n, omega, n1, n2, omega1, omega2)``; the input map ``ubar`` (:func:`input_map`)
turns desired tensions ``T_i`` and cable angular accelerations ``tau_i`` into vehicle forces
``u``; with both the system becomes the cascade ``X3`` (:func:`cascade_vector_field`,
companion 25-27). :mod:`tetherbar.transforms` evaluates them on NumPy arrays.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from ..params import SystemParams
from ..state import NU, X, Z, pair
from .dynamics import (
    cable_angular_velocities,
    cable_directions,
    solve2,
    tension_matrix,
    tension_rhs,
)
from .geometry import E3, cross, proj, sqnorm

__all__ = ["to_cascade", "from_cascade", "input_map", "bar_field", "cascade_vector_field"]

Sym = Any


def to_cascade(params: SystemParams, z: Sym) -> Sym:
    """``g3(z) = (p, v, n, omega, n1(z), n2(z), omega1(z), omega2(z))``."""
    n1, n2 = cable_directions(params, z)
    w1, w2 = cable_angular_velocities(params, z)
    return ca.vertcat(z[Z.p], z[Z.v], z[Z.n], z[Z.omega], n1, n2, w1, w2)


def from_cascade(params: SystemParams, x: Sym) -> Sym:
    """``g3^{-1}(x)``: vehicle positions and velocities from the cable directions and rates."""
    p, v, n, omega = x[X.p], x[X.v], x[X.n], x[X.omega]
    n1, n2, w1, w2 = x[X.n1], x[X.n2], x[X.omega1], x[X.omega2]
    w_x_n = cross(omega, n)
    return ca.vertcat(
        p,
        n,
        p + params.d1 * n + params.l1 * n1,
        p + params.d2 * n + params.l2 * n2,
        v,
        omega,
        v + params.d1 * w_x_n + params.l1 * cross(w1, n1),
        v + params.d2 * w_x_n + params.l2 * cross(w2, n2),
    )


def input_map(params: SystemParams, z: Sym, T: Sym, tau: Sym) -> Sym:
    """``ubar(z; T1, T2, tau1, tau2)``, theory §3.3; ``tau`` stacked (6,)."""
    m, J = params.m, params.J
    n, omega = z[Z.n], z[Z.omega]
    n1, n2 = cable_directions(params, z)
    T1, T2 = T[0], T[1]
    # tensions under u = 0, then the n_i . u_i that produce the requested ones
    T01, T02 = solve2(tension_matrix(params, z), *tension_rhs(params, z, 0.0, 0.0))
    M = tension_matrix(params, z)
    e1, e2 = T1 - T01, T2 - T02
    s1 = (params.m1 / m) * (M[0, 0] * e1 + M[0, 1] * e2)
    s2 = (params.m2 / m) * (M[1, 0] * e1 + M[1, 1] * e2)
    Sigma_perp = proj(n, params.d1 * T1 * n1 + params.d2 * T2 * n2)
    w2 = sqnorm(omega)
    inner1 = (
        params.l1 * cross(n1, pair(tau)[0])
        - T2 * n2 / m
        + params.d1 * w2 * n
        - (params.d1 / J) * Sigma_perp
    )
    inner2 = (
        params.l2 * cross(n2, pair(tau)[1])
        - T1 * n1 / m
        + params.d2 * w2 * n
        - (params.d2 / J) * Sigma_perp
    )
    u1 = s1 * n1 - params.m1 * proj(n1, inner1)
    u2 = s2 * n2 - params.m2 * proj(n2, inner2)
    return ca.vertcat(u1, u2)


def bar_field(params: SystemParams, x1: Sym, n1: Sym, n2: Sym, T1: Sym, T2: Sym) -> Sym:
    """``x1' = (v, (T1 n1 + T2 n2)/m - g e3, omega x n, n x (d1 T1 n1 + d2 T2 n2)/J)``."""
    v, n, omega = x1[X.v], x1[X.n], x1[X.omega]
    return ca.vertcat(
        v,
        (T1 * n1 + T2 * n2) / params.m - params.g * E3,
        cross(omega, n),
        cross(n, params.d1 * T1 * n1 + params.d2 * T2 * n2) / params.J,
    )


def cascade_vector_field(params: SystemParams, x: Sym, nu: Sym) -> Sym:
    """``X3(x, nu)``, companion eqs. (25)-(27); ``nu = (T1, T2, tau1, tau2)`` (8,)."""
    n1, n2, w1, w2 = x[X.n1], x[X.n2], x[X.omega1], x[X.omega2]
    return ca.vertcat(
        bar_field(params, x[X.x1], n1, n2, nu[NU.T][0], nu[NU.T][1]),
        cross(w1, n1),
        cross(w2, n2),
        proj(n1, nu[NU.tau1]),
        proj(n2, nu[NU.tau2]),
    )
