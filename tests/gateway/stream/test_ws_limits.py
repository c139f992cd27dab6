"""Websocket limits (issue 14 item 9): connection caps and the per-connection message rate.

The policy (gateway/stream/limits.py) is tested with a hand-moved clock; the
server with real websockets clients on loopback, against the in-process
StreamServer (its clock injected, so nothing here depends on how fast the
machine is) and against a real GatewayApp whose websocket server runs in its
own process, as deployed.
"""

from __future__ import annotations

import json
import re
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel, ValidationError
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from contracts.ws import ClientMessage, HelloMessage, PongMessage, StateMessage
from gateway.app import GatewayApp
from gateway.loop.ring import TickRing
from gateway.stream.limits import (
    CLOSE_RATE_LIMITED,
    ConnectionRefused,
    ConnectionRegistry,
    MessageLimiter,
    StreamLimits,
    TokenBucket,
    address_key,
)
from gateway.stream.server import (
    AuthPolicy,
    ClientInfo,
    ServerConfig,
    StreamServer,
)
from tests.gateway.stream.test_ws_server import (
    Reader,
    make_options,
    make_settings,
    started,
    until,
)

ROOT = Path(__file__).resolve().parents[3]


class FakeClock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


# ================================================================== the policy
def test_token_bucket_gives_its_burst_then_its_rate() -> None:
    clock = FakeClock()
    bucket = TokenBucket(rate_per_s=20.0, capacity=50, clock=clock)
    assert sum(bucket.take() for _ in range(80)) == 50
    clock.t += 0.5  # 10 tokens
    assert sum(bucket.take() for _ in range(80)) == 10
    clock.t += 3600  # refills to the burst, never beyond
    assert sum(bucket.take() for _ in range(80)) == 50
    clock.t -= 100  # a clock stepping back refills nothing
    assert not bucket.take()
    with pytest.raises(ValueError):
        TokenBucket(0.0, 10, clock)


def test_limiter_drops_tells_once_a_second_and_closes_when_it_persists() -> None:
    clock = FakeClock()
    lim = MessageLimiter(
        StreamLimits(
            message_rate_per_s=10.0, message_burst=5, overflow_close=30, overflow_window_s=10.0
        ),
        clock,
    )
    assert [lim.check() for _ in range(5)] == ["ok"] * 5
    verdicts = [lim.check() for _ in range(10)]
    assert verdicts == ["drop_and_tell"] + ["drop"] * 9  # one error, not ten
    clock.t += 1.0  # back to the burst (not 10: capped), and a second since the error
    assert [lim.check() for _ in range(5)] == ["ok"] * 5
    assert lim.check() == "drop_and_tell"
    assert [lim.check() for _ in range(18)] == ["drop"] * 18
    assert lim.check() == "close"  # the 30th over the limit within 10 s
    assert lim.dropped == 30 and lim.over_limit == 30


def test_limiter_window_forgets_old_overflow() -> None:
    clock = FakeClock()
    lim = MessageLimiter(
        StreamLimits(
            message_rate_per_s=1.0, message_burst=1, overflow_close=3, overflow_window_s=10.0
        ),
        clock,
    )
    assert lim.check() == "ok"
    assert lim.check() == "drop_and_tell"
    assert lim.check() == "drop"
    clock.t += 11.0  # the window is over; one token back
    assert lim.check() == "ok"
    assert lim.check() == "drop_and_tell"
    assert lim.check() == "drop"
    assert lim.check() == "close"


def test_estop_is_never_dropped_but_counts() -> None:
    clock = FakeClock()
    lim = MessageLimiter(
        StreamLimits(message_rate_per_s=1.0, message_burst=2, overflow_close=5), clock
    )
    assert [lim.check() for _ in range(2)] == ["ok", "ok"]
    assert lim.check() == "drop_and_tell"
    assert [lim.check("estop") for _ in range(10)] == ["ok"] * 10
    assert lim.persisted and lim.over_limit == 11 and lim.dropped == 1


