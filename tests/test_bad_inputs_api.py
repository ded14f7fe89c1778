"""Bad inputs to the API: each is refused with a message naming the argument, or ends with a
status that says what went wrong, when, and keeps the trajectory.

One table, :data:`CASES`: an id, a function making the bad call, what must happen (an exception
type, checked exactly, or a :class:`tetherbar.Status`), and the strings the message must
contain, the argument's name (or the quantity's) first. Every case of section 5 of the issue
"works on any machine, fails safely on any input" is here, with the allocation bounds of its
section 4 and the messages of its section 9.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pytest

import tetherbar as tb
from tetherbar.sim import Noise, PlantOptions, Wind, mismatched
from tetherbar.sim.events import DEFAULT_STEPS, MAX_SAMPLES, STEPS_PER_SECOND, Budget
from tetherbar.state import ZBAR

P = tb.SystemParams.paper()
G = tb.Gains.paper(P)
HYBRID = PlantOptions(slack="hybrid")
S = tb.Status


@dataclass(frozen=True)
class Case:
    id: str
    call: Callable[[], Any]
    expected: type[BaseException] | tb.Status
    names: tuple[str, ...]


@functools.cache
def hover(mode: str = "exact") -> tb.Controller:
    return tb.Controller(P, G, tb.reference.Hover((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)), mode=mode)


@functools.cache
def circle() -> tb.Controller:
    s = tb.paper.setup("exact")
    return tb.Controller(s.params, s.gains, s.reference)


def controller_of(ref: tb.reference.PoseReference, mode: str = "exact") -> tb.Controller:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.control.WellPosednessWarning)
        return tb.Controller(P, G, ref, mode=mode)


def zbar(**entries: Any) -> np.ndarray:
    """The paper's initial state with some entries replaced (``r1=[0, 0, 3]``, ``i8=0.6``)."""
    z = tb.paper.initial_state(P)
    slots = {"n": ZBAR.n, "omega": ZBAR.omega, "v1": ZBAR.v1, "r1": ZBAR.r1}
    for key, value in entries.items():
        z[slots[key] if key in slots else int(key[1:])] = value
    return z


def nan_reference(after: float, check_times: tuple[float, ...] = (0.0,)) -> Any:
    """A reference whose height is NaN from ``after`` on (checked only at ``check_times``)."""
    return tb.reference.PoseReference(
        position=lambda t: [0.0 * t, 0.0 * t, ca.if_else(t < after, 0.0, np.nan)],
        direction=lambda t: [1.0 + 0.0 * t, 0.0 * t, 0.0 * t],
        check_times=list(check_times),
    )


def nan_at_start() -> Any:
    return tb.reference.PoseReference(
        position=lambda t: [0.0 * t, 0.0 * t, ca.if_else(t < 0.1, np.nan, 0.0)],
        direction=lambda t: [1.0 + 0.0 * t, 0.0 * t, 0.0 * t],
        check_times=[1.0],
    )


def longer_direction_after(t0: float) -> Any:
    """``|n*| = 1.1`` from ``t0`` on: construction checks only ``t = 0``."""
    return tb.reference.PoseReference(
        position=lambda t: [0.0 * t, 0.0 * t, 0.0 * t],
        direction=lambda t: [1.0 + ca.if_else(t < t0, 0.0, 0.1), 0.0 * t, 0.0 * t],
        check_times=[0.0],
    )


def blow_up_at(t0: float) -> Any:
    """A height ``0.01/(t0 - t)``: finite, but the integrator's steps shrink without end."""
    return tb.reference.PoseReference(
        position=lambda t: [0.0 * t, 0.0 * t, 0.01 / (t0 - t)],
        direction=lambda t: [1.0 + 0.0 * t, 0.0 * t, 0.0 * t],
        check_times=[0.0],
    )


def sim(z: Any = None, t_final: float = 1.0, ctrl: Any = None, **kw: Any) -> tb.SimulationResult:
    ctrl = hover() if ctrl is None else ctrl
    return tb.simulate(P, ctrl, tb.paper.initial_state(P) if z is None else z, t_final, **kw)


