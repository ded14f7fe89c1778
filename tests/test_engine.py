"""The engine: a user's own controller through the protocol, the margins table, the result's
accessors, table and metrics."""

from __future__ import annotations

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.sim import VehicleController
from tetherbar.sim.margins import MARGIN_NAMES, MARGINS, THRESHOLDS
from tetherbar.sim.metrics import METRICS, metric
from tetherbar.sim.result import Integration, assemble
from tetherbar.state import (
    ZBAR,
    bar_position,
    thrust_directions,
    vehicle_positions,
    vehicle_velocities,
)

P = tb.SystemParams.paper()
E3 = np.array([0.0, 0.0, 1.0])


class PDHover:
    """A user's controller knowing nothing of tetherbar's internals: each vehicle holds its own
    position with a PD law plus the weight it carries (its own and its share of the bar's, by
    the lever rule), and turns its thrust direction towards the force it wants."""

    def __init__(self, params: tb.SystemParams, targets: np.ndarray, kp=8.0, kd=6.0, k_r=20.0):
        self.targets = targets  # (2, 3): the vehicles' positions at the hover, m
        g, m, d1, d2 = params.g, params.m, params.d1, params.d2
        share = (m * g * -d2 / (d1 - d2), m * g * d1 / (d1 - d2))  # cable tensions at rest, N
        self.weight = [
            (mi * g + Ti) * E3 for mi, Ti in zip((params.m1, params.m2), share, strict=True)
        ]
        self.masses = (params.m1, params.m2)
        self.kp, self.kd, self.k_r = kp, kd, k_r

    def vehicle_command(self, t, zbar):
        p_i, v_i, r_i = vehicle_positions(zbar), vehicle_velocities(zbar), thrust_directions(zbar)
        U, omega_r = np.zeros(2), np.zeros((2, 3))
        for i in range(2):
            f = self.weight[i] + self.masses[i] * (
                -self.kp * (p_i[i] - self.targets[i]) - self.kd * v_i[i]
            )
            U[i] = f @ r_i[i]
            omega_r[i] = self.k_r * np.cross(r_i[i], f / np.linalg.norm(f))
        return U, omega_r


