"""A bounded schemathesis run over the whole API: no generated request gets a 5xx
(issue 12 item 7). Positive and negative inputs from the OpenAPI schema, signed in
as an admin so the routes' own validation is what gets exercised; SQLite and
PostgreSQL through the usual fixtures. Each operation gets a few examples only, so
the run stays well under a minute; it is a net for the edge inputs the typed tests
do not name, not an exhaustive search."""

# ruff: noqa: F811  (pytest fixtures imported from test_sessions_ingest, used as arguments)
from __future__ import annotations

from typing import Any

import schemathesis
from fastapi import FastAPI
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode

from tests.backend.test_sessions_ingest import rig, rig_headers  # noqa: F401  (fixtures)

EXAMPLES_PER_OPERATION = 4
SIGN_OUTS = frozenset(
    {"/api/v1/auth/logout", "/api/v1/auth/logout-all", "/api/v1/users/{user_id}/sign-out"}
)
# Task uploads are bytes (a Parquet file; random bytes are a fine invalid one).
schemathesis.serializer.alias("application/vnd.apache.parquet", "application/octet-stream")


def test_no_generated_request_gets_a_server_error(
    app: FastAPI,
    client: Any,
    admin_headers: dict[str, str],
    rig_headers: dict[str, str],
) -> None:
    schema = schemathesis.openapi.from_asgi("/api/openapi.json", app)
    failures: list[str] = []
    operations = 0
    for result in schema.get_all_operations():
        operation = result.ok()
        operations += 1
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):

            @settings(
                max_examples=EXAMPLES_PER_OPERATION,
                deadline=None,
                database=None,
                derandomize=True,
                suppress_health_check=list(HealthCheck),
            )
            @given(case=operation.as_strategy(generation_mode=mode))
            def run(case: Any) -> None:
                # Our credentials over any generated Authorization header: past the 401.
                # (Not on the sign-outs: they would end the admin's session for every
                # later case.)
                own = (
                    {}
                    if case.path in SIGN_OUTS
                    else rig_headers
                    if case.path.startswith("/api/v1/rig/")
                    else admin_headers
                )
                generated = {
                    k: v for k, v in (case.headers or {}).items() if k.lower() != "authorization"
                }
                response = case.call(headers={**generated, **own})
                if response.status_code >= 500:
                    failures.append(
                        f"{case.method} {case.formatted_path} {case.query} {case.body!r:.200}"
                        f" -> {response.status_code} {response.text[:200]}"
                    )

            try:
                run()
            except Unsatisfiable:
                continue  # nothing to make invalid (an operation without inputs)
    assert operations > 30
    assert not failures, "\n".join(failures[:20])
