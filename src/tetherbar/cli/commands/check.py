"""``tetherbar check SCENARIO|PRESET [--set KEY=VALUE ...]``: the well-posedness table.

Prints both bookkeepings of the well-posedness condition (theory §7, companion eq. 32) for the
scenario's parameters, gains and reference over ``[0, duration]``: the authors' slack and the
rigorous one (``g`` minus the bound on the desired accelerations; positive is the margin left).

Exit status: 0 when ``tetherbar simulate`` would accept the scenario (the authors' slack is not
negative; a negative rigorous slack is reported as a warning: the desired cable forces may
vanish, every run monitors them), 2 when it would refuse it or the scenario is invalid.
"""

from __future__ import annotations

import argparse

from ..exits import EXIT_OK, EXIT_USAGE
from ._shared import Command, add_scenario_arguments, load

__all__ = ["COMMAND", "arguments", "run"]


COMMAND = Command(
    name="check",
    help="check gains and reference against the well-posedness condition (both slacks)",
    description="Print the well-posedness table of a scenario (theory §7, eq. 32): the "
    "authors' bookkeeping and the rigorous one, and the slack each leaves to gravity.",
    epilog="Exit status: 0 the scenario is accepted (a negative rigorous slack is a "
    "warning), 2 the gains violate the condition badly (the authors' slack is negative) "
    "or the scenario is invalid.",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar check``."""
    add_scenario_arguments(p)


def run(args: argparse.Namespace) -> int:
    """The ``check`` command."""
    scenario = load(args, check_well_posedness=False)
    wp = scenario.well_posedness()
    p = scenario.params
    lever = p.J / (p.m * min(abs(p.d1), abs(p.d2)))
    print(
        f"{scenario.name}: well-posedness (theory §7, eq. 32) over [0, {wp.horizon_s:g}] s, "
        f"{scenario.reference['kind']} reference\n"
        f"  g > abar + J/(m min|d_i|) (taubar + |k|),  J/(m min|d_i|) = {lever:.4g} m, "
        f"|k| = {abs(scenario.gains.k):.4g} 1/s^2, sup|p*''| = {wp.sup_p_ref_ddot:.4g} m/s^2\n"
    )
    print(wp.table())
    print()
    if wp.authors_slack < 0.0:
        try:
            load(args)
        except Exception as exc:  # noqa: BLE001 - the loader's message says what to change
            print(f"REFUSED: {exc}")
        return EXIT_USAGE
    if wp.rigorous_slack <= 0.0:
        print(
            f"WARNING: the rigorous slack is {wp.rigorous_slack:.3g} m/s^2: the desired cable "
            "forces may vanish (the authors' bookkeeping still leaves "
            f"{wp.authors_slack:.3g} m/s^2); runs monitor min |T_icl| and stop with ILL_POSED"
        )
    else:
        print(
            f"OK: both slacks are positive (authors' {wp.authors_slack:.3g} m/s^2, rigorous "
            f"{wp.rigorous_slack:.3g} m/s^2)"
        )
    return EXIT_OK
