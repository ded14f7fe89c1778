"""Scenario files (tetherbar.config): the schema, the loader's messages, overrides, the TOML
writer, the presets, and the progress callback of tb.simulate.

Everything here is fast (no run longer than 0.2 s of simulated time): the commands that run
whole scenarios are tested in test_commands.py.
"""

from __future__ import annotations

import io
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import tetherbar as tb
from tetherbar import config as sc
from tetherbar import state
from tetherbar.cli.commands._shared import ProgressBar
from tetherbar.config import ScenarioError, load_scenario, parse_scenario, value_text

PRESETS = ["figure-eight", "hover-step", "paper-circle", "paper-circle-rate-loop",
           "paper-circle-rigid", "paper-fig4", "point-to-point"]  # fmt: skip
#: The paper's circle with rigid vehicles on the rotor plant, from the paper's state with the
#: desired body rates: every other key of [vehicles] and [rotors] at its default.
RIGID = {"vehicles": {"initial_rates": "desired"}, "rotors": {}}


def _error(data: dict[str, Any], overrides: list[str] | None = None) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, overrides or [], source="test.toml")
    return info.value


# --- presets ----------------------------------------------------------------------------------


def test_the_presets_are_shipped() -> None:
    assert sc.preset_names() == PRESETS
    assert all(sc.preset_descriptions().values())


@pytest.mark.parametrize("name", PRESETS)
def test_preset_round_trips_through_to_toml(name: str) -> None:
    """The resolved TOML reads back as the same scenario, and writing it again changes
    nothing (floats are written with repr, so the round trip is exact)."""
    s = load_scenario(name)
    text = s.to_toml()
    again = parse_scenario(tomllib.loads(text), name="other")
    assert again == s
    assert again.to_toml() == text
    assert s.well_posedness().rigorous_slack > 0.0


@pytest.mark.parametrize(("preset", "mode"), [("paper-fig4", "paper"), ("paper-circle", "exact")])
def test_paper_presets_are_the_papers_scenario(preset: str, mode: Any) -> None:
    """The two presets are the paper's section VII: its system and the authors' gains, the
    circle of radius 2 m at 0.5 m at the authors' rate (paper mode, 12.99 s) or the text's
    (exact mode, 30 s), from the paper's initial state; tb.paper.setup(mode) is that preset."""
    s = load_scenario(preset)
    assert (s.mode, s.duration) == (mode, 12.99 if mode == "paper" else 30.0)
    assert s.params == tb.SystemParams.paper()
    assert s.gains == tb.Gains.paper()
    rate = tb.paper.AUTHORS_RATE if mode == "paper" else tb.paper.PAPER_RATE
    assert s.reference == {"kind": "circle", "radius": 2.0, "rate": rate, "height": 0.5}
    assert s.initial == {"kind": "paper"}
    assert s.integrator["method"] == ("euler" if mode == "paper" else "DOP853")
    assert s.integrator["dt"] == tb.sim.PAPER_DT
    setup = tb.paper.setup(mode)
    assert (setup.params, setup.gains, setup.t_final, setup.mode) == (
        s.params, s.gains, s.duration, mode,
    )  # fmt: skip
    assert setup.reference.describe() == s.build_reference().describe()
    np.testing.assert_array_equal(setup.zbar0, s.initial_state())
    assert tb.paper.setup(mode, t_final=0.25).t_final == 0.25


