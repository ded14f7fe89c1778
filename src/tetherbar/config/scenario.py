"""The run record: a :class:`Scenario` (every key of the schema resolved), loaded and validated.

A scenario file names the system's parameters, the gains, the reference, the initial state,
the controller's mode, the duration and the integrator's options; every key is optional and
has the default :data:`~tetherbar.config.schema.SCHEMA` gives it (the paper's system, the
authors' gains, the paper's circle, the paper's initial state, exact mode, 30 s).
:func:`load_scenario` reads a file or a preset shipped with the package, applies
``--set key.path=value`` overrides and checks every key: an unknown key, a value of the wrong
type or out of its bounds, parameters the model rejects (``d1 == d2``), gains that violate the
well-posedness condition badly, and a run that would store more than
:data:`~tetherbar.config.schema.MAX_SAMPLES` samples raise a :class:`ScenarioError` naming the
key's dotted path (its ``key`` attribute), the value (shortened: never more than about 80
characters of it) and what is expected, in one line. :meth:`Scenario.to_toml` writes the fully
resolved scenario back (every key with its value); loading that text gives the same scenario.

A minimal file::

    mode = "exact"
    duration = 20.0

    [gains]
    kp = 2.0                  # the other gains: the authors'

    [reference]
    kind = "figure-eight"
    size = 1.2

Examples
--------
>>> import tomllib
>>> s = load_scenario("paper-circle", ["duration=0.5", "gains.kp=2.0"])
>>> s.mode, s.duration, s.gains.kp, s.reference["kind"]
('exact', 0.5, 2.0, 'circle')
>>> parse_scenario(tomllib.loads(s.to_toml())) == s
True
>>> try:
...     load_scenario("paper-circle", ["params.m=-1"])
... except ScenarioError as exc:
...     print(exc.key, "|", exc)  # doctest: +NORMALIZE_WHITESPACE
params.m | preset paper-circle: params.m = -1 (from --set):
    expected a number in [0.001, 1000] (bar mass, kg)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..control import Controller
from ..control.rate_loop import RateLoopController
from ..control.torque import TorqueController
from ..control.wellposedness import WellPosedness, well_posedness
from ..params import Gains, ParamsError, SystemParams
from ..reference import Circle, FigureEight, Hover, PointToPoint, PoseReference, ReferenceError_
from ..sim.result import SimulationResult
from ..state import show_path
from .check import (
    SELECTORS,
    apply_override,
    check_value,
    drop_other_kind,
    flatten,
    not_for,
    parse_override,
)
from .presets import not_found, preset_names, preset_text
from .rules import (
    check_pose,
    check_rigid,
    check_run_size,
    check_step4,
    check_well_posed,
    given_key,
)
from .schema import GAIN_NAMES, OPTIONAL_TABLES, PARAM_NAMES, SCHEMA, TABLES, ScenarioError
from .toml import dumps, loads, read_text, show, value_text

#: The laws of rigid vehicles: step 5 (torques), or step 4 behind a body-rate loop.
RigidLaw = TorqueController | RateLoopController

if TYPE_CHECKING:
    from ..rigid import VehicleParams
    from ..sim.plant import PlantOptions
    from ..sim.rotors import RotorOptions

__all__ = [
    "Scenario",
    "Setup",
    "build_reference",
    "load_scenario",
    "parse_scenario",
    "paper_state",
    "pose_state",
]


#: The keys outside the tables (``name``, ``mode``, ``duration``...): fields of :class:`Scenario`.
TOP_KEYS = tuple(k for k in SCHEMA if "." not in k)
#: The measured quantities of the ``plant.noise_*`` keys (fields of ``sim.plant.Noise``).
_NOISE = ("position", "direction", "velocity", "angular_velocity")


@dataclass(frozen=True)
class Setup:
    """A scenario's objects, built: what ``tb.simulate``, the sweeps and the figures take.

    :meth:`Scenario.setup` builds it; :func:`tetherbar.paper.setup` is that of a paper preset.
    ``initial_kind`` is the ``[initial]`` table's kind (``"equilibrium"``: ``zbar0`` is the
    controller's equilibrium, so it depends on the gains); ``options`` are the keyword
    arguments of :func:`tetherbar.simulate` from the ``[integrator]`` table.
    """

    params: SystemParams
    gains: Gains
    reference: PoseReference
    zbar0: NDArray[np.float64]
    t_final: float
    mode: Literal["exact", "paper"]
    throttle: Literal["cascade", "naive"] = "cascade"
    initial_kind: str = "paper"
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """One run, fully resolved: every key of :data:`SCHEMA` has its value.

    Attributes
    ----------
    name, description : str
    mode : {"exact", "paper"}
    duration : float
        s.
    throttle : {"cascade", "naive"}
    compiled : bool
    params : SystemParams
    gains : Gains
    reference : dict
        The ``[reference]`` table: ``kind`` and that kind's parameters.
    initial : dict
        The ``[initial]`` table: ``kind`` and, for ``"pose"``, the pose and rates.
    integrator : dict
        ``method``, ``rtol``, ``atol``, ``sample_dt``, ``dt``, ``max_step``.
    plant : dict
        The ``[plant]`` table: thrust limit, lags, sampled-data control, noise, wind,
        parameter mismatch, slack-cable handling (all off by default).
    vehicles : dict or None
        The ``[vehicles]`` table (inertias, the law, the headings): the vehicles
        are rigid bodies on a 48-entry state, flown by :class:`tetherbar.TorqueController` or,
        with ``law = "rate-loop"``, by :class:`tetherbar.control.RateLoopController`. ``None``
        (no such table): the point-mass vehicles of step 4, as before.
    rotors : dict or None
        The ``[rotors]`` table (needs ``[vehicles]``): with ``enabled`` the vehicles fly on the
        rotor-level plant (:class:`tetherbar.sim.RotorOptions`).
    source : str
        Where the scenario was read from (not part of its value).
    """

    name: str
    description: str
    mode: Literal["exact", "paper"]
    duration: float
    throttle: Literal["cascade", "naive"]
    compiled: bool
    params: SystemParams
    gains: Gains
    reference: dict[str, Any]
    initial: dict[str, Any]
    integrator: dict[str, Any]
    plant: dict[str, Any] = field(default_factory=dict)
    vehicles: dict[str, Any] | None = None
    rotors: dict[str, Any] | None = None
    source: str = field(default="", compare=False)

    # -- values ----------------------------------------------------------------------------

    def values(self) -> dict[str, Any]:
        """Every key by dotted path (the resolved file, flat)."""
        out: dict[str, Any] = {k: getattr(self, k) for k in TOP_KEYS}
        out.update({f"params.{k}": getattr(self.params, k) for k in PARAM_NAMES})
        out.update({f"gains.{k}": getattr(self.gains, k) for k in GAIN_NAMES})
        for table in ("reference", "initial", "integrator", "plant", *OPTIONAL_TABLES):
            out.update({f"{table}.{k}": v for k, v in (getattr(self, table) or {}).items()})
        return out

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as nested tables (what :meth:`to_toml` writes)."""
        nested: dict[str, Any] = {}
        for key, value in self.values().items():
            if "." not in key:
                nested[key] = value
        for t in TABLES:
            if t not in OPTIONAL_TABLES or getattr(self, t) is not None:
                nested[t] = {}
        for key, value in self.values().items():
            table, _, name = key.rpartition(".")
            if table:
                nested[table][name] = list(value) if isinstance(value, list) else value
        return nested

    def to_toml(self) -> str:
        """The fully resolved scenario as TOML, each key with its meaning as a comment."""
        from .. import __version__

        header = (
            f"tetherbar {__version__} scenario, fully resolved: every key has its value.",
            "Run it with: tetherbar simulate scenario.toml   (keys: docs/scenario-files.md)",
        )
        return dumps(self.values(), header)

    # -- objects ---------------------------------------------------------------------------

    def build_reference(self) -> PoseReference:
        """The reference the ``[reference]`` table describes."""
        return build_reference(self.reference)

    @property
    def rigid(self) -> bool:
        """The vehicles are rigid bodies (the scenario has a ``[vehicles]`` table)."""
        return self.vehicles is not None

    def vehicle_params(self) -> VehicleParams:
        """The ``[vehicles]`` table's inertias as :class:`tetherbar.VehicleParams`."""
        from ..rigid import VehicleParams

        if self.vehicles is None:
            raise ValueError(f"{self.name}: the scenario has no [vehicles] table")
        return VehicleParams(inertia=(self.vehicles["inertia1"], self.vehicles["inertia2"]))

    def headings(self) -> tuple[float, float]:
        """``(psi*_1, psi*_2)``, rad: the ``[vehicles]`` table's constant headings."""
        v = self.vehicles or {}
        return float(v.get("psi1", 0.0)), float(v.get("psi2", 0.0))

    def rotor_options(self) -> RotorOptions | None:
        """The ``[rotors]`` table as :class:`tetherbar.sim.RotorOptions` (``None``: no table,
        or ``enabled = false``: the torques act exactly)."""
        from ..sim.rotors import RotorOptions, Rotors

        r = self.rotors
        if r is None or not r["enabled"]:
            return None
        common = {k: r[k] for k in ("arm_length", "motor_time_constant", "speed_max")}
        common["speed_min"] = r["idle_fraction"] * r["speed_max"]
        return RotorOptions(
            rotors=(
                Rotors(k_f=r["k_f1"], k_m=r["k_m1"], **common),
                Rotors(k_f=r["k_f2"], k_m=r["k_m2"], **common),
            )
        )

    def controller(self, *, compiled: bool | None = None) -> Controller | RigidLaw:
        """The controller: ``params``, ``gains``, the reference, ``mode`` and ``throttle``; with a
        ``[vehicles]`` table, :class:`tetherbar.TorqueController` (step 5 and the yaw law, its
        gains from ``[gains]``) with that table's inertias and headings, or with
        ``vehicles.law = "rate-loop"`` :class:`tetherbar.control.RateLoopController` (step 4
        behind the table's body-rate loop)."""
        use_c = self.compiled if compiled is None else compiled
        if self.vehicles is not None and self.vehicles.get("law") == "rate-loop":
            v = self.vehicles
            step4 = Controller(self.params, self.gains, self.build_reference(), mode=self.mode,
                               throttle=self.throttle, compiled=use_c)  # fmt: skip
            return RateLoopController(
                step4,
                self.vehicle_params(),
                v["rate_gain"],
                integral_gain=v["rate_integral_gain"],
                derivative_gain=v["rate_derivative_gain"],
                rate_hz=v["rate_hz"] or None,
            )
        if self.vehicles is not None:
            psi = self.headings()
            return TorqueController(
                self.params,
                self.vehicle_params(),
                self.gains,
                self.build_reference(),
                heading=None if psi == (0.0, 0.0) else (lambda t: psi),
                compiled=use_c,
            )
        return Controller(
            self.params,
            self.gains,
            self.build_reference(),
            mode=self.mode,
            throttle=self.throttle,
            compiled=use_c,
        )

    def initial_state(self, controller: Controller | RigidLaw | None = None) -> NDArray[np.float64]:
        """``zbar0`` (30,): the ``[initial]`` table's state (``equilibrium`` needs the controller,
        built here if not given). With a ``[vehicles]`` table, the 48-entry state: ``z`` of that
        state, each ``R_i`` with the thrust axis ``r_i`` and the heading ``psi*_i`` (zero yaw
        error, :func:`tetherbar.rigid.rigid_state`), ``Omega_i = 0`` or, with
        ``vehicles.initial_rates = "desired"``, the desired rates (``equilibrium``: the torque
        controller's; for a rate loop, step 4's equilibrium with the loop's rate command)."""
        from ..rigid import rigid_state

        kind = self.initial["kind"]
        rate_loop = self.vehicles is not None and self.vehicles.get("law") == "rate-loop"
        if kind == "equilibrium" and not rate_loop:
            ctrl = controller if controller is not None else self.controller()
            if not isinstance(ctrl, RateLoopController):
                return np.asarray(ctrl.equilibrium(0.0), dtype=float).copy()
        zbar0 = self.zbar_state()
        if self.vehicles is None:
            return zbar0
        x0 = rigid_state(zbar0, self.headings())
        if self.vehicles["initial_rates"] == "desired" or kind == "equilibrium":
            x0 = self._desired_rates(x0, controller)
        return x0

    def _desired_rates(
        self, x0: NDArray[np.float64], controller: Controller | RigidLaw | None
    ) -> NDArray[np.float64]:
        """``x0`` with ``Omega_i = R_i^T omega_di(0, x0)`` (step 5's desired rates), or for a
        rate loop its command ``R_i^T omega_ri(0, x0)``: no rate error at the start."""
        from ..rigid import rotations
        from ..state import XR, pair

        ctrl = controller if isinstance(controller, RigidLaw) else self.controller()
        x = x0.copy()
        if isinstance(ctrl, RateLoopController):
            cmd = pair(np.asarray(ctrl.graphs.rate_command(0.0, x0), dtype=float).ravel())
            x[XR.Omega1], x[XR.Omega2] = cmd[0], cmd[1]
            return x
        assert isinstance(ctrl, TorqueController)
        w_d = pair(np.asarray(ctrl.graphs.desired_rate(0.0, x0), dtype=float).ravel())
        R = rotations(x0)
        x[XR.Omega1], x[XR.Omega2] = R[0].T @ w_d[0], R[1].T @ w_d[1]
        return x

    def zbar_state(self) -> NDArray[np.float64]:
        """``zbar0`` (30,) of a ``paper`` or ``pose`` initial state (for a rigid scenario: its
        ``(z, r_1, r_2)`` part); the ``equilibrium`` one is the step-4 controller's."""
        kind = self.initial["kind"]
        if kind == "paper":
            return paper_state(self.params)
        if kind == "equilibrium":
            ctrl = Controller(self.params, self.gains, self.build_reference(), mode=self.mode,
                              throttle=self.throttle)  # fmt: skip
            return np.asarray(ctrl.equilibrium(0.0), dtype=float).copy()
        return pose_state(self.params, self.initial)

    def setup(self) -> Setup:
        """The scenario's objects built (:class:`Setup`: params, gains, the reference object,
        ``zbar0``, ``t_final``, mode), what :func:`tetherbar.paper.setup` returns."""
        return Setup(
            params=self.params,
            gains=self.gains,
            reference=self.build_reference(),
            zbar0=self.zbar_state() if self.rigid else self.initial_state(),
            t_final=self.duration,
            mode=self.mode,
            throttle=self.throttle,
            initial_kind=self.initial["kind"],
            options=self.simulate_options(),
        )

    def plant_options(self) -> PlantOptions | None:
        """The ``[plant]`` table as :class:`~tetherbar.sim.PlantOptions` (``None``: the
        paper's plant)."""
        from ..sim.plant import Noise, PlantOptions, Wind

        p = self.plant
        noise = None
        if any(p[f"noise_{k}"] > 0 for k in _NOISE):
            noise = Noise(**{k: p[f"noise_{k}"] for k in _NOISE}, seed=p["noise_seed"])
        wind = None
        bar, vehicle1, vehicle2 = (
            (float(x), float(y), float(z))
            for x, y, z in (p["wind_bar"], p["wind_vehicle1"], p["wind_vehicle2"])
        )
        if p["gust"] > 0 or any(bar + vehicle1 + vehicle2):
            wind = Wind(
                bar=bar,
                vehicle1=vehicle1,
                vehicle2=vehicle2,
                gust=p["gust"],
                bandwidth=p["gust_bandwidth"],
                seed=p["wind_seed"],
            )
        control_rate = p["control_rate"] or None
        if noise is not None and control_rate is None:
            raise ScenarioError(
                "plant.control_rate = 0: measurement noise is sampled at the control rate; "
                "expected a number > 0 (Hz) with plant.noise_*",
                "plant.control_rate",
            )
        try:
            options = PlantOptions(
                thrust_max=None if math.isinf(p["thrust_max"]) else p["thrust_max"],
                tau_att=p["tau_att"] or None,
                tau_thrust=p["tau_thrust"] or None,
                control_rate=control_rate,
                noise=noise,
                wind=wind,
                slack=p["slack"],
            )
        except ValueError as exc:
            raise ScenarioError(f"plant: {exc}", "plant.slack") from None
        return None if options.ideal else options

    def plant_params(self) -> SystemParams:
        """The plant's parameters: ``params`` with the ``plant.mismatch_*`` fractions applied."""
        from ..sim.plant import mismatched

        fractions = {
            k[len("mismatch_") :]: v
            for k, v in self.plant.items()
            if k.startswith("mismatch_") and v != 0.0
        }
        return mismatched(self.params, **fractions) if fractions else self.params

    def simulate_options(self) -> dict[str, Any]:
        """Keyword arguments of :func:`tetherbar.simulate` from the ``[integrator]`` table."""
        opts = dict(self.integrator)
        return {
            "method": opts["method"],
            "rtol": opts["rtol"],
            "atol": opts["atol"],
            "sample_dt": opts["sample_dt"],
            "dt": opts["dt"],
            "max_step": opts["max_step"],
        }

    def simulate(
        self,
        *,
        controller: Controller | RigidLaw | None = None,
        progress: Callable[[float], None] | None = None,
    ) -> SimulationResult:
        """Run the scenario: :func:`tetherbar.simulate` with its controller, initial state,
        duration and integrator options, on the ``[plant]`` table's plant.

        With ``plant.mismatch_*`` the plant's parameters differ from the controller's: the
        plant starts from the nominal initial state projected onto its own constraint manifold
        (:func:`tetherbar.model.project`: the cables keep their directions and take the
        plant's lengths), so that the run starts from an admissible state of the plant.
        """
        from ..model import project
        from ..sim import simulate

        ctrl = controller if controller is not None else self.controller()
        plant_params = self.plant_params()
        zbar0 = self.initial_state(ctrl)
        if plant_params != self.params:
            zbar0 = np.asarray(project(plant_params, zbar0), dtype=float)
        options = self.simulate_options()
        plant: PlantOptions | RotorOptions | None = self.plant_options()
        if self.rigid:
            options.pop("dt")
            plant = self.rotor_options()
            if plant is not None:
                options["plant"] = plant
        elif plant is not None:
            options.pop("method")
            options.pop("dt")
            options["plant"] = plant
        return simulate(
            plant_params,
            ctrl,  # type: ignore[arg-type]  # simulate takes a TorqueController too
            zbar0,
            self.duration,
            progress=progress,
            **options,
        )

    def well_posedness(self) -> WellPosedness:
        """Both slacks of the well-posedness condition (theory §7) over ``[0, duration]``."""
        return _well_posedness(self.params, self.gains, self.reference, self.duration)

    def with_overrides(self, overrides: Sequence[str]) -> Scenario:
        """A copy with ``key.path=value`` overrides applied (validated again)."""
        return parse_scenario(self.to_dict(), overrides, source=self.source)


