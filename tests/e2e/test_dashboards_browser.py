"""Dashboards in real Chromium: progress charts, a session report and its print preview,
a cohort comparison with a p-value."""

from __future__ import annotations

import hashlib
from datetime import UTC, datetime
from typing import Any

import pytest

from tests.backend.recordings import QUICK_TASK, make_task_body
from tests.backend.test_dashboards import add_attempt, add_rig, add_session, add_subject
from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD, LiveServer

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def seeded(live_server: LiveServer) -> dict[str, Any]:
    """A subject with 4 sessions (one task per session recorded for replay) and two groups
    of three subjects for the cohort view."""
    from backend.db.session import create_db_engine, make_session_factory
    from backend.recordings.store import FileRecordingStore
    from backend.services.ingest import ingest_task

    engine = create_db_engine(live_server.database_url)
    out: dict[str, Any] = {}
    with make_session_factory(engine)() as db, db.begin():
        rig = add_rig(db, "e2e-dash-rig")
        main = add_subject(db, "E2E-DASH", "dash-robot")
        for day in range(1, 5):
            phases = [("active-assisted", "left-to-right", "bimanual")]
            if day == 4:
                phases.append(("active-resisted", "left-to-right", "bimanual"))
            ts = add_session(db, main, rig, day, phases)
            add_attempt(db, ts, kind="practice", score=30.0)
            for task in range(3):
                add_attempt(
                    db,
                    ts,
                    task=task,
                    score=50 + 5 * day + task,
                    theta=(2 - 0.2 * day, 3 - 0.3 * day, 4 - 0.1 * day - 0.05 * task),
                    offset_s=60 * (task + 1),
                    events=[{"t_s": 0.0, "kind": "beep", "detail": {"at": "start"}}],
                )
            out["session_id"] = ts.id
        # The report's session is full size (a second phase of 7 tasks, one retried), each
        # scoring the session's mean (71) so the progress figures below stay simple.
        for task in range(7):
            for attempt in (1, 2) if task == 2 else (1,):
                add_attempt(
                    db,
                    ts,
                    phase=1,
                    task=task,
                    attempt=attempt,
                    score=71.0,
                    mode="active-resisted",
                    offset_s=300 + 100 * task + 40 * attempt,
                    events=[
                        {"t_s": 0.0, "kind": "beep", "detail": {"at": "start"}},
                        {"t_s": 20.0, "kind": "beep", "detail": {"at": "end"}},
                    ],
                )
        ts.status = "running"
        # Ingest checks the task against the session's protocol: give it the shape seeded.
        ts.protocol_spec = {
            "name": "test",
            "phases": [
                {"name": f"phase {i}", "tasks": [QUICK_TASK.model_dump(mode="json")] * 7}
                for i in range(2)
            ],
        }
        task_id, body = make_task_body(
            ts.id,
            offset_deg=1.5,
            task_index=3,
            status="aborted",
            fault_reason="e-stop: ui",
            started_at=datetime(2026, 3, 5, 9, 10, tzinfo=UTC).isoformat(),
            events=[
                {"t_s": 0.0, "kind": "beep", "detail": {}},
                {"t_s": 5.0, "kind": "fault", "detail": {"reason": "e-stop"}},
            ],
        )
        ingest_task(
            db,
            rig,
            idempotency_key=task_id,
            declared_sha256=hashlib.sha256(body).hexdigest(),
            content=body,
            now=datetime(2026, 3, 5, 10, 0, tzinfo=UTC),
            recordings=FileRecordingStore(live_server.recordings_dir),
        )
        out["subject_id"] = main.id
        for group, gain in (("dash-robot", 10.0), ("dash-control", 1.0)):
            for i in range(3 if group == "dash-control" else 2):
                s = add_subject(db, f"E2E-{group[5:8].upper()}-{i}", group)
                for day, score in ((1, 50.0), (2, 50.0 + gain * (i + 1))):
                    ts2 = add_session(db, s, rig, day, [("active-assisted", "l", "b")])
                    add_attempt(db, ts2, score=score)
    engine.dispose()
    return out


