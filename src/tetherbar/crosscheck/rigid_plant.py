"""The MuJoCo model with rigid vehicles, with tetherbar's 48-state, and its open-loop agreement
with tetherbar's rigid model (theory §9.1).

:class:`MujocoRigidPlant` holds the model of
:func:`~tetherbar.crosscheck.rigid_mjcf.rigid_model_xml` and its data:
:meth:`~MujocoRigidPlant.set_state` writes a 48-state ``x = (z, R1, R2, Omega1, Omega2)``,
:meth:`~MujocoRigidPlant.state` reads one, :meth:`~MujocoRigidPlant.apply` sets the inputs
``(U, tau)``. :func:`rigid_open_loop_agreement` runs the same input history on MuJoCo
and on :func:`tetherbar.model.vector_field_rigid` (SciPy's DOP853) and compares.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import tensions, vector_field_rigid
from ..params import SystemParams
from ..rigid import VehicleParams, body_rates, orthogonality_drift, rotations
from ..sim.rotors import RotorOptions
from ..state import (
    XR,
    check_number,
    pair,
    shorten,
    z_of,
)
from .convert import (
    BALL_ANGULAR,
    BALL_QUATERNION,
    FREE_ANGULAR,
    FREE_QUATERNION,
    OBJECT_ANGULAR,
    OBJECT_LINEAR,
    at,
)
from .mjcf import DEFAULT_DT, Variant, check_params, check_variant
from .open_loop import motion_differences
from .plant import MujocoPlant, step_grid, steps_per
from .rigid_mjcf import (
    ACTUATORS,
    check_vehicles,
    quat_from_matrix,
    rigid_model_xml,
    vehicle_joint,
)

__all__ = [
    "InputHistory",
    "MujocoRigidPlant",
    "RigidOpenLoopAgreement",
    "RigidOpenLoopRun",
    "check_inputs",
    "rigid_open_loop_agreement",
    "run_rigid_open_loop",
    "wobbling_inputs",
]

#: ``t -> (U (2,), tau (2, 3))``: thrusts along ``R_i e3``, N, and body-frame torques, N m.
InputHistory = Callable[[float], tuple[ArrayLike, ArrayLike]]


class MujocoRigidPlant:
    """The MuJoCo model of the system with rigid vehicles, with tetherbar's 48-state.

    Parameters
    ----------
    params : SystemParams
    vehicles : VehicleParams
        The vehicles' inertias ``J_i``.
    variant : {"rigid", "slack"}
        The cables (:func:`~tetherbar.crosscheck.rigid_mjcf.rigid_model_xml`): rigid, or
        tendons that go slack (the vehicles then on free joints).
    dt : float
        MuJoCo's step, s (RK4).
    rotors : RotorOptions, optional
        Drive the vehicles by their four rotors' thrusts (:meth:`apply_rotors`) instead of a
        thrust and body torques (:meth:`apply`).

    Attributes
    ----------
    base : MujocoPlant
        The model and its data with the point-mass model's conventions (``z``, tensions of
        the cables under world-frame forces), on the model with rigid vehicles.
    model, data : mujoco.MjModel, mujoco.MjData

    Examples
    --------
    >>> import numpy as np, tetherbar as tb
    >>> from tetherbar.rigid import rigid_state
    >>> p = tb.SystemParams.paper()
    >>> plant = MujocoRigidPlant(p, tb.VehicleParams())
    >>> zbar = np.concatenate([tb.transforms.hover_state(p), [0, 0.6, 0.8, 0, 0, 1]])
    >>> x = rigid_state(zbar, (0.3, -0.2), Omega=[[0.1, 0.2, 0.3], [0, 0, -0.4]])
    >>> plant.set_state(x)
    >>> bool(np.allclose(plant.state(), x, atol=1e-14))
    True
    """

    def __init__(
        self,
        params: SystemParams,
        vehicles: VehicleParams,
        variant: Variant = "rigid",
        dt: float = DEFAULT_DT,
        *,
        rotors: RotorOptions | None = None,
    ) -> None:
        if rotors is not None and not isinstance(rotors, RotorOptions):
            raise TypeError(
                f"rotors must be a tetherbar.sim.RotorOptions or None, got {type(rotors).__name__}"
            )
        self.params = check_params(params)
        self.vehicles = check_vehicles(vehicles)
        self.variant: Variant = check_variant(variant)
        self.dt = check_number("dt", dt)
        xml = rigid_model_xml(params, vehicles, self.variant, dt=self.dt, rotors=rotors)
        self.base = MujocoPlant(params, self.variant, self.dt, xml=xml)
        mj = self.mujoco = self.base.mujoco
        self.model, self.data = self.base.model, self.base.data
        joint = mj.mjtObj.mjOBJ_JOINT
        jids = [mj.mj_name2id(self.model, joint, f"vehicle{i}") for i in (1, 2)]
        self._qpos_adr = [int(self.model.jnt_qposadr[j]) for j in jids]
        self._dof_adr = [int(self.model.jnt_dofadr[j]) for j in jids]
        #: the orientation and angular velocity of a vehicle's joint (ball, or free: slack)
        slack = self.variant == "slack"
        self._joint = (FREE_QUATERNION, FREE_ANGULAR) if slack else (BALL_QUATERNION, BALL_ANGULAR)
        act = mj.mjtObj.mjOBJ_ACTUATOR
        #: ``ctrl`` indices of vehicle i's thrust and torques (in the order of ``ACTUATORS``),
        #: or of its rotors 1..4
        names = [n for n, _ in ACTUATORS] if rotors is None else ["rotor"] * 4
        suffix = [""] * 4 if rotors is None else [str(j) for j in range(1, 5)]
        self._ctrl = [
            np.array([mj.mj_name2id(self.model, act, f"{n}{i}{k}")
                      for n, k in zip(names, suffix, strict=True)])
            for i in (1, 2)
        ]  # fmt: skip
        self.rotors = rotors
        self._buf6 = np.zeros(6)

    @property
    def version(self) -> str:
        """MuJoCo's version."""
        return self.base.version

    def _world_velocity(self, body: int) -> NDArray[np.float64]:
        """``(angular, linear)`` velocity of ``body``, world frame, at its centre of mass."""
        self.mujoco.mj_objectVelocity(
            self.model, self.data, self.mujoco.mjtObj.mjOBJ_BODY, body, self._buf6, 0
        )
        return self._buf6.copy()

    def set_state(self, x: ArrayLike, t: float = 0.0) -> None:
        """Set MuJoCo's ``qpos, qvel`` (and time) from a 48-state ``x`` (theory §9.1).

        ``z`` as :meth:`MujocoPlant.set_state` writes it (spin-free bar and cables); each
        vehicle's ball joint from ``R_i`` and ``Omega_i`` (:func:`vehicle_joint`), or its free
        joint (slack variant). The inputs
        are set to zero. ``x`` should be admissible with ``R_i`` on SO(3) (the closed loop and
        the open loop check it: :func:`tetherbar.sim.rigid.check_rigid_state`).
        """
        xx = np.asarray(x, dtype=float)
        self.base.set_state(z_of(xx), t)
        d, Rs, Oms = self.data, rotations(xx), body_rates(xx)
        quaternion, angular = self._joint
        for i in range(2):
            if self.variant == "slack":  # a free joint: R_i and Omega_i themselves
                q, w = quat_from_matrix(Rs[i]), Oms[i]
            else:
                cable = self.base.cable_body_ids[i]
                R_cable = d.xmat[cable].reshape(3, 3).copy()
                w_cable = self._world_velocity(cable)[OBJECT_ANGULAR]
                q, w = vehicle_joint(R_cable, w_cable, Rs[i], Oms[i])
            d.qpos[at(self._qpos_adr[i], quaternion)] = q
            d.qvel[at(self._dof_adr[i], angular)] = w
        d.ctrl[:] = 0.0
        self.mujoco.mj_forward(self.model, d)

    def state(self) -> NDArray[np.float64]:
        """The 48-state at MuJoCo's current ``qpos, qvel``: ``z`` (:meth:`MujocoPlant.state`),
        ``R_i`` the vehicles' body frames, ``Omega_i = R_i^T omega_i`` their angular velocities
        in those frames."""
        z = self.base.state()
        d = self.data
        Rs, Oms = [], []
        for vid in self.base.vehicle_ids:
            R = d.xmat[vid].reshape(3, 3)
            Rs.append(R.ravel())
            Oms.append(R.T @ self._world_velocity(vid)[OBJECT_ANGULAR])
        return np.concatenate([z, *Rs, *Oms])

    def apply(self, U: ArrayLike, tau: ArrayLike) -> None:
        """Set the inputs, held over the next steps: thrusts ``U`` (2,) along the body ``z``
        axes, N, and body-frame torques ``tau`` (2, 3), N m (a model without rotors)."""
        if self.rotors is not None:
            raise ValueError(
                "this model's vehicles are driven by their rotors: set the rotor thrusts with "
                "apply_rotors(f), not apply(U, tau)"
            )
        U_ = np.asarray(U, dtype=float)
        tau_ = np.asarray(tau, dtype=float).reshape(2, 3)
        for i in range(2):
            self.data.ctrl[self._ctrl[i][0]] = U_[i]
            self.data.ctrl[self._ctrl[i][1:]] = tau_[i]

    def apply_rotors(self, f: ArrayLike) -> None:
        """Set the rotor thrusts ``f`` (2, 4), N, held over the next steps (a model with
        rotors): each along the body ``z`` axis at its rotor, with its drag torque."""
        if self.rotors is None:
            raise ValueError("this model has no rotors: set (U, tau) with apply(U, tau)")
        f_ = np.asarray(f, dtype=float).reshape(2, 4)
        for i in range(2):
            self.data.ctrl[self._ctrl[i]] = f_[i]

    def thrusts(self) -> NDArray[np.float64]:
        """The collective thrusts ``U`` (2,), N, of the inputs set."""
        ctrl = self.data.ctrl
        if self.rotors is None:
            return np.array([ctrl[c[0]] for c in self._ctrl])
        return np.array([ctrl[c].sum() for c in self._ctrl])

    def tensions(
        self, U: ArrayLike | None = None, tau: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Cable tensions ``(T1, T2)``, N, at the current state under the inputs set (or
        ``(U, tau)``, set first).

        As :meth:`MujocoPlant.tensions`, from MuJoCo's own accelerations: ``T_i = n_i . (U_i
        r_i - m_i (a_i + g e3))``, ``r_i`` the vehicle's body ``z`` axis.
        """
        mj, m, d, res = self.mujoco, self.model, self.data, self._buf6
        if U is not None:
            self.apply(U, np.zeros((2, 3)) if tau is None else tau)
        mj.mj_forward(m, d)
        mj.mj_rnePostConstraint(m, d)
        U_ = self.thrusts()
        out = np.empty(2)
        for i, vid in enumerate(self.base.vehicle_ids):
            mj.mj_objectAcceleration(m, d, mj.mjtObj.mjOBJ_BODY, vid, res, 0)
            a = d.xipos[vid] - d.site_xpos[self.base.attach_ids[i]]
            n_i = a / np.linalg.norm(a)
            u_i = U_[i] * d.xmat[vid].reshape(3, 3)[:, 2]
            out[i] = n_i @ (u_i - self.base.masses[i] * res[OBJECT_LINEAR])
        return out

    def step(self, t: float | None = None) -> None:
        """One MuJoCo step (from time ``t`` if given), the inputs held over it."""
        self.base.step(t)

    def unstable(self) -> bool:
        """MuJoCo met a non-finite acceleration and reset its state (``mjWARN_BADQACC``)."""
        return self.base.unstable()


def check_inputs(inputs: InputHistory, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``inputs(t)`` as finite ``U`` (2,) and ``tau`` (2, 3), or raise saying what it returned."""
    value = inputs(t)
    try:
        U, tau = value
        U_ = np.asarray(U, dtype=float)
        tau_ = np.asarray(tau, dtype=float)
    except (TypeError, ValueError):
        U_, tau_ = np.full(1, np.nan), np.full(1, np.nan)
    if (
        U_.shape != (2,)
        or tau_.size != 6
        or not (np.isfinite(U_).all() and np.isfinite(tau_).all())
    ):
        raise ValueError(
            f"inputs({t!r}) must return finite (U, tau) of shapes (2,) and (2, 3) (thrusts, N, "
            f"and body torques, N m), got {shorten(value)}"
        )
    return U_, tau_.reshape(2, 3)


