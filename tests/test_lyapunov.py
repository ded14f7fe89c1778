"""Exact mode: the Lyapunov identities of theory §5-§6, stage by stage and end to end.

Each ``dV/dt`` is a CasADi directional derivative of the controller's ``V`` along a vector
field built here (independently of the controller's ``W`` formulas). Relative residuals are
asserted below 1e-9 (theory §5.6: a correct implementation meets them to about 1e-13; dropping the
backstepping vector q_i moves stage 1 to order 1).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from _shared import perturbed_zbar

import tetherbar as tb
from tetherbar.state import X, pair, z_of

TOL = 1e-9
P = tb.SystemParams.paper()
G = tb.Gains.paper(P)
E3 = ca.DM([0, 0, 1])


@pytest.fixture(scope="module")
def ctrl():
    return tb.Controller(P, G, tb.reference.Circle(rate=tb.paper.PAPER_RATE), mode="exact")


def random_states(ctrl, count, seed):
    """Admissible states around the equilibrium trajectory at random times."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        t = rng.uniform(0, 15)
        out.append((t, perturbed_zbar(P, ctrl.equilibrium(t), rng)))
    return out


@pytest.fixture(scope="module")
def run_states(ctrl):
    """States along a closed-loop run from the paper's initial state (far from the reference)."""
    res = tb.simulate(P, ctrl, tb.paper.initial_state(P), 6.0, sample_dt=0.5)
    assert res.success
    # the identities hold on the manifold: remove the integrator's drift (~1e-11), which k_Vr
    # (2e5) would otherwise multiply into V4
    return [(t, tb.model.project(P, s)) for t, s in zip(res.t[1:], res.state[1:], strict=True)]


def _bar_field(x1, n1, n2, T1, T2):
    # written here again, on purpose: the test's own copy of companion eq. (25)
    v, n, w = x1[X.v], x1[X.n], x1[X.omega]
    return ca.vertcat(
        v,
        (T1 * n1 + T2 * n2) / P.m - P.g * E3,
        ca.cross(w, n),
        ca.cross(n, P.d1 * T1 * n1 + P.d2 * T2 * n2) / P.J,
    )


@pytest.fixture(scope="module")
def stage_residuals(ctrl):
    return build_stage_residuals(ctrl)


def build_stage_residuals(ctrl):
    """A function (t, x) -> relative residuals of stages 1 (twice), 2 and 3."""
    F = ctrl.graphs
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 24)
    tx = ca.vertcat(t, x)
    s1 = F.step1(t=t, x1=x[X.x1])
    c = F.cascade(t=t, x=x)
    n1, n2, w1, w2 = x[X.n1], x[X.n2], x[X.omega1], x[X.omega2]
    u1, u2 = s1["u1"], s1["u2"]
    T1, T2 = ca.dot(n1, u1), ca.dot(n2, u2)
    zeros12 = ca.DM.zeros(12)

    def rel(a, b):
        return ca.fabs(a - b) / ca.fmax(ca.fmax(ca.fabs(a), ca.fabs(b)), 1e-300)

    # stage 1, commanded tensions: dV1/dt = W1 - sum |u_i| (nc_i x n_i) . q_i
    x1dot = _bar_field(x[X.x1], n1, n2, T1, T2)
    dV1 = ca.jtimes(s1["V1"], tx, ca.vertcat(1, x1dot, zeros12))
    nc1, nc2, q1, q2 = *pair(c["nc"]), *pair(c["q"])
    W1_cmd = (
        s1["W1"]
        - ca.norm_2(u1) * ca.dot(ca.cross(nc1, n1), q1)
        - ca.norm_2(u2) * ca.dot(ca.cross(nc2, n2), q2)
    )
    # stage 1, full desired vectors T_icl: dV1/dt = W1
    x1dot_full = ca.vertcat(
        x[X.v], (u1 + u2) / P.m - P.g * E3, ca.cross(x[X.omega], x[X.n]),
        ca.cross(x[X.n], P.d1 * u1 + P.d2 * u2) / P.J,
    )  # fmt: skip
    dV1_full = ca.jtimes(s1["V1"], tx, ca.vertcat(1, x1dot_full, zeros12))
    # stage 2, any cable angular velocities: dV2/dt = W2 + kVg sum (nc_i x n_i).(w_i - w_icl)
    ydot = ca.vertcat(1, x1dot, ca.cross(w1, n1), ca.cross(w2, n2), ca.DM.zeros(6))
    dV2 = ca.jtimes(c["V"][1], tx, ydot)
    wcl1, wcl2 = pair(c["omega_cl"])
    W2_expected = c["W"][1] + G.k_Vgamma * (
        ca.dot(ca.cross(nc1, n1), w1 - wcl1) + ca.dot(ca.cross(nc2, n2), w2 - wcl2)
    )
    # stage 3, along X3 with tau_i = tau_icl: dV3/dt = W3
    X3 = tb.transforms.cascade_vector_field(P, x, ca.vertcat(c["T"], c["tau"]))
    dV3 = ca.jtimes(c["V"][2], tx, ca.vertcat(1, X3))
    return ca.Function(
        "stages", [t, x],
        [rel(dV1, W1_cmd), rel(dV1_full, s1["W1"]), rel(dV2, W2_expected), rel(dV3, c["W"][2])],
    )  # fmt: skip


