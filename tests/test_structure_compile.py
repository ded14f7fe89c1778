"""One compile per structure: the numbers of a controller (its parameters, gains and
reference coefficients) and of the plant are an input of the compiled closed loop, not
constants, so controllers that differ only in their numbers share one library.

The parametric graphs compute the folded graphs' formulas with the same operations on the same
values; only the compiled arithmetic may differ (fused multiply-adds, shared subexpressions),
a few ulps per evaluation. The graphs are held to 1e-12 relative (a few thousand ulps: the
law's outputs are sums of terms up to 1e3 times larger than the result); in paper mode to
1e-6: there ``ucl'`` is a first difference (over ``h = 1e-3``) of ``ucl``, which holds second
differences ``(u(t+h) - 2 u(t) + u(t-h))/h^2``, so rounding is divided by ``h^3 = 1e-9``
(measured: 3.4e-9 on ``omega_r``, 2.8e-12 on ``V4``). The runs are held to the
compiled engine's tolerance against the SciPy path (``SAMPLE_TOL`` of ``test_fast_path``: 10
``rtol``, the same steps).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import warnings

import casadi as ca
import numpy as np
import pytest
from _shared import perturbed_zbar

import tetherbar as tb
from tetherbar.control.graphs import symbolic_numbers
from tetherbar.sim.compiled import BoundLoop, hoisted
from tetherbar.sim.loops import parametric_loop
from tetherbar.state import XR
from tetherbar.symbolic import backend

#: As ``test_fast_path.SAMPLE_TOL`` (its docstring says why).
SAMPLE_TOL = 1e-9
#: Parametric against folded graphs, relative to the output's size (module docstring).
GRAPH_RTOL = 1e-12
#: The same in paper mode, whose finite differences divide rounding by h^3 = 1e-9.
PAPER_GRAPH_RTOL = 1e-6

P = tb.SystemParams.paper()
G = tb.Gains.paper(P)
#: Every number different from the paper's (parameters, every gain, the circle).
P2 = tb.SystemParams(m=0.55, J=0.045, m1=1.25, m2=1.45, d1=0.5, d2=-0.5, l1=0.55, l2=0.7, g=9.7)
G2 = G.replace(**{f.name: getattr(G, f.name) * 1.03 for f in dataclasses.fields(G)})
REFERENCES = {
    "circle": tb.reference.Circle(),
    "circle-backwards": tb.reference.Circle(radius=1.2, rate=-0.35, height=0.8),
    "figure-eight": tb.reference.FigureEight(),
    "hover": tb.reference.Hover((0.1, -0.2, 0.4), (1.0, 0.3, 0.0)),
    "point-to-point": tb.reference.PointToPoint(
        (0.0, 0.0, 0.0), (0.8, -0.4, 0.5), t_start=0.5, duration=2.0,
        direction_end=(0.6, 0.8, 0.0),
    ),
}  # fmt: skip


def controller(params, gains, reference, **kw):
    with warnings.catch_warnings():  # the changed gains may fail the sufficient condition
        warnings.simplefilter("ignore", tb.control.WellPosednessWarning)
        return tb.Controller(params, gains, reference, **kw)


@pytest.mark.parametrize("name", list(REFERENCES))
def test_a_reference_with_its_coefficients_as_symbols_is_the_reference(name):
    ref = REFERENCES[name]
    coefficients = ref.coefficients()
    assert coefficients
    syms = {k: ca.SX.sym(k, len(v)) for k, v in coefficients.items()}
    sym_ref = ref.with_coefficients(syms)
    t = ca.SX.sym("t")
    c = ca.vertcat(*syms.values())
    p, n = sym_ref.position(t), sym_ref.direction(t)
    derivs_p, derivs_n = [p], [n]
    for _ in range(tb.reference.REQUIRED_ORDER):
        derivs_p.append(ca.jacobian(derivs_p[-1], t))
        derivs_n.append(ca.jacobian(derivs_n[-1], t))
    f = ca.Function("f", [t, c], [ca.horzcat(*derivs_p), ca.horzcat(*derivs_n)])
    values = np.concatenate([np.asarray(v, dtype=float) for v in coefficients.values()])
    for tt in (0.0, 0.7, 1.9, 4.2):
        P_, N_ = (np.asarray(x).T for x in f(tt, values))
        want = ref.evaluate(tt, order=tb.reference.REQUIRED_ORDER)
        np.testing.assert_allclose(P_, want["p"], rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(N_, want["n"], rtol=1e-14, atol=1e-14)


def test_a_custom_reference_has_no_coefficients_and_keeps_its_numbers_folded():
    ref = tb.reference.PoseReference(
        lambda t: [np.cos(t), np.sin(t), 1.0], lambda t: [-np.sin(t), np.cos(t), 0.0 * t]
    )
    assert ref.coefficients() is None and ref.structure() is ref
    assert symbolic_numbers(P, G, ref) is None
    ctrl = tb.Controller(P, G, ref)
    assert ctrl.parametric() is None and parametric_loop(ctrl, P, "vehicle") is None


CASES = [
    ("circle", {}), ("circle", {"mode": "paper"}), ("circle", {"throttle": "naive"}),
    ("circle-backwards", {}), ("figure-eight", {}), ("hover", {}), ("point-to-point", {}),
    ("circle", {"backstepping_q": False, "backstepping_zeta": False}),
]  # fmt: skip


@pytest.mark.parametrize(("name", "options"), CASES)
def test_parametric_graphs_compute_the_folded_ones(name, options):
    ctrl = controller(P2, G2, REFERENCES[name], **options)
    par = ctrl.parametric()
    assert par is not None
    rng = np.random.default_rng(3)
    rtol = PAPER_GRAPH_RTOL if ctrl.mode == "paper" else GRAPH_RTOL
    for graph in ("vehicle", "diagnostics"):
        folded = getattr(ctrl.graphs, graph)
        free = getattr(par.graphs, graph)
        ins = free.sx_in()
        fn = ca.Function("f", [*ins, par.numbers.symbols], free.call(ins))
        bound = backend.bind(fn, par.values)
        for k in range(4):
            t = 0.9 * k
            zbar = perturbed_zbar(P2, ctrl.equilibrium(t), rng)
            for a, b in zip(bound(t, zbar), folded(t, zbar), strict=True):
                a, b = np.asarray(a), np.asarray(b)
                scale = max(1.0, float(np.abs(b).max()))
                np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale)


def test_the_structure_is_what_is_not_a_number():
    par = controller(P, G, REFERENCES["circle"]).parametric()
    par2 = controller(P2, G2, tb.reference.Circle(radius=1.5, rate=0.5, height=0.2)).parametric()
    assert par.structure == par2.structure and par.graphs is par2.graphs
    assert np.all(par.values != par2.values)  # every number differs
    others = [
        controller(P, G, REFERENCES["circle-backwards"]).parametric(),  # the other sign
        controller(P, G, REFERENCES["figure-eight"]).parametric(),
        controller(P, G, REFERENCES["circle"], mode="paper").parametric(),
        controller(P, G, REFERENCES["circle"], mode="paper", fd_step=2e-3).parametric(),
        controller(P, G, REFERENCES["circle"], throttle="naive").parametric(),
    ]
    structures = [par.structure] + [o.structure for o in others]
    assert len(set(structures)) == len(structures)


def test_two_controllers_differing_in_every_number_share_one_compile(monkeypatch):
    """The second controller's construction and run build no library and compile no loop."""
    builds, loads = [], sys.modules["tetherbar.sim.compiled"].LOADS
    real = backend._build

    def counted(*args, **kw):
        builds.append(args[1])
        return real(*args, **kw)

    monkeypatch.setattr(backend, "_build", counted)
    ref2 = tb.reference.Circle(radius=1.8, rate=2 * math.pi / 14, height=0.6)
    runs = []
    for k, (params, gains, ref) in enumerate(((P, G, REFERENCES["circle"]), (P2, G2, ref2))):
        loads_before, builds_before = loads["count"], len(builds)
        ctrl = controller(params, gains, ref, compiled=True)
        z0 = tb.paper.initial_state(params)
        fast = tb.simulate(params, ctrl, z0, 3.0, engine="compiled")
        if k == 1:  # the structure was compiled for the first one
            assert loads["count"] == loads_before and len(builds) == builds_before, builds
        else:
            assert loads["count"] - loads_before <= 1
        # the reference: the folded graphs, interpreted, on SciPy's DOP853
        ref_run = tb.simulate(params, controller(params, gains, ref), z0, 3.0, engine="scipy")
        assert fast.stats["engine"] == "compiled" and ref_run.stats["engine"] == "scipy"
        assert fast.status is ref_run.status and fast.success
        for key in ("accepted", "rejected", "nfev"):
            assert fast.stats[key] == ref_run.stats[key], key
        np.testing.assert_array_equal(fast.t, ref_run.t)
        np.testing.assert_allclose(fast.state, ref_run.state, rtol=0, atol=SAMPLE_TOL)
        np.testing.assert_allclose(fast.V, ref_run.V, rtol=0, atol=SAMPLE_TOL * 1e3)
        runs.append(fast)
    # different numbers, different runs
    assert np.abs(runs[0].state[-1] - runs[1].state[-1]).max() > 1e-2


