"""The sharper certificate (docs/certificate.md, "A sharper condition"): the weighted function
``V_ag = (alpha - 1) V1 + (1 - gamma) V2 + gamma V4``, its identity along the closed loop, the
bound that makes it non-increasing, and the share of the taut starts each condition certifies.

The identity ``dV_ag/dt = W_ag`` is checked as in tests/test_lyapunov.py: ``dV_ag/dt`` is a
CasADi directional derivative of the controller's ``V`` along the closed-loop field built here
(``tb.model.vector_field_underactuated``), independent of the ``W`` formulas; relative residual
below 1e-9 (a correct implementation meets it to about 1e-15).
"""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest
from _shared import perturbed_zbar

import tetherbar as tb
from tetherbar.analysis.certificate import NUMERICAL, certify
from tetherbar.analysis.sharper import (
    RATIO,
    WeightedCertificate,
    admissible_alpha,
    certify_weighted,
    coupling_budget,
    ratio_graph,
    weighted_graph,
)
from tetherbar.cli.app import main
from tetherbar.state import ZBAR, X

TOL = 1e-9


@pytest.fixture(scope="module")
def scenario() -> tb.config.Scenario:
    return tb.config.load_scenario("paper-circle", [])


@pytest.fixture(scope="module")
def ctrl(scenario: tb.config.Scenario) -> tb.Controller:
    return scenario.controller(compiled=True)


@pytest.fixture(scope="module")
def cert4(ctrl: tb.Controller):
    return certify(ctrl, seed=0, starts=1)


@pytest.fixture(scope="module")
def sharp(ctrl: tb.Controller) -> WeightedCertificate:
    return certify_weighted(ctrl, seed=0, starts=1)


def _along_loop(ctrl: tb.Controller, alpha: float, gamma: float) -> ca.Function:
    """(t, zbar) -> (dV_ag/dt along the closed loop, W_ag, cross_q, cross_w)."""
    t, zb = ca.SX.sym("t"), ca.SX.sym("zbar", 30)
    veh = ctrl.graphs.vehicle(t=t, zbar=zb)
    zbar_dot = tb.model.vector_field_underactuated(ctrl.params, zb, veh["U"], veh["omega_r"])
    o = weighted_graph(ctrl, alpha, gamma)(t=t, zbar=zb)
    dV = ca.jtimes(o["V"], ca.vertcat(t, zb), ca.vertcat(1, zbar_dot))
    return ca.Function("along", [t, zb], [dV, o["W"], o["cross_q"], o["cross_w"]])


def _states(ctrl: tb.Controller, count: int, seed: int):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        t = float(rng.uniform(0.0, 15.0))
        zb = perturbed_zbar(ctrl.params, ctrl.equilibrium(t), rng)
        if ctrl.diagnostics(t, zb)["n_dot_r"].min() > 0.0:
            out.append((t, zb))
    return out


@pytest.mark.parametrize("weights", [(5.2, 0.05), (3.0, 0.5), (1.0, 1.0)])
def test_identity_along_the_closed_loop(ctrl, weights) -> None:
    """dV_ag/dt = W_ag to 1e-9; dropping either cross term breaks it (unless its weight is 0)."""
    alpha, gamma = weights
    f = _along_loop(ctrl, alpha, gamma)
    kVg = ctrl.gains.k_Vgamma
    worst = worst_q = worst_w = 0.0
    for t, zb in _states(ctrl, 30, seed=11):
        dV, W, cq, cw = (float(v) for v in f(t, zb))
        worst = max(worst, abs(dV - W) / abs(W))
        worst_q = max(worst_q, abs(dV - (W + (alpha - 1.0) * cq)) / abs(W))
        worst_w = max(worst_w, abs(dV - (W - (1.0 - gamma) * kVg * cw)) / abs(W))
    assert worst < TOL
    if alpha > 1.0:
        assert worst_q > 1e3 * TOL  # the step-1 cross term is in W_ag (small beside k_Vr)
    if gamma < 1.0:
        assert worst_w > 1e3 * TOL  # the step-2/step-3 cross term is in W_ag


