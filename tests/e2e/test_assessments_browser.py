"""A therapist records a complete Fugl-Meyer UE assessment item by item in real Chromium,
sees the item-group totals and the pre/post comparison per group, edits it and sees the
earlier version kept (issue 16 item 4)."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import date
from pathlib import Path
from typing import Any

import pytest

from tests.backend.test_dashboards import add_subject
from tests.e2e.axe import assert_no_serious_violations
from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD, LiveServer, shots_dir
from training.assessments import FMA_MOTOR_SECTIONS

pytestmark = pytest.mark.browser

SHOTS: Path = shots_dir("shots-assess")

#: What the therapist scores: everything at its maximum except these (A 34, C 12, D 5).
LOWER = {
    "a_normal_reflex_activity": 0,
    "a_out_shoulder_flexion_90_180": 2,
    "c_grasp_c_pincer": 1,
    "c_grasp_e_spherical": 1,
    "d_time": 1,
}


@pytest.fixture(scope="module")
def subject(live_server: LiveServer) -> dict[str, Any]:
    """A subject with a partial pre assessment (A and B only, on 2026-01-05)."""
    from backend.db.models import User
    from backend.db.session import create_db_engine, make_session_factory
    from backend.schemas.assessments import AssessmentCreate
    from backend.services.assessments import create_assessment

    engine = create_db_engine(live_server.database_url)
    with make_session_factory(engine)() as db, db.begin():
        s = add_subject(db, "E2E-FMA", "robot")
        therapist = db.query(User).filter(User.email == THERAPIST_EMAIL).one()
        items = {i.key: 1 for sec in FMA_MOTOR_SECTIONS[:2] for i in sec.items}
        items.update(a_reflex_flexors=2, a_reflex_extensors=0)
        create_assessment(
            db,
            s.id,
            AssessmentCreate(
                assessed_on=date(2026, 1, 5),
                timepoint="pre",
                assessor="Dr. Pre",
                fma_items=items,
            ),
            therapist.id,
            apply_rom=False,
        )
        out = {"id": s.id}
    engine.dispose()
    return out


def _shot(page: Any, name: str) -> None:
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / name), full_page=True)


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    # bypass_csp: axe-core is injected as a script tag, which the app's CSP refuses.
    context = browser.new_context(viewport={"width": 1280, "height": 900}, bypass_csp=True)
    page = context.new_page()
    page.set_default_timeout(10_000)
    yield page
    context.close()


def test_therapist_records_a_complete_fugl_meyer_and_sees_group_totals(
    page: Any, live_server: LiveServer, subject: dict[str, Any]
) -> None:
    page.goto(f"{live_server.url}/subjects/{subject['id']}")
    page.wait_for_url("**/login**")
    page.get_by_test_id("login-email").fill(THERAPIST_EMAIL)
    page.get_by_test_id("login-password").fill(THERAPIST_PASSWORD)
    page.get_by_test_id("login-submit").click()
    page.wait_for_url(f"**/subjects/{subject['id']}")
    listed = page.get_by_test_id("assessment-list")
    assert "A–D 23/66 — 10 items not scored" in listed.inner_text()  # the partial pre

    page.get_by_test_id("assessment-new").click()
    page.get_by_test_id("assessment-timepoint").fill("post")
    form = page.get_by_test_id("fma-form")
    assert page.get_by_test_id("fma-subtotal-total").inner_text() == (
        "A–D 0/66 — 33 items not scored"
    )
    for section in FMA_MOTOR_SECTIONS:
        for item in section.items:
            score = LOWER.get(item.key, item.max_points)
            # By the item's name, as the therapist reads the form.
            group = form.get_by_role("group", name=item.name, exact=True)
            radio = page.get_by_test_id(f"fma-{item.key}-{score}")
            if group.count() == 1:
                group.get_by_role("radio", name=str(score), exact=True).check()
            else:  # a name used twice (e.g. two "Shoulder abduction" rows): by its key
                radio.check()
            assert radio.is_checked()
        if section.key == "A":
            assert page.get_by_test_id("fma-subtotal-A").inner_text() == "A 34/36"
    assert page.get_by_test_id("fma-subtotal-B").inner_text() == "B 10/10"
    assert page.get_by_test_id("fma-subtotal-C").inner_text() == "C 12/14"
    assert page.get_by_test_id("fma-subtotal-D").inner_text() == "D 5/6"
    assert page.get_by_test_id("fma-subtotal-total").inner_text() == "A–D 61/66"
    # Ashworth per group and side; 1+ is a grade of its own.
    page.get_by_role("combobox", name="elbow flexors, left").select_option("1+")
    page.get_by_role("combobox", name="wrist flexors, left").select_option("2")
    # The keyboard reaches the items: arrows move within an item's choices.
    first = page.get_by_test_id("fma-b_circumduction-2")
    first.focus()
    page.keyboard.press("ArrowLeft")
    assert page.get_by_test_id("fma-b_circumduction-1").is_checked()
    assert page.get_by_test_id("fma-subtotal-B").inner_text() == "B 9/10"
    page.keyboard.press("ArrowRight")
    assert page.get_by_test_id("fma-subtotal-B").inner_text() == "B 10/10"
    assert_no_serious_violations(page, "assessment form, filled in")
    _shot(page, "01-form-filled.png")
    form.screenshot(path=str(SHOTS / "01b-fugl-meyer-items.png"))
    page.get_by_test_id("ashworth-table").screenshot(path=str(SHOTS / "01c-ashworth.png"))

    page.get_by_test_id("assessment-save").click()
    rows = page.get_by_test_id("assessment-row")
    rows.nth(1).wait_for()  # the list reloads after the save
    assert rows.count() == 2
    post = rows.nth(1)
    assert post.get_by_test_id("assessment-fma-total").inner_text() == "A–D 61/66"
    sections = post.get_by_test_id("assessment-fma-sections").inner_text()
    for text in ("A 34/36", "B 10/10", "C 12/14", "D 5/6"):
        assert text in sections
    assert "not scored" not in sections and ".0" not in sections

    comparison = page.get_by_test_id("comparison-table")
    cells = lambda key: [  # noqa: E731
        c.inner_text() for c in page.get_by_test_id(f"comparison-{key}").locator("td").all()
    ]
    assert cells("fma_total")[:3] == ["23", "61", "+38"]
    assert cells("fma:A")[:3] == ["18", "34", "+16"]
    assert cells("fma:B")[:3] == ["5", "10", "+5"]
    assert cells("fma:C")[:2] == ["—", "12"]
    assert (
        "partial: 10 items not scored before"
        in page.get_by_test_id("comparison-fma_total").inner_text()
    )
    assert cells("ashworth:elbow flexors:left")[1] == "1.5"
    assert ".0" not in "".join(cells("fma_total") + cells("fma:A"))
    comparison.scroll_into_view_if_needed()
    _shot(page, "02-saved-with-comparison.png")

    # Edit: lower one item; the list shows version 2 and the versions view keeps version 1.
    post.get_by_test_id("assessment-edit").click()
    page.get_by_test_id("fma-d_tremor-1").check()
    assert page.get_by_test_id("fma-subtotal-total").inner_text() == "A–D 60/66"
    page.get_by_test_id("assessment-save").click()
    post = page.get_by_test_id("assessment-row").nth(1)
    post.get_by_text("(version 2)").wait_for()
    assert post.get_by_test_id("assessment-fma-total").inner_text() == "A–D 60/66"
    assert "(version 2)" in post.inner_text()
    post.get_by_test_id("assessment-history-open").click()
    versions = page.get_by_test_id("assessment-version-row")
    versions.nth(1).wait_for()
    assert "A–D 60/66" in versions.nth(0).inner_text()
    assert "A–D 61/66" in versions.nth(1).inner_text()
    assert THERAPIST_EMAIL in versions.nth(1).inner_text()
    assert_no_serious_violations(page, "assessment versions")
    page.get_by_test_id("assessment-history").scroll_into_view_if_needed()
    _shot(page, "03-versions.png")
