"""SystemParams and Gains: the paper's values (theory §2.1, §10.4), validation, immutability."""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

import pytest

import tetherbar as tb
from tetherbar.params import STEP5_GAINS, ParamsError, bounds, describe

PAPER = {
    "m": 0.5,
    "J": 0.04,
    "m1": 1.2,
    "m2": 1.5,
    "d1": 0.45,
    "d2": -0.55,
    "l1": 0.5,
    "l2": 0.65,
    "g": 9.81,
}

# Spec section 7, the column "value used by the authors"; k_Vr is the documented default.
PAPER_GAINS = {
    "kp": 1.44,
    "kv": 1.697056274847714,
    "sp": 0.4,
    "sv": 0.5,
    "beta": 0.6,
    "kp_n": 1.69,
    "kd_n": 1.8384776310850237,
    "sd": 2.5,
    "k": 13.7953125,
    "k_xi": 1.1,
    "k_theta": 0.9,
    "k_gamma": 3.24,
    "k_omega": 2.5455844122715714,
    "k_Vgamma": 4000.0,
    "k_Vomega": 8000.0,
    "k_r": 20.0,
    "k_Vr": 2e5,
    # step 5's (the authors stop at step 4): the documented defaults
    "k_w": 60.0,
    "k_Vw": 2000.0,
    "k_psi": 5.0,
    "k_Vpsi": 2e5,
}
#: The fields whose default is the project's own, each with its reason in the metadata.
OWN_DEFAULTS = ("k_Vr", "k_w", "k_Vw", "k_psi", "k_Vpsi")

POSITIVE_PARAMS = ("m", "J", "m1", "m2", "l1", "l2", "g")

# The bounds, as the messages write them (pinned here: a change of a bound is a decision).
PARAM_RANGES = {
    "m": "[0.001, 1000] kg",
    "J": "[1e-07, 1e+07] kg m^2",
    "m1": "[0.001, 1000] kg",
    "m2": "[0.001, 1000] kg",
    "d1": "[-100, 100] m",
    "d2": "[-100, 100] m",
    "l1": "[0.01, 100] m",
    "l2": "[0.01, 100] m",
    "g": "[0.1, 100] m/s^2",
}
GAIN_RANGES = {
    "kp": "[1e-06, 1e+06] 1/s^2",
    "kv": "[0.001, 1000] 1/s",
    "sp": "[0.001, 1e+06] m",
    "sv": "[0.001, 1e+06] m/s",
    "beta": "[1e-06, 1e+09]",
    "kp_n": "[1e-06, 1e+06] 1/s^2",
    "kd_n": "[1e-06, 1e+06] rad/s^2",
    "sd": "[0.001, 1e+06] rad/s",
    "k": "[-1e+06, 1e+06] 1/s^2",
    "k_xi": "[1e-06, 1e+09]",
    "k_theta": "[1e-06, 1e+09]",
    "k_gamma": "[0.001, 1000] 1/s",
    "k_omega": "[0.001, 1000] 1/s",
    "k_Vgamma": "[1e-06, 1e+09]",
    "k_Vomega": "[1e-06, 1e+09]",
    "k_r": "[0.001, 1000] 1/s",
    "k_Vr": "[1e-06, 1e+09]",
    "k_w": "[0.001, 1000] 1/s",
    "k_Vw": "[1e-06, 1e+09]",
    "k_psi": "[0.001, 1000] 1/s",
    "k_Vpsi": "[1e-06, 1e+09]",
}


# --- SystemParams -----------------------------------------------------------------------------


def test_paper_params_values() -> None:
    p = tb.SystemParams.paper()
    # the values are literals of the spec, so they must match exactly
    assert dataclasses.asdict(p) == PAPER
    assert p.vehicle_masses == (1.2, 1.5)
    assert p.attachments == (0.45, -0.55)
    assert p.cable_lengths == (0.5, 0.65)
    assert p.total_mass == pytest.approx(3.2, rel=1e-15, abs=0.0)