def test_levels_weights_and_labels(sharp: WeightedCertificate, ctrl) -> None:
    G = ctrl.gains
    assert set(sharp.levels) == {"slack", "throttle", "force", "bar"}
    assert sharp.level == min(sharp.levels.values())
    assert sharp.levels["slack"] == G.k_Vgamma and sharp.labels["throttle"] == NUMERICAL
    assert sharp.labels["bar"] == RATIO
    assert sharp.levels["bar"] == pytest.approx(sharp.alpha * sharp.bar_level, rel=1e-12)
    # alpha is the largest weight the bound on rho admits: (a - 1)^2 / a rho margin = 4 A
    rho = sharp.ratio_found * sharp.ratio_margin
    a = sharp.alpha
    assert a > 1.0
    assert (a - 1.0) ** 2 / a * rho == pytest.approx(4.0 * coupling_budget(G, sharp.gamma))
    assert admissible_alpha(G, sharp.gamma, rho) == a
    assert admissible_alpha(G, 1e-4, rho) == 1.0  # A(gamma) < 0: no weight on V1 is allowed
    data = sharp.to_dict()
    assert data["alpha"] == a and data["gamma"] == sharp.gamma and "bar" in data["levels"]
    assert set(data["argmin_shares"]["throttle"]) == {
        "bar", "cable directions", "cable rates", "thrust directions"}  # fmt: skip


def test_argmins_of_the_weighted_function(sharp: WeightedCertificate, ctrl) -> None:
    assert sharp.minima
    for m in sharp.minima:
        assert sum(m.terms.values()) == pytest.approx(m.value, rel=1e-8)
        assert sum(m.shares.values()) == pytest.approx(1.0)
        if m.kind.startswith("n"):
            i = int(m.kind[1]) - 1
            assert abs(ctrl.diagnostics(m.t, m.zbar)["n_dot_r"][i]) < 1e-7
            assert m.value == pytest.approx(sharp.value(m.t, m.zbar), rel=1e-9)
    best = sharp.best("throttle")
    assert best is not None and best.dominant == "bar"


def test_weighted_derivative_nonpositive_in_the_certified_set(sharp, ctrl) -> None:
    """Step 3 of the proof at sampled states: inside {V_ag < level} and the domain, V1 is below
    bar_level, rho below the bound used, and W_ag <= 0 (states at random times, perturbed at
    scales on both sides of the level)."""
    f = weighted_graph(ctrl, sharp.alpha, sharp.gamma)
    rng = np.random.default_rng(8)
    P = ctrl.params
    inside = 0
    for _ in range(400):
        t = float(rng.uniform(0.0, 15.0))
        x = np.asarray(tb.transforms.to_cascade(P, ctrl.equilibrium(t)[ZBAR.z])).ravel()
        scale = 10.0 ** rng.uniform(-3.0, -1.0)
        x = x + scale * rng.standard_normal(24)
        unit = [x[s] / np.linalg.norm(x[s]) for s in (X.n, X.n1, X.n2)]
        r = tb.state.thrust_directions(ctrl.equilibrium(t)).reshape(2, 3)
        zb = tb.transforms.admissible_state(
            P, x[X.p], *unit, v=x[X.v], omega=x[X.omega], omega1=x[X.omega1],
            omega2=x[X.omega2], r=r + scale * rng.standard_normal((2, 3)),
        )  # fmt: skip
        if not sharp.certifies(t, zb):
            continue
        inside += 1
        V, W, rho = (float(v) for v in f(t, zb)[:3])
        assert V == pytest.approx(sharp.value(t, zb), rel=1e-12)
        assert ctrl.diagnostics(t, zb)["V"][0] < sharp.bar_level
        assert rho <= sharp.ratio_found * sharp.ratio_margin
        assert W <= 0.0, (t, V, W)
    assert 50 < inside < 400  # both sides of the level are sampled