class Thrusting:
    """A controller of one's own (the protocol): constant thrusts, thrust directions held."""

    def vehicle_command(self, t: float, zbar: Any) -> tuple[Any, Any]:
        return np.array([15.0, 17.0]), np.zeros((2, 3))


class NoCommand:
    """Not a controller: its method has another name."""

    def command(self, t: float, zbar: Any) -> Any:
        return None


def slack_at_thrust_limit() -> tb.SimulationResult:
    # vehicle 2 needs about 17 N; at 14 N its cable goes slack at 1.24 s
    s = tb.paper.setup("exact", t_final=4.0)
    return tb.simulate(s.params, circle(), s.zbar0, 4.0, plant=PlantOptions(thrust_max=14.0))


def hybrid_throttle_edge() -> tb.SimulationResult:
    # cable 1 starts 120 deg from vertical (slack at once); vehicle 1 then turns past its cable
    a = np.radians(120)
    n1 = [np.sin(a), 0, np.cos(a)]
    z0 = tb.transforms.admissible_state(
        P, [0, 0, 0], [1, 0, 0], n1, [0, 0, 1], r=[np.array(n1) + [0, 0, 1.0], [0, 0, 1]]
    )
    return tb.simulate(P, hover(), z0, 1.0, plant=HYBRID)


def huge_relative_speed() -> np.ndarray:
    # vehicle 1 flies across its (vertical) cable at 1e100 m/s: admissible, but the law overflows
    return zbar(v1=[1e100, 0.0, 0.0])


