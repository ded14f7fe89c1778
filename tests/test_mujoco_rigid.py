"""MuJoCo with rigid vehicles (issue 11, item 5): the model, the 48-state conversions, the
open-loop agreement with tetherbar's rigid model, and step 5 flying MuJoCo.

Tolerances, and where they come from (measured with MuJoCo 4.0.1: the open-loop and 30-s
figures are printed by ``benchmarks/mujoco_rigid.py``, the 1-s ones by the runs of these tests;
the open loop over 0.5 s from :func:`wobbling_inputs`, tetherbar by DOP853 at
rtol = atol = 1e-13):

- open loop, inputs held over 0.01 s (both engines apply the same piecewise-constant inputs, so
  what remains is MuJoCo's RK4): positions agree to 3.9e-8, 2.4e-9, 1.6e-10, 1.0e-11 m at
  dt = 1e-2, 5e-3, 2.5e-3, 1.25e-3 s (ratios of 16: fourth order), and level off near 1.5e-12 m
  (tetherbar's tolerances and the 1e-12 inertia fractions of the model) from 1e-3 s on.
- open loop, smooth inputs (MuJoCo holds them at each step's midpoint): 1.6e-6, 4.0e-7,
  9.9e-8 m at 2e-3, 1e-3, 5e-4 s: second order, the hold's.
- closed loop, the paper's circle: MuJoCo's loop holds each command over ``control_dt`` where
  tetherbar's is continuous, so the difference is first order in ``control_dt``: over 1 s,
  ``|e_p|`` differs by 1.8e-4, 9.0e-5, 4.5e-5 m at 2e-3, 1e-3, 5e-4 s. Over 30 s (slow test)
  both converge: final ``|e_p|`` 1.3e-7 m (tetherbar), 1.4e-7 m (MuJoCo, law at 1 kHz).
- slack cables (vehicles on free joints, tendons): the tendons stretch by 3.2e-7 m at
  dt = 5e-4 s, and the run stays within 3.0e-6 m of the rigid variant's over 1 s.
"""

from __future__ import annotations

import numpy as np
import pytest
from _shared import VEHICLES

import tetherbar as tb
from tetherbar import rigid
from tetherbar.sim.protocol import PlantSpec
from tetherbar.sim.rotors import RotorOptions, allocation_matrix
from tetherbar.state import XR

mujoco = pytest.importorskip(
    "mujoco", reason="the mujoco wheel is not installed (pip install 'tetherbar[mujoco]')"
)

from tetherbar.crosscheck import (  # noqa: E402
    MujocoOptions,
    MujocoRigidOptions,
    fly_rigid_mujoco,
)
from tetherbar.crosscheck.rigid_mjcf import rigid_model_xml  # noqa: E402
from tetherbar.crosscheck.rigid_plant import (  # noqa: E402
    MujocoRigidPlant,
    check_inputs,
    rigid_open_loop_agreement,
    run_rigid_open_loop,
    wobbling_inputs,
)

PAPER = tb.SystemParams.paper()
#: A full (non-diagonal) inertia, to check that MuJoCo reads fullinertia in tetherbar's order.
SKEWED = tb.VehicleParams(
    inertia=([[0.012, 0.001, -0.0005], [0.001, 0.013, 0.0008], [-0.0005, 0.0008, 0.022]],
             (0.015, 0.015, 0.0275))
)  # fmt: skip


def random_rigid_state(params, rng, moving=True):
    """An admissible 48-state with random rotations (and random velocities and body rates, or
    at rest)."""
    n1 = np.array([0.2, -0.1, 1.0]) + 0.2 * rng.normal(size=3)
    n2 = np.array([-0.1, 0.2, 1.0]) + 0.2 * rng.normal(size=3)
    n = np.array([1.0, 0.0, 0.0]) + 0.2 * rng.normal(size=3)
    rates = {k: rng.normal(size=3) if moving else np.zeros(3)
             for k in ("v", "omega", "omega1", "omega2")}  # fmt: skip
    z = tb.transforms.admissible_state(
        params, rng.normal(size=3), n / np.linalg.norm(n), n1 / np.linalg.norm(n1),
        n2 / np.linalg.norm(n2), **rates,
    )  # fmt: skip
    Rs = []
    for _ in range(2):
        q, _r = np.linalg.qr(rng.normal(size=(3, 3)))
        Rs.append(q * np.sign(np.linalg.det(q)))
    Omega = rng.normal(size=6) if moving else np.zeros(6)
    return np.concatenate([z, Rs[0].ravel(), Rs[1].ravel(), Omega])


