"""Roles in real Chromium (issue 13 items 1 and 2): an admin creates a subject-role
user linked to a subject record on the Users page; that person signs in, lands on
the training view and cannot reach any staff page; the admin deactivates them and
their open browser session is refused on its next request, and they cannot sign in.

Screenshots (1280×720) go to shots-roles/ under $DUET_SCREENSHOTS (default: the temp
directory). Every wait is for a condition.
"""

from __future__ import annotations

from typing import Any

import pytest

from tests.e2e import gateway_fixtures
from tests.e2e.conftest import shots_dir
from tests.e2e.gateway_fixtures import Gateway, LiveStack

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory
gateway = gateway_fixtures.gateway

SHOTS = shots_dir("shots-roles")
ADMIN_EMAIL = "roles-admin@clinic.test"
ADMIN_PASSWORD = "roles-admin-password"
PATIENT_EMAIL = "pat.roles@clinic.test"
PATIENT_PASSWORD = "pat-has-a-long-password"
CODE = "PT-ROLES-1"


@pytest.fixture(scope="module")
def seeded(live_stack: LiveStack) -> None:
    """An admin and a subject record in the stack's database."""
    from backend.db.models import Subject
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user

    engine = create_db_engine(live_stack.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            create_user(
                session,
                email=ADMIN_EMAIL,
                password=ADMIN_PASSWORD,
                role="admin",
                full_name="Ada Admin",
            )
            session.add(Subject(code=CODE, year_of_birth=1961, sex="female"))
    finally:
        engine.dispose()


def _shot(page: Any, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / f"{name}.png"))


def _sign_in(page: Any, stack: LiveStack, email: str, password: str) -> None:
    page.goto(stack.url + "/login")
    page.get_by_test_id("login-email").fill(email)
    page.get_by_test_id("login-password").fill(password)
    page.get_by_test_id("login-submit").click()


def _context(browser: Any) -> Any:
    context = browser.new_context(viewport={"width": 1280, "height": 720})
    context.set_default_timeout(15_000)
    return context


def test_admin_links_a_patient_who_lands_on_training_and_is_cut_off_on_deactivation(
    browser: Any, live_stack: LiveStack, gateway: Gateway, seeded: None
) -> None:
    admin_ctx, patient_ctx = _context(browser), _context(browser)
    try:
        admin = admin_ctx.new_page()
        _sign_in(admin, live_stack, ADMIN_EMAIL, ADMIN_PASSWORD)
        admin.wait_for_url("**/subjects")
        admin.get_by_role("navigation", name="Main").get_by_role("link", name="Users").click()
        admin.wait_for_url("**/users")
        admin.get_by_test_id("users-table").wait_for()

        # An unknown code is refused, naming the field, in words.
        admin.get_by_test_id("new-email").fill(PATIENT_EMAIL)
        admin.get_by_test_id("new-name").fill("Pat Roles")
        admin.get_by_test_id("new-role").select_option("subject")
        admin.get_by_test_id("new-subject-code").fill("PT-NOPE")
        admin.get_by_test_id("new-type-password").check()
        admin.get_by_test_id("new-password").fill(PATIENT_PASSWORD)
        admin.get_by_test_id("new-user-submit").click()
        error = admin.get_by_test_id("new-subject_code-error")
        error.wait_for()
        expected = "Subject code: There is no subject record with the code PT-NOPE"
        assert error.inner_text() == expected
        _shot(admin, "01-users-unknown-code")

        admin.get_by_test_id("new-subject-code").fill(CODE)
        admin.get_by_test_id("new-user-submit").click()
        admin.get_by_test_id("users-status").wait_for()
        row = admin.get_by_test_id(f"user-row-{PATIENT_EMAIL}")
        row.wait_for()
        assert row.get_by_test_id("user-subject").inner_text() == CODE
        assert row.get_by_test_id("user-active").inner_text() == "Active"
        # The table fits 1280 px: no column cut off, no sideways scrolling.
        assert admin.evaluate("document.documentElement.scrollWidth <= window.innerWidth")
        _shot(admin, "02-users-patient-created")

        # The patient signs in and lands on their training view: no staff pages.
        patient = patient_ctx.new_page()
        _sign_in(patient, live_stack, PATIENT_EMAIL, PATIENT_PASSWORD)
        patient.wait_for_url("**/train")
        patient.get_by_test_id("training-me").wait_for()
        assert "Pat Roles" in patient.get_by_test_id("training-me").inner_text()
        patient.wait_for_selector("[data-testid=connection][data-state=open]")
        assert patient.get_by_role("navigation", name="Main").count() == 0
        assert patient.get_by_role("link", name="Console").count() == 0
        assert patient.get_by_role("link", name="Subjects").count() == 0
        assert patient.get_by_test_id("back-to-console").count() == 0
        assert patient.get_by_test_id("start-demo").count() == 0
        _shot(patient, "03-patient-training-view")

        for path in ("/subjects", "/console", "/users", "/subjects/new"):
            patient.goto(live_stack.url + path)
            patient.wait_for_url("**/train")
            patient.get_by_test_id("training-me").wait_for()
        assert patient.get_by_test_id("subject-list").count() == 0
        assert patient.get_by_text("New subject").count() == 0

        # Their own account page, with no staff navigation.
        patient.get_by_test_id("account-link").click()
        patient.wait_for_url("**/account")
        patient.get_by_test_id("account-page").wait_for()
        nav = patient.get_by_role("navigation", name="Main")
        assert nav.get_by_role("link").all_inner_texts() == ["My training"]
        _shot(patient, "04-patient-account")
        patient.get_by_role("link", name="My training").click()
        patient.wait_for_url("**/train")

        # The admin deactivates the patient (after a confirm step).
        row.get_by_test_id("user-toggle-active").click()
        admin.get_by_test_id("confirm-active").wait_for()
        _shot(admin, "05-users-confirm-deactivate")
        admin.get_by_test_id("confirm-active-ok").click()
        admin.wait_for_function(
            "email => document.querySelector(`[data-testid='user-row-${email}'] "
            "[data-testid=user-active]`)?.textContent === 'Deactivated'",
            arg=PATIENT_EMAIL,
        )
        _shot(admin, "06-users-patient-deactivated")

        # The patient's open session is refused on its next request ...
        status = patient.evaluate(
            "async () => (await fetch('/api/v1/me', {credentials: 'include'})).status"
        )
        assert status == 401
        patient.reload()
        patient.wait_for_url("**/login**")
        # ... and they cannot sign in again.
        _sign_in(patient, live_stack, PATIENT_EMAIL, PATIENT_PASSWORD)
        patient.get_by_test_id("login-error").wait_for()
        assert "/login" in patient.url
        _shot(patient, "07-patient-deactivated-login-refused")
    finally:
        admin_ctx.close()
        patient_ctx.close()


