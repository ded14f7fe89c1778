"""State layouts (theory §2.2, §9.1): the one place that knows the slices of the state vectors.

``z  (24) = (p, n, p1, p2, v, omega, v1, v2)``: bar position and direction, vehicle positions,
bar linear and angular velocity, vehicle velocities (layout :data:`Z`).

``zbar (30) = (z, r1, r2)``: with the vehicles' thrust directions (layout :data:`ZBAR`).

``x  (24) = (p, v, n, omega, n1, n2, omega1, omega2)``: cascade coordinates (layout :data:`X`);
``x1`` (its first 12 entries) is the bar's state and ``y = (x1, n1, n2)`` (18).

``x  (48) = (z, R1, R2, Omega1, Omega2)``: the state with rigid vehicles (layout :data:`XR`),
``R_i`` row-major, ``Omega_i`` in the body frame.

Per-vehicle pairs of 3-vectors (forces ``u``, rates ``omega_r``, ``tau``) are stacked as (6,)
vectors with the slices :data:`PAIR`; the cascade input ``nu = (T1, T2, tau1, tau2)`` (8) has
the layout :data:`NU`.

The accessors below take NumPy arrays, also time-major ones (``(..., size)``); symbolic code
indexes with the layouts' named slices (``z[Z.p]``).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Z_SIZE",
    "ZBAR_SIZE",
    "X_SIZE",
    "X_RIGID_SIZE",
    "NU_SIZE",
    "Z",
    "ZBAR",
    "X",
    "XR",
    "NU",
    "PAIR",
    "pair",
    "as_float_array",
    "check_vector",
    "check_number",
    "shorten",
    "bar_position",
    "bar_direction",
    "vehicle_positions",
    "bar_velocity",
    "bar_angular_velocity",
    "vehicle_velocities",
    "thrust_directions",
    "z_of",
    "z_from_blocks",
    "with_thrust_directions",
    "thrust_direction",
    "bar_state",
    "cable_directions",
    "cable_rates",
]

Z_SIZE = 24
ZBAR_SIZE = 30
X_SIZE = 24
X_RIGID_SIZE = 48
NU_SIZE = 8


class _Layout:
    """Named slices of a flat state vector."""

    def __init__(self, size: int, **slices: slice) -> None:
        self.size = size
        self.names = tuple(slices)
        for name, s in slices.items():
            setattr(self, name, s)

    def __repr__(self) -> str:
        return f"_Layout(size={self.size}, names={self.names})"


#: Slices of ``z`` (theory §2.2).
Z: Any = _Layout(
    Z_SIZE,
    p=slice(0, 3),
    n=slice(3, 6),
    p1=slice(6, 9),
    p2=slice(9, 12),
    v=slice(12, 15),
    omega=slice(15, 18),
    v1=slice(18, 21),
    v2=slice(21, 24),
)
#: Slices of ``zbar``: those of ``z`` and the thrust directions.
ZBAR: Any = _Layout(
    ZBAR_SIZE,
    **{name: getattr(Z, name) for name in Z.names},
    z=slice(0, 24),
    r1=slice(24, 27),
    r2=slice(27, 30),
)
#: Slices of the cascade coordinates ``x``.
X: Any = _Layout(
    X_SIZE,
    p=slice(0, 3),
    v=slice(3, 6),
    n=slice(6, 9),
    omega=slice(9, 12),
    n1=slice(12, 15),
    n2=slice(15, 18),
    omega1=slice(18, 21),
    omega2=slice(21, 24),
    x1=slice(0, 12),
    y=slice(0, 18),
)


class _RigidLayout(_Layout):
    """Named slices of the 48-entry rigid-vehicle state, with ``R`` and ``Omega`` by vehicle."""

    def __init__(self) -> None:
        R1, R2, Omega1, Omega2 = slice(24, 33), slice(33, 42), slice(42, 45), slice(45, 48)
        super().__init__(X_RIGID_SIZE, z=slice(0, 24), R1=R1, R2=R2, Omega1=Omega1, Omega2=Omega2)
        #: ``(R_1, R_2)`` and ``(Omega_1, Omega_2)`` by vehicle index.
        self.R = (R1, R2)
        self.Omega = (Omega1, Omega2)
        #: ``(z, R_1, R_2)``: everything but the body rates.
        self.pose = slice(0, 42)

    def __repr__(self) -> str:
        return f"XR(size={self.size}, names={self.names})"


#: Slices of the rigid-vehicle state ``x`` (48,): ``z``, ``R1``, ``R2`` (row-major),
#: ``Omega1``, ``Omega2`` (body frame); ``R`` and ``Omega`` index them by vehicle.
XR: Any = _RigidLayout()

#: The slices of the two vehicles' 3-vectors in a stacked (6,) pair (``u``, ``tau``, ...).
PAIR = (slice(0, 3), slice(3, 6))

#: Slices of the cascade input ``nu = (T1, T2, tau1, tau2)`` (8,); ``tau`` is both ``tau_i``.
NU: Any = _Layout(NU_SIZE, T=slice(0, 2), tau=slice(2, 8), tau1=slice(2, 5), tau2=slice(5, 8))


#: The longest representation of a received value an error message echoes, characters.
ECHO_LIMIT = 80


def shorten(value: Any, limit: int = ECHO_LIMIT) -> str:
    """``repr(value)``, cut to at most ``limit`` characters, for error messages.

    Large arrays are summarised without formatting every element (a 40 MB value is never
    turned into a 40 MB string).
    """
    if isinstance(value, np.ndarray) and value.size > 16:
        text = f"array of shape {value.shape} and dtype {value.dtype}"
    else:
        try:
            with np.printoptions(threshold=16, edgeitems=3):
                text = repr(value)
        except Exception:  # noqa: BLE001 - a repr that fails is still a value to name
            text = f"<{type(value).__name__} object>"
    if len(text) > limit:
        text = text[: limit - 12] + f"... ({type(value).__name__})"
    return text


#: The longest file path a message repeats whole (Linux's ``PATH_MAX``).
PATH_CHARS = 4096


def show_path(path: Any) -> str:
    """A file or directory name for a message, as the user gave it: a path is their own name
    for a file, so it is not cut like a value, unless it is longer than any path can be
    (:data:`PATH_CHARS`)."""
    text = str(path)
    return text if len(text) <= PATH_CHARS else f"{text[:ECHO_LIMIT]}... ({len(text)} characters)"


def as_float_array(
    name: str, value: Any, expected: str, error: type[Exception] = ValueError
) -> NDArray[np.float64]:
    """``value`` as a float array, else ``error``: "``name`` must be ``expected``, got ...".

    Only the conversion is checked; the shape and the values are the caller's.
    """
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise error(f"{name} must be {expected}, got {shorten(value)}") from exc


def check_vector(name: str, value: ArrayLike, sizes: int | tuple[int, ...]) -> NDArray[np.float64]:
    """Return ``value`` as a finite float array of one of the expected lengths, or raise.

    Parameters
    ----------
    name : str
        The argument's name, for the message.
    value : array_like
        The value received.
    sizes : int or tuple of int
        The accepted lengths of the flat vector.

    Raises
    ------
    ValueError
        ``value`` is not numeric, has another shape or a non-finite entry.
    """
    accepted = (sizes,) if isinstance(sizes, int) else tuple(sizes)
    expected = " or ".join(f"({s},)" for s in accepted)
    if isinstance(value, str | bytes):
        raise ValueError(
            f"{name} must be a numeric array of shape {expected}, got {shorten(value)}"
        )
    arr = as_float_array(name, value, f"a numeric array of shape {expected}")
    if arr.ndim != 1 or arr.shape[0] not in accepted:
        raise ValueError(f"{name} must have shape {expected}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr))
        raise ValueError(
            f"{name} must be finite, got non-finite entries at indices {bad.tolist()} "
            f"(values {arr[bad].tolist()})"
        )
    return arr


def check_number(
    name: str,
    value: Any,
    *,
    minimum: float = 0.0,
    inclusive: bool = False,
    maximum: float | None = None,
    integer: bool = False,
    allow_inf: bool = False,
    optional: bool = False,
) -> Any:
    """Return ``value`` as a float (or int) if it is a number in range, or raise.

    The one check of a scalar argument of the public API: a real number (a Python or NumPy
    number, not a string or a bool), finite unless ``allow_inf``, above ``minimum``
    (``>= minimum`` with ``inclusive``), at most ``maximum`` when given, whole when
    ``integer``.

    Parameters
    ----------
    name : str
        The argument's name (or ``Class.field``), for the message.
    value : object
        The value received.
    optional : bool
        ``None`` is accepted (and returned).

    Returns
    -------
    float or int or None

    Raises
    ------
    TypeError
        ``value`` is not a real number (or not an integer when ``integer``).
    ValueError
        ``value`` is out of range or not finite.

    Examples
    --------
    >>> check_number("t_final", 2)
    2.0
    >>> check_number("t_final", -1.0)
    Traceback (most recent call last):
    ...
    ValueError: t_final must be a finite number > 0, got -1.0
    """
    if value is None and optional:
        return None
    kind = "an integer" if integer else "a real number"
    ok_type = isinstance(value, numbers.Integral if integer else numbers.Real)
    if isinstance(value, bool | np.bool_) or not ok_type:
        raise TypeError(
            f"{name} must be {kind}{' or None' if optional else ''}, got {shorten(value)} "
            f"of type {type(value).__name__}"
        )
    v: Any = int(value) if integer else float(value)
    bound = f"{'>=' if inclusive else '>'} {minimum:g}"
    if maximum is not None:
        bound += f" and <= {maximum:g}"
    what = (
        "an integer " if integer else ("a number " if allow_inf else "a finite number ")
    ) + bound
    if not integer and (math.isnan(v) or (math.isinf(v) and not (allow_inf and v > 0))):
        raise ValueError(f"{name} must be {what}, got {shorten(value)}")
    if (v < minimum if inclusive else v <= minimum) or (maximum is not None and v > maximum):
        raise ValueError(f"{name} must be {what}, got {shorten(value)}")
    return v


def pair(v: Any) -> tuple[Any, Any]:
    """The two 3-vectors of a stacked (6,) pair, ``(v[PAIR[0]], v[PAIR[1]])``.

    Works on NumPy arrays (along the last axis) and on CasADi column vectors.
    """
    if isinstance(v, np.ndarray):
        return v[..., PAIR[0]], v[..., PAIR[1]]
    return v[PAIR[0]], v[PAIR[1]]


def bar_position(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """``p``, the bar's centre of mass, m (works on ``z`` or ``zbar``, also time-major)."""
    return z[..., Z.p]


