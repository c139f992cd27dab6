"""The content-addressed recording store, ingest writing into it, and the migration that
moved the BLOBs out of the database (upgrade and downgrade, SQLite and PostgreSQL)."""

from __future__ import annotations

import hashlib
import os
import time
import uuid
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from alembic.script import ScriptDirectory
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from backend.db.migrate import alembic_config, downgrade, upgrade
from backend.db.models import Recording
from backend.recordings.store import (
    FileRecordingStore,
    RecordingCorrupt,
    RecordingMissing,
    prune_unreferenced,
)
from tests.backend.recordings import make_task_body, upload_task
from tests.conftest import create_postgres_database, drop_postgres_database, require


def test_put_is_content_addressed_sharded_and_idempotent(tmp_path: Path) -> None:
    store = FileRecordingStore(tmp_path / "rec")
    assert not (tmp_path / "rec").exists()  # nothing is created before the first write
    sha256 = store.put(b"samples")
    assert sha256 == hashlib.sha256(b"samples").hexdigest()
    path = tmp_path / "rec" / sha256[:2] / sha256
    assert path.read_bytes() == b"samples"
    assert store.put(b"samples") == sha256
    assert store.get(sha256) == b"samples" and store.exists(sha256)
    assert list(store.hashes()) == [sha256]
    assert [p.name for p in path.parent.iterdir()] == [sha256]  # no temporary file left
    store.delete(sha256)
    assert not store.exists(sha256) and list(store.hashes()) == []


def test_reads_are_checked_against_the_hash(tmp_path: Path) -> None:
    store = FileRecordingStore(tmp_path)
    sha256 = store.put(b"abc" * 1000)
    store.path(sha256).write_bytes(b"abd" * 1000)  # same size, different bytes
    with pytest.raises(RecordingCorrupt, match="hashes to"):
        store.get(sha256)
    store.put(b"abc" * 1000)  # same size: trusted as present, not rewritten
    with pytest.raises(RecordingCorrupt):
        store.get(sha256)
    store.path(sha256).write_bytes(b"ab")  # truncated: the next put repairs it
    store.put(b"abc" * 1000)
    assert store.get(sha256) == b"abc" * 1000
    with pytest.raises(RecordingMissing):
        store.get("0" * 64)


@pytest.mark.parametrize("bad", ["../../etc/passwd", "ABC", "0" * 63, "g" * 64])
def test_a_hash_is_never_a_path(tmp_path: Path, bad: str) -> None:
    with pytest.raises(ValueError, match="SHA-256"):
        FileRecordingStore(tmp_path).get(bad)


