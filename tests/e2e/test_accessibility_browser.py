"""axe-core on every page in real Chromium: no serious or critical WCAG 2.1 AA violation.

Each page is opened the way its user reaches it (signed in with the role that
uses it), waited for until its content is drawn (charts, the live view's
connection, a cohort result), and then checked with axe-core (tests/e2e/axe.py;
rule tags wcag2a, wcag2aa, wcag21a, wcag21aa). A failure lists every offending
rule with its selector and what axe asks for. Pages whose content comes from the
rig (console, training view) run against a real simulator gateway.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import pytest

from tests.e2e import gateway_fixtures
from tests.e2e.axe import assert_no_serious_violations
from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD
from tests.e2e.gateway_fixtures import Gateway, GatewayFactory, LiveStack

pytestmark = pytest.mark.browser

live_stack = gateway_fixtures.live_stack
gateway_factory = gateway_fixtures.gateway_factory
gateway = gateway_fixtures.gateway

ADMIN_EMAIL, ADMIN_PASSWORD = "a11y-admin@clinic.test", "a11y-admin-password"
PATIENT_EMAIL, PATIENT_PASSWORD = "a11y-patient@clinic.test", "a11y-patient-password"


@dataclass
class Seeded:
    subject_id: int
    session_id: str
    patient_subject_id: int


@pytest.fixture(scope="module")
def seeded(live_stack: LiveStack) -> Seeded:
    """A subject with four scored sessions, two cohort groups, an admin and a subject-role
    login linked to its own subject record."""
    from backend.db.session import create_db_engine, make_session_factory
    from backend.services.users import create_user
    from tests.backend.test_dashboards import add_attempt, add_rig, add_session, add_subject

    engine = create_db_engine(live_stack.database_url)
    try:
        with make_session_factory(engine)() as db, db.begin():
            rig = add_rig(db, "a11y-rig")
            main = add_subject(db, "A11Y-01", "a11y-robot")
            for field, value in (
                ("rom_left_min_deg", -10.0),
                ("rom_left_max_deg", 100.0),
                ("rom_right_min_deg", -10.0),
                ("rom_right_max_deg", 110.0),
            ):
                setattr(main, field, value)
            last = None
            for day in range(1, 5):
                last = add_session(
                    db, main, rig, day, [("active-assisted", "left-to-right", "bimanual")]
                )
                add_attempt(db, last, kind="practice", score=30.0)
                for task in range(3):
                    add_attempt(
                        db,
                        last,
                        task=task,
                        score=50.0 + 5 * day + task,
                        offset_s=60 * (task + 1),
                        events=[{"t_s": 0.0, "kind": "beep", "detail": {"at": "start"}}],
                    )
            assert last is not None
            for group, gain in (("a11y-robot", 10.0), ("a11y-control", 1.0)):
                for i in range(3):
                    s = add_subject(db, f"A11Y-{group[5:8].upper()}-{i}", group)
                    for day, score in ((1, 50.0), (2, 50.0 + gain * (i + 1))):
                        ts = add_session(db, s, rig, day, [("active-assisted", "l", "b")])
                        add_attempt(db, ts, score=score)
            patient_subject = add_subject(db, "A11Y-PATIENT", "a11y-robot")
            for field, value in (
                ("rom_left_min_deg", -10.0),
                ("rom_left_max_deg", 100.0),
                ("rom_right_min_deg", -10.0),
                ("rom_right_max_deg", 110.0),
            ):
                setattr(patient_subject, field, value)
            create_user(
                db, email=ADMIN_EMAIL, password=ADMIN_PASSWORD, role="admin", full_name="A11y Admin"
            )
            patient = create_user(
                db,
                email=PATIENT_EMAIL,
                password=PATIENT_PASSWORD,
                role="subject",
                full_name="A11y Patient",
            )
            patient.subject_id = patient_subject.id
            return Seeded(main.id, last.id, patient_subject.id)
    finally:
        engine.dispose()


def log_in(page: Any, stack: LiveStack, email: str, password: str) -> None:
    page.goto(stack.url + "/login")
    page.get_by_label("Email").fill(email)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_function("() => !location.pathname.startsWith('/login')")


def as_therapist(page: Any, stack: LiveStack, path: str) -> None:
    log_in(page, stack, THERAPIST_EMAIL, THERAPIST_PASSWORD)
    page.goto(stack.url + path)


def wait_for_canvases(page: Any, selector: str, at_least: int) -> None:
    page.wait_for_function(
        "([sel, n]) => document.querySelectorAll(sel + ' canvas').length >= n",
        arg=[selector, at_least],
    )


# --- the pages, each opened and waited for as its user sees it --------------------------


def open_login(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    page.goto(stack.url + "/login")
    page.get_by_role("button", name="Sign in").wait_for()


def open_subject_list(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, "/subjects")
    page.get_by_test_id("subject-row").first.wait_for()


def open_subject_page(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, f"/subjects/{seeded.subject_id}")
    page.get_by_test_id("trend-charts").wait_for()
    wait_for_canvases(page, "[data-testid=trend-charts]", 1)


def open_subject_form_new(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, "/subjects/new")
    page.get_by_test_id("subject-form").wait_for()


def open_subject_form_edit(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, f"/subjects/{seeded.subject_id}/edit")
    page.get_by_test_id("subject-form").wait_for()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=field-code]')?.value === 'A11Y-01'"
    )


def open_console(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, "/console")
    page.wait_for_selector("[data-testid=connection][data-state=open]")


def open_training_staff(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, "/train")
    page.wait_for_selector("[data-testid=connection][data-state=open]")


def open_training_subject_role(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    log_in(page, stack, PATIENT_EMAIL, PATIENT_PASSWORD)
    page.wait_for_function("() => location.pathname.startsWith('/train')")
    page.wait_for_selector("[data-testid=connection][data-state=open]")


def open_report(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, f"/sessions/{seeded.session_id}/report")
    page.get_by_test_id("session-report").wait_for()
    page.get_by_test_id("attempt-row").first.wait_for()


def open_cohort(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, "/cohorts")
    page.get_by_test_id("cohort-form").wait_for()
    page.get_by_test_id("group-a-label").select_option("a11y-robot")
    page.get_by_test_id("group-b-label").select_option("a11y-control")
    page.get_by_test_id("cohort-compare").click()
    page.get_by_test_id("ranksum-p").wait_for()
    wait_for_canvases(page, "[data-testid=distribution-chart]", 1)


def open_glossary(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, "/glossary")
    page.get_by_role("heading", level=1).wait_for()


def open_users(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    log_in(page, stack, ADMIN_EMAIL, ADMIN_PASSWORD)
    page.goto(stack.url + "/users")
    page.get_by_role("cell", name=PATIENT_EMAIL).wait_for()


def open_account(page: Any, stack: LiveStack, seeded: Seeded) -> None:
    as_therapist(page, stack, "/account")
    page.get_by_label("Current password").wait_for()


Opener = Callable[[Any, LiveStack, Seeded], None]

#: (page name, how to open it, needs the simulator gateway)
PAGES: list[tuple[str, Opener, bool]] = [
    ("login", open_login, False),
    ("subject list", open_subject_list, False),
    ("subject page", open_subject_page, False),
    ("subject form (new)", open_subject_form_new, False),
    ("subject form (edit)", open_subject_form_edit, False),
    ("console", open_console, True),
    ("training view (staff)", open_training_staff, True),
    ("training view (subject role)", open_training_subject_role, True),
    ("session report", open_report, False),
    ("cohort", open_cohort, False),
    ("glossary", open_glossary, False),
    ("users (admin)", open_users, False),
    ("account", open_account, False),
]


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    """As conftest's page, but with the page's Content-Security-Policy bypassed: the backend
    forbids inline scripts (default-src 'self'), and axe-core is injected as one."""
    context = browser.new_context(viewport={"width": 1280, "height": 720}, bypass_csp=True)
    page = context.new_page()
    page.set_default_timeout(15_000)
    yield page
    context.close()


@pytest.fixture
def maybe_gateway(request: pytest.FixtureRequest) -> Iterator[Gateway | None]:
    if request.param:
        factory: GatewayFactory = request.getfixturevalue("gateway_factory")
        yield factory()
    else:
        yield None


@pytest.mark.parametrize(
    ("name", "opener", "maybe_gateway"),
    [pytest.param(name, opener, gw, id=name.replace(" ", "-")) for name, opener, gw in PAGES],
    indirect=["maybe_gateway"],
)
def test_page_has_no_serious_or_critical_axe_violation(
    page: Any,
    live_stack: LiveStack,
    seeded: Seeded,
    maybe_gateway: Gateway | None,
    name: str,
    opener: Opener,
) -> None:
    opener(page, live_stack, seeded)
    assert_no_serious_violations(page, name)


def test_axe_reports_a_serious_violation_when_there_is_one(
    page: Any, live_stack: LiveStack
) -> None:
    """The check can fail: an unlabelled input and an empty button on the login page are
    reported as serious/critical, with their selectors."""
    open_login(page, live_stack, Seeded(0, "", 0))
    page.evaluate(
        """() => {
          const i = document.createElement('input'); i.id = 'a11y-bad-input';
          const b = document.createElement('button'); b.id = 'a11y-bad-button';
          document.body.append(i, b);
        }"""
    )
    with pytest.raises(AssertionError) as caught:
        assert_no_serious_violations(page, "login with a planted fault")
    text = str(caught.value)
    assert "button-name" in text and "#a11y-bad-button" in text
    assert "label" in text and "#a11y-bad-input" in text
