"""FastAPI application factory."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from datetime import datetime
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, Request, Response
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, PlainTextResponse
from fastapi.routing import APIRoute
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool
from starlette.routing import Match
from starlette.types import Scope

from backend import __version__
from backend.api import (
    assessments,
    audit,
    auth,
    config,
    dashboards,
    exports,
    health,
    interop_exports,
    rigs,
    sessions,
    subjects,
    users,
)
from backend.api.audit_context import AuditContextMiddleware
from backend.api.csrf import normalize_origin
from backend.api.deps import (
    SESSION_COOKIE,
    StaffUser,
    credential_refusal,
    get_current_rig,
    get_current_user,
)
from backend.api.guard import RequestGuard
from backend.api.liveness import sweep_now
from backend.auth.ticket_keys import ticket_signing_key
from backend.db.base import utcnow
from backend.db.session import create_db_engine, make_session_factory, read_only_session
from backend.errors import ApiError, NotFound, error_response, install_error_handlers
from backend.recordings.store import RecordingStore, RecordingStoreError, open_recording_store
from backend.schemas.common import ErrorBody
from backend.services.users import ensure_admin
from backend.settings import Settings, get_settings

__all__ = ["API_PREFIX", "create_app"]

API_PREFIX = "/api/v1"
OPENAPI_URL = "/api/openapi.json"
DOCS_URL = "/api/docs"
REDOC_URL = "/api/redoc"
log = logging.getLogger("duet.backend")
#: Rules that hold for every operation, stated once (the OpenAPI info description).
API_DESCRIPTION = (
    "Every error has the ErrorBody shape. No text anywhere in a request may contain the "
    "NUL character (\\x00), and every id is at most 2147483647: both are a 422 naming the "
    "field. Authenticate with `Authorization: Bearer <token>` (POST /api/v1/auth/login; "
    "gateways use their rig token) or the session cookie; a state-changing request with "
    "the cookie must come from an allowed origin (403 otherwise)."
)

_SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "same-origin",
}


def security_headers(settings: Settings) -> dict[str, str]:
    """The headers on every response; the CSP lets pages connect only here and to the
    configured gateway (DUET_GATEWAY_WS_URL's origin), not to any websocket host."""
    connect = ["'self'"]
    gateway = normalize_origin(settings.gateway_ws_url)
    if gateway is not None:
        connect.append(gateway)
    return {
        **_SECURITY_HEADERS,
        "Content-Security-Policy": (
            f"default-src 'self'; connect-src {' '.join(connect)}; "
            "img-src 'self' data:; style-src 'self' 'unsafe-inline'; frame-ancestors 'none'"
        ),
    }


def create_app(
    settings: Settings | None = None,
    *,
    engine: Engine | None = None,
    session_factory: sessionmaker[Session] | None = None,
    clock: Callable[[], datetime] = utcnow,
    bootstrap_admin: bool = True,
    recording_store: RecordingStore | None = None,
) -> FastAPI:
    settings = settings or get_settings()
    engine = engine or create_db_engine(settings.database_url)
    session_factory = session_factory or make_session_factory(engine)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if bootstrap_admin:
            with session_factory() as session, session.begin():
                generated = ensure_admin(session, settings)
            if generated is not None:
                email = settings.admin_email or "admin@duet.local"
                # Printed once, on purpose: it is stored only as an argon2 hash.
                print(
                    f"\n  Created admin {email} with password: {generated}\n"
                    "  (shown once; set DUET_ADMIN_EMAIL/DUET_ADMIN_PASSWORD to choose them)\n",
                    flush=True,
                )
        _log_audit_head(session_factory)
        # Sessions whose gateway went silent become 'interrupted' (backend.services.liveness).
        sweeper = asyncio.create_task(_sweep_forever(app), name="session-sweep")
        try:
            yield
        finally:
            sweeper.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sweeper
        engine.dispose()

    # In production the API's documentation is for signed-in staff (_mount_private_docs);
    # in development and tests FastAPI serves it openly.
    open_docs = settings.env != "production"
    app = FastAPI(
        title="Duet API",
        version=__version__,
        summary="Records, dashboards and exports for bimanual rehabilitation training",
        description=API_DESCRIPTION,
        openapi_url=OPENAPI_URL if open_docs else None,
        docs_url=DOCS_URL if open_docs else None,
        redoc_url=REDOC_URL if open_docs else None,
        lifespan=lifespan,
        # operationId = the route function's name (login, list_subjects, ...): the generated
        # TypeScript client gets short names; unique_operation_ids() in tests keeps them unique.
        generate_unique_id_function=_operation_id,
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.session_factory = session_factory
    app.state.clock = clock
    app.state.recording_store = recording_store or open_recording_store(settings)
    app.state.ticket_key = ticket_signing_key(settings)
    install_error_handlers(app)
    _install_recording_store_handler(app)
    # Inside the security-headers middleware, so its 401/413 answers carry them too.
    app.add_middleware(
        RequestGuard,
        routes=app.router.routes,
        # Routes needing these get 401 before their body is read when no credential is sent
        # (logout, which only uses one if present, is not among them).
        authenticators=(get_current_user, get_current_rig),
        session_cookie=SESSION_COOKIE,
        max_body_bytes=settings.max_body_bytes,
        max_upload_bytes=settings.max_upload_bytes,
        large_endpoints=(rigs.upload_task,),
        # ...and 401 before their body is read when the credential is not live.
        credential_refusal=lambda token: _credential_refusal(app, token),
        # State-changing requests with the session cookie must come from our own pages
        # (this origin by its Host header, or one of these): backend.api.csrf.
        allowed_origins=settings.allowed_origins,
    )
    # Outermost: every request's audit rows name its client address (through trusted
    # proxies only, as the login throttle does) and carry the app's clock.
    app.add_middleware(AuditContextMiddleware, settings=settings, clock=clock)
    headers = security_headers(settings)

    @app.middleware("http")
    async def _security_headers(request: Request, call_next: Callable) -> Response:  # type: ignore[type-arg]
        response: Response = await call_next(request)
        for name, value in headers.items():
            response.headers.setdefault(name, value)
        if request.url.path.startswith("/api/"):
            response.headers.setdefault("Cache-Control", "no-store")
        return response

    app.openapi = lambda: _openapi_with_error_bodies(app)  # type: ignore[method-assign]

    api = APIRouter(prefix=API_PREFIX)
    for module in (health, auth, config, users, subjects, rigs, sessions, exports, audit):
        api.include_router(module.router)
    for module in (dashboards, assessments, interop_exports):
        api.include_router(module.router)
    app.include_router(api)
    if not open_docs:
        _mount_private_docs(app)
    _mount_frontend(app, settings.frontend_dist)
    return app


async def _sweep_forever(app: FastAPI) -> None:
    """Every ``session_sweep_period_s``: interrupt running sessions on silent rigs."""
    settings: Settings = app.state.settings
    while True:
        await asyncio.sleep(settings.session_sweep_period_s)
        try:
            n = await run_in_threadpool(
                sweep_now,
                app.state.session_factory,
                app.state.clock(),
                settings.rig_heartbeat_timeout_s,
            )
        except Exception:  # a busy or unreachable database: try again next period
            log.exception("session sweep failed")
            continue
        if n:
            log.warning("%d session(s) interrupted: their gateway stopped heartbeating", n)


def _log_audit_head(factory: sessionmaker[Session]) -> None:
    """The audit chain's head in the log at every start: a copy kept off this database
    anchors the chain (``python -m backend audit verify --anchor ID:HASH``)."""
    from backend.services.audit import chain_head

    try:
        with read_only_session(factory) as session:
            head = chain_head(session)
    except Exception:  # a database not migrated yet: the first request will say so
        log.exception("could not read the audit chain head")
        return
    if head is not None:
        log.info("audit chain head %d:%s", head.id, head.hash)


def _credential_refusal(app: FastAPI, token: str) -> ApiError | None:
    """The guard's question, in its own short read-only unit of work (no write lock)."""
    with read_only_session(app.state.session_factory) as session:
        return credential_refusal(session, app.state.settings, app.state.clock(), token)


def _install_recording_store_handler(app: FastAPI) -> None:
    """A stored recording that is gone or damaged is a clear 503, not a bare 500.

    The request was fine; the deployment lost data. Staff get the usual error body
    with what to do; the hash and the store path go to the log for the administrator.
    """

    @app.exception_handler(RecordingStoreError)
    async def _recording_unavailable(_request: Request, exc: RecordingStoreError) -> Response:
        log.error("recording store: %s", exc)
        return error_response(
            503,
            "recording_unavailable",
            "A stored recording is missing or damaged, so it cannot be served. "
            "An administrator can restore it from a backup (python -m backend restore).",
        )


def _openapi_with_error_bodies(app: FastAPI) -> dict[str, Any]:
    """Document our real 422 body (ErrorBody) instead of FastAPI's default shape."""
    if app.openapi_schema is not None:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title,
        version=app.version,
        summary=app.summary,
        description=app.description,
        routes=app.routes,
    )
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for name, definition in (
        ErrorBody.model_json_schema(ref_template="#/components/schemas/{model}")
        .get("$defs", {})
        .items()
    ):
        components.setdefault(name, definition)
    components["ErrorBody"] = {
        k: v
        for k, v in ErrorBody.model_json_schema(ref_template="#/components/schemas/{model}").items()
        if k != "$defs"
    }
    for path_item in schema.get("paths", {}).values():
        for operation in path_item.values():
            _document_shared_errors(operation)
    components.pop("HTTPValidationError", None)
    components.pop("ValidationError", None)
    app.openapi_schema = schema
    return schema


_ERROR_REF = {
    "content": {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
}


def _document_shared_errors(operation: dict[str, Any]) -> None:
    """The answers every route can give besides its own, with the ErrorBody shape.

    401: no or a dead credential (the request guard, before any route). 403: a role
    the route does not serve, or a login that must first change its password
    (backend.api.deps). 400: a body that is not JSON text at all (not UTF-8);
    413: a body over DUET_MAX_BODY_BYTES / DUET_MAX_UPLOAD_BYTES (the guard). 404: a
    path naming a record that does not exist. 422: anything the request names that
    fails validation, with ``fields`` naming each field.
    """
    responses = operation.setdefault("responses", {})
    has_params = bool(operation.get("parameters")) or "requestBody" in operation
    shared: dict[str, str] = {"401": "Not signed in, or the session or token is not valid"}
    if {} not in operation.get("security", [{}]):  # a credential is required
        shared["403"] = "Signed in, but this role may not do this (or must change its password)"
    if "requestBody" in operation:
        shared["400"] = "The body could not be read (not UTF-8 text)"
        shared["413"] = "The body is larger than the server accepts"
    if any(p.get("in") == "path" for p in operation.get("parameters", [])):
        shared["404"] = "No such record"
    if has_params:
        shared["422"] = "Validation error: `fields` names each field and what is wrong"
    for status_code, description in shared.items():
        current = responses.get(status_code)
        if current is None or status_code == "422":
            responses[status_code] = {"description": description, **_ERROR_REF}
        else:
            current["content"] = _ERROR_REF["content"]


def _operation_id(route: APIRoute) -> str:
    """The OpenAPI operationId of a route: its function's name, which is unique per app."""
    return route.name


def _mount_private_docs(app: FastAPI) -> None:
    """Production: the schema and its two viewers only for a signed-in therapist or admin
    (401 without a login, 403 for a subject), before the SPA's catch-all route."""

    @app.get(OPENAPI_URL, include_in_schema=False)
    def openapi_json(_user: StaffUser) -> JSONResponse:
        return JSONResponse(app.openapi())

    @app.get(DOCS_URL, include_in_schema=False)
    def swagger_ui(_user: StaffUser) -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=OPENAPI_URL, title=f"{app.title} - docs")

    @app.get(REDOC_URL, include_in_schema=False)
    def redoc(_user: StaffUser) -> HTMLResponse:
        return get_redoc_html(openapi_url=OPENAPI_URL, title=f"{app.title} - ReDoc")


_ALL_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS", "TRACE")


def _allowed_methods(app: FastAPI, scope: Scope, catch_all: Callable[..., Any]) -> list[str]:
    """The methods some route other than ``catch_all`` fully matches for this request's path."""
    allowed = []
    for method in _ALL_METHODS:
        probe = {**scope, "method": method}
        for route in app.router.routes:
            if getattr(route, "endpoint", None) is catch_all:
                continue
            if route.matches(probe)[0] is Match.FULL:
                allowed.append(method)
                break
    return allowed


def _mount_frontend(app: FastAPI, dist: Path) -> None:
    """Serve the built SPA: real files as they are, any other page path → index.html."""

    @app.api_route("/{path:path}", methods=list(_ALL_METHODS), include_in_schema=False)
    def spa(path: str, request: Request) -> Response:
        if path.startswith("api/") or path == "api":
            # A known API path asked with a method it does not have: 405 naming all the
            # methods it has (Starlette would name only the first route's, and a GET to a
            # POST-only path would land here as a 404).
            allowed = _allowed_methods(app, request.scope, spa)
            if allowed:
                return error_response(
                    405,
                    "method_not_allowed",
                    f"{request.method} is not allowed here",
                    headers={"Allow": ", ".join(allowed)},
                )
            raise NotFound(f"No API route /{path}")
        if request.method not in ("GET", "HEAD"):
            return error_response(
                405,
                "method_not_allowed",
                f"{request.method} is not allowed here",
                headers={"Allow": "GET, HEAD"},
            )
        index = dist / "index.html"
        if not index.is_file():
            return PlainTextResponse(
                "The front end is not built yet: run `make setup` (or `make run`).",
                status_code=503,
            )
        candidate = (dist / path).resolve()
        if path and candidate.is_file() and candidate.is_relative_to(dist.resolve()):
            headers = (
                {"Cache-Control": "public, max-age=31536000, immutable"}
                if path.startswith("assets/")
                else {}
            )
            return FileResponse(candidate, headers=headers)
        return FileResponse(index, headers={"Cache-Control": "no-cache"})
