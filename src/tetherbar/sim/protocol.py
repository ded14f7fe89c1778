"""What the simulator asks of a controller, and where it keeps what it builds for one.

:class:`VehicleController` is the protocol :func:`tetherbar.simulate` flies: any object with a
``vehicle_command(t, zbar) -> (U, omega_r)`` method. A :class:`tetherbar.Controller` is one;
for it the engines compose its CasADi graphs with the plant into one compiled closed loop
(:func:`graph` is the one place that reads those graphs). Any other object is flown through
its Python method (:mod:`tetherbar.sim.generic`).

The closed loops built for a controller are kept in :func:`cached`, a module-level cache
keyed weakly by the controller: they live as long as it does and nothing is written into it.
The functions of a closed loop whose numbers are an input are shared by every controller and
plant of one structure: :class:`StructureFunctions`.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar, runtime_checkable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..control.controller import Controller
from ..control.graphs import field_values, symbolic_copy
from ..control.rate_loop import RateLoopController
from ..control.torque import TorqueController
from ..symbolic.backend import compile_bound

__all__ = [
    "VehicleController",
    "Plant",
    "PlantSpec",
    "graph",
    "cached",
    "StructureFunctions",
    "check_samples",
    "check_torque_level",
    "is_symbolic",
]


@runtime_checkable
class VehicleController(Protocol):
    """A controller :func:`tetherbar.simulate` can fly.

    Required
    --------
    vehicle_command(t, zbar) -> (U, omega_r)
        ``t`` : float, s; ``zbar`` : ndarray, shape (30,), the state (``z`` and the thrust
        directions ``r1, r2``). Returns the thrusts ``U`` (2,), N, along ``r_i``, and the
        angular velocities ``omega_r`` (2, 3), rad/s, of ``r1, r2`` (the plant integrates
        ``r_i' = omega_ri x r_i``). It may raise: the run then ends with ``NON_FINITE`` or the
        status of the error (a :class:`tetherbar.control.errors.DomainError` names the edge).

    Optional
    --------
    reference : tetherbar.reference.PoseReference
        When present, the result's ``e_p`` and ``theta`` are errors against it; otherwise
        against the initial pose.
    mode : str
        Recorded in the result (default ``"custom"``).

    The result of a run with a controller other than :class:`tetherbar.Controller` has no
    Lyapunov functions (``V``, ``W`` of shape (N, 0)), no desired cable forces (``T_cl_norm``
    NaN) and ``gamma`` against the initial thrust directions; only the plant's margins (the
    tensions) and ``n_i . r_i`` are monitored.
    """

    def vehicle_command(
        self, t: float, zbar: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...


class Plant(Protocol):
    """What :func:`tetherbar.simulate` flies a controller on.

    ``fly(controller, s0, args) -> SimulationResult``: ``s0`` the checked initial state
    (``zbar``, or ``z`` for the fully actuated loop), ``args`` the checked arguments of the run
    (``t_final``, ``method``, tolerances, ``sample_dt``, ``dt``, ``max_step``, ``progress``
    and the budget). The plants: :class:`tetherbar.sim.simulate.IdealPlant` (the paper's
    model), :class:`tetherbar.sim.simulate.RealisticPlant` (with
    :class:`~tetherbar.sim.plant.PlantOptions`), :class:`tetherbar.sim.hybrid.HybridPlant`
    (slack cables), :class:`tetherbar.sim.generic.CallablePlant` (any
    :class:`VehicleController`, on the paper's model) and the plants a :class:`PlantSpec`
    builds (MuJoCo: :class:`tetherbar.crosscheck.MujocoOptions`).
    """

    def fly(self, controller: Any, s0: NDArray[np.float64], args: Any) -> Any: ...


@runtime_checkable
class PlantSpec(Protocol):
    """Options, passed as ``plant=`` to :func:`tetherbar.simulate`, that bring their own
    :class:`Plant` (e.g. :class:`tetherbar.crosscheck.MujocoOptions`, another engine).

    ``check_run(controller, method, args)`` refuses, naming it, every argument of the run it
    cannot honour (``method`` as passed, ``args`` the arguments checked by
    :func:`tetherbar.simulate`); ``initial_state(params, zbar0)`` returns the checked initial
    state; ``build(params)`` the plant that flies the run. :func:`tetherbar.simulate` calls
    them in that order, and flies only a :class:`tetherbar.Controller` on such a plant.
    """

    def check_run(self, controller: Any, method: Any, args: Any) -> None: ...

    def initial_state(self, params: Any, zbar0: Any) -> NDArray[np.float64]: ...

    def build(self, params: Any) -> Plant: ...


def check_samples(t_final: float, sample_dt: float) -> None:
    """Refuse, for a :class:`PlantSpec`'s ``check_run``, a run of ``t_final / sample_dt``
    samples over :data:`tetherbar.sim.events.MAX_SAMPLES`."""
    from .events import MAX_SAMPLES  # events imports this module

    count = t_final / sample_dt + 1
    if not count <= MAX_SAMPLES:
        raise ValueError(
            f"t_final / sample_dt = {t_final:g} s / {sample_dt:g} s gives "
            f"{count:.4g} samples, more than the limit of {MAX_SAMPLES:,}: sample less "
            "often or shorten t_final"
        )


def check_torque_level(spec: str, controller: Any, error: type[Exception]) -> None:
    """Refuse, raising ``error`` naming the plant ``spec``, a controller that does not command
    body torques (a :class:`tetherbar.TorqueController` or a
    :class:`tetherbar.control.RateLoopController`): the check of the rigid plants on rotors
    (:class:`tetherbar.sim.RotorOptions` raises ValueError, RotorPy's TypeError)."""
    if not isinstance(controller, TorqueController | RateLoopController):
        raise error(
            f"plant = {spec}(...) needs a tetherbar.TorqueController or a "
            "tetherbar.control.RateLoopController (body torques), got a controller of type "
            f"{type(controller).__name__}"
        )


def is_symbolic(controller: Any) -> bool:
    """True when the engines can compose ``controller``'s CasADi graphs with the plant."""
    return isinstance(controller, Controller)


def graph(controller: Controller, name: str) -> ca.Function:
    """The controller's CasADi graph ``name`` (``"vehicle"``, ``"diagnostics"``,
    ``"lyapunov"``, ``"step1"``, ``"ucl"``, ``"ucl_checked"``)."""
    fn: ca.Function = getattr(controller.graphs, name)
    return fn


_CACHE: weakref.WeakKeyDictionary[Any, dict[Any, Any]] = weakref.WeakKeyDictionary()


T = TypeVar("T")


def cached(controller: Any, kind: str, key: Any, build: Callable[[], T]) -> T:
    """What ``build()`` makes for ``controller`` (``kind``: ``"loops"``, ``"plants"``,
    ``"hybrid"``, ``"rigid"``; ``key``: the plant's parameters and options), built once and kept
    as long as the controller lives."""
    per = _CACHE.setdefault(controller, {}).setdefault(kind, {})
    if key not in per:
        per[key] = build()
    value: T = per[key]
    return value


#: The functions of each structure built in this process (:meth:`StructureFunctions.shared`).
_BY_STRUCTURE: dict[Hashable, dict[str, ca.Function]] = {}
_BY_STRUCTURE_LOCK = threading.Lock()


@dataclass(frozen=True)
class StructureFunctions:
    """A closed loop's (or a plant's) functions whose last input ``p`` holds the numbers of a
    controller and plant, shared by every controller and plant of one ``structure``;
    ``values`` is ``p`` for this pair."""

    functions: dict[str, ca.Function]
    values: NDArray[np.float64]
    structure: Hashable

    @classmethod
    def shared(
        cls, structure: Hashable, build: Callable[[], dict[str, ca.Function]], values: Any
    ) -> StructureFunctions:
        """The functions of ``structure``, built by ``build()`` once per process, with these
        ``values``."""
        with _BY_STRUCTURE_LOCK:
            functions = _BY_STRUCTURE.get(structure)
            if functions is None:
                functions = _BY_STRUCTURE[structure] = build()
        return cls(functions, np.asarray(values, dtype=float), structure)

    @classmethod
    def of_controller(
        cls,
        controller: Controller,
        plant: Any,
        kind: Hashable,
        build: Callable[[Any, Any, list[Any]], dict[str, ca.Function]],
    ) -> StructureFunctions | None:
        """The functions ``build(par, sym_plant, [p])`` of ``controller`` (its
        :meth:`~tetherbar.Controller.parametric` form ``par``) on the plant parameters
        ``plant`` (their symbolic copy ``sym_plant``), ``p`` the controller's numbers then
        the plant's, shared by the structure ``(kind, par.structure)``; None when the
        controller has no parametric form (a custom reference, ``fold_numbers``)."""
        par = controller.parametric()
        if par is None:
            return None

        def make() -> dict[str, ca.Function]:
            sym_plant, plant_syms, _, _ = symbolic_copy(plant, "plant")
            return build(par, sym_plant, [ca.vertcat(par.numbers.symbols, *plant_syms)])

        values = np.concatenate([par.values, field_values(plant)])
        return cls.shared((kind, par.structure), make, values)

    @property
    def rhs(self) -> ca.Function:
        return self.functions["rhs"]

    @property
    def monitor(self) -> ca.Function:
        return self.functions["monitor"]

    def bound(self, name: str) -> ca.Function:
        """The function ``name`` compiled once per structure and process, bound to ``values``
        (:func:`tetherbar.symbolic.backend.compile_bound`)."""
        function = self.functions[name]
        return compile_bound((self.structure, name), lambda: function, self.values)
