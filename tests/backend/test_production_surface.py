"""What a production backend shows a stranger (issue 14 item 8).

* /api/docs, /api/redoc and /api/openapi.json need a signed-in staff user when
  DUET_ENV=production (401 without a login); in development they stay open;
* the CSP's connect-src names the configured gateway's origin, not any ws:/wss: host;
* no ``Server`` banner from the real ``python -m backend serve`` process.
"""

from __future__ import annotations

import os
import secrets
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from pydantic import SecretStr
from sqlalchemy.orm import Session, sessionmaker

from backend.app import create_app
from backend.auth.tickets import generate_keypair
from backend.db.migrate import upgrade
from backend.settings import Settings
from tests.backend.conftest import login, make_user
from tests.live_backend import free_port
from tests.support.waiting import eventually

ROOT = Path(__file__).resolve().parents[2]
DOC_PATHS = ("/api/docs", "/api/redoc", "/api/openapi.json")
#: A production secret as an operator would generate it (the test secret is for tests).
PRODUCTION_SECRET = secrets.token_urlsafe(48)


def _app(
    settings: Settings, db_engine: Any, session_factory: Any, clock: Any, **update: Any
) -> Any:
    return create_app(
        settings.model_copy(update=update),
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )


@pytest.fixture
def production(
    settings: Settings, db_engine: Any, session_factory: sessionmaker[Session], clock: Any
) -> Iterator[TestClient]:
    app = _app(
        settings,
        db_engine,
        session_factory,
        clock,
        env="production",
        secret_key=PRODUCTION_SECRET,
        ticket_private_key=SecretStr(generate_keypair()[0]),
        gateway_ws_url="wss://rig-3.clinic.example:9443/ws",
    )
    with TestClient(app) as client:
        yield client


def test_docs_need_a_signed_in_staff_user_in_production(
    production: TestClient, session_factory: sessionmaker[Session]
) -> None:
    for path in DOC_PATHS:
        response = production.get(path)
        assert response.status_code == 401, (path, response.text)
        assert response.json()["error"]["code"] == "unauthorized"
        assert "paths" not in response.text
    make_user(session_factory, "t@clinic.test", "therapist")
    make_user(session_factory, "s@clinic.test", "subject")
    staff = login(production, "t@clinic.test")
    production.cookies.clear()
    schema = production.get("/api/openapi.json", headers=staff)
    assert schema.status_code == 200, schema.text
    assert "/api/v1/subjects" in schema.json()["paths"]
    for path in ("/api/docs", "/api/redoc"):
        page = production.get(path, headers=staff)
        assert page.status_code == 200, (path, page.text)
        assert page.headers["content-type"].startswith("text/html")
        assert "/api/openapi.json" in page.text
    # A subject-role login is signed in but not staff.
    subject = login(production, "s@clinic.test")
    production.cookies.clear()
    for path in DOC_PATHS:
        assert production.get(path, headers=subject).status_code == 403, path


def test_docs_stay_open_in_development(
    settings: Settings, db_engine: Any, session_factory: sessionmaker[Session], clock: Any
) -> None:
    with TestClient(_app(settings, db_engine, session_factory, clock, env="development")) as c:
        for path in DOC_PATHS:
            assert c.get(path).status_code == 200, path
        assert "/api/v1/subjects" in c.get("/api/openapi.json").json()["paths"]


def test_csp_connect_src_names_only_the_configured_gateway(production: TestClient) -> None:
    for path in ("/api/v1/health", "/", "/api/docs"):
        csp = production.get(path).headers["content-security-policy"]
        directives = {d.split()[0]: d.split()[1:] for d in csp.split(";") if d.strip()}
        assert directives["connect-src"] == ["'self'", "wss://rig-3.clinic.example:9443"], path
        assert directives["default-src"] == ["'self'"]
        assert directives["frame-ancestors"] == ["'none'"]


def test_csp_follows_the_default_gateway_url(client: TestClient) -> None:
    csp = client.get("/api/v1/health").headers["content-security-policy"]
    connect = next(d for d in csp.split(";") if d.strip().startswith("connect-src"))
    assert connect.split() == ["connect-src", "'self'", "ws://127.0.0.1:8765"]


def test_the_served_backend_sends_no_server_banner(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'served.db'}"
    upgrade(url)
    port = free_port()
    env = {
        **{k: v for k, v in os.environ.items() if not k.startswith("DUET_")},
        "DUET_DATABASE_URL": url,
        "DUET_ENV": "test",
        "DUET_SECRET_KEY": PRODUCTION_SECRET,
        "DUET_RECORDINGS_DIR": str(tmp_path / "recordings"),
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "backend", "serve", "--port", str(port), "--log-level", "warning"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:

        def health() -> httpx.Response:
            assert proc.poll() is None, "python -m backend serve exited"
            return httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=2)

        response = eventually(
            health,
            "the backend to start",
            timeout_s=60,
            interval_s=0.1,
            ignoring=(httpx.HTTPError,),
        )
        assert response.status_code == 200
        assert "server" not in response.headers, response.headers.get("server")
        # Errors and the SPA fallback too.
        missing = httpx.get(f"http://127.0.0.1:{port}/api/v1/nowhere", timeout=5)
        assert missing.status_code == 404
        assert "server" not in missing.headers
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
