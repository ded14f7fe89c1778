"""System parameters and controller gains: frozen, validated dataclasses in SI units.

Field names are the paper's symbols (theory §2.1 for the parameters, §10.4 for the gains, §9
for step 5's), so that a reader can go from an equation to the code and back;
``docs/notation.md`` has the whole table. Each field's metadata (:func:`describe`,
:func:`bounds`) is the one source of its meaning, unit, bounds and their reason (and, for a
default of the project's own, ``default_why``): the scenario schema
(:mod:`tetherbar.config.schema`), the resolved scenario file's comments, the scenario-file docs
and the C export's header read them from here.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

__all__ = [
    "SystemParams",
    "Gains",
    "ParamsError",
    "ParamsTypeError",
    "bounds",
    "describe",
    "range_text",
    "in_bounds",
    "count_digits",
    "paper_separation",
    "MIN_SEPARATION",
    "STEP5_GAINS",
]

# --- bounds -----------------------------------------------------------------------------------
# Every field carries metadata: its unit, a one-line meaning, closed bounds (lo, hi) and why.
# The bounds keep a run finite and the integrator's work bounded (measured on the paper's circle:
# see each reason); they admit the paper's values and every shipped preset with room to spare.
# The scenario schema (tetherbar.config.SCHEMA) reads them from here.

#: Masses, kg: a gram to a tonne.
MASS = (1e-3, 1e3)
_MASS_WHY = (
    "lighter makes the run stiff (accelerations grow as 1/mass: 1e-9 kg stalls the integrator), "
    "heavier is beyond any multirotor team"
)
#: Lengths, m: a centimetre to a hundred metres.
LENGTH = (1e-2, 1e2)
_LENGTH_WHY = (
    "shorter makes the run stiff (the pendulum rate sqrt(g/l) and the step-4 correction grow "
    "as 1/l), longer is beyond any tethered flight"
)
#: Rates, 1/s: time constants from 1 ms to 1000 s.
RATE = (1e-3, 1e3)
_RATE_WHY = (
    "a time constant below 1 ms is beyond any vehicle's actuators and makes the run stiff, "
    "above 1000 s the term does nothing within a run"
)
#: Squares of rates, 1/s^2.
RATE2 = (RATE[0] ** 2, RATE[1] ** 2)
_RATE2_WHY = "the square of a rate in [1e-3, 1e3] 1/s (a time constant from 1 ms to 1000 s)"
#: Saturation levels (m, m/s, rad/s).
SATURATION = (1e-3, 1e6)
_SATURATION_WHY = (
    "below 1e-3 the saturation acts as a sign function (the law chatters, the run stalls); "
    "above 1e6 it never acts"
)
#: Weights of Lyapunov terms (dimensionless).
WEIGHT = (1e-6, 1e9)
_WEIGHT_WHY = "weights spread over more than 15 decades lose the smaller Lyapunov terms in float64"
#: Closest two attachment points may be, m (the smallest length).
MIN_SEPARATION = LENGTH[0]
#: Fastest damping rate ``kd_n / sd`` of the attitude law near ``y = 0``, 1/s.
MAX_DAMPING_RATE = RATE[1]


def _spec(
    unit: str,
    doc: str,
    lo_hi: tuple[float, float],
    why: str,
    default: float | None = None,
    default_why: str | None = None,
) -> Any:
    metadata: dict[str, Any] = {"unit": unit, "doc": doc, "bounds": lo_hi, "why": why}
    if default_why is not None:  # a default of our own (not the paper's): its reason
        metadata["default_why"] = default_why
    if default is None:
        return dataclasses.field(metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


class ParamsError(ValueError):
    """A value of :class:`SystemParams` or :class:`Gains` refused.

    Attributes
    ----------
    fields : tuple of str
        The fields the message names (``("l1",)``; ``("d1", "d2")`` for two attachments too
        close), so that a caller can name its own key without reading the message.
    """

    def __init__(self, message: str, fields: tuple[str, ...]) -> None:
        super().__init__(message)
        self.fields = fields


class ParamsTypeError(ParamsError, TypeError):
    """A field of :class:`SystemParams` or :class:`Gains` that is not a real number."""


def describe(cls: type, name: str) -> str:
    """The meaning of field ``name`` with its unit, as the docs and the TOML comments write it.

    >>> describe(SystemParams, "m"), describe(Gains, "beta")
    ('bar mass, kg', 'cross-term weight of V_xi')
    """
    md = {f.name: f for f in fields(cls)}[name].metadata
    return str(md["doc"]) + (f", {md['unit']}" if md["unit"] else "")


def bounds(cls: type, name: str) -> tuple[float, float]:
    """Closed bounds ``(lo, hi)`` of field ``name`` of :class:`SystemParams` or :class:`Gains`.

    >>> bounds(SystemParams, "m")
    (0.001, 1000.0)
    """
    lo_hi: tuple[float, float] = {f.name: f for f in fields(cls)}[name].metadata["bounds"]
    return lo_hi


def range_text(lo: float, hi: float, unit: str = "") -> str:
    """``"in [lo, hi] unit"``, as the messages write a range.

    >>> range_text(0.001, 1000.0, "kg")
    'in [0.001, 1000] kg'
    """
    return f"in [{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


def in_bounds(value: Any, lo: float, hi: float) -> bool:
    """``lo <= value <= hi``, exact for integers of any size (no conversion to float)."""
    return bool(lo <= value <= hi)


def count_digits(n: int) -> int:
    """Decimal digits of ``|n|``, for integers too long to print (Python refuses ``str`` of
    more than 4300 digits).

    >>> count_digits(10**5000), count_digits(-999), count_digits(0)
    (5001, 3, 1)
    """
    n = abs(n)
    d = max(int((n.bit_length() - 1) * math.log10(2)) - 1, 0)  # at most the true count - 1
    while 10 ** (d + 1) <= n:
        d += 1
    return d + 1


def _short(value: Any) -> str:
    """``repr(value)`` of at most about 80 characters (a huge value is never echoed)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 200:
        return f"an integer of {count_digits(value)} digits"
    text = repr(value) if not isinstance(value, str) or len(value) <= 80 else repr(value[:60])
    if isinstance(value, str) and len(value) > 80:
        return f"{text[:-1]}...{text[-1]} ({len(value)} characters)"
    return text if len(text) <= 80 else text[:77] + "..."