def test_paper_initial_state() -> None:
    """The paper's start (theory §10.3): bar at the origin along e1, cables vertical, at rest,
    thrust along e3; for other parameters too (the attachments and lengths follow)."""
    p = tb.SystemParams.paper().replace(d1=0.3, l2=1.1)
    z = tb.paper.initial_state(p)
    np.testing.assert_array_equal(state.bar_position(z), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.bar_direction(z), [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.vehicle_positions(z), [[0.3, 0.0, 0.5], [-0.55, 0.0, 1.1]])
    np.testing.assert_array_equal(state.vehicle_velocities(z), np.zeros((2, 3)))
    np.testing.assert_array_equal(state.bar_velocity(z), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.bar_angular_velocity(z), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.thrust_directions(z), [[0.0, 0.0, 1.0]] * 2)


def test_mismatched_plant_starts_on_its_own_manifold() -> None:
    """With plant.mismatch_l1/l2/d1/d2 the nominal initial state is not on the plant's manifold
    (tb.simulate refuses it); Scenario.simulate starts the plant from its projection."""
    s = load_scenario("paper-circle", ["duration=0.05", "plant.mismatch_l1=0.1",
                                       "plant.mismatch_l2=-0.1", "plant.mismatch_d1=0.05",
                                       "plant.mismatch_d2=-0.05"])  # fmt: skip
    plant, zbar0 = s.plant_params(), s.initial_state()
    with pytest.raises(ValueError, match="manifold"):
        tb.model.check_admissible(plant, "zbar0", zbar0)
    res = s.simulate()
    assert res.success, res.status
    projected = tb.model.project(plant, zbar0)
    tb.model.check_admissible(plant, "zbar0", projected)
    np.testing.assert_allclose(res.state[0], projected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(state.bar_position(res.state[0]), state.bar_position(zbar0))
    # the nominal plant starts from the nominal state itself
    nominal = s.with_overrides([f"plant.mismatch_{n}=0.0" for n in ("l1", "l2", "d1", "d2")])
    np.testing.assert_array_equal(nominal.simulate().state[0], zbar0)


# --- defaults and objects ---------------------------------------------------------------------


def test_an_empty_file_is_the_papers_task_in_exact_mode() -> None:
    s = parse_scenario({}, name="empty")
    assert (s.name, s.mode, s.duration, s.throttle, s.compiled) == (
        "empty", "exact", 30.0, "cascade", False,
    )  # fmt: skip
    assert s.params == tb.SystemParams.paper()
    assert s.gains == tb.Gains.paper()
    assert s.reference == {"kind": "circle", "radius": 2.0, "rate": 2 * math.pi / 15,
                           "height": 0.5}  # fmt: skip
    assert s.initial == {"kind": "paper"}
    assert s.plant_options() is None and s.plant_params() == s.params


def test_default_separation_gain_follows_the_parameters() -> None:
    """gains.k defaults to 0.25 m g d1 / J of the scenario's own parameters."""
    s = parse_scenario({"params": {"m": 0.8, "d1": 0.5}})
    assert s.gains.k == pytest.approx(0.25 * 0.8 * 9.81 * 0.5 / 0.04, rel=1e-15)
    assert parse_scenario({"params": {"m": 0.8}, "gains": {"k": 1.0}}).gains.k == 1.0


def test_integrator_method_follows_the_mode() -> None:
    assert parse_scenario({"mode": "paper"}).integrator["method"] == "euler"
    assert parse_scenario({}).integrator["method"] == "DOP853"
    assert parse_scenario({"integrator": {"method": "RK45"}}).simulate_options()["method"] == "RK45"


@pytest.mark.parametrize(
    "reference",
    [
        {"kind": "figure-eight", "size": 1.0, "rate": -0.3},
        {"kind": "hover", "position": [1, 2, 3], "direction": [0, 2, 0]},
        {"kind": "point-to-point", "end": [1, 1, 1], "direction_end": [0, 1, 0], "order": 6},
    ],
)
def test_reference_tables_build_their_reference(reference: dict[str, Any]) -> None:
    s = parse_scenario({"reference": reference, "duration": 2.0})
    built = s.build_reference().describe()
    assert built["kind"] == reference["kind"]
    for key, value in reference.items():
        if key in ("kind", "direction"):
            continue
        np.testing.assert_allclose(built[key], value)
    if reference["kind"] == "hover":
        np.testing.assert_allclose(built["direction"], [0.0, 1.0, 0.0])  # normalised when used


def test_pose_initial_state_is_admissible() -> None:
    """Bar pose, cable directions (not unit: normalised) and rates give a state on the
    manifold; the thrust directions default to the cables'."""
    s = parse_scenario(
        {"initial": {"kind": "pose", "p": [0.1, 0.2, 0.3], "n": [0, 2, 0], "n1": [1, 0, 1],
                     "omega1": [0.0, 1.0, 0.5], "v": [0.2, 0.0, 0.0]}}
    )  # fmt: skip
    z = s.initial_state()
    p = s.params
    assert float(np.abs(tb.model.constraint_residual(p, state.z_of(z))).max()) < 1e-12
    p1 = state.vehicle_positions(z)[0]
    n1 = (p1 - state.bar_position(z) - p.d1 * state.bar_direction(z)) / p.l1
    np.testing.assert_allclose(n1, np.array([1.0, 0.0, 1.0]) / math.sqrt(2), atol=1e-15)
    r1, r2 = state.thrust_directions(z)
    np.testing.assert_allclose(r1, n1, atol=1e-15)  # r1 = n1
    np.testing.assert_allclose(r2, [0.0, 0.0, 1.0])  # r2 = n2 = e3


def test_equilibrium_initial_state_is_the_controllers() -> None:
    s = parse_scenario({"initial": {"kind": "equilibrium"}, "duration": 1.0})
    ctrl = s.controller()
    np.testing.assert_array_equal(s.initial_state(ctrl), ctrl.equilibrium(0.0))


# --- rejected scenarios: the message names the key ----------------------------------------------

BAD: list[tuple[str, dict[str, Any], str, str]] = [
    ("unknown key", {"params": {"mass": 1.0}}, "params.mass", "did you mean params.m"),
    ("unknown table", {"gain": {"kp": 1.0}}, "gain", "unknown table"),
    ("unknown top-level key", {"durration": 3.0}, "durration", "did you mean duration"),
    ("table as value", {"params": 3}, "params", "expected a table"),
    ("wrong type", {"params": {"m": "heavy"}}, "params.m", "got a string"),
    ("bool for a number", {"duration": True}, "duration", "got a boolean"),
    ("negative mass", {"params": {"m": -0.5}}, "params.m", "expected a number in [0.001, 1000]"),
    ("zero cable", {"params": {"l2": 0}}, "params.l2", "in [0.01, 100]"),
    ("nan", {"params": {"J": math.nan}}, "params.J", "params.J = nan"),
    ("infinite duration", {"duration": math.inf}, "duration", "expected a number > 0"),
    ("d1 == d2", {"params": {"d1": 0.3, "d2": 0.3}}, "params.d2", "must differ"),
    ("negative gain", {"gains": {"kv": -1.0}}, "gains.kv", "expected a number in [0.001, 1000]"),
    ("bad choice", {"mode": "exakt"}, "mode", 'did you mean "exact"'),
    ("short vector", {"reference": {"kind": "hover", "position": [1, 2]}},
     "reference.position", "expected a list of 3 numbers"),
    ("zero direction", {"reference": {"kind": "hover", "direction": [0, 0, 0]}},
     "reference.direction", "the zero vector"),
    ("key of another kind", {"reference": {"kind": "hover", "radius": 2.0}},
     "reference.radius", 'reference.kind = "hover"'),
    ("float order", {"reference": {"kind": "point-to-point", "order": 5.5}},
     "reference.order", "expected an integer"),
    ("low order", {"reference": {"kind": "point-to-point", "order": 3}},
     "reference.order", "an integer in [5, 10]"),
    ("opposite turn", {"reference": {"kind": "point-to-point", "direction_end": [-1, 0, 0]}},
     "reference.direction_end", "opposite"),
    ("pose key without pose", {"initial": {"p": [0, 0, 1]}}, "initial.p", "initial.kind"),
    ("thrust away from the cable", {"initial": {"kind": "pose", "r1": [0, 0, -1]}},
     "initial.r1", "n1 . r1 > 0"),
    ("cable along the bar", {"initial": {"kind": "pose", "n2": [1, 0, 0]}},
     "initial.n2", "not along the bar"),
    ("unknown plant option", {"plant": {"wind": 1.0}}, "plant.wind", "unknown key"),
    ("negative lag", {"plant": {"tau_att": -0.1}}, "plant.tau_att", "0 or a number in [0.001, 10]"),
    ("noise without a rate", {"plant": {"noise_position": 0.01}}, "plant.control_rate", "> 0"),
    ("ill-posed gains", {"gains": {"kp": 30.0}}, "gains.kp", "well-posedness"),
    ("ill-posed separation", {"gains": {"k": 80.0}}, "gains.k", "well-posedness"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "data", "key", "text"), BAD, ids=[b[0] for b in BAD])
def test_bad_scenarios_name_the_key(what: str, data: dict[str, Any], key: str, text: str) -> None:
    exc = _error(data)
    assert exc.key == key, str(exc)
    message = str(exc)
    assert message.startswith("test.toml: ")
    assert key in message and text in message, message


def test_message_shows_value_and_expectation() -> None:
    msg = str(_error({"params": {"m": -0.5}}))
    assert msg == "test.toml: params.m = -0.5: expected a number in [0.001, 1000] (bar mass, kg)"


def test_well_posedness_message_says_what_to_lower() -> None:
    msg = str(_error({"gains": {"kp": 30.0}}))
    assert "authors' bookkeeping leaves slack" in msg and "Lower gains.kp" in msg
    # the loader can be asked not to refuse them (tetherbar check prints the table)
    s = parse_scenario({"gains": {"kp": 30.0}}, check_well_posedness=False)
    assert s.well_posedness().authors_slack < 0.0


def test_slightly_ill_posed_gains_are_accepted() -> None:
    """Only a negative slack in the authors' bookkeeping is refused: between the two
    bookkeepings the run is allowed (and monitored)."""
    s = parse_scenario({"gains": {"kp": 12.0}}, name="x")
    wp = s.well_posedness()
    assert wp.rigorous_slack < 0.0 <= wp.authors_slack


def test_file_errors(tmp_path: Path) -> None:
    broken = tmp_path / "broken.toml"
    broken.write_text("[params\nm = 1\n")
    with pytest.raises(ScenarioError, match=r"broken.toml: not valid TOML"):
        load_scenario(broken)
    with pytest.raises(ScenarioError, match=r"did you mean hover-step\?"):
        load_scenario("hover-stp")
    with pytest.raises(ScenarioError, match=r"is not a file"):
        load_scenario(tmp_path)


def test_file_name_is_the_default_name(tmp_path: Path) -> None:
    path = tmp_path / "my-run.toml"
    path.write_text('mode = "paper"\nduration = 1.0\n')
    s = load_scenario(path)
    assert (s.name, s.source, s.mode) == ("my-run", str(path), "paper")


# --- overrides --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "key", "value"),
    [
        ("gains.kp=2", "gains.kp", 2),
        ("duration = 5.5", "duration", 5.5),
        ("reference.end=[1, 0, 1.5]", "reference.end", [1, 0, 1.5]),
        ("mode=paper", "mode", "paper"),
        ('mode="paper"', "mode", "paper"),
        ("compiled=true", "compiled", True),
        ("integrator.max_step=inf", "integrator.max_step", math.inf),
    ],
)
def test_override_values_are_toml(text: str, key: str, value: Any) -> None:
    assert sc.parse_override(text) == (key, value)


@pytest.mark.parametrize("text", ["gains.kp", "=3", "gains..kp=1", "gains.kp="])
def test_malformed_override(text: str) -> None:
    with pytest.raises(ScenarioError, match="--set"):
        sc.parse_override(text)


def test_overrides_apply_and_are_named_in_messages() -> None:
    s = load_scenario("hover-step", ["gains.kp=2.0", "reference.position=[0, 0, 1]"])
    assert s.gains.kp == 2.0 and s.reference["position"] == [0.0, 0.0, 1.0]
    assert "kp = 2.0  #" in s.to_toml()
    with pytest.raises(ScenarioError, match=r"params\.m = -1 \(from --set\)"):
        load_scenario("hover-step", ["params.m=-1"])
    with pytest.raises(ScenarioError, match="duration is a value, not a table"):
        load_scenario("hover-step", ["duration.x=1"])


def test_changing_the_kind_drops_the_other_kinds_keys() -> None:
    """--set reference.kind=hover on a circle preset: the circle's keys go, the hover's
    defaults (or --set values) come."""
    s = load_scenario("paper-circle", ["reference.kind=hover", "reference.position=[1, 0, 1]"])
    assert s.reference == {"kind": "hover", "position": [1.0, 0.0, 1.0],
                           "direction": [1.0, 0.0, 0.0]}  # fmt: skip
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-circle", ["reference.radius=3", "reference.kind=hover"])
    assert info.value.key == "reference.radius"
    s = load_scenario("paper-circle", ["initial.kind=pose", "initial.n1=[0.1, 0, 1]"])
    assert s.initial["kind"] == "pose" and s.initial["n1"] == [0.1, 0.0, 1.0]


def test_with_overrides_copies() -> None:
    s = load_scenario("hover-step")
    t = s.with_overrides(["gains.kp=2.5"])
    assert t.gains.kp == 2.5 and s.gains.kp == tb.Gains.paper().kp


# --- the TOML writer --------------------------------------------------------------------------

_texts = st.text(st.characters(codec="utf-8"), max_size=40)


@given(
    st.one_of(
        st.booleans(),
        st.integers(-(2**63), 2**63 - 1),
        st.floats(allow_nan=False),
        _texts,
        st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=4),
    )
)
def test_value_text_round_trips(value: Any) -> None:
    """Every value the writer emits is read back by tomllib as the same value (floats bit
    for bit, strings with quotes, backslashes, control characters and any code point)."""
    back = tomllib.loads(f"v = {value_text(value)}")["v"]
    assert back == value and type(back) is type(value)
    if isinstance(value, float):
        assert math.copysign(1.0, back) == math.copysign(1.0, value)


