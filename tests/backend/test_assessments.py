"""Clinical assessments: validation, pre/post ([KIM] Table III view), ROM history, JSON export."""

from __future__ import annotations

import json
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from backend.services.assessments import assessments_json


@pytest.fixture
def subject(client: TestClient, therapist_headers: dict[str, str]) -> dict[str, Any]:
    r = client.post("/api/v1/subjects", json={"code": "AS-1"}, headers=therapist_headers)
    assert r.status_code == 201
    return r.json()


PRE = {
    "assessed_on": "2026-01-10",
    "timepoint": "pre",
    "assessor": "Dr. A",
    "fma_total": 30,
    "ashworth": [
        {"muscle_group": "elbow flexors", "side": "left", "grade": "2"},
        {"muscle_group": "wrist flexors", "side": "left", "grade": "1+"},
    ],
    "measures": [
        {"name": "grip strength", "value": 10, "unit": "kg"},
        {"name": "box and block", "value": 0, "unit": "blocks"},
    ],
    "rom_left_min_deg": -5,
    "rom_left_max_deg": 60,
}
POST = {
    "assessed_on": "2026-03-10",
    "timepoint": "post",
    "assessor": "Dr. B",
    "fma_items": {f"item{i}": 2 for i in range(20)},  # 40 points
    "ashworth": [{"muscle_group": "elbow flexors", "side": "left", "grade": "1+"}],
    "measures": [
        {"name": "grip strength", "value": 12, "unit": "kg"},
        {"name": "box and block", "value": 5, "unit": "blocks"},
    ],
    "rom_left_min_deg": -10,
    "rom_left_max_deg": 80,
    "notes": "after 24 sessions",
}


def test_pre_post_differences_and_rom_history(
    client: TestClient,
    therapist_headers: dict[str, str],
    subject: dict[str, Any],
    session_factory: sessionmaker[Session],
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    post = client.post(url, json=POST, headers=therapist_headers)  # entered out of order
    assert post.status_code == 201, post.text
    assert post.json()["fma_total"] == 40  # the items' sum
    assert client.post(url, json=PRE, headers=therapist_headers).status_code == 201
    body = client.get(url, headers=therapist_headers).json()
    assert [a["timepoint"] for a in body["items"]] == ["pre", "post"]  # by date
    rows = {r["key"]: r for r in body["comparison"]["rows"]}
    fma = rows["fma_total"]
    assert (fma["pre"], fma["post"], fma["difference"]) == (30, 40, 10)
    assert fma["percent"] == pytest.approx(100 / 3)
    mas = rows["ashworth:elbow flexors:left"]
    assert (mas["pre"], mas["post"], mas["difference"], mas["percent"]) == (2, 1.5, -0.5, None)
    assert "ordinal" in mas["note"]
    assert rows["ashworth:wrist flexors:left"]["post"] is None
    grip = rows["measure:grip strength:kg"]
    assert grip["difference"] == 2 and grip["percent"] == pytest.approx(20)
    bb = rows["measure:box and block:blocks"]
    assert bb["difference"] == 5 and bb["percent"] is None and "0" in bb["note"]
    rom = rows["rom:left"]
    assert (rom["pre"], rom["post"], rom["difference"]) == (65, 90, 25)
    assert [h["left_span_deg"] for h in body["rom_history"]] == [65, 90]
    assert body["current_rom"]["rom_left_max_deg"] is None  # apply_rom not asked

    with session_factory() as s:
        exported = json.loads(assessments_json(s, subject["id"]))
    assert len(exported["items"]) == 2 and exported["comparison"]["rows"]


def test_one_assessment_has_no_comparison(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    assert client.post(url, json=PRE, headers=therapist_headers).status_code == 201
    comp = client.get(url, headers=therapist_headers).json()["comparison"]
    assert comp["rows"] == [] and "two assessments" in comp["note"]


def test_apply_rom_updates_the_subject(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    body = {
        "assessed_on": "2026-02-01",
        "assessor": "PT",
        "rom_left_min_deg": 0,
        "rom_left_max_deg": 70,
        "rom_right_min_deg": -5,
        "rom_right_max_deg": 95,
    }
    r = client.post(url, params={"apply_rom": "true"}, json=body, headers=therapist_headers)
    assert r.status_code == 201, r.text
    current = client.get(f"/api/v1/subjects/{subject['id']}", headers=therapist_headers).json()
    assert current["rom_left_max_deg"] == 70 and current["rom_right_min_deg"] == -5


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"fma_total": 67}, "fma_total"),
        ({"fma_total": -1}, "fma_total"),
        ({"fma_items": {"a": 3}}, "fma_items"),
        ({"fma_total": 10, "fma_items": {"a": 2}}, "fma_items"),
        ({"ashworth": [{"muscle_group": "elbow", "grade": "5"}]}, "ashworth.0.grade"),
        ({"measures": [{"name": "x", "value": "NaN"}]}, "measures.0.value"),
        ({"rom_left_min_deg": 50, "rom_left_max_deg": 10}, "rom_left_max_deg"),
        ({"rom_left_min_deg": 5}, "rom_left_max_deg"),
        ({"assessor": ""}, "assessor"),
        ({"assessed_on": "2026-06-02"}, "assessed_on"),  # the test clock says 2026-06-01
        ({}, "body"),
    ],
)
def test_out_of_range_scores_are_refused(
    client: TestClient,
    therapist_headers: dict[str, str],
    subject: dict[str, Any],
    change: dict[str, Any],
    field: str,
) -> None:
    body = {"assessed_on": "2026-01-01", "assessor": "X", **change}
    if not change:
        body = {"assessed_on": "2026-01-01", "assessor": "X"}
    r = client.post(
        f"/api/v1/subjects/{subject['id']}/assessments", json=body, headers=therapist_headers
    )
    assert r.status_code == 422, r.text
    assert field in r.json()["error"]["fields"], r.json()


def test_delete_and_not_found(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    created = client.post(url, json=PRE, headers=therapist_headers).json()
    assert client.delete(f"{url}/{created['id']}", headers=therapist_headers).status_code == 204
    assert client.delete(f"{url}/{created['id']}", headers=therapist_headers).status_code == 404
    assert (
        client.get("/api/v1/subjects/999999/assessments", headers=therapist_headers).status_code
        == 404
    )
    bad = client.get(url, params={"pre_id": 123456}, headers=therapist_headers)
    assert bad.status_code == 422 and "pre_id" in bad.json()["error"]["fields"]
