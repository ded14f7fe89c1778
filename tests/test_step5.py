"""Step 5 and the yaw law (theory §9): the identity dV5/dt = W5, its cancelling terms, and
convergence of the rigid vehicles on the paper's circle with a heading that varies in time.

``dV5/dt`` is computed here independently of the controller's ``W5``: a CasADi directional
derivative (``jtimes``, exact) of the controller's ``V5`` along the closed-loop vector field.
A correct law meets the identity to rounding (about 1e-16 relative, measured); the tests ask
for 1e-9, as step 4's. Dropping any cancelling term moves the relative error to order 1; the
tests ask for more than 1e-3.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pytest
from _shared import SETUP, VEHICLES, heading, perturbed_zbar
from scipy.integrate import solve_ivp

import tetherbar as tb
from tetherbar import rigid
from tetherbar.control.torque import TorqueController
from tetherbar.params import ParamsError
from tetherbar.state import PAIR, XR, Z, pair, z_of

TOL = 1e-9
P, G, REF = SETUP.params, SETUP.gains, SETUP.reference
VEH = VEHICLES


@pytest.fixture(scope="module")
def tc():
    return TorqueController(P, VEH, G, REF, heading=heading)


def identity_function(ctrl):
    """(t, x) -> (dV5/dt along the closed loop, W5, dV4/dt, W4), by jtimes."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 48)
    x_dot = ctrl.graphs.closed_loop(t, x)
    V, W = ctrl.graphs.lyapunov(t, x)
    dV = ca.jtimes(V, ca.vertcat(t, x), ca.vertcat(1, x_dot))
    return ca.Function("identity", [t, x], [dV[4], W[4], dV[3], W[3]])


@pytest.fixture(scope="module")
def identity(tc):
    return identity_function(tc)


def random_states(ctrl, count, seed, yaw=2.5, rate=3.0):
    """Admissible states around the equilibrium at random times: the step-4 state perturbed as
    in test_lyapunov, yaw errors up to ``yaw`` rad, body rates of ``rate`` rad/s."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        t = rng.uniform(0, 15)
        zbar = perturbed_zbar(P, rigid.zbar_of(ctrl.equilibrium(t)), rng)
        psi = np.asarray(heading(t)) + rng.uniform(-yaw, yaw, 2)
        out.append((t, rigid.rigid_state(zbar, psi, rate * rng.normal(size=(2, 3)))))
    return out


def relative_errors(fn, states):
    errs = []
    for t, x in states:
        dV5, W5, _, _ = (float(v) for v in fn(t, x))
        assert W5 < 0.0
        errs.append(abs(dV5 - W5) / abs(W5))
    return np.array(errs)


def matched_initial_state(ctrl, zbar, psi):
    """``zbar`` with the headings ``psi`` and the body rates that make ``Delta_i = 0``."""
    x = rigid.rigid_state(zbar, psi)
    w_d = np.asarray(ctrl.graphs.desired_rate(0.0, x)).ravel()
    R = rigid.rotations(x)
    x[XR.Omega1], x[XR.Omega2] = (R[i].T @ pair(w_d)[i] for i in range(2))
    return x


def simulate(ctrl, x0, t_final, samples):
    t_eval = np.linspace(0.0, t_final, samples)
    start = time.perf_counter()
    sol = solve_ivp(
        ctrl.closed_loop, (0.0, t_final), x0, method="DOP853", rtol=1e-9, atol=1e-9,
        t_eval=t_eval,
    )  # fmt: skip
    elapsed = time.perf_counter() - start
    assert sol.success, sol.message
    return sol, elapsed


# --- the identity ------------------------------------------------------------------------


def test_identity_at_random_states(identity, tc):
    errs = relative_errors(identity, random_states(tc, 40, seed=1))
    assert errs.max() < TOL, errs.max()


def test_identity_near_singular_yaw_and_fast_rates(identity, tc):
    """Yaw errors near pi (the unstable equilibrium of the yaw term) and 20 rad/s body rates."""
    errs = relative_errors(identity, random_states(tc, 15, seed=2, yaw=3.1, rate=20.0))
    assert errs.max() < TOL, errs.max()


def test_step4_cross_term(identity, tc):
    """dV4/dt = W4 - k_Vr sum_i Delta_i . (r_i x rc_i) along the rigid loop (theory §9.4)."""
    for t, x in random_states(tc, 10, seed=3):
        _, _, dV4, W4 = (float(v) for v in identity(t, x))
        d = tc.diagnostics(t, x)
        r = rigid.thrust_directions(x)
        cross_term = sum(d["Delta"][i] @ np.cross(r[i], d["rc"][i]) for i in range(2))
        expected = W4 - G.k_Vr * cross_term
        assert abs(dV4 - expected) <= TOL * (abs(W4) + G.k_Vr * abs(cross_term))
        assert abs(cross_term) > 1e-6  # the term is there to be cancelled


@pytest.mark.parametrize(
    "switch", ["_cancel_step4", "_cancel_yaw", "_feedforward", "_yaw_feedforward"]
)
def test_identity_fails_without_each_cancelling_term(tc, switch):
    broken = TorqueController(P, VEH, G, REF, heading=heading, **{switch: False})
    errs = relative_errors(identity_function(broken), random_states(tc, 10, seed=4))
    assert errs.max() > 1e-3, (switch, errs.max())


def test_the_law_equals_the_generic_construction(tc):
    """Theory §9.6: with g_i = R_i grad_{Omega_i} d(V4 + V_yaw)/dt, the angular acceleration is
    omega_di' - k_w Delta_i - g_i/k_Vw; and a_i = kappa_i h_i in closed form (theory §9.2)."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 48)
    V, _ = tc.graphs.lyapunov(t, x)
    d = tc.graphs.diagnostics(t=t, x=x)
    Delta = d["Delta"]
    V4_yaw = V[4] - 0.5 * tc.gains.k_Vw * ca.dot(Delta, Delta)
    x_dot = tc.graphs.closed_loop(t, x)
    x_dot_no_torque = ca.vertcat(x_dot[XR.pose], ca.DM.zeros(6))  # V4 + V_yaw do not see Omega'
    dV = ca.jtimes(V4_yaw, ca.vertcat(t, x), ca.vertcat(1, x_dot_no_torque))
    grads = [ca.gradient(dV, x[XR.Omega[i]]) for i in range(2)]
    f = ca.Function("generic", [t, x], [*grads, d["angular_acceleration"], d["omega_d_dot"],
                                        Delta, d["a"], d["h"]])  # fmt: skip
    G5 = tc.gains
    for tt, xx in random_states(tc, 10, seed=5):
        g1, g2, acc, wdd, De, a, h = (np.asarray(v, dtype=float).ravel() for v in f(tt, xx))
        R = rigid.rotations(xx)
        for i, g in enumerate((g1, g2)):
            s = PAIR[i]
            generic = wdd[s] - G5.k_w * De[s] - (R[i] @ g) / G5.k_Vw
            np.testing.assert_allclose(acc[s], generic, rtol=0, atol=1e-9 * np.abs(acc[s]).max())
            r = R[i][:, 2]
            psi = heading(tt)[i]
            c = np.array([np.cos(psi), np.sin(psi), 0.0])
            kappa = (r @ c) / np.linalg.norm(c - r * (r @ c))
            np.testing.assert_allclose(a[s], kappa * h[s], atol=1e-12 * (1 + abs(kappa)))


