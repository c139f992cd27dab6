"""Adaptive difficulty on the backend (SPEC §8, issue 16): each task's difficulty and
step stored on ingest (all or nothing), exported, re-computed offline, carried over to
the next session unless a therapist resets it, and shown per task and per session."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import Recording, TaskAdjustment, TaskAttempt
from tests.backend.adaptive import START, adaptive_body, schedule_adaptive
from tests.backend.recordings import upload_task
from tests.backend.test_sessions_ingest import SUBJECT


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
