"""A sweep's definition: the sweep file's schema, its loading and validation, the runs' numbering.

:func:`load_sweep` reads a sweep file (or a preset), :func:`parse_sweep` validates the parsed
tables; both return a :class:`SweepDefinition`, which enumerates the runs and identifies them
by a digest. The file format is described in :mod:`tetherbar.sweeps`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config import Setup, value_text
from ..config.toml import dumps
from ..params import Gains, SystemParams
from ..state import shorten
from .axes import Axis, flatten_axes, parse_axis
from .errors import SweepError, check_keys, fail
from .keys import SWEEP_SCHEMA, SWEEP_TABLES, check, resolve_table
from .perturb import load_base

__all__ = ["COMPILE_THRESHOLD", "SweepDefinition", "load_sweep", "parse_sweep", "presets"]

#: ``compiled = "auto"`` compiles the closed loop to C when a structure (parameters and gains)
#: has at least this many runs: compiling costs about 10 s of one core (then cached on disk),
#: and saves about 0.14 s per 15-s run of the paper's system (3 ms on the compiled engine
#: against 0.14 s interpreted, at the sweep's tolerances). Structures that differ only in
#: their numbers now share one library (the numbers are an input of the generated code), so
#: the rule is cautious for sweeps over gains or parameters; it is kept as it is because the
#: resolved value is part of a sweep's digest (a stored sweep resumes only with the same).
COMPILE_THRESHOLD = 50

#: A sweep name: it becomes part of a directory name (``out/sweep-NAME``) and of comments.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


def _safe_name(stem: str) -> str:
    """A file stem made into a sweep name: other characters become ``-`` (``my sweep`` ->
    ``my-sweep``)."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "-", stem).lstrip("._-")[:64].replace("..", "-")
    return name or "sweep"


def _check_name(source: str, name: Any) -> str:
    if not isinstance(name, str) or not _NAME.fullmatch(name) or ".." in name:
        raise fail(
            source,
            f"[sweep] name must be 1 to 64 letters, digits, '.', '_' or '-', starting with a "
            "letter or digit and without '..' (it names the output directory), got "
            f"{shorten(name)}",
        )
    return name


