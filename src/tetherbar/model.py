"""The quadrotors-bar model (spec section 1): tensions, vector fields, constraint manifold.

Each public function takes ``params`` first and works on NumPy arrays (returning flat
``ndarray``) and on CasADi symbols (returning an expression): the formula is written once.
At off-manifold points every formula is evaluated exactly as written (``n_i`` divided by
``l_i``, nothing renormalised), which is what the authors' Euler scheme needed (spec 8).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from ._backend import evaluate, is_symbolic
from .geometry import E3, cross, dot, norm, nrm, proj, sqnorm
from .params import SystemParams
from .state import Z_SIZE, ZBAR, ZBAR_SIZE, Z, check_vector

__all__ = [
    "cable_directions",
    "cable_angular_velocities",
    "tension_matrix",
    "tensions",
    "vector_field",
    "vector_field_underactuated",
    "constraint_residual",
    "CONSTRAINTS",
    "MANIFOLD_RTOL",
    "check_admissible",
    "project",
    "momentum",
    "angular_momentum",
    "energy",
]

Sym = Any


# --- the formulas, on CasADi column vectors -------------------------------------------------


def _cable_offsets(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``a_i = p_i - p - d_i n``: the cables as vectors, of length ``l_i`` on the manifold."""
    p, n = z[Z.p], z[Z.n]
    return z[Z.p1] - p - params.d1 * n, z[Z.p2] - p - params.d2 * n