def test_default_g() -> None:
    kw = {k: v for k, v in PAPER.items() if k != "g"}
    assert tb.SystemParams(**kw).g == 9.81


def test_ints_are_accepted() -> None:
    p = tb.SystemParams(m=1, J=1, m1=1, m2=2, d1=1, d2=-1, l1=1, l2=1, g=10)
    assert p.m2 == 2


@pytest.mark.parametrize("name", sorted(PAPER))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_params_non_finite(name: str, bad: float) -> None:
    msg = f"SystemParams.{name} must be finite, got {bad!r}; expected a finite real number"
    with pytest.raises(ValueError, match=re.escape(msg)):
        tb.SystemParams(**{**PAPER, name: bad})


@pytest.mark.parametrize("name", POSITIVE_PARAMS)
@pytest.mark.parametrize("bad", [0.0, -1e-12, -2.5])
def test_params_non_positive(name: str, bad: float) -> None:
    msg = f"SystemParams.{name} must be > 0, got {bad!r}; expected a value in {PARAM_RANGES[name]}"
    with pytest.raises(ValueError, match=re.escape(msg)):
        tb.SystemParams(**{**PAPER, name: bad})


@pytest.mark.parametrize("name", sorted(PAPER))
def test_params_bounds_are_inclusive_and_refused_beyond(name: str) -> None:
    """Each bound itself is admitted; a value 1 % beyond it is refused with the range and the
    reason. (d1, d2 at their bounds keep their distance: the other attachment is the paper's.)"""
    lo, hi = bounds(tb.SystemParams, name)
    for edge in (lo, hi):
        assert getattr(tb.SystemParams(**{**PAPER, name: edge}), name) == edge
    why = dataclasses.fields(tb.SystemParams)[list(PAPER).index(name)].metadata["why"]
    for beyond in (hi * 1.01, lo * 0.99 if lo > 0 else lo * 1.01):
        msg = f"SystemParams.{name} must be in {PARAM_RANGES[name]}, got {beyond!r}: {why}"
        with pytest.raises(ValueError, match=re.escape(msg)):
            tb.SystemParams(**{**PAPER, name: beyond})


@pytest.mark.parametrize(
    ("name", "value", "problem"),
    [
        ("m", 1e308, "must be in [0.001, 1000] kg, got 1e+308"),
        ("l1", 1e300, "must be in [0.01, 100] m, got 1e+300"),
        ("m1", 1e-9, "1e-9 kg stalls the integrator"),
        ("m2", 10**400, "got an integer of 401 digits"),
        ("J", 10**5000, "got an integer of 5001 digits"),
    ],
    ids=["m-1e308", "l1-1e300", "m1-1e-9", "m2-401-digits", "J-5001-digits"],
)
def test_params_huge_and_tiny_values(name: str, value: float, problem: str) -> None:
    with pytest.raises(ValueError, match=re.escape(problem)) as info:
        tb.SystemParams(**{**PAPER, name: value})
    assert len(str(info.value)) < 250 and "\n" not in str(info.value)


def test_params_non_number_is_shortened() -> None:
    with pytest.raises(TypeError) as info:
        tb.SystemParams(**{**PAPER, "m": "x" * 1_000_000})
    message = str(info.value)
    assert "(1000000 characters)" in message and len(message) < 250
    assert "expected a number in [0.001, 1000] kg" in message


@pytest.mark.parametrize("d", [0.3, 0.0, -0.2])
def test_params_equal_attachments(d: float) -> None:
    msg = (
        f"SystemParams.d1 and SystemParams.d2 must differ by at least 0.01 m, got d1 = {d!r}, "
        f"d2 = {d!r}; expected two distinct attachment points"
    )
    with pytest.raises(ValueError, match=re.escape(msg)):
        tb.SystemParams(**{**PAPER, "d1": d, "d2": d})