@dataclass(frozen=True)
class SweepDefinition:
    """A resolved sweep: everything that decides which runs there are and what they compute.

    Build it with :func:`load_sweep` (from a file or a preset) or :func:`parse_sweep` (from a
    dict). :attr:`digest` identifies the runs: two definitions with the same digest have the
    same runs with the same ids (the name, description and plot settings do not enter it).
    """

    name: str
    scenario: str
    scenario_sha256: str | None
    overrides: tuple[str, ...]
    t_final: float
    simulation: Mapping[str, Any]
    initial: Mapping[str, Any]
    axes: tuple[Axis, ...]
    samples: int | None
    seed: int | None
    description: str = ""
    plot: Mapping[str, Any] = field(default_factory=dict)
    #: The scenario file's text, shipped to workers that cannot read its path (not hashed).
    scenario_text: str | None = None

    def __post_init__(self) -> None:
        _check_name("<definition>", self.name)

    # -- identity ------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The resolved sweep file as nested dicts (what :attr:`to_toml` writes)."""
        sweep: dict[str, Any] = {"name": self.name, "scenario": self.scenario}
        if self.scenario_sha256:
            sweep["scenario_sha256"] = self.scenario_sha256
        sweep["t_final"] = self.t_final
        if self.description:
            sweep["description"] = self.description
        if self.overrides:
            sweep["overrides"] = list(self.overrides)
        out: dict[str, Any] = {
            "sweep": sweep,
            "simulation": dict(self.simulation),
            "initial": dict(self.initial),
            "axes": {a.name: dict(a.spec) for a in self.axes},
        }
        if self.samples is not None:
            out["random"] = {"samples": self.samples, "seed": self.seed}
        if self.plot:
            out["plot"] = dict(self.plot)
        return out

    @property
    def digest(self) -> str:
        """SHA-256 of what decides the runs (canonical JSON)."""
        d = self.to_dict()
        for key in ("name", "description"):
            d["sweep"].pop(key, None)
        d.pop("plot", None)
        text = json.dumps(d, separators=(",", ":"), allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()

    def to_toml(self) -> str:
        """The resolved sweep file: a sweep file that :func:`load_sweep` reads back unchanged."""
        header = (
            f"Resolved sweep file of tetherbar sweep '{self.name}' ({self.n_runs} runs).",
            f"digest {self.digest}",
        )
        flat = {f"{t}.{k}": v for t, body in self.to_dict().items() for k, v in body.items()}
        return dumps(flat, header, SWEEP_SCHEMA, SWEEP_TABLES)

    def payload(self) -> str:
        """What a worker needs to run any of this sweep's runs (JSON)."""
        return json.dumps(
            {"definition": self.to_dict(), "scenario_text": self.scenario_text},
            separators=(",", ":"),
        )

    # -- the runs ------------------------------------------------------------------------

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if not a.is_random)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.is_random)

    @property
    def columns(self) -> tuple[str, ...]:
        """Input columns of a row, in axis order."""
        return tuple(a.column for a in self.axes)

    @property
    def n_runs(self) -> int:
        n = math.prod(len(a.values()) for a in self.grid_axes)
        return n * (self.samples or 1)

    @property
    def n_structures(self) -> int:
        """How many distinct (parameters, gains, plant) the runs have: controllers to build."""
        grid = math.prod(len(a.values()) for a in self.grid_axes if a.group != "state")
        random_structure = any(a.group != "state" for a in self.random_axes)
        return grid * ((self.samples or 1) if random_structure else 1)

    def runs(self) -> Iterator[tuple[int, dict[str, float]]]:
        """``(run_id, inputs)`` of every run, lazily (memory flat in the number of runs)."""
        grid = self.grid_axes
        randoms = self.random_axes
        draws: NDArray[np.float64] = np.zeros((self.samples or 1, 0))
        if randoms:
            rng = np.random.default_rng(self.seed)
            draws = np.column_stack([a.draw(rng, int(self.samples or 0)) for a in randoms])
        per_point = len(draws)
        order = [a.name for a in self.axes]
        for i, point in enumerate(product(*(a.values().tolist() for a in grid))):
            for j in range(per_point):
                values = {a.name: float(v) for a, v in zip(grid, point, strict=True)}
                values.update({a.name: float(draws[j, q]) for q, a in enumerate(randoms)})
                yield i * per_point + j, {name: values[name] for name in order}


# --- reading and validating a sweep file ----------------------------------------------------


def presets() -> dict[str, str]:
    """The sweep files shipped with tetherbar: name -> TOML text."""
    root = resources.files("tetherbar").joinpath("data", "sweeps")
    return {
        p.name.removesuffix(".toml"): p.read_text()
        for p in sorted(root.iterdir(), key=lambda q: q.name)
        if p.name.endswith(".toml")
    }


def load_sweep(path_or_preset: str | os.PathLike[str]) -> SweepDefinition:
    """Read, validate and resolve a sweep file, or a preset by name (``tension-map``).

    Parameters
    ----------
    path_or_preset : str or path
        A TOML file, or the name of a shipped preset (:func:`presets`), with or without
        ``.toml``.

    Returns
    -------
    SweepDefinition

    Raises
    ------
    SweepError
        The file does not exist or is not TOML, a table or key is unknown (an unknown axis is
        named), a grid is empty, a value is of the wrong kind, or the base scenario cannot be
        loaded.

    Examples
    --------
    >>> d = load_sweep("tension-map")
    >>> d.n_runs, [a.name for a in d.axes]
    (323, ['attitude_error_deg', 'position_offset_m'])
    """
    path = Path(path_or_preset)
    if path.is_file():
        text = _read_text(path, "sweep file")
        source, base_dir, stem = str(path), path.resolve().parent, _safe_name(path.stem)
    elif path.exists():
        raise SweepError(f"sweep file {str(path)!r} is not a file (expected a sweep .toml file)")
    else:
        name = str(path_or_preset).removesuffix(".toml")
        shipped = presets()
        if name not in shipped:
            raise SweepError(
                f"sweep file {str(path_or_preset)!r} does not exist and is not a preset; "
                f"presets: {', '.join(shipped) or 'none'}"
            )
        text, source, base_dir, stem = shipped[name], f"preset {name!r}", None, name
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file {source}: not valid TOML ({exc})") from exc
    return parse_sweep(doc, base_dir=base_dir, default_name=stem, source=source)