def _relative_velocities(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``b_i = v_i - v - d_i omega x n``: vehicle velocity relative to its attachment point."""
    v, omega, n = z[Z.v], z[Z.omega], z[Z.n]
    w_x_n = cross(omega, n)
    return z[Z.v1] - v - params.d1 * w_x_n, z[Z.v2] - v - params.d2 * w_x_n


def _cable_directions(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``n_i(z) = (p_i - p - d_i n) / l_i`` (spec 1.2), divided by ``l_i``, not the norm."""
    a1, a2 = _cable_offsets(params, z)
    return a1 / params.l1, a2 / params.l2


def _cable_angular_velocities(params: SystemParams, z: Sym) -> tuple[Sym, Sym]:
    """``omega_i(z) = n_i x (v_i - v - d_i omega x n) / l_i`` (spec 1.2)."""
    n1, n2 = _cable_directions(params, z)
    b1, b2 = _relative_velocities(params, z)
    return cross(n1, b1) / params.l1, cross(n2, b2) / params.l2


def _tension_matrix(params: SystemParams, z: Sym) -> Sym:
    """``M_T(z)``, companion eq. (8): symmetric positive definite on the manifold."""
    m, J, d1, d2 = params.m, params.J, params.d1, params.d2
    n = z[Z.n]
    n1, n2 = _cable_directions(params, z)
    a1, a2 = cross(n, n1), cross(n, n2)
    c = dot(n1, n2)
    # (m d1 d2 / J)(d1/d2) written as m d1^2 / J: finite when an attachment is at d_i = 0
    m11 = m / params.m1 + 1.0 + (m * d1 * d1 / J) * sqnorm(a1)
    m22 = m / params.m2 + 1.0 + (m * d2 * d2 / J) * sqnorm(a2)
    m12 = c + (m * d1 * d2 / J) * dot(a1, a2)
    return ca.vertcat(ca.horzcat(m11, m12), ca.horzcat(m12, m22))


def _solve2(M: Sym, b1: Sym, b2: Sym) -> tuple[Sym, Sym]:
    """The solution of the 2x2 system ``M (x1, x2) = (b1, b2)`` by Cramer's rule."""
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return (M[1, 1] * b1 - M[0, 1] * b2) / det, (M[0, 0] * b2 - M[1, 0] * b1) / det


def _tension_rhs(params: SystemParams, z: Sym, s1: Sym, s2: Sym) -> tuple[Sym, Sym]:
    """``b_i`` of companion eq. (8) for given ``s_i = n_i . u_i``."""
    m = params.m
    n, omega = z[Z.n], z[Z.omega]
    n1, n2 = _cable_directions(params, z)
    rv1, rv2 = _relative_velocities(params, z)
    w2 = sqnorm(omega)
    b1 = (m / params.m1) * s1 + (m / params.l1) * sqnorm(rv1) + m * params.d1 * dot(n1, n) * w2
    b2 = (m / params.m2) * s2 + (m / params.l2) * sqnorm(rv2) + m * params.d2 * dot(n2, n) * w2
    return b1, b2


def _tensions(
    params: SystemParams,
    z: Sym,
    u: Sym,
    f_bar: Sym | None = None,
    taut: tuple[bool, bool] = (True, True),
) -> Sym:
    """Cable tensions ``(T1, T2) = M_T(z)^{-1} (b1, b2)``, companion eq. (8).

    ``f_bar`` (3,), an external force on the bar at its centre of mass (wind), N: it enters
    ``b_i`` as ``- n_i . f_bar`` (the constraint equations of spec 1.3 with the extra force).
    ``taut``: which cables hold (the slack-cable hybrid model); a slack cable carries no
    tension and drops out of the constraint equations, leaving ``M_T[j, j] T_j = b_j``.
    """
    n1, n2 = _cable_directions(params, z)
    b1, b2 = _tension_rhs(params, z, dot(n1, u[0:3]), dot(n2, u[3:6]))
    if f_bar is not None:
        b1, b2 = b1 - dot(n1, f_bar), b2 - dot(n2, f_bar)
    M = _tension_matrix(params, z)
    if taut == (True, True):
        T1, T2 = _solve2(M, b1, b2)
    else:
        T1 = b1 / M[0, 0] if taut[0] else 0.0 * b1
        T2 = b2 / M[1, 1] if taut[1] else 0.0 * b2
    return ca.vertcat(T1, T2)


def _vector_field(
    params: SystemParams,
    z: Sym,
    u: Sym,
    f_bar: Sym | None = None,
    taut: tuple[bool, bool] = (True, True),
) -> Sym:
    """``Z(z, u)``, companion eq. (6) (spec 1.4); ``f_bar``: external force on the bar, N.

    ``taut``: which cables hold; with a slack cable its vehicle and the bar fly freely of it.
    """
    m, J, g = params.m, params.J, params.g
    n, omega = z[Z.n], z[Z.omega]
    n1, n2 = _cable_directions(params, z)
    T = _tensions(params, z, u, f_bar, taut)
    T1, T2 = T[0], T[1]
    v_dot = (T1 * n1 + T2 * n2) / m - g * E3
    if f_bar is not None:
        v_dot = v_dot + f_bar / m
    omega_dot = (params.d1 * T1 * cross(n, n1) + params.d2 * T2 * cross(n, n2)) / J
    v1_dot = (u[0:3] - T1 * n1) / params.m1 - g * E3
    v2_dot = (u[3:6] - T2 * n2) / params.m2 - g * E3
    return ca.vertcat(z[Z.v], cross(omega, n), z[Z.v1], z[Z.v2], v_dot, omega_dot, v1_dot, v2_dot)


def _vector_field_underactuated(params: SystemParams, zbar: Sym, U: Sym, omega_r: Sym) -> Sym:
    """``Zbar(zbar; U, omega_r)``, companion eq. (44) (spec 1.5); ``omega_r`` stacked (6,)."""
    r1, r2 = zbar[ZBAR.r1], zbar[ZBAR.r2]
    u = ca.vertcat(U[0] * r1, U[1] * r2)
    return ca.vertcat(
        _vector_field(params, zbar[ZBAR.z], u),
        cross(omega_r[0:3], r1),
        cross(omega_r[3:6], r2),
    )


def _constraint_residual(params: SystemParams, z: Sym) -> Sym:
    """Manifold residual (spec 1.2), in natural units: 1, m, rad/s, m/s; (+1, +1) for ``zbar``."""
    n, omega = z[Z.n], z[Z.omega]
    a1, a2 = _cable_offsets(params, z)
    b1, b2 = _relative_velocities(params, z)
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


#: The entries of :func:`constraint_residual`: what each constrains, the expression it
#: measures, the value expected and the unit.
CONSTRAINTS = (
    ("the bar direction n must be a unit vector", "|n|", "1", ""),
    ("cable 1 must have its length l1", "|p1 - p - d1 n|", "l1", " m"),
    ("cable 2 must have its length l2", "|p2 - p - d2 n|", "l2", " m"),
    ("the bar cannot spin about its own axis", "n . omega", "0", " rad/s"),
    ("vehicle 1 cannot move along its taut cable", "(v1 - v - d1 omega x n) . n1", "0", " m/s"),
    ("vehicle 2 cannot move along its taut cable", "(v2 - v - d2 omega x n) . n2", "0", " m/s"),
    ("the thrust direction r1 must be a unit vector", "|r1|", "1", ""),
    ("the thrust direction r2 must be a unit vector", "|r2|", "1", ""),
)

#: Relative tolerance of :func:`check_admissible`, about ``sqrt(eps)``: every state the
#: package builds is on the manifold to rounding (``1e-15``) and a state sampled from a run
#: to the integrator's drift (``7e-11`` after the paper's 30 s circle at ``rtol = 1e-10``),
#: both far inside; a typing or unit mistake (a number with six significant digits, a length
#: in cm) is far outside. A residual ``r`` starts the run with cable directions, tensions and
#: inputs wrong by a relative ``r``: below this, less than the integrator itself commits.
MANIFOLD_RTOL = 1e-8


def _constraint_scales(params: SystemParams, z: Sym) -> Sym:
    """The scale of each residual entry: lengths for lengths, speeds for speeds.

    ``|omega| + sqrt(g/l)`` and ``|v_i - v - d_i omega x n| + sqrt(g l_i)``: the rate and speed
    in the state, with the cables' pendulum rate and speed as a floor (a state at rest has
    no speed to be relative to).
    """
    b1, b2 = _relative_velocities(params, z)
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


def check_admissible(
    params: SystemParams,
    name: str,
    z_or_zbar: ArrayLike,
    sizes: int | tuple[int, ...] = (Z_SIZE, ZBAR_SIZE),
    rtol: float = MANIFOLD_RTOL,
) -> Any:
    """Return the state as a float array if it is on the constraint manifold, or raise.

    Each entry ``r_k`` of :func:`constraint_residual` must satisfy ``|r_k| <= rtol s_k``, with
    ``s_k`` its scale: 1 for the unit vectors, ``l_i`` for the cable lengths, the state's rate
    or speed (floored by the pendulum's ``sqrt(g/l)``, ``sqrt(g l_i)``) for the velocity
    constraints. See :data:`MANIFOLD_RTOL` for the choice of ``rtol``.

    Parameters
    ----------
    params : SystemParams
        The model whose manifold the state must be on (the plant).
    name : str
        The argument's name, for the message (``"zbar0"``, ``"z0"``).
    z_or_zbar : array_like, shape (24,) or (30,)
    sizes : int or tuple of int
        Accepted lengths.

    Raises
    ------
    ValueError
        Wrong shape, a non-finite entry, or a constraint off by more than its tolerance; the
        message names each constraint that is off, its value and by how much.
    """
    arr = check_vector(name, z_or_zbar, sizes)
    residual = np.asarray(constraint_residual(params, arr), dtype=float)
    scales = np.asarray(evaluate(_constraint_scales, params, [arr]), dtype=float)
    tol = rtol * scales
    bad = np.flatnonzero(~(np.abs(residual) <= tol))
    if bad.size == 0:
        return arr
    expected = {"1": 1.0, "0": 0.0, "l1": params.l1, "l2": params.l2}
    parts = []
    for k in bad.tolist():
        what, expr, target, unit = CONSTRAINTS[k]
        value = expected[target] + residual[k]
        want = target if target in ("0", "1") else f"{target} = {expected[target]:g}{unit}"
        parts.append(
            f"{what}: {expr} = {value:.10g}{unit}, expected {want} (off by "
            f"{abs(residual[k]):.3g}{unit}, tolerance {tol[k]:.2g}{unit})"
        )
    if not np.all(np.isfinite(residual)):
        raise ValueError(
            f"{name} is not an admissible state: its constraint residual overflows ("
            + "; ".join(parts)
            + f"; the largest |entry| of {name} is {np.abs(arr).max():.3g}): the model works "
            "with lengths and speeds far below 1e150 (check params and the state's units)"
        )
    raise ValueError(
        f"{name} is not an admissible state (off the constraint manifold of spec 1.2): "
        + "; ".join(parts)
        + f". Build it with tetherbar.transforms.admissible_state, or project it with "
        f"tetherbar.model.project(params, {name})"
    )


def _project(params: SystemParams, z: Sym) -> Sym:
    """Projection onto the manifold, spec 1.2 (``p, v`` unchanged)."""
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


def _momentum(params: SystemParams, z: Sym) -> Sym:
    return params.m * z[Z.v] + params.m1 * z[Z.v1] + params.m2 * z[Z.v2]


def _angular_momentum(params: SystemParams, z: Sym) -> Sym:
    return (
        params.m * cross(z[Z.p], z[Z.v])
        + params.J * z[Z.omega]
        + params.m1 * cross(z[Z.p1], z[Z.v1])
        + params.m2 * cross(z[Z.p2], z[Z.v2])
    )


def _energy(params: SystemParams, z: Sym) -> Sym:
    kinetic = 0.5 * (
        params.m * sqnorm(z[Z.v])
        + params.J * sqnorm(z[Z.omega])
        + params.m1 * sqnorm(z[Z.v1])
        + params.m2 * sqnorm(z[Z.v2])
    )
    heights = params.m * z[2] + params.m1 * z[Z.p1][2] + params.m2 * z[Z.p2][2]
    return kinetic + params.g * heights


# --- the public entry points ---------------------------------------------------------------


def _dispatch(formula: Any, params: SystemParams, named: list[tuple[str, Any, Any]]) -> Any:
    values = [v for _, v, _ in named]
    if is_symbolic(*values):
        return formula(params, *values)
    arrays = [check_vector(name, v, sizes) for name, v, sizes in named]
    return evaluate(formula, params, arrays)


def _stack_pairs(name: str, value: Any) -> Any:
    """A per-vehicle pair of 3-vectors, (2, 3) or (6,), as one stacked (6,) vector."""
    if is_symbolic(value):
        return ca.vec(value.T) if value.shape == (2, 3) else value
    arr = np.asarray(value, dtype=float)
    if arr.shape not in ((2, 3), (6,)):
        raise ValueError(f"{name} must have shape (2, 3) or (6,), got shape {arr.shape}")
    return arr.reshape(6)


def cable_directions(params: SystemParams, z: ArrayLike) -> Any:
    """Cable unit directions ``n_i(z) = (p_i - p - d_i n)/l_i``, spec 1.2.

    Parameters
    ----------
    params : SystemParams
    z : ndarray, shape (24,) or (30,)

    Returns
    -------
    ndarray, shape (6,)
        ``(n1, n2)`` stacked (a CasADi expression for symbolic ``z``).
    """
    return _dispatch(_cable_directions_flat, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def _cable_directions_flat(params: SystemParams, z: Sym) -> Sym:
    return ca.vertcat(*_cable_directions(params, z))


def _cable_angular_velocities_flat(params: SystemParams, z: Sym) -> Sym:
    return ca.vertcat(*_cable_angular_velocities(params, z))


def cable_angular_velocities(params: SystemParams, z: ArrayLike) -> Any:
    """Cable angular velocities ``omega_i(z) = n_i x (v_i - v - d_i omega x n)/l_i``, spec 1.2.

    Returns
    -------
    ndarray, shape (6,)
        ``(omega1, omega2)`` stacked, rad/s.
    """
    return _dispatch(_cable_angular_velocities_flat, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def tension_matrix(params: SystemParams, z: ArrayLike) -> Any:
    """``M_T(z)`` of companion eq. (8), shape (2, 2) (flattened row-major for NumPy input)."""
    return _dispatch(_tension_matrix, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def tensions(params: SystemParams, z: ArrayLike, u: ArrayLike) -> Any:
    """Cable tensions under vehicle forces ``u``, companion eq. (8) (spec 1.3).

    Parameters
    ----------
    params : SystemParams
    z : ndarray, shape (24,)
        State on the manifold (spec 1.1).
    u : ndarray, shape (6,)
        Vehicle forces ``(u1, u2)``, N.

    Returns
    -------
    ndarray, shape (2,)
        ``(T1, T2)``, N; positive while the cables pull.

    Notes
    -----
    ``(T1, T2) = M_T(z)^{-1} (b1, b2)`` with
    ``b_i = (m/m_i)(n_i . u_i) + (m/l_i)|v_i - v - d_i omega x n|^2 + m d_i (n_i . n)|omega|^2``.

    Examples
    --------
    >>> import numpy as np, tetherbar as tb
    >>> p = tb.SystemParams.paper()
    >>> z = tb.transforms.hover_state(p)
    >>> u = tb.transforms.hover_forces(p)
    >>> np.round(tb.model.tensions(p, z, u), 6)  # the lever rule: the nearer cable carries more
    array([2.69775, 2.20725])
    """
    return _dispatch(_tensions, params, [("z", z, Z_SIZE), ("u", u, 6)])


def vector_field(params: SystemParams, z: ArrayLike, u: ArrayLike) -> Any:
    """``Z(z, u)``, the fully actuated vector field, companion eq. (6) (spec 1.4).

    Parameters
    ----------
    params : SystemParams
    z : ndarray, shape (24,)
    u : ndarray, shape (6,)
        Vehicle forces, N.

    Returns
    -------
    ndarray, shape (24,)
        ``dz/dt`` in the layout of ``z``.
    """
    return _dispatch(_vector_field, params, [("z", z, Z_SIZE), ("u", u, 6)])


def vector_field_underactuated(
    params: SystemParams, zbar: ArrayLike, U: ArrayLike, omega_r: ArrayLike
) -> Any:
    """``Zbar(zbar; U, omega_r)``, companion eq. (44) (spec 1.5).

    Parameters
    ----------
    params : SystemParams
    zbar : ndarray, shape (30,)
    U : ndarray, shape (2,)
        Thrusts, N, along ``r1, r2``.
    omega_r : ndarray, shape (2, 3)
        Angular velocities of the thrust directions, rad/s.

    Returns
    -------
    ndarray, shape (30,)
    """
    return _dispatch(
        _vector_field_underactuated,
        params,
        [("zbar", zbar, ZBAR_SIZE), ("U", U, 2), ("omega_r", _stack_pairs("omega_r", omega_r), 6)],
    )


def constraint_residual(params: SystemParams, z_or_zbar: ArrayLike) -> Any:
    """Residual of the constraints of spec 1.2: zero exactly on the manifold.

    Returns
    -------
    ndarray, shape (6,) for ``z``, (8,) for ``zbar``
        ``(|n| - 1, |a1| - l1, |a2| - l2, n . omega, b1 . a1 / l1, b2 . a2 / l2[, |r1| - 1,
        |r2| - 1])`` with ``a_i = p_i - p - d_i n``, ``b_i = v_i - v - d_i omega x n``.
    """
    return _dispatch(_constraint_residual, params, [("z_or_zbar", z_or_zbar, (24, 30))])


def project(params: SystemParams, z_or_zbar: ArrayLike) -> Any:
    """Project a state onto the constraint manifold, spec 1.2.

    Returns
    -------
    ndarray, same shape as the input
        Admissible states are returned unchanged (up to rounding); ``p`` and ``v`` are kept.
    """
    return _dispatch(_project, params, [("z_or_zbar", z_or_zbar, (24, 30))])


def momentum(params: SystemParams, z: ArrayLike) -> Any:
    """Total linear momentum ``m v + m1 v1 + m2 v2``, kg m/s."""
    return _dispatch(_momentum, params, [("z", z, (24, 30))])


def angular_momentum(params: SystemParams, z: ArrayLike) -> Any:
    """Angular momentum about the origin, ``m p x v + J omega + sum m_i p_i x v_i``."""
    return _dispatch(_angular_momentum, params, [("z", z, (24, 30))])


def energy(params: SystemParams, z: ArrayLike) -> Any:
    """Total mechanical energy (kinetic plus gravitational), J; returns shape (1,)."""
    return _dispatch(_energy, params, [("z", z, (24, 30))])
