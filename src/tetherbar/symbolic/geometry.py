"""Geometric helpers (theory §1): cross and dot products, projection, normalisation, skew,
saturation; written once for CasADi symbols and numeric ``DM``.

Every function takes and returns CasADi column vectors (``SX``, ``MX`` or ``DM``, shape (3, 1));
the public NumPy entry points of :mod:`tetherbar.model` and :mod:`tetherbar.transforms`
evaluate compiled CasADi functions built from these, so there is one copy of each formula.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

__all__ = [
    "E3",
    "Sym",
    "cross",
    "dot",
    "sqnorm",
    "norm",
    "nrm",
    "proj",
    "proj_unnormalised",
    "sat",
    "sat_prime",
    "skew",
    "row_major",
    "from_row_major",
]

Sym = Any  # casadi.SX | casadi.MX | casadi.DM

#: The world's vertical unit vector (z up).
E3 = ca.DM([0.0, 0.0, 1.0])


def cross(a: Sym, b: Sym) -> Sym:
    """``a x b``."""
    return ca.cross(a, b)


def dot(a: Sym, b: Sym) -> Sym:
    """``a . b``."""
    return ca.dot(a, b)


def sqnorm(a: Sym) -> Sym:
    """``|a|^2``."""
    return ca.dot(a, a)


def norm(a: Sym) -> Sym:
    """``|a|``."""
    return ca.sqrt(ca.dot(a, a))


def nrm(a: Sym) -> Sym:
    """``a / |a|``."""
    return a / norm(a)


def proj(x: Sym, b: Sym) -> Sym:
    """``Pi(x) b = (I - x x^T) b``, the projection orthogonal to ``x`` for a unit ``x``."""
    return b - x * ca.dot(x, b)


def proj_unnormalised(x: Sym, b: Sym) -> Sym:
    """``-S(x)^2 b = (x . x) b - x (x . b)``: equals ``Pi(x) b`` for a unit ``x``.

    Used where the authors' notebook wrote the projection through cross products (this
    form is what is evaluated at off-manifold points, theory §8.3).
    """
    return ca.dot(x, x) * b - x * ca.dot(x, b)


def sat(x: Sym, s: Sym) -> Sym:
    """Scalar saturation ``sigma(x, s) = s x / sqrt(s^2 + x^2)``, elementwise (theory §1.4)."""
    return s * x / ca.sqrt(s**2 + x**2)


def sat_prime(x: Sym, s: Sym) -> Sym:
    """``d sigma / dx = s^3 / (s^2 + x^2)^(3/2)``, elementwise."""
    return s**3 / (s**2 + x**2) ** 1.5


def skew(a: Sym) -> Sym:
    """``S(a)``, the 3x3 matrix with ``S(a) b = a x b`` (theory §1.2)."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]), ca.horzcat(a[2], 0, -a[0]), ca.horzcat(-a[1], a[0], 0)
    )


def row_major(M: Sym) -> Sym:
    """The row-major (9,) column of a 3x3 CasADi matrix."""
    return ca.reshape(M.T, 9, 1)


def from_row_major(v: Sym) -> Sym:
    """The 3x3 CasADi matrix whose row-major entries are the (9,) column ``v``."""
    return ca.reshape(v, 3, 3).T
