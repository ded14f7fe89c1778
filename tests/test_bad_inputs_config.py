"""Bad scenario inputs, table-driven: scenario files and ``--set`` overrides that crashed, hung,
allocated without bound or were accepted silently (issue 9, sections 4, 5 and 9).

Each case is the input (a file's bytes, ``--set`` overrides on a preset, or a path), the key its
:class:`ScenarioError` must name (``exc.key``, and in the message), and a text the message must
contain. Every message is one line, shorter than :data:`MESSAGE_CHARS`, and never repeats a huge
value (:data:`HUGE`). Every number of the schema is also tried just beyond each of its bounds
(generated from the schema), and at the bounds themselves.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

import tetherbar as tb
from tetherbar import config as sc
from tetherbar.config import ScenarioError, load_scenario
from tetherbar.config.check import check_value
from tetherbar.config.toml import show_name

#: Longest message a case may produce (one line).
MESSAGE_CHARS = 300
#: Runs of characters no message may contain: the start of every huge value below.
HUGE = ("9" * 100, "x" * 100, "y" * 100, "[" * 100, "q" * 100)
PRESETS = ["figure-eight", "hover-step", "paper-circle", "paper-fig4", "point-to-point"]


@dataclass(frozen=True)
class Case:
    id: str
    #: ``--set`` overrides on ``preset`` (when ``file`` and ``path`` are None).
    overrides: tuple[str, ...] = ()
    #: The bytes of a scenario file (read with ``load_scenario``, the overrides applied).
    file: bytes | None = None
    #: A path relative to the test's directory, tried as it is (no file written).
    path: str | None = None
    #: The key ``exc.key`` must be (and the message must name); None for the file as a whole.
    key: str | None = None
    #: A text the message must contain.
    says: str = ""
    preset: str = "hover-step"


def _sets(*overrides: str) -> tuple[str, ...]:
    return overrides


CASES: list[Case] = [
    # --- very long integers: Python refuses to read more than 4300 digits ---------------------
    Case("set-integer-5000-digits", _sets("gains.kp=" + "9" * 5000), key="gains.kp",
         says="a number too long to read"),
    Case("set-integer-4000-digits", _sets("gains.kp=" + "9" * 4000), key="gains.kp",
         says="<an integer of 4000 digits>"),
    Case("set-integer-in-a-vector", _sets("reference.position=[" + "9" * 400 + ", 0, 0]"),
         key="reference.position", says="<an integer of 400 digits>"),
    Case("file-integer-5000-digits", file=b"[gains]\nkp = " + b"9" * 5000 + b"\n",
         key="gains.kp", says="an integer of more than 4300 digits"),
    Case("file-top-level-integer-5000-digits", file=b"duration = " + b"9" * 5000 + b"\n",
         key="duration", says="expected a number > 0 and <= 10000"),
    Case("file-seed-integer-1000-digits", file=b"[plant]\nnoise_seed = " + b"9" * 1000 + b"\n",
         key="plant.noise_seed", says="an integer in [0, 9223372036854775807]"),
    # --- deeply nested arrays: tomllib recurses once per level -----------------------------------
    Case("set-nested-5000", _sets("reference.end=" + "[" * 5000 + "]" * 5000),
         key="reference.end", says="nested too deeply"),
    Case("set-nested-10000", _sets("reference.end=" + "[" * 10_000 + "]" * 10_000),
         key="reference.end", says="at most 10000 characters"),
    Case("set-nested-100", _sets("reference.position=" + "[" * 100 + "]" * 100),
         key="reference.position", says="[[[[...]]]]"),
    Case("file-nested-10000",
         file=b'[reference]\nkind = "point-to-point"\nend = ' + b"[" * 10_000 + b"]" * 10_000,
         key="reference.end", says="nested too deeply to read"),
    # --- --set values with a line break, huge ones ---------------------------------------------
    Case("set-newline", _sets("gains.kp=1.0\nparams.m=2"), key="gains.kp", says="line break"),
    Case("set-carriage-return", _sets("gains.kp=1.0\r\nmode=paper"), key="gains.kp",
         says="line break"),
    Case("set-40-MB", _sets("gains.kp=" + "x" * 40_000_000), key="gains.kp",
         says="(40000000 characters)"),
    Case("set-long-name", _sets("name=" + "y" * 5000), key="name",
         says="at most 100 characters"),
    Case("file-long-name", file=b'name = "' + b"y" * 500_000 + b'"\n', key="name",
         says="(500000 characters)"),
    Case("file-description-two-lines", file=b'description = "one\\ntwo"\n', key="description",
         says="line break"),
    Case("file-huge-unknown-key", file=b"[params]\n" + b"q" * 100_000 + b" = 1\n",
         key=show_name("params." + "q" * 100_000), says="unknown key"),
    Case("set-huge-key", _sets("q" * 100_000 + "=1"), says="expected KEY=VALUE"),
    # --- physical parameters the run cannot survive ----------------------------------------------
    Case("bar-mass-1e308", _sets("params.m=1e308"), key="params.m",
         says="expected a number in [0.001, 1000] (bar mass, kg): "),
    Case("cable-1e300", _sets("params.l1=1e300"), key="params.l1", says="in [0.01, 100]"),
    Case("vehicle-1e-9-kg", _sets("params.m1=1e-9"), key="params.m1", says="stiff"),
    Case("inertia-1e-300", _sets("params.J=1e-300"), key="params.J", says="in [1e-07, 1e+07]"),
    Case("gravity-1e6", _sets("params.g=1e6"), key="params.g", says="in [0.1, 100]"),
    Case("attachment-1e300", _sets("params.d1=1e300"), key="params.d1", says="in [-100, 100]"),
    Case("attachments-1-mm-apart", _sets("params.d1=-0.549"), key="params.d1",
         says="must differ by at least 0.01 m"),
    Case("gain-1e300", _sets("gains.k=1e300"), key="gains.k", says="in [-1e+06, 1e+06]"),
    Case("gain-1e-300", _sets("gains.kp=1e-300"), key="gains.kp", says="in [1e-06, 1e+06]"),
    Case("damping-rate", _sets("gains.kd_n=1e6"), key="gains.kd_n",
         says="kd_n / Gains.sd = 4e+05 1/s must be at most 1000"),
    Case("step4-light-vehicle-short-cable", _sets("params.m1=1e-3", "params.l1=1e-2"),
         key="params.l1", says="the gain of the step-4 correction"),
    Case("step4-small-k_Vr", _sets("gains.k_Vr=10"), key="gains.k_Vr",
         says="expected gains.k_Vr >= 133"),
    Case("step4-file-names-the-vehicle", file=b"[params]\nm2 = 1e-3\nl2 = 1e-2\n",
         key="params.l2", says="k_Vomega/(k_Vr m2 l2) = 4e+03"),
    Case("default-k-out-of-bounds", file=b"[params]\nm = 1000\nJ = 1e-7\nd1 = 100\ng = 100\n",
         key="gains.k", says="(the default, 0.25 m g d1 / J)"),
    # --- step 5's gains moved from [vehicles] to [gains] (issue 11); k_w > k_r ---------------
    Case("file-step5-gain-in-vehicles", file=b"[vehicles]\nk_w = 45.0\n", key="vehicles.k_w",
         says="vehicles.k_w = 45.0: moved to gains.k_w"),
    Case("set-step5-gain-in-vehicles", _sets("vehicles.k_Vpsi=1e5"), key="vehicles.k_Vpsi",
         says="expected k_Vpsi = ... in the [gains] table, or --set gains.k_Vpsi=..."),
    Case("step5-rate-loop-not-faster", _sets("gains.k_w=10"), key="gains.k_w",
         preset="paper-circle-rigid", says="Gains.k_w = 10.0 1/s must exceed Gains.k_r"),
    Case("step5-file-k_r-above-k_w", file=b"[gains]\nk_r = 100.0\n[vehicles]\n",
         key="gains.k_r", says="gains.k_r = 100.0: Gains.k_w = 60.0 1/s must exceed"),
    Case("step5-gain-1e300", _sets("gains.k_Vw=1e300"), key="gains.k_Vw", says="15 decades"),
    Case("plant-mismatch-beyond-the-mass-bound", _sets("params.m=500", "plant.mismatch_m=5"),
         key="plant.mismatch_m", says="in the plant, SystemParams.m must be in"),
    # the key comes from the exception's fields (ParamsError.fields): the last one it names
    Case("plant-mismatch-cable-too-short", _sets("plant.mismatch_l2=-0.99"),
         key="plant.mismatch_l2", says="in the plant, SystemParams.l2 must be in [0.01, 100] m"),
    Case("plant-mismatch-attachments-meet",
         _sets("plant.mismatch_d1=-0.995", "plant.mismatch_d2=-0.995"),
         key="plant.mismatch_d2", says="must differ by at least 0.01 m"),
    # --- what a run allocates and how long it takes -------------------------------------------
    Case("duration-1e9", _sets("duration=1e9"), key="duration", says="<= 10000"),
    Case("samples-1e7", _sets("duration=1e4", "integrator.sample_dt=1e-3"),
         key="integrator.sample_dt", says="1e+07 samples; expected at most 1e+06"),
    Case("euler-steps-1e7", _sets("integrator.method=euler", "duration=1e4", "integrator.dt=1e-3"),
         key="integrator.dt", says="samples; expected at most 1e+06"),
    Case("euler-step-longer-than-the-run", _sets("integrator.method=euler", "duration=0.05",
                                                 "integrator.dt=0.1"),
         key="integrator.dt", says="no longer than duration"),
    Case("sample-dt-1e-300", _sets("integrator.sample_dt=1e-300"), key="integrator.sample_dt",
         says="in [0.0001, 10]"),
    Case("max-step-1e-300", _sets("integrator.max_step=1e-300"), key="integrator.max_step",
         says="1000 steps per simulated second"),
    Case("rtol-1e-300", _sets("integrator.rtol=1e-300"), key="integrator.rtol",
         says="100 float64 epsilons"),
    Case("rtol-nan", _sets("integrator.rtol=nan"), key="integrator.rtol", says="= nan"),
    Case("control-rate-1e9", _sets("plant.control_rate=1e9"), key="plant.control_rate",
         says="0 or a number in [1, 1000]"),
    Case("control-periods-1e7", _sets("duration=1e4", "plant.control_rate=1000"),
         key="plant.control_rate", says="1e+07 control periods"),
    Case("lag-1e-9", _sets("plant.tau_att=1e-9"), key="plant.tau_att", says="stiff"),
    Case("gust-bandwidth-1e9", _sets("plant.gust=0.1", "plant.gust_bandwidth=1e9"),
         key="plant.gust_bandwidth", says="in [0.1, 100]"),
    Case("noise-seed-negative", _sets("plant.noise_seed=-1"), key="plant.noise_seed",
         says="an integer in [0, 9223372036854775807]"),
    # --- the reference and the initial state ---------------------------------------------------
    Case("rate-1e9", _sets("reference.kind=circle", "reference.rate=1e9"),
         key="reference.rate", says="|value| in [1e-06, 100]"),
    Case("smoothstep-order-11", _sets("reference.kind=point-to-point", "reference.order=11"),
         key="reference.order", says="an integer in [5, 10]"),
    Case("move-1e-300-s", _sets("reference.kind=point-to-point", "reference.duration=1e-300"),
         key="reference.duration", says="in [0.01, 10000]"),
    Case("direction-1e300", _sets("reference.direction=[1e300, 0, 0]"),
         key="reference.direction", says="overflow"),
    Case("direction-1e-9", _sets("reference.direction=[1e-9, 0, 0]"),
         key="reference.direction", says="a vector of length 1e-09"),
    Case("position-1e300", _sets("reference.position=[0, 1e300, 0]"),
         key="reference.position", says="10 km"),
    Case("initial-velocity-1e300", _sets("initial.kind=pose", "initial.v=[1e300, 0, 0]"),
         key="initial.v", says="in [-100, 100]"),
    # --- files: encodings, missing, directories, size ------------------------------------------
    Case("file-latin-1", file='name = "caf\xe9"\n'.encode("latin-1"),
         says="not UTF-8 text: byte 0xe9 at offset 11"),
    Case("file-bom-then-latin-1", file=b'\xef\xbb\xbfname = "caf\xe9"\n',
         says="byte 0xe9 at offset 14"),
    Case("file-2-MB", file=b"# " + b"y" * 2_000_000 + b"\n",
         says="expected a scenario file of at most"),
    Case("file-missing", path="no-such.toml", says="no-such.toml is neither a scenario file"),
    Case("file-is-a-directory", path=".", says="is not a file"),
    Case("file-name-5000-characters", path="y" * 5000 + ".toml", says="(5005 characters)"),
]  # fmt: skip


def _load(case: Case, tmp_path: Path) -> Any:
    if case.file is not None:
        target = tmp_path / "bad.toml"
        target.write_bytes(case.file)
        return load_scenario(target, list(case.overrides))
    if case.path is not None:
        return load_scenario(str(tmp_path / case.path) if case.path == "." else case.path)
    return load_scenario(case.preset, list(case.overrides))


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
@pytest.mark.timeout(20)
def test_bad_input_is_a_one_line_scenario_error(
    case: Case, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a well-posedness warning is not the point here
        with pytest.raises(ScenarioError) as info:
            _load(case, tmp_path)
    message = str(info.value)
    assert info.value.key == case.key, message
    if case.key is not None:
        assert case.key in message, message
    assert case.says in message, message
    assert "\n" not in message and "\r" not in message, message
    assert len(message) < MESSAGE_CHARS, (len(message), message)
    assert not any(run in message for run in HUGE), message[:400]


# --- every bound of the schema, generated from it ----------------------------------------------


def _selector_overrides(spec: sc.Key) -> list[str]:
    """The --set that makes a key valid (reference.kind, initial.kind)."""
    if spec.only_for is None:
        return []
    selector, kinds = spec.only_for
    return [f"{selector}={kinds[0]}"]


def _as_value(key: str, spec: sc.Key, x: float) -> str:
    """``x`` as the value of ``key``: a vector has it as one entry, placed so that the vector
    stays a valid direction (the bar not along the cables, thrust on the cables' side)."""
    text = str(int(x)) if spec.kind == "int" else repr(float(x))
    if spec.kind == "vec3":
        return f"[{text}, 1.0, 0.0]"
    if spec.kind == "direction":
        return f"[1.0, {text}, 0.0]" if key == "initial.n" else f"[0.0, 1.0, {abs(x)!r}]"
    return text


def _entry(key: str, value: Any) -> Any:
    """The entry of a resolved value that :func:`_as_value` set."""
    if not isinstance(value, list):
        return value
    spec = sc.SCHEMA[key]
    return value[0] if spec.kind == "vec3" else value[1] if key == "initial.n" else value[2]


#: What a key needs to be tried at its bounds: the other keys that keep the cross-checks
#: (step-4 gain, kd_n/sd, noise needs a control rate, Euler step within the run) out of the way.
_CONTEXT = {
    "gains.kd_n": ["gains.sd=1e6"],
    "gains.sd": ["gains.kd_n=1e-3"],
    "gains.k_Vr": ["gains.k_Vomega=1e-6"],
    "gains.k_Vomega": ["gains.k_Vr=1e9"],
    "integrator.dt": ["integrator.method=euler", "duration=1.0"],
    "duration": ["integrator.sample_dt=0.01"],
    **{f"plant.noise_{n}": ["plant.control_rate=100"]
       for n in ("position", "direction", "velocity", "angular_velocity")},
}  # fmt: skip


BOUNDED = [k for k, s in sc.SCHEMA.items() if s.bounds is not None]


def _beyond(spec: sc.Key) -> list[float]:
    lo, hi = spec.bounds  # type: ignore[misc]
    out = [hi * 10 + 1 if spec.kind == "int" else (hi * 1.5 if hi > 0 else hi + 1.0)]
    if spec.magnitude:
        out.append(lo / 2)
    elif (spec.gt is not None and spec.gt >= lo) or (spec.ge is not None and spec.ge >= lo):
        pass  # the lower bound is the sign condition, tested in test_scenario
    elif spec.kind == "int":
        out.append(lo - 1)
    elif lo > 0:
        out.append(lo / 2)
    else:
        out.append(lo * 1.5 if lo < 0 else lo - 1.0)
    return out


def test_every_number_of_the_schema_is_bounded() -> None:
    """No float or int key without bounds and a reason (strings are bounded by choices or
    max_chars, vectors by bounds on each entry)."""
    for key, spec in sc.SCHEMA.items():
        if spec.kind in ("float", "int", "vec3", "direction"):
            assert spec.bounds is not None and len(spec.why) > 20, key
        elif spec.kind == "str":
            assert spec.choices or spec.max_chars, key


@pytest.mark.parametrize("key", BOUNDED)
def test_values_beyond_each_bound_are_refused_with_the_reason(key: str) -> None:
    spec = sc.SCHEMA[key]
    for x in _beyond(spec):
        value = _as_value(key, spec, x)
        with pytest.raises(ScenarioError) as info:
            load_scenario(
                "paper-circle",
                [*_selector_overrides(spec), *_CONTEXT.get(key, []), f"{key}={value}"],
                check_well_posedness=False,
            )
        message = str(info.value)
        assert info.value.key == key, message
        assert spec.why in message and "(from --set)" in message, message
        assert len(message) < MESSAGE_CHARS and "\n" not in message, (len(message), message)


@pytest.mark.parametrize("key", BOUNDED)
def test_values_at_each_bound_are_accepted(key: str) -> None:
    """The bounds are closed (except where the lower one is the sign condition ``> 0``); the
    cross-checks (kd_n/sd, the step-4 gain, the sample count) are tested above."""
    spec = sc.SCHEMA[key]
    lo, hi = spec.bounds  # type: ignore[misc]
    edges = [hi] if spec.gt is not None and spec.gt >= lo else [lo, hi]
    if spec.magnitude:
        edges = [lo, hi, -hi]
    for x in edges:
        s = load_scenario(
            "paper-circle",
            [
                *_selector_overrides(spec),
                *_CONTEXT.get(key, []),
                f"{key}={_as_value(key, spec, x)}",
            ],
            check_well_posedness=False,
        )
        want = abs(x) if spec.kind == "direction" and key != "initial.n" else x
        assert _entry(key, s.values()[key]) == want, key


# --- what must still be accepted ---------------------------------------------------------------


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_parses_within_the_bounds(name: str) -> None:
    s = load_scenario(name)
    for key, value in s.values().items():
        spec = sc.SCHEMA[key]
        assert check_value(key, spec, value) == value, key


def test_the_papers_values_pass() -> None:
    for mode in ("paper", "exact"):
        setup = tb.paper.setup(mode)  # type: ignore[arg-type]
        assert setup.params == tb.SystemParams.paper()
        assert setup.gains == tb.Gains.paper(setup.params)
    s = load_scenario("paper-fig4")
    assert s.params == tb.SystemParams.paper() and s.gains == tb.Gains.paper()
    # the step-4 correction of the paper's values is far from the bound
    gain = s.gains.k_Vomega / (s.gains.k_Vr * s.params.m1 * s.params.l1)
    assert math.isclose(gain, 8000 / (2e5 * 1.2 * 0.5)) and gain < sc.MAX_STEP4_GAIN / 1000


def test_a_utf8_bom_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    path.write_bytes(b'\xef\xbb\xbfname = "bom"\nduration = 1.0\n')
    s = load_scenario(path)
    assert (s.name, s.duration) == ("bom", 1.0)


def test_a_shallow_nested_value_is_shown_short() -> None:
    """A value the reader can follow, but of the wrong shape, is shown cut at 3 levels."""
    with pytest.raises(ScenarioError) as info:
        sc.parse_scenario({"reference": {"kind": "hover", "position": [[[[[[1.0]]]]]]}})
    assert "reference.position = [[[[...]]]]: expected a list of 3 numbers" in str(info.value)
