"""The result of a closed-loop simulation, the status that explains how it ended, and the one
function that assembles a result from a run's samples (:func:`assemble`), whatever the engine.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import state as layout
from ..reference import UNIT_TOLERANCE

if TYPE_CHECKING:  # pandas is optional (the dask extra)
    import pandas

__all__ = ["Status", "SimulationResult", "Integration", "advice", "assemble", "assemble_rigid"]


class Status(enum.Enum):
    """How a simulation ended; each member carries what it means (``doc``) and what to try
    (``advice``)."""

    SUCCESS = (0, "reached t_final inside the model's domain", "")
    CABLE_SLACK = (
        1,
        "a cable's tension reached zero: the taut-cable model no longer holds",
        "start closer to the reference, lower kp/kv or the separation k, or slow the "
        "reference down",
    )
    THROTTLE_UNDEFINED = (
        2,
        "n_i . r_i reached zero: the throttle law U_i = (n_i . ucl_i)/(n_i . r_i) is undefined",
        "start with the thrust directions closer to the cables, or raise k_r so the vehicles "
        "turn faster",
    )
    ILL_POSED = (
        3,
        "a desired cable force T_icl (or vehicle force ucl_i) vanished",
        "check the well-posedness slack (tetherbar check): lower the position and attitude "
        "gains or |k|",
    )
    INTEGRATOR_FAILURE = (
        4,
        "the integrator failed (step size underflow) away from any edge of the domain",
        "loosen rtol/atol, or look for a state leaving the domain just before the failure",
    )
    NON_FINITE = (
        5,
        "a value went non-finite (NaN or infinite): the message names the first quantity, in "
        "causal order (the state, the reference, the controller's desired forces and inputs, "
        "the tensions, the state derivative), and the time; the samples kept are finite",
        "look for a division by zero, a square root or logarithm of a negative number in the "
        "reference, or for extreme parameters (very long cables, very light vehicles) that "
        "overflow",
    )
    BUDGET_EXCEEDED = (
        6,
        "the run used up its budget of integrator steps (max_steps) or wall-clock time "
        "(max_wall_time) before t_final",
        "pass a larger max_steps (or max_wall_time) if the run is merely long; a step size far "
        "below the motion's time scale means a stiff problem: check for extreme parameters or "
        "gains (a very light vehicle, a very stiff gain)",
    )

    def __new__(cls, value: int, doc: str, advice: str) -> Status:
        member = object.__new__(cls)
        member._value_ = value
        member.doc = doc
        member.advice = advice
        return member

    doc: str
    advice: str

    @property
    def ok(self) -> bool:
        return self is Status.SUCCESS


#: What to try after ``CABLE_SLACK`` when a vehicle's thrust was at ``thrust_max``.
THRUST_LIMIT_ADVICE = "raise thrust_max or slow the reference"
#: What to try after ``CABLE_SLACK`` when a vehicle's thrust was clipped at 0.
THRUST_ZERO_ADVICE = "slow the reference, or lower kp/kv or the separation k"
#: What to try when the reference is not finite at some time of a run.
REFERENCE_ADVICE = (
    "make the reference's p* and n* finite, with finite derivatives up to order 5, over the "
    "whole run (construction checks it only at its check_times)"
)


def advice(status: Status) -> str:
    """What to try after a run that ended with ``status`` (``status.advice``)."""
    return status.advice


@dataclass
class SimulationResult:
    """A closed-loop run: time-major samples, how it ended, and what it cost.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    state : ndarray, shape (N, 30) or (N, 24)
        ``zbar`` (vehicle loop) or ``z`` (fully actuated loop) at each sample.
    U : ndarray, shape (N, 2) or None
        Thrusts, N (vehicle loop).
    omega_r : ndarray, shape (N, 2, 3) or None
        Thrust-direction angular velocities, rad/s (vehicle loop).
    u : ndarray, shape (N, 6)
        Forces the vehicles apply (``U_i r_i``, or ``ucl`` in the fully actuated loop), N.
    tensions : ndarray, shape (N, 2)
        Cable tensions produced, N.
    e_p : ndarray, shape (N, 3)
        Position error ``p - p*``, m.
    theta : ndarray, shape (N,)
        Attitude error ``arccos(n . n*)``, rad.
    gamma : ndarray, shape (N, 2) or None
        Vehicle attitude errors against the equilibrium thrust directions, rad.
    V, W : ndarray, shape (N, 4) or (N, 3)
        Lyapunov functions ``V1..V4`` and their designed derivatives ``W1..W4``.
    T_cl_norm : ndarray, shape (N, 2)
        ``|T_icl|``, N: how far the desired cable forces are from vanishing.
    n_dot_r : ndarray, shape (N, 2) or None
        ``n_i . r_i``: how far the throttle law is from its domain's edge.
    constraint_drift : ndarray, shape (N,)
        Largest absolute entry of the manifold residual at each sample.
    status : Status
    message : str
        What happened, when and why; what to try.
    t_event : float or None
        Time at which the run ended early, s: it left the domain, a value went non-finite
        (the samples then stop at the last finite one, at or before ``t_event``) or the
        budget ran out; ``None`` after ``SUCCESS``.
    wall_time_s : float
        Wall-clock time of the run, s.
    mode : str
        ``"exact"`` or ``"paper"`` (of the controller; ``"custom"`` for another controller).
    stats : dict
        Integrator statistics (steps, vector-field evaluations, method, tolerances).
    d_i : tuple of 2 floats or None
        The plant's anchor offsets ``d1, d2``, m (for :attr:`n_i`; None in files written
        before they were recorded).
    rigid_state : ndarray, shape (N, 48) or None
        Rigid vehicles only (:class:`tetherbar.TorqueController`, theory §9.1): the 48-state
        ``(z, R1, R2, Omega1, Omega2)`` at each sample; ``state`` then holds its
        ``zbar = (z, r1, r2)``, ``omega_r`` the world-frame angular velocities
        ``R_i Omega_i`` and ``V``, ``W`` the functions ``V1..V5``, ``W1..W5``.
    torques : ndarray, shape (N, 2, 3) or None
        Rigid vehicles only: the body torques ``tau_i`` applied, N m.
    rotation_drift : ndarray, shape (N,) or None
        Rigid vehicles only: ``max_i |R_i^T R_i - I|`` at each sample (the largest is also
        ``stats["rotation_drift"]``).
    rotor_speeds : ndarray, shape (N, 2, 4) or None
        Rotor-level plant only (:class:`tetherbar.sim.rotors.RotorOptions`): the rotor
        speeds, rad/s.

    Notes
    -----
    The state's blocks are named accessors: :attr:`p`, :attr:`n`, :attr:`v`, :attr:`omega`,
    :attr:`p_i`, :attr:`v_i`, :attr:`r_i`, :attr:`n_i`; :meth:`to_pandas` gives one table.
    """

    t: NDArray[np.float64]
    state: NDArray[np.float64]
    U: NDArray[np.float64] | None
    omega_r: NDArray[np.float64] | None
    u: NDArray[np.float64]
    tensions: NDArray[np.float64]
    e_p: NDArray[np.float64]
    theta: NDArray[np.float64]
    gamma: NDArray[np.float64] | None
    V: NDArray[np.float64]
    W: NDArray[np.float64]
    T_cl_norm: NDArray[np.float64]
    n_dot_r: NDArray[np.float64] | None
    constraint_drift: NDArray[np.float64]
    status: Status
    message: str
    t_event: float | None
    wall_time_s: float
    mode: str
    stats: dict[str, Any] = field(default_factory=dict)
    d_i: tuple[float, float] | None = None
    rigid_state: NDArray[np.float64] | None = None
    torques: NDArray[np.float64] | None = None
    rotation_drift: NDArray[np.float64] | None = None
    rotor_speeds: NDArray[np.float64] | None = None

    @property
    def success(self) -> bool:
        return self.status is Status.SUCCESS

    # --- the state's blocks, time-major (tetherbar.state) ---------------------------------

    @property
    def p(self) -> NDArray[np.float64]:
        """Bar position ``p``, shape (N, 3), m."""
        return layout.bar_position(self.state)

    @property
    def n(self) -> NDArray[np.float64]:
        """Unit bar direction ``n``, shape (N, 3)."""
        return layout.bar_direction(self.state)

    @property
    def v(self) -> NDArray[np.float64]:
        """Bar velocity ``v``, shape (N, 3), m/s."""
        return layout.bar_velocity(self.state)

    @property
    def omega(self) -> NDArray[np.float64]:
        """Bar angular velocity ``omega``, shape (N, 3), rad/s."""
        return layout.bar_angular_velocity(self.state)

    @property
    def p_i(self) -> NDArray[np.float64]:
        """Vehicle positions ``(p1, p2)``, shape (N, 2, 3), m."""
        return layout.vehicle_positions(self.state)

    @property
    def v_i(self) -> NDArray[np.float64]:
        """Vehicle velocities ``(v1, v2)``, shape (N, 2, 3), m/s."""
        return layout.vehicle_velocities(self.state)

    @property
    def r_i(self) -> NDArray[np.float64] | None:
        """Thrust directions ``(r1, r2)``, shape (N, 2, 3); None in the fully actuated loop."""
        if self.state.shape[1] < layout.ZBAR_SIZE:
            return None
        return layout.thrust_directions(self.state)

    @property
    def n_i(self) -> NDArray[np.float64]:
        """Cable directions ``(n1, n2)``, ``n_i = (p_i - p - d_i n)/|...|``, shape (N, 2, 3)."""
        if self.d_i is None:
            raise ValueError(
                "n_i needs the plant's anchor offsets d_i, which this result does not record "
                "(a result file written before they were): run the simulation again"
            )
        d = np.asarray(self.d_i, dtype=float)[None, :, None]
        a = self.p_i - self.p[:, None, :] - d * self.n[:, None, :]
        out: NDArray[np.float64] = a / np.linalg.norm(a, axis=-1, keepdims=True)
        return out

    def to_pandas(self) -> pandas.DataFrame:
        """The samples as one table indexed by ``t`` (s), one column per scalar.

        Columns: the state's blocks (``p_x``, ..., ``r2_z``), ``U1, U2``, ``omega_r1_x``,
        ..., ``u1_x``, ..., ``T1, T2``, ``e_p_x``, ..., ``theta``, ``gamma1, gamma2``,
        ``V1``, ..., ``W1``, ..., ``T1cl_norm, T2cl_norm``, ``n1_dot_r1, n2_dot_r2``,
        ``constraint_drift`` (those that are None are left out). Needs pandas (installed
        with the ``dask`` extra).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "SimulationResult.to_pandas needs pandas: pip install 'tetherbar[dask]' (or "
                "pip install pandas)"
            ) from None
        return pd.DataFrame(self._columns(), index=pd.Index(self.t, name="t"))

    def _columns(self) -> dict[str, NDArray[np.float64]]:
        cols: dict[str, NDArray[np.float64]] = {}
        xyz = ("x", "y", "z")
        blocks = layout.ZBAR if self.state.shape[1] >= layout.ZBAR_SIZE else layout.Z
        for name in (nm for nm in blocks.names if nm != "z"):
            block = self.state[:, getattr(blocks, name)]
            cols.update({f"{name}_{a}": block[:, k] for k, a in enumerate(xyz)})

        def add(prefix: str, values: NDArray[np.float64] | None, names: tuple[str, ...]) -> None:
            if values is None:
                return
            flat = values.reshape(len(self.t), -1)
            cols.update({f"{prefix}{nm}": flat[:, k] for k, nm in enumerate(names)})

        per_vehicle_xyz = tuple(f"{i}_{a}" for i in (1, 2) for a in xyz)
        add("U", self.U, ("1", "2"))
        add("omega_r", self.omega_r, per_vehicle_xyz)
        add("u", self.u, per_vehicle_xyz)
        add("T", self.tensions, ("1", "2"))
        add("e_p_", self.e_p, xyz)
        cols["theta"] = self.theta
        add("gamma", self.gamma, ("1", "2"))
        add("V", self.V, tuple(str(k + 1) for k in range(self.V.shape[1])))
        add("W", self.W, tuple(str(k + 1) for k in range(self.W.shape[1])))
        add("T", self.T_cl_norm, ("1cl_norm", "2cl_norm"))
        add("", self.n_dot_r, ("n1_dot_r1", "n2_dot_r2"))
        cols["constraint_drift"] = self.constraint_drift
        return cols

    def summary(self) -> dict[str, Any]:
        """How the run ended, then the run metrics of :mod:`tetherbar.sim.metrics` (their
        names are the keys; a metric that does not apply is left out), then the statistics
        as ``stats_<name>``, as plain numbers."""
        from .metrics import METRICS

        out: dict[str, Any] = {
            "status": self.status.name,
            "message": self.message,
            "mode": self.mode,
        }
        for metric in METRICS:
            if metric.applies(self):
                out[metric.name] = metric.value(self)
        out.update({f"stats_{k}": v for k, v in self.stats.items()})
        return out


