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


# ------------------------------------------------------------ who may send what
def test_every_client_command_has_a_decided_audience() -> None:
    from typing import get_args

    from gateway.stream.messages import ClientMessage
    from gateway.stream.permissions import OPEN_COMMANDS, STAFF_COMMANDS

    union = get_args(ClientMessage)[0]
    types = {get_args(m.model_fields["type"].annotation)[0] for m in get_args(union)}
    assert types == OPEN_COMMANDS | STAFF_COMMANDS and not OPEN_COMMANDS & STAFF_COMMANDS


async def test_a_subject_can_stop_the_rig_but_not_start_or_reset_it(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, env="production", secret_key=SECRET)
    gw = await started(GatewayApp(settings, make_options()))
    url = f"ws://127.0.0.1:{gw.port}/ws"
    try:
        subject = Reader(await connect(
            f"{url}?ticket={issue_ticket(SECRET, 's1', role='subject')}"))
        therapist = Reader(await connect(
            f"{url}?ticket={issue_ticket(SECRET, 't1', role='therapist')}"))
        set_mode = {"type": "set_mode", "mode": "active-assisted",
                    "direction": "left-to-right", "pattern": "bimanual"}
        for command in ({"type": "start_protocol", "protocol": "quick-demo"}, set_mode,
                        {"type": "reset", "confirm": True}):
            mark = await subject.send(command)
            err = await subject.wait_for(lambda m: m["type"] == "error", after=mark)
            assert err["command"] == command["type"] and "therapist" in err["message"]
            assert "subject" in err["message"]
        assert gw.runner.status.status != "running" and gw.mode is None
        # The stop button works for everyone.
        await subject.send({"type": "estop", "source": "button"})
        fault = await therapist.wait_for(lambda m: m["type"] == "fault")
        assert fault["code"] == "estop"
        # A therapist clears it and starts.
        mark = await therapist.send({"type": "reset", "confirm": True})
        event = await therapist.wait_for(lambda m: m["type"] == "event" and m["event"] == "reset",
                                         after=mark)
        assert event["message"] == "accepted"
        await therapist.send({"type": "start_protocol", "protocol": "quick-demo"})
        await therapist.wait_for(lambda m: m["type"] == "state"
                                 and m["protocol"]["status"] == "running")
        # A ticket without a role may still stop, and nothing more.
        anon = Reader(await connect(f"{url}?ticket={issue_ticket(SECRET, 'x')}"))
        mark = await anon.send({"type": "resume"})
        err = await anon.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["command"] == "resume" and "role: none" in err["message"]
        await anon.send({"type": "estop", "source": "keyboard"})
        await anon.wait_for(lambda m: m["type"] == "state" and m["fault"] is not None)
        for r in (subject, therapist, anon):
            await r.close()
    finally:
        await gw.stop()
