"""The usual deployment of step 4 on rigid vehicles: its commands fed to a body-rate loop.

PX4 or a Crazyflie accepts a collective thrust and body rates. :class:`RateLoopController`
takes step 4's ``(U_i, omega_ri)`` (theory §6.3: the world-frame angular velocity of the thrust
direction, with no component along ``r_i``) at ``zbar = (z, r_1, r_2)`` of the 48-state
``x`` (theory §9.1) and tracks it with a PID loop on the body rates::

    Omega_cmd_i = R_i^T omega_ri,   e_i = Omega_cmd_i - Omega_i
    tau_i = J_i (k_rate e_i + k_I I_i + k_D e_i') + Omega_i x J_i Omega_i

The body-rate command is the world-frame command expressed in the body frame. Because
``omega_ri . r_i = 0``, its yaw component ``e3 . Omega_cmd_i`` is zero: the loop commands zero
yaw rate and does not hold a heading (there is no heading law, unlike step 5's). The throttle is
step 4's ``U_i``. Unlike step 5 (:class:`tetherbar.TorqueController`) nothing cancels the
lag of the rate loop: with the proportional term alone its angular velocity follows the
command with time constant ``1/k_rate``, so step 4's guarantee holds only as ``k_rate`` grows.

Two forms:

- **continuous** (``rate_hz=None``): the law above at every instant, the integral
  ``I_i' = e_i`` a state of the plant; no derivative term (``e_i'`` depends on the torque
  itself).
- **sampled** (``rate_hz`` in Hz, as a flight controller runs it): at ``t_k = k / rate_hz``
  the loop reads the state, computes ``U_i`` and ``tau_i`` with ``I_i[k] = I_i[k-1] +
  e_i[k] / rate_hz`` and ``e_i' ~ (e_i[k] - e_i[k-1]) rate_hz`` (the first sample has no
  derivative kick), and both are held until ``t_{k+1}`` (zero-order hold).

It is flown by :func:`tetherbar.simulate` on the rigid plant (:class:`tetherbar.sim.rigid.
RigidPlant`) like a torque controller, on the ideal torques or on the rotors: its ``graphs``
hold ``torque`` and ``closed_loop`` with the same signatures as step 5's, ``law`` with the
loop's memory, and ``lyapunov`` step 4's ``V1..V4``, ``W1..W4`` at ``zbar`` (with the rate
loop, ``W4`` is no longer the derivative of ``V4``).
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Hashable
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
from .torque import RigidParametric

__all__ = ["RateLoopController", "RateLoopGraphs", "MAX_RATE_HZ"]

#: The parametric graphs of each structure built in this process (a few per program).
_STRUCTURES: dict[Hashable, RigidParametric] = {}
_STRUCTURES_LOCK = threading.Lock()

#: Fastest sampled rate loop, Hz (flight controllers run theirs at 0.4 to 8 kHz).
MAX_RATE_HZ = 1e5


@dataclass(frozen=True)
class RateLoopGraphs:
    """The CasADi graphs of the rate-loop deployment, on ``(t, x)`` (48-state ``x``).

    torque : ``(t, x) -> (U, tau, margins, heading_margin)``: step 4's thrusts, the loop's
        body torques (6,) with its memory at zero (the whole law of a proportional loop),
        step 4's margins (6,) and ones (2,) (no heading law).
    closed_loop : ``(t, x) -> x_dot`` on the controller's own model, the torque above.
    lyapunov : ``(t, x) -> (V, W)``, step 4's ``V1..V4`` and ``W1..W4`` at ``zbar``.
    rate_command : ``(t, x) -> Omega_cmd`` (6,), the body-rate commands.
    law : ``(t, x, m) -> (U, tau, margins, heading_margin, m_out)`` with the loop's memory
        ``m`` (:attr:`RateLoopController.memory_size` entries): continuous, ``m = I`` and
        ``m_out = I'``; sampled, ``m = (I[k-1], e[k-1])`` and ``m_out = (I[k], e[k])``.
    memory0 : ``(t, x) -> m``, the memory at the start (``I = 0``, ``e[-1] = e[0]``).
    """

    torque: ca.Function
    closed_loop: ca.Function
    lyapunov: ca.Function
    rate_command: ca.Function
    law: ca.Function
    memory0: ca.Function


def _gain(name: str, value: Any, *, zero: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a number, got {type(value).__name__}")
    ok = math.isfinite(value) and (value >= 0.0 if zero else value > 0.0)
    if not ok:
        wanted = "non-negative and finite" if zero else "positive and finite"
        raise ValueError(f"{name} must be {wanted}, got {value!r:.80}")
    return float(value)


class RateLoopController:
    """Step 4's ``(U_i, omega_ri)`` tracked by a body-rate loop on rigid vehicles.

    Parameters
    ----------
    controller : Controller
        Step 4 (its ``params``, ``gains`` and ``reference`` are the deployment's).
    vehicles : VehicleParams
        The vehicles' inertias ``J_i``.
    rate_gain : float
        ``k_rate`` in 1/s, the proportional gain (the loop's bandwidth), positive.
    integral_gain : float
        ``k_I`` in 1/s^2, the integral gain (0: none), non-negative.
    derivative_gain : float
        ``k_D`` (dimensionless), the derivative gain (0: none), non-negative; only with
        ``rate_hz`` (a backward difference of the rate error).
    rate_hz : float or None
        The loop's rate, Hz: the command is computed at ``k / rate_hz`` and held (zero-order
        hold). ``None``: continuous.

    Raises
    ------
    TypeError, ValueError
        A bad argument; the message names it.

    Examples
    --------
    >>> import tetherbar as tb
    >>> from tetherbar.control import RateLoopController
    >>> s = tb.paper.setup("exact")
    >>> step4 = tb.Controller(s.params, s.gains, s.reference)
    >>> rl = RateLoopController(step4, tb.VehicleParams.for_system(s.params), 50.0,
    ...                         integral_gain=200.0, rate_hz=500.0)
    >>> rl.memory_size
    12
    """

    def __init__(
        self,
        controller: Controller,
        vehicles: VehicleParams,
        rate_gain: float = 50.0,
        *,
        integral_gain: float = 0.0,
        derivative_gain: float = 0.0,
        rate_hz: float | None = None,
    ) -> None:
        if not isinstance(controller, Controller):
            raise TypeError(
                f"controller must be a tetherbar.Controller, got {type(controller).__name__}"
            )
        if not isinstance(vehicles, VehicleParams):
            raise TypeError(
                f"vehicles must be a tetherbar.VehicleParams, got {type(vehicles).__name__}"
            )
        self.rate_gain = _gain("rate_gain (1/s)", rate_gain, zero=False)
        self.integral_gain = _gain("integral_gain (1/s^2)", integral_gain, zero=True)
        self.derivative_gain = _gain("derivative_gain", derivative_gain, zero=True)
        if rate_hz is not None:
            rate_hz = _gain("rate_hz (Hz)", rate_hz, zero=False)
            if rate_hz > MAX_RATE_HZ:
                raise ValueError(
                    f"rate_hz must be at most {MAX_RATE_HZ:g} Hz (None: continuous), got "
                    f"{rate_hz:g}"
                )
        elif self.derivative_gain > 0.0:
            raise ValueError(
                f"derivative_gain = {self.derivative_gain:g} needs a sampled loop: pass "
                "rate_hz (Hz), or derivative_gain = 0 for the continuous loop (its derivative "
                "term would depend on the torque it makes)"
            )
        self.rate_hz = rate_hz
        self.step4 = controller
        self.params, self.gains = controller.params, controller.gains
        self.reference = controller.reference
        self.vehicles = vehicles
        self.compiled = controller.compiled
        #: The CasADi graphs (:class:`RateLoopGraphs`).
        self.graphs = self._build(
            controller.params, vehicles, controller.graphs,
            (self.rate_gain, self.integral_gain, self.derivative_gain),
        )  # fmt: skip

    def parametric(self) -> RigidParametric | None:
        """The continuous loop's graphs with its numbers as inputs (step 4's
        :meth:`Controller.parametric` numbers, the inertias' entries, then ``rate_gain``,
        ``integral_gain``), shared by every loop of the same structure (step 4's, the
        inertias' nonzero pattern, :attr:`memory_size`); None for a sampled loop (its hold is
        compiled with the numbers folded in), a reference without coefficients or
        ``fold_numbers``."""
        par = None if self.rate_hz is not None else self.step4.parametric()
        if par is None:
            return None
        _, _, vehicle_values, pattern = self.vehicles.symbolic_copy()
        structure = ("rate_loop", par.structure, pattern, self.memory_size)
        values = np.concatenate([par.values, vehicle_values,
                                 [self.rate_gain, self.integral_gain]])  # fmt: skip
        with _STRUCTURES_LOCK:
            built = _STRUCTURES.get(structure)
            if built is None:
                vehicles, vehicle_syms, _, _ = self.vehicles.symbolic_copy()
                gains = ca.SX.sym("rate_loop.gains", 2)
                numbers = par.numbers
                graphs = self._build(numbers.params, vehicles, par.graphs,
                                     (gains[0], gains[1], 0.0), {"allow_free": True})  # fmt: skip
                built = _STRUCTURES[structure] = RigidParametric(
                    graphs, par.graphs, numbers.reference, vehicles,
                    ca.vertcat(numbers.symbols, vehicle_syms, gains), values, structure,
                )  # fmt: skip
        return dataclasses.replace(built, values=values)

    @property
    def memory_size(self) -> int:
        """Entries of the loop's memory (:attr:`RateLoopGraphs.law`): continuous, the
        integrals (6) with an integral gain; sampled, the integrals and the last errors (12)
        with an integral or derivative gain; otherwise 0."""
        if self.rate_hz is None:
            return 6 if self.integral_gain > 0.0 else 0
        return 12 if self.integral_gain > 0.0 or self.derivative_gain > 0.0 else 0

    def _build(
        self,
        params: Any,
        vehicles: VehicleParams,
        F4: Any,
        rate_gains: tuple[Any, Any, Any],
        opts: dict[str, Any] | None = None,
    ) -> RateLoopGraphs:
        """The graphs on ``params``, ``vehicles``, step 4's graphs ``F4`` and ``(k_rate, k_I,
        k_D)``: numbers, or symbols with ``opts`` ``allow_free``."""
        opts = opts or {}
        t = ca.SX.sym("t")
        x = ca.SX.sym("x", X_RIGID_SIZE)
        m = ca.SX.sym("m", self.memory_size)
        zbar = dyn.zbar_of(x)
        veh = F4.vehicle(t=t, zbar=zbar)
        lyap = F4.lyapunov(t=t, zbar=zbar)
        U = veh["U"]
        k_p, k_i, k_d = rate_gains
        rate = self.rate_hz
        zeros = ca.DM.zeros(6)
        integral, last = zeros, zeros
        if self.memory_size:
            integral = m[0:6]
            last = m[6:12] if self.memory_size == 12 else zeros
        cmds, errors, gyros, inertias = [], [], [], []
        for i in range(2):
            R = dyn.rotation(x, i)
            Om = x[XR.Omega[i]]
            J = vehicles.J_array(i)
            J = J if isinstance(J, ca.SX) else ca.DM(J)
            cmd = ca.mtimes(R.T, pair(veh["omega_r"])[i])
            cmds.append(cmd)
            errors.append(cmd - Om)
            gyros.append(cross(Om, ca.mtimes(J, Om)))
            inertias.append(J)
        error = ca.vertcat(*errors)

        def torques(feedback: Any) -> Any:
            per = pair(feedback)
            return ca.vertcat(*[ca.mtimes(inertias[i], per[i]) + gyros[i] for i in range(2)])

        tau_p = torques(k_p * error)
        if rate is None:
            tau = torques(k_p * error + k_i * integral)
            m_out = error if self.memory_size else ca.DM.zeros(0)
        else:
            new_integral = integral + error / rate
            tau = torques(k_p * error + k_i * new_integral + k_d * rate * (error - last))
            m_out = ca.vertcat(new_integral, error) if self.memory_size else ca.DM.zeros(0)
        m0 = {0: ca.DM.zeros(0), 6: zeros, 12: ca.vertcat(zeros, error)}[self.memory_size]
        x_dot = dyn.vector_field_rigid(params, vehicles, x, U, tau_p)
        outs = [U, tau_p, veh["margins"], ca.DM.ones(2)]
        names = ["U", "tau", "margins", "heading_margin"]
        return RateLoopGraphs(
            torque=ca.Function("rate_loop_torque", [t, x], outs, ["t", "x"], names, opts),
            closed_loop=ca.Function(
                "rate_loop_closed_loop", [t, x], [x_dot], ["t", "x"], ["x_dot"], opts
            ),
            lyapunov=ca.Function(
                "rate_loop_lyapunov", [t, x], [lyap["V"], lyap["W"]], ["t", "x"], ["V", "W"],
                opts,
            ),
            rate_command=ca.Function(
                "rate_loop_command", [t, x], [ca.vertcat(*cmds)], ["t", "x"], ["Omega_cmd"],
                opts,
            ),
            law=ca.Function(
                "rate_loop_law", [t, x, m], [U, tau, veh["margins"], ca.DM.ones(2), m_out],
                ["t", "x", "m"], [*names, "m_out"], opts,
            ),
            memory0=ca.Function("rate_loop_memory0", [t, x], [m0], ["t", "x"], ["m"], opts),
        )  # fmt: skip

    def torque_command(self, t: float, x: ArrayLike) -> tuple[NDArray[np.float64], Any]:
        """``(U (2,), tau (2, 3))`` at time ``t`` and 48-state ``x`` with the loop's memory at
        zero (the whole law of a proportional loop; a sampled loop's first command), without
        domain checks."""
        xx = check_vector("x", x, X_RIGID_SIZE)
        m = np.asarray(self.graphs.memory0(float(t), xx), dtype=float).ravel()
        U, tau, _, _, _ = self.graphs.law(float(t), xx, m)
        return np.asarray(U, dtype=float).ravel(), np.asarray(tau, dtype=float).reshape(2, 3)

    def closed_loop(self, t: float, x: ArrayLike) -> NDArray[np.float64]:
        """``x'`` of the controller's own model under the proportional rate loop (no domain
        checks)."""
        xx = check_vector("x", x, X_RIGID_SIZE)
        return np.asarray(self.graphs.closed_loop(float(t), xx), dtype=float).ravel()

    def __repr__(self) -> str:
        extra = ""
        if self.integral_gain:
            extra += f", integral_gain={self.integral_gain!r}"
        if self.derivative_gain:
            extra += f", derivative_gain={self.derivative_gain!r}"
        return (
            f"RateLoopController({self.step4!r}, rate_gain={self.rate_gain!r}{extra}, "
            f"rate_hz={self.rate_hz!r})"
        )
