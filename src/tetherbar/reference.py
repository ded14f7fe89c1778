"""Desired bar poses ``(p*(t), n*(t))`` with exact derivatives (theory §4.1, §4.5).

A reference is a pair of functions of time written with operations that work on floats and on
CasADi symbols: arithmetic, ``**``, and NumPy's ``np.sin``, ``np.cos``, ``np.exp``,
``np.sqrt``, ``np.tanh``... (NumPy forwards them to CasADi's methods), or ``casadi``'s own
functions (``casadi.if_else`` for piecewise definitions). The controller differentiates them by
automatic differentiation, never by finite differences; the controller needs derivatives of
order 5 of ``p*`` and ``n*`` (order 4 for the fully actuated loop).

Examples
--------
>>> import numpy as np
>>> import tetherbar as tb
>>> ref = tb.reference.PoseReference(
...     position=lambda t: [np.cos(t), np.sin(t), 1.0],
...     direction=lambda t: [-np.sin(t), np.cos(t), 0.0],
... )
>>> ref.evaluate(0.0, order=1)["p"][1] + 0.0  # p*'(0)
array([0., 1., 0.])
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .state import as_float_array, shorten

__all__ = [
    "ReferenceError_",
    "PoseReference",
    "Circle",
    "FigureEight",
    "Hover",
    "PointToPoint",
    "REQUIRED_ORDER",
    "UNIT_TOLERANCE",
]

#: Derivative order of ``p*`` and ``n*`` that the vehicle controller needs (theory §4.1).
REQUIRED_ORDER = 5
#: Largest ``| |n*(t)| - 1 |`` accepted: ``n*`` must be a unit vector to rounding.
UNIT_TOLERANCE = 1e-9

Sym = Any
TimeFunction = Callable[[Any], Sequence[Any] | Any]


class ReferenceError_(ValueError):
    """A reference that the controller cannot use (not unit, not smooth enough, not symbolic)."""


def _call(f: TimeFunction, t: Any) -> Any:
    # NumPy's ufuncs on CasADi symbols work (they forward to CasADi's methods); CasADi >= 3.7
    # warns about that legacy path on first use, which is the behaviour relied on here.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        return f(t)


def _as_column(value: Any, what: str) -> Sym:
    if isinstance(value, ca.SX | ca.MX | ca.DM):
        col = ca.vec(value)
    else:
        try:
            col = ca.vertcat(*[ca.SX(c) if not isinstance(c, ca.SX) else c for c in value])
        except Exception as exc:  # noqa: BLE001 - any failure means "not 3 components"
            raise ReferenceError_(
                f"{what} must return 3 components (a list or a CasADi vector), got {value!r}"
            ) from exc
    if col.shape != (3, 1):
        raise ReferenceError_(f"{what} must return 3 components, got shape {col.shape}")
    return col


class PoseReference:
    """A desired bar pose from two functions of time, with exact derivatives.

    Parameters
    ----------
    position : callable
        ``t -> p*(t)``, 3 components, m.
    direction : callable
        ``t -> n*(t)``, 3 components, a unit vector for every ``t``.
    name : str, optional
        Shown in reports.
    check_times : sequence of float, optional
        Times at which the reference is checked on construction (unit ``n*``, finite
        derivatives up to :data:`REQUIRED_ORDER`). Default: 41 points in ``[0, 30] s``.

    Raises
    ------
    ReferenceError_
        A function does not work on CasADi symbols, ``n*`` is not unit, or a derivative up to
        the required order is not finite at a check time.
    """

    def __init__(
        self,
        position: TimeFunction,
        direction: TimeFunction,
        *,
        name: str = "custom",
        check_times: Sequence[float] | NDArray[np.float64] | None = None,
    ) -> None:
        if not isinstance(name, str):
            raise TypeError(f"name must be a string, got {shorten(name)}")
        if not (callable(position) and callable(direction)):
            raise TypeError(
                "position and direction must be functions of t, got "
                f"{type(position).__name__} and {type(direction).__name__}"
            )
        self.name = name
        self._position = position
        self._direction = direction
        t = ca.SX.sym("t")
        try:
            p = _as_column(_call(position, t), "position")
            n = _as_column(_call(direction, t), "direction")
        except ReferenceError_:
            raise
        except Exception as exc:  # noqa: BLE001
            raise ReferenceError_(
                "the reference functions must accept a CasADi symbol for t: use arithmetic, "
                "np.sin/np.cos/np.exp/np.sqrt (which NumPy forwards to CasADi) or casadi's "
                f"functions, not math.* or Python branching on t ({type(exc).__name__}: {exc})"
            ) from exc
        self._t = t
        self._p = p
        self._n = n
        p_derivs, n_derivs = [p], [n]
        for _ in range(REQUIRED_ORDER + 1):
            p_derivs.append(ca.jacobian(p_derivs[-1], t))
            n_derivs.append(ca.jacobian(n_derivs[-1], t))
        self._derivs = ca.Function(
            "reference_derivatives", [t], [ca.horzcat(*p_derivs), ca.horzcat(*n_derivs)]
        )
        if check_times is None:
            times = np.linspace(0.0, 30.0, 41)
        else:
            times = as_float_array(
                "check_times", check_times, "a sequence of times (s)", ReferenceError_
            )
            if times.ndim != 1 or times.size == 0 or not np.all(np.isfinite(times)):
                raise ReferenceError_(
                    f"check_times must be a non-empty sequence of finite times (s), got "
                    f"{shorten(check_times)}"
                )
        self._check(times)

    # -- symbolic access, used by the controller ---------------------------------------------

    def position(self, t: Sym) -> Sym:
        """``p*(t)`` as a CasADi column for a symbolic (or numeric) ``t``."""
        return _as_column(_call(self._position, t), "position")

    def direction(self, t: Sym) -> Sym:
        """``n*(t)`` as a CasADi column."""
        return _as_column(_call(self._direction, t), "direction")

    def signals(self, t: Sym) -> dict[str, Sym]:
        """``p*, p*', p*'', n*, n*', n*''`` as expressions of ``t`` (exact derivatives)."""
        p = self.position(t)
        n = self.direction(t)
        p_dot = ca.jacobian(p, t)
        n_dot = ca.jacobian(n, t)
        return {
            "p": p,
            "p_dot": p_dot,
            "p_ddot": ca.jacobian(p_dot, t),
            "n": n,
            "n_dot": n_dot,
            "n_ddot": ca.jacobian(n_dot, t),
        }

    # -- numeric access ------------------------------------------------------------------------

    def evaluate(self, t: float, order: int = 2) -> dict[str, NDArray[np.float64]]:
        """Numeric ``p*`` and ``n*`` with derivatives up to ``order``, each shape (order+1, 3)."""
        if not 0 <= order <= REQUIRED_ORDER + 1:
            raise ValueError(f"order must be in 0..{REQUIRED_ORDER + 1}, got {order!r}")
        P, N = self._derivs(float(t))
        P, N = np.asarray(P).T, np.asarray(N).T
        return {"p": P[: order + 1], "n": N[: order + 1]}

    def _check(self, times: NDArray[np.float64]) -> None:
        for t in times:
            P, N = self._derivs(float(t))
            P, N = np.asarray(P), np.asarray(N)
            if not (
                np.all(np.isfinite(P[:, : REQUIRED_ORDER + 1]))
                and np.all(np.isfinite(N[:, : REQUIRED_ORDER + 1]))
            ):
                raise ReferenceError_(
                    f"reference {self.name!r}: a derivative of order <= {REQUIRED_ORDER} of "
                    f"p* or n* is not finite at t = {t:g} s; the controller needs "
                    f"{REQUIRED_ORDER} continuous derivatives (math.* functions turn symbols "
                    "into nan: use np.* or casadi.*)"
                )
            length = float(np.linalg.norm(N[:, 0]))
            if abs(length - 1.0) > UNIT_TOLERANCE:
                raise ReferenceError_(
                    f"reference {self.name!r}: n*(t) must be a unit vector, got norm "
                    f"{length!r} at t = {t:g} s"
                )

    def non_finite_at(self, t: float) -> str | None:
        """The first of ``p*, n*`` and their derivatives up to :data:`REQUIRED_ORDER` that is
        not finite at ``t`` (e.g. ``"p*''(t) = [0, 0, nan]"``), or ``None`` if all are."""
        P, N = self._derivs(float(t))
        P, N = np.asarray(P), np.asarray(N)
        for k in range(REQUIRED_ORDER + 1):
            for symbol, values in (("p*", P[:, k]), ("n*", N[:, k])):
                if not np.all(np.isfinite(values)):
                    mark = "'" * k if k <= 2 else f"^({k})"
                    return f"{symbol}{mark}(t) = {np.array2string(values, precision=4)}"
        return None

    @property
    def period(self) -> float | None:
        """The reference's period, s, if it is known to be periodic (``None`` otherwise)."""
        return None

    def describe(self) -> dict[str, Any]:
        """Parameters of the reference, for reports and scenario files."""
        return {"kind": self.name}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.describe()})"

    # -- coefficients: one compiled graph per structure ------------------------------------

    def coefficients(self) -> dict[str, tuple[float, ...]] | None:
        """The numbers of the reference that the compiled engine passes as inputs of its
        generated functions (name -> values), or None when the reference has none (a custom
        one: its functions are its structure, compiled with their numbers folded in)."""
        return None

    def structure(self) -> Hashable:
        """What fixes the reference's graph besides :meth:`coefficients`: the class and its
        discrete choices (a sign, an order). Two references of one structure differ only in
        their coefficients' values. A custom reference is its own structure."""
        return self

    def with_coefficients(self, values: Mapping[str, Any]) -> PoseReference:
        """The same reference with ``values`` (CasADi symbols, by the names of
        :meth:`coefficients`) in place of its coefficients, unchecked (the numbers were checked
        on construction). Only for references with coefficients."""
        raise TypeError(f"{type(self).__name__} has no coefficients")

    def _unchecked(self, position: TimeFunction, direction: TimeFunction) -> PoseReference:
        ref = object.__new__(PoseReference)
        ref.name, ref._position, ref._direction = self.name, position, direction
        return ref


