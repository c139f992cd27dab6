"""The backend's websocket-ticket signing key (Ed25519; contracts/tickets.py).

Where it comes from, first match wins:

1. ``DUET_TICKET_PRIVATE_KEY``: the key itself (PEM, or its base64 body on one line);
2. ``DUET_TICKET_PRIVATE_KEY_FILE``: a PEM file;
3. development only: ``var/keys/ticket-private.pem``, generated on first use (with
   ``ticket-public.pem`` beside it for a gateway run outside development);
4. test only: a key generated in memory for this process.

Production refuses to start without 1 or 2 (backend.settings). Gateways get only
the public half (``DUET_TICKET_PUBLIC_KEY[_FILE]``); ``python -m backend keys
ticket-keypair`` makes a pair.
"""

from __future__ import annotations

import logging
import os
from functools import lru_cache
from pathlib import Path

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from backend.auth.tickets import generate_keypair, load_private_key
from backend.settings import PROJECT_ROOT, Settings

__all__ = ["DEV_KEY_DIR", "PRIVATE_FILE", "PUBLIC_FILE", "ticket_signing_key", "write_keypair"]

log = logging.getLogger("backend.tickets")

DEV_KEY_DIR = PROJECT_ROOT / "var" / "keys"
PRIVATE_FILE = "ticket-private.pem"
PUBLIC_FILE = "ticket-public.pem"


def write_keypair(directory: Path, *, overwrite: bool = False) -> tuple[Path, Path]:
    """Generate a pair into ``directory`` (private file mode 0600); returns both paths."""
    directory.mkdir(parents=True, exist_ok=True)
    private, public = directory / PRIVATE_FILE, directory / PUBLIC_FILE
    if not overwrite and (private.exists() or public.exists()):
        raise FileExistsError(f"{private} or {public} exists already (--force replaces them)")
    private_text, public_text = generate_keypair()
    fd = os.open(private, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as out:
        out.write(private_text)
    public.write_text(public_text)
    return private, public


def ticket_signing_key(settings: Settings) -> Ed25519PrivateKey:
    if settings.ticket_private_key is not None:
        return load_private_key(settings.ticket_private_key.get_secret_value())
    if settings.ticket_private_key_file is not None:
        return load_private_key(settings.ticket_private_key_file.read_bytes())
    if settings.env == "development":
        return _development_key(DEV_KEY_DIR)
    if settings.env == "test":
        return _ephemeral_key()
    raise ValueError("DUET_TICKET_PRIVATE_KEY or DUET_TICKET_PRIVATE_KEY_FILE is required")


def _development_key(directory: Path) -> Ed25519PrivateKey:
    private = directory / PRIVATE_FILE
    if not private.exists():
        write_keypair(directory)
        log.info("generated a development websocket-ticket key pair in %s", directory)
    return load_private_key(private.read_bytes())


@lru_cache(maxsize=1)
def _ephemeral_key() -> Ed25519PrivateKey:
    return Ed25519PrivateKey.generate()
