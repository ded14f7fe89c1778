"""What the runs of a sweep start from: the base scenario, and its perturbation by a run's axes.

The structure axes change the gains, the parameters or the plant (:func:`structure`); the state
axes move the initial state (:func:`initial_state`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config import Setup, load_scenario, parse_scenario
from ..config.toml import loads
from ..params import Gains, SystemParams
from ..reference import PoseReference
from ..state import ZBAR, X, thrust_directions
from ..transforms import admissible_state, to_cascade
from .axes import Axis
from .errors import fail

__all__ = ["load_base", "structure", "initial_state"]


def load_base(
    scenario: str, overrides: Sequence[str], scenario_text: str | None, source: str
) -> Setup:
    """The base scenario, through :func:`tetherbar.config.load_scenario`, built.

    A worker on another machine cannot read the scenario's path: the file's text travels with
    the sweep (``scenario_text``) and is parsed from memory (nothing is written to disk).
    """
    try:
        if scenario_text is not None and not Path(scenario).is_file():
            name = Path(scenario).name
            doc = loads(scenario_text, name)
            sc = parse_scenario(doc, list(overrides), source=name, name=Path(name).stem)
        else:
            sc = load_scenario(scenario, list(overrides))
    except (OSError, ValueError) as exc:
        raise fail(source, f"[sweep] scenario {scenario!r}: {exc}") from exc
    return sc.setup()


def structure(
    base: Setup, axes: Sequence[Axis], inputs: Mapping[str, float]
) -> tuple[SystemParams, Gains, SystemParams]:
    """``(params, gains, plant)`` of one run: the base scenario's, changed by its structure axes.

    ``params.*`` axes set the parameters of the controller and of the plant, ``plant.*`` axes
    those of the plant only.
    """
    changes: dict[str, dict[str, float]] = {"gains": {}, "params": {}, "plant": {}}
    for a in axes:
        if a.group != "state":
            changes[a.group][a.field] = float(inputs[a.name])
    gains = base.gains.replace(**changes["gains"]) if changes["gains"] else base.gains
    params = base.params.replace(**changes["params"]) if changes["params"] else base.params
    plant = params.replace(**changes["plant"]) if changes["plant"] else params
    return params, gains, plant


def _rotate(v: NDArray[np.float64], axis: Sequence[float], angle: float) -> NDArray[np.float64]:
    """Rodrigues' rotation of ``v`` about the unit ``axis`` by ``angle`` (rad)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(v * c + np.cross(a, v) * s + a * (a @ v) * (1.0 - c), dtype=float)


def initial_state(
    base_params: SystemParams,
    zbar0: NDArray[np.float64],
    reference: PoseReference,
    plant: SystemParams,
    initial: Mapping[str, Any],
    inputs: Mapping[str, float],
) -> NDArray[np.float64]:
    """The initial ``zbar`` of one run: the scenario's state moved along the state axes.

    Parameters
    ----------
    base_params : SystemParams
        Parameters ``zbar0`` is admissible for (its cable directions and rates are read with
        them).
    zbar0 : ndarray, shape (30,)
        The base scenario's initial state.
    reference : PoseReference
    plant : SystemParams
        Parameters of the plant of this run: the result is admissible for them.
    initial : mapping
        The ``[initial]`` table (see the module docstring).
    inputs : mapping
        The run's axis values (only the state axes are read).

    Returns
    -------
    ndarray, shape (30,)

    Notes
    -----
    With ``relative_to = "reference"`` the bar starts at ``p*(0) + offset`` with direction
    ``R(attitude_axis, attitude_error) n*(0)``: a zero offset and error put the bar on its
    reference. With ``"scenario"`` the same moves apply to the scenario's ``p(0), n(0)``. Cable
    directions are the scenario's turned by the cable angles about ``cable_axis``; their
    angular velocities are the scenario's plus the rates about ``cable_rate_axis``. The state
    is rebuilt by ``g3^{-1}`` (:func:`tetherbar.transforms.admissible_state`), so it is on the
    manifold.
    """
    x = np.asarray(to_cascade(base_params, zbar0[ZBAR.z]), dtype=float)
    p, v, n, omega = x[X.p], x[X.v], x[X.n], x[X.omega]
    ns = [x[X.n1], x[X.n2]]
    ws = [x[X.omega1], x[X.omega2]]
    r = thrust_directions(zbar0)
    if initial["relative_to"] == "reference" or initial["velocity"] == "reference":
        ref = reference.evaluate(0.0, order=1)
        if initial["relative_to"] == "reference":
            p, n = ref["p"][0], ref["n"][0]
        if initial["velocity"] == "reference":
            v, omega = ref["p"][1], np.cross(ref["n"][0], ref["n"][1])
    get = inputs.get
    direction = np.asarray(initial["position_direction"], dtype=float)
    offset = get("position_offset_m", 0.0) * direction / np.linalg.norm(direction)
    offset = offset + [get(f"position_offset_{c}_m", 0.0) for c in "xyz"]
    p = p + offset
    n = _rotate(n, initial["attitude_axis"], math.radians(get("attitude_error_deg", 0.0)))
    both_angle, both_rate = get("cable_angle_deg", 0.0), get("cable_rate_rad_s", 0.0)
    rate_axis = np.asarray(initial["cable_rate_axis"], dtype=float)
    rate_axis = rate_axis / np.linalg.norm(rate_axis)
    for i in range(2):
        angle = get(f"cable{i + 1}_angle_deg", 0.0) + both_angle
        ns[i] = _rotate(ns[i], initial["cable_axis"], math.radians(angle))
        ws[i] = ws[i] + (get(f"cable{i + 1}_rate_rad_s", 0.0) + both_rate) * rate_axis
    if initial["thrust"] == "cable":
        r = np.stack(ns)
    return admissible_state(plant, p, n, ns[0], ns[1], v, omega, ws[0], ws[1], r=r)