def test_rho_bound_at_random_bar_states(sharp: WeightedCertificate, ctrl) -> None:
    """No sampled bar state with V1 <= bar_level has rho above the supremum IPOPT found (a check
    that can fail: a larger rho would mean the search missed a maximum)."""
    f = ratio_graph(ctrl)
    P = ctrl.params
    rng = np.random.default_rng(2)
    inside = 0
    for _ in range(3000):
        t = float(rng.uniform(0.0, 15.0))
        x = np.asarray(tb.transforms.to_cascade(P, ctrl.equilibrium(t)[ZBAR.z])).ravel()[:12]
        x = x + 10.0 ** rng.uniform(-2.0, 0.5) * rng.standard_normal(12)
        n = x[X.n] / np.linalg.norm(x[X.n])
        x[X.n] = n
        x[X.omega] = x[X.omega] - n * (n @ x[X.omega])
        rho, V1 = (float(v) for v in f(t, x))
        if V1 <= sharp.bar_level:
            inside += 1
            assert rho <= sharp.ratio_found * (1 + 1e-9), (t, x.tolist(), rho)
    assert inside > 300


def _starts(ctrl: tb.Controller, count: int, seed: int, low: float = -3.6, high: float = -0.8):
    """Seeded starts at t = 0: the equilibrium's cascade coordinates and thrust directions each
    perturbed by a Gaussian of scale 10**U(low, high), across both certified boundaries."""
    P = ctrl.params
    rng = np.random.default_rng(seed)
    x_star = np.asarray(tb.transforms.to_cascade(P, ctrl.equilibrium(0.0)[ZBAR.z])).ravel()
    r_star = tb.state.thrust_directions(ctrl.equilibrium(0.0)).reshape(2, 3)
    for _ in range(count):
        scale = 10.0 ** rng.uniform(low, high)
        x = x_star + scale * rng.standard_normal(24)
        unit = [x[X.n] / np.linalg.norm(x[X.n]), x[X.n1] / np.linalg.norm(x[X.n1]),
                x[X.n2] / np.linalg.norm(x[X.n2])]  # fmt: skip
        yield tb.transforms.admissible_state(
            P, x[X.p], *unit, v=x[X.v], omega=x[X.omega], omega1=x[X.omega1],
            omega2=x[X.omega2], r=r_star + scale * rng.standard_normal((2, 3)),
        )  # fmt: skip


def share_table(
    certs: dict, ctrl: tb.Controller, count: int, seed: int, t_final: float, high: float = -0.8
) -> dict:
    """Fly ``count`` seeded starts for ``t_final`` s; every start a condition certifies must
    stay in the domain with taut cables and its function must not rise. Returns the number of
    taut starts and, per condition (and for the union), how many of them it certifies."""
    taut = 0
    counts = dict.fromkeys([*certs, "union"], 0)
    left = 0
    for zb in _starts(ctrl, count, seed, high=high):
        flags = {name: c.certifies(0.0, zb) for name, c in certs.items()}
        result = tb.simulate(ctrl.params, ctrl, zb, t_final)
        ok = result.status.name == "SUCCESS"
        taut += ok
        left += not ok
        for name, c in certs.items():
            if flags[name]:
                assert ok, (name, result.status, result.message)
                assert result.tensions.min() > 0.0 and result.n_dot_r.min() > 0.0
                values = [c.value(t, s) for t, s in zip(result.t, result.state, strict=True)]
                assert max(values) <= values[0] * (1 + 1e-6) + 1e-9, name
        if ok:
            for name in certs:
                counts[name] += flags[name]
            counts["union"] += any(flags.values())
    return {"taut": taut, "left": left, **counts}


def test_certified_starts_stay_and_the_sharper_condition_certifies_more(cert4, sharp, ctrl) -> None:
    table = share_table({"V4": cert4, "V_ag": sharp}, ctrl, 14, seed=21, t_final=3.0)
    print(table)
    assert table["V4"] >= 2 and table["taut"] - table["V_ag"] >= 1  # both sides sampled
    assert table["V_ag"] > table["V4"]


