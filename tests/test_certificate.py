"""The taut-cable certificate (docs/certificate.md): the analytic slack bound, IPOPT's minima on
their boundaries, certified starts that stay in the domain, and the paper's entry time."""

from __future__ import annotations

import json

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.analysis.certificate import NUMERICAL, certify
from tetherbar.cli.app import main
from tetherbar.config import load_scenario
from tetherbar.state import ZBAR


@pytest.fixture(scope="module")
def scenario() -> tb.config.Scenario:
    return load_scenario("paper-circle", [])


@pytest.fixture(scope="module")
def ctrl(scenario: tb.config.Scenario) -> tb.Controller:
    return scenario.controller()


@pytest.fixture(scope="module")
def cert(ctrl: tb.Controller) -> tb.analysis.certificate.Certificate:
    return certify(ctrl, seed=0, starts=1)


def _random_states(ctrl: tb.Controller, rng: np.random.Generator, count: int, scale: float):
    P = ctrl.params
    for _ in range(count):
        t = float(rng.uniform(0.0, 15.0))
        x = tb.transforms.to_cascade(P, ctrl.equilibrium(t)[ZBAR.z])
        x = np.asarray(x, dtype=float).ravel() + scale * rng.standard_normal(24)
        unit = [x[6:9], x[12:15], x[15:18]]
        r = rng.standard_normal((2, 3))
        yield t, tb.transforms.admissible_state(
            P, x[0:3], unit[0] / np.linalg.norm(unit[0]), unit[1] / np.linalg.norm(unit[1]),
            unit[2] / np.linalg.norm(unit[2]), v=x[3:6], omega=x[9:12], omega1=x[18:21],
            omega2=x[21:24], r=r,
        )  # fmt: skip


def test_slack_bound_holds_at_random_states(ctrl: tb.Controller) -> None:
    """Theory: with the cascade throttle the tension is |T_icl| n_i . nc_i, so a state with a
    non-positive tension has V4 >= k_Vgamma. Random states far from the equilibrium."""
    rng = np.random.default_rng(1)
    slack = 0
    for t, zb in _random_states(ctrl, rng, 400, 1.5):
        d = ctrl.diagnostics(t, zb)
        if not (d["n_dot_r"].min() > 0 and np.all(np.isfinite(d["V"]))):
            continue
        expected = d["T_cl_norm"] * np.einsum("ij,ij->i", np.reshape(
            tb.model.cable_directions(ctrl.params, zb[ZBAR.z]), (2, 3)), d["nc"])  # fmt: skip
        np.testing.assert_allclose(d["tensions"], expected, rtol=1e-8, atol=1e-8)
        if d["tensions"].min() <= 0.0:
            slack += 1
            assert d["V"][3] >= ctrl.gains.k_Vgamma
    assert slack > 20  # the sample does reach slack cables


def test_levels_and_labels(cert) -> None:
    assert set(cert.levels) == {"slack", "throttle", "force"}
    assert cert.levels["slack"] == 4000.0 and cert.labels["slack"] == "analytic"
    assert cert.labels["throttle"] == NUMERICAL and cert.labels["force"] == NUMERICAL
    assert cert.level == min(cert.levels.values())
    assert cert.periodic and cert.time_window == (0.0, 15.0)
    assert 0.0 < cert.level < cert.levels["slack"]


def test_argmins_lie_on_their_boundary_and_are_admissible(cert, ctrl) -> None:
    assert cert.minima
    for m in cert.minima:
        zb = m.zbar
        assert np.abs(tb.model.constraint_residual(ctrl.params, zb[ZBAR.z])).max() < 1e-7
        assert 0.0 <= m.t <= 15.0
        d = ctrl.diagnostics(m.t, zb)
        assert sum(m.terms.values()) == pytest.approx(m.value, rel=1e-8)
        assert m.dominant in m.terms
        if m.kind.startswith("n"):
            i = int(m.kind[1]) - 1
            assert abs(d["n_dot_r"][i]) < 1e-7
            assert d["n_dot_r"][1 - i] >= -1e-9
            assert m.V4 == pytest.approx(cert.value(m.t, zb), rel=1e-9)
        elif m.kind.startswith("u"):
            i = int(m.kind[1] if m.kind[0] == "T" else m.kind[-1]) - 1
            assert np.linalg.norm(d["ucl"][3 * i : 3 * i + 3]) < 1e-6
            assert m.value == pytest.approx(d["V"][2], rel=1e-8)
        else:
            i = int(m.kind[1] if m.kind[0] == "T" else m.kind[-1]) - 1
            assert d["T_cl_norm"][i] < 1e-6
            assert m.value == pytest.approx(d["V"][0], rel=1e-8)


def test_argmin_shares(cert) -> None:
    """The share of each term of V4 at each boundary's argmin: the terms of the best minimum
    over the minimised function; at the paper's gains the bar's term dominates both."""
    shares = cert.argmin_shares
    assert shares["slack"] is None and set(shares) == set(cert.levels)
    for b in ("throttle", "force"):
        best = cert.best(b)
        assert best is not None and best.value == cert.levels[b]
        assert shares[b] == best.shares
        assert sum(shares[b].values()) == pytest.approx(1.0)
        assert all(0.0 <= v <= 1.0 for v in shares[b].values())
        for k, v in shares[b].items():
            assert v == pytest.approx(best.terms[k] / best.value, rel=1e-8)
        assert max(shares[b], key=lambda k: shares[b][k]) == "bar" == best.dominant
    assert set(shares["throttle"]) == {"bar", "cable directions", "cable rates",
                                       "thrust directions"}  # fmt: skip


