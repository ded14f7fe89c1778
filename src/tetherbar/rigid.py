"""Vehicles as rigid bodies (theory §9.1): parameters, the 48-entry state and its vector field.

The state of the system with rigid vehicles is ``x = (z, R_1, R_2, Omega_1, Omega_2)``, 48
entries in the layout :data:`tetherbar.state.XR`:

- ``z``, the 24-state of the bar, cables and vehicle positions (theory §2.2);
- ``R_1``, ``R_2``, rotations from body to world, row-major (9 entries each);
- ``Omega_1``, ``Omega_2``, body-frame angular velocities, rad/s.

``r_i = R_i e3`` is the thrust direction, ``b_i = R_i e1`` the heading axis and
``varpi_i = R_i Omega_i`` the angular velocity in the world frame. The dynamics (theory §9.1)::

    z' = Z(z, (U_1 r_1, U_2 r_2)),   R_i' = R_i S(Omega_i),
    J_i Omega_i' = tau_i - Omega_i x J_i Omega_i

The formulas are in :mod:`tetherbar.symbolic.dynamics` and the vector field's NumPy entry
point is :func:`tetherbar.model.vector_field_rigid`; this module holds the vehicles'
parameters and the NumPy helpers on the 48-state.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import SystemParams
from .state import (
    X_RIGID_SIZE,
    XR,
    ZBAR_SIZE,
    check_vector,
    shorten,
    thrust_direction,
    z_of,
)
from .symbolic import dynamics as sym
from .symbolic.backend import stack_pairs
from .symbolic.geometry import row_major

__all__ = [
    "VehicleParams",
    "INERTIA_PER_KG",
    "rotations",
    "body_rates",
    "thrust_directions",
    "heading_axes",
    "world_rates",
    "zbar_of",
    "rotation_from_thrust",
    "rigid_state",
    "project_rotations",
    "orthogonality_drift",
]

# --- vehicle parameters -------------------------------------------------------------------

#: Inertia per kilogram of vehicle mass, kg m^2 / kg, of the default vehicles: a 450-mm X
#: quadrotor of 1.2 kg has ``J ~ diag(0.012, 0.012, 0.022) kg m^2``. The numbers are a
#: lumped-mass estimate of such a frame, not a measurement: four 70-g motor-and-propeller sets
#: at 0.225 m from the centre (0.0071 kg m^2 about a horizontal axis, 0.0142 about the vertical
#: one), arms of 0.2 kg in all, and a 0.8-kg central body (battery, electronics) of about
#: 15 x 15 x 5 cm; together about (0.011, 0.011, 0.020), rounded up. The same frame carrying
#: another payload scales in proportion to its mass (the geometry is kept).
INERTIA_PER_KG = (0.012 / 1.2, 0.012 / 1.2, 0.022 / 1.2)
#: Accepted range of the principal moments of inertia, kg m^2: a 30-g micro quadrotor has
#: about 1e-5, a 50-kg multirotor about 10.
INERTIA_RANGE = (1e-6, 1e4)
#: Relative asymmetry ``|J - J^T| / |J|`` accepted (rounding of a typed-in matrix).
SYMMETRY_RTOL = 1e-9

Matrix3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def _inertia_matrix(name: str, value: Any) -> Matrix3:
    """One inertia, a 3-vector (principal moments) or a 3x3 matrix, checked; as nested tuples."""
    what = f"{name} must be a 3-vector or a 3x3 matrix of numbers (kg m^2), got {shorten(value)}"
    if isinstance(value, str | bytes):
        raise TypeError(what)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(what) from exc
    if arr.shape not in ((3,), (3, 3)):
        raise ValueError(
            f"{name} must be a 3-vector (a diagonal inertia) or a 3x3 matrix, kg m^2, got "
            f"{shorten(value)} of shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {shorten(value)}")
    J = np.diag(arr) if arr.shape == (3,) else arr
    scale = float(np.abs(J).max())
    if not np.all(np.abs(J - J.T) <= SYMMETRY_RTOL * scale):
        raise ValueError(
            f"{name} must be a symmetric matrix, got {shorten(value)} (J - J^T has entries up "
            f"to {np.abs(J - J.T).max():.3g} kg m^2)"
        )
    J = 0.5 * (J + J.T)
    moments = np.linalg.eigvalsh(J)
    lo, hi = INERTIA_RANGE
    if not moments[0] > 0.0:
        raise ValueError(
            f"{name} must be positive definite, got {shorten(value)} with principal moments "
            f"{np.array2string(moments, precision=4)} kg m^2"
        )
    if not (lo <= moments[0] and moments[-1] <= hi):
        raise ValueError(
            f"{name} must have principal moments in [{lo:g}, {hi:g}] kg m^2, got "
            f"{np.array2string(moments, precision=4)} from {shorten(value)}"
        )
    # a rigid body's principal moments satisfy the triangle inequality J_a <= J_b + J_c
    if moments[-1] > (moments[0] + moments[1]) * (1.0 + 1e-9):
        raise ValueError(
            f"{name} is not the inertia of a rigid body: its principal moments "
            f"{np.array2string(moments, precision=4)} kg m^2 break the triangle inequality "
            "J_max <= J_a + J_b (check the units or a typo in the largest moment)"
        )
    return tuple(tuple(float(c) for c in row) for row in J)  # type: ignore[return-value]


@dataclass(frozen=True)
class VehicleParams:
    """The vehicles as rigid bodies (theory §9.1): inertias, and room for the rotor geometry.

    Parameters
    ----------
    inertia : pair of array_like
        ``(J1, J2)``: each a 3x3 symmetric positive definite matrix in the body frame, or a
        3-vector of principal moments (a diagonal matrix), kg m^2. Default: the 450-mm class
        quadrotor of :data:`INERTIA_PER_KG` scaled to the paper's vehicle masses (``m1 = 1.2``,
        ``m2 = 1.5`` kg), ``diag(0.012, 0.012, 0.022)`` and ``diag(0.015, 0.015, 0.0275)``.
    rotors : object, optional
        The rotor geometry (arm length, thrust and drag coefficients, motor lag, limits). Not
        used by the rigid-body model; reserved for the rotor-level plant. Default ``None``.

    Raises
    ------
    TypeError, ValueError
        An inertia that is not a 3-vector or 3x3 matrix of finite numbers, not symmetric, not
        positive definite, out of :data:`INERTIA_RANGE`, or not a rigid body's (triangle
        inequality); the message names ``VehicleParams.inertia[i]`` and the value.

    Examples
    --------
    >>> import tetherbar as tb
    >>> from tetherbar.rigid import VehicleParams
    >>> v = VehicleParams()
    >>> v.J(0)[2][2], v.J(1)[0][0]
    (0.022, 0.015)
    >>> VehicleParams(inertia=((1.0, 1.0, 2.0), [[1, 0, 0], [0, 1, 0], [0, 0, 1]])).J(0)[2]
    (0.0, 0.0, 2.0)
    """

    inertia: tuple[Matrix3, Matrix3] = dataclasses.field(
        default_factory=lambda: VehicleParams.inertias_for_masses(1.2, 1.5)
    )
    rotors: Any = None

    def __post_init__(self) -> None:
        value = self.inertia
        if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 2:
            raise ValueError(
                f"VehicleParams.inertia must be a pair (J1, J2) of 3x3 matrices or 3-vectors, "
                f"kg m^2, got {shorten(value)}"
            )
        checked = tuple(_inertia_matrix(f"VehicleParams.inertia[{i}]", value[i]) for i in (0, 1))
        object.__setattr__(self, "inertia", checked)

    @staticmethod
    def inertias_for_masses(m1: float, m2: float) -> tuple[Matrix3, Matrix3]:
        """The default frame's inertias (:data:`INERTIA_PER_KG`) for vehicle masses in kg."""
        out: list[Matrix3] = []
        for name, m in (("m1", m1), ("m2", m2)):
            if isinstance(m, bool) or not (
                isinstance(m, numbers.Real) and math.isfinite(m) and m > 0
            ):
                raise ValueError(f"{name} must be a positive mass in kg, got {shorten(m)}")
            d = [round(m * k, 15) for k in INERTIA_PER_KG]
            out.append(((d[0], 0.0, 0.0), (0.0, d[1], 0.0), (0.0, 0.0, d[2])))
        return out[0], out[1]

    @classmethod
    def for_system(cls, params: SystemParams, rotors: Any = None) -> VehicleParams:
        """The default frame scaled to the vehicle masses ``m1, m2`` of ``params``."""
        return cls(inertia=cls.inertias_for_masses(params.m1, params.m2), rotors=rotors)

    def J(self, i: int) -> Matrix3:
        """``J_i`` of vehicle ``i`` (0 or 1) as nested tuples, kg m^2."""
        return self.inertia[i]

    def J_array(self, i: int) -> NDArray[np.float64]:
        """``J_i`` as a (3, 3) array, kg m^2 (a CasADi matrix of symbols in a
        :meth:`symbolic_copy`)."""
        J = self.inertia[i]
        return J if isinstance(J, ca.SX) else np.array(J, dtype=float)

    def J_inverse(self, i: int) -> NDArray[np.float64]:
        """``J_i^-1`` as a (3, 3) array, 1/(kg m^2) (symbols in a :meth:`symbolic_copy`)."""
        inverse = getattr(self, "_inverse", None)
        if inverse is not None:
            return inverse[i]
        return np.asarray(np.linalg.inv(self.J_array(i)), dtype=np.float64)

    def symbolic_copy(
        self, prefix: str = "vehicles"
    ) -> tuple[VehicleParams, Any, list[float], Any]:
        """A copy whose ``J_i`` and ``J_i^-1`` are CasADi symbols (one per distinct nonzero
        entry of the symmetric matrices), for graphs with the numbers as an input: ``(copy,
        symbols, values, pattern)``, ``pattern`` the nonzero entries (part of a structure:
        diagonal inertias keep the folded graphs' operations)."""
        copy = object.__new__(VehicleParams)
        syms: list[Any] = []
        values: list[float] = []
        pattern: list[tuple[tuple[int, int], ...]] = []
        mats: dict[str, list[Any]] = {"J": [], "J_inv": []}
        for i in range(2):
            for kind, M in (("J", self.J_array(i)), ("J_inv", self.J_inverse(i))):
                S = ca.SX.zeros(3, 3)
                entries = tuple((a, b) for a in range(3) for b in range(a, 3) if M[a, b] != 0.0)
                for a, b in entries:
                    sym = ca.SX.sym(f"{prefix}.{kind}{i + 1}[{a},{b}]")
                    S[a, b] = S[b, a] = sym
                    syms.append(sym)
                    values.append(float(M[a, b]))
                mats[kind].append(S)
                pattern.append(entries)
        object.__setattr__(copy, "inertia", tuple(mats["J"]))
        object.__setattr__(copy, "rotors", self.rotors)
        object.__setattr__(copy, "_inverse", tuple(mats["J_inv"]))
        return copy, ca.vertcat(*syms), values, tuple(pattern)


