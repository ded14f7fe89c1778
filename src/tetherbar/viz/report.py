"""One self-contained HTML report of a run: an interactive 3-D view, the Fig. 4 panels as
interactive plots, the summary and the scenario.

:func:`write_report` writes a single file that works offline: no network, no CDN, no external
file. The page is rendered from the package's templates (``tetherbar/viz/templates``:
``report.html``, ``report.css``, ``report_errors.js``, ``report.js``) with
:class:`string.Template`; every user string (title, status message, summary, scenario) is
HTML-escaped before it is substituted. The page's own JavaScript draws

- the flight in 3-D on a ``<canvas>`` (perspective projection; drag to rotate, wheel to zoom,
  shift-drag to pan, double-click to reset; play/pause, a time slider, playback speed, top and
  side views, a camera that follows the bar), with the bar, cables, vehicles, thrust arrows
  ``U_i r_i``, the reference pose as a ghost and the paths, and a readout of the errors,
  tensions, throttles and margins at the current time;
- the panels of Fig. 4 ((c) position error, (d) attitude errors, (e) vehicle forces,
  (f) throttles, (g) angular velocities, (h) tensions), the Lyapunov functions (log scale) and
  the domain margins, each with a hover readout; a click on a plot moves the 3-D view to that
  time, a click on a legend entry hides or shows the series;
- the summary (:meth:`~tetherbar.SimulationResult.summary`) and the resolved scenario text.

The data are embedded as JSON, downsampled to at most ``max_samples`` samples (default 2000;
the last sample is always kept). Once everything is drawn the page sets
``document.body.dataset.render = "ok"`` (``"error"`` after a JavaScript error, whose message
goes into ``#tb-errors``), and records how many pixels the 3-D view and the plots coloured:
what the browser test reads back.

Examples
--------
>>> import tempfile, pathlib, tetherbar as tb
>>> from tetherbar.viz.report import write_report
>>> s = tb.paper.setup("exact", t_final=0.2)
>>> res = tb.simulate(s.params, tb.Controller(s.params, s.gains, s.reference), s.zbar0, 0.2)
>>> path = write_report(res, pathlib.Path(tempfile.mkdtemp()) / "report.html",
...                     reference=s.reference, params=s.params)
>>> text = path.read_text()
>>> "<canvas" in text, "http://" in text or "https://" in text
(True, False)
"""

from __future__ import annotations

import html
import json
import math
import tomllib
from collections.abc import Mapping
from functools import cache
from importlib import resources
from pathlib import Path
from string import Template
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import __version__, state
from ..params import SystemParams
from ..reference import PoseReference
from ..sim.result import SimulationResult
from .animation import attachment_distances

__all__ = ["write_report", "report_data", "MAX_SAMPLES"]

#: Default largest number of samples embedded in a report.
MAX_SAMPLES = 2000

# matplotlib's tab10, so that a quantity has the colour it has in the PNG figures.
_C = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")

Array = NDArray[np.float64]


def _sample_indices(n: int, max_samples: int) -> NDArray[np.intp]:
    if n <= max_samples:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_samples).round().astype(np.intp))


def _numbers(a: Any, digits: int = 6) -> list[float | None]:
    """A flat list of numbers rounded to ``digits`` significant digits; nan/inf as null."""
    flat = np.asarray(a, dtype=float).ravel()
    return [float(f"{v:.{digits}g}") if math.isfinite(v) else None for v in flat.tolist()]


def _series(name: str, values: Any, color: str, dash: bool = False) -> dict[str, Any]:
    return {"name": name, "y": _numbers(values), "color": color, "dash": dash}


