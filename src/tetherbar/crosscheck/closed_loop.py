"""Closed loop: tetherbar's controller flying the MuJoCo model of the system.

That the controller flies MuJoCo as it flies tetherbar's own plant checks that the closed loop
does not depend on tetherbar's model. MuJoCo is a plant of :func:`tetherbar.simulate`:
``tb.simulate(params, ctrl, zbar0, t_final, plant=MujocoOptions(...))`` flies
:class:`MujocoClosedLoop` (a :class:`tetherbar.sim.protocol.Plant`) with the argument checks,
statuses, messages and result of every other plant; :func:`fly_mujoco` is that call with the
options as keywords. The run ends as tetherbar's own runs do: the domain's edges and their
messages are those of :mod:`tetherbar.sim.margins` and :mod:`tetherbar.sim.events`; a slack
cable (simulated by the slack variant, or a rigid cable that pushed) is ``CABLE_SLACK``, a
non-finite command ``NON_FINITE``, MuJoCo's own failure ``INTEGRATOR_FAILURE``, a run over
``max_wall_time`` ``BUDGET_EXCEEDED``.

Nothing here imports MuJoCo until a run is checked (:func:`~tetherbar.crosscheck.mjcf.load_mujoco`
then says how to install the extra).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.controller import Controller
from ..control.errors import ControlDomainError, IllPosedError, NonFiniteError
from ..model import constraint_residual
from ..params import SystemParams
from ..sim.events import MAX_SAMPLES, Probe, controller_stages, domain_message, violation
from ..sim.margins import CONTROLLER_MARGINS, MARGIN_STATUS, MARGINS, N_POINT_MASS
from ..sim.protocol import graph
from ..sim.result import Integration, SimulationResult, Status, assemble
from ..sim.simulate import simulate
from ..state import (
    ZBAR_SIZE,
    check_number,
    shorten,
    thrust_direction,
    thrust_directions,
    with_thrust_directions,
)
from .convert import check_initial_state
from .mjcf import DEFAULT_DT, Variant, check_params, check_variant
from .plant import MujocoPlant, check_mujoco_run, step_grid, steps_per
from .slack import SLACK_TOLERANCE, SlackInterval, SlackMonitor, slack_time

__all__ = ["MujocoOptions", "MujocoClosedLoop", "fly_mujoco"]


@dataclass(frozen=True)
class MujocoOptions:
    """Fly the MuJoCo model of the system: ``tb.simulate(..., plant=MujocoOptions())``.

    A :class:`tetherbar.sim.protocol.PlantSpec`: :func:`tetherbar.simulate` checks the run with
    it and flies :class:`MujocoClosedLoop`. Needs the optional extra ``tetherbar[mujoco]``.

    Parameters
    ----------
    dt : float
        MuJoCo's step, s (RK4); ``t_final`` is rounded to whole steps and ``sample_dt`` must be
        a multiple of it.
    cables : {"slack", "rigid"}
        ``"slack"`` (default): cables that go slack when a vehicle moves toward the bar, the
        slack simulated. ``"rigid"``: tetherbar's rigid cables (see
        :func:`tetherbar.crosscheck.model_xml`).
    control_dt : float, optional
        Interval between control updates (zero-order hold), a multiple of ``dt``, s. Default:
        every step.
    slack_tolerance : float
        A cable shorter than ``l_i`` by more than this (m) counts as slack (checked at every
        step, slack cables).
    stop_on_slack : bool
        Stop when a cable goes slack (default: fly on and report it).

    Notes
    -----
    Of :func:`tetherbar.simulate`'s own arguments MuJoCo honours ``t_final``, ``sample_dt``,
    ``progress``, ``max_steps`` (checked before the run: the steps are fixed) and
    ``max_wall_time``; ``method``, ``rtol``, ``atol``, ``max_step`` and ``dt`` (the adaptive
    and Euler integrators') are refused unless left at their defaults.
    """

    dt: float = DEFAULT_DT
    cables: Variant = "slack"
    control_dt: float | None = None
    slack_tolerance: float = SLACK_TOLERANCE
    stop_on_slack: bool = False

    def __post_init__(self) -> None:
        check_loop_options(self, "")

    def check_run(self, controller: Any, method: Any, args: Any) -> None:
        """Refuse, naming it, an argument of :func:`tetherbar.simulate` MuJoCo cannot honour;
        refuse a run of more steps than ``MAX_SAMPLES`` or than the step budget; say how to
        install MuJoCo if it is missing."""
        flies = (
            "tetherbar.Controller (point-mass vehicles)",
            "a tetherbar.TorqueController flies tetherbar.crosscheck.MujocoRigidOptions (rigid "
            "vehicles)",
        )
        check_mujoco_run("MujocoOptions", self.dt, controller, Controller, flies, method, args)

    def initial_state(self, params: Any, zbar0: ArrayLike) -> NDArray[np.float64]:
        """``zbar0`` checked for the cables (the slack ones may start slack)."""
        return check_initial_state(check_params(params), "zbar0", zbar0, self.cables, ZBAR_SIZE)

    def build(self, params: SystemParams) -> MujocoClosedLoop:
        """The plant that flies the run."""
        return MujocoClosedLoop(check_params(params), self)


def check_loop_options(options: Any, prefix: str) -> None:
    """Refuse, naming it, a bad field of a MuJoCo closed loop's options (``cables``, ``dt``,
    ``control_dt``, ``slack_tolerance``, ``stop_on_slack``): the numbers named ``prefix +
    field``, the others after the options' class."""
    owner = type(options).__name__
    if options.cables not in ("rigid", "slack"):
        raise ValueError(
            f"{owner}.cables must be 'rigid' or 'slack', got {shorten(options.cables)}"
        )
    dt = check_number(f"{prefix}dt", options.dt)
    control = check_number(f"{prefix}control_dt", options.control_dt, optional=True)
    if control is not None:
        steps_per(f"{prefix}control_dt", control, dt)
    check_number(f"{prefix}slack_tolerance", options.slack_tolerance)
    if not isinstance(options.stop_on_slack, bool):
        raise TypeError(
            f"{owner}.stop_on_slack must be True or False, got {shorten(options.stop_on_slack)}"
        )