def _check_fields(obj: Any) -> None:
    """Every field a real number (not a bool) within its bounds; the message names the field,
    the value received and the range expected."""
    owner = type(obj).__name__
    for f in fields(obj):
        value = getattr(obj, f.name)
        lo, hi = f.metadata["bounds"]
        unit = f.metadata["unit"]
        name = f"{owner}.{f.name}"
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ParamsTypeError(
                f"{name} must be a real number, got {_short(value)} of type "
                f"{type(value).__name__}; expected a number {range_text(lo, hi, unit)}",
                (f.name,),
            )
        if not isinstance(value, numbers.Integral) and not math.isfinite(value):
            raise ParamsError(
                f"{name} must be finite, got {value!r}; expected a finite real number "
                f"{range_text(lo, hi, unit)}",
                (f.name,),
            )
        if in_bounds(value, lo, hi):
            continue
        if lo > 0 and value <= 0:
            raise ParamsError(
                f"{name} must be > 0, got {_short(value)}; expected a value "
                f"{range_text(lo, hi, unit)}",
                (f.name,),
            )
        raise ParamsError(
            f"{name} must be {range_text(lo, hi, unit)}, got {_short(value)}: {f.metadata['why']}",
            (f.name,),
        )


@dataclass(frozen=True)
class SystemParams:
    """Physical parameters of the bar and the two vehicles (theory §2.1).

    Parameters
    ----------
    m : float
        Bar mass, kg.
    J : float
        Bar moment of inertia about any axis through its centre of mass perpendicular to it,
        kg m^2.
    m1, m2 : float
        Vehicle masses (point masses), kg.
    d1, d2 : float
        Signed distances from the bar's centre of mass to the cable attachment points along the
        bar direction ``n``, m. ``d1 != d2`` (the paper has ``d1 > 0 > d2``).
    l1, l2 : float
        Cable lengths, m.
    g : float
        Gravitational acceleration, m/s^2 (world z axis up, gravity ``-g e3``).

    Raises
    ------
    ParamsTypeError (a TypeError)
        A value is not a real number (a string, a bool, None).
    ParamsError (a ValueError)
        A value is not finite or outside its bounds (:func:`bounds`; each field's metadata
        gives its unit, bounds and why), or ``|d1 - d2| < 0.01`` m.

    Examples
    --------
    >>> p = SystemParams.paper()
    >>> p.m, p.d1, p.l2
    (0.5, 0.45, 0.65)
    >>> try:
    ...     SystemParams.paper().replace(l1=-1.0)
    ... except ParamsError as exc:
    ...     print(exc.fields, exc)
    ('l1',) SystemParams.l1 must be > 0, got -1.0; expected a value in [0.01, 100] m
    """

    m: float = _spec("kg", "bar mass", MASS, _MASS_WHY)
    J: float = _spec(
        "kg m^2", "bar moment of inertia about its centre, perpendicular to it",
        (1e-7, 1e7),  # MASS times LENGTH squared
        "J = m r^2 with m and r within their bounds; outside, the bar's rotation is stiff or "
        "frozen",
    )  # fmt: skip
    m1: float = _spec("kg", "mass of vehicle 1", MASS, _MASS_WHY)
    m2: float = _spec("kg", "mass of vehicle 2", MASS, _MASS_WHY)
    d1: float = _spec(
        "m", "signed distance from the bar's centre to cable 1's attachment, along n",
        (-LENGTH[1], LENGTH[1]), "a bar longer than 200 m is beyond any cable-suspended load",
    )  # fmt: skip
    d2: float = _spec(
        "m", "signed distance from the bar's centre to cable 2's attachment, along n",
        (-LENGTH[1], LENGTH[1]), "a bar longer than 200 m is beyond any cable-suspended load",
    )  # fmt: skip
    l1: float = _spec("m", "length of cable 1", LENGTH, _LENGTH_WHY)
    l2: float = _spec("m", "length of cable 2", LENGTH, _LENGTH_WHY)
    g: float = _spec(
        "m/s^2", "gravitational acceleration", (0.1, 100.0),
        "from a tenth of the Moon's 1.62 to four times Jupiter's 24.8: every force of the laws "
        "scales with g (theory §7)", default=9.81,
    )  # fmt: skip

    def __post_init__(self) -> None:
        _check_fields(self)
        if abs(self.d1 - self.d2) < MIN_SEPARATION:
            raise ParamsError(
                f"SystemParams.d1 and SystemParams.d2 must differ by at least "
                f"{MIN_SEPARATION:g} m, got d1 = {self.d1!r}, d2 = {self.d2!r}; expected two "
                "distinct attachment points (the desired cable forces divide by d1 - d2, "
                "theory §5.1)",
                ("d1", "d2"),
            )

    @classmethod
    def paper(cls) -> SystemParams:
        """The example of the paper's section VII."""
        return cls(m=0.5, J=0.04, m1=1.2, m2=1.5, d1=0.45, d2=-0.55, l1=0.5, l2=0.65, g=9.81)

    def replace(self, **changes: float) -> SystemParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def vehicle_masses(self) -> tuple[float, float]:
        return (self.m1, self.m2)

    @property
    def attachments(self) -> tuple[float, float]:
        return (self.d1, self.d2)

    @property
    def cable_lengths(self) -> tuple[float, float]:
        return (self.l1, self.l2)

    @property
    def total_mass(self) -> float:
        return self.m + self.m1 + self.m2