CASES: list[Case] = [
    # --- the initial state: on the manifold, with its unit vectors (issue 5.1) --------------
    Case("thrust direction of length 3", lambda: sim(zbar(r1=[0, 0, 3])), ValueError,
         ("zbar0", "|r1| = 3", "off by 2")),
    Case("wrong cable length", lambda: sim(zbar(i8=0.6)), ValueError,
         ("zbar0", "cable 1 must have its length l1", "|p1 - p - d1 n| = 0.6 m", "off by 0.1 m")),
    Case("n = 0", lambda: sim(zbar(n=0.0)), ValueError, ("zbar0", "|n| = 0", "off by 1")),
    Case("bar spinning about its axis", lambda: sim(zbar(omega=[0.5, 0, 0])), ValueError,
         ("zbar0", "n . omega = 0.5 rad/s")),
    Case("vehicle moving along its cable", lambda: sim(zbar(v1=[0, 0, 0.2])), ValueError,
         ("zbar0", "(v1 - v - d1 omega x n) . n1 = 0.2 m/s")),
    Case("non-finite entry", lambda: sim(zbar(i0=np.nan)), ValueError,
         ("zbar0 must be finite", "indices [0]")),
    Case("wrong shape", lambda: sim(np.zeros(24)), ValueError, ("zbar0", "shape (30,)")),
    Case("not numeric", lambda: sim("hover"), ValueError, ("zbar0", "numeric array")),
    Case("off the manifold, hybrid", lambda: sim(zbar(r1=[0, 0, 3]), plant=HYBRID), ValueError,
         ("zbar0", "|r1| = 3")),
    Case("off the manifold, realistic plant",
         lambda: sim(zbar(i8=0.6), plant=PlantOptions(tau_att=0.1)), ValueError,
         ("zbar0", "cable 1")),
    Case("off the plant's manifold (mismatched l1)",
         lambda: tb.simulate(mismatched(P, l1=0.1), hover(), tb.paper.initial_state(P), 1.0),
         ValueError, ("zbar0", "cable 1 must have its length l1", "l1 = 0.55 m")),
    Case("fully actuated z0 off the manifold",
         lambda: tb.simulate_fully_actuated(P, hover(), zbar(n=[2.0, 0, 0])[:24], 1.0),
         ValueError, ("z0", "|n| = 2")),
    # --- non-finite values: their own status, the first quantity named (issue 5.2, 5.5) -----
    Case("reference NaN from t = 0.5 s", lambda: sim(ctrl=controller_of(nan_reference(0.5))),
         S.NON_FINITE, ("NON_FINITE at t = 0.5000 s", "the reference 'custom'", "p*(t)")),
    Case("reference NaN at t = 0", lambda: sim(ctrl=controller_of(nan_at_start())),
         S.NON_FINITE, ("NON_FINITE at t = 0.0000 s", "the reference 'custom'")),
    Case("reference NaN, paper mode (Euler)",
         lambda: sim(ctrl=controller_of(nan_reference(0.3), mode="paper")),
         S.NON_FINITE, ("NON_FINITE at t = 0.3000 s", "the reference 'custom'")),
    Case("reference NaN, sampled-data control",
         lambda: sim(ctrl=controller_of(nan_reference(0.3)),
                     plant=PlantOptions(control_rate=100.0)),
         S.NON_FINITE, ("NON_FINITE at t = 0.3000 s", "the reference 'custom'")),
    Case("reference NaN, realistic plant",
         lambda: sim(ctrl=controller_of(nan_reference(0.3)), plant=PlantOptions(tau_att=0.1)),
         S.NON_FINITE, ("NON_FINITE", "the reference 'custom'")),
    Case("reference NaN, hybrid", lambda: sim(ctrl=controller_of(nan_reference(0.3)),
                                              plant=HYBRID),
         S.NON_FINITE, ("NON_FINITE", "the reference 'custom'")),
    Case("reference NaN, fully actuated",
         lambda: tb.simulate_fully_actuated(P, controller_of(nan_reference(0.3)),
                                            tb.paper.initial_state(P)[:24], 1.0),
         S.NON_FINITE, ("NON_FINITE", "the reference 'custom'")),
    Case("overflow in the law", lambda: sim(huge_relative_speed()), S.NON_FINITE,
         ("NON_FINITE at t = 0.0000 s", "the thrust-direction rates omega_r = [nan")),
    Case("reference not unit after construction's check",
         lambda: sim(ctrl=controller_of(longer_direction_after(0.5))), S.ILL_POSED,
         ("reference 'custom'", "n*(t) must be a unit vector", "|n*| = 1.1")),
    # --- every argument checked on every path (issue 5.3, 5.4) ------------------------------
    Case("hybrid rtol = nan", lambda: sim(plant=HYBRID, rtol=math.nan), ValueError,
         ("rtol", "got nan")),
    Case("hybrid sample_dt = -1", lambda: sim(plant=HYBRID, sample_dt=-1), ValueError,
         ("sample_dt", "got -1")),
    Case("hybrid sample_dt = 0", lambda: sim(plant=HYBRID, sample_dt=0), ValueError,
         ("sample_dt", "got 0")),
    Case("hybrid atol = inf", lambda: sim(plant=HYBRID, atol=math.inf), ValueError, ("atol",)),
    Case("method 'bogus' with plant options",
         lambda: sim(plant=PlantOptions(thrust_max=30.0), method="bogus"), ValueError,
         ("method", "'DOP853', 'RK45', 'Radau', 'euler'", "'bogus'")),
    Case("method 'bogus' in hybrid mode", lambda: sim(plant=HYBRID, method="bogus"), ValueError,
         ("method", "'bogus'")),
    Case("method 'bogus'", lambda: sim(method="bogus"), ValueError, ("method", "'bogus'")),
    Case("method RK45 with plant options",
         lambda: sim(plant=PlantOptions(tau_att=0.1), method="RK45"), ValueError,
         ("method = 'RK45'", "plant options")),
    Case("t_final a string", lambda: sim(t_final="1"), TypeError, ("t_final", "'1'", "str")),
    Case("t_final = 0", lambda: sim(t_final=0.0), ValueError, ("t_final", "> 0")),
    Case("t_final = nan", lambda: sim(t_final=math.nan), ValueError, ("t_final", "nan")),
    Case("t_final a bool", lambda: sim(t_final=True), TypeError, ("t_final", "bool")),
    Case("dt = 0 (unused by DOP853, still checked)", lambda: sim(dt=0.0), ValueError, ("dt",)),
    Case("max_step = 0", lambda: sim(max_step=0.0), ValueError, ("max_step", "> 0")),
    Case("max_step = nan, realistic plant",
         lambda: sim(plant=PlantOptions(tau_att=0.1), max_step=math.nan), ValueError,
         ("max_step",)),
    Case("plant a string", lambda: sim(plant="hybrid"), TypeError, ("plant", "str")),
    Case("progress not callable", lambda: sim(progress=5), TypeError, ("progress", "int")),
    Case("params not SystemParams", lambda: tb.simulate({"m": 1.0}, hover(),
                                                        tb.paper.initial_state(P), 1.0),
         TypeError, ("params", "dict")),
    Case("controller not a Controller, hybrid",
         lambda: tb.simulate(P, "ctrl", tb.paper.initial_state(P), 1.0, plant=HYBRID),
         TypeError, ("controller", "str")),
    Case("max_steps = 0", lambda: sim(max_steps=0), ValueError, ("max_steps", "integer > 0")),
    Case("max_steps = 2.5", lambda: sim(max_steps=2.5), TypeError, ("max_steps", "integer")),
    Case("max_wall_time = -1", lambda: sim(max_wall_time=-1.0), ValueError, ("max_wall_time",)),
    # --- plant options: types, shapes and ranges in __post_init__ (issue 5.4) ---------------
    Case("Noise(seed=-1)", lambda: Noise(seed=-1), ValueError, ("Noise.seed", ">= 0", "-1")),
    Case("Noise(seed=1.5)", lambda: Noise(seed=1.5), TypeError, ("Noise.seed", "integer")),
    Case("Noise(position=nan)", lambda: Noise(position=math.nan), ValueError,
         ("Noise.position", "nan")),
    Case("Noise(velocity='0.1')", lambda: Noise(velocity="0.1"), TypeError,
         ("Noise.velocity", "str")),
    Case("Wind(components=2.5)", lambda: Wind(components=2.5), TypeError,
         ("Wind.components", "integer", "2.5")),
    Case("Wind(components=0)", lambda: Wind(components=0), ValueError, ("Wind.components",)),
    Case("Wind(components=10**7)", lambda: Wind(components=10**7), ValueError,
         ("Wind.components", "<= 1000")),
    Case("Wind(bar='abc')", lambda: Wind(bar="abc"), ValueError, ("Wind.bar", "numeric")),
    Case("Wind(vehicle1=(1, 2))", lambda: Wind(vehicle1=(1.0, 2.0)), ValueError,
         ("Wind.vehicle1", "shape (3,)")),
    Case("Wind(gust=-1)", lambda: Wind(gust=-1.0), ValueError, ("Wind.gust", ">= 0")),
    Case("Wind(bandwidth=0)", lambda: Wind(bandwidth=0.0), ValueError, ("Wind.bandwidth", "> 0")),
    Case("Wind(seed=-3)", lambda: Wind(seed=-3), ValueError, ("Wind.seed",)),
    Case("PlantOptions(thrust_max='10')", lambda: PlantOptions(thrust_max="10"), TypeError,
         ("PlantOptions.thrust_max", "'10'", "str")),
    Case("PlantOptions(thrust_max=nan)", lambda: PlantOptions(thrust_max=math.nan), ValueError,
         ("PlantOptions.thrust_max",)),
    Case("PlantOptions(tau_att=0)", lambda: PlantOptions(tau_att=0.0), ValueError,
         ("PlantOptions.tau_att", "> 0")),
    Case("PlantOptions(control_rate=-5)", lambda: PlantOptions(control_rate=-5.0), ValueError,
         ("PlantOptions.control_rate",)),
    Case("PlantOptions(max_substep=0)", lambda: PlantOptions(max_substep=0.0), ValueError,
         ("PlantOptions.max_substep",)),
    Case("PlantOptions(noise='x')", lambda: PlantOptions(noise="x", control_rate=100.0),
         TypeError, ("PlantOptions.noise", "Noise")),
    Case("PlantOptions(wind=3)", lambda: PlantOptions(wind=3), TypeError,
         ("PlantOptions.wind", "Wind")),
    Case("PlantOptions(slack='elastic')", lambda: PlantOptions(slack="elastic"), ValueError,
         ("PlantOptions.slack", "'stop' or 'hybrid'")),
    Case("PlantOptions(slack=1)", lambda: PlantOptions(slack=1), ValueError,
         ("PlantOptions.slack",)),
    Case("a 1 MB string is not echoed", lambda: PlantOptions(thrust_max="x" * 10**6), TypeError,
         ("PlantOptions.thrust_max", "... (str)")),
    # --- references and the controller ----------------------------------------------------
    Case("Circle(radius='2')", lambda: tb.reference.Circle(radius="2"), TypeError,
         ("Circle radius", "'2'", "str")),
    Case("FigureEight(height=nan)", lambda: tb.reference.FigureEight(height=math.nan),
         tb.reference.ReferenceError_, ("FigureEight height", "finite")),
    Case("PointToPoint(order=5.5)", lambda: tb.reference.PointToPoint(order=5.5), TypeError,
         ("PointToPoint order", "integer")),
    Case("Hover(position='abc')", lambda: tb.reference.Hover(position="abc"),
         tb.reference.ReferenceError_, ("Hover position", "3 finite numbers")),
    Case("check_times=[nan]",
         lambda: tb.reference.PoseReference(lambda t: [t, t, t], lambda t: [1 + 0 * t, 0 * t, 0],
                                            check_times=[math.nan]),
         tb.reference.ReferenceError_, ("check_times", "finite")),
    Case("check_times=['a']",
         lambda: tb.reference.PoseReference(lambda t: [t, t, t], lambda t: [1 + 0 * t, 0 * t, 0],
                                            check_times=["a"]),
         tb.reference.ReferenceError_, ("check_times", "sequence of times", "'a'")),
    Case("vector_field_rigid(tau='abc')",
         lambda: tb.model.vector_field_rigid(P, tb.rigid.VehicleParams(), np.zeros(48),
                                             np.zeros(2), "abc"),
         ValueError, ("tau", "numeric array of shape (2, 3)", "'abc'")),
    Case("Controller(fd_step='x')", lambda: tb.Controller(P, G, tb.reference.Circle(), fd_step="x"),
         TypeError, ("fd_step", "'x'")),
    # --- what a run may allocate: samples, steps, wall time (issue 4, 5.6) ------------------
    Case("t_final = 1e9 (745 GiB of samples)", lambda: sim(t_final=1e9), ValueError,
         ("t_final / sample_dt", f"{MAX_SAMPLES:,}")),
    Case("sample_dt = 1e-300", lambda: sim(sample_dt=1e-300), ValueError,
         ("sample_dt", "1e+300 samples")),
    Case("hybrid, t_final = 1e9", lambda: sim(t_final=1e9, plant=HYBRID), ValueError,
         ("t_final / sample_dt",)),
    Case("Euler dt = 1e-7", lambda: sim(ctrl=hover("paper"), dt=1e-7), ValueError,
         ("t_final / dt", f"{MAX_SAMPLES:,}")),
    Case("Euler steps over the default budget", lambda: sim(method="euler", dt=1e-5),
         ValueError, ("dt = 1e-05", "max_steps", "pass max_steps=100001")),
    Case("control_rate = 1e9", lambda: sim(plant=PlantOptions(control_rate=1e9)), ValueError,
         ("PlantOptions.control_rate", f"{MAX_SAMPLES:,}")),
    Case("control_rate below 1/t_final", lambda: sim(plant=PlantOptions(control_rate=1e-3)),
         ValueError, ("PlantOptions.control_rate", "t_final")),
    Case("RK4 substeps over the default budget",
         lambda: sim(plant=PlantOptions(control_rate=10.0, max_substep=1e-7)), ValueError,
         ("PlantOptions.max_substep", "max_steps")),
    Case("steps over max_steps", lambda: sim(max_steps=5), S.BUDGET_EXCEEDED,
         ("BUDGET_EXCEEDED", "max_steps = 5")),
    Case("steps over max_steps, realistic plant",
         lambda: sim(plant=PlantOptions(tau_att=0.1), max_steps=3), S.BUDGET_EXCEEDED,
         ("max_steps = 3",)),
    Case("steps over max_steps, hybrid", lambda: sim(plant=HYBRID, max_steps=3),
         S.BUDGET_EXCEEDED, ("max_steps = 3",)),
    Case("steps that shrink without end", lambda: sim(ctrl=controller_of(blow_up_at(0.5)),
                                                      max_steps=400),
         S.BUDGET_EXCEEDED, ("max_steps = 400", "the last step was")),
    Case("wall time", lambda: sim(t_final=30.0, max_wall_time=1e-9), S.BUDGET_EXCEEDED,
         ("max_wall_time = 1e-09",)),
    Case("wall time, Euler", lambda: sim(ctrl=hover("paper"), max_wall_time=1e-9),
         S.BUDGET_EXCEEDED, ("max_wall_time",)),
    Case("wall time, sampled-data control",
         lambda: sim(plant=PlantOptions(control_rate=100.0), max_wall_time=1e-9),
         S.BUDGET_EXCEEDED, ("max_wall_time",)),
    Case("a vehicle 1e200 m away (the residual overflows)", lambda: sim(zbar(i8=1e200)),
         ValueError, ("zbar0", "overflows", "cable 1")),
    # --- a controller of one's own (tetherbar.sim.protocol.VehicleController) --------------------
    Case("controller without vehicle_command", lambda: sim(ctrl=NoCommand()), TypeError,
         ("controller", "vehicle_command(t, zbar)", "NoCommand")),
    Case("own controller with plant options",
         lambda: sim(ctrl=Thrusting(), plant=PlantOptions(thrust_max=20.0)), ValueError,
         ("plant", "tetherbar.Controller", "Thrusting", "omit plant")),
    Case("own controller, hybrid plant", lambda: sim(ctrl=Thrusting(), plant=HYBRID),
         ValueError, ("plant", "Thrusting")),
    Case("own controller, Euler", lambda: sim(ctrl=Thrusting(), method="euler"), ValueError,
         ("method = 'euler'", "Thrusting", "DOP853")),
    Case("own controller, fully actuated",
         lambda: tb.simulate_fully_actuated(P, Thrusting(), tb.paper.initial_state(P)[ZBAR.z],
                                            1.0),
         TypeError, ("simulate_fully_actuated", "tetherbar.Controller", "Thrusting")),
    # --- step 5's gains: fields of Gains (issue 11), the rate loop faster than k_r ------------
    Case("Gains(k_w=0)", lambda: G.replace(k_w=0.0), tb.params.ParamsError,
         ("Gains.k_w must be > 0", "got 0.0", "[0.001, 1000] 1/s")),
    Case("Gains(k_Vpsi='1')", lambda: G.replace(k_Vpsi="1"), tb.params.ParamsTypeError,
         ("Gains.k_Vpsi must be a real number", "'1'")),
    Case("Gains(k_Vw=1e12)", lambda: G.replace(k_Vw=1e12), tb.params.ParamsError,
         ("Gains.k_Vw must be in [1e-06, 1e+09]", "15 decades")),
    Case("TorqueController with k_w = k_r",
         lambda: tb.TorqueController(P, tb.VehicleParams(), G.replace(k_w=20.0),
                                     circle().reference),
         tb.params.ParamsError,
         ("Gains.k_w = 20.0 1/s must exceed Gains.k_r = 20.0 1/s", "raise k_w")),
    Case("TorqueController k_w keyword (removed: a field of Gains)",
         lambda: tb.TorqueController(P, tb.VehicleParams(), G, circle().reference, k_w=60.0),
         TypeError, ("k_w",)),
    # --- messages (issue 9) --------------------------------------------------------------------
    Case("hybrid: the n . r edge", hybrid_throttle_edge, S.THROTTLE_UNDEFINED,
         ("THROTTLE_UNDEFINED at t = 0.09", "n1 . r1 reached 0", "vehicle 1", "cable 1 slack")),
    Case("slack cable at the thrust limit", slack_at_thrust_limit, S.CABLE_SLACK,
         ("cable 2 went slack", "the thrust limit was reached", "U2 = thrust_max = 14 N",
          "raise thrust_max or slow the reference")),
]  # fmt: skip


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_api_input(case: Case, capsys: pytest.CaptureFixture[str]) -> None:
    if isinstance(case.expected, tb.Status):
        res = case.call()
        assert res.status is case.expected, res.message
        message = res.message
        # nothing is lost: the trajectory up to the event is kept, finite, and says when
        assert len(res.t) >= 1 and np.all(np.isfinite(res.state)), res.t
        assert res.t_event is not None and res.t[-1] <= res.t_event + 1e-12
        assert message.startswith(case.expected.name) and "Try: " in message
    else:
        with pytest.raises(BaseException) as info:
            case.call()
        assert type(info.value) is case.expected, f"{type(info.value).__name__}: {info.value}"
        message = str(info.value)
    for name in case.names:
        assert name in message, message
    assert len(message) < 1200, message  # a value is never echoed whole
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err


