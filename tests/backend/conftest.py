from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from backend.app import create_app
from backend.services.users import create_user
from backend.settings import Settings
from tests.conftest import TEST_SECRET, FakeClock

PASSWORD = "correct-horse-battery"


@pytest.fixture
def settings(database_url: str, tmp_path: Path) -> Settings:
    return Settings(
        env="test",
        database_url=database_url,
        secret_key=TEST_SECRET,
        recordings_dir=tmp_path / "recordings",
        # These apps share the test's one connection (rolled back at the end), so the
        # lifespan's periodic sweep would use it from another thread mid-request and
        # break the request's SAVEPOINT (seen under schemathesis on PostgreSQL). The
        # sweep itself is tested directly with a fake clock, on reads, and against
        # real servers (test_session_liveness, test_gateway_crash_report).
        session_sweep_period_s=1e9,
    )


@pytest.fixture
def app(
    settings: Settings, db_engine: Any, session_factory: sessionmaker[Session], clock: FakeClock
) -> Any:
    return create_app(
        settings,
        engine=db_engine,
        session_factory=session_factory,
        clock=clock,
        bootstrap_admin=False,
    )


@pytest.fixture
def client(app: Any) -> Iterator[TestClient]:
    with TestClient(app) as test_client:
        yield test_client


def make_user(session_factory: sessionmaker[Session], email: str, role: str) -> None:
    with session_factory() as session, session.begin():
        create_user(session, email=email, password=PASSWORD, role=role)


def login(client: TestClient, email: str, password: str = PASSWORD) -> dict[str, str]:
    response = client.post("/api/v1/auth/login", json={"email": email, "password": password})
    assert response.status_code == 200, response.text
    return {"Authorization": f"Bearer {response.json()['access_token']}"}


@pytest.fixture
def admin_headers(client: TestClient, session_factory: sessionmaker[Session]) -> dict[str, str]:
    make_user(session_factory, "admin@clinic.test", "admin")
    headers = login(client, "admin@clinic.test")
    client.cookies.clear()  # scripts use the Bearer token; keep the cookie jar clean
    return headers


@pytest.fixture
def therapist_headers(client: TestClient, session_factory: sessionmaker[Session]) -> dict[str, str]:
    make_user(session_factory, "therapist@clinic.test", "therapist")
    headers = login(client, "therapist@clinic.test")
    client.cookies.clear()
    return headers