def build_reference(spec: Mapping[str, Any]) -> PoseReference:
    """The reference object of a resolved ``[reference]`` table."""
    kind = spec["kind"]
    if kind == "circle":
        return Circle(radius=spec["radius"], rate=spec["rate"], height=spec["height"])
    if kind == "figure-eight":
        return FigureEight(size=spec["size"], rate=spec["rate"], height=spec["height"])
    if kind == "hover":
        return Hover(position=spec["position"], direction=spec["direction"])
    return PointToPoint(
        start=spec["start"],
        end=spec["end"],
        t_start=spec["t_start"],
        duration=spec["duration"],
        direction_start=spec["direction_start"],
        direction_end=spec["direction_end"],
        order=spec["order"],
    )


def pose_state(params: SystemParams, spec: Mapping[str, Any]) -> NDArray[np.float64]:
    """``zbar`` (30,) of a resolved ``[initial]`` table of kind ``pose``, made admissible by
    :func:`tetherbar.transforms.admissible_state` (directions normalised)."""
    from ..transforms import admissible_state

    def unit(name: str) -> NDArray[np.float64]:
        v = np.asarray(spec[name], dtype=float)
        return v / np.linalg.norm(v)

    return admissible_state(
        params,
        spec["p"],
        unit("n"),
        unit("n1"),
        unit("n2"),
        spec["v"],
        spec["omega"],
        spec["omega1"],
        spec["omega2"],
        r=[unit("r1"), unit("r2")],
    )