def rotate(r: NDArray[np.float64], omega: NDArray[np.float64], h: float) -> NDArray[np.float64]:
    """``r`` after turning for ``h`` seconds at constant angular velocity ``omega`` (exact).

    Rodrigues' formula, written out on floats: this runs twice per vehicle and step.
    """
    wx, wy, wz = float(omega[0]), float(omega[1]), float(omega[2])
    rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    if rate * h < 1e-300:
        return r
    kx, ky, kz = wx / rate, wy / rate, wz / rate
    rx, ry, rz = float(r[0]), float(r[1]), float(r[2])
    c, s = math.cos(rate * h), math.sin(rate * h)
    kr = (kx * rx + ky * ry + kz * rz) * (1.0 - c)
    ox = rx * c + (ky * rz - kz * ry) * s + kx * kr
    oy = ry * c + (kz * rx - kx * rz) * s + ky * kr
    oz = rz * c + (kx * ry - ky * rx) * s + kz * kr
    norm = math.sqrt(ox * ox + oy * oy + oz * oz)
    return np.array([ox / norm, oy / norm, oz / norm])


class Flight(Protocol):
    """What :func:`step_loop` flies: the law, its plant's state and the samples kept."""

    #: The samples kept, by name (``"t"`` first).
    samples: dict[str, list[Any]]
    #: How the message of a pushed rigid cable ends, ``{:.4f}`` the last sample's time.
    flew_on: str

    def read(self) -> NDArray[np.float64]:
        """The state the law reads now."""
        ...

    def command(self, t: float, s: NDArray[np.float64]) -> None:
        """The law's command at ``(t, s)``, held until the next (may raise a
        :class:`~tetherbar.control.errors.ControlDomainError`)."""
        ...

    def control_error(
        self, exc: ControlDomainError, t: float, s: NDArray[np.float64], t_kept: float
    ) -> tuple[Status, str]:
        """The status and message of the law's leaving its domain at ``(t, s)`` (the samples
        kept end at ``t_kept``)."""
        ...

    def record(self, t: float, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Keep the sample at ``t``; returns MuJoCo's tensions there."""
        ...

    def advance(self, t: float, dt: float) -> None:
        """One MuJoCo step from ``t`` under the held command."""
        ...


@dataclass(frozen=True)
class Stepped:
    """How :func:`step_loop` ended, and what it counted."""

    status: Status
    message: str
    t_event: float | None
    dt: float
    every_control: int
    steps: int
    intervals: list[SlackInterval]
    monitor: SlackMonitor
    slack: bool

    def stats(
        self,
        plant: str,
        version: str,
        *,
        extra: Mapping[str, Any] | None = None,
        more: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """The run's ``stats``: the ``plant`` and MuJoCo's ``version``, the steps, ``extra``,
        the slack intervals, ``more``, and with slack cables the stretch and shortest lengths."""
        out: dict[str, Any] = {
            "plant": plant,
            "mujoco_version": version,
            "dt": self.dt,
            "control_dt": self.dt * self.every_control,
            "steps": self.steps,
            **(extra or {}),
            "slack_intervals": [
                (s.cable, s.t_start, s.t_end, s.min_length) for s in self.intervals
            ],
            **(more or {}),
        }
        if self.slack:
            out["max_cable_stretch_m"] = max(self.monitor.max_stretch)
            out["min_cable_length_m"] = list(self.monitor.min_length)
        return out


def step_loop(flight: Flight, base: MujocoPlant, options: Any, args: Any, dt: float) -> Stepped:
    """Fly ``flight`` on MuJoCo's fixed steps ``dt`` (the plant ``base``) for the run's
    checked arguments ``args`` and the loop's ``options`` (``cables``, ``control_dt``,
    ``slack_tolerance``, ``stop_on_slack``).

    At every step: the state read (at every step with slack cables, for their watch), the
    budget, the command at every control update (a law that leaves its domain stops the run
    there), the samples (with rigid cables, the first that pushed, ``T_i <= 0``), the step; a
    non-finite acceleration of MuJoCo stops it as ``INTEGRATOR_FAILURE``. At the end a cable
    that went slack, or else one that pushed, is the run's status (``CABLE_SLACK``).
    """
    slack = options.cables == "slack"
    _, n_steps, every_sample = step_grid(args.t_final, dt, args.sample_dt)
    control = options.control_dt
    every_control = 1 if control is None else steps_per("control_dt", control, dt)
    tol = options.slack_tolerance
    budget, progress = args.budget(), args.progress
    monitor = SlackMonitor(base.lengths, tol)
    s = np.empty(0)  # read at k = 0, a control update
    status, message, t_event = Status.SUCCESS, "reached t_final", None
    pushed: tuple[float, int, float] | None = None  # rigid: first sample with T_i <= 0
    steps_done = 0
    for k in range(n_steps + 1):
        t = k * dt
        control_now, sample_now = k % every_control == 0, k % every_sample == 0 or k == n_steps
        if slack or control_now or sample_now:
            s = flight.read()
        if slack and monitor.update(t, base.cable_lengths()) and options.stop_on_slack:
            status, t_event = Status.CABLE_SLACK, t
        over = budget.wall_exceeded(steps_done, t) if status is Status.SUCCESS else None
        if over is not None:
            status, message, t_event = Status.BUDGET_EXCEEDED, over, t
        if control_now and status is Status.SUCCESS:
            try:
                flight.command(t, s)
            except ControlDomainError as exc:
                t_kept = flight.samples["t"][-1] if k > 0 else t
                (status, message), t_event = flight.control_error(exc, t, s, t_kept), t
        stopping = status is not Status.SUCCESS or k == n_steps
        # the samples kept have finite outputs (the initial one is always kept)
        if (sample_now or stopping) and (status is not Status.NON_FINITE or k == 0):
            T = flight.record(t, s)
            j = violation(T) if not slack and pushed is None else None
            if j is not None:
                pushed = (t, j, float(T[j]))
        if stopping:
            break
        flight.advance(t, dt)
        steps_done += 1
        if base.unstable():
            status, t_event = Status.INTEGRATOR_FAILURE, t
            message = (
                f"INTEGRATOR_FAILURE at t = {t:.4f} s: MuJoCo met a non-finite acceleration "
                "(mjWARN_BADQACC) and reset; the trajectory up to that time is kept. Try a "
                "smaller dt."
            )
            break
        if progress is not None:
            progress((k + 1) * dt)
    intervals = monitor.finish()
    t_last = float(flight.samples["t"][-1])
    if intervals and status in (Status.SUCCESS, Status.CABLE_SLACK):
        status, t_event = Status.CABLE_SLACK, intervals[0].t_start
        message = _slack_message(intervals, t_last, tol, options.stop_on_slack)
    if pushed is not None and status is Status.SUCCESS:
        status, t_event = MARGIN_STATUS[pushed[1]], pushed[0]
        message = _push_message(*pushed, flight.flew_on.format(t_last))
    return Stepped(
        status, message, t_event, dt, every_control, steps_done, intervals, monitor, slack
    )


def domain_error(
    exc: ControlDomainError, t: float, margins: NDArray[np.float64]
) -> tuple[Status, str]:
    """The status and message of a law that left its domain at ``t`` with ``margins``, the
    full row of :data:`tetherbar.sim.margins.MARGINS`: the first edge crossed, or else
    ``ILL_POSED`` or ``THROTTLE_UNDEFINED`` (``exc`` says which)."""
    j = violation(margins)
    if j is not None:
        return MARGIN_STATUS[j], domain_message(j, t, float(margins[j]))
    status = Status.ILL_POSED if isinstance(exc, IllPosedError) else Status.THROTTLE_UNDEFINED
    return status, (
        f"{status.name} at t = {t:.4f} s: the control law left its domain ({exc.detail}); the "
        f"trajectory up to that time is kept. Try: {status.advice}."
    )


#: What the loop records at each sample.
SAMPLED = ("t", "state", "U", "omega_r", "tensions")


class _Flight:
    """The point-mass loop's :class:`Flight`: its own state (the thrust directions, the held
    command) and its samples."""

    flew_on = "the rigid variant flew on, up to t = {:.4f} s: fly variant='slack' to simulate it"

    def __init__(
        self, plant: MujocoPlant, controller: Controller, zbar0: NDArray[np.float64]
    ) -> None:
        self.plant, self.controller = plant, controller
        r = [thrust_direction(zbar0, i) for i in range(2)]
        self.r = [r_i / np.linalg.norm(r_i) for r_i in r]
        self.U = np.zeros(2)
        self.omega_r = np.zeros((2, 3))
        self.samples: dict[str, list[Any]] = {k: [] for k in SAMPLED}

    def read(self) -> NDArray[np.float64]:
        """``zbar``: MuJoCo's ``z`` with the loop's thrust directions."""
        return with_thrust_directions(self.plant.state(), self.r)

    def command(self, t: float, zbar: NDArray[np.float64]) -> None:
        self.U, self.omega_r = self.controller.vehicle_command(t, zbar)

    def control_error(
        self, exc: ControlDomainError, t: float, zbar: NDArray[np.float64], t_kept: float
    ) -> tuple[Status, str]:
        """As in tetherbar's own engines, a non-finite value comes first (a NaN margin is not
        an edge of the domain): ``NON_FINITE``, naming the first quantity that is not finite;
        the samples kept then end at ``t_kept``."""
        controller = self.controller
        margins = np.asarray(graph(controller, "vehicle")(t, zbar)[2], dtype=float).ravel()
        if isinstance(exc, NonFiniteError) or not np.isfinite(margins).all():
            probe = Probe(controller.reference, controller_stages(controller), ZBAR_SIZE)
            return Status.NON_FINITE, probe.message(t, zbar, t_kept)
        pad = np.full(N_POINT_MASS - len(CONTROLLER_MARGINS), np.inf)
        return domain_error(exc, t, np.concatenate([pad, margins]))

    def forces(self, r: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        """``u = (U1 r1, U2 r2)`` under the held thrusts."""
        return np.concatenate([self.U[0] * r[0], self.U[1] * r[1]])

    def record(self, t: float, zbar: NDArray[np.float64]) -> NDArray[np.float64]:
        T = self.plant.tensions(self.forces(self.r))
        values = (t, zbar.copy(), self.U.copy(), self.omega_r.copy(), T)
        for key, value in zip(self.samples, values, strict=True):
            self.samples[key].append(value)
        return T

    def advance(self, t: float, dt: float) -> None:
        """One MuJoCo step: the forces at the step's midpoint directions; ``r_i`` turned."""
        r_mid = [rotate(self.r[i], self.omega_r[i], 0.5 * dt) for i in range(2)]
        self.plant.apply_forces(self.forces(r_mid))
        self.plant.step(t)
        self.r = [rotate(self.r[i], self.omega_r[i], dt) for i in range(2)]


def _slack_message(intervals: list[SlackInterval], t_last: float, tol: float, stopped: bool) -> str:
    """The message of a run with slack cables in which a cable went slack."""
    first = intervals[0]
    total = slack_time(intervals, t_last)
    how = "the run stopped there" if stopped else "MuJoCo simulated the slack cable"
    return (
        f"CABLE_SLACK at t = {first.t_start:.4f} s: cable {first.cable} went slack (shorter "
        f"than l{first.cable} by more than {tol:g} m; shortest {first.min_length:.6g} m); "
        f"{len(intervals)} slack interval(s), slack for {total[0]:.4g} s (cable 1) and "
        f"{total[1]:.4g} s (cable 2); {how}, up to t = {t_last:.4f} s. "
        f"Try: {Status.CABLE_SLACK.advice}."
    )


def _push_message(t: float, j: int, value: float, flew_on: str) -> str:
    """The message of a run with rigid cables in which a cable pushed (``T_i <= 0``)."""
    margin = MARGINS[j]
    return (
        f"{margin.status.name} at t = {t:.4f} s: {margin.message}: {margin.name} = "
        f"{value:.3g} N at that sample (tensions are checked at the samples), the rigid cable "
        f"{j + 1} pushed where a real cable would have gone slack; {flew_on}. "
        f"Try: {margin.advice}."
    )


@dataclass(frozen=True)
class MujocoClosedLoop:
    """tetherbar's controller flying the MuJoCo model for ``params``: the
    :class:`tetherbar.sim.protocol.Plant` that :class:`MujocoOptions` builds.

    At every control update the controller reads MuJoCo's state as ``zbar`` (``z`` from
    :meth:`MujocoPlant.state`, the thrust directions ``r_i`` from the loop's own state) and
    returns ``U_i, omega_ri`` (:meth:`Controller.vehicle_command`), held until the next update.
    Each vehicle applies ``U_i r_i`` (at the step's midpoint direction) and its ``r_i`` turns
    at ``omega_ri``, integrated exactly over each step.
    """

    params: SystemParams
    options: MujocoOptions

    def fly(self, controller: Controller, s0: NDArray[np.float64], args: Any) -> SimulationResult:
        """Fly ``controller`` from ``s0`` with the run's checked arguments ``args``."""
        params, options = self.params, self.options
        variant = options.cables
        dt, _, _ = step_grid(args.t_final, options.dt, args.sample_dt)
        wall0 = time.perf_counter()
        plant = MujocoPlant(params, variant, dt)
        plant.set_state(s0)
        flight = _Flight(plant, controller, s0)
        run = step_loop(flight, plant, options, args, dt)
        samples = {key: np.array(values) for key, values in flight.samples.items()}
        ts, states = samples["t"], samples["state"]
        applied = {
            "U": samples["U"],
            "omega_r": samples["omega_r"],
            "u": (samples["U"][:, :, None] * thrust_directions(states)).reshape(-1, 6),
            "tensions": samples["tensions"],
        }
        stats = run.stats(f"mujoco-{variant}", plant.version)
        return assemble(
            Integration(ts, states, run.status, run.message, run.t_event, stats, applied),
            controller_outputs(controller, params, ts, states),
            vehicle=True,
            mode=controller.mode,
            wall0=wall0,
            reference=controller.reference,
            d_i=(params.d1, params.d2),
        )


def fly_mujoco(
    params: SystemParams,
    controller: Controller,
    zbar0: ArrayLike,
    t_final: float,
    *,
    control_dt: float | None = None,
    variant: Variant = "slack",
    dt: float = DEFAULT_DT,
    sample_dt: float = 0.01,
    slack_tolerance: float = SLACK_TOLERANCE,
    stop_on_slack: bool = False,
) -> SimulationResult:
    """tetherbar's controller flying the MuJoCo model of the system.

    ``tb.simulate(params, controller, zbar0, t_final, sample_dt=sample_dt,
    plant=MujocoOptions(dt, variant, control_dt, slack_tolerance, stop_on_slack))``, with a
    step budget of ``MAX_SAMPLES`` steps (the most ``t_final / dt`` may give); see
    :class:`MujocoClosedLoop` for the loop.

    Parameters
    ----------
    params : SystemParams
        The plant (may differ from ``controller.params``).
    controller : Controller
    zbar0 : ndarray, shape (30,)
        Initial state, as :func:`~tetherbar.crosscheck.convert.check_initial_state` accepts
        it for ``variant`` (the slack variant starts with slack cables too).
    t_final : float
        Duration, s (rounded to whole steps; at most ``MAX_SAMPLES`` steps).
    control_dt, variant, dt, sample_dt, slack_tolerance, stop_on_slack
        As :class:`MujocoOptions` (``variant`` is its ``cables``) and
        :func:`tetherbar.simulate` (``sample_dt``, a multiple of ``dt``).

    Returns
    -------
    SimulationResult
        ``state`` is the ``zbar`` the controller read; ``tensions`` are MuJoCo's
        (:meth:`MujocoPlant.tensions`); ``U``, ``omega_r``, ``u`` are what was applied; ``e_p``,
        ``theta``, ``gamma``, ``V``, ``W``, ``T_cl_norm``, ``n_dot_r`` the controller's
        diagnostics at the samples. ``status`` is ``CABLE_SLACK`` when a cable went slack
        (slack variant; ``t_event`` the first time, ``stats["slack_intervals"]`` lists
        ``(cable, t_start, t_end, shortest length)`` for all) or a rigid cable pushed
        (rigid variant, ``T_i <= 0`` at a sample); a domain status (or ``NON_FINITE``) when
        the control law left its domain (the run stops there); ``INTEGRATOR_FAILURE`` when
        MuJoCo met a non-finite acceleration; else ``SUCCESS``. ``stats`` also has the
        largest cable stretch (slack variant), the steps and MuJoCo's version.

    Examples
    --------
    >>> import tetherbar as tb
    >>> s = tb.paper.setup("exact")
    >>> ctrl = tb.Controller(s.params, s.gains, s.reference)
    >>> res = fly_mujoco(s.params, ctrl, s.zbar0, 0.1, dt=1e-3)
    >>> res.status.name, res.state.shape, res.stats["slack_intervals"]
    ('SUCCESS', (11, 30), [])
    """
    if not isinstance(controller, Controller):
        raise TypeError(
            f"controller must be a tetherbar.Controller, got {type(controller).__name__}"
        )
    options = MujocoOptions(
        dt=dt,
        cables=check_variant(variant),
        control_dt=control_dt,
        slack_tolerance=slack_tolerance,
        stop_on_slack=stop_on_slack,
    )
    return simulate(
        params, controller, zbar0, t_final, sample_dt=sample_dt, plant=options,
        max_steps=MAX_SAMPLES,
    )  # fmt: skip


def controller_outputs(
    controller: Controller,
    params: SystemParams,
    ts: NDArray[np.float64],
    states: NDArray[np.float64],
) -> dict[str, NDArray[np.float64]]:
    """What :func:`tetherbar.sim.result.assemble` reads at every sample: the controller's
    diagnostics (``e_p``, ``cos_theta``, ``cos_gamma``, ``V``, ``W``, ``T_cl_norm``,
    ``n_dot_r``), the reference ``ref_p``, ``ref_n`` (each in one mapped call, uncompiled:
    no closed loop is built) and the manifold residual of the plant ``params`` (``drift``)."""
    n = len(ts)
    diag = graph(controller, "diagnostics")
    res = diag.map(n)(ca.DM(ts).T, ca.DM(states.T))
    out = {diag.name_out(i): np.asarray(ca.densify(res[i])).T for i in range(diag.n_out())}
    t = ca.SX.sym("t")
    ref = controller.reference
    pose = ca.Function("reference", [t], [ref.position(t), ref.direction(t)])
    out["ref_p"], out["ref_n"] = (np.asarray(x, dtype=float).T for x in pose.map(n)(ca.DM(ts).T))
    out["drift"] = np.array([[np.abs(constraint_residual(params, s)).max()] for s in states])
    return out
