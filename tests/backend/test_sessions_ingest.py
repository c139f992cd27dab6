from __future__ import annotations

import csv
import hashlib
import io
import json
import subprocess
import sys
import zipfile
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
import scipy.io
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import AuditEvent, Recording, TaskAttempt
from tests.backend.recordings import make_task_body, upload_task

ROOT = Path(__file__).resolve().parents[2]
SUBJECT = {
    "code": "S-100",
    "impaired_side": "left",
    "group_label": "robot",
    "rom_left_min_deg": -10,
    "rom_left_max_deg": 90,
    "rom_right_min_deg": -5,
    "rom_right_max_deg": 100,
}


@pytest.fixture
def rig(client: TestClient, admin_headers: dict[str, str]) -> dict[str, Any]:
    created = client.post("/api/v1/rigs", json={"name": "rig-a"}, headers=admin_headers)
    assert created.status_code == 201, created.text
    return created.json()


@pytest.fixture
def rig_headers(rig: dict[str, Any]) -> dict[str, str]:
    return {"Authorization": f"Bearer {rig['token']}"}


@pytest.fixture
def scheduled(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> dict[str, Any]:
    subject = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()
    created = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    )
    assert created.status_code == 201, created.text
    return created.json()


upload = upload_task  # the name the tests here (and their importers) use


def test_session_takes_limits_from_subject_rom(scheduled: dict[str, Any]) -> None:
    assert scheduled["status"] == "scheduled"
    assert scheduled["position_limits"] == {
        "theta_1_min_deg": -10,
        "theta_1_max_deg": 90,
        "theta_2_min_deg": -5,
        "theta_2_max_deg": 100,
    }


def test_session_refused_when_peaks_exceed_rom(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> None:
    narrow = {**SUBJECT, "code": "S-NARROW", "rom_left_max_deg": 25}
    subject = client.post("/api/v1/subjects", json=narrow, headers=therapist_headers).json()
    response = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
        headers=therapist_headers,
    )
    assert response.status_code == 422
    assert any("phases.0.tasks" in f for f in response.json()["error"]["fields"])


def test_session_needs_rom_or_explicit_limits(
    client: TestClient, therapist_headers: dict[str, str], rig: dict[str, Any]
) -> None:
    subject = client.post(
        "/api/v1/subjects", json={"code": "NO-ROM"}, headers=therapist_headers
    ).json()
    body = {"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"}
    missing = client.post("/api/v1/sessions", json=body, headers=therapist_headers)
    assert missing.status_code == 422 and "position_limits" in missing.json()["error"]["fields"]
    limits = {
        "theta_1_min_deg": 0,
        "theta_1_max_deg": 80,
        "theta_2_min_deg": 0,
        "theta_2_max_deg": 80,
    }
    ok = client.post(
        "/api/v1/sessions", json={**body, "position_limits": limits}, headers=therapist_headers
    )
    assert ok.status_code == 201
    unknown = client.post(
        "/api/v1/sessions", json={**body, "protocol_name": "nope"}, headers=therapist_headers
    )
    assert unknown.status_code == 422 and "protocol_name" in unknown.json()["error"]["fields"]


