"""Step 5 or a rate loop? The torque-level law against the usual deployment, on rigid vehicles.

Step 5 (``tb.TorqueController``) commands body torques. The usual deployment feeds step 4's
``(U_i, omega_ri)`` to a body-rate loop (``tetherbar.control.RateLoopController``), as PX4 or
a Crazyflie takes collective thrust and body rates: here a PID sampled at 500 Hz, its command
held between samples (the ``paper-circle-rate-loop`` preset's gains), and the same loop without
its integral and derivative terms. Each flies the paper's circle (30 s) and the figure-eight
(40 s, two laps) from the paper's start, on the rigid plant (torques applied exactly) and on
the rotor plant (X quadrotors, 40-ms motors, speed limits), every law from its own desired
body rates. Then the rate loop's gain and rate are swept on the circle to see where it breaks.

Run: python examples/compare_rate_loop.py [seconds] [--out DIR]

Without ``seconds``: the full comparison (about 60 runs, a few minutes), printed as Markdown;
``--out DIR`` also writes ``DIR/rate_loop_comparison.md`` and ``DIR/rate_loop_comparison.png``
(the docs' copy: ``--out docs/figures``). With ``seconds`` (e.g. 1.0): the circle on the rotors
by step 5 and the PID over that many seconds, a smoke run. Deterministic: no random numbers,
the sampled loop is a fixed-step hold and the rest DOP853 at fixed tolerances.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

import tetherbar as tb
from tetherbar.config import load_scenario
from tetherbar.control import RateLoopController
from tetherbar.state import bar_direction, bar_position, vehicle_positions
from tetherbar.viz.style import save_figure, style

#: The window after the transient: the last TAIL seconds of each run.
TAIL = 10.0
#: The rate loop of the paper-circle-rate-loop preset.
PID = {"rate_gain": 50.0, "integral_gain": 100.0, "derivative_gain": 0.5, "rate_hz": 500.0}
P_ONLY = {"rate_gain": 50.0, "rate_hz": 500.0}
GAINS = (5.0, 7.0, 10.0, 20.0, 50.0, 100.0, 200.0)  # k_rate, 1/s, the rest of the PID kept
RATES = (50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0)  # rate_hz, Hz, the PID's gains kept
DURATIONS = {"circle": 30.0, "figure-eight": 40.0}


def scenario(reference: str, duration: float) -> Any:
    """The paper-circle-rigid preset (its start, vehicles and rotors) on ``reference``."""
    overrides = [f"duration={duration}"]
    if reference != "circle":
        overrides.append(f"reference.kind={reference}")
    return load_scenario("paper-circle-rigid", overrides)


def cable_errors(res: Any, step4: tb.Controller) -> np.ndarray:
    """Angles between each cable and its direction at the equilibrium of the reference (N, 2),
    rad."""
    params = step4.params
    star = np.array([step4.equilibrium(t) for t in res.t])

    def cables(z: np.ndarray) -> np.ndarray:
        p, n, pv = bar_position(z), bar_direction(z), vehicle_positions(z)
        d = np.array([params.d1, params.d2])[None, :, None]
        c = pv - p[:, None, :] - d * n[:, None, :]
        return c / np.linalg.norm(c, axis=-1, keepdims=True)

    dots = np.sum(cables(res.state) * cables(star), axis=-1)
    return np.arccos(np.clip(dots, -1.0, 1.0))


def fly(sc: Any, law: Any, rotors: bool) -> dict[str, Any]:
    """One run and its numbers (the tracking ones over the last TAIL seconds)."""
    plant = sc.rotor_options() if rotors else None
    res = tb.simulate(sc.params, law, sc.initial_state(law), sc.duration, plant=plant)
    e = np.linalg.norm(res.e_p, axis=1)
    tail = res.t >= sc.duration - TAIL - 1e-9
    ok = res.status is tb.Status.SUCCESS
    step4 = law.step4
    cable = np.degrees(cable_errors(res, step4)).max(axis=1)
    return {
        "status": res.status.name if ok else f"{res.status.name} at {res.t[-1]:.2f} s",
        "ok": ok,
        "max_e": e[tail].max() if ok else np.nan,
        "rms_e": np.sqrt(np.mean(e[tail] ** 2)) if ok else np.nan,
        "max_cable_deg": cable[tail].max() if ok else np.nan,
        "min_tension": float(res.tensions.min()),
        "saturation": res.stats.get("rotor_saturated_fraction"),
        "t": res.t,
        "e": e,
    }


def laws(sc: Any) -> dict[str, Any]:
    step5 = sc.controller()
    step4, vehicles = step5.step4, step5.vehicles
    return {
        "step 5": step5,
        "rate loop, PID 500 Hz": RateLoopController(step4, vehicles, **PID),
        "rate loop, P 500 Hz": RateLoopController(step4, vehicles, **P_ONLY),
    }


def number(x: float) -> str:
    return "" if x is None or not np.isfinite(x) else f"{x:.2g}"


def comparison_table(rows: list[tuple[str, str, str, dict[str, Any]]]) -> str:
    lines = [
        f"| reference | plant | law | status | max \\|e_p\\|, last {TAIL:g} s (m) | "
        f"RMS \\|e_p\\| (m) | max cable angle error (deg) | min tension (N) | rotor saturation |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for ref, plant, name, m in rows:
        sat = "" if m["saturation"] is None else f"{m['saturation']:.1%}"
        lines.append(
            f"| {ref} | {plant} | {name} | {m['status']} | {number(m['max_e'])} | "
            f"{number(m['rms_e'])} | {number(m['max_cable_deg'])} | {m['min_tension']:.2f} | "
            f"{sat} |"
        )
    return "\n".join(lines) + "\n"


def sweep_table(
    title: str, values: tuple[float, ...], runs: dict[str, list[dict[str, Any]]]
) -> str:
    lines = [f"| {title} | rigid plant | RMS \\|e_p\\| (m) | rotor plant | RMS \\|e_p\\| (m) | "
             "rotor saturation |", "|---|---|---|---|---|---|"]  # fmt: skip
    for k, v in enumerate(values):
        rig, rot = runs["rigid"][k], runs["rotors"][k]
        sat = "" if rot["saturation"] is None else f"{rot['saturation']:.1%}"
        lines.append(f"| {v:g} | {rig['status']} | {number(rig['rms_e'])} | {rot['status']} | "
                     f"{number(rot['rms_e'])} | {sat} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def sweep(sc: Any, make: Any, values: tuple[float, ...]) -> dict[str, list[dict[str, Any]]]:
    step5 = sc.controller()
    out: dict[str, list[dict[str, Any]]] = {"rigid": [], "rotors": []}
    for v in values:
        for plant in out:
            law = RateLoopController(step5.step4, step5.vehicles, **make(v))
            out[plant].append(fly(sc, law, plant == "rotors"))
    return out


def draw(main: dict[tuple[str, str, str], dict[str, Any]], gains: Any, rates: Any,
         reference_rms: dict[str, float]) -> Figure:  # fmt: skip
    fig = Figure(figsize=(9.0, 6.6), layout="constrained")
    axes = fig.subplots(2, 2)
    colors = {"step 5": "C0", "rate loop, PID 500 Hz": "C1", "rate loop, P 500 Hz": "C3"}
    for ax, ref in zip(axes[0], DURATIONS, strict=True):
        for name, color in colors.items():
            m = main[(ref, "rotors", name)]
            label = name if m["ok"] else f"{name} ({m['status'].lower()})"
            ax.semilogy(m["t"], m["e"], color=color, label=label)
        ax.set(title=f"{ref}, rotor plant", xlabel="t (s)", ylabel="|e_p| (m)")
        ax.grid(True, which="both")
        ax.legend(loc="upper right")
    for ax, (values, runs, what) in zip(axes[1], ((GAINS, gains, "k_rate (1/s), at 500 Hz"),
                                                  (RATES, rates, "rate_hz (Hz), k_rate = 50 1/s")),
                                        strict=True):  # fmt: skip
        for plant, marker in (("rigid", "o"), ("rotors", "s")):
            rms = np.array([r["rms_e"] for r in runs[plant]])
            ok = np.isfinite(rms)
            ax.loglog(np.array(values)[ok], rms[ok], marker=marker, label=f"PID, {plant} plant")
            if (~ok).any():
                floor = np.nanmin(rms) / 3 if ok.any() else 1e-6
                color = ax.lines[-1].get_color()
                ax.loglog(np.array(values)[~ok], np.full((~ok).sum(), floor), "x", ms=9,
                          color=color, label=f"left the domain ({plant})")  # fmt: skip
        for plant, ls in (("rigid", ":"), ("rotors", "--")):
            ax.axhline(reference_rms[plant], color="C0", ls=ls, label=f"step 5, {plant} plant")
        ax.set(title=f"circle: RMS |e_p| over the last {TAIL:g} s", xlabel=what, ylabel="m")
        ax.grid(True, which="both")
        ax.legend(loc="best")
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("seconds", nargs="?", type=float, help="smoke run over this many s")
    parser.add_argument("--out", type=Path, help="write the table and the figure here")
    args = parser.parse_args()
    if args.seconds is not None:  # smoke run
        sc = scenario("circle", args.seconds)
        chosen = {k: v for k, v in laws(sc).items() if k != "rate loop, P 500 Hz"}
        rows = [("circle", "rotors", name, fly(sc, law, True)) for name, law in chosen.items()]
        print(comparison_table(rows))
        return
    main_runs: dict[tuple[str, str, str], dict[str, Any]] = {}
    for ref, duration in DURATIONS.items():
        sc = scenario(ref, duration)
        for name, law in laws(sc).items():
            for plant in ("rigid", "rotors"):
                main_runs[(ref, plant, name)] = fly(sc, law, plant == "rotors")
    rows = [(ref, plant, name, m) for (ref, plant, name), m in main_runs.items()]
    circle = scenario("circle", DURATIONS["circle"])
    gains = sweep(circle, lambda k: {**PID, "rate_gain": k}, GAINS)
    rates = sweep(circle, lambda f: {**PID, "rate_hz": f}, RATES)
    text = (
        comparison_table(rows)
        + "\n"
        + sweep_table("k_rate (1/s), 500 Hz", GAINS, gains)
        + "\n"
        + sweep_table("rate_hz (Hz), k_rate = 50 1/s", RATES, rates)
    )
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "rate_loop_comparison.md").write_text(text)
        reference_rms = {
            p: main_runs[("circle", p, "step 5")]["rms_e"] for p in ("rigid", "rotors")
        }
        with style():
            fig = draw(main_runs, gains, rates, reference_rms)
            for path in save_figure(fig, args.out / "rate_loop_comparison.png", dpi=150):
                print(path)


if __name__ == "__main__":
    main()
