"""The exported C controller (tetherbar.export, ``tetherbar export-c``): it compiles without a
warning under ``-std=c99 -Wall -Wextra -Werror`` and, called from a small C driver, returns what
the Python controller returns.

Tolerance: the C code evaluates the same CasADi graph as ``Controller.vehicle_command`` (the
CasADi virtual machine), operation for operation, so the two differ only where the compiler or
libm round differently (``sin``, ``cos``, ``sqrt`` of glibc against CasADi's calls of the same
functions; no FMA contraction under ``-std=c99``): on x86-64 with glibc they agree to the last
bit. The issue asks for ``1e-12`` relative, norm-wise per output vector, which is asserted.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.cli import main
from tetherbar.export import C_FLAGS, export_c

RTOL = 1e-12
GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc not found on PATH: cannot compile C")

DRIVER = r"""
#include <stdio.h>
#include "tetherbar_controller.h"

/* Each input line: V|v|U, t, then zbar (30) for V, v or z (24) for U.
   v calls the vehicle command with margins = NULL. Prints rc and outputs with %.17g. */
int main(int argc, char **argv) {
  FILE *f;
  char kind;
  double t, x[TETHERBAR_CONTROLLER_ZBAR_SIZE], U[2], w[6], m[6], ucl[6];
  int i, n, rc;
  if (argc != 2 || (f = fopen(argv[1], "r")) == NULL) return 2;
  while (fscanf(f, " %c %lf", &kind, &t) == 2) {
    n = kind == 'U' ? TETHERBAR_CONTROLLER_Z_SIZE : TETHERBAR_CONTROLLER_ZBAR_SIZE;
    for (i = 0; i < n; ++i) {
      if (fscanf(f, "%lf", &x[i]) != 1) return 3;
    }
    if (kind == 'U') {
      rc = tetherbar_controller_fully_actuated(t, x, ucl, m);
      printf("%d", rc);
      for (i = 0; i < 6; ++i) printf(" %.17g", ucl[i]);
      for (i = 0; i < 2; ++i) printf(" %.17g", m[i]);
    } else {
      rc = tetherbar_controller_vehicle_command(t, x, U, w, kind == 'V' ? m : NULL);
      printf("%d", rc);
      for (i = 0; i < 2; ++i) printf(" %.17g", U[i]);
      for (i = 0; i < 6; ++i) printf(" %.17g", w[i]);
      if (kind == 'V') {
        for (i = 0; i < 6; ++i) printf(" %.17g", m[i]);
      }
    }
    printf("\n");
  }
  fclose(f);
  return 0;
}
"""


@pytest.fixture(scope="module")
def controller() -> tb.Controller:
    s = tb.paper.setup("exact")
    return tb.Controller(s.params, s.gains, s.reference, mode="exact")


@pytest.fixture(scope="module")
def driver(controller: tb.Controller, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The exported code and the driver, compiled together with the tested flags."""
    if GCC is None:
        pytest.skip("gcc not found on PATH: cannot compile C")
    out = tmp_path_factory.mktemp("export_c")
    files = export_c(controller, out)
    (out / "driver.c").write_text(DRIVER)
    sources = [str(out / "driver.c")] + [str(p) for p in files if p.suffix == ".c"]
    exe = out / "driver"
    proc = subprocess.run(
        [GCC, *C_FLAGS, "-I", str(out), *sources, "-o", str(exe), "-lm"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr
    return exe


def run_driver(exe: Path, tmp_path: Path, lines: list[tuple[str, float, np.ndarray]]) -> list:
    """Call the C entry points once per line; returns ``(rc, outputs)`` per line."""
    path = tmp_path / "states.txt"
    path.write_text(
        "".join(f"{k} {t!r} " + " ".join(repr(float(v)) for v in x) + "\n" for k, t, x in lines)
    )
    proc = subprocess.run([str(exe), str(path)], capture_output=True, text=True, check=True)
    rows = [ln.split() for ln in proc.stdout.splitlines()]
    assert len(rows) == len(lines)
    return [(int(r[0]), np.array([float(v) for v in r[1:]])) for r in rows]


def assert_rel(c: np.ndarray, py: np.ndarray, what: str) -> None:
    err = np.linalg.norm(c - py)
    scale = np.linalg.norm(py)
    assert err <= RTOL * scale, f"{what}: |C - Python| = {err:.3g}, |Python| = {scale:.3g}"


def admissible_states(controller: tb.Controller, count: int) -> list[tuple[float, np.ndarray]]:
    """Perturbed admissible states near the reference, inside the law's domain (seeded)."""
    rng = np.random.default_rng(20240607)
    P = controller.params
    e3 = np.array([0.0, 0.0, 1.0])

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.linalg.norm(v)

    states: list[tuple[float, np.ndarray]] = []
    while len(states) < count:
        t = float(rng.uniform(0.0, 30.0))
        star = controller.equilibrium(t)
        n1, n2 = unit(e3 + 0.3 * rng.normal(size=3)), unit(e3 + 0.3 * rng.normal(size=3))
        r = np.array([unit(n1 + 0.3 * rng.normal(size=3)), unit(n2 + 0.3 * rng.normal(size=3))])
        zbar = tb.transforms.admissible_state(
            P,
            star[0:3] + 0.3 * rng.normal(size=3),
            unit(star[3:6] + 0.2 * rng.normal(size=3)),
            n1,
            n2,
            v=0.3 * rng.normal(size=3),
            omega=0.3 * rng.normal(size=3),
            omega1=0.3 * rng.normal(size=3),
            omega2=0.3 * rng.normal(size=3),
            r=r,
        )
        try:
            controller.vehicle_command(t, zbar)
        except tb.ControlDomainError:
            continue
        states.append((t, zbar))
    return states


def test_c_matches_python_inside_the_domain(
    controller: tb.Controller, driver: Path, tmp_path: Path
) -> None:
    P = controller.params
    cases = [(t, controller.equilibrium(t)) for t in (0.0, 1.3, 7.5, 22.0)]
    cases.append((0.0, tb.paper.initial_state(P)))
    cases += admissible_states(controller, 6)
    lines = []
    for t, zbar in cases:
        lines += [("V", t, zbar), ("v", t, zbar), ("U", t, zbar[:24])]
    results = run_driver(driver, tmp_path, lines)
    vehicle = controller.graphs.vehicle
    checked = controller.graphs.ucl_checked
    for k, (t, zbar) in enumerate(cases):
        (rc_v, out_v), (rc_null, out_null), (rc_u, out_u) = results[3 * k : 3 * k + 3]
        what = f"state {k} (t = {t:g})"
        assert (rc_v, rc_null, rc_u) == (0, 0, 0), what
        U, omega_r = controller.vehicle_command(t, zbar)
        margins = np.asarray(vehicle(t, zbar)[2]).ravel()
        assert_rel(out_v[0:2], U, f"U, {what}")
        assert_rel(out_v[2:8], omega_r.ravel(), f"omega_r, {what}")
        assert_rel(out_v[8:14], margins, f"margins, {what}")
        np.testing.assert_array_equal(out_null, out_v[:8])  # margins = NULL: same outputs
        ucl = controller.fully_actuated(t, zbar[:24])
        force_margins = np.asarray(checked(t, zbar[:24])[1]).ravel()
        assert_rel(out_u[0:6], ucl, f"ucl, {what}")
        assert_rel(out_u[6:8], force_margins, f"ucl margins, {what}")
        assert np.linalg.norm(omega_r) > 1e-3  # nothing compared trivially equal to zero


def test_outside_the_domain_returns_the_flags(
    controller: tb.Controller, driver: Path, tmp_path: Path
) -> None:
    zbar = tb.paper.initial_state(controller.params)
    one_flipped = zbar.copy()
    one_flipped[24:27] = [0.0, 0.0, -1.0]  # n1 . r1 = -1
    both_flipped = one_flipped.copy()
    both_flipped[27:30] = [0.6, 0.0, -0.8]  # n2 . r2 = -0.8
    bad = zbar.copy()
    bad[4] = np.nan
    results = run_driver(
        driver,
        tmp_path,
        [("V", 0.0, one_flipped), ("V", 0.0, both_flipped), ("V", 0.0, bad), ("U", 0.0, bad[:24])],
    )
    (rc1, out1), (rc2, out2), (rc_nan, out_nan), (rc_nan_u, out_nan_u) = results
    assert rc1 == 1  # THROTTLE_1 only
    assert rc2 == 1 | 2  # THROTTLE_1 | THROTTLE_2
    with pytest.raises(tb.ThrottleUndefinedError):
        controller.vehicle_command(0.0, one_flipped)
    for out, state in ((out1, one_flipped), (out2, both_flipped)):
        margins = np.asarray(controller.graphs.vehicle(0.0, state)[2]).ravel()
        assert_rel(out[8:14], margins, "margins outside the domain")
    np.testing.assert_allclose(out2[8:10], [-1.0, -0.8], rtol=1e-15)
    assert rc_nan == 64 and np.isnan(out_nan).all()  # NONFINITE_INPUT, outputs NaN
    assert rc_nan_u == 64 and np.isnan(out_nan_u).all()


def test_header_documents_the_export(controller: tb.Controller, tmp_path: Path) -> None:
    files = export_c(controller, tmp_path, name="bar_ctrl")
    assert [p.name for p in files] == [
        "bar_ctrl.h", "bar_ctrl.c", "bar_ctrl_casadi.c", "bar_ctrl_casadi.h", "README.txt",
    ]  # fmt: skip
    header = files[0].read_text()
    for needle in (
        "zbar[24..26]  r1",
        "int bar_ctrl_vehicle_command(double t, const double zbar[30]",
        "k_Vr      = 200000.0",
        f"rate = {tb.paper.PAPER_RATE!r}",
        "reference is part of the generated graph",
        f"tetherbar {tb.__version__}",
        "#define BAR_CTRL_THROTTLE_1 1",
    ):
        assert needle in header, needle
    # every C symbol carries the prefix: two exports can be linked into one program
    casadi_c = files[2].read_text()
    assert "tetherbar_controller" not in casadi_c


def test_export_rejects_paper_mode_and_bad_names(tmp_path: Path) -> None:
    s = tb.paper.setup("paper")
    paper_ctrl = tb.Controller(s.params, s.gains, s.reference, mode="paper")
    with pytest.raises(ValueError, match="exact mode only"):
        export_c(paper_ctrl, tmp_path)
    exact_ctrl = tb.Controller(s.params, s.gains, s.reference, mode="exact")
    with pytest.raises(ValueError, match="C identifier"):
        export_c(exact_ctrl, tmp_path, name="9lives")
    with pytest.raises(TypeError, match="Controller"):
        export_c(object(), tmp_path)  # type: ignore[arg-type]


@pytest.mark.parametrize("preset", ["paper-circle", "paper-fig4"])
def test_cli_export_c(preset: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    assert main(["export-c", preset, "--out", str(out)]) == 0
    assert (out / "tetherbar_controller.h").is_file()
    assert (out / "tetherbar_controller_casadi.c").is_file()
    header = (out / "tetherbar_controller.h").read_text()
    rate = tb.paper.PAPER_RATE if preset == "paper-circle" else tb.paper.AUTHORS_RATE
    found = re.search(r"rate = ([-+0-9.e]+)", header)
    assert found is not None and float(found.group(1)) == pytest.approx(rate, rel=1e-12)
    assert "Mode: exact" in header
    captured = capsys.readouterr()
    assert "tetherbar_controller.h" in captured.out
    if preset == "paper-fig4":  # a paper-mode scenario: exported as exact mode, and said so
        assert "exact mode only" in captured.err


def test_cli_export_c_scenario_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "eight.toml"
    scenario.write_text(
        'mode = "exact"\n[gains]\nkp = 2.0\n[reference]\nkind = "figure-eight"\nsize = 1.2\n'
    )
    out = tmp_path / "c"
    assert main(["export-c", str(scenario), "--set", "gains.kv=2.5", "--out", str(out)]) == 0
    header = (out / "tetherbar_controller.h").read_text()
    assert "kp        = 2.0 " in header and "kv        = 2.5 " in header
    assert "Reference: FigureEight" in header and "size = 1.2" in header


def test_cli_export_c_unknown_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export-c", "no-such-preset", "--out", str(tmp_path)]) == 2
    assert "no-such-preset" in capsys.readouterr().err


class _EvilReference(tb.reference.PoseReference):
    """A hover whose doc says */ int injected_by_doc = 1; /* and ??/ in the middle.

    #include "/etc/passwd"
    """


EVIL_NAME = (
    'evil */ }\n#include "/etc/passwd"\n#error injected by the name\n'
    "int injected_by_name = 1; /* ??/\n\x00\x1b\u00e9\u2028 \\"
)


def test_user_strings_become_inert_comments(tmp_path: Path) -> None:
    """A reference named to close the comment (``*/``), with newlines, ``#include``, ``#error``,
    a brace, a trigraph, NUL and non-ASCII, exports to a header that compiles under the tested
    flags: had any of it escaped the comment, ``#error`` or the brace would fail the compile,
    and the injected definitions would be symbols of the object file."""
    s = tb.paper.setup("exact")
    ref = _EvilReference(
        lambda t: np.array([0.0, 0.0, 0.5]) + 0 * t,
        lambda t: np.array([1.0, 0.0, 0.0]) + 0 * t,
        name=EVIL_NAME,
    )
    ctrl = tb.Controller(s.params, s.gains, ref, mode="exact")
    files = export_c(ctrl, tmp_path)
    header = files[0].read_text()
    # the comments keep the text, escaped: nothing was dropped silently
    assert 'evil * / }\\n#include "/etc/passwd"\\n#error injected by the name' in header
    assert "* / int injected_by_doc = 1; / * and ? ?/" in header
    assert "\\x00\\x1b\\xe9\\u2028 \\\\)." in header
    assert "??" not in header and "\x00" not in header and "\u2028" not in header
    # the first comment ends where the generator ends it: nothing closed it early
    body = header.split("*/", 1)[0]
    assert "/*" not in body[2:] and "#endif" not in body
    assert "#ifndef TETHERBAR_CONTROLLER_H" in header.split("*/", 1)[1]
    # every line of that comment is a comment line: no directive or code at a line start
    assert all(ln.startswith((" *", "/*")) for ln in body.rstrip().splitlines()), body
    if GCC is None:
        pytest.skip("gcc not found on PATH: cannot compile C")
    wrapper = [p for p in files if p.name == "tetherbar_controller.c"][0]
    obj = tmp_path / "wrapper.o"
    proc = subprocess.run(
        [GCC, *C_FLAGS, "-I", str(tmp_path), "-c", str(wrapper), "-o", str(obj)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr
    nm = shutil.which("nm")
    if nm is not None:
        symbols = subprocess.run([nm, str(obj)], capture_output=True, text=True, check=True)
        assert "injected" not in symbols.stdout
        assert "tetherbar_controller_vehicle_command" in symbols.stdout