def test_the_continuous_realistic_plant_compiles_once_per_structure_and_options(monkeypatch):
    """Lags and a thrust limit (the options are part of the structure): a second controller
    and plant with other numbers build nothing, and both runs are the SciPy path's."""
    builds = []
    real = backend._build

    def counted(*args, **kw):
        builds.append(args[1])
        return real(*args, **kw)

    monkeypatch.setattr(backend, "_build", counted)
    options = tb.sim.PlantOptions(thrust_max=40.0, tau_att=0.02, tau_thrust=0.03)
    finals = []
    for k, (params, gains) in enumerate(((P, G), (P2, G2))):
        before = len(builds)
        ctrl = controller(params, gains, REFERENCES["circle"], compiled=True)
        z0 = tb.paper.initial_state(params)
        fast = tb.simulate(params, ctrl, z0, 2.0, plant=options, engine="compiled")
        if k == 1:
            assert len(builds) == before, builds
        ref_ctrl = controller(params, gains, REFERENCES["circle"])
        ref_run = tb.simulate(params, ref_ctrl, z0, 2.0, plant=options, engine="scipy")
        assert fast.stats["engine"] == "compiled" and fast.success and ref_run.success
        assert fast.stats["nfev"] == ref_run.stats["nfev"]
        np.testing.assert_allclose(fast.state, ref_run.state, rtol=0, atol=SAMPLE_TOL)
        finals.append(fast.state[-1])
    assert np.abs(finals[0] - finals[1]).max() > 1e-3


