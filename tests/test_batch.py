"""tb.simulate_many: each run as tb.simulate flies it (statuses, event times, metrics), on
seeded random starts of the paper's circle, some of which leave the domain; structures grouped
(one closed loop per controller and plant); bad inputs named."""

from __future__ import annotations

import math
import sys
import warnings
from typing import Any

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.sim.batch import sample_blocks
from tetherbar.sim.metrics import METRICS
from tetherbar.state import ZBAR, X
from tetherbar.transforms import admissible_state, to_cascade

#: Sweep-like settings: short runs, coarse samples, loose tolerances.
OPTS: dict[str, Any] = {"rtol": 1e-6, "atol": 1e-6, "sample_dt": 0.05}
T_FINAL = 3.0
#: Times and wall-clock figures differ between two calls; everything else must not.
NOT_COMPARED = ("wall_time_s", "real_time_factor", "stats_integration_s")


@pytest.fixture(scope="module")
def paper() -> tuple[tb.SystemParams, tb.Controller]:
    p = tb.SystemParams.paper()
    return p, tb.Controller(p, tb.Gains.paper(p), tb.reference.Circle(), compiled=True)


def random_starts(params: tb.SystemParams, ctrl: tb.Controller, n: int, seed: int) -> Any:
    """Starts around the equilibrium: the bar moved and turned, the cables tilted and swinging
    (up to 4 rad/s: some leave the throttle law's domain), thrust along the cables."""
    rng = np.random.default_rng(seed)
    x = np.asarray(to_cascade(params, ctrl.equilibrium(0.0)[ZBAR.z]), dtype=float)

    def turned(u: Any, spread: float) -> Any:
        w = u + spread * rng.normal(size=3)
        return w / np.linalg.norm(w)

    starts = []
    for _ in range(n):
        n1, n2 = turned(x[X.n1], 0.3), turned(x[X.n2], 0.3)
        starts.append(admissible_state(
            params, x[X.p] + rng.uniform(-1.0, 1.0, 3), turned(x[X.n], 0.5), n1, n2,
            omega1=rng.normal(size=3) * rng.uniform(0.0, 4.0),
            omega2=rng.normal(size=3) * rng.uniform(0.0, 4.0), r=np.stack([n1, n2]),
        ))  # fmt: skip
    return np.stack(starts)


def assert_same_run(summary: dict[str, Any], expected: dict[str, Any], what: str) -> None:
    """The batch's summary of a run against simulate's: equal but for times of the call
    (floats to 1e-12 relative: the same samples and arithmetic give the same bits, and the
    tolerance only allows for rounding)."""
    for key, value in expected.items():
        if key in NOT_COMPARED:
            continue
        got = summary.get(key)
        if isinstance(value, float) or isinstance(got, float):
            assert got is not None and value is not None, (what, key, got, value)
            np.testing.assert_allclose(got, value, rtol=1e-12, atol=1e-14, err_msg=f"{what} {key}")
        elif isinstance(value, list):
            np.testing.assert_allclose(got, value, rtol=1e-12, err_msg=f"{what} {key}")
        else:
            assert got == value, (what, key, got, value)


def test_batch_equals_simulate_run_by_run(paper: tuple[tb.SystemParams, tb.Controller]) -> None:
    p, ctrl = paper
    starts = random_starts(p, ctrl, 12, seed=3)
    batch = tb.simulate_many(p, ctrl, starts, T_FINAL, **OPTS)
    assert len(batch) == 12 and batch.structures == 1
    names = {s.name for s in batch.status}
    assert "SUCCESS" in names and names - {"SUCCESS"}, names  # some runs leave the domain
    for i, z0 in enumerate(starts):
        res = tb.simulate(p, ctrl, z0, T_FINAL, **OPTS)
        assert batch.status[i] is res.status
        assert batch.message[i] == res.message
        if res.t_event is None:
            assert math.isnan(batch.t_event[i])
        else:
            assert batch.t_event[i] == pytest.approx(res.t_event, rel=1e-12)
        assert batch.engine[i] == "compiled"
        assert_same_run(batch.summary(i), res.summary(), f"run {i}")


