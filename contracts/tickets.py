"""Websocket tickets as both sides see them: the format, the claims, the roles.

The backend (which knows who is logged in) issues a ticket signed with its
*private* ticket key (``backend.auth.tickets``); the browser puts it in the
websocket URL (``ws://host:port/ws?ticket=...``) and later sends fresh ones in
``renew`` messages; the gateway verifies it with the matching *public* key
(``gateway.stream.tickets``). A gateway host therefore cannot mint tickets, for
itself or any other gateway (issue 14 item 3). A query parameter rather than a
header because browsers cannot set headers on a websocket; a ticket lives about
a minute, so a URL that ends up in a log is not a standing credential.

Format: a compact JWS (RFC 7515/7519), algorithm :data:`ALGORITHM` only (the
verifier accepts no other, so no HMAC/"none" confusion), header
``typ`` :data:`TICKET_TYPE`. Claims (docs/websocket-protocol.md §4.5):

``sub``      the user id (string)
``aud``      the one gateway it is for: its websocket URL as browsers reach it
             (``DUET_GATEWAY_WS_URL``, normalised by :func:`normalise_audience`)
``exp``      expiry, unix seconds; ``iat`` issue time
``role``     the user's role (:data:`Role`)
``sid``      the login (auth session) it was issued under: the gateway asks the
             backend whether it is still live and closes the socket if not
``subject``  subject-role users only: their subject record's id (or null)
``session``  subject-role users only: their open training session's id (or null)

Only what both sides must agree on lives here (standard library and pydantic);
the signing and the verifying code, which need the crypto libraries, stay with
the side that runs them.
"""

from __future__ import annotations

import base64
import binascii
import urllib.parse
from dataclasses import dataclass, field
from typing import Any, Final, Literal, TypeAlias

from pydantic import BaseModel, ConfigDict, Field

__all__ = [
    "ALGORITHM",
    "LEEWAY_S",
    "MAX_TICKET_CHARS",
    "RESERVED_CLAIMS",
    "ROLES",
    "STAFF_ROLES",
    "TICKET_TYPE",
    "GrantClaims",
    "Role",
    "TicketClaims",
    "TicketError",
    "TicketKeyError",
    "key_bytes",
    "normalise_audience",
    "one_line",
]

#: A user's role: the backend's accounts and the gateway's permissions use the same three.
Role: TypeAlias = Literal["admin", "therapist", "subject"]
ROLES: Final[tuple[Role, ...]] = ("admin", "therapist", "subject")
#: Roles that run the rig (gateway.stream.permissions).
STAFF_ROLES: Final = frozenset({"therapist", "admin"})

#: Longer strings are refused before any decoding (bounded work per request).
MAX_TICKET_CHARS: Final = 2048
TICKET_TYPE: Final = "duet-ws-ticket+jwt"
ALGORITHM: Final = "EdDSA"
#: Tolerance for clock skew between backend and gateway hosts, s.
LEEWAY_S: Final = 5.0
#: Registered JWT claims: set by the issuer itself, never passed as extra claims.
RESERVED_CLAIMS: Final = frozenset({"sub", "aud", "exp", "iat", "nbf", "iss", "jti"})


class TicketError(ValueError):
    """The ticket is malformed, forged, for another gateway, or expired."""


class TicketKeyError(ValueError):
    """A configured ticket key is not an Ed25519 key in a format we read."""


class GrantClaims(BaseModel):
    """The claims beside ``sub``/``aud``/``exp``/``iat`` that the backend grants:
    what the gateway decides permissions on. ``subject`` and ``session`` are set
    (possibly to null) for subject-role users only."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    role: Role
    sid: str = Field(min_length=1, max_length=20)
    subject: int | None = None
    session: str | None = None


@dataclass(frozen=True)
class TicketClaims:
    """What a valid ticket says: who, until when, and the other claims."""

    user_id: str
    expires_at: int
    extra: dict[str, Any] = field(default_factory=dict)


def key_bytes(text: str | bytes) -> tuple[bytes, bool]:
    """(bytes, is_pem) of a key given as PEM, or as the base64 DER body on one line
    (the two forms ``DUET_TICKET_*_KEY`` accept)."""
    raw = text.encode("ascii", "replace") if isinstance(text, str) else text
    raw = raw.strip()
    if raw.startswith(b"-----BEGIN"):
        return raw, True
    try:
        return base64.b64decode(b"".join(raw.split()), validate=True), False
    except (binascii.Error, ValueError):
        raise TicketKeyError("not PEM and not base64 DER") from None


def one_line(pem: str) -> str:
    """A PEM's base64 body on one line (fits an environment variable or .env)."""
    return "".join(line for line in pem.splitlines() if line and not line.startswith("-----"))


def normalise_audience(url: str) -> str:
    """A gateway's websocket URL as the ticket audience: scheme and host lower-case,
    the scheme's default port and a trailing slash dropped, no query or fragment."""
    parts = urllib.parse.urlsplit(url.strip())
    scheme = parts.scheme.lower()
    host = (parts.hostname or "").lower()
    try:
        port = parts.port
    except ValueError:
        port = None
    if port is not None and {"ws": 80, "wss": 443, "http": 80, "https": 443}.get(scheme) == port:
        port = None
    shown = f"[{host}]" if ":" in host else host
    netloc = shown if port is None else f"{shown}:{port}"
    return urllib.parse.urlunsplit((scheme, netloc, parts.path.rstrip("/"), "", ""))
