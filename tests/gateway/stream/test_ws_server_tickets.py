"""Websocket tickets (issue 14 item 3): Ed25519 signatures the gateway verifies with a
public key only, one audience per gateway, subject-role bindings, and re-checks while
a socket stays open (expiry without renew, logout, deactivation)."""

from __future__ import annotations

import base64
import contextlib
import hashlib
import hmac
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import jwt
import pytest
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
from hypothesis import given
from hypothesis import strategies as st
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from backend.auth.tickets import generate_keypair, issue_ticket, load_private_key
from contracts.tickets import TICKET_TYPE, TicketError, TicketKeyError, normalise_audience, one_line
from gateway.app import ConfigError, GatewayApp
from gateway.session.sync import Assignment
from gateway.stream.server import CLOSE_LOGIN_ENDED, CLOSE_TICKET_EXPIRED, ServerConfig
from gateway.stream.tickets import load_public_key, verify_ticket
from tests.gateway.stream.test_ws_server import Reader, make_options, make_settings, started, until

PRIVATE_PEM, PUBLIC_PEM = generate_keypair()
KEY = load_private_key(PRIVATE_PEM)
PUBLIC = load_public_key(PUBLIC_PEM)
AUD = "ws://127.0.0.1:8765/ws"
NOW = 1_800_000_000.0


def prod_settings(tmp_path: Path, **kw: Any) -> Any:
    base: dict[str, Any] = {
        "env": "production",
        "ticket_public_key": PUBLIC_PEM,
        "gateway_ws_url": AUD,
    }
    return make_settings(tmp_path, **{**base, **kw})


def hmac_era_ticket(secret: str, payload: dict[str, Any]) -> str:
    """A ticket as the backend signed them before Ed25519 (HMAC-SHA256, shared secret)."""

    def b64(data: bytes) -> str:
        return base64.urlsafe_b64encode(data).rstrip(b"=").decode()

    p = b64(json.dumps(payload).encode())
    mac = hmac.new(secret.encode(), b"duet-ws-ticket.v1." + p.encode(), hashlib.sha256).digest()
    return f"{p}.{b64(mac)}"


# ------------------------------------------------------------------ signer / verifier
def test_valid_ticket_round_trips_with_claims() -> None:
    ticket = issue_ticket(KEY, "42", audience=AUD, ttl_s=30, now=NOW, role="therapist", sid="7")
    claims = verify_ticket(PUBLIC, ticket, audience=AUD, now=NOW + 29)
    assert claims.user_id == "42" and claims.expires_at == int(NOW + 30)
    assert claims.extra == {"role": "therapist", "sid": "7"}
    assert jwt.get_unverified_header(ticket) == {"alg": "EdDSA", "typ": TICKET_TYPE}


def test_expired_ticket_is_refused() -> None:
    ticket = issue_ticket(KEY, "u", audience=AUD, ttl_s=30, now=NOW)
    with pytest.raises(TicketError, match="expired"):
        verify_ticket(PUBLIC, ticket, audience=AUD, now=NOW + 60)


def test_a_ticket_for_another_gateway_is_refused() -> None:
    ticket = issue_ticket(KEY, "u", audience="wss://rig-2.clinic.example/ws", now=NOW)
    with pytest.raises(TicketError, match="another gateway"):
        verify_ticket(PUBLIC, ticket, audience=AUD, now=NOW)
    # The same gateway written differently is the same audience.
    same = issue_ticket(KEY, "u", audience="WS://127.0.0.1:8765/ws/", now=NOW)
    assert verify_ticket(PUBLIC, same, audience=AUD, now=NOW).user_id == "u"
    assert normalise_audience("wss://Rig.example:443/ws?x=1") == "wss://rig.example/ws"


