"""Request guard (pure ASGI): refuse oversized bodies and credential-less calls up front.

FastAPI reads and parses a route's whole JSON body before it runs the route's
dependencies, authentication included: an unauthenticated 200 MB body used to be
read and parsed (600 MB of memory) only to be answered 401. This guard runs before
any of that:

* a protected route (one that depends on an authenticating dependency: the signed-in
  user or the rig token) called with no credential at all (no Authorization header,
  no session cookie) gets 401 without a byte of its body read; so does one whose
  credential is not live (unknown, idle, expired, revoked, retired rig), checked with
  ``credential_refusal`` in a worker thread before any body is read (only where a
  body can come: GET, HEAD and OPTIONS are left to the route), with the same error
  code the route would give (e.g. ``session_idle``);
* a body larger than the limit gets 413: at once when Content-Length says so,
  otherwise (chunked) as soon as the bytes received pass the limit. Task uploads
  (``large_endpoints``) have their own, larger limit;
* a state-changing request that carries the session cookie (not a Bearer token)
  and comes from another site's page, by its Origin (else Referer) header, gets
  403 before its body is read or its route runs (cross-site request forgery,
  ``backend.api.csrf``; a missing or dead credential is still 401 first);
  so does one with no credential and a foreign Origin (login CSRF).

Pure ASGI rather than BaseHTTPMiddleware: it must see the body as a stream, and
pass the app a receive that stops at the limit, never a buffered copy.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Collection
from typing import Any

import anyio.to_thread
from fastapi.dependencies.models import Dependant
from fastapi.routing import RouteContext, iter_route_contexts
from starlette.requests import cookie_parser
from starlette.routing import BaseRoute, Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.api.csrf import refusal as csrf_refusal
from backend.errors import ApiError, error_response

__all__ = ["RequestGuard"]

log = logging.getLogger(__name__)


class RequestGuard:
    def __init__(
        self,
        app: ASGIApp,
        *,
        routes: list[BaseRoute],
        authenticators: Collection[Callable[..., Any]],
        session_cookie: str,
        max_body_bytes: int,
        max_upload_bytes: int,
        large_endpoints: Collection[Callable[..., Any]] = (),
        credential_refusal: Callable[[str], ApiError | None] | None = None,
        allowed_origins: Collection[str] | None = None,
    ) -> None:
        self.app = app
        self.routes = routes  # the app's own list, complete by the first request
        self._contexts: list[RouteContext] | None = None
        self.authenticators = frozenset(authenticators)
        self.session_cookie = session_cookie
        self.max_body_bytes = max_body_bytes
        self.max_upload_bytes = max_upload_bytes
        self.large_endpoints = frozenset(large_endpoints)
        self.credential_refusal = credential_refusal
        self._protected: dict[int, bool] = {}
        #: None: no origin check (an app built without one); else the origins accepted
        #: besides the backend's own (Host header + scheme).
        self.allowed_origins = None if allowed_origins is None else tuple(allowed_origins)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        route = self._route(scope)
        if route is not None and self._needs_credentials(route):
            token = self._credential(scope)
            if token is None:
                await _unauthorized("Not signed in")(scope, receive, send)
                return
            if self.credential_refusal is not None and scope["method"] not in _BODILESS_METHODS:
                refusal = await anyio.to_thread.run_sync(self.credential_refusal, token)
                if refusal is not None:
                    await error_response(
                        refusal.status, refusal.code, refusal.message, headers=refusal.headers
                    )(scope, receive, send)
                    return
        # After the credential checks (a dead cookie is "not signed in", 401, wherever it
        # comes from), before any body is read or any route runs.
        if self.allowed_origins is not None:
            reason = csrf_refusal(scope, self.session_cookie, self.allowed_origins)
            if reason is not None:
                await _cross_site(reason)(scope, receive, send)
                return
        limit = (
            self.max_upload_bytes
            if route is not None and route.endpoint in self.large_endpoints
            else self.max_body_bytes
        )
        declared = _header(scope, b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await _too_large(limit)(scope, receive, send)
            return
        await self._run_limited(scope, receive, send, limit)

    async def _run_limited(self, scope: Scope, receive: Receive, send: Send, limit: int) -> None:
        received = 0
        started = refused = False

        async def limited_receive() -> Message:
            nonlocal received, refused
            if refused:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    # Stop here: answer 413 ourselves, and tell the app the client left.
                    refused = True
                    if not started:
                        await _too_large(limit)(scope, receive, send)
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal started
            if refused:
                return  # the 413 has gone out; the app's late answer is dropped
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not refused:
                raise
            # The app saw a disconnect mid-body; the client already has its 413.
            log.debug("request refused at the body limit; app stopped", exc_info=True)

    def _route(self, scope: Scope) -> RouteContext | None:
        # The router's own matching, in its order (included routers flattened the way
        # FastAPI resolves them): the first full match is the route that will run.
        if self._contexts is None:
            self._contexts = list(iter_route_contexts(self.routes))
        for route in self._contexts:
            match, _ = route.matches(scope)
            if match is Match.FULL:
                return route
        return None

    def _needs_credentials(self, route: RouteContext) -> bool:
        key = id(route)
        if key not in self._protected:
            dependant = getattr(route, "dependant", None)
            self._protected[key] = isinstance(dependant, Dependant) and _depends_on(
                dependant, self.authenticators
            )
        return self._protected[key]

    def _credential(self, scope: Scope) -> str | None:
        # As deps.request_token reads it: a Bearer token, else the session cookie.
        authorization = _header(scope, b"authorization")
        if authorization:
            scheme, _, token = authorization.partition(" ")
            if scheme.lower() == "bearer" and token.strip():
                return token.strip()
        cookie = _header(scope, b"cookie")
        value = cookie_parser(cookie).get(self.session_cookie) if cookie else None
        return value or None


def _depends_on(dependant: Dependant, calls: frozenset[Callable[..., Any]]) -> bool:
    stack = [dependant]
    while stack:
        current = stack.pop()
        if current.call in calls:
            return True
        stack.extend(current.dependencies)
    return False


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return str(value.decode("latin-1"))
    return None


_BODILESS_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def _unauthorized(message: str) -> Any:
    return error_response(401, "unauthorized", message, headers={"WWW-Authenticate": "Bearer"})


def _cross_site(message: str) -> Any:
    return error_response(403, "cross_site_request", message)


def _too_large(limit: int) -> Any:
    return error_response(
        413,
        "payload_too_large",
        f"Request body larger than {limit} bytes",
        fields={"body": f"at most {limit} bytes"},
    )
