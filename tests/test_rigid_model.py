"""The rigid-vehicle model (theory §9.1): its vector field, SO(3), Euler's equations, inputs.

Tolerances: the vector field is compared with the 24-state model to rounding (1e-12 relative
to the entries' scale); integrated quantities (orthogonality, energy, angular momentum, the
closed-form spin of a symmetric body) to the integrator's tolerance, ``rtol = atol = 1e-11``
over a few seconds, with a factor 100 for the accumulation over the steps.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

import tetherbar as tb
from tetherbar import rigid
from tetherbar.model import vector_field_rigid
from tetherbar.rigid import VehicleParams
from tetherbar.state import XR, ZBAR, thrust_directions

P = tb.SystemParams.paper()
VEH = VehicleParams()
RTOL = 1e-11


def random_rigid_state(rng: np.random.Generator, params: tb.SystemParams = P) -> np.ndarray:
    """An admissible z, random rotations (scipy's uniform sampler) and body rates."""
    units = [u / np.linalg.norm(u) for u in rng.normal(size=(3, 3))]
    z = tb.transforms.admissible_state(
        params, rng.normal(size=3), *units, v=rng.normal(size=3), omega=rng.normal(size=3),
        omega1=rng.normal(size=3), omega2=rng.normal(size=3),
    )  # fmt: skip
    Rs = Rotation.random(2, random_state=rng).as_matrix()
    return np.concatenate([z, Rs[0].ravel(), Rs[1].ravel(), 3.0 * rng.normal(size=6)])


def test_layout_and_accessors():
    rng = np.random.default_rng(0)
    x = random_rigid_state(rng)
    R = rigid.rotations(x)
    assert R.shape == (2, 3, 3)
    np.testing.assert_array_equal(R[0], x[24:33].reshape(3, 3))  # row-major
    np.testing.assert_array_equal(R[1], x[33:42].reshape(3, 3))
    np.testing.assert_array_equal(rigid.body_rates(x), x[42:48].reshape(2, 3))
    np.testing.assert_array_equal(rigid.thrust_directions(x)[1], R[1][:, 2])
    np.testing.assert_array_equal(rigid.heading_axes(x)[0], R[0][:, 0])
    np.testing.assert_allclose(rigid.world_rates(x)[1], R[1] @ x[45:48], rtol=1e-14)
    zbar = rigid.zbar_of(x)
    np.testing.assert_array_equal(zbar[:24], x[:24])  # the documented layout, literally
    np.testing.assert_array_equal(zbar[27:30], R[1][:, 2])
    assert (XR.R1, XR.R2, XR.Omega1, XR.Omega2) == (
        slice(24, 33),
        slice(33, 42),
        slice(42, 45),
        slice(45, 48),
    )
    # time-major arrays
    xs = np.stack([x, random_rigid_state(rng)])
    assert rigid.rotations(xs).shape == (2, 2, 3, 3)
    assert rigid.zbar_of(xs).shape == (2, 30)
    assert rigid.orthogonality_drift(xs).shape == (2,)
    assert (XR.z, XR.R1, XR.R2, XR.Omega1, XR.Omega2) == (
        slice(0, 24), slice(24, 33), slice(33, 42), slice(42, 45), slice(45, 48),
    )  # fmt: skip


@pytest.mark.parametrize("seed", range(5))
def test_translation_is_the_24_state_model_with_u_i_along_r_i(seed):
    rng = np.random.default_rng(seed)
    x = random_rigid_state(rng)
    U = rng.uniform(5.0, 30.0, 2)
    tau = rng.normal(size=(2, 3))
    xd = vector_field_rigid(P, VEH, x, U, tau)
    r = rigid.thrust_directions(x)
    zd = tb.model.vector_field(P, x[XR.z], np.concatenate([U[0] * r[0], U[1] * r[1]]))
    np.testing.assert_allclose(xd[XR.z], zd, rtol=0, atol=1e-12 * (1 + np.abs(zd).max()))
    # the step-4 (underactuated) field sees the same z' and r_i' = varpi_i x r_i
    w = rigid.world_rates(x)
    zbd = tb.model.vector_field_underactuated(P, rigid.zbar_of(x), U, w)
    R_dot = [xd[s].reshape(3, 3) for s in XR.R]
    np.testing.assert_allclose(R_dot[0][:, 2], zbd[ZBAR.r1], atol=1e-12 * 10)
    np.testing.assert_allclose(R_dot[1][:, 2], zbd[ZBAR.r2], atol=1e-12 * 10)
    # heading axes turn with the same world rate: b_i' = varpi_i x b_i
    b = rigid.heading_axes(x)
    np.testing.assert_allclose(R_dot[1][:, 0], np.cross(w[1], b[1]), atol=1e-11)


def test_euler_equations_with_torque():
    rng = np.random.default_rng(7)
    J1 = np.array([[0.02, 0.001, -0.002], [0.001, 0.03, 0.0005], [-0.002, 0.0005, 0.04]])
    veh = VehicleParams(inertia=(J1, (0.01, 0.012, 0.02)))
    x = random_rigid_state(rng)
    tau = rng.normal(size=(2, 3))
    xd = vector_field_rigid(P, veh, x, [10.0, 12.0], tau)
    for i, J in enumerate((J1, np.diag([0.01, 0.012, 0.02]))):
        Om = x[XR.Omega[i]]
        # J Omega' + Omega x J Omega = tau, the Euler equations
        np.testing.assert_allclose(J @ xd[XR.Omega[i]] + np.cross(Om, J @ Om), tau[i], atol=1e-13)


def _integrate_free(veh, x0, t_final):
    f = tb.model._rigid_field_function(P, veh)
    zero_tau = np.zeros(6)
    return solve_ivp(
        lambda t, x: np.asarray(f(x, [0.0, 0.0], zero_tau)).ravel(), (0.0, t_final), x0,
        method="DOP853", rtol=RTOL, atol=RTOL, dense_output=True,
    )  # fmt: skip


def test_torque_free_body_conserves_energy_momentum_and_stays_on_SO3():
    """A tumbling asymmetric body (near its unstable middle axis): energy, world angular
    momentum and R^T R = I are kept to the integrator's accuracy."""
    J = np.array([0.01, 0.02, 0.025])
    veh = VehicleParams(inertia=(J, J * 1.3))
    rng = np.random.default_rng(3)
    x0 = random_rigid_state(rng)
    x0[XR.Omega1] = [0.1, 6.0, 0.2]  # near the intermediate axis: the body flips (Dzhanibekov)
    x0[XR.Omega2] = [4.0, -3.0, 2.0]
    sol = _integrate_free(veh, x0, 3.0)
    assert sol.success
    xs = sol.y.T
    Js = (np.diag(J), np.diag(J * 1.3))
    for i in range(2):
        R = rigid.rotations(xs)[:, i]
        Om = xs[:, XR.Omega[i]]
        energy = 0.5 * np.einsum("ni,ij,nj->n", Om, Js[i], Om)
        L = np.einsum("nij,jk,nk->ni", R, Js[i], Om)
        np.testing.assert_allclose(energy, energy[0], rtol=100 * RTOL)
        np.testing.assert_allclose(
            L, np.broadcast_to(L[0], L.shape), atol=100 * RTOL * np.abs(L[0]).max()
        )
    # the body did flip: Omega_2 of vehicle 1 changed sign (a test that the run is non-trivial)
    assert xs[:, 43].min() < 0 < xs[:, 43].max()
    assert rigid.orthogonality_drift(xs).max() < 100 * RTOL


def test_symmetric_body_spin_matches_the_closed_form():
    """J = diag(a, a, c): Omega_3 is constant and (Omega_1, Omega_2) turns at
    lambda = (c - a)/a Omega_3 (the body-frame precession): Omega_1' = -lambda Omega_2,
    Omega_2' = lambda Omega_1."""
    a, c = 0.012, 0.022
    veh = VehicleParams(inertia=((a, a, c), (a, a, c)))
    x0 = random_rigid_state(np.random.default_rng(5))
    x0[XR.Omega1] = [1.5, -0.5, 8.0]
    x0[XR.Omega2] = [0.0, 2.0, -3.0]
    T = 2.0
    sol = _integrate_free(veh, x0, T)
    for i in range(2):
        O1, O2, O3 = x0[XR.Omega[i]]
        lam = (c - a) / a * O3
        exact = np.array(
            [O1 * np.cos(lam * T) - O2 * np.sin(lam * T),
             O1 * np.sin(lam * T) + O2 * np.cos(lam * T), O3]
        )  # fmt: skip
        np.testing.assert_allclose(
            sol.y[XR.Omega[i], -1], exact, atol=100 * RTOL * np.abs(exact).max()
        )


def test_numpy_and_casadi_agree():
    rng = np.random.default_rng(11)
    x, U, tau = ca.SX.sym("x", 48), ca.SX.sym("U", 2), ca.SX.sym("tau", 2, 3)
    expr = vector_field_rigid(P, VEH, x, U, tau)
    assert isinstance(expr, ca.SX) and expr.shape == (48, 1)
    f = ca.Function("f", [x, U, tau], [expr])
    for _ in range(3):
        xa = random_rigid_state(rng)
        Ua, ta = rng.uniform(5, 20, 2), rng.normal(size=(2, 3))
        sym = np.asarray(f(xa, Ua, ta)).ravel()
        num = vector_field_rigid(P, VEH, xa, Ua, ta)
        np.testing.assert_allclose(num, sym, rtol=1e-14, atol=1e-14)
        # tau as (6,) or (2, 3): the same field
        np.testing.assert_array_equal(vector_field_rigid(P, VEH, xa, Ua, ta.ravel()), num)


def test_rigid_state_builds_rotations_with_the_heading():
    zbar = tb.paper.initial_state(P)
    zbar[ZBAR.r1] = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    x = rigid.rigid_state(zbar, headings=(0.7, -2.0), Omega=[[1, 2, 3], [4, 5, 6]])
    R = rigid.rotations(x)
    assert rigid.orthogonality_drift(x) < 1e-15
    assert np.all(np.linalg.det(R) > 0.999999)
    np.testing.assert_allclose(R[:, :, 2], thrust_directions(zbar), atol=1e-15)
    for i, psi in enumerate((0.7, -2.0)):
        b = R[i][:, 0]
        c = np.array([np.cos(psi), np.sin(psi), 0.0])
        # b is the projection of c onto the plane normal to r, normalised
        pc = c - R[i][:, 2] * (R[i][:, 2] @ c)
        np.testing.assert_allclose(b, pc / np.linalg.norm(pc), atol=1e-15)
    np.testing.assert_array_equal(rigid.body_rates(x).ravel(), [1, 2, 3, 4, 5, 6])


def test_project_rotations():
    rng = np.random.default_rng(2)
    x = random_rigid_state(rng)
    np.testing.assert_allclose(rigid.project_rotations(x), x, atol=1e-15)  # a fixed point
    bad = x.copy()
    bad[XR.R1.start : XR.R2.stop] += 1e-4 * rng.normal(size=18)
    assert rigid.orthogonality_drift(bad) > 1e-5
    fixed = rigid.project_rotations(bad)
    assert rigid.orthogonality_drift(fixed) < 1e-15
    assert np.all(np.linalg.det(rigid.rotations(fixed)) > 0)
    assert np.abs(fixed - x).max() < 1e-3  # moved by O(perturbation)
    np.testing.assert_array_equal(fixed[XR.z], bad[XR.z])
    np.testing.assert_array_equal(rigid.body_rates(fixed), rigid.body_rates(bad))
    # the polar factor is the nearest rotation: closer than the Gram-Schmidt orthonormalisation
    M = bad[XR.R1].reshape(3, 3)
    q, rr = np.linalg.qr(M)
    q = q * np.sign(np.diag(rr))
    assert np.linalg.norm(rigid.rotations(fixed)[0] - M) <= np.linalg.norm(q - M) + 1e-15


def test_default_vehicles():
    v = VehicleParams()
    np.testing.assert_allclose(v.J_array(0), np.diag([0.012, 0.012, 0.022]), rtol=1e-14)
    np.testing.assert_allclose(v.J_array(1), np.diag([0.015, 0.015, 0.0275]), rtol=1e-14)
    assert VehicleParams.for_system(P) == v
    assert v.rotors is None
    assert hash(v) == hash(VehicleParams())
    with pytest.raises(AttributeError):
        v.inertia = ((1, 1, 1), (1, 1, 1))  # type: ignore[misc]


_SPD = [[0.02, 0.001, 0.0], [0.001, 0.02, 0.0], [0.0, 0.0, 0.03]]

#: (inertia argument, exception type, text its message must contain)
BAD_INERTIAS = [
    ((0.01, 0.01, 0.02), ValueError, "VehicleParams.inertia must be a pair"),
    ("abc", ValueError, "VehicleParams.inertia must be a pair"),
    (((0.01, 0.01), (0.01, 0.01, 0.02)), ValueError, "VehicleParams.inertia[0]"),
    (((0.01, 0.01, 0.02), "xyz"), TypeError, "VehicleParams.inertia[1]"),
    (((0.01, 0.01, 0.02), (0.01, {}, 0.02)), TypeError, "VehicleParams.inertia[1]"),
    (((0.01, 0.01, 0.02), (0.01, None, 0.02)), ValueError,
     "VehicleParams.inertia[1] must be finite"),
    (((0.01, np.nan, 0.02), _SPD), ValueError, "finite"),
    (((0.01, 0.01, -0.02), _SPD), ValueError, "positive definite"),
    (((0.01, 0.01, 0.0), _SPD), ValueError, "positive definite"),
    ((_SPD, [[0.02, 0.005, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.03]]), ValueError, "symmetric"),
    ((_SPD, [[0.02, 0.05, 0.0], [0.05, 0.02, 0.0], [0.0, 0.0, 0.03]]), ValueError,
     "positive definite"),
    (((0.01, 0.01, 0.05), _SPD), ValueError, "triangle inequality"),
    (((1e-8, 1e-8, 1.5e-8), _SPD), ValueError, "principal moments in"),
    (((1e5, 1e5, 1e5), _SPD), ValueError, "principal moments in"),
    ((np.ones(10**6), _SPD), ValueError, "VehicleParams.inertia[0]"),
]  # fmt: skip


@pytest.mark.parametrize(("inertia", "exc", "text"), BAD_INERTIAS)
def test_bad_inertias(inertia, exc, text):
    with pytest.raises(exc) as info:
        VehicleParams(inertia=inertia)
    message = str(info.value)
    assert text in message
    assert len(message) < 400  # a huge value is never echoed in full


def test_bad_field_arguments():
    rng = np.random.default_rng(0)
    x = random_rigid_state(rng)
    with pytest.raises(ValueError, match="tau must have shape"):
        vector_field_rigid(P, VEH, x, [1.0, 1.0], np.zeros(3))
    with pytest.raises(ValueError, match="x must have shape"):
        vector_field_rigid(P, VEH, x[:30], [1.0, 1.0], np.zeros(6))
    with pytest.raises(ValueError, match="U must have shape"):
        vector_field_rigid(P, VEH, x, [1.0], np.zeros(6))
    with pytest.raises(ValueError, match="x must be finite"):
        vector_field_rigid(P, VEH, np.full(48, np.nan), [1.0, 1.0], np.zeros(6))
    with pytest.raises(TypeError, match="vehicles must be"):
        vector_field_rigid(P, None, x, [1.0, 1.0], np.zeros(6))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="r must be a unit vector"):
        rigid.rotation_from_thrust([0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="heading psi = 0 rad is undefined"):
        rigid.rotation_from_thrust([1.0, 0.0, 0.0], 0.0)
    with pytest.raises(ValueError, match="headings must have shape"):
        rigid.rigid_state(tb.paper.initial_state(P), headings=(0.0,))
