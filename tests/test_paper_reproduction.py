"""Paper mode against the authors' stored run and printed values.

The files are read from tests/data/ (copies of the authors' data, never written here).
Tolerances are the issue's: 1e-9 relative for the printed values, 1e-6 absolute for the stored
columns (2e-6 deg for theta, where arccos near 180 deg amplifies rounding). Measured: every
column within 4.4e-8, theta within 9.0e-7 deg.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.paper import parse_run_csv

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def checks():
    return json.loads((DATA / "paper_point_checks.json").read_text())


@pytest.fixture(scope="module")
def paper_controller():
    s = tb.paper.setup("paper")
    return s, tb.Controller(s.params, s.gains, s.reference, mode="paper")


def rel_err(actual, expected):
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    return np.linalg.norm(actual - expected) / np.linalg.norm(expected)


def test_package_data_is_the_shared_reference():
    for name in ("paper_fig4_run.csv", "paper_fully_actuated_run.csv", "paper_point_checks.json"):
        assert tb.paper._data_text(name) == (DATA / name).read_text()


def test_ucl_at_initial_state(paper_controller, checks):
    s, ctrl = paper_controller
    u = ctrl.fully_actuated(0.0, s.zbar0[:24])
    assert rel_err(u, checks["ucl_at_t0_z0"]) < 1e-9


def test_vehicle_inputs_at_t01(paper_controller, checks):
    s, ctrl = paper_controller
    U, omega_r = ctrl.vehicle_command(0.1, s.zbar0)
    expected = checks["vehicle_inputs_at_t0.1_zbar0"]
    assert rel_err(U, expected["U"]) < 1e-9
    # omega_r is a finite difference (h = 1e-3) of ucl, which holds second differences (h^2):
    # rounding is amplified ~1e9. Its floor on this machine: the largest move of omega_r when
    # the state moves by 1e-15 (7e-9 seen). The authors' rounding reaches it too: 2 x, x 2 margin.
    rng = np.random.default_rng(0)
    moved = (ctrl.vehicle_command(0.1, s.zbar0 + rng.choice([-1e-15, 1e-15], 30))[1]
             for _ in range(20))  # fmt: skip
    floor = max(float(np.abs(w - omega_r).max()) for w in moved)
    assert 0.0 < floor < 1e-7  # below the data's precision (src/tetherbar/data/README.md)
    for i, key in enumerate(("omega_r1", "omega_r2")):
        np.testing.assert_allclose(omega_r[i], expected[key], rtol=0, atol=4 * floor)


def test_equilibrium_at_t01(paper_controller, checks):
    s, ctrl = paper_controller
    e = checks["equilibrium_at_t0.1"]
    zbar = ctrl.equilibrium(0.1)
    P = s.params
    n = zbar[3:6]
    np.testing.assert_allclose(zbar[0:3], e["p_star"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(zbar[12:15], e["p_star_dot"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(n, e["n_star"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(zbar[15:18], e["omega_star"], rtol=1e-9, atol=1e-12)
    n1 = (zbar[6:9] - zbar[0:3] - P.d1 * n) / P.l1
    n2 = (zbar[9:12] - zbar[0:3] - P.d2 * n) / P.l2
    assert rel_err(n1, e["cable1_direction"]) < 1e-9
    assert rel_err(n2, e["cable2_direction"]) < 1e-9
    w = tb.model.cable_angular_velocities(P, zbar[:24])
    assert rel_err(w[:3], e["cable1_angular_velocity"]) < 1e-9
    assert rel_err(w[3:], e["cable2_angular_velocity"]) < 1e-9
    assert rel_err(zbar[24:27], e["r1_star"]) < 1e-9
    assert rel_err(zbar[27:30], e["r2_star"]) < 1e-9
    ucl_star = np.asarray(ctrl.graphs.equilibrium(0.1)[1]).ravel()
    assert rel_err(ucl_star, e["ucl_at_equilibrium"]) < 1e-9


def test_authors_slack(paper_controller, checks):
    s, _ = paper_controller
    wp = tb.control.well_posedness(s.params, s.gains, s.reference)
    assert wp.authors_slack == pytest.approx(checks["well_posedness_slack_as_authors_computed"],
                                             rel=1e-12)  # fmt: skip
    assert wp.sup_p_ref_ddot == pytest.approx(checks["sup_p_star_ddot"], rel=1e-12)
    assert wp.sup_tau_ref_authors == pytest.approx(
        checks["sup_tau_star_as_authors_computed"], rel=1e-12
    )
    assert 0 < wp.rigorous_slack < wp.authors_slack + 1.0


def _columns(res):
    return {
        "ex_m": res.e_p[:, 0], "ey_m": res.e_p[:, 1], "ez_m": res.e_p[:, 2],
        "theta_deg": np.degrees(res.theta),
        "T1_N": res.tensions[:, 0], "T2_N": res.tensions[:, 1],
    }  # fmt: skip


def test_fig4_run(paper_controller):
    s, ctrl = paper_controller
    res = tb.simulate(s.params, ctrl, s.zbar0, s.t_final)
    assert res.status is tb.Status.SUCCESS
    authors = parse_run_csv((DATA / "paper_fig4_run.csv").read_text())
    assert len(res.t) == len(authors["t_s"]) == 1300
    np.testing.assert_allclose(res.t, authors["t_s"], atol=1e-12)
    cols = _columns(res)
    cols.update({
        "gamma1_deg": np.degrees(res.gamma[:, 0]), "gamma2_deg": np.degrees(res.gamma[:, 1]),
        "U1_N": res.U[:, 0], "U2_N": res.U[:, 1],
    })  # fmt: skip
    for i in range(2):
        for j, axis in enumerate("xyz"):
            cols[f"wr{i + 1}{axis}"] = res.omega_r[:, i, j]
    assert set(cols) == set(authors) - {"t_s"}
    for name, values in cols.items():
        stored = authors[name]
        finite = np.isfinite(stored)
        assert finite.sum() > 100, name
        tol = 2e-6 if name == "theta_deg" else 1e-6
        np.testing.assert_allclose(values[finite], stored[finite], rtol=0, atol=tol, err_msg=name)
    assert np.degrees(res.theta[-1]) == pytest.approx(3.73, abs=0.01)


def test_fully_actuated_run(paper_controller):
    s, ctrl = paper_controller
    res = tb.simulate_fully_actuated(s.params, ctrl, s.zbar0[:24], 0.99)
    authors = parse_run_csv((DATA / "paper_fully_actuated_run.csv").read_text())
    assert res.status is tb.Status.SUCCESS and len(res.t) == 100
    cols = _columns(res)
    for k in range(6):
        cols[f"u{k // 3 + 1}{'xyz'[k % 3]}"] = res.u[:, k]
    assert set(cols) == set(authors) - {"t_s"}
    for name, values in cols.items():
        tol = 2e-6 if name == "theta_deg" else 1e-6
        np.testing.assert_allclose(values, authors[name], rtol=0, atol=tol, err_msg=name)
