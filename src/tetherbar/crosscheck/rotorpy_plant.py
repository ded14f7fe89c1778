"""RotorPy as an independent engine: the vehicles RotorPy's quadrotors, the bar and cables
tetherbar's, integrated jointly.

Each vehicle is a :class:`~tetherbar.crosscheck.rotorpy_vehicle.CabledMultirotor`, RotorPy's
``Multirotor`` (rigid body, quaternion attitude, first-order motor lags, and with ``aero=True``
its aerodynamic wrench: frame drag, rotor drag, translational lift) with the cable force added
to its state derivative. The bar (``p, n, v, omega``) and the rigid cables are tetherbar's
model (theory §2.5). One state vector holds the bar's 12 entries and both RotorPy states (20
each: position, velocity, quaternion, body rates, wind, rotor speeds), 52 in all
(:data:`JOINT`), integrated by tetherbar's adaptive integrator (SciPy's DOP853) with the events,
statuses and budgets of every other engine.

The coupling, at every evaluation of the vector field:

1. the controller (a :class:`tetherbar.TorqueController`, or step 4 behind a rate loop) reads
   the 48-state ``x = (z, R_1, R_2, Omega_1, Omega_2)`` built from the joint state (``R_i``
   from RotorPy's quaternion) and commands ``(U_i, tau_i)``, allocated to rotor speed commands
   by tetherbar's allocation (:func:`tetherbar.sim.rotors.allocate`: thrust, then roll and
   pitch, then yaw);
2. RotorPy's own state derivative of each vehicle without the cable gives the force ``u_i`` of
   its rotors and of the air (``u_i = m_i (v_i' + g e3)``);
3. tetherbar's model gives the cable tensions ``T_i`` for these forces (companion eq. (8)) and
   the bar's acceleration;
4. each vehicle's derivative gets the cable force ``-T_i n_i``.

The vehicles' accelerations are then exactly those of tetherbar's model for the forces ``u_i``,
so the cable constraints hold up to the integration error; the result's ``constraint_drift``
is the manifold residual at each sample (measured: below 1e-12 over 30 s). With ``aero=False``
the engine is tetherbar's rotor-level plant written another way, and the two agree to the
integration tolerance (``tests/test_rotorpy.py``). Not modelled: aerodynamics of the bar and the
cables, ground contact, motor noise.

RotorPy is imported only when a run is checked (:func:`load_rotorpy` says how to install the
optional extra ``tetherbar[rotorpy]``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ..control.rate_loop import RateLoopController
from ..control.torque import TorqueController
from ..params import SystemParams
from ..rigid import orthogonality_drift, thrust_directions, world_rates, zbar_of
from ..sim.events import Budget, Probe, Stage, Supervision
from ..sim.protocol import cached, check_samples, check_torque_level
from ..sim.result import SimulationResult, Status, assemble_rigid
from ..sim.rigid import check_rigid_state, heading_edge
from ..sim.rotors import RotorOptions, allocate
from ..sim.solvers import Adaptive
from ..state import PAIR, X_RIGID_SIZE, XR, Z, check_number, pair, shorten, z_from_blocks
from ..symbolic import dynamics as dyn
from ..symbolic.backend import FastFunction, compile_function
from .closed_loop import controller_outputs

__all__ = [
    "AERO_KEYS",
    "JOINT",
    "JointProbe",
    "RotorpyOptions",
    "RotorpyPlant",
    "RunArguments",
    "fly_rotorpy",
    "load_rotorpy",
    "rotorpy_version",
]

#: What to run to install RotorPy.
INSTALL_HINT = "pip install 'tetherbar[rotorpy]'"


def load_rotorpy() -> Any:
    """The ``rotorpy`` module, or ImportError saying how to install the extra."""
    try:
        import rotorpy
    except ImportError as exc:
        raise ImportError(
            f"the RotorPy engine needs the package rotorpy ({exc}): {INSTALL_HINT}"
        ) from None
    return rotorpy


def rotorpy_version() -> str:
    """The installed RotorPy's version."""
    from importlib.metadata import version

    load_rotorpy()
    return version("rotorpy")


