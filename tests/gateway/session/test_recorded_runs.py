"""Issue 12 items 4 and 5 on the gateway side: what is recorded, what is kept, what is told.

- A practice run (no subject) keeps nothing (tests/gateway/test_app.py); a start
  naming a subject is always recorded: the gateway has the backend create it.
- Rejected uploads keep their reason, are capped by count and bytes (oldest
  evicted, each eviction logged and counted) and survive a restart.
- A session's final status goes to the backend after its tasks, from disk, so
  a crash or an outage loses none; a run the last process never ended is
  reported interrupted ("gateway restarted").
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
from pathlib import Path
from typing import Any

import httpx
import pytest

from gateway.app import GatewayApp
from gateway.session.backend_client import BackendClient
from gateway.session.outbox import Outbox
from gateway.session.reports import RESTART_REASON, SessionReports
from gateway.session.uploader import Uploader
from tests.gateway.stream.test_ws_server import (
    make_options,
    make_settings,
    open_reader,
    started,
    until,
)
from tests.gateway.test_app import short_demo


class Clock:
    def __init__(self) -> None:
        self.t = 1_000_000.0

    def __call__(self) -> float:
        self.t += 1.0
        return self.t


def _reject(box: Outbox, n: int, size: int, session_id: str = "s-1") -> list[str]:
    ids = []
    for i in range(n):
        task_id = f"00000000-0000-4000-8000-{size % 10000:04d}{i:08d}"
        entry = box.put(task_id, b"x" * size, session_id=session_id)
        box.reject(entry, f"404: Session {session_id} not found ({i})")
        ids.append(task_id)
    return ids


def test_rejected_keeps_reason_and_caps_by_count(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    box = Outbox(tmp_path, Clock(), rejected_max_count=3, rejected_max_bytes=10**9)
    with caplog.at_level(logging.WARNING, "gateway.outbox"):
        ids = _reject(box, 5, 100)
    summary = box.rejected_summary()
    assert summary.count == 3 and summary.bytes == 300 and summary.evicted == 2
    assert [r.task_id for r in summary.items] == ids[:1:-1]  # newest first, two oldest gone
    assert summary.items[0].reason == "404: Session s-1 not found (4)"
    assert summary.items[0].session_id == "s-1"
    assert sorted(p.stem for p in (tmp_path / "rejected").glob("*.parquet")) == sorted(ids[2:])
    # Each eviction is logged and recorded with what was lost.
    assert sum("deleted the oldest" in r.getMessage() for r in caplog.records) == 2
    record = json.loads((tmp_path / "rejected" / "evicted.json").read_text())
    assert record["count"] == 2 and [e["task_id"] for e in record["recent"]] == ids[:2]
    assert record["recent"][0]["reason"].startswith("404")
    assert box.status().rejected == 3 and box.status().count == 0


def test_rejected_caps_by_bytes_and_survives_restart(tmp_path: Path) -> None:
    box = Outbox(tmp_path, Clock(), rejected_max_count=100, rejected_max_bytes=2500)
    ids = _reject(box, 4, 1000)
    assert box.rejected_summary().count == 2 and box.rejected_summary().bytes == 2000
    # A new process on the same directory sees the same list (it is the directory).
    again = Outbox(tmp_path, Clock(), rejected_max_count=100, rejected_max_bytes=2500)
    summary = again.rejected_summary()
    assert [r.task_id for r in summary.items] == ids[:1:-1] and summary.evicted == 2
    # A cap lowered since the last run applies at start-up.
    lower = Outbox(tmp_path, Clock(), rejected_max_count=1, rejected_max_bytes=2500)
    assert [r.task_id for r in lower.rejected_summary().items] == [ids[-1]]
    assert lower.rejected_summary().evicted == 3
    # The newest is kept even alone above the byte cap.
    tiny = Outbox(tmp_path / "tiny", Clock(), rejected_max_count=5, rejected_max_bytes=10)
    _reject(tiny, 2, 50)
    assert tiny.rejected_summary().count == 1


class Recorder:
    """The backend's rig endpoints, in memory; refuses tasks of unknown sessions."""

    def __init__(self, known: set[str]) -> None:
        self.known = known
        self.calls: list[tuple[str, Any]] = []
        self.down = False

    def handler(self, request: httpx.Request) -> httpx.Response:
        if self.down:
            raise httpx.ConnectError("backend down")
        path = request.url.path
        if path.endswith("/rig/tasks"):
            sid = request.content.decode().split(":")[0]
            self.calls.append(("task", sid))
            if sid not in self.known:
                return httpx.Response(404, json={"error": {"message": f"Session {sid} not found"}})
            return httpx.Response(
                200,
                json={
                    "sha256": hashlib.sha256(request.content).hexdigest(),
                    "score": 50.0,
                    "replayed": False,
                },
            )
        if m := re.search(r"/rig/sessions/([^/]+)/status$", path):
            self.calls.append(("status", (m.group(1), json.loads(request.content))))
            return httpx.Response(200, json={})
        return httpx.Response(404, json={"error": {"message": "no route"}})