def _panels(r: SimulationResult, idx: NDArray[np.intp]) -> list[dict[str, Any]]:
    """The plots: Fig. 4 (c) to (h), the Lyapunov functions and the margins."""

    def col(a: Any) -> Array:
        out: Array = np.asarray(a, dtype=float)[idx]
        return out

    panels: list[dict[str, Any]] = []
    e_p = col(r.e_p)
    panels.append({
        "id": "position_error", "title": "(c) Bar position error e_p = p − p*",
        "ylabel": "m",
        "series": [_series(c, e_p[:, j], _C[j]) for j, c in enumerate("xyz")],
    })  # fmt: skip
    att = [_series("θ", np.degrees(col(r.theta)), _C[0])]
    if r.gamma is not None:
        g = np.degrees(col(r.gamma))
        att += [_series("γ1", g[:, 0], _C[1]), _series("γ2", g[:, 1], _C[2])]
    panels.append({"id": "attitude_error", "title": "(d) Bar and vehicle attitude errors",
                   "ylabel": "deg", "series": att})  # fmt: skip
    u = col(r.u)
    names = [f"u{i + 1} {c}" for i in range(2) for c in "xyz"]
    panels.append({
        "id": "vehicle_forces", "title": "(e) Vehicle forces u_i = U_i r_i", "ylabel": "N",
        "series": [_series(nm, u[:, j], _C[j]) for j, nm in enumerate(names)],
    })  # fmt: skip
    if r.U is not None:
        U = col(r.U)
        panels.append({
            "id": "throttles", "title": "(f) Vehicle throttles U_i", "ylabel": "N",
            "series": [_series(f"U{i + 1}", U[:, i], _C[i]) for i in range(2)],
        })  # fmt: skip
    if r.omega_r is not None:
        w = col(r.omega_r).reshape(len(idx), 6)
        names = [f"ω{i + 1} {c}" for i in range(2) for c in "xyz"]
        panels.append({
            "id": "angular_velocities", "title": "(g) Vehicle angular velocities ω_ri",
            "ylabel": "rad/s",
            "series": [_series(nm, w[:, j], _C[j]) for j, nm in enumerate(names)],
        })  # fmt: skip
    T = col(r.tensions)
    panels.append({
        "id": "tensions", "title": "(h) Cable tensions T_i", "ylabel": "N",
        "series": [_series(f"T{i + 1}", T[:, i], _C[i]) for i in range(2)],
    })  # fmt: skip
    V = col(r.V)
    with np.errstate(invalid="ignore"):
        Vpos = np.where(V > 0, V, np.nan)  # log scale: zero and negative values are gaps
    panels.append({
        "id": "lyapunov", "title": f"Lyapunov functions V_1 … V_{V.shape[1]}",
        "ylabel": "V", "log": True,
        "series": [_series(f"V{k + 1}", Vpos[:, k], _C[k]) for k in range(V.shape[1])],
    })  # fmt: skip
    margins = [
        _series("min T_i", np.min(T, axis=1), _C[0]),
        _series("min |T_icl|", np.min(col(r.T_cl_norm), axis=1), _C[1]),
    ]
    panels.append({"id": "force_margins",
                   "title": "Domain margins: tension, desired cable force (edge at 0)",
                   "ylabel": "N", "series": margins, "zero": True})  # fmt: skip
    if r.n_dot_r is not None:
        ndr = col(r.n_dot_r)
        panels.append({
            "id": "throttle_margin", "title": "Throttle-law margin n_i · r_i (edge at 0)",
            "ylabel": "", "zero": True,
            "series": [_series(f"n{i + 1}·r{i + 1}", ndr[:, i], _C[i + 2]) for i in range(2)],
        })  # fmt: skip
    return panels


def _readout(r: SimulationResult, idx: NDArray[np.intp]) -> list[dict[str, Any]]:
    """Values shown beside the 3-D view at the current time."""

    def row(label: str, unit: str, values: Any) -> dict[str, Any]:
        return {"label": label, "unit": unit, "y": _numbers(np.asarray(values)[idx])}

    rows = [
        row("|e_p|", "m", np.linalg.norm(r.e_p, axis=1)),
        row("θ", "deg", np.degrees(r.theta)),
    ]
    if r.gamma is not None:
        rows += [row(f"γ{i + 1}", "deg", np.degrees(r.gamma[:, i])) for i in range(2)]
    rows += [row(f"T{i + 1}", "N", r.tensions[:, i]) for i in range(2)]
    if r.U is not None:
        rows += [row(f"U{i + 1}", "N", r.U[:, i]) for i in range(2)]
    if r.n_dot_r is not None:
        rows += [row(f"n{i + 1}·r{i + 1}", "", r.n_dot_r[:, i]) for i in range(2)]
    rows.append(row(f"V{r.V.shape[1]}", "", r.V[:, -1]))
    return rows


def _scene(
    r: SimulationResult,
    idx: NDArray[np.intp],
    reference: PoseReference | None,
    params: SystemParams | None,
) -> dict[str, Any]:
    """Positions and directions for the 3-D view, flat (x0, y0, z0, x1, ...)."""
    z = np.asarray(r.state, dtype=float)[idx]
    t = np.asarray(r.t, dtype=float)[idx]
    p = state.bar_position(z)
    p_ref = p - np.asarray(r.e_p, dtype=float)[idx]
    d1, d2 = attachment_distances(r, params)
    if z.shape[1] >= state.ZBAR_SIZE and r.U is not None:
        U = np.asarray(r.U, dtype=float)[idx]
        rr = state.thrust_directions(z)
        forces = [U[:, [0]] * rr[:, 0], U[:, [1]] * rr[:, 1]]
    else:
        forces = list(state.pair(np.asarray(r.u, dtype=float)[idx]))
    typical = float(np.median(np.linalg.norm(np.concatenate(forces), axis=1)))
    bar_length = max(abs(d1 - d2), 2 * (max(abs(d1), abs(d2)) + 0.05), 0.3)
    n_ref = None
    if reference is not None:
        n_ref = np.array([reference.evaluate(float(tk), order=0)["n"][0] for tk in t])
    return {
        "p": _numbers(p),
        "n": _numbers(state.bar_direction(z)),
        "p1": _numbers(state.vehicle_positions(z)[:, 0]),
        "p2": _numbers(state.vehicle_positions(z)[:, 1]),
        "f1": _numbers(forces[0]),
        "f2": _numbers(forces[1]),
        "p_ref": _numbers(p_ref),
        "n_ref": None if n_ref is None else _numbers(n_ref),
        "d": [d1, d2],
        "half": max(abs(d1), abs(d2)) + 0.05,
        "arm": 0.12 * bar_length,
        # Thrust arrows: m per N, so that a typical thrust is a third of the bar long.
        "force_scale": 0.35 * bar_length / typical if typical > 0 else 0.0,
    }


