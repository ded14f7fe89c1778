"""The rotor-level plant: each rigid vehicle an X quadrotor with motor lag and speed limits.

Each vehicle has four rotors at the ends of two arms of length ``L`` crossed in an X, at the
body-frame angles 45, 135, 225 and 315 deg from the heading axis ``e1``, spinning in alternate
directions ``s = (+1, -1, +1, -1)``. Rotor ``j`` at speed ``w_j`` (rad/s) gives the thrust
``f_j = k_f w_j^2`` along the body ``e3`` and the drag torque ``s_j k_m w_j^2`` about it, so
that::

    (U, tau_x, tau_y, tau_z) = M f,   M = [[1, 1, 1, 1], [y_j], [-x_j], [s_j k_m / k_f]]

with ``(x_j, y_j)`` the rotor positions in the body frame. The motors follow their commanded
speeds with a first-order lag, ``w_j' = (w_cj - w_j) / T_m``, and a command is limited to
``[w_min, w_max]``. Rotor inertia (gyroscopic torques) and aerodynamic drag are left out.

Allocation (``(U, tau) -> w_c``), with saturation in the order of priority **thrust, then roll
and pitch, then yaw**:

1. the collective thrust, ``U/4`` per rotor, clipped to the rotor's thrust range
   ``[k_f w_min^2, k_f w_max^2]``;
2. the roll and pitch torques added, scaled by the largest ``alpha`` in [0, 1] that keeps
   every rotor in its range (the torque's direction is kept, its size cut);
3. the yaw torque added, scaled likewise by the largest ``beta`` in [0, 1] left.

The default vehicles (:meth:`RotorOptions.for_system`) are sized for this system: each
vehicle's rotors give a thrust-to-weight ratio of 2.2 counting the vehicle's share of the bar
(by the lever rule, ``m |d_j| / (|d_1| + |d_2|)`` for vehicle ``i != j``), with ``w_max = 1100``
rad/s (about 10,500 rpm, a 10-inch propeller on a 450-mm frame), ``k_f`` from that
(about 6.6e-6 and 7.8e-6 N/(rad/s)^2 for the paper's vehicles: 8 and 9.3 N per rotor),
``k_m = 0.016 m * k_f``, ``w_min = 0.1 w_max`` (idle) and ``T_m = 40 ms``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..params import SystemParams
from ..state import check_number, shorten
from .protocol import check_samples, check_torque_level

__all__ = ["Rotors", "RotorOptions", "allocation_matrix", "allocate", "DEFAULT_THRUST_TO_WEIGHT"]

#: Thrust-to-weight ratio of the default vehicles, bar share included.
DEFAULT_THRUST_TO_WEIGHT = 2.2
#: Rotor speed limit of the default vehicles, rad/s.
DEFAULT_SPEED_MAX = 1100.0
#: Drag-torque to thrust ratio ``k_m / k_f`` of the default propellers, m.
DEFAULT_DRAG_RATIO = 0.016
#: Motor time constant of the default vehicles, s.
DEFAULT_MOTOR_TIME_CONSTANT = 0.040
#: Spin directions of rotors 1..4 (+1: its drag torque is along +e3).
SPINS = (1.0, -1.0, 1.0, -1.0)
#: Number of rotor speeds in the plant's state (4 per vehicle).
N_ROTORS = 8


@dataclass(frozen=True)
class Rotors:
    """One X quadrotor's rotors.

    Parameters
    ----------
    arm_length : float
        Distance ``L`` from the centre to each rotor, m.
    k_f : float
        Thrust coefficient, N/(rad/s)^2: ``f = k_f w^2``.
    k_m : float
        Drag-torque coefficient, N m/(rad/s)^2.
    motor_time_constant : float
        ``T_m``, s, of the first-order motor lag.
    speed_min, speed_max : float
        Rotor speed limits, rad/s (``0 <= speed_min < speed_max``).

    Raises
    ------
    TypeError, ValueError
        A field that is not a finite positive number (``speed_min`` may be 0), or
        ``speed_min >= speed_max``; the message names the field.
    """

    arm_length: float = 0.225
    k_f: float = 6.6e-6
    k_m: float = DEFAULT_DRAG_RATIO * 6.6e-6
    motor_time_constant: float = DEFAULT_MOTOR_TIME_CONSTANT
    speed_min: float = 0.1 * DEFAULT_SPEED_MAX
    speed_max: float = DEFAULT_SPEED_MAX

    def __post_init__(self) -> None:
        for name in ("arm_length", "k_f", "k_m", "motor_time_constant", "speed_max"):
            object.__setattr__(self, name, check_number(f"Rotors.{name}", getattr(self, name)))
        lo = check_number("Rotors.speed_min", self.speed_min, minimum=0.0, inclusive=True)
        object.__setattr__(self, "speed_min", lo)
        if not lo < self.speed_max:
            raise ValueError(
                f"Rotors.speed_min must be below Rotors.speed_max = {self.speed_max:g} rad/s, "
                f"got {lo:g} rad/s"
            )

    @property
    def thrust_range(self) -> tuple[float, float]:
        """``(k_f w_min^2, k_f w_max^2)``: one rotor's thrust range, N."""
        return self.k_f * self.speed_min**2, self.k_f * self.speed_max**2

    @property
    def max_thrust(self) -> float:
        """The four rotors' largest collective thrust, N."""
        return 4.0 * self.thrust_range[1]


