"""The realistic plant: each option changes the result in the expected direction."""

from __future__ import annotations

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.sim import Noise, PlantOptions, Wind, mismatched

T_FINAL = 4.0


@pytest.fixture(scope="module")
def setup():
    s = tb.paper.setup("exact", t_final=T_FINAL)
    return s, tb.Controller(s.params, s.gains, s.reference)


@pytest.fixture(scope="module")
def ideal(setup):
    s, ctrl = setup
    res = tb.simulate(s.params, ctrl, s.zbar0, s.t_final)
    assert res.success
    return res


def _run(setup, options, params=None):
    s, ctrl = setup
    return tb.simulate(params or s.params, ctrl, s.zbar0, s.t_final, plant=options)


def _final_error(res):
    return np.linalg.norm(res.e_p[-1])


def test_ideal_options_are_the_paper_plant(setup, ideal):
    res = _run(setup, PlantOptions())
    np.testing.assert_array_equal(res.state, ideal.state)


def test_thrust_limit_above_need_changes_nothing(setup, ideal):
    res = _run(setup, PlantOptions(thrust_max=40.0))
    assert res.success and res.stats["thrust_saturated_fraction"] == 0.0
    np.testing.assert_allclose(res.state, ideal.state, atol=1e-9)  # 10 x rtol = atol = 1e-10


def test_thrust_limit_below_need_saturates_and_is_reported(setup, ideal):
    # vehicle 2 needs about 17 N in hover
    res = _run(setup, PlantOptions(thrust_max=16.0))
    assert res.stats["thrust_saturated_fraction"] > 0.5
    assert "Thrust saturated" in res.message
    assert np.all(res.U <= 16.0 + 1e-12) and np.all(res.U >= 0.0)
    # held at 16 N, vehicle 2 sags and turns until its thrust is normal to its cable (1.91 s)
    assert res.status is tb.Status.THROTTLE_UNDEFINED, res.message
    assert "n2 . r2 reached 0" in res.message and 1.0 < res.t_event < 3.0


def test_fast_sampling_is_close_to_continuous_control(setup, ideal):
    res = _run(setup, PlantOptions(control_rate=1000.0))
    assert res.success
    assert len(res.t) == int(T_FINAL * 1000) + 1
    # a zero-order hold delays the command by half a period on average: at the bar's speed
    # (about 0.84 m/s) that is 0.84 * 5e-4 = 4.2e-4 m at 1 kHz; measured 5.2e-4 m, asserted 1e-3
    p_fast = res.state[::10, 0:3]
    np.testing.assert_allclose(p_fast, ideal.state[:, 0:3], atol=1e-3)
    slow = _run(setup, PlantOptions(control_rate=50.0))
    dev_slow = np.abs(slow.state[:, 0:3] - ideal.state[::2, 0:3]).max()
    assert dev_slow > np.abs(p_fast - ideal.state[:, 0:3]).max()


def test_noise_is_seeded_and_degrades_tracking(setup, ideal):
    noise = Noise(position=0.01, direction=0.01, velocity=0.01, angular_velocity=0.01, seed=7)
    a = _run(setup, PlantOptions(control_rate=200.0, noise=noise))
    b = _run(setup, PlantOptions(control_rate=200.0, noise=noise))
    np.testing.assert_array_equal(a.state, b.state)
    other = Noise(position=0.01, direction=0.01, velocity=0.01, angular_velocity=0.01, seed=8)
    c = _run(setup, PlantOptions(control_rate=200.0, noise=other))
    assert not np.array_equal(a.state, c.state)
    quiet = _run(setup, PlantOptions(control_rate=200.0))
    assert np.abs(a.U - quiet.U).max() > 0.01


def test_attitude_lag_degrades_tracking(setup, ideal):
    res = _run(setup, PlantOptions(tau_att=0.1))
    assert res.success
    assert np.abs(res.state[:, 24:30] - ideal.state[:, 24:30]).max() > 1e-3


def test_thrust_lag_changes_thrust(setup, ideal):
    res = _run(setup, PlantOptions(tau_thrust=0.1))
    assert res.success and np.abs(res.U - ideal.U).max() > 1e-3


def test_wind_pushes_the_bar_off(setup, ideal):
    # a steady downward push on the bar (measured: 8 cm below the calm run in the last second)
    res = _run(setup, PlantOptions(wind=Wind(bar=(0.0, 0.0, -0.3))))
    shift = res.state[-100:, 2] - ideal.state[-100:, 2]
    assert shift.mean() < -0.02
    a = _run(setup, PlantOptions(wind=Wind(gust=0.2, seed=4)))
    b = _run(setup, PlantOptions(wind=Wind(gust=0.2, seed=4)))
    np.testing.assert_array_equal(a.state, b.state)


def test_parameter_mismatch(setup, ideal):
    s, _ = setup
    # a bar 20 % heavier than the controller believes sags below the calm run
    res = _run(setup, None, params=mismatched(s.params, m=0.2))
    sag = res.state[-100:, 2] - ideal.state[-100:, 2]
    assert sag.mean() < -0.01
    with pytest.raises(ValueError, match="unknown parameters"):
        mismatched(s.params, mass=0.1)


def test_option_validation():
    with pytest.raises(ValueError, match="PlantOptions.thrust_max must be a finite number > 0"):
        PlantOptions(thrust_max=-1.0)
    with pytest.raises(ValueError, match="noise needs PlantOptions.control_rate"):
        PlantOptions(noise=Noise(position=0.1))
    with pytest.raises(ValueError, match=r"Wind.bar must have shape \(3,\)"):
        Wind(bar=(1.0, 2.0))  # type: ignore[arg-type]


def test_slack_advice_names_the_clipped_thrust():
    from tetherbar.sim.simulate import thrust_limit_advice

    message = "CABLE_SLACK at t = 1.0000 s: cable 2 went slack (T2 = 0); kept. Try: lower kp."
    at_max = thrust_limit_advice(message, np.array([12.0, 16.0]), 16.0)
    assert at_max.startswith("CABLE_SLACK at t = 1.0000 s: cable 2 went slack")
    assert "lower kp" not in at_max and "U2 = thrust_max = 16 N" in at_max
    assert at_max.endswith("raise thrust_max or slow the reference.")
    at_zero = thrust_limit_advice(message, np.array([0.0, 9.0]), 16.0)
    assert "U1 = 0 N" in at_zero and "push downwards" in at_zero and "U2" not in at_zero
    assert thrust_limit_advice(message, np.array([12.0, 9.0]), 16.0) == message
