"""The audit trail (issue 14 item 4): what is recorded, append-only in the database,
a hash chain `python -m backend audit verify` checks, and the admin's API over it."""

# ruff: noqa: F811  (pytest fixtures imported from test_sessions_ingest, used as arguments)

from __future__ import annotations

import csv
import io
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from backend.db.audit_guard import drop_statements
from backend.db.migrate import upgrade
from backend.db.models import AuditEvent
from backend.db.session import create_db_engine, make_session_factory
from backend.services import audit
from backend.services.audit_chain import GENESIS
from tests.backend.conftest import PASSWORD, login, make_user
from tests.backend.recordings import make_task_body, upload_task
from tests.backend.test_sessions_ingest import (  # noqa: F401  (fixtures)
    SUBJECT,
    rig,
    rig_headers,
    scheduled,
)
from tests.conftest import FakeClock, create_postgres_database, drop_postgres_database, require

ROOT = Path(__file__).resolve().parents[2]


def _events(session_factory: sessionmaker[Session], **where: Any) -> list[AuditEvent]:
    with session_factory() as session:
        query = sa.select(AuditEvent).order_by(AuditEvent.id)
        for name, value in where.items():
            query = query.where(getattr(AuditEvent, name) == value)
        return list(session.scalars(query))


def _actions(session_factory: sessionmaker[Session]) -> list[str]:
    return [e.action for e in _events(session_factory)]


# --- what is recorded --------------------------------------------------------------------


def test_login_logout_and_failed_login_are_recorded_with_address(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "ther@clinic.test", "therapist")
    bad = client.post(
        "/api/v1/auth/login", json={"email": "ther@clinic.test", "password": "not-it-at-all"}
    )
    assert bad.status_code == 401
    unknown = client.post(
        "/api/v1/auth/login", json={"email": "nobody@clinic.test", "password": "whatever-123"}
    )
    assert unknown.status_code == 401
    headers = login(client, "ther@clinic.test")
    assert client.post("/api/v1/auth/logout", headers=headers).status_code == 204

    failed = _events(session_factory, action="auth.login_failed")
    assert [(e.detail or {}).get("email") for e in failed] == [
        "ther@clinic.test",
        "nobody@clinic.test",
    ]
    assert [(e.detail or {}).get("reason") for e in failed] == ["wrong_password", "unknown_email"]
    assert failed[0].user_id is None and failed[0].address == "testclient"
    # The password tried is nowhere in the trail.
    assert all("not-it-at-all" not in str(e.detail) for e in _events(session_factory))
    (signed_in,) = _events(session_factory, action="auth.login")
    (signed_out,) = _events(session_factory, action="auth.logout")
    for event in (signed_in, signed_out):
        assert (event.actor_email, event.actor_role) == ("ther@clinic.test", "therapist")
        assert event.address == "testclient"


def test_address_comes_from_x_forwarded_for_only_through_a_trusted_proxy(
    settings: Any,
    db_engine: Any,
    session_factory: sessionmaker[Session],
    clock: FakeClock,
) -> None:
    from backend.app import create_app

    make_user(session_factory, "ther@clinic.test", "therapist")
    proxied = create_app(
        settings.model_copy(update={"trusted_proxies": "10.0.0.0/8"}),
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )
    wrong = {"email": "ther@clinic.test", "password": "wrong-wrong-wrong"}
    spoofed = {"X-Forwarded-For": "203.0.113.7"}
    with TestClient(proxied, client=("10.0.0.5", 40000)) as via_proxy:
        via_proxy.post("/api/v1/auth/login", json=wrong, headers=spoofed)
    with TestClient(proxied) as direct:  # not a trusted proxy: its header is not believed
        direct.post("/api/v1/auth/login", json=wrong, headers=spoofed)
    assert [e.address for e in _events(session_factory, action="auth.login_failed")] == [
        "203.0.113.7",
        "testclient",
    ]


