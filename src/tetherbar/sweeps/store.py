"""A sweep's store: ``runs.sqlite`` in its output directory, and the lock that guards it.

One row per run, committed as it arrives (resume: the runs stored are skipped), the resolved
definition in the table ``meta``; a file there that is not a sweep's database is refused before
SQLite writes to it. The rows read back as dicts, or export to CSV and Parquet, streamed.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import os
import sqlite3
import stat
from collections import Counter
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from ..state import shorten
from .definition import SweepDefinition
from .errors import SweepBusyError, SweepError
from .worker import ERROR_STATUS, result_columns

__all__ = [
    "DB_NAME",
    "LOCK_NAME",
    "SCHEMA_VERSION",
    "RENAMED_COLUMNS",
    "Store",
    "directory_lock",
    "iter_rows",
    "read_rows",
    "read_definition",
    "export_rows",
    "outcome_counts",
]

#: The database of a sweep's rows, in the output directory.
DB_NAME = "runs.sqlite"
#: The lock file a running sweep holds in its output directory (its pid inside).
LOCK_NAME = "runs.lock"
#: Bump when the row layout changes: a database of another version is not resumed.
SCHEMA_VERSION = 1
#: Result columns renamed to the names of the run's summary: old name -> new name. A store
#: written with the old names has them renamed in place when it is resumed, and reads back
#: under the new names.
RENAMED_COLUMNS: dict[str, str] = {
    "t_end_s": "t_final_s",
    "min_tension_N": "tension_min_N",
    "steps": "stats_steps",
    "nfev": "stats_nfev",
}


class Store:
    """``runs.sqlite``: one row per run, committed as it arrives; the definition in ``meta``."""

    def __init__(self, path: Path, definition: SweepDefinition) -> None:
        self.path = path
        self.result_columns = result_columns(definition.simulation)
        self.columns = ["run_id", *definition.columns, *(n for n, _ in self.result_columns)]
        #: The certificates of the runs' controllers, by level (meta ``certificates``).
        self.certificates: dict[str, Any] = {}
        _check_sqlite_file(path, missing_ok=True)
        try:
            self.db = sqlite3.connect(path)
        except sqlite3.DatabaseError as exc:
            raise SweepError(f"{path}: cannot open the sweep database ({exc})") from exc
        try:
            # checked before anything is written: a foreign database is left as it was
            fresh = _check_tables(self.db, path, empty_ok=True)
            self.db.execute("PRAGMA journal_mode=WAL")
            # WAL with synchronous=NORMAL: a committed row survives the process being killed
            self.db.execute("PRAGMA synchronous=NORMAL")
            self._init(definition, fresh)
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise _not_a_sweep(path, str(exc)) from exc
        except SweepError:
            self.db.close()
            raise
        marks = ", ".join("?" for _ in self.columns)
        names = ", ".join(_quote(c) for c in self.columns)
        self._insert = f"INSERT OR REPLACE INTO runs ({names}) VALUES ({marks})"

    def _init(self, definition: SweepDefinition, fresh: bool) -> None:
        db = self.db
        if not fresh:
            meta = dict(db.execute("SELECT key, value FROM meta"))
            if meta.get("schema_version") != str(SCHEMA_VERSION):
                raise SweepError(
                    f"{self.path} was written by another version of tetherbar (schema "
                    f"{meta.get('schema_version')}, expected {SCHEMA_VERSION}); use a new --out"
                )
            if meta.get("digest") != definition.digest:
                try:
                    old = json.loads(meta["definition"])["sweep"]["name"]
                except (TypeError, ValueError, KeyError):
                    old = "?"
                raise SweepError(
                    f"{self.path.parent} holds the runs of another sweep ({shorten(old)}, digest "
                    f"{str(meta.get('digest'))[:12]}; this one is {definition.digest[:12]}): "
                    "a sweep resumes only with the same definition; use a new --out"
                )
            stored = _rename_old_columns(db)
            if stored != self.columns:
                raise _not_a_sweep(self.path, "its table runs has other columns than this sweep's")
            with contextlib.suppress(TypeError, ValueError):
                self.certificates = dict(json.loads(meta.get("certificates") or "{}"))
            return
        cols = [f"{_quote(c)} REAL" for c in definition.columns]
        cols += [f"{_quote(n)} {t}" for n, t in self.result_columns]
        with db:
            db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT)")
            db.execute(f"CREATE TABLE runs (run_id INTEGER PRIMARY KEY, {', '.join(cols)})")
            db.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [
                    ("schema_version", str(SCHEMA_VERSION)),
                    ("digest", definition.digest),
                    ("definition", json.dumps(definition.to_dict())),
                    ("n_runs", str(definition.n_runs)),
                    ("columns", json.dumps(list(definition.columns))),
                ],
            )

    def done(self) -> set[int]:
        """Run ids already stored (runs that raised are done again)."""
        q = "SELECT run_id FROM runs WHERE status IS NOT ?"
        return {r[0] for r in self.db.execute(q, (ERROR_STATUS,))}

    def insert(self, row: Mapping[str, Any]) -> None:
        cert = row.get("certificate")
        with self.db:
            self.db.execute(self._insert, [row.get(c) for c in self.columns])
            if isinstance(cert, Mapping) and repr(cert.get("level")) not in self.certificates:
                self.certificates[repr(cert.get("level"))] = dict(cert)
                self.db.execute(
                    "INSERT OR REPLACE INTO meta VALUES (?, ?)",
                    ("certificates", json.dumps(self.certificates)),
                )

    def close(self) -> None:
        # back to a rollback journal: the WAL is folded in and removed, one file remains
        with contextlib.suppress(sqlite3.DatabaseError):
            self.db.execute("PRAGMA journal_mode=DELETE")
        self.db.close()


def _rename_old_columns(db: sqlite3.Connection) -> list[str]:
    """Rename in place, in one transaction, the result columns of a store written with the
    old names (:data:`RENAMED_COLUMNS`): only when all of them are there and none of the new
    ones. Returns the columns of ``runs`` afterwards."""
    stored = [r[1] for r in db.execute("PRAGMA table_info(runs)")]
    if set(RENAMED_COLUMNS) <= set(stored) and not set(RENAMED_COLUMNS.values()) & set(stored):
        with db:  # one transaction: sqlite3 opens none by itself before ALTER TABLE
            db.execute("BEGIN")
            for old, new in RENAMED_COLUMNS.items():
                db.execute(f"ALTER TABLE runs RENAME COLUMN {_quote(old)} TO {_quote(new)}")
        stored = [r[1] for r in db.execute("PRAGMA table_info(runs)")]
    return stored


def _read_names(names: list[str]) -> list[str]:
    """The columns of a store read back: the old result names (:data:`RENAMED_COLUMNS`) under
    the new ones, when all of them are there and none of the new (a store not yet resumed)."""
    if set(RENAMED_COLUMNS) <= set(names) and not set(RENAMED_COLUMNS.values()) & set(names):
        return [RENAMED_COLUMNS.get(n, n) for n in names]
    return names


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


_SQLITE_MAGIC = b"SQLite format 3\x00"


def _not_a_sweep(path: Path, detail: str) -> SweepError:
    return SweepError(
        f"{path}: not a tetherbar sweep database ({detail}); expected the {DB_NAME} that "
        "tetherbar sweep writes (tables meta and runs): move it away or use another --out"
    )


def _check_sqlite_file(path: Path, *, missing_ok: bool) -> None:
    """Refuse, before SQLite touches it, a path that is not an SQLite file (empty is one)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if missing_ok:
            return
        raise SweepError(f"{str(path)!r}: no sweep database ({DB_NAME}) there") from None
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep database ({exc.strerror})") from exc
    if not stat.S_ISREG(st.st_mode):
        raise _not_a_sweep(path, "not a regular file")
    if st.st_size == 0:
        return
    try:
        with open(path, "rb") as f:
            head = f.read(len(_SQLITE_MAGIC))
    except OSError as exc:
        raise SweepError(f"{path}: cannot read the sweep database ({exc.strerror})") from exc
    if head != _SQLITE_MAGIC:
        raise _not_a_sweep(path, f"not an SQLite file: it starts with {head[:12]!r}")


