"""The exact-mode controller as self-contained C (CasADi code generation, theory §6 and §8).

:func:`export_c` writes the vehicle command ``(t, zbar) -> (U, omega_r, margins)`` of step 4
(theory §6) and the fully actuated law ``ucl(t, z)`` (theory §5.4) as C99 that needs nothing but
``libm``: CasADi generates the graphs the :class:`~tetherbar.Controller` evaluates, and a small
hand-written wrapper gives them plain signatures and turns the domain margins into a return
code. Parameters, gains and the reference trajectory are constants of the generated code.

Files written to ``out_dir`` (``NAME`` is the ``name`` argument):

- ``NAME.h``: the interface, with the state layout, units, outputs, return codes and the
  parameters, gains and reference baked in;
- ``NAME.c``: the wrapper (``NAME_vehicle_command``, ``NAME_fully_actuated``);
- ``NAME_casadi.c``, ``NAME_casadi.h``: CasADi's generated code;
- ``README.txt``: how to compile and call it.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import inspect
import re
import shutil
import subprocess
import tempfile
import textwrap
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import casadi as ca

from . import __version__
from .control.controller import DOMAIN_TOLERANCE, Controller
from .control.torque import TorqueController
from .params import STEP5_GAINS, Gains, SystemParams, describe
from .reference import PoseReference
from .sim.margins import CONTROLLER_MARGINS, Margin
from .state import Z_SIZE, ZBAR, ZBAR_SIZE, shorten

__all__ = ["export_c", "C_FLAGS"]

#: The flags the generated code is tested with (no warning may appear).
C_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")

_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,47}")

#: Units of the state blocks (theory §2.2).
_STATE_DOC = {
    "p": ("bar position (centre of mass), world frame", "m"),
    "n": ("bar direction, unit vector (from the centre of mass towards d > 0)", "-"),
    "p1": ("vehicle 1 position", "m"),
    "p2": ("vehicle 2 position", "m"),
    "v": ("bar velocity", "m/s"),
    "omega": ("bar angular velocity (perpendicular to n)", "rad/s"),
    "v1": ("vehicle 1 velocity", "m/s"),
    "v2": ("vehicle 2 velocity", "m/s"),
    "r1": ("vehicle 1 thrust direction, unit vector", "-"),
    "r2": ("vehicle 2 thrust direction, unit vector", "-"),
}


def export_c(
    controller: Controller | TorqueController,
    out_dir: str | Path,
    *,
    name: str = "tetherbar_controller",
    compiler: str | None = None,
) -> list[Path]:
    """Write the exact-mode controller as self-contained C; return the files written.

    Parameters
    ----------
    controller : Controller or TorqueController
        An exact-mode controller (``mode="exact"``): paper mode's finite differences are a
        reproduction device, not a controller to fly, and are not exported. A
        :class:`~tetherbar.TorqueController` (step 5, theory §9) is exported as
        ``NAME_torque_command(t, x[48], U, tau, margins)`` instead (see
        :func:`tetherbar.export_torque.export_torque_c`).
    out_dir : str or Path
        Directory to write to (created if missing); existing files of the same names are
        replaced.
    name : str
        Prefix of the files and of every C symbol, a C identifier of at most 48 characters.
    compiler : str, optional
        A C compiler (``"gcc"``, a path): when given, the written files are compiled with it
        under :data:`C_FLAGS` as a check, and the export fails if they do not compile without
        a warning or if the compiler is not found.

    Returns
    -------
    list of Path
        ``NAME.h``, ``NAME.c``, ``NAME_casadi.c``, ``NAME_casadi.h``, ``README.txt``.

    Raises
    ------
    TypeError
        ``controller`` is not a :class:`~tetherbar.Controller` or a
        :class:`~tetherbar.TorqueController`.
    ValueError
        The controller is in paper mode, ``name`` is not a C identifier, or ``compiler`` is
        not found.
    RuntimeError
        ``compiler`` given and the code does not compile cleanly with it.

    Notes
    -----
    The C entry points evaluate the same CasADi graphs as
    :meth:`Controller.vehicle_command` and :meth:`Controller.fully_actuated` (densified, so
    every output entry is written), and agree with them to rounding (to the last bit with
    gcc and glibc on x86-64; the tests assert ``1e-12`` relative). The reference
    ``p*(t), n*(t)`` is part of those graphs: to change it, or any parameter or gain, export
    again.

    Examples
    --------
    >>> import tempfile, tetherbar as tb
    >>> from tetherbar.export import export_c
    >>> s = tb.paper.setup("exact")
    >>> ctrl = tb.Controller(s.params, s.gains, s.reference, mode="exact")
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     [p.name for p in export_c(ctrl, tmp)]
    ['tetherbar_controller.h', 'tetherbar_controller.c', 'tetherbar_controller_casadi.c', \
'tetherbar_controller_casadi.h', 'README.txt']
    """
    if isinstance(controller, TorqueController):
        from .export_torque import export_torque_c

        return export_torque_c(controller, out_dir, name=name, compiler=compiler)
    if not isinstance(controller, Controller):
        raise TypeError(
            "controller must be a tetherbar.Controller or a tetherbar.TorqueController, got "
            f"{type(controller).__name__}"
        )
    if controller.mode != "exact":
        raise ValueError(
            f"export_c exports exact mode only, got a controller in mode {controller.mode!r}; "
            "build it with Controller(..., mode='exact')"
        )
    check_name(name)
    cc = find_compiler(compiler)
    cs = f"{name}_casadi"
    casadi_c, casadi_h = generate_casadi(
        cs,
        [_dense_renamed(controller.graphs.vehicle, f"{cs}_vehicle"),
         _dense_renamed(controller.graphs.ucl_checked, f"{cs}_ucl")],
    )  # fmt: skip
    info = _Info(controller, name, hashlib.sha256(casadi_c.encode()).hexdigest())
    files = {
        f"{name}.h": _header(info),
        f"{name}.c": _wrapper(info),
        f"{cs}.c": casadi_c,
        f"{cs}.h": casadi_h,
        "README.txt": _readme(info),
    }
    return write_files(out_dir, files, cc)


def check_name(name: object) -> None:
    """Raise ``ValueError`` unless ``name`` is a C identifier of at most 48 characters."""
    if not isinstance(name, str) or not _IDENTIFIER.fullmatch(name):
        raise ValueError(
            f"name must be a C identifier of at most 48 characters (letters, digits, '_', not "
            f"starting with a digit), got {shorten(name)}"
        )


def find_compiler(compiler: str | None) -> str | None:
    """The full path of ``compiler`` (``None`` stays ``None``); ``ValueError`` if not found."""
    if compiler is None:
        return None
    found = shutil.which(compiler) if isinstance(compiler, str) and compiler else None
    if found is None:
        raise ValueError(
            f"compiler {shorten(compiler)} not found (not an executable on PATH nor a path to "
            "one): install a C99 compiler (e.g. gcc) or pass compiler=None to skip the check"
        )
    return found


def generate_casadi(cs: str, functions: Sequence[ca.Function]) -> tuple[str, str]:
    """CasADi's generated ``cs.c`` (unused parameters silenced) and ``cs.h`` for ``functions``."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{cs}.c", {"with_header": True})
        for f in functions:
            gen.add(f)
        gen.generate(tmp + "/")
        casadi_c = _silence_unused_parameters((Path(tmp) / f"{cs}.c").read_text())
        casadi_h = (Path(tmp) / f"{cs}.h").read_text()
    return casadi_c, casadi_h


