"""Open loop: the MuJoCo model under a prescribed force history, and its agreement with
tetherbar's model under the same forces.

tetherbar's model (theory §2) is derived by hand: the tensions of companion eq. (8) are the
Lagrange multipliers of the cable constraints, solved in closed form. MuJoCo computes the same
motion by an unrelated route (recursive Newton-Euler on a kinematic tree, or a constraint
solver), so that the two agreeing on the same force history checks the derivation.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..model import tensions, vector_field
from ..params import SystemParams
from ..state import (
    Z_SIZE,
    ZBAR_SIZE,
    bar_direction,
    bar_position,
    bar_velocity,
    check_number,
    shorten,
    vehicle_positions,
    vehicle_velocities,
    z_of,
)
from .convert import check_initial_state
from .mjcf import DEFAULT_DT, Variant, check_params, check_variant
from .plant import MujocoPlant, step_grid
from .slack import SLACK_TOLERANCE, SlackInterval, SlackMonitor

__all__ = [
    "ForceHistory",
    "OpenLoopRun",
    "OpenLoopAgreement",
    "run_open_loop",
    "open_loop_agreement",
    "motion_differences",
    "perturbed_hover_forces",
]

ForceHistory = Callable[[float], ArrayLike]


@dataclass
class OpenLoopRun:
    """MuJoCo under a prescribed force history (:func:`run_open_loop`).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times, every ``sample_dt`` from 0, s.
    state : ndarray, shape (N, 24)
        ``z`` read from MuJoCo.
    u : ndarray, shape (N, 6)
        The forces at the sample times, N.
    tensions : ndarray, shape (N, 2)
        Cable tensions from MuJoCo's dynamics (:meth:`MujocoPlant.tensions`), N.
    cable_lengths : ndarray, shape (N, 2)
        Attachment-to-vehicle distances, m.
    slack : list of SlackInterval
        When a cable was slack (slack variant, checked at every step).
    variant : str
    dt : float
    wall_time_s : float
    """

    t: NDArray[np.float64]
    state: NDArray[np.float64]
    u: NDArray[np.float64]
    tensions: NDArray[np.float64]
    cable_lengths: NDArray[np.float64]
    slack: list[SlackInterval]
    variant: str
    dt: float
    wall_time_s: float

    @property
    def went_slack(self) -> bool:
        return bool(self.slack)


def check_force(force_history: ForceHistory, t: float) -> NDArray[np.float64]:
    """``force_history(t)`` as a finite (6,) array, or raise saying what it returned."""
    u = np.asarray(force_history(t), dtype=float)
    if u.shape != (6,) or not np.all(np.isfinite(u)):
        raise ValueError(
            f"force_history({t!r}) must return a finite array of shape (6,) (the forces "
            f"(u1, u2), N), got {shorten(u)}"
        )
    return u


def run_open_loop(
    params: SystemParams,
    z0: ArrayLike,
    force_history: ForceHistory,
    t_final: float,
    *,
    variant: Variant = "rigid",
    dt: float = DEFAULT_DT,
    sample_dt: float = 0.01,
    slack_tolerance: float = SLACK_TOLERANCE,
) -> OpenLoopRun:
    """Apply ``u = force_history(t)`` to the MuJoCo model from ``z0`` for ``t_final`` seconds.

    Over each step ``[t_k, t_k + dt]`` the force is held at its midpoint value
    ``force_history(t_k + dt/2)``: the step then carries the force's impulse to ``O(dt^3)`` and
    the run is second-order accurate in ``dt`` against a continuously varying force (a hold at
    ``t_k`` would be first-order, ``~1e-4`` m over 2 s here).

    Parameters
    ----------
    params : SystemParams
    z0 : ndarray, shape (24,)
        Initial state (a ``zbar`` is taken, its ``r_i`` unused); what each variant accepts:
        :func:`~tetherbar.crosscheck.convert.check_initial_state`.
    force_history : callable
        ``t -> u`` (6,), N, world frame.
    t_final : float
        Duration, s (rounded to whole steps).
    variant : {"rigid", "slack"}
    dt : float
        MuJoCo's step, s.
    sample_dt : float
        Sampling interval, a multiple of ``dt``, s.
    slack_tolerance : float
        A cable shorter than ``l_i`` by more than this (m) is slack.

    Returns
    -------
    OpenLoopRun
    """
    params = check_params(params)
    variant = check_variant(variant)
    z_init = z_of(check_initial_state(params, "z0", z0, variant, (Z_SIZE, ZBAR_SIZE)))
    dt, n_steps, every = step_grid(t_final, dt, sample_dt)
    tol = check_number("slack_tolerance", slack_tolerance)
    wall0 = time.perf_counter()
    plant = MujocoPlant(params, variant, dt)
    plant.set_state(z_init)
    monitor = SlackMonitor(plant.lengths, tol)
    kept: dict[str, list[Any]] = {k: [] for k in ("t", "state", "u", "cable_lengths", "tensions")}
    for k in range(n_steps + 1):
        t = k * dt
        if variant == "slack" or k % every == 0:
            z = plant.state()
            L = plant.cable_lengths()
            monitor.update(t, L)
        if k % every == 0:
            u = check_force(force_history, t)
            for key, value in zip(kept, (t, z, u, L, plant.tensions(u)), strict=True):
                kept[key].append(value)
        if k == n_steps:
            break
        plant.apply_forces(check_force(force_history, t + 0.5 * dt))
        plant.step(t)
        plant.check_stable(t, "forces")
    return OpenLoopRun(
        **{key: np.array(values) for key, values in kept.items()},
        slack=monitor.finish(),
        variant=variant,
        dt=dt,
        wall_time_s=time.perf_counter() - wall0,
    )


@dataclass
class OpenLoopAgreement:
    """tetherbar's model and MuJoCo (rigid cables) under the same force history.

    Attributes
    ----------
    max_position_difference : float
        Largest distance between the two runs' bar centre or vehicle positions over the
        samples, m.
    max_direction_difference : float
        Largest ``|n_mujoco - n_tetherbar|`` (bar direction), dimensionless (~ rad).
    max_velocity_difference : float
        Largest difference of the bar's or a vehicle's velocity, m/s.
    max_tension_difference : float
        Largest difference of the cable tensions, N.
    tension_range : tuple of float
        Smallest and largest tension of tetherbar's run, N (the scale of the tension error).
    t : ndarray, shape (N,)
    state_tetherbar, state_mujoco : ndarray, shape (N, 24)
    tensions_tetherbar, tensions_mujoco : ndarray, shape (N, 2)
    wall_time_tetherbar_s, wall_time_mujoco_s : float
    dt : float
        MuJoCo's step, s.
    rtol, atol : float
        Tolerances of tetherbar's integration (DOP853).
    """

    max_position_difference: float
    max_direction_difference: float
    max_velocity_difference: float
    max_tension_difference: float
    tension_range: tuple[float, float]
    t: NDArray[np.float64]
    state_tetherbar: NDArray[np.float64]
    state_mujoco: NDArray[np.float64]
    tensions_tetherbar: NDArray[np.float64]
    tensions_mujoco: NDArray[np.float64]
    wall_time_tetherbar_s: float
    wall_time_mujoco_s: float
    dt: float
    rtol: float
    atol: float

    def summary(self) -> dict[str, Any]:
        """The agreement as plain numbers."""
        return {
            "t_final_s": float(self.t[-1]),
            "dt_s": self.dt,
            "max_position_difference_m": self.max_position_difference,
            "max_direction_difference": self.max_direction_difference,
            "max_velocity_difference_m_s": self.max_velocity_difference,
            "max_tension_difference_N": self.max_tension_difference,
            "tension_min_N": self.tension_range[0],
            "tension_max_N": self.tension_range[1],
            "wall_time_tetherbar_s": self.wall_time_tetherbar_s,
            "wall_time_mujoco_s": self.wall_time_mujoco_s,
        }


def motion_differences(z_a: NDArray[np.float64], z_b: NDArray[np.float64]) -> tuple[float, float]:
    """The largest distance between the bar's centres or a vehicle's positions of two runs
    ``z_a``, ``z_b`` (N, 24) at the same samples, m, and the same of the velocities, m/s."""

    def largest(bar: Any, vehicles: Any) -> float:
        a, b = ([bar(z)[:, None], vehicles(z)] for z in (z_a, z_b))
        d = np.concatenate(a, axis=1) - np.concatenate(b, axis=1)  # (N, 3, 3)
        return float(np.linalg.norm(d, axis=2).max())

    return largest(bar_position, vehicle_positions), largest(bar_velocity, vehicle_velocities)


def open_loop_agreement(
    params: SystemParams,
    z0: ArrayLike,
    force_history: ForceHistory,
    t_final: float = 2.0,
    dt: float = DEFAULT_DT,
    *,
    sample_dt: float = 0.01,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> OpenLoopAgreement:
    """Run the same force history on tetherbar's model and on MuJoCo (rigid cables); compare.

    tetherbar: ``dz/dt = Z(z, u(t))`` (:func:`tetherbar.model.vector_field`) by SciPy's DOP853
    at tolerances ``rtol, atol``, the tensions by companion eq. (8). MuJoCo: the rigid variant
    stepped by RK4 at ``dt`` (:func:`run_open_loop`), the tensions from its own dynamics
    (:meth:`MujocoPlant.tensions`).

    Parameters
    ----------
    params : SystemParams
    z0 : ndarray, shape (24,)
        Initial state, admissible.
    force_history : callable
        ``t -> u`` (6,), N. Keep the cables taut (``T_i > 0``): the rigid model pushes as
        readily as it pulls, but the comparison is meant for the model's domain.
    t_final : float
        Duration, s.
    dt : float
        MuJoCo's step, s.
    sample_dt : float
        Interval of the compared samples, s.
    rtol, atol : float
        Tolerances of tetherbar's integration.

    Returns
    -------
    OpenLoopAgreement

    Examples
    --------
    >>> import tetherbar as tb
    >>> p = tb.SystemParams.paper()
    >>> res = open_loop_agreement(p, tb.transforms.hover_state(p), perturbed_hover_forces(p),
    ...                           t_final=0.2, dt=1e-3)
    >>> res.max_position_difference < 1e-6, res.max_tension_difference < 1e-3
    (True, True)
    """
    from scipy.integrate import solve_ivp

    params = check_params(params)
    z_init = z_of(check_initial_state(params, "z0", z0, "rigid", (Z_SIZE, ZBAR_SIZE)))
    rtol, atol = check_number("rtol", rtol), check_number("atol", atol)
    mj = run_open_loop(
        params, z_init, force_history, t_final, variant="rigid", dt=dt, sample_dt=sample_dt
    )
    wall0 = time.perf_counter()
    sol = solve_ivp(
        lambda t, z: vector_field(params, z, check_force(force_history, t)),
        (0.0, float(mj.t[-1])),
        z_init,
        method="DOP853",
        t_eval=mj.t,
        rtol=rtol,
        atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"tetherbar's integration failed: {sol.message}")
    z_tb = sol.y.T
    T_tb = np.array([tensions(params, z, u) for z, u in zip(z_tb, mj.u, strict=True)])
    wall_tb = time.perf_counter() - wall0
    dpos, dvel = motion_differences(z_tb, mj.state)
    dn = np.linalg.norm(bar_direction(z_tb) - bar_direction(mj.state), axis=1)
    return OpenLoopAgreement(
        max_position_difference=dpos,
        max_direction_difference=float(dn.max()),
        max_velocity_difference=dvel,
        max_tension_difference=float(np.abs(T_tb - mj.tensions).max()),
        tension_range=(float(T_tb.min()), float(T_tb.max())),
        t=mj.t,
        state_tetherbar=z_tb,
        state_mujoco=mj.state,
        tensions_tetherbar=T_tb,
        tensions_mujoco=mj.tensions,
        wall_time_tetherbar_s=wall_tb,
        wall_time_mujoco_s=mj.wall_time_s,
        dt=mj.dt,
        rtol=rtol,
        atol=atol,
    )


def perturbed_hover_forces(
    params: SystemParams, amplitude: float = 1.5, *, seed: int | None = None
) -> Callable[[float], NDArray[np.float64]]:
    """A non-trivial force history: the hover forces plus smooth sinusoids on every axis.

    ``u_k(t) = u_hover,k + amplitude * a_k sin(w_k t + phi_k)``, ``k = 1..6``, with fixed
    frequencies ``w_k`` from 5.3 to 11.3 rad/s (0.8 to 1.8 Hz), weights ``|a_k| <= 1`` and phases
    ``phi_k`` (fixed, or drawn from ``seed``). With the paper's parameters and the default
    amplitude (N), starting from hover, the cables stay taut: tensions 2.0 to 2.9 N over 2 s.

    Returns
    -------
    callable
        ``t -> u`` (6,), N.
    """
    from ..transforms import hover_forces

    u0 = hover_forces(check_params(params))
    w = np.array([7.0, 9.1, 5.3, 11.3, 6.1, 8.7])
    if seed is None:
        phi = np.array([0.0, 1.1, 2.3, 0.7, 1.9, 3.0])
        a = np.array([1.0, -0.8, 0.9, -0.7, 1.0, -0.9])
    else:
        rng = np.random.default_rng(seed)
        phi = rng.uniform(0.0, 2.0 * np.pi, 6)
        a = rng.uniform(-1.0, 1.0, 6)
    amp = check_number("amplitude", amplitude, inclusive=True)

    def u(t: float) -> NDArray[np.float64]:
        return u0 + amp * a * np.sin(w * t + phi)

    return u