def test_password_change_and_reset_are_recorded_without_secrets(
    client: TestClient, admin_headers: dict[str, str], session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "ther@clinic.test", "therapist")
    headers = login(client, "ther@clinic.test")
    client.cookies.clear()
    changed = client.post(
        "/api/v1/auth/change-password",
        json={"current_password": PASSWORD, "new_password": "plum-orbit-lantern-47"},
        headers=headers,
    )
    assert changed.status_code == 204, changed.text
    users = client.get("/api/v1/users", headers=admin_headers).json()
    uid = next(u["id"] for u in users if u["email"] == "ther@clinic.test")
    reset = client.post(f"/api/v1/users/{uid}/reset-password", headers=admin_headers)
    assert reset.status_code == 200, reset.text
    generated = reset.json()["password"]
    (change,) = _events(session_factory, action="user.change_password")
    (by_admin,) = _events(session_factory, action="user.reset_password")
    assert change.actor_email == "ther@clinic.test" and change.entity_id == str(uid)
    assert by_admin.actor_email == "admin@clinic.test" and by_admin.actor_role == "admin"
    trail = " ".join(str(e.detail) for e in _events(session_factory))
    assert generated not in trail and "plum-orbit-lantern-47" not in trail
    assert "argon2" not in trail


def test_subject_range_of_motion_change_keeps_before_and_after(
    client: TestClient, therapist_headers: dict[str, str], session_factory: sessionmaker[Session]
) -> None:
    sid = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()["id"]
    patched = client.patch(
        f"/api/v1/subjects/{sid}",
        json={"rom_left_max_deg": 110, "rom_right_min_deg": -5, "diagnosis": "stroke"},
        headers=therapist_headers,
    )
    assert patched.status_code == 200, patched.text
    (created,) = _events(session_factory, action="subject.create")
    assert (created.detail or {})["values"]["rom_left_max_deg"] == 90
    (update,) = _events(session_factory, action="subject.update")
    assert update.entity == "subject" and update.entity_id == str(sid)
    assert update.actor_email == "therapist@clinic.test"
    changes = (update.detail or {})["changes"]
    assert changes["rom_left_max_deg"] == {"from": 90, "to": 110}
    assert changes["diagnosis"] == {"from": None, "to": "stroke"}
    assert "rom_right_min_deg" not in changes  # given, but the same value


