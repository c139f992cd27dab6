"""The websocket server in its own process, seen from the gateway.

:class:`StreamProcess` has the surface the gateway uses of an in-process
:class:`~gateway.stream.server.StreamServer` (``start``, ``port``,
``broadcast``, ``push_state``, ``close``, counters) but runs the server in a
child process (:mod:`gateway.stream.worker`) that reads the engine's ring from
shared memory. Why: in one CPython process the batch copy, JSON encoding and
fan-out to 20 browsers hold the GIL the 1 kHz tick thread needs; its lateness
p99 doubled with 20 viewers (issue 5). Here the gateway's share of streaming
is one state snapshot per poll and a small frame per event or command.

``limb_input`` does not come here (with a ``limb_slot``): the child checks
and authorizes it from the ``limb`` context sent with every state frame
(``limb_context``: running session, active side, driver) and writes it to
shared memory that the tick reads (:mod:`gateway.stream.limbslot`); only the
input that hands the limb to the browser, and one the child cannot decide,
comes here as a command. Other commands run *here*, on the gateway's event loop, through the same
handler as in-process (an e-stop costs one extra hop over a Unix socket, well
under a millisecond). The child is watched: if it dies the gateway treats it
as every viewer gone (the protocol pauses with the handles free, as for a
lost connection), logs it, and starts a new one on the same port.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import socket
import sys
from collections import Counter
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from contracts.ws import (
    AuthMode,
    ClientMessage,
    HelloMessage,
    ProtocolError,
    StateMessage,
    encode_message,
    parse_client_message,
)
from gateway.loop.ring import TickRing
from gateway.stream.ipc import IpcError, encode_frame, read_frame
from gateway.stream.limbslot import LimbSlot
from gateway.stream.server import (
    AuthPolicy,
    AuthResult,
    ClientInfo,
    ServerConfig,
    StreamServer,
)

__all__ = ["ClientStats", "RemoteClient", "StreamProcess", "StreamProcessError"]

log = logging.getLogger("gateway.stream.process")

_PROJECT_ROOT = Path(__file__).resolve().parents[2]


class StreamProcessError(RuntimeError):
    """The websocket process could not be started."""


@dataclass(frozen=True)
class RemoteClient:
    """A browser connected to the websocket process (who sent a command)."""

    peer: str
    auth: AuthResult


@dataclass
class ClientStats:
    """One client's counters as the websocket process last reported them."""

    peer: str
    auth: str = "none"
    queue_len: int = 0
    max_queue_seen: int = 0
    dropped_batches: int = 0
    dropped_samples: int = 0
    sent: int = 0
    messages_dropped: int = 0
    close_code: int | None = None
    #: The login its ticket names (claim ``sid``), if any.
    sid: str | None = None
    connected: bool = True

    def update(self, snap: dict[str, Any]) -> None:
        """Take the counters of a :meth:`ClientSession.snapshot`."""
        for name in snap.keys() & _REPORTED:
            setattr(self, name, snap[name])


_REPORTED = frozenset(f.name for f in fields(ClientStats)) - {"peer", "connected"}

CommandHandler = Callable[[ClientInfo, ClientMessage], Awaitable[Any]]


@dataclass
class _Child:
    proc: asyncio.subprocess.Process
    reader: asyncio.StreamReader
    writer: asyncio.StreamWriter
    ready: asyncio.Future[int] = field(
        default_factory=lambda: asyncio.get_running_loop().create_future()
    )


