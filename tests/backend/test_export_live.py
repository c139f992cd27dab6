"""ZIP exports against a real uvicorn server, on SQLite and PostgreSQL (issue 12 item 3).

On SQLite every transaction used to take the write lock (BEGIN IMMEDIATE), and
the ZIP stream opened a second session while its first held that lock: 200,
a 30 s hang, a ~4 KB corrupt ZIP, and every other request stuck behind it.

No wall-clock assertion here (the 200 ms figure is measured in
bench/bench_export_concurrency.py). Instead the test holds a subject ZIP of
20 sessions *provably mid-flight* (a client with a 64 KiB receive buffer stops
reading after the first bytes, while far more than every socket buffer on the
path could hold is still to come) and shows that, meanwhile,

- GET /api/v1/health answers (a generous timeout is only a hang detector),
- a write (scheduling a session) goes through at once, and
- the paused stream holds no transaction: on PostgreSQL no transaction that
  began before the pause is still open; on SQLite a TRUNCATE checkpoint after
  that write completes, which it cannot while any reader keeps an old snapshot.

Then the ZIP is read to the end: it unzips, passes its CRC checks, and every
task CSV in it re-scores (training.cli, the researchers' offline path) to the
score stored for that task.
"""

from __future__ import annotations

import csv
import io
import json
import sqlite3
import zipfile
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from tests.backend.live_exports import RawStream, SeededSubject, seed_subject
from tests.conftest import create_postgres_database, drop_postgres_database, require
from tests.live_backend import LiveBackend, start_backend
from training import cli as training_cli

N_SESSIONS = 20
TASKS_PER_SESSION = 2  # quick-demo's two 20 s task slots: 40 CSVs, ~30 MB of ZIP
HANG_TIMEOUT_S = 20.0  # far above any healthy answer, below the old 30 s lock wait
RCVBUF = 64 * 1024


@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def live(
    request: pytest.FixtureRequest,
    tmp_path_factory: pytest.TempPathFactory,
    postgres_available: str | None,
) -> Iterator[tuple[LiveBackend, SeededSubject]]:
    """A fresh database (the live server commits for real), a server, a seeded subject."""
    from backend.db.migrate import upgrade

    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('live-export') / 'duet.db'}"
        cleanup = None
    else:
        require(postgres_available is None, postgres_available or "")
        url = create_postgres_database("duet_export")
        cleanup = url
    try:
        upgrade(url)
        server = start_backend(url)
        try:
            seeded = seed_subject(
                server.url, url, n_sessions=N_SESSIONS, tasks_per_session=TASKS_PER_SESSION
            )
            yield server, seeded
        finally:
            server.stop()
    finally:
        if cleanup is not None:
            drop_postgres_database(cleanup)


def _server_side_buffer_bound() -> int:
    """Bytes the server side can have written ahead of a client that stopped reading:
    its socket send buffer (at most tcp_wmem's max), the event loop's transport buffer
    and the one ZIP piece the stream has in hand (stream_zip yields at about 1 MiB,
    plus one CSV chunk). Generous on purpose."""
    wmem_max = int(Path("/proc/sys/net/ipv4/tcp_wmem").read_text().split()[2])
    return wmem_max + 4 * 1024 * 1024


def _db_now(database_url: str) -> object:
    """The database server's clock (PostgreSQL), to date transactions against."""
    if make_url(database_url).get_backend_name() != "postgresql":
        return None
    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            return conn.execute(text("SELECT clock_timestamp()")).scalar_one()
    finally:
        engine.dispose()


def _transactions_open_since(database_url: str, since: object) -> list[str] | None:
    """PostgreSQL: this database's transactions that began before ``since`` and are still
    open (None on SQLite). Short ones that come and go (a heartbeat sweep, a request) are
    not held across the pause and do not count."""
    if make_url(database_url).get_backend_name() != "postgresql":
        return None
    engine = create_engine(database_url)
    try:
        with engine.connect() as conn:
            rows = conn.execute(
                text(
                    "SELECT state, xact_start, query FROM pg_stat_activity "
                    "WHERE datname = :name AND pid <> pg_backend_pid() "
                    "AND xact_start IS NOT NULL AND xact_start <= :since"
                ),
                {"name": make_url(database_url).database, "since": since},
            ).all()
            return [f"{state} since {start}: {query}" for state, start, query in rows]
    finally:
        engine.dispose()


def _sqlite_checkpoint_blocked(database_url: str) -> bool | None:
    """SQLite: does a reader still hold an old snapshot? (None on PostgreSQL)

    ``PRAGMA wal_checkpoint(TRUNCATE)`` must copy every WAL frame back and reset
    the log; a reader inside a transaction that began before the last commit
    pins older frames, and the pragma then reports busy (first column 1).
    """
    parsed = make_url(database_url)
    if parsed.get_backend_name() != "sqlite":
        return None
    conn = sqlite3.connect(str(parsed.database), timeout=2.0)
    try:
        busy, _log, _done = conn.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
        return bool(busy)
    finally:
        conn.close()