@dataclass
class RigidOpenLoopRun:
    """MuJoCo's rigid vehicles under a prescribed input history (:func:`run_rigid_open_loop`).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    state : ndarray, shape (N, 48)
        The 48-state read from MuJoCo.
    U : ndarray, shape (N, 2)
    tau : ndarray, shape (N, 2, 3)
        The inputs applied over the step that starts at each sample.
    tensions : ndarray, shape (N, 2)
        Cable tensions from MuJoCo's dynamics, N.
    dt, input_dt : float or None
        MuJoCo's step; the interval of the inputs' hold (None: held at each step's midpoint).
    wall_time_s : float
    """

    t: NDArray[np.float64]
    state: NDArray[np.float64]
    U: NDArray[np.float64]
    tau: NDArray[np.float64]
    tensions: NDArray[np.float64]
    dt: float
    input_dt: float | None
    wall_time_s: float


def _check_x0(params: SystemParams, x0: ArrayLike) -> NDArray[np.float64]:
    from ..sim.rigid import check_rigid_state

    return check_rigid_state(params, "x0", x0)


def run_rigid_open_loop(
    params: SystemParams,
    vehicles: VehicleParams,
    x0: ArrayLike,
    inputs: InputHistory,
    t_final: float,
    *,
    dt: float = DEFAULT_DT,
    sample_dt: float = 0.01,
    input_dt: float | None = 0.01,
) -> RigidOpenLoopRun:
    """Apply ``(U, tau) = inputs(t)`` to MuJoCo's rigid vehicles from ``x0`` for ``t_final`` s.

    Parameters
    ----------
    params : SystemParams
    vehicles : VehicleParams
    x0 : ndarray, shape (48,)
        Initial state: admissible, ``R_i`` on SO(3).
    inputs : callable
        ``t -> (U (2,), tau (2, 3))``.
    t_final : float
        Duration, s (rounded to whole steps).
    dt : float
        MuJoCo's step, s.
    sample_dt : float
        Sampling interval, a multiple of ``dt``, s.
    input_dt : float or None
        The inputs are held over intervals of this length (a multiple of ``dt``), at their
        value at each interval's start: a piecewise-constant history MuJoCo applies exactly, so
        that the run's error is RK4's alone (fourth order in ``dt``). ``None``: each step holds
        the inputs at its midpoint value (second order in ``dt`` against a smooth history).

    Returns
    -------
    RigidOpenLoopRun
    """
    params, vehicles = check_params(params), check_vehicles(vehicles)
    x_init = _check_x0(params, x0)
    dt, n_steps, every = step_grid(t_final, dt, sample_dt)
    hold = (
        None if input_dt is None else steps_per("input_dt", check_number("input_dt", input_dt), dt)
    )
    wall0 = time.perf_counter()
    plant = MujocoRigidPlant(params, vehicles, "rigid", dt)
    plant.set_state(x_init)
    kept: dict[str, list[Any]] = {k: [] for k in ("t", "state", "U", "tau", "tensions")}
    U, tau = check_inputs(inputs, 0.0)
    for k in range(n_steps + 1):
        t = k * dt
        if hold is not None and k % hold == 0:
            U, tau = check_inputs(inputs, t)
        elif hold is None:
            U, tau = check_inputs(inputs, t + 0.5 * dt)
        if k % every == 0 or k == n_steps:
            sample = (t, plant.state(), U, tau, plant.tensions(U, tau))
            for key, value in zip(kept, sample, strict=True):
                kept[key].append(value)
        if k == n_steps:
            break
        plant.apply(U, tau)
        plant.step(t)
        plant.base.check_stable(t, "inputs")
    return RigidOpenLoopRun(
        **{key: np.array(values) for key, values in kept.items()},
        dt=dt,
        input_dt=None if hold is None else hold * dt,
        wall_time_s=time.perf_counter() - wall0,
    )


