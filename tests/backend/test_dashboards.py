"""Dashboards on a seeded database (SQLite and PostgreSQL): every aggregate hand-checked.

Rows are inserted directly (metrics chosen, no recordings) so the expected numbers are
simple: see each test's comment for the arithmetic.
"""

from __future__ import annotations

import csv
import io
import math
import uuid
from datetime import UTC, datetime, timedelta
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from backend.db.models import Rig, SessionPhase, Subject, TaskAttempt, TrainingSession

T0 = datetime(2026, 3, 1, 9, 0, tzinfo=UTC)
PHASE_METRICS = ("theta_bar_deg", "theta_sd_deg", "omega_sd_dps")


def add_rig(db: Session, name: str = "rig-dash") -> Rig:
    rig = Rig(name=name, token_hash=uuid.uuid4().hex * 2)
    db.add(rig)
    db.flush()
    return rig


def add_subject(db: Session, code: str, group: str | None = None) -> Subject:
    subject = Subject(code=code, group_label=group)
    db.add(subject)
    db.flush()
    return subject


def add_session(
    db: Session, subject: Subject, rig: Rig, day: int, phases: list[tuple[str, str, str]]
) -> TrainingSession:
    ts = TrainingSession(
        id=str(uuid.uuid4()),
        subject_id=subject.id,
        rig_id=rig.id,
        protocol_name="test",
        protocol_spec={"name": "test", "phases": []},
        position_limits={},
        status="completed",
        created_at=T0 + timedelta(days=day),
        started_at=T0 + timedelta(days=day),
    )
    db.add(ts)
    db.flush()
    for i, (mode, direction, pattern) in enumerate(phases):
        db.add(
            SessionPhase(
                session_id=ts.id,
                phase_index=i,
                name=f"phase {i}",
                mode=mode,
                direction=direction,
                pattern=pattern,
                task_count=2,
            )
        )
    db.flush()
    return ts


def add_attempt(
    db: Session,
    ts: TrainingSession,
    *,
    phase: int = 0,
    task: int = 0,
    attempt: int = 1,
    kind: str = "task",
    status: str = "completed",
    score: float | None = 50.0,
    theta: tuple[float, float, float] = (1.0, 2.0, 3.0),
    mode: str = "active-assisted",
    direction: str = "left-to-right",
    pattern: str = "bimanual",
    offset_s: float = 0.0,
    events: list[dict[str, Any]] | None = None,
    fault_reason: str | None = None,
) -> TaskAttempt:
    assert ts.started_at is not None
    row = TaskAttempt(
        id=str(uuid.uuid4()),
        session_id=ts.id,
        phase_index=phase,
        task_index=task,
        attempt=attempt,
        kind=kind,
        status=status,
        fault_reason=fault_reason,
        mode=mode,
        direction=direction,
        pattern=pattern,
        measured_side=2,
        parameters={},
        started_at=ts.started_at + timedelta(seconds=offset_s),
        duration_s=20.0,
        sample_count=20000,
        passed=None if score is None or status != "completed" else score >= 60,
        score=score,
        theta_bar_deg=theta[0],
        theta_sd_deg=theta[1],
        omega_sd_dps=theta[2],
        rom_deg=30.0,
        travel_deg=100.0,
        efficiency_index=0.5,
        events=events or [],
        body_sha256="0" * 64,
    )
    db.add(row)
    db.flush()
    return row


