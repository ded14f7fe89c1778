"""Step 4: thrust and attitude of the underactuated vehicles (theory §5.5, §6)."""

from __future__ import annotations

from typing import Any

from ..symbolic.geometry import cross, dot, norm, proj

__all__ = ["throttle", "naive_throttle", "vehicle_rate_law"]

Sym = Any


def throttle(n_i: Sym, r_i: Sym, ucl_i: Sym) -> Sym:
    """``U_i = (n_i . ucl_i)/(n_i . r_i)``, companion eq. (45), defined while ``n_i . r_i > 0``.

    Keeps the tension of the fully actuated law: ``U_i r_i - ucl_i`` is orthogonal to ``n_i``.
    """
    return dot(n_i, ucl_i) / dot(n_i, r_i)


def naive_throttle(r_i: Sym, ucl_i: Sym) -> Sym:
    """``U_i = r_i . ucl_i``: the tempting alternative, which breaks the cascade (a baseline)."""
    return dot(r_i, ucl_i)


def vehicle_rate_law(
    r_i: Sym,
    ucl_i: Sym,
    ucl_i_dot: Sym,
    *,
    k_r: float,
    backstepping: Sym | None = None,
    remove_yaw: bool = True,
) -> tuple[Sym, Sym, Sym]:
    """Angular velocity of the thrust direction, theory §5.5.

    ``omega_ri = w_rc_i + k_r r_i x rc_i + backstepping`` with ``rc_i = ucl_i/|ucl_i|`` and
    ``w_rc_i = rc_i x ucl_i'/|ucl_i|``; exact mode passes the step-4 term
    ``-|ucl_i| zeta_i/(k_Vr m_i l_i (n_i . r_i))`` as ``backstepping`` and removes the yaw
    component (along ``r_i``), which does not move the bar.

    Returns
    -------
    omega_ri, rc_i, w_rc_i
    """
    un = norm(ucl_i)
    rc = ucl_i / un
    w_rc = cross(rc, ucl_i_dot) / un
    omega_r = w_rc + k_r * cross(r_i, rc)
    if backstepping is not None:
        omega_r = omega_r + backstepping
    if remove_yaw:
        omega_r = proj(r_i / norm(r_i), omega_r)
    return omega_r, rc, w_rc