class Circle(PoseReference):
    """The paper's circle: ``p*(t) = radius (cos wt, sin wt, 0) + (0, 0, height)``.

    The bar is normal to the path: ``n*(t) = nrm(e3 x p*'(t)) = -sign(w) (cos wt, sin wt, 0)``.

    Parameters
    ----------
    radius : float
        m, > 0.
    rate : float
        ``w``, rad/s, non-zero (the paper's text: ``2 pi/15``; the authors' run ``2*3.14/15``).
    height : float
        m.
    """

    def __init__(self, radius: float = 2.0, rate: float = 2 * math.pi / 15, height: float = 0.5):
        radius, rate, height = _path_arguments("Circle", "radius", radius, rate, height)
        self.radius, self.rate, self.height = radius, rate, height
        position, direction = self._functions(self.coefficients())
        super().__init__(position=position, direction=direction, name="circle")

    def _functions(self, c: Mapping[str, Any]) -> tuple[TimeFunction, TimeFunction]:
        radius, rate, height = c["radius"][0], c["rate"][0], c["height"][0]
        s = -1.0 if self.rate > 0 else 1.0
        return (
            lambda t: [radius * np.cos(rate * t), radius * np.sin(rate * t), height],
            lambda t: [s * np.cos(rate * t), s * np.sin(rate * t), 0.0 * t],
        )

    def coefficients(self) -> dict[str, tuple[float, ...]]:
        return {"radius": (self.radius,), "rate": (self.rate,), "height": (self.height,)}

    def structure(self) -> Hashable:
        return ("circle", self.rate > 0)

    def with_coefficients(self, values: Mapping[str, Any]) -> PoseReference:
        return self._unchecked(*self._functions(values))

    @property
    def period(self) -> float:
        """One lap, ``2 pi/|w|``, s."""
        return 2 * math.pi / abs(self.rate)

    def describe(self) -> dict[str, Any]:
        return {"kind": "circle", "radius": self.radius, "rate": self.rate, "height": self.height}


