"""Real Chromium (Debian's, through Playwright) against a real backend on loopback."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import require
from tests.live_backend import LiveBackend as LiveServer
from tests.live_backend import free_port, start_backend

__all__ = ["LiveServer", "free_port", "start_backend"]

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


@pytest.fixture(scope="session")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """The real backend with the built front end, on a loopback port, one therapist."""
    from backend.db.migrate import upgrade
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user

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
    server = start_backend(database_url, frontend_dist=dist)
    yield server
    server.stop()


# Module scope, not session: Playwright's sync API keeps an asyncio loop running
# in this thread while it is open, and every async test collected after the
# browser tests (tests/gateway) would fail with "asyncio.run() cannot be called
# from a running event loop".
@pytest.fixture(scope="module")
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


def shots_dir(name: str) -> Path:
    """Where an e2e file keeps its screenshots: $DUET_SCREENSHOTS/<name>, else the
    system's temporary directory (never a machine-specific absolute path)."""
    import os
    import tempfile

    return Path(os.environ.get("DUET_SCREENSHOTS") or tempfile.gettempdir()) / name
