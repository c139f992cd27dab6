"""Requests are bounded before they cost anything (issue 12 item 7).

Bodies: a configurable limit, 413 up front from Content-Length or as soon as a
chunked body passes it; a protected route called with no credential answers 401
without reading a byte of its body. Edge inputs (ids and pages beyond a database
integer, NUL characters) are 422 naming the field on every route and both databases.

The body tests drive the real app as ASGI with a receive() that counts what the app
pulls: that is what proves a body was not read.
"""

# ruff: noqa: F811  (pytest fixtures imported from test_sessions_ingest, used as arguments)
from __future__ import annotations

import json
import re
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.routing import RouteContext, iter_route_contexts
from fastapi.testclient import TestClient

from backend.api.deps import get_current_rig
from backend.schemas.common import NulFreeModel
from tests.backend.test_sessions_ingest import (  # noqa: F401  (fixtures)
    SUBJECT,
    rig,
    rig_headers,
    scheduled,
)

MiB = 1024 * 1024


class Body:
    """A request body in chunks, counting how many the app asked for."""

    def __init__(self, total: int, chunk: int = 64 * 1024) -> None:
        self.total, self.chunk, self.pulled = total, chunk, 0

    def messages(self) -> Iterator[dict[str, Any]]:
        sent = 0
        while sent < self.total:
            size = min(self.chunk, self.total - sent)
            sent += size
            self.pulled += 1
            yield {"type": "http.request", "body": b" " * size, "more_body": sent < self.total}


async def call(
    app: FastAPI,
    method: str,
    path: str,
    body: Body,
    headers: dict[str, str] | None = None,
    *,
    declare_length: bool = True,
) -> tuple[int, dict[str, Any]]:
    raw = [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()]
    raw.append((b"content-type", b"application/json"))
    if declare_length:
        raw.append((b"content-length", str(body.total).encode()))
    messages = body.messages()
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        return next(messages, {"type": "http.disconnect"})

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": method,
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "root_path": "",
        "query_string": b"",
        "headers": raw,
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8000),
        "app": app,
    }
    await app(scope, receive, send)
    status = next(m["status"] for m in sent if m["type"] == "http.response.start")
    payload = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    return status, json.loads(payload) if payload else {}


def _error(payload: dict[str, Any], status: int) -> dict[str, Any]:
    error = payload["error"]
    assert error["status"] == status
    return dict(error)


async def test_declared_oversized_body_is_refused_unread(
    app: FastAPI, client: TestClient, admin_headers: dict[str, str]
) -> None:
    body = Body(200 * MiB)  # the reproduction's size; never generated, only declared
    status, payload = await call(app, "POST", "/api/v1/subjects", body, admin_headers)
    assert status == 413
    assert _error(payload, 413)["code"] == "payload_too_large"
    assert "bytes" in _error(payload, 413)["fields"]["body"]
    assert body.pulled == 0


async def test_chunked_body_is_cut_off_at_the_limit(
    app: FastAPI, client: TestClient, admin_headers: dict[str, str], settings: Any
) -> None:
    body = Body(200 * MiB)
    status, payload = await call(
        app, "POST", "/api/v1/subjects", body, admin_headers, declare_length=False
    )
    assert status == 413
    assert _error(payload, 413)["code"] == "payload_too_large"
    # Read up to the limit and one chunk more, not a byte of the other 199 MB.
    assert body.pulled * body.chunk <= settings.max_body_bytes + body.chunk


@pytest.mark.parametrize("declare_length", [True, False])
async def test_unauthenticated_body_is_never_read(
    app: FastAPI, client: TestClient, declare_length: bool
) -> None:
    body = Body(200 * MiB)
    status, payload = await call(
        app, "POST", "/api/v1/subjects", body, declare_length=declare_length
    )
    assert status == 401
    assert _error(payload, 401)["code"] == "unauthorized"
    assert body.pulled == 0