def test_forged_tampered_and_hmac_era_tickets_are_refused() -> None:
    other = Ed25519PrivateKey.generate()
    with pytest.raises(TicketError, match="signature"):
        verify_ticket(
            PUBLIC, issue_ticket(other, "u", audience=AUD, now=NOW), audience=AUD, now=NOW
        )
    header, payload, sig = issue_ticket(KEY, "u", audience=AUD, now=NOW, role="subject").split(".")
    body = json.loads(base64.urlsafe_b64decode(payload + "=" * (-len(payload) % 4)))
    body["role"] = "admin"
    forged = base64.urlsafe_b64encode(json.dumps(body).encode()).rstrip(b"=").decode()
    with pytest.raises(TicketError):
        verify_ticket(PUBLIC, f"{header}.{forged}.{sig}", audience=AUD, now=NOW)
    # What the backend issued before (HMAC with DUET_SECRET_KEY) is no ticket any more.
    old = hmac_era_ticket(
        "duet-development-secret-change-me",
        {"v": 1, "sub": "1", "exp": int(NOW) + 60, "role": "admin"},
    )
    with pytest.raises(TicketError):
        verify_ticket(PUBLIC, old, audience=AUD, now=NOW)
    # Nor a JWT made with a shared secret (HS256: "algorithm confusion"), nor alg none.
    claims = {"sub": "1", "aud": AUD, "exp": int(NOW) + 60, "role": "admin"}
    for token in (
        jwt.encode(
            claims,
            "some-shared-secret-of-32-bytes!!",
            algorithm="HS256",
            headers={"typ": TICKET_TYPE},
        ),
        jwt.encode(claims, None, algorithm="none", headers={"typ": TICKET_TYPE}),
    ):
        with pytest.raises(TicketError):
            verify_ticket(PUBLIC, token, audience=AUD, now=NOW)
    # An EdDSA JWT of another kind (no ticket typ) is not a ticket either.
    plain = jwt.encode(claims, KEY, algorithm="EdDSA")
    with pytest.raises(TicketError, match="not a websocket ticket"):
        verify_ticket(PUBLIC, plain, audience=AUD, now=NOW)
    for junk in ("", "abc", "a.b.c", "é.é", "x" * 5000, f"{header}."):
        with pytest.raises(TicketError):
            verify_ticket(PUBLIC, junk, audience=AUD, now=NOW)


@given(st.text(max_size=300))
def test_verifier_never_raises_anything_but_ticket_error(text: str) -> None:
    with contextlib.suppress(TicketError):  # and nothing else
        verify_ticket(PUBLIC, text, audience=AUD, now=NOW)


def test_keys_load_from_pem_or_one_line_and_must_be_ed25519() -> None:
    assert load_public_key(one_line(PUBLIC_PEM)) == PUBLIC
    assert load_private_key(one_line(PRIVATE_PEM)).public_key() == PUBLIC
    with pytest.raises(TicketKeyError):
        load_public_key(PRIVATE_PEM)  # a gateway is never handed the private half
    with pytest.raises(TicketKeyError):
        load_public_key("not a key")
    from cryptography.hazmat.primitives import serialization
    from cryptography.hazmat.primitives.asymmetric import ec

    p256 = (
        ec.generate_private_key(ec.SECP256R1())
        .public_key()
        .public_bytes(serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo)
    )
    with pytest.raises(TicketKeyError, match="Ed25519"):
        load_public_key(p256)


# --------------------------------------------------------------------- gateway: handshake
def test_gateway_starts_with_only_the_public_key(tmp_path: Path) -> None:
    # No DUET_SECRET_KEY anywhere: the public key is all a gateway needs (and holds).
    settings = prod_settings(tmp_path)
    assert "secret_key" not in type(settings).model_fields
    assert settings.serve_problem() is None
    key_file = tmp_path / "ticket-public.pem"
    key_file.write_text(PUBLIC_PEM)
    assert (
        prod_settings(
            tmp_path, ticket_public_key=None, ticket_public_key_file=key_file
        ).serve_problem()
        is None
    )
    with pytest.raises(ConfigError, match="DUET_TICKET_PUBLIC_KEY"):
        GatewayApp(prod_settings(tmp_path, ticket_public_key=None), make_options())
    with pytest.raises(ConfigError, match="DUET_TICKET_PUBLIC_KEY"):
        GatewayApp(prod_settings(tmp_path, ticket_public_key=PRIVATE_PEM), make_options())
    with pytest.raises(ConfigError, match="cannot read"):
        GatewayApp(
            prod_settings(
                tmp_path, ticket_public_key=None, ticket_public_key_file=tmp_path / "missing.pem"
            ),
            make_options(),
        )


