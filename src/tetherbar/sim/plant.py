"""A less kind world: thrust limits, actuator lags, sampled-data control, noise, wind.

Each option is off by default. With none set, :func:`tetherbar.simulate` flies the paper's
model exactly. The plant's parameters may differ from the controller's (parameter mismatch:
pass other :class:`~tetherbar.SystemParams` to ``simulate``; :func:`mismatched` builds them).

Continuous options (thrust limit, lags, wind) extend the state and keep the adaptive
integrator. Sampled-data control (``control_rate``, needed for measurement noise) holds the
controller's command for each period (zero-order hold) and integrates the plant with
fixed-step RK4 substeps of at most ``max_substep``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..control.controller import Controller
from ..params import SystemParams
from ..state import ZBAR, ZBAR_SIZE, check_number, check_vector, pair, shorten
from ..symbolic.backend import compile_function
from ..symbolic.dynamics import project as _project
from ..symbolic.dynamics import tensions as _tensions
from ..symbolic.dynamics import vector_field as _vector_field
from ..symbolic.geometry import cross
from .protocol import StructureFunctions, graph

__all__ = ["PlantOptions", "Noise", "Wind", "mismatched"]


#: Most cosines per axis of a wind gust (each is a term of the vector field).
MAX_GUST_COMPONENTS = 1000


def _vec3(obj: Any, name: str) -> None:
    """Store field ``name`` as a tuple of 3 finite floats (hashable: options key a cache)."""
    arr = check_vector(f"{type(obj).__name__}.{name}", getattr(obj, name), 3)
    object.__setattr__(obj, name, tuple(float(x) for x in arr))


@dataclass(frozen=True)
class Noise:
    """Gaussian measurement noise on every state the controller reads (seeded).

    Standard deviations: ``position`` (m) on ``p, p_i``; ``direction`` (rad, small-angle) on
    ``n`` and ``r_i``; ``velocity`` (m/s) on ``v, v_i``; ``angular_velocity`` (rad/s) on
    ``omega``. The noisy reading is projected onto the manifold (an estimator would return an
    admissible state). The same seed gives the same run.
    """

    position: float = 0.0
    direction: float = 0.0
    velocity: float = 0.0
    angular_velocity: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for f in ("position", "direction", "velocity", "angular_velocity"):
            check_number(f"Noise.{f}", getattr(self, f), inclusive=True)
        check_number("Noise.seed", self.seed, integer=True, inclusive=True)


@dataclass(frozen=True)
class Wind:
    """Wind forces, N: constant parts plus a seeded gust process on every axis.

    The gust is a sum of ``components`` cosines with seeded frequencies in
    ``[0.05, bandwidth]`` Hz and phases, scaled to the standard deviation ``gust`` (N): smooth
    and reproducible, so it can be integrated by the adaptive integrator.
    """

    bar: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vehicle1: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vehicle2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust: float = 0.0
    bandwidth: float = 1.0
    components: int = 8
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("bar", "vehicle1", "vehicle2"):
            _vec3(self, name)
        check_number("Wind.gust", self.gust, inclusive=True)
        check_number("Wind.bandwidth", self.bandwidth)
        check_number("Wind.components", self.components, integer=True, minimum=1,
                     inclusive=True, maximum=MAX_GUST_COMPONENTS)  # fmt: skip
        check_number("Wind.seed", self.seed, integer=True, inclusive=True)

    def forces(self, t: Any) -> tuple[Any, Any, Any]:
        """``(F_bar, F_1, F_2)`` at time ``t`` (CasADi expression for a symbolic ``t``)."""
        rng = np.random.default_rng(self.seed)
        out = []
        for name in ("bar", "vehicle1", "vehicle2"):
            base = ca.DM(np.asarray(getattr(self, name), dtype=float))
            if self.gust > 0:
                freqs = rng.uniform(0.05, self.bandwidth, size=(3, self.components))
                phases = rng.uniform(0, 2 * np.pi, size=(3, self.components))
                amp = self.gust * math.sqrt(2.0 / self.components)
                comps = [
                    amp * sum(ca.cos(2 * np.pi * freqs[j, k] * t + phases[j, k])
                              for k in range(self.components))
                    for j in range(3)
                ]  # fmt: skip
                base = base + ca.vertcat(*comps)
            out.append(base)
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class PlantOptions:
    """Options of the realistic plant (all off by default).

    Parameters
    ----------
    thrust_max : float, optional
        ``0 <= U_i <= thrust_max``, N (thrust below zero is never produced once set).
    tau_att : float, optional
        Time constant (s) with which each vehicle's angular velocity follows the commanded
        ``omega_ri`` (first-order lag of the thrust direction).
    tau_thrust : float, optional
        Time constant (s) of the thrust magnitude's first-order lag.
    control_rate : float, optional
        Sampled-data control at this rate (Hz) with zero-order hold; required for ``noise``.
    noise : Noise, optional
    wind : Wind, optional
    max_substep : float
        Largest RK4 substep of the sampled-data integrator, s.
    slack : {"stop", "hybrid"}
        What a cable whose tension reaches zero does: ``"stop"`` ends the run with
        ``CABLE_SLACK``; ``"hybrid"`` flies on with the slack-cable hybrid model
        (:mod:`tetherbar.sim.hybrid`: free flight, re-tension as an inelastic impact).
    """

    thrust_max: float | None = None
    tau_att: float | None = None
    tau_thrust: float | None = None
    control_rate: float | None = None
    noise: Noise | None = None
    wind: Wind | None = None
    max_substep: float = 1e-3
    slack: str = "stop"

    def __post_init__(self) -> None:
        for name in ("thrust_max", "tau_att", "tau_thrust", "control_rate"):
            check_number(f"PlantOptions.{name}", getattr(self, name), optional=True)
        check_number("PlantOptions.max_substep", self.max_substep)
        for name, cls in (("noise", Noise), ("wind", Wind)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, cls):
                raise TypeError(
                    f"PlantOptions.{name} must be a tetherbar.sim.{cls.__name__} or None, got "
                    f"{shorten(value)} of type {type(value).__name__}"
                )
        if not isinstance(self.slack, str) or self.slack not in ("stop", "hybrid"):
            raise ValueError(
                f"PlantOptions.slack must be 'stop' or 'hybrid', got {shorten(self.slack)}"
            )
        if self.slack == "hybrid" and not dataclasses.replace(self, slack="stop").ideal:
            raise ValueError(
                "PlantOptions.slack = 'hybrid' flies the paper's plant through slack cables; it "
                "cannot be combined with the other plant options yet"
            )
        if self.noise is not None and self.control_rate is None:
            raise ValueError(
                "PlantOptions.noise needs PlantOptions.control_rate (Hz): a noisy measurement "
                "is taken at each control sample"
            )

    @property
    def ideal(self) -> bool:
        """True when no option is set: the paper's plant."""
        return self.slack == "stop" and all(
            getattr(self, f) is None
            for f in ("thrust_max", "tau_att", "tau_thrust", "control_rate", "noise", "wind")
        )

    @property
    def extra_states(self) -> int:
        return (6 if self.tau_att else 0) + (2 if self.tau_thrust else 0)


