"""Bad inputs to sweeps, as a table: sweep files that are not UTF-8, unsafe sweep names, and
files in a sweep's output directory that are not its database.

Each case builds its input in a fresh directory and names the exception the API raises (a
:class:`~tetherbar.sweeps.SweepError`, a ``ValueError``) or the exit code of the command
line, and the texts its message must contain: the file or the key (``[sweep] name``) and what
is expected. No case may print a traceback, and a foreign file is left byte for byte as it was.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from tetherbar import cli
from tetherbar import sweeps as sw

AXES = "[axes]\nattitude_error_deg = { values = [0.0, 90.0] }\n"
BEYOND = "1" + "0" * 400  # an integer beyond float64
GOOD = f'[sweep]\nname = "ok"\nscenario = "paper-circle"\nt_final = 0.2\n\n{AXES}'


def _sweep_with_name(name_toml: str) -> bytes:
    return f'[sweep]\nname = {name_toml}\nscenario = "paper-circle"\n\n{AXES}'.encode()


# --- inputs: each returns the path given to the API or the command line -----------------------


def latin1_sweep(d: Path) -> Path:
    p = d / "latin1.toml"
    p.write_bytes(b'[sweep]\ndescription = "caf\xe9"\nscenario = "paper-circle"\n' + AXES.encode())
    return p


def utf16_sweep(d: Path) -> Path:
    p = d / "utf16.toml"
    p.write_bytes(GOOD.encode("utf-16"))
    return p


def latin1_scenario(d: Path) -> Path:
    (d / "sc.toml").write_bytes(b'mode = "exact"\n# r\xe9f\xe9rence\n')
    p = d / "uses-sc.toml"
    p.write_text(f'[sweep]\nscenario = "sc.toml"\n\n{AXES}')
    return p


def named(name_toml: str) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        p = d / "named.toml"
        p.write_bytes(_sweep_with_name(name_toml))
        return p

    return make


def text(body: str) -> Callable[[Path], Path]:
    def make(d: Path) -> Path:
        p = d / "s.toml"
        p.write_text(body)
        return p

    return make


def with_simulation(line: str) -> Callable[[Path], Path]:
    return text(f'[sweep]\nscenario = "paper-circle"\n\n[simulation]\n{line}\n\n{AXES}')


def directory_as_sweep(d: Path) -> Path:
    p = d / "dir.toml"
    p.mkdir()
    return p


@dataclass(frozen=True)
class FileCase:
    id: str
    make: Callable[[Path], Path]
    needles: tuple[str, ...]
    exception: type[Exception] = sw.SweepError
    exit_code: int = 2


FILE_CASES = [
    FileCase("not-utf8", latin1_sweep, ("latin1.toml", "not UTF-8", "byte 0xe9")),
    FileCase("utf16", utf16_sweep, ("utf16.toml", "not UTF-8", "saved as UTF-8")),
    FileCase("scenario-not-utf8", latin1_scenario, ("[sweep] scenario", "sc.toml", "not UTF-8")),
    FileCase("name-escapes", named('"x/../../../ESC"'), ("[sweep] name", "x/../../../ESC")),
    FileCase("name-dotdot", named('".."'), ("[sweep] name", "'..'")),
    FileCase("name-newline", named('"a\\nb"'), ("[sweep] name", "'a\\nb'")),
    FileCase("name-nul", named('"a\\u0000b"'), ("[sweep] name", "letters, digits")),
    FileCase("name-absolute", named('"/etc"'), ("[sweep] name", "'/etc'")),
    FileCase("name-not-string", named("42"), ("[sweep] name", "got 42")),
    FileCase("name-empty", named('""'), ("[sweep] name", "got ''")),
    FileCase("name-huge", named('"' + "a" * 5000 + '"'), ("[sweep] name", "1 to 64")),
    FileCase("directory", directory_as_sweep, ("dir.toml", "is not a file")),
    FileCase(
        "t-final-negative",
        text(f'[sweep]\nscenario = "paper-circle"\nt_final = -1.0\n\n{AXES}'),
        ("[sweep] t_final", "= -1.0", "expected a number > 0 and <= 10000"),
    ),
    FileCase(
        "rtol-string",
        with_simulation('rtol = "tight"'),
        ("[simulation] rtol", '= "tight"', "expected a number in", "got a string"),
    ),
    FileCase(
        "sample-dt-zero",
        with_simulation("sample_dt = 0.0"),
        ("[simulation] sample_dt", "= 0.0", "expected a number in [0.0001, 10]"),
    ),
    FileCase(
        "atol-nan",
        with_simulation("atol = nan"),
        ("[simulation] atol", "= nan", "expected a number in"),
    ),
    FileCase(
        "unknown-key-huge",
        with_simulation("a" * 5000 + " = 1"),
        ("unknown key", "in [simulation]", "expected one of rtol"),
    ),
    FileCase(
        "compiled-huge",
        with_simulation('compiled = "' + "a" * 5000 + '"'),
        ("[simulation] compiled", 'true, false or "auto"'),
    ),
    FileCase(
        "axis-values-huge",
        text(f'[sweep]\nscenario = "paper-circle"\n\n[axes]\nk = {{ values = "{"a" * 5000}" }}\n'),
        ("axis 'k'", "values must be a list of numbers"),
    ),
    FileCase(
        "rtol-too-loose",
        with_simulation("rtol = 0.5"),
        ("[simulation] rtol", "= 0.5", "[1e-13, 0.01]", "does not solve the model"),
    ),
    FileCase(
        "compiled-number",
        with_simulation("compiled = 1"),
        ("[simulation] compiled", "= 1", 'true, false or "auto"', "got an integer"),
    ),
    FileCase(
        "initial-zero-axis",
        text(f'[sweep]\nscenario = "paper-circle"\n\n[initial]\ncable_axis = [0, 0, 0]\n\n{AXES}'),
        ("[initial] cable_axis", "= [0, 0, 0]", "not all zero", "got the zero vector"),
    ),
    FileCase(
        "initial-short-axis",
        text(f'[sweep]\nscenario = "paper-circle"\n\n[initial]\nattitude_axis = [0, 1]\n\n{AXES}'),
        ("[initial] attitude_axis", "a list of 3 numbers", "got 2 items"),
    ),
    FileCase(
        "initial-choice",
        text(f'[sweep]\nscenario = "paper-circle"\n\n[initial]\nthrust = "cabel"\n\n{AXES}'),
        ("[initial] thrust", '= "cabel"', 'one of "scenario", "cable"', 'did you mean "cable"'),
    ),
    FileCase(
        "description-newline",
        text(f'[sweep]\nscenario = "paper-circle"\ndescription = "a\\nb"\n\n{AXES}'),
        ("[sweep] description", "on one line", "a line break"),
    ),
    FileCase(
        "plot-tolerance-negative",
        text(f'[sweep]\nscenario = "paper-circle"\n\n{AXES}\n[plot]\nposition_tol_m = -0.1\n'),
        ("[plot] position_tol_m", "= -0.1", "expected a number > 0"),
    ),
    FileCase(
        "axis-value-beyond-float",
        text(f'[sweep]\nscenario = "paper-circle"\n\n[axes]\nk = {{ values = [0.0, {BEYOND}] }}\n'),
        ("axis 'k' values[1]", "<an integer of 401 digits>", "expected a number"),
    ),
    FileCase(
        "axis-linspace-inf",
        text('[sweep]\nscenario = "paper-circle"\n\n[axes]\nk = { linspace = [0.0, inf, 3] }\n'),
        ("axis 'k' linspace[1]", "= inf", "expected a number"),
    ),
    FileCase(
        "samples-missing",
        text('[sweep]\nscenario = "paper-circle"\n\n[axes]\nk = { uniform = [0.0, 1.0] }\n'),
        ("[random] samples", "an integer >= 1", "random axes: k"),
    ),
]


def _shown_at_most(message: str, limit: int = 120) -> None:
    """No run of one character longer than ``limit``: a huge value is not echoed back."""
    assert "a" * limit not in message, f"{len(message)} characters: {message[:200]}..."


@pytest.mark.parametrize("case", FILE_CASES, ids=lambda c: c.id)
def test_bad_sweep_file_api(case: FileCase, tmp_path: Path) -> None:
    path = case.make(tmp_path)
    with pytest.raises(case.exception) as info:
        sw.load_sweep(path)
    assert isinstance(info.value, ValueError)
    for needle in case.needles:
        assert needle in str(info.value), str(info.value)
    _shown_at_most(str(info.value))


@pytest.mark.parametrize("case", FILE_CASES, ids=lambda c: c.id)
def test_bad_sweep_file_cli(
    case: FileCase, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = case.make(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == case.exit_code
    err = capsys.readouterr().err
    for needle in case.needles:
        assert needle in err, err
    assert "Traceback" not in err
    _shown_at_most(err)
    assert not (tmp_path / "ESC").exists() and not (out / sw.DB_NAME).exists()


def test_utf8_bom_is_accepted(tmp_path: Path) -> None:
    plain = tmp_path / "plain.toml"
    plain.write_text(GOOD)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    d = sw.load_sweep(bom)
    assert d.name == "ok" and d.n_runs == 2
    assert d.digest == sw.load_sweep(plain).digest


def test_default_name_from_an_awkward_file_name(tmp_path: Path) -> None:
    """Without ``name``, the file's stem, made safe for a directory name."""
    path = tmp_path / "my sweep (v2)..toml"
    path.write_text(f'[sweep]\nscenario = "paper-circle"\n\n{AXES}')
    assert sw.load_sweep(path).name == "my-sweep-v2-."


