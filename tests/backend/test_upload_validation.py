"""Uploads that do not fit their session are refused whole, with a 422 naming the field
(issue 12 item 6): a finished session, a phase or task the protocol lacks, the same
attempt under a new id, a start outside the session's lifetime, too many samples."""

# ruff: noqa: F811  (pytest fixtures imported from test_sessions_ingest, used as arguments)
from __future__ import annotations

import tracemalloc
from datetime import UTC, datetime, timedelta
from typing import Any

import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import TaskAttempt
from tests.backend.recordings import QUICK_TASK, claim_rows, make_task_body
from tests.backend.test_sessions_ingest import (  # noqa: F401  (fixtures)
    rig,
    rig_headers,
    scheduled,
    upload,
)
from tests.conftest import FakeClock


def _refused(response: Any, field: str) -> str:
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["code"] == "validation_error"
    assert field in error["fields"], error
    return str(error["fields"][field])


def _count(db_session: Session) -> int:
    return int(db_session.scalar(select(func.count()).select_from(TaskAttempt)) or 0)


def _at(seconds: float) -> str:
    """started_at ``seconds`` after the FakeClock's start (when the session was created)."""
    return (datetime(2026, 6, 1, 9, 0, tzinfo=UTC) + timedelta(seconds=seconds)).isoformat()


def test_finished_session_takes_late_uploads_of_its_tasks_but_no_new_ones(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    clock: FakeClock,
    db_session: Session,
) -> None:
    status_url = f"/api/v1/rig/sessions/{scheduled['id']}/status"
    assert client.post(status_url, json={"status": "running"}, headers=rig_headers).is_success
    clock.advance(600)
    assert client.post(status_url, json={"status": "completed"}, headers=rig_headers).is_success
    clock.advance(1200)  # 09:30; the session ended at 09:10
    # The gateway reports the end before its outbox drains: a task run before it is kept.
    task_id, body = make_task_body(scheduled["id"], started_at=_at(30))
    assert upload(client, rig_headers, task_id, body).status_code == 200
    # A task started after the end (09:20, beyond the 5 min skew) is not this session's.
    late_id, late = make_task_body(scheduled["id"], task_index=1, started_at=_at(1200))
    message = _refused(upload(client, rig_headers, late_id, late), "metadata.session_id")
    assert "completed" in message
    assert _count(db_session) == 1


@pytest.mark.parametrize(
    ("meta", "field"),
    [
        ({"phase_index": 1}, "metadata.phase_index"),  # quick-demo has one phase
        ({"task_index": 2}, "metadata.task_index"),  # … of two tasks
        ({"kind": "practice", "task_index": 1}, "metadata.kind"),  # practice is task 0
        ({"attempt": 2**31}, "metadata.attempt"),  # beyond any database integer
    ],
)
def test_indices_outside_the_protocol_are_refused(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
    meta: dict[str, Any],
    field: str,
) -> None:
    task_id, body = make_task_body(scheduled["id"], **meta)
    _refused(upload(client, rig_headers, task_id, body), field)
    assert _count(db_session) == 0


def test_same_attempt_under_a_new_id_is_refused(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
) -> None:
    first_id, first = make_task_body(scheduled["id"])
    assert upload(client, rig_headers, first_id, first).status_code == 200
    again_id, again = make_task_body(scheduled["id"])  # same content, a fresh UUID
    assert again_id != first_id
    assert first_id in _refused(upload(client, rig_headers, again_id, again), "metadata.task_id")
    # A retry of the same task is a new attempt, and is welcome.
    retry_id, retry = make_task_body(scheduled["id"], attempt=2, started_at=_at(60))
    assert upload(client, rig_headers, retry_id, retry).status_code == 200
    assert _count(db_session) == 2


@pytest.mark.parametrize(
    "started_at",
    [
        "9999-12-31T23:59:59+00:00",  # the reproduction: /report answered 500 for ever
        "0001-01-01T00:00:00+00:00",
        "2026-06-01T09:10:00+00:00",  # 10 min ahead of the backend's clock (skew is 5 min)
        "2026-05-31T09:00:00+00:00",  # a day before the session was created
        "2026-06-01T09:00:30",  # no time zone: not an instant
    ],
)
def test_started_at_outside_the_sessions_lifetime_is_refused(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
    db_session: Session,
    started_at: str,
) -> None:
    task_id, body = make_task_body(scheduled["id"], started_at=started_at)
    _refused(upload(client, rig_headers, task_id, body), "metadata.started_at")
    assert _count(db_session) == 0
    report = client.get(f"/api/v1/sessions/{scheduled['id']}/report", headers=therapist_headers)
    assert report.status_code == 200, report.text


def test_more_samples_than_the_task_lasts_are_refused(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
) -> None:
    # The protocol's task lasts 20 s: 40 s of samples is not that task, whatever the
    # metadata's own parameters say.
    long_task = QUICK_TASK.model_copy(update={"duration_s": 40.0})
    task_id, body = make_task_body(scheduled["id"], params=long_task)
    message = _refused(upload(client, rig_headers, task_id, body), "columns.t_s")
    assert "40000" in message
    assert _count(db_session) == 0


def test_200_million_rows_are_refused_from_the_footer_without_decoding(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The reproduction: a small Parquet file claiming 200 million rows took the backend
    to 2.1 GB before its 422. Its footer alone must be enough to refuse it."""
    task_id, body = make_task_body(scheduled["id"], n_samples=1000)
    body = claim_rows(body, 200_000_000)
    assert len(body) < 100_000

    def no_decoding(*_args: Any, **_kwargs: Any) -> Any:
        raise AssertionError("the columns of an over-long recording were decoded")

    monkeypatch.setattr(pq.ParquetFile, "read", no_decoding)
    monkeypatch.setattr(pq, "read_table", no_decoding)
    tracemalloc.start()
    try:
        response = upload(client, rig_headers, task_id, body)
        _current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    message = _refused(response, "columns.t_s")
    assert "200000000" in message
    assert peak < 20 * 1024 * 1024, f"peak Python allocation {peak} bytes"
    assert _count(db_session) == 0


def test_pages_that_disagree_with_the_footer_are_refused() -> None:
    """The row bound is computed from the footer; the decoded data must then match it."""
    from backend.recordings.parquet import RecordingError, decode_recording, read_footer

    _, body = make_task_body("00000000-0000-0000-0000-000000000000", n_samples=1000)
    footer = read_footer(claim_rows(body, 1500))  # within any bound, but only 1000 real rows
    with pytest.raises(RecordingError) as refused:
        decode_recording(footer, max_rows=20_000)
    assert refused.value.field == "body" and "1500" in refused.value.message
    assert decode_recording(read_footer(body), max_rows=1000).n_samples == 1000
    with pytest.raises(RecordingError, match="at most 999"):
        decode_recording(read_footer(body), max_rows=999)


def test_idempotency_key_must_look_like_a_uuid(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
) -> None:
    _, body = make_task_body(scheduled["id"])
    response = client.post(
        "/api/v1/rig/tasks",
        content=body,
        headers={**rig_headers, "Idempotency-Key": "x" * 36},
    )
    _refused(response, "Idempotency-Key")
    assert _count(db_session) == 0