def sign_in(page: Any, server: LiveServer, path: str) -> None:
    page.goto(server.url + path)
    page.wait_for_url("**/login**")
    page.get_by_test_id("login-email").fill(THERAPIST_EMAIL)
    page.get_by_test_id("login-password").fill(THERAPIST_PASSWORD)
    page.get_by_test_id("login-submit").click()


def _painted(page: Any, test_id: str) -> dict[str, int]:
    return page.evaluate(
        """(id) => {
          const c = document.querySelector(`[data-testid=${id}] canvas`);
          const r = c.getBoundingClientRect();
          const data = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
          let n = 0; for (let i = 3; i < data.length; i += 4) if (data[i] > 0) n++;
          return {w: c.width, h: c.height, css_h: Math.round(r.height), n};
        }""",
        test_id,
    )


def _drag_across(page: Any, chart: Any, start: float, end: float) -> None:
    box = chart.locator(".u-over").bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + box["width"] * start, y)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * end, y, steps=8)
    page.mouse.up()


def test_subject_page_from_the_list(
    page: Any, live_server: LiveServer, seeded: dict[str, Any], tmp_path: Any
) -> None:
    """The list's code opens the subject page: details, Start a session, every session
    linking to its report, progress charts (≥ 300 px, score on 0–100, drag-to-zoom and
    Reset zoom), plain headings, assessments; nothing wider than a 1280 px window."""
    subject_id = seeded["subject_id"]
    sign_in(page, live_server, "/subjects")
    page.get_by_test_id("subject-search").fill("E2E-DASH")
    row = page.get_by_test_id("subject-row").filter(has_text="E2E-DASH")
    row.get_by_test_id("subject-link").click()
    page.wait_for_url(f"**/subjects/{subject_id}")
    assert page.get_by_test_id("subject-heading").inner_text() == "E2E-DASH"
    assert "dash-robot" in page.get_by_test_id("subject-details").inner_text()
    start = page.get_by_test_id("start-session")
    assert start.get_attribute("href") == f"/console?subject={subject_id}"
    assert page.get_by_test_id("edit-subject").get_attribute("href") == (
        f"/subjects/{subject_id}/edit"
    )
    page.get_by_test_id("subject-exports").get_by_role("button").first.wait_for()

    # uPlot draws on canvases; each trend chart has one, with a real size and painted pixels.
    page.wait_for_function(
        "() => document.querySelectorAll('[data-testid^=trend-chart-] canvas').length >= 7"
    )
    painted = _painted(page, "trend-chart-score")
    assert painted["w"] > 200 and painted["css_h"] >= 300 and painted["n"] > 500
    heights = page.evaluate(
        "[...document.querySelectorAll('[data-testid^=trend-chart-] canvas')]"
        ".map(c => c.getBoundingClientRect().height)"
    )
    assert min(heights) >= 300, heights
    # Four sessions: score means 56, 61, 66, 71 → I = 15/56 = +26.8 %
    assert page.get_by_test_id("improvement-score").inner_text() == "+26.8"
    text = page.locator("main").inner_text()
    assert "[KIM]" not in text and "[LI]" not in text
    assert "Trend across sessions" in text and "First vs last task of a phase" in text
    assert "Mean band error (θ̄)" in text

    sessions = page.get_by_test_id("session-row")
    sessions.nth(3).wait_for()
    assert sessions.count() == 4
    hrefs = [
        sessions.nth(i).get_by_test_id("session-report-link").get_attribute("href")
        for i in range(4)
    ]
    assert all(h.startswith("/sessions/") and h.endswith("/report") for h in hrefs)
    assert f"/sessions/{seeded['session_id']}/report" in hrefs

    # Nothing wider than the window at 1280 px, assessment form open or not.
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280
    page.get_by_test_id("assessment-new").click()
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280
    (tmp_path / "subject-1280.png").write_bytes(page.screenshot(full_page=True))

    # Drag across the score chart to zoom in; Reset zoom shows every session again.
    chart = page.get_by_test_id("trend-chart-score")
    chart.scroll_into_view_if_needed()
    reset = chart.get_by_test_id("chart-reset-zoom")
    assert reset.is_disabled()
    pixels = "() => document.querySelector('[data-testid=trend-chart-score] canvas').toDataURL()"
    before = page.evaluate(pixels)
    _drag_across(page, chart, 0.1, 0.55)
    page.wait_for_function(
        "() => document.querySelector('[data-testid=trend-chart-score]').dataset.zoomed === 'true'"
    )
    assert reset.is_enabled()
    assert page.evaluate(pixels) != before  # redrawn on the dragged sessions
    reset.click()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=trend-chart-score]').dataset.zoomed === 'false'"
    )
    assert reset.is_disabled()
    assert page.evaluate(pixels) == before  # every session again, as first drawn

    # The per-phase rows sit behind their means.
    assert page.get_by_test_id("phase-summary-table").locator("tbody tr").count() >= 1
    page.get_by_test_id("phase-details").locator("summary").click()
    assert page.get_by_test_id("phase-table").locator("tbody tr").count() >= 4
    assert page.get_by_test_id("task-series-chart").locator("canvas").count() == 1

    # The assessor is the signed-in therapist; Fugl-Meyer is scored item by item, whole
    # points, and a partial form says so (tests/e2e/test_assessments_browser.py: all of it).
    assert page.get_by_test_id("assessment-assessor").input_value() == "Test Therapist"
    page.get_by_test_id("fma-c_mass_flexion-2").check()
    assert page.get_by_test_id("fma-subtotal-C").inner_text() == "C 2/14 — 6 items not scored"
    page.get_by_test_id("assessment-save").click()
    page.get_by_test_id("assessment-list").wait_for()
    listed = page.get_by_test_id("assessment-list").inner_text()
    assert "A–D 2/66 — 32 items not scored" in listed and "2.0" not in listed
    assert "Test Therapist" in listed

    # A session row opens its report.
    page.get_by_test_id("session-row").first.get_by_test_id("session-report-link").click()
    page.wait_for_url("**/sessions/*/report")
    page.get_by_test_id("session-report").wait_for()


