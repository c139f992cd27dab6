"""CSV formula injection (issue 14 item 7): no CSV the backend writes starts a text cell
with = + - @ tab or CR (OWASP: such a cell gets a leading single quote); numbers,
negative ones included, stay plain numbers. SQLite and PostgreSQL."""

from __future__ import annotations

import csv
import io
import math
import zipfile
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from backend.db.models import Subject
from backend.services.csv_cells import FORMULA_PREFIXES, csv_cell, csv_text
from tests.backend.recordings import make_task_body, upload_task
from tests.backend.test_dashboards import add_attempt, add_rig, add_session
from training import catalogue

FAULT = '=HYPERLINK("http://x","y")'
#: Labels the subject form accepts as typed (it trims surrounding whitespace, so the
#: tab-led label is stored directly, as an import or an older version could have).
FORM_LABELS = ("+cmd", "@SUM(1)", "-2+3")
RAW_LABELS = ("\tx", "\r=1+1")
ROM = {
    "impaired_side": "left",
    "rom_left_min_deg": -10,
    "rom_left_max_deg": 90,
    "rom_right_min_deg": -5,
    "rom_right_max_deg": 100,
}
PHASE = [("active-assisted", "left-to-right", "bimanual")]

#: Columns that hold numbers (or are empty) in each CSV.
METRIC_NUMBERS = {
    "session_number",
    "phase_index",
    "task_index",
    "attempt",
    "measured_side",
    "duration_s",
    "sample_count",
    "speed_dps",
    "band_width_deg",
    *catalogue.metric_keys(),
}
COHORT_NUMBERS = {
    "subject_id",
    "n_sessions",
    "first",
    "last",
    "change",
    "slope_per_session",
    "improvement_pct",
    "value",
}


# --------------------------------------------------------------------------- the cell rule


@pytest.mark.parametrize(
    ("value", "written"),
    [
        ("=1+1", "'=1+1"),
        (FAULT, "'" + FAULT),
        ("+cmd", "'+cmd"),
        ("-2+3", "'-2+3"),
        ("-1.5", "'-1.5"),  # text that looks like a number is still text
        ("@SUM(1)", "'@SUM(1)"),
        ("\tx", "'\tx"),
        ("\r=1", "'\r=1"),
        ("robot", "robot"),
        ("a=b", "a=b"),  # only the first character counts
        (" =1", " =1"),
        ("", ""),
        (None, ""),
        (-1.5, -1.5),  # numbers are never touched
        (-3, -3),
        (0.0, 0.0),
        (True, True),
        (np.float64(-2.25), np.float64(-2.25)),
        (np.int64(-7), np.int64(-7)),
    ],
)
def test_csv_cell(value: Any, written: Any) -> None:
    out = csv_cell(value)
    assert out == written and type(out) is type(written)


def test_csv_text_quotes_and_round_trips() -> None:
    text = csv_text(
        ["label", "change"],
        [[FAULT, -1.5], ["-2+3", -0.25], ["a,b\nc", None], ["x\r=1+1", 2]],
    )
    # A carriage return inside a cell is quoted: a spreadsheet must not start a row there.
    assert text.endswith('"x\r=1+1",2\n') and "\r\n" not in text
    rows = list(csv.reader(io.StringIO(text, newline="")))
    assert rows == [
        ["label", "change"],
        ["'" + FAULT, "-1.5"],
        ["'-2+3", "-0.25"],
        ["a,b\nc", ""],
        ["x\r=1+1", "2"],
    ]


# --------------------------------------------------------------------------- every endpoint


def assert_safe(rows: list[dict[str, str]], numeric: set[str], where: str) -> None:
    """No text cell starts a formula; every numeric column holds plain numbers."""
    assert rows, f"{where}: no rows"
    for row in rows:
        for name, cell in row.items():
            if name in numeric:
                if cell != "":
                    value = float(cell)  # a plain number, not "'-1.5"
                    assert math.isfinite(value), f"{where}: {name}={cell!r}"
                continue
            assert not cell.startswith(FORMULA_PREFIXES), f"{where}: {name}={cell!r}"


