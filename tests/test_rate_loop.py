"""Step 4's (U_i, omega_ri) behind a body-rate loop on rigid vehicles (the usual deployment):
proportional or PID, continuous or sampled with a zero-order hold, flown by tb.simulate's rigid
plant on the ideal torques or on the rotors."""

from __future__ import annotations

import numpy as np
import pytest

import tetherbar as tb
from tetherbar import rigid
from tetherbar.config import load_scenario
from tetherbar.control import RateLoopController
from tetherbar.rigid import VehicleParams
from tetherbar.sim import rigid as rigid_sim
from tetherbar.sim.rotors import RotorOptions
from tetherbar.state import XR, pair

SETUP = tb.paper.setup("exact")
P, G, REF = SETUP.params, SETUP.gains, SETUP.reference
VEH = VehicleParams.for_system(P)
STEP4 = tb.Controller(P, G, REF, mode="exact")
X0 = rigid.rigid_state(SETUP.zbar0)


@pytest.fixture(scope="module")
def step4_run():
    return tb.simulate(P, STEP4, SETUP.zbar0, 5.0)


def test_the_law_is_the_rate_loop_at_a_state():
    """tau_i = J_i k (R_i^T omega_ri - Omega_i) + Omega_i x J_i Omega_i, U = step 4's."""
    rl = RateLoopController(STEP4, VEH, rate_gain=7.0)
    x = rigid.rigid_state(SETUP.zbar0, [0.4, -0.2], Omega=[[0.3, -0.1, 0.2], [-0.5, 0.4, 0.1]])
    U, tau = rl.torque_command(0.3, x)
    U4, w4 = STEP4.vehicle_command(0.3, rigid.zbar_of(x))
    np.testing.assert_allclose(U, U4, rtol=1e-12)
    R = rigid.rotations(x)
    for i in range(2):
        J, Om = VEH.J_array(i), x[XR.Omega[i]]
        cmd = R[i].T @ pair(np.asarray(w4).ravel())[i]
        assert abs(cmd[2]) < 1e-12  # zero yaw-rate command: omega_ri is normal to r_i
        expected = 7.0 * J @ (cmd - Om) + np.cross(Om, J @ Om)
        np.testing.assert_allclose(tau[i], expected, rtol=1e-12, atol=1e-14)


def test_high_gain_tracks_like_step4(step4_run):
    """At k_rate = 100 1/s the loop follows step 4's rate command closely: SUCCESS on the
    paper's circle, the bar pose within 1e-3 of step 4 on point-mass vehicles after 5 s."""
    res = tb.simulate(P, RateLoopController(STEP4, VEH, rate_gain=100.0), X0, 5.0)
    assert res.status is tb.Status.SUCCESS, res.message
    assert res.rigid_state.shape == (len(res.t), 48) and res.V.shape[1] == 4
    e5, e4 = np.linalg.norm(res.e_p[-1]), np.linalg.norm(step4_run.e_p[-1])
    assert e5 < 0.25 * np.linalg.norm(res.e_p[0])
    assert abs(e5 - e4) < 1e-3, (e5, e4)
    assert np.abs(res.state[-1] - step4_run.state[-1]).max() < 1e-2
    assert res.tensions.min() > 0.0


def test_low_gain_leaves_the_domain():
    """At k_rate = 2 1/s the thrust axes lag too far behind: the run leaves step 4's domain
    before 5 s and keeps its trajectory."""
    res = tb.simulate(P, RateLoopController(STEP4, VEH, rate_gain=2.0), X0, 5.0)
    assert res.status is not tb.Status.SUCCESS
    assert res.t[-1] < 5.0 and len(res.t) > 10
    assert res.rigid_state.shape == (len(res.t), 48) and np.isfinite(res.rigid_state).all()


def _error(rl, t, x):
    """The body-rate errors e_i = R_i^T omega_ri - Omega_i (6,) at (t, x)."""
    _, w4 = STEP4.vehicle_command(t, rigid.zbar_of(x))
    R = rigid.rotations(x)
    w = pair(np.asarray(w4).ravel())
    return np.concatenate([R[i].T @ w[i] - x[XR.Omega[i]] for i in range(2)])


