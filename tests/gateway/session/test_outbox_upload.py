"""Outbox and uploader against a real backend on loopback: nothing is lost, ever."""

from __future__ import annotations

import asyncio
import json
from datetime import UTC, datetime, timedelta
from pathlib import Path
from uuid import uuid4

import pytest

from backend.db.migrate import upgrade
from gateway.session.backend_client import BackendClient
from gateway.session.outbox import Outbox
from gateway.session.sync import BackendSync
from gateway.session.uploader import Uploader
from tests.backend.recordings import make_task_body
from tests.live_backend import free_port, seed_rig_and_session, start_backend


@pytest.fixture
def database_url_live(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path / 'live.db'}"
    upgrade(url)
    return url


def test_outbox_put_is_atomic_and_survives_restart(tmp_path: Path) -> None:
    box = Outbox(tmp_path / "outbox")
    entry = box.put("aaaaaaaa-0000-0000-0000-000000000001", b"body-1")
    (tmp_path / "outbox" / "half-written.parquet.tmp").write_bytes(b"partial")
    reopened = Outbox(tmp_path / "outbox")
    pending = reopened.pending()
    assert [e.task_id for e in pending] == [entry.task_id]
    assert pending[0].body() == b"body-1"
    assert not (tmp_path / "outbox" / "half-written.parquet.tmp").exists()
    assert reopened.status().count == 1


def test_orphan_body_without_sidecar_is_recovered(tmp_path: Path) -> None:
    directory = tmp_path / "outbox"
    directory.mkdir()
    (directory / "bbbbbbbb-0000-0000-0000-000000000002.parquet").write_bytes(b"body")
    assert [e.task_id for e in Outbox(directory).pending()] == [
        "bbbbbbbb-0000-0000-0000-000000000002"
    ]


def test_confirm_refuses_a_wrong_checksum_echo(tmp_path: Path) -> None:
    box = Outbox(tmp_path)
    entry = box.put("cccccccc-0000-0000-0000-000000000003", b"body")
    assert not box.confirm(entry, "0" * 64)
    assert box.status().count == 1
    assert box.confirm(entry, entry.sha256)
    assert box.status().count == 0


def test_a_task_breaking_the_upload_contract_is_kept_as_rejected_not_lost(tmp_path: Path) -> None:
    """A gateway bug that produces bad metadata must not lose the subject's run: the body
    is written, straight into rejected/ with the field named, and never offered for
    upload (the backend would refuse it)."""
    from gateway.session.recording import contract_problem, encode_task

    good_id, good_body = make_task_body(str(uuid4()))
    metadata = {"task_id": str(uuid4()), "session_id": "sess-1", "phase_index": -1}
    body, problem = encode_task(metadata, {"t_s": [0.0, 0.001]})
    assert problem is not None and "session_id" in problem and "phase_index" in problem
    assert body[:4] == b"PAR1"  # encoded all the same
    box = Outbox(tmp_path / "outbox")
    box.put(str(metadata["task_id"]), body, "sess-1", rejected_reason=f"contract: {problem}")
    assert box.pending() == []
    summary = Outbox(tmp_path / "outbox").rejected_summary()  # also after a restart
    assert summary.count == 1 and summary.bytes == len(body)
    assert "phase_index" in summary.items[0].reason
    assert (
        tmp_path / "outbox" / "rejected" / f"{metadata['task_id']}.parquet"
    ).read_bytes() == body
    # A valid task is still queued normally beside it.
    box.put(good_id, good_body)
    assert [e.task_id for e in box.pending()] == [good_id]
    assert contract_problem({"task_id": "x"}) is not None


