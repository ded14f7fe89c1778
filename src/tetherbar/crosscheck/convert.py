"""tetherbar's state ``z`` and MuJoCo's joint coordinates ``qpos, qvel``: the conversion's maths.

MuJoCo describes the bar by a free joint (position, orientation quaternion; linear velocity in
the world frame, angular velocity in the body frame) whose local ``x`` axis is ``n``; a rigid
cable by a ball joint relative to the bar (quaternion, angular velocity in the cable's frame)
whose local ``z`` axis is ``n_i``; a vehicle of the slack variant by its own free joint.
tetherbar's ``z`` has no spins about the bar's or the cables' own axes: they are set to zero
one way and dropped the other (:mod:`tetherbar.crosscheck.plant`).

The quaternions are MuJoCo's ``(w, x, y, z)``. The slices below name MuJoCo's layouts of a
joint's coordinates, of :func:`mujoco.mj_objectVelocity`'s output and of ``xfrc_applied``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import CONSTRAINTS, MANIFOLD_RTOL, check_admissible, constraint_residual
from ..params import SystemParams
from ..state import check_vector
from .mjcf import Variant

__all__ = [
    "E1",
    "E3",
    "FREE_POSITION",
    "FREE_QUATERNION",
    "FREE_LINEAR",
    "FREE_ANGULAR",
    "BALL_QUATERNION",
    "BALL_ANGULAR",
    "OBJECT_ANGULAR",
    "OBJECT_LINEAR",
    "WRENCH_FORCE",
    "IDENTITY",
    "at",
    "quat_from_to",
    "quat_matrix",
    "quat_multiply",
    "quat_conjugate",
    "bar_pose",
    "cable_joint",
    "check_initial_state",
]

E1 = np.array([1.0, 0.0, 0.0])
E3 = np.array([0.0, 0.0, 1.0])
#: The identity rotation.
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])

#: A free joint's ``qpos``: position, then orientation; its ``qvel``: linear velocity (world
#: frame), then angular velocity (body frame).
FREE_POSITION, FREE_QUATERNION = slice(0, 3), slice(3, 7)
FREE_LINEAR, FREE_ANGULAR = slice(0, 3), slice(3, 6)
#: A ball joint's ``qpos`` (quaternion) and ``qvel`` (angular velocity, child frame).
BALL_QUATERNION, BALL_ANGULAR = slice(0, 4), slice(0, 3)
#: :func:`mujoco.mj_objectVelocity` and ``mj_objectAcceleration``: rotational, then linear.
OBJECT_ANGULAR, OBJECT_LINEAR = slice(0, 3), slice(3, 6)
#: A row of ``xfrc_applied``: force, then torque.
WRENCH_FORCE = slice(0, 3)


def at(address: int, part: slice) -> slice:
    """The slice ``part`` of a joint's coordinates that start at ``address``."""
    return slice(address + part.start, address + part.stop)


def quat_multiply(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The Hamilton product ``a b``."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_conjugate(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The inverse rotation of a unit quaternion."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation matrix of a unit quaternion."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_from_to(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion of a rotation taking unit ``a`` to unit ``b``.

    The smallest one when ``a . b >= 0``; otherwise a half turn followed by the smallest
    rotation from ``-a``, accurate to rounding even for nearly opposite vectors (the spin about
    ``b`` is then arbitrary, which no caller depends on).
    """
    c = float(a @ b)
    if c < 0.0:
        # near antiparallel, 1 + c cancels: turn a half way round first (a -> -a, about an axis
        # normal to a), then take the well-conditioned smallest rotation from -a to b
        helper = E1 if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = np.cross(a, helper)
        half_turn = np.concatenate([[0.0], axis / np.linalg.norm(axis)])
        return quat_multiply(quat_from_to(-a, b), half_turn)
    q = np.concatenate([[1.0 + c], np.cross(a, b)])
    return q / np.linalg.norm(q)


def bar_pose(n: NDArray[np.float64], omega: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """``(q, n, omega, omega_local)``: the bar's orientation ``q`` (local ``x`` along ``n``),
    the unit ``n``, the spin-free angular velocity and the same in the bar's frame."""
    n = n / np.linalg.norm(n)
    omega = omega - n * (n @ omega)
    q = quat_from_to(E1, n)
    return q, n, omega, quat_matrix(q).T @ omega


def cable_joint(
    q_bar: NDArray[np.float64],
    n: NDArray[np.float64],
    v: NDArray[np.float64],
    omega: NDArray[np.float64],
    a_i: NDArray[np.float64],
    v_i: NDArray[np.float64],
    d_i: float,
    l_i: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ball joint of a rigid cable: its orientation relative to the bar and its angular
    velocity relative to the bar, in the cable's frame.

    ``a_i = p_i - p - d_i n`` is the cable (attachment point to vehicle). The cable's absolute
    angular velocity is ``omega_i = n_i x (v_i - v - d_i omega x n)/l_i`` (spin-free,
    theory §2.3).
    """
    n_i = a_i / np.linalg.norm(a_i)
    q_cable = quat_from_to(E3, n_i)
    b_i = v_i - v - d_i * np.cross(omega, n)
    omega_i = np.cross(n_i, b_i) / l_i
    q_rel = quat_multiply(quat_conjugate(q_bar), q_cable)
    return q_rel / np.linalg.norm(q_rel), quat_matrix(q_cable).T @ (omega_i - omega)


#: The entries of :func:`tetherbar.model.constraint_residual` that hold in the slack variant:
#: the unit vectors (``|n| = 1``, ``|r_i| = 1``), and the cables no longer than ``l_i`` (a
#: vehicle may be nearer to its attachment point, or move along its cable).
_UNIT_ENTRIES = (0, 6, 7)
_CABLE_ENTRIES = (1, 2)


def check_initial_state(
    params: SystemParams, name: str, value: ArrayLike, variant: Variant, sizes: Any
) -> NDArray[np.float64]:
    """The initial state as a float array if the MuJoCo model ``variant`` can start there.

    The rigid variant: on tetherbar's constraint manifold
    (:func:`tetherbar.model.check_admissible`). The slack variant: unit ``n`` (and ``r_i``),
    each vehicle at most ``l_i`` from its attachment point (to
    :data:`tetherbar.model.MANIFOLD_RTOL`); the bar's spin about its axis is dropped.

    Raises
    ------
    ValueError
        Naming ``name``, the constraint that is off, its value and what is expected.
    """
    if variant == "rigid":
        return check_admissible(params, name, value, sizes)
    arr = check_vector(name, value, sizes)
    residual = np.asarray(constraint_residual(params, arr), dtype=float)
    lengths = (params.l1, params.l2)
    parts = []
    for k in _UNIT_ENTRIES:
        if k < residual.size and not abs(residual[k]) <= MANIFOLD_RTOL:
            what, expr = CONSTRAINTS[k][:2]
            parts.append(f"{what}: {expr} = {1.0 + residual[k]:.10g}, expected 1")
    for i, k in enumerate(_CABLE_ENTRIES):
        if not residual[k] <= MANIFOLD_RTOL * lengths[i]:
            expr = CONSTRAINTS[k][1]
            parts.append(
                f"vehicle {i + 1} is farther from its attachment point than the cable is long: "
                f"{expr} = {lengths[i] + residual[k]:.10g} m, expected at most "
                f"l{i + 1} = {lengths[i]:g} m"
            )
    if parts:
        raise ValueError(
            f"{name} cannot start the slack variant: " + "; ".join(parts) + ". Build it with "
            "tetherbar.transforms.admissible_state, or move the vehicles nearer to the bar"
        )
    return arr