def allocation_matrix(rotors: Rotors) -> NDArray[np.float64]:
    """``M`` (4, 4): rotor thrusts ``f`` (N) to ``(U, tau_x, tau_y, tau_z)`` (N, N m)."""
    angles = [math.radians(45.0 + 90.0 * j) for j in range(4)]
    x = [rotors.arm_length * math.cos(a) for a in angles]
    y = [rotors.arm_length * math.sin(a) for a in angles]
    c = rotors.k_m / rotors.k_f
    return np.array([[1.0] * 4, y, [-xj for xj in x], [s * c for s in SPINS]])


@dataclass(frozen=True)
class SymbolicRotors:
    """What the rotor plant reads of one :class:`Rotors`, as CasADi symbols (graphs with the
    numbers as an input, :func:`symbolic_rotors`): ``k_f``, ``motor_time_constant``, the
    thrust range and the allocation matrix ``M`` with its inverse."""

    k_f: Any
    motor_time_constant: Any
    thrust_range: tuple[Any, Any]
    M: Any
    M_inv: Any


def symbolic_rotors(rotors: Rotors, prefix: str) -> tuple[SymbolicRotors, list[Any], list[float]]:
    """``rotors`` with a symbol for each number the plant reads (``M`` and ``M^-1`` entry by
    entry, computed here as the folded graphs compute them), the symbols and their values."""
    M = allocation_matrix(rotors)
    numbers: dict[str, Any] = {
        "k_f": rotors.k_f, "motor_time_constant": rotors.motor_time_constant,
        "thrust_min": rotors.thrust_range[0], "thrust_max": rotors.thrust_range[1],
    }  # fmt: skip
    syms = {k: ca.SX.sym(f"{prefix}.{k}") for k in numbers}
    values = [float(v) for v in numbers.values()]
    mats = []
    for name, A in (("M", M), ("M_inv", np.linalg.inv(M))):
        S = ca.SX.sym(f"{prefix}.{name}", 4, 4)
        mats.append(S)
        values += [float(v) for v in A.ravel(order="F")]  # CasADi's order, column by column
    out = SymbolicRotors(syms["k_f"], syms["motor_time_constant"],
                         (syms["thrust_min"], syms["thrust_max"]), mats[0], mats[1])  # fmt: skip
    return out, [*syms.values(), ca.vec(mats[0]), ca.vec(mats[1])], values


def rotor_matrices(rotors: Rotors | SymbolicRotors) -> tuple[Any, Any]:
    """``M`` and ``M^-1`` (:func:`allocation_matrix`) as CasADi matrices."""
    if isinstance(rotors, SymbolicRotors):
        return rotors.M, rotors.M_inv
    M = allocation_matrix(rotors)
    return ca.DM(M), ca.DM(np.linalg.inv(M))


def _scale(base: Any, add: Any, lo: float, hi: float) -> Any:
    """The largest ``a`` in [0, 1] with ``lo <= base_j + a add_j <= hi`` for every rotor."""
    room = []
    for j in range(4):
        up = ca.if_else(add[j] > 0, (hi - base[j]) / add[j], ca.inf)
        down = ca.if_else(add[j] < 0, (lo - base[j]) / add[j], ca.inf)
        room.append(ca.fmin(up, down))
    return ca.fmax(0.0, ca.fmin(1.0, ca.mmin(ca.vertcat(*room))))