async def test_production_mode_requires_a_valid_ticket_for_this_gateway(tmp_path: Path) -> None:
    gw = await started(GatewayApp(prod_settings(tmp_path), make_options()))
    url = f"ws://127.0.0.1:{gw.port}/ws"
    try:
        refused = [
            None,
            issue_ticket(KEY, "u1", audience=AUD, ttl_s=10, now=time.time() - 1000),
            issue_ticket(Ed25519PrivateKey.generate(), "u1", audience=AUD),
            issue_ticket(KEY, "u1", audience="ws://127.0.0.1:9999/ws"),
            hmac_era_ticket(
                "a-test-secret-of-some-length", {"v": 1, "sub": "u1", "exp": int(time.time()) + 60}
            ),
        ]
        for ticket in refused:
            with pytest.raises(InvalidStatus) as exc:
                await connect(url if ticket is None else f"{url}?ticket={ticket}")
            assert exc.value.response.status_code == 401
        good = issue_ticket(KEY, "u1", audience=AUD, role="therapist")
        r = Reader(await connect(f"{url}?ticket={good}"))
        hello = await r.wait_for(lambda m: m["type"] == "hello")
        assert hello["auth"] == "token"
        await r.close()
    finally:
        await gw.stop()


# ------------------------------------------------------------------ who may send what
def test_every_client_command_has_a_decided_audience() -> None:
    from typing import get_args

    from contracts.ws import ClientMessage
    from gateway.stream.permissions import ALWAYS_COMMANDS, OWN_SESSION_COMMANDS, STAFF_COMMANDS

    union = get_args(ClientMessage)[0]
    types = {get_args(m.model_fields["type"].annotation)[0] for m in get_args(union)}
    lists = (ALWAYS_COMMANDS, OWN_SESSION_COMMANDS, STAFF_COMMANDS)
    assert types == set().union(*lists)
    assert sum(len(x) for x in lists) == len(types)  # each in exactly one


def ticket(user: str, role: str | None, **claims: Any) -> str:
    if role is not None:
        claims["role"] = role
    return issue_ticket(KEY, user, audience=AUD, **claims)


async def test_a_subject_can_stop_the_rig_but_not_start_pause_or_reset_it(tmp_path: Path) -> None:
    gw = await started(GatewayApp(prod_settings(tmp_path), make_options()))
    url = f"ws://127.0.0.1:{gw.port}/ws"
    try:
        subject = Reader(
            await connect(f"{url}?ticket={ticket('s1', 'subject', subject=3, session=None)}")
        )
        therapist = Reader(await connect(f"{url}?ticket={ticket('t1', 'therapist')}"))
        set_mode = {
            "type": "set_mode",
            "mode": "active-assisted",
            "direction": "left-to-right",
            "pattern": "bimanual",
        }
        for command in (
            {"type": "start_protocol", "protocol": "quick-demo"},
            set_mode,
            {"type": "reset", "confirm": True},
        ):
            mark = await subject.send(command)
            err = await subject.wait_for(lambda m: m["type"] == "error", after=mark)
            assert err["command"] == command["type"] and "therapist" in err["message"]
        assert gw.runner.status.status != "running" and gw.mode is None
        # The stop button works for everyone.
        await subject.send({"type": "estop", "source": "button"})
        fault = await therapist.wait_for(lambda m: m["type"] == "fault")
        assert fault["code"] == "estop"
        mark = await therapist.send({"type": "reset", "confirm": True})
        event = await therapist.wait_for(
            lambda m: m["type"] == "event" and m["event"] == "reset", after=mark
        )
        assert event["message"] == "accepted"
        await therapist.send({"type": "start_protocol", "protocol": "quick-demo"})
        await therapist.wait_for(
            lambda m: m["type"] == "state" and m["protocol"]["status"] == "running"
        )
        # A subject may not pause a therapist's run (nor resume it)...
        for command in ({"type": "pause"}, {"type": "resume"}):
            mark = await subject.send(command)
            err = await subject.wait_for(lambda m: m["type"] == "error", after=mark)
            assert err["command"] == command["type"] and "your therapist" in err["message"]
        assert gw.runner.status.status == "running"
        # ...a ticket without a role neither...
        anon = Reader(await connect(f"{url}?ticket={ticket('x', None)}"))
        mark = await anon.send({"type": "pause"})
        err = await anon.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["command"] == "pause" and "role: none" in err["message"]
        # ...but a subject can always stop it.
        mark = await subject.send({"type": "stop"})
        await therapist.wait_for(
            lambda m: m["type"] == "state" and m["protocol"]["status"] != "running"
        )
        assert not [e for e in subject.of("error") if e["command"] == "stop"]
        for r in (subject, therapist, anon):
            await r.close()
    finally:
        await gw.stop()


