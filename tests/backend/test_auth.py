from __future__ import annotations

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


def test_websocket_ticket_verifies_with_the_shared_secret(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    from gateway.stream.tickets import TicketError, verify_ticket
    from tests.conftest import TEST_SECRET

    body = client.post("/api/v1/gateway/tickets", headers=therapist_headers).json()
    claims = verify_ticket(TEST_SECRET, body["ticket"])
    assert claims.extra["role"] == "therapist"
    assert body["ws_url"].startswith("ws://")
    import pytest

    with pytest.raises(TicketError):
        verify_ticket("another-secret-entirely", body["ticket"])
    assert client.post("/api/v1/gateway/tickets").status_code == 401
