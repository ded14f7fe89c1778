"""The cascade transformations of theory §3: g3, its inverse, the input map, X3.

Tolerances: as in ``test_model.py``, exact identities are compared with ``atol = TOL * scale``,
``TOL = 1e-9`` and ``scale = 1 + max |entry|`` of the terms involved; rounding is ~1e-13 of
that scale, a wrong sign or factor is O(1) of it.
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest
from conftest import (
    any_params,
    cached_by_params,
    flat_arrays,
    numeric,
    pose,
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
from tetherbar.state import NU, X, Z, cable_rates, thrust_directions, vehicle_positions

TOL = 1e-9


def proj(x: np.ndarray, b: np.ndarray) -> np.ndarray:
    return b - x * (x @ b)


#: ``nu = (T1, T2, tau1, tau2)``: tensions of a few to tens of N (of either sign: the identities
#: are algebraic) and cable angular accelerations with components along ``n_i`` (which ``X3``
#: must drop).
nus = st.tuples(st.floats(-5.0, 40.0), st.floats(-5.0, 40.0), vectors(10.0), vectors(10.0)).map(
    lambda t: np.concatenate([[t[0], t[1]], t[2], t[3]])
)


@st.composite
def cascade_states(draw, params_strategy=any_params):
    """Admissible cascade coordinates ``x``: unit ``n, n_i``, ``omega . n = omega_i . n_i = 0``."""
    params = draw(params_strategy)
    n, n1, n2 = draw(pose())
    w, w1, w2 = draw(vectors(3.0)), draw(vectors(3.0)), draw(vectors(3.0))
    x = np.concatenate(
        [draw(vectors(3.0)), draw(vectors(2.0)), n, proj(n, w), n1, n2, proj(n1, w1), proj(n2, w2)]
    )
    return params, x


# --- g3 and its inverse ---------------------------------------------------------------------


@given(cascade_states())
def test_to_cascade_inverts_from_cascade(case) -> None:
    params, x = case
    z = tb.transforms.from_cascade(params, x)
    assert z.shape == (24,)
    assert_allclose(tb.model.constraint_residual(params, z), 0.0, atol=1e-13 * scale_of(z))
    assert_allclose(tb.transforms.to_cascade(params, z), x, rtol=0, atol=1e-13 * scale_of(x, z))


@given(systems())
def test_from_cascade_inverts_to_cascade(case) -> None:
    params, z = case
    x = tb.transforms.to_cascade(params, z)
    assert x.shape == (24,)
    assert_allclose(tb.transforms.from_cascade(params, x), z, rtol=0, atol=1e-13 * scale_of(x, z))


def test_to_cascade_layout() -> None:
    """A worked example of theory §3: the slices of x hold p, v, n, omega, n_i, omega_i."""
    params = tb.SystemParams.paper()
    n1 = np.array([0.6, 0.0, 0.8])
    z = tb.transforms.admissible_state(
        params,
        [1, 2, 3],
        [1, 0, 0],
        n1,
        [0, 0, 1],
        v=[0.1, 0.2, 0.3],
        omega=[0, 0, 0.5],
        omega1=[0, 1.5, 0],
        omega2=[0.7, 0, 0],
    )
    x = tb.transforms.to_cascade(params, z)
    want = np.concatenate(
        [
            [1, 2, 3],
            [0.1, 0.2, 0.3],
            [1, 0, 0],
            [0, 0, 0.5],
            n1,
            [0, 0, 1],
            [0, 1.5, 0],
            [0.7, 0, 0],
        ]
    )
    assert_allclose(x, want, rtol=0, atol=1e-14)
    # and the inverse puts the vehicles at p + d_i n + l_i n_i
    assert_allclose(z[Z.p1], [1 + 0.45 + 0.5 * 0.6, 2, 3 + 0.5 * 0.8], atol=1e-14)
    assert_allclose(z[Z.p2], [1 - 0.55, 2, 3 + 0.65], atol=1e-14)


# --- the input map: Dg3 Z(z, ubar(z, nu)) = X3(g3(z), nu) ----------------------------------


@cached_by_params
def cascade_identity(params: tb.SystemParams) -> ca.Function:
    """``(z, nu) -> (Dg3(z) Z(z, ubar(z, nu)), X3(g3(z), nu))`` with ``Dg3 . Z`` by ``jtimes``."""
    z, nu = ca.SX.sym("z", 24), ca.SX.sym("nu", 8)
    u = tb.transforms.input_map(params, z, nu[NU.T], nu[NU.tau])
    g3 = tb.transforms.to_cascade(params, z)
    lhs = ca.jtimes(g3, z, tb.model.vector_field(params, z, u))
    rhs = tb.transforms.cascade_vector_field(params, g3, nu)
    return ca.Function("identity", [z, nu], [lhs, rhs])


@cached_by_params
def g3_jacobian(params: tb.SystemParams) -> ca.Function:
    z = ca.SX.sym("z", 24)
    return ca.Function("Dg3", [z], [ca.jacobian(tb.transforms.to_cascade(params, z), z)])


def check_cascade_identity(params, z, nu) -> None:
    lhs, rhs = numeric(cascade_identity(params), z, nu)
    atol = TOL * scale_of(lhs, rhs, nu)
    assert_allclose(lhs, rhs, rtol=TOL, atol=atol)
    # the same through the NumPy entry points and a CasADi Jacobian matrix
    u = tb.transforms.input_map(params, z, nu[NU.T], nu[NU.tau].reshape(2, 3))
    Dg3 = np.asarray(g3_jacobian(params)(z))
    lhs_np = Dg3 @ tb.model.vector_field(params, z, u)
    rhs_np = tb.transforms.cascade_vector_field(params, tb.transforms.to_cascade(params, z), nu)
    assert_allclose(lhs_np, rhs_np, rtol=TOL, atol=atol)
    assert_allclose(rhs_np, rhs, rtol=1e-12, atol=1e-12 * scale_of(rhs))


@given(systems(), nus)
def test_input_map_gives_cascade(case, nu) -> None:
    params, z = case
    check_cascade_identity(params, z, nu)


@settings(max_examples=25)
@given(systems(params=system_params()), nus)
def test_input_map_gives_cascade_random_params(case, nu) -> None:
    params, z = case
    check_cascade_identity(params, z, nu)


@given(cascade_states(), nus)
def test_cascade_vector_field_formula(case, nu) -> None:
    """X3 against companion 25-27 written out here, with ``omega_i' = Pi(n_i) tau_i``."""
    params, x = case
    p, v, n, w, n1, n2, w1, w2 = (x[k : k + 3] for k in range(0, 24, 3))
    (T1, T2), tau1, tau2 = nu[NU.T], nu[NU.tau1], nu[NU.tau2]
    want = np.concatenate(
        [
            v,
            (T1 * n1 + T2 * n2) / params.m - params.g * np.array([0, 0, 1.0]),
            np.cross(w, n),
            np.cross(n, params.d1 * T1 * n1 + params.d2 * T2 * n2) / params.J,
            np.cross(w1, n1),
            np.cross(w2, n2),
            tau1 - n1 * (n1 @ tau1),
            tau2 - n2 * (n2 @ tau2),
        ]
    )
    got = tb.transforms.cascade_vector_field(params, x, nu)
    assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale_of(want))