def test_divisions_by_numbers_become_products_by_reciprocals_computed_once():
    ctrl = controller(P2, G2, REFERENCES["figure-eight"])
    form = parametric_loop(ctrl, P2, "vehicle")
    rhs_q, monitor_q, derive = hoisted(form.rhs, form.monitor)
    q = np.asarray(derive(form.values)).ravel()
    assert len(q) > len(form.values)  # p, then the reciprocals

    def divisions(fn):
        return sum(fn.instruction_id(k) == ca.OP_DIV for k in range(fn.n_instructions()))

    assert divisions(rhs_q) < divisions(form.rhs) - 100
    rng = np.random.default_rng(5)
    for k in range(4):
        t = 1.1 * k
        zbar = perturbed_zbar(P2, ctrl.equilibrium(t), rng)
        for new, old in ((rhs_q(t, zbar, q), form.rhs(t, zbar, form.values)),
                         (monitor_q(t, zbar, q), form.monitor(t, zbar, form.values))):  # fmt: skip
            new, old = np.asarray(new), np.asarray(old)
            scale = max(1.0, float(np.abs(old).max()))
            np.testing.assert_allclose(new, old, rtol=0, atol=GRAPH_RTOL * scale)


def test_reciprocal_form_keeps_every_kind_of_operation():
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    out = ca.vertcat(
        x[0] / p[0] + ca.sin(x[1]) / (p[0] * p[1]),  # two divisions by numbers
        ca.sqrt(x[0]) / p[1] - p[0] / p[1],  # one, and a quotient of numbers (kept)
        ca.fmin(x[0], p[0]) ** 3 + ca.atan2(x[1], t) + p[1] / x[0],  # x in the denominator
    )
    f = ca.Function("f", [t, x, p], [out])
    g, derive = backend.reciprocal_form(f)
    p_value = np.array([2.0, 3.0])
    q = np.asarray(derive(p_value)).ravel()
    np.testing.assert_array_equal(q[:2], p_value)
    np.testing.assert_allclose(q[2:], [0.5, 1 / 6, 1 / 3], rtol=1e-15)  # 1/p0, 1/(p0 p1), 1/p1
    for xv in ([0.4, 0.7], [3.0, -1.0], [1e-3, 2.0]):
        np.testing.assert_allclose(np.asarray(g(0.1, xv, q)), np.asarray(f(0.1, xv, p_value)),
                                   rtol=1e-15, atol=0)  # fmt: skip


