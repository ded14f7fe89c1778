"""``tetherbar export-c SCENARIO --out DIR``: the scenario's controller as self-contained C.

Writes what :func:`tetherbar.export.export_c` writes (``NAME.h``, ``NAME.c``,
``NAME_casadi.c``, ``NAME_casadi.h``, ``README.txt``) for the exact-mode controller of the
scenario: its parameters, gains and reference. Export is exact mode only: a scenario in paper
mode (the authors' finite differences, a reproduction device) is exported with the exact law on
the same parameters, gains and reference, and the command says so.

``SCENARIO`` is a scenario file or a preset, read by :func:`tetherbar.config.load_scenario`.

``--torque`` exports step 5's torque-level law instead (theory §9,
``NAME_torque_command(t, x[48], U, tau, margins)``): a :class:`~tetherbar.TorqueController` on
the scenario's parameters, gains and reference, with the default vehicles scaled to its
masses (:meth:`VehicleParams.for_system`), the scenario's step-5 gains (``gains.k_w`` and the
others) and zero desired headings. A scenario that carries vehicles (a ``vehicles`` attribute of the
loaded scenario) is exported at that level without the flag, with its vehicles.

Writing into an existing ``DIR`` replaces these files (the same names for the same ``--name``);
other files are left alone.

Exit status: 0 on success, 2 on bad usage (unknown scenario, bad name, unwritable directory),
3 on a bug.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ...config import load_scenario
from ...control import Controller
from ...control.torque import TorqueController
from ...export import export_c
from ...rigid import VehicleParams
from ..exits import UsageError, output_dir, shorten, show_path
from ._shared import Command, add_out_dir, add_scenario_arguments

__all__ = ["COMMAND", "arguments", "run"]


COMMAND = Command(
    name="export-c",
    help="write the scenario's exact-mode controller as self-contained C",
    description="Generate C99 (CasADi code generation, no dependency beyond libm) for the "
    "exact-mode controller of SCENARIO: the vehicle command (t, zbar) -> (U, omega_r, "
    "margins) and the fully actuated law ucl(t, z), with a documented header and a README "
    "on how to compile. Parameters, gains and the reference are baked in. Export is exact "
    "mode only.",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar export-c``."""
    add_scenario_arguments(p)
    add_out_dir(p, "out/export-c")
    p.add_argument(
        "--name",
        default="tetherbar_controller",
        help="prefix of the files and C symbols (default: tetherbar_controller)",
    )
    p.add_argument(
        "--torque",
        action="store_true",
        help="export step 5's torque-level law for rigid vehicles (t, x[48]) -> (U, tau, "
        "margins), with the default vehicles and rate gains",
    )


def run(args: argparse.Namespace) -> int:
    """Export the controller of ``args.scenario`` to ``args.out``."""
    controller = controller_for(args.scenario, args.overrides, torque=args.torque)
    out = output_dir(args.out)
    try:
        files = export_c(controller, out, name=args.name)
    except ValueError as exc:
        raise UsageError(f"--name {shorten(args.name)}: {exc}") from exc
    except OSError as exc:
        raise UsageError(
            f"--out {show_path(args.out)}: cannot write ({exc.strerror or exc})"
        ) from exc
    for path in files:
        print(path)
    return 0


def controller_for(
    scenario: str, overrides: Sequence[str] = (), *, torque: bool = False
) -> Controller | TorqueController:
    """The exact-mode controller of a scenario file or preset, with ``key=value`` overrides:
    step 4's, or step 5's (:class:`TorqueController`) with ``torque`` or when the scenario
    carries vehicles."""
    try:
        s = load_scenario(scenario, list(overrides))
    except (ValueError, LookupError, OSError) as exc:
        raise UsageError(str(exc)) from exc
    if s.mode != "exact":
        print(
            f"tetherbar export-c: {scenario!r} runs in {s.mode} mode; exporting the exact-mode law "
            "on its parameters, gains and reference (export is exact mode only)",
            file=sys.stderr,
        )
    rate_loop = s.vehicles is not None and s.vehicles.get("law") == "rate-loop"
    if rate_loop and not torque:
        print(
            f"tetherbar export-c: {scenario!r} flies step 4 behind a body-rate loop "
            "(vehicles.law = 'rate-loop'); exporting step 4, the part that runs beside the flight "
            "controller's own rate loop (--torque exports step 5 for these vehicles instead)",
            file=sys.stderr,
        )
    elif torque or s.rigid:
        try:
            if s.rigid and not rate_loop:
                law = s.controller(compiled=False)  # the table's inertias, gains and headings
                assert isinstance(law, TorqueController)
                return law
            vehicles = s.vehicle_params() if s.rigid else VehicleParams.for_system(s.params)
            return TorqueController(s.params, vehicles, s.gains, s.build_reference())
        except ValueError as exc:
            raise UsageError(f"{scenario}: {exc}") from exc
    return Controller(s.params, s.gains, s.build_reference(), mode="exact", throttle=s.throttle)
