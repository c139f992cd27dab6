"""Short-lived websocket tickets: EdDSA (Ed25519) JWTs, verified with a public key.

The backend (which knows who is logged in) issues a ticket signed with its
*private* ticket key; the browser puts it in the websocket URL
(``ws://host:port/ws?ticket=...``) and later sends fresh ones in ``renew``
messages; the gateway verifies it with the matching *public* key. A gateway
host therefore cannot mint tickets, for itself or any other gateway
(issue 14 item 3). A query parameter rather than a header because browsers
cannot set headers on a websocket; a ticket lives about a minute, so a URL
that ends up in a log is not a standing credential.

Format: a compact JWS (RFC 7515/7519) made and checked by PyJWT, algorithm
``EdDSA`` only (the verifier accepts no other, so no HMAC/"none" confusion),
header ``typ: duet-ws-ticket+jwt``. Claims (docs/websocket-protocol.md §4.5):

``sub``      the user id (string)
``aud``      the one gateway it is for: its websocket URL as browsers reach it
             (``DUET_GATEWAY_WS_URL``, normalised by :func:`normalise_audience`)
``exp``      expiry, unix seconds; ``iat`` issue time
``role``     the user's role (``admin`` | ``therapist`` | ``subject``)
``sid``      the login (auth session) it was issued under: the gateway asks the
             backend whether it is still live and closes the socket if not
``subject``  subject-role users only: their subject record's id (or null)
``session``  subject-role users only: their open training session's id (or null)

Pure functions with an injectable ``now`` so tests never sleep.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import time
import urllib.parse
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import jwt
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

__all__ = [
    "LEEWAY_S",
    "MAX_TICKET_CHARS",
    "TICKET_TYPE",
    "TicketClaims",
    "TicketError",
    "TicketKeyError",
    "generate_keypair",
    "issue_ticket",
    "load_private_key",
    "load_public_key",
    "load_public_keys",
    "normalise_audience",
    "one_line",
    "private_pem",
    "public_key_of",
    "public_pem",
    "verify_ticket",
]

#: Longer strings are refused before any decoding (bounded work per request).
MAX_TICKET_CHARS = 2048
TICKET_TYPE = "duet-ws-ticket+jwt"
_ALGORITHM = "EdDSA"
#: Tolerance for clock skew between backend and gateway hosts, s.
LEEWAY_S = 5.0
_RESERVED = frozenset({"sub", "aud", "exp", "iat", "nbf", "iss", "jti"})


class TicketError(ValueError):
    """The ticket is malformed, forged, for another gateway, or expired."""


class TicketKeyError(ValueError):
    """A configured ticket key is not an Ed25519 key in a format we read."""


@dataclass(frozen=True)
class TicketClaims:
    """What a valid ticket says: who, until when, and the other claims."""

    user_id: str
    expires_at: int
    extra: dict[str, Any] = field(default_factory=dict)


# ------------------------------------------------------------------ keys
def _key_bytes(text: str | bytes) -> tuple[bytes, bool]:
    """(bytes, is_pem) of a key given as PEM, or as the base64 DER body on one line."""
    raw = text.encode("ascii", "replace") if isinstance(text, str) else text
    raw = raw.strip()
    if raw.startswith(b"-----BEGIN"):
        return raw, True
    try:
        return base64.b64decode(b"".join(raw.split()), validate=True), False
    except (binascii.Error, ValueError):
        raise TicketKeyError("not PEM and not base64 DER") from None


def load_private_key(text: str | bytes) -> Ed25519PrivateKey:
    """An Ed25519 private key from PEM (PKCS#8) or its one-line base64 DER body."""
    data, pem = _key_bytes(text)
    try:
        key = (serialization.load_pem_private_key(data, None) if pem
               else serialization.load_der_private_key(data, None))
    except (ValueError, TypeError) as exc:
        raise TicketKeyError(f"not a readable unencrypted private key ({exc})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise TicketKeyError(f"an Ed25519 key is required, not {type(key).__name__}")
    return key


def load_public_key(text: str | bytes) -> Ed25519PublicKey:
    """An Ed25519 public key from PEM (SubjectPublicKeyInfo) or its one-line base64 DER."""
    data, pem = _key_bytes(text)
    try:
        key = (serialization.load_pem_public_key(data) if pem
               else serialization.load_der_public_key(data))
    except (ValueError, TypeError) as exc:
        raise TicketKeyError(f"not a readable public key ({exc})") from None
    if not isinstance(key, Ed25519PublicKey):
        raise TicketKeyError(f"an Ed25519 key is required, not {type(key).__name__}")
    return key


def load_public_keys(text: str | bytes) -> list[Ed25519PublicKey]:
    """One or more public keys: PEM blocks one after another, or one-line bodies
    separated by commas or whitespace. A gateway accepts tickets signed by any of
    them, which is how the ticket key is rotated without a gap."""
    raw = text.decode("ascii", "replace") if isinstance(text, bytes) else text
    end = "-----END PUBLIC KEY-----"
    if "-----BEGIN" in raw:
        parts = [block + end for block in raw.split(end) if block.strip()]
    else:
        parts = [p for p in raw.replace(",", " ").split() if p]
    if not parts:
        raise TicketKeyError("no key given")
    return [load_public_key(p) for p in parts]


def public_key_of(private: Ed25519PrivateKey) -> Ed25519PublicKey:
    return private.public_key()


def private_pem(key: Ed25519PrivateKey) -> str:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    ).decode("ascii")


def public_pem(key: Ed25519PublicKey) -> str:
    return key.public_bytes(
        serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
    ).decode("ascii")


def generate_keypair() -> tuple[str, str]:
    """A new (private PEM, public PEM) pair."""
    key = Ed25519PrivateKey.generate()
    return private_pem(key), public_pem(key.public_key())


def one_line(pem: str) -> str:
    """A PEM's base64 body on one line (fits an environment variable or .env)."""
    return "".join(line for line in pem.splitlines() if line and not line.startswith("-----"))


# -------------------------------------------------------------- audience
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


# --------------------------------------------------------------- tickets
def issue_ticket(
    private_key: Ed25519PrivateKey,
    user_id: str,
    *,
    audience: str,
    ttl_s: float = 60.0,
    now: float | None = None,
    **claims: Any,
) -> str:
    """Sign a ticket for ``user_id`` and the gateway ``audience``, valid ``ttl_s`` s.

    Extra keyword ``claims`` (JSON-serialisable: ``role``, ``sid``, ``subject``,
    ``session``) come back in :attr:`TicketClaims.extra`.
    """
    if not user_id:
        raise ValueError("user_id must not be empty")
    if not audience:
        raise ValueError("a ticket needs an audience (the gateway's websocket URL)")
    if ttl_s <= 0:
        raise ValueError("ttl_s must be > 0")
    reserved = _RESERVED & claims.keys()
    if reserved:
        raise ValueError(f"reserved claim names: {sorted(reserved)}")
    issued = time.time() if now is None else now
    payload = {"sub": user_id, "aud": normalise_audience(audience), "iat": int(issued),
               "exp": int(issued + ttl_s), **claims}
    return jwt.encode(payload, private_key, algorithm=_ALGORITHM, headers={"typ": TICKET_TYPE})


def verify_ticket(
    public_key: Ed25519PublicKey | Sequence[Ed25519PublicKey] | None,
    ticket: str,
    *,
    audience: str,
    now: float | None = None,
) -> TicketClaims:
    """Check signature (by any of the given keys), type, audience and expiry; raise
    :class:`TicketError` if any fails."""
    keys = [public_key] if isinstance(public_key, Ed25519PublicKey) else list(public_key or ())
    if not keys:
        raise TicketError("no ticket public key configured")
    if not ticket or len(ticket) > MAX_TICKET_CHARS:
        raise TicketError("missing or oversized ticket")
    for key in keys[:-1]:
        with contextlib.suppress(TicketError):
            return _verify_one(key, ticket, audience, now)
    return _verify_one(keys[-1], ticket, audience, now)


def _verify_one(
    public_key: Ed25519PublicKey, ticket: str, audience: str, now: float | None
) -> TicketClaims:
    try:
        # Signature (EdDSA only) and audience by PyJWT; expiry below against the
        # injectable clock (PyJWT reads the wall clock).
        payload = jwt.decode(
            ticket, public_key, algorithms=[_ALGORITHM], audience=normalise_audience(audience),
            options={"verify_exp": False, "verify_iat": False, "verify_nbf": False,
                     "require": ["sub", "aud", "exp"]},
        )
        header = jwt.get_unverified_header(ticket)  # signature already checked above
    except jwt.InvalidAudienceError:
        raise TicketError("ticket is for another gateway") from None
    except jwt.InvalidSignatureError:
        raise TicketError("bad ticket signature") from None
    except jwt.InvalidAlgorithmError:
        raise TicketError("ticket is not signed with EdDSA") from None
    except jwt.PyJWTError as exc:
        raise TicketError(f"malformed ticket ({exc})") from None
    except Exception:  # anything a hostile string may provoke in the decoders
        raise TicketError("malformed ticket") from None
    if header.get("typ") != TICKET_TYPE:
        raise TicketError("not a websocket ticket")
    sub, exp = payload.get("sub"), payload.get("exp")
    if not isinstance(sub, str) or not sub or type(exp) is not int:
        raise TicketError("ticket payload needs sub (string) and exp (int)")
    t = time.time() if now is None else now
    if t > exp + LEEWAY_S:
        raise TicketError("ticket expired")
    extra = {k: v for k, v in payload.items() if k not in _RESERVED}
    return TicketClaims(user_id=sub, expires_at=exp, extra=extra)