# --- NumPy helpers on the 48-state -------------------------------------------------------


def _leading(x: ArrayLike, name: str = "x") -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != X_RIGID_SIZE:
        raise ValueError(f"{name} must have shape (..., {X_RIGID_SIZE}), got shape {arr.shape}")
    return arr


def rotations(x: ArrayLike) -> NDArray[np.float64]:
    """``(R_1, R_2)`` stacked, shape ``(..., 2, 3, 3)`` (works on time-major arrays too)."""
    arr = _leading(x)
    return np.stack([arr[..., XR.R1], arr[..., XR.R2]], axis=-2).reshape(*arr.shape[:-1], 2, 3, 3)


def body_rates(x: ArrayLike) -> NDArray[np.float64]:
    """``(Omega_1, Omega_2)`` stacked, shape ``(..., 2, 3)``, rad/s (body frames)."""
    arr = _leading(x)
    return np.stack([arr[..., XR.Omega1], arr[..., XR.Omega2]], axis=-2)


def thrust_directions(x: ArrayLike) -> NDArray[np.float64]:
    """``r_i = R_i e3`` stacked, shape ``(..., 2, 3)``."""
    return rotations(x)[..., :, 2]


def heading_axes(x: ArrayLike) -> NDArray[np.float64]:
    """``b_i = R_i e1`` stacked, shape ``(..., 2, 3)``."""
    return rotations(x)[..., :, 0]


