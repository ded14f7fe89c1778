"""Saving and loading a :class:`~tetherbar.SimulationResult` (one ``.npz`` file, lossless).

The archive holds one array per sampled field of the result (sample axis first) and ``meta``,
the JSON of the status, message, statistics and ``units``: each array's unit (SI; ``1`` for a
dimensionless one), or the units of its columns in layout order. A run with rigid vehicles
adds ``rigid_state`` (N, 48), ``torques`` (N, 2, 3) and ``rotation_drift`` (N,), and on the
rotor-level plant ``rotor_speeds`` (N, 2, 4).

:func:`load_result` checks what it reads before trusting it: a file that is not an ``.npz``
archive, a missing or unknown-shaped array, a wrong dtype, samples that disagree in number,
times that are not finite and increasing, or metadata that is not what :func:`save_result`
writes raise :class:`ResultFileError` naming the file and the field. Array shapes are read from
each array's header before its data, and a file whose arrays would take more than
:data:`MAX_BYTES` is refused, so that a small malicious archive cannot claim gigabytes.

>>> import tempfile, pathlib, tetherbar as tb
>>> s = tb.paper.setup("paper", t_final=0.05)
>>> res = tb.simulate(s.params, tb.Controller(s.params, s.gains, s.reference, mode="paper"),
...                   s.zbar0, s.t_final)
>>> path = save_result(res, pathlib.Path(tempfile.mkdtemp()) / "result.npz")
>>> back = load_result(path)
>>> back.status is res.status and bool((back.state == res.state).all())
True
"""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
import zlib
from pathlib import Path
from typing import IO, Any

import numpy as np

from .sim.result import SimulationResult, Status

__all__ = ["save_result", "load_result", "ResultFileError", "MAX_BYTES", "UNITS"]

#: Per array: the shapes allowed after the sample axis (vehicle loop first, then the fully
#: actuated loop), whether the array may be absent (``None`` in the result), and its unit as
#: written to ``meta["units"]``.
_LAYOUT: dict[str, tuple[tuple[tuple[int, ...], ...], bool, str]] = {
    "t": (((),), False, "s"),
    "state": (((30,), (24,)), False,
              "z = (p m, n 1, p1 m, p2 m, v m/s, omega rad/s, v1 m/s, v2 m/s), then r1, r2: 1"),
    "U": (((2,),), True, "N"),
    "omega_r": (((2, 3),), True, "rad/s"),
    "u": (((6,),), False, "N"),
    "tensions": (((2,),), False, "N"),
    "e_p": (((3,),), False, "m"),
    "theta": (((),), False, "rad"),
    "gamma": (((2,),), True, "rad"),
    "V": (((5,), (4,), (3,), (0,)), False, "V1..V5, each in its own unit (theory §5, §9.5)"),
    "W": (((5,), (4,), (3,), (0,)), False, "W1..W5: the unit of V_k per s"),
    "T_cl_norm": (((2,),), False, "N"),
    "n_dot_r": (((2,),), True, "1"),
    "constraint_drift": (((),), False, "m, 1 (largest entry of the manifold residual)"),
    "rigid_state": (((48,),), True,
                    "z as state (24), R1, R2 row-major (9 each): 1, Omega1, Omega2 body frame "
                    "(3 each): rad/s"),
    "torques": (((2, 3),), True, "N m (body frame)"),
    "rotation_drift": (((),), True, "1 (max |R_i^T R_i - I|)"),
    "rotor_speeds": (((2, 4),), True, "rad/s"),
}  # fmt: skip
#: Written together by a run with rigid vehicles (:class:`tetherbar.sim.rigid.RigidPlant`).
_RIGID = ("rigid_state", "torques", "rotation_drift")
#: The arrays of every run (those of rigid vehicles and rotors are ``None`` elsewhere).
_ARRAYS = tuple(k for k in _LAYOUT if k not in (*_RIGID, "rotor_speeds"))
#: Every array a result file may hold.
_ALL_ARRAYS = (*_ARRAYS, *_RIGID, "rotor_speeds")
#: The unit of every array, as written to ``meta["units"]``.
UNITS: dict[str, str] = {key: unit for key, (_, _, unit) in _LAYOUT.items()}
#: The largest total size of the arrays of a result file that :func:`load_result` reads, bytes.
MAX_BYTES = 2**31
#: What reading a damaged archive member may raise.
_READ_ERRORS = (ValueError, OSError, EOFError, RuntimeError, NotImplementedError, zlib.error,
                zipfile.BadZipFile)  # fmt: skip
#: The largest ``meta`` entry (the JSON of status, message and statistics), characters.
_MAX_META_CHARS = 10_000_000


