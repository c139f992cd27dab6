"""Backups: one consistent snapshot of the database and of every recording it references.

Layout of a backup directory::

    manifest.json          what is inside: database kind, row counts per table,
                           every recording's SHA-256 and size (``Manifest``)
    database.sqlite3       SQLite: a copy made with the online backup API
    database.pgdump        PostgreSQL: ``pg_dump --format=custom``
    recordings/ab/abcd…    the referenced recordings, as a file recording store

Consistency: the database is snapshotted first (SQLite's backup API reads
one transaction's view while the server keeps writing; pg_dump runs in an
exported REPEATABLE READ snapshot, and the counts and hashes are read in that
same snapshot). Recordings are copied afterwards, which is still consistent:
they are content-addressed, so a hash the snapshot names always means the same
bytes, and the bytes are stored before the row that names them commits.

A backup is written into a hidden sibling directory and renamed into place
when complete; a restore checks everything (manifest, database file hash, each
recording's hash, an empty target) before it writes anything, restores the
database in one transaction, then checks the restored counts and hashes again.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sqlite3
import subprocess
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from sqlalchemy import Connection, text
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import SQLAlchemyError

from backend import __version__
from backend.db.session import create_db_engine
from backend.recordings.store import (
    FileRecordingStore,
    RecordingStore,
    RecordingStoreError,
    fsync_dir,
)

__all__ = [
    "MANIFEST_NAME",
    "BackupError",
    "BackupSummary",
    "Manifest",
    "backup",
    "read_manifest",
    "restore",
]

MANIFEST_NAME = "manifest.json"
_RECORDINGS_DIR = "recordings"
_DB_FILES = {"sqlite": "database.sqlite3", "postgresql": "database.pgdump"}
_CHUNK = 1 << 20

DatabaseKind = Literal["sqlite", "postgresql"]


class BackupError(Exception):
    """Why a backup or restore stopped, in one line; nothing was left half-written."""


class DatabaseFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: DatabaseKind
    file: str
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    size_bytes: int = Field(ge=0)
    alembic_revision: str | None


class RecordingFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    sha256: str = Field(pattern=r"^[0-9a-f]{64}$")
    size_bytes: int = Field(ge=0)


class Manifest(BaseModel):
    """manifest.json (docs/data-dictionary.md, "Backups")."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["duet-backup"] = "duet-backup"
    version: Literal[1] = 1
    created_at: datetime
    app_version: str
    database: DatabaseFile
    #: Rows per table in the snapshot (alembic_version included).
    tables: dict[str, int]
    #: Every recording the snapshot's ``recordings`` table references, once per hash.
    recordings: list[RecordingFile]

    @property
    def recording_bytes(self) -> int:
        return sum(r.size_bytes for r in self.recordings)


@dataclass(frozen=True)
class BackupSummary:
    path: Path
    manifest: Manifest

    def line(self) -> str:
        m = self.manifest
        return (
            f"{m.database.kind} database ({sum(m.tables.values())} rows in {len(m.tables)} "
            f"tables, revision {m.database.alembic_revision}), {len(m.recordings)} recordings "
            f"({m.recording_bytes / 1e6:.1f} MB), hashes verified"
        )


# --------------------------------------------------------------------------- backup


def backup(
    database_url: str, store: RecordingStore, dest: Path, *, now: Callable[[], datetime]
) -> BackupSummary:
    """Write a complete backup to ``dest`` (absent or an empty directory), or nothing."""
    with _one_line_errors():
        return _backup(database_url, store, dest, now)


def _backup(
    database_url: str, store: RecordingStore, dest: Path, now: Callable[[], datetime]
) -> BackupSummary:
    dest = dest.absolute()
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise BackupError(f"{dest} already exists and is not an empty directory")
    if not dest.parent.is_dir():
        raise BackupError(f"{dest.parent} does not exist")
    kind = _kind(database_url)
    work = dest.parent / f".{dest.name}.partial-{uuid.uuid4().hex[:8]}"
    work.mkdir(mode=0o700)  # health records: only the backing-up account may read them
    try:
        db_file = work / _DB_FILES[kind]
        if kind == "sqlite":
            tables, recordings, revision = _sqlite_snapshot(_sqlite_path(database_url), db_file)
        else:
            tables, recordings, revision = _postgres_snapshot(database_url, db_file)
        copy = FileRecordingStore(work / _RECORDINGS_DIR)
        for entry in recordings:
            _copy_recording(store, copy, entry, "live store")
        manifest = Manifest(
            created_at=now(),
            app_version=__version__,
            database=DatabaseFile(
                kind=kind,
                file=db_file.name,
                sha256=_file_sha256(db_file),
                size_bytes=db_file.stat().st_size,
                alembic_revision=revision,
            ),
            tables=tables,
            recordings=recordings,
        )
        _write_durably(work / MANIFEST_NAME, manifest.model_dump_json(indent=2).encode())
        fsync_dir(work)
        if dest.exists():
            dest.rmdir()  # empty, checked above: the rename needs the name free
        os.replace(work, dest)
        fsync_dir(dest.parent)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return BackupSummary(dest, manifest)


