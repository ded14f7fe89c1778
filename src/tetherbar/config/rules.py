"""The rules that involve several keys of a scenario, each refusal naming the key to change.

A single key's type and bounds are checked against the schema (:mod:`.check`); these rules
need the resolved values together: the step-4 correction's gain (:func:`check_step4`), the
run's size and the ``[plant]`` table as a whole (:func:`check_run_size`), an initial pose the
throttle law can start from (:func:`check_pose`), and the well-posedness condition
(:func:`check_well_posed`, theory §7), and the rigid vehicles' tables (:func:`check_rigid`,
with step 5's gains: :func:`check_step5`).
The key a message names is :func:`given_key`: the one the user gave last of those involved.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control.wellposedness import WellPosedness
from ..params import Gains, ParamsError, SystemParams
from ..rigid import VehicleParams
from .schema import MAX_CONTROL_PERIODS, MAX_SAMPLES, MAX_STEP4_GAIN, SCHEMA, ScenarioError
from .toml import show

if TYPE_CHECKING:
    from .scenario import Scenario

__all__ = [
    "given_key",
    "check_step4",
    "check_run_size",
    "check_pose",
    "check_well_posed",
    "check_rigid",
    "check_step5",
    "check_rate_loop",
]


def given_key(keys: Sequence[str], given: Mapping[str, int], default: str) -> str:
    """The key to name of ``keys``: the last of them (in their order) given with --set, else
    the last of them the file gives, else ``default`` (``given``: 2 for a key from --set, 1 for
    one from the file)."""
    rank = max((given.get(k, 0) for k in keys), default=0)
    if rank == 0:
        return default
    return [k for k in keys if given.get(k, 0) == rank][-1]


def check_step4(
    params: SystemParams | None,
    gains: Gains,
    resolved: Mapping[str, Any],
    given: Mapping[str, int],
    note: Callable[[str], str],
) -> None:
    """Refuse a step-4 correction so strong that the run is stiff (:data:`MAX_STEP4_GAIN`)."""
    assert params is not None
    for i, (m_i, l_i) in enumerate(zip(params.vehicle_masses, params.cable_lengths, strict=True)):
        gain = gains.k_Vomega / (gains.k_Vr * m_i * l_i)
        if gain <= MAX_STEP4_GAIN:
            continue
        key = given_key(
            (f"params.m{i + 1}", f"params.l{i + 1}", "gains.k_Vomega", "gains.k_Vr"),
            given,
            "gains.k_Vr",
        )
        need = gains.k_Vomega / (MAX_STEP4_GAIN * m_i * l_i)
        raise ScenarioError(
            f"{key} = {show(resolved[key])}{note(key)}: k_Vomega/(k_Vr m{i + 1} l{i + 1}) = "
            f"{gain:.3g} 1/(kg m), the gain of the step-4 correction, exceeds "
            f"{MAX_STEP4_GAIN:g}: the run would be stiff (about 50 steps per simulated second "
            f"per unit); expected gains.k_Vr >= {need:.3g}",
            key,
        )


def check_run_size(
    scenario: Scenario, given: Mapping[str, int], note: Callable[[str], str]
) -> None:
    """The ``[plant]`` table as a whole, the plant's parameters, and what the run will hold:
    at most :data:`MAX_SAMPLES` samples and :data:`MAX_CONTROL_PERIODS` control periods."""
    plant = scenario.plant_options()  # validates the [plant] table as a whole
    try:
        scenario.plant_params()
    except ParamsError as exc:
        keys = [f"plant.mismatch_{n}" for n in exc.fields if f"mismatch_{n}" in scenario.plant]
        key = given_key(keys, given, keys[-1] if keys else "plant.mismatch_m")
        value = scenario.plant.get(key.partition(".")[2], 0.0)
        raise ScenarioError(
            f"{key} = {show(value)}{note(key)}: in the plant, {exc}",
            key,
        ) from None
    duration, opts = scenario.duration, scenario.integrator
    euler = opts["method"] == "euler" and plant is None
    step_key = "integrator.dt" if euler else "integrator.sample_dt"
    step = opts["dt"] if euler else opts["sample_dt"]
    if euler and step > duration:
        key = given_key(("duration", step_key), given, step_key)
        raise ScenarioError(
            f"{key} = {show(scenario.values()[key])}{note(key)}: expected the Euler step "
            f"integrator.dt = {step:g} s no longer than duration = {duration:g} s (the run "
            "takes whole steps)",
            key,
        )
    samples = duration / step
    if samples > MAX_SAMPLES:
        key = given_key(("duration", step_key), given, "duration")
        raise ScenarioError(
            f"{key} = {show(scenario.values()[key])}{note(key)}: duration/"
            f"{step_key.partition('.')[2]} = {samples:.3g} samples; expected at most "
            f"{MAX_SAMPLES:.0e} (a result holds 65 numbers per sample: "
            f"{samples * 65 * 8 / 2**30:.3g} GiB); shorten the run or sample it less often",
            key,
        )
    rate = scenario.plant["control_rate"]
    if rate * duration > MAX_CONTROL_PERIODS:
        key = given_key(("duration", "plant.control_rate"), given, "plant.control_rate")
        raise ScenarioError(
            f"{key} = {show(scenario.values()[key])}{note(key)}: control_rate*duration = "
            f"{rate * duration:.3g} control periods; expected at most {MAX_CONTROL_PERIODS:.0e} "
            "(each is an integration segment)",
            key,
        )


def check_pose(initial: Mapping[str, Any]) -> None:
    """Thrust directions on the cables' side, cables not along the bar."""
    n = np.asarray(initial["n"])
    for i in (1, 2):
        if float(np.asarray(initial[f"r{i}"]) @ np.asarray(initial[f"n{i}"])) <= 0.0:
            key = f"initial.r{i}"
            raise ScenarioError(
                f"{key} = {show(initial[f'r{i}'])}: expected a thrust direction with "
                f"n{i} . r{i} > 0 (the throttle law is undefined otherwise; n{i} = "
                f"{show(initial[f'n{i}'])})",
                key,
            )
        if abs(float(np.asarray(initial[f"n{i}"]) @ n)) > 1.0 - 1e-12:
            key = f"initial.n{i}"
            raise ScenarioError(
                f"{key} = {show(initial[f'n{i}'])}: expected a cable direction not along the "
                f"bar (initial.n = {show(initial['n'])})",
                key,
            )