def test_a_bound_loop_checks_its_numbers():
    t, s, p = ca.SX.sym("t"), ca.SX.sym("s", 2), ca.SX.sym("p", 3)
    rhs = ca.Function("rhs", [t, s, p], [ca.vertcat(s[1], -p[0] * s[0])])
    monitor = ca.Function("monitor", [t, s, p], [ca.vertcat(1.0 + 0 * t)])
    loop = tb.sim.compiled.CompiledLoop(rhs, monitor)
    assert loop.n_params == 3
    with pytest.raises(ValueError, match=r"p must have 3 numbers, got shape \(2,\)"):
        BoundLoop(loop, np.ones(2))
    with pytest.raises(ValueError, match="rhs and monitor must take the same inputs"):
        tb.sim.compiled.CompiledLoop(rhs, ca.Function("monitor", [t, s], [1.0 + 0 * t]))
    # the harmonic oscillator s'' = -p0 s at two frequencies, from one library
    grid = np.linspace(0.0, 1.0, 11)
    for omega2 in (1.0, 4.0):
        run = BoundLoop(loop, np.array([omega2, 0.0, 0.0])).start(
            np.array([1.0, 0.0]), 1.0, grid, rtol=1e-10, atol=1e-10, max_step=np.inf,
            max_steps=None, default_steps=1000, steps_per_second=1000.0,
        )  # fmt: skip
        assert run.init() == tb.sim.compiled.Code.STARTED
        assert run.advance() == tb.sim.compiled.Code.DONE
        np.testing.assert_allclose(run.samples[:, 0], np.cos(np.sqrt(omega2) * grid), atol=1e-8)


def test_fold_numbers_keeps_the_numbers_in_the_code():
    ctrl = tb.Controller(P, G, REFERENCES["circle"], fold_numbers=True)
    assert ctrl.fold_numbers and ctrl.parametric() is None
    assert parametric_loop(ctrl, P, "vehicle") is None


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REFERENCES))
@pytest.mark.parametrize("kind", ["vehicle", "fully_actuated"])
def test_the_parametric_and_folded_compiled_runs_agree(name, kind):
    """Every reference kind and both ideal loops: the numbers as an input and folded in (each
    compiles its own libraries), on the compiled engine, against the SciPy path.

    The point-to-point move starts with the run and ends after it: its clamp at the ends of the
    move is a kink in the sixth derivative, on which the engines' step-size control decides on
    a few ulps (a step more or fewer, and 1e-9 apart, folded or not)."""
    ref = REFERENCES[name]
    if name == "point-to-point":
        ref = tb.reference.PointToPoint(
            (0.0, 0.0, 0.0), (0.8, -0.4, 0.5), t_start=0.0, duration=4.0,
            direction_end=(0.6, 0.8, 0.0),
        )  # fmt: skip
    runs = []
    for fold in (False, True):
        ctrl = controller(P2, G2, ref, compiled=True, fold_numbers=fold)
        if kind == "vehicle":
            z0 = tb.paper.initial_state(P2)
            fly = tb.simulate
        else:
            z0 = tb.paper.initial_state(P2)[:24]
            fly = tb.simulate_fully_actuated
        fast = fly(P2, ctrl, z0, 3.0, engine="compiled")
        slow = fly(P2, ctrl, z0, 3.0, engine="scipy")
        assert fast.stats["engine"] == "compiled" and fast.status is slow.status
        assert fast.stats["nfev"] == slow.stats["nfev"]
        np.testing.assert_allclose(fast.state, slow.state, rtol=0, atol=SAMPLE_TOL)
        runs.append(fast)
    np.testing.assert_allclose(runs[0].state, runs[1].state, rtol=0, atol=SAMPLE_TOL)


# --- the rigid vehicles --------------------------------------------------------------------

