"""The MuJoCo model and its data for ``params``, with tetherbar's state conventions.

:meth:`MujocoPlant.state` reads ``z`` (24) from MuJoCo (the bar's spin, zero to rounding, is
removed from ``omega``); :meth:`MujocoPlant.set_state` writes one (the cables set spin-free).
The thrust directions ``r_i`` of ``zbar`` have no counterpart in MuJoCo's model: the closed
loop (:func:`tetherbar.crosscheck.fly_mujoco`) keeps them as its own state.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..params import SystemParams
from ..sim.events import MAX_SAMPLES
from ..sim.simulate import simulate
from ..state import (
    PAIR,
    Z_SIZE,
    ZBAR_SIZE,
    bar_angular_velocity,
    bar_direction,
    bar_position,
    bar_velocity,
    check_number,
    check_vector,
    vehicle_positions,
    vehicle_velocities,
    z_from_blocks,
    z_of,
)
from .convert import (
    BALL_ANGULAR,
    BALL_QUATERNION,
    FREE_ANGULAR,
    FREE_LINEAR,
    FREE_POSITION,
    FREE_QUATERNION,
    IDENTITY,
    OBJECT_ANGULAR,
    OBJECT_LINEAR,
    WRENCH_FORCE,
    at,
    bar_pose,
    cable_joint,
)
from .mjcf import DEFAULT_DT, Variant, check_params, check_variant, load_mujoco, model_xml

__all__ = ["INTEGRATOR_OPTIONS", "MujocoPlant", "check_mujoco_run", "step_grid", "steps_per"]

#: The options of tetherbar's own integrators among :func:`tetherbar.simulate`'s arguments,
#: with their defaults: a run on MuJoCo's fixed steps refuses them when changed.
INTEGRATOR_OPTIONS: dict[str, Any] = {
    name: inspect.signature(simulate).parameters[name].default
    for name in ("rtol", "atol", "max_step", "dt")
}


def step_grid(t_final: object, dt: object, sample_dt: object) -> tuple[float, int, int]:
    """``(dt, n_steps, every)``: the checked step, the number of steps in ``t_final`` (rounded,
    at least one) and the steps between samples.

    Raises when an argument is not a positive number, when ``sample_dt`` is not a multiple of
    ``dt``, or when a run would take more than :data:`tetherbar.sim.events.MAX_SAMPLES` steps.
    """
    t_final_, dt_ = check_number("t_final", t_final), check_number("dt", dt)
    every = steps_per("sample_dt", check_number("sample_dt", sample_dt), dt_)
    count = t_final_ / dt_
    if not count + 1 <= MAX_SAMPLES:
        raise ValueError(
            f"t_final / dt = {t_final_:g} s / {dt_:g} s gives {count:.4g} MuJoCo steps, more "
            f"than the limit of {MAX_SAMPLES:,}: shorten t_final or take a longer dt"
        )
    return dt_, max(1, round(count)), every


def check_mujoco_run(
    spec: str,
    dt: float,
    controller: Any,
    law: type,
    flies: tuple[str, str],
    method: Any,
    args: Any,
) -> None:
    """Refuse, naming it, what a run of ``args`` on MuJoCo's fixed steps ``dt`` cannot honour,
    for the :class:`tetherbar.sim.protocol.PlantSpec` named ``spec``.

    Say how to install MuJoCo if it is missing; refuse a controller that is not a ``law``
    (``flies``: the law it flies, what flies the others); refuse ``method``, and an option of
    tetherbar's own integrators changed from its default (:data:`INTEGRATOR_OPTIONS`); refuse
    a run of more steps than ``MAX_SAMPLES`` or than the run's step budget.
    """
    load_mujoco()
    if not isinstance(controller, law):
        raise TypeError(f"{spec} flies a {flies[0]}, got {type(controller).__name__}; {flies[1]}")
    if method is not None:
        raise ValueError(
            f"method = {method!r:.80} cannot be used with {spec}: MuJoCo steps by RK4 at "
            f"{spec}.dt; omit method"
        )
    for name, default in INTEGRATOR_OPTIONS.items():
        if getattr(args, name) != default:
            raise ValueError(
                f"{name} = {getattr(args, name)!r:.80} cannot be used with {spec}: it is an "
                f"option of tetherbar's own integrators, MuJoCo steps by RK4 at {spec}.dt = "
                f"{dt!r}; omit {name}"
            )
    _, n_steps, _ = step_grid(args.t_final, dt, args.sample_dt)
    args.budget().check_fixed(n_steps, args.t_final, f"MuJoCo at {spec}.dt = {dt:g} s")


def steps_per(name: str, interval: float, dt: float) -> int:
    """``interval`` as a whole number of steps ``dt``, or raise naming ``name``."""
    k = round(interval / dt)
    if k < 1 or abs(k * dt - interval) > 1e-9 * max(interval, dt):
        raise ValueError(
            f"{name} must be a positive multiple of dt = {dt!r} s, got {interval!r} s; "
            f"e.g. {max(k, 1) * dt!r}"
        )
    return k


class MujocoPlant:
    """A MuJoCo model and its data for ``params``, with tetherbar's state conventions.

    Parameters
    ----------
    params : SystemParams
    variant : {"rigid", "slack"}
        See :func:`tetherbar.crosscheck.model_xml`.
    dt : float
        MuJoCo's step, s (RK4).
    xml : str, optional
        A model built elsewhere with the bodies, sites and joints of ``variant`` (e.g. the
        rigid vehicles' of :func:`tetherbar.crosscheck.rigid_mjcf.rigid_model_xml`). Default:
        :func:`tetherbar.crosscheck.model_xml`.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    params : SystemParams
    variant : str

    Examples
    --------
    >>> import numpy as np, tetherbar as tb
    >>> p = tb.SystemParams.paper()
    >>> plant = MujocoPlant(p, "rigid")
    >>> z = tb.transforms.admissible_state(p, [0, 0, 1], [1, 0, 0], [0, 0.6, 0.8], [0, 0, 1],
    ...                                    v=[0.1, 0, 0], omega=[0, 0.2, 0.3])
    >>> plant.set_state(z)
    >>> bool(np.allclose(plant.state(), z, atol=1e-14))
    True
    >>> plant.set_state(tb.transforms.hover_state(p))
    >>> np.round(plant.tensions(tb.transforms.hover_forces(p)), 6)  # the lever rule
    array([2.69775, 2.20725])
    """

    def __init__(
        self,
        params: SystemParams,
        variant: Variant = "rigid",
        dt: float = DEFAULT_DT,
        *,
        xml: str | None = None,
    ) -> None:
        mj = load_mujoco()
        self.mujoco = mj
        self.params = check_params(params)
        self.variant: Variant = check_variant(variant)
        self.dt = check_number("dt", dt)
        if xml is None:
            xml = model_xml(params, variant, dt=self.dt)
        self.model = mj.MjModel.from_xml_string(xml)
        self.data = mj.MjData(self.model)
        body = mj.mjtObj.mjOBJ_BODY
        self._body = body

        def ids(kind: object, name: str) -> tuple[int, int]:
            first, second = (mj.mj_name2id(self.model, kind, f"{name}{i}") for i in (1, 2))
            return first, second

        self.bar_id = mj.mj_name2id(self.model, body, "bar")
        self.vehicle_ids = ids(body, "vehicle")
        self.attach_ids = ids(mj.mjtObj.mjOBJ_SITE, "attach")
        self.masses = (params.m1, params.m2)
        self.lengths = (params.l1, params.l2)
        self.attachments = (params.d1, params.d2)
        joint = mj.mjtObj.mjOBJ_JOINT
        if self.variant == "rigid":
            jids = ids(joint, "cable")
            self.cable_body_ids = ids(body, "cable")
        else:
            jids = ids(joint, "vehicle")
            self.tendon_ids = ids(mj.mjtObj.mjOBJ_TENDON, "cable")
        bar_joint = mj.mj_name2id(self.model, joint, "bar")
        self._bar_qpos = int(self.model.jnt_qposadr[bar_joint])
        self._bar_dof = int(self.model.jnt_dofadr[bar_joint])
        self._qpos_adr = tuple(int(self.model.jnt_qposadr[j]) for j in jids)
        self._dof_adr = tuple(int(self.model.jnt_dofadr[j]) for j in jids)
        self._buf6 = np.zeros(6)
        self._badqacc = int(mj.mjtWarning.mjWARN_BADQACC)

    @property
    def version(self) -> str:
        """MuJoCo's version."""
        return str(self.mujoco.__version__)

    # --- state conversions --------------------------------------------------------------

    def set_state(self, z: ArrayLike, t: float = 0.0) -> None:
        """Set MuJoCo's ``qpos, qvel`` (and time) from tetherbar's ``z`` (24) or ``zbar`` (30).

        ``z`` should be admissible (theory §2.3; the slack variant also takes a vehicle nearer
        than ``l_i`` to its attachment point, or moving along its cable). The bar's axis is
        local ``x``; the bar's and the cables' spins about their own axes are set to zero
        (``omega`` is taken perpendicular to ``n``). ``r_i`` of a ``zbar`` are ignored (MuJoCo
        has no thrust directions).
        """
        zz = z_of(check_vector("z", z, (Z_SIZE, ZBAR_SIZE)))
        d = self.data
        p, v = bar_position(zz), bar_velocity(zz)
        q_bar, n, omega, omega_local = bar_pose(bar_direction(zz), bar_angular_velocity(zz))
        d.qpos[:] = self.model.qpos0
        d.qvel[:] = 0.0
        d.qpos[at(self._bar_qpos, FREE_POSITION)] = p
        d.qpos[at(self._bar_qpos, FREE_QUATERNION)] = q_bar
        d.qvel[at(self._bar_dof, FREE_LINEAR)] = v
        d.qvel[at(self._bar_dof, FREE_ANGULAR)] = omega_local
        for i, (p_i, v_i) in enumerate(
            zip(vehicle_positions(zz), vehicle_velocities(zz), strict=True)
        ):
            qa, da = self._qpos_adr[i], self._dof_adr[i]
            if self.variant == "slack":
                d.qpos[at(qa, FREE_POSITION)] = p_i
                d.qpos[at(qa, FREE_QUATERNION)] = IDENTITY
                d.qvel[at(da, FREE_LINEAR)] = v_i
                continue
            a_i = p_i - p - self.attachments[i] * n
            d_i, l_i = self.attachments[i], self.lengths[i]
            q_rel, w_rel = cable_joint(q_bar, n, v, omega, a_i, v_i, d_i, l_i)
            d.qpos[at(qa, BALL_QUATERNION)] = q_rel
            d.qvel[at(da, BALL_ANGULAR)] = w_rel
        d.time = float(t)
        d.xfrc_applied[:] = 0.0
        self.mujoco.mj_forward(self.model, d)

    def state(self) -> NDArray[np.float64]:
        """tetherbar's ``z`` (24) at MuJoCo's current ``qpos, qvel``.

        Computes MuJoCo's kinematics and velocities first (``mj_fwdPosition``,
        ``mj_fwdVelocity``); the bar's spin (zero up to rounding) is removed from ``omega``.
        """
        mj, m, d = self.mujoco, self.model, self.data
        mj.mj_fwdPosition(m, d)
        mj.mj_fwdVelocity(m, d)
        return self._read()

    def _velocity(self, body: int) -> NDArray[np.float64]:
        """``(angular, linear)`` velocity of ``body`` (world frame, at its centre of mass)."""
        self.mujoco.mj_objectVelocity(self.model, self.data, self._body, body, self._buf6, 0)
        return self._buf6

    def _read(self) -> NDArray[np.float64]:
        """``z`` from MuJoCo's (already computed) positions and velocities."""
        d = self.data
        n = d.xmat[self.bar_id].reshape(3, 3)[:, 0]
        bar = self._velocity(self.bar_id)
        v, w = bar[OBJECT_LINEAR].copy(), bar[OBJECT_ANGULAR]
        omega = w - n * (n @ w)
        p_i = [d.xipos[vid] for vid in self.vehicle_ids]
        v_i = [self._velocity(vid)[OBJECT_LINEAR].copy() for vid in self.vehicle_ids]
        return z_from_blocks(d.xpos[self.bar_id], n, p_i, v, omega, v_i)

    def cable_lengths(self) -> NDArray[np.float64]:
        """Distances from the attachment points to the vehicles, m (after :meth:`state`).

        The tendons' lengths in the slack variant (MuJoCo's ``ten_length``).
        """
        d = self.data
        if self.variant == "slack":
            return np.array(d.ten_length)
        pairs = zip(self.vehicle_ids, self.attach_ids, strict=True)
        return np.array([math.dist(d.xipos[v], d.site_xpos[a]) for v, a in pairs])

    # --- forces ---------------------------------------------------------------------------

    def apply_forces(self, u: ArrayLike) -> None:
        """Vehicle forces ``u = (u1, u2)`` (6,), N, world frame, at the vehicles' centres."""
        u_ = np.asarray(u, dtype=float)
        for vid, part in zip(self.vehicle_ids, PAIR, strict=True):
            self.data.xfrc_applied[vid, WRENCH_FORCE] = u_[part]

    def tensions(self, u: ArrayLike) -> NDArray[np.float64]:
        """Cable tensions ``(T1, T2)``, N, at the current state under vehicle forces ``u``.

        MuJoCo's own dynamics (``mj_forward``, ``mj_rnePostConstraint``) give each vehicle's
        acceleration ``a_i``; the force the cable exerts on the vehicle is then
        ``u_i - m_i (a_i + g e3)`` (Newton), and its component along the cable, toward the bar,
        is ``T_i``: ``T_i = n_i . (u_i - m_i (a_i + g e3))`` with ``n_i`` from the attachment
        point to the vehicle. Zero (to the solver's tolerance) while a cable is slack.
        """
        mj, m, d, res = self.mujoco, self.model, self.data, self._buf6
        u_ = np.asarray(u, dtype=float)
        self.apply_forces(u_)
        mj.mj_forward(m, d)
        mj.mj_rnePostConstraint(m, d)
        out = np.empty(2)
        for i, (vid, part) in enumerate(zip(self.vehicle_ids, PAIR, strict=True)):
            # with flg_local=0: world orientation, at the body's centre; MuJoCo's body
            # accelerations include the gravity offset (what an accelerometer reads: a + g e3)
            mj.mj_objectAcceleration(m, d, self._body, vid, res, 0)
            a = d.xipos[vid] - d.site_xpos[self.attach_ids[i]]
            n_i = a / np.linalg.norm(a)
            out[i] = n_i @ (u_[part] - self.masses[i] * res[OBJECT_LINEAR])
        return out

    def step(self, t: float | None = None) -> None:
        """One MuJoCo step (from time ``t`` if given) with the forces set by
        :meth:`apply_forces` held over it."""
        if t is not None:
            self.data.time = t
        self.mujoco.mj_step(self.model, self.data)

    def unstable(self) -> bool:
        """MuJoCo met a non-finite acceleration and reset its state (``mjWARN_BADQACC``)."""
        return bool(self.data.warning[self._badqacc].number > 0)

    def check_stable(self, t: float, inputs: str) -> None:
        """Raise RuntimeError if MuJoCo became :meth:`unstable` in the step from ``t`` (an open
        loop has no status to end with); ``inputs`` names what to make milder."""
        if self.unstable():
            raise RuntimeError(
                f"MuJoCo became unstable at t = {t:.4f} s (mjWARN_BADQACC): a non-finite "
                f"acceleration; try a smaller dt or milder {inputs}"
            )