def test_definition_refuses_an_unsafe_name() -> None:
    d = sw.load_sweep("tension-map")
    with pytest.raises(sw.SweepError, match=r"\[sweep\] name"):
        dataclasses.replace(d, name="../../x")


# --- files in the output directory that are not its database ------------------------------------


def foreign_sqlite(db: Path) -> None:
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TABLE users (id INTEGER PRIMARY KEY, email TEXT)")
        conn.execute("INSERT INTO users VALUES (1, 'a@b.c')")
    conn.close()


def foreign_meta(db: Path) -> None:
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TABLE meta (a INTEGER, b TEXT)")
        conn.execute("CREATE TABLE runs (x REAL)")
    conn.close()


def meta_without_keys(db: Path) -> None:
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
        conn.execute("INSERT INTO meta VALUES ('owner', 'someone else')")
        conn.execute("CREATE TABLE runs (run_id INTEGER PRIMARY KEY)")
    conn.close()


def text_file(db: Path) -> None:
    db.write_text("these are my notes, not a database\n" * 10)


def short_binary(db: Path) -> None:
    db.write_bytes(b"\x00\x01\x02")


def directory(db: Path) -> None:
    db.mkdir()


@dataclass(frozen=True)
class StoreCase:
    id: str
    make: Callable[[Path], None]
    detail: str


