"""Websocket server: live samples, state, events and faults to browsers; commands back.

A thin I/O shell (DESIGN §5, websockets habit) around the pure schema in
:mod:`contracts.ws`. It never touches the rig or the tick thread:
it *reads* the engine's ring (its own cursor) and calls back into the app for
commands and state. Nothing here can slow the RT loop: the RT thread never
runs websocket code, and all the work here is on the asyncio thread.

Data path, once per batch period (20 ms):

1. read every new ring row since the server's cursor (one copy);
2. encode one ``samples`` batch (one ``json.dumps``), to UTF-8 bytes once;
3. hand the same bytes object to every client: written at once (fast path,
   ``websockets.broadcast``) when that client has nothing pending and its
   write buffer is below the high-water mark, else appended to its bounded
   queue.

Each client has a writer task draining its queue into ``send()``, which
waits while websockets' write buffer is above its high-water mark. A slow
client therefore backs up into its own queue only: when the queue is full the
oldest queued *samples* batch is dropped (counted, and reported in the
``dropped`` field of the next batch that client gets); ``state``, ``event``,
``fault``, ``error``, ``pong`` and ``hello`` are never dropped for samples.
A client whose queue stays full for ``stall_timeout_s`` is disconnected
(1008), so a stalled client costs at most ``queue_max`` references to
shared batches, one write buffer (``write_limit`` + one message) and its
kernel socket buffer (``socket_sndbuf``).

See docs/websocket-protocol.md "Server behaviour" for the policy in prose.
"""

from __future__ import annotations

import asyncio
import contextlib
import http
import ipaddress
import logging
import socket
import time
import urllib.parse
import weakref
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey
from pydantic import BaseModel
from websockets.asyncio.server import Server, ServerConnection, broadcast, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.frames import Frame, Opcode
from websockets.http11 import Request, Response
from websockets.protocol import State

from contracts.defaults import DEFAULT_GATEWAY_WS_URL
from contracts.tickets import LEEWAY_S, TicketError
from contracts.ws import (
    MAX_CLIENT_MESSAGE_BYTES,
    AuthMode,
    ClientMessage,
    ErrorMessage,
    HelloMessage,
    ProtocolError,
    RenewCommand,
    StateMessage,
    encode_message,
    parse_client_message,
)
from gateway.loop.ring import TickRing
from gateway.stream.limits import (
    CLOSE_RATE_LIMITED,
    ConnectionRefused,
    ConnectionRegistry,
    MessageLimiter,
    StreamLimits,
)
from gateway.stream.messages import encode_samples
from gateway.stream.tickets import load_public_keys, verify_ticket

__all__ = [
    "CLOSE_LOGIN_ENDED",
    "CLOSE_ORIGIN_REFUSED",
    "CLOSE_POLICY",
    "CLOSE_RATE_LIMITED",
    "CLOSE_TICKET_EXPIRED",
    "CLOSE_TOO_SLOW",
    "AuthPolicy",
    "AuthRefused",
    "AuthResult",
    "BindRefused",
    "ClientInfo",
    "ClientSession",
    "CommandHandler",
    "ServerConfig",
    "StreamServer",
    "check_bind_host",
]

log = logging.getLogger("gateway.stream")

#: RFC 6455 close codes we use (why: see docs "Server behaviour").
CLOSE_POLICY = 1008  # repeated invalid messages
CLOSE_TOO_SLOW = 1008  # queue full beyond the stall limit (a policy: keep up or leave)
CLOSE_GOING_AWAY = 1001  # gateway shutting down
#: The page's origin is not allowed (private-use range: 4000 + the HTTP status).
#: Sent after an ``error`` frame naming the origin, because a browser cannot
#: read why a handshake was refused with 403; see :meth:`StreamServer._refuse_origin`.
CLOSE_ORIGIN_REFUSED = 4403
#: The connection's ticket expired and no ``renew`` brought a fresh one: fetch a
#: new ticket and reconnect (docs/websocket-protocol.md §4.8).
CLOSE_TICKET_EXPIRED = 4401
#: The login the ticket was issued under has ended (signed out, expired, revoked,
#: or the user deactivated): sign in again.
CLOSE_LOGIN_ENDED = 4410


# ============================================================================ auth
class AuthRefused(Exception):
    """The opening handshake is refused with an HTTP status."""

    def __init__(self, status: http.HTTPStatus, reason: str) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason


class BindRefused(ValueError):
    """Development mode must not listen beyond loopback."""


@dataclass(frozen=True)
class AuthResult:
    mode: AuthMode
    user_id: str | None = None
    claims: dict[str, Any] = field(default_factory=dict)
    #: The ticket's ``exp`` (unix s); None without a ticket (development).
    expires_at: int | None = None


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.split("%", 1)[0]).is_loopback
    except ValueError:
        return False


