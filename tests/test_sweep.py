"""Sweeps (tetherbar.sweeps, ``tetherbar sweep``): definitions, initial states, the
process pool against a Dask ``LocalCluster``, resuming after a real ``SIGKILL``, export.

The simulated sweep is small: 12 runs of 2 s of the paper's system (two values of ``k``, so two
controllers per worker; three attitude errors; two cable rates, one of which leaves the
throttle law's domain within 0.1 s). It runs once in this process for reference (about 5 s);
the pool, the cluster and the resumed sweep must give the same rows, wall time excepted.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import tetherbar as tb
from tetherbar import cli
from tetherbar import sweeps as sw
from tetherbar.analysis import maps
from tetherbar.sim.events import NEAR_EDGE
from tetherbar.state import ZBAR, bar_direction, bar_position, thrust_directions
from tetherbar.sweeps import executors, worker
from tetherbar.viz import maps as map_plots

SMALL = """
[sweep]
name = "small"
scenario = "paper-circle"
t_final = 2.0

[axes]
k = { values = [0.0, 13.7953125] }
attitude_error_deg = { values = [0.0, 90.0, 180.0] }
cable_rate_rad_s = { values = [0.0, 6.0] }

[plot]
x = "attitude_error_deg"
y = "cable_rate_rad_s"
"""
N_SMALL = 12


def _write(tmp: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def _without_wall(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


@pytest.fixture(scope="module")
def small_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write(tmp_path_factory.mktemp("def"), SMALL)


@pytest.fixture(scope="module")
def reference_rows(small_file: Path, tmp_path_factory: pytest.TempPathFactory) -> list[dict]:
    """The small sweep, run in this process, uninterrupted."""
    out = tmp_path_factory.mktemp("serial")
    report = sw.run_sweep(sw.load_sweep(small_file), out, workers=0)
    assert report.completed == N_SMALL and report.errors == 0
    return sw.read_rows(out)


# --- the definition ---------------------------------------------------------------------------


def test_runs_are_numbered_from_the_definition(small_file: Path) -> None:
    d = sw.load_sweep(small_file)
    runs = list(d.runs())
    assert d.n_runs == N_SMALL == len(runs)
    assert [rid for rid, _ in runs] == list(range(N_SMALL))
    # the first axis varies slowest
    assert [inp["k"] for _, inp in runs[:6]] == [0.0] * 6
    assert runs[1][1] == {"k": 0.0, "attitude_error_deg": 0.0, "cable_rate_rad_s": 6.0}
    assert d.n_structures == 2
    assert d.simulation["compiled"] is False  # 6 runs per structure: below COMPILE_THRESHOLD


def test_resolved_file_reads_back_to_the_same_sweep(small_file: Path, tmp_path: Path) -> None:
    d = sw.load_sweep(small_file)
    again = sw.load_sweep(_write(tmp_path, d.to_toml(), "resolved.toml"))
    assert again.to_dict() == d.to_dict()
    assert again.digest == d.digest
    # name and plot are not part of the identity; an axis value is
    renamed = SMALL.replace('name = "small"', 'name = "other"')
    assert sw.load_sweep(_write(tmp_path, renamed, "r.toml")).digest == d.digest
    changed = SMALL.replace("[0.0, 6.0]", "[0.0, 5.0]")
    assert sw.load_sweep(_write(tmp_path, changed, "c.toml")).digest != d.digest


def test_random_axes_are_seeded(tmp_path: Path) -> None:
    text = """
