"""The therapist's console in real Chromium against a real simulator gateway."""

from __future__ import annotations

from typing import Any

import pytest

from tests.conftest import TEST_SECRET
from tests.e2e import gateway_fixtures
from tests.e2e.conftest import THERAPIST_EMAIL
from tests.e2e.gateway_fixtures import Gateway, GatewayFactory, LiveStack, sign_in, ws_state

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory
gateway = gateway_fixtures.gateway


def open_console(page: Any, stack: LiveStack) -> None:
    sign_in(page, stack, "/console")
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)
    page.wait_for_function(
        "() => document.querySelector('[data-testid=rig-state]').textContent !== '—'"
    )


def protocol_status(page: Any) -> str:
    return str(page.get_by_test_id("protocol-status").inner_text())


def wait_status(page: Any, *values: str, timeout: int = 20_000) -> None:
    js = (
        "(vals) => vals.includes("
        "document.querySelector('[data-testid=protocol-status]').textContent)"
    )
    page.wait_for_function(js, arg=list(values), timeout=timeout)


def test_console_starts_and_aborts_a_template_run(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    open_console(page, live_stack)
    assert page.get_by_test_id("rig-state").inner_text() in ("active", "inactive")
    assert "ticks" in page.get_by_test_id("rig-loop").inner_text()
    page.get_by_test_id("console-protocol").select_option("quick-demo")
    page.get_by_test_id("console-start").click()
    wait_status(page, "running")
    assert ws_state(gateway.ws_url)["protocol"]["protocol"] == "quick-demo"

    # Keyboard only: focus Abort and press Enter.
    page.get_by_test_id("console-abort").focus()
    page.keyboard.press("Enter")
    wait_status(page, "stopped")
    assert ws_state(gateway.ws_url)["protocol"]["status"] == "stopped"


def test_console_reset_needs_a_confirm_step(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    open_console(page, live_stack)
    page.get_by_test_id("console-estop").click()
    page.get_by_test_id("fault-banner").wait_for()
    assert ws_state(gateway.ws_url)["fault"]["code"] == "estop"

    page.get_by_test_id("console-reset").click()
    dialog = page.get_by_test_id("reset-dialog")
    dialog.wait_for()
    # Cancelling sends nothing: the fault stays latched.
    page.keyboard.press("Escape")
    dialog.wait_for(state="detached")
    assert ws_state(gateway.ws_url)["fault"] is not None

    page.get_by_test_id("console-reset").click()
    page.get_by_test_id("reset-confirm").click()
    page.get_by_test_id("fault-banner").wait_for(state="detached", timeout=15_000)
    assert ws_state(gateway.ws_url)["fault"] is None


def _seed_rig(database_url: str) -> tuple[str, int, str]:
    """A registered rig and a subject with a range of motion: (rig token, rig id, subject code)."""
    from sqlalchemy import select

    from backend.db.models import Subject, User
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.rigs import register_rig

    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            user = session.scalar(select(User).where(User.email == THERAPIST_EMAIL))
            assert user is not None
            session.add(
                Subject(
                    code="CONSOLE-1",
                    rom_left_min_deg=-10,
                    rom_left_max_deg=100,
                    rom_right_min_deg=-10,
                    rom_right_max_deg=100,
                )
            )
            rig, token = register_rig(session, TEST_SECRET, "rig-console", user.id)
            return token, rig.id, "CONSOLE-1"
    finally:
        engine.dispose()


def test_console_runs_and_aborts_a_recorded_session(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory
) -> None:
    token, rig_id, code = _seed_rig(live_stack.database_url)
    gw = gateway_factory(backend_url=live_stack.url, rig_token=token)
    open_console(page, live_stack)
    page.set_default_timeout(20_000)
    page.get_by_test_id("console-subject").select_option(label=code)
    # The subject's range of motion is what the backend will use as position limits.
    assert "100°" in page.get_by_test_id("position-limits").inner_text()
    page.get_by_test_id("console-rig").select_option(value=str(rig_id))
    # A run with a subject is always recorded, and the console says so before Start.
    note = page.get_by_test_id("console-recording")
    assert note.get_attribute("data-recorded") == "true"
    assert f"Recorded as a session for {code}" in note.inner_text()
    page.get_by_test_id("console-protocol").select_option("quick-demo")
    page.get_by_test_id("console-start").click()
    # The gateway learns of the session with its next heartbeat; the console keeps asking.
    wait_status(page, "running", timeout=40_000)
    assert ws_state(gw.ws_url)["protocol"]["protocol"] == "quick-demo"

    page.get_by_test_id("console-abort").click()
    wait_status(page, "stopped")
    page.wait_for_function(
        "() => /Session( \\S+)? (aborted|already closed)/"
        ".test(document.querySelector('[data-testid=console-status]').textContent)"
    )
    # The session is closed in the backend (by the console's abort, or by the gateway's
    # own "aborted" report when both raced).
    subjects = page.request.get(live_stack.url + "/api/v1/subjects").json()["items"]
    subject_id = next(s["id"] for s in subjects if s["code"] == code)
    listing = page.request.get(f"{live_stack.url}/api/v1/subjects/{subject_id}/sessions").json()
    assert listing and listing[0]["status"] == "aborted"