@dataclass
class Integration:
    """What a solver returns: the samples and how the run ended.

    Attributes
    ----------
    t : ndarray, shape (N,)
    states : ndarray, shape (N, size)
        The solver's state (``zbar``, ``z`` or ``zbar`` extended with actuator states).
    status : Status
    message : str
    t_event : float or None
    stats : dict
        Steps, evaluations, method, tolerances.
    applied : dict or None
        What the plant applied at each sample (``U``, ``omega_r``, ``u``, ``tensions``), when
        the solver records it.
    """

    t: NDArray[np.float64]
    states: NDArray[np.float64]
    status: Status
    message: str
    t_event: float | None
    stats: dict[str, Any]
    applied: dict[str, NDArray[np.float64]] | None = None


def reference_edge(
    reference: Any, ts: NDArray[np.float64], outputs: Mapping[str, Any], t_event: float | None
) -> tuple[int, Status, str, float] | None:
    """The first sample at which the reference is not finite or ``n*`` not unit, if any.

    The controller evaluates ``p*(t)`` and ``n*(t)`` at every sample anyway (the outputs
    ``ref_p``, ``ref_n``); construction checks them only at the reference's ``check_times``.
    Returns the number of samples to keep, the status, the message and the time.
    """
    p, n = outputs["ref_p"], outputs["ref_n"]
    finite = np.isfinite(p).all(axis=1) & np.isfinite(n).all(axis=1)
    with np.errstate(invalid="ignore"):
        unit = np.abs(np.linalg.norm(n, axis=1) - 1.0) <= UNIT_TOLERANCE
    bad = np.flatnonzero(~(finite & unit))
    if bad.size == 0:
        return None
    k = int(bad[0])
    t = float(ts[k])
    if t_event is not None and t > t_event:
        return None
    keep = max(k, 1)
    kept = f"the trajectory up to t = {ts[keep - 1]:.4f} s is kept"
    if not finite[k]:
        what = reference.non_finite_at(t) or f"p*(t) = {p[k]}, n*(t) = {n[k]}"
        return keep, Status.NON_FINITE, (
            f"NON_FINITE at t = {t:.4f} s: the first quantity that is not finite is the "
            f"reference {reference.name!r}: {what}; {kept}. Try: {REFERENCE_ADVICE}."
        ), t  # fmt: skip
    return keep, Status.ILL_POSED, (
        f"ILL_POSED at t = {t:.4f} s: the reference {reference.name!r} left its domain: n*(t) "
        f"must be a unit vector, got |n*| = {np.linalg.norm(n[k]):.10g} (construction checks "
        f"it only at its check_times); {kept}. Try: normalise n*(t) in the reference's "
        "direction function."
    ), t  # fmt: skip