async def test_a_subject_drives_the_simulated_limb_only_in_their_own_session(
    tmp_path: Path,
) -> None:
    gw = await started(GatewayApp(prod_settings(tmp_path), make_options(interactive=True)))
    url = f"ws://127.0.0.1:{gw.port}/ws"
    limb = {"type": "limb_input", "position_deg": 10.0}
    try:
        mine = Reader(
            await connect(f"{url}?ticket={ticket('s1', 'subject', subject=1, session='sess-mine')}")
        )
        other = Reader(
            await connect(
                f"{url}?ticket={ticket('s2', 'subject', subject=2, session='sess-other')}"
            )
        )
        therapist = Reader(await connect(f"{url}?ticket={ticket('t1', 'therapist')}"))

        async def answer(r: Reader, command: dict[str, Any]) -> dict[str, Any] | None:
            """The error for this command, or None (a ping after it came back first)."""
            mark = await r.send(command)
            await r.send({"type": "ping", "id": mark})
            reply = await r.wait_for(
                lambda m: m["type"] == "error" or (m["type"] == "pong" and m["id"] == mark),
                after=mark,
            )
            return reply if reply["type"] == "error" else None

        # Nothing of theirs is running: the arm is not theirs to move.
        for r in (mine, other):
            err = await answer(r, limb)
            assert err is not None and "your own training session" in err["message"]
        # The session on the rig is mine: I drive, the other subject does not.
        gw.sessions.session = Assignment("sess-mine", {}, {})
        assert await answer(mine, limb) is None
        assert await answer(mine, {"type": "set_driver", "driver": "virtual"}) is None
        for command in (limb, {"type": "set_driver", "driver": "browser"}):
            err = await answer(other, command)
            assert err is not None and err["command"] == command["type"]
        # Staff keep their rights.
        assert await answer(therapist, {"type": "set_driver", "driver": "virtual"}) is None
        for r in (mine, other, therapist):
            await r.close()
    finally:
        gw.sessions.session = None
        await gw.stop()


# ------------------------------------------------------------- re-checks while open
class FakeClock:
    def __init__(self, t: float) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


async def test_an_open_socket_closes_when_its_ticket_expires_unless_renewed(
    tmp_path: Path,
) -> None:
    clock = FakeClock(time.time())
    opts = make_options(
        stream_process=False,
        ticket_clock=clock,
        server=ServerConfig(ticket_check_period_s=0.02, close_timeout_s=1.0),
    )
    gw = await started(GatewayApp(prod_settings(tmp_path), opts))
    url = f"ws://127.0.0.1:{gw.port}/ws"
    try:

        def t(user: str, **kw: Any) -> str:
            return issue_ticket(
                KEY, user, audience=AUD, ttl_s=60, now=clock.t, role="therapist", **kw
            )

        lapsing = Reader(await connect(f"{url}?ticket={t('u1', sid='1')}"))
        renewing = Reader(await connect(f"{url}?ticket={t('u2', sid='2')}"))
        for r in (lapsing, renewing):
            await r.wait_for(lambda m: m["type"] == "hello")
        # Renewals that do not count: another user's ticket, another gateway's.
        for bad, why in (
            (t("u1"), "same user"),
            (issue_ticket(KEY, "u2", audience="ws://elsewhere/ws"), "another gateway"),
        ):
            mark = await renewing.send({"type": "renew", "ticket": bad})
            err = await renewing.wait_for(lambda m: m["type"] == "error", after=mark)
            assert err["command"] == "renew" and why in err["message"]
        clock.t += 30
        await renewing.send({"type": "renew", "ticket": t("u2", sid="2")})
        await until(lambda: any(c.auth.expires_at == int(clock.t) + 60 for c in gw.server.clients))
        clock.t += 40  # the first tickets are 70 s old; the renewed one 40 s
        await until(lambda: lapsing.task.done())
        assert lapsing.closed is not None and lapsing.closed.rcvd is not None
        assert lapsing.closed.rcvd.code == CLOSE_TICKET_EXPIRED
        assert "expired" in lapsing.closed.rcvd.reason
        # The renewed one stays open (one check pass judged both) and still works.
        mark = await renewing.send({"type": "ping", "id": 5})
        await renewing.wait_for(lambda m: m["type"] == "pong", after=mark)
        clock.t += 60  # ...until its own ticket lapses
        await until(lambda: renewing.task.done())
        assert renewing.closed is not None and renewing.closed.rcvd is not None
        assert renewing.closed.rcvd.code == CLOSE_TICKET_EXPIRED
    finally:
        await gw.stop()


