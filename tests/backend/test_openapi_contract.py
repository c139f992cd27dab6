"""What the OpenAPI schema promises, the server does (issue 14 item 10).

Each test is one request `make fuzz` (schemathesis against a real server) once failed
on, so the fix holds without the fuzzer: methods a path lacks are 405 naming the ones
it has, every status a route returns is documented, downloads declare their media
types, routes that take an optional credential say so.
"""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient


def _operation(app: Any, path: str, method: str) -> dict[str, Any]:
    return app.openapi()["paths"][path][method]


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("GET", "/api/v1/auth/login", "POST"),
        ("GET", "/api/v1/rig/heartbeat", "POST"),
        ("OPTIONS", "/api/v1/subjects", "GET, POST"),
        ("OPTIONS", "/api/v1/subjects/1", "GET, PATCH"),
        ("DELETE", "/api/v1/users", "GET, POST"),
    ],
)
def test_a_method_the_path_lacks_is_405_naming_all_it_has(
    client: TestClient, admin_headers: dict[str, str], method: str, path: str, allow: str
) -> None:
    response = client.request(method, path, headers=admin_headers)
    assert response.status_code == 405
    assert response.headers["allow"] == allow
    assert response.json()["error"]["code"] == "method_not_allowed"


def test_an_unknown_api_path_is_still_404(client: TestClient) -> None:
    assert client.get("/api/v1/no-such-thing").status_code == 404
    assert client.post("/api/v1/no-such-thing").status_code == 404


def test_a_page_path_takes_only_get(client: TestClient) -> None:
    response = client.post("/subjects")
    assert response.status_code == 405
    assert response.headers["allow"] == "GET, HEAD"


def test_a_body_that_is_not_text_is_a_documented_400(
    app: Any, client: TestClient, admin_headers: dict[str, str]
) -> None:
    response = client.post(
        "/api/v1/rigs",
        content=b"ZK\xff\xfe\x00",
        headers={**admin_headers, "Content-Type": "application/json"},
    )
    assert response.status_code == 400
    assert "400" in _operation(app, "/api/v1/rigs", "post")["responses"]
    assert "400" in _operation(app, "/api/v1/auth/login", "post")["responses"]


def test_every_operation_documents_the_shared_errors(app: Any) -> None:
    for path, item in app.openapi()["paths"].items():
        for method, operation in item.items():
            responses = operation["responses"]
            assert "401" in responses, (method, path)
            if {} not in operation.get("security", [{}]):
                assert "403" in responses, (method, path)
            if "requestBody" in operation:
                assert {"400", "413", "422"} <= set(responses), (method, path)
            if "{" in path:
                assert {"404", "422"} <= set(responses), (method, path)


@pytest.mark.parametrize(
    ("path", "media_type"),
    [
        ("/api/v1/tasks/{task_id}/samples.csv", "text/csv"),
        ("/api/v1/tasks/{task_id}/samples.parquet", "application/vnd.apache.parquet"),
        ("/api/v1/tasks/{task_id}/samples.mat", "application/x-matlab-data"),
        ("/api/v1/sessions/{session_id}/metrics.csv", "text/csv"),
        ("/api/v1/sessions/{session_id}/metrics.parquet", "application/vnd.apache.parquet"),
        ("/api/v1/sessions/{session_id}/metrics.mat", "application/x-matlab-data"),
        ("/api/v1/subjects/{subject_id}/metrics.csv", "text/csv"),
        ("/api/v1/subjects/{subject_id}/metrics.parquet", "application/vnd.apache.parquet"),
        ("/api/v1/subjects/{subject_id}/metrics.mat", "application/x-matlab-data"),
        ("/api/v1/sessions/{session_id}/export.zip", "application/zip"),
        ("/api/v1/subjects/{subject_id}/export.zip", "application/zip"),
    ],
)
def test_downloads_declare_their_media_type(app: Any, path: str, media_type: str) -> None:
    content = _operation(app, path, "get")["responses"]["200"]["content"]
    assert list(content) == [media_type]