def _sqlite_snapshot(
    source: Path, db_file: Path
) -> tuple[dict[str, int], list[RecordingFile], str | None]:
    if not source.is_file():
        raise BackupError(f"no SQLite database at {source}")
    live = sqlite3.connect(source)
    snapshot = sqlite3.connect(db_file)
    try:
        # One step (pages=-1): the whole copy reads a single read transaction's view, so
        # it is consistent while the server writes (WAL: writers are not blocked).
        live.backup(snapshot)
        # A self-contained file: no -wal/-shm companions to lose on the way; compacted, so
        # the pages freed when recordings left the database (0005) are not copied along.
        snapshot.execute("PRAGMA journal_mode=DELETE")
        snapshot.execute("VACUUM")
        return _sqlite_contents(snapshot)
    except sqlite3.Error as exc:
        raise BackupError(f"SQLite backup of {source} failed: {exc}") from None
    finally:
        snapshot.close()
        live.close()


def _sqlite_contents(
    conn: sqlite3.Connection,
) -> tuple[dict[str, int], list[RecordingFile], str | None]:
    names = [
        row[0]
        for row in conn.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' "
            "ORDER BY name"
        )
    ]
    tables = {
        n: int(conn.execute(f"SELECT count(*) FROM {_quote(n)}").fetchone()[0]) for n in names
    }
    rows = (
        conn.execute("SELECT sha256, size_bytes FROM recordings").fetchall()
        if ("recordings" in tables)
        else []
    )
    revision = (
        conn.execute("SELECT version_num FROM alembic_version").fetchone()
        if "alembic_version" in tables
        else None
    )
    return tables, _unique_recordings(rows), None if revision is None else str(revision[0])


def _postgres_snapshot(
    database_url: str, db_file: Path
) -> tuple[dict[str, int], list[RecordingFile], str | None]:
    pg_dump = _binary("pg_dump")
    engine = create_db_engine(database_url)
    try:
        with engine.connect() as conn:
            conn = conn.execution_options(isolation_level="REPEATABLE READ")
            with conn.begin():
                # pg_dump reads this very snapshot (--snapshot), and so do the counts and
                # hashes below: the manifest describes exactly what the dump holds.
                snapshot_id = conn.execute(text("SELECT pg_export_snapshot()")).scalar_one()
                _run(
                    [
                        pg_dump,
                        "--format=custom",
                        f"--snapshot={snapshot_id}",
                        "--no-owner",
                        "--no-privileges",
                        f"--file={db_file}",
                        f"--dbname={_libpq_url(database_url)}",
                    ],
                    database_url,
                )
                return _postgres_contents(conn)
    finally:
        engine.dispose()


def _postgres_contents(conn: Connection) -> tuple[dict[str, int], list[RecordingFile], str | None]:
    names = conn.execute(
        text("SELECT tablename FROM pg_tables WHERE schemaname = current_schema() ORDER BY 1")
    ).scalars()
    tables = {
        n: int(conn.execute(text(f"SELECT count(*) FROM {_quote(n)}")).scalar_one())
        for n in list(names)
    }
    rows = (
        [tuple(r) for r in conn.execute(text("SELECT sha256, size_bytes FROM recordings"))]
        if "recordings" in tables
        else []
    )
    revision = (
        conn.execute(text("SELECT version_num FROM alembic_version")).scalar()
        if "alembic_version" in tables
        else None
    )
    return tables, _unique_recordings(rows), None if revision is None else str(revision)


def _unique_recordings(rows: list[Any]) -> list[RecordingFile]:
    by_hash: dict[str, int] = {}
    for sha256, size in rows:
        if by_hash.setdefault(sha256, int(size)) != int(size):
            raise BackupError(f"recording {sha256} is listed with two different sizes")
    return [RecordingFile(sha256=h, size_bytes=s) for h, s in sorted(by_hash.items())]


def _copy_recording(
    source: RecordingStore, target: RecordingStore, entry: RecordingFile, where: str
) -> None:
    try:
        content = source.get(entry.sha256)  # hash-checked
    except RecordingStoreError as exc:
        raise BackupError(f"{where}: {exc}") from None
    if len(content) != entry.size_bytes:
        raise BackupError(
            f"{where}: recording {entry.sha256} has {len(content)} bytes, "
            f"its row says {entry.size_bytes}"
        )
    target.put(content)