def assemble(
    run: Integration,
    outputs: Mapping[str, Any],
    *,
    vehicle: bool,
    mode: str,
    wall0: float,
    reference: Any = None,
    d_i: tuple[float, float] | None = None,
) -> SimulationResult:
    """The result of a run, whatever engine produced it.

    Parameters
    ----------
    run : Integration
        The samples and how the run ended; ``run.applied`` (``U``, ``omega_r``, ``u``,
        ``tensions``) is what the plant applied, when it differs from ``outputs``.
    outputs : mapping of str to ndarray
        The monitored quantities at each sample, time-major: ``e_p`` (N, 3), ``cos_theta``
        (N, 1), ``V``, ``W``, ``T_cl_norm`` (N, 2), ``drift`` (N, 1); in the vehicle loop
        also ``cos_gamma``, ``n_dot_r`` (N, 2); ``U``, ``omega_r``, ``u``, ``tensions`` when
        ``run.applied`` is None; ``ref_p``, ``ref_n`` (N, 3) to check the reference at every
        sample (with ``reference``).
    vehicle : bool
        The vehicle loop (``zbar``) or the fully actuated one (``z``).
    mode : str
        The controller's mode.
    wall0 : float
        ``time.perf_counter()`` when the run started.
    reference : PoseReference, optional
        The reference the outputs ``ref_p``, ``ref_n`` come from.
    d_i : tuple of 2 floats, optional
        The plant's ``d1, d2``, m (for :attr:`SimulationResult.n_i`).
    """
    ts, states, applied = run.t, run.states, run.applied
    status, message, t_event = run.status, run.message, run.t_event
    edge = None
    if reference is not None and "ref_p" in outputs:
        edge = reference_edge(reference, ts, outputs, t_event)
    if edge is not None:
        keep, status, message, t_event = edge
        ts, states = ts[:keep], states[:keep]
        outputs = {k: v[:keep] for k, v in outputs.items()}
        applied = None if applied is None else {k: v[:keep] for k, v in applied.items()}
    src = applied if applied is not None else outputs
    return SimulationResult(
        t=ts,
        state=states,
        U=src["U"] if vehicle else None,
        omega_r=src["omega_r"].reshape(-1, 2, 3) if vehicle else None,
        u=src["u"],
        tensions=src["tensions"],
        e_p=outputs["e_p"],
        theta=np.arccos(np.clip(outputs["cos_theta"][:, 0], -1.0, 1.0)),
        gamma=np.arccos(np.clip(outputs["cos_gamma"], -1.0, 1.0)) if vehicle else None,
        V=outputs["V"],
        W=outputs["W"],
        T_cl_norm=outputs["T_cl_norm"],
        n_dot_r=outputs["n_dot_r"] if vehicle else None,
        constraint_drift=outputs["drift"][:, 0],
        status=status,
        message=message,
        t_event=t_event,
        wall_time_s=time.perf_counter() - wall0,
        mode=mode,
        stats=run.stats,
        d_i=d_i,
    )


def assemble_rigid(
    run: Integration,
    outputs: Mapping[str, Any],
    *,
    wall0: float,
    reference: Any,
    d_i: tuple[float, float],
    rigid_state: NDArray[np.float64],
    torques: NDArray[np.float64],
    rotation_drift: NDArray[np.float64],
    rotor_speeds: NDArray[np.float64] | None = None,
) -> SimulationResult:
    """:func:`assemble` for a run of rigid vehicles (``run.states`` their ``zbar``), with the
    48-state, the torques (N, 2, 3), the rotations' drift and the rotor speeds (N, 2, 4) of
    the samples kept; ``wall_time_s`` measured last."""
    result = assemble(
        run, outputs, vehicle=True, mode="exact", wall0=wall0, reference=reference, d_i=d_i
    )
    keep = len(result.t)
    result.rigid_state = rigid_state[:keep]
    result.torques = torques[:keep]
    result.rotation_drift = rotation_drift[:keep]
    if rotor_speeds is not None:
        result.rotor_speeds = rotor_speeds[:keep]
    result.wall_time_s = time.perf_counter() - wall0
    return result