class ResultFileError(ValueError):
    """A file that is not a result written by :func:`save_result`.

    Attributes
    ----------
    path : Path
        The file.
    key : str or None
        The field (array or ``meta`` entry) that is wrong; None for the file as a whole.
    """

    def __init__(self, path: Path, message: str, key: str | None = None) -> None:
        where = f"{path}: {key}: " if key else f"{path}: "
        super().__init__(where + message)
        self.path = path
        self.key = key


def save_result(result: SimulationResult, path: str | Path) -> Path:
    """Write every field of ``result`` to ``path`` (``.npz``); returns the path."""
    path = Path(path)
    arrays = {k: getattr(result, k) for k in _ALL_ARRAYS if getattr(result, k) is not None}
    meta = {
        "status": result.status.name,
        "message": result.message,
        "t_event": result.t_event,
        "wall_time_s": result.wall_time_s,
        "mode": result.mode,
        "stats": result.stats,
        "d_i": None if result.d_i is None else list(result.d_i),
        "units": {k: UNITS[k] for k in arrays},
    }
    np.savez_compressed(path, meta=np.array(json.dumps(meta)), **arrays)
    return path


def _header(f: IO[bytes]) -> tuple[tuple[int, ...], np.dtype[Any]]:
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
    elif version == (2, 0):
        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
    else:
        raise ValueError(f"unsupported .npy format version {version}")
    return tuple(shape), dtype


def _show_shape(shape: tuple[int, ...]) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _expected_shapes(key: str, n: int) -> str:
    return " or ".join(_show_shape((n, *tail)) for tail in _LAYOUT[key][0])


def _check_meta(path: Path, text: str) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultFileError(
            path, f"not JSON ({exc.msg} at character {exc.pos})", "meta"
        ) from None
    if not isinstance(meta, dict):
        raise ResultFileError(path, f"expected a JSON object, got {type(meta).__name__}", "meta")
    status = meta.get("status")
    if not isinstance(status, str) or status not in Status.__members__:
        shown = status if not isinstance(status, str) else status[:80]
        raise ResultFileError(
            path, f"expected one of {', '.join(Status.__members__)}, got {shown!r}", "meta.status"
        )
    checks: dict[str, tuple[type | tuple[type, ...], bool, str]] = {
        "message": (str, False, "a string"),
        "t_event": ((int, float), True, "a number or null"),
        "wall_time_s": ((int, float), False, "a number"),
        "mode": (str, False, "a string"),
        "stats": (dict, False, "an object"),
    }
    for name, (types, nullable, what) in checks.items():
        if name not in meta:
            if name == "stats":
                continue
            raise ResultFileError(path, "missing", f"meta.{name}")
        value = meta[name]
        if (value is None and nullable) or (
            isinstance(value, types) and not isinstance(value, bool)
        ):
            continue
        raise ResultFileError(path, f"expected {what}, got {type(value).__name__}", f"meta.{name}")
    d_i = meta.get("d_i")
    if d_i is not None and not (
        isinstance(d_i, list) and len(d_i) == 2
        and all(isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d)
                for d in d_i)
    ):  # fmt: skip
        raise ResultFileError(
            path, f"expected two finite numbers (d1, d2 in m) or null, got {str(d_i)[:80]}",
            "meta.d_i",
        )  # fmt: skip
    units = meta.get("units")  # absent in files written before units were recorded
    if units is not None and not (
        isinstance(units, dict) and all(isinstance(u, str) for u in units.values())
    ):
        raise ResultFileError(
            path, f"expected an object of unit strings by array, got {str(units)[:80]}",
            "meta.units",
        )  # fmt: skip
    return meta


