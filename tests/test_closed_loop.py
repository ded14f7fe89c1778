"""Closed-loop simulation: the paper's circle in exact mode, events, bad input."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

import tetherbar as tb
from tetherbar.sim.events import ILL_POSED_TIE

P = tb.SystemParams.paper()
G = tb.Gains.paper(P)
HOVER = tb.reference.Hover((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def circle_run():
    s = tb.paper.setup("exact")
    ctrl = tb.Controller(s.params, s.gains, s.reference, mode="exact")
    return tb.simulate(s.params, ctrl, s.zbar0, s.t_final)


def test_paper_circle_exact_mode(circle_run):
    res = circle_run
    assert res.status is tb.Status.SUCCESS, res.message
    assert res.t[-1] == pytest.approx(30.0) and len(res.t) == 3001
    assert np.linalg.norm(res.e_p[-1]) < 1e-5
    assert np.degrees(res.theta[-1]) < 0.01
    assert res.tensions.min() >= 2.0 and res.tensions.max() <= 3.0
    assert res.n_dot_r.min() > 0.9
    V4 = res.V[:, 3]
    # V4 falls along the exact solution: a rise is the solver's error, ~rtol x V4 (x 10 margin)
    assert np.all(np.diff(V4) <= 10 * res.stats["rtol"] * V4[0])
    # the drift is the global error of the constraints: within 100 x the solver's rtol = atol
    assert res.constraint_drift.max() < 100 * max(res.stats["rtol"], res.stats["atol"])
    # better than the authors' run at the same time (3.73 deg at 12.99 s)
    assert np.degrees(res.theta[1299]) < 2.0


def test_result_arrays_are_time_major(circle_run):
    res = circle_run
    n = len(res.t)
    assert res.state.shape == (n, 30) and res.U.shape == (n, 2)
    assert res.omega_r.shape == (n, 2, 3) and res.tensions.shape == (n, 2)
    assert res.e_p.shape == (n, 3) and res.theta.shape == (n,) and res.gamma.shape == (n, 2)
    assert res.V.shape == (n, 4) and res.W.shape == (n, 4)
    summary = res.summary()
    assert summary["status"] == "SUCCESS" and summary["final_position_error_m"] < 1e-5


def test_cable_slack_event_keeps_trajectory():
    # cable 1 starts 80 deg from vertical, swinging down at 6 rad/s: its tension reaches zero
    a = np.radians(80)
    n1 = [np.sin(a), 0, np.cos(a)]
    z0 = tb.transforms.admissible_state(P, [0, 0, 0], [1, 0, 0], n1, [0, 0, 1], omega1=[0, 6, 0])
    ctrl = tb.Controller(P, G, HOVER)
    res = tb.simulate_fully_actuated(P, ctrl, z0, 2.0)
    assert res.status is tb.Status.CABLE_SLACK
    assert 0.0 < res.t_event < 0.5 and res.t[-1] == pytest.approx(res.t_event)
    assert "cable 1 went slack" in res.message and f"t = {res.t_event:.4f} s" in res.message
    # brentq puts T1 = 0 within 1e-12 s (+ 1e-12 t) (sim.events.locate): |T1| <= that times
    # |dT1/dt| (10 x the last secant, for curvature), plus the rounding of T1 (64 eps x max T)
    slope = abs((res.tensions[-1, 0] - res.tensions[-2, 0]) / (res.t[-1] - res.t[-2]))
    bound = 10 * slope * 1e-12 * (1 + res.t_event) + 64 * np.finfo(float).eps * res.tensions.max()
    assert abs(res.tensions[-1, 0]) <= bound and np.all(res.tensions[:-1, 0] > 0)
    assert len(res.t) > 3


def test_throttle_undefined_event():
    # vehicle 1 thrusts 88 deg away from its cable and turns slowly (k_r = 0.5)
    a = np.radians(88)
    zbar0 = tb.paper.initial_state(P)
    zbar0[24:27] = [np.sin(a), 0, np.cos(a)]
    ctrl = tb.Controller(P, G.replace(k_r=0.5), HOVER)
    res = tb.simulate(P, ctrl, zbar0, 2.0)
    assert res.status is tb.Status.THROTTLE_UNDEFINED, res.message
    assert 0.0 < res.t_event < 1.0
    assert res.n_dot_r[-1, 0] < 0.05 * res.n_dot_r[0, 0]
    assert "n1 . r1" in res.message and len(res.t) > 10


def test_ill_posed_event():
    # k = 0 and a fast vertical drop: T_icl = (..)F passes through zero
    ref = tb.reference.PointToPoint(start=(0, 0, 0), end=(0, 0, -3.0), t_start=0.2, duration=1.0)
    with pytest.warns(tb.control.WellPosednessWarning):  # as it should: the drop is too fast
        ctrl = tb.Controller(P, G.replace(k=0.0), ref)
    res = tb.simulate(P, ctrl, tb.paper.initial_state(P), 2.0)
    assert res.status is tb.Status.ILL_POSED, res.message
    # ILL_POSED means a tension reached 0 with |T_icl| <= ILL_POSED_TIE (or |T_icl| itself did)
    assert 0.2 < res.t_event < 1.2 and res.T_cl_norm[-1].min() <= ILL_POSED_TIE
    assert "desired force of cable" in res.message


def test_non_finite_reference_is_named():
    # a reference that is not finite after t = 0.5 s (checked only at t = 0 on purpose): the
    # vector field turns NaN there, far from any edge of the law's domain; the status says the
    # reference went non-finite (it used to be an INTEGRATOR_FAILURE, or a "slack" cable)
    ref = tb.reference.PoseReference(
        position=lambda t: [0.0 * t, 0.0 * t, ca.if_else(t < 0.5, 0.0, np.nan)],
        direction=lambda t: [1.0 + 0.0 * t, 0.0 * t, 0.0 * t],
        check_times=[0.0],
    )
    ctrl = tb.Controller(P, G, ref)
    res = tb.simulate(P, ctrl, tb.paper.initial_state(P), 2.0)
    assert res.status is tb.Status.NON_FINITE, res.message
    assert "the reference 'custom': p*(t)" in res.message and "nan" in res.message
    assert 0.4 < res.t_event <= 0.5 and len(res.t) > 40 and res.t[-1] <= res.t_event
    assert np.all(np.isfinite(res.state)) and np.all(np.isfinite(res.tensions))


def test_paper_mode_event_in_euler_scheme():
    a = np.radians(80)
    n1 = [np.sin(a), 0, np.cos(a)]
    z0 = tb.transforms.admissible_state(P, [0, 0, 0], [1, 0, 0], n1, [0, 0, 1], omega1=[0, 6, 0])
    ctrl = tb.Controller(P, G, HOVER, mode="paper")
    res = tb.simulate_fully_actuated(P, ctrl, z0, 2.0)
    assert res.status is tb.Status.CABLE_SLACK and res.tensions[-1, 0] <= 0
    assert np.all(res.tensions[:-1, 0] > 0)


def test_bad_arguments():
    ctrl = tb.Controller(P, G, HOVER)
    zbar0 = tb.paper.initial_state(P)
    with pytest.raises(ValueError, match=r"zbar0 must have shape \(30,\)"):
        tb.simulate(P, ctrl, zbar0[:24], 1.0)
    with pytest.raises(ValueError, match="t_final must be a finite number > 0"):
        tb.simulate(P, ctrl, zbar0, -1.0)
    with pytest.raises(
        ValueError, match="method must be one of 'DOP853', 'RK45', 'Radau', 'euler'"
    ):
        tb.simulate(P, ctrl, zbar0, 1.0, method="rk4")
    bad = zbar0.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="zbar0 must be finite"):
        tb.simulate(P, ctrl, bad, 1.0)


def test_controller_domain_errors():
    ctrl = tb.Controller(P, G, HOVER)
    zbar = tb.paper.initial_state(P)
    U, omega_r = ctrl.vehicle_command(0.0, zbar)
    assert np.all(np.isfinite(U)) and omega_r.shape == (2, 3)
    flipped = zbar.copy()
    flipped[24:27] = [0.0, 0.0, -1.0]
    with pytest.raises(tb.ThrottleUndefinedError, match="n1 . r1"):
        ctrl.vehicle_command(0.0, flipped)
    nan = zbar.copy()
    nan[0] = np.nan
    with pytest.raises(tb.NonFiniteError, match="finite"):
        ctrl.vehicle_command(0.0, nan)
    with pytest.raises(tb.NonFiniteError):
        ctrl.fully_actuated(float("inf"), zbar[:24])
    # a desired cable force that vanishes: k = 0, and gains that cancel gravity at t = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ill = tb.Controller(P, G.replace(k=0.0, kp=P.g, sp=1e6), tb.reference.Hover((0, 0, -1)))
    with pytest.raises(tb.IllPosedError, match="desired force of cable 1 vanished"):
        ill.fully_actuated(0.0, zbar[:24])


def test_well_posedness_warning_and_gain_validation():
    with pytest.warns(tb.control.WellPosednessWarning, match="rigorous slack"):
        ctrl = tb.Controller(P, G.replace(kp=20.0, sp=1.0), HOVER)
    assert ctrl.well_posedness.rigorous_slack < 0
    with pytest.raises(ValueError, match="Gains.kp must be > 0"):
        G.replace(kp=0.0)
    with pytest.raises(ValueError, match="Gains.k_r must be > 0"):
        G.replace(k_r=-1.0)
    with pytest.raises(ValueError, match="mode must be 'exact' or 'paper'"):
        tb.Controller(P, G, HOVER, mode="fast")  # type: ignore[arg-type]


def test_diagnostics_keys():
    ctrl = tb.Controller(P, G, tb.reference.Circle())
    d = ctrl.diagnostics(0.5, tb.paper.initial_state(P))
    for key in ("V", "W", "T1cl", "T2cl", "T_cl_norm", "nc", "rc", "T_cmd", "tensions",
                "n_dot_r", "e_p", "theta", "gamma"):  # fmt: skip
        assert key in d
    assert d["V"].shape == (4,) and d["W"].shape == (4,)
    # the cascade-preserving throttle produces exactly the commanded tensions
    np.testing.assert_allclose(d["tensions"], d["T_cmd"], rtol=1e-12)
    np.testing.assert_allclose(d["T_cl_norm"], [np.linalg.norm(d["T1cl"]),
                                                np.linalg.norm(d["T2cl"])])  # fmt: skip


def test_naive_throttle_baseline_runs():
    s = tb.paper.setup("exact", t_final=3.0)
    ctrl = tb.Controller(s.params, s.gains, s.reference, throttle="naive")
    res = tb.simulate(s.params, ctrl, s.zbar0, s.t_final)
    d = ctrl.diagnostics(1.0, res.state[100])
    # U = r . ucl: the tensions are no longer the commanded ones
    assert not np.allclose(d["tensions"], d["T_cmd"], rtol=1e-6)
