"""tb.simulate with a TorqueController: the rigid vehicles (theory §9) on the one engine."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from _shared import SETUP, VEHICLES, heading
from scipy.integrate import solve_ivp

import tetherbar as tb
from tetherbar import rigid
from tetherbar.control import RateLoopController
from tetherbar.control.torque import TorqueController
from tetherbar.reference import Hover
from tetherbar.sim import rigid as rigid_sim
from tetherbar.sim import solvers
from tetherbar.sim.events import first_dip
from tetherbar.sim.margins import (
    CONTROLLER_MARGINS,
    HEADING_MARGINS,
    HEADING_TOLERANCE,
    MARGIN_NAMES,
    MARGINS,
    N_POINT_MASS,
    THRESHOLDS,
)
from tetherbar.sim.rigid import heading_edge
from tetherbar.sim.rotors import (
    DEFAULT_THRUST_TO_WEIGHT,
    RotorOptions,
    Rotors,
    allocate,
    allocation_matrix,
)
from tetherbar.state import XR, ZBAR_SIZE, Z, pair

P, G, REF = SETUP.params, SETUP.gains, SETUP.reference
VEH = VEHICLES


@pytest.fixture(scope="module")
def tc():
    return TorqueController(P, VEH, G, REF, heading=heading)


def initial_state(ctrl):
    """The paper's initial state, headings off by 0.2 and -0.3 rad, ``Delta_i = 0``."""
    x = rigid.rigid_state(SETUP.zbar0, np.asarray(heading(0.0)) + [0.2, -0.3])
    w_d = np.asarray(ctrl.graphs.desired_rate(0.0, x)).ravel()
    R = rigid.rotations(x)
    x[XR.Omega1], x[XR.Omega2] = (R[i].T @ pair(w_d)[i] for i in range(2))
    return x


@pytest.fixture(scope="module")
def run5(tc):
    return tb.simulate(P, tc, initial_state(tc), 5.0)


def test_rigid_run_converges_and_records_the_rigid_state(tc, run5):
    res, x0 = run5, initial_state(tc)
    assert res.status is tb.Status.SUCCESS, res.message
    n = len(res.t)
    assert n == 501
    assert res.rigid_state.shape == (n, 48) and res.state.shape == (n, ZBAR_SIZE)
    assert res.torques.shape == (n, 2, 3) and res.V.shape == (n, 5) and res.W.shape == (n, 5)
    np.testing.assert_array_equal(res.rigid_state[0], x0)
    np.testing.assert_allclose(res.state, rigid.zbar_of(res.rigid_state), atol=0)
    # the recorded torques and world rates are the law's and the state's at each sample
    for k in (0, 250, n - 1):
        U, tau = tc.torque_command(res.t[k], res.rigid_state[k])
        np.testing.assert_allclose(res.torques[k], tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.U[k], U, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.omega_r, rigid.world_rates(res.rigid_state), atol=1e-12)
    # V5 falls by orders of magnitude, and the errors with it
    assert res.V[-1, 4] < 1e-3 * res.V[0, 4]
    assert np.linalg.norm(res.e_p[-1]) < 0.5 * np.linalg.norm(res.e_p[0])
    phi = tc.diagnostics(res.t[-1], res.rigid_state[-1])["phi"]
    assert np.abs(phi).max() < 1e-3 * 0.3
    assert np.abs(res.torques).max() < 2.0  # N m: a 450-mm class quadrotor's
    # the rotations stay on SO(3) without projection, and the drift is reported
    drift = rigid.orthogonality_drift(res.rigid_state)
    np.testing.assert_allclose(res.rotation_drift, drift, rtol=1e-6, atol=1e-16)
    assert res.stats["rotation_drift"] == pytest.approx(drift.max(), rel=1e-6, abs=1e-16)
    assert drift.max() < 1e-9
    assert res.summary()["status"] == "SUCCESS"


