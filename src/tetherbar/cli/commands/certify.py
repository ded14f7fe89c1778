"""``tetherbar certify SCENARIO|PRESET --out DIR``: the taut-cable certificate of a scenario.

Computes the sublevel-set certificate of the scenario's controller in exact mode
(:func:`tetherbar.analysis.certificate.certify`, docs/certificate.md), prints the level of
each boundary and where it is reached, ``V4`` at the scenario's initial state and whether that
state is certified, and if it is not, when the simulated run enters the certified set. Writes
``DIR/certificate.json``.

Exit status: 0 whether the initial state is certified or not (the output says which), 2 on bad
input.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ...analysis.certificate import Certificate, certify
from ...analysis.sharper import DEFAULT_GAMMA, WeightedCertificate, certify_weighted
from ...control import Controller
from ...state import bar_angular_velocity, bar_velocity, show_path
from ..exits import EXIT_OK, UsageError
from ._shared import Command, add_out_dir, add_scenario_arguments, jsonable, load, number

__all__ = ["COMMAND", "arguments", "run", "describe_minimum", "describe_shares"]

COMMAND = Command(
    name="certify",
    help="certify taut cables: the Lyapunov sublevel set no run leaves the domain from",
    description="Compute the levels below which V4 (theory §5.5) certifies that the cables "
    "stay taut and the law defined for all time (docs/certificate.md): the slack level "
    "analytically, the throttle and force levels by multi-start IPOPT (numerical upper "
    "estimates of the infima). Prints V4 at the scenario's initial state and, if it is not "
    "certified, when its run enters the certified set.",
    epilog="Exit status: 0 whether the initial state is certified or not (the output says "
    "which), 2 bad input.",
)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar certify``."""
    add_scenario_arguments(p)
    add_out_dir(p, "certificate")
    p.add_argument("--starts", type=number(1, 10000, integer=True), default=8, metavar="N",
                   help="IPOPT starts per boundary problem (default 8)")  # fmt: skip
    p.add_argument("--seed", type=number(0, 2**32 - 1, integer=True), default=0, metavar="N",
                   help="seed of the starts (default 0)")  # fmt: skip
    p.add_argument("--max-iter", type=number(1, 100000, integer=True), default=3000,
                   metavar="N", help="IPOPT's iteration limit per start (default 3000; a start "
                   "that reaches it is dropped: 600 finds the same minima for the paper's "
                   "system, in two thirds of the time)")  # fmt: skip
    p.add_argument("--sharper", action="store_true",
                   help="also compute the sharper certificate of the weighted function "
                   "(alpha-1) V1 + (1-gamma) V2 + gamma V4 (docs/certificate.md; about as long "
                   "again)")  # fmt: skip
    p.add_argument("--gamma", type=number(0.0, 1.0, lo_open=True), default=DEFAULT_GAMMA,
                   metavar="G",
                   help=f"with --sharper: the weight gamma in (0, 1] of the cable-rate and "
                   f"thrust terms (default {DEFAULT_GAMMA:g})")  # fmt: skip


def describe_shares(cert: Certificate, boundary: str) -> str:
    """The share of each term of the certificate's function (``V4``, or the weighted ``V`` of
    :mod:`tetherbar.analysis.sharper`) at the best minimum of ``boundary``, in words."""
    best = cert.best(boundary)
    if best is None:
        return ""
    parts = ", ".join(f"{k} {100 * v:.3g} %" for k, v in best.shares.items())
    return f"terms there: {parts}"


def describe_minimum(cert: Certificate, boundary: str) -> str:
    """The best minimum of ``boundary`` in words."""
    best = next((m for m in cert.minima if m.boundary == boundary), None)
    if best is None:
        return "no local minimum found (the level is infinite: raise --starts)"
    zb = best.zbar
    name = "V" if isinstance(cert, WeightedCertificate) else "V4"
    turn = float(np.linalg.norm(bar_angular_velocity(zb)))
    speed = float(np.linalg.norm(bar_velocity(zb)))
    i = next(c for c in best.kind if c.isdigit())
    what = {
        "n": f"vehicle {i}'s thrust becomes perpendicular to its cable",
        "T": f"the desired force of cable {i} vanishes",
        "u": f"the desired force of vehicle {i} vanishes",
    }[best.kind[0]]
    return (
        f"{what} while the bar turns at {turn:.3g} rad/s and moves at {speed:.3g} m/s "
        f"(t = {best.t:.3g} s); the {best.dominant} term of {name} dominates "
        f"({best.terms[best.dominant]:.4g} of {best.value:.4g})"
    )


