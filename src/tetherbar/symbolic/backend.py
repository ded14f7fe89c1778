"""The CasADi backend: evaluating formulas on arrays, fast calls, compiled C and its cache.

A formula is a Python function ``f(params, *args)`` of CasADi column vectors. Called on symbols
it builds an expression (that is how the controller differentiates through the model); called
through :func:`evaluate` on arrays it runs a CasADi ``Function`` built once from the same code.
:func:`dispatch` does either, by the type of its arguments: it is what the NumPy front ends
(:mod:`tetherbar.model`, :mod:`tetherbar.transforms`) call.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import functools
import hashlib
import os
import shlex
import shutil
import stat
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..state import as_float_array, check_vector

__all__ = [
    "is_symbolic",
    "evaluate",
    "dispatch",
    "stack_pairs",
    "compiled",
    "densified",
    "bind",
    "reciprocal_form",
    "shared_subexpressions",
    "compile_structure",
    "compile_bound",
    "FastFunction",
    "compile_function",
    "compile_uncached",
    "cache_lock",
    "cache_problem",
    "compiler_problem",
    "cache_root",
    "find_compiler",
    "compiler_version",
    "NoCompilerError",
    "COMPILERS",
    "FALLBACK_SPEED",
    "INSTALL_HINT",
]


def is_symbolic(*args: Any) -> bool:
    """True when any argument is a CasADi symbolic expression."""
    return any(isinstance(a, ca.SX | ca.MX) for a in args)


@functools.lru_cache(maxsize=256)
def compiled(formula: Callable[..., Any], params: Any, sizes: tuple[int, ...]) -> ca.Function:
    """The CasADi ``Function`` of ``formula(params, *args)`` for arguments of the given sizes."""
    args = [ca.SX.sym(f"a{i}", n) for i, n in enumerate(sizes)]
    out = formula(params, *args)
    outs = list(out) if isinstance(out, tuple | list) else [out]
    return ca.Function("f" + formula.__name__.replace("__", "_").strip("_"), args, outs)


def evaluate(
    formula: Callable[..., Any], params: Any, arrays: Sequence[NDArray[np.float64]]
) -> Any:
    """Evaluate ``formula`` on flat float arrays; returns flat arrays (a tuple if several)."""
    f = compiled(formula, params, tuple(int(a.shape[0]) for a in arrays))
    res = f.call([ca.DM(a) for a in arrays])
    outs = [np.asarray(r, dtype=float).ravel() for r in res]
    return outs[0] if len(outs) == 1 else tuple(outs)


def dispatch(
    formula: Callable[..., Any], params: Any, named: Sequence[tuple[str, Any, Any]]
) -> Any:
    """``formula(params, *values)``: an expression for symbols, flat arrays for numbers.

    ``named`` lists ``(name, value, sizes)`` per argument; numeric values are checked with
    :func:`tetherbar.state.check_vector` (the message names the argument).
    """
    values = [v for _, v, _ in named]
    if is_symbolic(*values):
        return formula(params, *values)
    arrays = [check_vector(name, v, sizes) for name, v, sizes in named]
    return evaluate(formula, params, arrays)


def stack_pairs(name: str, value: Any, *, check: bool = False) -> Any:
    """A per-vehicle pair of 3-vectors, (2, 3) or (6,), as one stacked (6,) vector.

    Symbols pass through (a (2, 3) matrix is stacked row by row). With ``check``, a numeric
    value must be finite and the message of a non-numeric one names ``name``.
    """
    if is_symbolic(value):
        return ca.vec(value.T) if value.shape == (2, 3) else value
    if not check:
        arr = np.asarray(value, dtype=float)
    else:
        arr = as_float_array(name, value, "a numeric array of shape (2, 3)")
    if arr.shape not in ((2, 3), (6,)):
        raise ValueError(f"{name} must have shape (2, 3) or (6,), got shape {arr.shape}")
    return check_vector(name, arr.reshape(6), 6) if check else arr.reshape(6)


def densified(function: ca.Function) -> ca.Function:
    """``function`` with structural zeros of its outputs made explicit (dense outputs)."""
    if all(function.sparsity_out(i).is_dense() for i in range(function.n_out())):
        return function
    ins = function.sx_in()
    outs = function.call(ins)
    return ca.Function(
        function.name(), ins, [ca.densify(o) for o in outs], function.name_in(),
        function.name_out(),
    )  # fmt: skip


def bind(function: ca.Function, values: Any) -> ca.Function:
    """``function`` with its last input fixed to ``values``: a function of the other inputs,
    under the same names, that calls ``function`` (a compiled graph of ``(t, s, p)`` stays one
    library shared by every ``p``; the call costs about 0.5 us more)."""
    n = function.n_in() - 1
    ins = [ca.MX.sym(function.name_in(i), function.sparsity_in(i)) for i in range(n)]
    outs = function.call([*ins, ca.DM(np.asarray(values, dtype=float))])
    return ca.Function(
        function.name(), ins, outs, function.name_in()[:n], function.name_out()
    )  # fmt: skip


def shared_subexpressions(fn: ca.Function) -> ca.Function:
    """``fn`` with its repeated subexpressions computed once (CasADi's ``cse``: the paper's
    closed loop has 12,778 instructions, 5,784 after it, 156 sines of the same angle among
    them); the same operations on the same values, so the same results to the bit."""
    if not hasattr(ca, "cse") or not fn.is_a("SXFunction"):
        return fn
    ins = fn.sx_in()
    outs = [ca.cse(o) for o in fn.call(ins)]
    return ca.Function(fn.name(), ins, outs, fn.name_in(), fn.name_out())


def reciprocal_form(function: ca.Function) -> tuple[ca.Function, ca.Function]:
    """An SX ``function`` whose last input ``p`` holds numbers (parameters, gains), rewritten
    for speed: every division by a quantity of ``p`` alone becomes a product by its
    reciprocal, an extra number computed once per ``p``.

    Returns ``(function_q, derive)``: ``function_q`` takes ``q = derive(p)`` (``p``, then the
    reciprocals) in place of ``p``. With the numbers folded in, CasADi computes such quotients
    of constants once, when it builds the graph; with the numbers an input, the paper's closed
    loop and monitor divide by them 204 times per call, 12% of a call (1.12 against 1.00 us on
    the paper's 30-s circle), 4% after this rewrite. ``x * (1/b)`` may differ from ``x / b``
    in the last bit (the runs agree with the SciPy path to 5e-13). The algorithm is rebuilt
    instruction by instruction, the same operations elsewhere; a function that is not SX is
    returned as it is, with the identity as ``derive``.
    """
    n = function.n_in()
    ins = function.mx_in() if not function.is_a("SXFunction") else function.sx_in()
    as_it_is = (function, ca.Function("derive", [ins[-1]], [ins[-1]]))
    if not function.is_a("SXFunction") or n == 0:
        return as_it_is
    if any(function.instruction_id(k) == ca.OP_CALL for k in range(function.n_instructions())):
        return as_it_is  # calls of other functions: their inputs are not those of one operation
    work: dict[int, Any] = {}
    only_p: dict[int, bool] = {}
    outs = [ca.SX(function.sparsity_out(i)) for i in range(function.n_out())]
    reciprocals: list[tuple[Any, Any]] = []
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        i, o = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]], only_p[o[0]] = ins[i[0]].nz[i[1]], i[0] == n - 1
        elif op == ca.OP_OUTPUT:
            outs[o[0]].nz[o[1]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]], only_p[o[0]] = ca.SX(function.instruction_constant(k)), True
        elif op == ca.OP_DIV and only_p[i[1]] and not only_p[i[0]]:
            r = ca.SX.sym(f"r{len(reciprocals)}")  # a symbol: CasADi folds x * (1/b) back
            reciprocals.append((r, 1.0 / work[i[1]]))
            work[o[0]], only_p[o[0]] = work[i[0]] * r, False
        else:
            args = [work[j] for j in i if j >= 0]
            work[o[0]] = (ca.SX.binary(op, args[0], args[1]) if len(args) == 2
                          else ca.SX.unary(op, args[0]))  # fmt: skip
            only_p[o[0]] = all(only_p[j] for j in i if j >= 0)
    p = ins[-1]
    q = ca.vertcat(p, *(r for r, _ in reciprocals))
    derive = ca.Function("derive", [p], [ca.vertcat(p, *(d for _, d in reciprocals))])
    rewritten = ca.Function(
        function.name(), [*ins[:-1], q], outs, function.name_in(), function.name_out()
    )  # fmt: skip
    return rewritten, derive


_STRUCTURES: dict[Any, tuple[ca.Function, ca.Function]] = {}
_STRUCTURES_LOCK = threading.Lock()


_PLAIN: dict[Any, ca.Function] = {}


def compile_structure(key: Any, build: Callable[[], ca.Function]) -> ca.Function:
    """:func:`compile_function` of ``build()``, once per ``key`` and process: for graphs whose
    numbers are an input (``key`` their structure), so that a controller with other numbers
    costs neither the code generation nor the loading again (the disk cache spares the
    compiler only). :func:`compile_bound` also rewrites the divisions by numbers and binds."""
    with _STRUCTURES_LOCK:
        found = _PLAIN.get(key)
        if found is None:
            found = _PLAIN[key] = compile_function(build())
        return found


def compile_bound(key: Any, build: Callable[[], ca.Function], values: Any) -> ca.Function:
    """``build()`` (a function whose last input ``p`` holds numbers) compiled once per ``key``
    and process (:func:`reciprocal_form`, then :func:`compile_function`), bound to ``values``
    (:func:`bind`): graphs of one structure (``key``) with other numbers cost neither the code
    generation nor the loading again (the disk cache spares the compiler only)."""
    with _STRUCTURES_LOCK:
        found = _STRUCTURES.get(key)
        if found is None:
            function, derive = reciprocal_form(build())
            found = _STRUCTURES[key] = (compile_function(function), derive)
    function, derive = found
    return bind(function, np.asarray(derive(np.asarray(values, dtype=float)), dtype=float))


class FastFunction:
    """A CasADi ``Function`` called through its buffer interface, without per-call conversion.

    CasADi's ordinary call from Python costs about 30 to 60 us in argument conversion alone;
    writing into preallocated NumPy buffers costs about 2 us. Not thread-safe: each thread or
    process makes its own. Returns copies of the outputs, so results stay valid.
    """

    def __init__(self, function: ca.Function) -> None:
        function = densified(function)
        self.function = function
        self._buffer, self._trigger = function.buffer()
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._res = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))  # type: ignore[arg-type]
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))  # type: ignore[arg-type]

    def __call__(self, *args: Any) -> tuple[NDArray[np.float64], ...]:
        for buf, a in zip(self._args, args, strict=True):
            buf[:] = a
        self._trigger()
        return tuple(r.copy() for r in self._res)

    def call_into(self, *args: Any) -> list[NDArray[np.float64]]:
        """Like calling, but returns the internal output buffers (overwritten by the next call)."""
        for buf, a in zip(self._args, args, strict=True):
            buf[:] = a
        self._trigger()
        return self._res


# --- the compiled-mode cache ---------------------------------------------------------------
#
# Layout of the cache directory: ``NAME_KEY.so`` (the shared library of one graph, KEY a hash
# of its C source, the compiler and the flags) and ``NAME_KEY.so.sha256`` (the SHA-256 of that
# library, written after it). A library is loaded only when its checksum matches, so a file
# truncated by a crash or a full disk is compiled again instead of killing the process with a
# bus error. Both files are written under a private temporary name inside the cache directory
# itself (one filesystem: the rename is atomic and never crosses devices) and renamed into
# place; concurrent processes compiling the same graph each write their own files and the last
# rename wins, with identical content. ``locks/`` holds the lock files of :func:`cache_lock`.

#: Suffix of the checksum file written next to each cached library.
CHECKSUM_SUFFIX = ".sha256"

#: The C compilers looked for on ``PATH``, in this order, when ``$CC`` is not set.
COMPILERS = ("gcc", "cc")

#: How much slower compiled mode is in CasADi's interpreter, the fallback without a compiler.
#: Measured (2 shared cores, noisy) in one process as ``compiled=False`` (the same code path as
#: the fallback, which also loses the compiled engine of :mod:`tetherbar.sim.compiled`) against
#: ``compiled=True``: the paper's 30-s exact circle at rtol 1e-10 took 1.40 s against 26 ms of
#: CPU (x53, median of 3; 1078 steps, 16,208 evaluations each); on SciPy's integrator alone
#: (``engine="scipy"``) 1.43 s against 0.22 s (x6.4); one call of the closed loop's right-hand
#: side 19 us against 1.4 us (x13).
FALLBACK_SPEED = "about 50 times slower (the paper's 30-s circle: 1.4 s instead of 26 ms)"

#: What to do when compiled mode has no working compiler.
INSTALL_HINT = (
    "install one (apt install gcc, dnf install gcc, xcode-select --install, or conda install "
    "c-compiler) or set CC; `tetherbar doctor` checks the setup"
)

_state_lock = threading.Lock()
_warned: set[str] = set()
_private_dir: Path | None = None
_PACKAGE_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep


def _outside_stacklevel() -> int:
    """The ``stacklevel`` of a warning issued by the caller that names the first frame outside
    tetherbar (the user's ``tb.Controller(...)`` line, not a line of the package)."""
    level, frame = 1, sys._getframe(1)
    while frame.f_back is not None and os.path.abspath(frame.f_code.co_filename).startswith(
        _PACKAGE_DIR
    ):
        frame, level = frame.f_back, level + 1
    return level


def _warn_once(topic: str, message: str) -> None:
    """One warning per topic and process (a sweep compiles dozens of graphs), one line, shown
    at the first caller outside tetherbar."""
    with _state_lock:
        if topic in _warned:
            return
        _warned.add(topic)
    warnings.warn(" ".join(message.split()), RuntimeWarning, stacklevel=_outside_stacklevel())


def _fallback_message(why: str) -> str:
    return (
        f"{why}: compiled=True falls back to CasADi's interpreter, {FALLBACK_SPEED}; {INSTALL_HINT}"
    )


def _interpreter_fallback(why: str) -> None:
    """Say once per process that compiled functions run in CasADi's interpreter, and why."""
    _warn_once("interpreter", _fallback_message(why))


def cache_root() -> Path:
    """The compiled-mode cache directory (not created): ``$TETHERBAR_CACHE``, else
    ``$XDG_CACHE_HOME/tetherbar``, else ``~/.cache/tetherbar``."""
    root = os.environ.get("TETHERBAR_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "tetherbar"
    )
    return Path(root)


def _cache_dir() -> Path:
    """The cache directory, created (mode 0700) if missing.

    Raises
    ------
    OSError
        It cannot be created, or it is not safe to load code from: not a directory, owned by
        another user, or writable by every user (anyone could plant a library in it).
    """
    path = cache_root()
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    st = os.stat(path)
    if not stat.S_ISDIR(st.st_mode):
        raise NotADirectoryError(errno.ENOTDIR, "not a directory", str(path))
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        raise PermissionError(errno.EPERM, "owned by another user", str(path))
    if st.st_mode & stat.S_IWOTH:
        raise PermissionError(errno.EPERM, "writable by every user (chmod o-w)", str(path))
    return path


def _private_cache() -> Path:
    """A directory of this process only, removed at exit: the fallback for an unusable cache."""
    global _private_dir
    with _state_lock:
        if _private_dir is None:
            _private_dir = Path(tempfile.mkdtemp(prefix="tetherbar-cache-"))
            atexit.register(shutil.rmtree, _private_dir, ignore_errors=True)
        return _private_dir


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _verified(lib: Path) -> bool:
    """True when ``lib`` exists and matches the checksum written next to it."""
    try:
        expected = Path(str(lib) + CHECKSUM_SUFFIX).read_text(encoding="ascii").strip()
        return len(expected) == 64 and _sha256_file(lib) == expected
    except (OSError, UnicodeDecodeError):
        return False


@functools.lru_cache(maxsize=8)
def _compiler_identity(cc: tuple[str, ...]) -> str:
    """The first line of ``cc --version`` (part of the cache key: a new compiler recompiles)."""
    try:
        proc = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError, ValueError):
        return "unknown"
    lines = (proc.stdout or proc.stderr).splitlines()
    return lines[0].strip() if lines else "unknown"


def compiler_version(cc: Sequence[str]) -> str:
    """The first line of ``cc --version``, or ``"unknown"`` when it does not run."""
    return _compiler_identity(tuple(cc))


class NoCompilerError(RuntimeError):
    """No C compiler for compiled mode: ``$CC``'s program, or none of :data:`COMPILERS`, is
    on ``PATH``."""


def find_compiler() -> tuple[str, ...]:
    """The C compiler command of compiled mode: ``$CC`` split as a shell would
    (``CC="ccache gcc"``), else the first of :data:`COMPILERS` found on ``PATH``.

    Raises
    ------
    ValueError
        ``$CC`` is not a command line (an unclosed quote).
    NoCompilerError
        The program ``$CC`` names, or every one of :data:`COMPILERS`, is not on ``PATH``.
    """
    raw = os.environ.get("CC", "").strip()
    try:
        cc = tuple(shlex.split(raw)) if raw else ()
    except ValueError as exc:
        raise ValueError(f"CC={raw[:80]!r} cannot be split into a command ({exc})") from exc
    if cc:
        if shutil.which(cc[0]) is None:
            raise NoCompilerError(
                f"the C compiler CC={raw[:80]!r} was not found ({cc[0][:80]!r} is not an "
                "executable file, nor a program on PATH)"
            )
        return cc
    for name in COMPILERS:
        if shutil.which(name) is not None:
            return (name,)
    raise NoCompilerError(f"no C compiler found (looked for {', '.join(COMPILERS)} on PATH)")


#: A work directory of a build older than this was left by a killed process, s.
_STALE_S = 3600.0


def _remove_stale(directory: Path, lib_name: str) -> None:
    """Remove work directories of this library left by processes killed while compiling."""
    now = time.time()
    for work in directory.glob(f".{lib_name}.*"):
        with contextlib.suppress(OSError):
            if now - work.stat().st_mtime > _STALE_S:
                shutil.rmtree(work)


def _build(directory: Path, lib_name: str, text: str, cc: Sequence[str], flags: Sequence[str]
           ) -> Path:  # fmt: skip
    """Compile ``text`` into ``directory/lib_name`` and its checksum file; return the library.

    Everything is written in a temporary directory inside ``directory`` (same filesystem),
    then renamed into place: the library first, then its checksum.

    Raises
    ------
    OSError
        ``directory`` is not writable (the caller falls back), or the compiler is missing.
    subprocess.CalledProcessError
        The compiler failed.
    """
    _remove_stale(directory, lib_name)
    work = Path(tempfile.mkdtemp(prefix=f".{lib_name}.{os.getpid()}.", dir=directory))
    try:
        source = work / (lib_name.removesuffix(".so") + ".c")
        source.write_text(text)
        out = work / lib_name
        cmd = [*cc, *flags, "-shared", "-fPIC", source.name, "-o", out.name, "-lm"]
        subprocess.run(cmd, check=True, capture_output=True, cwd=work)
        checksum = work / (lib_name + CHECKSUM_SUFFIX)
        checksum.write_text(_sha256_file(out) + "\n", encoding="ascii")
        lib = directory / lib_name
        os.replace(out, lib)
        os.replace(checksum, Path(str(lib) + CHECKSUM_SUFFIX))
        return lib
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _c_source(function: ca.Function) -> str:
    """CasADi's C code of ``function`` (one file, no header)."""
    gen = ca.CodeGenerator(f"{function.name()}.c", {"with_header": False})
    gen.add(function)
    if hasattr(gen, "dump"):
        return str(gen.dump())
    with tempfile.TemporaryDirectory() as tmp:  # older CasADi: through a file
        gen.generate(tmp + "/")
        return (Path(tmp) / f"{function.name()}.c").read_text()


def _within(filename: Any, directory: Path) -> bool:
    return filename is not None and Path(os.fsdecode(filename)).is_relative_to(directory)


def compile_function(function: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """The same function as compiled C (CasADi code generation and the system's C compiler).

    Measured on the paper's 30-s exact circle: the closed loop's right-hand side costs 1.4 us
    per call compiled against 19 us in CasADi's virtual machine, and the whole run 0.22 s
    against 1.43 s (:data:`FALLBACK_SPEED`). The shared library is cached on disk
    (:func:`cache_root`) under a hash of its C source (the graph), CasADi's version, the
    compiler (:func:`find_compiler`: ``$CC``, split as a shell would, else ``gcc`` or ``cc``
    on ``PATH``, and its ``--version``) and the flags, so a graph is compiled once (about 3 s)
    and loaded in milliseconds afterwards. A cached library is loaded only when its SHA-256
    matches the one recorded when it was written; otherwise it is compiled again, and so is
    one that matches but cannot be loaded.

    Falls back, with one warning per process, to a temporary directory of this process when
    the cache cannot be written (read-only, or not a directory of this user's), and to the
    uncompiled function, with one warning per process naming the cost
    (:data:`FALLBACK_SPEED`), when no C compiler is found or compiling fails.
    """
    function = densified(function)
    name = function.name()
    try:
        cc = find_compiler()
    except (ValueError, NoCompilerError) as exc:
        _interpreter_fallback(str(exc))
        return function
    text = _c_source(function)
    identity = "\0".join((ca.__version__, *cc, _compiler_identity(cc), *flags))
    key = hashlib.sha256(text.encode() + b"\0" + identity.encode()).hexdigest()[:20]
    lib_name = f"{name}_{key}.so"

    def interpreted(why: str) -> ca.Function:
        _interpreter_fallback(f"could not compile {name} with {shlex.join(cc)} ({why})")
        return function

    candidates: list[Path | None] = []
    try:
        candidates.append(_cache_dir())
    except OSError as exc:
        _warn_once(
            "cache",
            f"the compiled-mode cache {cache_root()} cannot be used ({exc.strerror or exc}); "
            "compiling into a temporary directory of this process instead (set "
            "TETHERBAR_CACHE to a writable directory of yours to keep the libraries)",
        )
    candidates.append(None)  # this process's own directory
    for candidate in candidates:
        private = candidate is None
        try:
            directory = _private_cache() if candidate is None else candidate
        except OSError as exc:
            return interpreted(f"no writable temporary directory: {exc}")
        lib = directory / lib_name
        if _verified(lib):
            try:
                return ca.external(name, str(lib))
            except RuntimeError as exc:  # checksum right but no library (another machine's?)
                _warn_once("load", f"could not load {lib} ({_first_line(exc)}); compiling it "
                           "again")  # fmt: skip
        try:
            lib = _build(directory, lib_name, text, cc, flags)
        except subprocess.CalledProcessError as exc:
            err = exc.stderr.decode(errors="replace").strip()[-400:] if exc.stderr else ""
            return interpreted(f"exit {exc.returncode}: {err}")
        except OSError as exc:
            if private or not _within(exc.filename, directory):
                return interpreted(str(exc))  # e.g. the compiler cannot run: no directory helps
            _warn_once(
                "cache",
                f"the compiled-mode cache {directory} is not writable "
                f"({exc.strerror or exc}); compiling into a temporary directory of this "
                "process instead (set TETHERBAR_CACHE to a writable directory to keep "
                "the libraries)",
            )
            continue
        try:
            return ca.external(name, str(lib))
        except RuntimeError as exc:  # just built and not loadable: this compiler's output
            if private:
                return interpreted(f"cannot load {lib}: {_first_line(exc)}")
            _warn_once("load", f"could not load {lib} ({_first_line(exc)}); compiling into a "
                       "temporary directory of this process instead")  # fmt: skip
    return function  # not reached: the private directory either returns or falls back


def _first_line(exc: BaseException, limit: int = 200) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0][:limit] if lines else type(exc).__name__


def compile_uncached(
    function: ca.Function, directory: Path, flags: tuple[str, ...] = ("-O2",)
) -> ca.Function:
    """``function`` compiled into ``directory`` and loaded, bypassing the cache and every
    fallback: what ``tetherbar doctor`` tries, to report the compiler's own error.

    Raises
    ------
    ValueError
        ``$CC`` is not a command line (:func:`find_compiler`).
    NoCompilerError
        No C compiler is found (:func:`find_compiler`).
    subprocess.CalledProcessError
        The compiler failed (its output is in ``stderr``).
    OSError
        ``directory`` is not writable, or the compiler cannot be run.
    RuntimeError
        The library it built cannot be loaded.
    """
    function = densified(function)
    cc = find_compiler()
    lib = _build(Path(directory), f"{function.name()}.so", _c_source(function), cc, flags)
    return ca.external(function.name(), str(lib))


def cache_problem() -> str | None:
    """Why compiled functions cannot be kept in the cache directory, or None when they can.

    A process that will not compile itself (a sweep's main process, whose workers compile and
    hide their warnings) calls it to say once why every worker compiles for itself.
    """
    try:
        directory = _cache_dir()
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=directory)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return (
            f"the compiled-mode cache {cache_root()} cannot be used ({exc.strerror or exc}): "
            "each process compiles into a temporary directory of its own (set TETHERBAR_CACHE "
            "to a writable directory of yours to keep the libraries)"
        )
    return None


