"""The model's formulas on CasADi symbols (theory §2, §9.1): tensions, vector fields, manifold.

Each function takes ``params`` first and CasADi column vectors (``SX``, ``MX`` or ``DM``) and
returns an expression; :mod:`tetherbar.model` evaluates them on NumPy arrays. At off-manifold
points every formula is evaluated exactly as written (``n_i`` divided by ``l_i``, nothing
renormalised), which is what the authors' Euler scheme needed (theory §8.3).

The rigid-vehicle part (:func:`vector_field_rigid` and the rotation helpers) works on the
48-entry state of :data:`tetherbar.state.XR`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..params import SystemParams
from ..state import XR, ZBAR, ZBAR_SIZE, Z, pair
from .geometry import E3, cross, dot, from_row_major, norm, nrm, proj, row_major, skew, sqnorm

if TYPE_CHECKING:
    from ..rigid import VehicleParams

__all__ = [
    "cable_offsets",
    "relative_velocities",
    "cable_directions",
    "cable_directions_flat",
    "cable_angular_velocities",
    "cable_angular_velocities_flat",
    "tension_matrix",
    "solve2",
    "tension_rhs",
    "tensions",
    "vector_field",
    "vector_field_underactuated",
    "constraint_residual",
    "constraint_scales",
    "project",
    "momentum",
    "angular_momentum",
    "energy",
    "rotation",
    "thrust_direction",
    "heading_axis",
    "world_rate",
    "zbar_of",
    "rotation_from_thrust",
    "euler_rate",
    "vector_field_rigid",
]

Sym = Any


def cable_offsets(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``a_i = p_i - p - d_i n``: the cables as vectors, of length ``l_i`` on the manifold."""
    p, n = z[Z.p], z[Z.n]
    return z[Z.p1] - p - params.d1 * n, z[Z.p2] - p - params.d2 * n


