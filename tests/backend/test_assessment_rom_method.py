"""A range of motion measured on the rig (issue 16 item 1): its method, the 5° rule, applying
it to the subject only when asked, and its method in the ROM history."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient


@pytest.fixture
def subject(client: TestClient, therapist_headers: dict[str, str]) -> dict[str, Any]:
    r = client.post("/api/v1/subjects", json={"code": "RM-1"}, headers=therapist_headers)
    assert r.status_code == 201
    return r.json()


RIG = {
    "assessed_on": "2026-05-01",
    "assessor": "PT Rig",
    "rom_method": "passive",
    "rom_left_min_deg": -3.5,
    "rom_left_max_deg": 101.25,
}


def test_a_rig_measured_rom_is_stored_with_its_method_and_not_applied_unless_asked(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    r = client.post(url, json=RIG, headers=therapist_headers)
    assert r.status_code == 201, r.text
    assert r.json()["rom_method"] == "passive"
    listed = client.get(url, headers=therapist_headers).json()
    (entry,) = listed["rom_history"]
    assert entry["rom_method"] == "passive" and entry["left_span_deg"] == pytest.approx(104.75)
    assert entry["right_span_deg"] is None
    # Proposed, not applied: the subject's ROM (the rig's limits) is unchanged.
    assert listed["current_rom"]["rom_left_max_deg"] is None
    body = {**RIG, "rom_method": "active", "rom_left_max_deg": 90.0}
    r = client.post(url, params={"apply_rom": "true"}, json=body, headers=therapist_headers)
    assert r.status_code == 201, r.text
    now = client.get(f"/api/v1/subjects/{subject['id']}", headers=therapist_headers).json()
    assert (now["rom_left_min_deg"], now["rom_left_max_deg"]) == (-3.5, 90.0)
    assert now["rom_right_min_deg"] is None  # the side not measured keeps its value
    methods = [
        e["rom_method"] for e in client.get(url, headers=therapist_headers).json()["rom_history"]
    ]
    assert methods == ["passive", "active"]


@pytest.mark.parametrize(
    ("change", "field"),
    [
        # Under 5° on the rig: a handle that was not moved.
        ({"rom_left_min_deg": 10.0, "rom_left_max_deg": 14.5}, "rom_left_max_deg"),
        ({"rom_method": "guess"}, "rom_method"),
        (
            {
                "rom_method": "goniometer",
                "rom_left_min_deg": None,
                "rom_left_max_deg": None,
                "fma_total": 20,
            },
            "rom_method",
        ),
        # Beyond what the rig allows (its position limits) when applied.
        ({"rom_left_max_deg": 179.0}, "rom_left_max_deg"),
    ],
)
def test_bad_rom_is_refused_naming_the_field_and_nothing_is_stored(
    client: TestClient,
    therapist_headers: dict[str, str],
    subject: dict[str, Any],
    change: dict[str, Any],
    field: str,
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    body = {k: v for k, v in {**RIG, **change}.items() if v is not None}
    r = client.post(url, params={"apply_rom": "true"}, json=body, headers=therapist_headers)
    assert r.status_code == 422, r.text
    assert field in r.json()["error"]["fields"], r.json()
    assert client.get(url, headers=therapist_headers).json()["items"] == []
    now = client.get(f"/api/v1/subjects/{subject['id']}", headers=therapist_headers).json()
    assert now["rom_left_max_deg"] is None


def test_a_goniometer_reading_may_be_under_five_degrees(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    body = {**RIG, "rom_method": "goniometer", "rom_left_min_deg": 10.0, "rom_left_max_deg": 12.0}
    r = client.post(url, json=body, headers=therapist_headers)
    assert r.status_code == 201, r.text
