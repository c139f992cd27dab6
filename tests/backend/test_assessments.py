"""Clinical assessments: validation, pre/post ([KIM] Table III view), ROM history, JSON export."""

from __future__ import annotations

import json
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from backend.db.models import AuditEvent
from backend.services.assessments import assessments_json
from training.assessments import FMA_MOTOR_SECTIONS, FMA_SECTIONS


def full_marks(*sections: str) -> dict[str, int]:
    """Every item of the sections at its maximum."""
    return {i.key: i.max_points for s in FMA_SECTIONS if s.key in sections for i in s.items}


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
    # A 36 + B 4 = 40 points, C and D not scored (partial)
    "fma_items": {**full_marks("A"), "b_stability_elbow_90": 2, "b_repeated_elbow_90": 2},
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
        ({"fma_items": {"c_mass_flexion": 3}}, "fma_items.c_mass_flexion"),
        ({"fma_items": {"c_mass_flexion": 1.5}}, "fma_items.c_mass_flexion"),
        ({"fma_items": {"c_mass_flexion": True}}, "fma_items.c_mass_flexion"),
        ({"fma_items": {"a_reflex_flexors": 1}}, "fma_items.a_reflex_flexors"),  # 0 or 2
        ({"fma_items": {"item1": 2}}, "fma_items.item1"),  # not a catalogue item
        ({"fma_total": 10, "fma_items": {"c_mass_flexion": 2}}, "fma_total"),
        ({"ashworth": [{"muscle_group": "elbow", "grade": "5"}]}, "ashworth.0.grade"),
        ({"ashworth": [{"muscle_group": "elbow", "grade": "1++"}]}, "ashworth.0.grade"),
        ({"ashworth": [{"muscle_group": "elbow", "grade": 1}]}, "ashworth.0.grade"),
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