def _check_tables(db: sqlite3.Connection, path: Path, *, empty_ok: bool) -> bool:
    """Check that ``db`` is a sweep's database; True when it is an empty one (``empty_ok``)."""
    tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    if not tables and empty_ok:
        return True
    if not {"meta", "runs"} <= tables:
        listed = ", ".join(sorted(tables))
        shown = listed if len(listed) <= 60 else listed[:57] + "..."
        raise _not_a_sweep(path, f"an SQLite database with tables: {shown or 'none'}")
    try:
        keys = {r[0] for r in db.execute("SELECT key FROM meta")}
    except sqlite3.DatabaseError as exc:
        raise _not_a_sweep(path, f"its table meta has no key column ({exc})") from exc
    missing = {"schema_version", "digest", "definition"} - keys
    if missing:
        raise _not_a_sweep(path, f"its table meta lacks {', '.join(sorted(missing))}")
    return False


def _db_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    db = p / DB_NAME if p.is_dir() else p
    if not db.exists():
        raise SweepError(f"{str(path)!r}: no sweep database ({DB_NAME}) there")
    return db


def _connect_ro(db: Path) -> sqlite3.Connection:
    _check_sqlite_file(db, missing_ok=False)
    try:
        # a file: URI (percent-encoded) so that '?' or '#' in the path are not URI syntax
        conn = sqlite3.connect(db.absolute().as_uri() + "?mode=ro", uri=True)
    except sqlite3.DatabaseError as exc:
        raise SweepError(f"{db}: cannot open the sweep database ({exc})") from exc
    try:
        _check_tables(conn, db, empty_ok=False)
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise _not_a_sweep(db, str(exc)) from exc
    except SweepError:
        conn.close()
        raise
    return conn


