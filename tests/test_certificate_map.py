"""The certificate in sweeps (``[simulation] certify = true``): the columns ``certified`` and
``entry_time_s``, the certificate's three classes on the tension map, and the check that no
certified start ever leaves the domain (docs/certificate.md).

The starts are near the paper's equilibrium (the scenario's ``initial.kind = equilibrium``),
where ``V4`` crosses the level: the bar's position offset and attitude error and the cables'
rates are drawn so that some starts are certified and others are not.
"""

from __future__ import annotations

import json
import sqlite3
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tetherbar import sweeps as sw
from tetherbar.analysis.certificate import Certificate
from tetherbar.analysis.maps import CERTIFICATE_CLASSES, certificate_class, has_certificate
from tetherbar.config import load_scenario
from tetherbar.sweeps.perturb import initial_state, load_base
from tetherbar.viz import maps as map_plots

NEAR = """
[sweep]
name = "near"
scenario = "paper-circle"
overrides = ["initial.kind=equilibrium"]
t_final = {t_final}

[simulation]
certify = true
certify_starts = 1

[initial]
relative_to = "scenario"

[axes]
position_offset_m = {{ uniform = [-0.8, 0.8] }}
attitude_error_deg = {{ uniform = [0.0, 0.8] }}
cable_rate_rad_s = {{ uniform = [-0.012, 0.012] }}

[random]
samples = {samples}
seed = 7
"""

GRID = """
[sweep]
name = "classes"
scenario = "paper-circle"
overrides = ["initial.kind=equilibrium"]
t_final = 2.0

[simulation]
certify = true
certify_starts = 1

[initial]
relative_to = "scenario"

[axes]
attitude_error_deg = { values = [0.0, 0.3, 30.0] }
cable_rate_rad_s = { values = [0.0, 0.005, 6.0] }

[plot]
x = "attitude_error_deg"
y = "cable_rate_rad_s"
"""


def _run(tmp: Path, text: str) -> tuple[sw.SweepDefinition, Path, list[dict[str, Any]]]:
    path = tmp / "sweep.toml"
    path.write_text(text)
    definition = sw.load_sweep(path)
    out = tmp / "out"
    report = sw.run_sweep(definition, out, workers=0)
    assert report.completed == definition.n_runs and report.errors == 0
    return definition, out, sw.read_rows(out)


def _check_sample(definition: sw.SweepDefinition, rows: list[dict[str, Any]]) -> float:
    """No certified start leaves the domain; ``certified`` is ``V4(0) < level`` recomputed here
    from the run's inputs; the sample has starts on both sides. Returns the share certified."""
    base = load_base(definition.scenario, definition.overrides, None, "test")
    ctrl = load_scenario("paper-circle", []).controller()
    levels = {r["certificate_level"] for r in rows}
    assert len(levels) == 1  # one controller: one level, whatever the start
    level = levels.pop()
    assert 0.0 < level <= ctrl.gains.k_Vgamma
    # V4 and the domain test of the controller, at the sweep's level (computed by the worker)
    cert = Certificate(level, {}, {}, {}, (), (0.0, 1.0), True, 1, 0, ctrl)
    z0 = np.asarray(ctrl.equilibrium(0.0), dtype=float)
    inputs = dict(definition.runs())
    for r in rows:
        zbar0 = initial_state(base.params, z0, base.reference, base.params, definition.initial,
                              inputs[r["run_id"]])  # fmt: skip
        v0 = cert.value(0.0, zbar0)
        assert bool(r["certified"]) == (v0 < cert.level and cert.in_domain(0.0, zbar0)), r
        if r["certified"]:
            assert r["status"] == "SUCCESS", f"a certified start left the domain: {r}"
            assert r["tension_min_N"] > 0 and r["min_n_dot_r"] > 0
            assert r["entry_time_s"] == 0.0
        elif r["entry_time_s"] is not None:
            assert r["entry_time_s"] > 0.0
    share = float(np.mean([bool(r["certified"]) for r in rows]))
    assert 0.1 < share < 0.9, f"the sample is not spread on both sides of the level: {share}"
    return share


