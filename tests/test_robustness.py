"""Robustness grid and baselines (small versions: the full grid runs in `tetherbar robustness`)."""

from __future__ import annotations

import csv

import pytest

import tetherbar as tb
from tetherbar.analysis import robustness as rb
from tetherbar.sim import PlantOptions


@pytest.fixture(scope="module")
def setup():
    return tb.paper.setup("exact", t_final=1.0)


def test_default_grid_is_documented_and_seeded():
    a, b = rb.default_grid(seed=1), rb.default_grid(seed=1)
    assert a == b and a != rb.default_grid(seed=2)
    groups = {c.group for c in a}
    assert {"noise", "control rate (Hz)", "mass and inertia mismatch", "wind on bar (N)",
            "thrust limit (N)", "attitude lag (s)"} <= groups  # fmt: skip


def test_grid_rows_and_tables(setup, tmp_path):
    s = setup
    cases = [
        rb.Case("nominal", "-"),
        rb.Case("thrust limit (N)", "16", PlantOptions(thrust_max=16.0)),
        rb.Case("mismatch", "+50%", None, (("m", 0.5),)),
    ]
    rows = rb.robustness_grid(s.params, s.gains, s.reference, s.zbar0, s.t_final, cases=cases,
                              compiled=False)  # fmt: skip
    assert [r["level"] for r in rows] == ["-", "16", "+50%"]
    assert rows[0]["status"] == "SUCCESS"
    assert rows[1]["tension_min_N"] != rows[0]["tension_min_N"]
    csv_path, md_path = rb.write_table(rows, tmp_path / "robustness")
    with csv_path.open() as f:
        back = list(csv.DictReader(f))
    assert [r["status"] for r in back] == [r["status"] for r in rows]
    assert md_path.read_text().count("\n") == len(rows) + 2


def test_baselines_run_and_report_the_naive_throttle(setup):
    s = setup
    rows = rb.baselines(s.params, s.gains, s.reference, s.zbar0, s.t_final, compiled=False)
    names = [r["variant"] for r in rows]
    assert any("naive" in n for n in names) and any("paper mode" in n for n in names)
    assert all(r["status"] for r in rows)
    # the table reports the cost; not asserted to be worse (issue 5)
    naive = next(r for r in rows if "naive" in r["variant"])
    exact = rows[0]
    assert naive["final_position_error_m"] != exact["final_position_error_m"]
