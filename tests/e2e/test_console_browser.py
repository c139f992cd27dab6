"""The therapist's console in real Chromium against a real simulator gateway."""

from __future__ import annotations

from typing import Any

import pytest

from tests.conftest import TEST_SECRET
from tests.e2e import gateway_fixtures
from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD
from tests.e2e.gateway_fixtures import Gateway, GatewayFactory, LiveStack, sign_in, ws_state
from tests.support.waiting import eventually

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory
gateway = gateway_fixtures.gateway


def open_console(page: Any, stack: LiveStack) -> None:
    sign_in(page, stack, "/console")
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)
    page.wait_for_function(
        "() => document.querySelector('[data-testid=rig-state]').textContent !== '—'"
    )


def protocol_status(page: Any) -> str:
    return str(page.get_by_test_id("protocol-status").inner_text())


def wait_status(page: Any, *values: str, timeout: int = 20_000) -> None:
    js = (
        "(vals) => vals.includes("
        "document.querySelector('[data-testid=protocol-status]').textContent)"
    )
    page.wait_for_function(js, arg=list(values), timeout=timeout)


def test_console_starts_and_aborts_a_template_run(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    open_console(page, live_stack)
    assert page.get_by_test_id("rig-state").inner_text() in ("active", "inactive")
    # Loop counters sit behind the collapsed "Rig health" detail (issue 13 item 6).
    assert page.get_by_test_id("rig-health").get_attribute("open") is None
    assert "ticks" in (page.get_by_test_id("rig-loop").text_content() or "")
    page.get_by_test_id("console-protocol").select_option("quick-demo")
    page.get_by_test_id("console-start").click()
    wait_status(page, "running")
    assert ws_state(gateway.ws_url)["protocol"]["protocol"] == "quick-demo"

    # Keyboard only: focus Abort and press Enter.
    page.get_by_test_id("console-abort").focus()
    page.keyboard.press("Enter")
    wait_status(page, "stopped")
    assert ws_state(gateway.ws_url)["protocol"]["status"] == "stopped"


def test_console_reset_needs_a_confirm_step(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    open_console(page, live_stack)
    page.get_by_test_id("console-estop").click()
    page.get_by_test_id("fault-banner").wait_for()
    assert ws_state(gateway.ws_url)["fault"]["code"] == "estop"

    page.get_by_test_id("console-reset").click()
    dialog = page.get_by_test_id("reset-dialog")
    dialog.wait_for()
    # Cancelling sends nothing: the fault stays latched.
    page.keyboard.press("Escape")
    dialog.wait_for(state="detached")
    assert ws_state(gateway.ws_url)["fault"] is not None

    page.get_by_test_id("console-reset").click()
    page.get_by_test_id("reset-confirm").click()
    page.get_by_test_id("fault-banner").wait_for(state="detached", timeout=15_000)
    assert ws_state(gateway.ws_url)["fault"] is None


def _seed_rig(
    database_url: str, code: str = "CONSOLE-1", rig_name: str = "rig-console"
) -> tuple[str, int, str]:
    """A registered rig and a subject with a range of motion: (rig token, rig id, subject code)."""
    from sqlalchemy import select

    from backend.db.models import Subject, User
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.rigs import register_rig

    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            user = session.scalar(select(User).where(User.email == THERAPIST_EMAIL))
            assert user is not None
            session.add(
                Subject(
                    code=code,
                    rom_left_min_deg=-10,
                    rom_left_max_deg=100,
                    rom_right_min_deg=-10,
                    rom_right_max_deg=100,
                )
            )
            rig, token = register_rig(session, TEST_SECRET, rig_name, user.id)
            return token, rig.id, code
    finally:
        engine.dispose()


def test_console_runs_and_aborts_a_recorded_session(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory
) -> None:
    token, rig_id, code = _seed_rig(live_stack.database_url)
    gw = gateway_factory(backend_url=live_stack.url, rig_token=token)
    open_console(page, live_stack)
    page.set_default_timeout(20_000)
    page.get_by_test_id("console-subject").select_option(label=code)
    # The subject's range of motion is what the backend will use as position limits.
    assert "100°" in page.get_by_test_id("position-limits").inner_text()
    page.get_by_test_id("console-rig").select_option(value=str(rig_id))
    # A run with a subject is always recorded, and the console says so before Start.
    note = page.get_by_test_id("console-recording")
    assert note.get_attribute("data-recorded") == "true"
    assert f"Recorded as a session for {code}" in note.inner_text()
    page.get_by_test_id("console-protocol").select_option("quick-demo")
    page.get_by_test_id("console-start").click()
    # The gateway learns of the session with its next heartbeat; the console keeps asking.
    wait_status(page, "running", timeout=40_000)
    assert ws_state(gw.ws_url)["protocol"]["protocol"] == "quick-demo"

    page.get_by_test_id("console-abort").click()
    wait_status(page, "stopped")
    page.wait_for_function(
        "() => /Session( \\S+)? (aborted|already closed)/"
        ".test(document.querySelector('[data-testid=console-status]').textContent)"
    )
    # The session is closed in the backend (by the console's abort, or by the gateway's
    # own "aborted" report when both raced).
    subjects = page.request.get(live_stack.url + "/api/v1/subjects").json()["items"]
    subject_id = next(s["id"] for s in subjects if s["code"] == code)
    listing = page.request.get(f"{live_stack.url}/api/v1/subjects/{subject_id}/sessions").json()
    assert listing and listing[0]["status"] == "aborted"


# ------------------------------------------------------------------ keyboard only
def _focused(page: Any) -> str:
    return str(page.evaluate("() => document.activeElement?.dataset?.testid ?? ''"))


def _tab_to(page: Any, testid: str, *, back: bool = False, limit: int = 40) -> int:
    """Press Tab (Shift+Tab when `back`) until `testid` has the focus; the presses it took."""
    key = "Shift+Tab" if back else "Tab"
    for presses in range(limit + 1):
        if _focused(page) == testid:
            return presses
        page.keyboard.press(key)
    raise AssertionError(f"{testid} not reached with {key} in {limit} presses")


def _focus_is_visible(page: Any) -> bool:
    return bool(
        page.evaluate(
            "() => { const s = getComputedStyle(document.activeElement);"
            " return s.outlineStyle !== 'none' && parseFloat(s.outlineWidth) >= 2; }"
        )
    )


def _choose(page: Any, testid: str, value: str) -> None:
    """With the select focused, Arrow keys until `value` is chosen (no popup, no mouse)."""
    _tab_to(page, testid)
    for key in ("ArrowDown", "ArrowUp"):
        for _ in range(30):
            if page.get_by_test_id(testid).input_value() == value:
                return
            page.keyboard.press(key)
    raise AssertionError(f"{value} not reachable in {testid}")


def _wait_gateway(ws_url: str, status: str, timeout_s: float = 40.0) -> dict[str, Any]:
    """Poll the gateway's own state until the protocol reports `status`."""
    seen: list[object] = [None]

    def reached() -> dict[str, Any] | None:
        state = ws_state(ws_url)
        seen[0] = state["protocol"]["status"]
        return state if seen[0] == status else None

    return eventually(
        reached,
        f"gateway protocol status {status!r}",
        timeout_s=timeout_s,
        interval_s=0.2,
        detail=lambda: f"last status {seen[0]!r}",
    )


def test_console_keyboard_only_runs_a_recorded_session(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory
) -> None:
    """Only page.keyboard (Tab, Shift+Tab, Enter, Space, Arrow keys): sign in, choose
    subject and rig, start a quick demo, pause, resume, stop; e-stop and the reset
    dialog (focus trapped, Escape closes); every step confirmed by the gateway."""
    token, rig_id, code = _seed_rig(live_stack.database_url, "KEYS-1", "rig-keys")
    gw = gateway_factory(backend_url=live_stack.url, rig_token=token)
    page.set_default_timeout(20_000)

    page.goto(live_stack.url + "/login")
    page.get_by_test_id("login-email").wait_for()
    _tab_to(page, "login-email")
    page.keyboard.type(THERAPIST_EMAIL)
    _tab_to(page, "login-password")
    page.keyboard.type(THERAPIST_PASSWORD)
    page.keyboard.press("Enter")
    page.wait_for_function("() => !location.pathname.startsWith('/login')")

    page.goto(live_stack.url + "/console")
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)
    page.wait_for_function(
        "() => document.querySelector('[data-testid=rig-state]').textContent !== '—'"
    )
    # The registered rig shows up once its heartbeat reached the backend (polled every 10 s).
    page.wait_for_selector(
        f"[data-testid=console-rig] option[value='{rig_id}']", state="attached", timeout=30_000
    )

    # Tab order: e-stop first, then the setup in reading order, then the run's buttons,
    # each with a visible focus ring.
    _tab_to(page, "console-estop")
    visited = ["console-estop"]
    while visited[-1] != "console-start":
        page.keyboard.press("Tab")
        visited.append(_focused(page))
        assert _focus_is_visible(page), f"no visible focus on {visited[-1]!r}"
        assert len(visited) < 15, visited
    wanted = [
        "console-estop",
        "console-subject",
        "console-protocol",
        "console-rig",
        "console-start",
    ]
    assert [t for t in visited if t in wanted] == wanted, visited
    # The e-stop is close at hand: from Start, a handful of Shift+Tabs.
    assert _tab_to(page, "console-estop", back=True) <= 6

    _choose(
        page,
        "console-subject",
        page.evaluate(
            "(code) => [...document.querySelectorAll('[data-testid=console-subject] option')]"
            ".find((o) => o.textContent === code).value",
            code,
        ),
    )
    assert page.get_by_test_id("console-subject-link").get_attribute("href", timeout=5_000)
    _choose(page, "console-rig", str(rig_id))
    assert page.get_by_test_id("console-protocol").input_value() == "quick-demo"
    note = page.get_by_test_id("console-recording")
    assert note.get_attribute("data-recorded") == "true"

    _tab_to(page, "console-start")
    page.keyboard.press("Enter")
    state = _wait_gateway(gw.ws_url, "running")
    assert state["protocol"]["protocol"] == "quick-demo" and state["protocol"]["recorded"]
    session_id = state["protocol"]["session_id"]
    report = page.get_by_test_id("console-report-link")
    report.wait_for()
    assert report.get_attribute("href") == f"/sessions/{session_id}/report"

    _tab_to(page, "console-pause")
    page.keyboard.press("Space")
    _wait_gateway(gw.ws_url, "paused")
    page.wait_for_function("() => !document.querySelector('[data-testid=console-resume]').disabled")
    _tab_to(page, "console-resume")
    page.keyboard.press("Enter")
    _wait_gateway(gw.ws_url, "running")

    _tab_to(page, "console-abort")
    page.keyboard.press("Enter")
    _wait_gateway(gw.ws_url, "stopped")
    page.wait_for_function(
        "() => /Session( \\S+)? (aborted|already closed)/"
        ".test(document.querySelector('[data-testid=console-status]').textContent)"
    )
    # The focus stayed on a control (the disabled Abort handed it on), not the page.
    assert _focused(page) != ""

    # Rig health opens with the keyboard.
    _tab_to(page, "rig-health-summary")
    page.keyboard.press("Enter")
    assert page.get_by_test_id("rig-health").get_attribute("open") is not None

    # E-stop by keyboard, then the reset dialog: focus inside, trapped, Escape closes.
    _tab_to(page, "console-estop", back=True, limit=60)
    page.keyboard.press("Enter")
    page.get_by_test_id("fault-banner").wait_for()
    assert ws_state(gw.ws_url)["fault"]["code"] == "estop"
    assert "estop" in page.get_by_test_id("fault-detail").inner_text()
    _tab_to(page, "console-reset")
    page.keyboard.press("Enter")
    dialog = page.get_by_test_id("reset-dialog")
    dialog.wait_for()
    inside = (
        "() => document.querySelector('[data-testid=reset-dialog]')"
        ".contains(document.activeElement)"
    )
    assert page.evaluate(inside)
    for key in ("Tab", "Tab", "Tab", "Shift+Tab", "Shift+Tab", "Shift+Tab"):
        page.keyboard.press(key)
        assert page.evaluate(inside), f"focus left the dialog after {key}"
    page.keyboard.press("Escape")
    dialog.wait_for(state="detached")
    assert ws_state(gw.ws_url)["fault"] is not None
    assert _focused(page) == "console-reset"  # back where it was
    page.keyboard.press("Enter")
    dialog.wait_for()
    _tab_to(page, "reset-confirm", limit=3)
    page.keyboard.press("Enter")
    page.get_by_test_id("fault-banner").wait_for(state="detached", timeout=15_000)
    assert ws_state(gw.ws_url)["fault"] is None