def bar_direction(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """``n``, the unit bar direction."""
    return z[..., Z.n]


def vehicle_positions(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(p1, p2)`` stacked, shape ``(..., 2, 3)``, m."""
    return np.stack([z[..., Z.p1], z[..., Z.p2]], axis=-2)


def bar_velocity(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """``v``, m/s."""
    return z[..., Z.v]


def bar_angular_velocity(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """``omega``, rad/s."""
    return z[..., Z.omega]


def vehicle_velocities(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(v1, v2)`` stacked, shape ``(..., 2, 3)``, m/s."""
    return np.stack([z[..., Z.v1], z[..., Z.v2]], axis=-2)


def thrust_directions(zbar: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(r1, r2)`` stacked, shape ``(..., 2, 3)`` (``zbar`` only)."""
    return np.stack([zbar[..., ZBAR.r1], zbar[..., ZBAR.r2]], axis=-2)


def z_of(zbar: NDArray[np.float64]) -> NDArray[np.float64]:
    """``z`` (24,), the first entries of ``zbar`` (30,) or of a rigid-vehicle state (48,)."""
    return zbar[..., ZBAR.z]


def z_from_blocks(
    p: ArrayLike, n: ArrayLike, p_i: ArrayLike, v: ArrayLike, omega: ArrayLike, v_i: ArrayLike
) -> NDArray[np.float64]:
    """``z`` (24,) from its blocks, the inverse of the accessors above: ``p``, ``n``, ``v``,
    ``omega`` (3,) and the vehicles' ``p_i``, ``v_i`` stacked (2, 3)."""
    z = np.empty(Z_SIZE)
    z[Z.p], z[Z.n], z[Z.v], z[Z.omega] = p, n, v, omega
    (z[Z.p1], z[Z.p2]), (z[Z.v1], z[Z.v2]) = np.reshape(p_i, (2, 3)), np.reshape(v_i, (2, 3))
    return z


def thrust_direction(zbar: NDArray[np.float64], i: int) -> NDArray[np.float64]:
    """``r_i`` of vehicle ``i`` (0 or 1) from ``zbar`` (30,)."""
    return zbar[..., (ZBAR.r1, ZBAR.r2)[i]]


def with_thrust_directions(z: ArrayLike, r: ArrayLike) -> NDArray[np.float64]:
    """``zbar = (z, r1, r2)`` (30,) from ``z`` (24,) and ``r`` (2, 3) or (6,)."""
    za = np.asarray(z, dtype=float)
    ra = np.asarray(r, dtype=float).reshape(*za.shape[:-1], 6)
    return np.concatenate([za[..., ZBAR.z], ra], axis=-1)


def bar_state(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``x1 = (p, v, n, omega)`` (12,) of the cascade coordinates ``x`` (24,)."""
    return x[..., X.x1]


def cable_directions(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(n1, n2)`` of the cascade coordinates ``x`` (24,), stacked, shape ``(..., 2, 3)``."""
    return np.stack([x[..., X.n1], x[..., X.n2]], axis=-2)


def cable_rates(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(omega1, omega2)`` of the cascade coordinates ``x`` (24,), stacked, ``(..., 2, 3)``."""
    return np.stack([x[..., X.omega1], x[..., X.omega2]], axis=-2)