@pytest.fixture
def progress_subject(db_session: Session) -> dict[str, Any]:
    """Three sessions. Session k (1..3), phase 0 (assisted): task 0 scores 40+10k with
    θ = (3, 4, 5) − 0.5k, task 1 scores 60+10k with θ = (2, 3, 4) − 0.5k → session mean
    score 50+10k = 60, 70, 80. Each session also has a practice run (score 0) and an
    aborted attempt (score 0), both excluded. Session 3 adds a resisted phase 1 with one
    task scoring 10 (so unfiltered session 3 mean = (70+90+10)/3 = 56.67)."""
    rig = add_rig(db_session)
    subject = add_subject(db_session, "P-1", "robot")
    sessions = []
    for k in (1, 2, 3):
        phases = [("active-assisted", "left-to-right", "bimanual")]
        if k == 3:
            phases.append(("active-resisted", "right-to-left", "bimanual"))
        ts = add_session(db_session, subject, rig, k, phases)
        d = 0.5 * k
        add_attempt(db_session, ts, kind="practice", score=0.0, offset_s=0)
        add_attempt(
            db_session, ts, task=0, score=40 + 10 * k, theta=(3 - d, 4 - d, 5 - d), offset_s=60
        )
        add_attempt(
            db_session,
            ts,
            task=1,
            status="aborted",
            score=0.0,
            offset_s=120,
            fault_reason="position limit",
        )
        add_attempt(
            db_session,
            ts,
            task=1,
            attempt=2,
            score=60 + 10 * k,
            theta=(2 - d, 3 - d, 4 - d),
            offset_s=180,
        )
        if k == 3:
            add_attempt(
                db_session,
                ts,
                phase=1,
                task=0,
                score=10.0,
                mode="active-resisted",
                direction="right-to-left",
                offset_s=300,
            )
        sessions.append(ts)
    db_session.commit()
    return {"subject": subject, "sessions": sessions}