class _JointLayout:
    """The joint state (52,): the bar's ``p, n, v, omega`` (tetherbar's, theory §2.2), then
    each vehicle's RotorPy state (20, :data:`~tetherbar.crosscheck.rotorpy_vehicle.RP`)."""

    size = 52
    p = slice(0, 3)
    n = slice(3, 6)
    v = slice(6, 9)
    omega = slice(9, 12)
    bar = slice(0, 12)
    vehicles = (slice(12, 32), slice(32, 52))

    def __repr__(self) -> str:
        return "JOINT(size=52: p, n, v, omega, vehicle 1 (20), vehicle 2 (20))"


#: The slices of the joint state.
JOINT: Any = _JointLayout()
#: The slices of each vehicle's four rotor speeds in the stacked (8,) commands.
ROTORS = (slice(0, 4), slice(4, 8))

Controllers = TorqueController | RateLoopController


#: RotorPy's aerodynamic parameters: the frame's parasitic drag, the rotor drag and induced
#: inflow, the translational lift, the flapping moment.
AERO_KEYS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_h", "k_flap")


def _check_coefficients(value: Any) -> tuple[tuple[tuple[str, float], ...], ...] | None:
    """The pair of coefficient overrides as sorted ``(key, value)`` tuples, or raise."""
    if value is None:
        return None
    if isinstance(value, str | bytes | Mapping) or not hasattr(value, "__len__") or len(value) != 2:
        raise TypeError(
            "RotorpyOptions.coefficients must be a pair of mappings (one per vehicle) or None, "
            f"got {shorten(value)}"
        )
    out = []
    for i, table in enumerate(value):
        name = f"RotorpyOptions.coefficients[{i}]"
        if table is None:
            table = {}
        if not isinstance(table, Mapping):
            raise TypeError(
                f"{name} must be a mapping of {AERO_KEYS} or None, got {shorten(table)}"
            )
        unknown = sorted(str(k) for k in table if k not in AERO_KEYS)
        if unknown:
            raise ValueError(
                f"{name} has unknown key(s) {unknown}: expected some of {', '.join(AERO_KEYS)}"
            )
        pairs = tuple(
            (k, check_number(f"{name}[{k!r}]", table[k], inclusive=True)) for k in sorted(table)
        )
        out.append(pairs)
    return tuple(out)


