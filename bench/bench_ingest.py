"""Ingest and export benchmark (issue 6; DESIGN §4): prints one JSON object.

- ingest: POST /api/v1/rig/tasks of one 70 s task at 1 kHz (upload + parse + metrics +
  store in one transaction), through the real ASGI app, on SQLite and PostgreSQL;
  beside it, in the same run, the naive design: one INSERT per sample row.
- export: session CSV export throughput (7 tasks × 70 s) and the peak Python heap
  while streaming it (tracemalloc).

Usage: .venv/bin/python bench/bench_ingest.py [--repeats 10] [--no-postgres]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import tempfile
import time
import tracemalloc
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fastapi.testclient import TestClient  # noqa: E402
from sqlalchemy import Column, Float, Integer, MetaData, String, Table, insert  # noqa: E402

from backend.app import create_app  # noqa: E402
from backend.db.migrate import upgrade  # noqa: E402
from backend.db.session import create_db_engine  # noqa: E402
from backend.recordings.parquet import parse_recording  # noqa: E402
from backend.settings import Settings  # noqa: E402
from tests.backend.recordings import make_task_body  # noqa: E402
from tests.conftest import TEST_SECRET, create_postgres_database, drop_postgres_database  # noqa: E402
from tests.live_backend import seed_rig_and_session  # noqa: E402
from training.schemas import TaskParameters  # noqa: E402

TASK_70S = TaskParameters()  # 70 s, 8 °/s, peaks 60/75/50, d = 4°


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def bench_database(url: str, repeats: int) -> dict[str, Any]:
    upgrade(url)
    with tempfile.TemporaryDirectory(prefix="duet-bench-recordings-") as recordings:
        return _bench_database(url, repeats, Path(recordings))


def _bench_database(url: str, repeats: int, recordings_dir: Path) -> dict[str, Any]:
    # training-1: 7 tasks of 70 s per phase, what the uploads below claim to be (ingest checks).
    token, session_id = seed_rig_and_session(url, "training-1")
    settings = Settings(
        env="test", database_url=url, secret_key=TEST_SECRET, recordings_dir=recordings_dir
    )
    app = create_app(settings, bootstrap_admin=False)
    now = datetime.now(UTC)
    bodies = [
        make_task_body(
            session_id,
            params=TASK_70S,
            task_index=i % 7,
            attempt=i // 7 + 1,
            seed=i,
            started_at=(now + timedelta(seconds=i)).isoformat(),
        )
        for i in range(repeats + 1)
    ]
    ingest_ms = []
    with TestClient(app) as client:
        headers = {
            "Authorization": f"Bearer {token}",
            "Content-Type": "application/vnd.apache.parquet",
        }
        for i, (task_id, body) in enumerate(bodies):
            start = time.perf_counter()
            response = client.post(
                "/api/v1/rig/tasks",
                content=body,
                headers={
                    **headers,
                    "Idempotency-Key": task_id,
                    "X-Content-SHA256": hashlib.sha256(body).hexdigest(),
                },
            )
            elapsed = (time.perf_counter() - start) * 1e3
            assert response.status_code == 200, response.text
            if i:  # the first request warms imports and caches
                ingest_ms.append(elapsed)
        login = client.post(
            "/api/v1/auth/login", json={"email": "t@clinic.test", "password": "a-long-password"}
        )
        staff = {"Authorization": f"Bearer {login.json()['access_token']}"}
        export = bench_export(client, staff, [tid for tid, _ in bodies[1:8]])
    export_http = bench_export_http(url, recordings_dir, staff, [tid for tid, _ in bodies[1:8]])

    naive_ms = bench_naive(url, bodies[0][1])
    p50 = statistics.median(ingest_ms)
    return {
        "ingest_70s_task_ms": {
            "p50": round(p50, 1),
            "p95": round(_percentile(ingest_ms, 0.95), 1),
            "n": len(ingest_ms),
            "goal_ms": 150,
        },
        "naive_row_per_sample_ms": round(naive_ms, 1),
        "speedup_vs_naive": round(naive_ms / p50, 1),
        "goal_speedup": 20,
        "body_bytes": len(bodies[0][1]),
        "session_csv_export": export,
        "session_csv_export_over_loopback_http": export_http,
    }


def bench_naive(url: str, body: bytes) -> float:
    """One INSERT per 1 kHz sample into a wide table, in one transaction (the design we avoid)."""
    recording = parse_recording(body)
    names = list(recording.columns)
    metadata = MetaData()
    table = Table(
        "bench_naive_samples",
        metadata,
        Column("id", Integer, primary_key=True),
        Column("task_id", String(36)),
        *[Column(n, Float) for n in names],
    )
    engine = create_db_engine(url)
    metadata.create_all(engine)
    rows = [
        dict(zip(names, values, strict=True))
        for values in zip(*(recording.columns[n].tolist() for n in names), strict=True)
    ]
    try:
        start = time.perf_counter()
        with engine.begin() as conn:
            statement = insert(table)
            for row in rows:
                conn.execute(statement, {"task_id": "naive", **row})
        return (time.perf_counter() - start) * 1e3
    finally:
        metadata.drop_all(engine)
        engine.dispose()


def bench_export(
    client: TestClient, headers: dict[str, str], task_ids: list[str]
) -> dict[str, Any]:
    tracemalloc.start()
    start = time.perf_counter()
    total = 0
    for task_id in task_ids:
        with client.stream("GET", f"/api/v1/tasks/{task_id}/samples.csv", headers=headers) as r:
            for chunk in r.iter_bytes():
                total += len(chunk)
    elapsed = time.perf_counter() - start
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "tasks": len(task_ids),
        "megabytes": round(total / 1e6, 1),
        "mb_per_s": round(total / 1e6 / elapsed, 1),
        "goal_mb_per_s": 50,
        "peak_python_heap_mb": round(peak / 1e6, 1),
    }


def bench_export_http(
    url: str, recordings_dir: Path, headers: dict[str, str], task_ids: list[str]
) -> dict[str, Any]:
    """The same export from a real uvicorn server over loopback (how a browser gets it)."""
    import httpx

    from tests.live_backend import start_backend

    server = start_backend(url, recordings_dir=recordings_dir)
    try:
        start = time.perf_counter()
        total = 0
        with httpx.Client(base_url=server.url, headers=headers, timeout=60) as client:
            for task_id in task_ids:
                with client.stream("GET", f"/api/v1/tasks/{task_id}/samples.csv") as r:
                    for chunk in r.iter_bytes():
                        total += len(chunk)
        elapsed = time.perf_counter() - start
    finally:
        server.stop()
    return {
        "tasks": len(task_ids),
        "megabytes": round(total / 1e6, 1),
        "mb_per_s": round(total / 1e6 / elapsed, 1),
        "goal_mb_per_s": 50,
    }


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--no-postgres", action="store_true")
    args = parser.parse_args()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        out["sqlite"] = bench_database(f"sqlite:///{Path(tmp) / 'bench.db'}", args.repeats)
    if not args.no_postgres:
        url = create_postgres_database("duet_bench")
        try:
            out["postgresql"] = bench_database(url, args.repeats)
        finally:
            drop_postgres_database(url)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
