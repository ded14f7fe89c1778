"""The RotorPy engine: RotorPy's quadrotors on tetherbar's bar and cables, flown by step 5.

Skipped where ``rotorpy`` is not installed (the optional extra ``tetherbar[rotorpy]``), except
the test that its absence is reported with the way to install it.
"""

from __future__ import annotations

import math
import re
import sys

import numpy as np
import pytest

import tetherbar as tb
from tetherbar import rigid
from tetherbar.config import load_scenario
from tetherbar.crosscheck import rotorpy_plant as rp
from tetherbar.sim.rotors import allocation_matrix
from tetherbar.state import PAIR, XR, Z, pair
from tetherbar.symbolic import dynamics as dyn

SCENARIO = load_scenario("paper-circle-rigid")
PARAMS = SCENARIO.params


@pytest.fixture(scope="module")
def rotorpy():
    return pytest.importorskip("rotorpy")


@pytest.fixture(scope="module")
def ctrl():
    return SCENARIO.controller()


@pytest.fixture(scope="module")
def x0(ctrl):
    return SCENARIO.initial_state(ctrl)


def plant(aero: bool, **kw) -> rp.RotorpyPlant:
    return rp.RotorpyOptions(aero=aero, **kw).build(PARAMS)


def off_state(ctrl, rng: np.random.Generator):
    """A 48-state on the manifold near the reference at t = 3 s, with body rates and rotor
    speeds off their desired values (commanded and actual speeds differ), and the joint state
    of it for ``plant``."""
    x = ctrl.equilibrium(3.0)
    x[XR.Omega1] += 0.3 * rng.normal(size=3)
    x[XR.Omega2] += 0.3 * rng.normal(size=3)
    z = x[XR.z].copy()
    z[Z.v1] += 0.4 * rng.normal(size=3)  # a vehicle moving relative to the bar and the air
    x[XR.z] = np.asarray(tb.model.project(PARAMS, z), dtype=float)
    return x, 700.0 + 60.0 * rng.normal(size=8)


# --- RotorPy's vehicle as tetherbar's ---------------------------------------------------------


def test_layout_is_rotorpys_packed_state(rotorpy):
    from rotorpy.vehicles.multirotor import Multirotor

    from tetherbar.crosscheck.rotorpy_vehicle import RP, RP_SIZE

    values = {name: np.arange(20.0)[getattr(RP, name)] + 100 * k for k, name in
              enumerate(RP.names)}  # fmt: skip
    packed = Multirotor._pack_state(values)
    assert packed.shape == (RP_SIZE,)
    for name in RP.names:
        np.testing.assert_array_equal(packed[getattr(RP, name)], values[name])


def test_rotor_geometry_gives_tetherbars_allocation(rotorpy, ctrl):
    """The same rotor speeds give the same thrust and torques in both engines: RotorPy's own
    allocation matrix (f_to_TM) is tetherbar's, and so is its wrench at hover (aero off)."""
    for veh, rot in zip(plant(False).vehicles(ctrl), SCENARIO.rotor_options().rotors, strict=True):
        np.testing.assert_allclose(veh.f_to_TM, allocation_matrix(rot), rtol=1e-14, atol=1e-18)
        w = np.array([700.0, 720.0, 690.0, 710.0])
        F, M = veh.compute_body_wrench(np.zeros(3), w, np.zeros(3))
        expected = allocation_matrix(rot) @ (rot.k_f * w**2)
        np.testing.assert_allclose(np.r_[F[2], M], expected, rtol=1e-12)
        np.testing.assert_allclose(F[:2], 0.0, atol=1e-15)
        assert veh.tau_m == rot.motor_time_constant and veh.g == PARAMS.g


