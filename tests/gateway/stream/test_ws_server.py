"""The websocket server on loopback against a real GatewayApp (simulator, self-clocked).

Real sockets on a random free port. No wall-clock assertions: every wait is
"until this happens, or fail after a generous deadline", and the checks are
on message contents, counters and queue sizes.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import pytest
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from contracts.ws import MAX_CLIENT_MESSAGE_BYTES, parse_server_message
from gateway.app import AppOptions, GatewayApp
from gateway.engine import DriveMode, SetDriveMode
from gateway.loop.ring import FLAG_RELAY
from gateway.loop.scheduler import LoopMode
from gateway.settings import GatewaySettings
from gateway.stream.server import ServerConfig
from tests.support.waiting import eventually_async

DEADLINE_S = 20.0


def make_settings(tmp_path: Path, **kw: Any) -> GatewaySettings:
    base: dict[str, Any] = {
        "env": "development",
        "backend_url": None,
        "rig_token": None,
        "gateway_outbox": tmp_path / "outbox",
    }
    base.update(kw)
    return GatewaySettings(_env_file=None, **base)  # type: ignore[call-arg]


def make_options(**kw: Any) -> AppOptions:
    server = kw.pop("server", ServerConfig(stall_timeout_s=1.0, close_timeout_s=1.0))
    base: dict[str, Any] = {
        "port": 0,
        "loop_mode": LoopMode.SELF_CLOCKED,
        "realtime": False,
        "countdown_s": 0.2,
        "server": server,
        "housekeeping_period_s": 0.2,
    }
    base.update(kw)
    return AppOptions(**base)


async def started(app: GatewayApp) -> GatewayApp:
    await app.start()
    return app


@pytest.fixture
async def app(tmp_path: Path) -> AsyncIterator[GatewayApp]:
    gw = await started(GatewayApp(make_settings(tmp_path), make_options()))
    try:
        yield gw
    finally:
        await gw.stop()


class Reader:
    """A client that reads everything in the background and keeps it."""

    def __init__(self, ws: ClientConnection) -> None:
        self.ws = ws
        self.messages: list[dict[str, Any]] = []
        self.closed: ConnectionClosed | None = None
        self.task = asyncio.create_task(self._run())

    async def _run(self) -> None:
        try:
            async for raw in self.ws:
                self.messages.append(json.loads(raw))
        except ConnectionClosed as exc:
            self.closed = exc

    def of(self, kind: str) -> list[dict[str, Any]]:
        return [m for m in self.messages if m["type"] == kind]

    async def wait_for(
        self, pred: Callable[[dict[str, Any]], bool], *, after: int = 0
    ) -> dict[str, Any]:
        def found() -> dict[str, Any] | None:
            for m in self.messages[after:]:
                if pred(m):
                    return m
            if self.task.done():
                raise AssertionError(f"connection closed: {self.closed}")
            return None

        return await eventually_async(found, "a matching message", timeout_s=DEADLINE_S)

    async def send(self, payload: Any) -> int:
        """Send (a dict as JSON); returns the message index to search after."""
        mark = len(self.messages)
        await self.ws.send(payload if isinstance(payload, str | bytes) else json.dumps(payload))
        return mark

    async def close(self) -> None:
        await self.ws.close()
        await self.task


async def open_reader(app: GatewayApp, **kw: Any) -> Reader:
    ws = await connect(f"ws://127.0.0.1:{app.port}/ws", **kw)
    return Reader(ws)


async def until(cond: Callable[[], bool]) -> None:
    async with asyncio.timeout(DEADLINE_S):
        while not cond():
            await asyncio.sleep(0.01)


# --------------------------------------------------------------------- streaming
async def test_hello_state_then_every_tick_in_order(app: GatewayApp) -> None:
    r = await open_reader(app)
    await until(lambda: len(r.of("samples")) >= 25)
    first, second = r.messages[0], r.messages[1]
    assert first["type"] == "hello" and first["schema_version"] == 1
    assert first["auth"] == "none" and first["rig"] == "sim" and first["batch_hz"] >= 50
    assert second["type"] == "state" and second["rig_state"] == "active"
    batches = r.of("samples")
    for b in batches[:3]:
        parse_server_message(json.dumps(b))  # schema-valid
    t = [x for b in batches for x in b["t"]]
    ticks = [round(x * 1000) for x in t]
    # Every tick once, in order, across batch boundaries: no gaps, no repeats.
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))
    seqs = [b["seq"] for b in batches]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert all(b["dropped"] == 0 for b in batches)
    # Angles are degrees at the edge: the simulator rests at a few degrees,
    # never at a radian-sized number times 57.
    assert all(abs(v) < 360 for b in batches for v in b["theta_1"])
    await r.close()


async def test_state_is_repeated_and_reflects_set_mode(app: GatewayApp) -> None:
    r = await open_reader(app)
    mark = await r.send(
        {
            "type": "set_mode",
            "mode": "active-resisted",
            "direction": "right-to-left",
            "pattern": "unilateral",
        }
    )
    ev = await r.wait_for(lambda m: m["type"] == "event", after=mark)
    assert ev["event"] == "mode_changed"
    st = await r.wait_for(lambda m: m["type"] == "state" and m["mode"] is not None, after=mark)
    assert (st["mode"], st["direction"], st["pattern"]) == (
        "active-resisted",
        "right-to-left",
        "unilateral",
    )
    # State keeps coming with nothing changing (at least once a second).
    n = len(r.of("state"))
    await until(lambda: len(r.of("state")) >= n + 2)
    st = r.of("state")[-1]
    assert st["loop"]["ticks"] > 0 and st["outbox"]["count"] == 0
    await r.close()


async def test_ping_pong(app: GatewayApp) -> None:
    r = await open_reader(app)
    mark = await r.send({"type": "ping", "id": 7, "t": 12.5})
    pong = await r.wait_for(lambda m: m["type"] == "pong", after=mark)
    assert pong["id"] == 7 and pong["t"] == 12.5 and pong["server_t"] >= 0
    await r.close()


# ------------------------------------------------------------------------ safety
async def test_estop_reaches_every_client_and_opens_the_relay(app: GatewayApp) -> None:
    a, b = await open_reader(app), await open_reader(app)
    app.engine.submit(SetDriveMode(DriveMode.COUPLED))

    def relay_closed() -> bool:
        latest = app.engine.ring.latest()
        return latest is not None and bool(latest.flags & FLAG_RELAY)

    await until(relay_closed)
    await a.send({"type": "estop"})
    fa = await a.wait_for(lambda m: m["type"] == "fault")
    fb = await b.wait_for(lambda m: m["type"] == "fault")
    assert fa == fb and fa["code"] == "estop" and fa["reason"]
    assert app.engine.fault is not None
    await until(lambda: not relay_closed())  # both handles free
    st = await b.wait_for(lambda m: m["type"] == "state" and m["fault"] is not None)
    assert st["fault"]["code"] == "estop"

    # Reset needs confirm: true (schema), then the supervisor decides.
    mark = await a.send({"type": "reset"})
    err = await a.wait_for(lambda m: m["type"] == "error", after=mark)
    assert err["field"] == "confirm" and err["command"] == "reset"
    app.engine.submit(SetDriveMode(DriveMode.FREE))
    mark = await a.send({"type": "reset", "confirm": True})
    ev = await b.wait_for(lambda m: m["type"] == "event" and m["event"] == "reset", after=0)
    if ev["message"] == "accepted":
        await until(lambda: app.engine.fault is None)
        await b.wait_for(
            lambda m: m["type"] == "state" and m["fault"] is None, after=b.messages.index(ev)
        )
    else:
        assert ev["message"].startswith("refused")
    await a.close()
    await b.close()


# --------------------------------------------------------------------- bad input
async def test_bad_messages_get_errors_naming_the_field_and_connection_survives(
    app: GatewayApp,
) -> None:
    r = await open_reader(app)
    cases: list[tuple[Any, str | None]] = [
        ("{not json", None),
        ({"type": "frobnicate"}, "type"),
        ({"no_type": 1}, "type"),
        ({"type": "limb_input", "position_deg": "10"}, "position_deg"),
        ({"type": "estop", "extra": True}, "extra"),
        ({"type": "start_protocol", "protocol": "no-such-template"}, "protocol"),
        ({"type": "start_protocol", "spec": {"name": "x", "phases": "many"}}, "spec"),
        ("x" * (MAX_CLIENT_MESSAGE_BYTES + 100), None),
    ]
    for payload, field in cases:
        mark = await r.send(payload)
        err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
        assert err["field"] == field, (payload if len(str(payload)) < 200 else "oversize", err)
    oversize = [m for m in r.of("error") if "larger" in m["message"]]
    assert oversize
    spec_err = next(m for m in r.of("error") if m["field"] == "spec")
    assert "phases" in spec_err["message"]  # names the field inside the spec
    # The driver switch names its field too.
    mark = await r.send({"type": "set_driver", "driver": "robot"})
    err = await r.wait_for(lambda m: m["type"] == "error", after=mark)
    assert err["field"] == "driver"
    # Still connected and still streaming.
    mark = await r.send({"type": "ping", "id": "still-here"})
    await r.wait_for(lambda m: m["type"] == "pong", after=mark)
    n = len(r.of("samples"))
    await until(lambda: len(r.of("samples")) > n + 2)
    await r.close()


async def test_repeated_abuse_closes_with_1008_and_others_are_unaffected(
    app: GatewayApp,
) -> None:
    good, bad = await open_reader(app), await open_reader(app)
    for _ in range(12):
        try:
            await bad.ws.send("{garbage")
        except ConnectionClosed:
            break
    await bad.task
    assert bad.closed is not None and bad.closed.rcvd is not None
    assert bad.closed.rcvd.code == 1008
    await until(lambda: app.server.disconnected_abuse == 1)  # reported by the ws process
    n = len(good.of("samples"))
    await until(lambda: len(good.of("samples")) > n + 3)
    assert good.task.done() is False
    await good.close()


async def test_disallowed_origin_is_told_which_origin_then_closed_with_4403(
    app: GatewayApp,
) -> None:
    # A browser cannot read a 403's body, so the refusal is a frame and a close code it can.
    bad = await open_reader(app, origin="http://127.0.0.1:9500")  # type: ignore[arg-type]
    await asyncio.wait_for(bad.task, DEADLINE_S)
    assert [m["type"] for m in bad.messages] == ["error"]  # no hello, no state, no samples
    assert bad.messages[0]["field"] == "origin"
    assert "http://127.0.0.1:9500" in bad.messages[0]["message"]
    assert bad.ws.close_code == 4403
    assert bad.ws.close_reason == "origin not allowed: http://127.0.0.1:9500"
    # Commands from such a page are never acted on (it is closed before reading any).
    assert app.server.connections == 0
    # Several Origin headers (no browser sends them): a plain 403.
    with pytest.raises(InvalidStatus) as exc:
        await connect(
            f"ws://127.0.0.1:{app.port}/ws",
            additional_headers=[
                ("Origin", "http://localhost:5173"),
                ("Origin", "http://x.example"),
            ],
        )
    assert exc.value.response.status_code == 403
    ok = await open_reader(app, origin="http://localhost:5173")
    await ok.wait_for(lambda m: m["type"] == "hello")
    await ok.close()
    with pytest.raises(InvalidStatus) as exc:
        await connect(f"ws://127.0.0.1:{app.port}/other")
    assert exc.value.response.status_code == 404


# ------------------------------------------------------------------ back-pressure
def _raw_stalled_client(port: int) -> socket.socket:
    """Complete the websocket handshake on a raw socket, then never read again."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # fill up quickly
    sock.connect(("127.0.0.1", port))
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        (
            "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)  # byte by byte: read nothing beyond the response
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


async def test_stalled_client_is_bounded_and_cut_off_without_hurting_others(
    tmp_path: Path,
) -> None:
    cfg = ServerConfig(
        stall_timeout_s=1.0, close_timeout_s=0.5, socket_sndbuf=4096, write_limit=4096
    )
    gw = await started(GatewayApp(make_settings(tmp_path), make_options(server=cfg)))
    try:
        good = await open_reader(gw)
        stalled = await asyncio.to_thread(_raw_stalled_client, gw.port)
        await until(lambda: len(gw.server.clients) == 2)
        session = next(
            c for c in gw.server.clients if c.peer.endswith(str(stalled.getsockname()[1]))
        )
        # It loses batches (counted) or is cut off; its queue never exceeds the bound.
        await until(lambda: gw.server.disconnected_slow >= 1)
        await until(lambda: not session.connected)  # its last counters are in
        assert session.dropped_batches > 0
        assert session.max_queue_seen <= cfg.queue_max
        assert session.close_code == 1008
        await until(lambda: len(gw.server.clients) == 1)
        # The reader kept getting every tick throughout.
        n = len(good.of("samples"))
        await until(lambda: len(good.of("samples")) > n + 5)
        batches = good.of("samples")
        ticks = [round(x * 1000) for b in batches for x in b["t"]]
        assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))
        assert all(b["dropped"] == 0 for b in batches)
        stalled.close()
        await good.close()
    finally:
        await gw.stop()