def test_subject_page_uses_a_wide_window_and_the_old_address_redirects(
    browser: Any, live_server: LiveServer, seeded: dict[str, Any], tmp_path: Any
) -> None:
    context = browser.new_context(viewport={"width": 1920, "height": 1080})
    page = context.new_page()
    page.set_default_timeout(10_000)
    try:
        subject_id = seeded["subject_id"]
        sign_in(page, live_server, f"/subjects/{subject_id}/progress")
        page.wait_for_url(f"**/subjects/{subject_id}")
        page.wait_for_function(
            "() => document.querySelectorAll('[data-testid^=trend-chart-] canvas').length >= 7"
        )
        assert page.evaluate("document.documentElement.scrollWidth") <= 1920
        grid = page.get_by_test_id("trend-charts").bounding_box()
        assert grid["width"] > 1600, grid  # not the 1280 px column of the other pages
        tops = page.evaluate(
            "[...document.querySelectorAll('[data-testid^=trend-chart-]')]"
            ".map(c => Math.round(c.getBoundingClientRect().top))"
        )
        assert tops.count(tops[0]) >= 3, tops  # three or more charts side by side
        (tmp_path / "subject-1920.png").write_bytes(page.screenshot(full_page=True))
    finally:
        context.close()


def test_session_report_and_print_preview(
    page: Any, live_server: LiveServer, seeded: dict[str, Any], tmp_path: Any
) -> None:
    sign_in(page, live_server, f"/sessions/{seeded['session_id']}/report")
    page.get_by_test_id("session-report").wait_for()
    assert page.get_by_test_id("attempt-row").count() == 13
    # The recorded (aborted) task is the only one with samples: replay it.
    page.get_by_test_id("attempt-row").filter(has_text="aborted").get_by_test_id(
        "replay-button"
    ).click()
    page.get_by_test_id("trajectory-chart").locator("canvas").wait_for()
    page.wait_for_function(
        "() => /Overview: \\d+ points/.test(document.querySelector('[data-testid=samples-note]')"
        ".textContent)"
    )
    timeline = page.get_by_test_id("timeline").inner_text()
    assert "e-stop: ui" in timeline and "beep" in timeline

    page.emulate_media(media="print")
    assert page.get_by_test_id("print-report").is_hidden()
    assert page.locator(".shell__header").is_hidden()
    screenshot = page.screenshot(full_page=True)
    (tmp_path / "report-print.png").write_bytes(screenshot)
    assert len(screenshot) > 10_000
    pdf = page.pdf(format="A4", print_background=False)
    (tmp_path / "report.pdf").write_bytes(pdf)
    assert pdf.startswith(b"%PDF")
    pages = pdf.count(b"/Type /Page") - pdf.count(b"/Type /Pages")
    assert 1 <= pages <= 3, f"report printed on {pages} pages"


