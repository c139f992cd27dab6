"""Benchmark of the dashboards API (issue 8): prints ONE JSON object.

Seeds 200 subjects × 24 sessions × 14 task attempts (67 200 rows, inserted in bulk
without recordings) into a temp SQLite file and a temp PostgreSQL database, then
times the endpoints through the ASGI app in-process (Starlette TestClient, Bearer
token), end to end (routing, auth, queries, statistics, JSON):

- GET /subjects/{id}/progress      goal p95 <= 50 ms
- GET /sessions/{id}/report        goal p95 <= 100 ms
- GET /cohorts/compare (100 vs 100 subjects) goal p95 <= 200 ms

Index variants, one after the other in one run on the same data: "migrated" (the
schema as migrated, with 0003's covering index ix_task_attempts_scored_metrics),
"no_covering_index" (that index dropped: only ix_task_attempts_session_order, which
leads with session_id, is left), and "no_task_index_at_all" (both dropped: every
per-session lookup scans task_attempts). Figures are wall-clock on a noisy shared
VM: compare ratios.

    .venv/bin/python bench/bench_dashboards.py [--quick]
"""

from __future__ import annotations

import json
import os
import platform
import random
import statistics
import sys
import tempfile
import time
import uuid
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from sqlalchemy import bindparam, create_engine, insert, text

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from backend.app import create_app
from backend.db.migrate import upgrade
from backend.db.models import (
    Rig,
    SessionPhase,
    Subject,
    TaskAttempt,
    TrainingSession,
)
from backend.db.session import create_db_engine, make_session_factory
from backend.services.users import create_user
from backend.settings import Settings

N_SUBJECTS, N_SESSIONS, N_TASKS = 200, 24, 14
GOALS_MS = {"progress": 50.0, "report": 100.0, "cohort": 200.0}
POSTGRES_ADMIN_URL = os.environ.get(
    "DUET_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
)
SECRET = "bench-secret-key-not-for-production"
PASSWORD = "bench-password-123"
MODES = ("active-assisted", "active-resisted")