def _read_text(path: Path, what: str) -> str:
    """A text file as UTF-8 (a leading byte-order mark is accepted and dropped)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SweepError(f"{what} {str(path)!r}: cannot read it ({exc.strerror})") from exc
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SweepError(
            f"{what} {str(path)!r} is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
            f"{exc.start}); expected a TOML file saved as UTF-8"
        ) from exc


def parse_sweep(
    doc: Mapping[str, Any],
    *,
    base_dir: Path | None = None,
    default_name: str = "sweep",
    source: str = "<dict>",
) -> SweepDefinition:
    """Validate and resolve a sweep given as nested dicts (the parsed TOML); see :func:`load_sweep`.

    ``base_dir`` resolves a relative scenario path; the base scenario is loaded once here to
    check it and the values of the gains and parameter axes.
    """
    check_keys(source, "top level", doc, SWEEP_TABLES)
    for key in SWEEP_TABLES:
        if key in doc and not isinstance(doc[key], Mapping):
            raise fail(source, f"[{key}] must be a table, got {shorten(doc[key])}")
    sw = doc.get("sweep", {})
    checked = resolve_table(source, "sweep", sw, skip=("name", "scenario", "overrides"))
    if "scenario" not in sw:
        raise fail(source, '[sweep] needs scenario = "paper-circle" (a preset or a file)')
    scenario = check(source, "[sweep] scenario", SWEEP_SCHEMA["sweep.scenario"], sw["scenario"])
    if not scenario:
        raise fail(source, "[sweep] scenario is empty: expected a preset or a scenario file")
    name = _check_name(source, sw.get("name", _safe_name(default_name)))
    description = checked["description"]
    overrides = _overrides(source, sw.get("overrides", []))

    scenario_text: str | None = None
    scenario_sha: str | None = None
    spath = Path(scenario) if base_dir is None else base_dir / scenario
    if _looks_like_file(scenario) or spath.is_file():
        if not spath.is_file():
            raise fail(source, f"[sweep] scenario {shorten(scenario)}: no such file ({spath})")
        try:
            scenario_text = _read_text(spath, "scenario file")
        except SweepError as exc:
            raise fail(source, f"[sweep] scenario {shorten(scenario)}: {exc}") from exc
        scenario_sha = hashlib.sha256(scenario_text.encode()).hexdigest()
        scenario = str(spath.resolve())
        recorded = checked.get("scenario_sha256")
        if recorded is not None and recorded != scenario_sha:
            raise fail(
                source,
                f"[sweep] scenario {scenario!r} has changed since this sweep was resolved "
                f"(sha256 {scenario_sha[:12]}, recorded {str(recorded)[:12]}): restore it or "
                "drop scenario_sha256 and use a new output directory",
            )
    base = load_base(scenario, overrides, scenario_text, source)

    t_final = checked.get("t_final", base.t_final)
    sim = resolve_table(source, "simulation", doc.get("simulation", {}))
    if not sim.get("certify", False):
        # left out when false: the digest of a sweep without the certificate is unchanged
        sim.pop("certify", None)
        if "certify_starts" in sim:
            raise fail(source, "[simulation] certify_starts is given but certify is not true")
    elif base.mode != "exact" or base.throttle != "cascade":
        raise fail(
            source,
            "[simulation] certify = true needs the scenario's controller in exact mode with the "
            f"cascade throttle, got mode={shorten(base.mode)}, throttle={shorten(base.throttle)}",
        )
    init = resolve_table(source, "initial", doc.get("initial", {}))

    raw_axes = doc.get("axes", {})
    if not raw_axes:
        raise fail(source, "[axes] is missing or empty: name at least one axis")
    axes = tuple(parse_axis(source, n, s) for n, s in flatten_axes(raw_axes))
    columns = [a.column for a in axes]
    if "k" in [a.name for a in axes] and "gains.k" in [a.name for a in axes]:
        raise fail(source, "axes 'k' and 'gains.k' are the same axis: keep one")
    if len(set(columns)) != len(columns):
        raise fail(source, f"an axis is given twice: {columns}")
    both = {"cable_angle_deg", "cable1_angle_deg", "cable2_angle_deg"} & set(columns)
    if "cable_angle_deg" in both and len(both) > 1:
        raise fail(source, "cable_angle_deg sets both cables: do not combine it with cable1/2")
    rates = {"cable_rate_rad_s", "cable1_rate_rad_s", "cable2_rate_rad_s"} & set(columns)
    if "cable_rate_rad_s" in rates and len(rates) > 1:
        raise fail(source, "cable_rate_rad_s sets both cables: do not combine it with cable1/2")
    if {"params", "plant"} <= {a.group for a in axes}:
        raise fail(source, "params.* sets the plant too: do not combine params.* and plant.*")

    rnd = doc.get("random", {})
    samples: int | None = None
    seed: int | None = None
    randoms = [a.name for a in axes if a.is_random]
    if randoms:
        draws = resolve_table(source, "random", rnd, note=f" (random axes: {', '.join(randoms)})")
        samples, seed = draws["samples"], draws["seed"]
    elif rnd:
        check_keys(source, "random", rnd, ("samples", "seed"))
        raise fail(source, "[random] is given but no axis is random (uniform or normal)")

    plot = resolve_table(source, "plot", doc.get("plot", {}))
    for key in ("x", "y"):
        if key in plot and plot[key] not in [a.name for a in axes] + columns:
            raise fail(source, f"[plot] {key} = {shorten(plot[key])} is not an axis of this sweep")

    _check_axis_values(source, base, axes)
    if init["relative_to"] == "reference" and "attitude_error_deg" in columns:
        n_ref = base.reference.evaluate(0.0, order=0)["n"][0]
        if np.linalg.norm(np.cross(init["attitude_axis"], n_ref)) < 1e-9 * np.linalg.norm(
            init["attitude_axis"]
        ):
            raise fail(
                source,
                f"[initial] attitude_axis {init['attitude_axis']} is along the bar's "
                f"reference direction n*(0) = {n_ref.tolist()}: rotating about it changes "
                "nothing; choose an axis normal to the bar",
            )

    definition = SweepDefinition(
        name=name,
        scenario=scenario,
        scenario_sha256=scenario_sha,
        overrides=tuple(overrides),
        t_final=t_final,
        simulation=sim,
        initial=init,
        axes=axes,
        samples=samples,
        seed=seed,
        description=description,
        plot=plot,
        scenario_text=scenario_text,
    )
    if sim["compiled"] == "auto":
        per = definition.n_runs / max(definition.n_structures, 1)
        sim["compiled"] = bool(per >= COMPILE_THRESHOLD)
    return definition


def _looks_like_file(name: str) -> bool:
    return name.endswith((".toml", ".json")) or os.sep in name or "/" in name


def _check_axis_values(source: str, base: Setup, axes: Sequence[Axis]) -> None:
    """Gains and parameters are validated on construction: try every grid value (and the
    bounds of a uniform axis) once here, so that a bad value is a usage error, not a row."""
    for a in axes:
        if a.group == "state":
            continue
        obj: Gains | SystemParams = base.gains if a.group == "gains" else base.params
        if not a.is_random:
            probe = a.values().tolist()
        else:
            probe = list(a.spec["uniform"]) if a.kind == "uniform" else []
        for v in probe:
            try:
                obj.replace(**{a.field: v})
            except (TypeError, ValueError) as exc:
                raise fail(
                    source, f"axis {a.name!r}: value {shorten(v)} is not allowed ({exc})"
                ) from exc


def _overrides(source: str, raw: Any) -> list[str]:
    """``[sweep] overrides``: a list of ``"key.path=value"`` or a table of them."""
    if isinstance(raw, list) and all(isinstance(x, str) for x in raw):
        return list(raw)
    if isinstance(raw, Mapping):
        flat: list[str] = []

        def walk(prefix: str, table: Mapping[str, Any]) -> None:
            for k, v in table.items():
                if isinstance(v, Mapping):
                    walk(f"{prefix}{k}.", v)
                else:
                    flat.append(f"{prefix}{k}={value_text(v)}")

        walk("", raw)
        return flat
    raise fail(
        source, f'[sweep] overrides must be a list of "key=value" or a table, got {shorten(raw)}'
    )
