"""``tetherbar doctor [--json]``: whether compiled mode works here, and what to install if not.

Checks, in order: the C compiler (``$CC``, else ``gcc`` or ``cc`` on ``PATH``: which, and its
version), the compiled-mode cache (where, writable, its size), a test compile (a tiny CasADi
function compiled in a temporary directory, loaded, called and compared with CasADi's
interpreter, timed), the versions of Python, NumPy, SciPy and CasADi, and the optional engines
(MuJoCo, RotorPy, Dask, imageio-ffmpeg), each imported. Every item that fails says what to
install or set.

Exit status: 0 when compiled mode works (a compiler is found and the test compile gives the
interpreter's values), 1 when it does not (``compiled=True`` then falls back to CasADi's
interpreter, :data:`tetherbar.symbolic.backend.FALLBACK_SPEED`). A cache that cannot be written
or a missing optional engine is reported as a warning and does not change the status.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ... import __version__
from ...symbolic.backend import (
    FALLBACK_SPEED,
    FastFunction,
    NoCompilerError,
    cache_problem,
    cache_root,
    compile_uncached,
    compiler_version,
    find_compiler,
)
from ..exits import EXIT_DOMAIN, EXIT_OK
from ._shared import Command

__all__ = ["COMMAND", "arguments", "run", "Check", "checks", "EXIT_NOT_COMPILED"]

#: Exit status when compiled mode does not work here (the status a run leaving the model's
#: domain has; doctor runs nothing, so the two never meet).
EXIT_NOT_COMPILED = EXIT_DOMAIN

#: What a status means; "failed" alone makes compiled mode not work.
STATUSES = ("ok", "warning", "missing", "skipped", "failed")

COMPILER_FIX = (
    "install a C compiler: apt install gcc (Debian, Ubuntu), dnf install gcc (Fedora), "
    "xcode-select --install (macOS) or conda install c-compiler; or set CC to one, e.g. "
    "CC=clang or CC='ccache gcc'"
)

COMMAND = Command(
    name="doctor",
    help="check that compiled mode works here (C compiler, cache, a test compile, versions)",
    description="Say whether compiled mode (tb.Controller(..., compiled=True)) works on this "
    "machine: the C compiler found ($CC, else gcc or cc on PATH) and its version, the "
    "compiled-mode cache ($TETHERBAR_CACHE, else $XDG_CACHE_HOME/tetherbar or "
    "~/.cache/tetherbar) and whether it is writable, a test compile (compiled, loaded, called "
    "and timed), the versions of Python, NumPy, SciPy and CasADi, and the optional engines "
    "(mujoco, rotorpy, dask, imageio-ffmpeg). Each failing item says what to install or set.",
    epilog="Exit status: 0 compiled mode works; 1 it does not (no C compiler, or the test "
    f"compile fails: compiled=True then runs in CasADi's interpreter, {FALLBACK_SPEED}). A "
    "cache that cannot be written or a missing optional engine is a warning (exit 0).",
)


@dataclass
class Check:
    """One line of the report: an item, its status (one of :data:`STATUSES`), what was found,
    what to do when it is not ok, and machine-readable facts (versions, paths, timings)."""

    name: str
    status: str
    detail: str
    fix: str = ""
    facts: dict[str, Any] = field(default_factory=dict)


def arguments(p: argparse.ArgumentParser) -> None:
    """The arguments of ``tetherbar doctor``."""
    p.add_argument("--json", action="store_true",
                   help="print the report as one JSON object: compiled_mode_works, "
                   "exit_status, and checks (name, status, detail, fix, facts)")  # fmt: skip


# --- the checks -------------------------------------------------------------------------------


def check_compiler() -> tuple[Check, tuple[str, ...] | None]:
    """The C compiler compiled mode uses, and its command (None when there is none)."""
    try:
        cc = find_compiler()
    except NoCompilerError as exc:
        return Check("C compiler", "failed", str(exc), COMPILER_FIX), None
    except ValueError as exc:
        fix = "set CC to a command line, e.g. CC=gcc or CC='ccache gcc', or unset it"
        return Check("C compiler", "failed", str(exc), fix), None
    path = shutil.which(cc[0]) or cc[0]
    version = compiler_version(cc)
    how = "$CC" if os.environ.get("CC", "").strip() else "PATH"
    detail = f"{' '.join(cc)} ({path}, from {how}): {version}"
    facts = {"command": list(cc), "path": path, "version": version}
    return Check("C compiler", "ok", detail, facts=facts), cc


def _size(root: Path) -> tuple[int, int]:
    """The libraries (``*.so``) in ``root`` and the bytes of every file below it."""
    libraries = total = 0
    for folder, _, files in os.walk(root):
        for name in files:
            try:
                total += os.stat(os.path.join(folder, name), follow_symlinks=False).st_size
            except OSError:
                continue
            libraries += folder == str(root) and name.endswith(".so")
    return libraries, total


def check_cache() -> Check:
    """Where the compiled libraries are kept, whether that directory can be used, its size."""
    root = cache_root()
    problem = cache_problem()  # creates the directory when it can
    facts: dict[str, Any] = {"path": str(root), "writable": problem is None}
    if problem is not None:
        fix = (
            "set TETHERBAR_CACHE to a directory of yours that only you can write "
            "(e.g. mkdir -m 700 ~/tetherbar-cache), or fix the permissions of this one"
        )
        return Check("cache", "warning", problem, fix, facts)
    libraries, total = _size(root)
    facts.update(libraries=libraries, bytes=total)
    detail = f"{root}: writable, {libraries} librar{'y' if libraries == 1 else 'ies'}, " + (
        f"{total / 1e6:.1f} MB"
    )
    return Check("cache", "ok", detail, facts=facts)


def _per_call_us(fn: Callable[[], Any], budget_s: float = 0.05) -> float:
    """The time of one call of ``fn``, us (as many calls as fit in about ``budget_s``)."""
    fn()
    n, elapsed = 1, 0.0
    while elapsed < budget_s:
        n *= 4
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        elapsed = time.perf_counter() - t0
    return elapsed / n * 1e6


def _test_function() -> ca.Function:
    """A graph of 600 arithmetic operations (about 0.1 s of gcc): large enough for the
    interpreter's cost per operation to show beside the cost of a call."""
    x = ca.SX.sym("x", 3)
    y = ca.sin(x)
    for _ in range(100):
        y = y * x + y[[1, 2, 0]] * 0.25 - x * 0.5
    return ca.Function("tetherbar_doctor", [x], [y])


