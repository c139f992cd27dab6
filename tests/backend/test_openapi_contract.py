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