def seed(engine: Any, rng: random.Random) -> dict[str, Any]:
    t0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)
    with engine.begin() as conn:
        conn.execute(insert(Rig), [{"name": "bench-rig", "token_hash": "b" * 64, "created_at": t0}])
        rig_id = conn.execute(text("SELECT id FROM rigs")).scalar_one()
        subjects = [
            {
                "code": f"B-{i:04d}",
                "group_label": "robot" if i % 2 == 0 else "control",
                "created_at": t0,
                "updated_at": t0,
            }
            for i in range(N_SUBJECTS)
        ]
        conn.execute(insert(Subject), subjects)
        subject_ids = [r[0] for r in conn.execute(text("SELECT id FROM subjects ORDER BY id"))]
        session_ids: list[str] = []
        for sid in subject_ids:
            gain = rng.uniform(0.2, 1.2)
            sessions, phases, attempts = [], [], []
            for k in range(N_SESSIONS):
                ts_id = str(uuid.uuid4())
                start = t0 + timedelta(days=2 * k, minutes=sid)
                sessions.append(
                    {
                        "id": ts_id,
                        "subject_id": sid,
                        "rig_id": rig_id,
                        "protocol_name": "training-1",
                        "protocol_spec": {"name": "training-1", "phases": []},
                        "position_limits": {
                            "theta_1_min_deg": 0,
                            "theta_1_max_deg": 90,
                            "theta_2_min_deg": 0,
                            "theta_2_max_deg": 90,
                        },
                        "status": "completed",
                        "created_at": start,
                        "started_at": start,
                        "ended_at": start + timedelta(minutes=30),
                    }
                )
                for p, mode in enumerate(MODES):
                    phases.append(
                        {
                            "session_id": ts_id,
                            "phase_index": p,
                            "name": mode,
                            "mode": mode,
                            "direction": "left-to-right",
                            "pattern": "bimanual",
                            "task_count": 6,
                        }
                    )
                    for j in range(N_TASKS // 2):
                        practice = j == 0
                        score = min(100.0, 45 + gain * k + rng.gauss(0, 6))
                        e = max(0.05, 3 - 0.05 * gain * k + rng.gauss(0, 0.4))
                        attempts.append(
                            {
                                "id": str(uuid.uuid4()),
                                "session_id": ts_id,
                                "phase_index": p,
                                "task_index": 0 if practice else j - 1,
                                "attempt": 1,
                                "kind": "practice" if practice else "task",
                                "status": "completed",
                                "fault_reason": None,
                                "mode": mode,
                                "direction": "left-to-right",
                                "pattern": "bimanual",
                                "measured_side": 2,
                                "parameters": {
                                    "speed_dps": 8,
                                    "peaks_deg": [60, 75, 50],
                                    "band_width_deg": 4,
                                    "duration_s": 70,
                                },
                                "started_at": start + timedelta(seconds=100 * (p * 7 + j)),
                                "duration_s": 70.0,
                                "sample_count": 70000,
                                "passed": score >= 60,
                                "score": score,
                                "theta_bar_deg": e / 3,
                                "theta_sd_deg": e,
                                "omega_sd_dps": 2 * e + rng.gauss(0, 0.2),
                                "theta_md_deg": e,
                                "omega_md_dps": e,
                                "theta_rms_deg": e,
                                "max_gap_deg": 1.0,
                                "max_gap_dps": 2.0,
                                "rom_deg": 60 + rng.gauss(0, 3),
                                "travel_deg": 300 + rng.gauss(0, 10),
                                "efficiency_index": 0.5 + rng.gauss(0, 0.05),
                                "events": [
                                    {"t_s": 0.0, "kind": "beep", "detail": {"at": "start"}},
                                    {"t_s": 70.0, "kind": "beep", "detail": {"at": "end"}},
                                ],
                                "body_sha256": "0" * 64,
                                "received_at": start,
                            }
                        )
                session_ids.append(ts_id)
            conn.execute(insert(TrainingSession), sessions)
            conn.execute(insert(SessionPhase), phases)
            conn.execute(insert(TaskAttempt), attempts)
    return {"subject_ids": subject_ids, "session_ids": session_ids}


def timed(fn: Callable[[], Any], repeat: int, warmup: int = 3) -> dict[str, float]:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    samples.sort()
    return {
        "median_ms": round(statistics.median(samples), 2),
        "p95_ms": round(samples[int(0.95 * (len(samples) - 1))], 2),
        "runs": repeat,
    }


def measure(url: str, ids: dict[str, Any], rng: random.Random, quick: bool) -> dict[str, Any]:
    from fastapi.testclient import TestClient

    engine = create_db_engine(url)
    factory = make_session_factory(engine)
    with factory() as session, session.begin():
        create_user(
            session,
            email=f"bench-{uuid.uuid4().hex[:6]}@duet.test",
            password=PASSWORD,
            role="therapist",
        )
        email = session.execute(
            text("SELECT email FROM users ORDER BY id DESC LIMIT 1")
        ).scalar_one()
    app = create_app(
        Settings(env="test", database_url=url, secret_key=SECRET),
        engine=engine,
        session_factory=factory,
        bootstrap_admin=False,
    )
    n = 20 if quick else 100
    out: dict[str, Any] = {}
    with TestClient(app) as client:
        token = client.post(
            "/api/v1/auth/login", json={"email": email, "password": PASSWORD}
        ).json()["access_token"]
        client.cookies.clear()
        headers = {"Authorization": f"Bearer {token}"}

        def get(path: str, **params: Any) -> None:
            r = client.get(path, params=params, headers=headers)
            assert r.status_code == 200, (path, r.status_code, r.text[:300])

        subjects, sessions = ids["subject_ids"], ids["session_ids"]
        out["progress"] = timed(lambda: get(f"/api/v1/subjects/{rng.choice(subjects)}/progress"), n)
        out["progress_filtered"] = timed(
            lambda: get(
                f"/api/v1/subjects/{rng.choice(subjects)}/progress", mode="active-resisted"
            ),
            n,
        )
        out["report"] = timed(lambda: get(f"/api/v1/sessions/{rng.choice(sessions)}/report"), n)
        out["cohort"] = timed(
            lambda: get(
                "/api/v1/cohorts/compare", a_group="robot", b_group="control", metric="theta_sd_deg"
            ),
            max(5, n // 2),
        )
    engine.dispose()
    return out


def _analyze(url: str, sql: str | None = None) -> None:
    # VACUUM ANALYZE (PostgreSQL) sets the visibility map, as autovacuum does in steady
    # state, so index-only scans are possible; SQLite needs only ANALYZE.
    engine = create_engine(url, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        if sql:
            conn.execute(text(sql))
        conn.execute(text("VACUUM ANALYZE" if url.startswith("postgresql") else "ANALYZE"))
    engine.dispose()


_SUMMARY_SQL = """
CREATE TABLE bench_session_summaries AS
SELECT ts.subject_id AS subject_id, ts.id AS session_id, ts.created_at AS created_at,
       count(*) AS n, avg(ta.score) AS score, avg(ta.theta_bar_deg) AS theta_bar_deg,
       avg(ta.theta_sd_deg) AS theta_sd_deg, avg(ta.omega_sd_dps) AS omega_sd_dps
FROM training_sessions ts JOIN task_attempts ta ON ta.session_id = ts.id
WHERE ta.kind = 'task' AND ta.status = 'completed'
GROUP BY ts.id
"""


def aggregate_only(url: str, ids: dict[str, Any], quick: bool) -> dict[str, Any]:
    """The cohort's database part alone: the live per-session aggregate over 67 200
    attempts (as the repository runs it) vs reading a precomputed per-session summary
    table (what an ingest-maintained aggregate would give; not in the app)."""
    from backend.db.repositories.dashboards import DashboardRepository

    engine = create_db_engine(url)
    factory = make_session_factory(engine)
    subjects = ids["subject_ids"]
    metrics = ["score", "theta_bar_deg", "theta_sd_deg", "omega_sd_dps"]
    n = 10 if quick else 30
    with factory() as session:
        live = timed(lambda: DashboardRepository(session).session_means(subjects, metrics), n)
    with engine.begin() as conn:
        conn.execute(text(_SUMMARY_SQL))
        conn.execute(text("CREATE INDEX ix_bench_summ ON bench_session_summaries (subject_id)"))
    _analyze(url)
    select_sql = text(
        "SELECT subject_id, session_id, n, score, theta_bar_deg, theta_sd_deg, omega_sd_dps "
        "FROM bench_session_summaries WHERE subject_id IN :ids ORDER BY subject_id, created_at"
    ).bindparams(bindparam("ids", expanding=True))
    with engine.connect() as conn:
        pre = timed(lambda: conn.execute(select_sql, {"ids": subjects}).all(), n)
    with engine.begin() as conn:
        conn.execute(text("DROP TABLE bench_session_summaries"))
    engine.dispose()
    return {"live_aggregate": live, "precomputed_summary_table": pre}


def variants(url: str, ids: dict[str, Any], quick: bool) -> dict[str, Any]:
    """Same data, three index sets, measured one after the other in this run."""
    rng = random.Random(7)
    _analyze(url)
    result = {"migrated": measure(url, ids, rng, quick)}
    result["cohort_database_part"] = aggregate_only(url, ids, quick)
    _analyze(url, "DROP INDEX ix_task_attempts_scored_metrics")
    result["no_covering_index"] = measure(url, ids, rng, quick)
    _analyze(url, "DROP INDEX ix_task_attempts_session_order")
    result["no_task_index_at_all"] = measure(url, ids, rng, quick)
    return result


def sqlite_run(quick: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        upgrade(url)
        engine = create_db_engine(url)
        t0 = time.perf_counter()
        ids = seed(engine, random.Random(1))
        engine.dispose()
        seconds = time.perf_counter() - t0
        return {"seed_s": round(seconds, 1), **variants(url, ids, quick)}


def postgres_run(quick: bool) -> dict[str, Any]:
    name = f"duet_bench_{uuid.uuid4().hex[:10]}"
    try:
        admin = create_engine(
            POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT", connect_args={"connect_timeout": 3}
        )
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    except Exception as exc:
        return {"skipped": f"PostgreSQL not reachable: {type(exc).__name__}"}
    url = POSTGRES_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    try:
        upgrade(url)
        engine = create_db_engine(url)
        t0 = time.perf_counter()
        ids = seed(engine, random.Random(1))
        engine.dispose()
        seconds = time.perf_counter() - t0
        return {"seed_s": round(seconds, 1), **variants(url, ids, quick)}
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def main() -> None:
    quick = "--quick" in sys.argv
    results = {"sqlite": sqlite_run(quick), "postgresql": postgres_run(quick)}
    verdict = {}
    for db, res in results.items():
        if "migrated" not in res:
            continue
        for key, goal in GOALS_MS.items():
            p95 = res["migrated"][key]["p95_ms"]
            verdict[f"{db}.{key}"] = {"p95_ms": p95, "goal_ms": goal, "ok": p95 <= goal}
    print(
        json.dumps(
            {
                "bench": "dashboards",
                "seeded": {
                    "subjects": N_SUBJECTS,
                    "sessions_per_subject": N_SESSIONS,
                    "attempts_per_session": N_TASKS,
                    "attempts": N_SUBJECTS * N_SESSIONS * N_TASKS,
                },
                "python": platform.python_version(),
                "goals": verdict,
                "results": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