class FigureEight(PoseReference):
    """A horizontal figure eight (lemniscate of Gerono), the bar normal to the path.

    ``p*(t) = (a sin wt, a sin wt cos wt, height)``; ``n*(t) = nrm(e3 x p*'(t))``, smooth since
    ``p*'`` never vanishes.

    Parameters
    ----------
    size : float
        ``a``, m, > 0 (half the eight's length).
    rate : float
        ``w``, rad/s, non-zero; one eight takes ``2 pi/|w|`` s.
    height : float
        m.
    """

    def __init__(self, size: float = 1.5, rate: float = 2 * math.pi / 20, height: float = 0.5):
        size, rate, height = _path_arguments("FigureEight", "size", size, rate, height)
        self.size, self.rate, self.height = size, rate, height
        position, direction = self._functions(self.coefficients())
        super().__init__(position=position, direction=direction, name="figure-eight")

    def _functions(self, c: Mapping[str, Any]) -> tuple[TimeFunction, TimeFunction]:
        size, rate, height = c["size"][0], c["rate"][0], c["height"][0]
        s = 1.0 if self.rate > 0 else -1.0

        def direction(t: Any) -> list[Any]:
            # e3 x (cos wt, cos 2wt, 0) = (-cos 2wt, cos wt, 0); its norm is >= 1/sqrt(2)
            a, b = -np.cos(2 * rate * t), np.cos(rate * t)
            length = np.sqrt(a * a + b * b)
            return [s * a / length, s * b / length, 0.0 * t]

        def position(t: Any) -> list[Any]:
            return [
                size * np.sin(rate * t),
                size * np.sin(rate * t) * np.cos(rate * t),
                height + 0.0 * t,
            ]

        return position, direction

    def coefficients(self) -> dict[str, tuple[float, ...]]:
        return {"size": (self.size,), "rate": (self.rate,), "height": (self.height,)}

    def structure(self) -> Hashable:
        return ("figure-eight", self.rate > 0)

    def with_coefficients(self, values: Mapping[str, Any]) -> PoseReference:
        return self._unchecked(*self._functions(values))

    @property
    def period(self) -> float:
        """One lap, ``2 pi/|w|``, s."""
        return 2 * math.pi / abs(self.rate)

    def describe(self) -> dict[str, Any]:
        return {"kind": "figure-eight", "size": self.size, "rate": self.rate, "height": self.height}