def test_reads_and_exports_of_patient_data_are_recorded(
    client: TestClient,
    therapist_headers: dict[str, str],
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    session_factory: sessionmaker[Session],
) -> None:
    session_id, subject_id = scheduled["id"], scheduled["subject_id"]
    task_id, body = make_task_body(session_id)
    assert upload_task(client, rig_headers, task_id, body).status_code == 200
    other = {**SUBJECT, "code": "S-200", "group_label": "ctrl"}
    assert client.post("/api/v1/subjects", json=other, headers=therapist_headers).is_success
    reads = {
        f"/api/v1/subjects/{subject_id}": ("subject.view", "subject", str(subject_id)),
        "/api/v1/subjects": ("subject.list", "subject", None),
        f"/api/v1/subjects/{subject_id}/progress": ("dashboard.view", "subject", str(subject_id)),
        f"/api/v1/subjects/{subject_id}/sessions": ("session.list", "subject", str(subject_id)),
        f"/api/v1/subjects/{subject_id}/assessments": (
            "assessment.list",
            "subject",
            str(subject_id),
        ),
        f"/api/v1/sessions/{session_id}": ("session.view", "session", session_id),
        f"/api/v1/sessions/{session_id}/report": ("session.report", "session", session_id),
        f"/api/v1/tasks/{task_id}": ("task.view", "task", task_id),
        f"/api/v1/tasks/{task_id}/samples?max_points=100": ("recording.view", "task", task_id),
        f"/api/v1/tasks/{task_id}/samples.csv": ("export.samples", "task", task_id),
        f"/api/v1/tasks/{task_id}/samples.parquet": ("export.samples", "task", task_id),
        f"/api/v1/sessions/{session_id}/metrics.csv": ("export.metrics", "session", session_id),
        f"/api/v1/subjects/{subject_id}/metrics.mat": (
            "export.metrics",
            "subject",
            str(subject_id),
        ),
        f"/api/v1/sessions/{session_id}/export.zip": ("export.zip", "session", session_id),
        f"/api/v1/subjects/{subject_id}/export.zip": ("export.zip", "subject", str(subject_id)),
        "/api/v1/cohorts/compare.csv?a_group=robot&b_group=ctrl": (
            "export.cohort",
            "cohort",
            None,
        ),
    }
    for path, expected in reads.items():
        before = len(_events(session_factory))
        response = client.get(path, headers=therapist_headers)
        assert response.status_code == 200, (path, response.text)
        new = _events(session_factory)[before:]
        assert [(e.action, e.entity, e.entity_id) for e in new] == [expected], path
        assert new[0].actor_email == "therapist@clinic.test", path
        assert new[0].address == "testclient", path
    formats = [
        (e.detail or {}).get("format")
        for e in _events(session_factory)
        if e.action.startswith("export.")
    ]
    assert formats == ["csv", "parquet", "csv", "mat", "zip", "zip", "csv"]
    # A read that fails (404) is not an access.
    before = len(_events(session_factory))
    assert client.get("/api/v1/subjects/999999", headers=therapist_headers).status_code == 404
    assert len(_events(session_factory)) == before


def test_a_rolled_back_change_leaves_no_audit_row(
    client: TestClient, therapist_headers: dict[str, str], session_factory: sessionmaker[Session]
) -> None:
    sid = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()["id"]
    before = _actions(session_factory)
    refused = client.patch(
        f"/api/v1/subjects/{sid}", json={"rom_left_max_deg": -50}, headers=therapist_headers
    )
    assert refused.status_code == 422
    assert _actions(session_factory) == before


def test_rows_written_through_the_app_form_one_chain(
    client: TestClient, therapist_headers: dict[str, str], session_factory: sessionmaker[Session]
) -> None:
    sid = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()["id"]
    client.get(f"/api/v1/subjects/{sid}", headers=therapist_headers)
    with session_factory() as session:
        result = audit.verify_chain(session)
    assert result.broken is None and result.rows >= 3


# --- append-only in the database ----------------------------------------------------------


def test_update_delete_and_truncate_are_refused_by_the_database(
    db_connection: sa.Connection, session_factory: sessionmaker[Session]
) -> None:
    with session_factory() as session, session.begin():
        audit.record(session, actor=None, action="test.event", entity="test", entity_id=1)
    statements = [
        "UPDATE audit_events SET detail = NULL",
        "UPDATE audit_events SET actor_email = 'someone@else'",
        "DELETE FROM audit_events",
    ]
    if db_connection.dialect.name == "postgresql":
        statements.append("TRUNCATE audit_events")
    for statement in statements:
        with (
            pytest.raises(sa.exc.DBAPIError, match="append-only"),
            db_connection.begin_nested(),
        ):
            db_connection.execute(sa.text(statement))
    count = db_connection.scalar(sa.text("SELECT count(*) FROM audit_events"))
    assert count == 1


def test_schema_made_by_create_all_has_the_triggers_too(tmp_path: Path) -> None:
    from backend.db.base import Base

    engine = create_db_engine(f"sqlite:///{tmp_path / 'scratch.db'}")
    try:
        Base.metadata.create_all(engine)
        factory = make_session_factory(engine)
        with factory() as session, session.begin():
            audit.record(session, actor=None, action="test.event", entity="test")
        with pytest.raises(sa.exc.DBAPIError, match="append-only"), engine.begin() as conn:
            conn.execute(sa.text("DELETE FROM audit_events"))
    finally:
        engine.dispose()