@dataclass
class RigidOpenLoopAgreement:
    """tetherbar's rigid model and MuJoCo's rigid vehicles under the same inputs.

    Attributes
    ----------
    max_position_difference : float
        Largest distance between the two runs' bar centre or vehicle positions, m.
    max_rotation_difference : float
        Largest entry of ``R_i,mujoco - R_i,tetherbar`` (about the angle between them, rad).
    max_rate_difference : float
        Largest ``|Omega_i,mujoco - Omega_i,tetherbar|``, rad/s.
    max_velocity_difference : float
        Largest difference of the bar's or a vehicle's velocity, m/s.
    max_tension_difference : float
        Largest difference of the cable tensions, N.
    rotation_drift : float
        Largest ``max |R_i^T R_i - I|`` of tetherbar's integration (no projection).
    t : ndarray, shape (N,)
    state_tetherbar, state_mujoco : ndarray, shape (N, 48)
    wall_time_tetherbar_s, wall_time_mujoco_s : float
    dt : float
    input_dt : float or None
    rtol, atol : float
        Tolerances of tetherbar's integration (DOP853).
    """

    max_position_difference: float
    max_rotation_difference: float
    max_rate_difference: float
    max_velocity_difference: float
    max_tension_difference: float
    rotation_drift: float
    t: NDArray[np.float64]
    state_tetherbar: NDArray[np.float64]
    state_mujoco: NDArray[np.float64]
    wall_time_tetherbar_s: float
    wall_time_mujoco_s: float
    dt: float
    input_dt: float | None
    rtol: float
    atol: float

    def summary(self) -> dict[str, Any]:
        """The agreement as plain numbers."""
        return {
            "t_final_s": float(self.t[-1]),
            "dt_s": self.dt,
            "input_dt_s": self.input_dt,
            "max_position_difference_m": self.max_position_difference,
            "max_rotation_difference": self.max_rotation_difference,
            "max_rate_difference_rad_s": self.max_rate_difference,
            "max_velocity_difference_m_s": self.max_velocity_difference,
            "max_tension_difference_N": self.max_tension_difference,
            "rotation_drift": self.rotation_drift,
            "wall_time_tetherbar_s": self.wall_time_tetherbar_s,
            "wall_time_mujoco_s": self.wall_time_mujoco_s,
        }


