"""The compiled engine (DOP853 in C, ``tetherbar.sim.compiled``) against SciPy's DOP853.

Both engines take the same steps with the same formulas: they differ only in the order of the
sums inside a step (BLAS against plain loops) and in the closed loop's compiled arithmetic
(``-march=native``, fused multiply-adds), a few ulps per step. Such a perturbation travels
like a local error of the integrator, which the integrator keeps below ``rtol`` per step: the
pinned presets show a global error of at most about 540 ``rtol`` (``test_presets_unchanged``)
for local errors of up to ``rtol``, so rounding perturbations of about 1e-14 (1e-4 ``rtol``)
move a sample by at most about 5e-12. The samples are held to ``10 rtol = 1e-9`` (the issue's
goal); the measured difference on the paper's circle is about 6e-13. Accepted steps, rejected
steps and evaluations are counted identically, so they must match exactly; event times are
located to machine precision on the dense output (``events.crossing_time``), so they agree to
the samples' difference divided by the margin's slope (held to 1e-9 s).
"""

from __future__ import annotations

import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from _shared import SETUP, perturbed_zbar
from scipy.integrate import DOP853

import tetherbar as tb
from tetherbar.control.torque import TorqueController
from tetherbar.rigid import VehicleParams
from tetherbar.sim import PlantOptions
from tetherbar.sim.compiled import TOO_SMALL_STEP, Code, CompiledLoop, CompileError