[sweep]
scenario = "paper-circle"
[axes]
k = { values = [0.0, 10.0] }
cable1_rate_rad_s = { uniform = [-2.0, 2.0] }
cable2_angle_deg = { normal = [0.0, 10.0] }
[random]
samples = 5
seed = 7
"""
    d = sw.load_sweep(_write(tmp_path, text))
    runs = list(d.runs())
    assert d.n_runs == len(runs) == 10
    assert runs == list(sw.load_sweep(_write(tmp_path, text, "b.toml")).runs())
    # the same draws at every grid point (common random numbers)
    first = [inp["cable1_rate_rad_s"] for _, inp in runs[:5]]
    assert first == [inp["cable1_rate_rad_s"] for _, inp in runs[5:]]
    assert all(-2.0 <= v <= 2.0 for v in first) and len(set(first)) == 5
    other = sw.load_sweep(_write(tmp_path, text.replace("seed = 7", "seed = 8"), "c.toml"))
    assert [inp for _, inp in other.runs()] != [inp for _, inp in runs]


@pytest.mark.parametrize(
    ("axes", "needle"),
    [
        ("attitude_eror_deg = { values = [1.0] }", "unknown axis 'attitude_eror_deg'"),
        ("gains.kq = { values = [1.0] }", "unknown axis 'gains.kq'"),
        ("attitude_error_deg = { values = [] }", "axis 'attitude_error_deg' has an empty grid"),
        ("k = { linspace = [0.0, 1.0, 0] }", "axis 'k' has an empty grid"),
        ("gains.kp = { values = [1.0, -2.0] }", "axis 'gains.kp': value -2.0"),
        ("k = { between = [0.0, 1.0] }", "axis 'k' must be a table with exactly one of"),
        ("cable1_rate_rad_s = { uniform = [1.0, 2.0] }", "[random] samples"),
    ],
)
def test_bad_sweep_file_exits_2_naming_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], axes: str, needle: str
) -> None:
    path = _write(tmp_path, f'[sweep]\nscenario = "paper-circle"\n\n[axes]\n{axes}\n')
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not (tmp_path / "out" / sw.DB_NAME).exists()


def test_unknown_table_and_missing_file_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, SMALL + "\n[simulaton]\nrtol = 1e-6\n")
    assert cli.main(["sweep", str(path), "--quiet"]) == 2
    assert "unknown key 'simulaton'" in capsys.readouterr().err
    assert cli.main(["sweep", str(tmp_path / "nope.toml")]) == 2
    assert "does not exist and is not a preset" in capsys.readouterr().err


def test_presets_load() -> None:
    names = sw.presets()
    assert {"tension-map", "k-map", "cable-map"} <= set(names)
    for name in names:
        d = sw.load_sweep(name)
        assert d.n_runs > 0 and {"x", "y"} <= set(d.plot)


#: The digests of the shipped presets: a stored sweep is resumed only by a definition of the
#: same digest, so a change of the sweep file's schema or writer must leave them as they are.
PRESET_DIGESTS = {
    "cable-map": "57907a0ad5f4162c3072bcc96dc48fec251ae9631f1856190944f4822069f2e2",
    "k-map": "82d53efd676086f1eaf9a614bda0e190f3596a895d92fc7d8767f5184f8e26f6",
    "tension-map": "02171555108ce9e45885af24fb203a35ab9680f8cb2b8646419238ee125f720d",
}

#: k-map's resolved file as the writer before the shared one wrote it (no comments).
OLD_RESOLVED = """# Resolved sweep file of tetherbar sweep 'k-map' (170 runs).
# digest 82d53efd676086f1eaf9a614bda0e190f3596a895d92fc7d8767f5184f8e26f6
[sweep]
name = "k-map"
scenario = "paper-circle"
t_final = 15.0
description = "separation k x initial bar attitude error (about the vertical)"

[simulation]
rtol = 1e-06
atol = 1e-06
sample_dt = 0.05
compiled = false

[initial]
relative_to = "reference"
velocity = "scenario"
position_direction = [0.0, 0.0, 1.0]
attitude_axis = [0.0, 0.0, 1.0]
cable_axis = [0.0, 1.0, 0.0]
cable_rate_axis = [0.0, 1.0, 0.0]
thrust = "scenario"

[axes]
k = { linspace = [-80.0, 80.0, 17] }
attitude_error_deg = { linspace = [0.0, 180.0, 10] }