def _integrate(
    params: SystemParams,
    vehicles: VehicleParams,
    x0: NDArray[np.float64],
    inputs: InputHistory,
    ts: NDArray[np.float64],
    input_dt: float | None,
    rtol: float,
    atol: float,
) -> NDArray[np.float64]:
    """tetherbar's rigid model at the times ``ts`` (``ts[0] = 0``): one DOP853 run per hold
    interval (the inputs constant over it), or one run under the continuous inputs."""
    from scipy.integrate import solve_ivp

    def field(U: Any, tau: Any) -> Callable[[float, NDArray[np.float64]], Any]:
        return lambda t, x: vector_field_rigid(params, vehicles, x, U, tau)

    def smooth(t: float, x: NDArray[np.float64]) -> Any:
        U, tau = check_inputs(inputs, t)
        return vector_field_rigid(params, vehicles, x, U, tau)

    t_end = float(ts[-1])
    if input_dt is None:
        edges = np.array([0.0, t_end])
    else:
        count = int(round(t_end / input_dt))
        edges = np.append(np.arange(count + (count * input_dt < t_end - 1e-12)) * input_dt, t_end)
        edges = np.unique(np.minimum(edges, t_end))
    out = [x0]
    x = x0
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inside = ts[(ts > a + 1e-12) & (ts <= b + 1e-12)]
        rhs = smooth if input_dt is None else field(*check_inputs(inputs, float(a)))
        t_eval = np.append(inside[inside < b - 1e-12], b)
        sol = solve_ivp(rhs, (float(a), float(b)), x, method="DOP853", t_eval=t_eval,
                        rtol=rtol, atol=atol)  # fmt: skip
        if not sol.success:
            raise RuntimeError(f"tetherbar's integration failed at t = {a:g} s: {sol.message}")
        x = sol.y[:, -1]
        out += list(sol.y.T[: len(inside)])
    return np.array(out)