def test_external_force_enters_rotorpys_own_step(rotorpy, ctrl):
    """The subclass's force is in the derivative RotorPy's own step() integrates: rotors
    stopped, a force balancing gravity plus 1.2 N along x gives a = 1.2 N / m along x."""
    veh = plant(False).vehicles(ctrl)[0]
    veh.external_force = np.array([1.2, 0.0, veh.mass * PARAMS.g])
    state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
             "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.zeros(4)}  # fmt: skip
    veh.rotor_speed_min = 0.0
    out = veh.step(state, {"cmd_motor_speeds": np.zeros(4)}, 0.5)
    a = 1.2 / veh.mass
    np.testing.assert_allclose(out["v"], [a * 0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(out["x"], [0.5 * a * 0.25, 0.0, 0.0], atol=1e-12)
    veh.external_force = np.zeros(3)  # without it, the vehicle falls
    out = veh.step(state, {"cmd_motor_speeds": np.zeros(4)}, 0.5)
    np.testing.assert_allclose(out["v"], [0.0, 0.0, -PARAMS.g * 0.5], atol=1e-12)


# --- the coupled vector field -------------------------------------------------------------


@pytest.mark.parametrize("aero", [False, True])
def test_vehicles_accelerate_as_tetherbars_model_says(rotorpy, ctrl, aero):
    """With the forces u_i of RotorPy's rotors and air, each vehicle's acceleration in the joint
    field is tetherbar's model's (the cable force is the model's tension), so the field keeps
    the cables taut: the second derivative of |p_i - p - d_i n|^2 / 2 vanishes."""
    pl = plant(aero, wind=(1.0, -0.5, 0.0))
    evaluate = pl.vector_field(ctrl)
    rng = np.random.default_rng(11)
    for _ in range(3):
        x, w = off_state(ctrl, rng)
        y = pl.joint_state(x, w)
        np.testing.assert_allclose(pl.rigid_state(y), x, atol=2e-15)
        out = evaluate(3.0, y)
        z_dot = np.asarray(dyn.vector_field(PARAMS, x[XR.z], out["u"])).ravel()
        y_dot = out["y_dot"]
        from tetherbar.crosscheck.rotorpy_vehicle import RP

        for i, (sp, sv) in enumerate(((Z.p1, Z.v1), (Z.p2, Z.v2))):
            s_dot = y_dot[rp.JOINT.vehicles[i]]
            np.testing.assert_allclose(s_dot[RP.x], z_dot[sp], rtol=1e-14, atol=1e-14)
            np.testing.assert_allclose(s_dot[RP.v], z_dot[sv], rtol=1e-12, atol=1e-12)
        z = x[XR.z]
        v, om, n = z[Z.v], z[Z.omega], z[Z.n]
        v_dot, om_dot = y_dot[rp.JOINT.v], y_dot[rp.JOINT.omega]
        for i, (d, sp, sv) in enumerate(((PARAMS.d1, Z.p1, Z.v1), (PARAMS.d2, Z.p2, Z.v2))):
            a = z[sp] - z[Z.p] - d * n
            b = z[sv] - v - d * np.cross(om, n)
            b_dot = (y_dot[rp.JOINT.vehicles[i]][RP.v] - v_dot
                     - d * (np.cross(om_dot, n) + np.cross(om, np.cross(om, n))))  # fmt: skip
            assert abs(b_dot @ a + b @ b) < 1e-11 * (1.0 + b @ b)


def test_without_aero_the_wrench_is_the_rotor_plants(rotorpy, ctrl):
    """Aero off, the joint field is tetherbar's rigid-vehicle field (theory §9.1) under the
    rotors' thrust and torques k_f M w^2: the same body-rate derivatives and vehicle
    accelerations."""
    pl = plant(False)
    evaluate = pl.vector_field(ctrl)
    x, w = off_state(ctrl, np.random.default_rng(5))
    out = evaluate(3.0, pl.joint_state(x, w))
    rotors = SCENARIO.rotor_options().rotors
    wrench = [allocation_matrix(rot) @ (rot.k_f * w[rp.ROTORS[i]] ** 2)
              for i, rot in enumerate(rotors)]  # fmt: skip
    U = np.array([wr[0] for wr in wrench])
    tau = np.concatenate([wr[1:] for wr in wrench])
    x_dot = np.asarray(dyn.vector_field_rigid(PARAMS, ctrl.vehicles, x, U, tau)).ravel()
    from tetherbar.crosscheck.rotorpy_vehicle import RP

    for i in range(2):
        s_dot = out["y_dot"][rp.JOINT.vehicles[i]]
        np.testing.assert_allclose(s_dot[RP.w], x_dot[XR.Omega[i]], rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(out["tau"][PAIR[i]], pair(tau)[i], rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(out["y_dot"][rp.JOINT.v], x_dot[XR.z][Z.v], rtol=1e-12)


# --- runs -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_runs(rotorpy, ctrl, x0):
    """1.5 s of the preset on tetherbar's rotor plant and on RotorPy, aero off and on."""
    ref = tb.simulate(SCENARIO.plant_params(), ctrl, x0, 1.5, plant=SCENARIO.rotor_options())
    off = rp.fly_rotorpy(PARAMS, ctrl, x0, 1.5, aero=False)
    on = rp.fly_rotorpy(PARAMS, ctrl, x0, 1.5, aero=True)
    return ref, off, on


def test_without_aero_rotorpy_flies_as_the_rotor_plant(short_runs):
    """The same physics written twice (quaternions and RotorPy's wrench against rotation
    matrices and tetherbar's): over 1.5 s both integrated to rtol = atol = 1e-10, the states agree
    to 1e-7 (measured 5e-10) and the rotor speeds to 1e-4 rad/s (measured 1e-6 of ~700)."""
    ref, off, _ = short_runs
    assert off.status is tb.Status.SUCCESS, off.message
    assert off.t.shape == ref.t.shape == (151,)
    assert np.abs(off.state - ref.state).max() < 1e-7
    assert np.abs(off.rotor_speeds - ref.rotor_speeds).max() < 1e-4
    np.testing.assert_allclose(off.tensions, ref.tensions, atol=1e-5)
    np.testing.assert_allclose(off.torques, ref.torques, atol=1e-5)
    np.testing.assert_allclose(off.V, ref.V, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(off.U, ref.U, atol=1e-5)


def test_aero_run_records_drag_and_stays_on_the_cables(short_runs, x0):
    _, off, on = short_runs
    for res in (off, on):
        assert res.status is tb.Status.SUCCESS, res.message
        n = len(res.t)
        assert res.rigid_state.shape == (n, 48) and res.rotor_speeds.shape == (n, 2, 4)
        np.testing.assert_allclose(res.rigid_state[0], x0, atol=1e-15)
        np.testing.assert_allclose(res.state, rigid.zbar_of(res.rigid_state), atol=0)
        # the cable constraints and the quaternions' norms hold without projection
        assert res.constraint_drift.max() < 1e-9
        assert res.stats["quaternion_drift"] < 1e-9 and res.stats["rotation_drift"] < 1e-12
        assert res.tensions.min() > 1.0
        assert res.stats["rotorpy_version"] == rp.rotorpy_version()
    assert on.stats["aero"] and not off.stats["aero"]
    # the air pushes against the vehicles' motion: the force off the thrust axis opposes v_i
    u = on.u.reshape(-1, 2, 3)
    r = on.r_i
    side = u - np.einsum("nki,nki->nk", u, r)[..., None] * r
    speed = np.linalg.norm(on.v_i, axis=2)
    moving = speed > 0.3
    assert moving.sum() > 50
    along = np.einsum("nki,nki->nk", side, on.v_i)[moving] / speed[moving]
    assert along.max() < 0.0
    side_off = off.u.reshape(-1, 2, 3) - off.U[..., None] * off.r_i
    assert np.abs(side_off).max() < 1e-12  # without aero the force is the thrust
    # and it changes the flight
    assert np.abs(on.state - off.state).max() > 1e-2


def test_aero_effect_is_the_coefficients(rotorpy, ctrl):
    """Aero on with every coefficient zero is aero off (the same field, to rounding); the rotor
    drag alone changes it, on the vehicle that has it (the other one feels it only through the
    cable: its body rates do not)."""
    zero = {k: 0.0 for k in rp.AERO_KEYS}
    drag = dict(zero, k_d=2e-4)
    cases = ((False, None), (True, (zero, zero)), (True, (drag, zero)))
    fields = [plant(aero, wind=(1.0, 0.0, 0.0), coefficients=c).vector_field(ctrl)
              for aero, c in cases]  # fmt: skip
    x, w = off_state(ctrl, np.random.default_rng(3))
    y = plant(True, wind=(1.0, 0.0, 0.0)).joint_state(x, w)  # the wind is in RotorPy's state
    off, on0, on_drag = (f(3.0, y)["y_dot"] for f in fields)
    np.testing.assert_allclose(on0, off, rtol=1e-15, atol=1e-15)
    from tetherbar.crosscheck.rotorpy_vehicle import RP

    dv = on_drag[rp.JOINT.vehicles[0]][RP.v] - off[rp.JOINT.vehicles[0]][RP.v]
    assert np.linalg.norm(dv) > 1e-2  # m/s^2: about 0.2 N on 1.2 kg
    np.testing.assert_allclose(on_drag[rp.JOINT.vehicles[1]][RP.w], off[rp.JOINT.vehicles[1]][RP.w],
                               rtol=1e-14, atol=1e-14)  # fmt: skip


def test_budget_and_statuses_are_the_engines(rotorpy, ctrl, x0):
    res = rp.fly_rotorpy(PARAMS, ctrl, x0, 1.0, max_steps=5)
    assert res.status is tb.Status.BUDGET_EXCEEDED and "max_steps = 5" in res.message
    assert 0.0 < res.t[-1] < 1.0 and len(res.t) == len(res.rotor_speeds)


def test_rate_loop_flies_on_rotorpy(rotorpy, ctrl, x0):
    """Step 4 behind a body-rate loop (the usual deployment) is a torque-level controller too:
    RotorPy flies it, with step 4's V1..V4 recorded."""
    from tetherbar.control import RateLoopController

    loop = RateLoopController(ctrl.step4, ctrl.vehicles, rate_gain=50.0)
    res = rp.fly_rotorpy(PARAMS, loop, x0, 0.2, aero=True)
    assert res.status is tb.Status.SUCCESS, res.message
    assert res.V.shape == (21, 4) and res.torques.shape == (21, 2, 3)
    assert res.constraint_drift.max() < 1e-9


def test_joint_probe_names_the_block(rotorpy, ctrl):
    pl = plant(True)
    y = pl.joint_state(ctrl.equilibrium(0.0), np.full(8, 700.0))
    from tetherbar.crosscheck.rotorpy_vehicle import RP

    y[rp.JOINT.vehicles[1]][RP.q] = np.nan
    y[rp.JOINT.omega] = np.inf
    probe = rp.JointProbe(ctrl.reference, [])
    what, _ = probe.explain(0.0, y)
    assert what == "the state (non-finite in omega, vehicle 2's q)"


# --- bad inputs (table-driven) ----------------------------------------------------------------

BAD = [
    ({"controller": "step4"}, TypeError, "controller"),
    ({"params": "paper"}, TypeError, "params"),
    ({"x0": np.zeros(30)}, ValueError, "x0"),
    ({"t_final": -1.0}, ValueError, "t_final"),
    ({"sample_dt": 0.0}, ValueError, "sample_dt"),
    ({"aero": "yes"}, TypeError, "RotorpyOptions.aero"),
    ({"wind": (1.0, 2.0)}, ValueError, "RotorpyOptions.wind"),
    ({"wind": (1.0, math.nan, 0.0)}, ValueError, "RotorpyOptions.wind"),
    ({"rotors": "default"}, TypeError, "RotorpyOptions.rotors"),
    ({"max_steps": 2.5}, TypeError, "max_steps"),
    ({"progress": 3}, TypeError, "progress"),
    ({"coefficients": {"k_d": 1e-4}}, TypeError, "RotorpyOptions.coefficients"),
    ({"coefficients": ({"k_x": 1.0}, None)}, ValueError, "RotorpyOptions.coefficients[0]"),
    ({"coefficients": (None, {"k_d": -1e-4})}, ValueError, "RotorpyOptions.coefficients[1]['k_d']"),
    (
        {"coefficients": (None, {"c_Dx": "big"})},
        TypeError,
        "RotorpyOptions.coefficients[1]['c_Dx']",
    ),
]


@pytest.mark.parametrize(("change", "error", "key"), BAD, ids=[b[2] + str(i) for i, b in
                                                               enumerate(BAD)])  # fmt: skip
def test_bad_inputs_name_the_argument(rotorpy, ctrl, x0, change, error, key):
    kw = {"params": PARAMS, "controller": ctrl, "x0": x0, "t_final": 0.1}
    if change.get("controller") == "step4":
        change = {"controller": ctrl.step4}
    kw.update(change)
    with pytest.raises(error, match=re.escape(key)):
        rp.fly_rotorpy(kw.pop("params"), kw.pop("controller"), kw.pop("x0"), kw.pop("t_final"),
                       **kw)  # fmt: skip


def test_method_other_than_dop853_is_refused(rotorpy, ctrl):
    args = rp.RunArguments(t_final=1.0)
    with pytest.raises(ValueError, match="method = 'RK45'"):
        rp.RotorpyOptions().check_run(ctrl, "RK45", args)


def test_missing_rotorpy_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "rotorpy", None)
    with pytest.raises(ImportError, match=r"pip install 'tetherbar\[rotorpy\]'"):
        rp.load_rotorpy()


# --- the paper's circle, 30 s, aero on and off (slow) -------------------------------------------


@pytest.mark.slow
def test_paper_circle_with_and_without_aero(rotorpy, ctrl, x0):
    """The preset's 30 s. Aero off: tetherbar's rotor plant's result (1.35e-6 m at the end).
    Aero on: the drag the law does not model leaves a tracking error of the order of a tenth
    of the circle's radius (measured 0.74 m at the end), the cables taut throughout."""
    off = rp.fly_rotorpy(PARAMS, ctrl, x0, 30.0, aero=False)
    on = rp.fly_rotorpy(PARAMS, ctrl, x0, 30.0, aero=True)
    for res in (off, on):
        assert res.status is tb.Status.SUCCESS, res.message
        assert res.constraint_drift.max() < 1e-9 and res.tensions.min() > 1.0
    e_off = np.linalg.norm(off.e_p[-1])
    e_on = np.linalg.norm(on.e_p[-1])
    assert e_off < 1e-5
    assert 0.05 < e_on < 1.5 and e_on > 1e4 * e_off
