"""Issuing websocket tickets: the backend signs them with its private Ed25519 key.

The format, the claims and the roles are in :mod:`contracts.tickets`; gateways
verify with the public half (``gateway.stream.tickets``). Pure functions with an
injectable ``now`` so tests never sleep.
"""

from __future__ import annotations

import time
from typing import Any

import jwt
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from contracts.tickets import (
    ALGORITHM,
    RESERVED_CLAIMS,
    TICKET_TYPE,
    TicketKeyError,
    key_bytes,
    normalise_audience,
)

__all__ = ["generate_keypair", "issue_ticket", "load_private_key", "private_pem", "public_pem"]


def load_private_key(text: str | bytes) -> Ed25519PrivateKey:
    """An Ed25519 private key from PEM (PKCS#8) or its one-line base64 DER body."""
    data, pem = key_bytes(text)
    try:
        key = (
            serialization.load_pem_private_key(data, None)
            if pem
            else serialization.load_der_private_key(data, None)
        )
    except (ValueError, TypeError) as exc:
        raise TicketKeyError(f"not a readable unencrypted private key ({exc})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise TicketKeyError(f"an Ed25519 key is required, not {type(key).__name__}")
    return key


def private_pem(key: Ed25519PrivateKey) -> str:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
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

    Extra keyword ``claims`` (JSON-serialisable: those of
    :class:`contracts.tickets.GrantClaims`) come back in ``TicketClaims.extra``.
    """
    if not user_id:
        raise ValueError("user_id must not be empty")
    if not audience:
        raise ValueError("a ticket needs an audience (the gateway's websocket URL)")
    if ttl_s <= 0:
        raise ValueError("ttl_s must be > 0")
    reserved = RESERVED_CLAIMS & claims.keys()
    if reserved:
        raise ValueError(f"reserved claim names: {sorted(reserved)}")
    issued = time.time() if now is None else now
    payload = {
        "sub": user_id,
        "aud": normalise_audience(audience),
        "iat": int(issued),
        "exp": int(issued + ttl_s),
        **claims,
    }
    return jwt.encode(payload, private_key, algorithm=ALGORITHM, headers={"typ": TICKET_TYPE})
