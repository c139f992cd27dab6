"""Metrics tables behind the report's and the subject page's download buttons (issue 13 item 4).

One table (one row per task attempt, units in the column names), three renderings:
CSV, Parquet and MATLAB, for a session and for a subject (all its sessions, with
session number and date). Each must parse with the tool a researcher would use and
hold exactly the metrics stored for each task.
"""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.io
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from tests.backend.conftest import login, make_user
from tests.backend.recordings import make_task_body, upload_task

SUBJECT = {
    "code": "S-EXP",
    "impaired_side": "left",
    "rom_left_min_deg": -10,
    "rom_left_max_deg": 90,
    "rom_right_min_deg": -5,
    "rom_right_max_deg": 100,
}
CHECKED = ("score", "theta_bar_deg", "theta_sd_deg", "omega_sd_dps", "rom_deg", "travel_deg")
FORMATS = ("csv", "parquet", "mat")


@pytest.fixture
def seeded(
    client: TestClient, therapist_headers: dict[str, str], admin_headers: dict[str, str]
) -> dict[str, Any]:
    """A subject with two sessions: two tasks in the first (one below 60), one in the second."""
    rig = client.post("/api/v1/rigs", json={"name": "rig-exp"}, headers=admin_headers).json()
    rig_headers = {"Authorization": f"Bearer {rig['token']}"}
    subject = client.post("/api/v1/subjects", json=SUBJECT, headers=therapist_headers).json()
    sessions: list[dict[str, Any]] = []
    tasks: dict[str, list[str]] = {}
    for offsets in ((0.5, 3.5), (1.2,)):
        created = client.post(
            "/api/v1/sessions",
            json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol_name": "quick-demo"},
            headers=therapist_headers,
        )
        assert created.status_code == 201, created.text
        sessions.append(created.json())
        tasks[created.json()["id"]] = []
        for i, offset in enumerate(offsets):
            task_id, body = make_task_body(created.json()["id"], offset_deg=offset, task_index=i)
            assert upload_task(client, rig_headers, task_id, body).status_code == 200
            tasks[created.json()["id"]].append(task_id)
    return {"subject": subject, "sessions": sessions, "tasks": tasks}


def _parse(fmt: str, content: bytes) -> list[dict[str, Any]]:
    """Rows as dicts, whatever the format; numbers as float, a missing value None."""
    if fmt == "csv":
        return [
            {k: (None if v == "" else v) for k, v in row.items()}
            for row in csv.DictReader(io.StringIO(content.decode()))
        ]
    if fmt == "parquet":
        return pq.read_table(io.BytesIO(content)).to_pylist()
    mat = scipy.io.loadmat(io.BytesIO(content))
    names = [str(np.ravel(n)[0]) for n in mat["column_names"].ravel()]
    n_rows = mat["task_id"].shape[0]
    rows = []
    for i in range(n_rows):
        row: dict[str, Any] = {}
        for name in names:
            cell = mat[name][i, 0] if mat[name].ndim == 2 else mat[name][i]
            if isinstance(cell, np.ndarray):  # a cell of text
                text = str(cell[0]) if cell.size else ""
                row[name] = text or None
            else:
                row[name] = None if math.isnan(float(cell)) else float(cell)
        rows.append(row)
    return rows


def _number(value: Any) -> float | None:
    return None if value is None else float(value)


def _check_rows(
    client: TestClient, headers: dict[str, str], rows: list[dict[str, Any]], task_ids: list[str]
) -> None:
    assert [r["task_id"] for r in rows] == task_ids
    for row in rows:
        stored = client.get(f"/api/v1/tasks/{row['task_id']}", headers=headers).json()
        for key in CHECKED:
            expected = stored["metrics"][key]
            assert expected is not None, key
            assert _number(row[key]) == pytest.approx(expected, rel=1e-12, abs=1e-12), key
        assert _number(row["duration_s"]) == pytest.approx(stored["duration_s"])
        assert _number(row["sample_count"]) == stored["sample_count"]


@pytest.mark.parametrize("fmt", FORMATS)
def test_session_metrics_table_in_every_format_holds_the_stored_metrics(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any], fmt: str
) -> None:
    session_id = seeded["sessions"][0]["id"]
    response = client.get(f"/api/v1/sessions/{session_id}/metrics.{fmt}", headers=therapist_headers)
    assert response.status_code == 200, response.text
    assert response.headers["content-length"] == str(len(response.content))
    assert (
        response.headers["content-disposition"]
        == f'attachment; filename="session-{session_id}-metrics.{fmt}"'
    )
    rows = _parse(fmt, response.content)
    _check_rows(client, therapist_headers, rows, seeded["tasks"][session_id])
    assert {r["session_id"] for r in rows} == {session_id}
    assert "session_number" not in rows[0]  # only a subject's table numbers its sessions
    # Passed: True for the 0.5° task, False for the one 3.5° off a 4° band.
    passed = [r["passed"] for r in rows]
    assert passed in ([True, False], ["True", "False"], [1.0, 0.0])


