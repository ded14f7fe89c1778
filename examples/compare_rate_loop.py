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


def cell(m: dict[str, Any]) -> str:
    """A sweep's cell: the RMS error, or how and when the run left the domain."""
    return number(m["rms_e"]) if m["ok"] else m["status"]


def sweep_table(
    title: str, values: tuple[float, ...], runs: dict[str, list[dict[str, Any]]]
) -> str:
    """One row per value, one column per (loop, plant) of ``runs``: the RMS of |e_p| over the
    last TAIL seconds, m."""
    names = list(runs)
    lines = [f"| {title} | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for k, v in enumerate(values):
        lines.append(f"| {v:g} | " + " | ".join(cell(runs[n][k]) for n in names) + " |")
    return "\n".join(lines) + "\n"


def sweep(sc: Any, loops: dict[str, Any], values: tuple[float, ...]) -> dict[str, list[Any]]:
    """Each loop of ``loops`` (a function of the swept value -> the loop's keyword arguments)
    on both plants, over ``values``."""
    step5 = sc.controller()
    out: dict[str, list[dict[str, Any]]] = {}
    for name, make in loops.items():
        for plant in ("rigid", "rotor"):
            out[f"{name}, {plant} plant"] = [
                fly(sc, RateLoopController(step5.step4, step5.vehicles, **make(v)),
                    plant == "rotor")
                for v in values
            ]  # fmt: skip
    return out


LAW_COLORS = {"step 5": "C0", "rate loop, PID 500 Hz": "C1", "rate loop, P 500 Hz": "C3",
              "PID": "C1", "PD": "C4"}  # fmt: skip


def draw(main: dict[tuple[str, str, str], dict[str, Any]], gains: Any, rates: Any,
         reference_rms: dict[str, float]) -> Figure:  # fmt: skip
    """Top: |e_p|(t) on the rotors, circle and eight; bottom: the RMS of |e_p| over the last
    TAIL seconds on the circle against k_rate and rate_hz (a cross: the run left the domain)."""
    fig = Figure(figsize=(9.0, 6.8), layout="constrained")
    axes = fig.subplots(2, 2)
    for ax, ref in zip(axes[0], DURATIONS, strict=True):
        for name in ("step 5", "rate loop, PID 500 Hz", "rate loop, P 500 Hz"):
            m = main[(ref, "rotors", name)]
            label = name if m["ok"] else f"{name}: {m['status']}"
            ax.semilogy(m["t"], m["e"], color=LAW_COLORS[name], label=label)
        ax.set(title=f"{ref}, rotor plant", xlabel="t (s)", ylabel="|e_p| (m)")
        ax.grid(True, which="both")
        ax.legend(loc="upper right")
    panels = ((GAINS, gains, "k_rate (1/s), at 500 Hz"),
              (RATES, rates, "rate_hz (Hz), k_rate = 50 1/s"))  # fmt: skip
    for ax, (values, runs, what) in zip(axes[1], panels, strict=True):
        x = np.array(values)
        rms_all = np.array([[r["rms_e"] for r in rs] for rs in runs.values()])
        floor = np.nanmin(np.append(rms_all, list(reference_rms.values()))) / 2
        for name, rs in runs.items():
            loop, plant = name.split(", ")
            rms = np.array([r["rms_e"] for r in rs])
            ok = np.isfinite(rms)
            style_ = {"color": LAW_COLORS[loop], "ls": "-" if plant == "rigid plant" else "--",
                      "marker": "o" if plant == "rigid plant" else "s"}  # fmt: skip
            ax.loglog(x[ok], rms[ok], label=name, **style_)
            if (~ok).any():
                ax.loglog(x[~ok], np.full((~ok).sum(), floor), "x", ms=9, mew=2,
                          color=style_["color"])  # fmt: skip
        for plant, ls in (("rigid", ":"), ("rotor", "-.")):
            ax.axhline(reference_rms[plant], color="C0", ls=ls, label=f"step 5, {plant} plant")
        ax.set(title=f"circle: RMS |e_p| over the last {TAIL:g} s (x: left the domain)",
               xlabel=what, ylabel="m")  # fmt: skip
        ax.grid(True, which="both")
        ax.legend(loc="best", fontsize=6)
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
    pd = {**PID, "integral_gain": 0.0}
    gains = sweep(circle, {"PD": lambda k: {**pd, "rate_gain": k},
                           "PID": lambda k: {**PID, "rate_gain": k}}, GAINS)  # fmt: skip
    rates = sweep(circle, {"PID": lambda f: {**PID, "rate_hz": f}}, RATES)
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
            "rigid": main_runs[("circle", "rigid", "step 5")]["rms_e"],
            "rotor": main_runs[("circle", "rotors", "step 5")]["rms_e"],
        }
        with style():
            fig = draw(main_runs, gains, rates, reference_rms)
            for path in save_figure(fig, args.out / "rate_loop_comparison.png", dpi=150):
                print(path)


if __name__ == "__main__":
    main()