def world_rates(x: ArrayLike) -> NDArray[np.float64]:
    """``varpi_i = R_i Omega_i`` stacked, shape ``(..., 2, 3)``, rad/s (world frame)."""
    return np.einsum("...ij,...j->...i", rotations(x), body_rates(x))


def zbar_of(x: ArrayLike) -> NDArray[np.float64]:
    """``zbar = (z, r_1, r_2)``, shape ``(..., 30)``: the step-4 state of a rigid-vehicle state."""
    arr = _leading(x)
    r = thrust_directions(arr)
    return np.concatenate([arr[..., XR.z], r[..., 0, :], r[..., 1, :]], axis=-1)


@functools.lru_cache(maxsize=1)
def _rotation_function() -> ca.Function:
    r, c = ca.SX.sym("r", 3), ca.SX.sym("c", 3)
    return ca.Function("rotation_from_thrust", [r, c], [row_major(sym.rotation_from_thrust(r, c))])


def rotation_from_thrust(r: ArrayLike, psi: float = 0.0) -> NDArray[np.float64]:
    """The rotation with thrust axis ``r`` and heading ``psi`` (rad), shape (3, 3).

    ``R = [h, r x h, r]`` with ``h = nrm(Pi(r) c)`` and ``c = (cos psi, sin psi, 0)``
    (theory §9.2): the heading axis ``b = R e1`` is the desired one, the yaw error is zero.

    Raises
    ------
    ValueError
        ``r`` is not a finite 3-vector of norm 1 (to 1e-9), or ``Pi(r) c`` vanishes (``r``
        horizontal and along ``c``: the heading is undefined).
    """
    ra = check_vector("r", r, 3)
    if abs(np.linalg.norm(ra) - 1.0) > 1e-9:
        raise ValueError(f"r must be a unit vector, got {shorten(ra)} of norm {np.linalg.norm(ra)}")
    psi_f = float(psi)
    if not math.isfinite(psi_f):
        raise ValueError(f"psi must be a finite angle in rad, got {shorten(psi)}")
    c = np.array([math.cos(psi_f), math.sin(psi_f), 0.0])
    if np.linalg.norm(c - ra * (ra @ c)) < 1e-9:
        raise ValueError(
            f"the heading psi = {psi_f:g} rad is undefined for the thrust axis r = {shorten(ra)}: "
            "r is horizontal and along (cos psi, sin psi, 0)"
        )
    return np.asarray(_rotation_function()(ra, c), dtype=float).reshape(3, 3)


