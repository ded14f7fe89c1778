"""tetherbar: a rigid bar carried by two quadrotors on cables.

The model of the system (:mod:`tetherbar.model`), its cascade transformations
(:mod:`tetherbar.transforms`), the pose-tracking controller of Pereira and Dimarogonas
(:class:`tetherbar.Controller`) and its closed-loop simulation (:func:`tetherbar.simulate`).
"""

from . import config, model, paper, reference, results, state, transforms
from .control import (
    ControlDomainError,
    Controller,
    IllPosedError,
    NonFiniteError,
    ThrottleUndefinedError,
    TorqueController,
)
from .params import Gains, SystemParams
from .rigid import VehicleParams
from .sim import (
    PlantOptions,
    SimulationResult,
    Status,
    simulate,
    simulate_fully_actuated,
    simulate_many,
)

__all__ = [
    "ControlDomainError",
    "Controller",
    "Gains",
    "IllPosedError",
    "NonFiniteError",
    "PlantOptions",
    "SimulationResult",
    "Status",
    "SystemParams",
    "ThrottleUndefinedError",
    "TorqueController",
    "VehicleParams",
    "config",
    "model",
    "paper",
    "reference",
    "results",
    "simulate",
    "simulate_fully_actuated",
    "simulate_many",
    "state",
    "transforms",
]
__version__ = "0.1.0"