async def test_uploads_survive_backend_downtime_and_gateway_restart(
    tmp_path: Path, database_url_live: str
) -> None:
    token, session_id = seed_rig_and_session(database_url_live)
    port = free_port()
    outbox_dir = tmp_path / "outbox"
    box = Outbox(outbox_dir)
    # Attempts of the session's first task, started now: ingest checks both against it.
    bodies = [
        make_task_body(session_id, attempt=i + 1, offset_deg=0.5 * i, started_at=_now(i))
        for i in range(3)
    ]
    for task_id, body in bodies:
        box.put(task_id, body)

    # Backend down: every attempt fails, nothing is deleted, attempts are recorded.
    client = BackendClient(f"http://127.0.0.1:{port}", token, timeout_s=2)
    uploader = Uploader(box, client)
    assert await uploader.run_once() is False
    assert box.status().count == 3
    sidecars = [json.loads((outbox_dir / f"{tid}.json").read_text()) for tid, _ in bodies]
    tried = [s for s in sidecars if s["attempts"]]
    assert len(tried) == 1 and tried[0]["last_error"]  # backs off after the first failure
    await client.close()

    # Gateway restarts (a new outbox object on the same directory), backend comes up.
    backend = start_backend(database_url_live, port=port)
    try:
        client = BackendClient(backend.url, token, timeout_s=10)
        restarted = Uploader(Outbox(outbox_dir), client)
        assert await restarted.run_once() is True
        assert restarted.uploaded == 3
        assert Outbox(outbox_dir).status().count == 0
        # Re-sending an already stored task is harmless (same key, same body).
        replay = await client.upload_task(
            bodies[0][0], bodies[0][1], __import__("hashlib").sha256(bodies[0][1]).hexdigest()
        )
        assert replay.replayed is True
        await client.close()
    finally:
        backend.stop()


async def test_refused_task_is_kept_aside_not_deleted(
    tmp_path: Path, database_url_live: str
) -> None:
    token, _ = seed_rig_and_session(database_url_live)
    backend = start_backend(database_url_live)
    try:
        box = Outbox(tmp_path / "outbox")
        task_id, body = make_task_body("99999999-9999-9999-9999-999999999999")  # unknown session
        box.put(task_id, body)
        client = BackendClient(backend.url, token)
        uploader = Uploader(box, client)
        await uploader.run_once()
        await client.close()
        status = box.status()
        assert status.count == 0 and status.rejected == 1
        kept = json.loads((tmp_path / "outbox" / "rejected" / f"{task_id}.json").read_text())
        assert "404" in kept["rejected_reason"]
    finally:
        backend.stop()


async def test_heartbeat_reports_outbox_and_receives_the_assignment(
    tmp_path: Path, database_url_live: str
) -> None:
    token, session_id = seed_rig_and_session(database_url_live)
    backend = start_backend(database_url_live)
    try:
        box = Outbox(tmp_path / "outbox")
        client = BackendClient(backend.url, token)

        def state() -> dict[str, object]:
            status = box.status()
            return {
                "gateway_version": "test",
                "rig_state": "inactive",
                "outbox_count": status.count,
                "outbox_oldest_s": status.oldest_age_s,
            }

        sync = BackendSync(client, state, interval_s=0.05)
        assignment = await sync.beat_once()
        assert sync.connected and assignment is not None
        assert assignment.session_id == session_id
        assert assignment.position_limits_deg["theta_1_max_deg"] == 100
        await client.close()
    finally:
        backend.stop()


async def test_heartbeat_survives_backend_down(tmp_path: Path) -> None:
    client = BackendClient(f"http://127.0.0.1:{free_port()}", "rig_x", timeout_s=1)
    sync = BackendSync(
        client,
        lambda: {"gateway_version": "t", "rig_state": "inactive", "outbox_count": 0},
        interval_s=0.01,
    )
    assert await sync.beat_once() is None
    assert sync.connected is False and sync.last_error
    await client.close()
    await asyncio.sleep(0)


def _now(offset_s: float = 0.0) -> str:
    """A started_at the live backend (real clock) accepts."""
    return (datetime.now(UTC) + timedelta(seconds=offset_s)).isoformat()