def test_finite_difference_check_along_the_integrated_flow(tc):
    """An independent check of W5 (test only): the central difference of V5 along the
    numerically integrated closed loop. The rate error decays at k_w = 60 1/s, so V5 varies on
    a time scale of about 1/(2 k_w) ~ 8 ms: with a step of 1e-5 s the truncation
    h^2 V5'/6 (third derivative) is about 1e-7 |W5| (1e-3 s gives 2.5e-3, measured); the
    integrator and rounding add ~(rtol + eps) V5 / h, about 1e-10 |W5|."""
    t0, x0 = random_states(tc, 1, seed=6)[0]
    h = 1e-5
    opts = {"method": "DOP853", "rtol": 1e-13, "atol": 1e-13}
    fwd = solve_ivp(tc.closed_loop, (t0, t0 + h), x0, **opts)
    back = solve_ivp(tc.closed_loop, (t0, t0 - h), x0, **opts)
    V_plus = tc.lyapunov(t0 + h, fwd.y[:, -1])[0][4]
    V_minus = tc.lyapunov(t0 - h, back.y[:, -1])[0][4]
    W5 = tc.lyapunov(t0, x0)[1][4]
    fd = (V_plus - V_minus) / (2 * h)
    assert abs(fd - W5) <= 1e-6 * abs(W5), (fd, W5)


