"""The session report as a clinic files it, in real Chromium (issue 13 items 4 and 8).

Printed (Chromium's own PDF of the print media) the report names the subject with
details, the session date, the therapist, the protocol and when it was printed;
every recorded task's trajectory is drawn from its first to its last sample; the
table text is at least 10 pt; the events read as sentences with times. And the ZIP
button in the page saves an archive that unzips and re-scores, task by task, to the
stored scores.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import re
import uuid
import zipfile
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest

from tests.backend.recordings import QUICK_TASK, make_task_body
from tests.e2e.conftest import THERAPIST_EMAIL, THERAPIST_PASSWORD, LiveServer, shots_dir
from training import cli as training_cli

pytestmark = pytest.mark.browser

SHOTS = shots_dir("shots-report")
START = datetime(2026, 6, 1, 9, 0, 0, tzinfo=UTC)
CODE = "E2E-RPT-1"
PROTOCOL = "clinic-assisted-3"
#: (kind, task_index, attempt, offset °, samples or None for the full 20 s, fault reason)
ATTEMPTS: list[tuple[str, int, int, float, int | None, str | None]] = [
    ("practice", 0, 1, 0.8, None, None),
    ("task", 0, 1, 0.5, None, None),
    ("task", 1, 1, 0.7, 8000, "paused by therapist"),
    ("task", 1, 2, 1.0, None, None),
    ("task", 2, 1, 0.9, 3000, "fault: velocity limit exceeded"),
    ("task", 2, 2, 3.5, None, None),
]
SENTENCES = [
    "Session started",
    "Practice 1 started",
    "Task 1 started",
    "Task 2 started",
    "Paused by the therapist — Task 2 stopped",
    "Resumed — Task 2 (attempt 2) started",
    "Fault: velocity limit exceeded — Task 3 stopped",
    "Resumed — Task 3 (attempt 2) started",
    "Session completed",
]


@pytest.fixture(scope="module")
def seeded(live_server: LiveServer) -> dict[str, Any]:
    """One completed session scheduled by the e2e therapist: a practice run, three tasks,
    one paused and one faulted mid-task and each run again; every attempt recorded."""
    from sqlalchemy import select

    from backend.db.models import Rig, SessionPhase, Subject, TrainingSession, User
    from backend.db.session import create_db_engine, make_session_factory
    from backend.recordings.store import FileRecordingStore
    from backend.services.ingest import ingest_task

    engine = create_db_engine(live_server.database_url)
    store = FileRecordingStore(live_server.recordings_dir)
    with make_session_factory(engine)() as db, db.begin():
        therapist = db.scalars(select(User).where(User.email == THERAPIST_EMAIL)).one()
        rig = Rig(name=f"e2e-report-{uuid.uuid4().hex[:6]}", token_hash=uuid.uuid4().hex * 2)
        subject = Subject(
            code=CODE,
            year_of_birth=1958,
            sex="female",
            impaired_side="left",
            dominant_hand="right",
            diagnosis="ischaemic stroke",
            rom_left_min_deg=-10,
            rom_left_max_deg=90,
            rom_right_min_deg=-5,
            rom_right_max_deg=100,
        )
        db.add_all([rig, subject])
        db.flush()
        ts = TrainingSession(
            id=str(uuid.uuid4()),
            subject_id=subject.id,
            rig_id=rig.id,
            protocol_name=PROTOCOL,
            protocol_spec={
                "name": PROTOCOL,
                "phases": [{"name": "Assisted", "tasks": [QUICK_TASK.model_dump(mode="json")] * 3}],
            },
            position_limits={},
            status="running",
            created_by_id=therapist.id,
            created_at=START - timedelta(minutes=5),
            started_at=START,
        )
        db.add(ts)
        db.flush()
        db.add(
            SessionPhase(
                session_id=ts.id,
                phase_index=0,
                name="Assisted",
                mode="active-assisted",
                direction="left-to-right",
                pattern="bimanual",
                task_count=3,
            )
        )
        db.flush()
        at = START + timedelta(seconds=10)
        for kind, task_index, attempt, offset, n, reason in ATTEMPTS:
            events: list[dict[str, Any]] = [{"t_s": 0.0, "kind": "task_start", "detail": {}}]
            if reason:
                events.append(
                    {"t_s": (n or 20000) / 1000, "kind": "task_abort", "detail": {"reason": reason}}
                )
            task_id, body = make_task_body(
                ts.id,
                offset_deg=offset,
                kind=kind,
                task_index=task_index,
                attempt=attempt,
                n_samples=n,
                status="aborted" if reason else "completed",
                fault_reason=reason,
                started_at=at.isoformat(),
                events=events,
                seed=task_index * 10 + attempt,
            )
            ingest_task(
                db,
                rig,
                idempotency_key=task_id,
                declared_sha256=hashlib.sha256(body).hexdigest(),
                content=body,
                now=at + timedelta(seconds=25),
                recordings=store,
            )
            at += timedelta(seconds=30)  # 20 s tasks, 10 s rests: nothing overlaps
        ts.status = "completed"
        ts.ended_at = at
        out = {"session_id": ts.id, "subject_id": subject.id}
    engine.dispose()
    return out


def sign_in(page: Any, server: LiveServer, path: str) -> None:
    page.goto(server.url + path)
    page.wait_for_url("**/login**")
    page.get_by_test_id("login-email").fill(THERAPIST_EMAIL)
    page.get_by_test_id("login-password").fill(THERAPIST_PASSWORD)
    page.get_by_test_id("login-submit").click()


def open_report(page: Any, server: LiveServer, session_id: str) -> None:
    sign_in(page, server, f"/sessions/{session_id}/report")
    page.get_by_test_id("session-report").wait_for()
    # Every recorded attempt's print trajectory, and the subject's details, have loaded.
    page.wait_for_function(
        "n => document.querySelectorAll('[data-testid=print-trajectory]').length === n",
        arg=len(ATTEMPTS),
    )
    page.wait_for_function(
        "() => /born 1958/.test(document.querySelector('[data-testid=report-subject]').textContent)"
    )


def _pdf_text(pdf: bytes) -> str:
    from pypdf import PdfReader

    reader = PdfReader(io.BytesIO(pdf))
    return re.sub(r"\s+", " ", " ".join(p.extract_text() or "" for p in reader.pages))


def test_printed_report_is_a_document_to_file(
    page: Any, live_server: LiveServer, seeded: dict[str, Any], tmp_path: Path
) -> None:
    open_report(page, live_server, seeded["session_id"])
    # The screen has the way on: subject page, console, exports, per-task samples.
    assert page.get_by_test_id("report-subject-link").get_attribute("href") == (
        f"/subjects/{seeded['subject_id']}"
    )
    assert page.get_by_test_id("report-console-link").get_attribute("href") == (
        f"/console?subject={seeded['subject_id']}"
    )
    assert page.get_by_test_id("samples-csv").count() == len(ATTEMPTS)
    assert page.evaluate("document.documentElement.scrollWidth") <= 1280  # no sideways scroll
    SHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOTS / "report-screen-1280.png"), full_page=True)

    page.emulate_media(media="print")
    # The paper's width: A4 less the 12 mm margins is 186 mm ≈ 703 CSS px.
    page.set_viewport_size({"width": 703, "height": 1000})
    assert page.get_by_test_id("print-report").is_hidden()
    assert page.get_by_test_id("export-buttons").is_hidden()
    assert page.get_by_test_id("print-trajectories").is_visible()
    # Table text at least 10 pt (10 pt = 13.33 CSS px), body cells and headers alike.
    sizes = page.eval_on_selector_all(
        "[data-testid=attempt-table] td, [data-testid=attempt-table] th",
        "cells => cells.filter(c => c.offsetParent !== null)"
        ".map(c => parseFloat(getComputedStyle(c).fontSize))",
    )
    assert sizes and min(sizes) >= 13.3, sizes
    # Each chart: x ticks up to the task's length, the traces drawn to the plot's right
    # edge, and the figure inside the printable width.
    charts = page.eval_on_selector_all(
        "[data-testid=print-trajectory]",
        """figs => figs.map(f => {
            const svg = f.querySelector('svg');
            const ticks = [...f.querySelectorAll('[data-testid=print-x-tick]')]
                .map(t => Number(t.textContent));
            const frame = svg.querySelector('rect').getBBox();
            const paths = [...svg.querySelectorAll('path')].map(p => p.getBBox());
            return {
                duration: Number(f.dataset.duration), tEnd: Number(f.dataset.tEnd),
                lastTick: ticks[ticks.length - 1], firstTick: ticks[0],
                frameRight: frame.x + frame.width, frameLeft: frame.x,
                pathRight: Math.max(...paths.map(b => b.x + b.width)),
                pathLeft: Math.min(...paths.map(b => b.x)),
                width: svg.getBoundingClientRect().width,
            };
        })""",
    )
    assert len(charts) == len(ATTEMPTS)
    for c in charts:
        assert c["firstTick"] == 0 and c["lastTick"] >= c["duration"] - 1e-6, c
        assert c["tEnd"] >= c["duration"] - 1e-6, c  # the data's last timestamp is drawn
        assert abs(c["pathLeft"] - c["frameLeft"]) < 1.0, c
        assert c["pathRight"] >= c["frameRight"] - 1.0, c  # ends at the plot's right edge
        assert 300 < c["width"] <= 703, c
    # Nothing wider than the paper (a cut-off chart or table would be).
    assert page.evaluate("document.documentElement.scrollWidth") <= 703
    printed = page.get_by_test_id("report-printed").inner_text()
    page.screenshot(path=str(SHOTS / "report-print-media.png"), full_page=True)

    pdf = page.pdf(format="A4", print_background=False)
    (SHOTS / "report.pdf").write_bytes(pdf)
    (tmp_path / "report.pdf").write_bytes(pdf)
    text = _pdf_text(pdf)
    report = page.evaluate(
        f"fetch('/api/v1/sessions/{seeded['session_id']}/report').then(r => r.json())"
    )
    session_date = page.evaluate(
        "iso => new Date(iso).toLocaleString(undefined, {dateStyle: 'medium', timeStyle: 'short'})",
        report["session"]["started_at"],
    )
    assert f"Session report — {CODE}, {session_date}" in text
    for fact in (
        CODE,
        "born 1958",
        "impaired side: left",
        "diagnosis: ischaemic stroke",
        f"Session date {session_date}",
        "Therapist Test Therapist",
        f"Protocol {PROTOCOL}",
        f"Printed {printed}",
    ):
        assert fact in text, (fact, text[:1500])
    # The print date is the day it was printed, not the session's.
    printed_ms = page.evaluate("s => Date.parse(s)", printed.replace(" at ", " "))
    now_ms = page.evaluate("Date.now()")
    assert printed_ms and abs(now_ms - printed_ms) < 2 * 86_400_000, printed
    for sentence in SENTENCES:
        assert sentence in text, (sentence, text)
    # Each sentence with its time: the clock time the screen shows for it.
    first_item = page.get_by_test_id("timeline-item").first.inner_text()
    assert re.match(r"\d{1,2}:\d{2}:\d{2}", first_item) and first_item.split(" (")[0] in text
    # Every attempt's chart caption, from the data drawn: first to last sample, full length.
    captions = re.findall(
        r"trajectory from (\d+\.\d) s to (\d+\.\d) s \(task length (\d+\.\d) s\)", text
    )
    assert len(captions) == len(ATTEMPTS), captions
    durations = sorted(round(t["duration_s"], 1) for p in report["phases"] for t in p["attempts"])
    assert sorted(float(c[2]) for c in captions) == durations
    for start, end, length in captions:
        assert float(start) == 0.0 and float(end) >= float(length) - 0.05
    assert "[LI]" not in text and "[KIM]" not in text


def test_zip_button_downloads_an_archive_that_rescores_to_the_stored_scores(
    page: Any, live_server: LiveServer, seeded: dict[str, Any], tmp_path: Path
) -> None:
    open_report(page, live_server, seeded["session_id"])
    with page.expect_download(timeout=60_000) as info:
        page.get_by_test_id("export-zip").click()
    download = info.value
    assert download.suggested_filename == f"session-{seeded['session_id']}.zip"
    path = tmp_path / download.suggested_filename
    download.save_as(str(path))
    page.wait_for_function(
        "() => /saved session-.*\\.zip/.test(document.querySelector('[data-testid=export-status]')"
        ".textContent)"
    )
    archive = zipfile.ZipFile(path)
    assert archive.testzip() is None
    names = archive.namelist()
    assert {"data-dictionary.md", "session.json", "metrics.csv"} <= set(names)
    assert json.loads(archive.read("session.json"))["protocol_name"] == PROTOCOL
    rows = list(csv.DictReader(io.StringIO(archive.read("metrics.csv").decode())))
    assert len(rows) == len(ATTEMPTS)
    scored = 0
    for row in rows:
        (name,) = [n for n in names if n.startswith("tasks/") and row["task_id"][:8] in n]
        sample_csv = tmp_path / "task.csv"
        sample_csv.write_bytes(archive.read(name))
        out = io.StringIO()
        assert training_cli.main(["metrics", str(sample_csv)], out=out) == 0
        rescored = json.loads(out.getvalue())
        stored = page.evaluate(f"fetch('/api/v1/tasks/{row['task_id']}').then(r => r.json())")[
            "metrics"
        ]
        if row["score"] == "":
            assert stored["score"] is None
            continue
        scored += 1
        assert rescored["score"] == pytest.approx(float(row["score"]), abs=1e-6), name
        for key in ("score", "theta_bar_deg", "theta_sd_deg", "omega_sd_dps", "rom_deg"):
            assert rescored[key] == pytest.approx(stored[key], rel=1e-6, abs=1e-6), (name, key)
    assert scored >= 4  # the practice run and the three completed tasks at least

    # The metrics CSV button saves the same table.
    with page.expect_download() as info:
        page.get_by_test_id("export-csv").click()
    metrics_path = tmp_path / info.value.suggested_filename
    info.value.save_as(str(metrics_path))
    assert info.value.suggested_filename == f"session-{seeded['session_id']}-metrics.csv"
    table = list(csv.DictReader(io.StringIO(metrics_path.read_text())))
    assert [r["task_id"] for r in table] == [r["task_id"] for r in rows]
    assert [r["score"] for r in table] == [r["score"] for r in rows]