P, G, REF = SETUP.params, SETUP.gains, SETUP.reference
HOVER = tb.reference.Hover((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
#: 10 rtol at the default rtol = atol = 1e-10 (module docstring).
SAMPLE_TOL = 1e-9
#: Event times: the samples' tolerance over the margins' slopes (order 1 per second here).
EVENT_TOL = 1e-9
#: The state where a run stops at a singular edge (``assert_same_within_own_error``).
LAST_SAMPLE_TOL = 1e-7


@pytest.fixture(scope="module")
def circle():
    return tb.Controller(P, G, REF, compiled=True)


def both(*args, fn=tb.simulate, **kw):
    """The same run on the SciPy engine and on the compiled one."""
    ref = fn(*args, engine="scipy", **kw)
    fast = fn(*args, engine="compiled", **kw)
    assert ref.stats["engine"] == "scipy" and fast.stats["engine"] == "compiled"
    return ref, fast


def assert_same_run(ref, fast):
    """The same steps, samples and ending, to the module's tolerances."""
    assert fast.status is ref.status, (ref.message, fast.message)
    for key in ("steps", "accepted", "rejected", "nfev"):
        assert fast.stats[key] == ref.stats[key], key
    assert fast.t.shape == ref.t.shape and fast.state.shape == ref.state.shape
    if ref.t_event is None:
        assert fast.t_event is None
        np.testing.assert_array_equal(fast.t, ref.t)
    else:
        assert fast.t_event == pytest.approx(ref.t_event, abs=EVENT_TOL)
        np.testing.assert_array_equal(fast.t[:-1], ref.t[:-1])
        assert fast.t[-1] == pytest.approx(ref.t[-1], abs=EVENT_TOL)
    np.testing.assert_allclose(fast.state, ref.state, rtol=0, atol=SAMPLE_TOL)
    np.testing.assert_allclose(fast.tensions, ref.tensions, rtol=0, atol=SAMPLE_TOL)


def assert_same_within_own_error(ref, fast, tight):
    """A run into a singular edge of the law's domain (``U_i`` grows without bound as
    ``n_i . r_i -> 0``), or with a clipped thrust (a kink in the vector field): there the
    integrator fights the edge (most attempts are rejected) and its error estimate, which
    assumes a smooth solution, decides accept or reject on differences of a few ulps, so the
    two engines may take a step more or fewer. They then agree as two runs of one integrator
    do: within the reference's own error, measured against the same run at ``rtol / 100``
    (``tight``), with a factor 2 for the two runs' errors adding up."""
    assert fast.status is ref.status is tight.status, (ref.message, fast.message)
    assert abs(fast.stats["accepted"] - ref.stats["accepted"]) <= 2 + 0.03 * ref.stats["accepted"]
    n = min(len(ref.t), len(fast.t), len(tight.t)) - 1  # the samples before the stop
    np.testing.assert_array_equal(fast.t[:n], ref.t[:n])
    own = np.abs(tight.state[:n] - ref.state[:n]).max()
    np.testing.assert_allclose(fast.state[:n], ref.state[:n], rtol=0, atol=2 * own + SAMPLE_TOL)
    # the stop itself is inside the last step, on its dense output, whose error the step's
    # estimate no longer bounds next to the edge: the reference and its rtol / 100 run differ
    # there by up to 9e-8 (test_throttle_undefined_is_the_scipy_event), hence LAST_SAMPLE_TOL
    own_last = np.abs(tight.state[-1] - ref.state[-1]).max()
    np.testing.assert_allclose(fast.state[-1], ref.state[-1], rtol=0,
                               atol=max(2 * own_last, LAST_SAMPLE_TOL))  # fmt: skip
    own_event = abs(tight.t_event - ref.t_event)
    assert fast.t_event == pytest.approx(ref.t_event, abs=2 * own_event + EVENT_TOL)


def tight_run(*args, fn=tb.simulate, **kw):
    return fn(*args, engine="scipy", rtol=1e-12, atol=1e-12, **kw)


# --- the same trajectories -------------------------------------------------------------------


def test_paper_circle_is_the_scipy_run(circle):
    ref, fast = both(P, circle, SETUP.zbar0, 4.0)
    assert ref.success and ref.stats["rejected"] >= 1  # a rejection is exercised
    assert_same_run(ref, fast)
    np.testing.assert_allclose(fast.U, ref.U, rtol=0, atol=SAMPLE_TOL * 1e2)  # 17 N scale


@pytest.mark.slow
def test_paper_circle_30_s_is_the_scipy_run(circle):
    ref, fast = both(P, circle, SETUP.zbar0, 30.0)
    assert ref.success and ref.stats["accepted"] > 1000
    assert_same_run(ref, fast)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_starts_are_the_scipy_runs(circle, seed):
    zbar0 = perturbed_zbar(P, SETUP.zbar0, np.random.default_rng(seed))
    ref, fast = both(P, circle, zbar0, 2.0)
    if ref.success:
        assert_same_run(ref, fast)
    else:  # most of these starts turn a thrust normal to its cable within 0.5 s
        assert ref.status is tb.Status.THROTTLE_UNDEFINED
        assert_same_within_own_error(ref, fast, tight_run(P, circle, zbar0, 2.0))


def test_max_step_is_honoured_as_scipy_does(circle):
    ref, fast = both(P, circle, SETUP.zbar0, 1.0, max_step=0.01)
    assert ref.stats["accepted"] >= 100  # every step is the largest allowed
    assert_same_run(ref, fast)


VDP_LOOP = """
import casadi as ca
from tetherbar.sim.compiled import CompiledLoop
t, y = ca.SX.sym("t"), ca.SX.sym("y", 2)
rhs = ca.Function("vdp_cache_rhs", [t, y], [ca.vertcat(y[1], 5 * (1 - y[0] ** 2) * y[1] - y[0])])
loop = CompiledLoop(rhs, ca.Function("vdp_cache_monitor", [t, y], [ca.DM([1.0])]))
"""


def test_a_truncated_library_in_the_cache_is_built_again(tmp_path):
    # another process built the library; a crash or a full disk truncated it afterwards (in a
    # process that has it loaded, truncating it would break its mapping: hence the subprocess)
    env = {**os.environ, "TETHERBAR_CACHE": str(tmp_path)}
    subprocess.run([sys.executable, "-c", VDP_LOOP], check=True, env=env, timeout=120)
    (lib,) = tmp_path.glob("dop853_vdp_cache_rhs_*.so")
    lib.write_bytes(lib.read_bytes()[:100])
    code = VDP_LOOP + (
        "run = loop.start(ca.DM([2.0, 0.0]).full().ravel(), 1.0, [0.0, 1.0], rtol=1e-8, "
        "atol=1e-8, max_step=1e9, max_steps=None, default_steps=10**6, steps_per_second=0.0)\n"
        "assert run.init() == 0 and run.advance() == 1 and run.next_sample == 2\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
    assert lib.stat().st_size > 100  # compiled again and renamed into place, not loaded


def test_the_default_is_the_compiled_engine(circle):
    res = tb.simulate(P, circle, SETUP.zbar0, 0.5)
    assert res.stats["engine"] == "compiled"
    slow = tb.simulate(P, tb.Controller(P, G, REF), SETUP.zbar0, 0.5)
    assert slow.stats["engine"] == "scipy"  # compiled=False: the SciPy path, silently
    rk45 = tb.simulate(P, circle, SETUP.zbar0, 0.5, method="RK45")
    assert rk45.stats["engine"] == "scipy"
    paper = tb.Controller(P, G, REF, mode="paper", compiled=True)
    assert tb.simulate(P, paper, SETUP.zbar0, 0.1).stats["engine"] == "python"  # Euler steps
    hybrid = tb.simulate(P, circle, SETUP.zbar0, 0.1, plant=PlantOptions(slack="hybrid"))
    assert hybrid.stats["engine"] == "scipy"


def test_fully_actuated_cable_slack_is_the_scipy_event():
    # cable 1 starts 80 deg from vertical, swinging down at 6 rad/s: its tension reaches zero
    a = np.radians(80)
    n1 = [np.sin(a), 0, np.cos(a)]
    z0 = tb.transforms.admissible_state(P, [0, 0, 0], [1, 0, 0], n1, [0, 0, 1], omega1=[0, 6, 0])
    ctrl = tb.Controller(P, G, HOVER, compiled=True)
    ref, fast = both(P, ctrl, z0, 2.0, fn=tb.simulate_fully_actuated)
    assert ref.status is tb.Status.CABLE_SLACK and 0.0 < ref.t_event < 0.5
    assert_same_run(ref, fast)
    assert fast.message.split(" (")[0] == ref.message.split(" (")[0]


def test_throttle_undefined_is_the_scipy_event():
    # vehicle 1 thrusts 88 deg away from its cable and turns slowly (k_r = 0.5)
    a = np.radians(88)
    zbar0 = tb.paper.initial_state(P)
    zbar0[24:27] = [np.sin(a), 0, np.cos(a)]
    ctrl = tb.Controller(P, G.replace(k_r=0.5), HOVER, compiled=True)
    ref, fast = both(P, ctrl, zbar0, 2.0)
    assert ref.status is tb.Status.THROTTLE_UNDEFINED
    assert_same_within_own_error(ref, fast, tight_run(P, ctrl, zbar0, 2.0))


def test_realistic_plant_thrust_limit_is_the_scipy_event(circle):
    # held at 16 N, vehicle 2 sags and turns until its thrust is normal to its cable (1.91 s)
    options = PlantOptions(thrust_max=16.0)
    ref, fast = both(P, circle, SETUP.zbar0, 2.5, plant=options)
    assert ref.status is tb.Status.THROTTLE_UNDEFINED and 1.0 < ref.t_event < 2.5
    assert_same_within_own_error(ref, fast, tight_run(P, circle, SETUP.zbar0, 2.5, plant=options))
    assert "Thrust saturated" in fast.message


def test_realistic_plant_lags_are_the_scipy_run(circle):
    options = PlantOptions(tau_att=0.02, tau_thrust=0.05)
    ref, fast = both(P, circle, SETUP.zbar0, 1.0, plant=options)
    assert ref.success
    assert_same_run(ref, fast)


def test_non_finite_reference_is_the_scipy_status():
    ref_nan = tb.reference.PoseReference(
        position=lambda t: [0.0 * t, 0.0 * t, ca.if_else(t < 0.5, 0.0, np.nan)],
        direction=lambda t: [1.0 + 0.0 * t, 0.0 * t, 0.0 * t],
        check_times=[0.0],
    )
    ctrl = tb.Controller(P, G, ref_nan, compiled=True)
    ref, fast = both(P, ctrl, tb.paper.initial_state(P), 1.0)
    assert ref.status is fast.status is tb.Status.NON_FINITE
    # both crawl up to t = 0.5 s with ever shorter steps until no step is longer than ten
    # spacings of t: how many that takes depends on the last bits of t, not on the solution
    assert fast.message == ref.message and fast.t_event == ref.t_event == 0.5
    np.testing.assert_array_equal(fast.t, ref.t)
    np.testing.assert_allclose(fast.state, ref.state, rtol=0, atol=SAMPLE_TOL)
    assert "the reference 'custom': p*(t)" in fast.message
    assert np.all(np.isfinite(fast.state))


def test_step_budget_is_the_scipy_status(circle):
    ref, fast = both(P, circle, SETUP.zbar0, 2.0, max_steps=30)
    assert ref.status is fast.status is tb.Status.BUDGET_EXCEEDED
    assert fast.stats["steps"] == ref.stats["steps"] == 31
    # it stops at the end of the 31st step: the step ends agree to the step sizes' rounding
    # (see test_c_dop853_steps_as_scipy_does: 1e-6 relative at most)
    assert fast.t_event == pytest.approx(ref.t_event, rel=1e-6)
    n = len(ref.t) - 1
    np.testing.assert_array_equal(fast.t[:n], ref.t[:n])
    np.testing.assert_allclose(fast.state[:n], ref.state[:n], rtol=0, atol=SAMPLE_TOL)
    assert fast.message.split(" s: ")[1] == ref.message.split(" s: ")[1]


def test_wall_time_budget_stops_the_compiled_run(circle):
    fast = tb.simulate(P, circle, SETUP.zbar0, 30.0, max_wall_time=1e-9, engine="compiled")
    assert fast.status is tb.Status.BUDGET_EXCEEDED and "max_wall_time" in fast.message
    # it stops at the first chunk (500 steps or 0.5 s simulated), keeping what it computed
    assert 0.0 < fast.t_event <= 0.6 and fast.t[-1] == fast.t_event


def test_progress_is_called_and_resuming_keeps_the_steps(circle):
    calls: list[float] = []
    plain = tb.simulate(P, circle, SETUP.zbar0, 3.0, engine="compiled")
    watched = tb.simulate(P, circle, SETUP.zbar0, 3.0, engine="compiled", progress=calls.append)
    assert len(calls) >= 6 and calls == sorted(calls) and calls[-1] == 3.0
    assert all(b - a <= 0.6 for a, b in zip(calls, calls[1:], strict=False))
    # returning to Python every chunk changes nothing: the very same steps and samples
    np.testing.assert_array_equal(watched.state, plain.state)
    timing = {"integration_s"}
    assert {k: v for k, v in watched.stats.items() if k not in timing} == {
        k: v for k, v in plain.stats.items() if k not in timing
    }


# --- where the compiled engine does not apply --------------------------------------------------

PY_CTRL = tb.Controller(P, G, HOVER)


class Python:
    """A controller of the VehicleController protocol (called from Python)."""

    def vehicle_command(self, t, zbar):
        return PY_CTRL.vehicle_command(t, zbar)


#: (what, controller, extra arguments, the words the message must contain); each case raises
#: ValueError naming ``engine``.
REFUSED = [
    ("compiled=False", lambda: PY_CTRL, {}, "compiled=False"),
    ("a Python controller", Python, {}, "Python"),
    ("RK45", lambda: tb.Controller(P, G, HOVER, compiled=True), {"method": "RK45"}, "DOP853"),
    ("paper mode", lambda: tb.Controller(P, G, HOVER, mode="paper", compiled=True), {},
     "Euler"),
    ("sampled-data", lambda: tb.Controller(P, G, HOVER, compiled=True),
     {"plant": PlantOptions(control_rate=100.0)}, "control_rate"),
    ("hybrid", lambda: tb.Controller(P, G, HOVER, compiled=True),
     {"plant": PlantOptions(slack="hybrid")}, "hybrid"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "make", "extra", "words"), REFUSED, ids=[c[0] for c in REFUSED])
def test_engine_compiled_is_refused_where_it_does_not_apply(what, make, extra, words, capsys):
    with pytest.raises(ValueError, match="engine") as info:
        tb.simulate(P, make(), tb.paper.initial_state(P), 0.1, engine="compiled", **extra)
    assert words in str(info.value) and "engine='scipy'" in str(info.value)
    assert "Traceback" not in capsys.readouterr().err


def test_engine_compiled_is_refused_for_interpreted_or_sampled_rigid_laws():
    from tetherbar.control.rate_loop import RateLoopController

    tc = TorqueController(P, VehicleParams.for_system(P), G, REF)
    x0 = tc.equilibrium(0.0)
    with pytest.raises(ValueError, match="engine = 'compiled'.*compiled=False"):
        tb.simulate(P, tc, x0, 0.1, engine="compiled")
    step4 = tb.Controller(P, G, REF, compiled=True)
    sampled = RateLoopController(step4, VehicleParams.for_system(P), 50.0, rate_hz=500.0)
    with pytest.raises(ValueError, match="engine = 'compiled'.*rate_hz = 500 Hz"):
        tb.simulate(P, sampled, x0, 0.1, engine="compiled")


# --- the rigid vehicles ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rigid():
    scenario = tb.config.load_scenario("paper-circle-rigid", [])
    law = scenario.controller(compiled=True)
    return scenario, law, scenario.initial_state(law)


def test_rigid_vehicles_are_the_scipy_run(rigid):
    scenario, law, x0 = rigid
    ref, fast = both(scenario.params, law, x0, 3.0)
    assert ref.success
    assert_same_run(ref, fast)
    np.testing.assert_allclose(fast.rigid_state, ref.rigid_state, rtol=0, atol=SAMPLE_TOL)
    # tau_i = J_i (...): its sensitivity to the state is about k_w J_i ~ 1 N m per unit
    np.testing.assert_allclose(fast.torques, ref.torques, rtol=0, atol=SAMPLE_TOL)


def test_rotor_plant_is_the_scipy_run_within_its_own_error(rigid):
    """The allocation clips rotor speeds (a kink in the vector field): the two engines may
    take a step more or fewer there, and agree within the reference's own error."""
    scenario, law, x0 = rigid
    plant = scenario.rotor_options()
    ref, fast = both(scenario.params, law, x0, 3.0, plant=plant)
    tight = tight_run(scenario.params, law, x0, 3.0, plant=plant)
    assert ref.success and fast.success
    assert abs(fast.stats["accepted"] - ref.stats["accepted"]) <= 2 + 0.03 * ref.stats["accepted"]
    own = np.abs(tight.rigid_state - ref.rigid_state).max()
    np.testing.assert_allclose(fast.rigid_state, ref.rigid_state, rtol=0, atol=2 * own + SAMPLE_TOL)


def test_rotor_plant_honours_method(rigid):
    scenario, law, x0 = rigid
    res = tb.simulate(scenario.params, law, x0, 0.2, plant=scenario.rotor_options(), method="RK45")
    assert res.stats["method"] == "RK45" and res.stats["engine"] == "scipy"


@pytest.mark.parametrize("value", ["fast", 1, "SCIPY"])
def test_a_bad_engine_is_named(circle, value):
    with pytest.raises(ValueError, match=r"engine must be one of 'compiled', 'scipy' or None"):
        tb.simulate(P, circle, SETUP.zbar0, 0.1, engine=value)


def test_without_a_compiler_the_default_falls_back_and_compiled_raises(monkeypatch):
    def no_compiler(rhs, monitor):
        raise CompileError("the compiled engine is not available here: no C compiler")

    monkeypatch.setattr(sys.modules["tetherbar.sim.compiled"], "CompiledLoop", no_compiler)
    # the loops compiled by earlier tests, kept per structure, are not this process's any more
    monkeypatch.setattr(sys.modules["tetherbar.sim.compiled"], "_BY_STRUCTURE", {})
    ctrl = tb.Controller(P, G, HOVER, compiled=True)
    res = tb.simulate(P, ctrl, tb.paper.initial_state(P), 0.2)
    assert res.success and res.stats["engine"] == "scipy"
    with pytest.raises(RuntimeError, match="engine = 'compiled': .*no C compiler"):
        tb.simulate(P, ctrl, tb.paper.initial_state(P), 0.2, engine="compiled")


# --- the C DOP853 step by step against scipy.integrate.DOP853 ---------------------------------


def van_der_pol():
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 2)
    mu = 5.0
    rhs = ca.vertcat(y[1], mu * (1 - y[0] ** 2) * y[1] - y[0])
    return rhs, t, y, np.array([2.0, 0.0]), 12.0


def arenstorf():
    """The Arenstorf orbit (Hairer, Norsett and Wanner, Sec. II.0), one period."""
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 4)
    mu = 0.012277471
    m = 1 - mu
    d1 = ((y[0] + mu) ** 2 + y[1] ** 2) ** 1.5
    d2 = ((y[0] - m) ** 2 + y[1] ** 2) ** 1.5
    rhs = ca.vertcat(
        y[2], y[3],
        y[0] + 2 * y[3] - m * (y[0] + mu) / d1 - mu * (y[0] - m) / d2,
        y[1] - 2 * y[2] - m * y[1] / d1 - mu * y[1] / d2,
    )  # fmt: skip
    y0 = np.array([0.994, 0.0, 0.0, -2.00158510637908252240537862224])
    return rhs, t, y, y0, 17.0652165601579625588917206249


@pytest.mark.parametrize("problem", [van_der_pol, arenstorf])
@pytest.mark.parametrize("rtol", [1e-6, 1e-10])
def test_c_dop853_steps_as_scipy_does(problem, rtol):
    """The same accepted steps, the same rejections, the same evaluations, the same dense
    output as ``scipy.integrate.DOP853``, step by step.

    Not to the last bit: the error estimate is a sum of 13 stage terms that cancel down to
    about ``rtol`` of the state, so it holds only about ``log10(rtol / eps)`` digits (6 at
    ``rtol = 1e-10``) and another summation order than BLAS's moves it in the 6th digit; the
    next step size moves by 1/8 of that (``err ** (-1/8)``), and the step ends by the sum of
    those (measured: at most 2e-6 per step size, 8e-8 in ``t``). The states and the dense
    output then agree to the integrator's own local error: within ``10 rtol`` of SciPy's
    dense output at the same times (measured: at most 1.6 ``rtol``, on the Arenstorf orbit,
    whose close approaches to the moon amplify any difference).
    """
    expr, t, y, y0, t_final = problem()
    rhs = ca.Function("ode_rhs", [t, y], [expr])
    monitor = ca.Function("ode_monitor", [t, y], [ca.DM([1.0])])  # never at an edge
    loop = CompiledLoop(rhs, monitor)
    grid = np.linspace(0.0, t_final, 97)  # samples inside steps: the dense output is used
    atol = rtol
    run = loop.start(y0, t_final, grid, rtol=rtol, atol=atol, max_step=np.inf, max_steps=None,
                     default_steps=10**6, steps_per_second=0.0)  # fmt: skip
    assert run.init() == Code.STARTED

    def fun(tt, yy):
        return np.asarray(rhs(tt, yy)).ravel()

    ref = DOP853(fun, 0.0, y0, t_final, rtol=rtol, atol=atol)
    assert run.counts()["nfev"] == ref.nfev == 2
    k, rejected, steps, ref_dense = 1, 0, 0, 0
    while ref.status == "running":
        nfev = ref.nfev
        ref.step()
        steps += 1
        rejected += (ref.nfev - nfev) // 12 - 1  # 12 evaluations per attempt
        code = run.advance(chunk_steps=1)
        counts = run.counts()
        assert code == (Code.DONE if ref.status == "finished" else Code.CHUNK)
        assert counts["steps"] == steps and counts["rejected"] == rejected
        assert counts["nfev"] - 3 * counts["dense"] == ref.nfev - 3 * ref_dense
        assert run.t == pytest.approx(ref.t, rel=1e-6, abs=0)
        dense = ref.dense_output()
        ref_dense += 1
        np.testing.assert_allclose(run.y, dense(run.t), rtol=0, atol=10 * rtol)
        while k < run.next_sample:
            np.testing.assert_allclose(run.samples[k], dense(grid[k]), rtol=0, atol=10 * rtol)
            k += 1
    assert run.t == ref.t == t_final
    assert rejected > 0 and k == len(grid)


def blow_up_loop():
    """``y' = y^2``, ``y(0) = 1``: ``y = 1 / (1 - t)`` ceases to exist at ``t = 1``."""
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 1)
    rhs = ca.Function("blowup_rhs", [t, y], [y**2])
    return CompiledLoop(rhs, ca.Function("blowup_monitor", [t, y], [ca.DM([1.0])]))


