from __future__ import annotations

from typing import Any

from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from tests.backend.conftest import PASSWORD, login, make_user
from tests.conftest import FakeClock


def test_health_needs_no_login(client: TestClient) -> None:
    response = client.get("/api/v1/health")
    assert response.status_code == 200
    assert response.json()["status"] == "ok"


def test_openapi_is_served_under_api(client: TestClient) -> None:
    schema = client.get("/api/openapi.json").json()
    assert all(path.startswith("/api/v1/") for path in schema["paths"])
    assert "ErrorBody" in schema["components"]["schemas"]


def test_login_returns_bearer_token_and_sets_strict_httponly_cookie(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    response = client.post(
        "/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD}
    )
    assert response.status_code == 200
    body = response.json()
    assert body["token_type"] == "bearer" and len(body["access_token"]) > 30
    cookie = response.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=strict" in cookie
    # The cookie alone authenticates the browser ...
    assert client.get("/api/v1/me").json()["email"] == "t@clinic.test"
    # ... and the token alone authenticates a script.
    client.cookies.clear()
    me = client.get("/api/v1/me", headers={"Authorization": f"Bearer {body['access_token']}"})
    assert me.status_code == 200 and me.json()["role"] == "therapist"


def test_wrong_password_and_unknown_user_get_the_same_401(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    wrong = client.post("/api/v1/auth/login", json={"email": "t@clinic.test", "password": "nope"})
    unknown = client.post("/api/v1/auth/login", json={"email": "x@clinic.test", "password": "nope"})
    assert wrong.status_code == unknown.status_code == 401
    assert wrong.json() == unknown.json()
    assert "email or password" in wrong.json()["error"]["message"]


def test_logout_revokes_the_token(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    headers = login(client, "t@clinic.test")
    assert client.post("/api/v1/auth/logout", headers=headers).status_code == 204
    client.cookies.clear()
    assert client.get("/api/v1/me", headers=headers).status_code == 401


def test_expired_session_is_refused(
    client: TestClient, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    headers = login(client, "t@clinic.test")
    client.cookies.clear()
    clock.advance(13 * 3600)
    assert client.get("/api/v1/me", headers=headers).status_code == 401


def test_more_than_five_failures_per_minute_per_account_is_429(
    client: TestClient, session_factory: sessionmaker[Session], clock: FakeClock
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    for _ in range(5):
        r = client.post("/api/v1/auth/login", json={"email": "t@clinic.test", "password": "bad"})
        assert r.status_code == 401
    # The sixth attempt is refused even with the right password.
    r = client.post("/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD})
    assert r.status_code == 429
    assert r.json()["error"]["code"] == "rate_limited"
    assert r.headers["retry-after"] == "60"
    clock.advance(61)
    assert (
        client.post(
            "/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD}
        ).status_code
        == 200
    )


def test_every_route_but_health_and_login_requires_auth(client: TestClient) -> None:
    schema = client.get("/api/openapi.json").json()
    open_routes = {
        ("/api/v1/health", "get"),
        ("/api/v1/auth/login", "post"),
        ("/api/v1/auth/logout", "post"),
        # The sign-in probe: 200 with user null when anonymous (test_auth_session.py).
        ("/api/v1/auth/session", "get"),
    }
    for path, item in schema["paths"].items():
        for method in item:
            if (path, method) in open_routes:
                continue
            concrete = path.replace("{subject_id}", "1")
            response = client.request(method.upper(), concrete, json={})
            assert response.status_code == 401, (method, path, response.status_code)


def test_admin_creates_therapists_and_therapists_cannot(
    client: TestClient, admin_headers: dict[str, str], therapist_headers: dict[str, str]
) -> None:
    new = {"email": "new@clinic.test", "password": "a-long-password", "role": "therapist"}
    assert client.post("/api/v1/users", json=new, headers=therapist_headers).status_code == 403
    created = client.post("/api/v1/users", json=new, headers=admin_headers)
    assert created.status_code == 201 and created.json()["role"] == "therapist"
    assert client.post("/api/v1/users", json=new, headers=admin_headers).status_code == 409
    assert login(client, "new@clinic.test", "a-long-password")


def test_subject_role_cannot_manage_subject_records(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "s@clinic.test", "subject")
    headers = login(client, "s@clinic.test")
    client.cookies.clear()
    response = client.get("/api/v1/subjects", headers=headers)
    assert response.status_code == 403
    assert response.json()["error"]["code"] == "forbidden"


def test_websocket_ticket_is_signed_for_this_gateway_with_the_ticket_key(
    client: TestClient, therapist_headers: dict[str, str], clock: FakeClock
) -> None:
    import pytest
    from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

    from contracts.tickets import TicketError
    from gateway.stream.tickets import verify_ticket

    app = client.app
    public = app.state.ticket_key.public_key()  # type: ignore[attr-defined]
    audience = app.state.settings.gateway_ws_url  # type: ignore[attr-defined]
    body = client.post("/api/v1/gateway/tickets", headers=therapist_headers).json()
    now = clock().timestamp()
    claims = verify_ticket(public, body["ticket"], audience=audience, now=now)
    assert claims.expires_at == int(now) + body["expires_in_s"]
    assert claims.extra["role"] == "therapist" and claims.extra["sid"].isdecimal()
    assert "subject" not in claims.extra and "session" not in claims.extra
    assert body["ws_url"] == audience
    with pytest.raises(TicketError):  # not with another key, nor for another gateway
        verify_ticket(
            Ed25519PrivateKey.generate().public_key(), body["ticket"], audience=audience, now=now
        )
    with pytest.raises(TicketError, match="another gateway"):
        verify_ticket(public, body["ticket"], audience="ws://rig-2.example:8765/ws", now=now)
    assert client.post("/api/v1/gateway/tickets").status_code == 401


def test_rig_ticket_check_says_which_logins_have_ended(
    client: TestClient, session_factory: Any, therapist_headers: dict[str, str], clock: FakeClock
) -> None:
    from backend.services.rigs import register_rig
    from gateway.stream.tickets import verify_ticket
    from tests.conftest import TEST_SECRET

    app = client.app
    public = app.state.ticket_key.public_key()  # type: ignore[attr-defined]
    audience = app.state.settings.gateway_ws_url  # type: ignore[attr-defined]
    with session_factory() as session, session.begin():
        _rig, rig_token = register_rig(session, TEST_SECRET, "rig-check", None)
    rig = {"Authorization": f"Bearer {rig_token}"}

    def sid(headers: dict[str, str]) -> str:
        body = client.post("/api/v1/gateway/tickets", headers=headers).json()
        claims = verify_ticket(public, body["ticket"], audience=audience, now=clock().timestamp())
        return str(claims.extra["sid"])

    live = sid(therapist_headers)
    client.cookies.clear()
    other_headers = login(client, "therapist@clinic.test")
    client.cookies.clear()
    ended = sid(other_headers)
    assert client.post("/api/v1/auth/logout", headers=other_headers).status_code == 204
    client.cookies.clear()
    check = client.post(
        "/api/v1/rig/tickets/check", json={"sids": [live, ended, "999999", "x"]}, headers=rig
    )
    assert check.status_code == 200, check.text
    assert check.json() == {"ended": [ended, "999999", "x"]}
    # Rig-authenticated only: a user's login is not enough.
    assert (
        client.post(
            "/api/v1/rig/tickets/check", json={"sids": [live]}, headers=therapist_headers
        ).status_code
        == 401
    )
    too_many = client.post("/api/v1/rig/tickets/check", json={"sids": ["1"] * 1001}, headers=rig)
    assert too_many.status_code == 422


def test_a_subject_users_ticket_names_their_subject_and_own_session(
    client: TestClient,
    session_factory: Any,
    admin_headers: dict[str, str],
    clock: FakeClock,
) -> None:
    from gateway.stream.tickets import verify_ticket
    from tests.backend.test_user_subject_link import _new_user, _subject, _training_session

    app = client.app
    public = app.state.ticket_key.public_key()  # type: ignore[attr-defined]
    audience = app.state.settings.gateway_ws_url  # type: ignore[attr-defined]
    mine = _subject(session_factory, "PT-21")
    other = _subject(session_factory, "PT-22")
    _new_user(client, admin_headers, subject_code="PT-21")
    client.cookies.clear()
    headers = login(client, "p@clinic.test")
    client.cookies.clear()

    def claims() -> dict[str, Any]:
        body = client.post("/api/v1/gateway/tickets", headers=headers).json()
        return verify_ticket(
            public, body["ticket"], audience=audience, now=clock().timestamp()
        ).extra

    assert claims() | {"sid": "-"} == {
        "role": "subject",
        "sid": "-",
        "subject": mine,
        "session": None,
    }
    _training_session(session_factory, other, "s-theirs", "running")
    _training_session(session_factory, mine, "s-mine", "running")
    # The same session GET /me/training shows them.
    training = client.get("/api/v1/me/training", headers=headers).json()
    assert claims()["session"] == training["session_id"] == "s-mine"