async def test_slow_client_gets_dropped_count_in_next_batch(tmp_path: Path) -> None:
    """Drop accounting without timing: fill one client's queue by hand."""
    # In-process server: this test reaches into its queues.
    gw = await started(
        GatewayApp(
            make_settings(tmp_path),
            make_options(
                server=ServerConfig(queue_max=4, stall_timeout_s=60.0), stream_process=False
            ),
        )
    )
    try:
        r = await open_reader(gw)
        await r.wait_for(lambda m: m["type"] == "samples")
        session = next(iter(gw.server.clients))
        payloads = []
        for k in range(10):
            from gateway.stream.messages import encode_samples

            text = encode_samples(
                10_000 + k, [k * 0.001], [0.0], [0.0], None, None, None, [0.0], [0.0], [0.0]
            )
            payloads.append((text.encode(), 1, 0))
        # Synchronously (no await between): the writer cannot drain in between.
        for item in payloads:
            gw.server._enqueue(session, item)
        assert len(session.queue) <= 4 and session.dropped_batches >= 6
        got = await r.wait_for(lambda m: m["type"] == "samples" and m["seq"] >= 10_000)
        assert got["dropped"] >= 6  # the first batch after the loss says how many
        later = [m for m in r.of("samples") if m["seq"] > got["seq"] and m["seq"] >= 10_000]
        assert all(m["dropped"] == 0 for m in later)
        await r.close()
    finally:
        await gw.stop()