def _certified_starts_stay(cert, ctrl, count: int, seed: int) -> tuple[int, int]:
    """Seeded starts at t = 0 spread across the certified boundary (the equilibrium perturbed at
    several scales): every certified one stays in the domain with taut cables."""
    P = ctrl.params
    rng = np.random.default_rng(seed)
    x_star = np.asarray(tb.transforms.to_cascade(P, ctrl.equilibrium(0.0)[ZBAR.z])).ravel()
    r_star = tb.state.thrust_directions(ctrl.equilibrium(0.0))
    inside = outside = 0
    for k in range(count):
        scale = 10.0 ** rng.uniform(-3.3, -2.3)  # the certified set is small: V4 ~ 1e6 |dx|^2
        x = x_star + scale * rng.standard_normal(24)
        unit = [x[6:9] / np.linalg.norm(x[6:9]), x[12:15] / np.linalg.norm(x[12:15]),
                x[15:18] / np.linalg.norm(x[15:18])]  # fmt: skip
        r = r_star.reshape(2, 3) + scale * rng.standard_normal((2, 3))
        zb = tb.transforms.admissible_state(
            P, x[0:3], *unit, v=x[3:6], omega=x[9:12], omega1=x[18:21], omega2=x[21:24], r=r
        )
        if not cert.certifies(0.0, zb):
            outside += 1
            continue
        inside += 1
        result = tb.simulate(P, ctrl, zb, 3.0)
        assert result.status.name == "SUCCESS", (k, result.status, result.message)
        assert result.tensions.min() > 0.0 and result.n_dot_r.min() > 0.0
        assert result.V[-1, 3] <= result.V[0, 3] * (1 + 1e-6)
    return inside, outside


def test_certified_starts_never_leave_the_domain(cert, ctrl) -> None:
    inside, outside = _certified_starts_stay(cert, ctrl, 12, seed=3)
    assert inside >= 2 and outside >= 2  # both sides of the certified boundary are sampled


@pytest.mark.slow
def test_certified_starts_never_leave_the_domain_many(ctrl) -> None:
    cert = certify(ctrl, seed=1, starts=8)
    inside, outside = _certified_starts_stay(cert, ctrl, 1000, seed=4)
    assert inside >= 100 and outside >= 100


def test_entry_time_on_the_paper_run(cert, scenario, ctrl) -> None:
    result = scenario.simulate(controller=ctrl)
    zbar0 = scenario.initial_state(ctrl)
    assert not cert.certifies(0.0, zbar0)
    entry = cert.entry_time(result)
    assert entry is not None and 0.0 < entry < result.t[-1]
    k = int(np.searchsorted(result.t, entry))
    assert cert.value(result.t[k], result.state[k]) < cert.level
    assert all(cert.value(t, s) >= cert.level or not cert.in_domain(t, s)
               for t, s in zip(result.t[:k], result.state[:k], strict=True))  # fmt: skip
    # certified from the entry on: V4 never rises again above the level
    assert np.all(result.V[k:, 3] < cert.level)


@pytest.mark.parametrize(
    ("kwargs", "error", "word"),
    [
        ({"mode": "paper"}, ValueError, "mode"),
        ({"throttle": "naive"}, ValueError, "throttle"),
        ({"backstepping_zeta": False}, ValueError, "backstepping_zeta"),
    ],
)
def test_refusals(scenario, kwargs, error, word) -> None:
    p, g = scenario.params, scenario.gains
    ctrl = tb.Controller(p, g, scenario.build_reference(), **kwargs)
    with pytest.raises(error, match=word):
        certify(ctrl, starts=1)


def test_horizon_required_for_a_non_periodic_reference(scenario) -> None:
    ctrl = tb.Controller(scenario.params, scenario.gains, tb.reference.Hover())
    with pytest.raises(ValueError, match="horizon"):
        certify(ctrl, starts=1)
    with pytest.raises(ValueError, match="starts"):
        certify(scenario.controller(), starts=0)


def _run_command(tmp_path, capsys) -> tuple[int, str, dict]:
    code = main(["certify", "paper-circle", "--out", str(tmp_path), "--starts", "1"])
    out = capsys.readouterr().out
    return code, out, json.loads((tmp_path / "certificate.json").read_text())


def _check_command(code: int, out: str, data: dict) -> None:
    assert code == 0
    assert "perpendicular to its cable" in out and "not certified" in out
    assert "enters the certified set at t =" in out
    assert "terms there: bar " in out  # the share of each term of V4 at each argmin
    assert {"level", "levels", "argmins", "initial_value", "certified", "entry_time_s",
            "argmin_shares"} <= set(data)  # fmt: skip
    assert set(data["levels"]) == {"slack", "throttle", "force"}
    assert data["argmin_shares"]["slack"] is None
    assert sum(data["argmin_shares"]["throttle"].values()) == pytest.approx(1.0)
    assert "sharper" not in data
    assert data["certified"] is False and data["entry_time_s"] > 0.0
    assert data["initial_value"] > data["level"]


def test_command_writes_the_certificate(tmp_path, capsys, monkeypatch, cert) -> None:
    """The command's printing and JSON, with the module's certificate (no second IPOPT run)."""
    from tetherbar.cli.commands import certify as command

    monkeypatch.setattr(command, "certify", lambda *a, **k: cert)
    _check_command(*_run_command(tmp_path, capsys))


@pytest.mark.slow
def test_command_end_to_end(tmp_path, capsys) -> None:
    _check_command(*_run_command(tmp_path, capsys))


def test_command_bad_input(tmp_path, capsys) -> None:
    code = main(["certify", "paper-circle", "--out", str(tmp_path), "--starts", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--starts" in err and "Traceback" not in err