# --------------------------------------------------------------------------- restore


def read_manifest(src: Path) -> Manifest:
    """The backup's manifest, or a one-line BackupError saying what is wrong with it."""
    if not src.is_dir():
        raise BackupError(f"{src} is not a directory")
    path = src / MANIFEST_NAME
    try:
        raw = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise BackupError(f"{path} is missing: not a Duet backup") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise BackupError(f"{path} is not valid JSON: {exc}") from None
    try:
        return Manifest.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "manifest"
        raise BackupError(f"{path}: {where}: {err['msg']}") from None


def restore(
    src: Path, database_url: str, store: RecordingStore, *, force: bool = False
) -> BackupSummary:
    """Restore the backup at ``src`` into this deployment's database and recording store.

    Everything is checked before anything is written; an occupied target needs ``force``.
    """
    with _one_line_errors():
        return _restore(src, database_url, store, force)


def _restore(src: Path, database_url: str, store: RecordingStore, force: bool) -> BackupSummary:
    src = src.absolute()
    manifest = read_manifest(src)
    kind = _kind(database_url)
    if manifest.database.kind != kind:
        raise BackupError(
            f"the backup holds a {manifest.database.kind} database; the target is {kind}"
        )
    db_file = src / manifest.database.file
    if db_file.name != manifest.database.file or not db_file.is_file():
        raise BackupError(f"database file {db_file} is missing")
    actual = _file_sha256(db_file)
    if actual != manifest.database.sha256:
        raise BackupError(
            f"{db_file} hashes to {actual}, the manifest says {manifest.database.sha256}"
        )
    if kind == "sqlite":
        _check_sqlite_snapshot(db_file, manifest)
    else:
        # Reads the archive's table of contents: a truncated or foreign file fails here.
        _run([_binary("pg_restore"), "--list", str(db_file)], database_url)
    copy = FileRecordingStore(src / _RECORDINGS_DIR)
    for entry in manifest.recordings:
        # Read and hash every recording now, so a bad one stops the restore before any write.
        _check_recording(copy, entry)
    if not force:
        _require_empty(database_url, kind, store)

    for entry in manifest.recordings:
        _copy_recording(copy, store, entry, "backup")
    if kind == "sqlite":
        _restore_sqlite(db_file, _sqlite_path(database_url))
    else:
        _restore_postgres(db_file, database_url)
    _verify_restored(database_url, kind, store, manifest)
    return BackupSummary(src, manifest)


def _check_sqlite_snapshot(db_file: Path, manifest: Manifest) -> None:
    try:
        with _sqlite_readonly(db_file) as conn:
            ok = conn.execute("PRAGMA integrity_check").fetchone()
            if ok is None or ok[0] != "ok":
                raise BackupError(f"{db_file} fails SQLite's integrity check")
            tables, recordings, _rev = _sqlite_contents(conn)
    except sqlite3.Error as exc:
        raise BackupError(f"{db_file} is not a readable SQLite database: {exc}") from None
    _compare(f"{db_file}", tables, recordings, manifest)


def _check_recording(store: RecordingStore, entry: RecordingFile) -> None:
    try:
        content = store.get(entry.sha256)
    except RecordingStoreError as exc:
        raise BackupError(f"backup: {exc}") from None
    if len(content) != entry.size_bytes:
        raise BackupError(
            f"backup: recording {entry.sha256} has {len(content)} bytes, "
            f"the manifest says {entry.size_bytes}"
        )


def _require_empty(database_url: str, kind: DatabaseKind, store: RecordingStore) -> None:
    occupied = {name: n for name, n in _live_counts(database_url, kind).items() if n}
    occupied.pop("alembic_version", None)
    if occupied:
        listing = ", ".join(f"{name}: {n}" for name, n in sorted(occupied.items()))
        raise BackupError(
            f"the target database is not empty (rows in {listing}); use --force to replace it"
        )
    if next(iter(store.hashes()), None) is not None:
        raise BackupError("the target recording store is not empty; use --force to restore into it")


def _live_counts(database_url: str, kind: DatabaseKind) -> dict[str, int]:
    if kind == "sqlite":
        path = _sqlite_path(database_url)
        if not path.exists():
            return {}
        with _sqlite_readonly(path) as conn:
            return _sqlite_contents(conn)[0]
    engine = create_db_engine(database_url)
    try:
        with engine.connect() as conn:
            return _postgres_contents(conn)[0]
    finally:
        engine.dispose()