async def test_estop_while_20_clients_stream_every_client_sees_it_and_nothing_unsafe_follows(
    app: GatewayApp,
) -> None:
    from gateway.loop.ring import FLAG_BRIDGE

    # From three loopback addresses: at most 8 connections per address (limits.py).
    readers = [await open_reader(app, local_addr=(f"127.0.0.{2 + i // 8}", 0)) for i in range(20)]
    app.engine.submit(SetDriveMode(DriveMode.ASSISTED))
    await until(
        lambda: (lambda r: r is not None and bool(r.flags & FLAG_RELAY))(app.engine.ring.latest())
    )
    for r in readers:
        await r.wait_for(lambda m: m["type"] == "samples")
    cursor = app.engine.ring.count
    await readers[7].send({"type": "estop", "source": "keyboard"})
    faults = [await r.wait_for(lambda m: m["type"] == "fault") for r in readers]
    assert all(f["code"] == "estop" and f == faults[0] for f in faults)
    await asyncio.sleep(0.2)  # let a few hundred more ticks run after the trip
    rows = app.engine.ring.read_since(cursor).columns
    tripped = [i for i, code in enumerate(rows["fault_code"]) if code != 0]
    assert tripped, "the fault must be in the record"
    after = rows["flags"][tripped[0] :]
    # From the tripping tick on, no tick applied a closed relay or an enabled bridge.
    assert len(after) > 50 and not any(int(f) & (FLAG_RELAY | FLAG_BRIDGE) for f in after)
    assert all(float(d) == 0.0 for d in rows["duty"][tripped[0] :])
    for r in readers:
        await r.close()


