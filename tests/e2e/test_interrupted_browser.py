"""Issue 12 item 5 in Chromium: the therapist starts a recorded session from the console,
the gateway is killed, and the console says the session was interrupted, never
"running" beside it. Real backend (short heartbeat timeout), real gateway process."""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import TEST_SECRET, require
from tests.e2e.conftest import ROOT, THERAPIST_EMAIL, THERAPIST_PASSWORD
from tests.e2e.gateway_fixtures import LiveStack, sign_in, start_gateway
from tests.live_backend import LiveBackend, free_port, start_backend

pytestmark = [pytest.mark.browser, pytest.mark.timeout(240)]


def _seed(database_url: str) -> str:
    """A therapist, a subject and a registered rig; returns the rig's token."""
    from backend.db.models import Subject
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.rigs import register_rig
    from backend.services.users import create_user

    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            user = create_user(
                session,
                email=THERAPIST_EMAIL,
                password=THERAPIST_PASSWORD,
                role="therapist",
                full_name="Test Therapist",
            )
            session.add(
                Subject(
                    code="CUT-1",
                    rom_left_min_deg=-10,
                    rom_left_max_deg=100,
                    rom_right_min_deg=-10,
                    rom_right_max_deg=100,
                )
            )
            _rig, token = register_rig(session, TEST_SECRET, "rig-cut", user.id)
            return token
    finally:
        engine.dispose()


@pytest.fixture
def stack(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[LiveStack, str]]:
    from backend.db.migrate import upgrade

    dist = ROOT / "frontend" / "dist"
    require((dist / "index.html").is_file(), "frontend not built (run make setup)")
    database_url = f"sqlite:///{tmp_path / 'duet.db'}"
    upgrade(database_url)
    token = _seed(database_url)
    # Longer than the gateway's 5 s heartbeat interval, short enough for a test.
    monkeypatch.setenv("DUET_RIG_HEARTBEAT_TIMEOUT_S", "8")
    monkeypatch.setenv("DUET_SESSION_SWEEP_PERIOD_S", "0.5")
    gateway_port = free_port()
    backend: LiveBackend = start_backend(
        database_url, frontend_dist=dist, gateway_ws_url=f"ws://127.0.0.1:{gateway_port}/ws"
    )
    yield LiveStack(backend, gateway_port, tmp_path), token
    backend.stop()


def test_killed_gateway_shows_interrupted_and_no_longer_running(
    stack: tuple[LiveStack, str], browser: Any
) -> None:
    live, token = stack
    gw = start_gateway(
        live.gateway_port, live.workdir, [live.url], backend_url=live.url, rig_token=token
    )
    try:
        page = browser.new_page()
        sign_in(page, live, "/console")
        page.get_by_test_id("console-subject").select_option(label="CUT-1")
        # The rig is listed online once its first heartbeat arrived (refreshed every 10 s).
        page.wait_for_function(
            "() => [...document.querySelectorAll('[data-testid=console-rig] option')]"
            ".some(o => o.textContent.includes('rig-cut (online)'))",
            timeout=60_000,
        )
        page.get_by_test_id("console-rig").select_option(label="rig-cut (online)")
        page.get_by_test_id("console-start").click()
        status = page.get_by_test_id("console-status")
        status.filter(has_text="running.").wait_for(timeout=60_000)

        os.kill(gw.process.pid, signal.SIGKILL)
        gw.process.wait(timeout=10)

        alert = page.get_by_test_id("session-interrupted")
        alert.wait_for(timeout=90_000)
        assert "interrupted" in alert.inner_text()
        assert "running" not in status.inner_text()
        page.close()
    finally:
        gw.stop()