def test_value_text_specials() -> None:
    assert value_text(math.inf) == "inf"
    assert math.isnan(tomllib.loads(f"v = {value_text(math.nan)}")["v"])
    assert value_text('a "b"\n\x7f') == '"a \\"b\\"\\n\\u007f"'
    with pytest.raises(TypeError):
        value_text({"a": 1})


def test_resolved_toml_documents_every_key() -> None:
    s = load_scenario("point-to-point")
    text = s.to_toml()
    for key in sc.SCHEMA:
        table, _, name = key.rpartition(".")
        if table in sc.OPTIONAL_TABLES:
            assert f"[{table}]" not in text
            continue
        if table == "initial" and name != "kind":
            continue  # the preset starts from the paper's state: no pose keys
        if table == "reference" and name not in s.reference:
            continue
        assert f"\n{name} = " in text, key
    assert "[plant]" in text
    assert max(len(line) for line in text.splitlines()) <= 100
    rigid = parse_scenario(RIGID).to_toml()
    rate_loop = parse_scenario({**RIGID, "vehicles": {"law": "rate-loop"}}).to_toml()
    for key in sc.SCHEMA:
        table, _, name = key.rpartition(".")
        if table in sc.OPTIONAL_TABLES:
            only = sc.SCHEMA[key].only_for
            text = rate_loop if only is not None and "rate-loop" in only[1] else rigid
            assert f"\n{name} = " in text, key
    assert max(len(line) for t in (rigid, rate_loop) for line in t.splitlines()) <= 100