STORE_CASES = [
    StoreCase("foreign-sqlite", foreign_sqlite, "tables: users"),
    StoreCase("foreign-meta", foreign_meta, "no key column"),
    StoreCase("meta-without-keys", meta_without_keys, "lacks definition, digest"),
    StoreCase("text-file", text_file, "not an SQLite file"),
    StoreCase("short-binary", short_binary, "not an SQLite file"),
    StoreCase("directory", directory, "not a regular file"),
]


def _snapshot(d: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(d.iterdir())
    }


def _needles(out: Path, case: StoreCase) -> tuple[str, ...]:
    return (str(out / sw.DB_NAME), "not a tetherbar sweep database", case.detail, "meta and runs")


@pytest.mark.parametrize("case", STORE_CASES, ids=lambda c: c.id)
def test_foreign_store_api(case: StoreCase, tmp_path: Path) -> None:
    """Running, reading, exporting: each refuses the file, and leaves it as it was."""
    sweep_file = tmp_path / "ok.toml"
    sweep_file.write_text(GOOD)
    out = tmp_path / "out"
    out.mkdir()
    case.make(out / sw.DB_NAME)
    before = _snapshot(out)
    calls: list[Callable[[], object]] = [
        lambda: sw.run_sweep(sw.load_sweep(sweep_file), out, workers=0),
        lambda: sw.read_rows(out),
        lambda: sw.read_definition(out),
        lambda: sw.export_rows(out, "csv", tmp_path / "rows.csv"),
    ]
    for call in calls:
        with pytest.raises(sw.SweepError) as info:
            call()
        for needle in _needles(out, case):
            assert needle in str(info.value), str(info.value)
    after = _snapshot(out)
    after.pop(sw.LOCK_NAME, None)  # the sweep's own lock file, taken before the check
    after.pop(sw.RESOLVED_NAME, None)
    assert after == before
    assert not (tmp_path / "rows.csv").exists()


@pytest.mark.parametrize("case", STORE_CASES, ids=lambda c: c.id)
@pytest.mark.parametrize("command", ["run", "export", "plot"])
def test_foreign_store_cli(
    case: StoreCase, command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep_file = tmp_path / "ok.toml"
    sweep_file.write_text(GOOD)
    out = tmp_path / "out"
    out.mkdir()
    case.make(out / sw.DB_NAME)
    before = _snapshot(out)
    argv = {
        "run": ["sweep", str(sweep_file), "--out", str(out), "--quiet", "--no-plot"],
        "export": ["sweep", "export", str(out), "--out", str(tmp_path / "r.csv"), "--quiet"],
        "plot": ["sweep", "plot", str(out), "--out", str(tmp_path / "m.png"), "--quiet"],
    }[command]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    for needle in _needles(out, case):
        assert needle in err, err
    assert "Traceback" not in err
    after = _snapshot(out)
    after.pop(sw.LOCK_NAME, None)
    after.pop(sw.RESOLVED_NAME, None)
    assert after == before


def test_empty_store_file_is_a_new_sweep(tmp_path: Path) -> None:
    """A zero-byte runs.sqlite (a crash right after it was created) is an empty database."""
    sweep_file = tmp_path / "ok.toml"
    sweep_file.write_text(GOOD)
    out = tmp_path / "out"
    out.mkdir()
    (out / sw.DB_NAME).write_bytes(b"")
    report = sw.run_sweep(sw.load_sweep(sweep_file), out, workers=0)
    assert report.completed == 2 and [r["run_id"] for r in sw.read_rows(out)] == [0, 1]