def test_fugl_meyer_item_by_item_totals_are_computed(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    items = {**full_marks("A", "B", "C", "D", "H"), "c_grasp_e_spherical": 1, "d_time": 0}
    r = client.post(
        url,
        json={"assessed_on": "2026-01-05", "assessor": "PT", "fma_items": items},
        headers=therapist_headers,
    )
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["fma_total"] == 66 - 1 - 2 and isinstance(body["fma_total"], int)
    sections = {s["key"]: s for s in body["fma_sections"]}
    assert list(sections) == ["A", "B", "C", "D", "H"]  # J not scored: left out
    assert (sections["A"]["points"], sections["A"]["max_points"]) == (36, 36)
    assert (sections["C"]["points"], sections["C"]["text"]) == (13, "C 13/14")
    assert sections["D"]["points"] == 4 and sections["D"]["complete"]
    assert sections["H"]["max_points"] == 12
    motor = body["fma_motor"]
    assert (motor["points"], motor["max_points"], motor["missing"]) == (63, 66, 0)
    assert motor["text"] == "A–D 63/66"
    # Only scored items are stored; a 0 is a score, not a gap.
    assert body["fma_items"]["d_time"] == 0 and "jm_elbow_flexion" not in body["fma_items"]


def test_partial_fugl_meyer_is_shown_as_partial(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    section_a = next(s for s in FMA_MOTOR_SECTIONS if s.key == "A")
    items = {i.key: i.scores[-1] for i in section_a.items[:14]}  # 4 of 18 not scored
    r = client.post(
        url,
        json={"assessed_on": "2026-01-05", "assessor": "PT", "fma_items": items},
        headers=therapist_headers,
    )
    assert r.status_code == 201, r.text
    (a,) = r.json()["fma_sections"]
    assert a["missing"] == 4 and not a["complete"]
    assert a["text"] == f"A {a['points']}/36 — 4 items not scored"
    motor = r.json()["fma_motor"]
    assert motor["missing"] == 33 - 14 and motor["points"] == a["points"]
    assert r.json()["fma_total"] == a["points"]


def test_typed_total_must_agree_with_items(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    base = {"assessed_on": "2026-01-05", "assessor": "PT", "fma_items": full_marks("B")}
    agreeing = client.post(url, json={**base, "fma_total": 10}, headers=therapist_headers)
    assert agreeing.status_code == 201 and agreeing.json()["fma_total"] == 10
    r = client.post(url, json={**base, "fma_total": 12}, headers=therapist_headers)
    assert r.status_code == 422
    assert "10" in r.json()["error"]["fields"]["fma_total"]
    # Total only (a paper record): kept as typed, no sections.
    paper = client.post(
        url,
        json={"assessed_on": "2026-01-05", "assessor": "PT", "fma_total": 28},
        headers=therapist_headers,
    ).json()
    assert paper["fma_total"] == 28 and paper["fma_sections"] == [] and paper["fma_motor"] is None


def test_ashworth_grades_round_trip(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    grades = ["0", "1", "1+", "2", "3", "4"]
    ashworth = [
        {"muscle_group": "elbow flexors", "side": side, "grade": g}
        for side, g in zip(["left", "right"], ["1+", "3"], strict=True)
    ] + [{"muscle_group": f"group {g}", "side": "left", "grade": g} for g in grades]
    r = client.post(
        url,
        json={"assessed_on": "2026-01-05", "assessor": "PT", "ashworth": ashworth},
        headers=therapist_headers,
    )
    assert r.status_code == 201, r.text
    got = client.get(f"{url}/{r.json()['id']}", headers=therapist_headers).json()
    assert got["ashworth"] == ashworth


def test_edit_keeps_the_previous_version_and_is_audited(
    client: TestClient,
    therapist_headers: dict[str, str],
    subject: dict[str, Any],
    session_factory: sessionmaker[Session],
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    first = {"assessed_on": "2026-01-05", "assessor": "PT", "fma_items": full_marks("A")}
    created = client.post(url, json=first, headers=therapist_headers).json()
    assert created["version"] == 1 and created["updated_at"] is None
    one = f"{url}/{created['id']}"
    second = {**first, "fma_items": {**full_marks("A", "B")}, "notes": "wrist added"}
    r = client.put(one, json=second, headers=therapist_headers)
    assert r.status_code == 200, r.text
    assert r.json()["version"] == 2 and r.json()["fma_total"] == 46
    bad = client.put(
        one, json={**second, "fma_items": {"b_circumduction": 3}}, headers=therapist_headers
    )
    assert bad.status_code == 422 and "fma_items.b_circumduction" in bad.json()["error"]["fields"]
    third = {**second, "fma_items": {**second["fma_items"], "b_circumduction": 0}}
    assert client.put(one, json=third, headers=therapist_headers).json()["version"] == 3

    current = client.get(one, headers=therapist_headers).json()
    assert current["version"] == 3 and current["fma_total"] == 44
    assert current["notes"] == "wrist added" and current["id"] == created["id"]
    history = client.get(f"{one}/versions", headers=therapist_headers).json()
    assert history["current_version"] == 3
    assert [v["version"] for v in history["versions"]] == [2, 1]  # newest first
    v1 = history["versions"][1]
    assert v1["content"]["fma_total"] == 36 and v1["content"]["notes"] is None
    assert v1["content"]["fma_sections"][0]["text"] == "A 36/36"
    assert v1["superseded_by"] == "therapist@clinic.test"
    # The list shows only the current version.
    listed = client.get(url, headers=therapist_headers).json()["items"]
    assert [(a["id"], a["version"]) for a in listed] == [(created["id"], 3)]

    with session_factory() as s:
        edits = list(
            s.query(AuditEvent)
            .filter(AuditEvent.action == "assessment.update")
            .order_by(AuditEvent.id)
        )
    assert [e.entity_id for e in edits] == [str(created["id"])] * 2
    assert (edits[0].detail or {})["previous_version"] == 1
    assert (edits[0].detail or {})["changed"] == ["fma_items", "fma_total", "notes"]
    assert edits[0].actor_email == "therapist@clinic.test"

    # Deleting removes the versions too; the audit row keeps them.
    assert client.delete(one, headers=therapist_headers).status_code == 204
    assert client.get(f"{one}/versions", headers=therapist_headers).status_code == 404
    with session_factory() as s:
        (gone,) = s.query(AuditEvent).filter(AuditEvent.action == "assessment.delete")
    assert [v["version"] for v in (gone.detail or {})["earlier_versions"]] == [2, 1]


def test_edit_of_another_subjects_assessment_is_not_found(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    created = client.post(url, json=PRE, headers=therapist_headers).json()
    other = client.post("/api/v1/subjects", json={"code": "AS-2"}, headers=therapist_headers)
    wrong = f"/api/v1/subjects/{other.json()['id']}/assessments/{created['id']}"
    assert client.put(wrong, json=PRE, headers=therapist_headers).status_code == 404
    assert client.get(wrong, headers=therapist_headers).status_code == 404


def test_comparison_per_item_group(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    pre_items = {**full_marks("A", "H"), "b_circumduction": 0}
    pre_items.update({k: 0 for k in full_marks("B", "C", "D")})
    pre_items["a_normal_reflex_activity"] = 0  # A 34
    post_items = {**full_marks("A", "B", "D")}
    post_items.update({k: 1 for k in full_marks("C")})  # C 7
    for when, items in (("2026-01-05", pre_items), ("2026-03-05", post_items)):
        r = client.post(
            url,
            json={"assessed_on": when, "assessor": "PT", "fma_items": items},
            headers=therapist_headers,
        )
        assert r.status_code == 201, r.text
    rows = {
        r["key"]: r for r in client.get(url, headers=therapist_headers).json()["comparison"]["rows"]
    }
    assert list(rows)[:6] == ["fma_total", "fma:A", "fma:B", "fma:C", "fma:D", "fma:H"]
    a, b, c, d = (rows[f"fma:{k}"] for k in "ABCD")
    assert (a["pre"], a["post"], a["difference"], a["max_points"]) == (34, 36, 2, 36)
    assert (b["pre"], b["post"], b["difference"]) == (0, 10, 10)
    assert b["percent"] is None and "pre value is 0" in b["note"]
    assert (c["pre"], c["post"], d["post"]) == (0, 7, 6)
    total = rows["fma_total"]
    assert (total["pre"], total["post"], total["difference"]) == (34, 59, 25)
    assert all(isinstance(total[k], int) for k in ("pre", "post", "difference"))
    assert total["group"] == "fugl_meyer" and total["pre_missing"] == 0
    assert rows["fma:H"]["post"] is None and "only before" in rows["fma:H"]["note"]


def test_comparison_notes_partial_sections(
    client: TestClient, therapist_headers: dict[str, str], subject: dict[str, Any]
) -> None:
    url = f"/api/v1/subjects/{subject['id']}/assessments"
    partial = dict(list(full_marks("C").items())[:5])  # 2 of 7 hand items not scored
    for when, items in (("2026-01-05", partial), ("2026-03-05", full_marks("C"))):
        client.post(
            url,
            json={"assessed_on": when, "assessor": "PT", "fma_items": items},
            headers=therapist_headers,
        )
    rows = {
        r["key"]: r for r in client.get(url, headers=therapist_headers).json()["comparison"]["rows"]
    }
    c = rows["fma:C"]
    assert (c["pre_missing"], c["post_missing"]) == (2, 0)
    assert "partial: 2 items not scored before" in c["note"]