def test_reference_engine_and_kept_results(paper: tuple[tb.SystemParams, tb.Controller]) -> None:
    p, ctrl = paper
    starts = random_starts(p, ctrl, 3, seed=5)
    batch = tb.simulate_many(p, ctrl, starts, 1.0, engine="scipy", results=True, **OPTS)
    assert batch.results is not None and len(batch.results) == 3
    for i, z0 in enumerate(starts):
        res = tb.simulate(p, ctrl, z0, 1.0, engine="scipy", **OPTS)
        assert batch.engine[i] == "scipy"
        np.testing.assert_array_equal(batch.results[i].state, res.state)
        assert_same_run(batch.summary(i), res.summary(), f"run {i}")


def test_varying_plants_are_grouped_by_structure(
    paper: tuple[tb.SystemParams, tb.Controller], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two plants (mass mismatch): two groups, one compiled library (the numbers are an
    input): the second plant compiles nothing, with or without whole results."""
    import subprocess

    p, ctrl = paper
    heavy = p.replace(m=1.1 * p.m)
    starts = random_starts(heavy, ctrl, 4, seed=7)
    plants = [p, heavy, p, heavy]
    starts = np.stack([tb.model.project(q, z) for q, z in zip(plants, starts, strict=True)])
    tb.simulate_many(p, ctrl, starts[:1], 0.1, **OPTS)  # the structure compiled (or loaded)
    compiles: list[Any] = []  # every compiler call goes through subprocess.run
    real = subprocess.run
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: compiles.append(a) or real(*a, **k))
    light = tb.simulate_many(plants, ctrl, starts, 1.0, **OPTS)
    batch = tb.simulate_many(plants, ctrl, starts, 1.0, results=True, **OPTS)
    assert compiles == []
    assert batch.structures == light.structures == 2
    assert batch.results is not None
    for i, (q, z0) in enumerate(zip(plants, starts, strict=True)):
        res = tb.simulate(q, ctrl, z0, 1.0, **OPTS)
        np.testing.assert_allclose(batch.results[i].state, res.state, rtol=0, atol=1e-13)
        assert_same_run(batch.summary(i), res.summary(), f"run {i}")
        assert_same_run(light.summary(i), res.summary(), f"run {i}, metrics only")


def counted_compiles(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every compiler call goes through subprocess.run: the list of them from now on."""
    import subprocess

    compiles: list[Any] = []
    real = subprocess.run
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: compiles.append(a) or real(*a, **k))
    return compiles