@pytest.mark.parametrize("declare_length", [True, False])
@pytest.mark.parametrize(
    "credential",
    [
        {"Authorization": "Bearer not-a-session"},
        {"Authorization": "Bearer rig_not-a-rig"},
        {"Cookie": "duet_session=not-a-session"},
    ],
    ids=["bearer", "rig-token", "cookie"],
)
async def test_invalid_credential_body_is_never_read(
    app: FastAPI, client: TestClient, credential: dict[str, str], declare_length: bool
) -> None:
    body = Body(200 * MiB)
    status, payload = await call(
        app, "POST", "/api/v1/subjects", body, credential, declare_length=declare_length
    )
    assert status == 401
    assert _error(payload, 401)["message"] == "Session expired or invalid"
    assert body.pulled == 0
    small = client.post("/api/v1/subjects", json=SUBJECT, headers=credential)
    assert small.status_code == 401


async def test_signed_out_session_body_is_never_read(
    app: FastAPI, client: TestClient, admin_headers: dict[str, str]
) -> None:
    assert client.post("/api/v1/auth/logout", headers=admin_headers).status_code == 204
    body = Body(200 * MiB)
    status, _ = await call(app, "POST", "/api/v1/subjects", body, admin_headers)
    assert status == 401 and body.pulled == 0


async def test_task_uploads_have_their_own_larger_limit(
    app: FastAPI,
    client: TestClient,
    rig_headers: dict[str, str],
    settings: Any,
) -> None:
    headers = {**rig_headers, "Idempotency-Key": str(uuid.uuid4())}
    over_json_limit = Body(2 * MiB)
    status, payload = await call(app, "POST", "/api/v1/rig/tasks", over_json_limit, headers)
    assert status == 422  # read (it is within the upload limit) and refused as not Parquet
    assert "body" in _error(payload, 422)["fields"]
    too_big = Body(settings.max_upload_bytes + 1)
    status, _ = await call(app, "POST", "/api/v1/rig/tasks", too_big, headers)
    assert status == 413 and too_big.pulled == 0
    unauthenticated = Body(2 * MiB)
    status, _ = await call(app, "POST", "/api/v1/rig/tasks", unauthenticated)
    assert status == 401 and unauthenticated.pulled == 0


def test_public_routes_and_small_bodies_pass(client: TestClient) -> None:
    assert client.get("/api/v1/health").status_code == 200
    login = client.post("/api/v1/auth/login", json={"email": "nobody@x.test", "password": "x"})
    assert login.status_code == 401  # judged on its content: the route is public
    # Logout uses a credential only when one is sent: without one it still just clears.
    assert client.post("/api/v1/auth/logout").status_code == 204


# --------------------------------------------------------------- edge inputs → 422


@pytest.mark.parametrize(
    ("url", "field"),
    [
        ("/api/v1/subjects?page=400000000000000000", "page"),
        ("/api/v1/subjects/9223372036854775808", "subject_id"),
        ("/api/v1/subjects/3000000000", "subject_id"),
        ("/api/v1/subjects?q=S%00", "q"),
        ("/api/v1/subjects?group=%00", "group"),
        ("/api/v1/sessions/abc%00def", "session_id"),
        ("/api/v1/cohorts/compare?a_ids=3000000000", "a_ids.0"),
    ],
)
def test_reproduced_edge_inputs_are_422(
    client: TestClient, admin_headers: dict[str, str], url: str, field: str
) -> None:
    response = client.get(url, headers=admin_headers)
    assert response.status_code == 422, response.text
    error = _error(response.json(), 422)
    assert error["code"] == "validation_error"
    assert field in error["fields"], error


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({**SUBJECT, "notes": "before\x00after"}, "notes"),
        ({**SUBJECT, "diagnosis": "\x00"}, "diagnosis"),
        ({**SUBJECT, "code": "S\x00"}, "code"),
    ],
)
def test_nul_in_body_text_is_422(
    client: TestClient, admin_headers: dict[str, str], body: dict[str, Any], field: str
) -> None:
    response = client.post("/api/v1/subjects", json=body, headers=admin_headers)
    assert response.status_code == 422, response.text
    assert field in _error(response.json(), 422)["fields"]