def test_c_dop853_fails_where_scipy_does():
    run = blow_up_loop().start(np.array([1.0]), 2.0, np.array([0.0, 2.0]), rtol=1e-8, atol=1e-8,
                               max_step=np.inf, max_steps=None, default_steps=10**7,
                               steps_per_second=0.0)  # fmt: skip
    assert run.init() == Code.STARTED
    assert run.advance() == Code.SMALL  # no step longer than ten spacings of t is accurate
    ref = DOP853(lambda t, y: y**2, 0.0, np.array([1.0]), 2.0, rtol=1e-8, atol=1e-8)
    steps = 0
    while ref.status == "running":
        message = ref.step()
        steps += 1
    assert ref.status == "failed" and message == TOO_SMALL_STEP
    assert run.counts()["steps"] == steps and run.t == pytest.approx(ref.t, rel=1e-12)
    assert run.counts()["nfev"] == ref.nfev


def test_c_dop853_refuses_a_non_finite_start():
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 1)
    loop = CompiledLoop(ca.Function("pole_rhs", [t, y], [y / t]),
                        ca.Function("pole_monitor", [t, y], [ca.DM([1.0])]))  # fmt: skip
    run = loop.start(np.array([1.0]), 1.0, np.array([0.0, 1.0]), rtol=1e-8, atol=1e-8,
                     max_step=np.inf, max_steps=None, default_steps=10,
                     steps_per_second=0.0)  # fmt: skip
    assert run.init() == Code.F0_BAD