def test_identity_along_the_engines_run(tc, run5):
    """dV5/dt = W5 (theory §9.5) at the samples of the engine's run, to 1e-9 relative."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 48)
    V, W = tc.graphs.lyapunov(t, x)
    dV = ca.jtimes(V[4], ca.vertcat(t, x), ca.vertcat(1, tc.graphs.closed_loop(t, x)))
    fn = ca.Function("identity", [t, x], [dV, W[4]])
    errs = []
    for tk, xk in zip(run5.t[1::25], run5.rigid_state[1::25], strict=True):
        xp = rigid.project_rotations(xk)
        xp[XR.z] = tb.model.project(P, xp[XR.z])
        dV5, W5 = (float(v) for v in fn(tk, xp))
        assert W5 < 0.0
        errs.append(abs(dV5 - W5) / abs(W5))
    assert max(errs) < 1e-9, max(errs)


def test_rigid_run_matches_the_controllers_closed_loop(tc, run5):
    """The engine's plant is the law's closed loop when the plant's parameters are the
    controller's: one RK step of each from a sample agrees."""
    from scipy.integrate import solve_ivp

    x = run5.rigid_state[100]
    t = run5.t[100]
    sol = solve_ivp(tc.closed_loop, (t, t + 0.5), x, method="DOP853", rtol=1e-11, atol=1e-11)
    k = 150
    np.testing.assert_allclose(sol.y[:, -1], run5.rigid_state[k], rtol=0, atol=1e-7)


def test_rigid_run_with_mismatched_plant_flies_the_plants_model(tc):
    """The plant's parameters drive the motion (not the controller's)."""
    heavy = tb.sim.mismatched(P, m=0.3)
    x0 = initial_state(tc)
    base = tb.simulate(P, tc, x0, 0.3)
    other = tb.simulate(heavy, tc, x0, 0.3)
    assert other.status is tb.Status.SUCCESS
    assert np.abs(other.state[-1] - base.state[-1]).max() > 1e-4