def paper_state(params: SystemParams) -> NDArray[np.float64]:
    """The paper's initial state on the manifold (theory §10.3): the pose keys' defaults,
    ``p = 0``, ``n = e1``, cables vertical (``p_i = d_i e1 + l_i e3``), at rest,
    ``r1 = r2 = e3``."""
    pose = {k.partition(".")[2]: SCHEMA[k].default for k in SCHEMA if k.startswith("initial.")}
    pose["r1"], pose["r2"] = pose["n1"], pose["n2"]  # their defaults: along the cables
    return pose_state(params, pose)


_WP_CACHE: dict[tuple[Any, ...], WellPosedness] = {}


def _well_posedness(
    params: SystemParams, gains: Gains, reference: Mapping[str, Any], duration: float
) -> WellPosedness:
    """The well-posedness report (theory §7) on 601 samples of ``[0, duration]`` (as the
    controller's own), remembered: the suprema over the reference cost about 0.1 s."""
    key = (params, gains, tuple((k, value_text(v)) for k, v in reference.items()), duration)
    if key not in _WP_CACHE:
        if len(_WP_CACHE) > 64:
            _WP_CACHE.clear()
        ref = build_reference(reference)
        _WP_CACHE[key] = well_posedness(params, gains, ref, horizon=duration, samples=601)
    return _WP_CACHE[key]


