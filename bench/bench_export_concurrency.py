"""Subject ZIP export under concurrent dashboard reads (issue 12): prints ONE JSON object.

Per database (SQLite and PostgreSQL, one after the other in one run), against a
real uvicorn server on loopback in its own process (as deployed: the clients'
Python does not share the server's GIL), with a subject of 20 sessions × 2 task
recordings of 20 s at 1 kHz uploaded the way a rig sends them:

- dashboard reads (GET /subjects/{id}/progress and /sessions/{id}/report, one
  client in a loop) and GET /health, in alternating blocks: while a subject ZIP
  streams (a second client reading it at full speed) and without it, the same
  number of requests each; p95 of each side and their ratio.
  Goal: p95 during the export ≤ 2 × p95 without it; health during the export
  ≤ 200 ms (issue 12 item 3).
- ZIP throughput: the subject ZIP downloaded alone (no concurrent reads), against
  the same ZIP's CSV members produced in one process by pyarrow and zipfile alone
  (Parquet bytes → pyarrow table → degrees → pyarrow CSV writer → zipfile member,
  the same deflate level, ZIP_COMPRESSLEVEL), the two alternated.
  Goal: server ≥ 50 % of that.

Figures are wall-clock on a noisy shared VM: read the ratios, which are measured
side by side in one run.

    .venv/bin/python bench/bench_export_concurrency.py [--rounds 3] [--no-postgres]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402
import pyarrow as pa  # noqa: E402
import pyarrow.compute as pc  # noqa: E402
import pyarrow.csv as pacsv  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from backend.db.migrate import upgrade  # noqa: E402
from backend.services.exports import ZIP_COMPRESSLEVEL  # noqa: E402
from contracts.recording import CHANNELS  # noqa: E402
from tests.backend.live_exports import SeededSubject, seed_subject  # noqa: E402
from tests.conftest import (  # noqa: E402
    TEST_SECRET,
    create_postgres_database,
    drop_postgres_database,
)
from tests.live_backend import free_port  # noqa: E402

N_SESSIONS, TASKS_PER_SESSION = 20, 2
GOAL_P95_RATIO, GOAL_HEALTH_MS, GOAL_THROUGHPUT = 2.0, 200.0, 0.5


def _p(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def _summary(values: list[float]) -> dict[str, float]:
    return {
        "n": len(values),
        "p50_ms": round(_p(values, 0.5), 2),
        "p95_ms": round(_p(values, 0.95), 2),
        "max_ms": round(max(values), 2),
    }


def baseline_zip(bodies: list[bytes]) -> tuple[int, int]:
    """The task CSVs written by pyarrow and zipfile alone; returns (zip bytes, csv bytes)."""
    sink = io.BytesIO()
    csv_bytes = 0
    with zipfile.ZipFile(
        sink, mode="w", compression=zipfile.ZIP_DEFLATED, compresslevel=ZIP_COMPRESSLEVEL
    ) as archive:
        for i, body in enumerate(bodies):
            table = pq.read_table(pa.BufferReader(body))
            names, arrays = [], []
            for channel in CHANNELS:
                if channel.name not in table.column_names:
                    continue
                column = table.column(channel.name)
                if not channel.required and pc.all(pc.is_nan(column)).as_py():
                    continue
                if channel.export_scale != 1.0:
                    column = pc.multiply(column, channel.export_scale)
                names.append(channel.export_name or channel.name)
                arrays.append(column)
            with archive.open(f"task-{i}.csv", mode="w", force_zip64=True) as member:
                pacsv.write_csv(pa.table(arrays, names=names), member)
            csv_bytes += archive.getinfo(f"task-{i}.csv").file_size
    return len(sink.getvalue()), csv_bytes


def _download(url: str, headers: dict[str, str], out: dict[str, Any]) -> None:
    start = time.perf_counter()
    total = 0
    with (
        httpx.Client(headers=headers, timeout=300) as client,
        client.stream("GET", url) as response,
    ):
        response.raise_for_status()
        chunks = []
        for chunk in response.iter_bytes():
            total += len(chunk)
            chunks.append(chunk)
    out["seconds"] = time.perf_counter() - start
    out["bytes"] = total
    out["body"] = b"".join(chunks)


def _read_block(
    client: httpx.Client,
    seeded: SeededSubject,
    n: int | None,
    until: threading.Event | None,
    reads: list[float],
    health: list[float],
) -> int:
    """Dashboard reads (and a health check after each pair) until n requests or ``until``."""
    done = 0
    while (n is None or done < n) and not (until is not None and until.is_set()):
        session_id = seeded.session_ids[done % len(seeded.session_ids)]
        for path in (
            f"/api/v1/subjects/{seeded.subject_id}/progress",
            f"/api/v1/sessions/{session_id}/report",
        ):
            start = time.perf_counter()
            response = client.get(path)
            reads.append((time.perf_counter() - start) * 1e3)
            assert response.status_code == 200, response.text
        start = time.perf_counter()
        assert client.get("/api/v1/health").status_code == 200
        health.append((time.perf_counter() - start) * 1e3)
        done += 1
    return done


def _export_block(
    client: httpx.Client,
    seeded: SeededSubject,
    zip_url: str,
    reads: list[float],
    health: list[float],
) -> tuple[int, dict[str, Any]]:
    """Dashboard reads while a second client downloads the subject ZIP, until it is done."""
    out: dict[str, Any] = {}
    finished = threading.Event()

    def run() -> None:
        try:
            _download(zip_url, seeded.staff_headers, out)
        finally:
            finished.set()

    thread = threading.Thread(target=run)
    thread.start()
    n = _read_block(client, seeded, None, finished, reads, health)
    thread.join()
    return n, out


_SERVE = """
import sys, uvicorn
from backend.app import create_app
from backend.settings import Settings
settings = Settings(env="test", database_url=sys.argv[1], secret_key=sys.argv[2],
                    recordings_dir=sys.argv[3])