def check_well_posed(
    wp: WellPosedness,
    params: SystemParams,
    gains: Gains,
    resolved: Mapping[str, Any],
    note: Callable[[str], str],
) -> None:
    """Reject gains for which even the authors' bookkeeping of the well-posedness
    condition (theory §7.2) leaves no slack."""
    if wp.authors_slack >= 0.0:
        return
    lever = params.J / (params.m * min(abs(params.d1), abs(params.d2)))
    G = gains
    terms = {
        "gains.kp": (G.kp * G.sp, "kp sp"),
        "gains.kv": (G.kv * G.sv, "kv sv"),
        "gains.kp_n": (lever * G.kp_n, "J/(m min|d_i|) kp_n"),
        "gains.kd_n": (lever * G.kd_n * G.sd, "J/(m min|d_i|) kd_n sd"),
        "gains.k": (lever * abs(G.k), "J/(m min|d_i|) |k|"),
        "reference.kind": (
            wp.sup_p_ref_ddot + lever * wp.sup_tau_ref_authors,
            "the reference's sup|p*''| + J/(m min|d_i|) sup|tau*|",
        ),
    }
    ranked = sorted(terms.items(), key=lambda kv: -kv[1][0])
    key = ranked[0][0]
    listing = ", ".join(f"{text} = {value:.3g}" for _, (value, text) in ranked[:3])
    raise ScenarioError(
        f"{key} = {show(resolved[key])}{note(key)}: the gains violate the well-posedness "
        f"condition (theory §7, eq. 32) badly: even the authors' bookkeeping leaves slack "
        f"{wp.authors_slack:.3g} m/s^2 (rigorous: {wp.rigorous_slack:.3g}); g = {params.g:g} "
        f"m/s^2 must exceed the sum of the terms, the largest {listing} m/s^2. Lower {key}"
        f"{' (slow the reference down)' if key == 'reference.kind' else ''}; "
        "tetherbar check SCENARIO prints the table",
        key,
    )


