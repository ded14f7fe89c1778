"""Each exact derivative the controller uses against a central finite difference along the loop.

The closed loop is integrated tightly (DOP853, rtol 1e-13) and the quantity ``f(t, s(t))`` is
differenced along the solution with steps h and h/2: the residual of a second-order central
difference must fall by about 4 when h halves (the expected order), and be small.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tetherbar as tb
from tetherbar.control.graphs import DIAGNOSTIC_NAMES, ControllerGraphs
from tetherbar.sim.loops import closed_loop
from tetherbar.state import X, z_of
from tetherbar.symbolic.backend import FastFunction

P = tb.SystemParams.paper()
G = tb.Gains.paper(P)
T0 = 0.3
H = (4e-3, 2e-3)


@pytest.fixture(scope="module")
def ctrl():
    return tb.Controller(P, G, tb.reference.Circle(rate=tb.paper.PAPER_RATE), mode="exact")


def _solution(rhs, s0):
    times = sorted({T0 + k * h for h in H for k in (-1, 0, 1)})
    sol = solve_ivp(lambda t, y: rhs(t, y)[0], (0.0, max(times)), s0, method="DOP853",
                    rtol=1e-13, atol=1e-13, t_eval=times, dense_output=False)  # fmt: skip
    assert sol.success
    return dict(zip(np.round(sol.t, 12), sol.y.T, strict=True))


@pytest.fixture(scope="module")
def fully_actuated_path(ctrl):
    z0 = z_of(tb.paper.initial_state(P))
    return _solution(FastFunction(ctrl.graphs.fully_actuated_loop), z0)


@pytest.fixture(scope="module")
def vehicle_path(ctrl):
    loop = closed_loop(ctrl, P, "vehicle")
    return _solution(loop.fast_rhs, tb.paper.initial_state(P))


def _differences(path, f, order):
    """Central differences of order 1 or 2 of f(t, s(t)) at T0 for each h in H."""
    out = []
    for h in H:
        fm, f0, fp = (f(T0 + k * h, path[round(T0 + k * h, 12)]) for k in (-1, 0, 1))
        out.append((fp - fm) / (2 * h) if order == 1 else (fp - 2 * f0 + fm) / h**2)
    return out


def _assert_converges(exact, fds, what):
    errors = [np.linalg.norm(fd - exact) for fd in fds]
    scale = np.linalg.norm(exact)
    assert errors[1] < 1e-4 * max(scale, 1.0), (what, errors, scale)
    ratio = errors[0] / errors[1]
    assert 3.0 < ratio < 5.0, (what, errors, ratio)  # second order: error ~ h^2


def _cascade(ctrl, name):
    cascade = FastFunction(ctrl.graphs.cascade)
    index = ctrl.graphs.cascade.name_out().index(name)

    def f(t, z):
        return cascade(t, tb.transforms.to_cascade(P, z))[index]

    return f


def test_u_dot_and_u_ddot(ctrl, fully_actuated_path):
    step1 = FastFunction(ctrl.graphs.step1)

    def u(t, z):
        x = tb.transforms.to_cascade(P, z)
        out = step1(t, x[X.x1])
        return np.concatenate([out[0], out[1]])

    z0 = fully_actuated_path[round(T0, 12)]
    _assert_converges(_cascade(ctrl, "u_dot")(T0, z0), _differences(fully_actuated_path, u, 1),
                      "u'")  # fmt: skip
    _assert_converges(_cascade(ctrl, "u_ddot")(T0, z0), _differences(fully_actuated_path, u, 2),
                      "u''")  # fmt: skip


@pytest.mark.parametrize(("quantity", "rate"), [("q", "q_dot"), ("omega_cl", "omega_cl_dot")])
def test_cable_law_rates(ctrl, fully_actuated_path, quantity, rate):
    z0 = fully_actuated_path[round(T0, 12)]
    exact = _cascade(ctrl, rate)(T0, z0)
    _assert_converges(exact, _differences(fully_actuated_path, _cascade(ctrl, quantity), 1), rate)


def test_ucl_dot_along_vehicle_loop(ctrl, vehicle_path):
    ucl = FastFunction(ctrl.graphs.ucl)
    diag = ctrl.graphs.diagnostics
    zbar0 = vehicle_path[round(T0, 12)]
    exact = np.asarray(diag(t=T0, zbar=zbar0)["ucl_dot"]).ravel()
    fds = _differences(vehicle_path, lambda t, s: ucl(t, z_of(s))[0], 1)
    _assert_converges(exact, fds, "ucl'")


def test_graphs_record(ctrl):
    """The graphs are a frozen record with one field per graph, each named as its field (the
    compiled-mode cache and the C export name libraries and symbols after the graph)."""
    graphs = ctrl.graphs
    assert isinstance(graphs, ControllerGraphs)
    names = [f.name for f in dataclasses.fields(graphs)]
    assert names == [
        "step1", "cascade", "ucl", "ucl_checked", "fully_actuated_loop", "vehicle",
        "lyapunov", "equilibrium", "diagnostics",
    ]  # fmt: skip
    assert [name for name, _ in graphs.items()] == names
    for name, fn in graphs.items():
        assert fn.name() == name
    assert tuple(graphs.diagnostics.name_out()) == DIAGNOSTIC_NAMES
    with pytest.raises(dataclasses.FrozenInstanceError):
        graphs.vehicle = graphs.ucl  # type: ignore[misc]
    # the record is what the controller evaluates: the same numbers through either path
    zbar = ctrl.equilibrium(0.4)
    U, w = ctrl.vehicle_command(0.4, zbar)
    U_g, w_g, _ = (np.asarray(v, dtype=float).ravel() for v in graphs.vehicle(0.4, zbar))
    np.testing.assert_array_equal(U, U_g)
    np.testing.assert_array_equal(w.ravel(), w_g)