def report_data(
    result: SimulationResult,
    *,
    reference: PoseReference | None = None,
    params: SystemParams | None = None,
    max_samples: int = MAX_SAMPLES,
) -> dict[str, Any]:
    """What the report's JavaScript draws, as plain JSON values (see :func:`write_report`)."""
    if max_samples < 2:
        raise ValueError(f"max_samples must be at least 2, got {max_samples!r}")
    if len(result.t) == 0:
        raise ValueError("the result has no samples: nothing to report")
    idx = _sample_indices(len(result.t), max_samples)
    return {
        "t": _numbers(np.asarray(result.t, dtype=float)[idx], 9),
        "status": result.status.name,
        "ok": result.success,
        "t_event": result.t_event,
        "samples": {"embedded": len(idx), "total": len(result.t)},
        "scene": _scene(result, idx, reference, params),
        "panels": _panels(result, idx),
        "readout": _readout(result, idx),
    }


def _format_value(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, float | np.floating):
        v = float(v)
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return ", ".join(_format_value(x) for x in v)
    return str(v)


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _summary_rows(result: SimulationResult, extra: Mapping[str, Any] | None) -> str:
    values = result.summary()
    if extra:
        for k, v in _flatten(extra).items():
            values.setdefault(k, v)
    rows = [
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(_format_value(v))}</td></tr>"
        for k, v in values.items()
    ]
    return "\n".join(rows)


@cache
def _asset(name: str) -> str:
    """A file of the package's templates (``tetherbar/viz/templates/<name>``)."""
    return resources.files(__package__).joinpath("templates", name).read_text(encoding="utf-8")


def _scenario_name(scenario_text: str | None) -> str | None:
    """The ``name`` of a scenario's TOML text (e.g. ``paper-circle`` for ``tetherbar paper``)."""
    if not scenario_text:
        return None
    try:
        name = tomllib.loads(scenario_text).get("name")
    except tomllib.TOMLDecodeError:
        return None
    return str(name) if name else None


def _json_for_script(data: Any) -> str:
    """JSON that is safe inside ``<script type="application/json">``."""
    text = json.dumps(data, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def write_report(
    result: SimulationResult,
    path: str | Path,
    *,
    scenario_text: str | None = None,
    reference: PoseReference | None = None,
    params: SystemParams | None = None,
    title: str = "tetherbar flight report",
    summary: Mapping[str, Any] | None = None,
    max_samples: int = MAX_SAMPLES,
) -> Path:
    """Write the report of ``result`` to ``path`` (one HTML file, works offline).

    Parameters
    ----------
    result : SimulationResult
        A run of the vehicle loop or of the fully actuated loop (then without the throttle,
        angular-velocity and ``n_i . r_i`` plots).
    path : str or Path
        The file to write; parent directories are created.
    scenario_text : str, optional
        The resolved scenario (TOML), shown verbatim.
    reference : PoseReference, optional
        For the ghost bar along ``n*(t)`` in the 3-D view; without it the ghost is a marker at
        ``p* = p - e_p``.
    params : SystemParams, optional
        For the attachment points; estimated from the trajectory if omitted.
    title : str
        The page's title and heading.
    summary : dict, optional
        Further entries for the summary table (e.g. a ``summary.json``), flattened to dotted
        keys; the result's own summary comes first.
    max_samples : int
        Largest number of samples embedded.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    data = report_data(result, reference=reference, params=params, max_samples=max_samples)
    status_class = "ok" if result.success else "bad"
    scenario = (
        f"<pre class='scenario'>{html.escape(scenario_text)}</pre>"
        if scenario_text
        else "<p class='note'>No scenario was given with this result.</p>"
    )
    name = _scenario_name(scenario_text)
    scenario_line = (
        f'<p class="meta">scenario <b>{html.escape(name)}</b> (its text is below)</p>'
        if name
        else ""
    )
    embedded = data["samples"]
    page = Template(_asset("report.html")).substitute(
        title=html.escape(title),
        css=_asset("report.css"),
        js_errors=_asset("report_errors.js"),
        js=_asset("report.js"),
        data=_json_for_script(data),
        status_class=status_class,
        status=html.escape(result.status.name),
        message=html.escape(result.message),
        scenario_line=scenario_line,
        mode=html.escape(result.mode),
        duration=f"{float(result.t[-1] - result.t[0]):.4g}",
        samples=f"{embedded['embedded']} of {embedded['total']} samples",
        summary_rows=_summary_rows(result, summary),
        scenario=scenario,
        version=html.escape(__version__),
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
