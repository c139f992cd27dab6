"""Issue 12 item 5 end to end: kill -9 a real gateway mid-session, with a real backend.

The backend notices the silence (heartbeat timeout, its periodic sweep) and
marks the session interrupted; the restarted gateway rebuilds the task cut
short from its journal, uploads it, then reports the session interrupted with
the reason "gateway restarted". Real processes, real sockets, real SQLite.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import pytest
from sqlalchemy import select
from websockets.sync.client import ClientConnection, connect

from backend.db.migrate import upgrade
from backend.db.models import TaskAttempt, TrainingSession
from backend.db.session import create_db_engine, make_session_factory
from tests.e2e.gateway_fixtures import start_gateway
from tests.live_backend import LiveBackend, free_port, seed_rig_and_session, start_backend
from tests.support.waiting import eventually

T = TypeVar("T")
TIMEOUT_S = 8.0  # > the gateway's 5 s heartbeat interval


def wait_for(probe: Callable[[], T | None], what: str, timeout_s: float = 90.0) -> T:
    """:func:`eventually` at the pace of a live stack (heartbeats, sweeps: seconds)."""
    return eventually(probe, what, timeout_s=timeout_s, interval_s=0.2)


@pytest.fixture
def backend(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[LiveBackend]:
    database_url = f"sqlite:///{tmp_path / 'duet.db'}"
    upgrade(database_url)
    monkeypatch.setenv("DUET_RIG_HEARTBEAT_TIMEOUT_S", str(TIMEOUT_S))
    monkeypatch.setenv("DUET_SESSION_SWEEP_PERIOD_S", "0.5")
    live = start_backend(database_url)
    yield live
    live.stop()


class Viewer:
    """A training view kept open (losing the last viewer would pause the run) that
    starts the assigned session like the console's Start, once the gateway's
    heartbeat has brought it. A thread drains every message, as a browser does."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.states: list[dict[str, object]] = []
        self.errors: list[dict[str, object]] = []
        self.thread = threading.Thread(target=self._drain, daemon=True)
        self.thread.start()

    def _drain(self) -> None:
        while True:
            try:
                msg = json.loads(self.ws.recv())
            except Exception:  # the gateway was killed: the connection just ends
                return
            if msg.get("type") == "state":
                self.states.append(msg)
            elif msg.get("type") == "error":
                self.errors.append(msg)

    def start(self, session_id: str) -> dict[str, object]:
        command = json.dumps({"type": "start_protocol", "session_id": session_id})
        # Each refusal counts against the gateway's abuse limit (10 errors in 10 s close
        # the socket, 1008): resend at most every 2 s, however slow the heartbeat.
        last_sent = [time.monotonic()]

        def running() -> dict[str, object] | None:
            for st in reversed(self.states[-5:]):
                protocol = st["protocol"]
                assert isinstance(protocol, dict)
                if protocol["recorded"] and protocol["step"] in ("practice", "task"):
                    return protocol
            if self.errors and time.monotonic() - last_sent[0] >= 2.0:
                # refused: not assigned yet; the next heartbeat brings it
                self.errors.clear()
                last_sent[0] = time.monotonic()
                self.ws.send(command)
            return None

        self.ws.send(command)
        return wait_for(running, "the session to start", timeout_s=60)


def test_sigkill_mid_session_then_restart_reports_the_end(
    tmp_path: Path, backend: LiveBackend
) -> None:
    token, session_id = seed_rig_and_session(backend.database_url)
    engine = create_db_engine(backend.database_url)
    factory = make_session_factory(engine)

    def row() -> TrainingSession:
        with factory() as s:
            found = s.get(TrainingSession, session_id)
            assert found is not None
            return found

    def tasks() -> list[TaskAttempt]:
        with factory() as s:
            return list(s.scalars(select(TaskAttempt).where(TaskAttempt.session_id == session_id)))

    port = free_port()
    workdir = tmp_path / "gw"
    workdir.mkdir()
    gw = start_gateway(port, workdir, [backend.url], backend_url=backend.url, rig_token=token)
    try:
        with connect(gw.ws_url, open_timeout=10) as ws:
            protocol = Viewer(ws).start(session_id)
            assert protocol["session_id"] == session_id
            wait_for(lambda: row().status == "running", "the backend to learn it runs")
            # Let the journal take a few rows of the task in progress, then kill -9.
            wait_for(
                lambda: any(
                    p.stat().st_size > 0 for p in (workdir / "outbox" / "inflight").glob("*.rows")
                ),
                "journal rows",
            )
            os.kill(gw.process.pid, signal.SIGKILL)
            gw.process.wait(timeout=10)
        assert (workdir / "outbox" / "reports" / "active.json").exists()

        # The backend: silent for longer than the timeout → interrupted, with time and reason.
        interrupted = wait_for(lambda: (r := row()).status == "interrupted" and r, "the sweep")
        assert interrupted.interrupted_at is not None
        assert "heartbeats" in (interrupted.status_reason or "")
        assert tasks() == []  # the task cut short is still only on the gateway's disk

        # The gateway comes back: the kept task is uploaded, then the session's end.
        gw = start_gateway(port, workdir, [backend.url], backend_url=backend.url, rig_token=token)
        final = wait_for(
            lambda: "gateway restarted" in ((r := row()).status_reason or "") and r,
            "the restarted gateway's report",
        )
        assert final.status == "interrupted"
        assert final.interrupted_at == interrupted.interrupted_at  # when it really stopped
        [kept] = tasks()
        assert kept.status == "aborted" and kept.fault_reason == "gateway stopped during the task"
        assert kept.sample_count > 0
        assert not (workdir / "outbox" / "reports" / "active.json").exists()
        # the gateway drops the report after the backend's 2xx, which can come after
        # the row above is visible: wait for it rather than read once
        wait_for(
            lambda: not list((workdir / "outbox" / "reports").glob("report-*.json")),
            "the uploaded report to leave the outbox",
        )
        assert not list((workdir / "outbox" / "rejected").glob("*.parquet"))
        log = gw.log()
        assert "reporting it interrupted" in log and "recovered task" in log
    finally:
        gw.stop()
        engine.dispose()
