"""The subject's training view in real Chromium against a real simulator gateway.

Never asserts wall-clock timing: every wait is for a condition (a score
appearing, a fault in the state), bounded only by generous timeouts.
"""

from __future__ import annotations

import json
from typing import Any

import pytest

from tests.e2e import gateway_fixtures
from tests.e2e.gateway_fixtures import (
    SHORT_SPEC,
    Gateway,
    GatewayFactory,
    LiveStack,
    sign_in,
    spec_query,
    ws_state,
)

pytestmark = pytest.mark.browser

# The live-stack fixtures (a fresh simulator gateway per test, one backend per session).
live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory
gateway = gateway_fixtures.gateway

LIVE = "() => window.__duetLive && window.__duetLive.stats()"


def open_training(page: Any, stack: LiveStack, query: str = "") -> None:
    sign_in(page, stack, "/train" + query)
    page.get_by_test_id("live-canvas").wait_for()
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)


def test_quick_run_shows_a_score_after_each_task(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    page.set_default_timeout(20_000)
    open_training(page, live_stack, spec_query(SHORT_SPEC))
    canvas = page.get_by_test_id("live-canvas")
    assert canvas.is_visible()
    page.get_by_test_id("start-demo").click()

    # Countdown before the first task, then the live task with the band streaming in.
    page.get_by_test_id("countdown").wait_for()
    page.wait_for_selector("[data-testid=task-running]")
    page.wait_for_function(
        "() => document.querySelector('[data-testid=progress]').textContent.includes('Task 1 of 2')"
    )
    page.wait_for_function(LIVE + " && window.__duetLive.stats().samples > 2000")

    # A score after each task (two tasks, no retries in this spec).
    first = page.wait_for_selector("[data-testid=score][data-task-index='0']", timeout=30_000)
    assert float(first.get_attribute("data-score")) >= 0
    text = first.inner_text()
    assert "Well done" in text or "pass line" in text
    page.wait_for_selector("[data-testid=score][data-task-index='1']", timeout=30_000)
    page.get_by_test_id("done").wait_for(timeout=15_000)

    # Beeps were requested at each task's start and end (Web Audio may be locked headless).
    beeps = int(page.locator(".training").get_attribute("data-beeps") or 0)
    assert beeps >= 4
    stats = page.evaluate(LIVE)
    assert stats["drawn"] > 0 and stats["samples"] > 10_000


def test_stop_button_trips_the_rig(page: Any, live_stack: LiveStack, gateway: Gateway) -> None:
    open_training(page, live_stack)
    page.get_by_test_id("stop-button").click()
    banner = page.get_by_test_id("fault-banner")
    banner.wait_for()
    assert banner.get_attribute("data-code") == "estop"
    # The gateway itself holds the latched fault (read with a Python websockets client).
    state = ws_state(gateway.ws_url)
    assert state["fault"] is not None and state["fault"]["code"] == "estop"
    assert state["fault"]["reason"] in banner.inner_text()


def test_escape_key_trips_the_rig(page: Any, live_stack: LiveStack, gateway: Gateway) -> None:
    open_training(page, live_stack)
    page.keyboard.press("Escape")
    page.get_by_test_id("fault-banner").wait_for()
    state = ws_state(gateway.ws_url)
    assert state["fault"]["code"] == "estop"


def test_interactive_keys_move_the_trace(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory
) -> None:
    gateway_factory(interactive=True)
    open_training(page, live_stack)
    page.get_by_test_id("driver-toggle").wait_for()
    page.get_by_test_id("drive-me").check()
    page.wait_for_function(LIVE + " && Number.isFinite(window.__duetLive.stats().theta1)")
    before = page.evaluate(LIVE)["theta1"]
    # Hold ArrowUp: velocity input at 50 Hz until the left handle has clearly risen.
    page.keyboard.down("ArrowUp")
    try:
        page.wait_for_function(
            f"() => window.__duetLive.stats().theta1 > {before + 5.0}", timeout=20_000
        )
    finally:
        page.keyboard.up("ArrowUp")
    after = page.evaluate(LIVE)["theta1"]
    assert after > before + 3.0, json.dumps({"before": before, "after": after})
    # The canvas's data attribute (updated a few times a second) follows too.
    page.wait_for_function(
        "() => Number(document.querySelector('[data-testid=live-canvas]')"
        f".getAttribute('data-theta1')) > {before + 3.0}"
    )

    # Drag on the plot: the limb follows the angle under the pointer (position input).
    box = page.get_by_test_id("live-canvas").bounding_box()
    x = box["x"] + box["width"] * 0.5
    page.mouse.move(x, box["y"] + box["height"] * 0.25)
    page.mouse.down()
    page.mouse.move(x, box["y"] + box["height"] * 0.2, steps=3)
    target = page.evaluate(LIVE)["theta1"]
    try:
        page.wait_for_function(
            f"() => window.__duetLive.stats().theta1 > {max(target, after) + 10.0}",
            timeout=20_000,
        )
    finally:
        page.mouse.up()
    assert page.locator("[data-testid=limb-error]").count() == 0


def test_the_make_run_simulator_lets_the_browser_take_over_and_hand_back(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    """The default gateway (virtual subject) hands the limb to the browser on demand."""
    open_training(page, live_stack)
    page.get_by_test_id("drive-me").check()
    page.wait_for_function(LIVE + " && Number.isFinite(window.__duetLive.stats().theta1)")
    before = page.evaluate(LIVE)["theta1"]
    page.keyboard.down("ArrowUp")
    try:
        page.wait_for_function(
            f"() => window.__duetLive.stats().theta1 > {before + 5.0}", timeout=20_000
        )
    finally:
        page.keyboard.up("ArrowUp")
    assert page.locator("[data-testid=limb-error]").count() == 0
    page.get_by_label("Virtual subject").check()
    assert page.locator(".training").get_attribute("data-driver") == "virtual"
    assert page.locator("[data-testid=connection][data-state=open]").count() == 1


def test_lost_gateway_shows_a_banner_and_the_view_reconnects(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory
) -> None:
    first = gateway_factory()
    open_training(page, live_stack)
    assert page.get_by_test_id("connection-banner").count() == 0
    first.stop()  # the gateway goes away (crash, unplugged network)
    banner = page.get_by_test_id("connection-banner")
    banner.wait_for(timeout=15_000)
    assert "safe state" in banner.inner_text()
    gateway_factory()  # back on the same port
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=30_000)
    assert page.get_by_test_id("connection-banner").count() == 0
    # One view, not two: a single live canvas after the reconnect.
    assert page.get_by_test_id("live-canvas").count() == 1