def mismatched(params: SystemParams, **fractions: float) -> SystemParams:
    """``params`` with fields scaled by ``1 + fraction``, e.g. ``mismatched(p, m=0.1, J=-0.2)``.

    Use the result as the plant of :func:`tetherbar.simulate` while the controller keeps the
    nominal parameters (or the other way round).
    """
    names = {f.name for f in dataclasses.fields(SystemParams)}
    unknown = set(fractions) - names
    if unknown:
        raise ValueError(f"mismatched: unknown parameters {sorted(unknown)}; expected {names}")
    return params.replace(**{k: getattr(params, k) * (1.0 + v) for k, v in fractions.items()})


# --- the plant as CasADi functions -------------------------------------------------------------


def plant_functions(
    controller: Controller, plant: SystemParams, options: PlantOptions
) -> dict[str, ca.Function]:
    """The functions the realistic-plant simulators need.

    ``rhs(t, s)``: continuous closed loop on the extended state ``s = (zbar, w_act?, U_act?)``;
    ``held(t, s, U_cmd, w_cmd)``: the plant with held commands; ``outputs(t, s, U_cmd, w_cmd)``
    -> (applied U, applied omega_r, applied u (6), tensions, margins (8)); ``command(t, zbar)``
    -> (U, omega_r, margins) of the controller.
    """
    return _functions(graph(controller, "vehicle"), controller.params, plant, options, [])


