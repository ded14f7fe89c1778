"""Coordinate and input transformations (theory §3, companion section IV).

Thin NumPy front ends over :mod:`tetherbar.symbolic.cascade` (they accept CasADi symbols as
well). ``g3`` maps ``z`` to the cascade coordinates
``x = (p, v, n, omega, n1, n2, omega1, omega2)``; the input map ``ubar`` turns desired
tensions ``T_i`` and cable angular accelerations ``tau_i`` into vehicle forces ``u``. With
both, the system becomes the cascade ``X3`` (companion 25-27).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import SystemParams
from .state import NU_SIZE, X_SIZE, Z_SIZE, check_vector, with_thrust_directions
from .symbolic import cascade as sym
from .symbolic.backend import dispatch, stack_pairs

__all__ = [
    "to_cascade",
    "from_cascade",
    "input_map",
    "cascade_vector_field",
    "admissible_state",
    "hover_state",
    "hover_forces",
]


def to_cascade(params: SystemParams, z: ArrayLike) -> Any:
    """``g3(z)``: cascade coordinates of a state (theory §3.1).

    Parameters
    ----------
    params : SystemParams
    z : ndarray, shape (24,)

    Returns
    -------
    ndarray, shape (24,)
        ``x = (p, v, n, omega, n1, n2, omega1, omega2)``.
    """
    return dispatch(sym.to_cascade, params, [("z", z, Z_SIZE)])


def from_cascade(params: SystemParams, x: ArrayLike) -> Any:
    """``g3^{-1}(x)``: the state with given bar state, cable directions and cable rates.

    Parameters
    ----------
    params : SystemParams
    x : ndarray, shape (24,)
        Cascade coordinates; the result is admissible when ``|n| = |n_i| = 1``,
        ``n . omega = 0`` and ``omega_i . n_i = 0`` (a component of ``omega_i`` along ``n_i`` is
        not represented in ``z``).

    Returns
    -------
    ndarray, shape (24,)
    """
    return dispatch(sym.from_cascade, params, [("x", x, X_SIZE)])


def input_map(params: SystemParams, z: ArrayLike, T: ArrayLike, tau: ArrayLike) -> Any:
    """``ubar(z; T, tau)``: the forces that produce tensions ``T`` and cable accelerations ``tau``.

    Parameters
    ----------
    params : SystemParams
    z : ndarray, shape (24,)
    T : ndarray, shape (2,)
        Desired tensions, N.
    tau : ndarray, shape (2, 3)
        Desired cable angular accelerations, rad/s^2 (only ``Pi(n_i) tau_i`` is produced).

    Returns
    -------
    ndarray, shape (6,)
        ``u = (u1, u2)``, N.

    Notes
    -----
    ``(s1, s2) = diag(m1/m, m2/m) M_T(z) [(T1, T2) - T(z, 0)]``, ``Sigma = d1 T1 n1 + d2 T2 n2``,
    ``u_i = s_i n_i - m_i Pi(n_i)[l_i n_i x tau_i - T_j n_j/m + d_i|omega|^2 n - (d_i/J) Pi(n)
    Sigma]``, ``j != i``.
    """
    return dispatch(
        sym.input_map,
        params,
        [("z", z, Z_SIZE), ("T", T, 2), ("tau", stack_pairs("tau", tau), 6)],
    )


def cascade_vector_field(params: SystemParams, x: ArrayLike, nu: ArrayLike) -> Any:
    """``X3(x, nu)``: the cascade (companion 25-27), ``nu = (T1, T2, tau1, tau2)``, shape (8,)."""
    return dispatch(sym.cascade_vector_field, params, [("x", x, X_SIZE), ("nu", nu, NU_SIZE)])


def _unit(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = check_vector(name, value, 3)
    length = float(np.linalg.norm(arr))
    if abs(length - 1.0) > 1e-9:
        raise ValueError(f"{name} must be a unit vector, got {arr.tolist()} of norm {length!r}")
    return arr


def admissible_state(
    params: SystemParams,
    p: ArrayLike,
    n: ArrayLike,
    n1: ArrayLike,
    n2: ArrayLike,
    v: ArrayLike = (0.0, 0.0, 0.0),
    omega: ArrayLike = (0.0, 0.0, 0.0),
    omega1: ArrayLike = (0.0, 0.0, 0.0),
    omega2: ArrayLike = (0.0, 0.0, 0.0),
    r: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """An admissible ``z`` (or ``zbar``) from bar pose, cable directions and rates, via ``g3^{-1}``.

    Parameters
    ----------
    params : SystemParams
    p : array_like, shape (3,)
        Bar position, m.
    n, n1, n2 : array_like, shape (3,)
        Unit bar direction and cable directions (from the bar to the vehicle).
    v, omega : array_like, shape (3,)
        Bar velocity (m/s) and angular velocity (rad/s); the component of ``omega`` along ``n``
        is removed (a bar has no spin state).
    omega1, omega2 : array_like, shape (3,)
        Cable angular velocities, rad/s; components along ``n_i`` are removed.
    r : array_like, shape (2, 3), optional
        Thrust directions; when given the result is ``zbar`` (30,), normalised.

    Returns
    -------
    ndarray, shape (24,) or (30,)

    Examples
    --------
    >>> import tetherbar as tb
    >>> p = tb.SystemParams.paper()
    >>> z = tb.transforms.admissible_state(p, [0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 0, 1])
    >>> float(abs(tb.model.constraint_residual(p, z)).max()) < 1e-15
    True
    """
    n_ = _unit("n", n)
    n1_, n2_ = _unit("n1", n1), _unit("n2", n2)
    omega_ = check_vector("omega", omega, 3)
    w1, w2 = check_vector("omega1", omega1, 3), check_vector("omega2", omega2, 3)
    x = np.concatenate(
        [
            check_vector("p", p, 3),
            check_vector("v", v, 3),
            n_,
            omega_ - n_ * (n_ @ omega_),
            n1_,
            n2_,
            w1 - n1_ * (n1_ @ w1),
            w2 - n2_ * (n2_ @ w2),
        ]
    )
    z = from_cascade(params, x)
    if r is None:
        return np.asarray(z)
    r_ = np.asarray(r, dtype=float)
    if r_.shape != (2, 3) or not np.all(np.isfinite(r_)):
        raise ValueError(f"r must be a finite array of shape (2, 3), got {r_!r}")
    norms = np.linalg.norm(r_, axis=1)
    if np.any(norms == 0.0):
        raise ValueError(f"r must have non-zero rows (thrust directions), got {r_.tolist()}")
    return with_thrust_directions(z, r_ / norms[:, None])


def hover_state(params: SystemParams, position: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
    """The bar horizontal along ``e1`` at ``position``, cables vertical, at rest (``z``, 24)."""
    e1, e3 = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    return admissible_state(params, position, e1, e3, e3)


def hover_forces(params: SystemParams) -> NDArray[np.float64]:
    """Vehicle forces that hold :func:`hover_state` in equilibrium: each cable carries its share.

    The bar's weight splits by the lever rule: ``T1 = m g (-d2)/(d1 - d2)``,
    ``T2 = m g d1/(d1 - d2)``; each vehicle lifts its own weight plus its cable's tension.
    """
    d1, d2, mg = params.d1, params.d2, params.m * params.g
    T1, T2 = mg * (-d2) / (d1 - d2), mg * d1 / (d1 - d2)
    return np.array([0.0, 0.0, params.m1 * params.g + T1, 0.0, 0.0, params.m2 * params.g + T2])
