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


def test_subject_progress_draws_charts(
    page: Any, live_server: LiveServer, seeded: dict[str, Any], tmp_path: Any
) -> None:
    sign_in(page, live_server, f"/subjects/{seeded['subject_id']}/progress")
    page.get_by_test_id("trend-charts").wait_for()
    # uPlot draws on canvases; each trend chart has one, with a real size and painted pixels.
    page.wait_for_function(
        "() => document.querySelectorAll('[data-testid^=trend-chart-] canvas').length >= 7"
    )
    painted = page.evaluate(
        """() => {
          const c = document.querySelector('[data-testid=trend-chart-score] canvas');
          const data = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
          let n = 0; for (let i = 3; i < data.length; i += 4) if (data[i] > 0) n++;
          return {w: c.width, h: c.height, n};
        }"""
    )
    assert painted["w"] > 200 and painted["h"] > 100 and painted["n"] > 500
    # Four sessions: score means 56, 61, 66, 71 → I = 15/56 = +26.8 %
    assert page.get_by_test_id("improvement-score").inner_text() == "+26.8"
    (tmp_path / "progress.png").write_bytes(page.screenshot(full_page=True))
    assert page.get_by_test_id("task-series-chart").locator("canvas").count() == 1
    assert page.get_by_test_id("phase-table").locator("tbody tr").count() >= 4
    # A bad assessment gets a clear message; a good one shows up.
    page.get_by_test_id("assessment-new").click()
    page.get_by_test_id("assessment-assessor").fill("Dr. E2E")
    page.get_by_test_id("assessment-fma").fill("70")
    page.get_by_test_id("assessment-save").click()
    assert "0 to 66" in page.get_by_test_id("assessment-error-fma_total").inner_text()
    page.get_by_test_id("assessment-fma").fill("33")
    page.get_by_test_id("assessment-save").click()
    page.get_by_test_id("assessment-list").wait_for()
    assert "33" in page.get_by_test_id("assessment-list").inner_text()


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
    assert 1 <= pages <= 2, f"report printed on {pages} pages"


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
    assert page.get_by_test_id("distribution-chart").locator("canvas").count() == 1
    (tmp_path / "cohort.png").write_bytes(page.screenshot(full_page=True))
    # A group of one: no p-value, an explanation instead.
    page.get_by_test_id("group-b").locator("select").first.select_option("ids")
    page.get_by_test_id("group-b-ids").fill(str(seeded["subject_id"] + 1))
    page.get_by_test_id("group-a").locator("select").first.select_option("ids")
    page.get_by_test_id("group-a-ids").fill(str(seeded["subject_id"]))
    page.get_by_test_id("cohort-compare").click()
    page.wait_for_function(
        "() => document.querySelector('[data-testid=ranksum-p]')?.textContent === '—'"
    )
    assert "at least 2" in page.get_by_test_id("ranksum-row").inner_text()
