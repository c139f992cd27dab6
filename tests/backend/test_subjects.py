from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import AuditEvent, Subject

FULL = {
    "code": "P-017",
    "year_of_birth": 1952,
    "sex": "female",
    "height_cm": 162.5,
    "weight_kg": 61,
    "dominant_hand": "right",
    "impaired_side": "left",
    "diagnosis": "ischaemic stroke, 4 months",
    "group_label": "robot",
    "notes": "prefers morning sessions",
    "rom_left_min_deg": 5,
    "rom_left_max_deg": 80,
    "rom_right_min_deg": 0,
    "rom_right_max_deg": 110,
}


def test_create_get_update_roundtrip(client: TestClient, therapist_headers: dict[str, str]) -> None:
    created = client.post("/api/v1/subjects", json=FULL, headers=therapist_headers)
    assert created.status_code == 201, created.text
    subject = created.json()
    for key, value in FULL.items():
        assert subject[key] == value
    got = client.get(f"/api/v1/subjects/{subject['id']}", headers=therapist_headers).json()
    assert got == subject
    patched = client.patch(
        f"/api/v1/subjects/{subject['id']}",
        json={"notes": None, "weight_kg": 63},
        headers=therapist_headers,
    )
    assert patched.status_code == 200
    assert patched.json()["notes"] is None and patched.json()["weight_kg"] == 63
    assert patched.json()["height_cm"] == FULL["height_cm"]  # untouched fields stay


def test_only_code_is_required(client: TestClient, therapist_headers: dict[str, str]) -> None:
    assert (
        client.post("/api/v1/subjects", json={"code": "A1"}, headers=therapist_headers).status_code
        == 201
    )
    missing = client.post("/api/v1/subjects", json={}, headers=therapist_headers)
    assert missing.status_code == 422
    assert "code" in missing.json()["error"]["fields"]


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"code": "A1", "height_cm": 900}, "height_cm"),
        ({"code": "A1", "height_cm": "tall"}, "height_cm"),
        ({"code": "A1", "weight_kg": -3}, "weight_kg"),
        ({"code": "A1", "year_of_birth": 3000}, "year_of_birth"),
        ({"code": "A1", "impaired_side": "both"}, "impaired_side"),
        ({"code": "has space"}, "code"),
        ({"code": "A1", "shoe_size": 42}, "shoe_size"),
        ({"code": "A1", "rom_right_min_deg": 90, "rom_right_max_deg": 10}, "rom_right_max_deg"),
        ({"code": "A1", "rom_left_min_deg": -500}, "rom_left_min_deg"),
    ],
)
def test_bad_fields_are_named_and_nothing_is_stored(
    client: TestClient,
    therapist_headers: dict[str, str],
    db_session: Session,
    body: dict[str, object],
    field: str,
) -> None:
    response = client.post("/api/v1/subjects", json=body, headers=therapist_headers)
    assert response.status_code == 422
    error = response.json()["error"]
    assert error["code"] == "validation_error"
    assert field in error["fields"], error
    assert db_session.scalar(select(func.count()).select_from(Subject)) == 0


def test_malformed_json_is_422_naming_the_body(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    response = client.post(
        "/api/v1/subjects",
        content=b'{"code": "A1",',
        headers={**therapist_headers, "content-type": "application/json"},
    )
    assert response.status_code == 422
    assert "body" in response.json()["error"]["fields"]


def test_duplicate_code_is_409_case_insensitively(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    assert (
        client.post(
            "/api/v1/subjects", json={"code": "S001"}, headers=therapist_headers
        ).status_code
        == 201
    )
    dup = client.post("/api/v1/subjects", json={"code": "s001"}, headers=therapist_headers)
    assert dup.status_code == 409
    assert "code" in dup.json()["error"]["fields"]


def test_patch_that_breaks_rom_order_is_refused(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    sid = client.post("/api/v1/subjects", json=FULL, headers=therapist_headers).json()["id"]
    response = client.patch(
        f"/api/v1/subjects/{sid}", json={"rom_left_max_deg": 1}, headers=therapist_headers
    )
    assert response.status_code == 422
    assert "rom_left_max_deg" in response.json()["error"]["fields"]
    assert (
        client.get(f"/api/v1/subjects/{sid}", headers=therapist_headers).json()["rom_left_max_deg"]
        == 80
    )


def test_search_by_code_or_group_with_pagination(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    for i in range(7):
        group = "robot" if i % 2 else "control"
        client.post(
            "/api/v1/subjects",
            json={"code": f"S{i:03d}", "group_label": group},
            headers=therapist_headers,
        )
    robot = client.get("/api/v1/subjects", params={"q": "robot"}, headers=therapist_headers).json()
    assert robot["total"] == 3
    assert {s["code"] for s in robot["items"]} == {"S001", "S003", "S005"}
    by_code = client.get("/api/v1/subjects", params={"q": "s00"}, headers=therapist_headers).json()
    assert by_code["total"] == 7
    page2 = client.get(
        "/api/v1/subjects", params={"page": 2, "page_size": 3}, headers=therapist_headers
    ).json()
    assert [s["code"] for s in page2["items"]] == ["S003", "S004", "S005"]
    assert page2["total"] == 7
    percent = client.get("/api/v1/subjects", params={"q": "%"}, headers=therapist_headers).json()
    assert percent["total"] == 0  # LIKE wildcards in the query are literal


def test_archive_hides_but_never_deletes(
    client: TestClient, therapist_headers: dict[str, str], db_session: Session
) -> None:
    sid = client.post("/api/v1/subjects", json={"code": "OLD"}, headers=therapist_headers).json()[
        "id"
    ]
    archived = client.post(f"/api/v1/subjects/{sid}/archive", headers=therapist_headers)
    assert archived.status_code == 200 and archived.json()["archived_at"] is not None
    listing = client.get("/api/v1/subjects", headers=therapist_headers).json()
    assert listing["total"] == 0
    with_archived = client.get(
        "/api/v1/subjects", params={"include_archived": True}, headers=therapist_headers
    ).json()
    assert with_archived["total"] == 1
    assert client.delete(f"/api/v1/subjects/{sid}", headers=therapist_headers).status_code == 405
    restored = client.post(f"/api/v1/subjects/{sid}/restore", headers=therapist_headers)
    assert restored.json()["archived_at"] is None
    actions = db_session.scalars(
        select(AuditEvent.action).where(AuditEvent.entity == "subject")
    ).all()
    # The changes, in order; the two listings in between are recorded as reads.
    changes = [a for a in actions if a != "subject.list"]
    assert changes == ["subject.create", "subject.archive", "subject.restore"]
    assert actions.count("subject.list") == 2


def test_unknown_subject_is_404(client: TestClient, therapist_headers: dict[str, str]) -> None:
    response = client.get("/api/v1/subjects/999999", headers=therapist_headers)
    assert response.status_code == 404
    assert response.json()["error"]["code"] == "not_found"
