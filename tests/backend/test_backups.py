"""`python -m backend backup` / `restore` against real SQLite and PostgreSQL deployments.

A deployment here is what a clinic runs: a migrated database and a recording
store directory, filled through the real API (users, a rig, a subject, an
assessment, a session, uploaded tasks; the audit trail comes with them). The
backup is restored into an empty deployment (new database, new store) and
every row and every recording must be found again, byte for byte.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, MetaData, create_engine, func, select, text

from backend.app import create_app
from backend.cli import main
from backend.db.migrate import upgrade
from backend.db.models import AuditEvent, Recording, TaskAttempt, TrainingSession
from backend.db.session import create_db_engine, make_session_factory
from backend.recordings.store import FileRecordingStore
from backend.services.backups import MANIFEST_NAME, BackupError, backup, restore
from backend.services.users import create_user
from backend.settings import Settings
from tests.backend.recordings import make_task_body, upload_task
from tests.conftest import (
    TEST_SECRET,
    create_postgres_database,
    drop_postgres_database,
    require,
)

PASSWORD = "a-long-clinic-password"


@dataclass
class Deployment:
    database_url: str
    recordings_dir: Path

    @property
    def settings(self) -> Settings:
        return Settings(
            env="test",
            database_url=self.database_url,
            secret_key=TEST_SECRET,
            recordings_dir=self.recordings_dir,
        )

    @property
    def store(self) -> FileRecordingStore:
        return FileRecordingStore(self.recordings_dir)

    def env(self, monkeypatch: pytest.MonkeyPatch) -> None:
        """Point `python -m backend` (which reads DUET_* like the server) at this deployment."""
        monkeypatch.setenv("DUET_ENV", "test")
        monkeypatch.setenv("DUET_SECRET_KEY", TEST_SECRET)
        monkeypatch.setenv("DUET_DATABASE_URL", self.database_url)
        monkeypatch.setenv("DUET_RECORDINGS_DIR", str(self.recordings_dir))


class _Deployments:
    """Makes empty deployments of one database kind; drops the PostgreSQL ones afterwards."""

    def __init__(self, kind: str, root: Path) -> None:
        self.kind, self.root, self.created = kind, root, 0
        self.postgres: list[str] = []

    def new(self, *, migrated: bool = True) -> Deployment:
        self.created += 1
        base = self.root / f"deployment-{self.created}"
        base.mkdir()
        if self.kind == "sqlite":
            url = f"sqlite:///{base / 'duet.db'}"
        else:
            url = create_postgres_database("duet_backup")
            self.postgres.append(url)
        if migrated:
            upgrade(url, recording_store=FileRecordingStore(base / "recordings"))
        return Deployment(url, base / "recordings")

    def close(self) -> None:
        for url in self.postgres:
            drop_postgres_database(url)


@pytest.fixture(params=["sqlite", "postgresql"])
def deployments(
    request: pytest.FixtureRequest, tmp_path: Path, postgres_available: str | None
) -> Iterator[_Deployments]:
    if request.param == "postgresql":
        require(postgres_available is None, postgres_available or "")
    made = _Deployments(request.param, tmp_path)
    try:
        yield made
    finally:
        made.close()


def _seed(deployment: Deployment, n_tasks: int = 3) -> dict[str, Any]:
    """Fill a deployment through the API, as a clinic would."""
    engine = create_db_engine(deployment.database_url)
    with make_session_factory(engine)() as session, session.begin():
        create_user(session, email="admin@clinic.test", password=PASSWORD, role="admin")
        create_user(session, email="pt@clinic.test", password=PASSWORD, role="therapist")
    app = create_app(deployment.settings, engine=engine, bootstrap_admin=False)
    with TestClient(app) as client:

        def login(email: str) -> dict[str, str]:
            r = client.post("/api/v1/auth/login", json={"email": email, "password": PASSWORD})
            assert r.status_code == 200, r.text
            client.cookies.clear()
            return {"Authorization": f"Bearer {r.json()['access_token']}"}

        admin, staff = login("admin@clinic.test"), login("pt@clinic.test")
        rig = client.post("/api/v1/rigs", json={"name": "rig-backup"}, headers=admin).json()
        subject = client.post(
            "/api/v1/subjects",
            json={
                "code": "BK-1",
                "rom_left_min_deg": -10,
                "rom_left_max_deg": 90,
                "rom_right_min_deg": -5,
                "rom_right_max_deg": 100,
            },
            headers=staff,
        ).json()
        assert client.post(
            f"/api/v1/subjects/{subject['id']}/assessments",
            json={"assessed_on": "2026-06-01", "assessor": "PT", "fma_total": 41},
            headers=staff,
        ).status_code in (200, 201)
        scheduled = client.post(
            "/api/v1/sessions",
            json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
            headers=staff,
        ).json()
        rig_headers = {"Authorization": f"Bearer {rig['token']}"}
        for i in range(n_tasks):
            task_id, body = make_task_body(
                scheduled["id"],
                offset_deg=0.5 * i,
                task_index=i % 2,
                attempt=1 + i // 2,
                seed=i,
                started_at=_wall_clock().isoformat(),  # ingest checks the session's lifetime
            )
            r = upload_task(client, rig_headers, task_id, body)
            assert r.status_code == 200, r.text
    engine.dispose()
    return {"session_id": scheduled["id"], "subject_id": subject["id"]}


def _rows(database_url: str) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every table (alembic_version included), in primary-key order."""
    engine = create_engine(database_url)
    try:
        metadata = MetaData()
        metadata.reflect(engine)
        with engine.connect() as conn:
            return {
                name: [
                    tuple(row)
                    for row in conn.execute(
                        select(table).order_by(*table.primary_key.columns or table.columns)
                    )
                ]
                for name, table in metadata.tables.items()
            }
    finally:
        engine.dispose()