def check_bind_host(host: str, development: bool) -> None:
    """Raise :class:`BindRefused` if development mode would listen off loopback.

    Only IP literals and ``localhost`` are accepted in development: a host
    name could resolve to anything, and ``0.0.0.0``/``::`` mean everywhere.
    """
    if development and not _is_loopback(host):
        raise BindRefused(
            f"DUET_ENV=development accepts websocket clients without a ticket, so it only "
            f"binds loopback (127.0.0.1, ::1, localhost); refusing --ws-host {host}"
        )


@dataclass(frozen=True)
class AuthPolicy:
    """Who may open the websocket.

    * ``development``: loopback peers connect with no ticket (``auth: none``);
      anything else is refused (the bind check keeps them out anyway).
    * otherwise: ``?ticket=`` must verify with the backend's ticket public key
      ``public_key`` (PEM text: one key, or several while it is rotated;
      :mod:`gateway.stream.tickets`) and name this
      gateway (``audience``, its websocket URL), giving ``auth: token``.
    """

    development: bool
    public_key: str | None = None
    audience: str = DEFAULT_GATEWAY_WS_URL
    clock: Callable[[], float] = time.time
    _keys: tuple[Ed25519PublicKey, ...] = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        if self.public_key is not None:
            object.__setattr__(self, "_keys", tuple(load_public_keys(self.public_key)))

    def verify(self, ticket: str) -> AuthResult:
        """A ticket's :class:`AuthResult`; raises :class:`TicketError` when it does not verify."""
        claims = verify_ticket(self._keys, ticket, audience=self.audience, now=self.clock())
        return AuthResult("token", claims.user_id, claims.extra, claims.expires_at)

    def authenticate(self, peer_host: str | None, ticket: str | None) -> AuthResult:
        if self.development:
            if peer_host is None or not _is_loopback(peer_host):
                raise AuthRefused(http.HTTPStatus.FORBIDDEN, "loopback clients only in development")
            return AuthResult("none")
        if not self._keys:
            raise AuthRefused(
                http.HTTPStatus.SERVICE_UNAVAILABLE, "no ticket public key configured"
            )
        if not ticket:
            raise AuthRefused(http.HTTPStatus.UNAUTHORIZED, "a ticket is required")
        try:
            return self.verify(ticket)
        except TicketError as exc:
            raise AuthRefused(http.HTTPStatus.UNAUTHORIZED, str(exc)) from None

    def expired(self, auth: AuthResult) -> bool:
        """True once a ticket's expiry (plus the skew leeway) has passed."""
        return auth.expires_at is not None and self.clock() > auth.expires_at + LEEWAY_S

    def to_wire(self) -> dict[str, Any]:
        """Plain data for the websocket process (the clock is not sent: it is time.time)."""
        return {
            "development": self.development,
            "public_key": self.public_key,
            "audience": self.audience,
        }


# ========================================================================== config
@dataclass(frozen=True)
class ServerConfig:
    """Server policy knobs (defaults are the documented behaviour)."""

    path: str = "/ws"
    batch_period_s: float = 0.020
    #: Per-client queue length (messages). Samples beyond it are dropped oldest-first.
    queue_max: int = 64
    #: Hard bound including never-dropped messages; beyond it the client is cut off.
    control_queue_max: int = 256
    #: Queue full continuously this long → disconnect with 1008.
    stall_timeout_s: float = 5.0
    #: How often state is recomputed to detect changes, and the keep-alive period.
    state_poll_s: float = 0.1
    state_max_interval_s: float = 1.0
    ping_interval_s: float | None = 10.0
    ping_timeout_s: float | None = 20.0
    close_timeout_s: float = 2.0
    #: websockets' max_size: above our 64 KiB schema limit so an oversize
    #: message gets an ``error`` reply instead of a 1009 close; beyond this the
    #: library closes with 1009 (bounded memory per frame).
    max_frame_bytes: int = 4 * MAX_CLIENT_MESSAGE_BYTES
    #: websockets' write-buffer high-water mark (send() waits above it).
    write_limit: int = 32 * 1024
    #: Kernel send buffer per client socket (None: OS autotuning, up to
    #: net.ipv4.tcp_wmem's max, several MiB). 64 KiB is ~0.5 s of stream
    #: (ample for any LAN or WAN round trip) and bounds what a stalled client
    #: pins in the kernel; it also makes a stall visible in seconds.
    socket_sndbuf: int | None = 64 * 1024
    #: Errors within ``abuse_window_s`` that close the connection (1008).
    abuse_errors: int = 10
    abuse_window_s: float = 10.0
    #: Browser origins allowed; a request with no Origin header (not a
    #: browser, so not cross-site) is allowed when ``allow_no_origin``.
    origins: tuple[str, ...] = ()
    allow_no_origin: bool = True
    #: Rows per batch at most (a reader that fell far behind catches up over
    #: several batches rather than in one huge frame).
    max_rows_per_batch: int = 8192
    #: Connection caps and the per-connection message rate (gateway/stream/limits.py).
    limits: StreamLimits = field(default_factory=StreamLimits)
    #: How often open connections' tickets are checked for expiry (s).
    ticket_check_period_s: float = 0.5

    def to_wire(self) -> dict[str, Any]:
        """Plain JSON data (for the websocket process's ``init`` frame)."""
        return asdict(self)

    @classmethod
    def from_wire(cls, raw: dict[str, Any]) -> ServerConfig:
        return cls(
            **{
                **raw,
                "origins": tuple(raw.get("origins", ())),
                "limits": StreamLimits(**raw.get("limits", {})),
            }
        )


