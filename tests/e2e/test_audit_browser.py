"""The audit trail in real Chromium (issue 14 item 4): a failed sign-in, a sign-in and
opening a subject's page appear on the admin's Audit page, filtered by record, and the
filtered list downloads as CSV. A therapist has no Audit link.

Screenshots (1280×720) go to shots-audit/ under $DUET_SCREENSHOTS (default: the temp
directory). Every wait is for a condition.
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD, LiveServer, shots_dir

pytestmark = pytest.mark.browser

SHOTS = shots_dir("shots-audit")
ADMIN_EMAIL = "audit-admin@clinic.test"
ADMIN_PASSWORD = "audit-admin-long-password"
CODE = "AUD-E2E-1"


@pytest.fixture(scope="module")
def subject_id(live_server: LiveServer) -> int:
    """An admin and a subject record in the shared live server's database."""
    from backend.db.models import Subject
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user

    engine = create_db_engine(live_server.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            create_user(session, email=ADMIN_EMAIL, password=ADMIN_PASSWORD, role="admin")
            subject = Subject(code=CODE, year_of_birth=1960, sex="male", rom_left_max_deg=95)
            session.add(subject)
            session.flush()
            return subject.id
    finally:
        engine.dispose()


def _shot(page: Any, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"))


def _sign_in(page: Any, server: LiveServer, email: str, password: str) -> None:
    page.goto(server.url + "/login")
    page.get_by_test_id("login-email").fill(email)
    page.get_by_test_id("login-password").fill(password)
    page.get_by_test_id("login-submit").click()


def test_admin_sees_views_and_sign_ins_and_exports_them(
    page: Any, live_server: LiveServer, subject_id: int, tmp_path: Any
) -> None:
    page.set_viewport_size({"width": 1280, "height": 720})
    _sign_in(page, live_server, ADMIN_EMAIL, "not-the-right-password")
    page.get_by_test_id("login-error").wait_for()
    _sign_in(page, live_server, ADMIN_EMAIL, ADMIN_PASSWORD)
    page.get_by_test_id("subject-list").wait_for()
    page.goto(f"{live_server.url}/subjects/{subject_id}")
    page.get_by_text(CODE).first.wait_for()

    page.get_by_role("navigation", name="Main").get_by_role("link", name="Audit").click()
    page.get_by_test_id("audit-table").wait_for()
    page.get_by_test_id("audit-entity").select_option("subject")
    page.get_by_test_id("audit-entity-id").fill(str(subject_id))
    page.get_by_test_id("audit-apply").click()
    view = page.locator("[data-testid^=audit-row-]", has_text="subject.view").first
    view.wait_for()
    assert ADMIN_EMAIL in view.get_by_test_id("audit-who").inner_text()
    assert view.get_by_test_id("audit-record").inner_text() == f"subject {subject_id}"
    _shot(page, "01-audit-by-record")

    page.get_by_test_id("audit-clear").click()
    page.get_by_test_id("audit-action").fill("auth")
    page.get_by_test_id("audit-apply").click()
    failed = page.locator("[data-testid^=audit-row-]", has_text="auth.login_failed").first
    failed.wait_for()
    assert ADMIN_EMAIL in failed.get_by_test_id("audit-detail").inner_text()
    assert "not-the-right-password" not in page.content()
    page.locator("[data-testid^=audit-row-]", has_text="auth.login").first.wait_for()
    _shot(page, "02-audit-sign-ins")

    with page.expect_download() as download_info:
        page.get_by_test_id("audit-export").click()
    target = tmp_path / "audit.csv"
    download_info.value.save_as(str(target))
    text = target.read_text()
    assert text.startswith("id,at,user_id,actor_email") and "auth.login_failed" in text
    assert "subject.view" not in text  # the export has the list's filters
    page.get_by_test_id("audit-export-message").wait_for()


def test_a_therapist_has_no_audit_page(page: Any, live_server: LiveServer) -> None:
    _sign_in(page, live_server, THERAPIST_EMAIL, THERAPIST_PASSWORD)
    nav = page.get_by_role("navigation", name="Main")
    nav.get_by_role("link", name="Console").wait_for()
    assert nav.get_by_role("link", name="Audit").count() == 0
    page.goto(live_server.url + "/audit")
    page.get_by_test_id("not-allowed").wait_for()