def test_params_attachments_closer_than_a_centimetre() -> None:
    with pytest.raises(
        ValueError, match=r"must differ by at least 0.01 m, got d1 = 0.3, d2 = 0.2951"
    ):
        tb.SystemParams(**{**PAPER, "d1": 0.3, "d2": 0.2951})
    assert tb.SystemParams(**{**PAPER, "d1": 0.3, "d2": 0.29}).d2 == 0.29


@pytest.mark.parametrize("d1, d2", [(0.3, 0.1), (-0.2, -0.7), (0.0, 0.4), (-0.4, 0.0)])
def test_params_any_attachment_signs(d1: float, d2: float) -> None:
    p = tb.SystemParams(**{**PAPER, "d1": d1, "d2": d2})
    assert (p.d1, p.d2) == (d1, d2)


@pytest.mark.parametrize("name", sorted(PAPER))
@pytest.mark.parametrize("bad", ["0.5", None, True, [0.5], 1 + 0j])
def test_params_non_number(name: str, bad: object) -> None:
    msg = f"SystemParams.{name} must be a real number, got {bad!r} of type {type(bad).__name__}"
    with pytest.raises(TypeError, match=re.escape(msg)):
        tb.SystemParams(**{**PAPER, name: bad})


def test_params_frozen() -> None:
    p = tb.SystemParams.paper()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.m = 1.0  # type: ignore[misc]
    assert p.m == 0.5


def test_params_replace_validates_and_copies() -> None:
    p = tb.SystemParams.paper()
    q = p.replace(l1=0.7)
    assert q.l1 == 0.7 and p.l1 == 0.5
    assert dataclasses.asdict(q) == {**PAPER, "l1": 0.7}
    with pytest.raises(ValueError, match=re.escape("SystemParams.l1 must be > 0, got -1.0")):
        p.replace(l1=-1.0)
    with pytest.raises(ValueError, match="must differ"):
        p.replace(d2=0.45)


def test_params_hashable_and_equal() -> None:
    # the compiled-function cache of tb._backend is keyed on the parameters
    assert tb.SystemParams.paper() == tb.SystemParams.paper()
    assert hash(tb.SystemParams.paper()) == hash(tb.SystemParams.paper())
    assert tb.SystemParams.paper() != tb.SystemParams.paper().replace(m=0.6)


# --- Gains -------------------------------------------------------------------------------------


def test_paper_gains_values() -> None:
    gains = dataclasses.asdict(tb.Gains.paper())
    assert set(gains) == set(PAPER_GAINS)
    for name, value in PAPER_GAINS.items():
        # the spec's decimals are the float64 values of its closed forms (e.g. 2 (sqrt2/2) 1.2);
        # 1e-15 relative allows the last-bit difference of another evaluation order
        assert gains[name] == pytest.approx(value, rel=1e-15, abs=0.0), name


def test_paper_gains_closed_forms() -> None:
    g = tb.Gains.paper()
    h = math.sqrt(2.0) / 2.0
    assert g.kv == pytest.approx(2 * h * 1.2, rel=1e-15)
    assert g.kd_n == pytest.approx(2 * h * 1.3, rel=1e-15)
    assert g.k_omega == pytest.approx(2 * h * 1.8, rel=1e-15)
    # k = 0.25 m g d1 / J with the paper's parameters
    assert g.k == pytest.approx(0.25 * 0.5 * 9.81 * 0.45 / 0.04, rel=1e-15)


def test_paper_gains_k_follows_params() -> None:
    p = tb.SystemParams.paper().replace(m=0.8, J=0.1, d1=-0.3, d2=0.6, g=9.0)
    g = tb.Gains.paper(p)
    assert g.k == pytest.approx(0.25 * 0.8 * 9.0 * (-0.3) / 0.1, rel=1e-15)
    assert g.k < 0.0  # a negative d1 gives a negative k, which Gains accepts
    assert g.kp == 1.44