def test_control_commands_have_a_budget_of_their_own() -> None:
    clock = FakeClock()
    lim = MessageLimiter(StreamLimits(control_rate_per_s=2.0, control_burst=3), clock)
    assert [lim.check("set_mode") for _ in range(4)] == ["ok"] * 3 + ["drop_and_tell"]
    assert lim.check("reset") == "drop"  # the same budget
    assert all(lim.check("limb_input") == "ok" for _ in range(100))  # not this one
    clock.t += 0.5
    assert lim.check("start_protocol") == "ok"
    assert lim.check("estop") == "ok"


def test_no_rate_limit_when_the_rate_is_zero() -> None:
    lim = MessageLimiter(StreamLimits(message_rate_per_s=0.0, control_rate_per_s=0.0), FakeClock())
    assert all(lim.check() == "ok" for _ in range(100_000))
    assert all(lim.check("set_mode") == "ok" for _ in range(1000))


def test_limits_refuse_nonsense() -> None:
    for bad in (
        {"max_connections": -1},
        {"message_rate_per_s": float("nan")},
        {"message_burst": 0},
        {"overflow_window_s": -1.0},
        {"control_burst": 0},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            StreamLimits(**bad)  # type: ignore[arg-type]


def test_registry_caps_per_address_and_in_total_and_gives_slots_back() -> None:
    reg = ConnectionRegistry(StreamLimits(max_connections=5, max_connections_per_address=3))
    keys = [reg.admit(("a", i), "10.0.0.1") for i in range(3)]
    with pytest.raises(ConnectionRefused) as exc:
        reg.admit(("a", 3), "10.0.0.1")
    assert exc.value.status == 429 and "10.0.0.1" in exc.value.reason
    # IPv4-mapped IPv6 is the same address.
    with pytest.raises(ConnectionRefused):
        reg.admit(("a", 4), "::ffff:10.0.0.1")
    reg.admit(("b", 0), "10.0.0.2")
    reg.admit(("b", 1), "10.0.0.2")
    with pytest.raises(ConnectionRefused) as exc:
        reg.admit(("c", 0), "10.0.0.3")
    assert exc.value.status == 503 and len(reg) == 5
    reg.release(("a", 0), keys[0])
    reg.release(("a", 0), keys[0])  # idempotent
    assert len(reg) == 4 and reg.count("10.0.0.1") == 2
    reg.admit(("c", 0), "10.0.0.3")
    assert reg.refused_total == 1 and reg.refused_per_address == 2


def test_registry_reclaims_slots_of_connections_that_closed_unreleased() -> None:
    closed: set[object] = set()
    reg = ConnectionRegistry(
        StreamLimits(max_connections=2, max_connections_per_address=0),
        is_closed=lambda c: c in closed,
    )
    reg.admit("x", "10.0.0.1")
    reg.admit("y", "10.0.0.1")
    closed.add("x")  # e.g. its handshake failed after it was admitted
    reg.admit("z", "10.0.0.1")
    assert len(reg) == 2


def test_registry_refuses_a_banned_address_for_a_while_only_with_a_per_address_cap() -> None:
    clock = FakeClock()
    reg = ConnectionRegistry(StreamLimits(overflow_ban_s=10.0), clock=clock)
    key = reg.admit("x", "10.0.0.1")
    reg.release("x", key)
    reg.ban(key)
    with pytest.raises(ConnectionRefused) as exc:
        reg.admit("y", "10.0.0.1")
    assert exc.value.status == 429 and "retry in 10 s" in exc.value.reason
    reg.admit("z", "10.0.0.2")  # other addresses are not affected
    clock.t += 10.0
    reg.admit("y", "10.0.0.1")
    # Behind a proxy (no per-address cap) everyone shares one address: no bans.
    shared = ConnectionRegistry(StreamLimits(max_connections_per_address=0), clock=clock)
    shared.ban(shared.admit("a", "10.0.0.9"))
    shared.admit("b", "10.0.0.9")


def test_address_key() -> None:
    assert address_key("::ffff:127.0.0.1") == "127.0.0.1"
    assert address_key("fe80::1%eth0") == "fe80::1"
    assert address_key(None) == "?"


def test_settings_give_the_limits_and_name_a_bad_field(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert make_settings(tmp_path).stream_limits == StreamLimits()
    monkeypatch.setenv("DUET_GATEWAY_WS_MAX_CONNECTIONS", "16")
    monkeypatch.setenv("DUET_GATEWAY_WS_MAX_PER_ADDRESS", "16")
    monkeypatch.setenv("DUET_GATEWAY_WS_MESSAGE_RATE", "60")
    monkeypatch.setenv("DUET_GATEWAY_WS_MESSAGE_BURST", "120")
    monkeypatch.setenv("DUET_GATEWAY_WS_CONTROL_RATE", "1")
    monkeypatch.setenv("DUET_GATEWAY_WS_CONTROL_BURST", "4")
    got = make_settings(tmp_path).stream_limits
    assert (
        got.max_connections,
        got.max_connections_per_address,
        got.message_rate_per_s,
        got.message_burst,
    ) == (16, 16, 60.0, 120)
    assert (got.control_rate_per_s, got.control_burst) == (1.0, 4)
    monkeypatch.setenv("DUET_GATEWAY_WS_MESSAGE_RATE", "-1")
    with pytest.raises(ValidationError, match="gateway_ws_message_rate"):
        make_settings(tmp_path)


def test_limits_survive_the_trip_to_the_websocket_process() -> None:
    cfg = ServerConfig(limits=StreamLimits(max_connections=3, message_burst=7))
    assert ServerConfig.from_wire(json.loads(json.dumps(cfg.to_wire()))) == cfg


def test_the_real_ui_never_trips_the_limit() -> None:
    """The simulator view's limb_input rate (frontend/src/live/input.ts) is well inside."""
    source = (ROOT / "frontend/src/live/input.ts").read_text()
    ui_hz = float(re.search(r"rateHz: (\d+)", source).group(1))  # type: ignore[union-attr]
    limits = StreamLimits()
    assert ui_hz * 1.5 <= limits.message_rate_per_s
    clock = FakeClock()
    lim = MessageLimiter(limits, clock)
    for _ in range(int(ui_hz) * 600):  # ten minutes of held keys, plus an e-stop a second
        clock.t += 1.0 / ui_hz
        assert lim.check() == "ok"
        if int(clock.t * ui_hz) % int(ui_hz) == 0:
            assert lim.check("estop") == "ok"
    assert lim.over_limit == 0


def test_close_codes_and_refusals_are_documented() -> None:
    doc = (ROOT / "docs/websocket-protocol.md").read_text()
    table = re.split(r"### [\d.]+ Close codes", doc, maxsplit=1)[1].split("\n## ", 1)[0]
    assert f"| {CLOSE_RATE_LIMITED} |" in table
    assert "HTTP 503 / 429" in table
    for name in (
        "DUET_GATEWAY_WS_MAX_CONNECTIONS",
        "DUET_GATEWAY_WS_MAX_PER_ADDRESS",
        "DUET_GATEWAY_WS_MESSAGE_RATE",
        "DUET_GATEWAY_WS_MESSAGE_BURST",
        "DUET_GATEWAY_WS_CONTROL_RATE",
        "DUET_GATEWAY_WS_CONTROL_BURST",
    ):
        assert name in doc


# =========================================================== in-process server
class Harness:
    """A StreamServer on loopback with a frozen clock, counting what reaches 'the engine'."""

    def __init__(self, limits: StreamLimits) -> None:
        self.clock = FakeClock()
        self.commands: list[ClientMessage] = []
        self.server = StreamServer(
            TickRing(1024),
            0.001,
            hello=lambda mode: HelloMessage(rig="sim", gateway_version="test", auth=mode),
            state=lambda: StateMessage(t=0.0, rig_state="active"),
            on_command=self._on_command,
            auth=AuthPolicy(development=True),
            config=ServerConfig(limits=limits, close_timeout_s=1.0),
            clock=self.clock,
        )

    async def _on_command(self, client: ClientInfo, msg: ClientMessage) -> BaseModel | None:
        self.commands.append(msg)
        if msg.type == "ping":
            return PongMessage(id=msg.id, t=msg.t, server_t=0.0)
        return None

    def of(self, kind: str) -> list[ClientMessage]:
        return [m for m in self.commands if m.type == kind]

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.server.port}/ws"


async def harness(limits: StreamLimits) -> Harness:
    h = Harness(limits)
    await h.server.start("127.0.0.1", 0)
    return h


@pytest.fixture
async def limited() -> AsyncIterator[Harness]:
    h = await harness(StreamLimits(message_rate_per_s=20.0, message_burst=50, overflow_close=200))
    try:
        yield h
    finally:
        await h.server.close()


async def test_a_flood_is_throttled_to_the_burst_and_estop_still_gets_through(
    limited: Harness,
) -> None:
    r = Reader(await connect(limited.url))
    await r.wait_for(lambda m: m["type"] == "state")
    for i in range(150):  # 100 over the burst of 50 (the clock does not move)
        await r.send({"type": "ping", "id": i})
    await r.send({"type": "estop", "source": "keyboard"})
    await until(lambda: bool(limited.of("estop")))
    assert len(limited.of("ping")) == 50  # the burst, not one more
    assert [m.type for m in limited.commands[-1:]] == ["estop"]
    assert limited.server.messages_dropped == 100
    # The rate comes back with the clock; the connection stayed open.
    limited.clock.t += 1.0
    mark = await r.send({"type": "ping", "id": "after"})
    await r.wait_for(lambda m: m["type"] == "pong" and m["id"] == "after", after=mark)
    # Everything sent before that pong has arrived by now (one ordered stream).
    errors = r.of("error")
    assert len(errors) == 1 and errors[0]["command"] == "ping"
    assert "too many messages" in errors[0]["message"]
    assert "20 messages a second" in errors[0]["message"]
    assert len(r.of("pong")) == 51
    assert r.closed is None
    await r.close()


async def test_a_flood_that_persists_is_closed_with_4429_others_unaffected(
    limited: Harness,
) -> None:
    calm = Reader(await connect(limited.url))
    flood = Reader(await connect(limited.url))
    await flood.wait_for(lambda m: m["type"] == "state")
    for i in range(50 + 200 + 20):  # the burst, then 200 over the limit: closed
        try:
            await flood.send({"type": "limb_input", "velocity_dps": float(i % 7)})
        except Exception:
            break
    await until(lambda: flood.task.done())
    assert flood.closed is not None and flood.closed.rcvd is not None
    assert flood.closed.rcvd.code == CLOSE_RATE_LIMITED == 4429
    assert flood.closed.rcvd.reason == "too many messages"
    # The 50 of the burst, coalesced (at most one per 18 ms reaches the engine).
    assert 1 <= len(limited.of("limb_input")) <= 50
    assert limited.server.disconnected_rate == 1
    mark = await calm.send({"type": "ping", "id": 1})
    await calm.wait_for(lambda m: m["type"] == "pong", after=mark)
    # Reconnecting buys no fresh burst: the address is refused for a while.
    with pytest.raises(InvalidStatus) as exc:
        await connect(limited.url)
    assert exc.value.response.status_code == 429
    assert b"too many messages" in exc.value.response.body
    limited.clock.t += StreamLimits().overflow_ban_s + 0.1
    again = Reader(await connect(limited.url))
    await again.wait_for(lambda m: m["type"] == "hello")
    await again.close()
    await calm.close()


async def test_a_set_mode_flood_is_held_to_the_control_budget(limited: Harness) -> None:
    r = Reader(await connect(limited.url))
    await r.wait_for(lambda m: m["type"] == "state")
    set_mode = {
        "type": "set_mode",
        "mode": "active-assisted",
        "direction": "left-to-right",
        "pattern": "bimanual",
    }
    for _ in range(40):
        await r.send(set_mode)
    mark = await r.send({"type": "ping", "id": "still"})  # the stream budget is untouched
    await r.wait_for(lambda m: m["type"] == "pong" and m["id"] == "still", after=mark)
    assert len(limited.of("set_mode")) == StreamLimits().control_burst == 10
    (error,) = r.of("error")
    assert error["command"] == "set_mode" and "2 " in error["message"]
    await r.close()


@pytest.fixture
async def coalescing() -> AsyncIterator[Harness]:
    # A spacing no loaded machine can miss, so the tests do not depend on speed.
    h = await harness(StreamLimits(limb_input_spacing_s=1.5))
    try:
        yield h
    finally:
        await h.server.close()


async def test_limb_input_is_coalesced_to_the_newest_and_stays_in_order(
    coalescing: Harness,
) -> None:
    limited = coalescing
    r = Reader(await connect(limited.url))
    await r.wait_for(lambda m: m["type"] == "state")
    for deg in range(1, 31):  # back to back: far faster than the browser's 50 Hz
        await r.send({"type": "limb_input", "position_deg": float(deg)})
    await r.send({"type": "set_driver", "driver": "virtual"})
    await until(lambda: bool(limited.of("set_driver")))
    limbs = limited.of("limb_input")
    assert 1 <= len(limbs) < 30 and limited.server.limb_inputs_coalesced >= 1
    # Nothing newer is lost, and what came after it is carried out after it.
    assert limbs[-1].position_deg == 30.0  # type: ignore[union-attr]
    assert [m.type for m in limited.commands[-2:]] == ["limb_input", "set_driver"]
    await r.close()


async def test_an_estop_overtakes_a_held_limb_input(coalescing: Harness) -> None:
    limited = coalescing
    r = Reader(await connect(limited.url))
    await r.wait_for(lambda m: m["type"] == "state")
    await r.send({"type": "limb_input", "velocity_dps": 1.0})
    await r.send({"type": "limb_input", "velocity_dps": 2.0})  # held (the spacing)
    await r.send({"type": "estop"})
    await until(lambda: len(limited.of("limb_input")) == 2)
    kinds = [m.type for m in limited.commands]
    assert kinds.index("estop") < len(kinds) - 1  # the held one came after the e-stop
    await r.close()


async def test_an_estop_flood_is_carried_out_then_closed(limited: Harness) -> None:
    r = Reader(await connect(limited.url))
    await r.wait_for(lambda m: m["type"] == "state")
    for _ in range(50 + 200):
        await r.send({"type": "estop"})
    await until(lambda: r.task.done())
    assert r.closed is not None and r.closed.rcvd is not None
    assert r.closed.rcvd.code == CLOSE_RATE_LIMITED
    assert len(limited.of("estop")) == 250  # every one reached the engine
    assert not r.of("error")


async def _expect_refused(url: str, status: int, **kw: Any) -> None:
    with pytest.raises(InvalidStatus) as exc:
        await connect(url, **kw)
    assert exc.value.response.status_code == status
    assert exc.value.response.headers.get("Retry-After") == "5"


async def test_total_cap_refuses_with_503_and_spares_the_open_ones() -> None:
    h = await harness(StreamLimits(max_connections=6, max_connections_per_address=4))
    try:
        # Linux routes all of 127/8 to loopback: three "machines".
        a = [Reader(await connect(h.url, local_addr=("127.0.0.2", 0))) for _ in range(4)]
        await _expect_refused(h.url, 429, local_addr=("127.0.0.2", 0))
        b = [Reader(await connect(h.url, local_addr=("127.0.0.3", 0))) for _ in range(2)]
        await _expect_refused(h.url, 503, local_addr=("127.0.0.4", 0))
        assert len(h.server.clients) == 6 and h.server.refused_connections == 2
        for i, r in enumerate(a + b):
            mark = await r.send({"type": "ping", "id": i})
            await r.wait_for(lambda m, i=i: m["type"] == "pong" and m["id"] == i, after=mark)
        await b[0].close()
        await until(lambda: len(h.server.clients) == 5)
        c = Reader(await connect(h.url, local_addr=("127.0.0.4", 0)))
        await c.wait_for(lambda m: m["type"] == "hello")
        for r in [*a, b[1], c]:
            await r.close()
    finally:
        await h.server.close()


async def test_refused_origins_take_a_slot_too() -> None:
    h = await harness(StreamLimits(max_connections=0, max_connections_per_address=2))
    h.server.config = ServerConfig(
        limits=h.server.config.limits, close_timeout_s=1.0, origins=("http://good.example",)
    )
    try:
        ok = [Reader(await connect(h.url, origin="http://good.example")) for _ in range(2)]  # type: ignore[arg-type]
        await _expect_refused(h.url, 429, origin="http://evil.example")
        for r in ok:
            await r.close()
    finally:
        await h.server.close()


# ====================================================== the real gateway app
async def test_ninth_connection_from_one_address_is_refused_while_eight_stay_open(
    tmp_path: Path,
) -> None:
    """Default limits, websocket server in its own process (as deployed)."""
    gw = await started(GatewayApp(make_settings(tmp_path), make_options()))
    url = f"ws://127.0.0.1:{gw.port}/ws"
    try:
        readers = [Reader(await connect(url)) for _ in range(8)]
        await _expect_refused(url, 429)
        for i, r in enumerate(readers):
            mark = await r.send({"type": "ping", "id": i})
            await r.wait_for(lambda m, i=i: m["type"] == "pong" and m["id"] == i, after=mark)
            assert r.closed is None
        await until(lambda: gw.server.refused_connections == 1)
        await readers[0].close()
        ninth = Reader(await connect(url))  # a slot is free again
        await ninth.wait_for(lambda m: m["type"] == "hello")
        for r in [*readers[1:], ninth]:
            await r.close()
    finally:
        await gw.stop()


async def test_ping_is_answered_by_the_websocket_process_on_the_engine_clock(
    tmp_path: Path,
) -> None:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options()))
    reached: list[str] = []
    inner = gw.server._on_command

    async def counting(client: ClientInfo, msg: ClientMessage) -> BaseModel | None:
        reached.append(msg.type)
        return await inner(client, msg)

    gw.server._on_command = counting  # type: ignore[assignment]
    try:
        r = Reader(await connect(f"ws://127.0.0.1:{gw.port}/ws"))
        await r.wait_for(lambda m: m["type"] == "state")
        before = gw.engine.ticks * gw.engine.dt_s
        mark = await r.send({"type": "ping", "id": 7, "t": 1.5})
        pong = await r.wait_for(lambda m: m["type"] == "pong", after=mark)
        after = gw.engine.ticks * gw.engine.dt_s
        assert pong["id"] == 7 and pong["t"] == 1.5
        assert before - 0.01 <= pong["server_t"] <= after + 0.01
        mark = await r.send({"type": "estop"})  # commands still reach the gateway
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "estop", after=mark)
        assert reached == ["estop"]
        await r.close()
    finally:
        await gw.stop()


