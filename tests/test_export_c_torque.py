"""The exported C of step 5's torque-level law (``export_c`` of a TorqueController,
``tetherbar export-c --torque``): it compiles under ``-std=c99 -Wall -Wextra -Werror`` and,
called from a small C driver at seeded admissible 48-states, returns what
``TorqueController.torque_command`` returns, to ``1e-12`` relative (the same CasADi graph;
see tests/test_export_c.py for why the two agree to rounding).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import tetherbar as tb
from tetherbar.cli import main
from tetherbar.export import C_FLAGS, export_c
from tetherbar.rigid import rigid_state
from tetherbar.state import XR

RTOL = 1e-12
GCC = shutil.which("gcc")

DRIVER = r"""
#include <stdio.h>
#include "tetherbar_controller.h"

/* Each input line: t then x (48). Prints rc, U (2), tau (6), margins (8) with %.17g. */
int main(int argc, char **argv) {
  FILE *f;
  double t, x[TETHERBAR_CONTROLLER_X_SIZE], U[2], tau[6], m[TETHERBAR_CONTROLLER_MARGINS_SIZE];
  int i, rc;
  if (argc != 2 || (f = fopen(argv[1], "r")) == NULL) return 2;
  while (fscanf(f, " %lf", &t) == 1) {
    for (i = 0; i < TETHERBAR_CONTROLLER_X_SIZE; ++i) {
      if (fscanf(f, "%lf", &x[i]) != 1) return 3;
    }
    rc = tetherbar_controller_torque_command(t, x, U, tau, m);
    printf("%d", rc);
    for (i = 0; i < 2; ++i) printf(" %.17g", U[i]);
    for (i = 0; i < 6; ++i) printf(" %.17g", tau[i]);
    for (i = 0; i < TETHERBAR_CONTROLLER_MARGINS_SIZE; ++i) printf(" %.17g", m[i]);
    printf("\n");
  }
  fclose(f);
  return 0;
}
"""


def _heading(t):  # type: ignore[no-untyped-def]
    """A slow yaw sweep */ int injected_by_heading = 1; /* ??/"""
    return (0.3 * np.sin(0.5 * t), -0.2 + 0.1 * t)


_heading.__qualname__ = "sweep */ }\n#error injected by the heading\n/*"


@pytest.fixture(scope="module")
def controller() -> tb.TorqueController:
    s = tb.paper.setup("exact")
    return tb.TorqueController(s.params, tb.VehicleParams(), s.gains, s.reference, heading=_heading)