def _restore_sqlite(db_file: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        with _sqlite_readonly(db_file) as snapshot:
            live = sqlite3.connect(target, timeout=30)
            try:
                # The backup API writes the target in one transaction: a failure leaves it
                # as it was, and a server holding it open sees the restored pages.
                snapshot.backup(live)
                live.execute("PRAGMA journal_mode=WAL")
            finally:
                live.close()
    except sqlite3.Error as exc:
        raise BackupError(f"restoring into {target} failed (left unchanged): {exc}") from None


def _restore_postgres(db_file: Path, database_url: str) -> None:
    _run(
        [
            _binary("pg_restore"),
            # Drop what the target has first (a migrated-but-empty database has the tables),
            # all in one transaction that stops at the first error: all or nothing.
            "--clean",
            "--if-exists",
            "--single-transaction",
            "--exit-on-error",
            "--no-owner",
            "--no-privileges",
            f"--dbname={_libpq_url(database_url)}",
            str(db_file),
        ],
        database_url,
    )


def _verify_restored(
    database_url: str, kind: DatabaseKind, store: RecordingStore, manifest: Manifest
) -> None:
    if kind == "sqlite":
        with _sqlite_readonly(_sqlite_path(database_url)) as conn:
            tables, recordings, _rev = _sqlite_contents(conn)
    else:
        engine = create_db_engine(database_url)
        try:
            with engine.connect() as conn:
                tables, recordings, _rev = _postgres_contents(conn)
        finally:
            engine.dispose()
    # A forced restore may leave tables the backup never had (a newer schema's): not ours.
    ours = {name: n for name, n in tables.items() if name in manifest.tables}
    _compare("restored database", ours, recordings, manifest)
    for entry in manifest.recordings:
        if not store.exists(entry.sha256):
            raise BackupError(f"restored store lacks recording {entry.sha256}")


def _compare(
    where: str, tables: dict[str, int], recordings: list[RecordingFile], manifest: Manifest
) -> None:
    if tables != manifest.tables:
        diff = ", ".join(
            f"{name}: {tables.get(name, 'absent')} vs {manifest.tables.get(name, 'absent')}"
            for name in sorted(set(tables) | set(manifest.tables))
            if tables.get(name) != manifest.tables.get(name)
        )
        raise BackupError(f"{where}: row counts differ from the manifest ({diff})")
    if recordings != manifest.recordings:
        raise BackupError(f"{where}: recording hashes differ from the manifest")


# --------------------------------------------------------------------------- helpers


@contextmanager
def _one_line_errors() -> Iterator[None]:
    """A database that cannot be reached, a full disk, a file we may not read: one line each."""
    try:
        yield
    except SQLAlchemyError as exc:
        cause = getattr(exc, "orig", None) or exc
        raise BackupError(f"database error: {_first_line(cause)}") from None
    except sqlite3.Error as exc:
        raise BackupError(f"SQLite error: {_first_line(exc)}") from None
    except OSError as exc:
        raise BackupError(_first_line(exc)) from None


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _kind(database_url: str) -> DatabaseKind:
    backend = make_url(database_url).get_backend_name()
    if backend == "sqlite":
        return "sqlite"
    if backend == "postgresql":
        return "postgresql"
    raise BackupError(f"cannot back up a {backend} database")


def _sqlite_path(database_url: str) -> Path:
    database = make_url(database_url).database
    if not database or database == ":memory:":
        raise BackupError("an in-memory SQLite database cannot be backed up or restored")
    return Path(database)


@contextmanager
def _sqlite_readonly(path: Path) -> Iterator[sqlite3.Connection]:
    conn = sqlite3.connect(f"{path.absolute().as_uri()}?mode=ro", uri=True)
    try:
        yield conn
    finally:
        conn.close()


def _quote(identifier: str) -> str:
    return '"' + identifier.replace('"', '""') + '"'


def _libpq_url(database_url: str) -> str:
    # libpq does not know SQLAlchemy's "+psycopg"; the password travels in PGPASSWORD,
    # never on a command line other users can read.
    url: URL = make_url(database_url).set(drivername="postgresql", password=None)
    return url.render_as_string(hide_password=False)


def _binary(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise BackupError(
            f"{name} not found on PATH: install the PostgreSQL client tools "
            "(the same major version as the server, or newer)"
        )
    return path


def _run(argv: list[str], database_url: str) -> None:
    env = dict(os.environ)
    password = make_url(database_url).password
    if password is not None:
        env["PGPASSWORD"] = str(password)
    result = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        detail = (result.stderr or result.stdout).strip().splitlines()
        raise BackupError(
            f"{Path(argv[0]).name} failed (exit {result.returncode}): "
            f"{detail[0] if detail else 'no output'}"
        )


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(_CHUNK):
            digest.update(chunk)
    return digest.hexdigest()


def _write_durably(path: Path, content: bytes) -> None:
    with path.open("wb") as f:
        f.write(content)
        f.flush()
        os.fsync(f.fileno())
