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