def parametric_plant(
    controller: Controller, plant: SystemParams, options: PlantOptions
) -> StructureFunctions | None:
    """The realistic plant's functions with the numbers of the controller and of the plant's
    parameters as a last input ``p`` of each (:class:`~tetherbar.sim.protocol.StructureFunctions`),
    or None when the controller has no parametric form (a custom reference, ``fold_numbers``).
    The options (lags, limits, wind) stay constants: they are part of the structure."""
    return StructureFunctions.of_controller(
        controller, plant, ("plant", options),
        lambda par, sym, p: _functions(par.graphs.vehicle, par.numbers.params, sym, options, p),
    )  # fmt: skip


def compiled_plant_functions(
    controller: Controller, plant: SystemParams, options: PlantOptions
) -> dict[str, ca.Function]:
    """:func:`plant_functions` compiled: once per structure and bound to these numbers
    (:func:`parametric_plant`), or with the numbers folded in when there is no parametric
    form."""
    form = parametric_plant(controller, plant, options)
    if form is None:
        fns = plant_functions(controller, plant, options)
        return {name: compile_function(f) for name, f in fns.items()}
    return {name: form.bound(name) for name in form.functions}


def _functions(
    veh: ca.Function,
    ctrl_params: SystemParams,
    plant: SystemParams,
    options: PlantOptions,
    extra: list[Any],
) -> dict[str, ca.Function]:
    """:func:`plant_functions` of the controller's ``vehicle`` graph ``veh`` (designed for
    ``ctrl_params``); ``extra`` are further last inputs of each function (``p``)."""
    n_extra = options.extra_states
    t = ca.SX.sym("t")
    s = ca.SX.sym("s", ZBAR_SIZE + n_extra)
    U_cmd = ca.SX.sym("U_cmd", 2)
    w_cmd = ca.SX.sym("w_cmd", 6)
    zb = s[:ZBAR_SIZE]
    z = zb[ZBAR.z]
    r = (zb[ZBAR.r1], zb[ZBAR.r2])
    k = ZBAR_SIZE
    if options.tau_att:
        w_act = s[k : k + 6]
        k += 6
    else:
        w_act = w_cmd
    U_act = s[k : k + 2] if options.tau_thrust else U_cmd
    U_app = U_act
    if options.thrust_max is not None:
        U_app = ca.fmin(ca.fmax(U_act, 0.0), options.thrust_max)
    if options.wind is not None:
        f_bar, f1, f2 = options.wind.forces(t)
    else:
        f_bar = f1 = f2 = None
    u = ca.vertcat(U_app[0] * r[0], U_app[1] * r[1])
    if f1 is not None:
        u = u + ca.vertcat(f1, f2)
    z_dot = _vector_field(plant, z, u, f_bar)
    w1, w2 = pair(w_act)
    parts = [z_dot, cross(w1, r[0]), cross(w2, r[1])]
    if options.tau_att:
        parts.append((w_cmd - w_act) / options.tau_att)
    if options.tau_thrust:
        parts.append((U_cmd - U_act) / options.tau_thrust)
    s_dot = ca.vertcat(*parts)
    tensions = _tensions(plant, z, u, f_bar)
    # with ``extra``, the numbers are symbols, inputs only of the functions returned
    free = {"allow_free": True} if extra else {}
    held = ca.Function("held", [t, s, U_cmd, w_cmd], [s_dot], free)
    outputs = ca.Function(
        "plant_outputs", [t, s, U_cmd, w_cmd], [U_app, w_act, u, tensions],
        ["t", "s", "U_cmd", "w_cmd"], ["U", "omega_r", "u", "tensions"], free,
    )  # fmt: skip
    cmd = veh(t=t, zbar=zb)
    rhs = ca.Function("plant_rhs", [t, s], [held(t, s, cmd["U"], cmd["omega_r"])], free)
    monitor = ca.Function(
        "plant_monitor", [t, s],
        [ca.vertcat(outputs(t, s, cmd["U"], cmd["omega_r"])[3], cmd["margins"])], free,
    )  # fmt: skip
    cont_outputs = ca.Function(
        "plant_cont_outputs", [t, s], outputs(t, s, cmd["U"], cmd["omega_r"]),
        ["t", "s"], ["U", "omega_r", "u", "tensions"], free,
    )  # fmt: skip
    h = ca.SX.sym("h")
    k1 = held(t, s, U_cmd, w_cmd)
    k2 = held(t + h / 2, s + h / 2 * k1, U_cmd, w_cmd)
    k3 = held(t + h / 2, s + h / 2 * k2, U_cmd, w_cmd)
    k4 = held(t + h, s + h * k3, U_cmd, w_cmd)
    s_next = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    s_next = ca.vertcat(_project(plant, s_next[:ZBAR_SIZE]), s_next[ZBAR_SIZE:])
    rk4 = ca.Function("plant_rk4", [t, s, U_cmd, w_cmd, h], [s_next], free)
    project = ca.Function("measure_project", [zb], [_project(ctrl_params, zb)], free)
    fns = {
        "rhs": rhs, "monitor": monitor, "outputs": outputs, "cont_outputs": cont_outputs,
        "rk4": rk4, "command": veh, "project": project,
    }  # fmt: skip
    if not extra:
        return fns
    out = {}
    for name, fn in fns.items():  # the same functions, with the numbers as a last input
        ins = fn.sx_in()
        out[name] = ca.Function(
            fn.name(), [*ins, *extra], fn.call(ins), [*fn.name_in(), "p"], fn.name_out()
        )  # fmt: skip
    return out