class StreamProcess:
    """Runs and watches the websocket process; see the module docstring."""

    #: Restart back-off after the child died (s): doubles up to the maximum.
    restart_delay_s = 0.2
    restart_delay_max_s = 5.0
    start_timeout_s = 30.0

    def __init__(
        self,
        ring: TickRing,
        dt_s: float,
        *,
        hello: Callable[[AuthMode], HelloMessage],
        state: Callable[[], StateMessage],
        on_command: CommandHandler,
        on_last_client_gone: Callable[[], None] | None = None,
        auth: AuthPolicy,
        config: ServerConfig | None = None,
        limb_slot: LimbSlot | None = None,
        limb_context: Callable[[], dict[str, Any]] | None = None,
    ) -> None:
        self.ring = ring
        self.limb_slot = limb_slot
        self._limb_context = limb_context
        #: Commands this process handled, by type (the bench and tests count them).
        self.commands: Counter[str] = Counter()
        self.dt_s = dt_s
        self.config = config or ServerConfig()
        self._hello = hello
        self._state = state
        self._on_command = on_command
        self._on_last_client_gone = on_last_client_gone
        self._auth = auth
        self._host = "127.0.0.1"
        self._port = 0
        self._child: _Child | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._command_tasks: set[asyncio.Task[None]] = set()
        self._state_forced = asyncio.Event()
        self._closing = False
        self._clients: dict[str, ClientStats] = {}
        #: Counters of earlier children, so totals survive a restart.
        self._base: dict[str, int] = {}
        self._last: dict[str, int] = {}
        self.restarts = 0
        self._watch_task: asyncio.Task[None] | None = None

    # ------------------------------------------------------------- counters
    @property
    def clients(self) -> list[ClientStats]:
        return list(self._clients.values())

    def _counter(self, name: str) -> int:
        return self._base.get(name, 0) + self._last.get(name, 0)

    @property
    def batches(self) -> int:
        return self._counter("batches")

    @property
    def samples_sent(self) -> int:
        return self._counter("samples_sent")

    @property
    def disconnected_slow(self) -> int:
        return self._counter("disconnected_slow")

    @property
    def disconnected_abuse(self) -> int:
        return self._counter("disconnected_abuse")

    @property
    def connections(self) -> int:
        return self._counter("connections")

    @property
    def refused_connections(self) -> int:
        """Handshakes refused by the connection caps (gateway/stream/limits.py)."""
        return self._counter("refused_connections")

    @property
    def disconnected_rate(self) -> int:
        """Connections closed for sending over their message rate (4429)."""
        return self._counter("disconnected_rate")

    @property
    def messages_dropped(self) -> int:
        """Valid messages dropped over their connection's rate."""
        return self._counter("messages_dropped")

    @property
    def pid(self) -> int | None:
        """The websocket process (for monitoring its memory, or a test killing it)."""
        return None if self._child is None else self._child.proc.pid

    @property
    def port(self) -> int:
        if not self._port:
            raise RuntimeError("not started")
        return self._port

    # ------------------------------------------------------------ lifecycle
    async def start(self, host: str, port: int) -> None:
        """Start the process listening on ``host:port`` (0: a free port, see :attr:`port`).

        Raises OSError when it cannot listen (port taken, address not local),
        as binding in-process would.
        """
        self._host, self._port = host, port
        self._closing = False
        await self._spawn()
        self._tasks = [asyncio.create_task(self._state_loop(), name="ws-state-push")]

    async def _spawn(self) -> None:
        child = await self._launch()
        watch = asyncio.create_task(self._watch(child), name="ws-process")
        try:
            async with asyncio.timeout(self.start_timeout_s):
                self._port = await asyncio.shield(child.ready)
        except BaseException:
            watch.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watch
            with contextlib.suppress(ProcessLookupError):
                child.proc.kill()
            await child.proc.wait()
            self._child = None
            if not child.ready.done():
                raise StreamProcessError("the websocket process did not start") from None
            raise
        self._watch_task = watch
        log.info("websocket process %d listening on %s:%d", child.proc.pid, self._host, self._port)

    async def _launch(self) -> _Child:
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(_PROJECT_ROOT), env.get("PYTHONPATH", "")) if p
        )
        level = logging.getLevelName(logging.getLogger().getEffectiveLevel())
        args = [
            "--ipc-fd",
            str(theirs.fileno()),
            "--ring-fd",
            str(self.ring.fd),
            "--ring-capacity",
            str(self.ring.capacity),
            "--log-level",
            str(level),
        ]
        fds = [theirs.fileno(), self.ring.fd]
        slot = self.limb_slot
        if slot is not None and slot.fd is not None:
            args += ["--limb-fd", str(slot.fd)]
            fds.append(slot.fd)
        try:
            proc = await asyncio.create_subprocess_exec(
                sys.executable,
                "-m",
                "gateway.stream.worker",
                *args,
                pass_fds=tuple(fds),
                env=env,
                stdin=asyncio.subprocess.DEVNULL,
            )
        finally:
            theirs.close()
        reader, writer = await asyncio.open_unix_connection(sock=ours, limit=1 << 20)
        child = _Child(proc, reader, writer)
        self._child = child
        auth = self._auth.to_wire()
        head = {
            "host": self._host,
            "port": self._port,
            "dt_s": self.dt_s,
            "config": self.config.to_wire(),
            "auth": auth,
            "hello": encode_message(self._hello("none")),
            "limb": self._limb(),
        }
        writer.write(encode_frame("init", head, encode_message(self._state()).encode()))
        return child

    async def close(self) -> None:
        """Close every connection (1001, by the child) and stop the child; bounded in time."""
        self._closing = True
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []
        child = self._child
        if child is None:
            return
        self._send("close")
        try:
            async with asyncio.timeout(self.config.close_timeout_s + 3.0):
                await child.proc.wait()
        except TimeoutError:
            log.warning("websocket process %d did not stop: killing it", child.proc.pid)
            with contextlib.suppress(ProcessLookupError):
                child.proc.kill()
            await child.proc.wait()
        if self._watch_task is not None:
            self._watch_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._watch_task
        self._child = None

    # -------------------------------------------------------------- sending
    def _send(self, op: str, head: dict[str, Any] | None = None, body: bytes = b"") -> None:
        child = self._child
        if child is not None and not child.writer.is_closing():
            child.writer.write(encode_frame(op, head, body))

    def broadcast(self, message: Any) -> None:
        """Send a non-samples message to every client (never dropped).

        Sent even when no client is known here: one may have joined in the
        child a moment before its ``client`` frame arrives (events are rare,
        and the child drops them when nobody is connected).
        """
        self._send("broadcast", None, encode_message(message).encode())

    def push_state(self) -> None:
        """Send state now even if nothing compared as changed."""
        self._state_forced.set()

    def open_logins(self) -> set[str]:
        """The ``sid`` claims of the open connections' tickets (as last reported)."""
        return {c.sid for c in self._clients.values() if c.connected and c.sid}

    def end_logins(self, sids: set[str]) -> None:
        """Have the websocket process close the connections of these logins (4410)."""
        if sids:
            self._send("end_logins", {"sids": sorted(sids)})

    async def _state_loop(self) -> None:
        # The child's server compares each state with the last one it sent
        # and broadcasts on change (or every state_max_interval_s); this loop
        # only keeps its copy fresh, and "force" passes push_state() on.
        poll = self.config.state_poll_s
        while True:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(poll):
                    await self._state_forced.wait()
            forced = self._state_forced.is_set()
            self._state_forced.clear()
            if not forced and not self._clients:
                continue
            try:
                body = encode_message(self._state()).encode()
            except Exception:  # pragma: no cover
                log.exception("state snapshot failed")
                continue
            self._send("state", {"force": forced, "limb": self._limb()}, body)

    def _limb(self) -> dict[str, Any] | None:
        return self._limb_context() if self._limb_context is not None else None

    # ------------------------------------------------------------- watching
    async def _watch(self, child: _Child) -> None:
        reason = "closed its channel"
        try:
            while True:
                frame = await read_frame(child.reader)
                if frame is None:
                    break
                self._on_frame(child, *frame)
        except IpcError as exc:
            reason = f"sent a bad frame ({exc})"
        except (ConnectionError, OSError) as exc:
            reason = f"channel failed ({exc})"
        child.writer.close()
        code = await child.proc.wait()
        if not child.ready.done():
            child.ready.set_exception(
                StreamProcessError(
                    f"the websocket process exited with status {code} before listening"
                )
            )
            return
        self._lost_child()
        if self._closing:
            return
        log.error(
            "websocket process %d %s and exited with status %s: every viewer is "
            "disconnected; starting a new one",
            child.proc.pid,
            reason,
            code,
        )
        asyncio.get_running_loop().create_task(self._restart(), name="ws-process-restart")

    def _lost_child(self) -> None:
        had_clients = bool(self._clients)
        for stats in self._clients.values():
            stats.connected = False
        self._clients.clear()
        for name, value in self._last.items():
            self._base[name] = self._base.get(name, 0) + value
        self._last = {}
        self._child = None
        if had_clients and self._on_last_client_gone is not None:
            self._on_last_client_gone()

    async def _restart(self) -> None:
        delay = self.restart_delay_s
        while not self._closing:
            await asyncio.sleep(delay)
            if self._closing:
                return
            try:
                await self._spawn()
                self.restarts += 1
                return
            except (OSError, StreamProcessError) as exc:
                log.error("could not restart the websocket process: %s", exc)
                delay = min(delay * 2.0, self.restart_delay_max_s)

    def _on_frame(self, child: _Child, head: dict[str, Any], body: bytes) -> None:
        op = head["op"]
        if op == "command":
            task = asyncio.get_running_loop().create_task(self._command(head, body))
            self._command_tasks.add(task)
            task.add_done_callback(self._command_tasks.discard)
        elif op == "client":
            self._take_counters(head)
            snap = head["client"]
            peer = str(snap["peer"])
            if head.get("joined"):
                self._clients[peer] = stats = ClientStats(peer)
                stats.update(snap)
                if len(self._clients) == 1:
                    self.push_state()  # its copy of the state may be old: refresh it
            else:
                gone = self._clients.pop(peer, None)
                if gone is not None:
                    gone.update(snap)
                    gone.connected = False
                    if not self._clients and self._on_last_client_gone is not None:
                        self._on_last_client_gone()
        elif op == "stats":
            for snap in head.get("clients", []):
                known = self._clients.get(str(snap.get("peer")))
                if known is not None:
                    known.update(snap)
            self._take_counters(head)
        elif op == "ready":
            if not child.ready.done():
                child.ready.set_result(int(head["port"]))
        elif op == "fatal":
            if not child.ready.done():
                child.ready.set_exception(
                    OSError(int(head.get("errno") or errno.EIO), str(head.get("message")))
                )
        else:
            raise IpcError(f"unknown op {op!r}")

    def _take_counters(self, head: dict[str, Any]) -> None:
        self._last = {
            k: v
            for k, v in head.items()
            if k in StreamServer.COUNTERS and isinstance(v, int) and not isinstance(v, bool)
        }

    async def _command(self, head: dict[str, Any], body: bytes) -> None:
        cid = head.get("id")
        reply: dict[str, Any] = {"id": cid, "error": None}
        payload = b""
        message_type = None
        try:
            # Validated in the child already; parsed again because this side
            # acts on it and must not trust a frame it did not check.
            msg = parse_client_message(body)
            message_type = msg.type
            self.commands[msg.type] += 1
            client = RemoteClient(
                str(head.get("peer", "?")),
                AuthResult(
                    head.get("auth", "none"),
                    head.get("user_id"),
                    dict(head.get("claims") or {}),
                    head.get("expires_at"),
                ),
            )
            result = await self._on_command(client, msg)
            if result is not None:
                payload = encode_message(result).encode()
        except ProtocolError as exc:
            reply["error"] = {"message": exc.message, "field": exc.field, "command": exc.command}
        except Exception:
            log.exception("command %s failed", message_type)
            reply["error"] = {"message": "internal error", "field": None, "command": message_type}
        self._send("reply", reply, payload)
