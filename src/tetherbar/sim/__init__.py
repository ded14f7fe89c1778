"""Closed-loop simulation: one entry point, the plants, the solvers, the domain's margins, the
result and its status.

Modules: :mod:`~tetherbar.sim.simulate` (:func:`simulate`, the ideal and realistic plants),
:mod:`~tetherbar.sim.batch` (:func:`simulate_many`: many runs per call),
:mod:`~tetherbar.sim.protocol` (what a controller and a plant must offer),
:mod:`~tetherbar.sim.solvers` (adaptive, Euler, zero-order hold),
:mod:`~tetherbar.sim.margins` (the table of the domain's edges),
:mod:`~tetherbar.sim.events` (how a run stops and what it says),
:mod:`~tetherbar.sim.result` (:class:`SimulationResult`, :class:`Status`, ``assemble``),
:mod:`~tetherbar.sim.metrics` (the numbers of a run's summary),
:mod:`~tetherbar.sim.loops` (closed loops as CasADi functions),
:mod:`~tetherbar.sim.plant` (plant options), :mod:`~tetherbar.sim.hybrid` (slack cables),
:mod:`~tetherbar.sim.generic` (any controller, through its Python method),
:mod:`~tetherbar.sim.rigid` (rigid vehicles flown by a :class:`tetherbar.TorqueController`),
:mod:`~tetherbar.sim.rotors` (the rotor-level plant: X quadrotors, motor lag, allocation).
"""

from .batch import BatchResult, simulate_many
from .plant import Noise, PlantOptions, Wind, mismatched
from .protocol import VehicleController
from .result import SimulationResult, Status
from .rotors import RotorOptions, Rotors
from .simulate import PAPER_DT, simulate, simulate_fully_actuated

__all__ = [
    "BatchResult",
    "PAPER_DT",
    "Noise",
    "PlantOptions",
    "RotorOptions",
    "Rotors",
    "SimulationResult",
    "Status",
    "VehicleController",
    "Wind",
    "mismatched",
    "simulate",
    "simulate_fully_actuated",
    "simulate_many",
]
