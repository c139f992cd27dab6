"""The login page is quiet in Chromium's console.

Nobody is signed in on the login page, so the front end's "who am I" probe
must not answer 401 there: Chromium logs every failed-status fetch as
"Failed to load resource: ... 401", which reads as a fault to anyone who opens
the console. The probe is GET /api/v1/auth/session (200 with user null).
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD, LiveServer

pytestmark = pytest.mark.browser


def watch(page: Any) -> tuple[list[str], list[str]]:
    """Console errors and 4xx/5xx responses, as they happen."""
    errors: list[str] = []
    failed: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("response", lambda r: failed.append(f"{r.status} {r.url}") if r.status >= 400 else None)
    return errors, failed


@pytest.mark.parametrize("path", ["/login", "/", "/subjects"])
def test_no_console_error_on_the_login_page(page: Any, live_server: LiveServer, path: str) -> None:
    errors, failed = watch(page)
    with page.expect_response("**/api/v1/auth/session") as probe:
        page.goto(live_server.url + path)
    assert probe.value.status == 200
    page.wait_for_url("**/login**")
    page.get_by_test_id("login-email").wait_for()
    page.wait_for_load_state("networkidle")
    assert errors == [], errors
    assert failed == [], failed


def test_a_signed_in_reload_stays_signed_in_without_console_errors(
    page: Any, live_server: LiveServer
) -> None:
    errors, failed = watch(page)
    page.goto(live_server.url + "/login")
    page.get_by_test_id("login-email").fill(THERAPIST_EMAIL)
    page.get_by_test_id("login-password").fill(THERAPIST_PASSWORD)
    page.get_by_test_id("login-submit").click()
    page.get_by_test_id("subject-list").wait_for()
    page.reload()
    page.get_by_test_id("subject-list").wait_for()
    assert "Test Therapist" in page.get_by_test_id("current-user").inner_text()
    page.wait_for_load_state("networkidle")
    assert errors == [], errors
    assert failed == [], failed


def test_the_watch_would_see_the_old_probes_401(page: Any, live_server: LiveServer) -> None:
    """The check above could fail: /me, the old probe, still answers 401 anonymously,
    and Chromium reports it as a console error that ``watch`` collects."""
    page.goto(live_server.url + "/login")
    page.get_by_test_id("login-email").wait_for()
    errors, failed = watch(page)
    with page.expect_console_message(lambda m: m.type == "error"):
        page.evaluate("() => fetch('/api/v1/me').then((r) => r.status)")
    assert any("401" in e for e in errors), errors
    assert any(f.startswith("401 ") and f.endswith("/api/v1/me") for f in failed), failed
