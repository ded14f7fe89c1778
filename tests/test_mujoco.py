"""The MuJoCo cross-check (issue 5): open-loop agreement, closed loop on MuJoCo, slack cables.

Tolerances, and where they come from (measured with ``benchmarks/mujoco_crosscheck.py``, MuJoCo
4.0.1, RK4 at 1e-4 s):

- open loop, rigid cables, 2 s of the perturbed-hover force history from a tilted, moving
  state: positions agree to 4.0e-9 m and tensions to 2.3e-8 N. What remains is the force's
  hold over each step (at its midpoint value: second order, 4.0e-7 m at a 1e-3 s step), not
  MuJoCo's RK4. The issue expects 1e-7 m and 1e-4 N: those are asserted (margins of 25 and
  4000 over the measurement).
- closed loop, the paper's exact-mode circle: the MuJoCo loop holds each command over its 1e-4 s
  step (zero-order hold) where tetherbar's loop is continuous; the difference is first order in
  the step (halving it halves the difference). Measured over 1.5 s: 4.2e-5 m in ``e_p``,
  4.4e-4 deg in ``theta``, 2.8e-5 N in the tensions (after the first 0.1 s, in which MuJoCo's
  stiff soft cables take up the load: 0.05 N at t = 0); over 3 s: 5.3e-5 m, 1.7e-3 deg,
  1.7e-4 N. Asserted over 1.5 s: 2e-4 m, 1e-2 deg, 3e-4 N (margins of 5, 20 and 10 over the
  1.5 s figures, of 4, 6 and 2 over the 3 s ones).
"""

from __future__ import annotations

import sys
import warnings

import casadi as ca
import numpy as np
import pytest
from conftest import scale_of, systems
from hypothesis import given, settings

import tetherbar as tb

pytest.importorskip(
    "mujoco", reason="the mujoco wheel is not installed (pip install 'tetherbar[mujoco]')"
)

from tetherbar import crosscheck as mp  # noqa: E402

PAPER = tb.SystemParams.paper()


def moving_state(params: tb.SystemParams) -> np.ndarray:
    """A tilted, moving, admissible state (cables off vertical, every velocity non-zero)."""
    n1 = np.array([0.3, 0.2, 0.9])
    n2 = np.array([-0.2, 0.1, 0.95])
    return tb.transforms.admissible_state(
        params,
        [0.0, 0.0, 1.0],
        [1.0, 0.0, 0.0],
        n1 / np.linalg.norm(n1),
        n2 / np.linalg.norm(n2),
        v=[0.3, -0.2, 0.1],
        omega=[0.0, 0.5, -0.4],
        omega1=[0.4, -0.3, 0.0],
        omega2=[-0.2, 0.6, 0.1],
    )


# --- the model and the conversions ------------------------------------------------------------


@settings(max_examples=25)
@given(systems())
def test_state_round_trip_and_instantaneous_tensions(system):
    """z -> MuJoCo -> z is the identity, and MuJoCo's tensions at a state are eq. (8)'s.

    The tensions at one instant compare MuJoCo's recursive Newton-Euler with the closed form of
    companion eq. (8): no integration involved, so only rounding separates them (the rigid
    variant's only model difference, the vehicles' 1e-12 relative inertia, is below it).
    """
    params, z = system
    u = np.concatenate([[0.3, -0.2, params.m1 * params.g], [-0.1, 0.4, params.m2 * params.g]])
    plant = mp.MujocoPlant(params, "rigid")
    plant.set_state(z)
    scale = scale_of(z)
    np.testing.assert_allclose(plant.state(), z, rtol=0, atol=1e-12 * scale)
    T = tb.model.tensions(params, z, u)
    np.testing.assert_allclose(plant.tensions(u), T, rtol=1e-7, atol=1e-7 * scale_of(T, u))
    slack = mp.MujocoPlant(params, "slack")
    slack.set_state(z)
    np.testing.assert_allclose(slack.state(), z, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(slack.cable_lengths(), [params.l1, params.l2], rtol=1e-12)


def test_model_xml_names_every_part():
    xml = mp.model_xml(PAPER, "rigid")
    for name in ("bar", "cable1", "cable2", "vehicle1", "vehicle2", "attach1", "attach2"):
        assert f'name="{name}"' in xml
    assert 'integrator="RK4"' in xml and 'contact="disable"' in xml and "damping" not in xml
    assert "<tendon>" not in xml and "<tendon>" in mp.model_xml(PAPER, "slack")
    with pytest.raises(ValueError, match="variant must be 'rigid' or 'slack'"):
        mp.model_xml(PAPER, "elastic")


def test_missing_mujoco_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ImportError, match=r"pip install 'tetherbar\[mujoco\]'"):
        mp.MujocoPlant(PAPER)