def check_rigid(
    scenario: Scenario,
    resolved: Mapping[str, Any],
    given: Mapping[str, int],
    note: Callable[[str], str],
) -> None:
    """The ``[vehicles]`` and ``[rotors]`` tables as a whole: rigid vehicles fly step 5 in exact
    mode with the cascade throttle, on the ideal plant or the rotors, with an adaptive
    integrator; the inertias and the rotors pass their own checks."""
    for key, wanted in (("mode", "exact"), ("throttle", "cascade")):
        if resolved[key] != wanted:
            raise ScenarioError(
                f'{key} = "{resolved[key]}"{note(key)}: expected "{wanted}" with a [vehicles] '
                "table (step 5 builds on step 4's exact law and cascade throttle)",
                key,
            )
    if resolved["integrator.method"] == "euler":
        key = "integrator.method"
        raise ScenarioError(
            f'{key} = "euler"{note(key)}: expected an adaptive method (DOP853, RK45, Radau) '
            "with a [vehicles] table: rigid vehicles are integrated adaptively",
            key,
        )
    if scenario.plant_options() is not None or scenario.plant_params() != scenario.params:
        defaults = {k: SCHEMA[k].default for k in resolved if k.startswith("plant.")}
        changed = [k for k in defaults if resolved[k] != defaults[k]]
        key = given_key(changed, given, changed[0] if changed else "plant.slack")
        raise ScenarioError(
            f"{key} = {show(resolved[key])}{note(key)}: expected the default with a [vehicles] "
            "table: rigid vehicles fly on the ideal plant or on the [rotors] table's rotors",
            key,
        )
    for i in (0, 1):
        key = f"vehicles.inertia{i + 1}"
        try:
            VehicleParams(inertia=(resolved[key], resolved[key]))
        except (TypeError, ValueError) as exc:
            how = note(key) if key in given else " (the default)"
            message = (
                str(exc)
                .replace("VehicleParams.inertia[0]", "it")
                .replace("VehicleParams.inertia[1]", "it")
            )
            raise ScenarioError(f"{key} = {show(resolved[key])}{how}: {message}", key) from None
    if resolved["vehicles.law"] == "rate-loop":
        check_rate_loop(resolved, given, note)
    else:
        check_step5(scenario.gains, resolved, given, note)
    if scenario.rotors is not None:
        try:
            scenario.rotor_options()
        except (TypeError, ValueError) as exc:
            raise ScenarioError(f"rotors: {exc}", "rotors.enabled") from None


def check_step5(
    gains: Gains,
    resolved: Mapping[str, Any],
    given: Mapping[str, int],
    note: Callable[[str], str],
) -> None:
    """Step 5's gains together (:meth:`Gains.check_step5`: its rate loop faster than step 4's
    attitude loop, ``gains.k_w > gains.k_r``), naming the one of the two keys given last."""
    try:
        gains.check_step5()
    except ParamsError as exc:
        named = [f"gains.{n}" for n in exc.fields]
        key = given_key(named, given, named[0])
        how = note(key) if key in given else " (the default)"
        raise ScenarioError(f"{key} = {show(resolved[key])}{how}: {exc}", key) from None


def check_rate_loop(
    resolved: Mapping[str, Any], given: Mapping[str, int], note: Callable[[str], str]
) -> None:
    """The rate loop's keys together: a derivative term needs a sampled loop, and a sampled
    loop at most :data:`MAX_CONTROL_PERIODS` periods."""
    rate, kd = resolved["vehicles.rate_hz"], resolved["vehicles.rate_derivative_gain"]
    if rate == 0 and kd > 0:
        key = given_key(("vehicles.rate_derivative_gain", "vehicles.rate_hz"), given,
                        "vehicles.rate_derivative_gain")  # fmt: skip
        raise ScenarioError(
            f"{key} = {show(resolved[key])}{note(key)}: a derivative term "
            f"(vehicles.rate_derivative_gain = {kd:g}) needs a sampled rate loop; expected "
            "vehicles.rate_hz > 0 (Hz) or vehicles.rate_derivative_gain = 0",
            key,
        )
    periods = rate * resolved["duration"]
    if periods > MAX_CONTROL_PERIODS:
        key = given_key(("duration", "vehicles.rate_hz"), given, "vehicles.rate_hz")
        raise ScenarioError(
            f"{key} = {show(resolved[key])}{note(key)}: duration * vehicles.rate_hz = "
            f"{periods:.3g} control periods; expected at most {MAX_CONTROL_PERIODS:.0e}: "
            "shorten the run or lower the rate",
            key,
        )
