"""Real Chromium (Debian's, through Playwright) against a real backend on loopback."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import TEST_SECRET, require

ROOT = Path(__file__).resolve().parents[2]
THERAPIST_EMAIL = "therapist@clinic.test"
THERAPIST_PASSWORD = "browser-test-password"
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass
class LiveServer:
    url: str
    database_url: str


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    import uvicorn

    from backend.app import create_app
    from backend.db.migrate import upgrade
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user
    from backend.settings import Settings

    dist = ROOT / "frontend" / "dist"
    require((dist / "index.html").is_file(), "frontend not built (run make setup)")
    database_url = f"sqlite:///{tmp_path_factory.mktemp('e2e') / 'duet.db'}"
    upgrade(database_url)
    engine = create_db_engine(database_url)
    with make_session_factory(engine)() as session, session.begin():
        create_user(
            session,
            email=THERAPIST_EMAIL,
            password=THERAPIST_PASSWORD,
            role="therapist",
            full_name="Test Therapist",
        )
    engine.dispose()
    settings = Settings(
        env="test", database_url=database_url, secret_key=TEST_SECRET, frontend_dist=dist
    )
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(
            create_app(settings, bootstrap_admin=False),
            host="127.0.0.1",
            port=port,
            log_level="warning",
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("backend did not start")
        time.sleep(0.05)
    yield LiveServer(url=f"http://127.0.0.1:{port}", database_url=database_url)
    server.should_exit = True
    thread.join(timeout=10)


@pytest.fixture(scope="session")
def browser(chromium_path_session: str) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=chromium_path_session, args=CHROMIUM_ARGS
        )
        yield browser
        browser.close()


@pytest.fixture(scope="session")
def chromium_path_session() -> str:
    import shutil

    from tests.conftest import CHROMIUM

    path = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    require(path is not None, f"Chromium not found at {CHROMIUM}")
    assert path is not None
    return path


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    page = context.new_page()
    page.set_default_timeout(10_000)
    yield page
    context.close()