def check_test_compile(cc: tuple[str, ...] | None) -> Check:
    """Compile, load and call a tiny CasADi function in a temporary directory (not the cache,
    so that the compiler really runs), and compare it with CasADi's interpreter."""
    if cc is None:
        return Check("test compile", "skipped", "not tried: no C compiler")
    function = _test_function()
    point = np.array([0.1, 0.2, 0.3])
    try:
        with tempfile.TemporaryDirectory(prefix="tetherbar-doctor-") as tmp:
            t0 = time.perf_counter()
            compiled = compile_uncached(function, Path(tmp))
            compile_s = time.perf_counter() - t0
            fast, slow = FastFunction(compiled), FastFunction(function)
            got, want = fast(point)[0], slow(point)[0]
            compiled_us = _per_call_us(lambda: fast.call_into(point))
            interpreted_us = _per_call_us(lambda: slow.call_into(point))
    except subprocess.CalledProcessError as exc:
        out = exc.stderr.decode(errors="replace").strip() if exc.stderr else ""
        last = out.splitlines()[-1][:200] if out else "no output"
        fix = (
            "the compiler runs but cannot build a shared library: install the C library "
            "headers (apt install build-essential, or libc6-dev), or set CC to a working "
            "compiler"
        )
        detail = f"{' '.join(cc)} exited with {exc.returncode}: {last}"
        return Check("test compile", "failed", detail, fix, {"stderr": out[-2000:]})
    except OSError as exc:
        where = f" ({exc.filename})" if exc.filename else ""
        fix = "set TMPDIR to a writable directory, or CC to a compiler that can be run"
        return Check("test compile", "failed", f"{exc.strerror or exc}{where}", fix)
    except RuntimeError as exc:  # built but not loadable
        fix = "set CC to a compiler for this machine's architecture and C library"
        return Check("test compile", "failed", f"the library cannot be loaded: {exc}"[:300], fix)
    if not np.allclose(got, want, rtol=1e-12, atol=1e-15):
        detail = f"compiled values {got.tolist()} differ from the interpreter's {want.tolist()}"
        return Check("test compile", "failed", detail, "set CC to another C compiler")
    facts = {"compile_s": compile_s, "call_us": compiled_us, "interpreted_call_us": interpreted_us}
    detail = (
        f"compiled and loaded in {compile_s:.2f} s; one call {compiled_us:.2f} us against "
        f"{interpreted_us:.2f} us in CasADi's interpreter, same values"
    )
    return Check("test compile", "ok", detail, facts=facts)