def load_result(path: str | Path) -> SimulationResult:
    """Read a result written by :func:`save_result`.

    Raises
    ------
    ResultFileError
        (a ``ValueError``) The file is not such a result; the message names the file and the
        field.
    OSError
        The file cannot be read (missing, a directory, no permission).
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(21, "is a directory, expected a result .npz file", str(path))
    with open(path, "rb"):  # the OSError of a missing or unreadable file, as it is
        pass
    if not zipfile.is_zipfile(path):
        raise ResultFileError(path, "not a result file written by tetherbar (not an .npz archive)")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as exc:
        raise ResultFileError(path, f"not a result file written by tetherbar ({exc})") from None
    with zf:
        members = {name[:-4]: name for name in zf.namelist() if name.endswith(".npy")}
        if "meta" not in members:
            raise ResultFileError(
                path, "missing (not a result file written by tetherbar.results.save_result)",
                "meta",
            )  # fmt: skip
        headers: dict[str, tuple[tuple[int, ...], np.dtype[Any]]] = {}
        for key in ("meta", *_ALL_ARRAYS):
            if key not in members:
                if key != "meta" and not _LAYOUT[key][1]:
                    raise ResultFileError(path, "missing array", key)
                continue
            try:
                with zf.open(members[key]) as f:
                    headers[key] = shape, dtype = _header(f)
                    offset = f.tell()
            except _READ_ERRORS as exc:
                raise ResultFileError(path, f"not a readable array ({exc})", key) from None
            if zf.getinfo(members[key]).file_size < offset + math.prod(shape) * dtype.itemsize:
                raise ResultFileError(
                    path, f"truncated: its header announces shape {_show_shape(shape)}", key
                )
        _check_headers(path, headers)
        values: dict[str, Any] = {}
        for key in headers:
            try:
                with zf.open(members[key]) as f:
                    values[key] = np.lib.format.read_array(f, allow_pickle=False)
            except _READ_ERRORS as exc:
                raise ResultFileError(path, f"not a readable array ({exc})", key) from None
    meta = _check_meta(path, str(values.pop("meta")))
    fields: dict[str, Any] = {k: None for k in _ALL_ARRAYS}
    fields.update({k: np.asarray(v, dtype=np.float64) for k, v in values.items()})
    t = fields["t"]
    if not np.all(np.isfinite(t)):
        raise ResultFileError(path, "sample times must be finite", "t")
    if t.size > 1 and np.any(np.diff(t) < 0):
        raise ResultFileError(path, "sample times must not decrease", "t")
    names = {f.name for f in dataclasses.fields(SimulationResult)}
    fields.update({k: v for k, v in meta.items() if k in names and k != "status"})
    fields["status"] = Status[meta["status"]]
    if fields["t_event"] is not None and not math.isfinite(fields["t_event"]):
        fields["t_event"] = None
    fields.setdefault("stats", {})
    if fields.get("d_i") is not None:
        fields["d_i"] = tuple(fields["d_i"])
    return SimulationResult(**fields)


def _check_headers(path: Path, headers: dict[str, tuple[tuple[int, ...], np.dtype[Any]]]) -> None:
    """Dtypes, shapes and total size, from the arrays' headers (no data read yet)."""
    shape, dtype = headers["meta"]
    if shape != () or dtype.kind != "U":
        raise ResultFileError(
            path, f"expected a text entry, got an array of shape {_show_shape(shape)} and "
            f"dtype {dtype}", "meta",
        )  # fmt: skip
    if dtype.itemsize > 4 * _MAX_META_CHARS:
        raise ResultFileError(path, f"{dtype.itemsize // 4} characters: too long", "meta")
    t_shape = headers["t"][0]
    if len(t_shape) != 1:
        raise ResultFileError(path, f"expected shape (N,), got {_show_shape(t_shape)}", "t")
    n = t_shape[0]
    total = 0
    for key, (shape, dtype) in headers.items():
        if key == "meta":
            continue
        if dtype.kind not in "fiu" or dtype.hasobject:
            raise ResultFileError(path, f"expected real numbers (float64), got dtype {dtype}", key)
        allowed = _LAYOUT[key][0]
        if not shape or shape[0] != n or tuple(shape[1:]) not in allowed:
            raise ResultFileError(
                path, f"expected shape {_expected_shapes(key, n)} (N = len(t) = {n}), got "
                f"{_show_shape(shape)}", key,
            )  # fmt: skip
        total += math.prod(shape) * 8
    if total > MAX_BYTES:
        raise ResultFileError(
            path, f"its arrays would take {total / 2**30:.3g} GiB ({n} samples): more than "
            f"the {MAX_BYTES / 2**30:g} GiB a result file may hold",
        )  # fmt: skip
    vehicle = headers["state"][0][1:] == (30,)
    for key in ("V", "W"):
        if headers[key][0][1:] != (0,) and (headers[key][0][1:] in ((4,), (5,))) != vehicle:
            raise ResultFileError(
                path, f"shape {_show_shape(headers[key][0])} does not match state's "
                f"{_show_shape(headers['state'][0])} (V, W have 4 columns with 30 state "
                "columns, 5 for rigid vehicles, 3 with 24)", key,
            )  # fmt: skip
    present = [key for key in _RIGID if key in headers]
    if present and len(present) != len(_RIGID):
        missing = next(key for key in _RIGID if key not in headers)
        raise ResultFileError(
            path, f"missing array: a run with rigid vehicles writes {', '.join(_RIGID)} "
            f"together, found only {', '.join(present)}", missing,
        )  # fmt: skip
    if present and not vehicle:
        raise ResultFileError(
            path, f"rigid vehicles need state with 30 columns (zbar), got "
            f"{_show_shape(headers['state'][0])}", "rigid_state",
        )  # fmt: skip
    if "rotor_speeds" in headers and not present:
        raise ResultFileError(
            path, "rotor speeds without rigid_state: only a run with rigid vehicles on the "
            "rotor-level plant writes them", "rotor_speeds",
        )  # fmt: skip