def test_a_failed_write_leaves_no_object(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = FileRecordingStore(tmp_path)

    def no_space(_fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)
    with pytest.raises(OSError, match="No space"):
        store.put(b"half")
    monkeypatch.undo()
    assert list(store.hashes()) == []
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


def upload_one_task(
    client: TestClient,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    name: str,
) -> tuple[str, bytes]:
    """Register a rig, add a subject, schedule a session and upload one task through the
    API; returns (task id, the uploaded bytes)."""
    rig = client.post("/api/v1/rigs", json={"name": f"rig-{name}"}, headers=admin_headers).json()
    subject = client.post(
        "/api/v1/subjects",
        json={
            "code": name.upper(),
            "rom_left_min_deg": -10,
            "rom_left_max_deg": 90,
            "rom_right_min_deg": -5,
            "rom_right_max_deg": 100,
        },
        headers=therapist_headers,
    )
    scheduled = client.post(
        "/api/v1/sessions",
        json={
            "subject_id": subject.json()["id"],
            "rig_id": rig["id"],
            "protocol_name": "quick-demo",
        },
        headers=therapist_headers,
    ).json()
    assert "id" in scheduled, scheduled
    task_id, body = make_task_body(scheduled["id"])
    r = upload_task(client, {"Authorization": f"Bearer {rig['token']}"}, task_id, body)
    assert r.status_code == 200, r.text
    return task_id, body


def test_upload_stores_bytes_in_the_store_and_only_metadata_in_the_database(
    client: TestClient,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    db_session: Session,
    app: Any,
) -> None:
    task_id, body = upload_one_task(client, admin_headers, therapist_headers, "st-1")
    sha256 = hashlib.sha256(body).hexdigest()
    row = db_session.get(Recording, task_id)
    assert row is not None and row.sha256 == sha256 and row.size_bytes == len(body)
    assert "content" not in sa.inspect(Recording).columns
    assert app.state.recording_store.get(sha256) == body
    samples = client.get(
        f"/api/v1/tasks/{task_id}/samples?max_points=100", headers=therapist_headers
    )
    assert samples.status_code == 200 and samples.json()["n"] <= 102

    # Prune: only objects no row names, and only old ones (a fresh one may be an upload
    # whose row is about to commit).
    store = app.state.recording_store
    orphan_old, orphan_new = store.put(b"rolled back long ago"), store.put(b"in flight")
    day_ago = time.time() - 86400
    for old in (sha256, orphan_old):
        os.utime(store.path(old), (day_ago, day_ago))
    now = datetime.now(UTC)
    assert prune_unreferenced(db_session, store, now=now, min_age=timedelta(hours=1)) == [
        orphan_old
    ]
    assert sorted(store.hashes()) == sorted([sha256, orphan_new])
    assert store.get(sha256) == body


# --------------------------------------------------------------------------- migration


def _revisions() -> tuple[str, str]:
    """(the revision that moves recordings out, the one before it)."""
    script = ScriptDirectory.from_config(alembic_config("sqlite://"))
    for rev in script.walk_revisions():
        if rev.path.endswith("_recording_store.py"):
            assert isinstance(rev.down_revision, str)
            return rev.revision, rev.down_revision
    raise AssertionError("no recording-store migration")


@pytest.fixture(params=["sqlite", "postgresql"])
def blank_database(
    request: pytest.FixtureRequest, tmp_path: Path, postgres_available: str | None
) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'old.db'}"
        return
    require(postgres_available is None, postgres_available or "")
    url = create_postgres_database("duet_blobs")
    try:
        yield url
    finally:
        drop_postgres_database(url)


def _fill(conn: sa.Connection, table: sa.Table, given: dict[str, Any]) -> None:
    """Insert one row: the given values, plausible ones for every other NOT NULL column."""
    row = dict(given)
    for column in table.columns:
        if column.name in row or column.nullable or column.autoincrement is True:
            continue
        if column.primary_key and isinstance(column.type, sa.Integer):
            continue
        python_type = column.type.python_type if not isinstance(column.type, sa.JSON) else dict
        row[column.name] = {
            str: "x",
            int: 1,
            float: 0.0,
            bool: True,
            dict: {},
            datetime: datetime(2026, 1, 1, tzinfo=UTC),
        }[python_type]
    conn.execute(table.insert().values(**row))


def _old_rows(database_url: str, bodies: dict[str, bytes], wrong_hash: str | None = None) -> None:
    """Rows as the BLOB schema held them: a session whose tasks carry their recordings."""
    engine = sa.create_engine(database_url)
    try:
        meta = sa.MetaData()
        meta.reflect(engine)
        t = meta.tables
        with engine.begin() as conn:
            _fill(conn, t["users"], {"id": 1, "email": "a@b.c", "role": "admin"})
            _fill(conn, t["subjects"], {"id": 1, "code": "OLD-1"})
            _fill(conn, t["rigs"], {"id": 1, "name": "r", "token_hash": "h"})
            _fill(
                conn,
                t["training_sessions"],
                {"id": "s" * 36, "subject_id": 1, "rig_id": 1, "status": "completed"},
            )
            for i, (task_id, body) in enumerate(bodies.items()):
                sha256 = hashlib.sha256(body).hexdigest()
                _fill(
                    conn,
                    t["task_attempts"],
                    {
                        "id": task_id,
                        "session_id": "s" * 36,
                        "task_index": i,
                        "kind": "task",
                        "status": "completed",
                        "body_sha256": sha256,
                    },
                )
                conn.execute(
                    t["recordings"]
                    .insert()
                    .values(
                        task_id=task_id,
                        media_type="application/vnd.apache.parquet",
                        size_bytes=len(body),
                        sha256=wrong_hash if task_id == list(bodies)[-1] and wrong_hash else sha256,
                        content=body,
                    )
                )
    finally:
        engine.dispose()