# --- loading ---------------------------------------------------------------------------------


def load_scenario(
    path_or_preset: str | Path,
    overrides: Sequence[str] = (),
    *,
    check_well_posedness: bool = True,
) -> Scenario:
    """Read a scenario file or a preset, apply ``key.path=value`` overrides, validate.

    Parameters
    ----------
    path_or_preset : str or Path
        A TOML file, or the name of a preset (:func:`preset_names`).
    overrides : sequence of str
        ``"key.path=value"``, the value read as a TOML value (``gains.kp=2.0``,
        ``reference.end=[1, 0, 1]``) or, when it is not one, as a string (``mode=paper``).
    check_well_posedness : bool
        Reject gains that violate the well-posedness condition badly (even the authors'
        bookkeeping leaves no slack). ``tetherbar check`` turns this off to print the table.

    Raises
    ------
    ScenarioError
        The file cannot be read (missing, a directory, larger than :data:`MAX_FILE_BYTES`, not
        UTF-8: the message gives the byte offset) or parsed (not TOML, arrays nested too deeply,
        an integer too long), or a key is unknown, of the wrong type, out of its bounds, or
        rejected by the model (the message names the key's dotted path). A UTF-8 byte order
        mark is accepted.
    """
    path = Path(path_or_preset)
    shown = show_path(path_or_preset)
    if _safely(path.is_file):
        text = read_text(path, shown)
        source, name = shown, path.stem
    elif str(path_or_preset) in preset_names():
        name = str(path_or_preset)
        text, source = preset_text(name), f"preset {name}"
    elif _safely(path.exists):
        raise ScenarioError(f"{shown}: is not a file (expected a scenario .toml file or a preset)")
    else:
        raise ScenarioError(not_found(str(path_or_preset)))
    data = loads(text, source)
    return parse_scenario(
        data, overrides, source=source, name=name, check_well_posedness=check_well_posedness
    )


