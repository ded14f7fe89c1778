"""The slack-cable hybrid model: free flight conserves energy, re-tension dissipates it."""

from __future__ import annotations

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.sim.hybrid import fly_open_loop_hybrid, retension_impulse

P = tb.SystemParams.paper()


@pytest.fixture(scope="module")
def push_down_run():
    # vehicle 1 pushes down hard: cable 2 goes slack at 0.40 s and snaps taut at 0.49 s
    z0 = tb.transforms.hover_state(P)
    u = tb.transforms.hover_forces(P)
    u[2] -= 20.0
    u[0] += 1.0
    return fly_open_loop_hybrid(P, z0, u, 1.0)


def _segments(run, balance):
    ts = np.array(run.t)
    edges = [0.0] + [e["t"] for e in run.events] + [np.inf]
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        sel = (ts > a + 1e-9) & (ts < b - 1e-9)
        out.append(balance[sel])
    return out


def test_events(push_down_run):
    run, _ = push_down_run
    kinds = [(e["event"], e["cable"]) for e in run.events]
    assert kinds[:2] == [("slack", 2), ("taut", 2)]
    assert 0.3 < run.events[0]["t"] < run.events[1]["t"] < 0.6
    assert all(lam >= 0 for lam in run.events[1]["impulse_Ns"])


def test_energy_conserved_in_free_flight_lost_at_retension(push_down_run):
    run, balance = push_down_run
    segs = _segments(run, balance)
    # E - E0 - work of the inputs: constant within integration error on every segment
    for seg in segs:
        assert np.ptp(seg) < 1e-8  # 1000 x the run's rtol = atol = 1e-11, at E ~ 15 J
    assert abs(segs[1].mean() - segs[0].mean()) < 1e-8  # going slack costs nothing
    assert segs[2].mean() < segs[1].mean() - 0.1  # the impact dissipates (1.3 J here)


def test_impulse_stops_separation_and_conserves_momentum():
    rng = np.random.default_rng(0)
    for _ in range(5):
        n1, n2 = rng.normal(size=3), rng.normal(size=3)
        n1[2], n2[2] = abs(n1[2]) + 1, abs(n2[2]) + 1
        z = tb.transforms.admissible_state(
            P, [0, 0, 0], [1, 0, 0], n1 / np.linalg.norm(n1), n2 / np.linalg.norm(n2),
            v=rng.normal(size=3), omega=rng.normal(size=3),
        )  # fmt: skip
        z[18:21] += 0.8 * (z[6:9] - P.d1 * z[3:6]) / P.l1  # vehicle 1 moving away along cable
        after, lam = retension_impulse(P, z, (True, True))
        assert lam[0] > 0
        np.testing.assert_allclose(tb.model.momentum(P, after), tb.model.momentum(P, z),
                                   atol=1e-12)  # fmt: skip
        residual = tb.model.constraint_residual(P, after)
        np.testing.assert_allclose(residual[4:6], 0.0, atol=1e-12)
        assert tb.model.energy(P, after)[0] < tb.model.energy(P, z)[0]


def test_hybrid_equals_stop_mode_when_no_cable_goes_slack():
    s = tb.paper.setup("exact", t_final=1.0)
    ctrl = tb.Controller(s.params, s.gains, s.reference)
    a = tb.simulate(s.params, ctrl, s.zbar0, s.t_final)
    b = tb.simulate(s.params, ctrl, s.zbar0, s.t_final, plant=tb.PlantOptions(slack="hybrid"))
    assert b.success and b.stats["events"] == []
    np.testing.assert_allclose(b.state, a.state, atol=1e-8)  # 100 x rtol = atol = 1e-10


def test_hybrid_flies_on_where_stop_mode_ends():
    # vehicle 1 starts below the bar's end (cable 120 deg from vertical): slack at once
    a = np.radians(120)
    n1 = [np.sin(a), 0, np.cos(a)]
    r1 = np.array(n1) + [0, 0, 1.0]
    zbar0 = tb.transforms.admissible_state(P, [0, 0, 0], [1, 0, 0], n1, [0, 0, 1],
                                           r=[r1, [0, 0, 1]])  # fmt: skip
    ctrl = tb.Controller(P, tb.Gains.paper(P), tb.reference.Hover((0, 0, 0), (1, 0, 0)))
    stop = tb.simulate(P, ctrl, zbar0, 1.0)
    assert stop.status is tb.Status.CABLE_SLACK and stop.t_event == 0.0
    hyb = tb.simulate(P, ctrl, zbar0, 1.0, plant=tb.PlantOptions(slack="hybrid"))
    assert hyb.stats["events"][0]["event"] == "slack" and hyb.t[-1] > 0.05
    assert np.all(hyb.tensions[1:, 0] == 0.0)  # cable 1 carries nothing while slack
    # the law assumes taut cables: in free flight vehicle 1 turns past its cable (0.097 s)
    assert hyb.status is tb.Status.THROTTLE_UNDEFINED, hyb.message
    assert "n1 . r1 reached 0" in hyb.message and "cable 1 slack" in hyb.message


def test_hybrid_option_validation():
    with pytest.raises(ValueError, match="slack must be 'stop' or 'hybrid'"):
        tb.PlantOptions(slack="elastic")
    with pytest.raises(ValueError, match="cannot be combined"):
        tb.PlantOptions(slack="hybrid", thrust_max=20.0)
