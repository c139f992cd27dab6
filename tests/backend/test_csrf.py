"""Cross-site request forgery (issue 14 item 5): a state-changing request made with the
session cookie must come from Duet's own pages, by its Origin (else Referer) header.

The attack seen: a form on another origin POSTed to /subjects/{id}/archive; the
browser attached the staff member's cookie and the subject was archived (200).
TestClient's own origin is http://testserver (its Host header, scheme http).
"""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from backend.app import create_app
from backend.settings import Settings
from tests.backend.conftest import PASSWORD, make_user

EVIL = "https://evil.example"
OWN = "http://testserver"
FORM = {"Content-Type": "application/x-www-form-urlencoded"}


def _cookie_login(client: TestClient, email: str = "t@clinic.test") -> str:
    """Sign in as the browser does (same-origin fetch); return the Bearer token too."""
    response = client.post(
        "/api/v1/auth/login",
        json={"email": email, "password": PASSWORD},
        headers={"Origin": OWN},
    )
    assert response.status_code == 200, response.text
    assert client.cookies.get("duet_session")
    return str(response.json()["access_token"])


def _subject(client: TestClient, token: str, code: str = "CSRF1") -> int:
    created = client.post(
        "/api/v1/subjects", json={"code": code}, headers={"Authorization": f"Bearer {token}"}
    )
    assert created.status_code == 201, created.text
    return int(created.json()["id"])


def _archived(client: TestClient, token: str, sid: int) -> bool:
    got = client.get(f"/api/v1/subjects/{sid}", headers={"Authorization": f"Bearer {token}"})
    assert got.status_code == 200, got.text
    return got.json()["archived_at"] is not None


@pytest.fixture
def signed_in(client: TestClient, session_factory: sessionmaker[Session]) -> tuple[str, int]:
    make_user(session_factory, "t@clinic.test", "therapist")
    token = _cookie_login(client)
    return token, _subject(client, token)


def test_cross_origin_form_post_with_the_cookie_is_refused_and_changes_nothing(
    client: TestClient, signed_in: tuple[str, int]
) -> None:
    token, sid = signed_in
    response = client.post(
        f"/api/v1/subjects/{sid}/archive", content=b"x=1", headers={**FORM, "Origin": EVIL}
    )
    assert response.status_code == 403, response.text
    error = response.json()["error"]
    assert error["status"] == 403
    assert error["code"] == "cross_site_request"
    assert error["message"] == (
        "This request came from another site (Origin https://evil.example); "
        "Duet accepts changes only from its own pages"
    )
    assert not _archived(client, token, sid)
    # A Referer from another site, without Origin, is refused the same way.
    by_referer = client.post(
        f"/api/v1/subjects/{sid}/archive",
        headers={**FORM, "Referer": f"{EVIL}/prize.html?x=1"},
    )
    assert by_referer.status_code == 403
    assert "(Referer https://evil.example)" in by_referer.json()["error"]["message"]
    # A sandboxed page sends Origin: null; another port of the same host is another origin.
    for origin in ("null", "http://testserver:8081", "https://testserver"):
        refused = client.post(f"/api/v1/subjects/{sid}/archive", headers={"Origin": origin})
        assert refused.status_code == 403, origin
    for method in ("PATCH", "PUT", "DELETE"):
        refused = client.request(
            method, f"/api/v1/subjects/{sid}", json={"notes": "x"}, headers={"Origin": EVIL}
        )
        assert refused.status_code == 403, method
    assert not _archived(client, token, sid)


def test_same_origin_requests_with_the_cookie_work(
    client: TestClient, signed_in: tuple[str, int]
) -> None:
    token, sid = signed_in
    # Chromium sends Origin on same-origin POSTs; older pages may send only a Referer.
    patched = client.patch(
        f"/api/v1/subjects/{sid}",
        json={"notes": "seen"},
        headers={"Referer": f"{OWN}/subjects/{sid}"},
    )
    assert patched.status_code == 200, patched.text
    archived = client.post(f"/api/v1/subjects/{sid}/archive", headers={"Origin": OWN})
    assert archived.status_code == 200, archived.text
    assert _archived(client, token, sid)
    # Reads need no Origin at all.
    assert client.get(f"/api/v1/subjects/{sid}").status_code == 200


def test_missing_origin_and_referer_with_the_cookie_is_refused(
    client: TestClient, signed_in: tuple[str, int]
) -> None:
    token, sid = signed_in
    response = client.post(f"/api/v1/subjects/{sid}/archive")
    assert response.status_code == 403, response.text
    message = response.json()["error"]["message"]
    assert "no Origin or Referer header" in message
    assert "Duet accepts changes only from its own pages" in message
    assert not _archived(client, token, sid)


def test_a_bearer_token_without_origin_works_even_beside_the_cookie(
    client: TestClient, signed_in: tuple[str, int]
) -> None:
    token, sid = signed_in
    archived = client.post(
        f"/api/v1/subjects/{sid}/archive", headers={"Authorization": f"Bearer {token}"}
    )
    assert archived.status_code == 200, archived.text
    client.cookies.clear()
    restored = client.post(
        f"/api/v1/subjects/{sid}/restore", headers={"Authorization": f"Bearer {token}"}
    )
    assert restored.status_code == 200, restored.text
    assert not _archived(client, token, sid)


def test_login_from_another_sites_page_is_refused_scripts_still_sign_in(
    client: TestClient, session_factory: sessionmaker[Session]
) -> None:
    make_user(session_factory, "t@clinic.test", "therapist")
    body = {"email": "t@clinic.test", "password": PASSWORD}
    forged = client.post("/api/v1/auth/login", json=body, headers={"Origin": EVIL})
    assert forged.status_code == 403, forged.text
    assert "Origin https://evil.example" in forged.json()["error"]["message"]
    assert not client.cookies.get("duet_session")  # the browser was not signed in
    # A script (no Origin, no cookie) and our own page both sign in.
    assert client.post("/api/v1/auth/login", json=body).status_code == 200
    client.cookies.clear()
    assert client.post("/api/v1/auth/login", json=body, headers={"Origin": OWN}).status_code == 200


def test_configured_allowed_origins_are_accepted(
    settings: Settings,
    db_engine: Any,
    session_factory: sessionmaker[Session],
    clock: Any,
) -> None:
    """Behind a TLS proxy the browser's origin is not the Host the backend sees."""
    proxied = settings.model_copy(update={"allowed_origins": ["https://duet.clinic.example/"]})
    app = create_app(
        proxied,
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )
    make_user(session_factory, "t@clinic.test", "therapist")
    with TestClient(app) as client:
        token = _cookie_login(client)
        sid = _subject(client, token)
        ok = client.post(
            f"/api/v1/subjects/{sid}/archive",
            headers={"Origin": "https://DUET.clinic.example:443"},
        )
        assert ok.status_code == 200, ok.text
        other = client.post(f"/api/v1/subjects/{sid}/restore", headers={"Origin": EVIL})
        assert other.status_code == 403
