"""Step 4's (U_i, omega_ri) behind a proportional body-rate loop on rigid vehicles (the usual
deployment), flown by tb.simulate's rigid plant."""

from __future__ import annotations

import numpy as np
import pytest

import tetherbar as tb
from tetherbar import rigid
from tetherbar.control import RateLoopController
from tetherbar.rigid import VehicleParams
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


BAD = [
    # (arguments, exception, the argument its message must contain)
    ({"controller": "step4"}, TypeError, "controller"),
    ({"vehicles": None}, TypeError, "vehicles"),
    ({"rate_gain": 0.0}, ValueError, "rate_gain"),
    ({"rate_gain": float("inf")}, ValueError, "rate_gain"),
    ({"rate_gain": "fast"}, TypeError, "rate_gain"),
]


@pytest.mark.parametrize(("case", "exc", "name"), BAD)
def test_bad_arguments(case, exc, name):
    args = {"controller": STEP4, "vehicles": VEH, "rate_gain": 50.0, **case}
    with pytest.raises(exc) as info:
        RateLoopController(**args)
    assert name in str(info.value)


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