@given(systems(), nus)
def test_input_map_produces_requested_tensions(case, nu) -> None:
    params, z = case
    u = tb.transforms.input_map(params, z, nu[NU.T], nu[NU.tau])
    assert u.shape == (6,)
    T = tb.model.tensions(params, z, u)
    # the requested tensions are recovered through a 2x2 solve: relative to the forces involved
    assert_allclose(T, nu[NU.T], rtol=TOL, atol=TOL * scale_of(nu[NU.T], u))


@given(systems(), nus, st.floats(-10.0, 10.0), st.floats(-10.0, 10.0))
def test_input_map_ignores_tau_along_cables(case, nu, c1, c2) -> None:
    """Only ``Pi(n_i) tau_i`` is produced: adding ``c n_i`` to ``tau_i`` changes nothing."""
    params, z = case
    n1, n2 = (
        (z[Z.p1] - z[Z.p] - params.d1 * z[Z.n]) / params.l1,
        (z[Z.p2] - z[Z.p] - params.d2 * z[Z.n]) / params.l2,
    )
    tau = nu[NU.tau] + np.concatenate([c1 * n1, c2 * n2])
    u0 = tb.transforms.input_map(params, z, nu[NU.T], nu[NU.tau])
    u1 = tb.transforms.input_map(params, z, nu[NU.T], tau)
    assert_allclose(u1, u0, rtol=TOL, atol=TOL * scale_of(u0, tau))


def test_input_map_hover() -> None:
    """At hover, asking for the lever-rule tensions and no cable acceleration gives hover_forces."""
    params = tb.SystemParams.paper()
    z = tb.transforms.hover_state(params)
    T = tb.model.tensions(params, z, tb.transforms.hover_forces(params))
    u = tb.transforms.input_map(params, z, T, np.zeros((2, 3)))
    assert_allclose(u, tb.transforms.hover_forces(params), rtol=1e-12, atol=1e-12)