def test_subject_metrics_csv_is_served_as_documented(
    app: Any, client: TestClient, admin_headers: dict[str, str]
) -> None:
    subject = client.post("/api/v1/subjects", json={"code": "DOC-1"}, headers=admin_headers)
    response = client.get(
        f"/api/v1/subjects/{subject.json()['id']}/metrics.csv", headers=admin_headers
    )
    assert response.status_code == 200
    documented = _operation(app, "/api/v1/subjects/{subject_id}/metrics.csv", "get")
    assert (
        response.headers["content-type"].split(";")[0] in documented["responses"]["200"]["content"]
    )


@pytest.mark.parametrize(
    ("method", "path"), [("post", "/api/v1/auth/logout"), ("get", "/api/v1/auth/session")]
)
def test_routes_answering_without_a_credential_say_it_is_optional(
    app: Any, client: TestClient, method: str, path: str
) -> None:
    assert {} in _operation(app, path, method)["security"]
    assert client.request(method.upper(), path).status_code in (200, 204)


# ------------------------------------------------------------------ cross-field rules


def _body_validator(name: str) -> Any:
    import jsonschema_rs

    from backend.app import create_app
    from backend.settings import Settings

    schema = create_app(Settings(database_url="sqlite://"), bootstrap_admin=False).openapi()
    return jsonschema_rs.Draft202012Validator(
        {"$ref": f"#/components/schemas/{name}", "components": schema["components"]}
    )


@pytest.mark.parametrize(
    ("name", "body", "valid"),
    [
        ("SessionCreate", {"subject_id": 1, "rig_id": 1}, False),
        ("SessionCreate", {"subject_id": 1, "rig_id": 1, "protocol_name": None}, False),
        ("SessionCreate", {"subject_id": 1, "rig_id": 1, "protocol_name": "quick-demo"}, True),
        ("SessionCreate", {"subject_id": 1, "rig_id": 1, "protocol_name": "no-such"}, False),
        (
            "SessionCreate",
            {"subject_id": 1, "rig_id": 1, "protocol_name": "quick-demo", "protocol": None},
            True,
        ),
        ("RigSessionCreate", {"subject_id": 1, "protocol_name": "quick-demo"}, True),
        ("RigSessionCreate", {"protocol_name": "quick-demo"}, False),
        (
            "RigSessionCreate",
            {"subject_id": 1, "subject_code": "S-1", "protocol_name": "quick-demo"},
            False,
        ),
        ("AssessmentCreate", {"assessed_on": "2026-01-01", "assessor": "A"}, False),
        ("AssessmentCreate", {"assessed_on": "2026-01-01", "assessor": "A", "fma_total": 3}, True),
        ("SubjectUpdate", {"code": None}, False),
        ("UserCreate", {"email": "x", "password": "p", "role": "admin"}, False),
    ],
)
def test_the_schema_states_the_cross_field_rules(
    name: str, body: dict[str, Any], valid: bool
) -> None:
    """Exactly one protocol source (and one subject for a rig), at least one finding per
    assessment, a code that cannot be cleared, an email address: in the schema itself,
    so a client (or the fuzzer) need not learn them from 422s."""
    assert _body_validator(name).is_valid(body) is valid


def test_the_rules_json_schema_cannot_state_are_in_words(app: Any) -> None:
    components = app.openapi()["components"]["schemas"]
    assert "minimum must be below the maximum" in components["SubjectCreate"]["description"]
    assert "position limits" in components["SubjectUpdate"]["description"]
    assert "not in the future" in components["AssessmentCreate"]["description"]
    assert "NUL" in app.openapi()["info"]["description"]
    compare = _operation(app, "/api/v1/cohorts/compare", "get")
    assert "codes win over ids" in compare["description"]


def test_a_session_without_a_protocol_is_refused_as_the_schema_says(
    client: TestClient, admin_headers: dict[str, str]
) -> None:
    response = client.post(
        "/api/v1/sessions", json={"subject_id": 1, "rig_id": 1}, headers=admin_headers
    )
    assert response.status_code == 422
    assert "exactly one of protocol_name or protocol" in response.json()["error"]["message"]


def test_clearing_a_subject_code_is_refused(
    client: TestClient, admin_headers: dict[str, str]
) -> None:
    subject = client.post("/api/v1/subjects", json={"code": "KEEP-1"}, headers=admin_headers)
    response = client.patch(
        f"/api/v1/subjects/{subject.json()['id']}", json={"code": None}, headers=admin_headers
    )
    assert response.status_code == 422
    assert response.json()["error"]["fields"] == {"code": "required"}


