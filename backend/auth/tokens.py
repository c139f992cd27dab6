"""Opaque login tokens: random secrets handed to the client, HMAC-keyed digests stored."""

from __future__ import annotations

import hashlib
import hmac
import secrets

__all__ = ["new_token", "token_digest"]


def new_token() -> str:
    return secrets.token_urlsafe(32)


def token_digest(secret_key: str, token: str) -> str:
    return hmac.new(secret_key.encode(), token.encode(), hashlib.sha256).hexdigest()