def _version(distribution: str, module: Any = None) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return str(getattr(module, "__version__", "unknown"))


#: The required packages: (shown name, import name, distribution).
REQUIRED = (
    ("NumPy", "numpy", "numpy"),
    ("SciPy", "scipy", "scipy"),
    ("CasADi", "casadi", "casadi"),
)

#: The optional engines: (shown name, module to import, distribution, extra, what it is for).
OPTIONAL = (
    ("mujoco", "mujoco", "mujoco", "mujoco", "the MuJoCo cross-check, tetherbar.crosscheck"),
    ("rotorpy", "rotorpy.vehicles.multirotor", "rotorpy", "rotorpy",
     "the RotorPy rigid-vehicle cross-check"),
    ("dask", "dask.distributed", "distributed", "dask", "sweeps on a Dask cluster, --scheduler"),
    ("imageio-ffmpeg", "imageio_ffmpeg", "imageio-ffmpeg", "video",
     "MP4 animations, tetherbar animate"),
)  # fmt: skip


def _import(module: str) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return importlib.import_module(module)


def check_python() -> Check:
    """The interpreter: its version and where it is."""
    version = platform.python_version()
    facts = {"version": version, "executable": sys.executable, "tetherbar": __version__}
    detail = f"{version} ({sys.executable}); tetherbar {__version__}"
    return Check("Python", "ok", detail, facts=facts)


def check_package(name: str, module: str, distribution: str) -> Check:
    """A required package: imported, and its version."""
    try:
        mod = _import(module)
    except Exception as exc:  # noqa: BLE001 - any import failure is the finding
        fix = f"pip install --force-reinstall {distribution} (or reinstall tetherbar)"
        return Check(name, "failed", f"does not import: {exc}"[:300], fix)
    version = _version(distribution, mod)
    return Check(name, "ok", version, facts={"version": version})


def check_engine(name: str, module: str, distribution: str, extra: str, purpose: str) -> Check:
    """An optional engine: installed or not, imported, its version (and ffmpeg's binary)."""
    fix = f"pip install 'tetherbar[{extra}]'"
    try:
        mod = _import(module)
    except ModuleNotFoundError as exc:
        top = module.split(".")[0]
        if exc.name is not None and top.startswith(exc.name.split(".")[0]):
            return Check(name, "missing", f"not installed (optional: {purpose})", fix)
        return Check(name, "warning", f"installed but does not import: {exc}"[:300], fix)
    except Exception as exc:  # noqa: BLE001 - an engine that fails on import, e.g. no OpenGL
        return Check(name, "warning", f"installed but does not import: {exc}"[:300], fix)
    version = _version(distribution, mod)
    facts: dict[str, Any] = {"version": version}
    detail = f"{version}, for {purpose}"
    if module == "imageio_ffmpeg":
        try:
            exe = mod.get_ffmpeg_exe()
        except Exception as exc:  # noqa: BLE001 - no ffmpeg binary
            return Check(name, "warning", f"{version}, but no ffmpeg binary: {exc}"[:300], fix,
                         facts)  # fmt: skip
        facts["ffmpeg"] = exe
        detail += f" (ffmpeg: {exe})"
    return Check(name, "ok", detail, facts=facts)


def checks() -> list[Check]:
    """Every check of ``tetherbar doctor``, in the order it prints them."""
    compiler, cc = check_compiler()
    out = [compiler, check_cache(), check_test_compile(cc), check_python()]
    out += [check_package(*row) for row in REQUIRED]
    out += [check_engine(*row) for row in OPTIONAL]
    return out


# --- the report -------------------------------------------------------------------------------


def _report(results: list[Check], works: bool) -> str:
    width = max(len(c.name) for c in results)
    head = (
        "compiled mode works here"
        if works
        else "compiled mode does NOT work here: compiled=True falls back to CasADi's "
        f"interpreter, {FALLBACK_SPEED}"
    )
    lines = [f"tetherbar doctor: {head}", ""]
    for c in results:
        lines.append(f"  {c.status:<8} {c.name:<{width}}  {c.detail}")
        if c.fix and c.status != "ok":
            lines.append(f"  {'':<8} {'':<{width}}  fix: {c.fix}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """The ``doctor`` command."""
    results = checks()
    works = not any(c.status == "failed" for c in results)
    status = EXIT_OK if works else EXIT_NOT_COMPILED
    if args.json:
        doc = {
            "compiled_mode_works": works,
            "exit_status": status,
            "checks": [asdict(c) for c in results],
        }
        print(json.dumps(doc, indent=2))
    else:
        print(_report(results, works))
    return status