def test_equilibrium(tc):
    """On the equilibrium V5 = 0, phi = 0, Delta = 0, R on SO(3), and x*(t) is a solution of the
    closed loop: d/dt x*(t) (exact, by CasADi) equals the closed-loop field at x*(t)."""
    t = ca.SX.sym("t")
    xs = tc.graphs.equilibrium(t)
    residual = ca.Function("r", [t], [ca.jacobian(xs, t) - tc.graphs.closed_loop(t, xs)])
    for tt in (0.0, 2.7, 11.0):
        x = tc.equilibrium(tt)
        d = tc.diagnostics(tt, x)
        assert 0.0 <= d["V"][4] < 1e-9
        assert np.abs(d["phi"]).max() < 1e-12
        assert np.abs(d["Delta"]).max() < 1e-12
        assert rigid.orthogonality_drift(x) < 1e-14
        np.testing.assert_allclose(d["psi_ref"], heading(tt), atol=1e-15)
        assert np.abs(np.asarray(residual(tt))).max() < 1e-11


# --- domain, inputs --------------------------------------------------------------------


def test_domain_errors(tc):
    x = tc.equilibrium(0.0)
    bad = x.copy()
    bad[XR.R1] = bad[XR.R2] = np.diag([1.0, -1.0, -1.0]).ravel()  # r_i = -e3
    with pytest.raises(tb.ThrottleUndefinedError, match="n1 . r1"):
        tc.torque_command(0.0, bad)
    # thrust axis horizontal and along the desired heading c_1 = e1 (psi*_1(0) = 0): a cable
    # tilted toward +x keeps n_1 . r_1 > 0
    n1 = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    zbar = tb.transforms.admissible_state(P, [0, 0, 0], [1, 0, 0], n1, [0, 0, 1],
                                          r=[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # fmt: skip
    x_h = np.concatenate([z_of(zbar), [0, 0, 1, 0, 1, 0, -1, 0, 0], np.eye(3).ravel(), np.zeros(6)])
    with pytest.raises(tb.IllPosedError, match="heading axis of vehicle 1 is undefined"):
        tc.torque_command(0.0, x_h)
    assert tc.margins(0.0, x_h)[1][0] < 1e-12
    with pytest.raises(tb.NonFiniteError, match="x must be finite"):
        tc.torque_command(0.0, np.full(48, np.nan))
    with pytest.raises(ValueError, match=r"x must have shape \(48,\)"):
        tc.torque_command(0.0, np.zeros(30))


#: (keyword arguments of TorqueController, exception type, text its message must contain)
BAD_ARGUMENTS = [
    ({"heading": lambda t: (0.0, 0.0, 0.0)}, ValueError, "heading must return 2 angles"),
    ({"heading": lambda t: (__import__("math").sin(t), 0.0)}, ValueError, "math.* functions"),
    ({"heading": lambda t: (1.0 if t > 0 else 0.0, 0.0)}, ValueError, "CasADi symbol"),
    ({"heading": lambda t: (np.log(t - 1.0), 0.0)}, ValueError, "not finite at t = 0 s"),
    ({"heading": 0.5}, TypeError, "heading must be a callable"),
    ({"vehicles": "x"}, TypeError, "vehicles must be a tetherbar.VehicleParams"),
    ({"gains": None}, TypeError, "gains must be a Gains"),
    # step 5's gains are fields of Gains (checked there, naming the field), and the rate loop
    # must be faster than step 4's attitude loop
    ({"gains": G.replace(k_w=45.0, k_r=45.0)}, ParamsError, "Gains.k_w = 45.0 1/s must exceed"),
    ({"gains": G.replace(k_r=60.0)}, ParamsError, "Gains.k_r = 60.0 1/s"),
]


@pytest.mark.parametrize(("kwargs", "exc", "text"), BAD_ARGUMENTS)
def test_bad_arguments(kwargs, exc, text):
    args = {"params": P, "vehicles": VEH, "gains": G, "reference": REF, **kwargs}
    with pytest.raises(exc) as info:
        TorqueController(**args)
    assert text in str(info.value)
    assert len(str(info.value)) < 500


def test_default_step5_gains_are_faster_than_step4():
    assert G.k_w >= 3 * G.k_r
    # the cancelling terms leave the linearised (attitude error, rate error) pairs overdamped
    assert G.k_Vr / G.k_Vw <= (G.k_w - G.k_r) ** 2 / 4
    assert G.k_Vpsi / G.k_Vw <= (G.k_w - G.k_psi) ** 2 / 4


def test_the_law_reads_step5_gains_from_gains(tc):
    """A different k_w in Gains changes W5 exactly as -k_Vw k_w |Delta|^2 says (the law reads
    its gains from ``gains``; there is no other way to set them)."""
    other = TorqueController(P, VEH, G.replace(k_w=90.0), REF, heading=heading)
    assert other.gains.k_w == 90.0
    t, x = random_states(other, 1, seed=9)[0]
    d = other.diagnostics(t, x)
    rate = float(np.sum(d["Delta"] ** 2))
    W_60 = tc.diagnostics(t, x)["W"][4]
    np.testing.assert_allclose(d["W"][4] - W_60, -G.k_Vw * 30.0 * rate, rtol=1e-9)
    with pytest.raises(TypeError, match="k_w"):
        TorqueController(P, VEH, G, REF, k_w=60.0)  # type: ignore[call-arg]


# --- convergence on the paper's circle ---------------------------------------------------------


def _run_checks(ctrl, sol, identity_fn=None):
    V = np.array([ctrl.lyapunov(t, x)[0] for t, x in zip(sol.t, sol.y.T, strict=True)])
    V5 = V[:, 4]
    # V5 falls along the exact solution; a rise is the integrator's error (~rtol V5(0), x10)
    assert np.all(np.diff(V5) <= 10 * 1e-9 * V5[0]), np.diff(V5).max()
    drift = rigid.orthogonality_drift(sol.y.T)
    assert drift.max() < 1e-9, drift.max()
    taus = np.array([np.linalg.norm(ctrl.torque_command(t, x)[1], axis=1)
                     for t, x in zip(sol.t, sol.y.T, strict=True)])  # fmt: skip
    return V5, drift, taus


def _position_error(t, x):
    return np.linalg.norm(x[XR.z][Z.p] - REF.evaluate(t, 0)["p"][0])


def test_convergence_short(tc, identity):
    """5 s from the paper's initial state (headings off by 0.2 and -0.3 rad): V5 falls, the
    errors fall, R stays on SO(3), torques stay those of a 450-mm class quadrotor."""
    psi0 = np.asarray(heading(0.0)) + [0.2, -0.3]
    x0 = matched_initial_state(tc, SETUP.zbar0, psi0)
    sol, _ = simulate(tc, x0, 5.0, 26)
    V5, drift, taus = _run_checks(tc, sol)
    assert V5[-1] < 1e-3 * V5[0]
    assert _position_error(sol.t[-1], sol.y[:, -1]) < 0.5 * _position_error(0.0, x0)
    phi0 = tc.diagnostics(0.0, x0)["phi"]
    phi = tc.diagnostics(sol.t[-1], sol.y[:, -1])["phi"]
    np.testing.assert_allclose(phi0, [-0.2, 0.3], atol=1e-12)
    assert np.abs(phi).max() < 1e-3 * np.abs(phi0).max()
    assert taus.max() < 2.0  # N m: what four 450-mm-class rotors can give (about 2.5 N m)
    # the identity along the run (rotations and z projected back onto their manifolds, whose
    # drift the weights k_Vr, k_Vpsi would otherwise multiply)
    errs = []
    for t, x in zip(sol.t[1:], sol.y.T[1:], strict=True):
        xp = rigid.project_rotations(x)
        xp[XR.z] = tb.model.project(P, xp[XR.z])
        dV5, W5, _, _ = (float(v) for v in identity(t, xp))
        errs.append(abs(dV5 - W5) / abs(W5))
    assert max(errs) < TOL, max(errs)


@pytest.mark.slow
@pytest.mark.parametrize("compiled", [False, True])
def test_convergence_paper_circle_30s(compiled, capsys):
    ctrl = TorqueController(P, VEH, G, REF, heading=heading, compiled=compiled)
    psi0 = np.asarray(heading(0.0)) + [0.2, -0.3]
    x0 = matched_initial_state(ctrl, SETUP.zbar0, psi0)
    sol, elapsed = simulate(ctrl, x0, SETUP.t_final, 301)
    V5, drift, taus = _run_checks(ctrl, sol)
    x_end = sol.y[:, -1]
    d = ctrl.diagnostics(sol.t[-1], x_end)
    assert _position_error(sol.t[-1], x_end) < 1e-5
    assert np.abs(d["phi"]).max() < 1e-8
    assert V5[-1] < 1e-12 * V5[0]
    with capsys.disabled():
        print(
            f"\n30-s rigid closed loop (compiled={compiled}): {elapsed:.2f} s, "
            f"{sol.nfev} evaluations; |e_p| = {_position_error(sol.t[-1], x_end):.2e} m, "
            f"|phi| = {np.abs(d['phi']).max():.2e} rad, drift {drift.max():.2e}, peak |tau| "
            f"{taus.max(axis=0)} N m"
        )
    if compiled:
        ref = TorqueController(P, VEH, G, REF, heading=heading)
        for t, x in zip(sol.t[::50], sol.y.T[::50], strict=True):
            np.testing.assert_allclose(
                ctrl.torque_command(t, x)[1], ref.torque_command(t, x)[1], rtol=1e-12,
                atol=1e-12,
            )  # fmt: skip