def allocate(rotors: Rotors | SymbolicRotors, U: Any, tau: Any) -> tuple[Any, Any, Any]:
    """Rotor thrusts (4,) for the thrust ``U`` and body torque ``tau`` (3,), saturated with
    the priority thrust, roll/pitch, yaw (module docstring); returns ``(f, alpha, beta)``, the
    scales of the roll/pitch and yaw torques kept (1: none cut). CasADi expressions."""
    lo, hi = rotors.thrust_range
    Minv = rotor_matrices(rotors)[1]
    collective = ca.fmin(hi, ca.fmax(lo, U / 4.0)) * ca.DM.ones(4)
    roll_pitch = ca.mtimes(Minv, ca.vertcat(0.0, tau[0], tau[1], 0.0))
    yaw = ca.mtimes(Minv, ca.vertcat(0.0, 0.0, 0.0, tau[2]))
    alpha = _scale(collective, roll_pitch, lo, hi)
    base = collective + alpha * roll_pitch
    beta = _scale(base, yaw, lo, hi)
    return base + beta * yaw, alpha, beta


@dataclass(frozen=True)
class RotorOptions:
    """The rotor-level plant for :func:`tetherbar.simulate` with a
    :class:`tetherbar.TorqueController` or a :class:`tetherbar.control.RateLoopController`:
    ``plant=RotorOptions(...)``.

    Parameters
    ----------
    rotors : pair of Rotors
        Vehicle 1's and vehicle 2's rotors. Default: :meth:`for_system` of the paper's
        parameters.

    Notes
    -----
    The result's ``U``, ``u``, ``torques`` and ``tensions`` are what the rotors produced;
    ``rotor_speeds`` (N, 2, 4) the speeds, rad/s; ``stats`` holds the fractions of samples
    with the roll/pitch or the yaw torque cut (``roll_pitch_saturated_fraction``,
    ``yaw_saturated_fraction``) and with either cut (``rotor_saturated_fraction``).
    """

    rotors: tuple[Rotors, Rotors] | None = None

    def __post_init__(self) -> None:
        value = self.rotors
        if value is None:
            object.__setattr__(self, "rotors", self.for_system(SystemParams.paper()).rotors)
            return
        if (
            not isinstance(value, tuple | list)
            or len(value) != 2
            or not all(isinstance(r, Rotors) for r in value)
        ):
            raise TypeError(
                f"RotorOptions.rotors must be a pair of tetherbar.sim.rotors.Rotors, got "
                f"{shorten(value)}"
            )
        object.__setattr__(self, "rotors", tuple(value))

    @classmethod
    def for_system(
        cls, params: SystemParams, thrust_to_weight: float = DEFAULT_THRUST_TO_WEIGHT
    ) -> RotorOptions:
        """Default rotors sized for ``params`` (module docstring)."""
        tw = check_number("thrust_to_weight", thrust_to_weight, minimum=1.0)
        span = abs(params.d1) + abs(params.d2)
        shares = (params.m * abs(params.d2) / span, params.m * abs(params.d1) / span)
        out = []
        for m_i, share in zip((params.m1, params.m2), shares, strict=True):
            per_rotor = tw * (m_i + share) * params.g / 4.0
            k_f = per_rotor / DEFAULT_SPEED_MAX**2
            out.append(Rotors(k_f=k_f, k_m=DEFAULT_DRAG_RATIO * k_f))
        return cls(rotors=(out[0], out[1]))

    # --- the PlantSpec protocol (tetherbar.sim.protocol) ------------------------------------

    def check_run(self, controller: Any, method: Any, args: Any) -> None:
        check_torque_level("RotorOptions", controller, ValueError)
        if method == "euler":
            raise ValueError(
                "method = 'euler' cannot be used with RotorOptions: the rotor plant is "
                "integrated by the adaptive integrators; pass method='DOP853' or omit it"
            )
        check_samples(args.t_final, args.sample_dt)

    def initial_state(self, params: Any, zbar0: Any) -> NDArray[np.float64]:
        from .rigid import check_rigid_state

        return check_rigid_state(params, "zbar0", zbar0)

    def build(self, params: Any) -> Any:
        from .rigid import RigidPlant

        return RigidPlant(params, rotors=self)