#: Every number of the rigid law different from the paper's scenario: the parameters and
#: gains above (step 5's among them), the inertias of other masses, the circle, a constant
#: heading.
RIGID_CASES = (
    (P, tb.VehicleParams.for_system(P), G, tb.reference.Circle(), None),
    (P2, tb.VehicleParams.for_system(P2), G2,
     tb.reference.Circle(radius=1.3, rate=2 * math.pi / 18, height=0.6), lambda t: (0.3, -0.2)),
)  # fmt: skip


#: The rigid runs' length, s (the SciPy path's reference runs interpret the folded law).
T_RIGID = 0.5


def torque_controller(params, vehicles, gains, ref, heading, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tb.control.WellPosednessWarning)
        return tb.TorqueController(params, vehicles, gains, ref, heading, **kw)


def rigid_start(params, heading):
    """The paper's initial bar and cables, the vehicles at the heading's angles at rest."""
    psi = (0.0, 0.0) if heading is None else heading(0.0)
    return tb.rigid.rigid_state(tb.paper.initial_state(params), psi)


def counted_builds(monkeypatch):
    builds = []
    real = backend._build

    def counted(*args, **kw):
        builds.append(args[1])
        return real(*args, **kw)

    monkeypatch.setattr(backend, "_build", counted)
    return builds


def test_rigid_parametric_graphs_compute_the_folded_ones():
    """Each graph of step 5 on its numbers as an input, with the second case's numbers, is
    the graph with those numbers folded in (at states off the reference, 3 times)."""
    params, vehicles, gains, ref, heading = RIGID_CASES[1]
    first = torque_controller(*RIGID_CASES[0])
    tc = torque_controller(params, vehicles, gains, ref, heading)
    par, par0 = tc.parametric(), first.parametric()
    assert par.structure == par0.structure and par.graphs is par0.graphs
    assert par.symbols.numel() == len(par.values)
    assert not np.array_equal(par.values, par0.values)
    rng = np.random.default_rng(5)
    for name in ("torque", "closed_loop", "lyapunov", "diagnostics"):
        folded, graph = getattr(tc.graphs, name), getattr(par.graphs, name)
        ins = graph.sx_in()
        with_p = ca.Function("with_p", [*ins, par.symbols], graph.call(ins))
        for t in (0.0, 0.9, 2.3):
            x = tc.equilibrium(t)
            x[XR.R1.start : XR.Omega2.stop] += 0.05 * rng.standard_normal(24)
            x = tb.rigid.project_rotations(x)
            for a, b in zip(with_p.call([t, x, par.values]), folded.call([t, x]), strict=True):
                a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
                np.testing.assert_allclose(a, b, rtol=0, atol=GRAPH_RTOL * (1 + np.abs(b).max()))
    e = ca.SX.sym("t")
    eq = ca.Function("eq", [e, par.symbols], [par.graphs.equilibrium(e)])
    np.testing.assert_allclose(np.asarray(eq(0.4, par.values)).ravel(), tc.equilibrium(0.4),
                               rtol=0, atol=GRAPH_RTOL)  # fmt: skip


def test_a_rigid_law_with_other_structure_or_folded_numbers():
    params, vehicles, gains, ref, _ = RIGID_CASES[0]
    moving = torque_controller(params, vehicles, gains, ref, lambda t: (0.1 * t, 0.0))
    still = torque_controller(params, vehicles, gains, ref, lambda t: (0.1, 0.0))
    assert moving.parametric().structure != still.parametric().structure
    assert moving.parametric().values.size == still.parametric().values.size - 2
    full = tb.VehicleParams(inertia=([[0.02, 0.001, 0], [0.001, 0.02, 0], [0, 0, 0.03]],
                                     (0.015, 0.015, 0.0275)))  # fmt: skip
    other = torque_controller(params, full, gains, ref, None)
    assert other.parametric().structure != still.parametric().structure
    assert (
        torque_controller(params, vehicles, gains, ref, None, fold_numbers=True).parametric()
        is None
    )
    step4 = controller(params, gains, ref, compiled=True)
    sampled = tb.control.RateLoopController(step4, vehicles, 50.0, rate_hz=500.0)
    assert sampled.parametric() is None  # its hold keeps its numbers folded in