uvicorn.run(create_app(settings, bootstrap_admin=False), host="127.0.0.1",
            port=int(sys.argv[4]), log_level="warning")
"""


def start_server(url: str, recordings_dir: Path) -> tuple[subprocess.Popen[bytes], str]:
    """uvicorn serving the app in a process of its own; returns it and its base URL."""
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-c", _SERVE, url, TEST_SECRET, str(recordings_dir), str(port)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(f"{base}/api/v1/health", timeout=2).status_code == 200:
                return proc, base
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            raise RuntimeError("backend did not start")
        time.sleep(0.1)


def bench_database(url: str, rounds: int) -> dict[str, Any]:
    upgrade(url)
    with tempfile.TemporaryDirectory(prefix="duet-bench-recordings-") as recordings:
        proc, base = start_server(url, Path(recordings))
        try:
            return _bench(url, base, rounds)
        finally:
            proc.terminate()
            proc.wait(timeout=30)


def _bench(url: str, base: str, rounds: int) -> dict[str, Any]:
    seeded = seed_subject(
        base,
        url,
        n_sessions=N_SESSIONS,
        tasks_per_session=TASKS_PER_SESSION,
        keep_bodies=True,
    )
    zip_url = f"{base}/api/v1/subjects/{seeded.subject_id}/export.zip"
    reads_with: list[float] = []
    reads_without: list[float] = []
    health_with: list[float] = []
    health_without: list[float] = []
    server_s: list[float] = []
    during_s: list[float] = []
    local_s: list[float] = []
    zip_bytes = csv_bytes = 0
    with httpx.Client(base_url=base, headers=seeded.staff_headers, timeout=60) as client:
        _read_block(client, seeded, 5, None, [], [])  # warm caches, imports, pools
        warm: dict[str, Any] = {}
        _download(zip_url, seeded.staff_headers, warm)
        with zipfile.ZipFile(io.BytesIO(warm["body"])) as archive:
            server_csv = sum(i.file_size for i in archive.infolist() if "/tasks/" in i.filename)
        n = 8
        for r in range(rounds):
            if r % 2 == 0:
                n, out = _export_block(client, seeded, zip_url, reads_with, health_with)
                _read_block(client, seeded, n, None, reads_without, health_without)
            else:
                _read_block(client, seeded, n, None, reads_without, health_without)
                n, out = _export_block(client, seeded, zip_url, reads_with, health_with)
            during_s.append(out["seconds"])
            # throughput: the server's ZIP alone, then the same files by pyarrow +
            # zipfile alone in this process, alternated
            alone: dict[str, Any] = {}
            _download(zip_url, seeded.staff_headers, alone)
            server_s.append(alone["seconds"])
            zip_bytes = alone["bytes"]
            start = time.perf_counter()
            _local_zip, csv_bytes = baseline_zip(seeded.bodies)
            local_s.append(time.perf_counter() - start)
    p95_with = _p(reads_with, 0.95)
    p95_without = _p(reads_without, 0.95)
    server_best, local_best = min(server_s), min(local_s)
    return {
        "tasks": len(seeded.task_ids),
        "zip_megabytes": round(zip_bytes / 1e6, 1),
        "csv_megabytes": round(server_csv / 1e6, 1),
        "csv_megabytes_baseline": round(csv_bytes / 1e6, 1),
        "dashboard_reads_without_export": _summary(reads_without),
        "dashboard_reads_during_export": _summary(reads_with),
        "p95_ratio_during_vs_without": round(p95_with / p95_without, 2),
        "goal_p95_ratio_max": GOAL_P95_RATIO,
        "health_without_export": _summary(health_without),
        "health_during_export": _summary(health_with),
        "goal_health_during_export_ms": GOAL_HEALTH_MS,
        "zip_seconds_server_during_reads": [round(s, 3) for s in during_s],
        "zip_seconds_server": [round(s, 3) for s in server_s],
        "zip_seconds_pyarrow_zipfile": [round(s, 3) for s in local_s],
        "zip_csv_mb_per_s_server": round(server_csv / 1e6 / server_best, 1),
        "zip_csv_mb_per_s_pyarrow_zipfile": round(csv_bytes / 1e6 / local_best, 1),
        "throughput_ratio": round(local_best / server_best, 2),
        "goal_throughput_ratio_min": GOAL_THROUGHPUT,
    }


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--no-postgres", action="store_true")
    args = parser.parse_args()
    out: dict[str, Any] = {
        "subject": {"sessions": N_SESSIONS, "tasks_per_session": TASKS_PER_SESSION}
    }
    with tempfile.TemporaryDirectory() as tmp:
        out["sqlite"] = bench_database(f"sqlite:///{Path(tmp) / 'bench.db'}", args.rounds)
    if not args.no_postgres:
        url = create_postgres_database("duet_bench_export")
        try:
            out["postgresql"] = bench_database(url, args.rounds)
        finally:
            drop_postgres_database(url)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
