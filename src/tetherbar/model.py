"""The quadrotors-bar model (theory §2): tensions, vector fields, constraint manifold.

Thin NumPy front ends over :mod:`tetherbar.symbolic.dynamics`: each public function takes
``params`` first and works on NumPy arrays (returning flat ``ndarray``, the arguments checked
by name) and on CasADi symbols (returning an expression); the formula is written once. At
off-manifold points every formula is evaluated exactly as written (``n_i`` divided by
``l_i``, nothing renormalised), which is what the authors' Euler scheme needed (theory §8.3).
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike

from .params import SystemParams
from .rigid import VehicleParams
from .state import X_RIGID_SIZE, Z_SIZE, ZBAR_SIZE, check_vector
from .symbolic import dynamics as sym
from .symbolic.backend import dispatch, evaluate, is_symbolic, stack_pairs

__all__ = [
    "cable_directions",
    "cable_angular_velocities",
    "tension_matrix",
    "tensions",
    "vector_field",
    "vector_field_underactuated",
    "vector_field_rigid",
    "constraint_residual",
    "CONSTRAINTS",
    "MANIFOLD_RTOL",
    "check_admissible",
    "project",
    "momentum",
    "angular_momentum",
    "energy",
]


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
    scales = np.asarray(evaluate(sym.constraint_scales, params, [arr]), dtype=float)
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
        f"{name} is not an admissible state (off the constraint manifold of theory §2.3): "
        + "; ".join(parts)
        + f". Build it with tetherbar.transforms.admissible_state, or project it with "
        f"tetherbar.model.project(params, {name})"
    )


def cable_directions(params: SystemParams, z: ArrayLike) -> Any:
    """Cable unit directions ``n_i(z) = (p_i - p - d_i n)/l_i``, theory §2.3.

    Parameters
    ----------
    params : SystemParams
    z : ndarray, shape (24,) or (30,)

    Returns
    -------
    ndarray, shape (6,)
        ``(n1, n2)`` stacked (a CasADi expression for symbolic ``z``).
    """
    return dispatch(sym.cable_directions_flat, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def cable_angular_velocities(params: SystemParams, z: ArrayLike) -> Any:
    """Cable angular velocities ``omega_i(z) = n_i x (v_i - v - d_i omega x n)/l_i``, theory §2.3.

    Returns
    -------
    ndarray, shape (6,)
        ``(omega1, omega2)`` stacked, rad/s.
    """
    return dispatch(sym.cable_angular_velocities_flat, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def tension_matrix(params: SystemParams, z: ArrayLike) -> Any:
    """``M_T(z)`` of companion eq. (8), shape (2, 2) (flattened row-major for NumPy input)."""
    return dispatch(sym.tension_matrix, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def tensions(params: SystemParams, z: ArrayLike, u: ArrayLike) -> Any:
    """Cable tensions under vehicle forces ``u``, companion eq. (8) (theory §2.4).

    Parameters
    ----------
    params : SystemParams
    z : ndarray, shape (24,)
        State on the manifold (theory §2.2).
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
    return dispatch(sym.tensions, params, [("z", z, Z_SIZE), ("u", u, 6)])


def vector_field(params: SystemParams, z: ArrayLike, u: ArrayLike) -> Any:
    """``Z(z, u)``, the fully actuated vector field, companion eq. (6) (theory §2.5).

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
    return dispatch(sym.vector_field, params, [("z", z, Z_SIZE), ("u", u, 6)])


def vector_field_underactuated(
    params: SystemParams, zbar: ArrayLike, U: ArrayLike, omega_r: ArrayLike
) -> Any:
    """``Zbar(zbar; U, omega_r)``, companion eq. (44) (theory §2.5).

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
    return dispatch(
        sym.vector_field_underactuated,
        params,
        [("zbar", zbar, ZBAR_SIZE), ("U", U, 2), ("omega_r", stack_pairs("omega_r", omega_r), 6)],
    )


def constraint_residual(params: SystemParams, z_or_zbar: ArrayLike) -> Any:
    """Residual of the constraints of theory §2.3: zero exactly on the manifold.

    Returns
    -------
    ndarray, shape (6,) for ``z``, (8,) for ``zbar``
        ``(|n| - 1, |a1| - l1, |a2| - l2, n . omega, b1 . a1 / l1, b2 . a2 / l2[, |r1| - 1,
        |r2| - 1])`` with ``a_i = p_i - p - d_i n``, ``b_i = v_i - v - d_i omega x n``.
    """
    return dispatch(
        sym.constraint_residual, params, [("z_or_zbar", z_or_zbar, (Z_SIZE, ZBAR_SIZE))]
    )