@dataclass(frozen=True)
class Gains:
    """Controller gains and saturation levels (theory §10.4).

    Parameters
    ----------
    kp, kv : float
        Position law gains, 1/s^2 and 1/s.
    sp, sv : float
        Saturation levels of the position and velocity errors, m and m/s.
    beta : float
        Cross-term weight of the position Lyapunov function ``V_xi``.
    kp_n, kd_n : float
        Bar attitude law gains, 1/s^2 (``kd_n`` bounds the damping term, rad/s^2).
    sd : float
        Saturation level of the attitude damping term, rad/s.
    k : float
        Separation degree of freedom, 1/s^2 (``k > 0`` drives the vehicles apart). May be any
        finite value, zero and negative included.
    k_xi, k_theta : float
        Weights of ``V_xi`` and ``V_theta`` in ``V1``.
    k_gamma, k_omega : float
        Cable direction and cable angular velocity gains, 1/s.
    k_Vgamma, k_Vomega : float
        Weights of the cable terms in ``V2`` and ``V3``.
    k_r : float
        Vehicle attitude gain, 1/s.
    k_Vr : float
        Weight of the vehicle attitude term in ``V4`` (the backstepping term of step 4). The
        authors did not use it; the default ``2e5`` makes the step-4 correction
        ``|ucl_i| zeta_i / (k_Vr m_i l_i n_i.r_i)`` a small term (order 1e-2 rad/s on the paper's
        run), so the vehicle attitude loop stays as fast as ``k_r`` sets it while the
        closed loop keeps ``dV4/dt = W4 <= 0``.
    k_w : float
        Step 5's angular velocity gain, 1/s (theory §9.4): ``Delta_i = varpi_i - omega_di``
        decays as ``exp(-k_w t)``. Default 60 1/s, three times ``k_r = 20 1/s``: the rate loop
        must be faster than the attitude loop it serves (theory §9.6; :meth:`check_step5`).
        The law treats the torque as an input; on a rotor plant with a first-order motor lag of
        30-50 ms (a bandwidth of 20-33 1/s) this rate is beyond the motors', which that plant's
        tuning has to account for.
    k_Vw : float
        Weight of ``(1/2)|Delta_i|^2`` in ``V5``, (s/rad)^2 times the unit of ``V4``. Default
        2000, so that ``k_Vr/k_Vw = 100 1/s^2`` with ``k_Vr = 2e5``. This ratio is the gain of
        the cross term ``(k_Vr/k_Vw)(r_i x rc_i)`` in the angular acceleration: at 100 1/s^2 it
        adds at most 100 rad/s^2 (1.2 N m on the default vehicle 1) at a 90 deg attitude error,
        and about 10 rad/s^2 at 6 deg. Linearised, the pair (attitude error, ``Delta_i``) has
        the characteristic polynomial ``s^2 + (k_r + k_w) s + k_r k_w + k_Vr/k_Vw``,
        overdamped while ``k_Vr/k_Vw <= (k_w - k_r)^2/4 = 400 1/s^2``: the cancelling term does
        not make the loop ring.
    k_psi : float
        Yaw gain, 1/s (theory §9.3): on the desired rate, the yaw error obeys
        ``phi' = -k_psi sin(phi)``. Default 5 1/s (0.2 s), slower than the attitude loop: a
        quadrotor's yaw torque (rotor drag) is an order of magnitude weaker than its roll and
        pitch torques.
    k_Vpsi : float
        Weight of ``(1 - cos phi_i)`` in ``V5``. Default 2e5 (as ``k_Vr``: a yaw error weighs as
        much as a thrust-axis error), so that ``k_Vpsi/k_Vw = 100 1/s^2``, the yaw analogue of
        ``k_Vr/k_Vw`` (overdamped while at most ``(k_w - k_psi)^2/4 = 756 1/s^2``).

    Raises
    ------
    ParamsTypeError (a TypeError)
        A value is not a real number.
    ParamsError (a ValueError)
        A value is not finite or outside its bounds (:func:`bounds`, with the reason in each
        field's metadata), or ``kd_n / sd`` (the attitude damping rate near rest) exceeds
        1e3 1/s.

    Notes
    -----
    Steps 1 to 4 (:class:`tetherbar.Controller`) never read ``k_w``, ``k_Vw``, ``k_psi`` and
    ``k_Vpsi`` (:data:`STEP5_GAINS`); :class:`tetherbar.TorqueController` reads them, and checks
    :meth:`check_step5` on construction.

    Examples
    --------
    >>> round(Gains.paper().k, 12)
    13.7953125
    >>> g = Gains.paper()
    >>> g.k_w, g.k_Vw, g.k_psi, g.k_Vpsi
    (60.0, 2000.0, 5.0, 200000.0)
    >>> try:
    ...     g.replace(k_w=15.0).check_step5()
    ... except ParamsError as exc:
    ...     print(exc.fields)
    ('k_w', 'k_r')
    """

    kp: float = _spec("1/s^2", "position law, proportional gain", RATE2, _RATE2_WHY)
    kv: float = _spec("1/s", "position law, derivative gain", RATE, _RATE_WHY)
    sp: float = _spec("m", "saturation level of the position error", SATURATION, _SATURATION_WHY)
    sv: float = _spec("m/s", "saturation level of the velocity error", SATURATION, _SATURATION_WHY)
    beta: float = _spec("", "cross-term weight of V_xi", WEIGHT, _WEIGHT_WHY)
    kp_n: float = _spec("1/s^2", "bar attitude law, proportional gain", RATE2, _RATE2_WHY)
    kd_n: float = _spec("rad/s^2", "bar attitude law, damping bound", RATE2, _RATE2_WHY)
    sd: float = _spec(
        "rad/s", "saturation level of the attitude damping term", SATURATION, _SATURATION_WHY
    )
    k: float = _spec(
        "1/s^2", "separation degree of freedom (any sign)", (-RATE2[1], RATE2[1]),
        "|k| is the square of a rate of at most 1e3 1/s (a 1 ms time constant)",
    )  # fmt: skip
    k_xi: float = _spec("", "weight of V_xi in V1", WEIGHT, _WEIGHT_WHY)
    k_theta: float = _spec("", "weight of V_theta in V1", WEIGHT, _WEIGHT_WHY)
    k_gamma: float = _spec("1/s", "cable direction gain", RATE, _RATE_WHY)
    k_omega: float = _spec("1/s", "cable angular velocity gain", RATE, _RATE_WHY)
    k_Vgamma: float = _spec("", "weight of the cable direction terms in V2", WEIGHT, _WEIGHT_WHY)
    k_Vomega: float = _spec("", "weight of the cable velocity terms in V3", WEIGHT, _WEIGHT_WHY)
    k_r: float = _spec("1/s", "vehicle attitude gain", RATE, _RATE_WHY)
    k_Vr: float = _spec(
        "", "weight of the vehicle attitude terms in V4 (step-4 backstepping)", WEIGHT,
        _WEIGHT_WHY, default=2e5,
        default_why="the step-4 correction a small term (the attitude loop as fast as k_r sets it)",
    )  # fmt: skip
    # step 5 and the yaw law (theory §9): TorqueController only
    k_w: float = _spec(
        "1/s", "step 5: angular velocity error gain", RATE, _RATE_WHY, default=60.0,
        default_why="three times k_r = 20 1/s (the rate loop faster than the attitude loop)",
    )  # fmt: skip
    k_Vw: float = _spec(
        "", "step 5: weight of the angular velocity error in V5", WEIGHT, _WEIGHT_WHY,
        default=2000.0, default_why="k_Vr/k_Vw = 100 1/s^2 (the cancelling term does not ring)",
    )  # fmt: skip
    k_psi: float = _spec(
        "1/s", "step 5: yaw gain", RATE, _RATE_WHY, default=5.0,
        default_why="0.2 s (a quadrotor's yaw torque is ten times weaker than roll and pitch)",
    )  # fmt: skip
    k_Vpsi: float = _spec(
        "", "step 5: weight of the yaw error in V5", WEIGHT, _WEIGHT_WHY, default=2e5,
        default_why="as k_Vr (a yaw error weighs as much as a thrust-axis error)",
    )  # fmt: skip

    def __post_init__(self) -> None:
        _check_fields(self)
        if self.kd_n > MAX_DAMPING_RATE * self.sd:
            raise ParamsError(
                f"Gains.kd_n / Gains.sd = {self.kd_n / self.sd:.3g} 1/s must be at most "
                f"{MAX_DAMPING_RATE:g} 1/s (kd_n = {self.kd_n!r}, sd = {self.sd!r}): it is the "
                "attitude law's damping rate near rest (theory §4.4), faster makes the run "
                "stiff; lower kd_n or raise sd",
                ("kd_n", "sd"),
            )

    def check_step5(self) -> None:
        """Refuse gains that step 5 cannot use: the rate loop not faster than the attitude loop
        (``k_w <= k_r``, theory §9.6). Raises :class:`ParamsError` naming ``k_w`` and ``k_r``.

        Steps 1 to 4 do not read ``k_w``, so :class:`Gains` itself admits any ``k_r`` in its
        bounds; :class:`tetherbar.TorqueController` and a scenario with ``vehicles.law =
        "torque"`` call this."""
        if not self.k_w > self.k_r:
            raise ParamsError(
                f"Gains.k_w = {self.k_w!r} 1/s must exceed Gains.k_r = {self.k_r!r} 1/s: step "
                "5's rate loop must be faster than step 4's attitude loop (theory §9.6); raise "
                "k_w or lower k_r",
                ("k_w", "k_r"),
            )

    @classmethod
    def paper(cls, params: SystemParams | None = None) -> Gains:
        """The authors' gains (theory §10.4); ``k = 0.25 m g d1 / J`` of ``params``. Step 5's
        (:data:`STEP5_GAINS`; the authors stop at step 4) are the defaults."""
        p = SystemParams.paper() if params is None else params
        half_sqrt2 = math.sqrt(2.0) / 2.0
        return cls(
            kp=1.44,
            kv=2.0 * half_sqrt2 * 1.2,
            sp=0.4,
            sv=0.5,
            beta=0.6,
            kp_n=1.69,
            kd_n=2.0 * half_sqrt2 * 1.3,
            sd=2.5,
            k=paper_separation(p),
            k_xi=1.1,
            k_theta=0.9,
            k_gamma=3.24,
            k_omega=2.0 * half_sqrt2 * 1.8,
            k_Vgamma=4000.0,
            k_Vomega=8000.0,
            k_r=20.0,
            k_Vr=2e5,
        )

    def replace(self, **changes: float) -> Gains:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


#: The gains of step 5 and the yaw law (theory §9), read by :class:`tetherbar.TorqueController`
#: only; the other fields of :class:`Gains` are steps 1 to 4's.
STEP5_GAINS = ("k_w", "k_Vw", "k_psi", "k_Vpsi")


def paper_separation(params: SystemParams) -> float:
    """The authors' separation gain ``k = 0.25 m g d1 / J`` of ``params`` (theory §10.4), 1/s^2
    (not checked against the bounds of :attr:`Gains.k`: :class:`Gains` does that).

    >>> round(paper_separation(SystemParams.paper()), 12)
    13.7953125
    """
    return 0.25 * params.m * params.g * params.d1 / params.J
