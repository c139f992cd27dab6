"""GET /api/v1/auth/session: the front end's "who am I" probe answers 200 either way.

Not being signed in is the expected state on the login page, and browsers log
every 4xx fetch as a console error, so the probe says ``user: null`` instead of
401. ``/me`` keeps its 401 contract.
"""

from __future__ import annotations

from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from tests.backend.conftest import PASSWORD, make_user


def test_anonymous_caller_gets_200_with_no_user(client: TestClient) -> None:
    response = client.get("/api/v1/auth/session")
    assert response.status_code == 200
    assert response.json() == {"user": None, "ended": None, "ended_message": None}
    assert client.get("/api/v1/me").status_code == 401


def test_a_bad_or_revoked_token_is_no_user(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    bad = client.get("/api/v1/auth/session", headers={"Authorization": "Bearer nope"})
    assert (bad.status_code, bad.json()["user"], bad.json()["ended"]) == (200, None, None)
    make_user(session_factory, "t@clinic.test", "therapist")
    token = client.post(
        "/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD}
    ).json()["access_token"]
    client.cookies.clear()
    headers = {"Authorization": f"Bearer {token}"}
    assert client.post("/api/v1/auth/logout", headers=headers).status_code == 204
    client.cookies.clear()
    revoked = client.get("/api/v1/auth/session", headers=headers)
    # A login that was signed out says so (its holder sees it on the login page).
    assert (revoked.status_code, revoked.json()["user"]) == (200, None)
    assert revoked.json()["ended"] == "session_revoked"


def test_signed_in_caller_gets_the_same_user_as_me(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    token = client.post(
        "/api/v1/auth/login", json={"email": "t@clinic.test", "password": PASSWORD}
    ).json()["access_token"]
    client.cookies.clear()
    headers = {"Authorization": f"Bearer {token}"}
    session = client.get("/api/v1/auth/session", headers=headers)
    assert session.status_code == 200
    user = session.json()["user"]
    assert user == client.get("/api/v1/me", headers=headers).json()
    assert (user["email"], user["role"]) == ("t@clinic.test", "therapist")
