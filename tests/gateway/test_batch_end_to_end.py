"""Gateway (fast, virtual subject) → real backend → stored metrics, on SQLite and PostgreSQL.

Plus crash safety: kill -9 of the backend during uploads and of the gateway in
the middle of a task; afterwards every task is stored exactly once and the
interrupted one is marked aborted.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
import pytest
from sqlalchemy import create_engine, text

from backend.db.migrate import upgrade
from gateway.batch import flush_outbox, run_batch
from gateway.session.backend_client import BackendClient
from gateway.session.outbox import Outbox
from gateway.session.uploader import Uploader
from tests.backend.recordings import make_task_body
from tests.conftest import (
    TEST_SECRET,
    create_postgres_database,
    drop_postgres_database,
    require,
)
from tests.live_backend import free_port, seed_rig_and_session, start_backend
from tests.support.waiting import eventually

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.slow


@pytest.fixture(params=["sqlite", "postgresql"])
def fresh_db(
    request: pytest.FixtureRequest, tmp_path: Path, postgres_available: str | None
) -> Iterator[str]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'e2e.db'}"
        upgrade(url)
        yield url
        return
    require(postgres_available is None, postgres_available or "")
    url = create_postgres_database("duet_e2e")
    try:
        upgrade(url)
        yield url
    finally:
        drop_postgres_database(url)


def staff_headers(base_url: str) -> dict[str, str]:
    response = httpx.post(
        f"{base_url}/api/v1/auth/login",
        json={"email": "t@clinic.test", "password": "a-long-password"},
    )
    response.raise_for_status()
    return {"Authorization": f"Bearer {response.json()['access_token']}"}


def count_tasks(database_url: str, task_ids: list[str]) -> dict[str, int]:
    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            rows = conn.execute(text("SELECT id FROM task_attempts")).scalars().all()
    finally:
        engine.dispose()
    return {tid: rows.count(tid) for tid in task_ids}


async def test_batch_session_is_stored_and_rescored_offline_identically(
    fresh_db: str, tmp_path: Path
) -> None:
    token, _ = seed_rig_and_session(fresh_db)
    backend = start_backend(fresh_db)
    try:
        summary = await run_batch(
            backend.url, token, "LIVE-1", "quick-demo", seed=2, outbox_dir=tmp_path / "outbox"
        )
        assert summary["outcome"] == "finished" and summary["outbox_left"] == 0
        assert summary["uploaded"] == len(summary["tasks"]) >= 3
        headers = staff_headers(backend.url)
        session = httpx.get(
            f"{backend.url}/api/v1/sessions/{summary['session_id']}", headers=headers
        ).json()
        assert session["status"] == "completed"
        stored = [t for phase in session["phases"] for t in phase["tasks"]]
        assert {t["id"] for t in stored} == {t["task_id"] for t in summary["tasks"]}
        for task in stored[:2]:
            csv_path = tmp_path / f"{task['id']}.csv"
            csv_path.write_bytes(
                httpx.get(
                    f"{backend.url}/api/v1/tasks/{task['id']}/samples.csv", headers=headers
                ).content
            )
            offline = subprocess.run(
                [sys.executable, "-m", "training", "metrics", str(csv_path)],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=60,
            )
            assert offline.returncode == 0, offline.stderr
            rescored = json.loads(offline.stdout)
            for key in (
                "score",
                "theta_bar_deg",
                "theta_sd_deg",
                "omega_sd_dps",
                "rom_deg",
                "max_gap_deg",
            ):
                assert rescored[key] == pytest.approx(task["metrics"][key], rel=1e-6, abs=1e-6)
        live = {t["task_id"]: t["score"] for t in summary["tasks"]}
        for task in stored:
            if task["status"] == "completed":
                # The score the subject saw is the one the backend stored.
                assert task["metrics"]["score"] == pytest.approx(live[task["id"]], abs=1e-6)
    finally:
        backend.stop()


async def test_fast_batch_timeline_follows_simulated_time_without_overlap(
    fresh_db: str, tmp_path: Path
) -> None:
    """Issue 13 item 9: a fast run's tasks are stamped in simulated time, rests included.

    With wall-clock stamps, 70 simulated seconds were squeezed into the few wall
    seconds of the run: Practice 1 (0:00–0:20) overlapped Task 1 (0:02).
    """
    token, _ = seed_rig_and_session(fresh_db)
    backend = start_backend(fresh_db)
    try:
        before = datetime.now(UTC)
        summary = await run_batch(
            backend.url, token, "LIVE-1", "quick-demo", seed=3, outbox_dir=tmp_path / "outbox"
        )
        assert summary["outcome"] == "finished" and summary["outbox_left"] == 0
        headers = staff_headers(backend.url)
        session = httpx.get(
            f"{backend.url}/api/v1/sessions/{summary['session_id']}", headers=headers
        ).json()
        stored = [t for phase in session["phases"] for t in phase["tasks"]]
        # Protocol order is the order the runner ran them (the summary's order).
        order = {t["task_id"]: i for i, t in enumerate(summary["tasks"])}
        stored.sort(key=lambda t: order[t["id"]])
        starts = [datetime.fromisoformat(t["started_at"]) for t in stored]
        for prev, prev_start, start in zip(stored, starts, starts[1:], strict=False):
            prev_end = prev_start + timedelta(seconds=prev["duration_s"])
            assert start >= prev_end, (prev["kind"], prev["task_index"], prev_end, start)
        # The session starts when it was created, not before (the backend's lifetime rule).
        assert starts[0] >= before - timedelta(seconds=1)
        # Rests and countdowns count: quick-demo's practice (20 s), rest and tasks
        # span well over a minute of session time, however fast the run was.
        last_end = starts[-1] + timedelta(seconds=stored[-1]["duration_s"])
        assert (last_end - starts[0]).total_seconds() >= 60.0
        # The session's own start and end follow the same simulated clock: it
        # starts before its first task and ends after its last (it used to end
        # on the wall clock, a minute before its last task in the report).
        session_start = datetime.fromisoformat(session["started_at"])
        session_end = datetime.fromisoformat(session["ended_at"])
        assert session_start <= starts[0] and session_end >= last_end, (
            session_start,
            starts[0],
            last_end,
            session_end,
        )

        report = httpx.get(
            f"{backend.url}/api/v1/sessions/{summary['session_id']}/report", headers=headers
        )
        assert report.status_code == 200, report.text
        timeline = report.json()["timeline"]
        offsets = [item["t_session_s"] for item in timeline]
        assert offsets == sorted(offsets) and offsets[0] == 0.0
        # Read in order, every attempt's start is followed by its own end (or
        # fault) before the next attempt starts: no two attempts overlap.
        bounds = [
            (item["kind"], item["task_id"])
            for item in timeline
            if item["kind"] in ("start", "end", "fault")
        ]
        assert len(bounds) == 2 * len(stored)
        for (open_kind, open_id), (close_kind, close_id) in zip(
            bounds[::2], bounds[1::2], strict=True
        ):
            assert open_kind == "start" and close_kind in ("end", "fault")
            assert open_id == close_id
        assert [tid for _, tid in bounds[::2]] == [t["id"] for t in stored]
    finally:
        backend.stop()


def _serve_backend(database_url: str, port: int) -> subprocess.Popen[bytes]:
    env = {
        **os.environ,
        "DUET_DATABASE_URL": database_url,
        "DUET_ENV": "test",
        "DUET_SECRET_KEY": TEST_SECRET,
        "DUET_ADMIN_EMAIL": "admin@clinic.test",
        "DUET_ADMIN_PASSWORD": "admin-password-1",
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "backend", "serve", "--port", str(port), "--log-level", "warning"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        eventually(
            lambda: (
                httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).status_code == 200
            ),
            "the backend to answer /health",
            timeout_s=90,
            interval_s=0.1,
            ignoring=(httpx.HTTPError,),
        )
    except AssertionError:
        proc.kill()
        raise
    return proc


async def test_kill_9_backend_during_uploads_stores_every_task_exactly_once(
    tmp_path: Path,
) -> None:
    url = f"sqlite:///{tmp_path / 'crash.db'}"
    upgrade(url)
    token, session_id = seed_rig_and_session(url)
    port = free_port()
    box = Outbox(tmp_path / "outbox")
    ids = []
    for i in range(6):
        # Attempts of the session's first task, started now (the live backend checks both).
        task_id, body = make_task_body(
            session_id,
            attempt=i + 1,
            offset_deg=0.3 * i,
            started_at=(datetime.now(UTC) + timedelta(seconds=i)).isoformat(),
        )
        box.put(task_id, body)
        ids.append(task_id)
    backend = _serve_backend(url, port)
    client = BackendClient(f"http://127.0.0.1:{port}", token, timeout_s=5)
    try:
        uploader = Uploader(box, client)
        # Upload one task, then kill the backend without warning.
        entry = box.pending()[0]
        ack = await client.upload_task(entry.task_id, entry.body(), entry.sha256)
        box.confirm(entry, ack.sha256)
        backend.send_signal(signal.SIGKILL)
        backend.wait(timeout=10)
        assert await uploader.run_once() is False  # down: nothing deleted
        assert box.status().count == 5
        backend = _serve_backend(url, port)
        for _ in range(10):
            if await uploader.run_once() and box.status().count == 0:
                break
        assert box.status().count == 0
    finally:
        await client.close()
        backend.kill()
        backend.wait(timeout=10)
    assert count_tasks(url, ids) == {tid: 1 for tid in ids}


async def test_kill_9_gateway_mid_task_keeps_the_attempt_marked_aborted(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'gw-crash.db'}"
    upgrade(url)
    token, _ = seed_rig_and_session(url)
    backend = start_backend(url)
    outbox_dir = tmp_path / "outbox"
    try:
        env = {**os.environ, "DUET_RIG_TOKEN": token}
        gateway = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "gateway",
                "run-protocol",
                "--backend",
                backend.url,
                "--subject",
                "LIVE-1",
                "--protocol",
                "quick-demo",
                "--outbox",
                str(outbox_dir),
            ],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        inflight = outbox_dir / "inflight"

        def journaled() -> list[Path]:
            rows = list(inflight.glob("*.rows")) if inflight.exists() else []
            assert gateway.poll() is None, "gateway exited early"
            return rows if rows and rows[0].stat().st_size > 136 * 500 else []

        # Wait until the first (20 s, real-time) task has journaled some rows.
        try:
            rows = eventually(
                journaled, "the gateway to journal a task", timeout_s=60, interval_s=0.1
            )
        except AssertionError:
            gateway.kill()
            raise
        task_id = rows[0].stem
        gateway.send_signal(signal.SIGKILL)
        gateway.wait(timeout=10)

        summary = await flush_outbox(backend.url, token, outbox_dir)
        assert summary["recovered"] == [task_id] and summary["outbox_left"] == 0
        task = httpx.get(
            f"{backend.url}/api/v1/tasks/{task_id}", headers=staff_headers(backend.url)
        ).json()
        assert task["status"] == "aborted"
        assert "gateway stopped" in task["fault_reason"]
        assert task["sample_count"] >= 500
        # Flushing again changes nothing: stored exactly once.
        again = await flush_outbox(backend.url, token, outbox_dir)
        assert again["recovered"] == [] and again["uploaded"] == 0
        assert count_tasks(url, [task_id]) == {task_id: 1}
    finally:
        backend.stop()