def hover_state(offset=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """A horizontal bar under vertical cables, vehicles thrusting up, moved by ``offset``."""
    zbar = tb.transforms.admissible_state(P, offset, [1, 0, 0], E3, E3, r=[E3, E3])
    return zbar, vehicle_positions(tb.transforms.admissible_state(P, [0, 0, 0], [1, 0, 0], E3, E3))


def test_pd_controller_satisfies_the_protocol():
    _, targets = hover_state()
    assert isinstance(PDHover(P, targets), VehicleController)
    assert not isinstance(object(), VehicleController)


def test_pd_controller_holds_the_hover():
    zbar0, targets = hover_state()
    res = tb.simulate(P, PDHover(P, targets), zbar0, 1.0)
    assert res.status is tb.Status.SUCCESS, res.message
    # at rest with the exact feed-forward: nothing moves (to the integrator's tolerance)
    np.testing.assert_allclose(res.p, np.zeros_like(res.p), atol=1e-9)
    share = P.m * P.g * np.array([-P.d2, P.d1]) / (P.d1 - P.d2)
    np.testing.assert_allclose(res.tensions[-1], share, rtol=1e-8)


def test_pd_controller_brings_a_displaced_system_back():
    zbar0, targets = hover_state(offset=(0.1, -0.05, 0.05))
    hover = PDHover(P, targets)
    hover.reference = tb.reference.Hover((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    res = tb.simulate(P, hover, zbar0, 4.0, sample_dt=0.05)
    assert res.status is tb.Status.SUCCESS, res.message
    assert res.mode == "custom" and res.stats["controller"] == "PDHover"
    err = np.linalg.norm(res.e_p, axis=1)
    assert err[0] == pytest.approx(np.linalg.norm([0.1, -0.05, 0.05]), rel=1e-12)
    # the vehicles settle (PD poles at -2, -4 1/s); the bar's pendulum swing is not damped by
    # this law, so the bar's error only has to shrink, not vanish
    assert np.linalg.norm(res.p_i[-1] - targets) < 0.02
    assert err[-1] < 0.5 * err[0]
    assert res.tensions.min() > 0.0 and res.n_dot_r.min() > 0.9
    # no Lyapunov functions, no desired cable forces: reported as absent, not as numbers
    assert res.V.shape == (len(res.t), 0) and np.isnan(res.T_cl_norm).all()
    summary = res.summary()
    assert "min_T_cl_norm_N" not in summary and "final_gamma_deg" not in summary
    assert summary["min_n_dot_r"] == pytest.approx(res.n_dot_r.min())


def test_a_controller_that_lets_a_cable_go_slack_ends_with_that_status():
    class Fading(PDHover):
        """Vehicle 1's thrust fades out over a second: it falls onto its cable."""

        def vehicle_command(self, t, zbar):
            U, omega_r = super().vehicle_command(t, zbar)
            U[0] *= max(0.0, 1.0 - t)
            return U, omega_r

    zbar0, targets = hover_state()
    res = tb.simulate(P, Fading(P, targets), zbar0, 3.0)
    assert res.status is tb.Status.CABLE_SLACK, res.message
    assert res.t_event is not None and 0.1 < res.t_event < 1.0
    assert res.t[-1] == pytest.approx(res.t_event)
    assert min(res.tensions[-1]) == pytest.approx(0.0, abs=1e-9)
    assert res.message.startswith("CABLE_SLACK at t = ") and "Try: " in res.message


def test_a_controller_that_raises_a_domain_error_names_it():
    class Refuses(PDHover):
        def vehicle_command(self, t, zbar):
            if t > 0.2:
                raise tb.ThrottleUndefinedError(t, "n1 . r1 = -0.1 <= 0")
            return super().vehicle_command(t, zbar)

    zbar0, targets = hover_state()
    res = tb.simulate(P, Refuses(P, targets), zbar0, 1.0)
    assert res.status is tb.Status.NON_FINITE, res.message
    assert "vehicle command (U, omega_r) of the Refuses" in res.message
    assert "ThrottleUndefinedError" in res.message and res.t[-1] <= 0.2 + 1e-9


def test_the_callable_path_agrees_with_the_compiled_one():
    # the paper's controller flown through its Python method gives the compiled loop's run
    s = tb.paper.setup("exact", t_final=0.5)
    ctrl = tb.Controller(s.params, s.gains, s.reference)

    class Wrapped:
        reference = ctrl.reference

        def vehicle_command(self, t, zbar):
            return ctrl.vehicle_command(t, zbar)

    fast = tb.simulate(s.params, ctrl, s.zbar0, 0.5)
    slow = tb.simulate(s.params, Wrapped(), s.zbar0, 0.5)
    assert fast.status is slow.status is tb.Status.SUCCESS
    # both at rtol = atol = 1e-10 on the same field: the same solution to ~1e-9
    np.testing.assert_allclose(slow.state, fast.state, atol=1e-8)
    np.testing.assert_allclose(slow.tensions, fast.tensions, atol=1e-7)
    np.testing.assert_allclose(slow.e_p, fast.e_p, atol=1e-8)


# --- the table of margins ----------------------------------------------------------------------


def test_margins_table_is_the_one_the_engines_use():
    assert MARGIN_NAMES == ("T1", "T2", "n1_dot_r1", "n2_dot_r2", "T1cl_norm", "T2cl_norm",
                            "ucl1_norm", "ucl2_norm", "heading1_norm", "heading2_norm")  # fmt: skip
    assert THRESHOLDS.tolist() == [m.threshold for m in MARGINS]
    for m in MARGINS:
        assert m.advice == m.status.advice != ""
    # the C wrapper flags each controller margin
    assert [m.c_flag for m in MARGINS[2:]] == [
        "THROTTLE_1", "THROTTLE_2", "CABLE_FORCE_1", "CABLE_FORCE_2", "VEHICLE_FORCE_1",
        "VEHICLE_FORCE_2", "HEADING_1", "HEADING_2",
    ]  # fmt: skip


def test_status_members_carry_their_meaning():
    for status in tb.Status:
        assert status.doc
        assert (status.advice == "") is (status is tb.Status.SUCCESS)
    assert tb.Status(1) is tb.Status.CABLE_SLACK and tb.Status["ILL_POSED"].value == 3


# --- results -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def circle_run():
    s = tb.paper.setup("exact", t_final=0.3)
    return tb.simulate(s.params, tb.Controller(s.params, s.gains, s.reference), s.zbar0, 0.3)


def test_named_accessors_are_the_state_blocks(circle_run):
    res = circle_run
    np.testing.assert_array_equal(res.p, bar_position(res.state))
    np.testing.assert_array_equal(res.omega, res.state[:, ZBAR.omega])
    np.testing.assert_array_equal(res.p_i[:, 1], res.state[:, ZBAR.p2])
    assert res.r_i is not None and res.r_i.shape == (len(res.t), 2, 3)
    # the cable directions are unit and point from the anchor to the vehicle
    n_i = res.n_i
    np.testing.assert_allclose(np.linalg.norm(n_i, axis=-1), 1.0, rtol=1e-12)
    a1 = res.p_i[:, 0] - res.p - P.d1 * res.n
    np.testing.assert_allclose(a1, P.l1 * n_i[:, 0], atol=1e-9)


def test_to_pandas_has_one_column_per_scalar(circle_run):
    pd = pytest.importorskip("pandas")
    res = circle_run
    df = res.to_pandas()
    assert isinstance(df, pd.DataFrame) and df.index.name == "t" and len(df) == len(res.t)
    np.testing.assert_array_equal(df["p_z"], res.p[:, 2])
    np.testing.assert_array_equal(df["r2_x"], res.r_i[:, 1, 0])
    np.testing.assert_array_equal(df["T2"], res.tensions[:, 1])
    np.testing.assert_array_equal(df["V4"], res.V[:, 3])
    np.testing.assert_array_equal(df["n1_dot_r1"], res.n_dot_r[:, 0])
    assert not df.isna().any().any()


def test_to_pandas_without_pandas_says_how_to_get_it(circle_run, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("no pandas")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"pip install 'tetherbar\[dask\]'"):
        circle_run.to_pandas()


def test_summary_keys_are_the_metrics_table(circle_run):
    summary = circle_run.summary()
    names = [m.name for m in METRICS]
    assert [k for k in summary if k in names] == names
    assert summary["tension_min_N"] == float(circle_run.tensions.min())
    assert metric("final_theta_deg").unit == "deg"
    with pytest.raises(KeyError, match="min_tension_N"):
        metric("min_tension_N")


def test_assemble_cuts_at_a_reference_that_leaves_its_domain(circle_run):
    res = circle_run
    n = len(res.t)
    outputs = {
        "e_p": res.e_p, "cos_theta": np.cos(res.theta)[:, None], "cos_gamma": np.cos(res.gamma),
        "V": res.V, "W": res.W, "T_cl_norm": res.T_cl_norm, "n_dot_r": res.n_dot_r,
        "drift": res.constraint_drift[:, None], "U": res.U, "omega_r": res.omega_r,
        "u": res.u, "tensions": res.tensions,
        "ref_p": np.zeros((n, 3)), "ref_n": np.tile([1.0, 0.0, 0.0], (n, 1)),
    }  # fmt: skip
    outputs["ref_n"][10] *= 2.0  # |n*| = 2 at the 11th sample
    run = Integration(res.t, res.state, tb.Status.SUCCESS, "reached t_final", None, {})
    out = assemble(run, outputs, vehicle=True, mode="exact", wall0=0.0,
                   reference=tb.reference.Hover())  # fmt: skip
    assert out.status is tb.Status.ILL_POSED and len(out.t) == 10
    assert "|n*| = 2" in out.message and out.t_event == pytest.approx(res.t[10])