async def test_final_status_waits_for_the_session_tasks_and_survives_outage(
    tmp_path: Path,
) -> None:
    fake = Recorder({"s-1"})
    client = BackendClient("http://b.test", "rig_t", transport=httpx.MockTransport(fake.handler))
    box = Outbox(tmp_path / "outbox")
    reports = SessionReports(tmp_path / "outbox" / "reports")
    uploader = Uploader(box, client, reports=reports)
    box.put("00000000-0000-4000-8000-000000000001", b"s-1:body", session_id="s-1")
    reports.end("s-1", "completed", None)
    fake.down = True
    assert await uploader.run_once() is False
    assert reports.pending() and box.status().count == 1  # nothing lost while down
    fake.down = False
    assert await uploader.run_once() is True
    kinds = [c[0] for c in fake.calls]
    assert kinds == ["task", "status"]  # the task first, then the session's end
    assert fake.calls[-1][1] == ("s-1", {"status": "completed", "reason": None})
    assert not reports.pending()
    # A task the backend refuses goes to rejected/ and does not hold the report back.
    box.put("00000000-0000-4000-8000-000000000002", b"nope:body", session_id="nope")
    reports.end("nope", "aborted", "stopped")
    assert await uploader.run_once() is True
    assert box.rejected_summary().items[0].reason.startswith("404: Session nope not found")
    await client.close()


def test_a_run_never_ended_is_reported_interrupted_at_restart(tmp_path: Path) -> None:
    reports = SessionReports(tmp_path)
    reports.begin("s-9")
    # kill -9 here: nothing else ran. The next process:
    again = SessionReports(tmp_path)
    assert again.recover() == "s-9"
    [report] = again.pending()
    assert (report.session_id, report.status, report.reason) == (
        "s-9",
        "interrupted",
        RESTART_REASON,
    )
    assert again.recover() is None  # once
    reports.begin("s-10")
    reports.end("s-10", "completed", None)
    assert SessionReports(tmp_path).recover() is None  # ended cleanly: nothing to recover


class SessionMaker:
    """/rig/sessions for a subject id, heartbeats, status reports."""

    def __init__(self) -> None:
        self.created: list[dict[str, Any]] = []
        self.statuses: list[tuple[str, str]] = []

    def handler(self, request: httpx.Request) -> httpx.Response:
        path = request.url.path
        if path.endswith("/rig/heartbeat"):
            return httpx.Response(200, json={"server_time": "now", "assignment": None})
        if path.endswith("/rig/sessions"):
            body = json.loads(request.content)
            self.created.append(body)
            if body.get("subject_id") == 404:
                return httpx.Response(422, json={"error": {"message": "No subject with id 404"}})
            return httpx.Response(
                201,
                json={
                    "session_id": "made-1",
                    "protocol": short_demo(),
                    "position_limits": {
                        "theta_1_min_deg": -20.0,
                        "theta_1_max_deg": 100.0,
                        "theta_2_min_deg": -20.0,
                        "theta_2_max_deg": 100.0,
                    },
                },
            )
        if m := re.search(r"/rig/sessions/([^/]+)/status$", path):
            self.statuses.append((m.group(1), json.loads(request.content)["status"]))
            return httpx.Response(200, json={})
        return httpx.Response(404, json={"error": {"message": "no route"}})


async def test_a_start_naming_a_subject_is_recorded(tmp_path: Path) -> None:
    fake = SessionMaker()
    client = BackendClient("http://b.test", "rig_t", transport=httpx.MockTransport(fake.handler))
    settings = make_settings(tmp_path, backend_url="http://b.test", rig_token="rig_t")
    gw = await started(GatewayApp(settings, make_options(heartbeat_interval_s=0.1), backend=client))
    try:
        r = await open_reader(gw)
        mark = await r.send(
            {"type": "start_protocol", "protocol": "quick-demo", "subject_id": "404"}
        )
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "subject_id" and "refused the session" in err["message"]
        assert not gw.runner.running
        await r.send({"type": "start_protocol", "protocol": "quick-demo", "subject_id": "7"})
        st = await r.wait_for(lambda m: m["type"] == "state" and m["protocol"]["recorded"])
        assert st["protocol"]["session_id"] == "made-1"
        assert fake.created[-1] == {"subject_id": 7, "protocol_name": "quick-demo"}
        await until(lambda: ("made-1", "running") in fake.statuses)
        assert json.loads((tmp_path / "outbox" / "reports" / "active.json").read_text()) == {
            "session_id": "made-1"
        }
        await r.send({"type": "stop"})
        await until(lambda: ("made-1", "aborted") in fake.statuses)
        assert not (tmp_path / "outbox" / "reports" / "active.json").exists()
        await r.close()
    finally:
        await gw.stop()


async def test_a_start_naming_a_subject_without_a_backend_is_refused(tmp_path: Path) -> None:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options()))
    try:
        r = await open_reader(gw)
        mark = await r.send({"type": "start_protocol", "protocol": "quick-demo", "subject_id": "7"})
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == "subject_id" and "recorded" in err["message"]
        assert not gw.runner.running
        await r.close()
    finally:
        await gw.stop()


async def test_flush_outbox_reports_the_session_a_crash_left_running(tmp_path: Path) -> None:
    """`python -m gateway flush-outbox` after a crash: the kept tasks, then the session's end."""
    from backend.db.migrate import upgrade
    from backend.db.models import TrainingSession
    from backend.db.session import create_db_engine, make_session_factory
    from gateway.batch import flush_outbox
    from tests.live_backend import seed_rig_and_session, start_backend

    database_url = f"sqlite:///{tmp_path / 'duet.db'}"
    upgrade(database_url)
    token, session_id = seed_rig_and_session(database_url)
    outbox_dir = tmp_path / "outbox"
    SessionReports(outbox_dir / "reports").begin(session_id)  # then kill -9
    backend = start_backend(database_url)
    try:
        summary = await flush_outbox(backend.url, token, outbox_dir)
    finally:
        backend.stop()
    assert summary["sessions_reported"] == 1 and summary["outbox_left"] == 0
    engine = create_db_engine(database_url)
    try:
        with make_session_factory(engine)() as s:
            row = s.get(TrainingSession, session_id)
            assert row is not None and row.status == "interrupted"
            assert row.status_reason == RESTART_REASON and row.interrupted_at is not None
    finally:
        engine.dispose()