@pytest.fixture
def live(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Any, str]]:
    from backend.db.migrate import upgrade
    from tests.live_backend import free_port, seed_rig_and_session, start_backend

    database_url = f"sqlite:///{tmp_path / 'duet.db'}"
    upgrade(database_url)
    token, _session_id = seed_rig_and_session(database_url)
    monkeypatch.setenv("DUET_TICKET_PRIVATE_KEY", one_line(PRIVATE_PEM))
    backend = start_backend(database_url, gateway_ws_url=f"ws://127.0.0.1:{free_port()}/ws")
    try:
        yield backend, token
    finally:
        backend.stop()


async def test_logout_and_deactivation_close_open_sockets_promptly(
    live: tuple[Any, str],
    tmp_path: Path,
) -> None:
    from sqlalchemy import create_engine, text
    from sqlalchemy.orm import Session

    from backend.services.users import create_user

    backend, rig_token = live
    engine = create_engine(backend.database_url)
    with Session(engine) as session, session.begin():
        create_user(session, email="t2@clinic.test", password="a-long-password", role="therapist")
    # Generous: on a loaded machine a sign-in's password hash alone can take seconds.
    async with httpx.AsyncClient(base_url=backend.url, timeout=60.0) as http:

        async def login(email: str) -> tuple[str, str, str]:
            r = await http.post(
                "/api/v1/auth/login", json={"email": email, "password": "a-long-password"}
            )
            token = r.raise_for_status().json()["access_token"]
            http.cookies.clear()  # Bearer only, as a script would (no cookie: no CSRF check)
            headers = {"Authorization": f"Bearer {token}"}
            t = (await http.post("/api/v1/gateway/tickets", headers=headers)).raise_for_status()
            return token, t.json()["ticket"], t.json()["ws_url"]

        token1, ticket1, ws_url = await login("t@clinic.test")
        _token2, ticket2, _ = await login("t2@clinic.test")
        port = int(ws_url.rsplit(":", 1)[1].split("/")[0])
        settings = prod_settings(
            tmp_path,
            gateway_ws_url=ws_url,
            backend_url=backend.url,
            rig_token=rig_token,
            ticket_check_interval_s=0.1,
        )
        gw = await started(GatewayApp(settings, make_options(port=port)))
        try:
            signed_out = Reader(await connect(f"{ws_url}?ticket={ticket1}"))
            deactivated = Reader(await connect(f"{ws_url}?ticket={ticket2}"))
            for r in (signed_out, deactivated):
                await r.wait_for(lambda m: m["type"] == "hello")
            await until(lambda: len(gw.server.open_logins()) == 2)
            # Logging out closes that login's socket within a check interval...
            (
                await http.post(
                    "/api/v1/auth/logout", headers={"Authorization": f"Bearer {token1}"}
                )
            ).raise_for_status()
            await until(lambda: signed_out.task.done())
            assert signed_out.closed is not None and signed_out.closed.rcvd is not None
            assert signed_out.closed.rcvd.code == CLOSE_LOGIN_ENDED
            assert not deactivated.task.done()
            # ...and so does deactivating a user.
            with engine.begin() as conn:
                conn.execute(
                    text("update users set is_active = false where email = :e"),
                    {"e": "t2@clinic.test"},
                )
            await until(lambda: deactivated.task.done())
            assert deactivated.closed is not None and deactivated.closed.rcvd is not None
            assert deactivated.closed.rcvd.code == CLOSE_LOGIN_ENDED
        finally:
            await gw.stop()
            engine.dispose()


def test_rotating_the_key_a_gateway_accepts_old_and_new_until_the_old_is_removed() -> None:
    from gateway.stream.server import AuthPolicy, AuthRefused

    new_private, new_public = generate_keypair()
    old_ticket = issue_ticket(KEY, "u", audience=AUD)
    new_ticket = issue_ticket(load_private_key(new_private), "u", audience=AUD)
    for both in (PUBLIC_PEM + new_public, f"{one_line(PUBLIC_PEM)},{one_line(new_public)}"):
        policy = AuthPolicy(False, both, AUD)
        assert policy.authenticate("10.0.0.9", old_ticket).user_id == "u"
        assert policy.authenticate("10.0.0.9", new_ticket).user_id == "u"
    policy = AuthPolicy(False, new_public, AUD)
    assert policy.authenticate("10.0.0.9", new_ticket).user_id == "u"
    with pytest.raises(AuthRefused, match="signature"):
        policy.authenticate("10.0.0.9", old_ticket)