def test_progress_session_scalars_fit_and_improvement(
    client: TestClient, therapist_headers: dict[str, str], progress_subject: dict[str, Any]
) -> None:
    sid = progress_subject["subject"].id
    r = client.get(
        f"/api/v1/subjects/{sid}/progress",
        params={"mode": "active-assisted"},
        headers=therapist_headers,
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert [s["session_number"] for s in body["sessions"]] == [1, 2, 3]
    assert [s["values"]["score"] for s in body["sessions"]] == [60, 70, 80]
    assert [s["n_tasks"] for s in body["sessions"]] == [2, 2, 2]  # practice + aborted excluded
    # θ̄ session means: (3−d + 2−d)/2 = 2.5 − 0.5k → 2.0, 1.5, 1.0
    assert [s["values"]["theta_bar_deg"] for s in body["sessions"]] == [2.0, 1.5, 1.0]
    trends = {t["metric"]: t for t in body["trends"]}
    # score: 60, 70, 80 at 1, 2, 3 → slope 10, intercept 50, I = (80 − 60)/60·100
    assert trends["score"]["slope"] == pytest.approx(10)
    assert trends["score"]["intercept"] == pytest.approx(50)
    assert trends["score"]["relative_improvement_pct"] == pytest.approx(100 / 3)
    # θ̄: 2.0 → 1.0 → I = −50 %
    assert trends["theta_bar_deg"]["relative_improvement_pct"] == pytest.approx(-50)
    assert body["available"]["mode"] == ["active-assisted", "active-resisted"]
    assert "practice" in body["definition"]
    assert len(body["tasks"]) == 6


def test_progress_without_filter_and_phase_effects(
    client: TestClient, therapist_headers: dict[str, str], progress_subject: dict[str, Any]
) -> None:
    sid = progress_subject["subject"].id
    body = client.get(f"/api/v1/subjects/{sid}/progress", headers=therapist_headers).json()
    assert body["sessions"][2]["values"]["score"] == pytest.approx(170 / 3)
    # Phase effect (LI Table VI): first = task 0, last = task 1 (attempt 2): change = −1 each
    effects = [e for e in body["phase_effects"] if e["phase_index"] == 0]
    assert len(effects) == 3
    for e in effects:
        assert e["change"] == {k: pytest.approx(-1.0) for k in PHASE_METRICS}
    # The resisted phase has one task index: no effect.
    assert not [e for e in body["phase_effects"] if e["phase_index"] == 1]
    summary = {s["mode"]: s for s in body["phase_summary"]}
    assert summary["active-assisted"]["n"] == 3
    # first θ̄ over sessions: 3 − 0.5k → 2.5, 2.0, 1.5 → mean 2.0
    assert summary["active-assisted"]["first_mean"]["theta_bar_deg"] == pytest.approx(2.0)
    assert summary["active-assisted"]["change_mean"]["omega_sd_dps"] == pytest.approx(-1.0)


def test_progress_filters_to_one_session_explains(
    client: TestClient, therapist_headers: dict[str, str], progress_subject: dict[str, Any]
) -> None:
    sid = progress_subject["subject"].id
    body = client.get(
        f"/api/v1/subjects/{sid}/progress",
        params={"mode": "active-resisted"},
        headers=therapist_headers,
    ).json()
    assert [s["session_number"] for s in body["sessions"]] == [3]  # numbering kept
    trend = next(t for t in body["trends"] if t["metric"] == "score")
    assert trend["relative_improvement_pct"] is None and "two sessions" in trend["note"]
    none = client.get(
        f"/api/v1/subjects/{sid}/progress",
        params={"pattern": "unilateral"},
        headers=therapist_headers,
    ).json()
    assert none["sessions"] == [] and "match" in none["note"]


def test_progress_subject_without_sessions(
    client: TestClient, therapist_headers: dict[str, str], db_session: Session
) -> None:
    subject = add_subject(db_session, "EMPTY-1")
    db_session.commit()
    r = client.get(f"/api/v1/subjects/{subject.id}/progress", headers=therapist_headers)
    assert r.status_code == 200
    body = r.json()
    assert body["sessions"] == [] and body["tasks"] == [] and "no completed" in body["note"]
    assert all(t["slope"] is None and t["note"] for t in body["trends"])
    assert (
        client.get("/api/v1/subjects/999999/progress", headers=therapist_headers).status_code == 404
    )


def test_progress_zero_first_value_gives_null_improvement(
    client: TestClient, therapist_headers: dict[str, str], db_session: Session
) -> None:
    rig = add_rig(db_session, "rig-zero")
    subject = add_subject(db_session, "ZERO-1")
    for day, score in ((1, 0.0), (2, 0.0)):
        ts = add_session(db_session, subject, rig, day, [("active-assisted", "l", "b")])
        add_attempt(db_session, ts, score=score)
    db_session.commit()
    body = client.get(f"/api/v1/subjects/{subject.id}/progress", headers=therapist_headers).json()
    trend = next(t for t in body["trends"] if t["metric"] == "score")
    assert trend["slope"] == 0 and trend["relative_improvement_pct"] is None
    assert "undefined" in trend["note"]


def test_session_report(
    client: TestClient, therapist_headers: dict[str, str], progress_subject: dict[str, Any]
) -> None:
    ts = progress_subject["sessions"][2]
    r = client.get(f"/api/v1/sessions/{ts.id}/report", headers=therapist_headers)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["subject_code"] == "P-1"
    assert [p["phase_index"] for p in body["phases"]] == [0, 1]
    assert len(body["phases"][0]["attempts"]) == 4  # practice, task 0, aborted, retry
    assert body["phases"][0]["effect"]["change"]["theta_bar_deg"] == pytest.approx(-1.0)
    assert body["phases"][1]["effect"] is None and body["phases"][1]["effect_note"]
    s = body["summary"]
    # task attempts: 70, 0 (aborted, not counted in the mean), 90, 10 → mean of 70, 90, 10
    assert s == {
        "n_attempts": 5,
        "n_practice": 1,
        "n_task_attempts": 4,
        "n_passed": 2,
        "n_failed": 1,
        "n_aborted": 1,
        "mean_score": pytest.approx(170 / 3),
        "duration_s": 100.0,
    }
    faults = [i for i in body["timeline"] if i["kind"] == "fault"]
    assert len(faults) == 1 and "position limit" in faults[0]["label"]
    times = [i["t_session_s"] for i in body["timeline"]]
    assert times == sorted(times) and times[0] == 0
    assert client.get("/api/v1/sessions/nope/report", headers=therapist_headers).status_code == 404


def test_mean_session_score_is_one_definition_everywhere(
    client: TestClient, therapist_headers: dict[str, str], progress_subject: dict[str, Any]
) -> None:
    """The session list, the session view, the report and the progress dashboard give the
    same mean score and task count for sessions with aborted attempts, retries and practice
    runs (docs/metrics.md "Session score"). Before, the list averaged every 'task' attempt
    (aborted ones too, with score 0) and the session view every scored one: 40 and 40 for
    session 1 where the dashboards said 60."""
    sid = progress_subject["subject"].id
    expected = {0: 60.0, 1: 70.0, 2: 170 / 3}  # see the fixture's docstring
    listed = {
        s["id"]: s
        for s in client.get(f"/api/v1/subjects/{sid}/sessions", headers=therapist_headers).json()
    }
    progress = client.get(f"/api/v1/subjects/{sid}/progress", headers=therapist_headers).json()
    by_progress = {s["session_id"]: s["values"]["score"] for s in progress["sessions"]}
    for k, ts in enumerate(progress_subject["sessions"]):
        detail = client.get(f"/api/v1/sessions/{ts.id}", headers=therapist_headers).json()
        report = client.get(f"/api/v1/sessions/{ts.id}/report", headers=therapist_headers).json()
        means = {
            "list": listed[ts.id]["mean_score"],
            "session": detail["mean_score"],
            "report": report["session"]["mean_score"],
            "report summary": report["summary"]["mean_score"],
            "progress": by_progress[ts.id],
        }
        assert means == {view: pytest.approx(expected[k], rel=1e-12) for view in means}, k
        # counts: every 'task' attempt (aborted and retried ones included), never practice
        counts = {
            listed[ts.id]["task_count"],
            detail["task_count"],
            report["session"]["task_count"],
            report["summary"]["n_task_attempts"],
        }
        assert counts == {4 if k == 2 else 3}, k


@pytest.fixture
def unscored_subject(db_session: Session) -> dict[str, Any]:
    """One session with every kind of attempt that is not scored. Scored: task 0 (50),
    task 1 attempt 2 (70), task 2 (completed, too short to score: no value) and task 3
    (80, resisted). Not scored: the practice run (90) and the aborted task 1 attempt 1 (20).
    By hand: mean score (50 + 70 + 80)/3 = 66.67 over 4 scored attempts (the unscorable
    one counts as an attempt, not in the mean), 5 'task' attempts listed; assisted only:
    (50 + 70)/2 = 60 over 3; resisted only: 80 over 1. A second subject (30) for cohorts."""
    rig = add_rig(db_session, "rig-unscored")
    subject = add_subject(db_session, "U-1", "unscored")
    other = add_subject(db_session, "U-2", "unscored")
    resisted = ("active-resisted", "right-to-left", "bimanual")
    ts = add_session(
        db_session, subject, rig, 1, [("active-assisted", "left-to-right", "bimanual"), resisted]
    )
    add_attempt(db_session, ts, kind="practice", score=90.0, offset_s=0)
    add_attempt(db_session, ts, task=0, score=50.0, offset_s=60)
    add_attempt(db_session, ts, task=1, status="aborted", score=20.0, offset_s=120)
    add_attempt(db_session, ts, task=1, attempt=2, score=70.0, offset_s=180)
    add_attempt(db_session, ts, task=2, score=None, offset_s=240)
    add_attempt(
        db_session,
        ts,
        phase=1,
        task=0,
        score=80.0,
        mode=resisted[0],
        direction=resisted[1],
        offset_s=300,
    )
    other_ts = add_session(db_session, other, rig, 1, [resisted])
    add_attempt(db_session, other_ts, score=30.0)
    db_session.commit()
    return {"subject": subject, "session": ts, "other": other}


def test_mean_score_query_agrees_with_the_hand_computation(
    client: TestClient,
    therapist_headers: dict[str, str],
    unscored_subject: dict[str, Any],
    db_session: Session,
) -> None:
    """The one mean (``scored_mean`` over ``TaskAttempt.scored``) in every view, by hand."""
    from backend.db.repositories.dashboards import DashboardRepository

    subject, ts = unscored_subject["subject"], unscored_subject["session"]
    h = therapist_headers
    listed = client.get(f"/api/v1/subjects/{subject.id}/sessions", headers=h).json()
    detail = client.get(f"/api/v1/sessions/{ts.id}", headers=h).json()
    report = client.get(f"/api/v1/sessions/{ts.id}/report", headers=h).json()
    progress = client.get(f"/api/v1/subjects/{subject.id}/progress", headers=h).json()
    cohort = client.get(
        "/api/v1/cohorts/compare",
        params={"a_codes": "U-1", "b_codes": "U-2", "metric": "score", "basis": "last"},
        headers=h,
    ).json()
    means = {
        "list": listed[0]["mean_score"],
        "session": detail["mean_score"],
        "report": report["session"]["mean_score"],
        "report summary": report["summary"]["mean_score"],
        "progress": progress["sessions"][0]["values"]["score"],
        "cohort": next(r["last"] for r in cohort["subjects"] if r["code"] == "U-1"),
    }
    assert means == {view: pytest.approx(200 / 3, rel=1e-12) for view in means}
    assert {listed[0]["task_count"], detail["task_count"]} == {5}
    assert report["summary"]["n_task_attempts"] == 5
    assert progress["sessions"][0]["n_tasks"] == 4
    # the unscorable attempt is in the progress tasks (scored) with no value
    assert sorted(
        (t["values"]["score"] is None, t["values"]["score"] or 0) for t in progress["tasks"]
    ) == [(False, 50.0), (False, 70.0), (False, 80.0), (True, 0)]
    rows = DashboardRepository(db_session).session_means(
        [subject.id], ["score"], mode="active-assisted"
    )
    assert [(r[2], pytest.approx(r[3])) for r in rows] == [(3, 60.0)]
    rows = DashboardRepository(db_session).session_means(
        [subject.id], ["score"], mode="active-resisted"
    )
    assert [(r[2], r[3]) for r in rows] == [(1, 80.0)]
    filtered = client.get(
        f"/api/v1/subjects/{subject.id}/progress", params={"mode": "active-assisted"}, headers=h
    ).json()
    assert filtered["sessions"][0]["values"]["score"] == pytest.approx(60.0)
    assert filtered["sessions"][0]["n_tasks"] == 3


def test_a_dashboard_metric_added_to_the_catalogue_is_offered_everywhere(
    client: TestClient,
    therapist_headers: dict[str, str],
    unscored_subject: dict[str, Any],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """θ_MD is stored but not on the dashboards; flagging it in the catalogue puts it in the
    progress metrics and values, and makes it a cohort choice, with no other change."""
    import dataclasses

    from training import catalogue

    sid = unscored_subject["subject"].id
    params = {"a_codes": "U-1", "b_codes": "U-2", "metric": "theta_md_deg", "basis": "last"}
    h = therapist_headers
    assert client.get("/api/v1/cohorts/compare", params=params, headers=h).status_code == 422
    monkeypatch.setattr(
        catalogue,
        "METRICS",
        tuple(
            dataclasses.replace(m, dashboard=True) if m.key == "theta_md_deg" else m
            for m in catalogue.METRICS
        ),
    )
    progress = client.get(f"/api/v1/subjects/{sid}/progress", headers=h).json()
    assert "theta_md_deg" in [m["key"] for m in progress["metrics"]]
    assert "theta_md_deg" in progress["sessions"][0]["values"]
    assert "theta_md_deg" in [t["metric"] for t in progress["trends"]]
    r = client.get("/api/v1/cohorts/compare", params=params, headers=h)
    assert r.status_code == 200, r.text
    assert r.json()["metric"] == "theta_md_deg"


def test_dashboards_need_staff(client: TestClient, progress_subject: dict[str, Any]) -> None:
    sid = progress_subject["subject"].id
    assert client.get(f"/api/v1/subjects/{sid}/progress").status_code == 401


# --------------------------------------------------------------------------- cohorts


@pytest.fixture
def cohort(db_session: Session) -> dict[str, list[Subject]]:
    """Two sessions per subject; session means 50 → m2. Robot: m2 = 55, 60, 65 → I = 10,
    20, 30 %; control: m2 = 50.5, 51, 51.5 → I = 1, 2, 3 %. θ values vary per subject so
    the covariance matrices are not singular."""
    rig = add_rig(db_session, "rig-cohort")
    out: dict[str, list[Subject]] = {"robot": [], "control": []}
    for group, lasts in (("robot", (55, 60, 65)), ("control", (50.5, 51, 51.5))):
        for i, m2 in enumerate(lasts):
            subject = add_subject(db_session, f"{group[:3].upper()}-{i}", group)
            for day, score in ((1, 50.0), (2, m2)):
                ts = add_session(db_session, subject, rig, day, [("active-assisted", "l", "b")])
                j = (i + 1) * (day + 1) * (2 if group == "robot" else 1)
                add_attempt(
                    db_session,
                    ts,
                    score=score,
                    theta=(1 + 0.1 * j, 2 + 0.03 * j * j, 3 + 0.5 * (j % 3)),
                )
            out[group].append(subject)
    db_session.commit()
    return out


def test_cohort_rank_sum_paired_and_csv(
    client: TestClient, therapist_headers: dict[str, str], cohort: dict[str, list[Subject]]
) -> None:
    params = {"a_group": "robot", "b_group": "control", "metric": "score"}
    r = client.get("/api/v1/cohorts/compare", params=params, headers=therapist_headers)
    assert r.status_code == 200, r.text
    body = r.json()
    a, b = body["groups"]
    assert sorted(a["values"]) == pytest.approx([10, 20, 30])
    assert sorted(b["values"]) == pytest.approx([1, 2, 3])
    assert a["summary"]["median"] == pytest.approx(20)
    # Complete separation, 3 vs 3: W = 4 + 5 + 6 = 15, exact p = 2 · 1/C(6, 3) = 0.1
    rs = body["rank_sum"]
    assert rs["statistic"] == 15 and rs["exact"] is True
    assert rs["pvalue"] == pytest.approx(0.1) and rs["significant"] is False
    # Paired t (robot, score): d = 5, 10, 15 → t = 10/(5/√3) = 2√3, df 2;
    # p = 1 − t/√(t² + 2) = 1 − √12/√14
    t_robot = next(p for p in body["paired"] if p["group"] == "A" and p["method"] == "t")
    assert t_robot["statistic"] == pytest.approx(2 * math.sqrt(3))
    assert t_robot["pvalue"] == pytest.approx(1 - math.sqrt(12 / 14))
    assert t_robot["mean_difference"] == pytest.approx(10)
    # Hotelling paired needs n > p = 3: three subjects per group → null with a note.
    paired_h = [h for h in body["hotelling"] if h["test"] == "paired"]
    assert all(h["pvalue"] is None and "more subjects" in h["note"] for h in paired_h)
    two = next(h for h in body["hotelling"] if h["test"] == "two-sample")
    assert two["df1"] == 3 and two["df2"] == 2 and 0 <= two["pvalue"] <= 1

    last = client.get(
        "/api/v1/cohorts/compare", params={**params, "basis": "last"}, headers=therapist_headers
    ).json()
    assert sorted(last["groups"][0]["values"]) == [55, 60, 65]

    csv_r = client.get("/api/v1/cohorts/compare.csv", params=params, headers=therapist_headers)
    assert csv_r.status_code == 200 and csv_r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(csv_r.text)))
    assert len(rows) == 6
    improvements = sorted(float(r["improvement_pct"]) for r in rows if r["group"] == "A")
    assert improvements == pytest.approx([10.0, 20.0, 30.0])