# --- the model and the conversions ------------------------------------------------------------


def test_model_has_the_vehicles_mass_and_full_inertia():
    m = mujoco.MjModel.from_xml_string(rigid_model_xml(PAPER, SKEWED))
    for i, mass in enumerate((PAPER.m1, PAPER.m2)):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"vehicle{i + 1}")
        assert m.body_mass[b] == pytest.approx(mass, rel=1e-15)
        np.testing.assert_allclose(m.body_ipos[b], 0.0, atol=0)  # centre of mass at the joint
        # MuJoCo keeps the principal moments and axes: R diag(I) R^T must give J_i back
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.body_iquat[b])
        R = R.reshape(3, 3)
        np.testing.assert_allclose(R @ np.diag(m.body_inertia[b]) @ R.T, SKEWED.J_array(i),
                                   rtol=0, atol=1e-15)  # fmt: skip
    assert m.nu == 8 and m.nv == 6 + 4 * 3  # bar free joint, two cable and two vehicle balls


def test_mujoco_body_frame_velocity_convention():
    """MuJoCo's free and ball joints take their angular velocity in the child's (body) frame,
    tetherbar's convention for Omega_i: a body turned by R with qvel's rate w has the
    world-frame rate R w (mj_objectVelocity, world frame)."""
    xml = """<mujoco><worldbody>
      <body name="free"><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="1 2 2.5"/></body>
      <body name="ball"><joint type="ball"/><inertial pos="0 0 0" mass="1" diaginertia="1 2 2.5"/>
      </body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    q = np.array([0.8, 0.2, -0.4, 0.4])
    q /= np.linalg.norm(q)
    w = np.array([0.3, -1.1, 0.7])
    d.qpos[3:7], d.qvel[3:6] = q, w  # free joint: position, quaternion; linear, angular
    d.qpos[7:11], d.qvel[6:9] = q, w  # ball joint
    mujoco.mj_forward(m, d)
    out = np.zeros(6)
    for name in ("free", "ball"):
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, out, 0)
        R = d.xmat[b].reshape(3, 3)
        np.testing.assert_allclose(out[:3], R @ w, atol=1e-15)
        assert not np.allclose(out[:3], w, atol=1e-3)  # the world frame differs here


@pytest.mark.parametrize("variant", ["rigid", "slack"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_state_round_trip(seed, variant):
    """set_state then state gives x back to rounding, for random rotations and body rates
    (vehicles on ball joints at rigid cables' ends, or on free joints)."""
    x = random_rigid_state(PAPER, np.random.default_rng(seed))
    plant = MujocoRigidPlant(PAPER, SKEWED, variant)
    plant.set_state(x)
    np.testing.assert_allclose(plant.state(), x, rtol=0, atol=1e-13)


def test_inputs_are_a_thrust_along_body_z_and_torques_in_the_body_frame():
    """At a state at rest, MuJoCo's vehicle accelerations under (U, tau) are tetherbar's rigid
    model's: the linear ones under the thrusts U_i R_i e3, the angular ones R_i Omega_i' with
    J_i Omega_i' = tau_i (a full J_1, rotations at random)."""
    x = random_rigid_state(PAPER, np.random.default_rng(5), moving=False)
    U, tau = np.array([14.0, 17.0]), np.array([[0.1, -0.2, 0.05], [-0.3, 0.1, 0.02]])
    plant = MujocoRigidPlant(PAPER, SKEWED)
    plant.set_state(x)
    plant.apply(U, tau)
    mujoco.mj_forward(plant.model, plant.data)
    mujoco.mj_rnePostConstraint(plant.model, plant.data)
    f = tb.model.vector_field_rigid(PAPER, SKEWED, x, U, tau)
    a_tb = tb.state.vehicle_velocities(f[XR.z])  # z' holds the vehicles' accelerations there
    acc = np.zeros(6)
    for i, body in enumerate(plant.base.vehicle_ids):
        # world frame, at the centre of mass: (angular, linear), the linear one plus g e3
        mujoco.mj_objectAcceleration(plant.model, plant.data, mujoco.mjtObj.mjOBJ_BODY, body,
                                     acc, 0)  # fmt: skip
        R = rigid.rotations(x)[i]
        # 1e-9: the 1e-12 inertia fractions of the model, against accelerations of order 10
        np.testing.assert_allclose(acc[:3], R @ f[XR.Omega[i]], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(acc[3:] - [0, 0, PAPER.g], a_tb[i], rtol=1e-9, atol=1e-9)
    assert np.abs(f[XR.Omega1]).max() > 1.0  # the torques turn the vehicles


def test_rotor_sites_give_the_rotor_plants_allocation():
    """Four rotor thrusts applied by MuJoCo at their sites (the geometry tetherbar.sim.rotors
    documents: arms at 45 + 90 j deg, alternate spins) move the vehicles as the thrust and
    torques (U, tau) = M f of that plant's allocation matrix do in tetherbar's model."""
    x = random_rigid_state(PAPER, np.random.default_rng(11), moving=False)
    rotors = RotorOptions.for_system(PAPER)
    plant = MujocoRigidPlant(PAPER, SKEWED, rotors=rotors)
    plant.set_state(x)
    f = np.array([[3.0, 4.5, 2.0, 5.0], [6.0, 3.5, 4.0, 2.5]])  # N, all different
    plant.apply_rotors(f)
    mujoco.mj_forward(plant.model, plant.data)
    mujoco.mj_rnePostConstraint(plant.model, plant.data)
    wrench = np.array([allocation_matrix(rotors.rotors[i]) @ f[i] for i in range(2)])
    np.testing.assert_allclose(plant.thrusts(), f.sum(axis=1), rtol=1e-15)
    field = tb.model.vector_field_rigid(PAPER, SKEWED, x, wrench[:, 0], wrench[:, 1:])
    acc = np.zeros(6)
    for i, body in enumerate(plant.base.vehicle_ids):
        mujoco.mj_objectAcceleration(plant.model, plant.data, mujoco.mjtObj.mjOBJ_BODY, body,
                                     acc, 0)  # fmt: skip
        R = rigid.rotations(x)[i]
        np.testing.assert_allclose(acc[:3], R @ field[XR.Omega[i]], rtol=1e-9, atol=1e-9)
    assert np.abs(wrench[:, 1:]).min() > 1e-3  # every torque component is exercised


def test_tensions_match_the_model():
    """MuJoCo's tensions (from its own accelerations) are companion eq. (8)'s under u_i =
    U_i r_i, to rounding."""
    x = random_rigid_state(PAPER, np.random.default_rng(7))
    U, tau = np.array([14.0, 17.0]), np.array([[0.1, -0.2, 0.05], [-0.3, 0.1, 0.02]])
    plant = MujocoRigidPlant(PAPER, VEHICLES)
    plant.set_state(x)
    r = rigid.thrust_directions(x)
    u = np.concatenate([U[0] * r[0], U[1] * r[1]])
    expected = tb.model.tensions(PAPER, x[XR.z], u)
    # the 1e-12 inertia fractions of the model (rigid_mjcf) set the level: 1e-9 N is 1e-9 relative
    np.testing.assert_allclose(plant.tensions(U, tau), expected, rtol=1e-9, atol=1e-9)


# --- open loop ----------------------------------------------------------------------------------

X0, INPUTS = wobbling_inputs(PAPER, VEHICLES)


def test_open_loop_agrees_to_1e_10_m_at_a_millisecond():
    res = rigid_open_loop_agreement(PAPER, VEHICLES, X0, INPUTS, t_final=0.5, dt=1e-3,
                                    rtol=1e-13, atol=1e-13)  # fmt: skip
    # RK4 at 1e-3 s gives ~5e-12 m (the 1.25e-3 s figure 1e-11 m over (1.25)^4), above a floor
    # of ~1.5e-12 m: 1e-10 m leaves a margin of 20; the issue asks for about 1e-8 m
    assert res.max_position_difference < 1e-10
    assert res.max_rotation_difference < 1e-10
    assert res.max_rate_difference < 1e-9  # rates: a tenfold larger figure (5.9e-11 measured)
    assert res.max_tension_difference < 1e-9  # 6.4e-11 N measured
    assert res.rotation_drift < 1e-12  # tetherbar's R_i, integrated with no projection
    # the motion is not trivial: the vehicles turn by tenths of a radian, the cables stay taut
    turn = np.abs(rigid.rotations(res.state_tetherbar[-1]) - rigid.rotations(X0)).max()
    assert turn > 0.1
    assert res.summary()["max_position_difference_m"] == res.max_position_difference


def test_open_loop_error_falls_at_fourth_order():
    """Held inputs: the error is RK4's, so halving dt divides it by 16 (asserted: by more than
    2^3.5 = 11.3 each time, from 1e-2 s down to 2.5e-3 s, well above the 1.5e-12 m floor)."""
    errors = [
        rigid_open_loop_agreement(
            PAPER, VEHICLES, X0, INPUTS, t_final=0.5, dt=dt, rtol=1e-13, atol=1e-13
        ).max_position_difference  # fmt: skip
        for dt in (1e-2, 5e-3, 2.5e-3)
    ]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert (ratios > 2**3.5).all(), (errors, ratios)
    assert (ratios < 2**4.5).all(), (errors, ratios)  # and not faster: it is RK4's error


def test_open_loop_smooth_inputs_second_order():
    """Smooth inputs held at each step's midpoint (MuJoCo has no input between steps): second
    order in dt (ratios of 4 measured; asserted between 2^1.7 and 2^2.3)."""
    errors = [
        rigid_open_loop_agreement(
            PAPER, VEHICLES, X0, INPUTS, t_final=0.5, dt=dt, input_dt=None
        ).max_position_difference  # fmt: skip
        for dt in (2e-3, 1e-3)
    ]
    assert 2**1.7 < errors[0] / errors[1] < 2**2.3, errors
    assert errors[1] < 1e-6  # 4.0e-7 m measured


def test_open_loop_run_records_the_inputs_held():
    run = run_rigid_open_loop(PAPER, VEHICLES, X0, INPUTS, 0.05, dt=1e-3, sample_dt=0.01,
                              input_dt=0.02)  # fmt: skip
    assert run.state.shape == (6, 48) and run.tau.shape == (6, 2, 3)
    for k, t in enumerate(run.t):
        U, tau = INPUTS(np.floor(t / 0.02 + 1e-9) * 0.02)
        np.testing.assert_array_equal(run.U[k], U)
        np.testing.assert_array_equal(run.tau[k], tau)
    assert (run.tensions > 1.0).all()  # taut


# --- closed loop --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def circle():
    """The preset paper-circle-rigid's law and start (the desired body rates at t = 0), and
    tetherbar's own 1-s rigid run of it (the ideal rigid plant)."""
    sc = tb.config.load_scenario("paper-circle-rigid")
    tc = sc.controller()
    x0 = sc.initial_state(tc)
    return tc, x0, tb.simulate(sc.params, tc, x0, 1.0)


def test_closed_loop_follows_tetherbars_run(circle):
    tc, x0, ref = circle
    runs = {cdt: fly_rigid_mujoco(tc.params, tc, x0, 1.0, dt=5e-4, control_dt=cdt)
            for cdt in (2e-3, 1e-3)}  # fmt: skip
    diff = {}
    for cdt, res in runs.items():
        assert res.status is tb.Status.SUCCESS, res.message
        assert res.rigid_state.shape == (101, 48) and res.torques.shape == (101, 2, 3)
        assert res.V.shape == (101, 5) and res.stats["steps"] == 2000
        np.testing.assert_allclose(res.rigid_state[0], x0, atol=1e-13)
        np.testing.assert_allclose(res.state, rigid.zbar_of(res.rigid_state), atol=0)
        diff[cdt] = np.linalg.norm(res.e_p - ref.e_p, axis=1).max()
        # the recorded commands are the law's at the samples (the samples fall on updates)
        U, tau = tc.torque_command(res.t[50], res.rigid_state[50])
        np.testing.assert_allclose(res.torques[50], tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(res.U[50], U, rtol=1e-12)
        assert res.stats["rotation_drift"] < 1e-14  # MuJoCo's unit quaternions
    # the hold over control_dt is the difference, first order: halving it halves it (0.50
    # measured); 9.0e-5 m at 1e-3 s (asserted: 2e-4 m)
    assert 0.4 < diff[1e-3] / diff[2e-3] < 0.6, diff
    assert diff[1e-3] < 2e-4
    res = runs[1e-3]
    np.testing.assert_allclose(res.tensions, ref.tensions, atol=2e-4)  # 8.6e-5 N measured
    np.testing.assert_allclose(res.omega_r, rigid.world_rates(res.rigid_state), atol=1e-14)


def test_slack_cables_fly_like_rigid_ones_while_taut(circle):
    """Vehicles on free joints tied by tendons: while the cables are taut they stretch by
    about 3e-7 m at dt = 5e-4 s (the tendon's stiffness follows the step, solref = 2 dt), and
    the run stays within 3.0e-6 m of the rigid variant's (asserted: 1e-5 m; 1.1e-7 m at 1e-4 s)."""
    tc, x0, _ = circle
    runs = {c: fly_rigid_mujoco(tc.params, tc, x0, 1.0, dt=5e-4, control_dt=1e-3, cables=c)
            for c in ("rigid", "slack")}  # fmt: skip
    slack = runs["slack"]
    assert slack.status is tb.Status.SUCCESS, slack.message
    assert slack.stats["slack_intervals"] == [] and slack.stats["plant"].endswith("slack")
    assert 0.0 < slack.stats["max_cable_stretch_m"] < 1e-6
    assert np.linalg.norm(slack.e_p - runs["rigid"].e_p, axis=1).max() < 1e-5
    # the tensions after the first 0.05 s, in which the stiff tendons take up the load
    np.testing.assert_allclose(slack.tensions[5:], runs["rigid"].tensions[5:], atol=1e-4)


@pytest.mark.parametrize("stop", [False, True])
def test_a_slack_start_is_reported(circle, stop):
    """Vehicle 1 starts 5 cm nearer its attachment point than l1: cable 1 is slack from t = 0,
    snaps taut within 0.1 s (flown on), or the run stops there (stop_on_slack)."""
    tc, x0, _ = circle
    x = x0.copy()
    z = x[XR.z]
    attach = tb.state.bar_position(z) + tc.params.d1 * tb.state.bar_direction(z)
    p1 = tb.state.vehicle_positions(z)[0]
    x[XR.z] = tb.state.z_from_blocks(
        tb.state.bar_position(z), tb.state.bar_direction(z),
        [attach + (p1 - attach) * (1.0 - 0.05 / tc.params.l1), tb.state.vehicle_positions(z)[1]],
        tb.state.bar_velocity(z), tb.state.bar_angular_velocity(z),
        tb.state.vehicle_velocities(z),
    )  # fmt: skip
    with pytest.raises(ValueError, match="x0 is not an admissible state"):
        fly_rigid_mujoco(tc.params, tc, x, 0.2, dt=5e-4)  # the rigid cables cannot start there
    res = fly_rigid_mujoco(tc.params, tc, x, 0.2, dt=5e-4, control_dt=1e-3, cables="slack",
                           stop_on_slack=stop)  # fmt: skip
    assert res.status is tb.Status.CABLE_SLACK
    first = res.stats["slack_intervals"][0]
    assert first[0] == 1 and first[1] == 0.0 and first[3] == pytest.approx(0.45, abs=1e-9)
    assert "cable 1 went slack" in res.message
    if stop:
        assert len(res.t) == 1 and first[2] is None and "the run stopped there" in res.message
    else:
        assert len(res.t) == 21 and 0.0 < first[2] < 0.1  # taut again within 0.1 s


def test_closed_loop_on_rotors_follows_tetherbars_rotor_plant(circle):
    """The preset's rotors on MuJoCo (each rotor's thrust and drag at its site; the rotor
    plant's allocation and 40-ms motor lag) against tetherbar's rotor plant, 1 s. The law's
    hold over control_dt is the difference, larger than with exact torques because the law
    acts through the motors' lag: 7.0e-3 m in e_p at 1e-3 s (1.5e-3 m at 2.5e-4 s: first
    order), asserted below 1.5e-2 m."""
    tc, x0, _ = circle
    rotors = tb.config.load_scenario("paper-circle-rigid").rotor_options()
    ref = tb.simulate(tc.params, tc, x0, 1.0, plant=rotors)
    res = fly_rigid_mujoco(tc.params, tc, x0, 1.0, dt=5e-4, control_dt=1e-3, rotors=rotors)
    assert res.status is tb.Status.SUCCESS, res.message
    assert res.rotor_speeds.shape == (101, 2, 4)
    rot = rotors.rotors[0]
    assert rot.speed_min - 1e-9 <= res.rotor_speeds.min() <= res.rotor_speeds.max() <= rot.speed_max
    assert np.linalg.norm(res.e_p - ref.e_p, axis=1).max() < 1.5e-2
    np.testing.assert_allclose(res.tensions, ref.tensions, atol=3e-2)  # 1.2e-2 N measured
    # the same samples have their yaw torque cut (2 of 101), within one sample
    for key in ("yaw_saturated_fraction", "roll_pitch_saturated_fraction"):
        assert abs(res.stats[key] - ref.stats[key]) <= 1.0 / 101 + 1e-12, key
    assert res.stats["yaw_saturated_fraction"] > 0.0


def test_closed_loop_leaves_the_domain_with_its_status(circle):
    """A start with vehicle 1's thrust axis pointing at the bar: n1 . r1 < 0, the throttle is
    undefined at t = 0; the run stops there with THROTTLE_UNDEFINED and keeps that sample."""
    tc, x0, _ = circle
    zbar = rigid.zbar_of(x0)
    n1 = tb.state.cable_directions(tb.transforms.to_cascade(tc.params, tb.state.z_of(zbar)))[0]
    r = tb.state.thrust_directions(zbar).copy()
    r[0] = -n1
    x_bad = rigid.rigid_state(tb.state.with_thrust_directions(zbar, r))
    res = fly_rigid_mujoco(tc.params, tc, x_bad, 0.1, dt=1e-3)
    assert res.status is tb.Status.THROTTLE_UNDEFINED, res.message
    assert "n1 . r1" in res.message and "t = 0.0000 s" in res.message
    assert len(res.t) == 1


def test_options_are_a_plant_spec_and_refuse_what_mujoco_cannot_honour(circle):
    tc, x0, _ = circle
    opts = MujocoRigidOptions(dt=1e-3)
    assert isinstance(opts, PlantSpec)
    opts.check_run(tc, None, RunArgs())  # accepted
    with pytest.raises(ValueError, match="method"):
        opts.check_run(tc, "DOP853", RunArgs())
    with pytest.raises(ValueError, match="rtol"):
        opts.check_run(tc, None, RunArgs(rtol=1e-6))
    np.testing.assert_array_equal(opts.initial_state(tc.params, x0), x0)


class RunArgs:
    """The checked arguments of a run, as tetherbar.simulate hands them to a PlantSpec."""

    def __init__(self, **changes):
        self.t_final, self.sample_dt, self.rtol, self.atol = 0.1, 0.01, 1e-10, 1e-10
        self.max_step, self.dt = np.inf, 0.01
        self.__dict__.update(changes)

    def budget(self):
        return tb.sim.events.Budget(None, None)


BAD = [
    (lambda tc, x0: MujocoOptions(dt=1e-3).check_run(tc, None, RunArgs()), TypeError,
     "MujocoRigidOptions"),
    # (callable, exception, what the message must name)
    (lambda tc, x0: MujocoRigidOptions(dt=-1e-3), ValueError, "MujocoRigidOptions.dt"),
    (lambda tc, x0: MujocoRigidOptions(dt=1e-3, control_dt=1.5e-3), ValueError,
     "MujocoRigidOptions.control_dt"),
    (lambda tc, x0: MujocoRigidOptions(vehicles="heavy"), TypeError,
     "MujocoRigidOptions.vehicles"),
    (lambda tc, x0: MujocoRigidOptions(cables="elastic"), ValueError,
     "MujocoRigidOptions.cables"),
    (lambda tc, x0: MujocoRigidOptions(slack_tolerance=0.0), ValueError,
     "MujocoRigidOptions.slack_tolerance"),
    (lambda tc, x0: MujocoRigidOptions(stop_on_slack=1), TypeError,
     "MujocoRigidOptions.stop_on_slack"),
    (lambda tc, x0: MujocoRigidPlant(PAPER, VEHICLES, "elastic"), ValueError, "variant"),
    (lambda tc, x0: MujocoRigidOptions(rotors="quad"), TypeError, "MujocoRigidOptions.rotors"),
    (lambda tc, x0: MujocoRigidPlant(PAPER, VEHICLES, rotors=4), TypeError, "rotors"),
    (lambda tc, x0: MujocoRigidPlant(PAPER, VEHICLES).apply_rotors(np.ones((2, 4))),
     ValueError, "apply(U, tau)"),
    (lambda tc, x0: MujocoRigidPlant(PAPER, VEHICLES, rotors=RotorOptions()).apply(
        np.ones(2), np.zeros((2, 3))), ValueError, "apply_rotors(f)"),
    (lambda tc, x0: fly_rigid_mujoco(tc.params, tc.step4, x0, 0.1), TypeError,
     "TorqueController"),
    (lambda tc, x0: fly_rigid_mujoco(tc.params, tc, x0[:30], 0.1), ValueError, "x0"),
    (lambda tc, x0: fly_rigid_mujoco(tc.params, tc, 2.0 * x0, 0.1), ValueError, "x0"),
    (lambda tc, x0: fly_rigid_mujoco(tc.params, tc, x0, -1.0), ValueError, "t_final"),
    (lambda tc, x0: fly_rigid_mujoco(tc.params, tc, x0, 0.1, dt=1e-3, sample_dt=1.5e-3),
     ValueError, "sample_dt"),
    (lambda tc, x0: fly_rigid_mujoco(tc.params, tc, x0, 0.1, max_wall_time=0.0), ValueError,
     "max_wall_time"),
    (lambda tc, x0: fly_rigid_mujoco("paper", tc, x0, 0.1), TypeError, "params"),
    (lambda tc, x0: MujocoRigidPlant(PAPER, "default"), TypeError, "vehicles"),
    (lambda tc, x0: check_inputs(lambda t: (np.ones(3), np.zeros(6)), 0.5), ValueError,
     "inputs(0.5)"),
    (lambda tc, x0: check_inputs(lambda t: 1.0, 0.5), ValueError, "inputs(0.5)"),
    (lambda tc, x0: run_rigid_open_loop(PAPER, VEHICLES, X0, INPUTS, 0.1, dt=1e-3,
                                        input_dt=1.5e-3), ValueError, "input_dt"),
]  # fmt: skip


@pytest.mark.parametrize("make, error, name", BAD)
def test_bad_inputs_are_refused_naming_them(circle, make, error, name):
    tc, x0, _ = circle
    with pytest.raises(error) as info:
        make(tc, x0)
    message = str(info.value)
    assert name in message
    assert "Traceback" not in message and len(message) < 600


@pytest.mark.slow
def test_step5_flies_mujoco_on_the_paper_circle(circle):
    """30 s of the preset's circle on MuJoCo (RK4 at 5e-4 s, the law at 1 kHz) and on
    tetherbar's ideal rigid plant: both SUCCESS, both converge (final |e_p| 1.3e-7 m in
    tetherbar, 1.4e-7 m in MuJoCo at dt = 1e-4 s), the same minimum tension."""
    tc, x0, _ = circle
    ref = tb.simulate(tc.params, tc, x0, 30.0)
    res = fly_rigid_mujoco(tc.params, tc, x0, 30.0, dt=5e-4, control_dt=1e-3)
    assert ref.status is tb.Status.SUCCESS and res.status is tb.Status.SUCCESS, res.message
    e_ref, e_mj = (np.linalg.norm(r.e_p[-1]) for r in (ref, res))
    assert e_ref < 1e-6 and e_mj < 1e-6, (e_ref, e_mj)
    assert np.linalg.norm(res.e_p[0]) > 1.0  # from the paper's start, over a metre away
    phi = tc.diagnostics(res.t[-1], res.rigid_state[-1])["phi"]
    assert np.abs(phi).max() < 1e-6
    assert res.tensions.min() == pytest.approx(ref.tensions.min(), abs=1e-3)
    assert res.V[-1, 4] < 1e-6 * res.V[0, 4]
    # the hold at 1 kHz: the runs differ by about 3e-4 m along the way (first order)
    assert np.linalg.norm(res.e_p - ref.e_p, axis=1).max() < 1e-3


@pytest.mark.slow
def test_step5_flies_mujocos_rotors_on_the_paper_circle(circle):
    """30 s on MuJoCo's rotors (law at 1 kHz) and on tetherbar's rotor plant: both SUCCESS,
    final |e_p| 1.35e-6 m (tetherbar) and 1.6e-6 m (MuJoCo), minimum tension 1.88 and 1.84 N."""
    tc, x0, _ = circle
    rotors = tb.config.load_scenario("paper-circle-rigid").rotor_options()
    ref = tb.simulate(tc.params, tc, x0, 30.0, plant=rotors)
    res = fly_rigid_mujoco(tc.params, tc, x0, 30.0, dt=5e-4, control_dt=1e-3, rotors=rotors)
    assert ref.status is tb.Status.SUCCESS and res.status is tb.Status.SUCCESS, res.message
    assert np.linalg.norm(res.e_p[-1]) < 1e-5 and np.linalg.norm(ref.e_p[-1]) < 1e-5
    assert res.tensions.min() > 1.5 and abs(res.tensions.min() - ref.tensions.min()) < 0.1