@pytest.mark.slow
def test_shares_on_many_starts(ctrl) -> None:
    """1,000 seeded starts, 10-s runs, certificates of 8 starts per problem (docs/certificate.md
    quotes the table this prints)."""
    certs = {"V4": certify(ctrl, seed=1, starts=8),
             "V_ag": certify_weighted(ctrl, seed=1, starts=8)}  # fmt: skip
    table = share_table(certs, ctrl, 1000, seed=4, t_final=10.0, high=0.0)
    print(table, {k: f"{table[k] / table['taut']:.1%}" for k in ("V4", "V_ag", "union")})
    assert table["V_ag"] > table["V4"] >= 100 and table["taut"] - table["union"] >= 100
    assert table["left"] >= 20  # the sample reaches starts that leave the domain


def test_paper_start_and_entry(sharp, cert4, scenario, ctrl) -> None:
    """The paper's start is certified by neither; its run enters the sharper set no later than
    the V4 set, and never leaves it."""
    result = scenario.simulate(controller=ctrl)
    zbar0 = scenario.initial_state(ctrl)
    assert not sharp.certifies(0.0, zbar0)
    e4, ew = cert4.entry_time(result), sharp.entry_time(result)
    assert ew is not None and e4 is not None and 0.0 < ew <= e4
    k = int(np.searchsorted(result.t, ew))
    values = [sharp.value(t, s) for t, s in zip(result.t[k:], result.state[k:], strict=True)]
    assert max(values) < sharp.level


@pytest.mark.parametrize(
    ("kwargs", "error", "word"),
    [
        ({"gamma": 0.0}, ValueError, "gamma"),
        ({"gamma": 1.5}, ValueError, "gamma"),
        ({"gamma": "0.1"}, TypeError, "gamma"),
        ({"bar_level": -1.0}, ValueError, "bar_level"),
        ({"bar_level": math.nan}, ValueError, "bar_level"),
        ({"ratio_margin": 0.5}, ValueError, "ratio_margin"),
        ({"starts": 0}, ValueError, "starts"),
        ({"seed": 1.5}, ValueError, "seed"),
    ],
)
def test_bad_input(ctrl, kwargs, error, word) -> None:
    with pytest.raises(error, match=word):
        certify_weighted(ctrl, **kwargs)


def test_refused_outside_exact_mode(scenario) -> None:
    ctrl = tb.Controller(scenario.params, scenario.gains, scenario.build_reference(), mode="paper")
    with pytest.raises(ValueError, match="mode"):
        certify_weighted(ctrl, starts=1)


def test_command_with_sharper(tmp_path, capsys, monkeypatch, cert4, sharp) -> None:
    """``tetherbar certify --sharper``: both certificates printed and in certificate.json (the
    module's certificates, no second IPOPT run)."""
    from tetherbar.cli.commands import certify as command

    monkeypatch.setattr(command, "certify", lambda *a, **k: cert4)
    monkeypatch.setattr(command, "certify_weighted", lambda *a, **k: sharp)
    code = main(["certify", "paper-circle", "--out", str(tmp_path), "--starts", "1", "--sharper"])
    out = capsys.readouterr().out
    assert code == 0
    assert "sharper: V = (alpha-1) V1 + (1-gamma) V2 + gamma V4" in out and "bar      level" in out
    assert out.count("enters the certified set at t =") == 2
    assert "the bar term of V4 dominates" in out and "the bar term of V dominates" in out
    data = json.loads((tmp_path / "certificate.json").read_text())
    s = data["sharper"]
    assert s["alpha"] == sharp.alpha and s["gamma"] == sharp.gamma
    assert s["level"] == sharp.level and s["certified"] is False
    assert 0.0 < s["entry_time_s"] <= data["entry_time_s"]
    assert s["initial_value"] == pytest.approx(sharp.value(0.0, tb.paper.initial_state(
        sharp.controller.params)), rel=1e-9)  # fmt: skip


@pytest.mark.parametrize(
    ("argv", "word"),
    [
        (["--sharper", "--gamma", "0"], "--gamma"),
        (["--sharper", "--gamma", "1.5"], "--gamma"),
        (["--sharper", "--gamma", "x"], "--gamma"),
        (["--max-iter", "0"], "--max-iter"),
    ],
)
def test_command_bad_input(tmp_path, capsys, argv, word) -> None:
    code = main(["certify", "paper-circle", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert code == 2 and word in err and "Traceback" not in err