def test_cohort_explicit_ids_small_and_identical(
    client: TestClient, therapist_headers: dict[str, str], cohort: dict[str, list[Subject]]
) -> None:
    robot, control = cohort["robot"], cohort["control"]
    one = client.get(
        "/api/v1/cohorts/compare",
        params={"a_ids": [s.id for s in robot], "b_ids": [control[0].id]},
        headers=therapist_headers,
    ).json()
    assert one["rank_sum"]["pvalue"] is None
    assert "at least 2" in one["rank_sum"]["note"]
    # Identical values: first-session values are all 50 → basis=last on a 1-session view
    same = client.get(
        "/api/v1/cohorts/compare",
        params={
            "a_ids": [robot[0].id, robot[1].id],
            "b_ids": [control[0].id, control[1].id],
            "metric": "rom_deg",
            "basis": "last",
        },
        headers=therapist_headers,
    ).json()
    assert same["rank_sum"]["pvalue"] == 1.0 and "identical" in same["rank_sum"]["note"]
    # rom is constant: the paired t test is undefined → null with the reason
    t = next(p for p in same["paired"] if p["method"] == "t")
    assert t["pvalue"] is None and "variance" in t["note"]


def test_cohort_bad_input(
    client: TestClient, therapist_headers: dict[str, str], cohort: dict[str, list[Subject]]
) -> None:
    empty = client.get(
        "/api/v1/cohorts/compare",
        params={"a_group": "robot", "b_group": "nobody"},
        headers=therapist_headers,
    )
    assert empty.status_code == 200
    assert empty.json()["rank_sum"]["pvalue"] is None
    assert "Group B has no subjects." in empty.json()["notes"]
    missing = client.get(
        "/api/v1/cohorts/compare", params={"a_group": "robot"}, headers=therapist_headers
    )
    assert missing.status_code == 422 and "b_group" in missing.json()["error"]["fields"]
    unknown = client.get(
        "/api/v1/cohorts/compare",
        params={"a_ids": [999999], "b_group": "x"},
        headers=therapist_headers,
    )
    assert unknown.status_code == 422 and "a_ids" in unknown.json()["error"]["fields"]
    overlap = client.get(
        "/api/v1/cohorts/compare",
        params={"a_group": "robot", "b_ids": [cohort["robot"][0].id]},
        headers=therapist_headers,
    )
    assert overlap.status_code == 422
    bad_metric = client.get(
        "/api/v1/cohorts/compare",
        params={"a_group": "robot", "b_group": "control", "metric": "nan"},
        headers=therapist_headers,
    )
    assert bad_metric.status_code == 422
    groups = client.get("/api/v1/cohorts/groups", headers=therapist_headers).json()["groups"]
    assert {"label": "robot", "n_subjects": 3} in groups