[plot]
x = "attitude_error_deg"
y = "k"
"""


@pytest.mark.parametrize("name", sorted(PRESET_DIGESTS))
def test_preset_digests_are_unchanged(name: str, tmp_path: Path) -> None:
    d = sw.load_sweep(name)
    assert d.digest == PRESET_DIGESTS[name]
    assert sw.load_sweep(_write(tmp_path, d.to_toml())).digest == PRESET_DIGESTS[name]


def test_resolved_file_is_written_from_the_sweep_schema(tmp_path: Path) -> None:
    """Every key of a resolved file but the axes is a row of the schema, with its meaning as a
    comment; a file of the earlier writer (no comments) reads back to the same sweep."""
    from tetherbar.sweeps.keys import SWEEP_SCHEMA

    d = sw.load_sweep("k-map")
    text = d.to_toml()
    for table, body in tomllib.loads(text).items():
        for key in body if table != "axes" else ():
            assert f"{table}.{key}" in SWEEP_SCHEMA
    assert "rtol = 1e-06  # relative tolerance (adaptive methods)" in text
    assert "k = { linspace = [-80.0, 80.0, 17] }\n" in text
    old = sw.load_sweep(_write(tmp_path, OLD_RESOLVED, "old.toml"))
    assert old.to_dict() == d.to_dict() and old.digest == PRESET_DIGESTS["k-map"]


def test_structure_axes_are_written_as_quoted_keys(tmp_path: Path) -> None:
    text = SMALL.replace("k = { values", "gains.kp = { values = [1.0, 2.0] }\nk = { values")
    d = sw.load_sweep(_write(tmp_path, text))
    resolved = d.to_toml()
    assert '"gains.kp" = { values = [1.0, 2.0] }' in resolved
    assert sw.load_sweep(_write(tmp_path, resolved, "r.toml")).to_dict() == d.to_dict()


# --- initial states ---------------------------------------------------------------------------


def _setup() -> tuple[tb.SystemParams, Any, np.ndarray]:
    s = tb.paper.setup("exact")
    return s.params, s.reference, s.zbar0


INITIAL = dict(sw.load_sweep("tension-map").initial)


def test_initial_state_on_the_reference_and_turned_by_the_requested_angle() -> None:
    params, ref, zbar0 = _setup()
    sig = ref.evaluate(0.0, order=0)
    init = INITIAL | {"position_direction": [0.0, 0.0, 1.0]}
    on_ref = sw.initial_state(params, zbar0, ref, params, init, {})
    np.testing.assert_allclose(bar_position(on_ref), sig["p"][0], atol=1e-15)
    np.testing.assert_allclose(bar_direction(on_ref), sig["n"][0], atol=1e-15)
    for angle in (10.0, 90.0, 135.0, 180.0):
        z = sw.initial_state(params, zbar0, ref, params, init,
                             {"attitude_error_deg": angle, "position_offset_m": -0.7})  # fmt: skip
        theta = math.degrees(math.acos(np.clip(bar_direction(z) @ sig["n"][0], -1.0, 1.0)))
        assert theta == pytest.approx(angle, abs=1e-9)
        np.testing.assert_allclose(bar_position(z) - sig["p"][0], [0.0, 0.0, -0.7], atol=1e-15)
        assert np.max(np.abs(tb.model.constraint_residual(params, z[ZBAR.z]))) < 1e-14


def test_initial_state_cable_angles_and_rates() -> None:
    params, ref, zbar0 = _setup()
    z = sw.initial_state(params, zbar0, ref, params, INITIAL,
                         {"cable1_angle_deg": 30.0, "cable2_rate_rad_s": -1.5})  # fmt: skip
    n1, n2 = tb.model.cable_directions(params, z[ZBAR.z]).reshape(2, 3)
    w1, w2 = tb.model.cable_angular_velocities(params, z[ZBAR.z]).reshape(2, 3)
    assert math.degrees(math.acos(n1 @ [0.0, 0.0, 1.0])) == pytest.approx(30.0, abs=1e-9)
    np.testing.assert_allclose(n2, [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(w1, 0.0, atol=1e-15)
    np.testing.assert_allclose(w2, [0.0, -1.5, 0.0], atol=1e-14)
    # thrust as the scenario's
    np.testing.assert_allclose(thrust_directions(z), thrust_directions(zbar0))
    cable = sw.initial_state(params, zbar0, ref, params, INITIAL | {"thrust": "cable"},
                             {"cable1_angle_deg": 30.0})  # fmt: skip
    np.testing.assert_allclose(thrust_directions(cable)[0], n1, atol=1e-15)


def test_relative_to_scenario_reproduces_its_state() -> None:
    params, ref, zbar0 = _setup()
    z = sw.initial_state(params, zbar0, ref, params, INITIAL | {"relative_to": "scenario"}, {})
    np.testing.assert_allclose(z, zbar0, atol=1e-15)


# --- running: in process, pool, Dask, resume ------------------------------------------------------


def test_rows_in_process(small_file: Path, reference_rows: list[dict]) -> None:
    rtol = sw.load_sweep(small_file).simulation["rtol"]
    by_status = {r["status"] for r in reference_rows}
    assert by_status == {"SUCCESS", "THROTTLE_UNDEFINED"}
    for r in reference_rows:
        left = r["status"] != "SUCCESS"
        assert (r["t_event_s"] is not None) == left
        assert r["t_final_s"] == pytest.approx(r["t_event_s"] if left else 2.0)
        if left:
            assert r["cable_rate_rad_s"] == 6.0
            if "ceases to exist" in r["message"]:
                # the integrator stopped short of the singular edge: the status promises a margin
                # below NEAR_EDGE of its initial value (at most 1: a cosine)
                assert 0.0 < r["min_n_dot_r"] < NEAR_EDGE
            else:
                # the crossing is located to machine precision in t on the dense output, so the
                # margin there is zero to within the integrator's own accuracy, its rtol
                assert abs(r["min_n_dot_r"]) <= rtol
        else:
            assert r["tension_min_N"] > 0 and r["min_n_dot_r"] > 0 and r["min_T_cl_norm_N"] > 0
        assert r["peak_position_error_m"] >= r["final_position_error_m"] >= 0
        assert r["wall_time_s"] > 0


def test_process_pool_and_dask_cluster_give_identical_rows(
    small_file: Path, reference_rows: list[dict], tmp_path: Path
) -> None:
    distributed = pytest.importorskip("distributed")
    d = sw.load_sweep(small_file)
    pool = sw.run_sweep(d, tmp_path / "pool", workers=2)
    assert pool.completed == N_SMALL
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    ) as cluster:
        dask = sw.run_sweep(d, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert dask.completed == N_SMALL
    expected = _without_wall(reference_rows)
    assert _without_wall(sw.read_rows(tmp_path / "pool")) == expected
    assert _without_wall(sw.read_rows(tmp_path / "dask")) == expected


@pytest.mark.slow
def test_command_on_a_cluster_of_worker_processes(
    small_file: Path, reference_rows: list[dict], tmp_path: Path
) -> None:
    """``tetherbar sweep --scheduler`` on a LocalCluster of two single-threaded processes."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        args = ["sweep", str(small_file), "--scheduler", cluster.scheduler_address,
                "--out", str(tmp_path), "--quiet", "--no-plot"]  # fmt: skip
        assert cli.main(args) == 0
    assert _without_wall(sw.read_rows(tmp_path)) == _without_wall(reference_rows)


