"""A therapist logs in, creates a subject, finds it, and gets a clear error for bad input."""

from __future__ import annotations

from typing import Any

import pytest

from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD, LiveServer

pytestmark = pytest.mark.browser


def sign_in(page: Any, server: LiveServer) -> None:
    page.goto(server.url + "/subjects")
    page.wait_for_url("**/login**")
    page.get_by_test_id("login-email").fill(THERAPIST_EMAIL)
    page.get_by_test_id("login-password").fill(THERAPIST_PASSWORD)
    page.get_by_test_id("login-submit").click()
    page.get_by_test_id("subject-list").wait_for()


def test_wrong_password_shows_a_generic_error(page: Any, live_server: LiveServer) -> None:
    page.goto(live_server.url + "/login")
    page.get_by_test_id("login-email").fill(THERAPIST_EMAIL)
    page.get_by_test_id("login-password").fill("not-the-password")
    page.get_by_test_id("login-submit").click()
    error = page.get_by_test_id("login-error")
    error.wait_for()
    assert "password" in error.inner_text().lower()


def test_create_find_and_validate_a_subject(page: Any, live_server: LiveServer) -> None:
    sign_in(page, live_server)
    page.get_by_test_id("new-subject").click()
    page.get_by_test_id("subject-form").wait_for()
    page.get_by_test_id("field-code").fill("E2E-001")
    page.get_by_test_id("field-group_label").fill("robot")
    page.get_by_test_id("field-height_cm").fill("900")
    page.get_by_test_id("subject-save").click()
    error = page.get_by_test_id("error-height_cm")
    error.wait_for()
    assert "250" in error.inner_text()  # the limit is stated, next to the field

    page.get_by_test_id("field-height_cm").fill("172")
    page.get_by_test_id("subject-save").click()
    page.wait_for_function("() => !document.querySelector('[data-testid=error-height_cm]')")

    page.goto(live_server.url + "/subjects")
    page.get_by_test_id("subject-search").fill("E2E")
    row = page.get_by_test_id("subject-row").filter(has_text="E2E-001")
    row.wait_for()
    assert row.count() == 1

    # Nothing half-saved: exactly one record, with the corrected height.
    response = page.request.get(live_server.url + "/api/v1/subjects?q=E2E-001")
    body = response.json()
    assert body["total"] == 1 and body["items"][0]["height_cm"] == 172


def test_a_subject_row_opens_its_page_and_edit_opens_the_form(
    page: Any, live_server: LiveServer
) -> None:
    """The code is a real link (keyboard too); a click on the row opens the subject page;
    "Edit" opens the form at /subjects/:id/edit. No horizontal overflow at 1280 px."""
    from backend.db.session import create_db_engine, make_session_factory
    from tests.backend.test_dashboards import add_subject

    engine = create_db_engine(live_server.database_url)
    with make_session_factory(engine)() as db, db.begin():
        subject_id = add_subject(db, "E2E-NAV", "nav").id
    engine.dispose()
    sign_in(page, live_server)

    page.goto(live_server.url + "/subjects?q=E2E-NAV")
    row = page.get_by_test_id("subject-row").filter(has_text="E2E-NAV")
    row.wait_for()
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280
    link = row.get_by_test_id("subject-link")
    assert link.get_attribute("href") == f"/subjects/{subject_id}"
    # Keyboard: focus the code link and press Enter.
    link.focus()
    page.keyboard.press("Enter")
    page.wait_for_url(f"**/subjects/{subject_id}")
    assert page.get_by_test_id("subject-heading").inner_text() == "E2E-NAV"
    assert page.get_by_test_id("start-session").get_attribute("href") == (
        f"/console?subject={subject_id}"
    )
    page.get_by_test_id("session-table").get_by_text("No sessions yet").wait_for()
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280

    # A click elsewhere on the row opens the page too.
    page.goto(live_server.url + "/subjects?q=E2E-NAV")
    row.locator("td").first.click()
    page.wait_for_url(f"**/subjects/{subject_id}")

    # Edit from the list, and from the subject page.
    page.goto(live_server.url + "/subjects?q=E2E-NAV")
    row.get_by_test_id("subject-edit-link").click()
    page.wait_for_url(f"**/subjects/{subject_id}/edit")
    page.get_by_test_id("subject-form").wait_for()
    assert page.get_by_test_id("field-code").input_value() == "E2E-NAV"
    page.goto(live_server.url + f"/subjects/{subject_id}")
    page.get_by_test_id("edit-subject").click()
    page.wait_for_url(f"**/subjects/{subject_id}/edit")
    page.get_by_test_id("subject-form").wait_for()
