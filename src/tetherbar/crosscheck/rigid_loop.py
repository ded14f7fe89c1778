"""Closed loop: step 5's torque-level law (theory §9) flying MuJoCo's rigid vehicles.

:class:`MujocoRigidOptions` is a :class:`tetherbar.sim.protocol.PlantSpec`: it checks a run of
a :class:`tetherbar.TorqueController` and builds :class:`MujocoRigidClosedLoop`, which flies
the law on the model of :func:`~tetherbar.crosscheck.rigid_mjcf.rigid_model_xml`: the vehicles
rigid bodies on ball joints at the rigid cables' ends (or on free joints, tied by cables that
go slack), driven by a thrust along their body ``z`` axes and body torques (or by their four
rotors, :class:`RotorDrive`). :func:`fly_rigid_mujoco` runs it with the options as keywords.

At every control update the law reads MuJoCo's 48-state (:meth:`MujocoRigidPlant.state`) and
returns ``(U, tau)`` (:meth:`TorqueController.torque_command`), held until the next update
(zero-order hold; by default every MuJoCo step). The run ends as tetherbar's own runs do: a
domain edge of the law stops it with the status and message of :mod:`tetherbar.sim.margins`
(``NON_FINITE`` for a non-finite command); a rigid cable that pushed (``T_i <= 0`` at a
sample), or a slack cable that went slack, is reported as ``CABLE_SLACK`` at the end, the
trajectory flown on (or stopped there: ``stop_on_slack``); MuJoCo's own
failure is ``INTEGRATOR_FAILURE`` and a run over ``max_wall_time`` ``BUDGET_EXCEEDED``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.errors import ControlDomainError, NonFiniteError
from ..control.torque import TorqueController
from ..params import SystemParams
from ..rigid import VehicleParams, orthogonality_drift, world_rates, zbar_of
from ..sim.events import MAX_SAMPLES, Budget
from ..sim.margins import N_POINT_MASS
from ..sim.protocol import cached
from ..sim.result import Integration, SimulationResult, Status, assemble_rigid
from ..sim.rigid import check_rigid_state
from ..sim.rotors import RotorOptions, allocate, allocation_matrix
from ..state import X_RIGID_SIZE, XR, ZBAR, ZBAR_SIZE, check_number, check_vector, shorten
from ..symbolic import dynamics as dyn
from ..transforms import hover_state
from .closed_loop import check_loop_options, domain_error, step_loop
from .convert import check_initial_state
from .mjcf import DEFAULT_DT, Variant, check_params
from .plant import INTEGRATOR_OPTIONS, check_mujoco_run, step_grid
from .rigid_mjcf import check_vehicles
from .rigid_plant import MujocoRigidPlant
from .slack import SLACK_TOLERANCE

__all__ = ["MujocoRigidOptions", "MujocoRigidClosedLoop", "fly_rigid_mujoco"]


@dataclass(frozen=True)
class MujocoRigidOptions:
    """Fly MuJoCo's rigid vehicles with a :class:`tetherbar.TorqueController`.

    A :class:`tetherbar.sim.protocol.PlantSpec` (``plant=MujocoRigidOptions(...)``) that
    builds :class:`MujocoRigidClosedLoop`; :func:`fly_rigid_mujoco` flies it. Needs the
    optional extra ``tetherbar[mujoco]``.

    Parameters
    ----------
    dt : float
        MuJoCo's step, s (RK4); ``t_final`` is rounded to whole steps and ``sample_dt`` must be
        a multiple of it.
    control_dt : float, optional
        Interval between control updates (zero-order hold), a multiple of ``dt``, s. Default:
        every step.
    vehicles : VehicleParams, optional
        The plant's vehicles (their inertias may differ from the controller's). Default: the
        controller's.
    cables : {"rigid", "slack"}
        ``"rigid"`` (default): tetherbar's rigid cables, each vehicle on a ball joint at its
        cable's end. ``"slack"``: each vehicle on a free joint, tied by a tendon that goes slack
        when the vehicle moves toward the bar (see
        :func:`~tetherbar.crosscheck.rigid_mjcf.rigid_model_xml`).
    slack_tolerance : float
        A cable shorter than ``l_i`` by more than this (m) counts as slack (slack cables,
        checked at every step).
    stop_on_slack : bool
        Stop when a cable goes slack (default: fly on and report it).
    rotors : RotorOptions, optional
        Fly the vehicles on their four rotors (:class:`RotorDrive`: the rotor-level plant's
        allocation and motor lag, each rotor's thrust and drag torque applied by MuJoCo at
        its site). Default: the thrust and torques applied exactly.

    Notes
    -----
    Of a run's arguments MuJoCo honours ``t_final``, ``sample_dt``, ``progress``,
    ``max_steps`` (checked before the run: the steps are fixed) and ``max_wall_time``;
    ``method``, ``rtol``, ``atol``, ``max_step`` and ``dt`` (tetherbar's integrators') are
    refused unless left at their defaults.
    """

    dt: float = DEFAULT_DT
    control_dt: float | None = None
    vehicles: VehicleParams | None = None
    cables: Variant = "rigid"
    slack_tolerance: float = SLACK_TOLERANCE
    stop_on_slack: bool = False
    rotors: RotorOptions | None = None

    def __post_init__(self) -> None:
        if self.rotors is not None and not isinstance(self.rotors, RotorOptions):
            raise TypeError(
                "MujocoRigidOptions.rotors must be a tetherbar.sim.RotorOptions or None, got "
                f"{type(self.rotors).__name__}"
            )
        check_loop_options(self, "MujocoRigidOptions.")
        if self.vehicles is not None and not isinstance(self.vehicles, VehicleParams):
            raise TypeError(
                "MujocoRigidOptions.vehicles must be a tetherbar.VehicleParams or None, got "
                f"{type(self.vehicles).__name__}"
            )

    def check_run(self, controller: Any, method: Any, args: Any) -> None:
        """Refuse, naming it, a controller or an argument MuJoCo cannot honour; refuse a run
        of more steps than ``MAX_SAMPLES`` or the step budget; say how to install MuJoCo if
        it is missing."""
        flies = (
            "tetherbar.TorqueController (torques on rigid vehicles)",
            "a tetherbar.Controller flies tetherbar.crosscheck.MujocoOptions",
        )
        check_mujoco_run(
            "MujocoRigidOptions", self.dt, controller, TorqueController, flies, method, args
        )

    def initial_state(self, params: Any, zbar0: ArrayLike) -> NDArray[np.float64]:
        """The 48-state checked: ``R_i`` on SO(3), ``z`` admissible for ``params`` (slack
        cables: or vehicles nearer than ``l_i`` to their attachment points)."""
        return check_start(check_params(params), "zbar0", zbar0, self.cables)

    def build(self, params: SystemParams) -> MujocoRigidClosedLoop:
        """The plant that flies the run."""
        return MujocoRigidClosedLoop(check_params(params), self)


def check_start(
    params: SystemParams, name: str, x: ArrayLike, cables: Variant
) -> NDArray[np.float64]:
    """The initial 48-state ``x`` checked for ``cables``, or raise ValueError naming ``name``.

    Rigid cables: :func:`tetherbar.sim.rigid.check_rigid_state`. Slack cables: its checks of
    the rotations, and ``z`` as :func:`~tetherbar.crosscheck.convert.check_initial_state`
    accepts it for the slack variant (a cable may start slack).
    """
    if cables == "rigid":
        return check_rigid_state(params, name, x)
    arr = check_vector(name, x, X_RIGID_SIZE)
    on_manifold = arr.copy()
    on_manifold[XR.z] = hover_state(params)  # the rotations checked alone
    check_rigid_state(params, name, on_manifold)
    check_initial_state(params, name, zbar_of(arr), "slack", ZBAR_SIZE)
    return arr


def _sampler(controller: TorqueController, params: SystemParams) -> ca.Function:
    """What :func:`tetherbar.sim.result.assemble` reads at each sample, as one function of
    ``(t, x)``: step 4's diagnostics at ``zbar``, ``V1..V5``, ``W1..W5``, the reference and
    the manifold residual of the plant ``params`` (the heading margins are checked by
    :meth:`TorqueController.torque_command` at every update)."""

    def build() -> ca.Function:
        t, x = ca.SX.sym("t"), ca.SX.sym("x", X_RIGID_SIZE)
        zbar = dyn.zbar_of(x)
        d4 = controller.step4.graphs.diagnostics(t=t, zbar=zbar)
        V, W = controller.graphs.lyapunov(t, x)
        ref = controller.reference
        outputs = {
            **{k: d4[k] for k in ("e_p", "cos_theta", "cos_gamma", "T_cl_norm", "n_dot_r")},
            "V": V, "W": W,
            "ref_p": ref.position(t), "ref_n": ref.direction(t),
            "drift": ca.mmax(ca.fabs(dyn.constraint_residual(params, zbar))),
        }  # fmt: skip
        return ca.Function("mujoco_rigid_sample", [t, x], list(outputs.values()), ["t", "x"],
                           list(outputs))  # fmt: skip

    return cached(controller, "mujoco-rigid", params, build)


def _outputs(
    controller: TorqueController,
    params: SystemParams,
    ts: NDArray[np.float64],
    xs: NDArray[np.float64],
) -> dict[str, NDArray[np.float64]]:
    f = _sampler(controller, params)
    res = f.map(len(ts))(ca.DM(ts).T, ca.DM(xs.T))
    return {f.name_out(i): np.asarray(ca.densify(res[i])).T for i in range(f.n_out())}


#: What the loop records at each sample (and what its drive adds: :attr:`Drive.recorded`).
SAMPLED = ("t", "x", "U", "tau", "tensions")


class Drive:
    """How the loop applies a command: ``(U, tau)`` held as MuJoCo's controls."""

    recorded: tuple[str, ...] = ()

    def __init__(self, plant: MujocoRigidPlant) -> None:
        self.plant = plant
        self.U, self.tau = np.zeros(2), np.zeros((2, 3))

    def command(self, U: NDArray[np.float64], tau: NDArray[np.float64]) -> None:
        """A new command of the law."""
        self.U, self.tau = U, tau

    def record(self) -> dict[str, Any]:
        """What the vehicles apply now: ``U``, ``tau`` (and the drive's own records)."""
        return {"U": self.U.copy(), "tau": self.tau.copy()}

    def now(self) -> None:
        """Set MuJoCo's controls to what the vehicles apply now."""
        self.plant.apply(self.U, self.tau)

    def hold(self, dt: float) -> None:
        """Set the controls held over the next step of ``dt``."""
        self.plant.apply(self.U, self.tau)

    def advance(self, dt: float) -> None:
        """After a step of ``dt``."""


