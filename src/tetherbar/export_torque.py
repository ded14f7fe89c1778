"""Step 5's torque-level law as self-contained C (theory §9), the rigid-vehicle side of
:func:`tetherbar.export.export_c`.

:func:`export_torque_c` writes ``NAME_torque_command(t, x[48], U, tau, margins)``, the C of
:meth:`TorqueController.torque_command`: CasADi generates the graph ``TorqueGraphs.torque``
and a small wrapper turns the domain margins (step 4's and the heading margins) into a return
code. Parameters, gains (step 5's included), vehicle inertias, the reference and the desired
headings are constants of the code. The files are those of :func:`~tetherbar.export.export_c`:
``NAME.h``, ``NAME.c``, ``NAME_casadi.c``, ``NAME_casadi.h``, ``README.txt``.
"""

from __future__ import annotations

import hashlib
import inspect
from pathlib import Path

import numpy as np

from . import __version__
from .control.controller import DOMAIN_TOLERANCE
from .control.torque import TorqueController
from .export import (
    _STATE_DOC,
    C_FLAGS,
    _c_call,
    _c_helpers,
    _comment,
    _comment_text,
    _constants_comment,
    _dense_renamed,
    _field_lines,
    _g,
    _Info,
    _margin_checks,
    _margin_flags,
    _work_arrays,
    check_name,
    find_compiler,
    generate_casadi,
    write_files,
)
from .params import STEP5_GAINS, Gains
from .sim.margins import CONTROLLER_MARGINS
from .state import X_RIGID_SIZE, XR, Z

__all__ = ["export_torque_c", "HEADING_FLAGS"]

#: Return-code bits of the heading margins ``|Pi(r_i) c_i|`` (after step 4's six flags and the
#: two non-finite flags, 64 and 128, which keep their values).
HEADING_FLAGS = (256, 512)
#: Entries of ``margins``: step 4's six, then the two heading margins.
N_MARGINS = len(CONTROLLER_MARGINS) + 2


def export_torque_c(
    controller: TorqueController,
    out_dir: str | Path,
    *,
    name: str = "tetherbar_controller",
    compiler: str | None = None,
) -> list[Path]:
    """Write ``controller`` (step 5, exact mode) as self-contained C; return the files written.

    Called by :func:`tetherbar.export.export_c` for a :class:`~tetherbar.TorqueController`;
    the arguments, files and errors are that function's. The C entry point evaluates the same
    CasADi graph as :meth:`TorqueController.torque_command` (densified) and agrees with it to
    rounding (the tests assert ``1e-12`` relative).
    """
    if not isinstance(controller, TorqueController):
        raise TypeError(
            f"controller must be a tetherbar.TorqueController, got {type(controller).__name__}"
        )
    check_name(name)
    cc = find_compiler(compiler)
    cs = f"{name}_casadi"
    casadi_c, casadi_h = generate_casadi(
        cs, [_dense_renamed(controller.graphs.torque, f"{cs}_torque", cse=True)]
    )
    info = _Info(controller.step4, name, hashlib.sha256(casadi_c.encode()).hexdigest())
    files = {
        f"{name}.h": _header(info, controller),
        f"{name}.c": _wrapper(info),
        f"{cs}.c": casadi_c,
        f"{cs}.h": casadi_h,
        "README.txt": _readme(info),
    }
    return write_files(out_dir, files, cc)


def _layout_comment() -> str:
    rows = []
    for block, (meaning, unit) in _STATE_DOC.items():
        if block in Z.names:
            s = getattr(Z, block)
            rows.append(f"  x[{s.start:2d}..{s.stop - 1:2d}]  {block:<7} {meaning} [{unit}]")
    for i in range(2):
        s = XR.R[i]
        rows.append(
            f"  x[{s.start:2d}..{s.stop - 1:2d}]  R{i + 1:<6} vehicle {i + 1} rotation body -> "
            f"world, row-major: R{i + 1}[a][b] = x[{s.start} + 3a + b] [-]"
        )
    for i in range(2):
        s = XR.Omega[i]
        rows.append(
            f"  x[{s.start:2d}..{s.stop - 1:2d}]  Omega{i + 1:<2} vehicle {i + 1} angular "
            "velocity, BODY frame [rad/s]"
        )
    return "\n".join(rows)