# --- open loop ------------------------------------------------------------------------------


def test_open_loop_agreement_at_the_issue_tolerances():
    """2 s of hover forces plus sinusoids on every axis, from a tilted, moving state."""
    res = mp.open_loop_agreement(
        PAPER, moving_state(PAPER), mp.perturbed_hover_forces(PAPER), t_final=2.0, dt=1e-4
    )
    assert res.t[-1] == pytest.approx(2.0)
    assert res.tension_range[0] > 0.5  # taut throughout: the model's domain
    # the run moves: the comparison is not of two resting states
    start, end = res.state_tetherbar[0], res.state_tetherbar[-1]
    travel = max(
        np.abs(tb.state.bar_position(end) - tb.state.bar_position(start)).max(),
        np.abs(tb.state.vehicle_positions(end) - tb.state.vehicle_positions(start)).max(),
    )
    assert travel > 0.1
    assert res.max_position_difference < 1e-7
    assert res.max_direction_difference < 1e-7
    assert res.max_tension_difference < 1e-4


def test_open_loop_agreement_other_parameters():
    """A heavy bar on light vehicles, one long and one short cable."""
    params = tb.SystemParams(m=2.0, J=0.1, m1=0.6, m2=0.9, d1=0.2, d2=-0.7, l1=1.2, l2=0.4)
    res = mp.open_loop_agreement(
        params,
        moving_state(params),
        mp.perturbed_hover_forces(params, amplitude=1.0, seed=3),
        t_final=0.5,
    )
    assert res.tension_range[0] > 0.0
    assert res.max_position_difference < 1e-7
    assert res.max_tension_difference < 1e-4


def push_vehicle_1_down(params: tb.SystemParams):
    """Hover forces, but vehicle 1 pushed down at 15 N for the first 0.2 s."""
    u0 = tb.transforms.hover_forces(params)

    def u(t: float) -> np.ndarray:
        out = u0.copy()
        if t < 0.2:
            out[2] = -15.0
        return out

    return u


def test_slack_variant_lets_a_pushed_cable_go_slack():
    """Vehicle 1 accelerates down faster than its attachment point can follow: slack."""
    z0 = tb.transforms.hover_state(PAPER)
    slack = mp.run_open_loop(PAPER, z0, push_vehicle_1_down(PAPER), 0.15, variant="slack")
    assert slack.went_slack
    first = slack.slack[0]
    assert first.cable == 1 and first.t_start < 2e-3
    assert first.min_length < PAPER.l1 - 0.05
    during = (slack.t > 0.01) & (slack.t < 0.15)
    assert np.abs(slack.tensions[during, 0]).max() < 1e-6  # a slack cable carries nothing
    assert np.all(slack.cable_lengths[during, 0] < PAPER.l1)
    # the rigid cable instead pushes (a negative tension, as companion eq. (8) says)
    rigid = mp.run_open_loop(PAPER, z0, push_vehicle_1_down(PAPER), 0.15, variant="rigid")
    assert not rigid.went_slack
    assert rigid.tensions[during, 0].max() < 0.0
    T_model = np.array(
        [tb.model.tensions(PAPER, z, u) for z, u in zip(rigid.state, rigid.u, strict=True)]
    )
    np.testing.assert_allclose(rigid.tensions, T_model, rtol=0, atol=1e-6)


# --- closed loop ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_exact():
    s = tb.paper.setup("exact")
    ctrl = tb.Controller(s.params, s.gains, s.reference, mode="exact")
    return s, ctrl