# --- rigid vehicles: the [vehicles] and [rotors] tables ------------------------------------------


def test_rigid_scenario_round_trips_through_to_toml() -> None:
    s = parse_scenario(RIGID)
    preset = load_scenario("paper-circle-rigid")
    assert s.values() | {"name": preset.name, "description": preset.description} == preset.values()
    text = s.to_toml()
    again = parse_scenario(tomllib.loads(text), name="other")
    assert again == s and again.to_toml() == text
    assert "[vehicles]" in text and "[rotors]" in text


def test_scenarios_without_vehicles_have_no_rigid_tables() -> None:
    s = load_scenario("hover-step", ["duration=0.5"])
    assert s.vehicles is None and s.rotors is None and not s.rigid
    assert "vehicles" not in s.to_dict() and "rotors" not in s.to_dict()
    assert isinstance(s.controller(), tb.Controller)
    assert s.initial_state().shape == (state.ZBAR_SIZE,)
    assert s.with_overrides(["gains.kp=2.0"]).vehicles is None


def test_vehicles_table_builds_the_torque_controller() -> None:
    from tetherbar import rigid

    s = parse_scenario(
        {"gains": {"k_w": 50.0, "k_Vpsi": 1e5},
         "vehicles": {"inertia1": [[0.02, 0.001, 0.0], [0.001, 0.02, 0.0], [0.0, 0.0, 0.03]],
                      "psi1": 0.4, "psi2": -0.7}},
    )  # fmt: skip
    assert s.rigid and s.rotors is None and s.rotor_options() is None
    ctrl = s.controller()
    assert isinstance(ctrl, tb.TorqueController)
    assert ctrl.vehicles.J(0)[0][1] == 0.001 and ctrl.vehicles.J(1)[2][2] == 0.0275  # m2 = 1.5
    assert ctrl.gains is s.gains  # step 5's gains are [gains]' keys, read from Gains
    assert (ctrl.gains.k_w, ctrl.gains.k_Vpsi, ctrl.gains.k_psi) == (50.0, 1e5, 5.0)
    x0 = s.initial_state(ctrl)
    assert x0.shape == (state.X_RIGID_SIZE,)
    np.testing.assert_array_equal(rigid.zbar_of(x0), s.zbar_state())
    np.testing.assert_array_equal(s.zbar_state(), load_scenario("paper-circle").initial_state())
    np.testing.assert_array_equal(rigid.body_rates(x0), 0.0)
    b = rigid.heading_axes(x0)  # r_i = e3: the heading axis is (cos psi, sin psi, 0)
    np.testing.assert_allclose(b[0], [math.cos(0.4), math.sin(0.4), 0.0], atol=1e-15)
    np.testing.assert_allclose(b[1], [math.cos(-0.7), math.sin(-0.7), 0.0], atol=1e-15)
    np.testing.assert_allclose(ctrl.diagnostics(0.0, x0)["phi"], 0.0, atol=1e-12)
    # the desired rates: no rate error at t = 0 (and not zero rates)
    x1 = s.with_overrides(["vehicles.initial_rates=desired"]).initial_state(ctrl)
    w_d = np.asarray(ctrl.graphs.desired_rate(0.0, x1), dtype=float).ravel()
    np.testing.assert_allclose(rigid.world_rates(x1).ravel(), w_d, atol=1e-12)
    assert np.abs(w_d).max() > 0.1
    # the equilibrium start is the torque controller's own
    x2 = s.with_overrides(["initial.kind=equilibrium"]).initial_state(ctrl)
    np.testing.assert_array_equal(x2, ctrl.equilibrium(0.0))