def relative_velocities(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``b_i = v_i - v - d_i omega x n``: vehicle velocity relative to its attachment point."""
    v, omega, n = z[Z.v], z[Z.omega], z[Z.n]
    w_x_n = cross(omega, n)
    return z[Z.v1] - v - params.d1 * w_x_n, z[Z.v2] - v - params.d2 * w_x_n


def cable_directions(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``n_i(z) = (p_i - p - d_i n) / l_i`` (theory §2.3), divided by ``l_i``, not the norm."""
    a1, a2 = cable_offsets(params, z)
    return a1 / params.l1, a2 / params.l2


def cable_angular_velocities(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``omega_i(z) = n_i x (v_i - v - d_i omega x n) / l_i`` (theory §2.3)."""
    n1, n2 = cable_directions(params, z)
    b1, b2 = relative_velocities(params, z)
    return cross(n1, b1) / params.l1, cross(n2, b2) / params.l2


def tension_matrix(params: SystemParams, z: Sym) -> Sym:
    """``M_T(z)``, companion eq. (8): symmetric positive definite on the manifold."""
    m, J, d1, d2 = params.m, params.J, params.d1, params.d2
    n = z[Z.n]
    n1, n2 = cable_directions(params, z)
    a1, a2 = cross(n, n1), cross(n, n2)
    c = dot(n1, n2)
    # (m d1 d2 / J)(d1/d2) written as m d1^2 / J: finite when an attachment is at d_i = 0
    m11 = m / params.m1 + 1.0 + (m * d1 * d1 / J) * sqnorm(a1)
    m22 = m / params.m2 + 1.0 + (m * d2 * d2 / J) * sqnorm(a2)
    m12 = c + (m * d1 * d2 / J) * dot(a1, a2)
    return ca.vertcat(ca.horzcat(m11, m12), ca.horzcat(m12, m22))


def solve2(M: Sym, b1: Sym, b2: Sym) -> tuple[Sym, Sym]:
    """The solution of the 2x2 system ``M (x1, x2) = (b1, b2)`` by Cramer's rule."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return (M[1, 1] * b1 - M[0, 1] * b2) / det, (M[0, 0] * b2 - M[1, 0] * b1) / det


def tension_rhs(params: SystemParams, z: Sym, s1: Sym, s2: Sym) -> tuple[Sym, Sym]:
    """``b_i`` of companion eq. (8) for given ``s_i = n_i . u_i``."""
    m = params.m
    n, omega = z[Z.n], z[Z.omega]
    n1, n2 = cable_directions(params, z)
    rv1, rv2 = relative_velocities(params, z)
    w2 = sqnorm(omega)
    b1 = (m / params.m1) * s1 + (m / params.l1) * sqnorm(rv1) + m * params.d1 * dot(n1, n) * w2
    b2 = (m / params.m2) * s2 + (m / params.l2) * sqnorm(rv2) + m * params.d2 * dot(n2, n) * w2
    return b1, b2


def tensions(
    params: SystemParams,
    z: Sym,
    u: Sym,
    f_bar: Sym | None = None,
    taut: tuple[bool, bool] = (True, True),
) -> Sym:
    """Cable tensions ``(T1, T2) = M_T(z)^{-1} (b1, b2)``, companion eq. (8).

    ``f_bar`` (3,), an external force on the bar at its centre of mass (wind), N: it enters
    ``b_i`` as ``- n_i . f_bar`` (the constraint equations of theory §2.7).
    ``taut``: which cables hold (the slack-cable hybrid model); a slack cable carries no
    tension and drops out of the constraint equations, leaving ``M_T[j, j] T_j = b_j``.
    """
    n1, n2 = cable_directions(params, z)
    b1, b2 = tension_rhs(params, z, dot(n1, pair(u)[0]), dot(n2, pair(u)[1]))
    if f_bar is not None:
        b1, b2 = b1 - dot(n1, f_bar), b2 - dot(n2, f_bar)
    M = tension_matrix(params, z)
    if taut == (True, True):
        T1, T2 = solve2(M, b1, b2)
    else:
        T1 = b1 / M[0, 0] if taut[0] else 0.0 * b1
        T2 = b2 / M[1, 1] if taut[1] else 0.0 * b2
    return ca.vertcat(T1, T2)


def vector_field(
    params: SystemParams,
    z: Sym,
    u: Sym,
    f_bar: Sym | None = None,
    taut: tuple[bool, bool] = (True, True),
) -> Sym:
    """``Z(z, u)``, companion eq. (6) (theory §2.5); ``f_bar``: external force on the bar, N.

    ``taut``: which cables hold; with a slack cable its vehicle and the bar fly freely of it.
    """
    m, J, g = params.m, params.J, params.g
    n, omega = z[Z.n], z[Z.omega]
    n1, n2 = cable_directions(params, z)
    T = tensions(params, z, u, f_bar, taut)
    T1, T2 = T[0], T[1]
    v_dot = (T1 * n1 + T2 * n2) / m - g * E3
    if f_bar is not None:
        v_dot = v_dot + f_bar / m
    omega_dot = (params.d1 * T1 * cross(n, n1) + params.d2 * T2 * cross(n, n2)) / J
    v1_dot = (pair(u)[0] - T1 * n1) / params.m1 - g * E3
    v2_dot = (pair(u)[1] - T2 * n2) / params.m2 - g * E3
    return ca.vertcat(z[Z.v], cross(omega, n), z[Z.v1], z[Z.v2], v_dot, omega_dot, v1_dot, v2_dot)


def vector_field_underactuated(params: SystemParams, zbar: Sym, U: Sym, omega_r: Sym) -> Sym:
    """``Zbar(zbar; U, omega_r)``, companion eq. (44) (theory §2.5); ``omega_r`` stacked (6,)."""
    r1, r2 = zbar[ZBAR.r1], zbar[ZBAR.r2]
    u = ca.vertcat(U[0] * r1, U[1] * r2)
    return ca.vertcat(
        vector_field(params, zbar[ZBAR.z], u),
        cross(pair(omega_r)[0], r1),
        cross(pair(omega_r)[1], r2),
    )


def constraint_residual(params: SystemParams, z: Sym) -> Sym:
    """Manifold residual (theory §2.3), in natural units: 1, m, rad/s, m/s; (+1, +1) for zbar."""
    n, omega = z[Z.n], z[Z.omega]
    a1, a2 = cable_offsets(params, z)
    b1, b2 = relative_velocities(params, z)
    parts = [
        norm(n) - 1.0,
        norm(a1) - params.l1,
        norm(a2) - params.l2,
        dot(n, omega),
        dot(b1, a1) / params.l1,
        dot(b2, a2) / params.l2,
    ]
    if z.shape[0] == ZBAR_SIZE:
        parts += [norm(z[ZBAR.r1]) - 1.0, norm(z[ZBAR.r2]) - 1.0]
    return ca.vertcat(*parts)


def constraint_scales(params: SystemParams, z: Sym) -> Sym:
    """The scale of each residual entry: lengths for lengths, speeds for speeds.

    ``|omega| + sqrt(g/l)`` and ``|v_i - v - d_i omega x n| + sqrt(g l_i)``: the rate and speed
    in the state, with the cables' pendulum rate and speed as a floor (a state at rest has
    no speed to be relative to).
    """
    b1, b2 = relative_velocities(params, z)
    l_mean = 0.5 * (params.l1 + params.l2)
    parts = [
        ca.DM(1.0),
        ca.DM(params.l1),
        ca.DM(params.l2),
        norm(z[Z.omega]) + np.sqrt(params.g / l_mean),
        norm(b1) + np.sqrt(params.g * params.l1),
        norm(b2) + np.sqrt(params.g * params.l2),
    ]
    if z.shape[0] == ZBAR_SIZE:
        parts += [ca.DM(1.0), ca.DM(1.0)]
    return ca.vertcat(*parts)


def project(params: SystemParams, z: Sym) -> Sym:
    """Projection onto the manifold, theory §2.3 (``p, v`` unchanged)."""
    p, v, omega_raw = z[Z.p], z[Z.v], z[Z.omega]
    nh = nrm(z[Z.n])
    w_x_n = cross(omega_raw, nh)
    out = [p, nh]
    velocities = []
    for d, l_i, pi, vi in (
        (params.d1, params.l1, z[Z.p1], z[Z.v1]),
        (params.d2, params.l2, z[Z.p2], z[Z.v2]),
    ):
        a = pi - p - d * nh
        na = norm(a)
        e = a / na
        out.append(p + d * nh + l_i * e)
        b = vi - v - d * w_x_n
        velocities.append(v + d * w_x_n + l_i * proj(e, b) / na)
    out += [v, proj(nh, omega_raw), *velocities]
    if z.shape[0] == ZBAR_SIZE:
        out += [nrm(z[ZBAR.r1]), nrm(z[ZBAR.r2])]
    return ca.vertcat(*out)


def momentum(params: SystemParams, z: Sym) -> Sym:
    return params.m * z[Z.v] + params.m1 * z[Z.v1] + params.m2 * z[Z.v2]


def angular_momentum(params: SystemParams, z: Sym) -> Sym:
    return (
        params.m * cross(z[Z.p], z[Z.v])
        + params.J * z[Z.omega]
        + params.m1 * cross(z[Z.p1], z[Z.v1])
        + params.m2 * cross(z[Z.p2], z[Z.v2])
    )


def energy(params: SystemParams, z: Sym) -> Sym:
    kinetic = 0.5 * (
        params.m * sqnorm(z[Z.v])
        + params.J * sqnorm(z[Z.omega])
        + params.m1 * sqnorm(z[Z.v1])
        + params.m2 * sqnorm(z[Z.v2])
    )
    heights = params.m * z[Z.p][2] + params.m1 * z[Z.p1][2] + params.m2 * z[Z.p2][2]
    return kinetic + params.g * heights


def cable_directions_flat(params: SystemParams, z: Sym) -> Sym:
    """``(n1, n2)`` stacked (6,)."""
    return ca.vertcat(*cable_directions(params, z))


def cable_angular_velocities_flat(params: SystemParams, z: Sym) -> Sym:
    """``(omega1, omega2)`` stacked (6,)."""
    return ca.vertcat(*cable_angular_velocities(params, z))


# --- rigid vehicles (theory §9.1) ----------------------------------------------------------


def rotation(x: Sym, i: int) -> Sym:
    """``R_i`` as a 3x3 CasADi matrix from its row-major block of the 48-state ``x``."""
    return from_row_major(x[XR.R[i]])


def thrust_direction(x: Sym, i: int) -> Sym:
    """``r_i = R_i e3``: the third column of ``R_i``."""
    return rotation(x, i)[:, 2]


def heading_axis(x: Sym, i: int) -> Sym:
    """``b_i = R_i e1``: the first column of ``R_i``."""
    return rotation(x, i)[:, 0]


def world_rate(x: Sym, i: int) -> Sym:
    """``varpi_i = R_i Omega_i``, rad/s."""
    return ca.mtimes(rotation(x, i), x[XR.Omega[i]])


def zbar_of(x: Sym) -> Sym:
    """``zbar = (z, r_1, r_2)`` (30,), the step-4 state seen by the rigid vehicles."""
    return ca.vertcat(x[XR.z], thrust_direction(x, 0), thrust_direction(x, 1))


def rotation_from_thrust(r: Sym, c: Sym) -> Sym:
    """``R = [h, r x h, r]`` with ``h = nrm(Pi(r) c)``: thrust along ``r``, heading toward ``c``.

    Theory §9.2: ``h`` is the desired heading axis for the horizontal direction ``c``.
    """
    h = nrm(proj(r, c))
    return ca.horzcat(h, cross(r, h), r)


def euler_rate(J: NDArray[np.float64], Omega: Sym, tau: Sym, J_inv: Any = None) -> Sym:
    """``Omega' = J^-1 (tau - Omega x J Omega)``, Euler's equations in the body frame; ``J``
    and ``J_inv`` may be CasADi symbols (a graph with the numbers as an input)."""
    Jd = J if isinstance(J, ca.SX) else ca.DM(J)
    Ji = J_inv if isinstance(J_inv, ca.SX) else ca.DM(np.linalg.inv(J) if J_inv is None else J_inv)
    return ca.mtimes(Ji, tau - cross(Omega, ca.mtimes(Jd, Omega)))


def vector_field_rigid(
    params: SystemParams, vehicles: VehicleParams, x: Sym, U: Sym, tau: Sym
) -> Sym:
    """``x'`` of the rigid vehicles, theory §9.1; ``tau`` stacked (6,), body frame, N m."""
    z = x[XR.z]
    r1, r2 = thrust_direction(x, 0), thrust_direction(x, 1)
    z_dot = vector_field(params, z, ca.vertcat(U[0] * r1, U[1] * r2))
    R_dots, Omega_dots = [], []
    taus = pair(tau)
    for i in range(2):
        Om = x[XR.Omega[i]]
        R_dots.append(row_major(ca.mtimes(rotation(x, i), skew(Om))))
        Omega_dots.append(euler_rate(vehicles.J_array(i), Om, taus[i], vehicles.J_inverse(i)))
    return ca.vertcat(z_dot, *R_dots, *Omega_dots)
