"""The model of theory §2: tangency, conservation laws, tensions, projection, input checks.

Tolerances. The model's quantities are O(1)-O(1e3) in SI units and every formula is a short
chain of products, so a correct implementation agrees with an exact identity to a few hundred
ulps of the magnitudes involved. Comparisons are therefore ``atol = TOL * scale`` with
``scale = 1 + max |entry|`` of the terms that enter (see ``conftest.scale_of``) and ``TOL =
1e-9``: six or more orders of magnitude above rounding, and at least six below the size of
any sign or factor error (which changes results by O(scale)). Finite differences get a looser
tolerance, justified where they are used.
"""

from __future__ import annotations

import functools
import re

import casadi as ca
import numpy as np
import pytest
from conftest import (
    E3,
    any_params,
    cached_by_params,
    flat_arrays,
    forces,
    numeric,
    scale_of,
    system_params,
    systems,
    unit_vectors,
    vectors,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

import tetherbar as tb
from tetherbar.state import ZBAR, Z, pair

TOL = 1e-9


def cable_dirs(params: tb.SystemParams, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``n_i`` written out in the test, from the layout of theory §2.2."""
    p, n = z[Z.p], z[Z.n]
    return (z[Z.p1] - p - params.d1 * n) / params.l1, (z[Z.p2] - p - params.d2 * n) / params.l2


# --- symbolic builders (memoised per parameters) ---------------------------------------------


@cached_by_params
def residual_rate(params: tb.SystemParams) -> ca.Function:
    """``(z, u) -> d/dt constraint_residual(z)`` along ``Z(z, u)``, by ``jtimes``."""
    z, u = ca.SX.sym("z", 24), ca.SX.sym("u", 6)
    res = tb.model.constraint_residual(params, z)
    rate = ca.jtimes(res, z, tb.model.vector_field(params, z, u))
    return ca.Function("rate", [z, u], [rate])


@cached_by_params
def invariant_rates(params: tb.SystemParams) -> ca.Function:
    """``(z, u) -> (P', H', E')`` along ``Z(z, u)``, by ``jtimes`` of the package's P, H, E."""
    z, u = ca.SX.sym("z", 24), ca.SX.sym("u", 6)
    Zs = tb.model.vector_field(params, z, u)
    outs = [
        ca.jtimes(f(params, z), z, Zs)
        for f in (tb.model.momentum, tb.model.angular_momentum, tb.model.energy)
    ]
    return ca.Function("rates", [z, u], outs)


# --- tangency ----------------------------------------------------------------------------------


@given(systems(), forces())
def test_vector_field_tangent_to_manifold_jtimes(case, u) -> None:
    check_tangent_jtimes(case, u)


@settings(max_examples=25)
@given(systems(params=system_params()), forces())
def test_vector_field_tangent_to_manifold_jtimes_random_params(case, u) -> None:
    check_tangent_jtimes(case, u)


def check_tangent_jtimes(case, u) -> None:
    params, z = case
    rate = numeric(residual_rate(params), z, u)
    Zv = tb.model.vector_field(params, z, u)
    # each residual's rate is a sum of products of O(1) geometry with entries of Z
    assert_allclose(rate, 0.0, atol=TOL * scale_of(Zv))


@given(systems(), forces())
def test_vector_field_tangent_to_manifold_finite_difference(case, u) -> None:
    params, z = case
    Zv = tb.model.vector_field(params, z, u)
    s = scale_of(Zv)
    # central difference along Z with step h/s, h = 1e-5: the truncation error is
    # O((h/s)^2 |r'''|) with |r'''| ~ s^3, i.e. ~1e-10 s; rounding is ~eps l_i / (h/s) ~ 1e-11 s.
    # 1e-6 s is far above both and far below the O(s) rate a wrong tension would give.
    h = 1e-5 / s
    r_plus = tb.model.constraint_residual(params, z + h * Zv)
    r_minus = tb.model.constraint_residual(params, z - h * Zv)
    assert_allclose((r_plus - r_minus) / (2 * h), 0.0, atol=1e-6 * s)


def test_non_tangent_direction_is_detected() -> None:
    """The tangency check can fail: a vector field with a wrong tension is not tangent."""
    params = tb.SystemParams.paper()
    z = tb.transforms.admissible_state(
        params, [0, 0, 1], [1, 0, 0], [0.6, 0, 0.8], [0, 0.6, 0.8], omega=[0, 1, 0]
    )
    u = tb.transforms.hover_forces(params)
    Zv = tb.model.vector_field(params, z, u).copy()
    n1, _ = cable_dirs(params, z)
    Zv[Z.v1] += 0.1 * n1  # v1' off by 0.1 m/s^2 along the cable
    zs = ca.SX.sym("z", 24)
    J = ca.Function("J", [zs], [ca.jacobian(tb.model.constraint_residual(params, zs), zs)])
    rate = np.asarray(J(z)) @ Zv
    assert abs(rate[4]) == pytest.approx(0.1, rel=1e-9)


# --- conservation laws (theory §2.6) -----------------------------------------------------------


def expected_rates(params: tb.SystemParams, z: np.ndarray, u: np.ndarray):
    """``P', H', E'`` by the right-hand sides of theory §2.6: external forces only."""
    p, p1, p2, v1, v2 = z[Z.p], z[Z.p1], z[Z.p2], z[Z.v1], z[Z.v2]
    u1, u2 = pair(u)
    g, m, m1, m2 = params.g, params.m, params.m1, params.m2
    P_dot = u1 + u2 - (m + m1 + m2) * g * E3
    H_dot = np.cross(p1, u1) + np.cross(p2, u2) - g * np.cross(m * p + m1 * p1 + m2 * p2, E3)
    E_dot = np.array([u1 @ v1 + u2 @ v2])
    return P_dot, H_dot, E_dot


@given(systems(), forces())
def test_momentum_identities_jtimes(case, u) -> None:
    params, z = case
    got = numeric(invariant_rates(params), z, u)
    want = expected_rates(params, z, u)
    Zv = tb.model.vector_field(params, z, u)
    # H' and E' are sums of (position or velocity) x (mass x acceleration): relative to that
    atol = TOL * scale_of(z) * scale_of(Zv) * scale_of([params.m, params.m1, params.m2, params.J])
    for name, a, b in zip(("P'", "H'", "E'"), got, want, strict=True):
        assert_allclose(a, b, rtol=TOL, atol=atol, err_msg=name)


@given(systems(), forces())
def test_momentum_identities_direct(case, u) -> None:
    """The same laws with P, H, E and their rates written out in the test from Z's entries."""
    params, z = case
    m, J, m1, m2, g = params.m, params.J, params.m1, params.m2, params.g
    p, p1, p2, v, w, v1, v2 = (z[k : k + 3] for k in (0, 6, 9, 12, 15, 18, 21))
    # the package's invariants against the definitions of theory §2.6
    P = m * v + m1 * v1 + m2 * v2
    H = m * np.cross(p, v) + J * w + m1 * np.cross(p1, v1) + m2 * np.cross(p2, v2)
    E = 0.5 * (m * v @ v + J * w @ w + m1 * v1 @ v1 + m2 * v2 @ v2) + g * (
        m * p[2] + m1 * p1[2] + m2 * p2[2]
    )
    assert_allclose(tb.model.momentum(params, z), P, rtol=1e-13, atol=1e-13 * scale_of(P))
    assert_allclose(tb.model.angular_momentum(params, z), H, rtol=1e-13, atol=1e-13 * scale_of(H))
    assert_allclose(tb.model.energy(params, z), [E], rtol=1e-13, atol=1e-13 * scale_of(E))
    # their rates by the product rule, with the accelerations from Z
    Zv = tb.model.vector_field(params, z, u)
    a, wd, a1, a2 = Zv[Z.v], Zv[Z.omega], Zv[Z.v1], Zv[Z.v2]
    P_dot = m * a + m1 * a1 + m2 * a2
    H_dot = m * np.cross(p, a) + J * wd + m1 * np.cross(p1, a1) + m2 * np.cross(p2, a2)
    E_dot = (
        m * v @ a
        + J * w @ wd
        + m1 * v1 @ a1
        + m2 * v2 @ a2
        + g * (m * v[2] + m1 * v1[2] + m2 * v2[2])
    )
    want = expected_rates(params, z, u)
    atol = TOL * scale_of(z) * scale_of(Zv) * scale_of([m, m1, m2, J])
    assert_allclose(P_dot, want[0], rtol=TOL, atol=atol, err_msg="P'")
    assert_allclose(H_dot, want[1], rtol=TOL, atol=atol, err_msg="H'")
    assert_allclose([E_dot], want[2], rtol=TOL, atol=atol, err_msg="E'")


# --- tensions and accelerations against constrained Lagrangian mechanics ----------------------


def lagrange_solution(params: tb.SystemParams, z: np.ndarray, u: np.ndarray):
    """Accelerations and tensions from the constrained Euler-Lagrange equations, independently.

    Generalised coordinates ``q = (p, n, p1, p2)`` in R^12 with the mass matrix
    ``diag(m I, J I, m1 I, m2 I)`` (a thin bar's kinetic energy is ``m|v|^2/2 + J|n'|^2/2``)
    and the holonomic constraints ``phi_0 = (|n|^2 - 1)/2``, ``phi_i = (|p_i - p - d_i n|^2 -
    l_i^2)/2``. With ``G = d phi/dq``: ``M q'' + G^T lam = F`` and ``G q'' = -G' q'`` (the
    twice-differentiated constraints). The force of cable ``i`` on vehicle ``i`` is ``-lam_i
    (p_i - p - d_i n) = -lam_i l_i n_i``, so ``T_i = lam_i l_i``; ``omega' = n x n''``.
    """
    m, J, m1, m2, g = params.m, params.J, params.m1, params.m2, params.g
    p, n, p1, p2, v, w, v1, v2 = (z[k : k + 3] for k in range(0, 24, 3))
    n_dot = np.cross(w, n)
    mass = np.diag(np.repeat([m, J, m1, m2], 3))
    F = np.concatenate(
        [-m * g * E3, np.zeros(3), pair(u)[0] - m1 * g * E3, pair(u)[1] - m2 * g * E3]
    )
    G = np.zeros((3, 12))
    c = np.zeros(3)
    G[0, 3:6] = n
    c[0] = n_dot @ n_dot
    for row, d, pi, vi, cols in (
        (1, params.d1, p1, v1, slice(6, 9)),
        (2, params.d2, p2, v2, slice(9, 12)),
    ):
        a = pi - p - d * n
        a_dot = vi - v - d * n_dot
        G[row, 0:3] = -a
        G[row, 3:6] = -d * a
        G[row, cols] = a
        c[row] = a_dot @ a_dot
    K = np.block([[mass, G.T], [G, np.zeros((3, 3))]])
    sol = np.linalg.solve(K, np.concatenate([F, -c]))
    q_dd, lam = sol[:12], sol[12:]
    tensions = lam[1:] * np.array([params.l1, params.l2])
    omega_dot = np.cross(n, q_dd[3:6])
    field = np.concatenate([v, n_dot, v1, v2, q_dd[0:3], omega_dot, q_dd[6:9], q_dd[9:12]])
    return tensions, field


@given(systems(), forces())
def test_tensions_match_lagrange_multipliers(case, u) -> None:
    check_lagrange(case, u)


@settings(max_examples=25)
@given(systems(params=system_params()), forces())
def test_tensions_match_lagrange_multipliers_random_params(case, u) -> None:
    check_lagrange(case, u)


def check_lagrange(case, u) -> None:
    params, z = case
    T_ref, Z_ref = lagrange_solution(params, z, u)
    T = tb.model.tensions(params, z, u)
    Zv = tb.model.vector_field(params, z, u)
    assert T.shape == (2,) and Zv.shape == (24,)
    # a 15x15 solve with entries within a few decades of each other: the error is ~1e-13 of
    # the largest term; TOL relative to that scale
    assert_allclose(T, T_ref, rtol=TOL, atol=TOL * scale_of(T_ref, u))
    assert_allclose(Zv, Z_ref, rtol=TOL, atol=TOL * scale_of(Z_ref, u))


def test_lagrange_reference_is_sane() -> None:
    """The reference itself: a bar hanging at rest from vertical cables, the lever rule."""
    params = tb.SystemParams.paper()
    z = tb.transforms.hover_state(params)
    mg = params.m * params.g
    T, field = lagrange_solution(params, z, np.array([0, 0, 20.0, 0, 0, 20.0]))
    # pulling both vehicles with 20 N: the vehicles and bar accelerate, cables taut
    assert np.all(T > 0)
    T, field = lagrange_solution(params, z, tb.transforms.hover_forces(params))
    assert_allclose(T, [mg * 0.55, mg * 0.45], rtol=1e-12)
    assert_allclose(field, 0.0, atol=1e-12)


@given(systems(), forces(), vectors(10.0), vectors(10.0))
def test_tensions_depend_on_u_only_through_cable_components(case, u, w1, w2) -> None:
    params, z = case
    n1, n2 = cable_dirs(params, z)
    u_perp = np.concatenate([np.cross(n1, w1), np.cross(n2, w2)])  # orthogonal to n_i
    T = tb.model.tensions(params, z, u)
    assert_allclose(
        tb.model.tensions(params, z, u + u_perp), T, rtol=TOL, atol=TOL * scale_of(T, u, u_perp)
    )


@given(systems())
def test_tension_matrix_symmetric_positive_definite(case) -> None:
    params, z = case
    M = tb.model.tension_matrix(params, z).reshape(2, 2)
    assert_allclose(M, M.T, rtol=0, atol=1e-14 * scale_of(M))
    # M_T = diag(m/m_i) + Gram-type terms: the smallest eigenvalue is >= min(m/m_i)>0, up to
    # rounding
    lo = min(params.m / params.m1, params.m / params.m2)
    assert np.linalg.eigvalsh(M).min() >= lo * (1 - 1e-9)


def test_tension_matrix_paper_hover_value() -> None:
    """``M_T`` written out for the hover state: ``c = 1``, ``a_i = e1 x e3 = -e2``."""
    p = tb.SystemParams.paper()
    m, J, d1, d2 = p.m, p.J, p.d1, p.d2
    want = np.array(
        [
            [m / p.m1 + 1 + m * d1 * d1 / J, 1 + m * d1 * d2 / J],
            [1 + m * d1 * d2 / J, m / p.m2 + 1 + m * d2 * d2 / J],
        ]
    )
    got = tb.model.tension_matrix(p, tb.transforms.hover_state(p)).reshape(2, 2)
    assert_allclose(got, want, rtol=1e-14)


@pytest.mark.parametrize("which", [1, 2])
def test_attachment_at_centre_of_mass(which: int) -> None:
    """``d_i = 0`` is a valid system (SystemParams allows it): everything must stay finite."""
    params = tb.SystemParams.paper().replace(**{f"d{which}": 0.0})
    z = tb.transforms.admissible_state(
        params, [0, 0, 1], [0.6, 0, 0.8], [0, 0.6, 0.8], [0.8, 0, 0.6], omega=[0, 1, 0]
    )
    u = np.array([1.0, 2.0, 15.0, -1.0, 0.5, 18.0])
    T_ref, Z_ref = lagrange_solution(params, z, u)
    assert_allclose(tb.model.tensions(params, z, u), T_ref, rtol=TOL)
    assert_allclose(tb.model.vector_field(params, z, u), Z_ref, rtol=TOL, atol=TOL)


# --- the underactuated field ------------------------------------------------------------------


@given(
    systems(with_r=True), st.tuples(st.floats(0, 40), st.floats(0, 40)), vectors(5.0), vectors(5.0)
)
def test_vector_field_underactuated(case, U, w1, w2) -> None:
    params, zbar = case
    U = np.array(U)
    z, r1, r2 = zbar[ZBAR.z], zbar[ZBAR.r1], zbar[ZBAR.r2]
    want = np.concatenate(
        [
            tb.model.vector_field(params, z, np.concatenate([U[0] * r1, U[1] * r2])),
            np.cross(w1, r1),
            np.cross(w2, r2),
        ]
    )
    # the same arithmetic in two orders: agreement to rounding
    for omega_r in (np.stack([w1, w2]), np.concatenate([w1, w2])):
        got = tb.model.vector_field_underactuated(params, zbar, U, omega_r)
        assert got.shape == (30,)
        assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale_of(want))


# --- constraint residual and projection -------------------------------------------------------


@given(systems())
def test_residual_zero_on_admissible_z(case) -> None:
    params, z = case
    res = tb.model.constraint_residual(params, z)
    assert res.shape == (6,)
    # admissible_state builds z from unit vectors exactly: rounding of O(scale) numbers
    assert_allclose(res, 0.0, atol=1e-13 * scale_of(z))


@given(systems(with_r=True))
def test_residual_zero_on_admissible_zbar(case) -> None:
    params, zbar = case
    res = tb.model.constraint_residual(params, zbar)
    assert res.shape == (8,)
    assert_allclose(res, 0.0, atol=1e-13 * scale_of(zbar))


def _perturb(params, zbar, kind, delta):
    """Perturb one constraint of an admissible ``zbar``; return (state, index, expected)."""
    z = zbar.copy()
    n1, _ = cable_dirs(params, z)
    if kind == "n_length":
        z[Z.n] *= 1 + delta
        return z, 0, delta
    if kind == "cable1_length":
        z[Z.p1] += delta * n1
        return z, 1, delta
    if kind == "spin":
        z[Z.omega] += delta * z[Z.n]
        return z, 3, delta
    if kind == "cable1_rate":
        z[Z.v1] += delta * n1
        return z, 4, delta
    if kind == "r1_length":
        z[ZBAR.r1] *= 1 + delta
        return z, 6, delta
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["n_length", "cable1_length", "spin", "cable1_rate", "r1_length"])
@given(case=systems(with_r=True), delta=st.sampled_from([1e-6, -1e-3, 0.1]))
def test_residual_detects_perturbation(kind, case, delta) -> None:
    params, zbar = case
    z, index, expected = _perturb(params, zbar, kind, delta)
    res = tb.model.constraint_residual(params, z)
    # each perturbation moves its constraint by exactly delta (e.g. |l1 n1 + delta n1| - l1)
    assert res[index] == pytest.approx(expected, rel=1e-6, abs=1e-12 * scale_of(zbar))


@st.composite
def perturbed(draw, with_r: bool):
    params, z = draw(systems(with_r=with_r))
    size = draw(st.sampled_from([1e-6, 1e-3, 0.05]))
    noise = draw(flat_arrays(z.size, 1.0))
    return params, z, z + size * noise


@pytest.mark.parametrize("with_r", [False, True], ids=["z24", "zbar30"])
@given(data=st.data())
def test_project(with_r, data) -> None:
    params, z, w = data.draw(perturbed(with_r))
    # admissible states are fixed points (up to rounding)
    assert_allclose(tb.model.project(params, z), z, rtol=0, atol=1e-13 * scale_of(z))
    pw = tb.model.project(params, w)
    assert pw.shape == w.shape
    # p and v are copied, not recomputed
    assert np.array_equal(pw[Z.p], w[Z.p]) and np.array_equal(pw[Z.v], w[Z.v])
    # the projection lands on the manifold ...
    res = tb.model.constraint_residual(params, pw)
    assert res.shape == ((8,) if with_r else (6,))
    assert_allclose(res, 0.0, atol=1e-12 * scale_of(pw))
    # ... and is idempotent
    assert_allclose(tb.model.project(params, pw), pw, rtol=0, atol=1e-12 * scale_of(pw))
    # it moves a perturbed state by no more than a multiple of the perturbation
    # (plus rounding, for a zero perturbation)
    assert np.max(np.abs(pw - w)) <= (50 * np.max(np.abs(w - z)) + 1e-13) * scale_of(z)


def test_project_formula_example() -> None:
    """A hand-computed projection (theory §2.3): n scaled by 2, vehicle 1 displaced along e1."""
    p = tb.SystemParams.paper()
    z = tb.transforms.hover_state(p)
    w = z.copy()
    w[Z.n] = [2.0, 0.0, 0.0]  # nh = e1: the attachment points do not move
    w[Z.p1] += [0.3, 0.0, 0.0]  # a1 = (0.3, 0, 0.5): p1 <- d1 e1 + l1 a1/|a1|
    w[Z.omega] = [0.0, 0.0, 1.0]  # omega along e3 (already orthogonal to e1): kept
    pw = tb.model.project(p, w)
    a1 = np.array([0.3, 0.0, 0.5])
    assert_allclose(pw[Z.n], [1, 0, 0], atol=1e-15)
    assert_allclose(
        pw[Z.p1], p.d1 * np.array([1, 0, 0]) + p.l1 * a1 / np.linalg.norm(a1), atol=1e-15
    )
    assert_allclose(pw[Z.omega], [0, 0, 1], atol=1e-15)
    # b1 = v1 - v - d1 omega x nh = -d1 e2, orthogonal to a1: v1 <- d1 e2 ... + l1 (-d1 e2)/|a1|
    e = a1 / np.linalg.norm(a1)
    b1 = -p.d1 * np.array([0.0, 1.0, 0.0])
    want_v1 = p.d1 * np.array([0.0, 1.0, 0.0]) + p.l1 * (b1 - e * (e @ b1)) / np.linalg.norm(a1)
    assert_allclose(pw[Z.v1], want_v1, atol=1e-15)


# --- cable directions and rates ---------------------------------------------------------------


@given(st.data())
def test_cable_directions_and_rates_recovered(data) -> None:
    params = data.draw(any_params)
    n, n1, n2 = (data.draw(unit_vectors()) for _ in range(3))
    w1, w2 = data.draw(vectors(3.0)), data.draw(vectors(3.0))
    z = tb.transforms.admissible_state(params, [0, 0, 0], n, n1, n2, omega1=w1, omega2=w2)
    assert_allclose(tb.model.cable_directions(params, z), np.concatenate([n1, n2]), atol=1e-14)
    perp = np.concatenate([w1 - n1 * (n1 @ w1), w2 - n2 * (n2 @ w2)])
    assert_allclose(tb.model.cable_angular_velocities(params, z), perp, atol=1e-13 * scale_of(perp))


# --- hover ------------------------------------------------------------------------------------


@given(any_params, vectors(5.0))
def test_hover_equilibrium(params, position) -> None:
    z = tb.transforms.hover_state(params, position)
    u = tb.transforms.hover_forces(params)
    mg = params.m * params.g
    T = tb.model.tensions(params, z, u)
    want_T = mg * np.array([-params.d2, params.d1]) / (params.d1 - params.d2)
    assert_allclose(T, want_T, rtol=TOL, atol=TOL * scale_of(want_T, u))
    assert_allclose(tb.model.vector_field(params, z, u), 0.0, atol=TOL * scale_of(u, z))


# --- bad input --------------------------------------------------------------------------------

P = tb.SystemParams.paper()
Z0 = tb.transforms.hover_state(P)
U0 = tb.transforms.hover_forces(P)
ZB0 = np.concatenate([Z0, [0, 0, 1, 0, 0, 1]])
W0 = np.zeros((2, 3))


def _nan_at(a, k=0):
    a = np.array(a, dtype=float)
    a.flat[k] = np.nan
    return a


def _inf_at(a, k=0):
    a = np.array(a, dtype=float)
    a.flat[k] = -np.inf
    return a


BAD_SHAPES = [
    ("tensions z", lambda: tb.model.tensions(P, Z0[:23], U0), "z must have shape (24,)"),
    ("tensions zbar", lambda: tb.model.tensions(P, ZB0, U0), "z must have shape (24,)"),
    ("tensions 2d", lambda: tb.model.tensions(P, Z0[None, :], U0), "z must have shape (24,)"),
    ("tensions u", lambda: tb.model.tensions(P, Z0, U0[:5]), "u must have shape (6,)"),
    (
        "tensions u 2x3",
        lambda: tb.model.tensions(P, Z0, U0.reshape(2, 3)),
        "u must have shape (6,)",
    ),
    ("field z", lambda: tb.model.vector_field(P, np.zeros(25), U0), "z must have shape (24,)"),
    ("field u", lambda: tb.model.vector_field(P, Z0, np.zeros(3)), "u must have shape (6,)"),
    (
        "under zbar",
        lambda: tb.model.vector_field_underactuated(P, Z0, [1, 1], W0),
        "zbar must have shape (30,)",
    ),
    (
        "under U",
        lambda: tb.model.vector_field_underactuated(P, ZB0, [1, 1, 1], W0),
        "U must have shape (2,)",
    ),
    (
        "under omega_r",
        lambda: tb.model.vector_field_underactuated(P, ZB0, [1, 1], np.zeros((3, 3))),
        "omega_r must have shape (2, 3) or (6,)",
    ),
    (
        "residual",
        lambda: tb.model.constraint_residual(P, np.zeros(27)),
        "z_or_zbar must have shape (24,) or (30,)",
    ),
    (
        "project",
        lambda: tb.model.project(P, np.zeros(6)),
        "z_or_zbar must have shape (24,) or (30,)",
    ),
    (
        "directions",
        lambda: tb.model.cable_directions(P, np.zeros(12)),
        "z must have shape (24,) or (30,)",
    ),
    (
        "rates",
        lambda: tb.model.cable_angular_velocities(P, 1.0),
        "z must have shape (24,) or (30,)",
    ),
    ("matrix", lambda: tb.model.tension_matrix(P, []), "z must have shape (24,) or (30,)"),
    ("momentum", lambda: tb.model.momentum(P, np.zeros(3)), "z must have shape (24,) or (30,)"),
    (
        "ang mom",
        lambda: tb.model.angular_momentum(P, np.zeros(31)),
        "z must have shape (24,) or (30,)",
    ),
    ("energy", lambda: tb.model.energy(P, np.zeros((24, 1))), "z must have shape (24,) or (30,)"),
]


@pytest.mark.parametrize("call, msg", [c[1:] for c in BAD_SHAPES], ids=[c[0] for c in BAD_SHAPES])
def test_bad_shape_raises(call, msg) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(msg)):
        call()


