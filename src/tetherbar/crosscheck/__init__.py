"""Independent physics cross-checks of tetherbar's model and closed loop: the system as a
MuJoCo model (optional extra ``tetherbar[mujoco]``; MuJoCo is imported only when a model is
built).

One concept per module:

- :mod:`~tetherbar.crosscheck.mjcf`: the MuJoCo model (MJCF) built from ``SystemParams``, in
  its rigid and slack variants, and the inertias tetherbar's model does not have;
- :mod:`~tetherbar.crosscheck.convert`: tetherbar's ``z`` and MuJoCo's ``qpos, qvel``;
- :mod:`~tetherbar.crosscheck.plant`: :class:`MujocoPlant`, the model and its data with
  tetherbar's state conventions (state, forces, tensions, steps);
- :mod:`~tetherbar.crosscheck.slack`: when a cable was slack;
- :mod:`~tetherbar.crosscheck.open_loop`: a prescribed force history on MuJoCo, and its
  agreement with tetherbar's model;
- :mod:`~tetherbar.crosscheck.closed_loop`: tetherbar's controller flying MuJoCo, as a plant
  of :func:`tetherbar.simulate` (``plant=MujocoOptions(...)``) or through :func:`fly_mujoco`;
- :mod:`~tetherbar.crosscheck.rigid_mjcf`, :mod:`~tetherbar.crosscheck.rigid_plant`,
  :mod:`~tetherbar.crosscheck.rigid_loop`: the vehicles as rigid bodies (theory §9), their
  open-loop agreement with the rigid model, and step 5 flying them (:func:`fly_rigid_mujoco`).
"""

from .closed_loop import MujocoClosedLoop, MujocoOptions, fly_mujoco
from .mjcf import DEFAULT_DT, model_xml
from .open_loop import (
    OpenLoopAgreement,
    OpenLoopRun,
    open_loop_agreement,
    perturbed_hover_forces,
    run_open_loop,
)
from .plant import MujocoPlant
from .rigid_loop import MujocoRigidOptions, fly_rigid_mujoco  # rigid vehicles (step 5)
from .rotorpy_plant import RotorpyOptions, fly_rotorpy  # RotorPy's quadrotors (optional extra)
from .slack import SlackInterval

__all__ = [
    "DEFAULT_DT",
    "MujocoClosedLoop",
    "MujocoOptions",
    "MujocoPlant",
    "MujocoRigidOptions",
    "OpenLoopAgreement",
    "OpenLoopRun",
    "RotorpyOptions",
    "SlackInterval",
    "fly_mujoco",
    "fly_rigid_mujoco",
    "fly_rotorpy",
    "model_xml",
    "open_loop_agreement",
    "perturbed_hover_forces",
    "run_open_loop",
]