def test_cohort_comparison_shows_p_value(
    page: Any, live_server: LiveServer, seeded: dict[str, Any], tmp_path: Any
) -> None:
    sign_in(page, live_server, "/cohorts")
    page.get_by_test_id("cohort-form").wait_for()
    page.get_by_test_id("group-a-label").select_option("dash-robot")
    page.get_by_test_id("group-b-label").select_option("dash-control")
    page.get_by_test_id("cohort-compare").click()
    page.get_by_test_id("cohort-result").wait_for()
    # robot: E2E-DASH (I = 26.8 %) and gains 20 %, 40 %; control: 2, 4, 6 % → complete
    # separation, 3 vs 3 → exact p = 0.1
    assert page.get_by_test_id("ranksum-p").inner_text() == "0.1000"
    assert page.get_by_test_id("cohort-headline-p").inner_text() == "0.1000"
    assert page.get_by_test_id("distribution-chart").locator("canvas").count() == 1
    assert _painted(page, "distribution-chart")["css_h"] >= 300
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280
    (tmp_path / "cohort.png").write_bytes(page.screenshot(full_page=True))

    # Each subject row opens that subject's page.
    link = page.get_by_test_id("cohort-subject-link").filter(has_text="E2E-DASH")
    assert link.get_attribute("href") == f"/subjects/{seeded['subject_id']}"

    # The explicit list is picked by subject code; an unknown code is named.
    page.get_by_test_id("group-a-by").select_option("codes")
    page.get_by_test_id("group-a-code-input").fill("e2e-dash XYZ-404")
    page.get_by_test_id("group-a-code-add").click()
    error = page.get_by_test_id("group-a-codes-error")
    error.wait_for()
    assert error.inner_text() == "Unknown subject code XYZ-404"
    assert page.get_by_test_id("group-a-chip").all_inner_texts()[0].startswith("E2E-DASH")
    page.get_by_test_id("group-b-by").select_option("codes")
    page.get_by_test_id("group-b-code-input").fill("E2E-CON-0")
    page.get_by_test_id("group-b-code-input").press("Enter")
    page.get_by_test_id("group-b-chip").wait_for()
    assert "ids" not in page.url and "a_codes=E2E-DASH" in page.url
    # A group of one: no p-value, an explanation instead.
    page.get_by_test_id("cohort-compare").click()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=ranksum-p]')?.textContent === '—'"
    )
    assert "at least 2" in page.get_by_test_id("ranksum-row").inner_text()