def test_certified_starts_of_a_sweep_never_leave_the_domain(tmp_path: Path) -> None:
    definition, out, rows = _run(tmp_path, NEAR.format(t_final=2.0, samples=30))
    share = _check_sample(definition, rows)
    print(f"certified at t = 0: {share:.0%} of {len(rows)}")
    meta = sw.read_definition(out)["simulation"]
    assert meta["certify"] is True and meta["certify_starts"] == 1
    with sqlite3.connect(out / sw.DB_NAME) as db:
        stored = json.loads(dict(db.execute("SELECT key, value FROM meta"))["certificates"])
    (entry,) = stored.values()
    assert entry["level"] == rows[0]["certificate_level"] == min(entry["levels"].values())
    assert entry["levels"]["slack"] == 4000.0 and entry["starts"] == 1 and entry["periodic"]


@pytest.mark.slow
def test_certified_starts_of_a_sweep_never_leave_the_domain_many(tmp_path: Path) -> None:
    definition, _, rows = _run(tmp_path, NEAR.format(t_final=10.0, samples=1000))
    assert len(rows) == 1000
    share = _check_sample(definition, rows)
    print(f"certified at t = 0: {share:.0%} of {len(rows)}")


def test_three_class_map(tmp_path: Path) -> None:
    _, _, rows = _run(tmp_path, GRID)
    assert has_certificate(rows)
    classes = {(r["attitude_error_deg"], r["cable_rate_rad_s"]): certificate_class(r) for r in rows}
    assert classes[(0.0, 0.0)] == "certified at t = 0"
    assert classes[(0.3, 0.0)] == "certified at t = 0"
    assert all(classes[(a, 6.0)] == "left the domain" for a in (0.0, 0.3, 30.0))
    assert classes[(30.0, 0.0)] in ("certified after entry", "taut, never certified")
    counts = Counter(classes.values())
    assert set(counts) <= set(CERTIFICATE_CLASSES)
    assert {"certified at t = 0", "left the domain"} <= set(counts)
    assert counts["certified at t = 0"] + counts["certified after entry"] >= 3

    fig = map_plots.sweep_figure(rows, "attitude_error_deg", "cable_rate_rad_s")
    assert len(fig.axes) == 4  # three maps and the tension colour bar
    legend = fig.axes[1].get_legend()
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == [f"{c} ({counts[c]})" for c in CERTIFICATE_CLASSES if counts[c]]
    fig.savefig(tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 0


def test_without_certify_the_columns_and_digest_are_unchanged(tmp_path: Path) -> None:
    text = GRID.replace("certify = true\ncertify_starts = 1\n", "")
    plain = tmp_path / "plain.toml"
    plain.write_text(text)
    off = tmp_path / "off.toml"
    off.write_text(text.replace("[simulation]\n", "[simulation]\ncertify = false\n"))
    a, b = sw.load_sweep(plain), sw.load_sweep(off)
    assert a.digest == b.digest and "certify" not in a.simulation
    assert [n for n, _ in sw.worker.result_columns(a.simulation)] == [
        n for n, _ in sw.RESULT_COLUMNS
    ]
    rows = [{"status": "SUCCESS", "attitude_error_deg": 0.0, "cable_rate_rad_s": 0.0}]
    assert not has_certificate(rows) and certificate_class(rows[0]) is None


@pytest.mark.parametrize(
    ("edit", "word"),
    [
        (("certify = true\n", ""), "certify_starts"),
        (
            ('"initial.kind=equilibrium"', '"initial.kind=equilibrium", "mode=paper"'),
            "mode='paper'",
        ),
        (('"initial.kind=equilibrium"', '"initial.kind=equilibrium", "throttle=naive"'), "naive"),
    ],
)
def test_refusals(tmp_path: Path, edit: tuple[str, str], word: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(GRID.replace(*edit))
    with pytest.raises(sw.SweepError, match="simulation") as info:
        sw.load_sweep(path)
    assert word in str(info.value)
