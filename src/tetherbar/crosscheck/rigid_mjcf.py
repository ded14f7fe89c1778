"""The system with rigid vehicles (theory §9.1) as a MuJoCo model, and its state conversions.

The model (:func:`rigid_model_xml`) is the rigid-cable variant of
:func:`tetherbar.crosscheck.model_xml` with each vehicle a rigid body of mass ``m_i`` and
inertia ``J_i`` (:class:`tetherbar.VehicleParams`) that turns freely:

- the bar on a free joint; at each attachment point ``p + d_i n`` a ball joint carrying the
  cable body ``cable{i}``, the cable exactly rigid (theory §2), as in the point-mass model;
- at the cable's end, ``l_i`` along it, the vehicle body ``vehicle{i}`` on its own ball joint
  ``vehicle{i}`` at its centre of mass: the vehicle's position is the cable's end, its
  orientation its own, three rotational degrees of freedom on top of the translational ones
  the cable leaves it. With the cables rigid, that is a free body tied by a rigid cable. A
  vehicle on a MuJoCo free joint would need the cable as an equality constraint, which MuJoCo
  solves softly (``solref``): its stretch would swamp the 1e-8 m this cross-check resolves.
- the inputs are four motors per vehicle on the site ``vehicle{i}`` (the body frame at the
  centre of mass): ``thrust{i}`` along the body ``z`` axis (``U_i``, N) and ``roll{i}``,
  ``pitch{i}``, ``yaw{i}`` about the body ``x``, ``y``, ``z`` axes (``tau_i``, N m). MuJoCo
  evaluates an actuator's wrench at every stage of its RK4 step in the body's current frame,
  as tetherbar's model applies ``U_i R_i e3`` and ``tau_i``; a wrench in ``xfrc_applied`` is a
  world-frame force held over the step while the body turns (first order in the step).

With ``rotors`` (:func:`rotor_sites`), each vehicle is driven by its four rotors instead: a
motor per rotor at its site on the arm, along the body ``z`` axis, with its drag torque about
it (gear ``(0, 0, 1, 0, 0, s_j k_m / k_f)``), so that MuJoCo turns the rotor thrusts into body
torques by their lever arms, independently of the rotor plant's allocation matrix.

The ``"slack"`` variant keeps the vehicles' bodies and motors, but each vehicle is a free
body (a MuJoCo free joint) tied to its attachment point by a tendon limited to ``[0, l_i]``,
with the stiffness of :func:`tetherbar.crosscheck.model_xml`'s slack variant: a cable pulls
only while taut (stretched by about 1e-8 m) and goes slack when the vehicle moves toward the
bar.

**Inertias tetherbar's model does not have.** The bar's spin inertia is that of
:data:`~tetherbar.crosscheck.mjcf.BAR_AXIAL_INERTIA_FRACTION`, as in the point-mass model. A
cable body now carries the small sphere inertia :data:`CABLE_INERTIA_FRACTION` ``m_i l_i^2``
about its attachment point (and the mass :data:`CABLE_MASS_FRACTION` ``m_i`` there, MuJoCo
wants both positive): without it the cable's spin about its own axis, against the opposite
turn of the vehicle's ball joint, would have no inertia at all and the mass matrix would be
singular. No torque acts about a cable's axis (two ball joints), so the spin starts and stays
zero and plays no part; the inertia adds to the cable pendulum's by that fraction.

The conversions (:func:`vehicle_joint`): the vehicle's ball joint holds its rotation relative
to the cable, ``R_cable^T R_i``, and its angular velocity relative to the cable, in the
vehicle's frame: ``Omega_i - R_i^T omega_cable``; a free joint (slack variant) holds ``R_i``
itself and ``Omega_i``. MuJoCo's free and ball joints take angular velocities in the child's
(body) frame, tetherbar's convention for ``Omega_i`` (checked in
``tests/test_mujoco_rigid.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..params import SystemParams
from ..rigid import VehicleParams
from ..sim.rotors import SPINS, RotorOptions
from ..state import check_number
from .mjcf import (
    DEFAULT_DT,
    Variant,
    check_params,
    check_variant,
    model_head,
    slack_cable,
    xml_float,
)

__all__ = [
    "ACTUATORS",
    "CABLE_INERTIA_FRACTION",
    "CABLE_MASS_FRACTION",
    "check_vehicles",
    "quat_from_matrix",
    "rigid_model_xml",
    "rotor_sites",
    "vehicle_joint",
]

#: Each cable body's sphere inertia about its attachment point, as a fraction of its cable
#: pendulum's ``m_i l_i^2`` (as the point-mass model's vehicle spheres).
CABLE_INERTIA_FRACTION = 1e-12
#: Each cable body's mass, at its attachment point, as a fraction of ``m_i``.
CABLE_MASS_FRACTION = 1e-12
#: The actuators of vehicle ``i`` in MuJoCo's ``ctrl`` order, with the body-frame wrench each
#: applies per unit of control (force, torque): ``U_i`` then ``tau_i``.
ACTUATORS = (
    ("thrust", "0 0 1 0 0 0"),
    ("roll", "0 0 0 1 0 0"),
    ("pitch", "0 0 0 0 1 0"),
    ("yaw", "0 0 0 0 0 1"),
)


def check_vehicles(vehicles: object) -> VehicleParams:
    """``vehicles`` if it is a :class:`tetherbar.VehicleParams`, or raise naming it."""
    if not isinstance(vehicles, VehicleParams):
        raise TypeError(
            f"vehicles must be a tetherbar.VehicleParams, got {type(vehicles).__name__}"
        )
    return vehicles


def rigid_model_xml(
    params: SystemParams,
    vehicles: VehicleParams,
    variant: Variant = "rigid",
    *,
    dt: float = DEFAULT_DT,
    rotors: RotorOptions | None = None,
) -> str:
    """MJCF of the bar, the cables and the two rigid vehicles with thrust and torques.

    Parameters
    ----------
    params : SystemParams
    vehicles : VehicleParams
        The inertias ``J_i`` (body frame, at the centre of mass).
    variant : {"rigid", "slack"}
        ``"rigid"``: each vehicle on a ball joint at its rigid cable's end (tetherbar's model).
        ``"slack"``: each vehicle a free body (free joint) tied to its attachment point by a
        length-limited tendon, as in :func:`tetherbar.crosscheck.model_xml`'s slack variant.
    dt : float
        The step, s (RK4).
    rotors : RotorOptions, optional
        Drive each vehicle by its four rotors instead (:func:`rotor_sites`): a motor
        ``rotor{i}{j}`` per rotor, whose control is the rotor's thrust ``f_j`` (N) along the
        body ``z`` axis at the rotor's site, with its drag torque ``s_j (k_m / k_f) f_j`` about
        that axis. The rotor speeds and their lag are the closed loop's.

    Returns
    -------
    str
        The model's XML: the bodies ``bar``, ``vehicle{i}`` (and ``cable{i}``, rigid), the
        joints ``bar`` (free), ``vehicle{i}`` (ball, rigid; free, slack), ``cable{i}`` (ball,
        rigid), the tendons ``cable{i}`` (slack), the sites ``attach{i}`` and ``vehicle{i}``,
        and the motors of :data:`ACTUATORS` (``thrust1``, ``roll1``, ...).

    Examples
    --------
    >>> import tetherbar as tb
    >>> xml = rigid_model_xml(tb.SystemParams.paper(), tb.VehicleParams())
    >>> '<joint name="vehicle2" type="ball"/>' in xml, xml.count("<motor ")
    (True, 8)
    >>> '<freejoint name="vehicle1"/>' in rigid_model_xml(tb.SystemParams.paper(),
    ...                                                   tb.VehicleParams(), "slack")
    True
    """
    P = check_params(params)
    V = check_vehicles(vehicles)
    variant = check_variant(variant)
    dt = check_number("dt", dt)
    lines = model_head(P, f"tetherbar-rigid-vehicles-{variant}", dt)
    actuators, free, tendons = [], [], []
    for i, (m_i, d_i, l_i) in enumerate(((P.m1, P.d1, P.l1), (P.m2, P.d2, P.l2)), start=1):
        J = V.J_array(i - 1)
        inertia = (J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2])
        full = " ".join(xml_float(c) for c in inertia)
        vehicle = [
            f'<inertial pos="0 0 0" mass="{xml_float(m_i)}" fullinertia="{full}"/>',
            '<geom type="box" size="0.16 0.16 0.02"/>',
            f'<site name="vehicle{i}" size="0.01"/>',
        ]
        if rotors is not None:
            sites = rotor_sites(rotors, i - 1)
            vehicle += [
                f'<site name="rotor{i}{j + 1}" pos="{xml_float(x)} {xml_float(y)} 0" size="0.01"/>'
                for j, (x, y, _) in enumerate(sites)
            ]
            actuators += [
                f'    <motor name="rotor{i}{j + 1}" site="rotor{i}{j + 1}" '
                f'gear="0 0 1 0 0 {xml_float(drag)}"/>'
                for j, (_, _, drag) in enumerate(sites)
            ]
        if variant == "slack":
            free += [
                f'    <body name="vehicle{i}" pos="{xml_float(d_i)} 0 {xml_float(l_i)}">',
                f'      <freejoint name="vehicle{i}"/>',
                *(f"      {line}" for line in vehicle),
                "    </body>",
            ]
            tendons += slack_cable(i, l_i, dt)
        else:
            cable_inertia = xml_float(CABLE_INERTIA_FRACTION * m_i * l_i**2)
            lines += [
                f'      <body name="cable{i}" pos="{xml_float(d_i)} 0 0">',
                f'        <joint name="cable{i}" type="ball"/>',
                f'        <inertial pos="0 0 0" mass="{xml_float(CABLE_MASS_FRACTION * m_i)}" '
                f'diaginertia="{cable_inertia} {cable_inertia} {cable_inertia}"/>',
                f'        <geom type="capsule" fromto="0 0 0 0 0 {xml_float(l_i)}" size="0.003"/>',
                f'        <body name="vehicle{i}" pos="0 0 {xml_float(l_i)}">',
                f'          <joint name="vehicle{i}" type="ball"/>',
                *(f"          {line}" for line in vehicle),
                "        </body>",
                "      </body>",
            ]
        if rotors is None:
            actuators += [
                f'    <motor name="{name}{i}" site="vehicle{i}" gear="{gear}"/>'
                for name, gear in ACTUATORS
            ]
    lines += ["    </body>", *free, "  </worldbody>"]
    if tendons:
        lines += ["  <tendon>", *tendons, "  </tendon>"]
    lines += ["  <actuator>", *actuators, "  </actuator>", "</mujoco>"]
    return "\n".join(lines) + "\n"


def rotor_sites(rotors: RotorOptions, i: int) -> list[tuple[float, float, float]]:
    """Vehicle ``i``'s (0 or 1) rotors as ``(x_j, y_j, s_j k_m / k_f)``: the positions (m) in
    the body frame and the drag torque per newton of thrust (m), signed by the spin.

    From the geometry :mod:`tetherbar.sim.rotors` documents, not from its allocation matrix
    (which MuJoCo's forces at these sites then check): arms of length ``L`` at 45, 135, 225
    and 315 deg from the body ``x`` axis, spins :data:`tetherbar.sim.rotors.SPINS`.
    """
    assert rotors.rotors is not None
    rot = rotors.rotors[i]
    out = []
    for j, spin in enumerate(SPINS):
        angle = math.radians(45.0 + 90.0 * j)
        out.append((rot.arm_length * math.cos(angle), rot.arm_length * math.sin(angle),
                    spin * rot.k_m / rot.k_f))  # fmt: skip
    return out


def quat_from_matrix(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """The unit quaternion ``(w, x, y, z)`` of a rotation matrix, ``w >= 0``.

    Shepperd's method: the largest of the four squared components is taken from the trace or
    a diagonal entry, so no branch divides by a small number.
    """
    m = np.asarray(R, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    squares = np.array([1.0 + trace, 1.0 + 2 * m[0, 0] - trace, 1.0 + 2 * m[1, 1] - trace,
                        1.0 + 2 * m[2, 2] - trace])  # fmt: skip
    k = int(np.argmax(squares))
    s = 2.0 * np.sqrt(squares[k])  # 4 |q_k|
    if k == 0:
        q = [s / 4, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif k == 1:
        q = [(m[2, 1] - m[1, 2]) / s, s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif k == 2:
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s]
    else:
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4]
    out = np.array(q)
    out /= np.linalg.norm(out)
    return out if out[0] >= 0.0 else -out


def vehicle_joint(
    R_cable: NDArray[np.float64],
    omega_cable: NDArray[np.float64],
    R_i: NDArray[np.float64],
    Omega_i: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The vehicle's ball joint: its rotation relative to the cable (quaternion) and its
    angular velocity relative to the cable in the vehicle's frame (MuJoCo's ``qpos``,
    ``qvel`` of a ball joint).

    ``R_cable``, ``omega_cable`` are the cable body's rotation and world-frame angular
    velocity; ``R_i``, ``Omega_i`` the vehicle's rotation (body to world) and body-frame
    angular velocity.
    """
    q_rel = quat_from_matrix(R_cable.T @ R_i)
    return q_rel, Omega_i - R_i.T @ omega_cable