def _safely(test: Callable[[], bool]) -> bool:
    """``path.is_file()`` or ``path.exists()``, False for a name the system refuses (too long,
    a NUL byte)."""
    try:
        return test()
    except (OSError, ValueError):
        return False


def parse_scenario(
    data: Mapping[str, Any],
    overrides: Sequence[str] = (),
    *,
    source: str = "scenario",
    name: str = "scenario",
    check_well_posedness: bool = True,
) -> Scenario:
    """Validate a scenario given as nested tables (what ``tomllib`` returns); see
    :func:`load_scenario`. ``name`` is the default of the ``name`` key."""
    try:
        return _parse(data, overrides, name, check_well_posedness, source)
    except ScenarioError as exc:  # the checks name the key; the message starts with the source
        raise ScenarioError(f"{source}: {exc}", exc.key) from None


def _parse(
    data: Mapping[str, Any],
    overrides: Sequence[str],
    default_name: str,
    check_wp: bool,
    source: str,
) -> Scenario:
    raw: dict[str, Any] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    overridden: dict[str, str] = {}
    for text in overrides:
        key, value = parse_override(text)
        if key in SELECTORS and isinstance(raw.get(key.partition(".")[0]), dict):
            drop_other_kind(raw, key, value, overridden)
        apply_override(raw, key, value)
        overridden[key] = text
    flat = flatten(raw)
    given = {**{k: 1 for k in flat}, **{k: 2 for k in overridden}}

    def note(key: str) -> str:
        return " (from --set)" if key in overridden else ""

    resolved: dict[str, Any] = {}
    params: SystemParams | None = None
    gains: Gains | None = None
    present = {t for t in OPTIONAL_TABLES if isinstance(raw.get(t), dict)}
    if "rotors" in present:
        present.add("vehicles")  # the rotors fly rigid vehicles: the default ones if not given
    for key, spec in SCHEMA.items():
        if key.partition(".")[0] in OPTIONAL_TABLES and key.partition(".")[0] not in present:
            continue
        if key.startswith("gains.") and params is None:
            params = _make(SystemParams, "params", resolved, given)
        if key.startswith("reference.") and gains is None:
            gains = _make(Gains, "gains", resolved, given)
            check_step4(params, gains, resolved, given, note)
        if spec.only_for is not None and resolved[spec.only_for[0]] not in spec.only_for[1]:
            if key in flat:
                raise ScenarioError(not_for(key, spec.only_for[0], resolved, note(key)), key)
            continue
        if key in flat:
            resolved[key] = check_value(key, spec, flat[key], note(key))
        elif key == "name":
            resolved[key] = default_name
        else:
            default = spec.default(resolved) if callable(spec.default) else spec.default
            resolved[key] = list(default) if isinstance(default, list) else default
    assert params is not None and gains is not None

    def table(prefix: str) -> dict[str, Any]:
        return {k[len(prefix) + 1 :]: v for k, v in resolved.items() if k.startswith(prefix + ".")}

    reference = table("reference")
    try:
        build_reference(reference)
    except ReferenceError_ as exc:
        # The schema has checked each key on its own; what a reference can still refuse is a
        # combination: a point-to-point move between opposite directions.
        key = (
            "reference.direction_end" if reference["kind"] == "point-to-point" else "reference.kind"
        )
        raise ScenarioError(f"{key} = {show(resolved[key])}{note(key)}: {exc}", key) from None
    initial = table("initial")
    if initial["kind"] == "pose":
        check_pose(initial)
    if check_wp:
        wp = _well_posedness(params, gains, reference, resolved["duration"])
        check_well_posed(wp, params, gains, resolved, note)
    scenario = Scenario(
        **{k: resolved[k] for k in TOP_KEYS},
        params=params,
        gains=gains,
        reference=reference,
        initial=initial,
        integrator=table("integrator"),
        plant=table("plant"),
        vehicles=table("vehicles") if "vehicles" in present else None,
        rotors=table("rotors") if "rotors" in present else None,
        source=source,
    )
    check_run_size(scenario, given, note)
    if present:
        check_rigid(scenario, resolved, given, note)
    return scenario


def _make(cls: Any, table: str, resolved: Mapping[str, Any], given: Mapping[str, int]) -> Any:
    """``SystemParams`` or ``Gains`` from the table, their own checks naming the key (the one
    given in the file or with --set, of those the message names)."""
    names = PARAM_NAMES if cls is SystemParams else GAIN_NAMES
    try:
        return cls(**{n: resolved[f"{table}.{n}"] for n in names})
    except ParamsError as exc:
        named = [f"{table}.{n}" for n in exc.fields]
        key = given_key(named, given, named[-1] if named else f"{table}.{names[0]}")
        how = " (from --set)" if given.get(key) == 2 else ""
        if key not in given:
            how = f" (the default, {SCHEMA[key].default_doc or 'the paper'})"
        raise ScenarioError(f"{key} = {show(resolved[key])}{how}: {exc}", key) from None