def rigid_open_loop_agreement(
    params: SystemParams,
    vehicles: VehicleParams,
    x0: ArrayLike,
    inputs: InputHistory,
    t_final: float = 0.5,
    dt: float = DEFAULT_DT,
    *,
    input_dt: float | None = 0.01,
    sample_dt: float = 0.01,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> RigidOpenLoopAgreement:
    """Run the same inputs on tetherbar's rigid model and on MuJoCo's rigid vehicles; compare.

    tetherbar: ``x' = f(x, U, tau)`` (:func:`tetherbar.model.vector_field_rigid`) by SciPy's
    DOP853 at ``rtol, atol``, the rotations as 3x3 matrices with no projection (their drift
    from SO(3) is reported), the tensions by companion eq. (8). MuJoCo: RK4 at ``dt``
    (:func:`run_rigid_open_loop`), the tensions from its own dynamics.

    Parameters
    ----------
    params, vehicles, x0, inputs, t_final, dt
        As :func:`run_rigid_open_loop`. Keep the cables taut (``T_i > 0``).
    input_dt : float or None
        The inputs' hold interval, applied identically to both engines (see
        :func:`run_rigid_open_loop`); ``None``: tetherbar applies them continuously and MuJoCo
        at each step's midpoint.
    sample_dt : float
        Interval of the compared samples, s.
    rtol, atol : float
        Tolerances of tetherbar's integration.

    Returns
    -------
    RigidOpenLoopAgreement

    Examples
    --------
    >>> import tetherbar as tb
    >>> p, v = tb.SystemParams.paper(), tb.VehicleParams()
    >>> x0, inputs = wobbling_inputs(p, v)
    >>> res = rigid_open_loop_agreement(p, v, x0, inputs, t_final=0.1, dt=1e-3)
    >>> res.max_position_difference < 1e-6, res.max_rotation_difference < 1e-6
    (True, True)
    """
    params, vehicles = check_params(params), check_vehicles(vehicles)
    x_init = _check_x0(params, x0)
    rtol, atol = check_number("rtol", rtol), check_number("atol", atol)
    mj = run_rigid_open_loop(params, vehicles, x_init, inputs, t_final, dt=dt,
                             sample_dt=sample_dt, input_dt=input_dt)  # fmt: skip
    wall0 = time.perf_counter()
    x_tb = _integrate(params, vehicles, x_init, inputs, mj.t, mj.input_dt, rtol, atol)
    u_tb = [
        np.concatenate([U[i] * rotations(x)[i][:, 2] for i in range(2)])
        for x, U in zip(x_tb, mj.U, strict=True)
    ]
    T_tb = np.array([tensions(params, x[XR.z], u) for x, u in zip(x_tb, u_tb, strict=True)])
    wall_tb = time.perf_counter() - wall0
    x_mj = mj.state
    dR = np.abs(rotations(x_tb) - rotations(x_mj)).max()
    dOm = np.linalg.norm(body_rates(x_tb) - body_rates(x_mj), axis=2)
    dp, dv = motion_differences(x_tb[:, XR.z], x_mj[:, XR.z])
    return RigidOpenLoopAgreement(
        max_position_difference=dp,
        max_rotation_difference=float(dR),
        max_rate_difference=float(dOm.max()),
        max_velocity_difference=dv,
        max_tension_difference=float(np.abs(T_tb - mj.tensions).max()),
        rotation_drift=float(np.max(orthogonality_drift(x_tb))),
        t=mj.t,
        state_tetherbar=x_tb,
        state_mujoco=x_mj,
        wall_time_tetherbar_s=wall_tb,
        wall_time_mujoco_s=mj.wall_time_s,
        dt=mj.dt,
        input_dt=mj.input_dt,
        rtol=rtol,
        atol=atol,
    )


def wobbling_inputs(
    params: SystemParams, vehicles: VehicleParams, amplitude: float = 1.0
) -> tuple[NDArray[np.float64], InputHistory]:
    """A moving start and a non-trivial input history for the open-loop comparison.

    The start: the bar and the cables tilted and turning, the vehicles tilted
    (thrust axes off vertical by about 0.2 rad, headings 0.3 and -0.2 rad) and spinning
    (``Omega_i`` up to 1 rad/s). The inputs: each vehicle's hover thrust plus
    ``0.1 amplitude U_hover,i sin(w t)``, and body torques of ``0.05 amplitude`` N m times
    sinusoids of 3 to 9 rad/s, on every axis (the yaw torque a fifth of that). With the
    paper's parameters and the default inertias the cables stay taut (tensions 2.2 to 5.3 N
    over 0.5 s).

    Returns
    -------
    x0 : ndarray, shape (48,)
    inputs : callable
        ``t -> (U (2,), tau (2, 3))``.
    """
    from ..rigid import rigid_state
    from ..transforms import admissible_state, hover_forces

    params, vehicles = check_params(params), check_vehicles(vehicles)
    amp = check_number("amplitude", amplitude, inclusive=True)
    n1, n2 = np.array([0.2, 0.1, 0.95]), np.array([-0.1, 0.15, 0.97])
    z = admissible_state(
        params, [0.0, 0.0, 1.0], [1.0, 0.0, 0.1] / np.hypot(1.0, 0.1), n1 / np.linalg.norm(n1),
        n2 / np.linalg.norm(n2), v=[0.3, -0.2, 0.1], omega=[0.0, 0.4, -0.3],
        omega1=[0.3, -0.2, 0.0], omega2=[-0.2, 0.4, 0.1],
    )  # fmt: skip
    r1 = np.array([0.15, -0.1, 1.0])
    r2 = np.array([-0.1, 0.15, 1.0])
    zbar = np.concatenate([z, r1 / np.linalg.norm(r1), r2 / np.linalg.norm(r2)])
    x0 = rigid_state(zbar, (0.3, -0.2), Omega=[[0.6, -0.4, 1.0], [-0.5, 0.7, -0.8]])
    U0 = np.array([np.linalg.norm(u) for u in pair(hover_forces(params))])
    w = np.array([[3.1, 5.3, 7.7], [4.3, 8.9, 6.1]])
    phase = np.array([[0.0, 1.1, 2.3], [0.7, 1.9, 3.0]])
    weight = np.array([1.0, 1.0, 0.2])

    def inputs(t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        U = U0 * (1.0 + 0.1 * amp * np.sin(np.array([6.0, 7.5]) * t))
        tau = 0.05 * amp * weight * np.sin(w * t + phase)
        return U, tau

    return x0, inputs