# --- the chain on a database of its own ---------------------------------------------------


@pytest.fixture(params=["sqlite", "postgresql"])
def fresh_database(
    request: pytest.FixtureRequest, tmp_path: Path, postgres_available: str | None
) -> Iterator[str]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'audit.db'}"
        upgrade(url)
        yield url
        return
    require(postgres_available is None, postgres_available or "")
    url = create_postgres_database("duet_audit")
    try:
        upgrade(url)
        yield url
    finally:
        drop_postgres_database(url)


def _cli(*args: str, url: str) -> subprocess.CompletedProcess[str]:
    import os

    return subprocess.run(
        [sys.executable, "-m", "backend", *args],
        cwd=ROOT,
        env={**os.environ, "DUET_DATABASE_URL": url},
        capture_output=True,
        text=True,
        timeout=120,
    )


def _write_events(url: str, n: int) -> None:
    engine = create_db_engine(url)
    try:
        factory = make_session_factory(engine)
        for i in range(n):
            with factory() as session, session.begin():
                audit.record(
                    session,
                    actor=None,
                    action="subject.update",
                    entity="subject",
                    entity_id=i,
                    detail={"changes": {"rom_left_max_deg": {"from": 90.0, "to": 100.0 + i}}},
                )
    finally:
        engine.dispose()


def test_verify_passes_on_an_intact_chain_and_names_a_tampered_row(fresh_database: str) -> None:
    url = fresh_database
    _write_events(url, 5)
    intact = _cli("audit", "verify", url=url)
    assert intact.returncode == 0, intact.stderr
    assert "intact: 5 rows" in intact.stdout
    head = _cli("audit", "head", url=url).stdout.strip()
    assert head.startswith("5:")
    anchored = _cli("audit", "verify", "--anchor", head, url=url)
    assert anchored.returncode == 0 and "1 anchor(s) matched" in anchored.stdout

    # Someone with DDL rights drops the triggers and rewrites a safety limit.
    engine = sa.create_engine(url)
    try:
        with engine.begin() as conn:
            for statement in drop_statements(conn.dialect.name):
                conn.execute(sa.text(statement))
            conn.execute(
                sa.text("UPDATE audit_events SET detail = :d WHERE id = 3"),
                {"d": '{"changes": {"rom_left_max_deg": {"from": 90.0, "to": 170.0}}}'},
            )
    finally:
        engine.dispose()
    broken = _cli("audit", "verify", url=url)
    assert broken.returncode == 1
    assert "BROKEN at row 3" in broken.stderr and "edited" in broken.stderr

    bad_anchor = _cli("audit", "verify", "--anchor", "nonsense", url=url)
    assert bad_anchor.returncode == 2 and "--anchor" in bad_anchor.stderr


def test_verify_with_an_anchor_finds_rows_cut_off_the_end(fresh_database: str) -> None:
    url = fresh_database
    _write_events(url, 4)
    head = _cli("audit", "head", url=url).stdout.strip()
    engine = sa.create_engine(url)
    try:
        with engine.begin() as conn:
            for statement in drop_statements(conn.dialect.name):
                conn.execute(sa.text(statement))
            conn.execute(sa.text("DELETE FROM audit_events WHERE id > 2"))
    finally:
        engine.dispose()
    assert _cli("audit", "verify", url=url).returncode == 0  # the rest still chains
    cut = _cli("audit", "verify", "--anchor", head, url=url)
    assert cut.returncode == 1 and "row 4" in cut.stderr and "gone" in cut.stderr