def _rescored(csv_bytes: bytes, tmp_path: Path) -> dict[str, float]:
    path = tmp_path / "task.csv"
    path.write_bytes(csv_bytes)
    out = io.StringIO()
    assert training_cli.main(["metrics", str(path)], out=out) == 0
    result: dict[str, float] = json.loads(out.getvalue())
    return result


def test_subject_zip_streams_while_health_and_writes_go_on(
    live: tuple[LiveBackend, SeededSubject], tmp_path: Path
) -> None:
    server, seeded = live
    stream = RawStream(
        server.url,
        f"/api/v1/subjects/{seeded.subject_id}/export.zip",
        seeded.staff_headers,
        rcvbuf=RCVBUF,
    )
    try:
        stream.read_until(1)  # the status line, headers and the first bytes: then stop reading
        assert stream.status == 200
        read_at_pause = len(stream.body)
        rcvbuf = stream.rcvbuf  # what the kernel granted (it doubles the request)
        paused_at = _db_now(server.database_url)

        with httpx.Client(base_url=server.url, timeout=HANG_TIMEOUT_S) as other:
            health = other.get("/api/v1/health")
            assert health.status_code == 200 and health.json()["status"] == "ok"
            scheduled = other.post(
                "/api/v1/sessions",
                json={
                    "subject_id": seeded.subject_id,
                    "rig_id": seeded.rig_id,
                    "protocol_name": "quick-demo",
                },
                headers=seeded.staff_headers,
            )
            assert scheduled.status_code == 201, scheduled.text
            # A read request while the stream is paused, and the stream's own transaction
            # state: nothing open, on either database.
            listed = other.get(
                f"/api/v1/subjects/{seeded.subject_id}/sessions", headers=seeded.staff_headers
            )
            assert listed.status_code == 200 and len(listed.json()) == N_SESSIONS + 1
        assert _transactions_open_since(server.database_url, paused_at) in ([], None)
        assert _sqlite_checkpoint_blocked(server.database_url) in (False, None)

        stream.read_until(None)
    finally:
        stream.close()
    body = bytes(stream.body)
    # Mid-flight for sure: more was still to come than every buffer between the paused
    # reader and the server's generator could hold.
    assert len(body) - read_at_pause > _server_side_buffer_bound() + rcvbuf

    archive = zipfile.ZipFile(io.BytesIO(body))
    assert archive.testzip() is None  # every member's CRC checks
    names = archive.namelist()
    assert {"data-dictionary.md", "subject.json", "assessments.json", "metrics.csv"} <= set(names)
    task_csvs = [n for n in names if "/tasks/" in n and n.endswith(".csv")]
    assert len(task_csvs) == N_SESSIONS * TASKS_PER_SESSION
    # The scheduled-meanwhile session is not in this ZIP: it was planned from one snapshot.
    assert sum(n.endswith("/session.json") for n in names) == N_SESSIONS

    stored = {
        row["task_id"]: float(row["score"])
        for row in csv.DictReader(io.StringIO(archive.read("metrics.csv").decode()))
    }
    assert set(stored) == set(seeded.task_ids)
    with httpx.Client(base_url=server.url, timeout=HANG_TIMEOUT_S) as client:
        for name in task_csvs:
            task_id = next(t for t in seeded.task_ids if t[:8] == name.rsplit("-", 1)[1][:8])
            rescored = _rescored(archive.read(name), tmp_path)
            api = client.get(f"/api/v1/tasks/{task_id}", headers=seeded.staff_headers).json()
            assert rescored["score"] == pytest.approx(stored[task_id], abs=1e-6), name
            for key in ("score", "theta_bar_deg", "theta_sd_deg", "omega_sd_dps", "rom_deg"):
                assert rescored[key] == pytest.approx(api["metrics"][key], rel=1e-6, abs=1e-6), (
                    name,
                    key,
                )


def test_session_zip_unzips_and_rescores(
    live: tuple[LiveBackend, SeededSubject], tmp_path: Path
) -> None:
    server, seeded = live
    session_id = seeded.session_ids[3]
    with httpx.Client(base_url=server.url, timeout=HANG_TIMEOUT_S) as client:
        response = client.get(
            f"/api/v1/sessions/{session_id}/export.zip", headers=seeded.staff_headers
        )
        assert response.status_code == 200
        archive = zipfile.ZipFile(io.BytesIO(response.content))
        assert archive.testzip() is None
        manifest = json.loads(archive.read("session.json"))
        assert manifest["session_id"] == session_id
        rows = list(csv.DictReader(io.StringIO(archive.read("metrics.csv").decode())))
        assert len(rows) == TASKS_PER_SESSION
        for row in rows:
            (name,) = [n for n in archive.namelist() if n.endswith(f"{row['task_id'][:8]}.csv")]
            rescored = _rescored(archive.read(name), tmp_path)
            assert rescored["score"] == pytest.approx(float(row["score"]), abs=1e-6)
        # And the server is not stuck after it: the next request is answered.
        assert client.get("/api/v1/health").status_code == 200