BAD_VALUES = [
    ("tensions z", lambda: tb.model.tensions(P, _nan_at(Z0, 5), U0), "z must be finite", 5),
    ("tensions u", lambda: tb.model.tensions(P, Z0, _nan_at(U0, 2)), "u must be finite", 2),
    ("field z inf", lambda: tb.model.vector_field(P, _inf_at(Z0, 0), U0), "z must be finite", 0),
    ("field u", lambda: tb.model.vector_field(P, Z0, _nan_at(U0, 4)), "u must be finite", 4),
    (
        "under zbar",
        lambda: tb.model.vector_field_underactuated(P, _nan_at(ZB0, 29), [1, 1], W0),
        "zbar must be finite",
        29,
    ),
    (
        "under U",
        lambda: tb.model.vector_field_underactuated(P, ZB0, [1, np.nan], W0),
        "U must be finite",
        1,
    ),
    (
        "under omega_r",
        lambda: tb.model.vector_field_underactuated(P, ZB0, [1, 1], _nan_at(W0, 3)),
        "omega_r must be finite",
        3,
    ),
    (
        "residual",
        lambda: tb.model.constraint_residual(P, _nan_at(Z0, 7)),
        "z_or_zbar must be finite",
        7,
    ),
    ("project", lambda: tb.model.project(P, _nan_at(ZB0, 0)), "z_or_zbar must be finite", 0),
    ("energy", lambda: tb.model.energy(P, _nan_at(Z0, 23)), "z must be finite", 23),
]