@pytest.mark.parametrize("plant", ["ideal", "rotors"])
def test_two_rigid_controllers_differing_in_every_number_share_one_compile(monkeypatch, plant):
    """The second torque controller's construction and run build no library, and each run
    is the SciPy path's (the folded law, interpreted): the same steps, samples to 1e-9; on
    the rotors, whose allocation clips the rotor speeds (a kink in the vector field), within
    the SciPy path's own error, as ``test_fast_path`` allows."""
    builds, loads = counted_builds(monkeypatch), sys.modules["tetherbar.sim.compiled"].LOADS
    finals = []
    for k, case in enumerate(RIGID_CASES):
        options = None
        if plant == "rotors":  # the rotors' numbers differ too (an input of the code)
            sized = tb.sim.RotorOptions.for_system(case[0]).rotors
            options = tb.sim.RotorOptions(rotors=tuple(
                dataclasses.replace(r, arm_length=r.arm_length * (1 + 0.1 * k),
                                    motor_time_constant=r.motor_time_constant * (1 - 0.2 * k))
                for r in sized))  # fmt: skip
        loads_before, builds_before = loads["count"], len(builds)
        law = torque_controller(*case, compiled=True)
        x0 = rigid_start(case[0], case[4])
        fast = tb.simulate(case[0], law, x0, T_RIGID, engine="compiled", plant=options)
        if k == 1:  # the structure was compiled for the first one
            assert loads["count"] == loads_before and len(builds) == builds_before, builds
        ref_run = tb.simulate(case[0], torque_controller(*case), x0, T_RIGID, engine="scipy",
                              plant=options)  # fmt: skip
        assert fast.stats["engine"] == "compiled" and ref_run.stats["engine"] == "scipy"
        assert fast.status is ref_run.status and fast.success, fast.message
        np.testing.assert_array_equal(fast.t, ref_run.t)
        if options is None:
            for key in ("accepted", "rejected", "nfev"):
                assert fast.stats[key] == ref_run.stats[key], key
            np.testing.assert_allclose(fast.rigid_state, ref_run.rigid_state, rtol=0,
                                       atol=SAMPLE_TOL)  # fmt: skip
            np.testing.assert_allclose(fast.torques, ref_run.torques, rtol=0, atol=SAMPLE_TOL)
        else:
            accepted = ref_run.stats["accepted"]
            assert abs(fast.stats["accepted"] - accepted) <= 2 + 0.03 * accepted
            tight = tb.simulate(case[0], law, x0, T_RIGID, engine="scipy", plant=options,
                                rtol=1e-12, atol=1e-12)  # fmt: skip
            own = np.abs(tight.rigid_state - ref_run.rigid_state).max()
            np.testing.assert_allclose(fast.rigid_state, ref_run.rigid_state, rtol=0,
                                       atol=2 * own + SAMPLE_TOL)  # fmt: skip
        finals.append(fast.rigid_state[-1])
    assert np.abs(finals[0] - finals[1]).max() > 1e-2  # different numbers, different runs


def test_two_continuous_rate_loops_share_one_compile(monkeypatch):
    builds = counted_builds(monkeypatch)
    finals = []
    for k, (params, vehicles, gains, ref, _) in enumerate(RIGID_CASES):
        before = len(builds)
        step4 = controller(params, gains, ref, compiled=True)
        law = tb.control.RateLoopController(step4, vehicles, 40.0 + 20 * k,
                                            integral_gain=100.0 + 50 * k)  # fmt: skip
        x0 = rigid_start(params, None)
        fast = tb.simulate(params, law, x0, T_RIGID, engine="compiled")
        if k == 1:
            assert len(builds) == before, builds
        folded = tb.control.RateLoopController(
            controller(params, gains, ref), vehicles, 40.0 + 20 * k, integral_gain=100.0 + 50 * k
        )
        ref_run = tb.simulate(params, folded, x0, T_RIGID, engine="scipy")
        assert fast.stats["engine"] == "compiled" and fast.success, fast.message
        assert fast.stats["nfev"] == ref_run.stats["nfev"]
        np.testing.assert_allclose(fast.rigid_state, ref_run.rigid_state, rtol=0, atol=SAMPLE_TOL)
        finals.append(fast.rigid_state[-1])
    assert np.abs(finals[0] - finals[1]).max() > 1e-2