def _check_wind(value: Any) -> tuple[float, float, float]:
    what = "a 3-vector of finite numbers (the wind velocity in the world frame, m/s)"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"RotorpyOptions.wind must be {what}, got {shorten(value)}") from None
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ValueError(f"RotorpyOptions.wind must be {what}, got {shorten(value)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class RotorpyOptions:
    """Fly rigid vehicles as RotorPy quadrotors: ``plant=RotorpyOptions(...)``.

    A :class:`tetherbar.sim.protocol.PlantSpec` for a :class:`tetherbar.TorqueController` (or
    a :class:`tetherbar.control.RateLoopController`), flown by :class:`RotorpyPlant`;
    :func:`fly_rotorpy` is the entry point. Needs the optional extra ``tetherbar[rotorpy]``.

    Parameters
    ----------
    aero : bool
        RotorPy's aerodynamics on (frame drag, rotor drag and inflow, translational lift) with
        the coefficients of
        :func:`~tetherbar.crosscheck.rotorpy_vehicle.aero_coefficients`. Default True.
    wind : 3-vector
        A steady wind velocity, world frame, m/s (acts only with ``aero``). Default zero.
    coefficients : pair of mappings, optional
        Per vehicle, aerodynamic coefficients that replace the scaled ones: RotorPy's keys
        (:data:`AERO_KEYS`: ``c_Dx, c_Dy, c_Dz`` in N/(m/s)^2, ``k_d, k_z`` in
        N/(rad/s)/(m/s), ``k_h`` in N/(m/s)^2, ``k_flap`` in N m/(rad/s)/(m/s)), each a finite
        number >= 0; a key left out keeps its scaled value. Default: none replaced.
    rotors : RotorOptions, optional
        The vehicles' rotors (arm, ``k_f``, ``k_m``, motor lag, speed limits). Default:
        :meth:`RotorOptions.for_system` of the plant's parameters (the rotors of the preset
        ``paper-circle-rigid`` for the paper's parameters).

    Notes
    -----
    Of the run's arguments the plant honours ``t_final``, ``rtol``, ``atol``, ``sample_dt``,
    ``max_step``, ``progress``, ``max_steps`` and ``max_wall_time``; it is integrated by DOP853
    (another ``method`` is refused).
    """

    aero: bool = True
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotors: RotorOptions | None = None
    coefficients: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.aero, bool):
            raise TypeError(f"RotorpyOptions.aero must be True or False, got {shorten(self.aero)}")
        object.__setattr__(self, "wind", _check_wind(self.wind))
        object.__setattr__(self, "coefficients", _check_coefficients(self.coefficients))
        if self.rotors is not None and not isinstance(self.rotors, RotorOptions):
            raise TypeError(
                "RotorpyOptions.rotors must be a tetherbar.sim.RotorOptions or None, got "
                f"{shorten(self.rotors)}"
            )

    def rotors_for(self, params: SystemParams) -> RotorOptions:
        """The rotors flown: :attr:`rotors`, or the default ones for ``params``."""
        return self.rotors if self.rotors is not None else RotorOptions.for_system(params)

    # --- the PlantSpec protocol (tetherbar.sim.protocol) ------------------------------------

    def check_run(self, controller: Any, method: Any, args: Any) -> None:
        """Refuse, naming it, what the RotorPy plant cannot fly; say how to install RotorPy."""
        check_torque_level("RotorpyOptions", controller, TypeError)
        if method not in (None, "DOP853"):
            raise ValueError(
                f"method = {method!r:.80} cannot be used with RotorpyOptions: the joint state "
                "is integrated by DOP853; omit method"
            )
        check_samples(args.t_final, args.sample_dt)
        load_rotorpy()

    def initial_state(self, params: Any, zbar0: Any) -> NDArray[np.float64]:
        """The 48-state ``zbar0`` checked (``z`` on the manifold, ``R_i`` on SO(3))."""
        return check_rigid_state(params, "zbar0", zbar0)

    def build(self, params: SystemParams) -> RotorpyPlant:
        """The plant that flies the run."""
        return RotorpyPlant(params, self)


@dataclass(frozen=True)
class RunArguments:
    """The arguments of a run that :class:`RotorpyPlant` reads (those of
    :func:`tetherbar.simulate` it honours), checked."""

    t_final: float
    rtol: float = 1e-10
    atol: float = 1e-10
    sample_dt: float = 0.01
    max_step: float = math.inf
    progress: Callable[[float], None] | None = None
    max_steps: int | None = None
    max_wall_time: float | None = None

    def __post_init__(self) -> None:
        for name in ("t_final", "rtol", "atol", "sample_dt"):
            object.__setattr__(self, name, check_number(name, getattr(self, name)))
        object.__setattr__(self, "max_step", check_number("max_step", self.max_step,
                                                          allow_inf=True))  # fmt: skip
        steps = check_number("max_steps", self.max_steps, integer=True, optional=True)
        wall = check_number("max_wall_time", self.max_wall_time, optional=True)
        object.__setattr__(self, "max_steps", steps)
        object.__setattr__(self, "max_wall_time", wall)
        if self.progress is not None and not callable(self.progress):
            raise TypeError(
                f"progress must be a function of t or None, got {type(self.progress).__name__}"
            )

    def budget(self) -> Budget:
        return Budget(self.max_steps, self.max_wall_time)


# --- the tetherbar side: command and cables, as CasADi functions -----------------------------


@dataclass
class _Graphs:
    command: FastFunction  # (t, x) -> (w_cmd (8), alpha (2), beta (2), margins (6), heading (2))
    cables: FastFunction  # (z, u) -> (T (2), z_dot (24), n (6))