async def test_browser_takes_over_the_limb_and_hands_it_back(app: GatewayApp) -> None:
    """Without --interactive the virtual subject drives until the browser sends input."""
    r = await open_reader(app)
    switch = app.limb
    assert switch is not None and switch.browser is False
    await r.send({"type": "limb_input", "velocity_dps": 20.0})
    await until(lambda: switch.browser is True)
    start = app.engine.ring.latest()
    assert start is not None
    for _ in range(20):  # keys held: velocity input is re-sent while active
        await r.send({"type": "limb_input", "velocity_dps": 20.0})
        await asyncio.sleep(0.05)
    moved = app.engine.ring.latest()
    assert moved is not None and moved.theta_1_rad > start.theta_1_rad + 0.01
    await r.send({"type": "set_driver", "driver": "virtual"})
    await until(lambda: switch.browser is False)
    await r.close()


async def test_state_reports_the_driver_to_every_client_including_late_ones(
    app: GatewayApp,
) -> None:
    """Issue 13: a tab opened later showed "virtual" while the gateway kept the last
    tab's "browser". The state carries the driver, so every client shows the rig's."""
    a = await open_reader(app)
    first = await a.wait_for(lambda m: m["type"] == "state")
    assert first["driver"] == "virtual"
    mark = await a.send({"type": "set_driver", "driver": "browser"})
    st = await a.wait_for(lambda m: m["type"] == "state" and m["driver"] == "browser", after=mark)
    assert app.limb is not None and app.limb.browser is True
    # A client connecting afterwards learns it from its very first state.
    b = await open_reader(app)
    b_first = await b.wait_for(lambda m: m["type"] == "state")
    assert b_first["driver"] == "browser" and b_first["t"] >= st["t"]
    # Handing it back is seen by both.
    mark_a, mark_b = len(a.messages), len(b.messages)
    await b.send({"type": "set_driver", "driver": "virtual"})
    for r, mark in ((a, mark_a), (b, mark_b)):
        await r.wait_for(lambda m: m["type"] == "state" and m["driver"] == "virtual", after=mark)
    await a.close()
    await b.close()


def test_close_reasons_fit_rfc6455s_123_bytes() -> None:
    from gateway.stream.server import _close_reason

    assert _close_reason("origin not allowed: http://a") == "origin not allowed: http://a"
    long = _close_reason("origin not allowed: http://" + "é" * 200)
    assert len(long.encode("utf-8")) <= 123
    assert long.endswith("…")