def test_cohort_hotelling_paired_matches_the_formula(
    client: TestClient, therapist_headers: dict[str, str], db_session: Session
) -> None:
    """Five subjects, two sessions each, one attempt per session: the session scalars are
    the attempts' values, so T² must equal hotelling_t2_paired on these matrices."""
    from training.stats import hotelling_t2_paired

    rig = add_rig(db_session, "rig-hot")
    firsts = [(2.0, 3.0, 4.0), (2.5, 3.1, 4.4), (1.8, 2.7, 3.9), (2.2, 3.6, 4.1), (2.9, 3.3, 4.8)]
    lasts = [(1.5, 2.6, 3.1), (2.1, 2.9, 3.5), (1.6, 2.0, 3.6), (1.4, 3.0, 3.3), (2.0, 3.1, 4.6)]
    ids = []
    for i, (f, la) in enumerate(zip(firsts, lasts, strict=True)):
        subject = add_subject(db_session, f"HOT-{i}", "hot")
        for day, theta in ((1, f), (2, la)):
            ts = add_session(db_session, subject, rig, day, [("active-assisted", "l", "b")])
            add_attempt(db_session, ts, score=50.0 + day, theta=theta)
        ids.append(subject.id)
    db_session.commit()
    body = client.get(
        "/api/v1/cohorts/compare",
        params={"a_ids": ids[:3], "b_ids": ids[3:], "metric": "theta_sd_deg"},
        headers=therapist_headers,
    ).json()
    body_all = client.get(
        "/api/v1/cohorts/compare",
        params={"a_group": "hot", "b_ids": [ids[0]], "metric": "theta_sd_deg"},
        headers=therapist_headers,
    )
    assert body_all.status_code == 422  # subject 0 is in both groups
    two = next(h for h in body["hotelling"] if h["test"] == "two-sample")
    assert two["n"] == 5 and two["df1"] == 3 and two["df2"] == 1
    rows = {s["subject_id"]: s for s in body["subjects"]}
    assert rows[ids[0]]["change"] == pytest.approx(2.6 - 3.0)
    # Five subjects in one group: paired T² computable (n = 5 > p = 3).
    five = client.get(
        "/api/v1/cohorts/compare",
        params={"a_ids": ids, "b_group": "nobody", "metric": "theta_sd_deg"},
        headers=therapist_headers,
    ).json()
    paired = next(h for h in five["hotelling"] if h["test"] == "paired" and h["group"] == "A")
    expected = hotelling_t2_paired(firsts, lasts)
    assert paired["t2"] == pytest.approx(expected.statistic)
    assert paired["pvalue"] == pytest.approx(expected.pvalue)
    assert (paired["df1"], paired["df2"]) == (3, 2)
    assert paired["mean_difference"]["theta_bar_deg"] == pytest.approx(
        sum(la[0] - f[0] for f, la in zip(firsts, lasts, strict=True)) / 5
    )


