"""One vehicle as RotorPy's ``Multirotor``, with the cable force added to its state derivative.

RotorPy (``rotorpy`` on the package index, MIT) models a multirotor as a rigid body driven by
its rotors: first-order motor lags, thrust ``k_eta w^2`` and drag torque ``k_m w^2`` per rotor,
and, with ``aero=True``, the aerodynamic wrench: the frame's parasitic drag
``-|v_a| C_D v_a``, each rotor's drag (H force) ``-w_j K v_aj`` with
``K = diag(k_d, k_d, k_z)``, translational lift ``k_h (v_ajx^2 + v_ajy^2)`` and the flapping
moment (``v_a`` the body-frame airspeed, ``v_aj`` the airspeed at rotor ``j``, which includes
the body rates). RotorPy has no input for an external force: :class:`CabledMultirotor`, a
small subclass, adds one (world frame, N) to the acceleration in its state derivative; the rest
is RotorPy's own code, called, not copied.

:func:`quad_params` maps one of tetherbar's vehicles (mass, inertia, the X rotors of
:class:`tetherbar.sim.rotors.Rotors`) into RotorPy's parameter dictionary, the rotor positions
and spin directions read off tetherbar's allocation matrix, so that both engines turn the same
rotor speeds into the same wrench. The aerodynamic coefficients are RotorPy's AscTec Hummingbird
ones (0.5 kg, 0.17-m arms) scaled to the vehicle (:func:`aero_coefficients`).

This module imports RotorPy: it is imported only when a run is checked
(:func:`tetherbar.crosscheck.rotorpy_plant.load_rotorpy` says how to install the extra).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rotorpy.vehicles.hummingbird_params import quad_params as HUMMINGBIRD
from rotorpy.vehicles.multirotor import Multirotor

from ..sim.rotors import Rotors, allocation_matrix
from ..state import shorten
from .rotorpy_plant import AERO_KEYS

__all__ = [
    "RP",
    "RP_SIZE",
    "CabledMultirotor",
    "aero_coefficients",
    "hover_speed",
    "quad_params",
]

#: Length of RotorPy's packed state of a quadrotor (``Multirotor._pack_state``).
RP_SIZE = 20


class _RotorpyLayout:
    """Named slices of RotorPy's packed state: position, velocity (world frame, m, m/s), the
    attitude quaternion ``[i, j, k, w]`` (body to world), body rates (rad/s), the wind
    velocity (m/s, constant here) and the four rotor speeds (rad/s)."""

    x = slice(0, 3)
    v = slice(3, 6)
    q = slice(6, 10)
    w = slice(10, 13)
    wind = slice(13, 16)
    rotor_speeds = slice(16, 20)
    names = ("x", "v", "q", "w", "wind", "rotor_speeds")


#: The slices of RotorPy's packed state (checked against ``Multirotor._pack_state`` in the
#: tests).
RP: Any = _RotorpyLayout()


def hover_speed(k_f: float, thrust: float) -> float:
    """The rotor speed (rad/s) at which four rotors of thrust coefficient ``k_f`` give
    ``thrust`` (N) in all."""
    return math.sqrt(thrust / (4.0 * k_f))


def _arm(params: dict[str, Any]) -> float:
    return float(np.mean([np.linalg.norm(r) for r in params["rotor_pos"].values()]))


def aero_coefficients(rotors: Rotors, hover_thrust: float) -> dict[str, float]:
    """RotorPy's aerodynamic coefficients for one of tetherbar's vehicles: the Hummingbird's,
    scaled.

    - The frame's parasitic drag ``c_Dx, c_Dy, c_Dz`` (N/(m/s)^2) by the frame's area, the
      square of the arm length.
    - The rotor drag ``k_d``, the induced inflow ``k_z`` (N/(rad/s)/(m/s)) and the
      translational lift ``k_h`` (N/(m/s)^2) so that, at hover, the force per m/s (or per
      (m/s)^2) of airspeed is the same fraction of the hover thrust as on the Hummingbird: by
      the hover thrust ratio, ``k_d`` and ``k_z`` also divided by the hover speed ratio (they
      multiply the rotor speed).
    - ``k_flap`` as the Hummingbird's (zero).

    Parameters
    ----------
    rotors : Rotors
        The vehicle's rotors (arm length, ``k_f``).
    hover_thrust : float
        The thrust the vehicle's four rotors give at hover, N (its weight and its share of the
        bar's).
    """
    hb = HUMMINGBIRD
    hb_thrust = hb["mass"] * 9.81  # RotorPy's g
    thrust_ratio = hover_thrust / hb_thrust
    speed_ratio = hover_speed(rotors.k_f, hover_thrust) / hover_speed(hb["k_eta"], hb_thrust)
    area_ratio = (rotors.arm_length / _arm(hb)) ** 2
    out = {k: float(hb[k]) * area_ratio for k in ("c_Dx", "c_Dy", "c_Dz")}
    out.update({k: float(hb[k]) * thrust_ratio / speed_ratio for k in ("k_d", "k_z")})
    out["k_h"] = float(hb["k_h"]) * thrust_ratio
    out["k_flap"] = float(hb["k_flap"])
    return out


def quad_params(
    mass: float,
    inertia: NDArray[np.float64],
    rotors: Rotors,
    aero: dict[str, float],
) -> dict[str, Any]:
    """RotorPy's parameter dictionary for one of tetherbar's vehicles.

    Parameters
    ----------
    mass : float
        The vehicle's mass, kg.
    inertia : ndarray, shape (3, 3)
        Its inertia in the body frame, kg m^2.
    rotors : Rotors
        Its X rotors: positions and spins from :func:`tetherbar.sim.rotors.allocation_matrix`
        (rows ``y_j``, ``-x_j`` and ``s_j k_m / k_f``), ``k_f`` (RotorPy's ``k_eta``), ``k_m``,
        the motor lag (``tau_m``) and the speed limits.
    aero : dict
        The aerodynamic coefficients (:data:`AERO_KEYS`, :func:`aero_coefficients`).
    """
    missing = [k for k in AERO_KEYS if k not in aero]
    if missing:
        raise ValueError(f"aero must have the keys {AERO_KEYS}, got {shorten(aero)}")
    M = allocation_matrix(rotors)
    J = np.asarray(inertia, dtype=float)
    return {
        "mass": float(mass),
        "Ixx": J[0, 0], "Iyy": J[1, 1], "Izz": J[2, 2],
        "Ixy": J[0, 1], "Ixz": J[0, 2], "Iyz": J[1, 2],
        "num_rotors": 4,
        "rotor_pos": {f"r{j + 1}": np.array([-M[2, j], M[1, j], 0.0]) for j in range(4)},
        "rotor_directions": np.sign(M[3]),
        "k_eta": rotors.k_f,
        "k_m": rotors.k_m,
        "tau_m": rotors.motor_time_constant,
        "rotor_speed_min": rotors.speed_min,
        "rotor_speed_max": rotors.speed_max,
        "motor_noise_std": 0.0,
        **aero,
    }  # fmt: skip


class CabledMultirotor(Multirotor):
    """RotorPy's ``Multirotor`` with an external force in its state derivative.

    ``external_force`` (3,), N, world frame, is added to the vehicle's acceleration in
    ``_s_dot_fn``, the state derivative RotorPy's own ``step`` and ``statedot`` integrate; the
    joint integration with the bar (:class:`tetherbar.crosscheck.rotorpy_plant.RotorpyPlant`)
    calls :meth:`free_derivative`, :meth:`applied_force` and :meth:`with_force` instead, which
    compute the same thing in three steps (the cable force depends on the rotors' force). The
    vehicle commands rotor speeds (RotorPy's ``cmd_motor_speeds``) and has no ground.

    Parameters
    ----------
    quad_params : dict
        RotorPy's parameters (:func:`quad_params`).
    g : float
        Gravitational acceleration, m/s^2 (RotorPy's own is 9.81; tetherbar's model may use
        another).
    aero : bool
        RotorPy's aerodynamic wrench on (frame drag, rotor drag, translational lift, flapping).
    """

    def __init__(self, quad_params: dict[str, Any], *, g: float, aero: bool) -> None:
        super().__init__(
            quad_params,
            control_abstraction="cmd_motor_speeds",
            aero=bool(aero),
            enable_ground=False,
        )
        self.g = float(g)
        self.weight = np.array([0.0, 0.0, -self.mass * self.g])
        #: The external force (world frame, N) that ``_s_dot_fn`` adds.
        self.external_force = np.zeros(3)

    def _s_dot_fn(self, t: float, s: Any, cmd_rotor_speeds: Any) -> NDArray[np.float64]:
        """RotorPy's state derivative with :attr:`external_force` added."""
        return self.with_force(self.free_derivative(t, s, cmd_rotor_speeds), self.external_force)

    def free_derivative(self, t: float, s: Any, cmd_rotor_speeds: Any) -> NDArray[np.float64]:
        """RotorPy's own state derivative (20,): rotors, aerodynamics and gravity, no cable."""
        out: NDArray[np.float64] = super()._s_dot_fn(t, s, cmd_rotor_speeds)
        return out

    def applied_force(self, s_dot: NDArray[np.float64]) -> NDArray[np.float64]:
        """The force of the rotors and the air on the vehicle (world frame, N), from its free
        state derivative: ``m (v' + g e3)``."""
        a = s_dot[RP.v]
        return self.mass * np.array([a[0], a[1], a[2] + self.g])

    def applied_torque(self, s: NDArray[np.float64], s_dot: NDArray[np.float64]) -> Any:
        """The body-frame torque of the rotors and the air (N m), from the state and its
        derivative: ``J w' + w x J w``."""
        w = s[RP.w]
        return self.inertia @ s_dot[RP.w] + np.cross(w, self.inertia @ w)

    def with_force(self, s_dot: NDArray[np.float64], force: NDArray[np.float64]) -> Any:
        """``s_dot`` with ``force`` (world frame, N) added to the vehicle's acceleration."""
        out = np.array(s_dot, dtype=float)
        out[RP.v] += np.asarray(force, dtype=float) / self.mass
        return out