@pytest.mark.parametrize(
    "call, msg, index", [c[1:] for c in BAD_VALUES], ids=[c[0] for c in BAD_VALUES]
)
def test_non_finite_raises(call, msg, index) -> None:
    with pytest.raises(ValueError, match=f"^{msg}, got non-finite entries at indices \\[{index}"):
        call()


def test_non_numeric_raises() -> None:
    with pytest.raises(ValueError, match="^z must be a numeric array"):
        tb.model.vector_field(P, ["a"] * 24, U0)


# --- NumPy and CasADi give the same numbers ----------------------------------------------------

SYMBOLIC_CASES = {
    "cable_directions": (tb.model.cable_directions, (24,)),
    "cable_angular_velocities": (tb.model.cable_angular_velocities, (24,)),
    "tension_matrix": (tb.model.tension_matrix, (24,)),
    "tensions": (tb.model.tensions, (24, 6)),
    "vector_field": (tb.model.vector_field, (24, 6)),
    "vector_field_underactuated": (tb.model.vector_field_underactuated, (30, 2, 6)),
    "constraint_residual_z": (tb.model.constraint_residual, (24,)),
    "constraint_residual_zbar": (tb.model.constraint_residual, (30,)),
    "project_z": (tb.model.project, (24,)),
    "project_zbar": (tb.model.project, (30,)),
    "momentum": (tb.model.momentum, (24,)),
    "angular_momentum": (tb.model.angular_momentum, (24,)),
    "energy": (tb.model.energy, (30,)),
}