@pytest.fixture(scope="module")
def end_to_end(ctrl):
    return build_end_to_end(ctrl)


def build_end_to_end(ctrl):
    """(t, zbar) -> (dV4/dt, W4, dV3/dt of the fully actuated loop, W3)."""
    F = ctrl.graphs
    t, zb = ca.SX.sym("t"), ca.SX.sym("zbar", 30)
    veh = F.vehicle(t=t, zbar=zb)
    lyap = F.lyapunov(t=t, zbar=zb)
    zbar_dot = tb.model.vector_field_underactuated(P, zb, veh["U"], veh["omega_r"])
    dV4 = ca.jtimes(lyap["V"][3], ca.vertcat(t, zb), ca.vertcat(1, zbar_dot))
    z = ca.SX.sym("z", 24)
    lz = F.lyapunov(t=t, zbar=ca.vertcat(z, E3, E3))
    z_dot = tb.model.vector_field(P, z, F.ucl(t, z))
    dV3 = ca.jtimes(lz["V"][2], ca.vertcat(t, z), ca.vertcat(1, z_dot))
    f4 = ca.Function("e4", [t, zb], [dV4, lyap["W"][3]])
    f3 = ca.Function("e3", [t, z], [dV3, lz["W"][2]])
    return f4, f3


def _check_stages(fn, states):
    worst = np.zeros(4)
    for t, zbar in states:
        x = tb.transforms.to_cascade(P, z_of(zbar))
        r = np.array([float(v) for v in fn(t, x)])
        worst = np.maximum(worst, r)
    assert np.all(worst < TOL), worst
    return worst


def test_stage_identities_random(ctrl, stage_residuals):
    _check_stages(stage_residuals, random_states(ctrl, 25, seed=1))


def test_stage_identities_along_run(stage_residuals, run_states):
    _check_stages(stage_residuals, run_states)


@pytest.mark.parametrize("source", ["random", "run"])
def test_end_to_end(ctrl, end_to_end, run_states, source):
    f4, f3 = end_to_end
    states = random_states(ctrl, 25, seed=2) if source == "random" else run_states
    for t, zbar in states:
        dV4, W4 = (float(v) for v in f4(t, zbar))
        assert W4 <= 0.0
        assert abs(dV4 - W4) <= TOL * abs(W4), (t, dV4, W4)
        dV3, W3 = (float(v) for v in f3(t, z_of(zbar)))
        assert W3 <= 0.0
        assert abs(dV3 - W3) <= TOL * abs(W3), (t, dV3, W3)


def test_V4_non_increasing_along_paper_circle():
    s = tb.paper.setup("exact", t_final=8.0)
    ctrl = tb.Controller(s.params, s.gains, s.reference)
    res = tb.simulate(s.params, ctrl, s.zbar0, s.t_final)
    V4 = res.V[:, 3]
    # V4 falls along the exact solution: a rise is the solver's error, ~rtol x V4 (x 10 margin)
    assert np.all(np.diff(V4) <= 10 * res.stats["rtol"] * V4[0])
    assert np.all(res.W[:, 3] <= 0.0)
    assert np.all(res.V >= 0.0)


def test_identities_detect_a_missing_backstepping_vector(ctrl):
    """Without q_i (theory §5.1) stage 1 fails at order 1 and the end-to-end identity fails too."""
    broken = tb.Controller(P, G, ctrl.reference, backstepping_q=False)
    stages = build_stage_residuals(broken)
    f4, _ = build_end_to_end(broken)
    worst_stage1 = worst_e2e = 0.0
    for t, zbar in random_states(ctrl, 10, seed=3):
        x = tb.transforms.to_cascade(P, z_of(zbar))
        worst_stage1 = max(worst_stage1, float(stages(t, x)[0]))
        dV4, W4 = (float(v) for v in f4(t, zbar))
        worst_e2e = max(worst_e2e, abs(dV4 - W4) / abs(W4))
    assert worst_stage1 > 1e-2
    assert worst_e2e > 100 * TOL


def test_identities_detect_a_missing_step4_term(ctrl, end_to_end):
    broken = tb.Controller(P, G, ctrl.reference, backstepping_zeta=False)
    f4, _ = build_end_to_end(broken)
    worst = 0.0
    for t, zbar in random_states(ctrl, 10, seed=4):
        dV4, W4 = (float(v) for v in f4(t, zbar))
        worst = max(worst, abs(dV4 - W4) / abs(W4))
    assert worst > 100 * TOL