def test_rotors_table_flies_the_rotor_plant() -> None:
    s = parse_scenario(RIGID, ["duration=0.2"])
    opts = s.rotor_options()
    assert opts is not None and opts == tb.sim.RotorOptions.for_system(s.params)
    res = s.simulate()
    assert res.status is tb.Status.SUCCESS and res.rotor_speeds is not None
    assert res.rigid_state is not None and res.rigid_state.shape == (len(res.t), 48)
    exact = s.with_overrides(["rotors.enabled=false"])
    assert exact.rotor_options() is None
    res2 = exact.simulate()
    assert res2.rotor_speeds is None and res2.rigid_state is not None
    assert not np.array_equal(res.rigid_state[-1], res2.rigid_state[-1])
    slow = parse_scenario({"rotors": {"motor_time_constant": 0.08, "speed_max": 1500.0,
                                      "idle_fraction": 0.2}})  # fmt: skip
    r1 = slow.rotor_options().rotors[0]  # type: ignore[union-attr]
    assert (r1.motor_time_constant, r1.speed_max, r1.speed_min) == (0.08, 1500.0, 300.0)
    # k_f follows speed_max: the same top thrust (thrust to weight 2.2)
    assert r1.max_thrust == pytest.approx(opts.rotors[0].max_thrust, rel=1e-12)  # type: ignore[index]
    # a [rotors] table alone flies the default rigid vehicles
    alone = parse_scenario({"rotors": {}})
    assert alone.rigid and alone.vehicles == parse_scenario(RIGID).vehicles | {
        "initial_rates": "zero"
    }