def test_a_heartbeat_counter_is_a_number_not_a_boolean(
    client: TestClient, admin_headers: dict[str, str]
) -> None:
    """`false` passed for size_bytes (pydantic's lax mode reads it as 0)."""
    rig = client.post("/api/v1/rigs", json={"name": "rig-bool"}, headers=admin_headers).json()
    body = {
        "gateway_version": "1",
        "rig_state": "idle",
        "outbox_count": 0,
        "rejected": [
            {
                "task_id": "t",
                "reason": "r",
                "rejected_at": "2026-01-01T00:00:00Z",
                "size_bytes": False,
            }
        ],
    }
    response = client.post(
        "/api/v1/rig/heartbeat", json=body, headers={"Authorization": f"Bearer {rig['token']}"}
    )
    assert response.status_code == 422
    assert "rejected.0.size_bytes" in response.json()["error"]["fields"]
    body["rejected"][0]["size_bytes"] = 10
    body["outbox_count"] = True
    response = client.post(
        "/api/v1/rig/heartbeat", json=body, headers={"Authorization": f"Bearer {rig['token']}"}
    )
    assert response.status_code == 422
    body["outbox_count"] = 0
    body["rejected"][0]["rejected_at"] = 0  # a number is not read as a Unix time
    response = client.post(
        "/api/v1/rig/heartbeat", json=body, headers={"Authorization": f"Bearer {rig['token']}"}
    )
    assert response.status_code == 422
    assert "rejected.0.rejected_at" in response.json()["error"]["fields"]
    body["rejected"][0]["rejected_at"] = "2026-01-01T00:00:00Z"
    body["outbox_oldest_s"] = False
    response = client.post(
        "/api/v1/rig/heartbeat", json=body, headers={"Authorization": f"Bearer {rig['token']}"}
    )
    assert response.status_code == 422
    assert response.json()["error"]["fields"] == {
        "outbox_oldest_s": "Must be a number, not true or false"
    }


def test_an_angle_is_a_number_not_a_boolean(
    client: TestClient, admin_headers: dict[str, str]
) -> None:
    subject = client.post("/api/v1/subjects", json={"code": "ANG-1"}, headers=admin_headers)
    body = {
        "assessed_on": "2026-01-01",
        "assessor": "A",
        "rom_right_min_deg": -20,
        "rom_right_max_deg": False,
    }
    response = client.post(
        f"/api/v1/subjects/{subject.json()['id']}/assessments", json=body, headers=admin_headers
    )
    assert response.status_code == 422
    assert "rom_right_max_deg" in response.json()["error"]["fields"]
    response = client.post(
        "/api/v1/subjects", json={"code": "ANG-2", "rom_left_max_deg": True}, headers=admin_headers
    )
    assert response.status_code == 422
    body = {"assessed_on": "2026-01-01", "assessor": "A", "measures": [{"name": "g", "value": 0}]}
    body["measures"][0]["value"] = False
    response = client.post(
        f"/api/v1/subjects/{subject.json()['id']}/assessments", json=body, headers=admin_headers
    )
    assert response.status_code == 422
    assert "measures.0.value" in response.json()["error"]["fields"]
    body = {"assessed_on": "2026-01-01", "assessor": "A", "fma_items": {"1a": False}}
    response = client.post(
        f"/api/v1/subjects/{subject.json()['id']}/assessments", json=body, headers=admin_headers
    )
    assert response.status_code == 422
    assert "fma_items.1a" in response.json()["error"]["fields"]


def test_a_password_longer_than_zxcvbn_reads_is_judged_not_a_500(
    client: TestClient, admin_headers: dict[str, str]
) -> None:
    """zxcvbn raises ValueError past 72 characters; the estimate now reads the first 72."""
    long_password = "Correct-Horse-Battery-Staple-" * 4  # 116 characters
    response = client.post(
        "/api/v1/users",
        json={"email": "long@duet.example", "password": long_password, "role": "therapist"},
        headers=admin_headers,
    )
    assert response.status_code == 201, response.text
