"""The websocket process: browsers' connections, away from the tick thread's GIL.

Started by :class:`gateway.stream.process.StreamProcess` as
``python -m gateway.stream.worker --ipc-fd N --ring-fd M --ring-capacity C``,
never by hand. It maps the engine's tick ring read-only (shared memory) and
runs the ordinary :class:`~gateway.stream.server.StreamServer` on it, so every
batch's copy, JSON encoding and fan-out to 20 browsers happens in this
process and holds *this* interpreter's GIL, not the one the 1 kHz tick thread
needs (issue 5: with the server in the gateway process the tick's lateness
p99 doubled with 20 viewers).

What it does not own: the rig, the engine, the protocol. Everything that acts
goes to the gateway over the IPC socket (frames of :mod:`gateway.stream.ipc`):

gateway → here
    ``init`` (config, hello, first state), ``state`` (every poll and on
    every change; ``force`` = push now; both carry ``limb``: the running
    session id, whether the simulator is interactive, the active side and
    the driver, for ``limb_input``), ``broadcast`` (an encoded message
    for every client), ``reply`` (to a ``command``), ``end_logins`` (close the
    connections whose ticket names one of these ``sids``: 4410), ``close``.
here → gateway
    ``ready`` (the port it listens on) or ``fatal`` (could not listen),
    ``command`` (a validated client message, with who sent it; the client's
    next message waits for the reply, as in-process; ``ping`` is answered
    here, from the ring's tick count; ``limb_input`` is checked and
    authorized here and written to the shared-memory limb slot the tick
    reads, :mod:`gateway.stream.limbslot`, once the browser drives: only the
    input that hands the limb over, or one this process cannot decide, goes
    to the gateway), ``client`` (joined or
    left, with the server's counters), ``stats`` (every 0.5 s). The gateway
    knows the last client is gone when a ``client`` frame leaves none.

It exits when the gateway closes the socket or dies (end of stream), so it
never outlives the gateway; Ctrl-C in a terminal goes to the gateway, which
shuts this process down in order (SIGINT is ignored here).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import errno
import itertools
import logging
import math
import signal
import socket
import sys
from typing import Any

from pydantic import BaseModel

from contracts.ws import (
    AuthMode,
    ClientMessage,
    HelloMessage,
    LimbInputCommand,
    PingCommand,
    PongMessage,
    ProtocolError,
    SetDriverCommand,
    StateMessage,
    parse_server_message,
)
from gateway.loop.ring import TickRing
from gateway.stream.ipc import IpcError, encode_frame, read_frame
from gateway.stream.limbslot import KIND_POSITION, KIND_VELOCITY, LimbSlot
from gateway.stream.permissions import refusal
from gateway.stream.server import AuthPolicy, ClientInfo, ClientSession, ServerConfig, StreamServer

log = logging.getLogger("gateway.stream.worker")

#: A command the gateway has not answered in this long is an internal error.
COMMAND_TIMEOUT_S = 10.0
STATS_PERIOD_S = 0.5
#: Ring rows a batch leaves for the next one (see gateway.loop.ring).
SETTLE_ROWS = 1


class Worker:
    def __init__(
        self,
        reader: asyncio.StreamReader,
        writer: asyncio.StreamWriter,
        ring: TickRing,
        limb_slot: LimbSlot | None = None,
    ) -> None:
        self.reader, self.writer, self.ring = reader, writer, ring
        self.limb_slot = limb_slot
        #: The gateway's ``limb`` context (see the module docstring); None: unknown.
        self.limb: dict[str, Any] | None = None
        #: limb_input carried out here / sent to the gateway (tests, bench).
        self.limb_written = 0
        self.limb_forwarded = 0
        self.server: StreamServer | None = None
        self.hello: HelloMessage | None = None
        self.state: StateMessage | None = None
        self._pending: dict[int, asyncio.Future[tuple[dict[str, Any], bytes]]] = {}
        self._ids = itertools.count(1)
        self._done = asyncio.Event()

    # ------------------------------------------------------------- to gateway
    def _send(self, op: str, head: dict[str, Any] | None = None, body: bytes = b"") -> None:
        if not self.writer.is_closing():
            self.writer.write(encode_frame(op, head, body))

    async def _command(self, client: ClientInfo, msg: ClientMessage) -> BaseModel | None:
        if isinstance(msg, PingCommand) and self.server is not None:
            # Answered here, from the ring's tick count (the engine's clock, as the
            # gateway would answer): a ping stream costs the gateway process, whose
            # GIL the tick thread needs, nothing (bench/bench_ws_limits.py).
            return PongMessage(id=msg.id, t=msg.t, server_t=self.ring.count * self.server.dt_s)
        if isinstance(msg, LimbInputCommand) and self._limb_input(client, msg):
            return None
        cid = next(self._ids)
        fut: asyncio.Future[tuple[dict[str, Any], bytes]] = (
            asyncio.get_running_loop().create_future()
        )
        self._pending[cid] = fut
        self._send(
            "command",
            {
                "id": cid,
                "peer": client.peer,
                "auth": client.auth.mode,
                "user_id": client.auth.user_id,
                "claims": client.auth.claims,
                "expires_at": client.auth.expires_at,
            },
            msg.model_dump_json().encode(),
        )
        try:
            head, body = await asyncio.wait_for(fut, COMMAND_TIMEOUT_S)
        finally:
            self._pending.pop(cid, None)
        error = head.get("error")
        if error is not None:
            raise ProtocolError(str(error.get("message")), error.get("field"), error.get("command"))
        # The driver as the gateway now has it (its next state frame says the
        # same): the inputs after a hand-over come through the slot at once.
        if self.limb is not None:
            if isinstance(msg, LimbInputCommand):
                self.limb_forwarded += 1
                self.limb["driver"] = "browser"
            elif isinstance(msg, SetDriverCommand):
                self.limb["driver"] = msg.driver
        return parse_server_message(body) if body else None

    def _limb_input(self, client: ClientInfo, msg: LimbInputCommand) -> bool:
        """Carry out ``limb_input`` here (True), or leave it to the gateway (False).

        Here only when the gateway's own checks would pass on the context it
        last sent (``_on_command`` / ``_limb_input``: the ticket's right — its
        own session only, for a subject —, the interactive simulator, the
        active side) and the browser already drives. Everything else goes to
        the gateway, which decides and answers as it always has: the hand-over
        to the browser (the driver switch is the gateway's), and every refusal
        (so a context a moment old never refuses wrongly, and the words stay
        the gateway's).
        """
        ctx, slot = self.limb, self.limb_slot
        if ctx is None or slot is None:
            return False
        if not ctx.get("interactive") or ctx.get("driver") != "browser":
            return False
        if (
            client.auth.mode == "token"
            and refusal(client.auth.claims, "limb_input", ctx.get("session")) is not None
        ):
            return False
        if msg.side is not None and msg.side != ctx.get("active_side"):
            return False
        if msg.position_deg is not None:
            slot.write(KIND_POSITION, math.radians(msg.position_deg))
        else:
            assert msg.velocity_dps is not None
            slot.write(KIND_VELOCITY, math.radians(msg.velocity_dps))
        self.limb_written += 1
        return True

    def _on_client(self, client: ClientSession, joined: bool) -> None:
        snap = client.snapshot()
        if not joined and snap["close_code"] is None:
            snap["close_code"] = client.ws.close_code
        assert self.server is not None
        self._send("client", {"joined": joined, "client": snap, **self.server.counters()})

    def _stats(self) -> dict[str, Any]:
        srv = self.server
        assert srv is not None
        return {"clients": [c.snapshot() for c in srv.clients], **srv.counters()}

    async def _report_stats(self) -> None:
        while True:
            await asyncio.sleep(STATS_PERIOD_S)
            self._send("stats", self._stats())

    # ----------------------------------------------------------- from gateway
    def _current_state(self) -> StateMessage:
        assert self.state is not None
        return self.state

    def _hello_for(self, auth: AuthMode) -> HelloMessage:
        assert self.hello is not None
        return self.hello.model_copy(update={"auth": auth})

    async def _start(self, head: dict[str, Any], body: bytes) -> None:
        self.hello = HelloMessage.model_validate_json(head["hello"])
        self._take_limb(head)
        self.state = StateMessage.model_validate_json(body)
        auth = head["auth"]
        self.server = StreamServer(
            self.ring,
            float(head["dt_s"]),
            hello=self._hello_for,
            state=self._current_state,
            on_command=self._command,
            on_client=self._on_client,
            auth=AuthPolicy(
                bool(auth["development"]), auth.get("public_key"), str(auth["audience"])
            ),
            config=ServerConfig.from_wire(head["config"]),
            settle_rows=SETTLE_ROWS,
        )
        try:
            await self.server.start(str(head["host"]), int(head["port"]))
        except OSError as exc:
            self._send(
                "fatal",
                {"errno": exc.errno or errno.EADDRNOTAVAIL, "message": exc.strerror or str(exc)},
            )
            self.server = None
            self._done.set()
            return
        self._send("ready", {"port": self.server.port})

    def _on_frame(self, head: dict[str, Any], body: bytes) -> None:
        op = head["op"]
        srv = self.server
        if op == "state":
            self.state = StateMessage.model_validate_json(body)
            self._take_limb(head)
            if head.get("force") and srv is not None:
                srv.push_state()
        elif op == "broadcast":
            if srv is not None:
                srv.broadcast_encoded(body)
        elif op == "reply":
            fut = self._pending.get(int(head["id"]))
            if fut is not None and not fut.done():
                fut.set_result((head, body))
        elif op == "end_logins":
            if srv is not None:
                srv.end_logins({str(sid) for sid in head.get("sids", [])})
        elif op == "close":
            self._done.set()
        else:
            raise IpcError(f"unknown op {op!r}")

    def _take_limb(self, head: dict[str, Any]) -> None:
        limb = head.get("limb")
        self.limb = dict(limb) if isinstance(limb, dict) else None

    async def run(self) -> None:
        stats_task: asyncio.Task[None] | None = None
        try:
            first = await read_frame(self.reader)
            if first is None or first[0]["op"] != "init":
                raise IpcError("the first frame must be 'init'")
            await self._start(*first)
            if self.server is None:
                return
            stats_task = asyncio.create_task(self._report_stats())
            reading = asyncio.create_task(self._read_loop())
            done = asyncio.create_task(self._done.wait())
            await asyncio.wait({reading, done}, return_when=asyncio.FIRST_COMPLETED)
            for task in (reading, done):
                task.cancel()
        finally:
            if stats_task is not None:
                stats_task.cancel()
            if self.server is not None:
                await self.server.close()
            with contextlib.suppress(Exception):
                await self.writer.drain()
            self.writer.close()

    async def _read_loop(self) -> None:
        while True:
            frame = await read_frame(self.reader)
            if frame is None:
                log.info("gateway closed the channel: stopping")
                return
            self._on_frame(*frame)


async def _main(ipc_fd: int, ring_fd: int, capacity: int, limb_fd: int | None = None) -> int:
    ring = TickRing.attach(ring_fd, capacity)
    slot = LimbSlot.attach(limb_fd) if limb_fd is not None else None
    sock = socket.socket(fileno=ipc_fd)
    reader, writer = await asyncio.open_unix_connection(sock=sock, limit=1 << 20)
    try:
        await Worker(reader, writer, ring, slot).run()
    except IpcError as exc:
        log.error("bad frame from the gateway (%s): stopping", exc)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Duet gateway websocket process (internal)")
    p.add_argument("--ipc-fd", type=int, required=True)
    p.add_argument("--ring-fd", type=int, required=True)
    p.add_argument("--ring-capacity", type=int, required=True)
    p.add_argument("--limb-fd", type=int, default=None)
    p.add_argument("--log-level", default="INFO")
    args = p.parse_args(argv)
    logging.basicConfig(
        level=getattr(logging, args.log_level.upper(), logging.INFO),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the gateway shuts us down in order
    return asyncio.run(_main(args.ipc_fd, args.ring_fd, args.ring_capacity, args.limb_fd))


if __name__ == "__main__":
    sys.exit(main())
