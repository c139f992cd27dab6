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