def test_closed_loop_on_mujoco_tracks_like_tetherbar(paper_exact):
    """tetherbar's controller flying MuJoCo (slack-capable cables) vs flying its own plant."""
    s, ctrl = paper_exact
    t_final = 1.5
    own = tb.simulate(s.params, ctrl, s.zbar0, t_final)
    mj = mp.fly_mujoco(s.params, ctrl, s.zbar0, t_final, variant="slack")
    assert own.status is tb.Status.SUCCESS
    assert mj.status is tb.Status.SUCCESS, mj.message
    assert mj.stats["slack_intervals"] == []
    assert mj.d_i == own.d_i == (s.params.d1, s.params.d2)  # the result's n_i need them
    assert mj.stats["max_cable_stretch_m"] < 1e-6
    np.testing.assert_allclose(mj.t, own.t, atol=1e-12)
    # the scenario starts far from its reference (|e_p| = 2 m, theta = 180 deg) and closes in
    assert np.linalg.norm(own.e_p[0]) - np.linalg.norm(own.e_p[-1]) > 0.1
    ep_diff = np.linalg.norm(mj.e_p - own.e_p, axis=1)
    assert ep_diff.max() < 2e-4
    assert np.degrees(np.abs(mj.theta - own.theta)).max() < 1e-2
    assert abs(np.linalg.norm(mj.e_p[-1]) - np.linalg.norm(own.e_p[-1])) < 2e-4
    # tensions: MuJoCo's stiff soft cables need a few steps to take up the load at t = 0
    after = mj.t >= 0.1
    np.testing.assert_allclose(mj.tensions[after], own.tensions[after], rtol=0, atol=3e-4)


def test_closed_loop_reports_a_slack_cable_and_flies_through_it(paper_exact):
    """Vehicle 1 starts moving down at 1 m/s toward the bar: its cable goes slack at once."""
    s, ctrl = paper_exact
    zbar0 = s.zbar0.copy()
    zbar0[tb.state.ZBAR.v1] = [0.0, 0.0, -1.0]
    res = mp.fly_mujoco(s.params, ctrl, zbar0, 0.3, variant="slack")
    assert res.status is tb.Status.CABLE_SLACK
    assert res.t_event is not None and res.t_event < 1e-3
    assert "cable 1 went slack" in res.message
    intervals = res.stats["slack_intervals"]
    assert intervals[0][0] == 1 and intervals[0][2] is not None  # re-tensioned
    assert res.t[-1] == pytest.approx(0.3)  # flown through
    stopped = mp.fly_mujoco(s.params, ctrl, zbar0, 0.3, variant="slack", stop_on_slack=True)
    assert stopped.status is tb.Status.CABLE_SLACK
    assert stopped.t[-1] == pytest.approx(stopped.t_event)


class ReversedThrust1(tb.Controller):
    """The paper's controller, but vehicle 1 thrusts 15 N down along its ``r1``."""

    def vehicle_command(self, t, zbar):
        U, omega_r = super().vehicle_command(t, zbar)
        return np.array([-15.0, U[1]]), omega_r


def test_a_pushing_rigid_cable_is_reported():
    """The rigid variant cannot go slack, but says when its cable pushed (``T_i <= 0``)."""
    s = tb.paper.setup("exact")
    ctrl = ReversedThrust1(s.params, s.gains, s.reference)
    rigid = mp.fly_mujoco(s.params, ctrl, s.zbar0, 0.1, variant="rigid")
    assert rigid.status is tb.Status.CABLE_SLACK
    assert "the rigid cable 1 pushed" in rigid.message
    assert rigid.tensions[1:, 0].max() < 0.0 and rigid.t[-1] == pytest.approx(0.1)
    slack = mp.fly_mujoco(s.params, ctrl, s.zbar0, 0.1, variant="slack")
    assert slack.status is tb.Status.CABLE_SLACK and "cable 1 went slack" in slack.message
    assert np.abs(slack.tensions[1:, 0]).max() < 1e-6