RIGID_BAD = [
    # (overrides on RIGID, the key the message must name, a phrase it must contain)
    (["mode=paper"], "mode", 'expected "exact"'),
    (["throttle=naive"], "throttle", 'expected "cascade"'),
    (["integrator.method=euler"], "integrator.method", "adaptive"),
    (["plant.thrust_max=30.0"], "plant.thrust_max", "rigid vehicles"),
    (["plant.mismatch_m=0.1"], "plant.mismatch_m", "rigid vehicles"),
    (["vehicles.inertia1=[1.0, 1.0, 5.0]"], "vehicles.inertia1", "triangle"),
    (["vehicles.inertia2=[[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"],
     "vehicles.inertia2", "symmetric"),
    (["vehicles.inertia1=[1.0, 1.0]"], "vehicles.inertia1", "3 rows of 3"),
    (["vehicles.inertia1=[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]"], "vehicles.inertia1", "row"),
    (["vehicles.inertia1=[1.0, [1.0], 1.0]"], "vehicles.inertia1", "3 rows of 3"),
    (["vehicles.inertia1=[1e-9, 1e-9, 1e-9]"], "vehicles.inertia1", "principal moments in"),
    (["gains.k_w=0.0"], "gains.k_w", "[0.001, 1000]"),
    # step 5's rate loop faster than step 4's attitude loop: the key given is named
    (["gains.k_w=20.0"], "gains.k_w", "must exceed Gains.k_r = 20.0 1/s"),
    (["gains.k_r=80.0"], "gains.k_r", "Gains.k_w = 60.0 1/s must exceed"),
    (["gains.k_w=70.0", "gains.k_r=80.0"], "gains.k_r", "raise k_w"),
    # the keys' old place
    (["vehicles.k_w=45"], "vehicles.k_w", "moved to gains.k_w"),
    (["vehicles.k_Vpsi=1e5"], "vehicles.k_Vpsi", "[gains] table"),
    (["vehicles.psi1=1000.0"], "vehicles.psi1", "typo"),
    (["vehicles.initial_rates=rest"], "vehicles.initial_rates", '"zero"'),
    (["rotors.idle_fraction=0.95"], "rotors.idle_fraction", "room"),
    (["rotors.k_f1=nan"], "rotors.k_f1", "rotors.k_f1 = nan"),
    (["rotors.enabled=1"], "rotors.enabled", "true or false"),
    (["rotors.speed=1.0"], "rotors.speed", "unknown key"),
]  # fmt: skip