def test_varying_gains_and_circles_compile_once(
    paper: tuple[tb.SystemParams, tb.Controller], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A batch over controllers that differ in every gain and in the circle: one structure,
    nothing compiled, no closed loop with the numbers folded in built (the batch binds the
    structure's functions), and each run is simulate's."""
    p, ctrl = paper
    g = tb.Gains.paper(p)
    tb.simulate_many(p, ctrl, [ctrl.equilibrium(0.0)], 0.1, **OPTS)  # the structure compiled
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.control.WellPosednessWarning)
        ctrls = [
            tb.Controller(p, g.replace(**{f: getattr(g, f) * (1 + 0.02 * k)
                                          for f in ("kp", "kv", "kp_n", "kd_n")}),
                          tb.reference.Circle(radius=2.0 + 0.1 * k), compiled=True)
            for k in range(3)
        ]  # fmt: skip
    starts = [c.equilibrium(0.0) for c in ctrls]
    compiles = counted_compiles(monkeypatch)

    def folded(*args: Any) -> Any:
        raise AssertionError("the batch built a closed loop with the numbers folded in")

    with monkeypatch.context() as m:
        m.setattr(sys.modules["tetherbar.sim.batch"], "closed_loop", folded)
        batch = tb.simulate_many(p, ctrls, starts, 1.0, **OPTS)
    assert compiles == [] and batch.structures == 3
    for i, (c, z0) in enumerate(zip(ctrls, starts, strict=True)):
        res = tb.simulate(p, c, z0, 1.0, **OPTS)
        assert batch.engine[i] == "compiled" and batch.status[i] is res.status
        assert_same_run(batch.summary(i), res.summary(), f"run {i}")
    assert len({float(batch.metrics["final_position_error_m"][i]) for i in range(3)}) == 3


def test_rigid_controllers_with_other_numbers_compile_nothing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Torque controllers (step 5) over varying gains and inertias: each run through simulate,
    the structure compiled for the first only."""
    p = tb.SystemParams.paper()
    g = tb.Gains.paper(p)
    ref = tb.reference.Circle()
    laws = [
        tb.TorqueController(p, tb.VehicleParams.for_system(p.replace(m1=1.2 + 0.1 * k)),
                            g.replace(k_w=g.k_w * (1 + 0.1 * k), kp=g.kp * (1 + 0.02 * k)), ref,
                            compiled=True)
        for k in range(3)
    ]  # fmt: skip
    starts = [law.equilibrium(0.0) for law in laws]
    tb.simulate_many(p, laws[:1], starts[:1], 0.1, **OPTS)  # the structure compiled (or loaded)
    compiles = counted_compiles(monkeypatch)
    batch = tb.simulate_many(p, laws[1:], starts[1:], 0.5, **OPTS)
    assert compiles == [] and batch.engine == ["compiled", "compiled"]
    for i, (law, x0) in enumerate(zip(laws[1:], starts[1:], strict=True)):
        res = tb.simulate(p, law, x0, 0.5, **OPTS)
        assert_same_run(batch.summary(i), res.summary(), f"run {i}")


def test_metrics_are_arrays_by_name(paper: tuple[tb.SystemParams, tb.Controller]) -> None:
    p, ctrl = paper
    starts = np.stack([ctrl.equilibrium(0.0)] * 2)
    done: list[tuple[int, int]] = []
    batch = tb.simulate_many(p, ctrl, starts, 0.5, progress=lambda k, n: done.append((k, n)),
                             **OPTS)  # fmt: skip
    assert set(batch.metrics) == {m.name for m in METRICS}
    assert batch.metrics["final_gamma_deg"].shape == (2, 2)
    assert batch.metrics["tension_min_N"].shape == (2,)
    assert np.all(batch.metrics["tension_min_N"] > 0)
    assert done == [(1, 2), (2, 2)]
    assert batch.stats["steps"].min() > 0


@pytest.mark.parametrize("total", [0, 1, 5, 300, 2047, 2048, 2049, 5000])
def test_samplesample_blocks_cover_every_sample_once(total: int) -> None:
    blocks = sample_blocks(total)
    assert [i for a, b in blocks for i in range(a, b)] == list(range(total))
    assert all((b - a) & (b - a - 1) == 0 for a, b in blocks)  # powers of two


BAD_INPUTS: list[tuple[str, dict[str, Any], type[Exception], str]] = [
    ("params of the wrong length", {"params": "two"}, ValueError, "params"),
    ("params not SystemParams", {"params": "one"}, TypeError, "params"),
    ("controllers of the wrong length", {"controller": "two"}, ValueError, "controller"),
    ("a start off the manifold", {"starts": "off"}, ValueError, "initial_states[1]"),
    ("starts not 2-D", {"starts": "flat"}, ValueError, "initial_states"),
    ("an unknown keyword", {"options": {"rtoll": 1e-6}}, TypeError, "rtoll"),
    ("a progress that is not callable", {"options": {"progress": 3}}, TypeError, "progress"),
    ("a bad tolerance", {"options": {"rtol": -1.0}}, ValueError, "rtol"),
]


@pytest.mark.parametrize(("case", "change", "exc", "named"), BAD_INPUTS,
                         ids=[c[0] for c in BAD_INPUTS])  # fmt: skip
def test_bad_inputs_are_named(
    paper: tuple[tb.SystemParams, tb.Controller],
    case: str,
    change: dict[str, Any],
    exc: type[Exception],
    named: str,
) -> None:
    p, ctrl = paper
    eq = ctrl.equilibrium(0.0)
    params: Any = {"two": [p, p], "one": 3.0}.get(change.get("params", ""), p)
    controller: Any = [ctrl] * 2 if change.get("controller") == "two" else ctrl
    starts: Any = np.stack([eq, eq, eq])
    if change.get("starts") == "off":
        starts[1, 0] += 0.5  # bar moved, cables not: off the manifold
        starts[1, 3] += 1.0
    elif change.get("starts") == "flat":
        starts = np.zeros(30 * 3)
    with pytest.raises(exc) as info:
        tb.simulate_many(params, controller, starts, 0.1, **change.get("options", {}))
    assert named in str(info.value), (case, str(info.value))


def test_a_reference_edge_takes_every_output_of_its_samples(
    paper: tuple[tb.SystemParams, tb.Controller], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run whose reference leaves its domain is cut at that sample: the batch then evaluates
    every output of its samples (the light path has only the metrics' ones before the last);
    here the check is made to say so for every run, and the numbers stay simulate's."""
    import tetherbar.sim.batch as batch_module

    p, ctrl = paper
    starts = random_starts(p, ctrl, 3, seed=11)
    calls: list[int] = []

    def edge(*args: Any) -> Any:
        calls.append(1)
        return (1, tb.Status.ILL_POSED, "planted", 0.0)

    monkeypatch.setattr(batch_module, "reference_edge", edge)
    batch = tb.simulate_many(p, ctrl, starts, 1.0, **OPTS)
    assert len(calls) == 3
    for i, z0 in enumerate(starts):
        assert_same_run(batch.summary(i), tb.simulate(p, ctrl, z0, 1.0, **OPTS).summary(), f"{i}")


@pytest.mark.slow
def test_a_reference_that_leaves_its_domain_ends_the_run_as_in_simulate() -> None:
    """``|n*| = 1.1`` from t = 0.5 s (construction checks only t = 0): ILL_POSED at the first
    sample after, the trajectory kept up to it, as ``tb.simulate`` says (a new controller: its
    closed loop is compiled, hence slow the first time)."""
    import casadi as ca

    p = tb.SystemParams.paper()
    ref = tb.reference.PoseReference(
        position=lambda t: [0.0 * t, 0.0 * t, 0.0 * t],
        direction=lambda t: [1.0 + ca.if_else(t < 0.5, 0.0, 0.1), 0.0 * t, 0.0 * t],
        check_times=[0.0],
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.control.WellPosednessWarning)
        ctrl = tb.Controller(p, tb.Gains.paper(p), ref, compiled=True)
    z0 = tb.paper.initial_state(p)
    batch = tb.simulate_many(p, ctrl, [z0], 1.0, **OPTS)
    res = tb.simulate(p, ctrl, z0, 1.0, **OPTS)
    assert res.status is tb.Status.ILL_POSED and batch.status[0] is res.status
    assert batch.engine[0] == "compiled"
    assert_same_run(batch.summary(0), res.summary(), "run 0")


@pytest.mark.slow
def test_many_random_starts_of_15_s_equal_simulate(
    paper: tuple[tb.SystemParams, tb.Controller],
) -> None:
    """1,000 seeded random starts, 15 s each (the sweep's run length): every status, event time
    and metric as ``tb.simulate`` gives it, for the runs that converge and those that leave the
    domain (358 SUCCESS, 641 THROTTLE_UNDEFINED, 1 CABLE_SLACK; about 8 s)."""
    p, ctrl = paper
    starts = random_starts(p, ctrl, 1000, seed=13)
    batch = tb.simulate_many(p, ctrl, starts, 15.0, **OPTS)
    names = {s.name for s in batch.status}
    assert {"SUCCESS", "THROTTLE_UNDEFINED"} <= names, names
    for i, z0 in enumerate(starts):
        res = tb.simulate(p, ctrl, z0, 15.0, **OPTS)
        assert batch.status[i] is res.status and batch.message[i] == res.message, i
        assert_same_run(batch.summary(i), res.summary(), f"run {i}")