def test_cohort_by_subject_codes(
    client: TestClient, therapist_headers: dict[str, str], cohort: dict[str, list[Subject]]
) -> None:
    """The explicit-list mode picks subjects by their codes (what staff see), never by
    internal ids: same result as by label, codes matched ignoring case, unknown codes
    named in a 422, a subject in both groups refused."""
    by_label = client.get(
        "/api/v1/cohorts/compare",
        params={"a_group": "robot", "b_group": "control"},
        headers=therapist_headers,
    ).json()
    by_codes = client.get(
        "/api/v1/cohorts/compare",
        params={
            "a_codes": ["ROB-0", "rob-1", " ROB-2 "],
            "b_codes": ["CON-0", "CON-1", "CON-2"],
        },
        headers=therapist_headers,
    )
    assert by_codes.status_code == 200, by_codes.text
    body = by_codes.json()
    assert body["rank_sum"]["pvalue"] == by_label["rank_sum"]["pvalue"]
    assert sorted(body["groups"][0]["values"]) == pytest.approx([10.0, 20.0, 30.0])
    assert body["groups"][0]["label"] == "ROB-0, ROB-1, ROB-2"
    assert {r["code"] for r in body["subjects"] if r["group"] == "B"} == {"CON-0", "CON-1", "CON-2"}

    unknown = client.get(
        "/api/v1/cohorts/compare",
        params={"a_codes": ["ROB-0", "XYZ", "NOPE"], "b_group": "control"},
        headers=therapist_headers,
    )
    assert unknown.status_code == 422
    fields = unknown.json()["error"]["fields"]
    assert fields["a_codes"] == "Unknown subject codes XYZ, NOPE"

    overlap = client.get(
        "/api/v1/cohorts/compare",
        params={"a_group": "robot", "b_codes": ["CON-0", "ROB-1"]},
        headers=therapist_headers,
    )
    assert overlap.status_code == 422
    assert "ROB-1" in overlap.json()["error"]["fields"]["b_codes"]

    for bad in ("S\x00", "X" * 33):
        refused = client.get(
            "/api/v1/cohorts/compare",
            params={"a_codes": ["ROB-0", bad], "b_group": "control"},
            headers=therapist_headers,
        )
        assert refused.status_code == 422
        assert "a_codes.1" in refused.json()["error"]["fields"]

    csv_r = client.get(
        "/api/v1/cohorts/compare.csv",
        params={"a_codes": ["ROB-0", "ROB-1"], "b_codes": ["CON-0", "CON-1"]},
        headers=therapist_headers,
    )
    assert csv_r.status_code == 200
    assert {r["code"] for r in csv.DictReader(io.StringIO(csv_r.text))} == {
        "ROB-0",
        "ROB-1",
        "CON-0",
        "CON-1",
    }
