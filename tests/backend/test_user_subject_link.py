"""A subject-role login linked to one subject record (by code), its own training
context (GET /me/training), the server-side password-change gate, and migration 0007
(SQLite and PostgreSQL). Issue 13 items 1 and 2."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from backend.cli import main
from backend.db.migrate import upgrade
from backend.db.models import AuditEvent, Rig, Subject, TrainingSession, User
from tests.backend.conftest import PASSWORD, login, make_user
from tests.conftest import (
    FakeClock,
    create_postgres_database,
    drop_postgres_database,
    require,
)


def _subject(session_factory: sessionmaker[Session], code: str) -> int:
    with session_factory() as session, session.begin():
        subject = Subject(code=code)
        session.add(subject)
        session.flush()
        return subject.id


def _user_id(session_factory: sessionmaker[Session], email: str) -> int:
    with session_factory() as session:
        user = session.scalar(select(User).where(User.email == email))
        assert user is not None
        return user.id


def _audit(session_factory: sessionmaker[Session], action: str) -> list[AuditEvent]:
    with session_factory() as session:
        return list(session.scalars(select(AuditEvent).where(AuditEvent.action == action)))


def _new_user(client: TestClient, headers: dict[str, str], **body: object) -> TestClient:
    return client.post(  # type: ignore[return-value]
        "/api/v1/users",
        json={"email": "p@clinic.test", "password": PASSWORD, "role": "subject", **body},
        headers=headers,
    )


def test_create_a_subject_user_linked_by_code(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    sid = _subject(session_factory, "PT-07")
    r = _new_user(client, admin_headers, subject_code="pt-07")  # codes match case-blind
    assert r.status_code == 201, r.text
    assert r.json()["subject"] == {"id": sid, "code": "PT-07"}
    (event,) = [
        e for e in _audit(session_factory, "user.create") if e.entity_id == str(r.json()["id"])
    ]
    assert event.detail is not None
    assert {k: event.detail[k] for k in ("email", "role", "subject")} == {
        "email": "p@clinic.test",
        "role": "subject",
        "subject": "PT-07",
    }

    listed = {u["email"]: u for u in client.get("/api/v1/users", headers=admin_headers).json()}
    assert listed["p@clinic.test"]["subject"]["code"] == "PT-07"
    assert listed["admin@clinic.test"]["subject"] is None
    # The user sees their own link in /me and in the session probe.
    headers = login(client, "p@clinic.test")
    assert client.get("/api/v1/me", headers=headers).json()["subject"]["code"] == "PT-07"
    assert client.get("/api/v1/auth/session").json()["user"]["subject"]["code"] == "PT-07"


def test_unknown_code_wrong_role_and_taken_record_are_refused_naming_the_field(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    _subject(session_factory, "PT-08")
    unknown = _new_user(client, admin_headers, subject_code="NOPE-1")
    assert unknown.status_code == 422
    assert "subject_code" in unknown.json()["error"]["fields"]
    assert "NOPE-1" in unknown.json()["error"]["message"]
    therapist = _new_user(client, admin_headers, role="therapist", subject_code="PT-08")
    assert therapist.status_code == 422
    assert "subject_code" in therapist.json()["error"]["fields"]
    assert _new_user(client, admin_headers, subject_code="PT-08").status_code == 201
    taken = client.post(
        "/api/v1/users",
        json={
            "email": "q@clinic.test",
            "password": PASSWORD,
            "role": "subject",
            "subject_code": "PT-08",
        },
        headers=admin_headers,
    )
    assert taken.status_code == 409
    assert "p@clinic.test" in taken.json()["error"]["fields"]["subject_code"]
    # Nothing was created by the refused requests.
    emails = {u["email"] for u in client.get("/api/v1/users", headers=admin_headers).json()}
    assert emails == {"admin@clinic.test", "p@clinic.test"}


def test_patch_links_unlinks_and_role_change_clears_the_link(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    _subject(session_factory, "PT-09")
    _subject(session_factory, "PT-10")
    uid = _new_user(client, admin_headers).json()["id"]
    url = f"/api/v1/users/{uid}"

    linked = client.patch(url, json={"subject_code": "PT-09"}, headers=admin_headers)
    assert linked.status_code == 200 and linked.json()["subject"]["code"] == "PT-09"
    # Omitting subject_code keeps the link; another patch moves it.
    kept = client.patch(url, json={"is_active": True}, headers=admin_headers)
    assert kept.json()["subject"]["code"] == "PT-09"
    moved = client.patch(url, json={"subject_code": "PT-10"}, headers=admin_headers)
    assert moved.json()["subject"]["code"] == "PT-10"
    bad = client.patch(url, json={"subject_code": "ZZ-99"}, headers=admin_headers)
    assert bad.status_code == 422 and "subject_code" in bad.json()["error"]["fields"]
    unlinked = client.patch(url, json={"subject_code": None}, headers=admin_headers)
    assert unlinked.status_code == 200 and unlinked.json()["subject"] is None

    client.patch(url, json={"subject_code": "PT-09"}, headers=admin_headers)
    to_therapist = client.patch(url, json={"role": "therapist"}, headers=admin_headers)
    assert to_therapist.status_code == 200
    assert to_therapist.json()["role"] == "therapist" and to_therapist.json()["subject"] is None
    # A therapist cannot be linked; the record is free again for another login.
    refused = client.patch(url, json={"subject_code": "PT-09"}, headers=admin_headers)
    assert refused.status_code == 422
    both = client.patch(
        url, json={"role": "subject", "subject_code": "PT-09"}, headers=admin_headers
    )
    assert both.status_code == 200 and both.json()["subject"]["code"] == "PT-09"

    links = [e.detail for e in _audit(session_factory, "user.link_subject")]
    assert links == [
        {"subject": {"from": None, "to": "PT-09"}},
        {"subject": {"from": "PT-09", "to": "PT-10"}},
        {"subject": {"from": None, "to": "PT-09"}},
        {"subject": {"from": None, "to": "PT-09"}},
    ]
    unlinks = [e.detail for e in _audit(session_factory, "user.unlink_subject")]
    assert unlinks == [
        {"subject": {"from": "PT-10", "to": None}},
        {"subject": {"from": "PT-09", "to": None}},
    ]


def test_database_refuses_a_link_on_another_role_and_a_second_login(
    session_factory: sessionmaker[Session],
) -> None:
    sid = _subject(session_factory, "PT-11")
    with pytest.raises(IntegrityError), session_factory() as session, session.begin():
        session.add(User(email="t@x.test", role="therapist", password_hash="x", subject_id=sid))
    with session_factory() as session, session.begin():
        session.add(User(email="a@x.test", role="subject", password_hash="x", subject_id=sid))
    with pytest.raises(IntegrityError), session_factory() as session, session.begin():
        session.add(User(email="b@x.test", role="subject", password_hash="x", subject_id=sid))


# --- GET /me/training ---------------------------------------------------------------


def _training_session(
    session_factory: sessionmaker[Session], subject_id: int, sid: str, status: str
) -> None:
    with session_factory() as session, session.begin():
        rig = session.scalar(select(Rig).where(Rig.name == "rig-1"))
        if rig is None:
            rig = Rig(name="rig-1", token_hash=f"h-{sid}")
            session.add(rig)
            session.flush()
        session.add(
            TrainingSession(
                id=sid,
                subject_id=subject_id,
                rig_id=rig.id,
                protocol_name="quick-demo",
                protocol_spec={},
                position_limits={},
                status=status,
            )
        )


def test_me_training_gives_the_linked_subject_and_its_session_in_progress(
    client: TestClient,
    session_factory: sessionmaker[Session],
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    clock: FakeClock,
) -> None:
    mine = _subject(session_factory, "PT-12")
    other = _subject(session_factory, "PT-13")
    _new_user(client, admin_headers, subject_code="PT-12")
    client.cookies.clear()
    headers = login(client, "p@clinic.test")
    client.cookies.clear()
    url = "/api/v1/me/training"
    assert client.get(url, headers=headers).json() == {"subject_code": "PT-12", "session_id": None}

    _training_session(session_factory, mine, "s-done", "completed")
    _training_session(session_factory, other, "s-other", "running")
    assert client.get(url, headers=headers).json()["session_id"] is None
    _training_session(session_factory, mine, "s-running", "running")
    assert client.get(url, headers=headers).json()["session_id"] == "s-running"

    # Staff have no training context of their own.
    assert client.get(url, headers=therapist_headers).status_code == 403
    assert client.get(url, headers=admin_headers).status_code == 403
    assert client.get(url).status_code == 401


def test_me_training_without_a_link_says_so(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    _new_user(client, admin_headers)
    client.cookies.clear()
    headers = login(client, "p@clinic.test")
    body = client.get("/api/v1/me/training", headers=headers).json()
    assert body == {"subject_code": None, "session_id": None}


# --- must_change_password, enforced by the server ------------------------------------


def test_must_change_password_is_403_everywhere_but_the_way_out(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    uid = _user_id(session_factory, "t@clinic.test")
    generated = client.post(f"/api/v1/users/{uid}/reset-password", headers=admin_headers).json()[
        "password"
    ]
    headers = login(client, "t@clinic.test", generated)
    client.cookies.clear()

    for path in ("/api/v1/subjects", "/api/v1/cohorts/groups", "/api/v1/users"):
        refused = client.get(path, headers=headers)
        assert refused.status_code == 403, path
        error = refused.json()["error"]
        assert error["code"] == "password_change_required"
        assert "new password" in error["message"]
    created = client.post("/api/v1/subjects", json={"code": "X-1"}, headers=headers)
    assert created.status_code == 403
    assert created.json()["error"]["code"] == "password_change_required"
    ticket = client.post("/api/v1/gateway/tickets", headers=headers)
    assert ticket.json()["error"]["code"] == "password_change_required"

    # Still allowed: who am I, the deployment's config, changing it, signing out.
    assert client.get("/api/v1/me", headers=headers).json()["must_change_password"] is True
    assert client.get("/api/v1/config", headers=headers).status_code == 200
    session_probe = client.get("/api/v1/auth/session", headers=headers).json()
    assert session_probe["user"]["must_change_password"] is True
    changed = client.post(
        "/api/v1/auth/change-password",
        json={"current_password": generated, "new_password": "mine-and-only-mine"},
        headers=headers,
    )
    assert changed.status_code == 204
    assert client.get("/api/v1/subjects", headers=headers).status_code == 200
    assert client.post("/api/v1/auth/logout", headers=headers).status_code == 204


# --- CLI ------------------------------------------------------------------------------


@pytest.fixture
def cli_db(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("DUET_DATABASE_URL", url)
    monkeypatch.setenv("DUET_NEW_USER_PASSWORD", PASSWORD)
    assert main(["migrate"]) == 0
    engine = sa.create_engine(url)
    with engine.begin() as conn:
        conn.execute(
            sa.text(
                "INSERT INTO subjects (code, created_at, updated_at) VALUES "
                "('PT-20', '2026-06-01 09:00:00', '2026-06-01 09:00:00'), "
                "('PT-21', '2026-06-01 09:00:00', '2026-06-01 09:00:00')"
            )
        )
    engine.dispose()
    return url


def test_cli_add_with_subject_set_subject_and_unlink(
    cli_db: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["user", "add", "p@clinic.test", "--role", "subject", "--subject", "PT-20"]) == 0
    assert "linked to subject PT-20" in capsys.readouterr().out
    main(["user", "list"])
    (line,) = [ln for ln in capsys.readouterr().out.splitlines() if "p@clinic.test" in ln]
    assert line.rstrip().endswith("subject PT-20")

    assert main(["user", "set-subject", "p@clinic.test", "PT-21"]) == 0
    assert "p@clinic.test is linked to subject PT-21" in capsys.readouterr().out
    assert main(["user", "set-subject", "p@clinic.test", "--none"]) == 0
    assert "is not linked" in capsys.readouterr().out

    assert main(["user", "set-subject", "p@clinic.test", "NOPE"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "no subject record with the code NOPE" in err
    assert main(["user", "set-subject", "p@clinic.test"]) == 2
    assert "--none" in capsys.readouterr().err
    assert main(["user", "add", "t@clinic.test", "--role", "therapist", "--subject", "PT-20"]) == 2
    assert "subject role" in capsys.readouterr().err
    # Taken by another login: a conflict (exit 1).
    assert main(["user", "add", "q@clinic.test", "--role", "subject", "--subject", "PT-20"]) == 0
    assert main(["user", "set-subject", "p@clinic.test", "PT-20"]) == 1
    assert "already linked to q@clinic.test" in capsys.readouterr().err


# --- migration 0007 on data ------------------------------------------------------------


@pytest.fixture(params=["sqlite", "postgresql"])
def db_at_0006(
    request: pytest.FixtureRequest, tmp_path: Path, postgres_available: str | None
) -> Iterator[str]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'm.db'}"
        upgrade(url, "0006")
        yield url
        return
    require(postgres_available is None, postgres_available or "")
    url = create_postgres_database("duet_m0007")
    try:
        upgrade(url, "0006")
        yield url
    finally:
        drop_postgres_database(url)


def test_migration_0007_keeps_users_and_enforces_the_link(db_at_0006: str) -> None:
    engine = sa.create_engine(db_at_0006)
    try:
        with engine.begin() as conn:
            conn.execute(
                sa.text(
                    "INSERT INTO users (email, role, password_hash, is_active, created_at, "
                    "must_change_password) VALUES ('old@x.test', 'subject', 'h', true, "
                    "'2026-06-01 09:00:00', false)"
                )
            )
            conn.execute(
                sa.text(
                    "INSERT INTO subjects (code, created_at, updated_at) "
                    "VALUES ('PT-30', '2026-06-01 09:00:00', '2026-06-01 09:00:00')"
                )
            )
        upgrade(db_at_0006)
        with engine.begin() as conn:
            row = conn.execute(
                sa.text("SELECT email, subject_id FROM users WHERE email = 'old@x.test'")
            ).one()
            assert tuple(row) == ("old@x.test", None)
            sid = conn.execute(sa.text("SELECT id FROM subjects")).scalar_one()
            conn.execute(sa.text("UPDATE users SET subject_id = :s"), {"s": sid})
        fk_on = "PRAGMA foreign_keys=ON" if engine.dialect.name == "sqlite" else "SELECT 1"
        bad = [
            # another role may not hold a link
            "UPDATE users SET role = 'therapist'",
            # a second login on the same record
            "INSERT INTO users (email, role, password_hash, is_active, created_at, "
            f"must_change_password, subject_id) VALUES ('new@x.test', 'subject', 'h', true, "
            f"'2026-06-01 09:00:00', false, {sid})",
            # a record that does not exist
            "UPDATE users SET subject_id = 999999",
            # a linked record cannot be deleted (RESTRICT)
            "DELETE FROM subjects",
        ]
        for statement in bad:
            with pytest.raises(sa.exc.IntegrityError), engine.begin() as conn:
                conn.execute(sa.text(fk_on))
                conn.execute(sa.text(statement))
    finally:
        engine.dispose()