@pytest.fixture(scope="module")
def exported(controller: tb.TorqueController, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export_c_torque")
    export_c(controller, out)
    return out


@pytest.fixture(scope="module")
def driver(exported: Path) -> Path:
    if GCC is None:
        pytest.skip("gcc not found on PATH: cannot compile C")
    (exported / "driver.c").write_text(DRIVER)
    sources = [exported / "driver.c", exported / "tetherbar_controller.c",
               exported / "tetherbar_controller_casadi.c"]  # fmt: skip
    exe = exported / "driver"
    proc = subprocess.run([GCC, *C_FLAGS, "-I", str(exported), *map(str, sources), "-o",
                           str(exe), "-lm"], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr
    return exe


def run_driver(exe: Path, tmp_path: Path, cases: list[tuple[float, np.ndarray]]) -> list:
    path = tmp_path / "states.txt"
    path.write_text("".join(f"{t!r} " + " ".join(repr(float(v)) for v in x) + "\n"
                            for t, x in cases))  # fmt: skip
    proc = subprocess.run([str(exe), str(path)], capture_output=True, text=True, check=True)
    rows = [ln.split() for ln in proc.stdout.splitlines()]
    assert len(rows) == len(cases)
    return [(int(r[0]), np.array([float(v) for v in r[1:]])) for r in rows]


def rigid_states(tc: tb.TorqueController, count: int) -> list[tuple[float, np.ndarray]]:
    """Seeded admissible 48-states near the reference, inside the law's domain: perturbed
    ``zbar``, random headings and body rates."""
    rng = np.random.default_rng(20261215)
    e3 = np.array([0.0, 0.0, 1.0])

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.linalg.norm(v)

    out: list[tuple[float, np.ndarray]] = []
    while len(out) < count:
        t = float(rng.uniform(0.0, 30.0))
        star = tc.step4.equilibrium(t)
        n1, n2 = unit(e3 + 0.3 * rng.normal(size=3)), unit(e3 + 0.3 * rng.normal(size=3))
        r = np.array([unit(n1 + 0.3 * rng.normal(size=3)), unit(n2 + 0.3 * rng.normal(size=3))])
        zbar = tb.transforms.admissible_state(
            tc.params, star[0:3] + 0.3 * rng.normal(size=3),
            unit(star[3:6] + 0.2 * rng.normal(size=3)), n1, n2,
            v=0.3 * rng.normal(size=3), omega=0.3 * rng.normal(size=3),
            omega1=0.3 * rng.normal(size=3), omega2=0.3 * rng.normal(size=3), r=r,
        )  # fmt: skip
        x = rigid_state(zbar, rng.uniform(-np.pi, np.pi, size=2), rng.normal(size=(2, 3)))
        try:
            tc.torque_command(t, x)
        except tb.ControlDomainError:
            continue
        out.append((t, x))
    return out


def assert_rel(c: np.ndarray, py: np.ndarray, what: str) -> None:
    err, scale = np.linalg.norm(c - py), np.linalg.norm(py)
    assert err <= RTOL * scale, f"{what}: |C - Python| = {err:.3g}, |Python| = {scale:.3g}"


def test_c_matches_torque_command(
    controller: tb.TorqueController, driver: Path, tmp_path: Path
) -> None:
    cases = [(t, controller.equilibrium(t)) for t in (0.0, 4.2)] + rigid_states(controller, 8)
    results = run_driver(driver, tmp_path, cases)
    for (t, x), (rc, out) in zip(cases, results, strict=True):
        assert rc == 0, (t, rc)
        U, tau = controller.torque_command(t, x)
        m, hm = controller.margins(t, x)
        assert_rel(out[0:2], U, f"U at t={t}")
        assert_rel(out[2:8], tau.ravel(), f"tau at t={t}")
        assert_rel(out[8:14], m, f"margins at t={t}")
        assert_rel(out[14:16], hm, f"heading margins at t={t}")
    # the torques are not trivially zero away from the reference
    assert max(np.abs(out[2:8]).max() for _, out in results[2:]) > 1e-3


def test_domain_edges_return_the_flags(
    controller: tb.TorqueController, driver: Path, tmp_path: Path
) -> None:
    t = 1.0
    x = controller.equilibrium(t)
    flipped = x.copy()  # vehicle 1 upside down: n1 . r1 < 0
    R1 = x[XR.R1].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
    flipped[XR.R1] = R1.ravel()
    bad = x.copy()
    bad[XR.Omega2.start] = np.nan
    (rc_flip, out_flip), (rc_nan, out_nan) = run_driver(driver, tmp_path, [(t, flipped), (t, bad)])
    assert rc_flip & 1 and not rc_flip & 2, rc_flip  # THROTTLE_1 only among the throttles
    assert out_flip[8] < 0.0
    assert rc_nan == 64 and np.isnan(out_nan).all()
    with pytest.raises(tb.ControlDomainError):
        controller.torque_command(t, flipped)


def test_header_documents_the_48_state_and_constants(exported: Path) -> None:
    header = (exported / "tetherbar_controller.h").read_text()
    assert "x[24..32]  R1" in header and "row-major" in header
    assert "x[42..44]  Omega1  vehicle 1 angular velocity, BODY frame [rad/s]" in header
    assert "#define TETHERBAR_CONTROLLER_X_SIZE 48" in header
    assert "#define TETHERBAR_CONTROLLER_IDX_OMEGA2 45" in header
    assert "J2 = [0.015, 0.0, 0.0; 0.0, 0.015, 0.0; 0.0, 0.0, 0.0275]" in header
    # step 5's gains listed once, with their meaning and unit from Gains' metadata, under
    # their own heading (not among steps 1 to 4's)
    step14, step5 = header.split("Gains of step 5 and the yaw law (tetherbar.Gains")
    assert "k_w       = 60.0                    step 5: angular velocity error gain, 1/s" in step5
    assert "k_Vpsi    = 200000.0" in step5 and "k_Vr      = 200000.0" in step14
    assert header.count("k_w       =") == 1 and "RateGains" not in header
    assert "#define TETHERBAR_CONTROLLER_HEADING_1 256" in header
    assert "#define TETHERBAR_CONTROLLER_THROTTLE_1 1" in header
    c = (exported / "tetherbar_controller.c").read_text()
    assert "malloc" not in c and "static double" not in c


def test_user_strings_stay_inert_comments(exported: Path) -> None:
    header = (exported / "tetherbar_controller.h").read_text()
    assert "sweep * / }\\n#error injected by the heading\\n/ *" in header
    assert "* / int injected_by_heading = 1; / * ? ?/" in header
    body = header.split("*/", 1)[0]
    assert "/*" not in body[2:] and "#error" not in body.replace("\\n#error", "")
    assert all(ln.startswith((" *", "/*")) for ln in body.rstrip().splitlines())
    if GCC is None:
        pytest.skip("gcc not found on PATH: cannot compile C")
    obj = exported / "wrapper.o"
    proc = subprocess.run([GCC, *C_FLAGS, "-I", str(exported), "-c",
                           str(exported / "tetherbar_controller.c"), "-o", str(obj)],
                          capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    nm = shutil.which("nm")
    if nm is not None:
        symbols = subprocess.run([nm, str(obj)], capture_output=True, text=True, check=True)
        assert "injected" not in symbols.stdout
        assert "tetherbar_controller_torque_command" in symbols.stdout


REFUSALS = [
    # (what, controller kind, keyword arguments, exception, words the message must contain)
    ("paper mode", "paper", {}, ValueError, ("exact mode only", "paper")),
    ("missing compiler", "torque", {"compiler": "no-such-cc-4711"}, ValueError,
     ("compiler", "no-such-cc-4711", "not found")),
    ("bad name", "torque", {"name": "9lives"}, ValueError, ("name", "9lives", "C identifier")),
    ("not a controller", "object", {}, TypeError, ("controller", "TorqueController")),
]  # fmt: skip


@pytest.mark.parametrize(
    ("what", "kind", "kw", "exc", "words"), REFUSALS, ids=[r[0] for r in REFUSALS]
)
def test_export_refuses(
    what: str, kind: str, kw: dict, exc: type, words: tuple, controller: tb.TorqueController,
    tmp_path: Path,
) -> None:  # fmt: skip
    if kind == "paper":
        s = tb.paper.setup("paper")
        ctrl: object = tb.Controller(s.params, s.gains, s.reference, mode="paper")
    else:
        ctrl = controller if kind == "torque" else object()
    with pytest.raises(exc) as info:
        export_c(ctrl, tmp_path / "out", **kw)  # type: ignore[arg-type]
    for word in words:
        assert word in str(info.value), (what, str(info.value))
    assert not (tmp_path / "out").exists()  # nothing half-written


def test_cli_export_c_torque(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c"
    assert main(["export-c", "paper-circle", "--torque", "--out", str(out)]) == 0
    header = (out / "tetherbar_controller.h").read_text()
    assert "tetherbar_controller_torque_command(t, x, U, tau, margins)" in header
    assert "J1 = [0.012, 0.0, 0.0;" in header  # the default vehicles on the paper's masses
    assert "tetherbar_controller.h" in capsys.readouterr().out


def test_cli_export_c_torque_bad_compilerless_usage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(["export-c", "paper-circle", "--torque", "--name", "9x", "--out", str(tmp_path)]) == 2
    )
    err = capsys.readouterr().err
    assert "--name" in err and "9x" in err and "Traceback" not in err


def test_compiler_check_reports_warnings(controller: tb.TorqueController, tmp_path: Path) -> None:
    """``compiler=`` compiles the written files as a check: a compiler that prints a warning
    fails the export with the file's name and the compiler's text; a silent one passes."""
    noisy = tmp_path / "noisy-cc"
    noisy.write_text("#!/bin/sh\necho 'warning: something odd' >&2\nexit 0\n")
    noisy.chmod(0o755)
    with pytest.raises(RuntimeError, match=r"tetherbar_controller.c does not compile cleanly.*odd"):
        export_c(controller, tmp_path / "a", compiler=str(noisy))
    quiet = tmp_path / "quiet-cc"
    quiet.write_text("#!/bin/sh\nexit 0\n")
    quiet.chmod(0o755)
    files = export_c(controller, tmp_path / "b", compiler=str(quiet))
    assert [p.name for p in files][0] == "tetherbar_controller.h"


def test_cli_export_c_rigid_scenario_uses_its_vehicles(tmp_path: Path) -> None:
    """A scenario's [vehicles] table (inertias) and step 5's gains ([gains]) are what is
    exported."""
    out = tmp_path / "c"
    argv = ["export-c", "paper-circle-rigid", "--set", "vehicles.inertia1=[0.02, 0.02, 0.03]"]
    assert main([*argv, "--set", "gains.k_w=45", "--out", str(out)]) == 0
    header = (out / "tetherbar_controller.h").read_text()
    assert "J1 = [0.02, 0.0, 0.0;" in header  # not the default vehicles
    assert "k_w       = 45.0" in header


def test_cli_export_c_rate_loop_scenario_exports_step_4(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The rate-loop deployment runs step 4 beside the flight controller's rate loop: step 4 is
    exported, and stderr says so."""
    out = tmp_path / "c"
    assert main(["export-c", "paper-circle-rate-loop", "--out", str(out)]) == 0
    header = (out / "tetherbar_controller.h").read_text()
    assert "torque_command" not in header
    assert "tetherbar_controller_vehicle_command" in header
    # step 4's export lists steps 1 to 4's gains only: step 5's are not part of its code
    assert "k_Vr      = 200000.0" in header and "k_w       =" not in header
    assert "exporting step 4" in capsys.readouterr().err