def test_rigid_run_stops_at_a_domain_edge_and_keeps_the_trajectory():
    """A vehicle spun at 400 rad/s cannot be caught before its thrust axis passes its cable's
    normal plane: the run ends at that edge of step 4's domain (n_i . r_i = 0), located inside
    the run, and keeps the samples up to it."""
    ctrl = TorqueController(P, VEH, G, REF)
    x0 = rigid.rigid_state(SETUP.zbar0, Omega=[[400.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    res = tb.simulate(P, ctrl, x0, 1.0)
    assert res.status is tb.Status.THROTTLE_UNDEFINED, res.message
    assert 0.05 < res.t_event < 1.0
    assert res.t[-1] == pytest.approx(res.t_event) and len(res.t) > 10
    assert abs(res.n_dot_r[-1]).min() < 1e-6
    assert res.rigid_state.shape == (len(res.t), 48) and res.torques.shape == (len(res.t), 2, 3)
    assert np.isfinite(res.rigid_state).all()
    assert "THROTTLE_UNDEFINED" in res.message


def test_rigid_run_budget():
    ctrl = TorqueController(P, VEH, G, REF)
    res = tb.simulate(P, ctrl, ctrl.equilibrium(0.0), 5.0, max_steps=5)
    assert res.status is tb.Status.BUDGET_EXCEEDED
    assert res.rigid_state.shape[0] == len(res.t) and res.t[-1] < 5.0


BAD = [
    # (argument overrides, exception, the name its message must contain)
    ({"x0": np.zeros(30)}, ValueError, "zbar0"),
    ({"x0": "unrotated"}, (TypeError, ValueError), "zbar0"),
    ({"scale_R": 1.01}, ValueError, "zbar0"),
    ({"flip_det": True}, ValueError, "zbar0"),
    ({"shift_p1": 0.1}, ValueError, "zbar0"),
    ({"method": "euler"}, ValueError, "method"),
    ({"plant": tb.PlantOptions(thrust_max=30.0)}, ValueError, "plant"),
    ({"t_final": -1.0}, ValueError, "t_final"),
]


@pytest.mark.parametrize(("case", "exc", "name"), BAD)
def test_bad_arguments(case, exc, name):
    ctrl = TorqueController(P, VEH, G, REF)
    x0 = ctrl.equilibrium(0.0)
    if "scale_R" in case:
        x0[XR.R1] *= case["scale_R"]
    if "flip_det" in case:
        x0[XR.R2] = -x0[XR.R2]
    if "shift_p1" in case:
        x0[Z.p1] += case["shift_p1"]  # vehicle 1 off its cable's length
    x0 = case.get("x0", x0)
    kwargs = {k: case[k] for k in ("method", "plant") if k in case}
    with pytest.raises(exc) as info:
        tb.simulate(P, ctrl, x0, case.get("t_final", 1.0), **kwargs)
    assert name in str(info.value)


@pytest.mark.slow
def test_rigid_run_paper_circle_30s(tc):
    res = tb.simulate(P, tc, initial_state(tc), SETUP.t_final)
    assert res.status is tb.Status.SUCCESS, res.message
    assert np.linalg.norm(res.e_p[-1]) < 1e-5
    phi = tc.diagnostics(res.t[-1], res.rigid_state[-1])["phi"]
    assert np.abs(phi).max() < 1e-8
    assert res.V[-1, 4] < 1e-12 * res.V[0, 4]
    assert res.stats["rotation_drift"] < 1e-8


# --- the rotor-level plant ------------------------------------------------------------------

ROT = RotorOptions.for_system(P)


def _alloc(rot, U, tau):
    f, alpha, beta = allocate(rot, ca.DM(U), ca.DM(tau))
    return np.asarray(f, dtype=float).ravel(), float(alpha), float(beta)


def test_default_rotors_are_sized_for_the_system():
    span = abs(P.d1) + abs(P.d2)
    shares = (P.m * abs(P.d2) / span, P.m * abs(P.d1) / span)
    for rot, m_i, share in zip(ROT.rotors, (P.m1, P.m2), shares, strict=True):
        ratio = rot.max_thrust / ((m_i + share) * P.g)
        assert 2.0 <= ratio <= 2.5
        assert ratio == pytest.approx(DEFAULT_THRUST_TO_WEIGHT, rel=1e-12)
        assert 0.030 <= rot.motor_time_constant <= 0.050
        assert rot.thrust_range[0] < (m_i + share) * P.g / 4 < rot.thrust_range[1]


def test_allocation_exact_inside_the_limits():
    rot = ROT.rotors[0]
    M = allocation_matrix(rot)
    U, tau = 15.0, [0.3, -0.2, 0.05]
    f, alpha, beta = _alloc(rot, U, tau)
    assert alpha == 1.0 and beta == 1.0
    np.testing.assert_allclose(M @ f, [U, *tau], rtol=1e-12, atol=1e-12)


def test_allocation_cuts_yaw_before_roll_and_pitch():
    rot = ROT.rotors[0]
    M = allocation_matrix(rot)
    lo, hi = rot.thrust_range
    U, tau = 15.0, [0.5, 0.4, 0.8]  # the yaw torque is beyond the rotors' drag
    f, alpha, beta = _alloc(rot, U, tau)
    assert alpha == 1.0 and 0.0 <= beta < 1.0
    assert f.min() >= lo - 1e-9 and f.max() <= hi + 1e-9
    out = M @ f
    np.testing.assert_allclose(out[:3], [U, *tau[:2]], rtol=1e-12)  # thrust, roll, pitch kept
    assert 0.0 < out[3] < tau[2]  # yaw cut, same sign
    # roll and pitch beyond the limits: cut along their direction, thrust kept; the yaw gets
    # only what the rotors have left (some, in the direction that unloads the rotor at its limit)
    f, alpha, beta = _alloc(rot, U, [5.0, -2.5, 0.1])
    out = M @ f
    assert alpha < 1.0 and 0.0 <= beta < 1.0
    assert 0.0 <= out[3] < 0.1
    assert out[0] == pytest.approx(U, rel=1e-12)
    np.testing.assert_allclose(out[1:3] / alpha, [5.0, -2.5], rtol=1e-9)
    assert f.min() >= lo - 1e-9 and f.max() <= hi + 1e-9


def test_rotor_plant_run(tc):
    x0 = initial_state(tc)
    res = tb.simulate(P, tc, x0, 3.0, plant=ROT)
    assert res.status is tb.Status.SUCCESS, res.message
    n = len(res.t)
    assert res.rotor_speeds.shape == (n, 2, 4) and res.rigid_state.shape == (n, 48)
    for i, rot in enumerate(ROT.rotors):
        w = res.rotor_speeds[:, i]
        assert w.min() >= rot.speed_min - 1e-6 and w.max() <= rot.speed_max + 1e-6
        applied = (allocation_matrix(rot) @ (rot.k_f * w.T**2)).T
        np.testing.assert_allclose(applied[:, 0], res.U[:, i], rtol=1e-12)
        np.testing.assert_allclose(applied[:, 1:], res.torques[:, i], rtol=1e-10, atol=1e-12)
    # the motors start in steady state on the command at x0
    U0, tau0 = tc.torque_command(0.0, x0)
    np.testing.assert_allclose(res.U[0], U0, rtol=1e-9)
    assert res.V[-1, 4] < 1e-2 * res.V[0, 4]
    assert 0.0 <= res.stats["yaw_saturated_fraction"] <= 1.0
    assert res.stats["roll_pitch_saturated_fraction"] == 0.0
    assert res.stats["rotation_drift"] < 1e-9


ROTOR_BAD = [
    # (make the call, exception, the name its message must contain)
    (lambda: Rotors(speed_min=2000.0), ValueError, "Rotors.speed_min"),
    (lambda: Rotors(k_f=-1.0), ValueError, "Rotors.k_f"),
    (lambda: Rotors(motor_time_constant=float("nan")), ValueError, "Rotors.motor_time_constant"),
    (lambda: RotorOptions(rotors=(Rotors(),)), TypeError, "RotorOptions.rotors"),
    (lambda: RotorOptions.for_system(P, thrust_to_weight=0.5), ValueError, "thrust_to_weight"),
    (lambda: tb.simulate(P, tb.Controller(P, G, REF), SETUP.zbar0, 1.0, plant=ROT),
     ValueError, "RotorOptions"),
]  # fmt: skip


@pytest.mark.parametrize(("call", "exc", "name"), ROTOR_BAD)
def test_rotor_bad_arguments(call, exc, name):
    with pytest.raises(exc) as info:
        call()
    assert name in str(info.value)


@pytest.mark.slow
def test_rotor_plant_paper_circle_30s(tc):
    res = tb.simulate(P, tc, initial_state(tc), SETUP.t_final, plant=ROT)
    assert res.status is tb.Status.SUCCESS, res.message
    assert np.linalg.norm(res.e_p[-1]) < 1e-4
    assert res.V[-1, 4] < 1e-9 * res.V[0, 4]


def test_heading_edge_cuts_the_run_at_the_first_undefined_heading():
    ts = np.arange(5) * 0.1
    margin = np.array([[1.0, 1.0], [0.5, 0.9], [0.3, 1e-14], [0.2, 0.0], [np.nan, 1.0]])
    keep, message, t = heading_edge(ts, margin, None)
    assert (keep, t) == (2, pytest.approx(0.2))
    assert message.startswith("ILL_POSED at t = 0.2000 s") and "vehicle 2" in message
    assert "up to t = 0.1000 s" in message
    assert heading_edge(ts, margin, 0.15) is None  # the run had ended before
    assert heading_edge(ts, np.ones((5, 2)), None) is None


def test_scenario_with_vehicles_and_rotors_flies_what_the_api_flies():
    """A scenario with [vehicles] (initial_rates = "desired") and [rotors] is the
    TorqueController on RotorOptions.for_system from the paper's state with the desired rates:
    the same run."""
    from tetherbar.config import parse_scenario

    s = parse_scenario({"duration": 0.3, "vehicles": {"initial_rates": "desired"}, "rotors": {}})
    ctrl = TorqueController(P, VEH, G, REF)
    x0 = rigid.rigid_state(SETUP.zbar0)
    w_d = np.asarray(ctrl.graphs.desired_rate(0.0, x0)).ravel()
    R = rigid.rotations(x0)
    x0[XR.Omega1], x0[XR.Omega2] = (R[i].T @ pair(w_d)[i] for i in range(2))
    np.testing.assert_array_equal(s.initial_state(), x0)
    want = tb.simulate(P, ctrl, x0, 0.3, plant=ROT)
    got = s.simulate()
    assert got.status is want.status is tb.Status.SUCCESS
    np.testing.assert_array_equal(got.t, want.t)
    np.testing.assert_array_equal(got.rigid_state, want.rigid_state)
    np.testing.assert_array_equal(got.rotor_speeds, want.rotor_speeds)


# --- the heading edge: |Pi(r_i) c_i| (theory §9.6), rows of the margins table ------------------


def test_heading_margins_are_the_last_rows_of_the_margins_table():
    """The point-mass rows keep their order (their monitors return the first 8); the two heading
    margins follow, with the status, threshold and message of an ill-posed law."""
    assert MARGIN_NAMES[:N_POINT_MASS] == ("T1", "T2", "n1_dot_r1", "n2_dot_r2", "T1cl_norm",
                                           "T2cl_norm", "ucl1_norm", "ucl2_norm")  # fmt: skip
    assert MARGIN_NAMES[N_POINT_MASS:] == ("heading1_norm", "heading2_norm")
    assert CONTROLLER_MARGINS == MARGINS[2:N_POINT_MASS] and HEADING_MARGINS == MARGINS[8:]
    assert len(THRESHOLDS) == len(MARGINS) == 10
    for i, m in enumerate(HEADING_MARGINS, start=1):
        assert m.status is tb.Status.ILL_POSED and m.advice == tb.Status.ILL_POSED.advice
        assert m.threshold == THRESHOLDS[N_POINT_MASS + i - 1] == HEADING_TOLERANCE
        assert f"vehicle {i}" in m.message and f"Pi(r{i}) c{i}" in m.message
        assert m.c_flag == f"HEADING_{i}" and m.unit == "-"
    # the bound the law itself refuses to command at
    assert HEADING_TOLERANCE == tb.control.controller.DOMAIN_TOLERANCE


@pytest.fixture
def monitored(monkeypatch):
    """The lengths of the margins the engines check (every step, every sample)."""
    seen: list[int] = []

    def spy(margins):
        seen.append(len(margins))
        return violation(margins)

    violation = solvers.violation
    monkeypatch.setattr(solvers, "violation", spy)
    monkeypatch.setattr(rigid_sim, "violation", spy)
    return seen


@pytest.mark.parametrize("engine", ["scipy", "compiled"])
def test_rigid_runs_monitor_every_row_and_point_mass_runs_the_first_eight(engine, monitored):
    kw = {"engine": "scipy"} if engine == "scipy" else {}
    tc = TorqueController(P, VEH, G, REF, compiled=engine == "compiled")
    tb.simulate(P, tc, rigid.rigid_state(SETUP.zbar0), 0.1, **kw)
    assert monitored and set(monitored) == {len(MARGINS)}
    monitored.clear()
    tb.simulate(P, tb.Controller(P, G, REF, mode="exact"), SETUP.zbar0, 0.1, engine="scipy")
    assert monitored and set(monitored) == {N_POINT_MASS}


def test_sampled_rate_loop_checks_the_heading_rows_at_each_sample(monitored):
    """Step 4 behind a sampled rate loop has no heading law (its heading margins are ones): the
    rows are checked at each control instant with the others, and never end a run."""
    step4 = tb.Controller(P, G, REF, mode="exact")
    res = tb.simulate(P, RateLoopController(step4, VEH, rate_gain=60.0, rate_hz=500.0),
                      rigid.rigid_state(SETUP.zbar0), 0.2)  # fmt: skip
    assert res.status is tb.Status.SUCCESS, res.message
    assert len(monitored) == 101 and set(monitored) == {len(MARGINS)}


@pytest.fixture(scope="module")
def hover_edge():
    """A run that reaches the heading edge: the hover (bar along x, every body in the x-z plane,
    psi*_i = 0 so c_i = e_x lies in it) with vehicle 1 spun at 200 rad/s about its body y axis,
    normal to that plane. The mirror symmetry y -> -y keeps the motion in the plane, so r1 turns
    in it and passes through c1 = e_x: there |Pi(r1) c1| = |r1_z| touches zero (and rises again:
    the step 4 law catches the vehicle later, at n1 . r1 = 0). The reference time is an
    independent one: SciPy's own event location on the controller's closed loop, on the signed
    ``r1_z - HEADING_TOLERANCE`` (signed because the motion is planar)."""
    ctrl = TorqueController(P, VEH, G, Hover())
    x0 = ctrl.equilibrium(0.0)
    assert np.abs(x0[[1, 4, 7, 10]]).max() == 0.0  # the bodies are in the x-z plane
    x0[XR.Omega1] = [0.0, 200.0, 0.0]

    def r1_z(t, x):
        return x[XR.R1][8] - HEADING_TOLERANCE

    r1_z.terminal = True
    r1_z.direction = -1
    f = ctrl.graphs.closed_loop
    sol = solve_ivp(lambda t, x: np.asarray(f(t, x)).ravel(), (0.0, 0.1), x0, method="DOP853",
                    rtol=1e-10, atol=1e-10, events=r1_z)  # fmt: skip
    assert sol.status == 1
    return ctrl, x0, float(sol.t_events[0][0])


def test_run_stops_at_the_heading_edge_on_both_engines(hover_edge):
    """The heading edge ends the run with ILL_POSED at the time it is reached, located to
    machine precision on the dense output, on both engines, with the trajectory up to it."""
    ctrl, x0, t_ref = hover_edge
    fast = TorqueController(P, VEH, G, Hover(), compiled=True)
    runs = {
        "scipy": tb.simulate(P, ctrl, x0, 0.5, sample_dt=0.002, engine="scipy"),
        "compiled": tb.simulate(P, fast, x0, 0.5, sample_dt=0.002),
    }
    for engine, res in runs.items():
        assert res.stats["engine"] == engine
        assert res.status is tb.Status.ILL_POSED, res.message
        assert res.message.startswith(f"ILL_POSED at t = {res.t_event:.4f} s")
        assert "heading1_norm" in res.message and "vehicle 1" in res.message
        # the independent location agrees to the integration's accuracy
        assert abs(res.t_event - t_ref) < 1e-9
        # the last sample is the event, the margin there is its threshold to rounding
        assert res.t[-1] == res.t_event
        margin = ctrl.margins(res.t[-1], res.rigid_state[-1])[1]
        assert abs(margin[0] - HEADING_TOLERANCE) < 1e-15 and margin[1] > 0.9
        r1 = rigid.thrust_directions(res.rigid_state[-1])[0]
        np.testing.assert_allclose(r1, [1.0, 0.0, 0.0], rtol=0, atol=2e-9)
        # the trajectory up to it is kept: every sample of the grid before the event
        np.testing.assert_allclose(res.t[:-1], 0.002 * np.arange(len(res.t) - 1), atol=1e-15)
        assert len(res.t) == 9 and np.isfinite(res.rigid_state).all()
        assert res.torques.shape == (9, 2, 3) and np.isfinite(res.torques).all()
    np.testing.assert_allclose(runs["scipy"].rigid_state, runs["compiled"].rigid_state,
                               rtol=0, atol=1e-9)  # fmt: skip
    assert abs(runs["scipy"].t_event - runs["compiled"].t_event) < 1e-12


def test_rotor_plant_stops_at_the_heading_edge(hover_edge):
    """On the rotors (their torque limits cannot stop a 200 rad/s spin): the same edge, sooner."""
    ctrl, x0, t_free = hover_edge
    res = tb.simulate(P, ctrl, x0, 0.5, plant=ROT, sample_dt=0.002, engine="scipy")
    assert res.status is tb.Status.ILL_POSED and "heading1_norm" in res.message, res.message
    assert 0.002 < res.t_event < t_free and res.t[-1] == res.t_event
    margin = ctrl.margins(res.t[-1], res.rigid_state[-1])[1][0]
    assert abs(margin - HEADING_TOLERANCE) < 1e-15
    assert res.rotor_speeds.shape == (len(res.t), 2, 4) and np.isfinite(res.rotor_speeds).all()


def test_run_that_starts_on_the_heading_edge_stops_at_once(hover_edge):
    """r1 = c1 = e_x at t = 0 (n1 . r1 > 0: the cable leans towards +x): ILL_POSED at 0."""
    ctrl, x0, _ = hover_edge
    x = x0.copy()
    x[XR.R1] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]).ravel()
    x[XR.Omega1] = 0.0
    res = tb.simulate(P, ctrl, x, 0.5, engine="scipy")
    assert res.status is tb.Status.ILL_POSED, res.message
    assert res.t_event == 0.0 and len(res.t) == 1
    assert "heading1_norm = 0" in res.message


def test_runs_inside_the_domain_search_no_interval(tc, monkeypatch):
    """On the paper's circle (heading margins near 1), no interval leaves room for a dip to the
    heading edge: nothing is integrated again."""
    calls: list[tuple[float, float]] = []

    def spy(fun, span, *args, **kwargs):
        calls.append(span)
        return solve_ivp(fun, span, *args, **kwargs)

    monkeypatch.setattr(rigid_sim, "solve_ivp", spy)
    res = tb.simulate(P, tc, initial_state(tc), 1.0)
    assert res.status is tb.Status.SUCCESS and calls == []


def test_first_dip_locates_a_touch_inside_an_interval():
    """A norm that touches zero inside the interval, never at or below its threshold at the
    ends: found, to the last bits; a dip that stays above it: None."""
    slope, t_star = 400.0, 0.3

    def g(t):
        return slope * abs(t - t_star)

    t = first_dip(g, 0.0, 1.0, 1e-9, rate=slope)
    assert t is not None and t <= t_star
    assert abs(g(t) - 1e-9) < 1e-15
    assert first_dip(lambda t: g(t) + 1e-6, 0.0, 1.0, 1e-9, rate=slope) is None
    with pytest.raises(ValueError, match="rate must be a finite bound"):
        first_dip(g, 0.0, 1.0, 1e-9, rate=float("inf"))