def test_heartbeat_marks_rig_seen_and_hands_out_the_session(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    beat = client.post(
        "/api/v1/rig/heartbeat",
        json={
            "gateway_version": "0.1.0",
            "rig_state": "inactive",
            "outbox_count": 2,
            "outbox_oldest_s": 12.5,
        },
        headers=rig_headers,
    )
    assert beat.status_code == 200, beat.text
    assignment = beat.json()["assignment"]
    assert assignment["session_id"] == scheduled["id"]
    assert assignment["protocol"]["name"] == "quick-demo"
    assert assignment["position_limits"]["theta_2_max_deg"] == 100
    rigs = client.get("/api/v1/rigs", headers=therapist_headers).json()
    assert rigs[0]["online"] is True and rigs[0]["last_status"]["outbox_count"] == 2
    assert "token" not in rigs[0]


def test_gateway_endpoints_refuse_user_tokens_and_bad_rig_tokens(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    body = {"gateway_version": "0.1", "rig_state": "inactive", "outbox_count": 0}
    assert (
        client.post("/api/v1/rig/heartbeat", json=body, headers=therapist_headers).status_code
        == 401
    )
    bad = {"Authorization": "Bearer rig_not-a-real-token"}
    assert client.post("/api/v1/rig/heartbeat", json=body, headers=bad).status_code == 401


def test_upload_stores_task_metrics_recording_and_audit_in_one_go(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
    db_session: Session,
) -> None:
    # A constant 2.5° error on a 4° band: score 100 − 40·2.5/(8/3) = 62.5, δθ = 0.5°.
    task_id, body = make_task_body(scheduled["id"], offset_deg=2.5)
    response = upload(client, rig_headers, task_id, body)
    assert response.status_code == 200, response.text
    result = response.json()
    assert result["sha256"] == hashlib.sha256(body).hexdigest()
    assert result["score"] == pytest.approx(62.5, abs=1e-6)
    assert result["passed"] is True and result["replayed"] is False
    task = client.get(f"/api/v1/tasks/{task_id}", headers=therapist_headers).json()
    assert task["metrics"]["theta_bar_deg"] == pytest.approx(0.5, abs=1e-6)
    assert task["metrics"]["force_sensing_coefficient"] is None  # no torque channels
    assert task["sample_count"] == 20_000
    assert db_session.scalar(select(func.count()).select_from(Recording)) == 1
    assert db_session.scalar(select(func.count()).where(AuditEvent.action == "task.ingest")) == 1
    detail = client.get(f"/api/v1/sessions/{scheduled['id']}", headers=therapist_headers).json()
    assert [t["id"] for t in detail["phases"][0]["tasks"]] == [task_id]


def test_same_key_same_body_replays_and_different_body_conflicts(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
) -> None:
    task_id, body = make_task_body(scheduled["id"])
    first = upload(client, rig_headers, task_id, body).json()
    again = upload(client, rig_headers, task_id, body)
    assert again.status_code == 200
    assert again.json() == {**first, "replayed": True}
    _, other = make_task_body(scheduled["id"], task_id=task_id, offset_deg=1.0)
    conflict = upload(client, rig_headers, task_id, other)
    assert conflict.status_code == 409
    assert db_session.scalar(select(func.count()).select_from(TaskAttempt)) == 1


def test_checksum_mismatch_is_422_and_stores_nothing(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
) -> None:
    task_id, body = make_task_body(scheduled["id"])
    response = upload(client, rig_headers, task_id, body, checksum="0" * 64)
    assert response.status_code == 422
    assert "X-Content-SHA256" in response.json()["error"]["fields"]
    assert db_session.scalar(select(func.count()).select_from(TaskAttempt)) == 0


@pytest.mark.parametrize("mutate", ["garbage", "wrong_key", "bad_meta", "unknown_session"])
def test_bad_uploads_are_named_and_nothing_is_stored(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    db_session: Session,
    mutate: str,
) -> None:
    task_id, body = make_task_body(scheduled["id"])
    key = task_id
    expected = 422
    if mutate == "garbage":
        body = b"PAR1 this is not parquet"
    elif mutate == "wrong_key":
        key = "00000000-0000-0000-0000-000000000000"
    elif mutate == "bad_meta":
        task_id, body = make_task_body(scheduled["id"], kind="warmup")
        key = task_id
    else:
        task_id, body = make_task_body("11111111-1111-1111-1111-111111111111")
        key, expected = task_id, 404
    response = upload(client, rig_headers, key, body)
    assert response.status_code == expected, response.text
    assert response.json()["error"]["fields"]
    assert db_session.scalar(select(func.count()).select_from(TaskAttempt)) == 0


def test_aborted_short_task_is_kept_with_an_explanation_not_a_nan(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    task_id, body = make_task_body(
        scheduled["id"], n_samples=1, status="aborted", fault_reason="e-stop: ui"
    )
    response = upload(client, rig_headers, task_id, body)
    assert response.status_code == 200, response.text
    task = client.get(f"/api/v1/tasks/{task_id}", headers=therapist_headers).json()
    assert task["status"] == "aborted" and task["fault_reason"] == "e-stop: ui"
    assert task["metrics"]["score"] is None and task["metrics_error"]
    assert task["passed"] is None


def test_torque_channels_give_force_sensing_coefficient(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    task_id, body = make_task_body(scheduled["id"], torques=True)
    upload(client, rig_headers, task_id, body)
    task = client.get(f"/api/v1/tasks/{task_id}", headers=therapist_headers).json()
    assert task["metrics"]["force_sensing_coefficient"] == pytest.approx(1.6, rel=1e-6)


def test_exported_csv_rescored_offline_matches_stored_metrics(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
    tmp_path: Path,
) -> None:
    task_id, body = make_task_body(scheduled["id"], offset_deg=1.7)
    upload(client, rig_headers, task_id, body)
    csv_response = client.get(f"/api/v1/tasks/{task_id}/samples.csv", headers=therapist_headers)
    assert csv_response.status_code == 200
    path = tmp_path / "task.csv"
    path.write_bytes(csv_response.content)
    header = csv_response.text.splitlines()[0].split(",")
    assert header[:7] == [
        "t_s",
        "theta_ref_deg",
        "omega_ref_dps",
        "theta_upper_deg",
        "theta_lower_deg",
        "theta_1_deg",
        "theta_2_deg",
    ]
    offline = subprocess.run(
        [sys.executable, "-m", "training", "metrics", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert offline.returncode == 0, offline.stderr
    rescored = json.loads(offline.stdout)
    stored = client.get(f"/api/v1/tasks/{task_id}", headers=therapist_headers).json()["metrics"]
    for key in ("score", "theta_bar_deg", "theta_sd_deg", "omega_sd_dps", "rom_deg"):
        assert rescored[key] == pytest.approx(stored[key], rel=1e-5, abs=1e-6), key


def test_samples_downsampled_and_other_formats(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    task_id, body = make_task_body(scheduled["id"])
    upload(client, rig_headers, task_id, body)
    small = client.get(
        f"/api/v1/tasks/{task_id}/samples", params={"max_points": 500}, headers=therapist_headers
    ).json()
    assert 10 < small["n"] <= 502
    assert max(small["columns"]["theta_2_deg"]) == pytest.approx(30.0, abs=1e-6)  # peak kept
    zoom = client.get(
        f"/api/v1/tasks/{task_id}/samples",
        params={"start_s": 5, "end_s": 6},
        headers=therapist_headers,
    ).json()
    assert zoom["n"] == 1001
    parquet = client.get(f"/api/v1/tasks/{task_id}/samples.parquet", headers=therapist_headers)
    table = pq.read_table(io.BytesIO(parquet.content))
    assert table.num_rows == 20_000 and "theta_2_deg" in table.column_names
    assert table.schema.field("theta_2_deg").metadata[b"unit"] == b"deg"
    mat = scipy.io.loadmat(
        io.BytesIO(
            client.get(f"/api/v1/tasks/{task_id}/samples.mat", headers=therapist_headers).content
        )
    )
    assert mat["theta_ref_deg"].shape == (20_000, 1)


def test_session_and_subject_zips_contain_dictionary_metrics_and_samples(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
    therapist_headers: dict[str, str],
) -> None:
    ids = []
    for i, offset in enumerate((0.5, 3.5)):
        task_id, body = make_task_body(scheduled["id"], offset_deg=offset, task_index=i)
        upload(client, rig_headers, task_id, body)
        ids.append(task_id)
    metrics = client.get(
        f"/api/v1/sessions/{scheduled['id']}/metrics.csv", headers=therapist_headers
    )
    rows = list(csv.DictReader(io.StringIO(metrics.text)))
    assert [r["task_id"] for r in rows] == ids
    assert rows[1]["passed"] == "False"  # 3.5° off a 4° band scores below 60
    as_json = client.get(
        f"/api/v1/sessions/{scheduled['id']}/metrics.json", headers=therapist_headers
    ).json()
    assert len(as_json["tasks"]) == 2
    archive = zipfile.ZipFile(
        io.BytesIO(
            client.get(
                f"/api/v1/sessions/{scheduled['id']}/export.zip", headers=therapist_headers
            ).content
        )
    )
    names = archive.namelist()
    assert "data-dictionary.md" in names and "metrics.csv" in names and "session.json" in names
    assert sum(n.startswith("tasks/") for n in names) == 2
    subject_id = scheduled["subject_id"]
    subject_zip = zipfile.ZipFile(
        io.BytesIO(
            client.get(
                f"/api/v1/subjects/{subject_id}/export.zip", headers=therapist_headers
            ).content
        )
    )
    assert "subject.json" in subject_zip.namelist()
    assert "assessments.json" in subject_zip.namelist()
    assert sum(n.endswith(".csv") and "/tasks/" in n for n in subject_zip.namelist()) == 2
    sessions = client.get(
        f"/api/v1/subjects/{subject_id}/sessions", headers=therapist_headers
    ).json()
    assert sessions[0]["task_count"] == 2 and sessions[0]["mean_score"] is not None


def test_status_reports_follow_the_lifecycle(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
) -> None:
    url = f"/api/v1/rig/sessions/{scheduled['id']}/status"
    running = client.post(url, json={"status": "running"}, headers=rig_headers).json()
    assert running["status"] == "running" and running["started_at"] is not None
    done = client.post(url, json={"status": "completed"}, headers=rig_headers)
    assert done.json()["ended_at"] is not None
    assert client.post(url, json={"status": "completed"}, headers=rig_headers).status_code == 200
    assert client.post(url, json={"status": "running"}, headers=rig_headers).status_code == 409


def test_status_report_may_carry_the_rigs_time_within_the_sessions_lifetime(
    client: TestClient,
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
) -> None:
    """A fast simulated run reports its start and end on its simulated clock (issue 13
    item 9), so the session never ends before its last task; a time outside the
    session's lifetime is refused, naming the field, and changes nothing."""
    url = f"/api/v1/rig/sessions/{scheduled['id']}/status"
    created = datetime.fromisoformat(scheduled["created_at"])
    start, end = created + timedelta(seconds=1), created + timedelta(seconds=95)
    running = client.post(
        url, json={"status": "running", "at": start.isoformat()}, headers=rig_headers
    )
    assert running.status_code == 200, running.text
    assert datetime.fromisoformat(running.json()["started_at"]) == start
    for bad in (created - timedelta(days=1), created + timedelta(days=365)):
        refused = client.post(
            url, json={"status": "completed", "at": bad.isoformat()}, headers=rig_headers
        )
        assert refused.status_code == 422, refused.text
        assert "at" in refused.json()["error"]["fields"]
    naive = client.post(
        url, json={"status": "completed", "at": "2026-06-01T09:00:00"}, headers=rig_headers
    )
    assert naive.status_code == 422
    done = client.post(
        url, json={"status": "completed", "at": end.isoformat()}, headers=rig_headers
    )
    assert done.status_code == 200, done.text
    assert done.json()["status"] == "completed"
    assert datetime.fromisoformat(done.json()["ended_at"]) == end


def test_data_dictionary_doc_matches_generator() -> None:
    from backend.services.data_dictionary import data_dictionary_markdown

    assert (ROOT / "docs" / "data-dictionary.md").read_text() == data_dictionary_markdown()