def test_the_table_has_a_case_for_each_issue_item() -> None:
    ids = " | ".join(c.id for c in CASES)
    for item in ("length 3", "wrong cable length", "n = 0", "NaN", "hybrid rtol = nan",
                 "hybrid sample_dt = -1", "hybrid sample_dt = 0", "Noise(seed=-1)",
                 "Wind(components=2.5)", "PlantOptions(thrust_max='10')",
                 "method 'bogus' with plant options", "reference NaN from t = 0.5 s",
                 "control_rate = 1e9", "n . r edge", "thrust limit"):  # fmt: skip
        assert item in ids, item


def test_valid_inputs_still_accepted() -> None:
    # the boundary of each check on the accepting side: a state sampled from a run (drift
    # ~1e-11), max_step = inf, a wind given as lists (stored as a hashable tuple)
    res = sim(t_final=0.5)
    again = sim(res.state[-1], t_final=0.1)
    assert again.success and res.constraint_drift.max() > 0.0
    assert sim(max_step=math.inf, t_final=0.1).success
    wind = Wind(bar=[0.0, 0.0, -0.1])  # type: ignore[arg-type]
    assert wind.bar == (0.0, 0.0, -0.1) and hash(PlantOptions(wind=wind))
    assert Noise(seed=np.int64(3)).seed == 3