class RotorDrive(Drive):
    """The rotor-level plant's actuation (:mod:`tetherbar.sim.rotors`) on MuJoCo's rotors: a
    command is allocated to rotor speeds (:func:`tetherbar.sim.rotors.allocate`, saturated
    with its priorities), the speeds follow them with the first-order motor lag (exactly,
    over each step: the commanded speeds are held), and each rotor applies ``k_f w^2`` at its
    site (at the speed of the step's midpoint). The motors start at the speeds of the first
    command, as in :class:`tetherbar.sim.rigid.RigidPlant`."""

    recorded = ("rotor_speeds", "alpha", "beta")

    def __init__(self, plant: MujocoRigidPlant, rotors: RotorOptions) -> None:
        super().__init__(plant)
        assert rotors.rotors is not None
        rots = rotors.rotors
        self.k_f = np.array([[r.k_f] for r in rots])
        self.T_m = np.array([[r.motor_time_constant] for r in rots])
        self.M = [allocation_matrix(r) for r in rots]
        U, tau = ca.SX.sym("U", 2), ca.SX.sym("tau", 6)
        out = [allocate(r, U[i], tau[3 * i : 3 * i + 3]) for i, r in enumerate(rots)]
        self.allocate = ca.Function(
            "allocate", [U, tau], [ca.vertcat(*(o[k] for o in out)) for k in range(3)]
        )
        self.w, self.w_c = np.zeros((2, 4)), np.zeros((2, 4))
        self.alpha, self.beta = np.ones(2), np.ones(2)
        self.started = False

    def command(self, U: NDArray[np.float64], tau: NDArray[np.float64]) -> None:
        f, alpha, beta = (np.asarray(v, dtype=float).ravel()
                          for v in self.allocate(U, np.ravel(tau)))  # fmt: skip
        self.w_c = np.sqrt(np.maximum(f.reshape(2, 4), 0.0) / self.k_f)
        self.alpha, self.beta = alpha, beta
        if not self.started:
            self.w, self.started = self.w_c.copy(), True

    def record(self) -> dict[str, Any]:
        f = self.k_f * self.w**2
        wrench = np.array([self.M[i] @ f[i] for i in range(2)])
        return {"U": wrench[:, 0], "tau": wrench[:, 1:], "rotor_speeds": self.w.copy(),
                "alpha": self.alpha.copy(), "beta": self.beta.copy()}  # fmt: skip

    def now(self) -> None:
        self.plant.apply_rotors(self.k_f * self.w**2)

    def hold(self, dt: float) -> None:
        w_mid = self.w_c + (self.w - self.w_c) * np.exp(-0.5 * dt / self.T_m)
        self.plant.apply_rotors(self.k_f * w_mid**2)

    def advance(self, dt: float) -> None:
        self.w = self.w_c + (self.w - self.w_c) * np.exp(-dt / self.T_m)


