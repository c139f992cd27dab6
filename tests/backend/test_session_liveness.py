"""Issue 12 item 5: a session whose gateway goes silent becomes 'interrupted' (fake clock).

And item 4: the rejected uploads a gateway reports with its heartbeat are listed for staff.
"""

from __future__ import annotations

from datetime import datetime, timedelta
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.api.liveness import sweep_now
from backend.db.models import AuditEvent, TrainingSession
from backend.services.liveness import overdue_at
from tests.backend.test_sessions_ingest import SUBJECT
from tests.conftest import FakeClock

TIMEOUT_S = 60.0  # Settings.rig_heartbeat_timeout_s default


def _beat(
    client: TestClient, headers: dict[str, str], active: str | None = None, **extra: Any
) -> Any:
    body = {
        "gateway_version": "t",
        "rig_state": "active",
        "outbox_count": 0,
        "active_session_id": active,
        **extra,
    }
    response = client.post("/api/v1/rig/heartbeat", json=body, headers=headers)
    assert response.status_code == 200, response.text
    return response.json()


@pytest.fixture
def running(
    client: TestClient, admin_headers: dict[str, str], therapist_headers: dict[str, str]
) -> dict[str, Any]:
    rig = client.post("/api/v1/rigs", json={"name": "rig-live"}, headers=admin_headers).json()
    rig_headers = {"Authorization": f"Bearer {rig['token']}"}
    subject = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()
    session = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    ).json()
    _beat(client, rig_headers)
    url = f"/api/v1/rig/sessions/{session['id']}/status"
    assert client.post(url, json={"status": "running"}, headers=rig_headers).status_code == 200
    _beat(client, rig_headers, session["id"])
    return {"rig": rig, "rig_headers": rig_headers, "session": session, "subject": subject}


def test_overdue_at_is_pure_and_exact() -> None:
    clock = FakeClock()
    seen = clock()
    assert overdue_at(seen, None, clock(), TIMEOUT_S) is None
    clock.advance(TIMEOUT_S - 0.001)
    assert overdue_at(seen, None, clock(), TIMEOUT_S) is None
    clock.advance(0.001)
    assert overdue_at(seen, None, clock(), TIMEOUT_S) == clock()
    clock.advance(1000)
    # The moment the silence became overdue, not the moment somebody looked.
    assert overdue_at(seen, None, clock(), TIMEOUT_S) == seen + timedelta(seconds=TIMEOUT_S)
    assert overdue_at(None, None, clock(), TIMEOUT_S) is None
    assert overdue_at(None, seen, clock(), TIMEOUT_S) is not None