# --- admissible_state and hover -------------------------------------------------------------


@given(any_params, unit_vectors(), unit_vectors(), unit_vectors(), vectors(3.0), vectors(3.0))
def test_admissible_state_removes_spin_components(params, n, n1, n2, w, w1) -> None:
    z = tb.transforms.admissible_state(
        params, [0, 0, 0], n, n1, n2, omega=w + 2.0 * n, omega1=w1 - 3.0 * n1, omega2=5.0 * n2
    )
    x = tb.transforms.to_cascade(params, z)
    assert_allclose(x[X.omega], proj(n, w), atol=1e-13 * scale_of(w))
    assert_allclose(x[X.omega1], proj(n1, w1), atol=1e-13 * scale_of(w1))
    assert_allclose(x[X.omega2], 0.0, atol=1e-13 * 5)


def test_admissible_state_zbar() -> None:
    params = tb.SystemParams.paper()
    zbar = tb.transforms.admissible_state(
        params, [0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 0, 1], r=[[0, 0, 2.0], [3.0, 0, 4.0]]
    )
    assert zbar.shape == (30,)
    assert_allclose(thrust_directions(zbar).ravel(), [0, 0, 1, 0.6, 0, 0.8], atol=1e-15)
    assert_allclose(tb.model.constraint_residual(params, zbar), 0.0, atol=1e-15)


@pytest.mark.parametrize("arg", ["n", "n1", "n2"])
@pytest.mark.parametrize("length", [0.0, 0.9, 1.0 + 1e-8, 2.0])
def test_admissible_state_rejects_non_unit(arg, length) -> None:
    params = tb.SystemParams.paper()
    kw = {"n": [1.0, 0, 0], "n1": [0, 0, 1.0], "n2": [0, 0, 1.0]}
    kw[arg] = list(np.array(kw[arg]) * length)
    with pytest.raises(ValueError, match=f"^{arg} must be a unit vector, got .* of norm"):
        tb.transforms.admissible_state(params, [0, 0, 0], kw["n"], kw["n1"], kw["n2"])


def test_admissible_state_accepts_rounding_level_norm() -> None:
    params = tb.SystemParams.paper()
    n = np.array([1.0 + 1e-12, 0.0, 0.0])  # within the documented 1e-9 of a unit vector
    tb.transforms.admissible_state(params, [0, 0, 0], n, [0, 0, 1], [0, 0, 1])


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"p": [0, 0]}, "p must have shape (3,)"),
        ({"v": [0, 0, np.nan]}, "v must be finite"),
        ({"omega": [0, np.inf, 0]}, "omega must be finite"),
        ({"omega1": np.zeros(4)}, "omega1 must have shape (3,)"),
        ({"omega2": [np.nan] * 3}, "omega2 must be finite"),
        ({"n": [1.0, 0.0]}, "n must have shape (3,)"),
        ({"r": np.zeros((3, 3))}, "r must be a finite array of shape (2, 3)"),
        ({"r": [[0, 0, 1.0], [0, np.nan, 1.0]]}, "r must be a finite array of shape (2, 3)"),
        ({"r": [[0, 0, 1.0], [0, 0, 0]]}, "r must have non-zero rows"),
    ],
)
def test_admissible_state_bad_input(kwargs, msg) -> None:
    params = tb.SystemParams.paper()
    args = {"p": [0, 0, 0], "n": [1.0, 0, 0], "n1": [0, 0, 1.0], "n2": [0, 0, 1.0]}
    args.update(kwargs)
    with pytest.raises(ValueError, match="^" + re.escape(msg)):
        tb.transforms.admissible_state(params, **args)