def _stored(db: Path) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1.0) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
    except sqlite3.OperationalError:  # the table is being created
        return 0


def test_resume_after_sigkill(small_file: Path, reference_rows: list[dict], tmp_path: Path) -> None:
    out = tmp_path / "killed"
    db = out / sw.DB_NAME
    cmd = [sys.executable, "-m", "tetherbar", "sweep", str(small_file), "--out", str(out),
           "--workers", "1", "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120.0
        while _stored(db) < 3:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            assert time.monotonic() < deadline, "the sweep stored nothing in 120 s"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker processes
        proc.wait()
    before = _stored(db)
    assert 3 <= before < N_SMALL, f"{before} runs stored before the kill: nothing to resume"
    report = sw.run_sweep(sw.load_sweep(small_file), out, workers=0)
    assert report.skipped == before and report.completed == N_SMALL - before
    rows = sw.read_rows(out)
    assert [r["run_id"] for r in rows] == list(range(N_SMALL))  # each run exactly once
    assert _without_wall(rows) == _without_wall(reference_rows)
    again = sw.run_sweep(sw.load_sweep(small_file), out, workers=0)
    assert again.completed == 0 and again.skipped == N_SMALL


def test_another_sweep_in_the_directory_is_refused(
    small_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    sw.run_sweep(sw.load_sweep(_write(tmp_path, SMALL.replace("[0.0, 6.0]", "[6.0]"))), out,
                 workers=0)  # fmt: skip
    assert cli.main(["sweep", str(small_file), "--out", str(out), "--quiet"]) == 2
    assert "holds the runs of another sweep" in capsys.readouterr().err


# --- export and plot ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def stored(reference_rows: list[dict], small_file: Path, tmp_path_factory: pytest.TempPathFactory):
    """A sweep directory with the reference rows (written by the command line, resumed)."""
    out = tmp_path_factory.mktemp("cli")
    assert cli.main(["sweep", str(small_file), "--out", str(out), "--workers", "0",
                     "--quiet", "--no-plot"]) == 0  # fmt: skip
    return out


def test_export_csv_round_trips(stored: Path, reference_rows: list[dict], tmp_path: Path) -> None:
    target = tmp_path / "rows.csv"
    assert cli.main(["sweep", "export", str(stored), "--out", str(target), "--quiet"]) == 0
    with open(target, newline="") as f:
        read = list(csv.DictReader(f))
    rows = sw.read_rows(stored)
    assert len(read) == len(rows) == N_SMALL
    for got, want in zip(read, rows, strict=True):
        assert list(got) == list(want)
        for key, value in want.items():
            if value is None:
                assert got[key] == ""
            elif isinstance(value, float):
                assert float(got[key]) == value  # repr: exact
            else:
                assert type(value)(got[key]) == value
    assert _without_wall(rows) == _without_wall(reference_rows)


def test_export_parquet_round_trips(stored: Path) -> None:
    pq = pytest.importorskip("pyarrow.parquet")
    assert cli.main(["sweep", "export", str(stored), "--format", "parquet", "--quiet"]) == 0
    table = pq.read_table(stored / "runs.parquet")
    assert table.to_pylist() == sw.read_rows(stored)
    assert str(table.schema.field("run_id").type) == "int64"
    assert str(table.schema.field("status").type) == "string"


def test_plot_writes_the_map(stored: Path, tmp_path: Path) -> None:
    target = tmp_path / "map.png"
    args = ["sweep", "plot", str(stored), "--where", "k=0", "--out", str(target), "--quiet"]
    assert cli.main(args) == 0
    assert target.stat().st_size > 10_000
    # two axes of a three-axis sweep without --where: several runs per cell
    assert cli.main(["sweep", "plot", str(stored), "--out", str(target), "--quiet"]) == 2


def test_outcomes() -> None:
    ok = {"status": "SUCCESS", "final_position_error_m": 1e-4, "final_theta_deg": 0.1}
    assert maps.outcome(ok) == "converged"
    assert maps.outcome(ok | {"final_theta_deg": 5.0}) == "taut, not converged"
    assert maps.outcome(ok, theta_tol_deg=0.01) == "taut, not converged"
    for status in ("CABLE_SLACK", "THROTTLE_UNDEFINED", "ILL_POSED"):
        assert maps.outcome({"status": status}) == status
    assert maps.outcome({"status": "INTEGRATOR_FAILURE"}) == "failure"
    assert maps.outcome({"status": "ERROR"}) == "failure"


def test_outcome_map_draws_one_cell_per_run(reference_rows: list[dict]) -> None:
    ax = map_plots.outcome_map(reference_rows, "attitude_error_deg", "cable_rate_rad_s",
                               where={"k": 0.0})  # fmt: skip
    (mesh,) = ax.collections
    codes = np.asarray(mesh.get_array()).reshape(2, 3)  # (cable rate, attitude)
    leaving = maps.OUTCOMES.index("THROTTLE_UNDEFINED")
    assert (codes[1] == leaving).all() and (codes[0] != leaving).all()


def test_resolved_sweep_file_is_written(stored: Path) -> None:
    text = (stored / sw.RESOLVED_NAME).read_text()
    assert tomllib.loads(text)["sweep"]["name"] == "small"


def test_store_with_the_previous_column_names_resumes_under_the_summary_names(
    stored: Path, small_file: Path, tmp_path: Path
) -> None:
    """A store written before the result columns took the summary's names (``t_end_s``,
    ``min_tension_N``, ``steps``, ``nfev``) reads back, and resumes, under the new names."""
    out = tmp_path / "old"
    out.mkdir()
    shutil.copy(stored / sw.DB_NAME, out / sw.DB_NAME)
    with sqlite3.connect(out / sw.DB_NAME) as conn:
        for old, new in sw.store.RENAMED_COLUMNS.items():
            conn.execute(f'ALTER TABLE runs RENAME COLUMN "{new}" TO "{old}"')
        digest = dict(conn.execute("SELECT key, value FROM meta"))["digest"]
    conn.close()
    expected = sw.read_rows(stored)
    assert {"t_final_s", "tension_min_N", "stats_steps", "stats_nfev"} <= set(expected[0])
    assert sw.read_rows(out) == expected  # read-only: translated, the file is left as it was
    old_csv = sw.export_rows(out, out=tmp_path / "old.csv")
    assert old_csv.read_text() == sw.export_rows(stored, out=tmp_path / "new.csv").read_text()
    report = sw.run_sweep(sw.load_sweep(small_file), out, workers=0)
    assert report.skipped == N_SMALL and report.completed == 0
    with sqlite3.connect(f"file:{out / sw.DB_NAME}?mode=ro", uri=True) as conn:
        columns = [r[1] for r in conn.execute("PRAGMA table_info(runs)")]
        meta = dict(conn.execute("SELECT key, value FROM meta"))
    conn.close()
    assert not set(sw.store.RENAMED_COLUMNS) & set(columns)
    assert set(sw.store.RENAMED_COLUMNS.values()) <= set(columns)
    assert meta["digest"] == digest == sw.load_sweep(small_file).digest
    assert sw.read_rows(out) == expected
    # the renamed table takes new rows under the new names
    store = sw.store.Store(out / sw.DB_NAME, sw.load_sweep(small_file))
    try:
        store.insert(expected[0] | {"tension_min_N": 1.5})
    finally:
        store.close()
    assert sw.read_rows(out)[0]["tension_min_N"] == 1.5


def test_store_with_both_old_and_new_names_is_not_renamed(
    stored: Path, small_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "mixed"
    out.mkdir()
    shutil.copy(stored / sw.DB_NAME, out / sw.DB_NAME)
    with sqlite3.connect(out / sw.DB_NAME) as conn:
        conn.execute('ALTER TABLE runs RENAME COLUMN "stats_steps" TO "steps"')
        conn.execute('ALTER TABLE runs RENAME COLUMN "stats_nfev" TO "nfev"')
        conn.execute('ALTER TABLE runs RENAME COLUMN "t_final_s" TO "t_end_s"')
    conn.close()
    with pytest.raises(sw.SweepError, match="other columns than this sweep's"):
        sw.store.Store(out / sw.DB_NAME, sw.load_sweep(small_file))
    with sqlite3.connect(f"file:{out / sw.DB_NAME}?mode=ro", uri=True) as conn:
        columns = [r[1] for r in conn.execute("PRAGMA table_info(runs)")]
    conn.close()
    assert "tension_min_N" in columns and "t_end_s" in columns  # left as it was


# --- chunks of runs: the worker's batches -----------------------------------------------------

COMPILED = SMALL.replace("[axes]", "[simulation]\ncompiled = true\n\n[axes]")


@pytest.mark.parametrize(
    ("n_runs", "slots", "size"),
    [(12, 2, 2), (1, 2, 1), (0, 2, 1), (10_000, 2, 32), (100, 1, 25), (None, 4, 32)],
)
def test_chunk_size_keeps_every_worker_busy(n_runs: int | None, slots: int, size: int) -> None:
    assert executors.chunk_size(n_runs, slots) == size


def test_chunks_keep_the_runs_in_order() -> None:
    todo = [(rid, {"x": float(rid)}) for rid in range(7)]
    cut = list(executors.chunks(iter(todo), 3))
    assert [len(c) for c in cut] == [3, 3, 1]
    assert [r for c in cut for r in c] == todo


def _same_rows(got: list[dict[str, Any]], expected: list[dict[str, Any]]) -> None:
    """Rows of a chunk against those of single runs: equal but the wall time; the peaks and
    minima over the samples to rounding (the batch reads them from a smaller compiled function
    of the same formulas), everything else exactly."""
    assert len(got) == len(expected)
    for g, e in zip(got, expected, strict=True):
        assert set(g) == set(e)
        for key, value in e.items():
            if key == "wall_time_s":
                assert g[key] > 0
            elif isinstance(value, float):
                assert g[key] == pytest.approx(value, rel=1e-12, abs=1e-13), (g["run_id"], key)
            else:
                assert g[key] == value, (g["run_id"], key)


def test_chunk_rows_equal_those_of_single_runs(tmp_path: Path) -> None:
    """A worker's chunk (the runs of one structure by one ``simulate_many``) gives the rows of
    one ``simulate`` per run, on the compiled engine, including runs that leave the domain."""
    d = sw.load_sweep(_write(tmp_path, COMPILED))
    w = worker.Worker(json.loads(d.payload()))
    runs = list(d.runs())
    single = [w.run(rid, inputs) for rid, inputs in runs]
    assert {r["status"] for r in single} == {"SUCCESS", "THROTTLE_UNDEFINED"}
    _same_rows(w.run_chunk(runs), single)
    _same_rows(sw.run_chunk(d.payload(), runs[3:8]), single[3:8])