@pytest.mark.parametrize(("overrides", "key", "says"), RIGID_BAD)
def test_rigid_tables_refuse_bad_values(overrides: list[str], key: str, says: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(RIGID, overrides)
    message = str(info.value)
    assert info.value.key == key, message
    assert says in message and key in message, message
    assert "\n" not in message and len(message) < 400, message


# --- the progress callback of tb.simulate -------------------------------------------------------


@pytest.mark.parametrize("mode", ["paper", "exact"])
def test_simulate_reports_progress(mode: Any) -> None:
    s = tb.paper.setup(mode)
    ctrl = tb.Controller(s.params, s.gains, s.reference, mode=mode)
    seen: list[float] = []
    res = tb.simulate(s.params, ctrl, s.zbar0, 0.2, progress=seen.append)
    assert res.success
    assert len(seen) >= (20 if mode == "paper" else 2)
    assert all(b >= a for a, b in zip(seen, seen[1:], strict=False))
    assert seen[-1] == pytest.approx(res.t[-1], abs=1e-12)


def test_progress_bar_draws_after_the_delay_and_erases() -> None:
    clock = iter([0.0, 0.5, 1.2, 1.25, 1.4]).__next__
    out = io.StringIO()
    bar = ProgressBar(10.0, stream=out, clock=clock)
    bar(1.0)  # t = 0.5 s wall: too early
    assert out.getvalue() == ""
    bar(5.0)  # 1.2 s wall: drawn
    assert "[###############...............]" in out.getvalue() and "50%" in out.getvalue()
    bar(6.0)  # 1.25 s: within the redraw interval
    assert out.getvalue().count("\r") == 1
    bar(10.0)  # 1.4 s: drawn again
    assert "100%" in out.getvalue()
    bar.close()
    assert out.getvalue().endswith("\r\033[K")


def test_progress_bar_off_when_quiet_or_not_a_terminal() -> None:
    out = io.StringIO()
    bar = ProgressBar(1.0, stream=out, enabled=False, clock=lambda: 100.0)
    bar(0.5)
    bar.close()
    assert out.getvalue() == ""
    assert not ProgressBar.for_terminal(1.0, quiet=True).enabled


@pytest.mark.parametrize("table", ("", *sc.TABLES))
def test_the_docs_key_tables_are_the_schemas(table: str) -> None:
    """docs/scenario-files.md lists each table's keys exactly as the schema renders them (value
    with bounds, default, meaning, why): the schema is the one source, the docs follow it.
    Regenerate a table with ``tetherbar.config.markdown_table(table)``."""
    doc = (Path(__file__).parents[1] / "docs" / "scenario-files.md").read_text()
    keys = doc.split("## Keys\n")[1].split("## The presets\n")[0]
    section = keys.split(f"### `[{table}]`\n" if table else "### Top level\n")[1].split("###")[0]
    rows = "".join(line + "\n" for line in section.splitlines() if line.startswith("|"))
    assert rows == sc.markdown_table(table)
    names = [k.rpartition(".")[2] for k in sc.SCHEMA if k.rpartition(".")[0] == table]
    assert [line.split(" | ")[0][3:-1] for line in rows.splitlines()[2:]] == names


def test_setup_builds_the_scenarios_objects() -> None:
    """Scenario.setup() builds what tb.simulate takes (the robustness command uses it)."""
    s = load_scenario("hover-step")
    setup = s.setup()
    assert (setup.params, setup.gains, setup.t_final, setup.mode) == (
        s.params, s.gains, s.duration, s.mode,
    )  # fmt: skip
    assert isinstance(setup.reference, tb.reference.Hover)
    assert setup.reference.describe() == s.build_reference().describe()
    np.testing.assert_array_equal(setup.zbar0, s.initial_state())


def test_plant_table_reaches_the_simulation(tmp_path: Path) -> None:
    """[plant] keys become PlantOptions and a mismatched plant, and change the run."""
    s = load_scenario("hover-step", ["duration=1.0"])
    windy = s.with_overrides(["plant.wind_bar=[0.0, 0.0, -0.5]", "plant.mismatch_m=0.2",
                              "plant.control_rate=200.0"])  # fmt: skip
    opts = windy.plant_options()
    assert opts is not None and opts.control_rate == 200.0 and opts.wind is not None
    assert windy.plant_params().m == pytest.approx(1.2 * s.params.m)
    calm, blown = s.simulate(), windy.simulate()
    assert calm.success and blown.success
    assert blown.p[-1, 2] < calm.p[-1, 2] - 0.01  # pushed down and heavier: lower
    path = tmp_path / "windy.toml"
    path.write_text(windy.to_toml())
    assert load_scenario(str(path)).plant == windy.plant