def read_csv(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


def recovered(cell: str) -> str:
    """The original text of a neutralised cell."""
    return cell[1:] if cell.startswith("'") and cell[1:].startswith(FORMULA_PREFIXES) else cell


@pytest.fixture
def rig(client: TestClient, admin_headers: dict[str, str]) -> dict[str, Any]:
    created = client.post("/api/v1/rigs", json={"name": "rig-csv"}, headers=admin_headers)
    assert created.status_code == 201, created.text
    return created.json()


@pytest.fixture
def seeded(
    client: TestClient,
    therapist_headers: dict[str, str],
    rig: dict[str, Any],
    db_session: Session,
) -> dict[str, Any]:
    """Subject '+cmd' has a session through the API with an aborted task whose fault reason is
    a formula; every labelled subject also has two sessions whose score falls (90 → 70: a
    negative change, slope and improvement) and a task with θ̄ = −1.5 (a negative number in
    the metrics table)."""
    ids: dict[str, int] = {}
    for i, label in enumerate(FORM_LABELS):
        r = client.post(
            "/api/v1/subjects",
            json={"code": f"CSV-{i}", "group_label": label, **ROM},
            headers=therapist_headers,
        )
        assert r.status_code == 201, r.text
        assert r.json()["group_label"] == label
        ids[label] = r.json()["id"]
    for i, label in enumerate(RAW_LABELS):
        subject = Subject(code=f"CSV-RAW-{i}", group_label=label)
        db_session.add(subject)
        db_session.flush()
        ids[label] = subject.id
    db_rig = add_rig(db_session, "rig-csv-db")
    for day, label in enumerate(ids):
        subject = db_session.get(Subject, ids[label])
        assert subject is not None
        first = add_session(db_session, subject, db_rig, 2 * day, PHASE)
        add_attempt(db_session, first, score=90.0, theta=(-1.5, 2.0, 3.0))
        last = add_session(db_session, subject, db_rig, 2 * day + 1, PHASE)
        add_attempt(db_session, last, score=70.0, theta=(-1.5, 2.0, 3.0))
    db_session.commit()

    session = client.post(
        "/api/v1/sessions",
        json={"subject_id": ids["+cmd"], "protocol_name": "quick-demo", "rig_id": rig["id"]},
        headers=therapist_headers,
    )
    assert session.status_code == 201, session.text
    session_id = session.json()["id"]
    task_id, body = make_task_body(session_id, status="aborted", fault_reason=FAULT)
    rig_headers = {"Authorization": f"Bearer {rig['token']}"}
    assert upload_task(client, rig_headers, task_id, body).status_code == 200
    task = client.get(f"/api/v1/tasks/{task_id}", headers=therapist_headers).json()
    assert task["fault_reason"] == FAULT  # stored as the rig sent it
    return {"ids": ids, "session_id": session_id, "task_id": task_id}


def test_metrics_csvs_neutralise_the_fault_reason(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any]
) -> None:
    sid, subject_id = seeded["session_id"], seeded["ids"]["+cmd"]
    for url in (
        f"/api/v1/sessions/{sid}/metrics.csv",
        f"/api/v1/subjects/{subject_id}/metrics.csv",
    ):
        r = client.get(url, headers=therapist_headers)
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        rows = read_csv(r.text)
        assert_safe(rows, METRIC_NUMBERS, url)
        faulted = next(row for row in rows if row["task_id"] == seeded["task_id"])
        assert faulted["fault_reason"] == "'" + FAULT
        assert recovered(faulted["fault_reason"]) == FAULT
        if "subjects" in url:  # the DB-seeded attempts: θ̄ = −1.5 stays a number
            assert [r["theta_bar_deg"] for r in rows if r["task_id"] != seeded["task_id"]] == [
                "-1.5",
                "-1.5",
            ]
    # Other formats keep the text as it is.
    as_json = client.get(f"/api/v1/sessions/{sid}/metrics.json", headers=therapist_headers)
    assert as_json.json()["tasks"][0]["fault_reason"] == FAULT


def test_zip_csvs_are_safe(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any]
) -> None:
    sid, subject_id = seeded["session_id"], seeded["ids"]["+cmd"]
    for url in (f"/api/v1/sessions/{sid}/export.zip", f"/api/v1/subjects/{subject_id}/export.zip"):
        r = client.get(url, headers=therapist_headers)
        assert r.status_code == 200, r.text
        archive = zipfile.ZipFile(io.BytesIO(r.content))
        csvs = [n for n in archive.namelist() if n.endswith(".csv")]
        metrics = [n for n in csvs if n.endswith("metrics.csv")]
        samples = [n for n in csvs if "/tasks/" in f"/{n}"]
        assert metrics and samples, archive.namelist()
        for name in metrics:
            rows = read_csv(archive.read(name).decode())
            assert_safe(rows, METRIC_NUMBERS, f"{url}:{name}")
            reasons = [recovered(row["fault_reason"]) for row in rows]
            if seeded["task_id"] in {row["task_id"] for row in rows}:
                assert FAULT in reasons
        for name in samples:
            rows = read_csv(archive.read(name).decode())
            # Every sample column is a number; ω_ref runs negative on the way back.
            assert_safe(rows, set(rows[0]), f"{url}:{name}")
            assert any(row["omega_ref_dps"].startswith("-") for row in rows)
        # The subject's record keeps the label as entered.
        if "subjects" in url:
            assert b'"+cmd"' in archive.read("subject.json")
    task_csv = client.get(
        f"/api/v1/tasks/{seeded['task_id']}/samples.csv", headers=therapist_headers
    )
    assert task_csv.status_code == 200
    rows = read_csv(task_csv.text)
    assert_safe(rows, set(rows[0]), "samples.csv")


@pytest.mark.parametrize(("a", "b"), [("+cmd", "@SUM(1)"), ("-2+3", "\tx"), ("\r=1+1", "+cmd")])
def test_cohort_csv_neutralises_group_labels(
    client: TestClient, therapist_headers: dict[str, str], seeded: dict[str, Any], a: str, b: str
) -> None:
    params = {"a_group": a, "b_group": b, "metric": "score"}
    r = client.get("/api/v1/cohorts/compare.csv", params=params, headers=therapist_headers)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv"), r.text
    rows = read_csv(r.text)
    assert_safe(rows, COHORT_NUMBERS, "cohort csv")
    assert {row["group_label"] for row in rows} == {"'" + a, "'" + b}
    assert {recovered(row["group_label"]) for row in rows} == {a, b}
    for row in rows:
        # 90 → 70 over two sessions: change −20, slope −20 per session, improvement −22.2 %.
        assert float(row["change"]) == pytest.approx(-20.0)
        assert row["change"].startswith("-") and row["slope_per_session"].startswith("-")
        assert float(row["improvement_pct"]) == pytest.approx(-200 / 9)
