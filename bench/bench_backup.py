"""Recording store and backup benchmark (issue 12 item 9): prints one JSON object.

For N uploaded 20 s tasks (quick-demo, 1 kHz, the size the issue measured), on
SQLite and PostgreSQL:

- database bytes per task now that the recordings live in the store, beside
  the recording bytes per task (what each task used to add to the database);
- `backup` and `restore` wall time, and beside them, in the same run, the
  plain copy a careful operator would otherwise do: the same database
  snapshot (SQLite backup API / pg_dump) plus `shutil.copytree` of the
  recordings. The ratio is what hash-checking and the manifest cost.

Usage: .venv/bin/python bench/bench_backup.py [--tasks 40] [--no-postgres]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sqlalchemy import text  # noqa: E402

from backend.db.migrate import upgrade  # noqa: E402
from backend.db.models import Rig  # noqa: E402
from backend.db.session import create_db_engine, make_session_factory  # noqa: E402
from backend.recordings.store import FileRecordingStore  # noqa: E402
from backend.services.backups import backup, restore  # noqa: E402
from backend.services.ingest import ingest_task  # noqa: E402
from tests.backend.recordings import make_task_body  # noqa: E402
from tests.conftest import create_postgres_database, drop_postgres_database  # noqa: E402
from tests.live_backend import seed_rig_and_session  # noqa: E402


def _now() -> datetime:
    return datetime.now(UTC)


def _fill(url: str, store: FileRecordingStore, n_tasks: int) -> int:
    upgrade(url, recording_store=store)
    _token, session_id = seed_rig_and_session(url)
    engine = create_db_engine(url)
    factory = make_session_factory(engine)
    total = 0
    with factory() as session:
        rig_id = session.execute(text("SELECT id FROM rigs")).scalar_one()
    for i in range(n_tasks):
        task_id, body = make_task_body(
            session_id, task_index=i % 2, attempt=1 + i // 2, seed=i, started_at=_now().isoformat()
        )
        total += len(body)
        with factory() as session, session.begin():
            rig = session.get(Rig, rig_id)
            assert rig is not None
            ingest_task(
                session,
                rig,
                idempotency_key=task_id,
                declared_sha256=None,
                content=body,
                now=_now(),
                recordings=store,
            )
    engine.dispose()
    return total


def _database_bytes(url: str) -> int:
    engine = create_db_engine(url)
    try:
        with engine.connect() as conn:
            if url.startswith("sqlite"):
                page = conn.execute(text("PRAGMA page_size")).scalar_one()
                used = (
                    conn.execute(text("PRAGMA page_count")).scalar_one()
                    - conn.execute(text("PRAGMA freelist_count")).scalar_one()
                )
                return int(page * used)
            # Our tables with their indexes and TOAST (where the BLOBs used to go).
            return int(
                conn.execute(
                    text(
                        "SELECT sum(pg_total_relation_size(c.oid)) FROM pg_class c"
                        " JOIN pg_namespace n ON n.oid = c.relnamespace"
                        " WHERE n.nspname = current_schema() AND c.relkind = 'r'"
                    )
                ).scalar_one()
            )
    finally:
        engine.dispose()


def _plain_copy(url: str, store_dir: Path, dest: Path) -> float:
    start = time.perf_counter()
    dest.mkdir()
    if url.startswith("sqlite"):
        live = sqlite3.connect(url.removeprefix("sqlite:///"))
        copy = sqlite3.connect(dest / "db.sqlite3")
        live.backup(copy)
        copy.close()
        live.close()
    else:
        libpq_url = url.replace("postgresql+psycopg://", "postgresql://")
        subprocess.run(
            ["pg_dump", "--format=custom", f"--file={dest / 'db.pgdump'}", f"--dbname={libpq_url}"],
            check=True,
        )
    shutil.copytree(store_dir, dest / "recordings")  # no hashing, no fsync: the floor
    return time.perf_counter() - start


def bench(url: str, target_url: str, n_tasks: int, tmp: Path) -> dict[str, Any]:
    store = FileRecordingStore(tmp / "recordings")
    recording_bytes = _fill(url, store, n_tasks)
    db_bytes = _database_bytes(url)
    plain_s, backup_s = [], []
    for round_ in range(3):  # alternate, so drift on a shared machine hits both sides
        plain_s.append(_plain_copy(url, store.root, tmp / f"plain-{round_}"))
        start = time.perf_counter()
        backup(url, store, tmp / f"backup-{round_}", now=_now)
        backup_s.append(time.perf_counter() - start)
    start = time.perf_counter()
    restore(tmp / "backup-0", target_url, FileRecordingStore(tmp / "restored"))
    restore_s = time.perf_counter() - start
    best_plain, best_backup = min(plain_s), min(backup_s)
    return {
        "tasks": n_tasks,
        "recording_bytes_per_task": round(recording_bytes / n_tasks),
        "database_bytes_per_task": round(db_bytes / n_tasks),
        "backup_s": round(best_backup, 3),
        "plain_snapshot_and_copy_s": round(best_plain, 3),
        "backup_over_plain_copy": round(best_backup / best_plain, 2),
        "restore_s": round(restore_s, 3),
        "backup_mb_per_s": round(recording_bytes / 1e6 / best_backup, 1),
    }


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--tasks", type=int, default=40)
    parser.add_argument("--no-postgres", action="store_true")
    args = parser.parse_args()
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        out["sqlite"] = bench(
            f"sqlite:///{base / 'live.db'}", f"sqlite:///{base / 'new.db'}", args.tasks, base
        )
    if not args.no_postgres:
        live = create_postgres_database("duet_bench")
        target = create_postgres_database("duet_bench")
        try:
            with tempfile.TemporaryDirectory() as tmp:
                out["postgresql"] = bench(live, target, args.tasks, Path(tmp))
        finally:
            drop_postgres_database(live)
            drop_postgres_database(target)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
