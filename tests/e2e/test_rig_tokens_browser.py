"""Issue 14 item 2 in real Chromium: an administrator sees each rig token's last use on
the Rigs page, rotates it (the new token shown once, the old one refused at once) and
revokes it (refused at once). The rig's requests go straight to the backend (httpx), as
a gateway's do. Every wait is for a condition.
"""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from tests.conftest import TEST_SECRET
from tests.e2e import gateway_fixtures
from tests.e2e.conftest import shots_dir
from tests.e2e.gateway_fixtures import LiveStack

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack

SHOTS = shots_dir("shots-rig-tokens")
ADMIN_EMAIL = "rigs-admin@clinic.test"
ADMIN_PASSWORD = "rigs-admin-password-9"
RIG = "rig-tokens-e2e"
BEAT = {"gateway_version": "0.1.0", "rig_state": "inactive", "outbox_count": 0}


@pytest.fixture(scope="module")
def rig_token(live_stack: LiveStack) -> str:
    """An admin and a registered rig in the stack's database; the rig's first token."""
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.rigs import register_rig
    from backend.services.users import create_user

    engine = create_db_engine(live_stack.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            create_user(
                session,
                email=ADMIN_EMAIL,
                password=ADMIN_PASSWORD,
                role="admin",
                full_name="Rita Rigs",
            )
            _, token = register_rig(session, TEST_SECRET, RIG, None)
            return token
    finally:
        engine.dispose()


def _beat(stack: LiveStack, token: str) -> int:
    response = httpx.post(
        f"{stack.url}/api/v1/rig/heartbeat",
        json=BEAT,
        headers={"Authorization": f"Bearer {token}"},
        timeout=30,
    )
    return response.status_code


def _shot(page: Any, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"))


def test_admin_rotates_and_revokes_a_rig_token_on_the_rigs_page(
    browser: Any, live_stack: LiveStack, rig_token: str
) -> None:
    assert _beat(live_stack, rig_token) == 200  # the token's first use
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    context.set_default_timeout(15_000)
    try:
        page = context.new_page()
        page.goto(live_stack.url + "/login")
        page.get_by_test_id("login-email").fill(ADMIN_EMAIL)
        page.get_by_test_id("login-password").fill(ADMIN_PASSWORD)
        page.get_by_test_id("login-submit").click()
        page.wait_for_function("() => !location.pathname.startsWith('/login')")
        page.get_by_role("navigation", name="Main").get_by_role("link", name="Rigs").click()
        row = page.get_by_test_id(f"rig-row-{RIG}")
        row.wait_for()
        assert row.get_by_test_id("rig-token-state").inner_text() == "Active"
        assert row.get_by_test_id("rig-last-used").inner_text() != "Never"
        _shot(page, "01-rigs")

        row.get_by_test_id("rig-rotate").click()
        page.get_by_test_id("confirm-rotate-ok").click()
        box = page.get_by_test_id("rig-new-token")
        box.wait_for()
        new_token = box.get_by_test_id("rig-new-token-value").inner_text()
        assert new_token.startswith("rig_") and new_token != rig_token
        assert "will not be shown again" in box.inner_text()
        _shot(page, "02-rotated")
        # The old token is refused at once; the new one works.
        assert _beat(live_stack, rig_token) == 401
        assert _beat(live_stack, new_token) == 200
        box.get_by_test_id("rig-new-token-done").click()
        assert page.get_by_text(new_token).count() == 0

        row.get_by_test_id("rig-revoke").click()
        page.get_by_test_id("confirm-revoke-ok").click()
        page.get_by_test_id("rigs-status").wait_for()
        page.wait_for_function(
            f'() => document.querySelector(\'[data-testid="rig-row-{RIG}"] '
            "[data-testid=rig-token-state]').textContent.startsWith('Revoked')"
        )
        assert _beat(live_stack, new_token) == 401
        _shot(page, "03-revoked")
    finally:
        context.close()


def test_a_therapist_has_no_rigs_page(browser: Any, live_stack: LiveStack) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    context.set_default_timeout(15_000)
    try:
        page = context.new_page()
        gateway_fixtures.sign_in(page, live_stack, "/rigs")
        page.get_by_test_id("not-allowed").wait_for()
        nav = page.get_by_role("navigation", name="Main")
        nav.get_by_role("link", name="Console").wait_for()
        assert nav.get_by_role("link", name="Rigs").count() == 0
    finally:
        context.close()


def test_admin_assigns_a_subject_so_the_rig_may_open_its_session(
    browser: Any, live_stack: LiveStack, rig_token: str
) -> None:
    from backend.db.models import Subject
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.rigs import register_rig

    engine = create_db_engine(live_stack.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            _, token = register_rig(session, TEST_SECRET, "rig-assign-e2e", None)
            session.add(
                Subject(
                    code="ASSIGN-E2E",
                    rom_left_min_deg=-10,
                    rom_left_max_deg=100,
                    rom_right_min_deg=-10,
                    rom_right_max_deg=100,
                )
            )
    finally:
        engine.dispose()

    def open_session() -> httpx.Response:
        return httpx.post(
            f"{live_stack.url}/api/v1/rig/sessions",
            json={"subject_code": "ASSIGN-E2E", "protocol_name": "quick-demo"},
            headers={"Authorization": f"Bearer {token}"},
            timeout=30,
        )

    refused = open_session()
    assert refused.status_code == 404
    assert refused.json()["error"]["fields"] == {
        "subject_code": "not a subject assigned to this rig"
    }
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    context.set_default_timeout(15_000)
    try:
        page = context.new_page()
        page.goto(live_stack.url + "/login")
        page.get_by_test_id("login-email").fill(ADMIN_EMAIL)
        page.get_by_test_id("login-password").fill(ADMIN_PASSWORD)
        page.get_by_test_id("login-submit").click()
        page.wait_for_function("() => !location.pathname.startsWith('/login')")
        page.goto(live_stack.url + "/rigs")
        row = page.get_by_test_id("rig-row-rig-assign-e2e")
        row.get_by_test_id("rig-subjects").click()
        box = page.get_by_test_id("rig-subjects-rig-assign-e2e")
        box.get_by_test_id("rig-subjects-empty").wait_for()
        box.get_by_test_id("rig-assign-code").fill("assign-e2e")
        box.get_by_test_id("rig-assign-submit").click()
        box.get_by_test_id("rig-unassign-ASSIGN-E2E").wait_for()
        _shot(page, "04-assigned")
    finally:
        context.close()
    opened = open_session()
    assert opened.status_code == 201, opened.text
    assert set(opened.json()) == {"session_id", "protocol", "position_limits", "start_difficulty"}