class ClientInfo(Protocol):
    """Who sent a command: a :class:`ClientSession` here, or its stand-in in
    the gateway process when the server runs in its own process."""

    @property
    def peer(self) -> str: ...

    @property
    def auth(self) -> AuthResult: ...


#: Called for every valid client message; returns a reply for that client only.
CommandHandler = Callable[[ClientInfo, ClientMessage], Awaitable[BaseModel | None]]

# A queued message: (utf-8 payload, samples in it (0: not a samples batch),
# the ``dropped`` value encoded in it).
_Item = tuple[bytes, int, int]


def _patch_dropped(payload: bytes, encoded: int, value: int) -> bytes:
    """Rewrite the trailing ``"dropped":N}`` of a shared batch for one client.

    ``encode_samples`` writes ``dropped`` last, so this is a slice and a
    concatenation: the batch is still JSON-encoded only once.
    """
    tail = b"%d}" % encoded
    assert payload.endswith(b'"dropped":' + tail)
    return payload[: -len(tail)] + b"%d}" % value


class ClientSession:
    """One connected browser: its queue, counters and abuse record."""

    def __init__(
        self,
        ws: ServerConnection,
        auth: AuthResult,
        config: ServerConfig,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.ws = ws
        self.auth = auth
        self.config = config
        self.queue: deque[_Item] = deque()
        self.wake = asyncio.Event()
        #: Samples lost since the last batch this client got (reported in it).
        self.dropped_pending = 0
        self.dropped_samples = 0
        self.dropped_batches = 0
        self.sent = 0
        self.full_since: float | None = None
        self.errors: deque[float] = deque()
        self.closing = False
        #: The writer task is inside ``send()`` (the fast path must not overtake it).
        self.busy = False
        self.close_code: int | None = None
        self.max_queue_seen = 0
        self.limiter = MessageLimiter(config.limits, clock)
        #: The newest ``limb_input`` not yet carried out (see StreamServer._hold_limb_input).
        self.limb_pending: ClientMessage | None = None
        self.limb_last = -1e9
        self.limb_flush: asyncio.Task[None] | None = None
        peer = ws.remote_address
        self.peer = f"{peer[0]}:{peer[1]}" if peer else "?"

    def __repr__(self) -> str:
        return f"<ClientSession {self.peer} q={len(self.queue)} dropped={self.dropped_batches}>"

    def snapshot(self) -> dict[str, Any]:
        """Counters as plain data (reported across the process boundary)."""
        return {
            "peer": self.peer,
            "auth": self.auth.mode,
            "queue_len": len(self.queue),
            "max_queue_seen": self.max_queue_seen,
            "dropped_batches": self.dropped_batches,
            "dropped_samples": self.dropped_samples,
            "sent": self.sent,
            "messages_dropped": self.limiter.dropped,
            "close_code": self.close_code,
            # The login its ticket names: the gateway asks the backend whether it is live.
            "sid": _sid(self.auth),
        }


# ========================================================================== server
class StreamServer:
    """The gateway's websocket endpoint. One instance per gateway process.

    Parameters
    ----------
    ring, dt_s:
        The engine's tick ring and period (``t`` of a sample = tick × dt).
    hello:
        Builds the ``hello`` message for a connection's auth mode.
    state:
        Builds the current ``state`` message (cheap: called every
        ``state_poll_s`` to detect changes).
    on_command:
        Handles a valid client message; may raise :class:`ProtocolError` for a
        semantically invalid one (answered with ``error``).
    on_client:
        Told ``(client, True)`` when a client has joined and ``(client,
        False)`` when it has left (after it is out of :attr:`clients`).
    settle_rows:
        Newest ring rows left for the next batch (a reader in another process).
    clock:
        Monotonic seconds for the message rate limit (tests inject one).
    """

    def __init__(
        self,
        ring: TickRing,
        dt_s: float,
        *,
        hello: Callable[[AuthMode], HelloMessage],
        state: Callable[[], StateMessage],
        on_command: CommandHandler,
        on_last_client_gone: Callable[[], None] | None = None,
        on_client: Callable[[ClientSession, bool], None] | None = None,
        auth: AuthPolicy,
        config: ServerConfig | None = None,
        settle_rows: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.ring = ring
        self.dt_s = dt_s
        self.config = config or ServerConfig()
        self._hello = hello
        self._state = state
        self._on_command = on_command
        self._on_last_client_gone = on_last_client_gone
        self._on_client = on_client
        self._settle_rows = settle_rows
        self._auth = auth
        self.clients: set[ClientSession] = set()
        self._auth_results: weakref.WeakKeyDictionary[ServerConnection, AuthResult] = (
            weakref.WeakKeyDictionary()
        )
        # Browsers from an origin not on the list: accepted only to be told why, then closed.
        self._refused_origins: weakref.WeakKeyDictionary[ServerConnection, str] = (
            weakref.WeakKeyDictionary()
        )
        self._clock = clock
        # Connection caps: a slot per connection from its handshake to its end.
        self._registry = ConnectionRegistry(
            self.config.limits, is_closed=lambda conn: conn.state is State.CLOSED, clock=clock
        )
        self._slots: weakref.WeakKeyDictionary[ServerConnection, str] = weakref.WeakKeyDictionary()
        self._server: Server | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._close_tasks: set[asyncio.Task[None]] = set()
        self._cursor = 0
        self._seq = 0
        self._ring_dropped = 0
        self._state_forced = asyncio.Event()
        # Counters for tests, benchmarks and logs.
        self.batches = 0
        self.samples_sent = 0
        self.disconnected_slow = 0
        self.disconnected_abuse = 0
        self.connections = 0
        self.refused_connections = 0
        self.disconnected_rate = 0
        self.messages_dropped = 0
        self.limb_inputs_coalesced = 0

    #: The counters :meth:`counters` reports (and the websocket process relays).
    COUNTERS = (
        "batches",
        "samples_sent",
        "disconnected_slow",
        "disconnected_abuse",
        "connections",
        "refused_connections",
        "disconnected_rate",
        "messages_dropped",
        "limb_inputs_coalesced",
    )

    def counters(self) -> dict[str, int]:
        return {name: getattr(self, name) for name in self.COUNTERS}

    # ------------------------------------------------------------ lifecycle
    async def start(self, host: str, port: int) -> None:
        """Listen on ``host:port`` (0: any free port, see :attr:`port`)."""
        cfg = self.config
        # Start streaming from "now": a new gateway has no history to replay.
        self._cursor = self.ring.count
        self._server = await serve(
            self._handler,
            host,
            port,
            process_request=self._process_request,
            # Deflate would compress each batch once *per client* and keep a
            # per-connection compression context: it defeats encode-once.
            compression=None,
            ping_interval=cfg.ping_interval_s,
            ping_timeout=cfg.ping_timeout_s,
            close_timeout=cfg.close_timeout_s,
            max_size=cfg.max_frame_bytes,
            max_queue=16,
            write_limit=cfg.write_limit,
            server_header=None,
        )
        self._tasks = [
            asyncio.create_task(self._batch_loop(), name="ws-batches"),
            asyncio.create_task(self._state_loop(), name="ws-state"),
            asyncio.create_task(self._ticket_loop(), name="ws-tickets"),
        ]

    @property
    def port(self) -> int:
        assert self._server is not None, "not started"
        for sock in self._server.sockets:
            return int(sock.getsockname()[1])
        raise RuntimeError("server has no socket")

    async def close(self) -> None:
        """Close every connection (1001) and stop listening; bounded in time."""
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._tasks = []
        clients = list(self.clients)
        for client in clients:
            self.disconnect(client, CLOSE_GOING_AWAY, "gateway shutting down")
        if self._close_tasks:
            await asyncio.wait(set(self._close_tasks), timeout=self.config.close_timeout_s + 1)
        if self._server is not None:
            self._server.close(close_connections=False)
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(self.config.close_timeout_s + 1):
                    await self._server.wait_closed()
            self._server = None

    # -------------------------------------------------------------- sending
    def broadcast(self, message: BaseModel) -> None:
        """Send a non-samples message to every client (never dropped)."""
        if not self.clients:
            return
        self.broadcast_encoded(encode_message(message).encode("utf-8"))

    def broadcast_encoded(self, payload: bytes) -> None:
        """:meth:`broadcast` of a message already encoded (UTF-8 JSON text)."""
        if self.clients:
            self._fan_out((payload, 0, 0))

    def send(self, client: ClientSession, message: BaseModel) -> None:
        """Send a non-samples message to one client (never dropped)."""
        item: _Item = (encode_message(message).encode("utf-8"), 0, 0)
        if self._fast_ok(client):
            _write_frame_to_all([client.ws], item[0])
            client.sent += 1
        else:
            self._enqueue(client, item)

    def _fast_ok(self, client: ClientSession) -> bool:
        """True when a message can be written right now, in order, without waiting.

        That is: nothing queued or being sent for this client, no drop count
        to patch in, and websockets' write buffer below its high-water mark.
        Then the frame is written synchronously (:func:`_write_frame_to_all`):
        no per-client task wake-up, which is most of the per-client cost and,
        through the GIL, what the tick thread would feel.
        """
        return (
            not client.queue
            and not client.busy
            and not client.dropped_pending
            and not client.closing
            and client.ws.transport.get_write_buffer_size() < self.config.write_limit
        )

    def _fan_out(self, item: _Item) -> None:
        fast: list[ServerConnection] = []
        for client in list(self.clients):
            if self._fast_ok(client):
                fast.append(client.ws)
                client.sent += 1
            else:
                self._enqueue(client, item)
        if fast:
            _write_frame_to_all(fast, item[0])
            if item[1]:
                self.samples_sent += item[1] * len(fast)

    def push_state(self) -> None:
        """Send state at the next poll even if nothing compared as changed."""
        self._state_forced.set()

    def _enqueue(self, client: ClientSession, item: _Item) -> None:
        if client.closing:
            return
        cfg = self.config
        q = client.queue
        if len(q) >= cfg.queue_max:
            victim = next((i for i, it in enumerate(q) if it[1]), None)
            if item[1] and victim is None:
                # Full of never-drop messages: the new batch is the oldest samples.
                self._count_drop(client, item[1])
                return
            if victim is not None:
                self._count_drop(client, q[victim][1])
                del q[victim]
            elif len(q) >= cfg.control_queue_max:
                log.warning(
                    "client %s: %d unsent control messages, disconnecting", client.peer, len(q)
                )
                self.disconnect(client, CLOSE_TOO_SLOW, "client too slow")
                return
            if client.full_since is None:
                client.full_since = time.monotonic()
        q.append(item)
        if len(q) > client.max_queue_seen:
            client.max_queue_seen = len(q)
        client.wake.set()

    @staticmethod
    def _count_drop(client: ClientSession, n_samples: int) -> None:
        client.dropped_batches += 1
        client.dropped_samples += n_samples
        client.dropped_pending += n_samples

    async def _writer(self, client: ClientSession) -> None:
        ws = client.ws
        q = client.queue
        try:
            while True:
                if not q:
                    client.wake.clear()
                    await client.wake.wait()
                    continue
                payload, n_samples, encoded = q.popleft()
                if len(q) < self.config.queue_max:
                    client.full_since = None
                if n_samples:
                    if client.dropped_pending:
                        payload = _patch_dropped(payload, encoded, encoded + client.dropped_pending)
                        client.dropped_pending = 0
                    self.samples_sent += n_samples
                # Waits while the write buffer is above write_limit: this is
                # where a slow client's back-pressure lands (its task only).
                client.busy = True
                try:
                    await ws.send(payload, text=True)
                finally:
                    client.busy = False
                client.sent += 1
        except ConnectionClosed:
            pass

    def disconnect(self, client: ClientSession, code: int, reason: str) -> None:
        """Close one connection without waiting (idempotent)."""
        if client.closing:
            return
        client.closing = True
        client.close_code = code
        client.queue.clear()  # free the references now, not when the peer answers
        task = asyncio.create_task(self._close(client, code, reason))
        self._close_tasks.add(task)
        task.add_done_callback(self._close_tasks.discard)

    async def _close(self, client: ClientSession, code: int, reason: str) -> None:
        # close() waits for the write buffer to drain, which a stalled peer
        # never does: bound it, then drop the TCP connection.
        try:
            async with asyncio.timeout(self.config.close_timeout_s):
                await client.ws.close(code, reason)
        except TimeoutError:
            client.ws.transport.abort()
        except Exception:  # pragma: no cover - best effort
            client.ws.transport.abort()

    # ------------------------------------------------------------ periodic
    async def _batch_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.config.batch_period_s
        next_t = loop.time()
        while True:
            next_t += period
            delay = next_t - loop.time()
            if delay < -period:
                # The event loop was stalled: re-align instead of bursting;
                # the next read simply carries more rows.
                next_t = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))
            try:
                self._emit_batch()
                self._check_stalls()
            except Exception:  # pragma: no cover - never let the stream die
                log.exception("samples batch failed")

    def _emit_batch(self) -> None:
        chunk = self.ring.read_since(
            self._cursor, self.config.max_rows_per_batch, self._settle_rows
        )
        self._cursor = chunk.stop
        self._ring_dropped += chunk.dropped
        n = len(chunk)
        if n == 0:
            return
        self._seq += 1
        if not self.clients:
            self._ring_dropped = 0
            return  # nobody to encode for: keep the cursor moving only
        c = chunk.columns
        deg = np.degrees
        dropped = self._ring_dropped
        self._ring_dropped = 0
        text = encode_samples(
            self._seq,
            c["tick"] * self.dt_s,
            deg(c["theta_1_rad"]),
            deg(c["theta_2_rad"]),
            _reference(c["theta_ref_rad"]),
            _reference(c["theta_upper_rad"]),
            _reference(c["theta_lower_rad"]),
            deg(c["omega_1_rad_s"]),
            deg(c["omega_2_rad_s"]),
            c["duty"],
            dropped,
        )
        self.batches += 1
        self._fan_out((text.encode("utf-8"), n, dropped))

    def _check_stalls(self) -> None:
        limit = self.config.stall_timeout_s
        now = time.monotonic()
        for client in list(self.clients):
            since = client.full_since
            if since is not None and now - since > limit and not client.closing:
                self.disconnected_slow += 1
                log.warning(
                    "client %s: queue full for over %.0f s (%d batches dropped), disconnecting",
                    client.peer,
                    limit,
                    client.dropped_batches,
                )
                self.disconnect(client, CLOSE_TOO_SLOW, "client too slow")

    async def _state_loop(self) -> None:
        cfg = self.config
        loop = asyncio.get_running_loop()
        last_key: str | None = None
        last_sent = -1e9
        # Fields that change every poll without anything "happening".
        volatile: Any = {
            "t": True,
            "loop": True,
            "outbox": {"oldest_age_s"},
            "protocol": {"countdown_s"},
        }
        while True:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(cfg.state_poll_s):
                    await self._state_forced.wait()
            forced = self._state_forced.is_set()
            self._state_forced.clear()
            if not self.clients:
                continue
            try:
                msg = self._state()
            except Exception:  # pragma: no cover
                log.exception("state snapshot failed")
                continue
            key = msg.model_dump_json(exclude=volatile)
            now = loop.time()
            if forced or key != last_key or now - last_sent >= cfg.state_max_interval_s:
                self.broadcast(msg)
                last_key, last_sent = key, now

    # -------------------------------------------------------------- tickets
    async def _ticket_loop(self) -> None:
        """Close connections whose ticket expired without a ``renew`` (4401)."""
        while True:
            await asyncio.sleep(self.config.ticket_check_period_s)
            self.close_expired()

    def close_expired(self) -> int:
        """Close every connection whose ticket has expired; how many were closed."""
        closed = 0
        for client in list(self.clients):
            if not client.closing and self._auth.expired(client.auth):
                log.info("client %s: ticket expired, not renewed: closing", client.peer)
                self.disconnect(
                    client, CLOSE_TICKET_EXPIRED, "ticket expired: fetch a new one and reconnect"
                )
                closed += 1
        return closed

    def open_logins(self) -> set[str]:
        """The ``sid`` claims of the open connections' tickets."""
        return {sid for c in self.clients if not c.closing and (sid := _sid(c.auth))}

    def end_logins(self, sids: set[str]) -> int:
        """Close the connections whose login has ended (4410); how many were closed."""
        closed = 0
        for client in list(self.clients):
            if not client.closing and _sid(client.auth) in sids:
                log.info("client %s: its login ended: closing", client.peer)
                self.disconnect(client, CLOSE_LOGIN_ENDED, "signed out: sign in again")
                closed += 1
        return closed

    def _renew(self, client: ClientSession, ticket: str) -> None:
        """Adopt a fresh ticket for this connection (same user; roles may have changed)."""
        if client.auth.mode != "token":
            return  # development: no ticket to renew
        try:
            fresh = self._auth.verify(ticket)
        except TicketError as exc:
            self._reject(
                client,
                ErrorMessage(message=f"ticket refused: {exc}", field="ticket", command="renew"),
            )
            return
        if fresh.user_id != client.auth.user_id:
            self._reject(
                client,
                ErrorMessage(
                    message="a renewed ticket must be for the same user",
                    field="ticket",
                    command="renew",
                ),
            )
            return
        client.auth = fresh

    # ---------------------------------------------------------- connections
    def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        cfg = self.config
        url = urllib.parse.urlsplit(request.path)
        if url.path != cfg.path:
            return connection.respond(http.HTTPStatus.NOT_FOUND, f"use {cfg.path}\n")
        origin = _origin(request.headers)
        if origin is None:
            if not cfg.allow_no_origin:
                return connection.respond(http.HTTPStatus.FORBIDDEN, "Origin header required\n")
        elif origin.rstrip("/") not in cfg.origins:
            log.warning(
                "refused websocket from origin %s (allowed: %s; set DUET_GATEWAY_ALLOWED_ORIGINS)",
                origin,
                ", ".join(cfg.origins) or "none",
            )
            if origin == _MULTIPLE_ORIGINS:
                return connection.respond(http.HTTPStatus.FORBIDDEN, "origin not allowed\n")
            # Not a 403: a browser shows its page nothing but "connection failed"
            # for one. The handshake completes so _handler can say which origin was
            # refused; no hello, state or command ever passes on this connection.
            refused = self._admit(connection)
            if refused is None:
                self._refused_origins[connection] = origin
            return refused
        tickets = urllib.parse.parse_qs(url.query).get("ticket")
        peer = connection.remote_address
        try:
            result = self._auth.authenticate(
                None if not peer else str(peer[0]), tickets[0] if tickets else None
            )
        except AuthRefused as exc:
            log.info("refused websocket from %s: %s", peer, exc.reason)
            return connection.respond(exc.status, exc.reason + "\n")
        refused = self._admit(connection)
        if refused is None:
            self._auth_results[connection] = result
        return refused

    def _admit(self, connection: ServerConnection) -> Response | None:
        """Take a connection slot (gateway/stream/limits.py), or refuse with 503/429."""
        peer = connection.remote_address
        try:
            self._slots[connection] = self._registry.admit(
                connection, None if not peer else str(peer[0])
            )
        except ConnectionRefused as exc:
            self.refused_connections += 1
            log.warning("refused websocket from %s: %s", peer, exc.reason)
            response = connection.respond(exc.status, exc.reason + "\n")
            response.headers["Retry-After"] = "5"
            return response
        return None

    async def _handler(self, ws: ServerConnection) -> None:
        try:
            await self._serve(ws)
        finally:
            key = self._slots.pop(ws, None)
            if key is not None:
                self._registry.release(ws, key)

    async def _serve(self, ws: ServerConnection) -> None:
        refused = self._refused_origins.pop(ws, None)
        if refused is not None:
            await self._refuse_origin(ws, refused)
            return
        auth = self._auth_results.pop(ws, None)
        if auth is None:  # pragma: no cover - process_request always ran
            await ws.close(CLOSE_POLICY, "not authenticated")
            return
        cfg = self.config
        if cfg.socket_sndbuf is not None:
            sock = ws.transport.get_extra_info("socket")
            if sock is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, cfg.socket_sndbuf)
        client = ClientSession(ws, auth, cfg, self._clock)
        self.connections += 1
        self.clients.add(client)
        self.send(client, self._hello(auth.mode))
        self.send(client, self._state())
        if self._on_client is not None:
            self._on_client(client, True)
        writer = asyncio.create_task(self._writer(client), name=f"ws-writer-{client.peer}")
        log.info("websocket client %s connected (auth %s)", client.peer, auth.mode)
        try:
            async for raw in ws:
                if client.closing:
                    continue  # closing: drain the peer's frames, act on none
                await self._on_frame(client, raw)
        except ConnectionClosed:
            pass
        finally:
            self.clients.discard(client)
            client.queue.clear()
            if self._on_client is not None:
                self._on_client(client, False)
            if not self.clients and self._on_last_client_gone is not None:
                self._on_last_client_gone()
            writer.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await writer
            log.info(
                "websocket client %s gone (code %s, %d batches dropped)",
                client.peer,
                ws.close_code,
                client.dropped_batches,
            )

    async def _refuse_origin(self, ws: ServerConnection, origin: str) -> None:
        """Tell a browser from a disallowed origin which origin it was, then close (4403).

        The page learns only its own origin (which it knows): not the allow-list,
        not whether a ticket would have passed. Bounded: one frame, then the
        close handshake with the usual timeout.
        """
        error = ErrorMessage(
            message=f"origin {origin} is not allowed on this gateway's websocket "
            "(DUET_GATEWAY_ALLOWED_ORIGINS)",
            field="origin",
        )
        with contextlib.suppress(ConnectionClosed):
            await ws.send(encode_message(error))
            await ws.close(CLOSE_ORIGIN_REFUSED, _close_reason(f"origin not allowed: {origin}"))

    async def _on_frame(self, client: ClientSession, raw: str | bytes) -> None:
        try:
            message = parse_client_message(raw)
        except ProtocolError as exc:
            self._reject(client, exc.to_message())
            return
        estop = message.type == "estop"
        verdict = client.limiter.check(message.type)
        if verdict != "ok":
            self._over_limit(client, message.type, verdict)
            return
        if isinstance(message, RenewCommand):
            self._renew(client, message.ticket)
            return
        if message.type == "limb_input":
            if self._hold_limb_input(client, message):
                return
        elif client.limb_pending is not None and not estop:
            await self._flush_limb_input(client)  # in order: it was sent first
        await self._carry_out(client, message)

    def _hold_limb_input(self, client: ClientSession, message: ClientMessage) -> bool:
        """Coalesce ``limb_input``: at most one per ``limb_input_spacing_s`` per client.

        Each one is a target for the simulated limb that the next replaces, and
        every command costs the gateway process (the tick thread's GIL) a round
        trip; a burst of them carried out back to back is what made the loop
        late (bench/bench_ws_limits.py). True: held, the latest is sent when
        the spacing is over (anything else the client sends flushes it first,
        except an e-stop, which goes at once).
        """
        spacing = self.config.limits.limb_input_spacing_s
        if spacing <= 0:
            return False
        now = asyncio.get_running_loop().time()
        wait = client.limb_last + spacing - now
        if client.limb_pending is None and wait <= 0:
            client.limb_last = now
            return False
        if client.limb_pending is not None:
            self.limb_inputs_coalesced += 1
        client.limb_pending = message
        if client.limb_flush is None:
            client.limb_flush = asyncio.create_task(self._flush_limb_later(client, wait))
        return True

    async def _flush_limb_later(self, client: ClientSession, delay_s: float) -> None:
        await asyncio.sleep(max(0.0, delay_s))
        client.limb_flush = None
        await self._flush_limb_input(client)

    async def _flush_limb_input(self, client: ClientSession) -> None:
        task, client.limb_flush = client.limb_flush, None
        if task is not None and task is not asyncio.current_task():
            task.cancel()
        message, client.limb_pending = client.limb_pending, None
        if message is None or client.closing or client.ws.state is not State.OPEN:
            return
        client.limb_last = asyncio.get_running_loop().time()
        await self._carry_out(client, message)

    async def _carry_out(self, client: ClientSession, message: ClientMessage) -> None:
        estop = message.type == "estop"
        try:
            reply = await self._on_command(client, message)
        except ProtocolError as exc:
            self._reject(client, exc.to_message())
            return
        except Exception:
            log.exception("command %s failed", message.type)
            self._reject(client, ErrorMessage(message="internal error", command=message.type))
            return
        finally:
            if estop and client.limiter.persisted:
                # Carried out, whatever the rate; but a flood still ends here.
                self._over_limit(client, message.type, "close")
        if reply is not None:
            self.send(client, reply)

    def _over_limit(self, client: ClientSession, command: str, verdict: str) -> None:
        """A valid message over the connection's rate (gateway/stream/limits.py)."""
        limits = self.config.limits
        if command != "estop":
            self.messages_dropped += 1
        if verdict == "close":
            if not client.closing:
                self.disconnected_rate += 1
                log.warning(
                    "client %s: over its message rate (%s) for too long, disconnecting",
                    client.peer,
                    limits.describe_rate(),
                )
                key = self._slots.get(client.ws)
                if key is not None:
                    self._registry.ban(key)
            self.disconnect(client, CLOSE_RATE_LIMITED, "too many messages")
        elif verdict == "drop_and_tell":
            self.send(
                client,
                ErrorMessage(
                    message=(
                        f"too many messages: {limits.describe_rate(command)} on one"
                        f" connection; this {command} was not carried out"
                    ),
                    command=command,
                ),
            )

    def _reject(self, client: ClientSession, error: ErrorMessage) -> None:
        self.send(client, error)
        cfg = self.config
        now = time.monotonic()
        errors = client.errors
        errors.append(now)
        while errors and now - errors[0] > cfg.abuse_window_s:
            errors.popleft()
        if len(errors) >= cfg.abuse_errors:
            self.disconnected_abuse += 1
            log.warning(
                "client %s: %d invalid messages in %.0f s, disconnecting",
                client.peer,
                len(errors),
                cfg.abuse_window_s,
            )
            self.disconnect(client, CLOSE_POLICY, "too many invalid messages")


