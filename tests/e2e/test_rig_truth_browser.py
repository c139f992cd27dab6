"""The subject's view never contradicts the rig (issue 13 item 5), in real Chromium.

Two tabs of one signed-in browser against a real simulator gateway started the
way `make run` starts it. Every wait is for a condition, never for a time.
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.e2e import gateway_fixtures
from tests.e2e.gateway_fixtures import (
    SHORT_SPEC,
    Gateway,
    LiveStack,
    sign_in,
    spec_query,
    wait_for_state,
    ws_state,
)
from tests.e2e.test_recording_browser import shot

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory
gateway = gateway_fixtures.gateway

OPEN = "[data-testid=connection][data-state=open]"


def open_view(page: Any, stack: LiveStack, path: str) -> None:
    sign_in(page, stack, path)
    page.wait_for_selector(OPEN, timeout=15_000)


def test_a_tab_opened_later_shows_the_driver_the_gateway_keeps(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    """Tab A takes the limb; tab B, opened afterwards, must not claim the virtual
    subject drives (with flat handles every task would then score 0)."""
    open_view(page, live_stack, "/train")
    page.get_by_test_id("drive-me").click()
    page.wait_for_function("() => document.querySelector('.training').dataset.driver === 'me'")
    # The gateway itself now has the browser driving.
    wait_for_state(gateway.ws_url, lambda s: s["driver"] == "browser", "the browser driving")

    tab_b = page.context.new_page()
    tab_b.set_default_timeout(10_000)
    tab_b.goto(live_stack.url + "/train")  # same browser: already signed in
    tab_b.wait_for_selector(OPEN, timeout=15_000)
    tab_b.wait_for_selector("[data-testid=drive-me]:checked")
    assert tab_b.get_by_test_id("drive-virtual").is_checked() is False
    assert tab_b.locator(".training").get_attribute("data-driver") == "me"
    shot(tab_b, "driver-second-tab")

    # Tab B hands it back; tab A follows without a click of its own.
    tab_b.get_by_test_id("drive-virtual").click()
    page.wait_for_selector("[data-testid=drive-virtual]:checked")
    wait_for_state(gateway.ws_url, lambda s: s["driver"] == "virtual", "the virtual subject")
    tab_b.close()


def test_after_a_fault_reset_the_view_waits_for_the_therapist(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    page.set_default_timeout(20_000)
    open_view(page, live_stack, "/train" + spec_query(SHORT_SPEC))
    page.get_by_test_id("start-demo").click()
    page.wait_for_selector("[data-testid=task-running]")
    page.get_by_test_id("stop-button").click()
    page.get_by_test_id("fault-banner").wait_for()

    # The therapist resets the rig from the console in another tab.
    console = page.context.new_page()
    console.set_default_timeout(20_000)
    console.goto(live_stack.url + "/console")
    console.wait_for_selector(OPEN, timeout=15_000)
    console.get_by_test_id("console-reset").click()
    console.get_by_test_id("reset-confirm").click()
    page.get_by_test_id("fault-banner").wait_for(state="detached")

    # Held until the therapist resumes: the view says so and nothing stale.
    waiting = page.get_by_test_id("waiting-for-therapist")
    waiting.wait_for()
    assert "Waiting for your therapist to continue." in waiting.inner_text()
    shot(page, "waiting-after-reset")
    state = ws_state(gateway.ws_url)
    assert state["fault"] is None and state["protocol"]["status"] == "faulted"
    assert page.get_by_test_id("task-running").count() == 0
    assert page.get_by_test_id("start-demo").count() == 0
    side = page.locator(".training__side").inner_text()
    assert " left" not in side, side
    assert "Stop sent" not in page.locator(".training").inner_text()

    # The therapist resumes: the protocol runs on and the waiting note goes.
    console.get_by_test_id("console-resume").click()
    waiting.wait_for(state="detached")
    page.wait_for_selector(
        "[data-testid=countdown], [data-testid=task-running], [data-testid=rest-screen]"
    )
    console.close()