@functools.cache
def symbolic_function(name: str, sym: type, params: tb.SystemParams) -> ca.Function:
    fn, sizes = SYMBOLIC_CASES[name]
    symbols = [sym.sym(f"a{i}", k) for i, k in enumerate(sizes)]
    return ca.Function("f", symbols, [fn(params, *symbols)])


@pytest.mark.parametrize("sym", [ca.SX, ca.MX], ids=["SX", "MX"])
@pytest.mark.parametrize("name", sorted(SYMBOLIC_CASES))
@settings(max_examples=15)
@given(data=st.data())
def test_numpy_and_casadi_agree(name, sym, data) -> None:
    fn, sizes = SYMBOLIC_CASES[name]
    params = data.draw(any_params)
    # off-manifold points too: the formulas are evaluated as written everywhere
    args = [data.draw(flat_arrays(k, 3.0)).copy() for k in sizes]
    if sizes[0] in (24, 30):
        args[0][Z.n] += [5.0, 0.0, 0.0]  # keep |n|, the cable offsets and |r_i| away from 0
        args[0][Z.p1] += [0.0, 0.0, 10.0]
        args[0][Z.p2] += [0.0, 0.0, 10.0]
        if sizes[0] == 30:
            args[0][ZBAR.r1] += [0.0, 0.0, 5.0]
            args[0][ZBAR.r2] += [0.0, 0.0, 5.0]
    got = numeric(symbolic_function(name, sym, params), *args)
    want = np.asarray(fn(params, *args))
    assert want.ndim == 1
    # the same expression graph evaluated twice: equal to rounding
    assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale_of(want))