def _build_graphs(controller: Controllers, params: SystemParams, rotors: RotorOptions) -> _Graphs:
    assert rotors.rotors is not None
    t, x = ca.SX.sym("t"), ca.SX.sym("x", X_RIGID_SIZE)
    law = controller.graphs.torque(t=t, x=x)
    w_cmd, alphas, betas = [], [], []
    for i, rot in enumerate(rotors.rotors):
        f, alpha, beta = allocate(rot, law["U"][i], pair(law["tau"])[i])
        w_cmd.append(ca.sqrt(f / rot.k_f))
        alphas.append(alpha)
        betas.append(beta)
    command = ca.Function(
        "rotorpy_command", [t, x],
        [ca.vertcat(*w_cmd), ca.vertcat(*alphas), ca.vertcat(*betas), law["margins"],
         law["heading_margin"]],
    )  # fmt: skip
    z, u = ca.SX.sym("z", 24), ca.SX.sym("u", 6)
    cables = ca.Function(
        "rotorpy_cables", [z, u],
        [dyn.tensions(params, z, u), dyn.vector_field(params, z, u),
         dyn.cable_directions_flat(params, z)],
    )  # fmt: skip
    fast = compile_function if controller.compiled else (lambda fn: fn)
    return _Graphs(FastFunction(fast(command)), FastFunction(fast(cables)))


# --- the joint state ------------------------------------------------------------------------


