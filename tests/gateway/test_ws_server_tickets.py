"""Websocket tickets: the signer/verifier, and the server outside development mode."""

from __future__ import annotations

import base64
import contextlib
import json
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from gateway.app import GatewayApp
from gateway.stream.tickets import TicketError, issue_ticket, verify_ticket
from tests.gateway.test_ws_server import Reader, make_options, make_settings, started

SECRET = "a-test-secret-of-some-length"
NOW = 1_800_000_000.0


def test_valid_ticket_round_trips_with_claims() -> None:
    ticket = issue_ticket(SECRET, "user-42", ttl_s=30, now=NOW, role="therapist")
    claims = verify_ticket(SECRET, ticket, now=NOW + 29)
    assert claims.user_id == "user-42" and claims.expires_at == int(NOW + 30)
    assert claims.extra == {"role": "therapist"}


def test_expired_ticket_is_refused() -> None:
    ticket = issue_ticket(SECRET, "u", ttl_s=30, now=NOW)
    with pytest.raises(TicketError, match="expired"):
        verify_ticket(SECRET, ticket, now=NOW + 60)


def test_forged_and_tampered_tickets_are_refused() -> None:
    ticket = issue_ticket(SECRET, "u", ttl_s=30, now=NOW)
    with pytest.raises(TicketError, match="signature"):
        verify_ticket("another-secret-entirely", ticket, now=NOW)
    payload_b64, mac = ticket.split(".")
    payload = json.loads(base64.urlsafe_b64decode(payload_b64 + "=" * (-len(payload_b64) % 4)))
    payload["sub"] = "admin"
    forged = base64.urlsafe_b64encode(json.dumps(payload).encode()).rstrip(b"=").decode()
    with pytest.raises(TicketError):
        verify_ticket(SECRET, f"{forged}.{mac}", now=NOW)
    for junk in ("", "abc", "a.b.c", "é.é", "x" * 5000, f"{payload_b64}."):
        with pytest.raises(TicketError):
            verify_ticket(SECRET, junk, now=NOW)


@given(st.text(max_size=200))
def test_verifier_never_raises_anything_but_ticket_error(text: str) -> None:
    with contextlib.suppress(TicketError):  # and nothing else
        verify_ticket(SECRET, text, now=NOW)


async def test_production_mode_requires_a_valid_ticket(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, env="production", secret_key=SECRET)
    gw = await started(GatewayApp(settings, make_options()))
    url = f"ws://127.0.0.1:{gw.port}/ws"
    try:
        with pytest.raises(InvalidStatus) as exc:
            await connect(url)
        assert exc.value.response.status_code == 401
        expired = issue_ticket(SECRET, "u1", ttl_s=10, now=time.time() - 1000)
        with pytest.raises(InvalidStatus) as exc:
            await connect(f"{url}?ticket={expired}")
        assert exc.value.response.status_code == 401
        forged = issue_ticket("not-the-gateway-secret", "u1", ttl_s=60)
        with pytest.raises(InvalidStatus) as exc:
            await connect(f"{url}?ticket={forged}")
        assert exc.value.response.status_code == 401
        good = issue_ticket(SECRET, "u1", ttl_s=60)
        r = Reader(await connect(f"{url}?ticket={good}"))
        hello = await r.wait_for(lambda m: m["type"] == "hello")
        assert hello["auth"] == "token"
        await r.close()
    finally:
        await gw.stop()