GAIN_NAMES_POSITIVE = sorted(n for n in PAPER_GAINS if n != "k")


@pytest.mark.parametrize("name", GAIN_NAMES_POSITIVE)
@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_gains_non_positive(name: str, bad: float) -> None:
    msg = f"Gains.{name} must be > 0, got {bad!r}; expected a value in {GAIN_RANGES[name]}"
    with pytest.raises(ValueError, match=re.escape(msg)):
        tb.Gains.paper().replace(**{name: bad})


@pytest.mark.parametrize("name", sorted(PAPER_GAINS))
def test_gains_bounds_are_inclusive_and_refused_beyond(name: str) -> None:
    lo, hi = bounds(tb.Gains, name)
    base = tb.Gains.paper()
    # kd_n / sd is bounded too: kd_n at its maximum needs a large sd, sd at its minimum a small kd_n
    if name == "kd_n":
        base = base.replace(sd=1e6)
    if name == "sd":
        base = base.replace(kd_n=1e-3)
    for edge in (lo, hi):
        assert getattr(base.replace(**{name: edge}), name) == edge
    for beyond in (hi * 1.01, lo * 0.99 if lo > 0 else lo * 1.01):
        msg = f"Gains.{name} must be in {GAIN_RANGES[name]}, got {beyond!r}: "
        with pytest.raises(ValueError, match=re.escape(msg)):
            base.replace(**{name: beyond})


def test_gains_damping_rate_is_bounded() -> None:
    """kd_n/sd is the attitude damping rate near rest: above 1e3 1/s the run is stiff."""
    g = tb.Gains.paper()
    assert g.replace(kd_n=2500.0).kd_n == 2500.0  # sd = 2.5: exactly 1e3 1/s
    with pytest.raises(
        ValueError, match=r"Gains.kd_n / Gains.sd = 4e\+05 1/s must be at most 1000"
    ):
        g.replace(kd_n=1e6)
    with pytest.raises(ValueError, match=r"lower kd_n or raise sd"):
        g.replace(sd=1e-3)


@pytest.mark.parametrize("cls", [tb.SystemParams, tb.Gains])
def test_every_field_documents_its_unit_meaning_and_bounds(cls: type) -> None:
    """The one source of the schema's bounds: every field has unit, doc, bounds and why, and
    the bounds admit the paper's values with room (inside, not at an edge)."""
    paper = cls.paper()  # type: ignore[attr-defined]
    for f in dataclasses.fields(cls):
        md = f.metadata
        own = cls is tb.Gains and f.name in OWN_DEFAULTS
        assert set(md) == {"unit", "doc", "bounds", "why"} | ({"default_why"} if own else set())
        if own:  # a default of the project's own says why
            assert f.default == PAPER_GAINS[f.name] and len(md["default_why"]) > 20, f.name
        lo, hi = md["bounds"]
        assert lo < getattr(paper, f.name) < hi, f.name
        assert md["doc"] and len(md["why"]) > 20, f.name


@pytest.mark.parametrize("k", [0.0, -3.5, -1e6, 1e-9, 1e6])
def test_gains_any_finite_k(k: float) -> None:
    assert tb.Gains.paper().replace(k=k).k == k


@pytest.mark.parametrize("name", sorted(PAPER_GAINS))
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_gains_non_finite(name: str, bad: float) -> None:
    msg = f"Gains.{name} must be finite, got {bad!r}; expected a finite real number"
    with pytest.raises(ValueError, match=re.escape(msg)):
        tb.Gains.paper().replace(**{name: bad})


@pytest.mark.parametrize("name", ["k", "kp", "k_Vr"])
def test_gains_non_number(name: str) -> None:
    msg = f"Gains.{name} must be a real number, got '1' of type str"
    with pytest.raises(TypeError, match=re.escape(msg)):
        tb.Gains.paper().replace(**{name: "1"})