def _vehicle_lines(tc: TorqueController) -> list[str]:
    lines = ["Vehicle inertias (tetherbar.VehicleParams, body frame, kg m^2, docs/theory.md "
             "section 9.1):"]  # fmt: skip
    for i in range(2):
        J = tc.vehicles.J_array(i)
        rows = "; ".join(", ".join(_g(v) for v in row) for row in J)
        lines.append(f"  J{i + 1} = [{rows}]")
    lines += ["", "Gains of step 5 and the yaw law (tetherbar.Gains, docs/theory.md sections 9.3 "
              "to 9.6):"]  # fmt: skip
    lines += _field_lines(tc.gains, Gains, STEP5_GAINS)
    lines.append("")
    if tc.heading is None:
        lines.append("Desired headings: psi*_1 = psi*_2 = 0 rad (the default).")
    else:
        label = getattr(tc.heading, "__qualname__", type(tc.heading).__name__)
        psi0 = np.asarray(tc.graphs.heading(0.0), dtype=float).ravel()
        lines.append(
            f"Desired headings: {_comment_text(label, 80)}(t), part of the generated graph "
            f"(exact derivatives); at t = 0: psi* = ({_g(psi0[0])}, {_g(psi0[1])}) rad."
        )
        doc = inspect.getdoc(tc.heading) if not isinstance(tc.heading, type) else None
        if doc:
            lines.append("  " + _comment_text(" ".join(doc.split()), 200))
    return lines


def _header(info: _Info, tc: TorqueController) -> str:
    n, N = info.name, info.NAME
    tol = _g(DOMAIN_TOLERANCE)
    h1, h2 = HEADING_FLAGS
    doc = f"""{n}.h
The tetherbar torque-level controller (step 5 of the pose-tracking law of Pereira and
Dimarogonas, with the yaw law) for a bar carried by two rigid quadrotors on cables, exact
mode, as self-contained C99 (needs only libm).

Generated by tetherbar {__version__} with CasADi {info.casadi_version} on {info.date}.
SHA-256 of {info.cs}.c: {info.digest}
The mathematics: tetherbar's docs/theory.md sections 2.2 (state z), 6 (step 4), 9 (rigid
vehicles, step 5, yaw law).

Units: SI throughout, world frame with z up, gravity -g e3. Time t in seconds.

STATE x (48 doubles, tetherbar.state.XR, docs/theory.md sections 2.2 and 9.1):
{_layout_comment()}
r_i = R_i e3 is the thrust direction, b_i = R_i e1 the heading axis, R_i Omega_i the
world-frame angular velocity. z = x[0..23] must lie on the constraint manifold (|n| = 1,
taut cables p_i = p + d_i n + l_i n_i, tangent velocities) and each R_i be a rotation.

{n}_torque_command(t, x, U, tau, margins)
  (tetherbar's TorqueController.torque_command, docs/theory.md section 9.5):
  U[2]        thrusts U1, U2 along r1, r2, N (step 4's throttle).
  tau[6]      body-frame torques (2x3 row-major: tau1 = tau[0..2], tau2 = tau[3..5]), N m.
  margins[{N_MARGINS}]  n1.r1, n2.r2 (-), |T1cl|, |T2cl|, |ucl1|, |ucl2| (N), then the heading
              margins |Pi(r1) c1|, |Pi(r2) c2| (-). May be NULL.

RETURN CODE: 0 inside the domain of the law; otherwise a bitwise OR of the flags
{N}_* below (negative: CasADi's evaluation failed). The outputs are written in every
case (NaN for a non-finite input) but are meaningless when the code is not 0.

WHAT THE CALLER MUST DO outside the domain:
  n_i . r_i <= 0, |T_icl| <= {tol} N or |ucl_i| <= {tol} N: as for step 4's vehicle command
  (the throttle or a desired direction is undefined): do not apply U or tau; hand the
  vehicles to a fallback (hover/attitude controller) and lower the gains or start closer to
  the reference.
  |Pi(r_i) c_i| <= {tol} ({N}_HEADING_1, _2): the thrust axis of vehicle i is horizontal
  and along its desired heading, so the desired heading axis is undefined: do not apply tau.

{_constants_comment(info)}

{chr(10).join(_vehicle_lines(tc))}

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

/* Size and offsets of the rigid-vehicle state (docs/theory.md section 9.1). */
#define {N}_X_SIZE {X_RIGID_SIZE}
#define {N}_MARGINS_SIZE {N_MARGINS}
{_index_macros(N)}

/* A desired force (N) or heading margin at or below this value counts as vanished. */
#define {N}_DOMAIN_TOLERANCE {tol}

/* Return codes (bit flags; 0 = inside the domain). */
#define {N}_OK 0
{_margin_flags(N)}
#define {N}_NONFINITE_INPUT 64  /* t or the state has a NaN or an infinity */
#define {N}_NONFINITE_OUTPUT 128 /* an output is NaN or infinite */
#define {N}_HEADING_1 {h1}      /* |Pi(r1) c1| vanished: desired heading axis undefined */
#define {N}_HEADING_2 {h2}      /* |Pi(r2) c2| vanished: desired heading axis undefined */
#define {N}_EVAL_FAILED (-1)    /* CasADi's evaluation reported an error */

/* Thrusts and body torques of step 5 (docs/theory.md section 9.5). margins may be NULL. */
int {n}_torque_command(double t, const double x[{X_RIGID_SIZE}], double U[2], double tau[6],
                       double margins[{N_MARGINS}]);

#ifdef __cplusplus
}} /* extern "C" */
#endif

#endif /* {N}_H */
"""