class _RigidFlight:
    """The rigid loop's :class:`~tetherbar.crosscheck.closed_loop.Flight`: the law, MuJoCo's
    48-state, the drive and the samples."""

    flew_on = "MuJoCo flew on, up to t = {:.4f} s"

    def __init__(self, plant: MujocoRigidPlant, drive: Drive, controller: TorqueController) -> None:
        self.plant, self.drive, self.controller = plant, drive, controller
        self.samples: dict[str, list[Any]] = {k: [] for k in (*SAMPLED, *drive.recorded)}

    def read(self) -> NDArray[np.float64]:
        return self.plant.state()

    def command(self, t: float, x: NDArray[np.float64]) -> None:
        self.drive.command(*self.controller.torque_command(t, x))

    def control_error(
        self, exc: ControlDomainError, t: float, x: NDArray[np.float64], t_kept: float
    ) -> tuple[Status, str]:
        """A non-finite value first, then the first edge of
        :data:`tetherbar.sim.margins.MARGINS`, the heading's included."""
        if isinstance(exc, NonFiniteError):
            return Status.NON_FINITE, (
                f"NON_FINITE at t = {t:.4f} s: {exc.detail}; the trajectory up to that time is "
                f"kept. Try: {Status.NON_FINITE.advice}."
            )
        margins, heading = self.controller.margins(t, x)
        pad = np.full(N_POINT_MASS - len(margins), np.inf)
        return domain_error(exc, t, np.concatenate([pad, margins, heading]))

    def record(self, t: float, x: NDArray[np.float64]) -> NDArray[np.float64]:
        self.drive.now()
        T = self.plant.tensions()
        for key, value in {"t": t, "x": x.copy(), **self.drive.record(), "tensions": T}.items():
            self.samples[key].append(value)
        return T

    def advance(self, t: float, dt: float) -> None:
        self.drive.hold(dt)
        self.plant.step(t)
        self.drive.advance(dt)