def test_heartbeats_keep_a_session_running(
    client: TestClient,
    clock: FakeClock,
    running: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    for _ in range(10):  # 10 × 30 s: far past the timeout in total, never between beats
        clock.advance(30)
        _beat(client, running["rig_headers"], running["session"]["id"])
        got = client.get(
            f"/api/v1/sessions/{running['session']['id']}", headers=therapist_headers
        ).json()
        assert got["status"] == "running"


def test_silent_gateway_interrupts_session_on_read(
    client: TestClient,
    clock: FakeClock,
    running: dict[str, Any],
    therapist_headers: dict[str, str],
    session_factory: sessionmaker[Session],
) -> None:
    sid = running["session"]["id"]
    last_beat = clock()
    clock.advance(TIMEOUT_S - 1)
    got = client.get(f"/api/v1/sessions/{sid}", headers=therapist_headers).json()
    assert got["status"] == "running" and got["interrupted_at"] is None
    clock.advance(2)
    # Lazily on read: no sweep has run (the periodic one sleeps 10 s of real time).
    got = client.get(f"/api/v1/sessions/{sid}", headers=therapist_headers).json()
    assert got["status"] == "interrupted"
    interrupted_at = datetime.fromisoformat(got["interrupted_at"].replace("Z", "+00:00"))
    assert interrupted_at == last_beat + timedelta(seconds=TIMEOUT_S)
    assert "heartbeats" in got["status_reason"] and got["ended_at"] is not None
    report = client.get(f"/api/v1/sessions/{sid}/report", headers=therapist_headers)
    assert report.status_code == 200 and report.json()["session"]["status"] == "interrupted"
    listed = client.get(
        f"/api/v1/subjects/{running['subject']['id']}/sessions", headers=therapist_headers
    ).json()
    assert [s["status"] for s in listed] == ["interrupted"]
    with session_factory() as s:
        audit = s.scalars(select(AuditEvent).where(AuditEvent.action == "session.interrupted"))
        assert [a.entity_id for a in audit] == [sid]
    # No longer offered to the rig as the session to run.
    assert _beat(client, running["rig_headers"])["assignment"] is None


def test_sweep_function_with_fake_clock(
    clock: FakeClock,
    running: dict[str, Any],
    session_factory: sessionmaker[Session],
) -> None:
    sid = running["session"]["id"]
    assert sweep_now(session_factory, clock(), TIMEOUT_S) == 0
    clock.advance(TIMEOUT_S + 5)
    assert sweep_now(session_factory, clock(), TIMEOUT_S) == 1
    assert sweep_now(session_factory, clock(), TIMEOUT_S) == 0  # already done
    with session_factory() as s:
        row = s.get(TrainingSession, sid)
        assert row is not None and row.status == "interrupted"
        assert row.interrupted_at is not None and row.interrupted_at < clock()


def test_gateway_final_word_after_interruption(
    client: TestClient,
    clock: FakeClock,
    running: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    sid = running["session"]["id"]
    url = f"/api/v1/rig/sessions/{sid}/status"
    clock.advance(TIMEOUT_S + 1)
    assert (
        client.get(f"/api/v1/sessions/{sid}", headers=therapist_headers).json()["status"]
        == "interrupted"
    )
    # The restarted gateway's recovery: same status, its own reason.
    _beat(client, running["rig_headers"])
    r = client.post(
        url,
        json={"status": "interrupted", "reason": "gateway restarted"},
        headers=running["rig_headers"],
    )
    assert r.status_code == 200, r.text
    assert r.json()["status"] == "interrupted" and r.json()["status_reason"] == "gateway restarted"
    again = client.post(
        url,
        json={"status": "interrupted", "reason": "gateway restarted"},
        headers=running["rig_headers"],
    )
    assert again.status_code == 200
    # A therapist can still close it for good.
    aborted = client.post(f"/api/v1/sessions/{sid}/abort", headers=therapist_headers)
    assert aborted.status_code == 200 and aborted.json()["status"] == "aborted"


def test_cut_off_gateway_heard_again_resumes_session(
    client: TestClient,
    clock: FakeClock,
    running: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    sid = running["session"]["id"]
    clock.advance(TIMEOUT_S + 1)
    assert (
        client.get(f"/api/v1/sessions/{sid}", headers=therapist_headers).json()["status"]
        == "interrupted"
    )
    _beat(client, running["rig_headers"], sid)  # still running it: the outage was the network
    got = client.get(f"/api/v1/sessions/{sid}", headers=therapist_headers).json()
    assert got["status"] == "running" and got["ended_at"] is None
    assert got["interrupted_at"] is not None  # history kept


def test_scheduled_sessions_are_not_interrupted(
    client: TestClient,
    clock: FakeClock,
    admin_headers: dict[str, str],
    therapist_headers: dict[str, str],
    session_factory: sessionmaker[Session],
) -> None:
    rig = client.post("/api/v1/rigs", json={"name": "rig-idle"}, headers=admin_headers).json()
    subject = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()
    created = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    ).json()
    clock.advance(10 * TIMEOUT_S)
    assert sweep_now(session_factory, clock(), TIMEOUT_S) == 0
    got = client.get(f"/api/v1/sessions/{created['id']}", headers=therapist_headers).json()
    assert got["status"] == "scheduled"


def test_rejected_uploads_listed_for_staff(
    client: TestClient,
    running: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    rig_id = running["rig"]["id"]
    empty = client.get(f"/api/v1/rigs/{rig_id}/rejected", headers=therapist_headers)
    assert empty.status_code == 200 and empty.json()["count"] == 0
    item = {
        "task_id": "3f0c2b9e-0000-4000-8000-000000000001",
        "session_id": None,
        "reason": "404: Session 1234 not found",
        "rejected_at": "2026-06-01T09:00:00Z",
        "size_bytes": 300_000,
    }
    _beat(
        client,
        running["rig_headers"],
        rejected_count=3,
        rejected_bytes=900_000,
        rejected_evicted=2,
        rejected=[item],
    )
    got = client.get(f"/api/v1/rigs/{rig_id}/rejected", headers=therapist_headers).json()
    assert got["count"] == 3 and got["bytes"] == 900_000 and got["evicted"] == 2
    assert got["items"][0]["reason"] == "404: Session 1234 not found"
    # Staff only; unknown rig is a 404.
    assert client.get(f"/api/v1/rigs/{rig_id}/rejected").status_code == 401
    assert client.get("/api/v1/rigs/999/rejected", headers=therapist_headers).status_code == 404
    # Bad report → 422 naming the field, and nothing half-stored.
    bad = client.post(
        "/api/v1/rig/heartbeat",
        headers=running["rig_headers"],
        json={
            "gateway_version": "t",
            "rig_state": "active",
            "outbox_count": 0,
            "rejected": [{**item, "size_bytes": -1}],
        },
    )
    assert bad.status_code == 422
    assert any("rejected" in f for f in bad.json()["error"]["fields"])