def _unit3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    arr = _vec3(name, value)
    length = float(np.linalg.norm(arr))
    if length == 0.0:
        raise ReferenceError_(f"{name} must be non-zero, got {shorten(value)}")
    return arr / length


def _vec3(name: str, value: ArrayLike) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        arr = np.full(0, np.nan)
    if isinstance(value, str | bytes) or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ReferenceError_(f"{name} must be 3 finite numbers, got {shorten(value)}")
    return arr


def _real(name: str, value: Any) -> float:
    """``value`` as a float if it is a real number (not a string, not a bool), else TypeError;
    the ranges are each reference's own checks."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(
            f"{name} must be a real number, got {shorten(value)} of type {type(value).__name__}"
        )
    return float(value)


def _path_arguments(
    kind: str, size_name: str, size: Any, rate: Any, height: Any
) -> tuple[float, float, float]:
    """The size (m, > 0), rate (rad/s, non-zero) and height (m) of a periodic path ``kind``,
    checked; the messages name ``kind`` and the argument."""
    size = _real(f"{kind} {size_name}", size)
    rate, height = _real(f"{kind} rate", rate), _real(f"{kind} height", height)
    if not (math.isfinite(size) and size > 0):
        raise ReferenceError_(f"{kind} {size_name} must be finite and > 0 m, got {size!r}")
    if not (math.isfinite(rate) and rate != 0):
        raise ReferenceError_(f"{kind} rate must be finite and non-zero rad/s, got {rate!r}")
    if not math.isfinite(height):
        raise ReferenceError_(f"{kind} height must be finite, got {height!r}")
    return size, rate, height


class Hover(PoseReference):
    """A constant pose: ``p* = position``, ``n* = nrm(direction)`` (horizontal by default)."""

    def __init__(
        self,
        position: ArrayLike = (0.0, 0.0, 0.5),
        direction: ArrayLike = (1.0, 0.0, 0.0),
    ) -> None:
        p = _vec3("Hover position", position)
        n = _unit3("Hover direction", direction)
        self.position_value, self.direction_value = p, n
        pos_fn, dir_fn = self._functions(self.coefficients())
        super().__init__(position=pos_fn, direction=dir_fn, name="hover")

    @staticmethod
    def _functions(c: Mapping[str, Any]) -> tuple[TimeFunction, TimeFunction]:
        p, n = c["position"], c["direction"]
        return (
            lambda t: [p[0] + 0.0 * t, p[1] + 0.0 * t, p[2] + 0.0 * t],
            lambda t: [n[0] + 0.0 * t, n[1] + 0.0 * t, n[2] + 0.0 * t],
        )

    def coefficients(self) -> dict[str, tuple[float, ...]]:
        return {
            "position": tuple(float(x) for x in self.position_value),
            "direction": tuple(float(x) for x in self.direction_value),
        }

    def structure(self) -> Hashable:
        return ("hover",)

    def with_coefficients(self, values: Mapping[str, Any]) -> PoseReference:
        return self._unchecked(*self._functions(values))

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "hover",
            "position": self.position_value.tolist(),
            "direction": self.direction_value.tolist(),
        }


def smoothstep(tau: Any, order: int) -> Any:
    """The polynomial ``s(tau)`` on ``[0, 1]``, ``s(0) = 0``, ``s(1) = 1``, with derivatives of
    orders ``1..order`` zero at both ends (degree ``2 order + 1``), clamped outside ``[0, 1]``."""
    # s(tau) = tau^(k+1) sum_{j=0}^{k} C(k+j, j) C(2k+1, k-j) (-tau)^j, k = order
    k = order
    x = ca.fmin(ca.fmax(tau, 0.0), 1.0)
    poly = 0.0
    for j in range(k + 1):
        poly = poly + math.comb(k + j, j) * math.comb(2 * k + 1, k - j) * (-x) ** j
    return x ** (k + 1) * poly


class PointToPoint(PoseReference):
    """A smooth move from one pose to another, at rest at both ends.

    ``p*(t) = p0 + s((t - t0)/T) (p1 - p0)`` and ``n*`` turns from ``n0`` to ``n1`` about their
    common normal by the angle ``s((t - t0)/T) angle(n0, n1)``, with :func:`smoothstep` of
    ``order`` (default :data:`REQUIRED_ORDER`, so that every derivative the controller uses is
    continuous at the ends of the move).

    Parameters
    ----------
    start, end : array_like, shape (3,)
        Positions, m.
    t_start : float
        Start of the move, s.
    duration : float
        s, > 0.
    direction_start, direction_end : array_like, shape (3,)
        Bar directions (normalised); not opposite.
    order : int
        Continuity order of the move; must be >= :data:`REQUIRED_ORDER`.
    """

    def __init__(
        self,
        start: ArrayLike = (0.0, 0.0, 0.0),
        end: ArrayLike = (1.0, 0.0, 0.5),
        *,
        t_start: float = 1.0,
        duration: float = 5.0,
        direction_start: ArrayLike = (1.0, 0.0, 0.0),
        direction_end: ArrayLike | None = None,
        order: int = REQUIRED_ORDER,
    ) -> None:
        if isinstance(order, bool) or not isinstance(order, int | np.integer):
            raise TypeError(
                f"PointToPoint order must be an integer, got {shorten(order)} of type "
                f"{type(order).__name__}"
            )
        order = int(order)
        t_start = _real("PointToPoint t_start", t_start)
        duration = _real("PointToPoint duration", duration)
        if order < REQUIRED_ORDER:
            raise ReferenceError_(
                f"PointToPoint order must be >= {REQUIRED_ORDER} (the controller uses "
                f"derivatives up to order {REQUIRED_ORDER} of the reference), got {order!r}"
            )
        if not (math.isfinite(duration) and duration > 0):
            raise ReferenceError_(f"PointToPoint duration must be > 0 s, got {duration!r}")
        if not math.isfinite(t_start):
            raise ReferenceError_(f"PointToPoint t_start must be finite, got {t_start!r}")
        p0, p1 = _vec3("PointToPoint start", start), _vec3("PointToPoint end", end)
        n0 = _unit3("PointToPoint direction_start", direction_start)
        n1 = n0 if direction_end is None else _unit3("PointToPoint direction_end", direction_end)
        cosang = float(np.clip(n0 @ n1, -1.0, 1.0))
        if cosang < -1.0 + 1e-9:
            raise ReferenceError_("PointToPoint directions must not be opposite (no unique turn)")
        angle = math.acos(cosang)
        w = n1 - cosang * n0
        w = w / np.linalg.norm(w) if np.linalg.norm(w) > 1e-12 else np.zeros(3)
        self._describe = {
            "kind": "point-to-point",
            "start": p0.tolist(),
            "end": p1.tolist(),
            "t_start": float(t_start),
            "duration": float(duration),
            "direction_start": n0.tolist(),
            "direction_end": n1.tolist(),
            "order": int(order),
        }

        self._order = order
        self._coefficients: dict[str, tuple[float, ...]] = {
            "start": tuple(float(x) for x in p0),
            "move": tuple(float(x) for x in p1 - p0),
            "t_start": (float(t_start),),
            "duration": (float(duration),),
            "angle": (float(angle),),
            "direction_start": tuple(float(x) for x in n0),
            "turn_axis": tuple(float(x) for x in w),  # n1 - (n0 . n1) n0, normalised
        }
        position, direction = self._functions(self._coefficients)
        super().__init__(
            position=position,
            direction=direction,
            name="point-to-point",
            check_times=np.linspace(0.0, t_start + duration + 1.0, 41),
        )

    def _functions(self, c: Mapping[str, Any]) -> tuple[TimeFunction, TimeFunction]:
        p0, dp, n0, w = c["start"], c["move"], c["direction_start"], c["turn_axis"]
        t_start, duration, angle = c["t_start"][0], c["duration"][0], c["angle"][0]
        order = self._order

        def s_of(t: Any) -> Any:
            return smoothstep((t - t_start) / duration, order)

        def position(t: Any) -> list[Any]:
            s = s_of(t)
            return [p0[j] + s * dp[j] for j in range(3)]

        def direction(t: Any) -> list[Any]:
            phi = angle * s_of(t)
            c, sn = np.cos(phi), np.sin(phi)
            return [c * n0[j] + sn * w[j] for j in range(3)]

        return position, direction

    def coefficients(self) -> dict[str, tuple[float, ...]]:
        return dict(self._coefficients)

    def structure(self) -> Hashable:
        return ("point-to-point", self._order)

    def with_coefficients(self, values: Mapping[str, Any]) -> PoseReference:
        return self._unchecked(*self._functions(values))

    def describe(self) -> dict[str, Any]:
        return dict(self._describe)