def write_files(out_dir: str | Path, files: dict[str, str], compiler: str | None) -> list[Path]:
    """Write ``files`` (name -> text) into ``out_dir`` (created); with ``compiler``, compile
    every ``.c`` under :data:`C_FLAGS` (``-c``, into a temporary directory) as a check."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fname, text in files.items():
        path = out / fname
        path.write_text(text)
        written.append(path)
    if compiler is not None:
        with tempfile.TemporaryDirectory() as tmp:
            for src in (p for p in written if p.suffix == ".c"):
                proc = subprocess.run(
                    [compiler, *C_FLAGS, "-I", str(out), "-c", str(src), "-o",
                     str(Path(tmp) / (src.stem + ".o"))],
                    capture_output=True, text=True,
                )  # fmt: skip
                if proc.returncode != 0 or proc.stderr.strip():
                    raise RuntimeError(
                        f"{src.name} does not compile cleanly with {compiler} "
                        f"{' '.join(C_FLAGS)}: {shorten(proc.stderr, 400)}"
                    )
    return written


# --- code generation helpers ------------------------------------------------------------------


def _dense_renamed(function: ca.Function, name: str, *, cse: bool = False) -> ca.Function:
    """``function`` under ``name`` with every output dense (structural zeros written as 0).

    With ``cse``, structurally identical subexpressions are computed once (``casadi.cse``):
    the same operations on the same operands, so the same values to the last bit, in fewer
    instructions (a third of them for step 5's graph, whose directional derivatives repeat
    step 4's terms)."""
    ins = function.sx_in()
    outs = [ca.densify(o) for o in function.call(ins)]
    if cse:
        outs = ca.cse(outs)
    return ca.Function(name, ins, outs, function.name_in(), function.name_out())


_DEFINITION = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )?[A-Za-z_][\w\s\*]*?\b\w+\((.+)\) \{$")


def _silence_unused_parameters(source: str) -> str:
    """Add ``(void)param;`` for each parameter a generated function does not use (``-Wextra``).

    CasADi's generated functions keep a fixed signature (``iw``, ``w``, ``mem``) whether or not
    they use it, which ``-Wunused-parameter`` reports. The casts change nothing else.
    """
    lines = source.splitlines()
    out: list[str] = []
    for k, line in enumerate(lines):
        out.append(line)
        m = _DEFINITION.match(line)
        if not m or m.group(1).strip() == "void":
            continue
        end = next((j for j in range(k + 1, len(lines)) if lines[j] == "}"), len(lines))
        body = "\n".join(lines[k + 1 : end])
        params = [p.strip().split("*")[-1].split()[-1] for p in m.group(1).split(",")]
        unused = [p for p in params if not re.search(rf"\b{re.escape(p)}\b", body)]
        if unused:
            out.append("  " + " ".join(f"(void){p};" for p in unused))
    return "\n".join(out) + "\n"


class _Info:
    """What the header, the wrapper and the README say about one export."""

    def __init__(self, controller: Controller, name: str, digest: str) -> None:
        self.name = name
        self.NAME = name.upper()
        self.cs = f"{name}_casadi"
        self.controller = controller
        self.digest = digest
        self.date = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
        self.casadi_version = ca.__version__


def _g(x: float) -> str:
    """The shortest decimal that reads back as the same double (and no negative zero)."""
    return repr(float(x) + 0.0)


#: Characters written as they are into a generated C comment: printable ASCII but the
#: backslash (escaped, so that a comment line never ends in a line splice).
_COMMENT_SAFE = frozenset(chr(c) for c in range(0x20, 0x7F)) - {"\\"}


def _comment_text(value: object, limit: int = 200) -> str:
    """``value`` as text that is inert inside a C block comment, on one line.

    User strings (a reference's name, its class, its docstring, its ``describe()``) go into
    the generated header's comments. Everything outside printable ASCII is escaped (``\\n``,
    ``\\x1b``, ``\\u00e9``), so no newline, NUL or other control character reaches the
    source; ``*/`` and ``/*`` are broken apart (``* /``, ``/ *``) so the comment can be neither
    closed nor nested (``-Wcomment``), and ``??`` becomes ``? ?`` (no trigraph). A preprocessor
    directive such as ``#include`` in the text stays inside the comment: directives are not
    recognised there. Longer texts are cut to ``limit`` characters, marked ``...``.
    """
    text = str(value)
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    out = []
    for ch in text:
        if ch in _COMMENT_SAFE:
            out.append(ch)
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ord(ch) < 0x100:
            out.append(f"\\x{ord(ch):02x}")
        elif ord(ch) < 0x10000:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(f"\\U{ord(ch):08x}")
    safe = "".join(out)
    safe = safe.replace("*/", "* /").replace("/*", "/ *")
    while "??" in safe:
        safe = safe.replace("??", "? ?")
    return safe


def _reference_lines(controller: Controller) -> list[str]:
    ref = controller.reference
    desc = ref.describe()
    kind = _comment_text(desc.get("kind", getattr(ref, "name", "custom")))
    params = ", ".join(
        _comment_text(f"{k} = {_g(v) if isinstance(v, float) else v}")
        for k, v in desc.items()
        if k != "kind"
    )
    cls = _comment_text(type(ref).__name__, 80)
    lines = [f"Reference: {cls} ({kind}{', ' + params if params else ''})."]
    if type(ref) is not PoseReference:  # the library's kinds say what they are
        doc = inspect.getdoc(type(ref)) or ""
        summary = doc.split("\nParameters\n")[0].replace("``", "")
        for paragraph in summary.split("\n\n"):
            text = _comment_text(" ".join(paragraph.split()), 2000)
            lines += ["  " + ln for ln in textwrap.wrap(text, 86)]
    at0 = ref.evaluate(0.0, order=0)
    p0 = ", ".join(_g(v) for v in at0["p"][0])
    n0 = ", ".join(_g(v) for v in at0["n"][0])
    lines.append(f"  At t = 0: p* = ({p0}) m, n* = ({n0}).")
    return lines


def _field_lines(
    values: Any, cls: type, names: tuple[str, ...] | None = None, skip: tuple[str, ...] = ()
) -> list[str]:
    """One line per field (of ``names``, all by default, less ``skip``): name, value, and its
    meaning and unit from the field's metadata."""
    chosen = [f.name for f in fields(values)] if names is None else list(names)
    return [f"  {n:<9} = {_g(getattr(values, n)):<22}  {describe(cls, n)}"
            for n in chosen if n not in skip]  # fmt: skip


def _constants_comment(info: _Info) -> str:
    c = info.controller
    lines = [
        "Baked-in constants (a change to any of them needs a new export):",
        "",
        "System parameters (tetherbar.SystemParams, docs/theory.md section 2.1):",
    ]
    lines += _field_lines(c.params, SystemParams)
    lines += ["", "Gains of steps 1 to 4 (tetherbar.Gains, docs/theory.md section 10.4):"]
    lines += _field_lines(c.gains, Gains, skip=STEP5_GAINS)
    lines += [""]
    lines += _reference_lines(c)
    lines += [
        "  The reference is part of the generated graph: p*(t), n*(t) and their derivatives",
        "  (to order 5, exact, by automatic differentiation) are computed from t inside the",
        "  code. There is no reference input; t is the reference's own time.",
        "",
        "Mode: exact (every derivative exact, full step-4 law with its backstepping term, yaw",
        f"removed from omega_r). Throttle law: {c.throttle!r}"
        + (" (U_i = (n_i . ucl_i)/(n_i . r_i), eq. 45)." if c.throttle == "cascade"
           else " (U_i = r_i . ucl_i, a baseline that does not keep the cascade)."),
    ]  # fmt: skip
    wp = c.well_posedness
    lines.append(
        f"Well-posedness (docs/theory.md section 7, eq. 32) for these gains and reference: "
        f"{'holds' if wp.ok else 'FAILS'} (rigorous slack {wp.rigorous_slack:.3g} m/s^2)."
    )
    return "\n".join(lines)


def _layout_comment() -> str:
    rows = []
    for block, (meaning, unit) in _STATE_DOC.items():
        s = getattr(ZBAR, block)
        rows.append(f"  zbar[{s.start:2d}..{s.stop - 1:2d}]  {block:<6} {meaning} [{unit}]")
    return "\n".join(rows)


def _margin_flags(N: str) -> str:
    """The return-code flags of the controller's margins (:mod:`tetherbar.sim.margins`)."""
    return "\n".join(
        f"#define {N}_{f'{m.c_flag} {1 << k}':<20}/* {m.c_text} */"
        for k, m in enumerate(CONTROLLER_MARGINS)
    )


def _margin_checks(N: str, rows: Sequence[Margin]) -> str:
    """The C tests of ``rows`` on the margins ``m`` (in the order of ``rows``)."""

    def bound(m: Margin) -> str:
        return "0.0" if m.threshold == 0.0 else f"{N}_DOMAIN_TOLERANCE"

    return "\n".join(
        f"  if (!(m[{k}] > {bound(m)})) status |= {N}_{m.c_flag};" for k, m in enumerate(rows)
    )


def _work_arrays(N: str, cs: str, function: str) -> str:
    """The C declarations of the arguments, results and work arrays of the generated CasADi
    ``function`` (sized by its ``_SZ_*`` macros, at least one element each)."""
    rows = [("const casadi_real *", "arg", "ARG"), ("casadi_real *", "res", "RES"),
            ("casadi_int ", "iw", "IW"), ("casadi_real ", "w", "W")]  # fmt: skip
    return "\n".join(
        f"  {ctype}{var}[{N}_AT_LEAST_1({cs}_{function}_SZ_{size})];" for ctype, var, size in rows
    )


def _comment(text: str) -> str:
    return "/*\n" + "\n".join((" * " + ln).rstrip() for ln in text.splitlines()) + "\n */"


def _header(info: _Info) -> str:
    n, N = info.name, info.NAME
    tol = _g(DOMAIN_TOLERANCE)
    doc = f"""{n}.h
The tetherbar pose-tracking controller (Pereira and Dimarogonas) for a bar carried by two
quadrotors on cables, exact mode, as self-contained C99 (needs only libm).

Generated by tetherbar {__version__} with CasADi {info.casadi_version} on {info.date}.
SHA-256 of {info.cs}.c: {info.digest}
The mathematics: tetherbar's docs/theory.md sections 2.2 (state layout), 5.4 (ucl),
6 (vehicle laws), 8 (exact mode).

Units: SI throughout, world frame with z up, gravity -g e3. Time t in seconds.

STATE zbar (30 doubles, docs/theory.md section 2.2; z = zbar[0..23] is the fully actuated state):
{_layout_comment()}
The state must lie on the constraint manifold: |n| = 1, p_i = p + d_i n + l_i n_i with
|n_i| = 1 (taut cables), and velocities tangent to it (as tetherbar.transforms.
admissible_state builds them; tetherbar's simulator projects onto it, docs/theory.md section 2.3).
The cable directions are n_i = (p_i - p - d_i n)/l_i. |r_i| = 1.

{n}_vehicle_command(t, zbar, U, omega_r, margins)
  (tetherbar's Controller.vehicle_command, docs/theory.md section 6; t in s, zbar as above):
  U[2]        thrusts U1, U2 along r1, r2, N (U_i r_i is the force vehicle i produces).
  omega_r[6]  angular velocities of r1, r2 (2x3 row-major: omega_r1 = omega_r[0..2],
              omega_r2 = omega_r[3..5]), rad/s, world frame, without yaw (perpendicular to
              r_i). Integrate r_i' = omega_ri x r_i, or hand them to the attitude loop.
  margins[6]  the law's domain margins: n1.r1, n2.r2 (-), |T1cl|, |T2cl| (N, the desired
              cable forces), |ucl1|, |ucl2| (N, the desired vehicle forces). May be NULL.

{n}_fully_actuated(t, z, ucl, margins)
  (tetherbar's Controller.fully_actuated, docs/theory.md section 5.4):
  z[24]       the fully actuated state, zbar[0..23].
  ucl[6]      vehicle forces ucl1 = ucl[0..2], ucl2 = ucl[3..5], N, world frame.
  margins[2]  |T1cl|, |T2cl|, N. May be NULL.

RETURN CODE: 0 inside the domain of the law; otherwise a bitwise OR of the flags
{N}_*
below (negative: CasADi's evaluation failed). The outputs are written in every case (NaN
for a non-finite input) but are meaningless when the code is not 0.

WHAT THE CALLER MUST DO outside the domain:
  n_i . r_i <= 0 ({N}_THROTTLE_1, _2):
    vehicle i thrusts at or below the plane normal to its cable; the throttle
    U_i = (n_i . ucl_i)/(n_i . r_i) is undefined. Do not apply U or omega_r: hand
    vehicle i to a fallback (e.g. its own attitude/hover controller turning r_i towards
    n_i) and return to this law only once n_i . r_i is clearly positive.
  |T_icl| <= {tol} N ({N}_CABLE_FORCE_1, _2)
  or |ucl_i| <= {tol} N ({N}_VEHICLE_FORCE_1, _2):
    a desired force vanished, so its direction (the desired cable or thrust direction) is
    undefined. The commanded bar acceleration or the separation k asks more than the
    cables can give: stop (fallback/hover) and lower the gains or |k|, or start closer to
    the reference.
  The law also assumes taut cables (positive tensions); it does not check them. A slack
  cable takes the system off the model; treat it like the cases above.
  Any margin that approaches its bound (e.g. n_i . r_i below 0.1) is a warning sign.

{_constants_comment(info)}

Reentrant: no global state, work arrays on the stack (sizes from {info.cs}.h)."""
    return f"""{_comment(doc)}
#ifndef {N}_H
#define {N}_H

#ifdef __cplusplus
extern "C" {{
#endif

#define {N}_TETHERBAR_VERSION "{__version__}"
#define {N}_CASADI_VERSION "{info.casadi_version}"
#define {N}_GENERATED "{info.date}"

/* Sizes and offsets of the state (docs/theory.md section 2.2). */
#define {N}_ZBAR_SIZE {ZBAR_SIZE}
#define {N}_Z_SIZE {Z_SIZE}
{_index_macros(N)}

/* A desired force at or below this norm (N) counts as vanished. */
#define {N}_DOMAIN_TOLERANCE {tol}

/* Return codes (bit flags; 0 = inside the domain). */
#define {N}_OK 0
{_margin_flags(N)}
#define {N}_NONFINITE_INPUT 64  /* t or the state has a NaN or an infinity */
#define {N}_NONFINITE_OUTPUT 128 /* an output is NaN or infinite */
#define {N}_EVAL_FAILED (-1)    /* CasADi's evaluation reported an error */

/* Thrusts and thrust-direction angular velocities (docs/theory.md section 6).
   margins may be NULL. */
int {n}_vehicle_command(double t, const double zbar[{ZBAR_SIZE}], double U[2],
                        double omega_r[6], double margins[6]);

/* The fully actuated law ucl(t, z) (docs/theory.md section 5.4). margins may be NULL. */
int {n}_fully_actuated(double t, const double z[{Z_SIZE}], double ucl[6], double margins[2]);

#ifdef __cplusplus
}} /* extern "C" */
#endif

#endif /* {N}_H */
"""


def _index_macros(N: str) -> str:
    return "\n".join(
        f"#define {N}_IDX_{block.upper()} {getattr(ZBAR, block).start}" for block in _STATE_DOC
    )


def _c_call(
    n: str,
    N: str,
    cs: str,
    graph: str,
    state: tuple[str, int | str],
    outputs: tuple[tuple[str, int], ...],
    margins: int | str,
    extra_res: str = "",
) -> str:
    """The common part of an entry point: a non-finite input fills every output with NaN and
    returns ``NONFINITE_INPUT``; else ``(t, state)`` go to the generated ``graph``, the outputs
    and the margins ``m`` come back, and a failed evaluation returns ``EVAL_FAILED``."""
    name, size = state
    fills = "".join(f"    {n}_fill_nan({out}, {k});\n" for out, k in outputs)
    results = "".join(f"  res[{j}] = {out};\n" for j, (out, _) in enumerate(outputs))
    return (
        f"  if (!isfinite(t) || !{n}_all_finite({name}, {size})) {{\n{fills}"
        f"    if (margins != NULL) {n}_fill_nan(margins, {margins});\n"
        f"    return {N}_NONFINITE_INPUT;\n  }}\n"
        f"  arg[0] = &t;\n  arg[1] = {name};\n{results}  res[{len(outputs)}] = m;\n{extra_res}"
        f"  if ({cs}_{graph}(arg, res, iw, w, 0) != 0) return {N}_EVAL_FAILED;"
    )


def _c_helpers(n: str, N: str) -> str:
    """The wrapper's includes and its two static helpers (finite check, NaN fill), prefixed."""
    return f"""#include <math.h>
#include <stddef.h>

/* Work arrays of at least one element (C forbids arrays of size 0). */
#define {N}_AT_LEAST_1(n) ((n) > 0 ? (n) : 1)

static int {n}_all_finite(const double *x, int size) {{
  int i;
  for (i = 0; i < size; ++i) {{
    if (!isfinite(x[i])) return 0;
  }}
  return 1;
}}

static void {n}_fill_nan(double *x, int size) {{
  int i;
  for (i = 0; i < size; ++i) x[i] = NAN;
}}
"""


def _wrapper(info: _Info) -> str:
    n, N, cs = info.name, info.NAME, info.cs
    return f"""/* {n}.c: plain entry points over CasADi's generated {cs}.c (see {n}.h).
 * Generated by tetherbar {__version__} on {info.date}. */
#include "{n}.h"
#include "{cs}.h"

{_c_helpers(n, N)}
int {n}_vehicle_command(double t, const double zbar[{ZBAR_SIZE}], double U[2],
                        double omega_r[6], double margins[6]) {{
{_work_arrays(N, cs, "vehicle")}
  double m[6];
  int i, status = {N}_OK;
{_c_call(n, N, cs, "vehicle", ("zbar", ZBAR_SIZE), (("U", 2), ("omega_r", 6)), 6)}
  if (margins != NULL) {{
    for (i = 0; i < 6; ++i) margins[i] = m[i];
  }}
  /* The same tests as Controller.vehicle_command (NaN margins fail them too). */
{_margin_checks(N, CONTROLLER_MARGINS)}
  if (!{n}_all_finite(U, 2) || !{n}_all_finite(omega_r, 6)) status |= {N}_NONFINITE_OUTPUT;
  return status;
}}

int {n}_fully_actuated(double t, const double z[{Z_SIZE}], double ucl[6], double margins[2]) {{
{_work_arrays(N, cs, "ucl")}
  double m[2];
  int status = {N}_OK;
{_c_call(n, N, cs, "ucl", ("z", Z_SIZE), (("ucl", 6),), 2)}
  if (margins != NULL) {{
    margins[0] = m[0];
    margins[1] = m[1];
  }}
{_margin_checks(N, [m for m in CONTROLLER_MARGINS if m.name.endswith("cl_norm")])}
  if (!{n}_all_finite(ucl, 6)) status |= {N}_NONFINITE_OUTPUT;
  return status;
}}
"""


def _readme(info: _Info) -> str:
    n, cs = info.name, info.cs
    flags = " ".join(C_FLAGS)
    return f"""tetherbar controller as C: {n}
{"=" * (26 + len(n))}

Generated by tetherbar {__version__} (CasADi {info.casadi_version}) on {info.date}.
The exact-mode pose-tracking controller of Pereira and Dimarogonas for a bar carried by two
quadrotors on cables, with its parameters, gains and reference trajectory baked in (listed
in {n}.h). C99, no dependency beyond the C maths library (libm), no global
state.

Files
-----
{n}.h          the interface: state layout, units, outputs, codes, constants
{n}.c          the two entry points (wrapper over the generated code)
{cs}.c   CasADi's generated code (about 400 kB; 3 s to compile at -O2)
{cs}.h   its declarations and work sizes

Compile
-------
Into an object file each (tested without warnings with {flags}):

    gcc {flags} -c {cs}.c
    gcc {flags} -c {n}.c
    gcc {flags} my_program.c {n}.o {cs}.o -lm -o my_program

Or as a shared library:

    gcc -std=c99 -O2 -fPIC -shared {n}.c {cs}.c -lm -o lib{n}.so

Do not use -ffast-math (or -ffinite-math-only): the domain checks rely on NaN comparisons
and isfinite. The code is plain C99 (tested with gcc); keep casadi_real = double (the
default: the wrapper passes double arrays). Resources measured with gcc 12 -O2 on x86-64:
about 110 kB of code, 5.5 kB of stack per vehicle-command call, no heap, no static data
written; about 2 us per vehicle-command call on a server core (benchmarks/c_latency.py).

Call
----
    #include "{n}.h"

    double zbar[30];  /* p, n, p1, p2, v, omega, v1, v2, r1, r2: see {n}.h */
    double U[2], omega_r[6], margins[6];
    int code = {n}_vehicle_command(t, zbar, U, omega_r, margins);
    if (code != 0) {{
      /* outside the law's domain: do not apply U, omega_r; see {n}.h */
    }}

    double ucl[6];
    /* the fully actuated law, z = zbar[0..23] */
    code = {n}_fully_actuated(t, zbar, ucl, NULL);

The results agree with tetherbar's Controller.vehicle_command and Controller.fully_actuated
(the same graphs) to rounding; tetherbar's tests assert 1e-12 relative.
"""