def test_a_therapist_has_no_users_page(browser: Any, live_stack: LiveStack, seeded: None) -> None:
    from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD

    context = _context(browser)
    try:
        page = context.new_page()
        _sign_in(page, live_stack, THERAPIST_EMAIL, THERAPIST_PASSWORD)
        page.wait_for_url("**/subjects")
        nav = page.get_by_role("navigation", name="Main")
        # The URL changes before the shell has drawn: wait for the nav, then count.
        nav.get_by_role("link", name="Console").wait_for()
        assert nav.get_by_role("link", name="Console").count() == 1
        assert nav.get_by_role("link", name="Users").count() == 0
        page.goto(live_stack.url + "/users")
        page.get_by_test_id("not-allowed").wait_for()
        _shot(page, "08-therapist-users-not-allowed")
        # The training view gives staff the way back.
        page.goto(live_stack.url + "/train")
        page.get_by_test_id("back-to-console").click()
        page.wait_for_url("**/console")
    finally:
        context.close()


def test_a_reset_password_is_shown_once_and_the_user_must_replace_it(
    browser: Any, live_stack: LiveStack, seeded: None
) -> None:
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user

    email, password = "reset.roles@clinic.test", "first-password-123"
    engine = create_db_engine(live_stack.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            create_user(
                session, email=email, password=password, role="therapist", full_name="Rae Reset"
            )
    finally:
        engine.dispose()

    admin_ctx, user_ctx = _context(browser), _context(browser)
    try:
        admin = admin_ctx.new_page()
        _sign_in(admin, live_stack, ADMIN_EMAIL, ADMIN_PASSWORD)
        admin.wait_for_url("**/subjects")
        admin.goto(live_stack.url + "/users")
        row = admin.get_by_test_id(f"user-row-{email}")
        row.get_by_test_id("user-reset").click()
        admin.get_by_test_id("confirm-reset-ok").click()
        box = admin.get_by_test_id("one-time-password")
        box.wait_for()
        assert "will not be shown again" in box.inner_text()
        one_time = box.get_by_test_id("one-time-value").inner_text()
        assert len(one_time) >= 16
        _shot(admin, "09-users-one-time-password")
        box.get_by_test_id("one-time-done").click()
        assert admin.get_by_text(one_time).count() == 0

        # The old password no longer works; the one-time one leads to /account only.
        page = user_ctx.new_page()
        _sign_in(page, live_stack, email, password)
        page.get_by_test_id("login-error").wait_for()
        _sign_in(page, live_stack, email, one_time)
        page.wait_for_url("**/account")
        notice = page.get_by_test_id("account-notice")
        assert notice.inner_text() == "Please choose a new password before continuing."
        page.goto(live_stack.url + "/subjects")
        page.wait_for_url("**/account")
        # The server refuses the other routes too, not only the front end.
        status = page.evaluate(
            "async () => (await fetch('/api/v1/subjects', {credentials: 'include'})).json()"
        )
        assert status["error"]["code"] == "password_change_required"
        _shot(page, "10-must-change-password")

        page.get_by_test_id("current-password").fill(one_time)
        page.get_by_test_id("new-password").fill("short")
        page.get_by_test_id("confirm-password").fill("short")
        page.get_by_test_id("change-password").click()
        page.get_by_text("The new password must be at least 10 characters long.").wait_for()
        page.get_by_test_id("new-password").fill("my-own-new-password")
        page.get_by_test_id("confirm-password").fill("my-own-new-password")
        page.get_by_test_id("change-password").click()
        page.get_by_test_id("password-changed").wait_for()
        _shot(page, "11-password-changed")
        page.get_by_role("link", name="Continue").click()
        page.wait_for_url("**/subjects")
        page.get_by_test_id("subject-list").wait_for()
    finally:
        admin_ctx.close()
        user_ctx.close()


def test_the_person_training_does_not_see_another_persons_recorded_run(
    browser: Any, live_stack: LiveStack, gateway_factory: Any, seeded: None
) -> None:
    """The rig runs a session of another subject record: the patient's view says so
    calmly and shows neither the trace nor the score."""
    import json

    from websockets.sync.client import connect

    from backend.db.models import Subject
    from backend.db.session import create_db_engine, make_session_factory
    from backend.schemas.sessions import SessionCreate
    from backend.services.rigs import register_rig
    from backend.services.sessions import create_session
    from backend.services.users import create_user
    from tests.conftest import TEST_SECRET

    email, password = "pat.other@clinic.test", "pat-other-password"
    engine = create_db_engine(live_stack.database_url)
    try:
        with make_session_factory(engine)() as session, session.begin():
            rom = {
                "rom_left_min_deg": -10,
                "rom_left_max_deg": 100,
                "rom_right_min_deg": -10,
                "rom_right_max_deg": 100,
            }
            mine = Subject(code="PT-ROLES-MINE", **rom)
            other = Subject(code="PT-ROLES-OTHER", **rom)
            session.add_all([mine, other])
            session.flush()
            create_user(
                session,
                email=email,
                password=password,
                role="subject",
                full_name="Pat Other",
                subject_code=mine.code,
            )
            rig, token = register_rig(session, TEST_SECRET, "rig-roles", None)
            other_session = create_session(
                session,
                SessionCreate(subject_id=other.id, rig_id=rig.id, protocol_name="quick-demo"),
                None,
            ).id
    finally:
        engine.dispose()
    gw = gateway_factory(backend_url=live_stack.url, rig_token=token)

    context = _context(browser)
    try:
        page = context.new_page()
        _sign_in(page, live_stack, email, password)
        page.wait_for_url("**/train")
        page.wait_for_selector("[data-testid=connection][data-state=open]")
        assert page.get_by_test_id("other-training").count() == 0

        # The therapist starts the other person's session on this rig.
        with connect(gw.ws_url, origin=live_stack.url) as ws:  # type: ignore[arg-type]
            ws.send(json.dumps({"type": "start_protocol", "session_id": other_session}))
            deadline_msgs = 200
            while deadline_msgs:
                msg = json.loads(ws.recv(timeout=15))
                deadline_msgs -= 1
                protocol = msg.get("protocol") if msg.get("type") == "state" else None
                if protocol and protocol.get("session_id") == other_session:
                    break
            assert deadline_msgs, "the gateway never ran the other session"
        other_box = page.get_by_test_id("other-training")
        other_box.wait_for(timeout=20_000)
        assert other_box.inner_text() == (
            "The rig is set up for another training. Please wait for your therapist."
        )
        assert not page.get_by_test_id("live-canvas").is_visible()
        assert page.get_by_test_id("score").count() == 0
        assert page.get_by_test_id("progress").inner_text() == "Please wait"
        assert page.get_by_test_id("stop-button").is_visible()  # stopping stays possible
        _shot(page, "12-patient-other-training")
    finally:
        context.close()