def test_nul_nested_in_free_form_and_protocol_bodies_is_422(
    client: TestClient,
    admin_headers: dict[str, str],
    rig_headers: dict[str, str],
    rig: dict[str, Any],
) -> None:
    beat = {"gateway_version": "1", "rig_state": "idle", "outbox_count": 0, "detail": {"a\x00": 1}}
    response = client.post("/api/v1/rig/heartbeat", json=beat, headers=rig_headers)
    assert response.status_code == 422, response.text
    assert "detail" in _error(response.json(), 422)["fields"]
    subject = client.post("/api/v1/subjects", json=SUBJECT, headers=admin_headers).json()
    from training.protocol import TEMPLATES

    protocol = TEMPLATES["quick-demo"].model_dump(mode="json")
    protocol["phases"][0]["name"] = "demo\x00"
    response = client.post(
        "/api/v1/sessions",
        json={"subject_id": subject["id"], "rig_id": rig["id"], "protocol": protocol},
        headers=admin_headers,
    )
    assert response.status_code == 422, response.text
    fields = _error(response.json(), 422)["fields"]
    assert any(name.startswith("protocol") for name in fields), fields
    login = client.post("/api/v1/auth/login", json={"email": "a\x00@x.test", "password": "x"})
    assert login.status_code == 422
    big_id = {"subject_id": 3_000_000_000, "rig_id": rig["id"], "protocol_name": "quick-demo"}
    response = client.post("/api/v1/sessions", json=big_id, headers=admin_headers)
    assert response.status_code == 422 and "subject_id" in _error(response.json(), 422)["fields"]


# ------------------------------------------- every route's ids, found from the app


def test_every_request_body_refuses_nul_anywhere(app: FastAPI) -> None:
    """Every JSON body model derives from NulFreeModel (StrictModel does), so a route
    added with a plain BaseModel body fails here instead of storing NUL (500 on PG)."""
    bodies = []
    for route in _api_routes(app):
        stack = [route.dependant]
        while stack:
            dependant = stack.pop()
            bodies += [(route.path, p.field_info.annotation) for p in dependant.body_params]
            stack.extend(dependant.dependencies)
    assert len(bodies) >= 8
    for path, model in bodies:
        assert isinstance(model, type) and issubclass(model, NulFreeModel), (path, model)


def _api_routes(app: FastAPI) -> list[RouteContext]:
    return [
        route
        for route in iter_route_contexts(app.routes)
        if (route.path or "").startswith("/api/v1/") and getattr(route, "dependant", None)
    ]


def _uses_rig_token(route: RouteContext) -> bool:
    stack = [route.dependant]
    while stack:
        dependant = stack.pop()
        if dependant.call is get_current_rig:
            return True
        stack.extend(dependant.dependencies)
    return False


def _params(route: RouteContext) -> tuple[dict[str, Any], list[Any]]:
    """Path and query parameters of a route and of every dependency it has (classes too)."""
    path: dict[str, Any] = {}
    query: list[Any] = []
    stack = [route.dependant]
    while stack:
        dependant = stack.pop()
        path.update({p.name: p for p in dependant.path_params})
        query.extend(dependant.query_params)
        stack.extend(dependant.dependencies)
    return path, query


def _is_int(annotation: Any) -> bool:
    return annotation is int or int in getattr(annotation, "__args__", ())


_BAD_INTS = ("9223372036854775808", "3000000000", "0", "-1")


def test_every_id_path_and_query_parameter_is_bounded(
    app: FastAPI,
    client: TestClient,
    admin_headers: dict[str, str],
    rig_headers: dict[str, str],
    scheduled: dict[str, Any],
) -> None:
    """Walks the app's routes, so a route added later is covered without editing this."""
    good = {"subject_id": str(scheduled["subject_id"]), "session_id": scheduled["id"]}
    checked: list[str] = []
    for route in _api_routes(app):
        headers = rig_headers if _uses_rig_token(route) else admin_headers
        method = sorted(route.methods or {"GET"})[0]
        path_params, query_params = _params(route)
        base = {
            name: ("1" if _is_int(p.field_info.annotation) else good.get(name, str(uuid.uuid4())))
            for name, p in path_params.items()
        }
        cases: list[tuple[str, str, str]] = []  # (field, path, query)
        for name, param in path_params.items():
            values = _BAD_INTS if _is_int(param.field_info.annotation) else ("x%00y",)
            for value in values:
                cases.append((name, _fill(route.path or "", {**base, name: value}), ""))
        for param in query_params:
            annotation = param.field_info.annotation
            values: tuple[str, ...]
            if _is_int(annotation) or "int" in repr(annotation):
                values = ("9223372036854775808", "3000000000")
            elif "str" in repr(annotation):
                values = ("%00",)
            else:
                continue
            for value in values:
                cases.append((param.alias, _fill(route.path or "", base), f"{param.alias}={value}"))
        for field, path, query in cases:
            url = f"{path}?{query}" if query else path
            response = client.request(method, url, headers=headers)
            assert response.status_code == 422, f"{method} {url}: {response.text}"
            fields = _error(response.json(), 422)["fields"]
            assert any(f == field or f.startswith(f"{field}.") for f in fields), (url, fields)
            checked.append(f"{method} {url}")
    # The ones the issue names are among them, and most routes were visited.
    assert any("/subjects/9223372036854775808" in c for c in checked)
    assert any("page=9223372036854775808" in c for c in checked)
    assert any("/cohorts/compare?a_ids=3000000000" in c for c in checked)
    assert len({c.split("?")[0].split(" ")[1].split("/")[3] for c in checked}) >= 4


