"""The four-step backstepping controller (theory §4-§8) and step 5 for rigid vehicles (§9)."""

from .controller import Controller, WellPosednessWarning
from .errors import ControlDomainError, IllPosedError, NonFiniteError, ThrottleUndefinedError
from .graphs import ControllerGraphs
from .rate_loop import RateLoopController
from .torque import TorqueController, TorqueGraphs
from .wellposedness import WellPosedness, well_posedness

__all__ = [
    "Controller",
    "ControllerGraphs",
    "ControlDomainError",
    "IllPosedError",
    "NonFiniteError",
    "RateLoopController",
    "ThrottleUndefinedError",
    "TorqueController",
    "TorqueGraphs",
    "WellPosedness",
    "WellPosednessWarning",
    "well_posedness",
]