def test_compiled_loop_checks_its_functions():
    t, y = ca.SX.sym("t"), ca.SX.sym("y", 2)
    rhs = ca.Function("check_rhs", [t, y], [y])
    with pytest.raises(ValueError, match="monitor must return 1 to 10 margins"):
        CompiledLoop(rhs, ca.Function("check_monitor", [t, y], [ca.DM.ones(11)]))
    with pytest.raises(ValueError, match="rhs must be a CasADi Function of"):
        CompiledLoop(ca.Function("check_bad", [y], [y]), rhs)


# --- the presets ------------------------------------------------------------------------------

#: The presets flown by DOP853 (paper-fig4 is paper mode's Euler scheme, paper-circle-rate-loop
#: a sampled rate loop: both step in Python), each over its first 2 s.
DOP853_PRESETS = ["figure-eight", "hover-step", "paper-circle", "paper-circle-rigid",
                  "point-to-point"]  # fmt: skip


def _preset_run(name, engine):
    s = tb.config.load_scenario(name, ["compiled=true"])
    law = s.controller()
    x0 = s.initial_state(law)
    opts = {k: v for k, v in s.simulate_options().items() if k in ("rtol", "atol", "sample_dt")}
    plant = s.rotor_options() if s.rigid else s.plant_options()
    return tb.simulate(s.params, law, x0, 2.0, plant=plant, engine=engine, **opts), law, x0, s


@pytest.mark.parametrize("name", DOP853_PRESETS)
def test_presets_are_the_scipy_runs(name):
    fast, law, x0, s = _preset_run(name, None)
    ref, *_ = _preset_run(name, "scipy")
    assert fast.stats["engine"] == "compiled" and ref.stats["engine"] == "scipy"
    if s.rigid and s.rotor_options() is not None:
        # the rotors' clipping (a kink): within the reference's own error, as above
        tight = tb.simulate(s.params, law, x0, 2.0, plant=s.rotor_options(), engine="scipy",
                            rtol=ref.stats["rtol"] / 100, atol=ref.stats["atol"] / 100)  # fmt: skip
        assert fast.status is ref.status is tight.status
        own = np.abs(tight.state - ref.state).max()
        np.testing.assert_allclose(fast.state, ref.state, rtol=0, atol=2 * own + SAMPLE_TOL)
    else:
        assert_same_run(ref, fast)