def _sid(auth: AuthResult) -> str | None:
    sid = auth.claims.get("sid")
    return sid if isinstance(sid, str) and sid else None


def _reference(col_rad: np.ndarray) -> np.ndarray | None:
    """A reference channel in degrees, or None when no task is loaded (all NaN).

    None lets ``encode_samples`` write ``[null, ...]`` directly instead of
    mapping every NaN to None in a Python loop: between tasks (most of the
    time) that is most of the encoding cost, and GIL time the tick can feel.
    """
    if col_rad.size and np.isnan(col_rad).all():
        return None
    out: np.ndarray = np.degrees(col_rad)
    return out


def _write_frame_to_all(connections: list[ServerConnection], payload: bytes) -> None:
    """Write one text message to many connections now, serialising the frame once.

    This is what ``websockets.broadcast`` does, minus the per-connection
    ``Frame.serialize``: with no extensions (compression is off) a server's
    frame is the same bytes for every connection, so it is built once and
    handed to each transport. Per connection that leaves a state check and a
    ``transport.write`` (whose syscall releases the GIL): the fan-out of 20
    clients holds the GIL for tens of µs instead of hundreds, which is what
    the tick thread would otherwise wait for. A connection that is not
    plainly OPEN (closing, or with an extension negotiated) goes through
    ``broadcast``, which does the checks and framing itself.
    """
    frame: bytes | None = None
    slow: list[ServerConnection] = []
    for ws in connections:
        proto = ws.protocol
        if (
            proto.state is State.OPEN
            and not proto.extensions
            and not proto.expect_continuation_frame
            and not proto.writes
        ):
            if frame is None:
                frame = Frame(Opcode.TEXT, payload).serialize(mask=False, extensions=[])
            ws.transport.write(frame)
        else:
            slow.append(ws)
    if slow:
        broadcast(slow, payload, text=True)


#: Stands for "several Origin headers": in no allow-list, and refused with a plain 403.
_MULTIPLE_ORIGINS = "\x00multiple"


def _origin(headers: Headers) -> str | None:
    values = headers.get_all("Origin")
    if not values:
        return None
    # Several Origin headers is not something a browser sends: treat as
    # disallowed by returning a value no allow-list contains.
    return values[0] if len(values) == 1 else _MULTIPLE_ORIGINS


def _close_reason(text: str) -> str:
    """A close reason within RFC 6455's 123 bytes (UTF-8), cut on a character boundary."""
    raw = text.encode("utf-8")
    if len(raw) <= 123:
        return text
    return raw[:120].decode("utf-8", "ignore") + "…"