def iter_rows(path: str | os.PathLike[str]) -> Iterator[dict[str, Any]]:
    """The rows of a sweep (its directory or database), by run id, one at a time."""
    conn = _connect_ro(_db_path(path))
    try:
        cur = conn.execute("SELECT * FROM runs ORDER BY run_id")
        names = _read_names([d[0] for d in cur.description])
        for values in cur:
            yield dict(zip(names, values, strict=True))
    finally:
        conn.close()


def read_rows(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """All rows of a sweep (its directory or database), by run id."""
    return list(iter_rows(path))


def read_definition(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The resolved definition stored with a sweep's rows (as nested dicts)."""
    db = _db_path(path)
    conn = _connect_ro(db)
    try:
        meta = dict(conn.execute("SELECT key, value FROM meta"))
    except sqlite3.DatabaseError as exc:
        raise _not_a_sweep(db, str(exc)) from exc
    finally:
        conn.close()
    try:
        result = json.loads(meta["definition"])
    except (TypeError, ValueError) as exc:
        raise _not_a_sweep(db, f"its stored definition is not JSON ({exc})") from exc
    if not isinstance(result, dict):
        raise _not_a_sweep(db, "its stored definition is not a table")
    return result


def export_rows(
    path: str | os.PathLike[str], fmt: str = "csv", out: str | os.PathLike[str] | None = None
) -> Path:
    """Write a sweep's rows as CSV or Parquet (streamed: memory flat in the number of rows).

    Parameters
    ----------
    path : str or path
        The sweep's output directory (or its database).
    fmt : {"csv", "parquet"}
    out : str or path, optional
        Default: ``runs.csv`` or ``runs.parquet`` next to the database.

    Returns
    -------
    Path
        The file written. Missing values (a run that stopped before a quantity existed, or a
        non-finite one) are empty cells in CSV and nulls in Parquet.
    """
    db = _db_path(path)
    if fmt not in ("csv", "parquet"):
        raise SweepError(f"--format must be csv or parquet, got {shorten(fmt)}")
    target = Path(out) if out is not None else db.parent / f"runs.{fmt}"
    conn = _connect_ro(db)
    try:
        cur = conn.execute("SELECT * FROM runs ORDER BY run_id")
        stored = [d[0] for d in cur.description]
        names = _read_names(stored)
        declared = {r[1]: r[2] for r in conn.execute("PRAGMA table_info(runs)")}
        types = {n: declared.get(old, "") for n, old in zip(names, stored, strict=True)}
        if fmt == "csv":
            with open(target, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(names)
                for values in cur:
                    w.writerow([_csv_cell(v) for v in values])
        else:
            _write_parquet(cur, names, types, target)
    except OSError as exc:
        raise SweepError(f"cannot write {target} ({exc})") from exc
    finally:
        conn.close()
    return target


def _csv_cell(v: Any) -> Any:
    """A CSV cell: empty for a missing value, a float by its ``repr`` (read back exactly)."""
    if v is None:
        return ""
    return repr(v) if isinstance(v, float) else v


def _write_parquet(cur: Any, names: list[str], types: Mapping[str, str], target: Path) -> None:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise SweepError(
            "--format parquet needs pyarrow: pip install 'tetherbar[dask]' (or pyarrow)"
        ) from exc
    arrow = {"INTEGER": pa.int64(), "REAL": pa.float64(), "TEXT": pa.string()}
    schema = pa.schema(
        [(n, arrow.get(types.get(n, "").split(" ")[0], pa.float64())) for n in names]
    )
    with pq.ParquetWriter(target, schema) as writer:
        while batch := cur.fetchmany(4096):
            cols = list(zip(*batch, strict=True))
            arrays = [pa.array(c, type=schema.field(i).type) for i, c in enumerate(cols)]
            writer.write_table(pa.table(arrays, schema=schema))


def outcome_counts(path: str | os.PathLike[str]) -> Counter[str]:
    """How many stored runs ended with each status."""
    conn = _connect_ro(_db_path(path))
    try:
        return Counter(dict(conn.execute("SELECT status, COUNT(*) FROM runs GROUP BY status")))
    finally:
        conn.close()


@contextlib.contextmanager
def directory_lock(out: Path) -> Iterator[None]:
    """Hold ``out/runs.lock`` (exclusive, not waiting) while a sweep writes into ``out``.

    The file is created with mode 0600 and opened with ``O_NOFOLLOW`` (a symbolic link there
    is refused); it holds the pid of the sweep that has it. Off POSIX nothing is locked.
    """
    try:
        import fcntl
    except ImportError:
        yield
        return
    path = out / LOCK_NAME
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags | os.O_NONBLOCK, 0o600)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise SweepError(
                f"{path} is a symbolic link: refusing to follow it; remove it (the lock file "
                "of a sweep is a regular file)"
            ) from exc
        raise SweepError(f"cannot create the lock file {path} ({exc.strerror})") from exc
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise SweepError(f"{path} is not a regular file: remove it (it is a sweep's lock)")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            who = f"process {holder}" if holder.isdigit() else "another process"
            raise SweepBusyError(
                f"{out} is in use by another sweep ({who} holds {LOCK_NAME}); wait for it to "
                "end, then run again to resume, or use another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock (so does the process's death)