def _off_manifold(zbar: np.ndarray) -> np.ndarray:
    """The state with vehicle 1 raised 1 cm: its cable is longer than l1."""
    out = zbar.copy()
    out[tb.state.ZBAR.p1] = tb.state.vehicle_positions(zbar)[0] + [0.0, 0.0, 0.01]
    return out


def _nearer(zbar: np.ndarray) -> np.ndarray:
    """Vehicle 1 moved 5 cm toward its attachment point (a slack cable, not a longer one)."""
    out = zbar.copy()
    a1 = tb.state.vehicle_positions(zbar)[0] - tb.state.bar_position(zbar)
    a1 = a1 - PAPER.d1 * tb.state.bar_direction(zbar)
    out[tb.state.ZBAR.p1] = tb.state.vehicle_positions(zbar)[0] - 0.1 * a1
    return out


#: Bad arguments of the MuJoCo entry points: (id, function, keyword changes or a state
#: transformation, the exception, what its message must contain).
BAD_ARGUMENTS = [
    ("control_dt not a multiple", "fly", {"control_dt": 1.5e-4}, ValueError,
     "control_dt must be a positive multiple of dt"),
    ("control_dt a string", "fly", {"control_dt": "1e-3"}, TypeError, "control_dt"),
    ("zbar0 of a z", "fly", {"zbar0": tb.state.z_of}, ValueError,
     r"zbar0 must have shape \(30,\)"),
    ("controller not a Controller", "fly", {"controller": object()}, TypeError,
     "controller must be a tetherbar.Controller"),
    ("params not SystemParams", "fly", {"params": {"m": 1.0}}, TypeError, "params"),
    ("variant unknown", "fly", {"variant": "elastic"}, ValueError, "variant must be"),
    ("t_final negative", "fly", {"t_final": -1.0}, ValueError, "t_final"),
    ("t_final not a number", "fly", {"t_final": "1"}, TypeError, "t_final"),
    ("dt zero", "fly", {"dt": 0.0}, ValueError, "dt"),
    ("more steps than MAX_SAMPLES", "fly", {"t_final": 1e3}, ValueError, "MuJoCo steps"),
    ("sample_dt not a multiple", "fly", {"sample_dt": 1.5e-4}, ValueError, "sample_dt"),
    ("slack_tolerance negative", "fly", {"slack_tolerance": -1e-6}, ValueError,
     "slack_tolerance"),
    ("rigid start off the manifold", "fly", {"zbar0": _off_manifold, "variant": "rigid"},
     ValueError, "zbar0 is not an admissible state"),
    ("slack start with a cable too long", "fly", {"zbar0": _off_manifold}, ValueError,
     "zbar0 cannot start the slack variant"),
    ("open loop off the manifold", "open", {"z0": _off_manifold}, ValueError,
     "z0 is not an admissible state"),
    ("open loop t_final NaN", "open", {"t_final": float("nan")}, ValueError, "t_final"),
    ("agreement rtol zero", "agree", {"rtol": 0.0}, ValueError, "rtol"),
    ("force history of the wrong shape", "open", {"force_history": lambda t: np.zeros(5)},
     ValueError, r"force_history\(0.0\) must return"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("entry", "changes", "exc", "match"),
    [case[1:] for case in BAD_ARGUMENTS],
    ids=[case[0] for case in BAD_ARGUMENTS],
)
def test_bad_arguments_are_refused_by_name(paper_exact, capsys, entry, changes, exc, match):
    s, ctrl = paper_exact
    if entry == "fly":
        kwargs = {"params": s.params, "controller": ctrl, "zbar0": s.zbar0, "t_final": 0.1}
        run = mp.fly_mujoco
        state_key = "zbar0"
    else:
        hover = tb.transforms.hover_state(PAPER)
        kwargs = {"params": PAPER, "z0": hover, "force_history": mp.perturbed_hover_forces(PAPER),
                  "t_final": 0.1}  # fmt: skip
        run = mp.run_open_loop if entry == "open" else mp.open_loop_agreement
        state_key = "z0"
    for key, value in changes.items():
        if key == state_key and callable(value):
            value = value(kwargs[state_key])  # a transformation of the valid state
        kwargs[key] = value
    with pytest.raises(exc, match=match):
        run(**kwargs)
    assert "Traceback" not in capsys.readouterr().err


def test_slack_variant_starts_with_a_vehicle_nearer_than_its_cable(paper_exact):
    """The slack variant takes a vehicle nearer than l_i (the rigid one refuses it)."""
    s, ctrl = paper_exact
    zbar0 = _nearer(s.zbar0)
    res = mp.fly_mujoco(s.params, ctrl, zbar0, 0.02, variant="slack")
    assert res.status is tb.Status.CABLE_SLACK and res.t_event == 0.0
    with pytest.raises(ValueError, match="cable 1 must have its length l1"):
        mp.fly_mujoco(s.params, ctrl, zbar0, 0.02, variant="rigid")


def test_a_control_law_leaving_its_domain_ends_with_the_margin_message(paper_exact):
    """Thrust direction 1 just below the plane normal to its cable: n1 . r1 < 0,
    THROTTLE_UNDEFINED with the margins table's message (as tetherbar's own plant gives)."""
    s, ctrl = paper_exact
    zbar0 = s.zbar0.copy()
    r1 = np.array([1.0, 0.0, -0.01])  # the cables are vertical at the start
    zbar0[tb.state.ZBAR.r1] = r1 / np.linalg.norm(r1)
    own = tb.simulate(s.params, ctrl, zbar0, 0.05)
    res = mp.fly_mujoco(s.params, ctrl, zbar0, 0.05, variant="rigid")
    assert res.status is own.status is tb.Status.THROTTLE_UNDEFINED
    text = "n1 . r1 reached 0: the throttle law of vehicle 1 is undefined"
    assert text in res.message and text in own.message
    assert res.t_event == 0.0 and res.t[-1] == 0.0


def test_a_non_finite_reference_ends_with_non_finite_naming_it(paper_exact):
    """The reference's height is NaN from 0.01 s on: the controller's NonFiniteError is
    ``NON_FINITE`` (not an integrator failure), and the message names the reference, as
    tetherbar's own plants do."""
    s, _ = paper_exact
    nan_height = tb.reference.PoseReference(
        position=lambda t: [2.0 + 0.0 * t, 0.0 * t, ca.if_else(t < 0.01, 0.5, np.nan)],
        direction=lambda t: [1.0 + 0.0 * t, 0.0 * t, 0.0 * t],
        check_times=[0.0],
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.control.WellPosednessWarning)
        ctrl = tb.Controller(s.params, s.gains, nan_height)
    res = mp.fly_mujoco(s.params, ctrl, s.zbar0, 0.05, variant="rigid")
    assert res.status is tb.Status.NON_FINITE
    assert res.t_event == pytest.approx(0.01)
    assert "NON_FINITE at t = 0.0100 s" in res.message and "the reference" in res.message
    # the samples kept are those with finite outputs: up to 0 s, as tetherbar's own plant
    own = tb.simulate(s.params, ctrl, s.zbar0, 0.05)
    assert own.status is res.status and res.t[-1] == own.t[-1] == 0.0
    assert np.isfinite(res.e_p).all() and np.isfinite(res.state).all()


# --- MuJoCo as a plant of tb.simulate --------------------------------------------------------


def test_simulate_flies_mujoco_as_fly_mujoco_does(paper_exact):
    """``tb.simulate(..., plant=MujocoOptions(...))`` is the loop of ``fly_mujoco``: the same
    numbers to the bit, the same status, message and statistics."""
    s, ctrl = paper_exact
    options = mp.MujocoOptions(dt=1e-3, cables="rigid", control_dt=2e-3)
    seen: list[float] = []
    res = tb.simulate(s.params, ctrl, s.zbar0, 0.1, plant=options, progress=seen.append)
    ref = mp.fly_mujoco(s.params, ctrl, s.zbar0, 0.1, variant="rigid", dt=1e-3, control_dt=2e-3)
    assert res.status is ref.status is tb.Status.SUCCESS and res.message == ref.message
    for name in ("t", "state", "U", "omega_r", "u", "tensions", "e_p", "theta", "V", "W"):
        np.testing.assert_array_equal(getattr(res, name), getattr(ref, name), err_msg=name)
    assert res.stats["plant"] == "mujoco-rigid" and res.stats["control_dt"] == 2e-3
    assert res.stats["steps"] == 100 and len(seen) == 100 and seen[-1] == pytest.approx(0.1)


def test_simulate_on_mujoco_stops_at_the_wall_time_budget_keeping_the_samples(paper_exact):
    s, ctrl = paper_exact
    res = tb.simulate(
        s.params, ctrl, s.zbar0, 0.1, plant=mp.MujocoOptions(dt=1e-3), max_wall_time=1e-9
    )
    assert res.status is tb.Status.BUDGET_EXCEEDED and "max_wall_time" in res.message
    assert len(res.t) >= 1 and np.isfinite(res.state).all()


class PlainPD:
    """A controller that is not a tetherbar.Controller (hover thrust, no turning)."""

    def vehicle_command(self, t, zbar):
        return np.array([3.0, 3.0]), np.zeros((2, 3))


#: Arguments of ``tb.simulate`` a MuJoCo run cannot honour: (id, keyword changes, the
#: exception, what its message must contain).
BAD_SIMULATE_ON_MUJOCO = [
    ("method", {"method": "RK45"}, ValueError, "method = 'RK45' cannot be used with MujocoOptions"),
    ("rtol", {"rtol": 1e-6}, ValueError, "rtol = 1e-06 cannot be used with MujocoOptions"),
    ("atol", {"atol": 1e-6}, ValueError, "atol"),
    ("max_step", {"max_step": 0.1}, ValueError, "max_step"),
    ("Euler dt", {"dt": 0.02}, ValueError, "dt = 0.02 cannot be used with MujocoOptions"),
    ("max_steps too few", {"max_steps": 10}, ValueError, "max_steps"),
    ("sample_dt not a multiple", {"sample_dt": 1.5e-4}, ValueError, "sample_dt"),
    ("not a Controller", {"controller": PlainPD()}, ValueError, "needs a tetherbar.Controller"),
    ("slack start, rigid cables", {"zbar0": _nearer, "plant": mp.MujocoOptions(cables="rigid")},
     ValueError, "cable 1 must have its length l1"),
    ("plant of a wrong type", {"plant": "mujoco"}, TypeError, "MujocoOptions"),
]  # fmt: skip


@pytest.mark.parametrize(
    ("changes", "exc", "match"),
    [case[1:] for case in BAD_SIMULATE_ON_MUJOCO],
    ids=[case[0] for case in BAD_SIMULATE_ON_MUJOCO],
)
def test_simulate_on_mujoco_refuses_what_it_cannot_honour(paper_exact, changes, exc, match):
    s, ctrl = paper_exact
    kwargs = {"controller": ctrl, "zbar0": s.zbar0, "plant": mp.MujocoOptions()}
    for key, value in changes.items():
        kwargs[key] = value(s.zbar0) if key == "zbar0" else value
    with pytest.raises(exc, match=match):
        tb.simulate(s.params, t_final=0.1, **kwargs)


@pytest.mark.parametrize(
    ("options", "match"),
    [({"cables": "elastic"}, "MujocoOptions.cables must be 'rigid' or 'slack'"),
     ({"dt": -1e-4}, "dt"), ({"control_dt": 1.5e-4}, "control_dt must be a positive multiple"),
     ({"slack_tolerance": 0.0}, "slack_tolerance"), ({"stop_on_slack": 1}, "stop_on_slack")],
)  # fmt: skip
def test_mujoco_options_are_checked(options, match):
    with pytest.raises((TypeError, ValueError), match=match):
        mp.MujocoOptions(**options)


def test_simulate_on_mujoco_without_mujoco_names_the_extra(paper_exact, monkeypatch):
    s, ctrl = paper_exact
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(ImportError, match=r"pip install 'tetherbar\[mujoco\]'"):
        tb.simulate(s.params, ctrl, s.zbar0, 0.1, plant=mp.MujocoOptions())


def test_importing_the_simulator_does_not_import_mujoco():
    import subprocess

    code = (
        "import sys, tetherbar, tetherbar.sim, tetherbar.crosscheck; "
        "sys.exit('mujoco' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
