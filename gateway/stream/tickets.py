"""Short-lived websocket tickets: HMAC-SHA256 signed, stdlib only.

The backend (which knows who is logged in) issues a ticket; the browser puts
it in the websocket URL (``ws://host:port/ws?ticket=...``); the gateway
verifies it with the same secret (``DUET_SECRET_KEY``) before the handshake
completes. A query parameter rather than a header because browsers cannot set
headers on a websocket; the ticket lives seconds, not a session, so a URL that
ends up in a log is not a standing credential.

Format (docs/websocket-protocol.md "Server behaviour")::

    ticket  = p "." b64url(HMAC-SHA256(secret, "duet-ws-ticket.v1." p))
    p       = b64url(payload_json)
    payload = {"v": 1, "sub": "<user id>", "exp": <unix seconds, int>, ...optional claims}

``b64url`` is RFC 4648 §5 without padding. The domain prefix in the MAC input
keeps a ticket from ever being confused with another HMAC the backend signs
with the same secret. Verification recomputes the MAC over the *received*
payload text and compares in constant time before parsing any JSON.

Pure functions with an injectable ``now`` so tests never sleep.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import json
import time
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "MAX_TICKET_CHARS",
    "TICKET_VERSION",
    "TicketClaims",
    "TicketError",
    "issue_ticket",
    "verify_ticket",
]

TICKET_VERSION = 1
#: Longer strings are refused before any decoding (bounded work per request).
MAX_TICKET_CHARS = 2048
_DOMAIN = b"duet-ws-ticket.v1."
#: Tolerance for clock skew between backend and gateway hosts, s.
_LEEWAY_S = 5.0


class TicketError(ValueError):
    """The ticket is malformed, forged, of another version, or expired."""


@dataclass(frozen=True)
class TicketClaims:
    """What a valid ticket says: who, until when, and any extra claims."""

    user_id: str
    expires_at: int
    extra: dict[str, Any] = field(default_factory=dict)


def _b64encode(data: bytes) -> str:
    return base64.urlsafe_b64encode(data).rstrip(b"=").decode("ascii")


def _b64decode(text: str) -> bytes:
    pad = "=" * (-len(text) % 4)
    try:
        return base64.urlsafe_b64decode(text + pad)
    except (binascii.Error, ValueError):
        raise TicketError("ticket is not base64url") from None


def _mac(secret: str | bytes, payload_b64: str) -> bytes:
    key = secret.encode("utf-8") if isinstance(secret, str) else secret
    return hmac.new(key, _DOMAIN + payload_b64.encode("ascii"), hashlib.sha256).digest()


def issue_ticket(
    secret: str | bytes,
    user_id: str,
    *,
    ttl_s: float = 60.0,
    now: float | None = None,
    **claims: Any,
) -> str:
    """Sign a ticket for ``user_id`` valid for ``ttl_s`` seconds from ``now``.

    Extra keyword ``claims`` (JSON-serialisable, e.g. ``role="therapist"``,
    ``rig="rig-1"``) travel in the payload and come back in
    :attr:`TicketClaims.extra`.
    """
    if not secret:
        raise ValueError("a ticket secret is required")
    if not user_id:
        raise ValueError("user_id must not be empty")
    if ttl_s <= 0:
        raise ValueError("ttl_s must be > 0")
    issued = time.time() if now is None else now
    reserved = {"v", "sub", "exp"} & claims.keys()
    if reserved:
        raise ValueError(f"reserved claim names: {sorted(reserved)}")
    payload = {"v": TICKET_VERSION, "sub": user_id, "exp": int(issued + ttl_s), **claims}
    payload_b64 = _b64encode(json.dumps(payload, separators=(",", ":")).encode("utf-8"))
    return f"{payload_b64}.{_b64encode(_mac(secret, payload_b64))}"


def verify_ticket(secret: str | bytes, ticket: str, *, now: float | None = None) -> TicketClaims:
    """Check signature, version and expiry; raise :class:`TicketError` if any fails."""
    if not secret:
        raise TicketError("no ticket secret configured")
    if not ticket or len(ticket) > MAX_TICKET_CHARS:
        raise TicketError("missing or oversized ticket")
    payload_b64, sep, mac_b64 = ticket.partition(".")
    if not sep or not payload_b64 or not mac_b64 or "." in mac_b64:
        raise TicketError("ticket must be <payload>.<signature>")
    try:
        payload_b64.encode("ascii")
    except UnicodeEncodeError:
        raise TicketError("ticket is not base64url") from None
    # MAC first: nothing of an unauthenticated payload is parsed.
    if not hmac.compare_digest(_mac(secret, payload_b64), _b64decode(mac_b64)):
        raise TicketError("bad ticket signature")
    try:
        payload = json.loads(_b64decode(payload_b64))
    except (UnicodeDecodeError, ValueError):
        raise TicketError("ticket payload is not JSON") from None
    if not isinstance(payload, dict) or payload.get("v") != TICKET_VERSION:
        raise TicketError("unknown ticket version")
    sub, exp = payload.get("sub"), payload.get("exp")
    if not isinstance(sub, str) or not sub or type(exp) is not int:
        raise TicketError("ticket payload needs sub (string) and exp (int)")
    t = time.time() if now is None else now
    if t > exp + _LEEWAY_S:
        raise TicketError("ticket expired")
    extra = {k: v for k, v in payload.items() if k not in ("v", "sub", "exp")}
    return TicketClaims(user_id=sub, expires_at=exp, extra=extra)