@dataclass(frozen=True)
class MujocoRigidClosedLoop:
    """A :class:`tetherbar.TorqueController` flying MuJoCo's rigid vehicles for ``params``:
    the :class:`tetherbar.sim.protocol.Plant` that :class:`MujocoRigidOptions` builds.

    The result is that of a rigid run of :func:`tetherbar.simulate`: ``state`` is ``zbar``
    (``z`` and ``r_i = R_i e3`` read from MuJoCo), ``rigid_state`` the 48-state, ``U`` and
    ``torques`` the held commands, ``omega_r`` the world-frame rates ``R_i Omega_i``,
    ``tensions`` MuJoCo's, ``V``, ``W`` the law's ``V1..V5``, ``W1..W5``.
    """

    params: SystemParams
    options: MujocoRigidOptions

    def fly(
        self, controller: TorqueController, x0: NDArray[np.float64], args: Any
    ) -> SimulationResult:
        """Fly ``controller`` from ``x0`` with the run's checked arguments ``args``."""
        params, options = self.params, self.options
        vehicles = options.vehicles if options.vehicles is not None else controller.vehicles
        dt, _, _ = step_grid(args.t_final, options.dt, args.sample_dt)
        wall0 = time.perf_counter()
        plant = MujocoRigidPlant(params, check_vehicles(vehicles), options.cables, dt,
                                 rotors=options.rotors)  # fmt: skip
        plant.set_state(x0)
        drive = Drive(plant) if options.rotors is None else RotorDrive(plant, options.rotors)
        flight = _RigidFlight(plant, drive, controller)
        run = step_loop(flight, plant.base, options, args, dt)
        arr = {key: np.array(values) for key, values in flight.samples.items()}
        ts, xs = arr["t"], arr["x"]
        zbars = zbar_of(xs)
        # MuJoCo's unit quaternions keep R_i on SO(3) to rounding; measured, not assumed
        drift = np.atleast_1d(orthogonality_drift(xs))
        name = f"mujoco-rigid-vehicles-{options.cables}"
        saturated: dict[str, float] = {}
        if options.rotors is not None and len(ts):
            name += f", rotors: {options.rotors!r}"
            for part, key in (("roll_pitch", "alpha"), ("yaw", "beta")):
                cut = arr[key] < 1.0 - 1e-12
                saturated[f"{part}_saturated_fraction"] = float(cut.any(axis=1).mean())
        stats = run.stats(name, plant.version, extra={"rotation_drift": float(drift.max())},
                          more=saturated)  # fmt: skip
        r = np.stack([zbars[:, ZBAR.r1], zbars[:, ZBAR.r2]], axis=1)
        applied = {
            "U": arr["U"],
            "omega_r": world_rates(xs).reshape(-1, 6),
            "u": (arr["U"][:, :, None] * r).reshape(-1, 6),
            "tensions": arr["tensions"],
        }
        return assemble_rigid(
            Integration(ts, zbars, run.status, run.message, run.t_event, stats, applied),
            _outputs(controller, params, ts, xs), wall0=wall0, reference=controller.reference,
            d_i=(params.d1, params.d2), rigid_state=xs, torques=arr["tau"], rotation_drift=drift,
            rotor_speeds=arr["rotor_speeds"] if options.rotors is not None else None,
        )  # fmt: skip