def run(args: argparse.Namespace) -> int:
    """The ``certify`` command."""
    if not args.out:
        raise UsageError("--out must be a directory path, got ''")
    scenario = load(args)
    ctrl = scenario.controller()
    if not isinstance(ctrl, Controller):
        raise UsageError(
            "certify checks step 4's law: a scenario with a [vehicles] table (rigid vehicles) "
            "has none; remove the [vehicles] and [rotors] tables"
        )
    if ctrl.mode != "exact":
        raise UsageError(
            f"mode must be 'exact' for a certificate (dV4/dt = W4 holds only there), got "
            f"{ctrl.mode!r}: use --set mode='\"exact\"'"
        )
    horizon = float(scenario.duration)
    started = time.perf_counter()
    try:
        cert = certify(ctrl, seed=args.seed, horizon=horizon, starts=args.starts,
                       max_iter=args.max_iter)  # fmt: skip
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    took = time.perf_counter() - started
    zbar0 = scenario.initial_state(ctrl)
    v0 = cert.value(0.0, zbar0)
    certified = cert.certifies(0.0, zbar0)
    window = "one period" if cert.periodic else "[0, horizon]"
    print(f"{scenario.name}: taut-cable certificate, exact mode ({took:.1f} s, "
          f"{cert.starts} starts per problem, seed {cert.seed})")  # fmt: skip
    print(f"  reference times searched: {window}, [{cert.time_window[0]:g}, "
          f"{cert.time_window[1]:g}] s" + ("" if cert.periodic else
          ": the certificate holds only up to the horizon"))  # fmt: skip
    _print_levels(cert)
    print(f"  V4 at the initial state: {v0:.6g}: " + ("CERTIFIED, the cables stay taut for all "
          "time" if certified else "not certified"))  # fmt: skip
    result = None if certified else scenario.simulate(controller=ctrl)
    entry = _entry(cert, result)
    payload: dict[str, Any] = cert.to_dict()
    payload.update(initial_value=v0, certified=certified, entry_time_s=entry, seconds=took)
    if args.sharper:
        started = time.perf_counter()
        try:
            sharp = certify_weighted(ctrl, gamma=args.gamma, seed=args.seed, horizon=horizon,
                                     starts=args.starts, max_iter=args.max_iter)  # fmt: skip
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        took_sharp = time.perf_counter() - started
        payload["sharper"] = _report_sharper(sharp, zbar0, scenario, ctrl, result, took_sharp)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "certificate.json"
    path.write_text(json.dumps(jsonable(payload), indent=2) + "\n")
    print(f"wrote {show_path(path)}")
    return EXIT_OK


def _print_levels(cert: Certificate) -> None:
    for b in cert.levels:
        print(f"  {b:8s} level {cert.levels[b]:.6g}  ({cert.labels[b]})")
        if b in ("throttle", "force"):
            print(f"           {describe_minimum(cert, b)}")
            if cert.best(b) is not None:
                print(f"           {describe_shares(cert, b)}")
    print(f"  level (the minimum): {cert.level:.6g}")


def _entry(cert: Certificate, result: Any) -> float | None:
    """The entry time of ``result`` (``0`` when there is none: the start is certified),
    printed."""
    if result is None:
        return 0.0
    entry = cert.entry_time(result)
    if entry is None:
        print(f"  the simulated run ({result.status.name}, {result.t[-1]:g} s) never enters "
              "the certified set")  # fmt: skip
    else:
        print(f"  the simulated run enters the certified set at t = {entry:.4g} s: taut "
              "for all time from then on")  # fmt: skip
    return entry


def _report_sharper(
    sharp: WeightedCertificate, zbar0: Any, scenario: Any, ctrl: Controller, result: Any,
    took: float,
) -> dict[str, Any]:  # fmt: skip
    """Print the sharper certificate and return its JSON record."""
    print(f"sharper: V = (alpha-1) V1 + (1-gamma) V2 + gamma V4 with alpha = {sharp.alpha:.4g}, "
          f"gamma = {sharp.gamma:g} ({took:.1f} s; rho <= {sharp.ratio_found:.5g} on "
          f"V1 <= {sharp.bar_level:g}, times {sharp.ratio_margin:g})")  # fmt: skip
    _print_levels(sharp)
    v0 = sharp.value(0.0, zbar0)
    certified = sharp.certifies(0.0, zbar0)
    print(f"  V at the initial state: {v0:.6g}: " + ("CERTIFIED, the cables stay taut for all "
          "time" if certified else "not certified"))  # fmt: skip
    if not certified and result is None:
        result = scenario.simulate(controller=ctrl)
    entry = _entry(sharp, None if certified else result)
    record = sharp.to_dict()
    record.update(initial_value=v0, certified=certified, entry_time_s=entry, seconds=took)
    return record
