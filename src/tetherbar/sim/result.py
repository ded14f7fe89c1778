"""The result of a closed-loop simulation and the status that explains how it ended."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Status", "SimulationResult", "advice"]


class Status(enum.Enum):
    """How a simulation ended."""

    #: Reached ``t_final`` inside the model's domain.
    SUCCESS = 0
    #: A cable's tension reached zero: the taut-cable model no longer holds.
    CABLE_SLACK = 1
    #: ``n_i . r_i`` reached zero: the throttle law ``U_i = (n_i . ucl_i)/(n_i . r_i)`` is
    #: undefined.
    THROTTLE_UNDEFINED = 2
    #: A desired cable force ``T_icl`` (or vehicle force ``ucl_i``) vanished.
    ILL_POSED = 3
    #: The integrator failed (step size underflow) away from any edge of the domain.
    INTEGRATOR_FAILURE = 4
    #: A value went non-finite (NaN or infinite): the message names the first quantity, in
    #: causal order (the state, the reference, the controller's desired forces and inputs,
    #: the tensions, the state derivative), and the time. The samples kept are finite.
    NON_FINITE = 5
    #: The run used up its budget of integrator steps (``max_steps``) or wall-clock time
    #: (``max_wall_time``) before ``t_final``.
    BUDGET_EXCEEDED = 6

    @property
    def ok(self) -> bool:
        return self is Status.SUCCESS


_ADVICE = {
    Status.CABLE_SLACK: "start closer to the reference, lower kp/kv or the separation k, or "
    "slow the reference down",
    Status.THROTTLE_UNDEFINED: "start with the thrust directions closer to the cables, or raise "
    "k_r so the vehicles turn faster",
    Status.ILL_POSED: "check the well-posedness slack (tetherbar check): lower the position and "
    "attitude gains or |k|",
    Status.INTEGRATOR_FAILURE: "loosen rtol/atol, or look for a state leaving the domain just "
    "before the failure",
    Status.NON_FINITE: "look for a division by zero, a square root or logarithm of a negative "
    "number in the reference, or for extreme parameters (very long cables, very light "
    "vehicles) that overflow",
    Status.BUDGET_EXCEEDED: "pass a larger max_steps (or max_wall_time) if the run is merely "
    "long; a step size far below the motion's time scale means a stiff problem: check for "
    "extreme parameters or gains (a very light vehicle, a very stiff gain)",
}

#: What to try after ``CABLE_SLACK`` when a vehicle's thrust was at ``thrust_max``.
THRUST_LIMIT_ADVICE = "raise thrust_max or slow the reference"
#: What to try after ``CABLE_SLACK`` when a vehicle's thrust was clipped at 0.
THRUST_ZERO_ADVICE = "slow the reference, or lower kp/kv or the separation k"


def advice(status: Status) -> str:
    """What to try after a run that ended with ``status``."""
    return _ADVICE.get(status, "")


@dataclass
class SimulationResult:
    """A closed-loop run: time-major samples, how it ended, and what it cost.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    state : ndarray, shape (N, 30) or (N, 24)
        ``zbar`` (vehicle loop) or ``z`` (fully actuated loop) at each sample.
    U : ndarray, shape (N, 2) or None
        Thrusts, N (vehicle loop).
    omega_r : ndarray, shape (N, 2, 3) or None
        Thrust-direction angular velocities, rad/s (vehicle loop).
    u : ndarray, shape (N, 6)
        Forces the vehicles apply (``U_i r_i``, or ``ucl`` in the fully actuated loop), N.
    tensions : ndarray, shape (N, 2)
        Cable tensions produced, N.
    e_p : ndarray, shape (N, 3)
        Position error ``p - p*``, m.
    theta : ndarray, shape (N,)
        Attitude error ``arccos(n . n*)``, rad.
    gamma : ndarray, shape (N, 2) or None
        Vehicle attitude errors against the equilibrium thrust directions, rad.
    V, W : ndarray, shape (N, 4) or (N, 3)
        Lyapunov functions ``V1..V4`` and their designed derivatives ``W1..W4``.
    T_cl_norm : ndarray, shape (N, 2)
        ``|T_icl|``, N: how far the desired cable forces are from vanishing.
    n_dot_r : ndarray, shape (N, 2) or None
        ``n_i . r_i``: how far the throttle law is from its domain's edge.
    constraint_drift : ndarray, shape (N,)
        Largest absolute entry of the manifold residual at each sample.
    status : Status
    message : str
        What happened, when and why; what to try.
    t_event : float or None
        Time at which the run ended early, s: it left the domain, a value went non-finite
        (the samples then stop at the last finite one, at or before ``t_event``) or the
        budget ran out; ``None`` after ``SUCCESS``.
    wall_time_s : float
        Wall-clock time of the run, s.
    mode : str
        ``"exact"`` or ``"paper"`` (of the controller).
    stats : dict
        Integrator statistics (steps, vector-field evaluations, method, tolerances).
    """

    t: NDArray[np.float64]
    state: NDArray[np.float64]
    U: NDArray[np.float64] | None
    omega_r: NDArray[np.float64] | None
    u: NDArray[np.float64]
    tensions: NDArray[np.float64]
    e_p: NDArray[np.float64]
    theta: NDArray[np.float64]
    gamma: NDArray[np.float64] | None
    V: NDArray[np.float64]
    W: NDArray[np.float64]
    T_cl_norm: NDArray[np.float64]
    n_dot_r: NDArray[np.float64] | None
    constraint_drift: NDArray[np.float64]
    status: Status
    message: str
    t_event: float | None
    wall_time_s: float
    mode: str
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status is Status.SUCCESS

    def summary(self) -> dict[str, Any]:
        """Final and peak errors, tension range, margins, drift and cost, as plain numbers."""
        ep = np.linalg.norm(self.e_p, axis=1)
        out: dict[str, Any] = {
            "status": self.status.name,
            "message": self.message,
            "mode": self.mode,
            "t_final_s": float(self.t[-1]),
            "t_event_s": self.t_event,
            "final_position_error_m": float(ep[-1]),
            "peak_position_error_m": float(ep.max()),
            "final_theta_deg": float(np.degrees(self.theta[-1])),
            "tension_min_N": float(self.tensions.min()),
            "tension_max_N": float(self.tensions.max()),
            "min_T_cl_norm_N": float(self.T_cl_norm.min()),
            "max_constraint_drift": float(self.constraint_drift.max()),
            "wall_time_s": self.wall_time_s,
            "real_time_factor": float(self.t[-1] / self.wall_time_s) if self.wall_time_s else None,
        }
        if self.gamma is not None:
            out["final_gamma_deg"] = np.degrees(self.gamma[-1]).tolist()
        if self.n_dot_r is not None:
            out["min_n_dot_r"] = float(self.n_dot_r.min())
        out.update({f"stats_{k}": v for k, v in self.stats.items()})
        return out