def test_tension_matrix_numpy_layout_row_major() -> None:
    z = tb.transforms.admissible_state(P, [0, 0, 0], [1, 0, 0], [0.6, 0, 0.8], [0, 0, 1])
    zs = ca.SX.sym("z", 24)
    M = np.asarray(ca.Function("M", [zs], [tb.model.tension_matrix(P, zs)])(z))
    assert M.shape == (2, 2)
    assert_allclose(tb.model.tension_matrix(P, z), M.ravel(), rtol=1e-14)


def test_omega_r_symbolic_2x3() -> None:
    zb, U, W = ca.SX.sym("zb", 30), ca.SX.sym("U", 2), ca.SX.sym("W", 2, 3)
    f = ca.Function("f", [zb, U, W], [tb.model.vector_field_underactuated(P, zb, U, W)])
    w = np.array([[0.1, 0.2, 0.3], [-0.4, 0.5, 0.6]])
    zbar = tb.transforms.admissible_state(
        P, [0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 0, 1], r=[[0, 0.6, 0.8], [0.6, 0, 0.8]]
    )
    want = tb.model.vector_field_underactuated(P, zbar, [10.0, 12.0], w)
    assert_allclose(numeric(f, zbar, [10.0, 12.0], w), want, rtol=1e-13, atol=1e-13)
