"""Login sessions (issue 14 item 6): idle timeout besides the lifetime, sign out
everywhere (by the user, an admin, the CLI), the Secure cookie forced in production,
and a production DUET_SECRET_KEY held to a length and entropy rule."""

from __future__ import annotations

import os
import secrets
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import SecretStr, ValidationError
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.api.deps import credential_is_live
from backend.app import create_app
from backend.auth.tickets import generate_keypair
from backend.db.models import AuthSession, User
from backend.settings import DEFAULT_SECRET_KEY, Settings
from tests.backend.conftest import PASSWORD, login, make_user
from tests.conftest import TEST_SECRET, FakeClock

ROOT = Path(__file__).resolve().parents[2]
IDLE_S = 30 * 60  # the default, DUET_SESSION_IDLE_S


def _error(response: Any) -> tuple[int, str]:
    return response.status_code, response.json()["error"]["code"]


def _last_seen(session_factory: sessionmaker[Session], email: str) -> list[Any]:
    with session_factory() as session:
        return list(
            session.scalars(
                select(AuthSession.last_seen_at)
                .join(User, AuthSession.user_id == User.id)
                .where(User.email == email)
            )
        )


# --- idle timeout -------------------------------------------------------------


def test_a_login_unused_past_the_idle_limit_is_refused_saying_so(
    client: TestClient, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    headers = login(client, "t@clinic.test")
    client.cookies.clear()
    clock.advance(IDLE_S - 1)
    assert client.get("/api/v1/me", headers=headers).status_code == 200
    # That use restarted the idle time: another 29 minutes is still fine...
    clock.advance(IDLE_S - 1)
    assert client.get("/api/v1/me", headers=headers).status_code == 200
    # ...but 30 minutes without any request ends the login.
    clock.advance(IDLE_S)
    refused = client.get("/api/v1/me", headers=headers)
    assert _error(refused) == (401, "session_idle")
    assert "30 minutes without activity" in refused.json()["error"]["message"]
    # A state-changing call is refused by the request guard, with the same code.
    body = {"current_password": PASSWORD, "new_password": "another-long-passphrase-42"}
    change = client.post("/api/v1/auth/change-password", json=body, headers=headers)
    assert _error(change) == (401, "session_idle")
    # The yes/no form scripts use (the fuzz hooks) applies the idle rule when asked.
    token = headers["Authorization"].removeprefix("Bearer ")
    with session_factory() as session:
        assert not credential_is_live(session, TEST_SECRET, clock(), token, idle_s=IDLE_S)
        assert credential_is_live(session, TEST_SECRET, clock(), token)
    # The front end's probe on load says why nobody is signed in.
    probe = client.get("/api/v1/auth/session", headers=headers).json()
    assert probe["user"] is None
    assert probe["ended"] == "session_idle"
    assert "30 minutes" in probe["ended_message"]


def test_an_active_login_stays_until_its_lifetime(
    client: TestClient, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    headers = login(client, "t@clinic.test")
    client.cookies.clear()
    # Used every 10 minutes for almost 12 hours: never idle.
    for _ in range(12 * 6 - 1):
        clock.advance(600)
        assert client.get("/api/v1/subjects", headers=headers).status_code == 200
    clock.advance(600)
    assert _error(client.get("/api/v1/me", headers=headers)) == (401, "session_expired")


def test_the_idle_limit_is_a_setting(
    settings: Settings, db_engine: Any, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    app = create_app(
        settings.model_copy(update={"session_idle_s": 120}),
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )
    make_user(session_factory, "t@clinic.test", "therapist")
    with TestClient(app) as client:
        headers = login(client, "t@clinic.test")
        client.cookies.clear()
        clock.advance(121)
        refused = client.get("/api/v1/me", headers=headers)
    assert _error(refused) == (401, "session_idle")
    assert "2 minutes without activity" in refused.json()["error"]["message"]
    with pytest.raises(ValidationError, match="session_idle_s"):
        Settings(env="test", secret_key=TEST_SECRET, session_idle_s=5)


def test_last_use_is_written_at_most_once_a_minute(
    client: TestClient, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    headers = login(client, "t@clinic.test")
    client.cookies.clear()
    [at_login] = _last_seen(session_factory, "t@clinic.test")
    for _ in range(5):  # five reads within the minute: no write
        clock.advance(10)
        assert client.get("/api/v1/me", headers=headers).status_code == 200
    assert _last_seen(session_factory, "t@clinic.test") == [at_login]
    clock.advance(15)  # 65 s since the last recorded use: this read records it
    assert client.get("/api/v1/me", headers=headers).status_code == 200
    assert _last_seen(session_factory, "t@clinic.test") == [clock()]


# --- sign out everywhere ----------------------------------------------------------


def test_sign_out_everywhere_ends_the_other_browsers_logins(
    app: Any, client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    make_user(session_factory, "other@clinic.test", "therapist")
    with TestClient(app) as laptop, TestClient(app) as ward_pc:
        for browser in (laptop, ward_pc):  # the cookie, as a browser signs in
            login(browser, "t@clinic.test")
            assert browser.get("/api/v1/me").status_code == 200
        script = login(client, "t@clinic.test")  # and a script's Bearer token
        client.cookies.clear()
        bystander = login(client, "other@clinic.test")
        client.cookies.clear()

        # A browser sends its page's origin (the CSRF check wants it with the cookie).
        done = laptop.post("/api/v1/auth/logout-all", headers={"Origin": "http://testserver"})
        assert done.status_code == 200, done.text
        assert done.json() == {"sessions_ended": 3}
        assert 'duet_session=""' in done.headers["set-cookie"]  # this browser's cookie goes

        assert _error(ward_pc.get("/api/v1/me")) == (401, "session_revoked")
        assert _error(client.get("/api/v1/me", headers=script)) == (401, "session_revoked")
        assert ward_pc.get("/api/v1/auth/session").json()["ended"] == "session_revoked"
        # Someone else's login is untouched; the user can sign in again.
        assert client.get("/api/v1/me", headers=bystander).status_code == 200
        login(laptop, "t@clinic.test")
        assert laptop.get("/api/v1/me").status_code == 200
    with session_factory() as session:
        revoked = session.scalars(
            select(AuthSession.revoked_at)
            .join(User, AuthSession.user_id == User.id)
            .where(User.email == "t@clinic.test")
        ).all()
    assert sum(at is not None for at in revoked) == 3  # visible in the table to any checker


def test_an_admin_signs_a_user_out_everywhere(
    client: TestClient,
    session_factory: sessionmaker[Session],
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
) -> None:
    me = client.get("/api/v1/me", headers=therapist_headers).json()
    # Only admins may.
    denied = client.post(f"/api/v1/users/{me['id']}/sign-out", headers=therapist_headers)
    assert denied.status_code == 403
    done = client.post(f"/api/v1/users/{me['id']}/sign-out", headers=admin_headers)
    assert (done.status_code, done.json()) == (200, {"sessions_ended": 1})
    assert _error(client.get("/api/v1/me", headers=therapist_headers)) == (401, "session_revoked")
    assert client.get("/api/v1/me", headers=admin_headers).status_code == 200
    # The account itself stays usable.
    users = {u["email"]: u for u in client.get("/api/v1/users", headers=admin_headers).json()}
    assert users["therapist@clinic.test"]["is_active"] is True
    assert client.post("/api/v1/users/999999/sign-out", headers=admin_headers).status_code == 404


def test_cli_signs_a_user_out_everywhere(tmp_path: Path) -> None:
    env = {
        **os.environ,
        "DUET_DATABASE_URL": f"sqlite:///{tmp_path / 'duet.db'}",
        "DUET_ENV": "development",
        "DUET_NEW_USER_PASSWORD": PASSWORD,
    }

    def cli(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "backend", *args],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )

    assert cli("migrate").returncode == 0
    assert cli("user", "add", "t@clinic.test", "--role", "therapist").returncode == 0
    # Two logins straight into the database, as two browsers would have them.
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import login as service_login

    engine = create_db_engine(env["DUET_DATABASE_URL"])
    try:
        settings = Settings(env="development", database_url=env["DUET_DATABASE_URL"])
        factory = make_session_factory(engine)
        from backend.db.base import utcnow

        for n in range(2):
            with factory() as session:  # login commits its throttle count itself
                service_login(
                    session,
                    settings,
                    email="t@clinic.test",
                    password=PASSWORD,
                    address=f"10.0.0.{n}",
                    now=utcnow(),
                )
                session.commit()
        done = cli("user", "sign-out", "t@clinic.test")
        assert done.returncode == 0, done.stderr
        assert "2 session(s) ended" in done.stdout
        with factory() as session:
            assert all(at is not None for at in session.scalars(select(AuthSession.revoked_at)))
    finally:
        engine.dispose()
    unknown = cli("user", "sign-out", "nobody@clinic.test")
    assert unknown.returncode != 0
    assert "no user with email nobody@clinic.test" in unknown.stderr


# --- the Secure cookie in production ------------------------------------------------


@pytest.fixture
def production(
    settings: Settings, db_engine: Any, session_factory: sessionmaker[Session], clock: FakeClock
) -> Iterator[TestClient]:
    app = create_app(
        # cookie_secure false, as an operator might leave it: production forces it on.
        settings.model_copy(
            update={
                "env": "production",
                "secret_key": secrets.token_urlsafe(48),
                "ticket_private_key": SecretStr(generate_keypair()[0]),
                "cookie_secure": False,
            }
        ),
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )
    with TestClient(app, base_url="https://testserver") as client:
        yield client


def _cookie_attributes(set_cookie: str) -> set[str]:
    return {part.strip().split("=")[0].lower() for part in set_cookie.split(";")[1:]}


def test_the_session_cookie_is_secure_in_production_whatever_the_setting(
    production: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    response = production.post(
        "/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD}
    )
    assert response.status_code == 200, response.text
    assert {"secure", "httponly", "samesite"} <= _cookie_attributes(response.headers["set-cookie"])
    assert "samesite=strict" in response.headers["set-cookie"].lower()
    logout = production.post("/api/v1/auth/logout", headers={"Origin": "https://testserver"})
    assert "secure" in _cookie_attributes(logout.headers["set-cookie"])


def test_outside_production_the_cookie_follows_the_setting(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    response = client.post(
        "/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD}
    )
    assert "secure" not in _cookie_attributes(response.headers["set-cookie"])
    assert Settings(env="test", secret_key=TEST_SECRET, cookie_secure=True).session_cookie_secure


# --- the production secret key ------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "why"),
    [
        ("Jq7v-Rk2pX9mWz4LbT0sYc8Nf", "has 25 characters"),
        ("k" * 48, "too repetitive"),
        ("abab" * 12, "too repetitive"),
        ("abcdefghijklmnopqrstuvwxyz0123456789", "guessable pattern"),
        ("ThisIsTheDuetProductionSecretKey2026!", "guessable pattern"),
        (DEFAULT_SECRET_KEY, "private random value"),
    ],
)
def test_a_weak_production_secret_is_refused_naming_the_rule(key: str, why: str) -> None:
    with pytest.raises(ValidationError) as raised:
        Settings(env="production", secret_key=key)
    message = " ".join(error["msg"] for error in raised.value.errors())
    assert "DUET_SECRET_KEY" in message
    assert why in message
    assert key not in message  # the key itself is never printed
    if key != DEFAULT_SECRET_KEY:
        assert "at least 32 random characters" in message
        assert "secrets.token_urlsafe(48)" in message  # and how to make a good one


@pytest.mark.parametrize(
    "key",
    [
        secrets.token_urlsafe(48),  # the README's recipe
        secrets.token_hex(32),  # openssl rand -hex 32
        secrets.token_urlsafe(24),  # 32 characters: the shortest accepted
    ],
    # fixed ids: pytest-xdist workers must collect the same names for fresh secrets
    ids=["token_urlsafe-48", "token_hex-32", "token_urlsafe-24"],
)
def test_a_strong_production_secret_is_accepted(key: str) -> None:
    ticket_key = generate_keypair()[0]  # production also needs the websocket-ticket key
    settings = Settings(env="production", secret_key=key, ticket_private_key=ticket_key)
    assert settings.secret_key == key


def test_development_and_test_keep_their_keys() -> None:
    assert Settings(env="development").secret_key == DEFAULT_SECRET_KEY
    assert Settings(env="test", secret_key=TEST_SECRET).secret_key == TEST_SECRET


def test_the_cli_reports_a_weak_production_secret(tmp_path: Path) -> None:
    env = {
        **os.environ,
        "DUET_DATABASE_URL": f"sqlite:///{tmp_path / 'duet.db'}",
        "DUET_ENV": "production",
        "DUET_SECRET_KEY": "k" * 48,
    }
    result = subprocess.run(
        [sys.executable, "-m", "backend", "migrate"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert "DUET_SECRET_KEY" in result.stderr
    assert "too repetitive" in result.stderr