def test_concurrent_writers_on_postgresql_keep_one_chain(postgres_available: str | None) -> None:
    require(postgres_available is None, postgres_available or "")
    url = create_postgres_database("duet_audit_race")
    writers, per_writer = 8, 6
    try:
        upgrade(url)
        engine = create_db_engine(url, pool_size=writers, max_overflow=0)
        factory = make_session_factory(engine)
        start = threading.Barrier(writers)
        errors: list[BaseException] = []

        def write(n: int) -> None:
            try:
                start.wait(timeout=60)
                for i in range(per_writer):
                    with factory() as session, session.begin():
                        audit.record(
                            session, actor=None, action="race.write", entity="w", entity_id=n
                        )
                        # Work in the same transaction after the row was recorded.
                        session.execute(sa.text("SELECT pg_sleep(0.001)"))
                        assert i >= 0
            except BaseException as exc:  # reported below
                errors.append(exc)

        threads = [threading.Thread(target=write, args=(n,)) for n in range(writers)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        assert errors == []
        with factory() as session:
            result = audit.verify_chain(session)
            prevs = session.scalars(sa.select(AuditEvent.prev_hash)).all()
            ids = session.scalars(sa.select(AuditEvent.id).order_by(AuditEvent.id)).all()
        engine.dispose()
        assert result.broken is None and result.rows == writers * per_writer
        assert len(set(prevs)) == len(prevs)  # no two rows follow the same row: no fork
        assert list(ids) == list(range(1, writers * per_writer + 1))
        assert GENESIS in prevs
    finally:
        drop_postgres_database(url)


def test_migration_chains_the_rows_that_were_there(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0010")  # the revision before the audit trail
    engine = sa.create_engine(url)
    try:
        with engine.begin() as conn:
            conn.execute(
                sa.text(
                    "INSERT INTO users (id, email, role, password_hash, is_active, created_at, "
                    "must_change_password) VALUES (1, 'old@clinic.test', 'therapist', 'h', 1, "
                    "'2026-01-01 00:00:00.000000', 0)"
                )
            )
            for i in range(3):
                conn.execute(
                    sa.text(
                        "INSERT INTO audit_events (at, user_id, action, entity, entity_id, "
                        "detail) VALUES (:at, 1, 'subject.update', 'subject', '1', :d)"
                    ),
                    {"at": f"2026-01-0{i + 1} 10:00:00.000000", "d": '{"fields": ["code"]}'},
                )
    finally:
        engine.dispose()
    upgrade(url)
    verified = _cli("audit", "verify", url=url)
    assert verified.returncode == 0, verified.stderr
    assert "intact: 3 rows" in verified.stdout
    engine = sa.create_engine(url)
    try:
        with engine.connect() as conn:
            emails = conn.scalars(sa.text("SELECT actor_email FROM audit_events")).all()
            # No foreign key left that could null the actor: the user row can go.
            conn.execute(sa.text("PRAGMA foreign_keys=ON"))
            conn.execute(sa.text("DELETE FROM users WHERE id = 1"))
            left = conn.execute(sa.text("SELECT user_id, actor_email FROM audit_events")).all()
    finally:
        engine.dispose()
    assert emails == ["old@clinic.test"] * 3
    assert [tuple(r) for r in left] == [(1, "old@clinic.test")] * 3


# --- the admin's API ----------------------------------------------------------------------


def test_audit_api_filters_pages_and_is_for_admins_only(
    client: TestClient,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    session_factory: sessionmaker[Session],
    clock: FakeClock,
) -> None:
    sid = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()["id"]
    clock.advance(20 * 60)  # within the sessions' idle timeout
    client.patch(
        f"/api/v1/subjects/{sid}", json={"rom_left_max_deg": 100}, headers=therapist_headers
    )
    client.get(f"/api/v1/subjects/{sid}", headers=therapist_headers)

    def get(**params: Any) -> dict[str, Any]:
        response = client.get("/api/v1/audit", params=params, headers=admin_headers)
        assert response.status_code == 200, response.text
        return response.json()

    by_record = get(entity="subject", entity_id=str(sid))
    assert [e["action"] for e in by_record["items"]] == [
        "subject.view",
        "subject.update",
        "subject.create",
    ]  # newest first
    update = by_record["items"][1]
    assert update["detail"]["changes"]["rom_left_max_deg"] == {"from": 90, "to": 100}
    assert update["actor_email"] == "therapist@clinic.test" and len(update["hash"]) == 64
    therapist_id = update["user_id"]
    assert get(action="subject.update")["total"] == 1
    assert get(action="subject")["total"] == 3  # a prefix matches its sub-actions
    assert get(user_id=therapist_id, entity="subject")["total"] == 3
    assert get(actor="THERAPIST@", action="subject")["total"] == 3
    later = get(since="2026-06-01T09:10:00Z", entity="subject")
    assert [e["action"] for e in later["items"]] == ["subject.view", "subject.update"]
    earlier = get(until="2026-06-01T09:10:00Z", entity="subject")
    assert [e["action"] for e in earlier["items"]] == ["subject.create"]
    page = get(page=2, page_size=1, entity="subject")
    assert page["total"] == 3 and [e["action"] for e in page["items"]] == ["subject.update"]

    naive = client.get(
        "/api/v1/audit", params={"since": "2026-06-01T09:00:00"}, headers=admin_headers
    )
    assert naive.status_code == 422 and "since" in naive.text
    backwards = client.get(
        "/api/v1/audit",
        params={"since": "2026-06-02T00:00:00Z", "until": "2026-06-01T00:00:00Z"},
        headers=admin_headers,
    )
    assert backwards.status_code == 422 and "until" in backwards.text
    extreme = client.get(
        "/api/v1/audit", params={"since": "0001-01-01T00:00:00+05:00"}, headers=admin_headers
    )
    assert extreme.status_code == 422 and "since" in extreme.text
    for number in ("0.5", "1700000000"):  # not read as a Unix time
        refused = client.get("/api/v1/audit", params={"until": number}, headers=admin_headers)
        assert refused.status_code == 422 and "until" in refused.text

    # Reading the trail is itself recorded.
    views = get(action="audit.view")
    assert views["total"] >= 8 and views["items"][0]["actor_email"] == "admin@clinic.test"

    for path in ("/api/v1/audit", "/api/v1/audit.csv"):
        assert client.get(path, headers=therapist_headers).status_code == 403
        assert client.get(path).status_code == 401


def test_subject_role_cannot_read_the_audit(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "pat@clinic.test", "subject")
    headers = login(client, "pat@clinic.test")
    client.cookies.clear()
    assert client.get("/api/v1/audit", headers=headers).status_code == 403
    assert client.get("/api/v1/audit.csv", headers=headers).status_code == 403


def test_audit_csv_export_neutralises_formulas_and_is_recorded(
    client: TestClient, admin_headers: dict[str, str], session_factory: sessionmaker[Session]
) -> None:
    client.post(
        "/api/v1/subjects",
        json={**SUBJECT, "code": "S-1", "group_label": "=1+1"},
        headers=admin_headers,
    )
    with session_factory() as session, session.begin():
        audit.record(session, actor=None, action="test.event", entity="x", entity_id="=cmd|1")
    response = client.get("/api/v1/audit.csv", params={"action": "subject"}, headers=admin_headers)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(response.text)))
    assert [r["action"] for r in rows] == ["subject.create"]
    assert rows[0]["actor_email"] == "admin@clinic.test" and len(rows[0]["hash"]) == 64
    assert "=1+1" in rows[0]["detail"]  # inside JSON text that starts with {, not a formula
    everything = client.get("/api/v1/audit.csv", headers=admin_headers).text
    for line in csv.reader(io.StringIO(everything)):
        assert not any(cell.startswith(("=", "+", "-", "@")) for cell in line), line
    assert "'=cmd|1" in everything
    first, second = _events(session_factory, action="audit.export")
    assert first.actor_email == "admin@clinic.test" and first.detail == {"action": "subject"}
    assert second.detail == {}