def _query(database_url: str, sql: str) -> list[Any]:
    engine = sa.create_engine(database_url)
    try:
        with engine.connect() as conn:
            return list(conn.execute(sa.text(sql)).all())
    finally:
        engine.dispose()


def test_migration_moves_blobs_into_the_store_and_back(blank_database: str, tmp_path: Path) -> None:
    ours, before = _revisions()
    store = FileRecordingStore(tmp_path / "recordings")
    upgrade(blank_database, before, recording_store=store)
    bodies = {str(uuid.uuid4()): os.urandom(3000 + i) for i in range(3)}
    # One row's hash is wrong on purpose: the store keys objects by what the bytes are.
    _old_rows(blank_database, bodies, wrong_hash="0" * 64)

    upgrade(blank_database, ours, recording_store=store)
    engine = sa.create_engine(blank_database)
    try:
        columns = {c["name"] for c in sa.inspect(engine).get_columns("recordings")}
    finally:
        engine.dispose()
    assert "content" not in columns
    rows = dict(_query(blank_database, "SELECT task_id, sha256 FROM recordings"))
    for task_id, body in bodies.items():
        assert rows[task_id] == hashlib.sha256(body).hexdigest()
        assert store.get(rows[task_id]) == body
    assert sorted(store.hashes()) == sorted(rows.values())

    downgrade(blank_database, before, recording_store=store)
    back = dict(_query(blank_database, "SELECT task_id, content FROM recordings"))
    assert {k: bytes(v) for k, v in back.items()} == bodies

    # With an object gone, the downgrade fails loudly instead of losing a recording, and
    # rolls back: the database stays at the store revision with its rows.
    upgrade(blank_database, ours, recording_store=store)
    store.delete(rows[next(iter(bodies))])
    with pytest.raises(RecordingMissing):
        downgrade(blank_database, before, recording_store=store)
    assert _query(blank_database, "SELECT version_num FROM alembic_version") == [(ours,)]
    assert len(_query(blank_database, "SELECT task_id FROM recordings")) == 3


def test_migration_without_a_given_store_uses_the_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`alembic upgrade head` (or the server's own upgrade) finds DUET_RECORDINGS_DIR."""
    from backend.settings import get_settings

    url = f"sqlite:///{tmp_path / 'env.db'}"
    ours, before = _revisions()
    upgrade(url, before)
    body = os.urandom(5000)
    _old_rows(url, {str(uuid.uuid4()): body})
    monkeypatch.setenv("DUET_RECORDINGS_DIR", str(tmp_path / "from-env"))
    get_settings.cache_clear()
    try:
        upgrade(url, ours)
    finally:
        get_settings.cache_clear()
    sha256 = hashlib.sha256(body).hexdigest()
    assert FileRecordingStore(tmp_path / "from-env").get(sha256) == body


@pytest.mark.parametrize("damage", ["missing", "corrupt"])
def test_a_lost_recording_is_a_clear_503_not_a_500(
    client: TestClient,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    app: Any,
    damage: str,
) -> None:
    task_id, body = upload_one_task(client, admin_headers, therapist_headers, f"lost-{damage}")
    sha256 = hashlib.sha256(body).hexdigest()
    path = app.state.recording_store.path(sha256)
    if damage == "missing":
        path.unlink()
    else:
        path.write_bytes(b"not what was stored")

    r = client.get(f"/api/v1/tasks/{task_id}/samples?max_points=10", headers=therapist_headers)
    assert r.status_code == 503, r.text
    error = r.json()["error"]
    assert error["code"] == "recording_unavailable"
    assert "backup" in error["message"]
    assert str(path) not in r.text  # the store's layout stays in the server's log