def rigid_state(
    zbar: ArrayLike,
    headings: ArrayLike = (0.0, 0.0),
    Omega: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """The 48-state with the thrust directions of ``zbar`` and the given headings.

    Parameters
    ----------
    zbar : ndarray, shape (30,)
        ``(z, r_1, r_2)``; ``r_i`` unit vectors.
    headings : pair of float
        ``(psi_1, psi_2)``, rad: ``R_i`` of :func:`rotation_from_thrust` (zero yaw error
        with respect to these headings).
    Omega : ndarray, shape (2, 3), optional
        Body angular velocities, rad/s. Default zero.

    Returns
    -------
    ndarray, shape (48,)
    """
    zb = check_vector("zbar", zbar, ZBAR_SIZE)
    psi = check_vector("headings", headings, 2)
    Om = np.zeros(6) if Omega is None else stack_pairs("Omega", Omega, check=True)
    Rs = [rotation_from_thrust(thrust_direction(zb, i), psi[i]) for i in (0, 1)]
    return np.concatenate([z_of(zb), Rs[0].ravel(), Rs[1].ravel(), Om])


def _nearest_rotation(M: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation nearest to ``M`` in the Frobenius norm (polar factor, by SVD)."""
    U_, _, Vt = np.linalg.svd(M)
    D = np.ones(3)
    D[2] = np.sign(np.linalg.det(U_ @ Vt))
    return (U_ * D) @ Vt


def project_rotations(x: ArrayLike) -> NDArray[np.float64]:
    """``x`` with each ``R_i`` replaced by the nearest rotation matrix (the polar factor).

    The projection onto SO(3) used between integration steps: rotations are fixed points, and
    a matrix off SO(3) by ``e`` moves by ``O(e)``. ``z`` and ``Omega_i`` are kept.
    """
    arr = check_vector("x", x, X_RIGID_SIZE).copy()
    for s in XR.R:
        arr[s] = _nearest_rotation(arr[s].reshape(3, 3)).ravel()
    return arr


def orthogonality_drift(x: ArrayLike) -> Any:
    """``max_i |R_i^T R_i - I|`` (largest entry), the distance of ``x`` from SO(3) x SO(3).

    Works on ``(48,)`` (returns a float) and on time-major ``(N, 48)`` arrays (returns (N,)).
    """
    R = rotations(x)
    err = np.abs(np.einsum("...ki,...kj->...ij", R, R) - np.eye(3)).max(axis=(-1, -2, -3))
    return float(err) if np.ndim(err) == 0 else err