def project(params: SystemParams, z_or_zbar: ArrayLike) -> Any:
    """Project a state onto the constraint manifold, theory §2.3.

    Returns
    -------
    ndarray, same shape as the input
        Admissible states are returned unchanged (up to rounding); ``p`` and ``v`` are kept.
    """
    return dispatch(sym.project, params, [("z_or_zbar", z_or_zbar, (Z_SIZE, ZBAR_SIZE))])


def momentum(params: SystemParams, z: ArrayLike) -> Any:
    """Total linear momentum ``m v + m1 v1 + m2 v2``, kg m/s."""
    return dispatch(sym.momentum, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def angular_momentum(params: SystemParams, z: ArrayLike) -> Any:
    """Angular momentum about the origin, ``m p x v + J omega + sum m_i p_i x v_i``."""
    return dispatch(sym.angular_momentum, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


def energy(params: SystemParams, z: ArrayLike) -> Any:
    """Total mechanical energy (kinetic plus gravitational), J; returns shape (1,)."""
    return dispatch(sym.energy, params, [("z", z, (Z_SIZE, ZBAR_SIZE))])


@functools.lru_cache(maxsize=64)
def _rigid_field_function(params: SystemParams, vehicles: VehicleParams) -> ca.Function:
    x, U, tau = ca.SX.sym("x", X_RIGID_SIZE), ca.SX.sym("U", 2), ca.SX.sym("tau", 6)
    return ca.Function(
        "vector_field_rigid", [x, U, tau], [sym.vector_field_rigid(params, vehicles, x, U, tau)]
    )


def vector_field_rigid(
    params: SystemParams, vehicles: VehicleParams, x: ArrayLike, U: ArrayLike, tau: ArrayLike
) -> Any:
    """``x' = f(x, U, tau)`` of the system with rigid vehicles, theory §9.1.

    Parameters
    ----------
    params : SystemParams
    vehicles : VehicleParams
    x : ndarray, shape (48,)
        The rigid-vehicle state (layout :data:`tetherbar.state.XR`).
    U : ndarray, shape (2,)
        Thrusts along ``r_i = R_i e3``, N.
    tau : ndarray, shape (2, 3) or (6,)
        Body-frame torques of the vehicles, N m.

    Returns
    -------
    ndarray, shape (48,)
        ``x'`` in the layout of ``x`` (a CasADi expression for symbolic arguments).

    Notes
    -----
    ``z' = Z(z, (U_1 r_1, U_2 r_2))`` (theory §2.5), ``R_i' = R_i S(Omega_i)`` and
    ``J_i Omega_i' = tau_i - Omega_i x J_i Omega_i``.

    Examples
    --------
    >>> import numpy as np, tetherbar as tb
    >>> from tetherbar.rigid import rigid_state
    >>> p = tb.SystemParams.paper()
    >>> x = rigid_state(np.concatenate([tb.transforms.hover_state(p), [0, 0, 1, 0, 0, 1]]))
    >>> U = [np.linalg.norm(u) for u in tb.state.pair(tb.transforms.hover_forces(p))]
    >>> f = tb.model.vector_field_rigid(p, tb.VehicleParams(), x, U, np.zeros((2, 3)))
    >>> bool(np.abs(f).max() < 1e-12)
    True
    """
    if not isinstance(params, SystemParams):
        raise TypeError(f"params must be a SystemParams, got {type(params).__name__}")
    if not isinstance(vehicles, VehicleParams):
        raise TypeError(
            f"vehicles must be a tetherbar.VehicleParams, got {type(vehicles).__name__}"
        )
    tau_flat = stack_pairs("tau", tau, check=True)
    if is_symbolic(x, U, tau_flat):
        return sym.vector_field_rigid(params, vehicles, x, U, tau_flat)
    xa = check_vector("x", x, X_RIGID_SIZE)
    Ua = check_vector("U", U, 2)
    out = _rigid_field_function(params, vehicles)(xa, Ua, tau_flat)
    return np.asarray(out, dtype=float).ravel()