@dataclass(frozen=True)
class _Run:
    """The arguments of a run that :func:`fly_rigid_mujoco` checked (what
    :meth:`MujocoRigidOptions.check_run` and the loop read)."""

    t_final: float
    sample_dt: float
    progress: Callable[[float], None] | None
    max_steps: int | None
    max_wall_time: float | None
    rtol: float = INTEGRATOR_OPTIONS["rtol"]
    atol: float = INTEGRATOR_OPTIONS["atol"]
    max_step: float = INTEGRATOR_OPTIONS["max_step"]
    dt: float = INTEGRATOR_OPTIONS["dt"]

    def budget(self) -> Budget:
        return Budget(self.max_steps, self.max_wall_time)


def fly_rigid_mujoco(
    params: SystemParams,
    controller: TorqueController,
    x0: ArrayLike,
    t_final: float,
    *,
    dt: float = DEFAULT_DT,
    control_dt: float | None = None,
    vehicles: VehicleParams | None = None,
    cables: Variant = "rigid",
    slack_tolerance: float = SLACK_TOLERANCE,
    stop_on_slack: bool = False,
    rotors: RotorOptions | None = None,
    sample_dt: float = 0.01,
    progress: Callable[[float], None] | None = None,
    max_wall_time: float | None = None,
) -> SimulationResult:
    """Step 5's torque-level law flying MuJoCo's rigid vehicles (:class:`MujocoRigidClosedLoop`).

    Parameters
    ----------
    params : SystemParams
        The plant (may differ from ``controller.params``).
    controller : TorqueController
    x0 : ndarray, shape (48,)
        Initial state, ``R_i`` on SO(3) (to 1e-9), ``z`` admissible for ``params`` (slack
        cables: or with a cable slack).
    t_final : float
        Duration, s (rounded to whole steps; at most ``MAX_SAMPLES`` steps).
    dt, control_dt, vehicles, cables, slack_tolerance, stop_on_slack, rotors
        As :class:`MujocoRigidOptions`.
    sample_dt : float
        Sampling interval of the result, a multiple of ``dt``, s.
    progress : callable, optional
        ``progress(t)`` after each step.
    max_wall_time : float, optional
        Most wall-clock seconds the run may take; then ``BUDGET_EXCEEDED``.

    Returns
    -------
    SimulationResult
        As :func:`tetherbar.simulate` returns for a :class:`tetherbar.TorqueController`
        (``rigid_state``, ``torques``; ``stats`` has MuJoCo's version and steps). With slack
        cables, ``CABLE_SLACK`` when a cable went slack (``stats["slack_intervals"]`` lists
        ``(cable, t_start, t_end, shortest length)``; ``stats["max_cable_stretch_m"]``); with
        rigid ones, ``CABLE_SLACK`` when a cable pushed (``T_i <= 0`` at a sample).

    Examples
    --------
    >>> import tetherbar as tb
    >>> from tetherbar.rigid import rigid_state
    >>> s = tb.paper.setup("exact")
    >>> tc = tb.TorqueController(s.params, tb.VehicleParams.for_system(s.params), s.gains,
    ...                          s.reference)
    >>> res = fly_rigid_mujoco(s.params, tc, rigid_state(s.zbar0), 0.1, dt=1e-3)
    >>> res.status.name, res.rigid_state.shape
    ('SUCCESS', (11, 48))
    """
    params = check_params(params)
    options = MujocoRigidOptions(
        dt=dt, control_dt=control_dt, vehicles=vehicles, cables=cables,
        slack_tolerance=slack_tolerance, stop_on_slack=stop_on_slack, rotors=rotors,
    )  # fmt: skip
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a function of t or None, got {shorten(progress)}")
    args = _Run(
        t_final=check_number("t_final", t_final),
        sample_dt=check_number("sample_dt", sample_dt),
        progress=progress,
        max_steps=MAX_SAMPLES,
        max_wall_time=check_number("max_wall_time", max_wall_time, optional=True),
    )
    options.check_run(controller, None, args)
    x_init = check_start(params, "x0", x0, options.cables)
    return options.build(params).fly(controller, x_init, args)
