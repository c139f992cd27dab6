"""ASGI middleware: the audit context (client address, clock) of each HTTP request."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from typing import Any

from backend.auth import throttle
from backend.services import audit
from backend.settings import Settings

__all__ = ["AuditContextMiddleware"]


class AuditContextMiddleware:
    """Binds ``backend.services.audit``'s context for the request: audit rows written
    while it runs (in the endpoint's thread too: the context is copied there) name the
    client address, resolved from X-Forwarded-For only through DUET_TRUSTED_PROXIES."""

    def __init__(self, app: Any, *, settings: Settings, clock: Callable[[], datetime]) -> None:
        self.app = app
        self.settings = settings
        self.clock = clock

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        client = scope.get("client")
        forwarded = [
            value.decode("latin-1")
            for name, value in scope.get("headers", ())
            if name == b"x-forwarded-for"
        ]
        address = throttle.client_address(
            client[0] if client else None, forwarded, self.settings.trusted_proxy_networks
        )
        token = audit.bind_context(address, self.clock)
        try:
            await self.app(scope, receive, send)
        finally:
            audit.reset_context(token)