def test_manifold_tolerance_is_relative_to_the_lengths() -> None:
    # 1e-8 relative (MANIFOLD_RTOL): half the digits of a float64, far above the package's own
    # rounding and drift, far below a typing mistake
    l1 = P.l1
    for rel, ok in ((5e-9, True), (2e-8, False)):
        z = tb.paper.initial_state(P)
        z[8] = l1 * (1 + rel)
        if ok:
            tb.model.check_admissible(P, "zbar0", z)
        else:
            with pytest.raises(ValueError, match="cable 1 must have its length l1"):
                tb.model.check_admissible(P, "zbar0", z)


def test_default_step_budget_grows_with_simulated_time() -> None:
    budget = Budget(None, None)
    assert budget.allowed(0.0) == DEFAULT_STEPS
    assert budget.allowed(30.0) == DEFAULT_STEPS + 30 * STEPS_PER_SECOND
    assert budget.steps_exceeded(DEFAULT_STEPS, 0.0) is None
    message = budget.steps_exceeded(DEFAULT_STEPS + 1, 0.0)
    assert message is not None and "default max_steps budget" in message
    # the paper's circle takes 36 steps per simulated second: far inside
    res = tb.simulate(P, circle(), tb.paper.initial_state(P), 2.0)
    assert res.success and res.stats["steps"] < 0.01 * budget.allowed(2.0)


@pytest.mark.slow
def test_default_step_budget_stops_a_run_whose_steps_shrink_without_end() -> None:
    # measured: 10,000 steps (about 8 s) to t = 0.4989 s, approaching the pole at 0.5 s
    res = sim(ctrl=controller_of(blow_up_at(0.5)))
    assert res.status is S.BUDGET_EXCEEDED and "default max_steps budget" in res.message
    assert res.t[-1] < 0.5 and np.all(np.isfinite(res.state))