def _torque(feedback, x):
    """J_i feedback_i + Omega_i x J_i Omega_i (2, 3)."""
    out = []
    for i in range(2):
        J, Om = VEH.J_array(i), x[XR.Omega[i]]
        out.append(J @ feedback[3 * i : 3 * i + 3] + np.cross(Om, J @ Om))
    return np.array(out)


X_OFF = rigid.rigid_state(SETUP.zbar0, [0.4, -0.2], Omega=[[0.3, -0.1, 0.2], [-0.5, 0.4, 0.1]])


def test_pid_law_and_its_memory_at_a_state():
    """Sampled: I[k] = I[k-1] + e[k]/f, the derivative (e[k] - e[k-1]) f, memory out (I[k], e[k]);
    the first sample's memory (I = 0, e[-1] = e[0]) gives no derivative kick. Continuous: the
    integral I is a state with I' = e."""
    kp, ki, kd, f = 30.0, 200.0, 0.8, 250.0
    rl = RateLoopController(STEP4, VEH, kp, integral_gain=ki, derivative_gain=kd, rate_hz=f)
    assert rl.memory_size == 12
    e = _error(rl, 0.3, X_OFF)
    I_prev, e_prev = np.linspace(-0.2, 0.3, 6), e + np.linspace(0.1, -0.1, 6)
    U, tau, _, _, m_out = rl.graphs.law(0.3, X_OFF, np.concatenate([I_prev, e_prev]))
    I_new = I_prev + e / f
    want = _torque(kp * e + ki * I_new + kd * f * (e - e_prev), X_OFF)
    np.testing.assert_allclose(np.asarray(tau).reshape(2, 3), want, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(np.asarray(m_out).ravel(), np.concatenate([I_new, e]), rtol=1e-12)
    m0 = np.asarray(rl.graphs.memory0(0.3, X_OFF)).ravel()
    np.testing.assert_allclose(m0, np.concatenate([np.zeros(6), e]), rtol=1e-12)
    _, tau0 = rl.torque_command(0.3, X_OFF)
    np.testing.assert_allclose(tau0, _torque(kp * e + ki * e / f, X_OFF), rtol=1e-12, atol=1e-13)
    cont = RateLoopController(STEP4, VEH, kp, integral_gain=ki)
    assert cont.memory_size == 6
    _, tau_c, _, _, I_dot = cont.graphs.law(0.3, X_OFF, I_prev)
    want_c = _torque(kp * e + ki * I_prev, X_OFF)
    np.testing.assert_allclose(np.asarray(tau_c).reshape(2, 3), want_c, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(np.asarray(I_dot).ravel(), e, rtol=1e-12)
    assert RateLoopController(STEP4, VEH, kp, rate_hz=f).memory_size == 0


def test_sampled_loop_holds_the_law_at_each_sample():
    """A proportional loop at 100 Hz: each recorded torque is the law at the recorded state (the
    command is computed at the sample and held); the samples are the control instants on the
    sample_dt grid."""
    rl = RateLoopController(STEP4, VEH, 40.0, rate_hz=100.0)
    res = tb.simulate(P, rl, X0, 0.5, sample_dt=0.03)
    assert res.status is tb.Status.SUCCESS, res.message
    np.testing.assert_allclose(res.t, [*np.arange(17) * 0.03, 0.5], atol=1e-12)
    assert res.stats["method"] == "zoh-rk4" and res.stats["rate_hz"] == 100.0
    for k in (1, 7, len(res.t) - 1):
        _, tau = rl.torque_command(res.t[k], res.rigid_state[k])
        np.testing.assert_allclose(res.torques[k], tau, rtol=1e-12, atol=1e-13)


def test_sampled_hold_is_integrated_accurately(monkeypatch):
    """The plant under each held command is integrated by RK4 substeps of at most HOLD_SUBSTEP
    (2 per period at 500 Hz): halving them moves the state after 2 s by less than 1e-8 (measured:
    3e-11 on the rigid plant, 7.5e-9 on the rotors, whose motor lag is the fastest mode), and
    halving again 16 times less (fourth order)."""
    base = rigid_sim.HOLD_SUBSTEP
    for plant in (None, RotorOptions.for_system(P)):
        ends, substeps = [], []
        for substep in (base, base / 2, base / 4):
            monkeypatch.setattr(rigid_sim, "HOLD_SUBSTEP", substep)
            rl = RateLoopController(STEP4, VEH, 40.0, derivative_gain=0.5, rate_hz=500.0)
            res = tb.simulate(P, rl, X0, 2.0, plant=plant)
            assert res.status is tb.Status.SUCCESS, res.message
            ends.append(res.rigid_state[-1])
            substeps.append(res.stats["substeps"])
        assert substeps == [2, 4, 8]
        gaps = [np.abs(ends[0] - ends[1]).max(), np.abs(ends[1] - ends[2]).max()]
        assert gaps[0] < 1e-8 and 8.0 < gaps[0] / gaps[1] < 32.0, gaps


def test_sampled_loop_tends_to_the_continuous_one():
    """The hold's error falls with the period: after 2 s the bar's pose is 10 times closer to
    the continuous loop's at 2 kHz than at 200 Hz (first order in the period)."""
    cont = tb.simulate(P, RateLoopController(STEP4, VEH, 40.0), X0, 2.0)
    gaps = []
    for rate in (200.0, 2000.0):
        res = tb.simulate(P, RateLoopController(STEP4, VEH, 40.0, rate_hz=rate), X0, 2.0)
        assert res.status is tb.Status.SUCCESS, res.message
        gaps.append(np.abs(res.state[-1] - cont.state[-1]).max())
    assert 5.0 < gaps[0] / gaps[1] < 20.0, gaps


@pytest.fixture(scope="module")
def rotor_start():
    """The paper-circle-rigid preset's start (the desired rates of step 5) and its rotors."""
    scenario = load_scenario("paper-circle-rigid")
    return scenario.initial_state(), scenario.rotor_options()


def test_on_the_rotors_the_derivative_term_is_needed(rotor_start):
    """On the rotor plant (40-ms motor lag) a proportional loop at 500 Hz oscillates and leaves
    the domain within 2 s, as measured; with a derivative term (k_D = 0.5) it flies, SUCCESS over
    3 s with no rotor saturation after the first second."""
    x0, rotors = rotor_start
    p_only = tb.simulate(P, RateLoopController(STEP4, VEH, 50.0, rate_hz=500.0), x0, 3.0,
                         plant=rotors)  # fmt: skip
    assert p_only.status is tb.Status.THROTTLE_UNDEFINED and p_only.t[-1] < 2.0
    assert p_only.stats["rotor_saturated_fraction"] > 0.3
    pd = RateLoopController(STEP4, VEH, 50.0, derivative_gain=0.5, rate_hz=500.0)
    res = tb.simulate(P, pd, x0, 3.0, plant=rotors)
    assert res.status is tb.Status.SUCCESS, res.message
    assert res.rotor_speeds.shape == (len(res.t), 2, 4)
    assert res.stats["rotor_saturated_fraction"] < 0.05
    assert res.tensions.min() > 1.0


#: The paper-circle-rate-loop preset's loop.
PID = {"rate_gain": 50.0, "integral_gain": 100.0, "derivative_gain": 0.5, "rate_hz": 500.0}


def test_on_the_rotors_the_integral_needs_gain(rotor_start):
    """With the preset's integral (100 1/s^2) the loop needs k_rate >= 20 1/s on the rotors, as
    measured over 30 s (examples/compare_rate_loop.py): at 10 1/s it leaves the domain before
    2 s, at 20 1/s it flies (3 s here)."""
    x0, rotors = rotor_start
    low = tb.simulate(P, RateLoopController(STEP4, VEH, **{**PID, "rate_gain": 10.0}), x0, 2.0,
                      plant=rotors)  # fmt: skip
    assert low.status is tb.Status.THROTTLE_UNDEFINED and low.t[-1] < 2.0
    ok = tb.simulate(P, RateLoopController(STEP4, VEH, **{**PID, "rate_gain": 20.0}), x0, 3.0,
                     plant=rotors)  # fmt: skip
    assert ok.status is tb.Status.SUCCESS, ok.message


@pytest.mark.slow
@pytest.mark.parametrize(
    ("change", "ok"),
    [({"rate_gain": 20.0}, True), ({"rate_gain": 10.0}, False), ({"rate_hz": 200.0}, True),
     ({"rate_hz": 100.0}, False), ({"integral_gain": 0.0, "rate_gain": 5.0}, True)],
)  # fmt: skip
def test_pid_on_the_rotors_where_it_breaks(rotor_start, change, ok):
    """The preset's PID on the rotors over the paper's 30 s, as measured (docs/rigid-vehicles.md):
    SUCCESS from k_rate = 20 1/s and from 200 Hz, out of the domain at 10 1/s and at 100 Hz;
    without the integral (PD) it flies down to 5 1/s, with the lag error about 5e-3 m s/k_rate;
    with it about 2e-5 m."""
    x0, rotors = rotor_start
    res = tb.simulate(P, RateLoopController(STEP4, VEH, **{**PID, **change}), x0, SETUP.t_final,
                      plant=rotors)  # fmt: skip
    assert (res.status is tb.Status.SUCCESS) is ok, res.message
    if ok:
        e = np.linalg.norm(res.e_p[res.t >= 20.0], axis=1)
        rms = np.sqrt(np.mean(e**2))
        bound = 6e-3 / change["rate_gain"] if change.get("integral_gain") == 0.0 else 3e-5
        assert rms < bound, rms


def test_continuous_integral_is_integrated_with_the_plant():
    """A continuous PI loop carries I (6) after x in the integrator's state: the run converges
    like the proportional loop over the first seconds, and differs from it."""
    p = tb.simulate(P, RateLoopController(STEP4, VEH, 40.0), X0, 2.0)
    pi = tb.simulate(P, RateLoopController(STEP4, VEH, 40.0, integral_gain=400.0), X0, 2.0)
    assert pi.status is tb.Status.SUCCESS, pi.message
    assert pi.rigid_state.shape == (len(pi.t), 48)
    gap = np.abs(pi.state[-1] - p.state[-1]).max()
    assert 1e-8 < gap < 1e-2, gap


BAD = [
    # (arguments, exception, the argument its message must contain)
    ({"controller": "step4"}, TypeError, "controller"),
    ({"vehicles": None}, TypeError, "vehicles"),
    ({"rate_gain": 0.0}, ValueError, "rate_gain"),
    ({"rate_gain": float("inf")}, ValueError, "rate_gain"),
    ({"rate_gain": "fast"}, TypeError, "rate_gain"),
    ({"integral_gain": -1.0}, ValueError, "integral_gain"),
    ({"integral_gain": float("nan")}, ValueError, "integral_gain"),
    ({"derivative_gain": -0.5, "rate_hz": 500.0}, ValueError, "derivative_gain"),
    ({"derivative_gain": 1.0}, ValueError, "derivative_gain"),
    ({"rate_hz": 0.0}, ValueError, "rate_hz"),
    ({"rate_hz": -500.0}, ValueError, "rate_hz"),
    ({"rate_hz": float("inf")}, ValueError, "rate_hz"),
    ({"rate_hz": 1e9}, ValueError, "rate_hz"),
    ({"rate_hz": "500"}, TypeError, "rate_hz"),
]


@pytest.mark.parametrize(("case", "exc", "name"), BAD)
def test_bad_arguments(case, exc, name):
    args = {"controller": STEP4, "vehicles": VEH, "rate_gain": 50.0, **case}
    with pytest.raises(exc) as info:
        RateLoopController(**args)
    assert name in str(info.value)


BAD_RUNS = [
    # (simulate's keyword arguments, exception, what its message must contain)
    ({"method": "RK45"}, ValueError, "method"),
    ({"t_final": 0.001}, ValueError, "rate_hz"),
    ({"max_steps": 10}, ValueError, "max_steps"),
]


@pytest.mark.parametrize(("case", "exc", "name"), BAD_RUNS)
def test_bad_sampled_runs_are_refused(case, exc, name):
    """A sampled loop refuses, before it runs, what its hold cannot honour."""
    rl = RateLoopController(STEP4, VEH, 50.0, rate_hz=100.0)
    kwargs = {"t_final": 1.0, **case}
    with pytest.raises(exc) as info:
        tb.simulate(P, rl, X0, kwargs.pop("t_final"), **kwargs)
    assert name in str(info.value)


def test_rotor_plant_refuses_a_step4_controller():
    with pytest.raises(ValueError, match="RateLoopController"):
        tb.simulate(P, STEP4, SETUP.zbar0, 1.0, plant=RotorOptions.for_system(P))


@pytest.mark.slow
@pytest.mark.parametrize(("gain", "ok"), [(50.0, True), (10.0, True), (5.0, False), (3.0, False)])
def test_gain_where_it_breaks(gain, ok):
    """Measured on the paper's circle over 30 s: SUCCESS at 10 1/s and above, with a residual
    position error that falls like 1/k_rate (about 5e-3 m s / k_rate: the loop's lag on the
    circle), out of step 4's domain (THROTTLE_UNDEFINED) at 5 1/s and below."""
    res = tb.simulate(P, RateLoopController(STEP4, VEH, rate_gain=gain), X0, SETUP.t_final)
    assert (res.status is tb.Status.SUCCESS) is ok, res.message
    if ok:
        assert np.linalg.norm(res.e_p[-1]) < 1e-2 / gain
    else:
        assert res.status is tb.Status.THROTTLE_UNDEFINED and res.t[-1] < 10.0


# --- the scenario files: vehicles.law = "rate-loop" ---------------------------------------------


def test_the_preset_builds_the_rate_loop_and_its_start():
    """paper-circle-rate-loop: step 4 behind a 500-Hz PID on the rotors, from the paper's state
    with the loop's rate command as body rates (no rate error at t = 0); law = "torque" on the
    same file is step 5 (the rate-loop keys dropped)."""
    scenario = load_scenario("paper-circle-rate-loop")
    rl = scenario.controller()
    assert isinstance(rl, RateLoopController)
    assert (rl.rate_hz, rl.rate_gain, rl.integral_gain, rl.derivative_gain) == (
        500.0, 50.0, 100.0, 0.5,
    )  # fmt: skip
    assert scenario.rotor_options() is not None
    x0 = scenario.initial_state(rl)
    cmd = np.asarray(rl.graphs.rate_command(0.0, x0)).ravel()
    np.testing.assert_allclose(np.concatenate([x0[XR.Omega1], x0[XR.Omega2]]), cmd, rtol=1e-12)
    torque = load_scenario("paper-circle-rate-loop", ["vehicles.law=torque"]).controller()
    assert isinstance(torque, tb.TorqueController)


def test_the_preset_runs_its_first_second():
    res = load_scenario("paper-circle-rate-loop", ["duration=1.0"]).simulate()
    assert res.status is tb.Status.SUCCESS, res.message
    assert res.stats["method"] == "zoh-rk4" and res.rotor_speeds is not None


BAD_SCENARIOS = [
    # (--set overrides on paper-circle-rate-loop, the dotted key the error must name)
    (["vehicles.law=pid"], "vehicles.law"),
    (["vehicles.rate_hz=5"], "vehicles.rate_hz"),
    # a derivative term needs a sampled loop: the key named is rate_hz when it is given with --set
    (["vehicles.rate_hz=0"], "vehicles.rate_hz"),
    (["vehicles.rate_derivative_gain=0.2", "vehicles.rate_hz=0"], "vehicles.rate_hz"),
    (["vehicles.rate_derivative_gain=1.5"], "vehicles.rate_derivative_gain"),
    (["vehicles.rate_gain=0"], "vehicles.rate_gain"),
    (["vehicles.rate_integral_gain=-1"], "vehicles.rate_integral_gain"),
    (["vehicles.k_w=60"], "vehicles.k_w"),
    (["vehicles.law=torque", "vehicles.rate_gain=50"], "vehicles.rate_gain"),
    (["duration=3000", "vehicles.rate_hz=1000"], "vehicles.rate_hz"),
]


@pytest.mark.parametrize(("overrides", "key"), BAD_SCENARIOS)
def test_bad_rate_loop_keys_are_refused_naming_the_key(overrides, key):
    from tetherbar.config import ScenarioError

    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-circle-rate-loop", overrides)
    assert info.value.key == key, str(info.value)
    assert key in str(info.value) and len(str(info.value)) < 400


@pytest.mark.parametrize(("overrides", "key"), BAD_SCENARIOS[:3])
def test_bad_rate_loop_keys_on_the_command_line(overrides, key, capsys, tmp_path):
    """Exit 2, the key named on stderr, no traceback."""
    from tetherbar.cli.app import main

    argv = ["simulate", "paper-circle-rate-loop", "--out", str(tmp_path / "out"), "--quiet"]
    for item in overrides:
        argv += ["--set", item]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert key in err and "Traceback" not in err
