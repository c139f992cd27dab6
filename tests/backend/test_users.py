"""Admin user management over REST (SQLite and PostgreSQL) and the `user` CLI."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.cli import main
from backend.db.models import AuditEvent, User
from tests.backend.conftest import PASSWORD, login, make_user
from tests.conftest import FakeClock


def _user_id(session_factory: sessionmaker[Session], email: str) -> int:
    with session_factory() as session:
        user = session.scalar(select(User).where(User.email == email))
        assert user is not None
        return user.id


def _audit(session_factory: sessionmaker[Session], action: str) -> list[AuditEvent]:
    with session_factory() as session:
        return list(session.scalars(select(AuditEvent).where(AuditEvent.action == action)))


def _signed_in(client: TestClient, email: str, password: str = PASSWORD) -> dict[str, str]:
    headers = login(client, email, password)
    client.cookies.clear()  # the Bearer token alone must carry each request
    return headers


def test_list_shows_role_active_and_last_login(
    client: TestClient,
    session_factory: sessionmaker[Session],
    admin_headers: dict[str, str],
    clock: FakeClock,
) -> None:
    make_user(session_factory, "never@clinic.test", "subject")
    make_user(session_factory, "t@clinic.test", "therapist")
    clock.advance(60)
    _signed_in(client, "t@clinic.test")
    rows = {u["email"]: u for u in client.get("/api/v1/users", headers=admin_headers).json()}
    assert rows["never@clinic.test"]["last_login_at"] is None
    assert rows["never@clinic.test"]["role"] == "subject"
    assert rows["t@clinic.test"]["is_active"] is True
    assert rows["t@clinic.test"]["last_login_at"].startswith("2026-06-01T09:01:00")
    assert rows["admin@clinic.test"]["last_login_at"].startswith("2026-06-01T09:00:00")


def test_non_admin_cannot_manage_users(
    client: TestClient, session_factory: sessionmaker[Session], therapist_headers: dict[str, str]
) -> None:
    make_user(session_factory, "other@clinic.test", "therapist")
    other = _user_id(session_factory, "other@clinic.test")
    assert client.get("/api/v1/users", headers=therapist_headers).status_code == 403
    patch = client.patch(
        f"/api/v1/users/{other}", json={"is_active": False}, headers=therapist_headers
    )
    assert patch.status_code == 403
    reset = client.post(f"/api/v1/users/{other}/reset-password", headers=therapist_headers)
    assert reset.status_code == 403


def test_deactivation_ends_an_existing_token_at_once_and_blocks_login(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    token = _signed_in(client, "t@clinic.test")
    assert client.get("/api/v1/me", headers=token).status_code == 200
    uid = _user_id(session_factory, "t@clinic.test")

    off = client.patch(f"/api/v1/users/{uid}", json={"is_active": False}, headers=admin_headers)
    assert off.status_code == 200 and off.json()["is_active"] is False
    assert client.get("/api/v1/me", headers=token).status_code == 401
    refused = client.post(
        "/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD}
    )
    assert refused.status_code == 401

    # Reactivating restores login, but not the sessions revoked by the deactivation.
    on = client.patch(f"/api/v1/users/{uid}", json={"is_active": True}, headers=admin_headers)
    assert on.status_code == 200 and on.json()["is_active"] is True
    assert client.get("/api/v1/me", headers=token).status_code == 401
    assert client.get("/api/v1/me", headers=_signed_in(client, "t@clinic.test")).status_code == 200

    (deactivated,) = _audit(session_factory, "user.deactivate")
    assert deactivated.entity_id == str(uid) and deactivated.detail is not None
    assert deactivated.detail["sessions_revoked"] == 1
    assert deactivated.user_id == _user_id(session_factory, "admin@clinic.test")
    assert len(_audit(session_factory, "user.reactivate")) == 1


def test_change_role_is_audited(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    uid = _user_id(session_factory, "t@clinic.test")
    r = client.patch(f"/api/v1/users/{uid}", json={"role": "admin"}, headers=admin_headers)
    assert r.status_code == 200 and r.json()["role"] == "admin"
    (event,) = _audit(session_factory, "user.set_role")
    assert event.detail == {"role": {"from": "therapist", "to": "admin"}}


def test_bad_patch_is_422_naming_the_field(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    uid = _user_id(session_factory, "t@clinic.test")
    r = client.patch(f"/api/v1/users/{uid}", json={"role": "wizard"}, headers=admin_headers)
    assert r.status_code == 422 and "role" in r.json()["error"]["fields"]
    missing = client.patch("/api/v1/users/99999", json={"role": "admin"}, headers=admin_headers)
    assert missing.status_code == 404
    huge = client.post("/api/v1/users/877186391224/reset-password", headers=admin_headers)
    assert huge.status_code == 422  # beyond INT32: refused by the path type, not a driver error


def test_last_active_admin_cannot_deactivate_or_demote_themselves(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    me = _user_id(session_factory, "admin@clinic.test")
    off = client.patch(f"/api/v1/users/{me}", json={"is_active": False}, headers=admin_headers)
    assert off.status_code == 409
    assert "last active admin" in off.json()["error"]["message"]
    assert "is_active" in off.json()["error"]["fields"]
    demote = client.patch(f"/api/v1/users/{me}", json={"role": "therapist"}, headers=admin_headers)
    assert demote.status_code == 409 and "role" in demote.json()["error"]["fields"]
    # Nothing changed, and the admin is still signed in.
    assert client.get("/api/v1/me", headers=admin_headers).json()["role"] == "admin"

    # With a second active admin, stepping down is allowed.
    make_user(session_factory, "admin2@clinic.test", "admin")
    ok = client.patch(f"/api/v1/users/{me}", json={"role": "therapist"}, headers=admin_headers)
    assert ok.status_code == 200 and ok.json()["role"] == "therapist"


def test_reset_password_returns_a_working_one_time_password_once(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    old_token = _signed_in(client, "t@clinic.test")
    uid = _user_id(session_factory, "t@clinic.test")
    r = client.post(f"/api/v1/users/{uid}/reset-password", headers=admin_headers)
    assert r.status_code == 200
    generated = r.json()["password"]
    assert len(generated) >= 16 and generated != PASSWORD
    # The old password and the old session stop working; the generated one signs in.
    assert client.get("/api/v1/me", headers=old_token).status_code == 401
    old = client.post("/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD})
    assert old.status_code == 401
    assert (
        client.get("/api/v1/me", headers=_signed_in(client, "t@clinic.test", generated)).json()[
            "email"
        ]
        == "t@clinic.test"
    )
    # It is stored only as a hash and never appears in the list or the audit trail.
    listing = client.get("/api/v1/users", headers=admin_headers).text
    assert generated not in listing
    (event,) = _audit(session_factory, "user.reset_password")
    assert generated not in str(event.detail)
    again = client.post(f"/api/v1/users/{uid}/reset-password", headers=admin_headers)
    assert again.json()["password"] != generated


def test_change_own_password(client: TestClient, session_factory: sessionmaker[Session]) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    this = _signed_in(client, "t@clinic.test")
    other = _signed_in(client, "t@clinic.test")
    url = "/api/v1/auth/change-password"
    wrong = client.post(
        url, json={"current_password": "nope", "new_password": "a-new-long-one"}, headers=this
    )
    assert wrong.status_code == 422 and "current_password" in wrong.json()["error"]["fields"]
    short = client.post(
        url, json={"current_password": PASSWORD, "new_password": "short"}, headers=this
    )
    assert short.status_code == 422 and "new_password" in short.json()["error"]["fields"]
    same = client.post(
        url, json={"current_password": PASSWORD, "new_password": PASSWORD}, headers=this
    )
    assert same.status_code == 422 and "new_password" in same.json()["error"]["fields"]
    unauth = client.post(url, json={"current_password": PASSWORD, "new_password": "x" * 12})
    assert unauth.status_code == 401

    ok = client.post(
        url, json={"current_password": PASSWORD, "new_password": "a-new-long-one"}, headers=this
    )
    assert ok.status_code == 204
    assert client.get("/api/v1/me", headers=this).status_code == 200  # this session stays
    assert client.get("/api/v1/me", headers=other).status_code == 401  # the others end
    assert _signed_in(client, "t@clinic.test", "a-new-long-one")
    assert len(_audit(session_factory, "user.change_password")) == 1


# --- CLI ------------------------------------------------------------------------------


@pytest.fixture
def cli_db(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("DUET_DATABASE_URL", url)
    monkeypatch.setenv("DUET_NEW_USER_PASSWORD", PASSWORD)
    assert main(["migrate"]) == 0
    assert main(["user", "add", "boss@clinic.test", "--role", "admin"]) == 0
    assert main(["user", "add", "t@clinic.test", "--role", "therapist"]) == 0
    return url


def _stdin(monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO(text))


def test_cli_user_list_disable_enable_set_role(
    cli_db: str, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    assert main(["user", "list"]) == 0
    out = capsys.readouterr().out
    assert "t@clinic.test" in out and "therapist" in out and "never" in out

    assert main(["user", "disable", "t@clinic.test"]) == 0
    assert "disabled t@clinic.test" in capsys.readouterr().out
    main(["user", "list"])
    (line,) = [ln for ln in capsys.readouterr().out.splitlines() if "t@clinic.test" in ln]
    assert line.split()[2:4] == ["therapist", "no"]
    assert main(["user", "enable", "t@clinic.test"]) == 0

    assert main(["user", "set-role", "t@clinic.test", "admin"]) == 0
    assert "t@clinic.test is now admin" in capsys.readouterr().out


def test_cli_user_errors_are_one_line_with_nonzero_exit(
    cli_db: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    capsys.readouterr()
    assert main(["user", "disable", "ghost@clinic.test"]) != 0
    err = capsys.readouterr().err
    assert err.strip() == "error: no user with email ghost@clinic.test"

    # The only admin cannot be disabled or demoted.
    assert main(["user", "disable", "boss@clinic.test"]) != 0
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "last active admin" in err
    assert main(["user", "set-role", "boss@clinic.test", "therapist"]) != 0
    assert "last active admin" in capsys.readouterr().err

    with pytest.raises(SystemExit) as bad_role:
        main(["user", "set-role", "t@clinic.test", "wizard"])
    assert bad_role.value.code == 2

    _stdin(monkeypatch, "short\n")
    assert main(["user", "set-password", "t@clinic.test", "--password-stdin"]) == 2
    assert "Password must be 10 to 256 characters" in capsys.readouterr().err
    _stdin(monkeypatch, "")
    assert main(["user", "set-password", "t@clinic.test"]) == 2
    assert "--password-stdin" in capsys.readouterr().err


def test_cli_set_password_from_stdin_then_login(
    cli_db: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from backend.app import create_app
    from backend.settings import Settings

    _stdin(monkeypatch, "a-brand-new-secret\n")
    assert main(["user", "set-password", "t@clinic.test", "--password-stdin"]) == 0
    assert "password set for t@clinic.test" in capsys.readouterr().out
    settings = Settings(database_url=cli_db)
    with TestClient(create_app(settings, bootstrap_admin=False)) as client:
        new = {"email": "t@clinic.test", "password": "a-brand-new-secret"}
        assert client.post("/api/v1/auth/login", json=new).status_code == 200
        client.cookies.clear()  # a script's next login carries no session cookie (CSRF check)
        old = {"email": "t@clinic.test", "password": PASSWORD}
        assert client.post("/api/v1/auth/login", json=old).status_code == 401
        headers = _signed_in(client, "t@clinic.test", "a-brand-new-secret")
        # Disabling from the CLI ends the session the running server handed out.
        assert main(["user", "disable", "t@clinic.test"]) == 0
        assert client.get("/api/v1/me", headers=headers).status_code == 401


def test_a_reset_password_asks_for_a_change_until_the_user_makes_one(
    client: TestClient, session_factory: sessionmaker[Session], admin_headers: dict[str, str]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    uid = _user_id(session_factory, "t@clinic.test")
    generated = client.post(f"/api/v1/users/{uid}/reset-password", headers=admin_headers).json()[
        "password"
    ]
    signed_in = client.post(
        "/api/v1/auth/login", json={"email": "t@clinic.test", "password": generated}
    )
    assert signed_in.json()["user"]["must_change_password"] is True
    client.cookies.clear()
    headers = {"Authorization": f"Bearer {signed_in.json()['access_token']}"}
    assert client.get("/api/v1/me", headers=headers).json()["must_change_password"] is True
    changed = client.post(
        "/api/v1/auth/change-password",
        json={"current_password": generated, "new_password": "mine-and-only-mine"},
        headers=headers,
    )
    assert changed.status_code == 204
    assert client.get("/api/v1/me", headers=headers).json()["must_change_password"] is False