@given(any_params, vectors(5.0))
def test_hover_state_and_forces(params, position) -> None:
    z = tb.transforms.hover_state(params, position)
    assert_allclose(z[Z.p], position, rtol=0, atol=0)
    assert_allclose(tb.model.constraint_residual(params, z), 0.0, atol=1e-14 * scale_of(z))
    x = tb.transforms.to_cascade(params, z)
    assert_allclose(
        np.concatenate([x[X.n], x[X.omega], x[X.n1], x[X.n2]]),
        [1, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 1],
        atol=1e-14 * scale_of(z),
    )
    assert_allclose(x[X.v], 0.0, atol=0)  # at rest
    assert_allclose(cable_rates(x), 0.0, atol=0)
    u = tb.transforms.hover_forces(params)
    Zv = tb.model.vector_field(params, z, u)
    # every acceleration vanishes (the velocities are zero): rounding of the O(g m) forces
    assert_allclose(Zv, 0.0, atol=TOL * scale_of(u))
    # the lever rule and the vehicles' own weight
    mg = params.m * params.g
    T1, T2 = mg * (-params.d2) / (params.d1 - params.d2), mg * params.d1 / (params.d1 - params.d2)
    assert_allclose(u, [0, 0, params.m1 * params.g + T1, 0, 0, params.m2 * params.g + T2])
    assert T1 + T2 == pytest.approx(mg, rel=1e-12)


def test_hover_paper_values() -> None:
    params = tb.SystemParams.paper()
    u = tb.transforms.hover_forces(params)
    # 0.5 * 9.81 * 0.55 / 1.0 and 0.5 * 9.81 * 0.45 / 1.0 on top of 1.2 g and 1.5 g
    assert_allclose(u, [0, 0, 1.2 * 9.81 + 2.69775, 0, 0, 1.5 * 9.81 + 2.20725], rtol=1e-14)
    z = tb.transforms.hover_state(params, [1.0, -2.0, 3.0])
    assert_allclose(vehicle_positions(z).ravel(), [1.45, -2.0, 3.5, 0.45, -2.0, 3.65], rtol=1e-14)


# --- bad input ------------------------------------------------------------------------------

P = tb.SystemParams.paper()
Z0 = tb.transforms.hover_state(P)
X0 = tb.transforms.to_cascade(P, Z0)


@pytest.mark.parametrize(
    "call, msg",
    [
        (lambda: tb.transforms.to_cascade(P, np.zeros(30)), "z must have shape (24,)"),
        (lambda: tb.transforms.to_cascade(P, np.full(24, np.nan)), "z must be finite"),
        (lambda: tb.transforms.from_cascade(P, np.zeros(23)), "x must have shape (24,)"),
        (lambda: tb.transforms.from_cascade(P, X0 * np.nan), "x must be finite"),
        (
            lambda: tb.transforms.input_map(P, Z0[:-1], [1, 1], np.zeros(6)),
            "z must have shape (24,)",
        ),
        (lambda: tb.transforms.input_map(P, Z0, [1, 1, 1], np.zeros(6)), "T must have shape (2,)"),
        (lambda: tb.transforms.input_map(P, Z0, [1, np.nan], np.zeros(6)), "T must be finite"),
        (
            lambda: tb.transforms.input_map(P, Z0, [1, 1], np.zeros((3, 2))),
            "tau must have shape (2, 3) or (6,)",
        ),
        (lambda: tb.transforms.input_map(P, Z0, [1, 1], [np.inf] * 6), "tau must be finite"),
        (
            lambda: tb.transforms.cascade_vector_field(P, X0, np.zeros(6)),
            "nu must have shape (8,)",
        ),
        (
            lambda: tb.transforms.cascade_vector_field(P, X0[:12], np.zeros(8)),
            "x must have shape (24,)",
        ),
    ],
)
def test_bad_input_raises(call, msg) -> None:
    with pytest.raises(ValueError, match="^" + re.escape(msg)):
        call()


# --- NumPy and CasADi agree -------------------------------------------------------------------


@settings(max_examples=15)
@given(any_params, flat_arrays(24, 3.0), flat_arrays(8, 10.0))
def test_numpy_and_casadi_agree(params, a, b) -> None:
    z = a + np.concatenate([np.zeros(3), [5.0, 0, 0], [0, 0, 10.0], [0, 0, 10.0], np.zeros(12)])
    zs, xs, Ts, taus, nus_ = (
        ca.SX.sym(k, s) for k, s in (("z", 24), ("x", 24), ("T", 2), ("tau", 6), ("nu", 8))
    )
    cases = [
        (tb.transforms.to_cascade, [zs], [z]),
        (tb.transforms.from_cascade, [xs], [a]),
        (
            tb.transforms.input_map,
            [zs, Ts, taus],
            [z, b[NU.T], b[NU.tau]],
        ),
        (tb.transforms.cascade_vector_field, [xs, nus_], [a, b]),
    ]
    for fn, symbols, values in cases:
        f = ca.Function("f", symbols, [fn(params, *symbols)])
        want = fn(params, *values)
        got = numeric(f, *values)
        # the same expression graph evaluated twice: equal to rounding
        assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale_of(want), err_msg=fn.__name__)