def _cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_restore_into_an_empty_deployment_finds_every_row_and_recording(
    deployments: _Deployments, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    live = deployments.new()
    seeded = _seed(live)
    live.env(monkeypatch)
    code, out, err = _cli(["backup", str(tmp_path / "backup")])
    assert code == 0, err
    assert "3 recordings" in out and "hashes verified" in out
    manifest = json.loads((tmp_path / "backup" / MANIFEST_NAME).read_text())
    assert manifest["database"]["kind"] == deployments.kind
    assert manifest["tables"]["task_attempts"] == 3 and manifest["tables"]["audit_events"] > 0

    # An empty deployment: a new database nothing has touched, a new store directory.
    target = deployments.new(migrated=False)
    target.env(monkeypatch)
    code, out, err = _cli(["restore", str(tmp_path / "backup")])
    assert code == 0, err
    assert "restored" in out

    before, after = _rows(live.database_url), _rows(target.database_url)
    assert set(after) == set(before)
    for table in ("training_sessions", "task_attempts", "recordings", "audit_events"):
        assert after[table] == before[table] and before[table], table
    assert after == before
    engine = create_engine(target.database_url)
    with engine.connect() as conn:
        recordings = conn.execute(select(Recording.sha256, Recording.size_bytes)).all()
        audit = conn.scalar(select(func.count()).where(AuditEvent.action == "task.ingest"))
        session_status = conn.scalar(
            select(TrainingSession.status).where(TrainingSession.id == seeded["session_id"])
        )
    engine.dispose()
    assert len(recordings) == 3 and audit == 3 and session_status is not None
    for sha256, size in recordings:
        restored = target.store.get(sha256)  # hash-checked on read
        assert restored == live.store.get(sha256) and len(restored) == size
        assert hashlib.sha256(restored).hexdigest() == sha256

    # The restored deployment serves: the therapist's password works, samples load.
    with TestClient(create_app(target.settings, bootstrap_admin=False)) as client:
        r = client.post(
            "/api/v1/auth/login", json={"email": "pt@clinic.test", "password": PASSWORD}
        )
        assert r.status_code == 200
        headers = {"Authorization": f"Bearer {r.json()['access_token']}"}
        task_id = after["task_attempts"][0][0]
        parquet = client.get(f"/api/v1/tasks/{task_id}/samples.parquet", headers=headers)
        assert parquet.status_code == 200 and len(parquet.content) > 1000


def test_restore_into_a_migrated_but_empty_deployment(
    deployments: _Deployments, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What `migrate` leaves (tables, alembic_version, no rows) counts as empty: no --force."""
    live = deployments.new()
    _seed(live, n_tasks=1)
    live.env(monkeypatch)
    assert _cli(["backup", str(tmp_path / "b")])[0] == 0
    target = deployments.new(migrated=True)
    target.env(monkeypatch)
    code, _out, err = _cli(["restore", str(tmp_path / "b")])
    assert code == 0, err
    assert _rows(target.database_url) == _rows(live.database_url)


def test_restore_refuses_an_occupied_target_unless_forced(
    deployments: _Deployments, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    live = deployments.new()
    _seed(live, n_tasks=1)
    live.env(monkeypatch)
    assert _cli(["backup", str(tmp_path / "b")])[0] == 0
    other = deployments.new()
    _seed(other, n_tasks=2)
    other.env(monkeypatch)
    code, _out, err = _cli(["restore", str(tmp_path / "b")])
    assert code == 1
    assert err.count("\n") == 1 and "not empty" in err and "--force" in err
    assert _rows(other.database_url)["task_attempts"].__len__() == 2  # untouched
    code, _out, err = _cli(["restore", "--force", str(tmp_path / "b")])
    assert code == 0, err
    assert _rows(other.database_url) == _rows(live.database_url)


def test_backup_is_consistent_while_the_server_writes(tmp_path: Path) -> None:
    """Ingests keep committing during the backup; the snapshot still matches its recordings."""
    deployments = _Deployments("sqlite", tmp_path)
    live = deployments.new()
    seeded = _seed(live, n_tasks=1)
    engine = create_db_engine(live.database_url)
    rig_id = _scalar(engine, "SELECT id FROM rigs")
    stop = threading.Event()
    written: list[str] = []

    def keep_ingesting() -> None:
        from backend.db.models import Rig
        from backend.services.ingest import ingest_task

        factory = make_session_factory(engine)
        i = 10
        while not stop.is_set() and i < 40:
            task_id, body = make_task_body(
                seeded["session_id"],
                seed=i,
                offset_deg=0.01 * i,
                task_index=i % 2,
                attempt=i,
                started_at=_wall_clock().isoformat(),
            )
            with factory() as session, session.begin():
                rig = session.get(Rig, rig_id)
                assert rig is not None
                ingest_task(
                    session,
                    rig,
                    idempotency_key=task_id,
                    declared_sha256=None,
                    content=body,
                    now=_wall_clock(),
                    recordings=live.store,
                )
            written.append(task_id)
            i += 1

    writer = threading.Thread(target=keep_ingesting)
    writer.start()
    try:
        while not written:
            stop.wait(0.01)
        summary = backup(live.database_url, live.store, tmp_path / "b", now=_now)
    finally:
        stop.set()
        writer.join()
    engine.dispose()
    target = deployments.new(migrated=False)
    restored = restore(tmp_path / "b", target.database_url, target.store)
    assert restored.manifest == summary.manifest
    engine = create_engine(target.database_url)
    with engine.connect() as conn:
        tasks = conn.scalar(select(func.count()).select_from(TaskAttempt))
        hashes = conn.execute(select(Recording.sha256)).scalars().all()
    engine.dispose()
    assert tasks == len(hashes) == summary.manifest.tables["recordings"]
    assert all(target.store.exists(h) for h in hashes)


def _scalar(engine: Engine, sql: str) -> Any:
    with engine.connect() as conn:
        return conn.execute(text(sql)).scalar_one()


def _now() -> datetime:
    """The backup's created_at: any fixed time will do."""
    return datetime(2026, 6, 1, 12, 0, tzinfo=UTC)


def _wall_clock() -> datetime:
    # Sessions are created by the app's real clock, and ingest refuses a task that
    # starts outside its session's lifetime: uploads are stamped with the same clock.
    return datetime.now(UTC)


# --------------------------------------------------------------------------- bad input


@pytest.fixture
def sqlite_backup(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, Deployment]:
    """A small SQLite backup, and an empty target deployment the CLI points at."""
    deployments = _Deployments("sqlite", tmp_path)
    live = deployments.new()
    _seed(live, n_tasks=2)
    backup(live.database_url, live.store, tmp_path / "b", now=_now)
    target = deployments.new(migrated=False)
    target.env(monkeypatch)
    return tmp_path / "b", target


def _assert_refused(argv: list[str], target: Deployment, fragment: str) -> None:
    code, out, err = _cli(argv)
    assert code == 1 and out == ""
    assert err.startswith("restore failed: ") and err.count("\n") == 1, err
    assert fragment in err, err
    # Nothing half-restored: no database file, no recording written.
    assert not Path(target.database_url.removeprefix("sqlite:///")).exists()
    assert list(target.store.hashes()) == []


def test_restore_of_a_missing_directory_fails_in_one_line(
    sqlite_backup: tuple[Path, Deployment], tmp_path: Path
) -> None:
    _src, target = sqlite_backup
    _assert_refused(["restore", str(tmp_path / "nowhere")], target, "is not a directory")


def test_restore_of_a_corrupt_manifest_fails_in_one_line(
    sqlite_backup: tuple[Path, Deployment],
) -> None:
    src, target = sqlite_backup
    manifest = src / MANIFEST_NAME
    good = manifest.read_text()
    manifest.write_text(good[: len(good) // 2])
    _assert_refused(["restore", str(src)], target, "is not valid JSON")
    broken = json.loads(good)
    broken["recordings"][0]["sha256"] = "not-a-hash"
    manifest.write_text(json.dumps(broken))
    _assert_refused(["restore", str(src)], target, "recordings.0.sha256")
    broken = json.loads(good)
    broken["tables"]["task_attempts"] += 1
    manifest.write_text(json.dumps(broken))
    _assert_refused(["restore", str(src)], target, "task_attempts: 2 vs 3")


def test_restore_of_a_damaged_recording_or_database_fails_in_one_line(
    sqlite_backup: tuple[Path, Deployment],
) -> None:
    src, target = sqlite_backup
    manifest = json.loads((src / MANIFEST_NAME).read_text())
    victim = manifest["recordings"][1]["sha256"]
    path = src / "recordings" / victim[:2] / victim
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    _assert_refused(["restore", str(src)], target, f"recording {victim}")
    path.unlink()
    _assert_refused(["restore", str(src)], target, f"recording {victim} is not in")
    db = src / manifest["database"]["file"]
    db.write_bytes(db.read_bytes() + b"\0")
    _assert_refused(["restore", str(src)], target, "hashes to")


def test_backup_refuses_a_non_empty_destination_and_leaves_no_partial_copy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    deployments = _Deployments("sqlite", tmp_path)
    live = deployments.new()
    _seed(live, n_tasks=1)
    live.env(monkeypatch)
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "keep.txt").write_text("mine")
    code, _out, err = _cli(["backup", str(occupied)])
    assert code == 1 and "not an empty directory" in err and err.count("\n") == 1
    # A recording the database names but the store lost: the backup stops, leaves nothing.
    engine = create_engine(live.database_url)
    with engine.connect() as conn:
        sha256 = conn.execute(select(Recording.sha256)).scalar_one()
    engine.dispose()
    live.store.delete(sha256)
    with pytest.raises(BackupError, match=f"recording {sha256} is not in"):
        backup(live.database_url, live.store, tmp_path / "new", now=_now)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["deployment-1", "occupied"]


def test_an_unreachable_database_is_one_line_too(
    sqlite_backup: tuple[Path, Deployment],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    postgres_available: str | None,
) -> None:
    src, _target = sqlite_backup
    monkeypatch.setenv("DUET_DATABASE_URL", f"sqlite:///{tmp_path / 'absent' / 'duet.db'}")
    code, _out, err = _cli(["backup", str(tmp_path / "b2")])
    assert code == 1 and err.startswith("backup failed: no SQLite database at")
    assert err.count("\n") == 1
    require(postgres_available is None, postgres_available or "")
    from tests.conftest import POSTGRES_ADMIN_URL

    missing = POSTGRES_ADMIN_URL.rsplit("/", 1)[0] + "/duet_no_such_database"
    monkeypatch.setenv("DUET_DATABASE_URL", missing)
    code, _out, err = _cli(["backup", str(tmp_path / "b3")])
    assert code == 1 and err.startswith("backup failed: database error:"), err
    assert err.count("\n") == 1 and "duet_no_such_database" in err
    assert not (tmp_path / "b3").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".b3.partial-")]
    # A SQLite backup does not restore into PostgreSQL (and says so before connecting).
    code, _out, err = _cli(["restore", str(src)])
    assert code == 1 and "the target is postgresql" in err and err.count("\n") == 1
