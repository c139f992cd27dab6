"""Verifying websocket tickets: the gateway checks them with the backend's public key.

The format, the claims and the roles are in :mod:`contracts.tickets` (where the
whole scheme is described); the backend signs (``backend.auth.tickets``). Pure
functions with an injectable ``now`` so tests never sleep.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence

import jwt
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

from contracts.tickets import (
    ALGORITHM,
    LEEWAY_S,
    MAX_TICKET_CHARS,
    RESERVED_CLAIMS,
    TICKET_TYPE,
    TicketClaims,
    TicketError,
    TicketKeyError,
    key_bytes,
    normalise_audience,
)

__all__ = ["load_public_key", "load_public_keys", "verify_ticket"]


def load_public_key(text: str | bytes) -> Ed25519PublicKey:
    """An Ed25519 public key from PEM (SubjectPublicKeyInfo) or its one-line base64 DER."""
    data, pem = key_bytes(text)
    try:
        key = (
            serialization.load_pem_public_key(data)
            if pem
            else serialization.load_der_public_key(data)
        )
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
            ticket,
            public_key,
            algorithms=[ALGORITHM],
            audience=normalise_audience(audience),
            options={
                "verify_exp": False,
                "verify_iat": False,
                "verify_nbf": False,
                "require": ["sub", "aud", "exp"],
            },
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
    extra = {k: v for k, v in payload.items() if k not in RESERVED_CLAIMS}
    return TicketClaims(user_id=sub, expires_at=exp, extra=extra)