def compiler_problem() -> str | None:
    """Why compiled mode would run in CasADi's interpreter (no C compiler, or ``$CC`` unusable),
    in the one line :func:`compile_function` warns with, or None when a compiler is found.

    For a process that does not compile itself (a sweep's main process, whose workers' warnings
    are silenced), as :func:`cache_problem`.
    """
    try:
        find_compiler()
    except (ValueError, NoCompilerError) as exc:
        return _fallback_message(str(exc))
    return None


@contextlib.contextmanager
def cache_lock(key: str) -> Iterator[None]:
    """Hold an exclusive lock named by ``key`` across the processes of this user.

    The lock file lives in ``locks/`` of the cache directory, is created with mode 0600 and
    opened with ``O_NOFOLLOW`` (a symbolic link planted there is refused, not followed).
    Without a usable cache directory, or off POSIX, nothing is locked: the callers use it to
    avoid duplicate work, never for correctness.
    """
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    digest = hashlib.sha256(key.encode()).hexdigest()[:24]
    try:
        locks = _cache_dir() / "locks"
        locks.mkdir(mode=0o700, exist_ok=True)
        fd = os.open(
            locks / f"{digest}.lock",
            os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0),
            0o600,
        )
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def compile_library(name: str, text: str, flags: tuple[str, ...] = ("-O2",)) -> Path:
    """The shared library of the C source ``text``, from the compile cache.

    As :func:`compile_function` keeps a CasADi graph's library (and under the same key: the
    source, CasADi's version, the compiler and its ``--version``, the flags; written, then
    renamed into place with its checksum, loaded only when the checksum matches), for C that
    is not one CasADi function: the compiled engine's closed loop and DOP853 driver
    (:mod:`tetherbar.sim.compiled`). Processes building the same library wait for each other
    (:func:`cache_lock`). A cache that cannot be written falls back, with one warning, to this
    process's temporary directory.

    Raises
    ------
    RuntimeError
        No C compiler (:class:`NoCompilerError`), ``$CC`` is not a command line, or the
        compiler failed on ``text`` (the end of its output is in the message).
    """
    try:
        cc = find_compiler()
    except ValueError as exc:
        raise RuntimeError(str(exc)) from exc
    identity = "\0".join((ca.__version__, *cc, _compiler_identity(cc), *flags))
    key = hashlib.sha256(text.encode() + b"\0" + identity.encode()).hexdigest()[:20]
    lib_name = f"{name}_{key}.so"
    candidates: list[Path | None] = []
    try:
        candidates.append(_cache_dir())
    except OSError as exc:
        _warn_once("cache", f"the compiled-mode cache {cache_root()} cannot be used "
                   f"({exc.strerror or exc}); compiling into a temporary directory of this "
                   "process instead")  # fmt: skip
    candidates.append(None)
    for candidate in candidates:
        directory = _private_cache() if candidate is None else candidate
        lib = directory / lib_name
        with cache_lock(lib_name):
            if _verified(lib):
                return lib
            try:
                return _build(directory, lib_name, text, cc, flags)
            except subprocess.CalledProcessError as exc:
                err = exc.stderr.decode(errors="replace").strip()[-400:] if exc.stderr else ""
                raise RuntimeError(
                    f"{shlex.join(cc)} failed on {name} (exit {exc.returncode}): {err}"
                ) from exc
            except OSError as exc:
                if candidate is None or not _within(exc.filename, directory):
                    raise RuntimeError(f"could not compile {name}: {exc}") from exc
                _warn_once("cache", f"the compiled-mode cache {directory} is not writable "
                           f"({exc.strerror or exc}); compiling into a temporary directory of "
                           "this process instead")  # fmt: skip
    raise AssertionError("not reached: the private directory returns or raises")