@pytest.mark.parametrize("fmt", FORMATS)
def test_subject_metrics_table_has_every_session_with_number_and_date(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any], fmt: str
) -> None:
    subject = seeded["subject"]
    response = client.get(
        f"/api/v1/subjects/{subject['id']}/metrics.{fmt}", headers=therapist_headers
    )
    assert response.status_code == 200, response.text
    assert response.headers["content-length"] == str(len(response.content))
    assert (
        f'filename="subject-{subject["code"]}-metrics.{fmt}"'
        in (response.headers["content-disposition"])
    )
    rows = _parse(fmt, response.content)
    # Oldest first (created_at, then id: the test clock gives both the same created_at).
    first, second = sorted(seeded["sessions"], key=lambda s: (s["created_at"], s["id"]))
    expected_ids = seeded["tasks"][first["id"]] + seeded["tasks"][second["id"]]
    _check_rows(client, therapist_headers, rows, expected_ids)
    per_row = [first] * len(seeded["tasks"][first["id"]]) + [second] * len(
        seeded["tasks"][second["id"]]
    )
    assert [_number(r["session_number"]) for r in rows] == [1] * len(
        seeded["tasks"][first["id"]]
    ) + [2] * len(seeded["tasks"][second["id"]])
    assert [r["session_id"] for r in rows] == [s["id"] for s in per_row]
    for row, session in zip(rows, per_row, strict=True):
        expected = session["started_at"] or session["created_at"]
        assert str(row["session_date"])[:19] == expected[:19]


def test_parquet_names_units_and_types(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any]
) -> None:
    subject_id = seeded["subject"]["id"]
    content = client.get(
        f"/api/v1/subjects/{subject_id}/metrics.parquet", headers=therapist_headers
    ).content
    schema = pq.read_schema(io.BytesIO(content))
    assert schema.field("theta_bar_deg").metadata[b"unit"] == b"deg"
    assert schema.field("omega_sd_dps").metadata[b"unit"] == b"deg/s"
    assert str(schema.field("passed").type) == "bool"
    assert str(schema.field("attempt").type) == "int64"
    assert str(schema.field("score").type) == "double"
    # Torque metrics are undefined without torque channels: null, never NaN.
    table = pq.read_table(io.BytesIO(content))
    assert table.column("eta_e_pct").null_count == table.num_rows


def test_mat_lists_columns_and_units(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any]
) -> None:
    session_id = seeded["sessions"][0]["id"]
    mat = scipy.io.loadmat(
        io.BytesIO(
            client.get(
                f"/api/v1/sessions/{session_id}/metrics.mat", headers=therapist_headers
            ).content
        )
    )
    names = [str(np.ravel(n)[0]) for n in mat["column_names"].ravel()]
    units = [str(np.ravel(u)[0]) if np.size(u) else "" for u in mat["units"].ravel()]
    assert dict(zip(names, units, strict=True))["theta_sd_deg"] == "deg"
    assert mat["score"].shape == (2, 1)
    assert np.isnan(mat["eta_e_pct"]).all()  # MATLAB has no null: NaN, as documented


@pytest.mark.parametrize("fmt", FORMATS)
def test_unknown_session_or_subject_is_404(
    client: TestClient, therapist_headers: dict[str, str], fmt: str
) -> None:
    missing_session = client.get(
        "/api/v1/sessions/00000000-0000-4000-8000-000000000000/metrics." + fmt,
        headers=therapist_headers,
    )
    assert missing_session.status_code == 404
    assert missing_session.json()["error"]["status"] == 404
    assert (
        client.get(f"/api/v1/subjects/999999/metrics.{fmt}", headers=therapist_headers).status_code
        == 404
    )


@pytest.mark.parametrize("fmt", FORMATS)
def test_subject_role_may_not_download_metrics(
    client: TestClient,
    session_factory: sessionmaker[Session],
    seeded: dict[str, Any],
    fmt: str,
) -> None:
    make_user(session_factory, "patient@clinic.test", "subject")
    patient = login(client, "patient@clinic.test")
    client.cookies.clear()
    session_id = seeded["sessions"][0]["id"]
    subject_id = seeded["subject"]["id"]
    for path in (f"/sessions/{session_id}/metrics.{fmt}", f"/subjects/{subject_id}/metrics.{fmt}"):
        response = client.get(f"/api/v1{path}", headers=patient)
        assert response.status_code == 403, path
        assert b"task_id" not in response.content