def _vehicle_blocks(y: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    return [y[JOINT.vehicles[i]] for i in range(2)]


class RotorpyPlant:
    """tetherbar's bar and cables with two RotorPy quadrotors, for a torque-level controller:
    the :class:`tetherbar.sim.protocol.Plant` that :class:`RotorpyOptions` builds (module
    docstring).

    The result's ``state`` is ``zbar = (z, r_1, r_2)``, ``rigid_state`` the 48-state (``R_i``
    from RotorPy's quaternions), ``u`` the forces of the rotors and the air on the vehicles
    (world frame), ``U`` their components along ``r_i``, ``torques`` the body torques of the
    rotors and the air, ``tensions`` those of tetherbar's model for these forces,
    ``rotor_speeds`` RotorPy's rotor speeds; ``stats`` adds ``rotorpy_version``, ``aero``,
    ``quaternion_drift`` (largest ``| |q_i| - 1 |``), ``rotation_drift`` and the fractions of
    samples with the roll/pitch or yaw torque cut by the allocation.
    """

    def __init__(self, params: SystemParams, options: RotorpyOptions) -> None:
        self.params, self.options = params, options
        self.rotors = options.rotors_for(params)

    def vehicles(self, controller: Controllers) -> list[Any]:
        """The two :class:`~tetherbar.crosscheck.rotorpy_vehicle.CabledMultirotor`: the plant's
        masses, the controller's inertias (``controller.vehicles``), the rotors, the
        aerodynamic coefficients scaled to each vehicle's hover thrust (its weight and its
        share of the bar's, by the lever rule)."""
        from .rotorpy_vehicle import CabledMultirotor, aero_coefficients, quad_params

        p = self.params
        assert self.rotors.rotors is not None
        span = abs(p.d1) + abs(p.d2)
        masses = (p.m1, p.m2)
        shares = (p.m * abs(p.d2) / span, p.m * abs(p.d1) / span)
        out = []
        for i, rot in enumerate(self.rotors.rotors):
            aero = aero_coefficients(rot, (masses[i] + shares[i]) * p.g)
            if self.options.coefficients is not None:
                aero.update(dict(self.options.coefficients[i]))
            params_i = quad_params(masses[i], controller.vehicles.J_array(i), rot, aero)
            out.append(CabledMultirotor(params_i, g=p.g, aero=self.options.aero))
        return out

    # -- conversions -----------------------------------------------------------------------

    @staticmethod
    def rigid_state(y: NDArray[np.float64]) -> NDArray[np.float64]:
        """The 48-state of the joint state ``y`` (52,): ``R_i`` from RotorPy's quaternions."""
        from .rotorpy_vehicle import RP

        s = _vehicle_blocks(y)
        x = np.empty(X_RIGID_SIZE)
        x[XR.z] = z_from_blocks(
            y[JOINT.p], y[JOINT.n], [s[0][RP.x], s[1][RP.x]], y[JOINT.v], y[JOINT.omega],
            [s[0][RP.v], s[1][RP.v]],
        )  # fmt: skip
        R = Rotation.from_quat(np.stack([s[0][RP.q], s[1][RP.q]])).as_matrix()
        for i in range(2):
            x[XR.R[i]] = R[i].ravel()
            x[XR.Omega[i]] = s[i][RP.w]
        return x

    def joint_state(
        self, x: NDArray[np.float64], rotor_speeds: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The joint state (52,) of the 48-state ``x`` and the rotor speeds (8,), rad/s."""
        from .rotorpy_vehicle import RP

        y = np.zeros(JOINT.size)
        z = x[XR.z]
        y[JOINT.p], y[JOINT.n], y[JOINT.v], y[JOINT.omega] = z[Z.p], z[Z.n], z[Z.v], z[Z.omega]
        for i, (sp, sv) in enumerate(((Z.p1, Z.v1), (Z.p2, Z.v2))):
            s = np.zeros(20)
            s[RP.x], s[RP.v] = z[sp], z[sv]
            s[RP.q] = Rotation.from_matrix(x[XR.R[i]].reshape(3, 3)).as_quat()
            s[RP.w] = x[XR.Omega[i]]
            s[RP.wind] = self.options.wind
            s[RP.rotor_speeds] = rotor_speeds[ROTORS[i]]
            y[JOINT.vehicles[i]] = s
        return y

    # -- the vector field ------------------------------------------------------------------

    def _evaluate(
        self, graphs: _Graphs, vehicles: list[Any], t: float, y: NDArray[np.float64]
    ) -> dict[str, Any]:
        """Everything at ``(t, y)``: the derivative and what the plant applies."""
        from .rotorpy_vehicle import RP

        x = self.rigid_state(y)
        w_cmd, alpha, beta, margins, heading = graphs.command(t, x)
        s = _vehicle_blocks(y)
        free, u = [], np.empty(6)
        for i, veh in enumerate(vehicles):
            cmd = np.clip(w_cmd[ROTORS[i]], veh.rotor_speed_min, veh.rotor_speed_max)
            free.append(veh.free_derivative(t, s[i], cmd))
            u[PAIR[i]] = veh.applied_force(free[-1])
        T, z_dot, n = graphs.cables(x[XR.z], u)
        y_dot = np.empty(JOINT.size)
        y_dot[JOINT.p], y_dot[JOINT.n] = z_dot[Z.p], z_dot[Z.n]
        y_dot[JOINT.v], y_dot[JOINT.omega] = z_dot[Z.v], z_dot[Z.omega]
        for i, veh in enumerate(vehicles):
            y_dot[JOINT.vehicles[i]] = veh.with_force(free[i], -T[i] * pair(n)[i])
        return {
            "y_dot": y_dot, "x": x, "u": u, "tensions": T, "z_dot": z_dot,
            "margins": np.concatenate([T, margins, heading]), "heading_margin": heading,
            "alpha": alpha, "beta": beta, "w_cmd": w_cmd,
            "tau": np.concatenate([veh.applied_torque(s[i], free[i]) for i, veh in
                                   enumerate(vehicles)]),
            "quaternion_drift": max(abs(np.linalg.norm(s[i][RP.q]) - 1.0) for i in range(2)),
        }  # fmt: skip

    def vector_field(
        self, controller: Controllers
    ) -> Callable[[float, NDArray[np.float64]], dict[str, Any]]:
        """``evaluate(t, y) -> dict``: the joint state's derivative ``y_dot`` and everything
        computed on the way (``x``, ``u``, ``tensions``, ``z_dot``, ``margins``,
        ``heading_margin``, ``alpha``, ``beta``, ``w_cmd``, ``tau``)."""
        graphs = self._graphs(controller)
        vehicles = self.vehicles(controller)
        return lambda t, y: self._evaluate(graphs, vehicles, t, y)

    def _graphs(self, controller: Controllers) -> _Graphs:
        return cached(
            controller, "rotorpy", (self.params, self.rotors),
            lambda: _build_graphs(controller, self.params, self.rotors),
        )  # fmt: skip

    # -- the run ---------------------------------------------------------------------------

    def fly(self, controller: Controllers, x0: NDArray[np.float64], args: Any) -> SimulationResult:
        """Fly ``controller`` from the 48-state ``x0`` with the run's checked ``args``."""
        from .rotorpy_vehicle import RP

        wall0 = time.perf_counter()
        evaluate = self.vector_field(controller)
        # the motors start at the speeds commanded at x0
        y0 = self.joint_state(x0, self._graphs(controller).command(0.0, x0)[0])

        def rhs(t: float, y: NDArray[np.float64]) -> tuple[NDArray[np.float64]]:
            return (evaluate(t, y)["y_dot"],)

        def monitor(t: float, y: NDArray[np.float64]) -> tuple[NDArray[np.float64]]:
            return (evaluate(t, y)["margins"],)

        def stage(key: str) -> Callable[[float, NDArray[np.float64]], Any]:
            return lambda t, y: evaluate(t, y)[key]

        stages: list[Stage] = [
            (
                "the rigid-vehicle state x (R_i from the quaternions)",
                lambda t, y: self.rigid_state(y),
            ),
            ("the rotor speed commands", stage("w_cmd")),
            ("the forces of the rotors and the air (u1, u2)", stage("u")),
            ("the cable tensions (T1, T2)", stage("tensions")),
            ("the state derivative", stage("y_dot")),
        ]
        probe = JointProbe(controller.reference, stages)
        supervision = Supervision(args.budget(), probe, args.progress)
        adaptive = Adaptive("DOP853", args.rtol, args.atol, args.sample_dt, args.max_step)
        run = adaptive.integrate(rhs, monitor, y0, args.t_final, supervision)

        samples = [evaluate(float(t), y) for t, y in zip(run.t, run.states, strict=True)]
        stack = {k: np.array([smp[k] for smp in samples]) for k in samples[0]}
        # the heading margins are monitored at every step (a crossing is located); a touch of
        # zero between two step ends is caught at the samples only
        edge = heading_edge(run.t, stack["heading_margin"], run.t_event)
        if edge is not None:
            keep, run.message, run.t_event = edge
            run.status = Status.ILL_POSED
            run.t, run.states = run.t[:keep], run.states[:keep]
            stack = {k: v[:keep] for k, v in stack.items()}
        xs, joint = stack["x"], run.states
        zbars = zbar_of(xs)
        U = np.einsum("nki,nki->nk", stack["u"].reshape(-1, 2, 3), thrust_directions(xs))
        rot = orthogonality_drift(xs)
        run.applied = {"U": U, "omega_r": world_rates(xs).reshape(-1, 6), "u": stack["u"],
                       "tensions": stack["tensions"]}  # fmt: skip
        outputs = controller_outputs(controller.step4, self.params, run.t, zbars)
        lyap = controller.graphs.lyapunov.map(len(run.t))(ca.DM(run.t).T, ca.DM(xs.T))
        outputs["V"], outputs["W"] = (np.asarray(ca.densify(v)).T for v in lyap)
        run.stats.update({
            "plant": f"rotorpy {rotorpy_version()} (aero {'on' if self.options.aero else 'off'})",
            "rotorpy_version": rotorpy_version(),
            "aero": self.options.aero,
            "wind": list(self.options.wind),
            "quaternion_drift": float(stack["quaternion_drift"].max()),
            "rotation_drift": float(np.max(rot)) if len(rot) else 0.0,
            "roll_pitch_saturated_fraction": float((stack["alpha"] < 1.0 - 1e-12).any(1).mean()),
            "yaw_saturated_fraction": float((stack["beta"] < 1.0 - 1e-12).any(1).mean()),
        })  # fmt: skip
        run.states = zbars
        speeds = [joint[:, JOINT.vehicles[i]][:, RP.rotor_speeds] for i in range(2)]
        return assemble_rigid(
            run, outputs, wall0=wall0, reference=controller.reference,
            d_i=(self.params.d1, self.params.d2), rigid_state=xs,
            torques=stack["tau"].reshape(-1, 2, 3), rotation_drift=np.asarray(rot),
            rotor_speeds=np.stack(speeds, axis=1),
        )  # fmt: skip


class JointProbe(Probe):
    """Names the first non-finite quantity at ``(t, y)``: a block of the joint state first
    (:data:`JOINT`), then the reference and the stages, in causal order."""

    def __init__(self, reference: Any, stages: list[Stage]) -> None:
        super().__init__(reference, stages, 0)

    def explain(self, t: float, s: NDArray[np.float64]) -> tuple[str, bool]:
        from .rotorpy_vehicle import RP

        y = np.asarray(s, dtype=float)
        if not np.isfinite(y).all():
            bad = [name for name in ("p", "n", "v", "omega")
                   if not np.isfinite(y[getattr(JOINT, name)]).all()]  # fmt: skip
            for i, block in enumerate(_vehicle_blocks(y)):
                bad += [f"vehicle {i + 1}'s {name}" for name in RP.names
                        if not np.isfinite(block[getattr(RP, name)]).all()]  # fmt: skip
            return f"the state (non-finite in {', '.join(bad)})", False
        return super().explain(t, y)


def fly_rotorpy(
    params: SystemParams,
    controller: Controllers,
    x0: ArrayLike,
    t_final: float,
    *,
    aero: bool = True,
    wind: ArrayLike = (0.0, 0.0, 0.0),
    rotors: RotorOptions | None = None,
    coefficients: Any = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    sample_dt: float = 0.01,
    max_step: float = math.inf,
    progress: Callable[[float], None] | None = None,
    max_steps: int | None = None,
    max_wall_time: float | None = None,
) -> SimulationResult:
    """A torque-level controller flying two RotorPy quadrotors on tetherbar's bar and cables.

    The RotorPy engine (module docstring): the plant of
    ``RotorpyOptions(aero, wind, rotors)``, with the argument checks, statuses and messages of
    :func:`tetherbar.simulate`.

    Parameters
    ----------
    params : SystemParams
        The plant's bar, cables and vehicle masses (may differ from ``controller.params``).
    controller : TorqueController or RateLoopController
        The law; its ``vehicles`` give the RotorPy vehicles' inertias.
    x0 : ndarray, shape (48,)
        The initial rigid-vehicle state (:data:`tetherbar.state.XR`); the rotors start at the
        speeds commanded there.
    t_final : float
        Duration, s.
    aero, wind, rotors, coefficients
        As :class:`RotorpyOptions`.
    rtol, atol, sample_dt, max_step, progress, max_steps, max_wall_time
        As :func:`tetherbar.simulate`.

    Returns
    -------
    SimulationResult
        As a run of the rotor-level plant (:class:`RotorpyPlant` says what each field holds).

    Raises
    ------
    ImportError
        RotorPy is not installed (the message says how to install it).
    TypeError, ValueError
        A bad argument, named in the message.

    Examples
    --------
    >>> import tetherbar as tb
    >>> from tetherbar.config import load_scenario
    >>> sc = load_scenario("paper-circle-rigid")
    >>> ctrl = sc.controller()
    >>> res = fly_rotorpy(sc.params, ctrl, sc.initial_state(ctrl), 0.05, aero=True)
    >>> res.status.name, res.rigid_state.shape, res.rotor_speeds.shape
    ('SUCCESS', (6, 48), (6, 2, 4))
    """
    if not isinstance(params, SystemParams):
        raise TypeError(f"params must be a tetherbar.SystemParams, got {type(params).__name__}")
    options = RotorpyOptions(aero=aero, wind=wind, rotors=rotors, coefficients=coefficients)  # type: ignore[arg-type]
    args = RunArguments(
        t_final=t_final, rtol=rtol, atol=atol, sample_dt=sample_dt, max_step=max_step,
        progress=progress, max_steps=max_steps, max_wall_time=max_wall_time,
    )  # fmt: skip
    options.check_run(controller, None, args)
    state = check_rigid_state(params, "x0", x0)
    return options.build(params).fly(controller, state, args)
