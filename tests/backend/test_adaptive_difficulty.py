"""Adaptive difficulty on the backend (SPEC §8, issue 16): each task's difficulty and
step stored on ingest (all or nothing), exported, re-computed offline, carried over to
the next session unless a therapist resets it, and shown per task and per session."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
import zipfile
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import AuditEvent, Recording, TaskAdjustment, TaskAttempt
from tests.backend.adaptive import (
    BOUNDS,
    START,
    adaptive_body,
    adaptive_protocol,
    schedule_adaptive,
)
from tests.backend.conftest import login, make_user
from tests.backend.recordings import upload_task
from tests.backend.test_sessions_ingest import ROOT, SUBJECT
from tests.conftest import FakeClock
from training.adjustment import AdjustmentRecord
from training.adjustment_table import ADJUSTMENT_COLUMNS


@pytest.fixture
def rig(client: TestClient, admin_headers: dict[str, str]) -> dict[str, Any]:
    created = client.post("/api/v1/rigs", json={"name": "rig-adapt"}, headers=admin_headers)
    assert created.status_code == 201, created.text
    return created.json()


@pytest.fixture
def rig_headers(rig: dict[str, Any]) -> dict[str, str]:
    return {"Authorization": f"Bearer {rig['token']}"}


@pytest.fixture
def subject(client: TestClient, therapist_headers: dict[str, str]) -> dict[str, Any]:
    created = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers)
    assert created.status_code == 201, created.text
    return created.json()


@pytest.fixture
def adaptive(
    client: TestClient,
    therapist_headers: dict[str, str],
    subject: dict[str, Any],
    rig: dict[str, Any],
) -> dict[str, Any]:
    return schedule_adaptive(client, therapist_headers, subject["id"], rig["id"])


def _count(db: Session, model: type) -> int:
    return int(db.scalar(select(func.count()).select_from(model)) or 0)


def test_ingest_stores_the_difficulty_and_the_step_with_the_task(
    client: TestClient,
    rig_headers: dict[str, str],
    adaptive: dict[str, Any],
    db_session: Session,
) -> None:
    task_id, body, record = adaptive_body(adaptive["id"], START, band_error_deg=0.05, score=97)
    response = upload_task(client, rig_headers, task_id, body)
    assert response.status_code == 200, response.text
    task = db_session.get(TaskAttempt, task_id)
    assert task is not None
    assert (
        task.difficulty_band_width_deg,
        task.difficulty_speed_dps,
        task.difficulty_peak_scale,
    ) == (4.0, 8.0, 1.0)
    row = db_session.get(TaskAdjustment, task_id)
    assert row is not None
    assert record.delta_k < 0 and row.direction == "harder"  # good performance: harder
    assert row.delta_k == record.delta_k
    assert row.after_band_width_deg == record.after.band_width_deg < 4.0
    assert row.after_speed_dps == record.after.speed_dps > 8.0
    assert row.band_error_rad == record.inputs.band_error_rad
    assert row.record_version == 1 and row.record["delta_k"] == record.delta_k
    assert row.record["config"]["weight_band"] == record.config.weight_band


def test_a_task_outside_adaptive_phases_has_no_difficulty(
    client: TestClient,
    rig_headers: dict[str, str],
    therapist_headers: dict[str, str],
    subject: dict[str, Any],
    rig: dict[str, Any],
    db_session: Session,
) -> None:
    plain = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    ).json()
    task_id, body, _ = adaptive_body(plain["id"], START)
    refused = upload_task(client, rig_headers, task_id, body)
    assert refused.status_code == 422
    assert "metadata.difficulty" in refused.json()["error"]["fields"]
    assert _count(db_session, TaskAttempt) == 0


def _tampered(record: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    out = {**record}
    head, _, rest = path.partition(".")
    out[head] = _tampered(record[head], rest, value) if rest else value
    return out


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        ("delta_k", 0.5, "metadata.adjustment.delta_k"),
        ("after.band_width_deg", 7.5, "metadata.adjustment.after.band_width_deg"),
        ("indicators.score_deficit", 0.0, "metadata.adjustment.indicators.score_deficit"),
        ("clipped_at", {"speed_dps": "max"}, "metadata.adjustment.clipped_at"),
        ("before.band_width_deg", 5.0, "metadata.adjustment.before"),
        ("bounds.band_width_max_deg", 9.0, "metadata.adjustment.bounds"),
        ("config.weight_band", 0.5, "metadata.adjustment.config"),
        ("inputs.score", 180.0, "metadata.adjustment.inputs.score"),
        ("version", 2, "metadata.adjustment.version"),
        ("delta_k", None, "metadata.adjustment.delta_k"),
    ],
)
def test_a_bad_step_rejects_the_whole_upload_naming_the_field(
    client: TestClient,
    rig_headers: dict[str, str],
    adaptive: dict[str, Any],
    db_session: Session,
    path: str,
    value: Any,
    field: str,
) -> None:
    _, _, record = adaptive_body(adaptive["id"], START)
    bad = _tampered(record.model_dump(mode="json"), path, value)
    task_id, body, _ = adaptive_body(adaptive["id"], START, record=bad)
    refused = upload_task(client, rig_headers, task_id, body)
    assert refused.status_code == 422, refused.text
    assert field in refused.json()["error"]["fields"], refused.json()
    assert _count(db_session, TaskAttempt) == 0
    assert _count(db_session, TaskAdjustment) == 0
    assert _count(db_session, Recording) == 0


def test_a_step_without_its_difficulty_or_with_other_parameters_is_refused(
    client: TestClient,
    rig_headers: dict[str, str],
    adaptive: dict[str, Any],
    db_session: Session,
) -> None:
    task_id, body, _ = adaptive_body(adaptive["id"], START, difficulty=None)
    refused = upload_task(client, rig_headers, task_id, body)
    assert refused.status_code == 422
    assert "metadata.difficulty" in refused.json()["error"]["fields"]
    other = {"band_width_deg": 5.0, "speed_dps": 8.0, "peak_scale": 1.0}
    task_id, body, _ = adaptive_body(adaptive["id"], START, with_step=False, difficulty=other)
    refused = upload_task(client, rig_headers, task_id, body)
    assert refused.status_code == 422
    assert "metadata.difficulty.band_width_deg" in refused.json()["error"]["fields"]
    assert _count(db_session, TaskAttempt) == 0


def _at(clock: FakeClock, seconds: float) -> str:
    return (clock.now + timedelta(seconds=seconds)).isoformat()


def _run_two_tasks(
    client: TestClient, rig_headers: dict[str, str], session_id: str
) -> list[tuple[str, AdjustmentRecord]]:
    """Two adaptive tasks: the first at START, the second at the difficulty the first set."""
    out = []
    before = START
    for i, (error, score) in enumerate(((0.05, 97.0), (1.5, 40.0))):
        task_id, body, record = adaptive_body(
            session_id,
            before,
            task_index=i,
            band_error_deg=error,
            score=score,
            started_at=datetime(2026, 6, 1, 9, 0, 30 + i, tzinfo=UTC).isoformat(),
        )
        response = upload_task(client, rig_headers, task_id, body)
        assert response.status_code == 200, response.text
        out.append((task_id, record))
        before = record.after
    return out


def _export(client: TestClient, headers: dict[str, str], session_id: str) -> zipfile.ZipFile:
    response = client.get(f"/api/v1/sessions/{session_id}/export.zip", headers=headers)
    assert response.status_code == 200
    return zipfile.ZipFile(io.BytesIO(response.content))


def test_session_zip_holds_each_step_and_the_metrics_table_the_difficulty(
    client: TestClient,
    rig_headers: dict[str, str],
    therapist_headers: dict[str, str],
    adaptive: dict[str, Any],
) -> None:
    steps = _run_two_tasks(client, rig_headers, adaptive["id"])
    archive = _export(client, therapist_headers, adaptive["id"])
    rows = list(csv.DictReader(io.StringIO(archive.read("adjustments.csv").decode())))
    assert [r["task_id"] for r in rows] == [task_id for task_id, _ in steps]
    first, second = (record for _, record in steps)
    assert rows[0]["direction"] == "harder" and rows[1]["direction"] == "easier"
    assert float(rows[0]["delta_k"]) == first.delta_k
    assert float(rows[1]["before_band_width_deg"]) == first.after.band_width_deg
    assert float(rows[1]["after_band_width_deg"]) == second.after.band_width_deg
    assert float(rows[0]["input_band_error_deg"]) == pytest.approx(0.05, rel=1e-12)
    assert float(rows[0]["weight_band"]) == first.config.weight_band
    assert rows[0]["clipped"] in ("True", "False")
    assert json.loads(rows[0]["record_json"])["version"] == 1
    metrics = list(csv.DictReader(io.StringIO(archive.read("metrics.csv").decode())))
    assert float(metrics[1]["band_width_deg"]) == pytest.approx(first.after.band_width_deg)
    assert float(metrics[1]["peak_scale"]) == first.after.peak_scale
    dictionary = archive.read("data-dictionary.md").decode()
    for name, unit, _ in ADJUSTMENT_COLUMNS:
        assert f"| {name} | {unit} |" in dictionary, name
    assert "| peak_scale | 1 |" in dictionary


def _adapt_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "training", "adapt", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_exported_steps_recompute_offline_and_a_tampered_value_is_caught(
    client: TestClient,
    rig_headers: dict[str, str],
    therapist_headers: dict[str, str],
    adaptive: dict[str, Any],
    tmp_path: Path,
) -> None:
    steps = _run_two_tasks(client, rig_headers, adaptive["id"])
    archive = _export(client, therapist_headers, adaptive["id"])
    zip_path = tmp_path / "session.zip"
    zip_path.write_bytes(
        client.get(
            f"/api/v1/sessions/{adaptive['id']}/export.zip", headers=therapist_headers
        ).content
    )
    ok = _adapt_cli(str(zip_path), "--json")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    report = json.loads(ok.stdout)
    assert report["checked"] == 2 and report["mismatched"] == 0
    assert [t["task_id"] for t in report["tasks"]] == [task_id for task_id, _ in steps]
    folder = tmp_path / "unpacked"
    archive.extractall(folder)
    assert _adapt_cli(str(folder)).returncode == 0

    text = (folder / "adjustments.csv").read_text()
    rows = list(csv.DictReader(io.StringIO(text)))
    fieldnames = list(rows[0])
    tampered_values = (
        ("delta_k", "-0.5"),
        ("input_score", "75"),  # e'_score 0.25 instead of the saturated 1: another Δk
        ("input_score", "20"),  # saturated as the stored 40, yet not the record's input
        ("after_speed_dps", "9"),
    )
    for column, value in tampered_values:
        tampered = [dict(r) for r in rows]
        tampered[1][column] = value
        path = tmp_path / f"tampered-{column}-{value}.csv"
        with path.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=fieldnames)
            writer.writeheader()
            writer.writerows(tampered)
        bad = _adapt_cli(str(path), "--json")
        assert bad.returncode == 1, bad.stdout + bad.stderr
        report = json.loads(bad.stdout)
        first, second = report["tasks"]
        assert first["matches"] is True and second["matches"] is False
        assert second["task_id"] == steps[1][0]
        assert column in second["mismatches"]
        if value == "75":  # other inputs give another Δk than the one stored
            assert "delta_k" in second["mismatches"]
            assert "record_json.delta_k" in second["mismatches"]
    text_report = _adapt_cli(str(path))
    assert text_report.returncode == 1 and "MISMATCH" in text_report.stdout
    unreadable = tmp_path / "other.csv"
    unreadable.write_text("a,b\n1,2\n")
    refused = _adapt_cli(str(unreadable))
    assert refused.returncode == 2 and "not an adjustments table" in refused.stderr


def _status(client: TestClient, rig_headers: dict[str, str], session_id: str, status: str) -> None:
    response = client.post(
        f"/api/v1/rig/sessions/{session_id}/status", json={"status": status}, headers=rig_headers
    )
    assert response.status_code == 200, response.text


def _assignment(client: TestClient, rig_headers: dict[str, str]) -> dict[str, Any]:
    beat = client.post(
        "/api/v1/rig/heartbeat",
        json={"gateway_version": "0.1.0", "rig_state": "inactive", "outbox_count": 0},
        headers=rig_headers,
    )
    assert beat.status_code == 200, beat.text
    assignment = beat.json()["assignment"]
    assert assignment is not None
    return assignment


def test_the_next_session_starts_where_the_last_ended_until_a_therapist_resets_it(
    client: TestClient,
    rig_headers: dict[str, str],
    therapist_headers: dict[str, str],
    session_factory: Any,
    subject: dict[str, Any],
    rig: dict[str, Any],
    adaptive: dict[str, Any],
    clock: FakeClock,
    db_session: Session,
) -> None:
    first = _assignment(client, rig_headers)
    assert first["session_id"] == adaptive["id"] and first["start_difficulty"] == {}
    _status(client, rig_headers, adaptive["id"], "running")
    steps = _run_two_tasks(client, rig_headers, adaptive["id"])
    reached = steps[-1][1].after
    assert reached != START
    # Still running: not yet where the next session starts.
    clock.advance(60)
    second = schedule_adaptive(client, therapist_headers, subject["id"], rig["id"])
    _status(client, rig_headers, adaptive["id"], "completed")
    clock.advance(60)
    assignment = _assignment(client, rig_headers)
    assert assignment["session_id"] == second["id"]
    assert assignment["start_difficulty"] == {"demo": reached.model_dump()}

    make_user(session_factory, "pat@clinic.test", "subject")
    patient = login(client, "pat@clinic.test")
    client.cookies.clear()
    url = f"/api/v1/subjects/{subject['id']}/difficulty/reset"
    assert client.post(url, headers=patient).status_code == 403
    assert _assignment(client, rig_headers)["start_difficulty"] == {"demo": reached.model_dump()}
    clock.advance(60)
    done = client.post(url, headers=therapist_headers)
    assert done.status_code == 200, done.text
    assert done.json()["cleared"] == {"demo": reached.model_dump()}
    assert _assignment(client, rig_headers)["start_difficulty"] == {}
    events = db_session.scalars(
        select(AuditEvent).where(AuditEvent.action == "subject.difficulty_reset")
    ).all()
    assert len(events) == 1
    assert events[0].actor_email == "therapist@clinic.test"
    assert events[0].entity_id == str(subject["id"])
    assert events[0].detail is not None and "demo" in events[0].detail["cleared"]

    # The session run after the reset (scheduled before it) carries over again.
    clock.advance(1)
    _status(client, rig_headers, second["id"], "running")
    task_id, body, record = adaptive_body(
        second["id"], START, band_error_deg=2.0, score=30.0, started_at=_at(clock, 5)
    )
    assert upload_task(client, rig_headers, task_id, body).status_code == 200
    _status(client, rig_headers, second["id"], "completed")
    clock.advance(60)
    third = schedule_adaptive(client, therapist_headers, subject["id"], rig["id"])
    assignment = _assignment(client, rig_headers)
    assert assignment["session_id"] == third["id"]
    assert assignment["start_difficulty"] == {"demo": record.after.model_dump()}


def test_a_carried_over_difficulty_is_held_inside_the_new_protocols_bounds(
    client: TestClient,
    rig_headers: dict[str, str],
    therapist_headers: dict[str, str],
    subject: dict[str, Any],
    rig: dict[str, Any],
    adaptive: dict[str, Any],
    clock: FakeClock,
) -> None:
    _status(client, rig_headers, adaptive["id"], "running")
    steps = _run_two_tasks(client, rig_headers, adaptive["id"])
    _status(client, rig_headers, adaptive["id"], "completed")
    reached = steps[-1][1].after
    clock.advance(60)
    spec = adaptive_protocol()
    narrow = BOUNDS.model_copy(
        update={"band_width_max_deg": reached.band_width_deg - 0.5, "band_width_min_deg": 2.0}
    )
    spec["phases"][0]["adaptive"]["bounds"] = narrow.model_dump(mode="json")
    created = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol": spec},
        headers=therapist_headers,
    )
    assert created.status_code == 201, created.text
    start = _assignment(client, rig_headers)["start_difficulty"]["demo"]
    assert start["band_width_deg"] == reached.band_width_deg - 0.5
    assert start["speed_dps"] == reached.speed_dps


def test_difficulty_history_per_task_and_per_session(
    client: TestClient,
    rig_headers: dict[str, str],
    therapist_headers: dict[str, str],
    session_factory: Any,
    subject: dict[str, Any],
    adaptive: dict[str, Any],
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/difficulty"
    empty = client.get(url, headers=therapist_headers).json()
    assert empty["tasks"] == [] and empty["sessions"] == [] and empty["next_start"] == {}
    _status(client, rig_headers, adaptive["id"], "running")
    steps = _run_two_tasks(client, rig_headers, adaptive["id"])
    _status(client, rig_headers, adaptive["id"], "completed")
    history = client.get(url, headers=therapist_headers)
    assert history.status_code == 200, history.text
    body = history.json()
    first, second = (record for _, record in steps)
    assert [t["task_id"] for t in body["tasks"]] == [task_id for task_id, _ in steps]
    assert body["tasks"][0]["difficulty"] == START.model_dump()
    assert body["tasks"][1]["difficulty"] == first.after.model_dump()
    assert body["tasks"][0]["direction"] == "harder" and body["tasks"][1]["direction"] == "easier"
    assert body["tasks"][1]["delta_k"] == second.delta_k
    assert body["tasks"][0]["score"] is not None and body["tasks"][0]["phase_name"] == "demo"
    (session,) = body["sessions"]
    assert session["session_number"] == 1 and session["tasks"] == 2
    assert session["start"] == START.model_dump()
    assert session["reached"] == second.after.model_dump()
    assert session["delta_k_sum"] == pytest.approx(first.delta_k + second.delta_k)
    assert session["mean_score"] == pytest.approx(
        (body["tasks"][0]["score"] + body["tasks"][1]["score"]) / 2
    )
    assert body["next_start"] == {"demo": second.after.model_dump()}
    make_user(session_factory, "pat@clinic.test", "subject")
    patient = login(client, "pat@clinic.test")
    client.cookies.clear()
    assert client.get(url, headers=patient).status_code == 403
    assert (
        client.get("/api/v1/subjects/999999/difficulty", headers=therapist_headers).status_code
        == 404
    )
