"""The usual deployment of step 4 on rigid vehicles: its commands fed to a body-rate loop.

PX4 or a Crazyflie accepts a collective thrust and body rates. :class:`RateLoopController`
takes step 4's ``(U_i, omega_ri)`` (theory §6.3: the world-frame angular velocity of the thrust
direction, with no component along ``r_i``) at ``zbar = (z, r_1, r_2)`` of the 48-state
``x`` (theory §9.1) and tracks it with a proportional body-rate loop::

    Omega_cmd_i = R_i^T omega_ri
    tau_i = J_i k_rate (Omega_cmd_i - Omega_i) + Omega_i x J_i Omega_i

The body-rate command is the world-frame command expressed in the body frame. Because
``omega_ri . r_i = 0``, its yaw component ``e3 . Omega_cmd_i`` is zero: the loop commands zero
yaw rate and does not hold a heading (there is no heading law, unlike step 5's). The throttle is
step 4's ``U_i``. Unlike step 5 (:class:`tetherbar.TorqueController`) nothing cancels the
lag of the rate loop: its angular velocity follows the command with time constant
``1/k_rate`` only, so step 4's guarantee holds only as ``k_rate`` grows.

It is flown by :func:`tetherbar.simulate` on the rigid plant (:class:`tetherbar.sim.rigid.
RigidPlant`) like a torque controller: its ``graphs`` hold ``torque`` and ``closed_loop`` with
the same signatures, and ``lyapunov`` gives step 4's ``V1..V4``, ``W1..W4`` at ``zbar`` (with
the rate loop, ``W4`` is no longer the derivative of ``V4``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..rigid import VehicleParams
from ..state import X_RIGID_SIZE, XR, check_vector, pair
from ..symbolic import dynamics as dyn
from ..symbolic.geometry import cross
from .controller import Controller

__all__ = ["RateLoopController", "RateLoopGraphs"]


@dataclass(frozen=True)
class RateLoopGraphs:
    """The CasADi graphs of the rate-loop deployment, on ``(t, x)`` (48-state ``x``).

    torque : ``(t, x) -> (U, tau, margins, heading_margin)``: step 4's thrusts, the rate
        loop's body torques (6,), step 4's margins (6,) and ones (2,) (no heading law).
    closed_loop : ``(t, x) -> x_dot`` on the controller's own model.
    lyapunov : ``(t, x) -> (V, W)``, step 4's ``V1..V4`` and ``W1..W4`` at ``zbar``.
    rate_command : ``(t, x) -> Omega_cmd`` (6,), the body-rate commands.
    """

    torque: ca.Function
    closed_loop: ca.Function
    lyapunov: ca.Function
    rate_command: ca.Function


class RateLoopController:
    """Step 4's ``(U_i, omega_ri)`` tracked by a proportional body-rate loop on rigid vehicles.

    Parameters
    ----------
    controller : Controller
        Step 4 (its ``params``, ``gains`` and ``reference`` are the deployment's).
    vehicles : VehicleParams
        The vehicles' inertias ``J_i``.
    rate_gain : float
        ``k_rate`` in 1/s, the bandwidth of the body-rate loop (positive, finite).
    """

    def __init__(
        self, controller: Controller, vehicles: VehicleParams, rate_gain: float = 50.0
    ) -> None:
        if not isinstance(controller, Controller):
            raise TypeError(
                f"controller must be a tetherbar.Controller, got {type(controller).__name__}"
            )
        if not isinstance(vehicles, VehicleParams):
            raise TypeError(
                f"vehicles must be a tetherbar.VehicleParams, got {type(vehicles).__name__}"
            )
        if isinstance(rate_gain, bool) or not isinstance(rate_gain, (int, float)):
            raise TypeError(f"rate_gain must be a number in 1/s, got {type(rate_gain).__name__}")
        if not (math.isfinite(rate_gain) and rate_gain > 0.0):
            raise ValueError(f"rate_gain must be positive and finite (1/s), got {rate_gain!r}")
        self.step4 = controller
        self.params, self.gains = controller.params, controller.gains
        self.reference = controller.reference
        self.vehicles = vehicles
        self.rate_gain = float(rate_gain)
        self.compiled = controller.compiled
        #: The CasADi graphs (:class:`RateLoopGraphs`).
        self.graphs = self._build()

    def _build(self) -> RateLoopGraphs:
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", X_RIGID_SIZE)
        zbar = dyn.zbar_of(x)
        veh = self.step4.graphs.vehicle(t=t, zbar=zbar)
        lyap = self.step4.graphs.lyapunov(t=t, zbar=zbar)
        U = veh["U"]
        taus, cmds = [], []
        for i in range(2):
            R = dyn.rotation(x, i)
            Om = x[XR.Omega[i]]
            J = ca.DM(self.vehicles.J_array(i))
            cmd = ca.mtimes(R.T, pair(veh["omega_r"])[i])
            taus.append(self.rate_gain * ca.mtimes(J, cmd - Om) + cross(Om, ca.mtimes(J, Om)))
            cmds.append(cmd)
        tau = ca.vertcat(*taus)
        x_dot = dyn.vector_field_rigid(self.params, self.vehicles, x, U, tau)
        return RateLoopGraphs(
            torque=ca.Function(
                "rate_loop_torque", [t, x], [U, tau, veh["margins"], ca.DM.ones(2)],
                ["t", "x"], ["U", "tau", "margins", "heading_margin"],
            ),
            closed_loop=ca.Function(
                "rate_loop_closed_loop", [t, x], [x_dot], ["t", "x"], ["x_dot"]
            ),
            lyapunov=ca.Function(
                "rate_loop_lyapunov", [t, x], [lyap["V"], lyap["W"]], ["t", "x"], ["V", "W"]
            ),
            rate_command=ca.Function(
                "rate_loop_command", [t, x], [ca.vertcat(*cmds)], ["t", "x"], ["Omega_cmd"]
            ),
        )  # fmt: skip

    def torque_command(self, t: float, x: ArrayLike) -> tuple[NDArray[np.float64], Any]:
        """``(U (2,), tau (2, 3))`` at time ``t`` and 48-state ``x``, without domain checks."""
        xx = check_vector("x", x, X_RIGID_SIZE)
        U, tau, _, _ = self.graphs.torque(float(t), xx)
        return np.asarray(U, dtype=float).ravel(), np.asarray(tau, dtype=float).reshape(2, 3)

    def closed_loop(self, t: float, x: ArrayLike) -> NDArray[np.float64]:
        """``x'`` of the controller's own model under the rate loop (no domain checks)."""
        xx = check_vector("x", x, X_RIGID_SIZE)
        return np.asarray(self.graphs.closed_loop(float(t), xx), dtype=float).ravel()

    def __repr__(self) -> str:
        return f"RateLoopController({self.step4!r}, rate_gain={self.rate_gain!r})"