def initial_extended_state(
    controller: Controller, zbar0: NDArray[np.float64], options: PlantOptions
) -> NDArray[np.float64]:
    """``zbar0`` extended with the lag states, started at the controller's command (no jump)."""
    parts = [zbar0]
    if options.tau_att or options.tau_thrust:
        U, w = graph(controller, "vehicle")(0.0, zbar0)[:2]
        if options.tau_att:
            parts.append(np.asarray(w, dtype=float).ravel())
        if options.tau_thrust:
            parts.append(np.asarray(U, dtype=float).ravel())
    return np.concatenate(parts)


def noisy(zbar: NDArray[np.float64], noise: Noise, rng: np.random.Generator) -> NDArray[np.float64]:
    """A noisy reading of ``zbar`` (before projection)."""
    out = zbar.copy()
    for sl in (ZBAR.p, ZBAR.p1, ZBAR.p2):
        out[sl] += noise.position * rng.standard_normal(3)
    for sl in (ZBAR.v, ZBAR.v1, ZBAR.v2):
        out[sl] += noise.velocity * rng.standard_normal(3)
    out[ZBAR.omega] += noise.angular_velocity * rng.standard_normal(3)
    for sl in (ZBAR.n, ZBAR.r1, ZBAR.r2):
        out[sl] += noise.direction * rng.standard_normal(3)
    return out
