"""The range-of-motion check in the therapist's console, in real Chromium (issue 16 item 1).

A real backend (serving the built front end) and a real simulator gateway
(``--interactive``): the simulated limb is moved by ``limb_input`` sent from the
page's own browser over the websocket, as the training view's browser driver does.
The check's extremes are saved as an assessment through the REST API from the
browser and applied as the subject's range of motion after a confirm step.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.e2e import gateway_fixtures
from tests.e2e.conftest import shots_dir
from tests.e2e.gateway_fixtures import Gateway, GatewayFactory, LiveStack, sign_in

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory

SHOTS: Path = shots_dir("shots-rom")

#: Opens a websocket from the page to the gateway and moves the simulated limb to each
#: angle in turn (the browser driver's own message, limb_input).
DRIVE_JS = """async ([url, targets]) => {
  const ws = new WebSocket(url);
  await new Promise((ok, fail) => { ws.onopen = ok; ws.onerror = fail; });
  for (const [angle, ms] of targets) {
    const until = Date.now() + ms;
    while (Date.now() < until) {
      ws.send(JSON.stringify({ type: 'limb_input', position_deg: angle }));
      await new Promise((r) => setTimeout(r, 50));
    }
  }
  ws.close();
}"""


def shot(page: Any, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"), full_page=True)


def drive(page: Any, gateway: Gateway, targets: list[tuple[float, int]]) -> None:
    page.evaluate(DRIVE_JS, [gateway.ws_url, [list(t) for t in targets]])


def text(page: Any, testid: str) -> str:
    return str(page.get_by_test_id(testid).inner_text())


def test_rom_check_is_captured_saved_and_applied_after_confirming(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory
) -> None:
    gateway = gateway_factory(interactive=True)
    sign_in(page, live_stack, "/console")
    made = page.request.post(
        live_stack.url + "/api/v1/subjects",
        data={"code": "E2E-ROMC"},
        headers={"Origin": live_stack.url},
    )
    assert made.status == 201, made.text()
    subject = made.json()
    page.goto(live_stack.url + f"/console?subject={subject['id']}")
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)
    panel = page.get_by_test_id("rom-panel")
    panel.scroll_into_view_if_needed()

    page.get_by_test_id("rom-side").select_option("left")
    page.get_by_test_id("rom-method").select_option("passive")
    page.get_by_test_id("rom-start").click()
    page.wait_for_selector("[data-testid=rom-readout][data-status=running]")
    # Capturing before the handle moved: refused, naming the range; nothing captured.
    page.get_by_test_id("rom-capture").click()
    page.get_by_test_id("rom-error").wait_for()
    assert "range_deg" in text(page, "rom-error") and "5°" in text(page, "rom-error")
    assert page.get_by_test_id("rom-result").count() == 0

    # The therapist moves the handle to each end (the simulated arm, from this browser).
    drive(page, gateway, [(85.0, 2200), (-8.0, 2500), (30.0, 800)])
    page.wait_for_function(
        "() => parseFloat(document.querySelector('[data-testid=rom-max]').textContent) > 80"
    )
    live_angle = float(text(page, "rom-angle").rstrip("°"))
    assert 20.0 < live_angle < 40.0
    shot(page, "01-rom-running")
    page.get_by_test_id("rom-capture").click()
    page.wait_for_selector("[data-testid=rom-readout][data-status=captured]")
    lo = float(text(page, "rom-min").rstrip("°"))
    hi = float(text(page, "rom-max").rstrip("°"))
    assert -9.5 < lo < -5.0 and 80.0 < hi < 86.5

    # Saving needs an assessor; then it is an assessment with the method, not yet applied.
    page.get_by_test_id("rom-save").click()
    assert "Assessor" in text(page, "rom-save-error")
    page.get_by_test_id("rom-assessor").fill("PT Rig")
    page.get_by_test_id("rom-save").click()
    page.get_by_test_id("rom-saved").wait_for()
    shot(page, "02-rom-saved")
    api = f"{live_stack.url}/api/v1/subjects/{subject['id']}"
    listed = page.request.get(api + "/assessments").json()
    (entry,) = listed["rom_history"]
    assert entry["rom_method"] == "passive" and entry["assessor"] == "PT Rig"
    assert (entry["rom_left_min_deg"], entry["rom_left_max_deg"]) == (lo, hi)
    assert entry["rom_right_min_deg"] is None
    assert page.request.get(api).json()["rom_left_max_deg"] is None  # proposed only

    # Applying needs the confirm step; cancelling leaves the subject as it was.
    page.get_by_test_id("rom-apply").click()
    page.get_by_test_id("rom-apply-dialog").wait_for()
    shot(page, "03-rom-apply-confirm")
    page.keyboard.press("Escape")
    page.get_by_test_id("rom-apply-dialog").wait_for(state="detached")
    assert page.request.get(api).json()["rom_left_max_deg"] is None
    page.get_by_test_id("rom-apply").click()
    page.get_by_test_id("rom-apply-confirm").click()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=rom-saved]').textContent.includes('Applied')"
    )
    now = page.request.get(api).json()
    assert (now["rom_left_min_deg"], now["rom_left_max_deg"]) == (lo, hi)
    assert now["rom_right_min_deg"] is None
    shot(page, "04-rom-applied")

    # The subject page's ROM history says it was measured on the rig, passively.
    page.goto(live_stack.url + f"/subjects/{subject['id']}")
    page.get_by_test_id("rom-history").wait_for(timeout=15_000)
    assert "rig, passive" in text(page, "rom-history-method")
    page.get_by_test_id("rom-history").scroll_into_view_if_needed()
    shot(page, "05-subject-rom-history")


def test_pushing_the_handle_past_the_rig_limit_stops_the_check_with_a_fault(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory, monkeypatch: Any
) -> None:
    # A rig whose hard limits (DUET_RIG_POSITION_*) end below where the arm can go.
    monkeypatch.setenv("DUET_RIG_POSITION_MAX_DEG", "60")
    gateway = gateway_factory(interactive=True)
    sign_in(page, live_stack, "/console")
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)
    page.get_by_test_id("rom-side").select_option("left")
    page.get_by_test_id("rom-method").select_option("active")
    page.get_by_test_id("rom-start").click()
    page.wait_for_selector("[data-testid=rom-readout][data-status=running]")
    assert "60.0°" in text(page, "rom-readout")
    drive(page, gateway, [(95.0, 3000)])
    page.get_by_test_id("rom-faulted").wait_for(timeout=15_000)
    said = text(page, "rom-faulted")
    assert "position fault" in said and "nothing was captured" in said
    page.get_by_test_id("fault-banner").wait_for()
    assert "position" in text(page, "rig-fault")
    assert page.get_by_test_id("rom-start").is_disabled()  # until the fault is reset
    assert page.get_by_test_id("rom-result").count() == 0
    page.get_by_test_id("rom-panel").scroll_into_view_if_needed()
    shot(page, "06-rom-fault")
    assert json.loads(json.dumps(text(page, "rom-status"))).endswith("faulted")
