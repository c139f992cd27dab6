"""422 wording (issue 13 item 6): a person reads the field's name and unit,
never pydantic's raw text ("Input should be …") nor a regular expression; the
field path stays the key, and `issues` carries kind and limits for clients."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import pytest
from fastapi.testclient import TestClient

from backend.errors import field_label, humane_message

RAW = (
    "Input should",
    "String should",
    "Field required",
    "Value error",
    "Extra inputs",
    "^",
    "$",
    "[A-Z",
)
YEAR = datetime.now(UTC).year


def _refused(response: Any, field: str) -> tuple[str, dict[str, Any]]:
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["code"] == "validation_error"
    message = error["fields"][field]
    for raw in RAW:
        assert raw not in message, message
        assert raw not in error["message"], error["message"]
    return message, error


@pytest.mark.parametrize(
    ("body", "field", "expected"),
    [
        ({"code": "A1", "height_cm": 900}, "height_cm", "Height must be at most 250 cm"),
        ({"code": "A1", "height_cm": 10}, "height_cm", "Height must be at least 50 cm"),
        ({"code": "A1", "weight_kg": 400}, "weight_kg", "Weight must be at most 300 kg"),
        ({"code": "A1", "height_cm": "tall"}, "height_cm", "Height must be a number"),
        (
            {"code": "A1", "year_of_birth": 1800},
            "year_of_birth",
            f"Year of birth must be between 1900 and {YEAR}",
        ),
        (
            {"code": "A1", "year_of_birth": 3000},
            "year_of_birth",
            f"Year of birth must be between 1900 and {YEAR}",
        ),
        (
            {"code": "A1", "year_of_birth": 1950.5},
            "year_of_birth",
            "Year of birth must be a whole number",
        ),
        (
            {"code": "A1", "rom_left_min_deg": -500},
            "rom_left_min_deg",
            "Left minimum must be at least -180°",
        ),
        ({"code": "has space"}, "code", "Code may use letters, digits, '-' and '_'"),
        ({"code": "X" * 40}, "code", "Code may have at most 32 characters"),
        ({}, "code", "Code is required"),
        (
            {"code": "A1", "impaired_side": "both"},
            "impaired_side",
            "Impaired side must be one of left, right or none",
        ),
        ({"code": "A1", "shoe_size": 42}, "shoe_size", "Shoe size is not a field Duet knows"),
        (
            {"code": "A1", "rom_right_min_deg": 90, "rom_right_max_deg": 10},
            "rom_right_max_deg",
            "Right maximum must be greater than the right minimum (90°)",
        ),
    ],
)
def test_subject_422_names_the_field_and_unit(
    client: TestClient,
    therapist_headers: dict[str, str],
    body: dict[str, Any],
    field: str,
    expected: str,
) -> None:
    message, error = _refused(
        client.post("/api/v1/subjects", json=body, headers=therapist_headers), field
    )
    assert message == expected
    # The summary above the form is in the same words (for the schema's checks).
    assert expected in error["message"] or error["message"].startswith("Range of motion")


def test_issues_carry_kind_and_limits_but_no_pattern(
    client: TestClient, therapist_headers: dict[str, str]
) -> None:
    body = {"code": "bad code!", "height_cm": 300}
    _message, error = _refused(
        client.post("/api/v1/subjects", json=body, headers=therapist_headers), "code"
    )
    issues = {i["field"]: i for i in error["issues"]}
    assert issues["height_cm"] == {
        "field": "height_cm",
        "type": "less_than_equal",
        "limits": {"le": 250},
    }
    assert issues["code"]["type"] == "string_pattern_mismatch"
    assert "pattern" not in issues["code"]["limits"]
    assert "A-Za-z" not in str(error)


@pytest.mark.parametrize(
    ("change", "field", "expected"),
    [
        ({"fma_total": 70}, "fma_total", "Fugl-Meyer total must be between 0 and 66 points"),
        ({"fma_total": 12.5}, "fma_total", "Fugl-Meyer total must be a whole number"),
        (
            {"fma_items": {"c_mass_flexion": 3}},
            "fma_items.c_mass_flexion",
            "Fugl-Meyer item “Mass flexion” (C. Hand) must be one of 0, 1 or 2",
        ),
        (
            {"fma_items": {"c_mass_flexion": 1.0}},
            "fma_items.c_mass_flexion",
            "Fugl-Meyer item “Mass flexion” (C. Hand) must be a whole number",
        ),
        (
            {"fma_items": {"a_reflex_flexors": 1}},
            "fma_items.a_reflex_flexors",
            "Fugl-Meyer item “Flexors: biceps and finger flexors” (A. Upper extremity) "
            "must be one of 0 or 2",
        ),
        (
            {"fma_items": {"item1": 2}},
            "fma_items.item1",
            "Fugl-Meyer item item1 is not a field Duet knows",
        ),
        (
            {"ashworth": [{"muscle_group": "elbow", "grade": "1++"}]},
            "ashworth.0.grade",
            "Ashworth grade must be one of 0, 1, 1+, 2, 3 or 4",
        ),
        ({"assessor": ""}, "assessor", "Assessor is required"),
        (
            {"assessed_on": "yesterday"},
            "assessed_on",
            "Date of the assessment must be a date, for example 2026-03-31",
        ),
        (
            {"ashworth": [{"muscle_group": "elbow", "grade": "5"}]},
            "ashworth.0.grade",
            "Ashworth grade must be one of 0, 1, 1+, 2, 3 or 4",
        ),
        (
            {"rom_left_min_deg": 50, "rom_left_max_deg": 10},
            "rom_left_max_deg",
            "Left maximum must be greater than the left minimum (50°)",
        ),
        ({"rom_right_max_deg": 200}, "rom_right_max_deg", "Right maximum must be at most 180°"),
    ],
)
def test_assessment_422_names_the_field_and_unit(
    client: TestClient,
    therapist_headers: dict[str, str],
    change: dict[str, Any],
    field: str,
    expected: str,
) -> None:
    created = client.post("/api/v1/subjects", json={"code": "E1"}, headers=therapist_headers)
    sid = created.json()["id"]
    body = {"assessed_on": "2026-01-01", "assessor": "X", "fma_total": 30, **change}
    message, _error = _refused(
        client.post(f"/api/v1/subjects/{sid}/assessments", json=body, headers=therapist_headers),
        field,
    )
    assert message == expected


def test_unknown_fields_get_a_label_from_their_name() -> None:
    assert field_label("rom_left_max_deg") == ("Left maximum", "°")
    assert field_label("measures.3.value") == ("Measure value", "")
    assert field_label("position_limits.theta_1_max_deg") == ("Theta 1 max", "°")
    assert field_label("subject_id") == ("Subject ID", "")
    assert humane_message("page_size", {"type": "weird_new_kind"}) == "Page size is not valid"
    assert humane_message("page", {"type": "greater_than_equal", "ctx": {"ge": 1}}) == (
        "Page must be at least 1"
    )