async def test_flood_reaching_the_engine_is_bounded_and_estop_gets_through(
    tmp_path: Path,
) -> None:
    """Through the websocket process: a rate so low that no token comes back in a test."""
    limits = StreamLimits(message_rate_per_s=0.001, message_burst=10, overflow_close=10_000)
    gw = await started(
        GatewayApp(
            make_settings(tmp_path),
            make_options(
                server=ServerConfig(stall_timeout_s=1.0, close_timeout_s=1.0, limits=limits)
            ),
        )
    )
    try:
        r = Reader(await connect(f"ws://127.0.0.1:{gw.port}/ws"))
        await r.wait_for(lambda m: m["type"] == "state")
        for i in range(500):
            await r.send({"type": "ping", "id": i})
        await r.send({"type": "estop"})
        await r.wait_for(lambda m: m["type"] == "event" and m["event"] == "estop")
        await r.wait_for(lambda m: m["type"] == "fault" and m["code"] == "estop")
        assert gw.engine.fault is not None
        assert len(r.of("pong")) == 10  # the burst reached the gateway; 490 did not
        assert 1 <= len(r.of("error")) <= 3  # at most one a second
        await until(lambda: gw.server.messages_dropped == 490)
        assert r.closed is None
        await r.close()
    finally:
        await gw.stop()