def test_gains_default_k_Vr() -> None:
    kw = {k: v for k, v in PAPER_GAINS.items() if k != "k_Vr"}
    assert tb.Gains(**kw).k_Vr == 2e5


def test_gains_step5_defaults() -> None:
    """Step 5's gains default to the documented values when not given (steps 1 to 4 only)."""
    kw = {k: v for k, v in PAPER_GAINS.items() if k not in STEP5_GAINS}
    g = tb.Gains(**kw)
    assert {n: getattr(g, n) for n in STEP5_GAINS} == {n: PAPER_GAINS[n] for n in STEP5_GAINS}
    assert g == tb.Gains.paper().replace(k=PAPER_GAINS["k"])
    assert STEP5_GAINS == tuple(f.name for f in dataclasses.fields(tb.Gains))[-4:]


@pytest.mark.parametrize(
    ("changes", "refused"),
    [
        ({"k_w": 20.0}, True),  # equal to k_r: not faster
        ({"k_w": 10.0}, True),
        ({"k_r": 61.0}, True),
        ({"k_w": 20.000001}, False),
        ({"k_r": 1e3, "k_w": 1e3}, True),
        ({"k_r": 1e-3, "k_w": 2e-3}, False),
    ],
)
def test_step5_rate_loop_must_be_faster_than_k_r(changes: dict[str, float], refused: bool) -> None:
    """check_step5: k_w > k_r (theory §9.6), naming both fields; Gains itself admits any k_r in
    its bounds (steps 1 to 4 never read k_w)."""
    g = tb.Gains.paper().replace(**changes)
    if not refused:
        g.check_step5()
        return
    with pytest.raises(ParamsError) as info:
        g.check_step5()
    assert info.value.fields == ("k_w", "k_r")
    message = str(info.value)
    assert f"Gains.k_w = {g.k_w!r} 1/s must exceed Gains.k_r = {g.k_r!r} 1/s" in message
    assert "raise k_w" in message and len(message) < 300


def test_gains_frozen() -> None:
    g = tb.Gains.paper()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.k = 1.0  # type: ignore[misc]
    assert g.k == pytest.approx(13.7953125, rel=1e-15)


@pytest.mark.parametrize(
    ("cls", "changes", "fields", "kind"),
    [
        (tb.SystemParams, {"l1": -1.0}, ("l1",), ValueError),
        (tb.SystemParams, {"g": 1e3}, ("g",), ValueError),
        (tb.SystemParams, {"J": math.nan}, ("J",), ValueError),
        (tb.SystemParams, {"m2": "1"}, ("m2",), TypeError),
        (tb.SystemParams, {"d1": 0.3, "d2": 0.295}, ("d1", "d2"), ValueError),
        (tb.Gains, {"kd_n": 1e6}, ("kd_n", "sd"), ValueError),
        (tb.Gains, {"k_r": True}, ("k_r",), TypeError),
    ],
)
def test_refusals_name_their_fields(
    cls: type, changes: dict[str, Any], fields: tuple[str, ...], kind: type
) -> None:
    """The refused fields are an attribute (the scenario loader names its key from it, never
    from the message), and the message names each of them as Class.field."""
    with pytest.raises(ParamsError) as info:
        cls.paper().replace(**changes)  # type: ignore[attr-defined]
    assert info.value.fields == fields
    assert isinstance(info.value, kind)
    assert all(f"{cls.__name__}.{f}" in str(info.value) for f in fields)


def test_describe_is_the_fields_meaning_and_unit() -> None:
    for cls in (tb.SystemParams, tb.Gains):
        for f in dataclasses.fields(cls):
            unit = f.metadata["unit"]
            assert describe(cls, f.name) == f.metadata["doc"] + (f", {unit}" if unit else "")
    assert describe(tb.Gains, "kp") == "position law, proportional gain, 1/s^2"
