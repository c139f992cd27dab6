"""Real Chromium: a gateway that refuses the page's origin is named in the training view.

A browser gives a page nothing about a refused websocket handshake, so the
gateway completes it, sends one `error` frame naming the origin and closes
with 4403 (docs/websocket-protocol.md §4.4). The therapist's view must say
which origin it was instead of "Cannot reach the rig's gateway".
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.e2e import gateway_fixtures
from tests.e2e.gateway_fixtures import LiveStack, sign_in, start_gateway

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack


def test_the_refused_origin_is_named_and_the_view_keeps_saying_so(
    page: Any, live_stack: LiveStack
) -> None:
    # A gateway configured for another address than the one this page came from.
    gw = start_gateway(live_stack.gateway_port, live_stack.workdir, ["http://127.0.0.1:1"])
    try:
        sign_in(page, live_stack, "/train")
        banner = page.locator("[data-testid=connection-banner][data-refused-origin]")
        banner.wait_for(timeout=20_000)
        assert banner.get_attribute("data-refused-origin") == live_stack.url
        text = banner.inner_text()
        assert live_stack.url in text
        assert "DUET_GATEWAY_ALLOWED_ORIGINS" in text  # the therapist is told how to fix it
        assert "Cannot reach" not in text
        assert page.get_by_test_id("connection").get_attribute("data-state") == "closed"
        assert page.get_by_test_id("connection").inner_text() == "Rig offline"
        # Retries do not make it flicker away: still there after the next attempts.
        assert gw.process.poll() is None
        page.wait_for_timeout(3_000)  # not a timing assertion: lets a retry or two happen
        assert banner.count() == 1
    finally:
        gw.stop()


def test_a_form_on_another_origin_cannot_archive_a_subject_with_the_cookie(
    page: Any, live_stack: LiveStack
) -> None:
    """Cross-site request forgery (issue 14 item 5), with a real browser and a real form.

    The attacker's page is served from another port of the same loopback host: the
    same site, so Chromium attaches the SameSite=Strict session cookie to its form
    POST (as the issue saw: 200, subject archived). The backend must refuse it by its
    Origin, and the app's own same-origin requests must still work.
    """
    import http.server
    import threading

    import httpx

    from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD, free_port

    api = f"{live_stack.url}/api/v1"
    token = httpx.post(
        f"{api}/auth/login", json={"email": THERAPIST_EMAIL, "password": THERAPIST_PASSWORD}
    ).json()["access_token"]
    bearer = {"Authorization": f"Bearer {token}"}
    created = httpx.post(f"{api}/subjects", json={"code": "CSRF-E2E"}, headers=bearer)
    assert created.status_code == 201, created.text
    sid = created.json()["id"]
    target = f"{api}/subjects/{sid}/archive"
    evil_page = (
        "<!doctype html><title>Prize</title>"
        f'<form id="f" method="post" action="{target}">'
        '<input type="hidden" name="claim" value="1"><button id="go">Claim</button></form>'
    ).encode()

    class EvilHandler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(evil_page)))
            self.end_headers()
            self.wfile.write(evil_page)

        def log_message(self, *args: Any) -> None:
            pass

    evil_port = free_port()
    evil = http.server.ThreadingHTTPServer(("127.0.0.1", evil_port), EvilHandler)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        sign_in(page, live_stack, "/subjects")
        assert any(c["name"] == "duet_session" for c in page.context.cookies(live_stack.url))
        evil_origin = f"http://127.0.0.1:{evil_port}"
        assert evil_origin != live_stack.url
        page.goto(evil_origin + "/")
        with page.expect_response(target) as answer:
            page.click("#go")
        response = answer.value
        sent = response.request.all_headers()
        assert sent.get("origin") == evil_origin
        assert "duet_session=" in sent.get("cookie", "")  # the browser did attach the cookie
        assert response.status == 403
        error = response.json()["error"]
        assert error["code"] == "cross_site_request"
        assert f"Origin {evil_origin}" in error["message"]
        got = httpx.get(f"{api}/subjects/{sid}", headers=bearer).json()
        assert got["archived_at"] is None  # nothing changed

        # The app's own page: Chromium sends its Origin on a same-origin POST; accepted.
        page.goto(live_stack.url + "/subjects")
        status = page.evaluate(
            """async (url) => (await fetch(url, {method: 'POST', credentials: 'same-origin'}))
                .status""",
            target,
        )
        assert status == 200
        assert httpx.get(f"{api}/subjects/{sid}", headers=bearer).json()["archived_at"]
    finally:
        evil.shutdown()
        evil.server_close()
