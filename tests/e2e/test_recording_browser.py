"""Issue 12 item 4 in real Chromium: what is recorded is said before Start, refusals are shown.

- A practice run (no subject) is labelled "not recorded" on the console and on
  the training view before it starts, the gateway's state says recorded=false,
  and nothing reaches the rig's outbox.
- An upload the backend refused for good appears, with its reason, in the
  console's rig panel (reported by the gateway with its heartbeat).
"""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import TEST_SECRET
from tests.e2e import gateway_fixtures
from tests.e2e.conftest import THERAPIST_EMAIL
from tests.e2e.gateway_fixtures import Gateway, GatewayFactory, LiveStack, sign_in, ws_state

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory
gateway = gateway_fixtures.gateway


def shot(page: Any, name: str) -> None:
    """Screenshots of the walk, only when asked: DUET_SCREENSHOTS=<directory>."""
    import os

    directory = os.environ.get("DUET_SCREENSHOTS")
    if directory:
        Path(directory).mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(Path(directory) / f"{name}.png"), full_page=True)


def open_console(page: Any, stack: LiveStack) -> None:
    sign_in(page, stack, "/console")
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)


def parquet_files(outbox: Path) -> set[str]:
    return {p.name for p in outbox.rglob("*.parquet")} if outbox.exists() else set()


def test_practice_run_is_labelled_not_recorded_and_keeps_nothing(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    outbox = live_stack.workdir / "outbox"
    before = parquet_files(outbox)
    open_console(page, live_stack)
    page.set_default_timeout(20_000)
    note = page.get_by_test_id("console-recording")
    # Before Start: no subject chosen, so the run is practice and says so.
    assert note.get_attribute("data-recorded") == "false"
    assert "not recorded" in note.inner_text()
    shot(page, "console-practice-before-start")
    page.get_by_test_id("console-protocol").select_option("quick-demo")
    page.get_by_test_id("console-start").click()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=protocol-status]').textContent === 'running'"
    )
    state = ws_state(gateway.ws_url)
    assert state["protocol"]["recorded"] is False and state["protocol"]["session_id"] is None
    assert "not recorded" in note.inner_text()
    shot(page, "console-practice-running")
    page.get_by_test_id("console-abort").click()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=protocol-status]').textContent === 'stopped'"
    )
    # The attempt cut short by the abort is not kept either: nothing to upload it to.
    assert parquet_files(outbox) == before
    assert not list((outbox / "inflight").glob("*.rows"))


def test_training_view_says_the_demo_is_not_recorded(
    page: Any, live_stack: LiveStack, gateway: Gateway
) -> None:
    sign_in(page, live_stack, "/train")
    page.wait_for_selector("[data-testid=connection][data-state=open]", timeout=15_000)
    page.get_by_test_id("start-demo").wait_for()
    assert "not recorded" in page.get_by_test_id("not-recorded").inner_text()
    shot(page, "train-before-demo")
    page.get_by_test_id("start-demo").click()
    page.get_by_test_id("running-not-recorded").wait_for(timeout=20_000)
    shot(page, "train-demo-running")
    assert ws_state(gateway.ws_url)["protocol"]["recorded"] is False


def _seed_rig(database_url: str) -> tuple[str, int]:
    from sqlalchemy import select

    from backend.db.models import User
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.rigs import register_rig

    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            user = session.scalar(select(User).where(User.email == THERAPIST_EMAIL))
            assert user is not None
            rig, token = register_rig(
                session, TEST_SECRET, f"rig-rej-{uuid.uuid4().hex[:6]}", user.id
            )
            return token, rig.id
    finally:
        engine.dispose()


def test_rejected_upload_appears_in_the_rig_panel(
    page: Any, live_stack: LiveStack, gateway_factory: GatewayFactory
) -> None:
    from gateway.session.outbox import Outbox
    from tests.backend.recordings import make_task_body

    token, rig_id = _seed_rig(live_stack.database_url)
    # A task for a session the backend does not know (as a practice run used to leave).
    ghost = str(uuid.uuid4())
    task_id, body = make_task_body(ghost)
    outbox = Outbox(live_stack.workdir / "outbox")
    outbox.put(task_id, body, session_id=ghost)
    try:
        gateway_factory(backend_url=live_stack.url, rig_token=token)
        open_console(page, live_stack)
        page.set_default_timeout(40_000)
        page.get_by_test_id("console-rig").select_option(value=str(rig_id))
        item = page.get_by_test_id("rejected-item").first
        item.wait_for()  # the uploader's 404, then the next heartbeat, then the panel's fetch
        text = item.inner_text()
        assert task_id[:8] in text and "404" in text and "not found" in text
        assert "kept on the rig" in page.get_by_test_id("rig-rejected").inner_text()
        shot(page, "console-rejected-upload")
        listed = page.request.get(f"{live_stack.url}/api/v1/rigs/{rig_id}/rejected").json()
        assert listed["count"] >= 1 and listed["items"][0]["task_id"] == task_id
        assert listed["items"][0]["session_id"] == ghost
    finally:
        for suffix in (".parquet", ".json"):
            (live_stack.workdir / "outbox" / "rejected" / f"{task_id}{suffix}").unlink(
                missing_ok=True
            )