def _fill(path: str, values: dict[str, str]) -> str:
    return re.sub(r"\{(\w+)(?::\w+)?\}", lambda m: values[m.group(1)], path)


# ------------------------------------------------ a real server, a raw socket


@pytest.fixture
def live(tmp_path: Any) -> Iterator[tuple[int, str]]:
    """uvicorn on loopback with a fresh SQLite database and one therapist; (port, token)."""
    import httpx

    from backend.db.migrate import upgrade
    from tests.backend.conftest import PASSWORD, make_user
    from tests.live_backend import start_backend

    url = f"sqlite:///{tmp_path / 'live.db'}"
    upgrade(url)
    from backend.db.session import create_db_engine, make_session_factory

    engine = create_db_engine(url)
    make_user(make_session_factory(engine), "t@clinic.test", "therapist")
    engine.dispose()
    backend = start_backend(url)
    try:
        login = httpx.post(
            f"{backend.url}/api/v1/auth/login",
            json={"email": "t@clinic.test", "password": PASSWORD},
        )
        yield int(backend.url.rsplit(":", 1)[1]), login.json()["access_token"]
    finally:
        backend.stop()


def _exchange(port: int, head: str, chunks: Sequence[bytes] = ()) -> tuple[int, dict[str, Any]]:
    """Send a request head (and maybe some body), return the answer: it must come while
    the rest of the declared body is still unsent (the socket timeout fails the test)."""
    import socket

    with socket.create_connection(("127.0.0.1", port), timeout=15) as sock:
        sock.sendall(head.encode())
        for chunk in chunks:
            sock.sendall(chunk)
        data = b""
        while b"\r\n\r\n" not in data:
            data += sock.recv(65536)
        header, _, rest = data.partition(b"\r\n\r\n")
        found = re.search(rb"(?i)content-length: *(\d+)", header)
        assert found is not None, header
        length = int(found.group(1))
        while len(rest) < length:
            rest += sock.recv(65536)
    return int(header.split()[1]), json.loads(rest[:length])


def _head(path: str, extra: str) -> str:
    return (
        f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n{extra}\r\n"
    )


def test_real_server_answers_before_an_unwanted_body_is_sent(live: tuple[int, str]) -> None:
    """The reproduction on uvicorn: a 200 MB body, unauthenticated, then too large."""
    port, token = live
    declared = f"Content-Length: {200 * MiB}\r\n"
    status, payload = _exchange(port, _head("/api/v1/subjects", declared))
    assert status == 401 and _error(payload, 401)["code"] == "unauthorized"
    auth = f"Authorization: Bearer {token}\r\n"
    status, payload = _exchange(port, _head("/api/v1/subjects", auth + declared))
    assert status == 413 and _error(payload, 413)["code"] == "payload_too_large"
    # Chunked, no length: answered once a little more than the limit has arrived.
    chunk = b" " * (64 * 1024)
    framed = f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n"
    status, payload = _exchange(
        port,
        _head("/api/v1/subjects", auth + "Transfer-Encoding: chunked\r\n"),
        [framed] * (MiB // len(chunk) + 2),
    )
    assert status == 413 and _error(payload, 413)["code"] == "payload_too_large"