def _index_macros(N: str) -> str:
    rows = [
        f"#define {N}_IDX_{b.upper()} {getattr(Z, b).start}" for b in _STATE_DOC if b in Z.names
    ]
    rows += [f"#define {N}_IDX_R{i + 1} {XR.R[i].start}" for i in range(2)]
    rows += [f"#define {N}_IDX_OMEGA{i + 1} {XR.Omega[i].start}" for i in range(2)]
    return "\n".join(rows)


def _wrapper(info: _Info) -> str:
    n, N, cs = info.name, info.NAME, info.cs
    k = len(CONTROLLER_MARGINS)
    outputs = (("U", 2), ("tau", 6))
    heading = f"  res[3] = m + {k};\n"  # the heading margins after the controller's
    call = _c_call(n, N, cs, "torque", ("x", X_RIGID_SIZE), outputs, N_MARGINS, heading)
    return f"""/* {n}.c: the plain entry point over CasADi's generated {cs}.c (see {n}.h).
 * Generated by tetherbar {__version__} on {info.date}. */
#include "{n}.h"
#include "{cs}.h"

{_c_helpers(n, N)}
int {n}_torque_command(double t, const double x[{X_RIGID_SIZE}], double U[2], double tau[6],
                       double margins[{N_MARGINS}]) {{
{_work_arrays(N, cs, "torque")}
  double m[{N_MARGINS}];
  int i, status = {N}_OK;
{call}
  if (margins != NULL) {{
    for (i = 0; i < {N_MARGINS}; ++i) margins[i] = m[i];
  }}
  /* The same tests as TorqueController.torque_command (NaN margins fail them too). */
{_margin_checks(N, CONTROLLER_MARGINS)}
  if (!(m[{k}] > {N}_DOMAIN_TOLERANCE)) status |= {N}_HEADING_1;
  if (!(m[{k + 1}] > {N}_DOMAIN_TOLERANCE)) status |= {N}_HEADING_2;
  if (!{n}_all_finite(U, 2) || !{n}_all_finite(tau, 6)) status |= {N}_NONFINITE_OUTPUT;
  return status;
}}
"""


def _readme(info: _Info) -> str:
    n, cs = info.name, info.cs
    flags = " ".join(C_FLAGS)
    return f"""tetherbar torque-level controller as C: {n}
{"=" * (39 + len(n))}

Generated by tetherbar {__version__} (CasADi {info.casadi_version}) on {info.date}.
Step 5 of the exact-mode pose-tracking controller of Pereira and Dimarogonas, with the yaw
law, for a bar carried by two rigid quadrotors on cables: thrusts and body torques from the
48-entry state. Parameters, gains (step 5's included), vehicle inertias, the reference and
the desired headings are baked in (listed in {n}.h). C99, no dependency beyond libm, no heap,
no global state.

Files
-----
{n}.h          the interface: state layout, units, outputs, codes, constants
{n}.c          the entry point (wrapper over the generated code)
{cs}.c   CasADi's generated code
{cs}.h   its declarations and work sizes

Compile (tested without warnings with {flags}):

    gcc {flags} -c {cs}.c
    gcc {flags} -c {n}.c
    gcc {flags} my_program.c {n}.o {cs}.o -lm -o my_program

Do not use -ffast-math (or -ffinite-math-only): the domain checks rely on NaN comparisons
and isfinite.

Call
----
    #include "{n}.h"

    double x[48];  /* z (24), R1, R2 (row-major), Omega1, Omega2 (body frame): see {n}.h */
    double U[2], tau[6], margins[8];
    int code = {n}_torque_command(t, x, U, tau, margins);
    if (code != 0) {{
      /* outside the law's domain: do not apply U, tau; see {n}.h */
    }}

The results agree with tetherbar's TorqueController.torque_command (the same graph) to
rounding; tetherbar's tests assert 1e-12 relative.
"""
