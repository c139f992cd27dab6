"""Websocket limits: how many connections, and how many messages per connection.

Pure policy (no I/O, an injected clock), called by
:class:`gateway.stream.server.StreamServer` at two points:

* the opening handshake asks :class:`ConnectionRegistry` for a slot
  (:meth:`~ConnectionRegistry.admit`): at most ``max_connections`` open
  connections per gateway and ``max_connections_per_address`` per client
  address; an extra one is refused with HTTP **503** (gateway full) or
  **429** (this address has too many) before any websocket state exists,
  so it costs the accepted connections nothing;
* every *valid* client message asks its connection's :class:`MessageLimiter`
  (:meth:`~MessageLimiter.check`): a token bucket of ``message_burst``
  messages refilled at ``message_rate_per_s``. Over the limit a message is
  dropped and the client gets one ``error`` (at most one a second); a
  connection that goes on sending over its limit (``overflow_close`` messages
  over the limit within ``overflow_window_s``) is closed with
  :data:`CLOSE_RATE_LIMITED`, and its address is refused (429) for
  ``overflow_ban_s``, so a flooder cannot buy a fresh burst by reconnecting.
  An ``estop`` is never dropped: it is carried out whatever the bucket holds
  (and counted like any other message). The :data:`CONTROL_COMMANDS`
  (``set_mode``, ``reset``, ``start_protocol``…, each broadcast to every viewer
  or starting work) have a budget of their own: 10 at once, 2 a second.

Why these numbers: the browser's simulator view sends ``limb_input`` at
50 Hz while a key or the pointer is held (frontend/src/live/input.ts), so the
sustained 100 per second is twice what the real UI sends, and a burst of 200
absorbs four seconds of it arriving at once after a network stall. Beyond
that a connection only costs the gateway process (the one the 1 kHz tick
thread lives in) a command per message; see bench/bench_ws_limits.py.

The client address is the TCP peer's. The gateway is meant for loopback or
the clinic's LAN; behind a reverse proxy every browser shares the proxy's
address, so raise ``DUET_GATEWAY_WS_MAX_PER_ADDRESS`` to the total there
(docs/websocket-protocol.md §4.9).
"""

from __future__ import annotations

import http
import ipaddress
import math
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, Literal

__all__ = [
    "CLOSE_RATE_LIMITED",
    "CONTROL_COMMANDS",
    "ConnectionRefused",
    "ConnectionRegistry",
    "MessageLimiter",
    "StreamLimits",
    "TokenBucket",
    "Verdict",
    "address_key",
]

#: Close code for a connection that kept sending over its message rate
#: (private-use range: 4000 + HTTP 429, like 4403 for a refused origin).
CLOSE_RATE_LIMITED = 4429

Verdict = Literal["ok", "drop", "drop_and_tell", "close"]

#: Commands that change what the rig does or what every viewer is shown (each
#: one is broadcast to all of them, or starts work): people send them with a
#: click, so they get a budget of their own, far below the stream of
#: ``limb_input`` and ``ping``.
CONTROL_COMMANDS = frozenset(
    {
        "start_protocol",
        "pause",
        "resume",
        "stop",
        "set_mode",
        "set_driver",
        "reset",
        "rom_check_start",
        "rom_check_capture",
        "rom_check_cancel",
    }
)


@dataclass(frozen=True)
class StreamLimits:
    """The limits (defaults are the documented ones; settings in gateway/settings.py)."""

    #: Open websocket connections per gateway (0: no limit).
    max_connections: int = 64
    #: Open connections per client address (0: no limit).
    max_connections_per_address: int = 8
    #: Sustained valid messages per second per connection (0: no limit).
    message_rate_per_s: float = 100.0
    #: Messages a connection may send at once before the rate applies.
    message_burst: int = 200
    #: The budget of :data:`CONTROL_COMMANDS` (per connection, 0: no own limit).
    control_rate_per_s: float = 2.0
    control_burst: int = 10
    #: Messages over the limit within ``overflow_window_s`` that close the connection.
    overflow_close: int = 200
    overflow_window_s: float = 10.0
    #: At most one "too many messages" ``error`` per connection this often.
    overflow_error_interval_s: float = 1.0
    #: After a 4429 close, new connections from that address are refused (429)
    #: this long, so reconnecting does not buy a fresh burst every time. Only
    #: with a per-address cap (behind a proxy, where that cap is off, every
    #: browser shares one address and none is refused for another's flood).
    overflow_ban_s: float = 10.0
    #: At most one ``limb_input`` per connection this often reaches the gateway
    #: (the newest; 0: every one). The browser sends 50 Hz
    #: (frontend/src/live/input.ts), so its own are not held.
    limb_input_spacing_s: float = 0.018

    def __post_init__(self) -> None:
        for name in (
            "max_connections",
            "max_connections_per_address",
            "message_burst",
            "control_burst",
            "overflow_close",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in (
            "message_rate_per_s",
            "control_rate_per_s",
            "overflow_window_s",
            "overflow_error_interval_s",
            "overflow_ban_s",
            "limb_input_spacing_s",
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
        if self.message_rate_per_s > 0 and self.message_burst < 1:
            raise ValueError("message_burst must be >= 1 when message_rate_per_s is set")
        if self.control_rate_per_s > 0 and self.control_burst < 1:
            raise ValueError("control_burst must be >= 1 when control_rate_per_s is set")

    @property
    def rate_limited(self) -> bool:
        return self.message_rate_per_s > 0

    def describe_rate(self, command: str = "") -> str:
        if command in CONTROL_COMMANDS and self.control_rate_per_s > 0:
            return (
                f"at most {self.control_rate_per_s:g} {', '.join(sorted(CONTROL_COMMANDS))} "
                f"a second (bursts of {self.control_burst})"
            )
        return (
            f"at most {self.message_rate_per_s:g} messages a second "
            f"(bursts of {self.message_burst})"
        )


# ------------------------------------------------------------------ messages
class TokenBucket:
    """``capacity`` tokens, refilled continuously at ``rate_per_s``; ``clock`` in seconds."""

    def __init__(
        self, rate_per_s: float, capacity: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        if rate_per_s <= 0 or capacity < 1:
            raise ValueError("a token bucket needs rate_per_s > 0 and capacity >= 1")
        self.rate_per_s = rate_per_s
        self.capacity = float(capacity)
        self._clock = clock
        self._tokens = float(capacity)
        self._stamp = clock()

    @property
    def tokens(self) -> float:
        self._refill()
        return self._tokens

    def _refill(self) -> None:
        now = self._clock()
        elapsed = now - self._stamp
        self._stamp = now
        if elapsed > 0:  # a clock that steps back refills nothing
            self._tokens = min(self.capacity, self._tokens + elapsed * self.rate_per_s)

    def take(self) -> bool:
        """Take one token; False (and nothing taken) when there is none."""
        self._refill()
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


class MessageLimiter:
    """One connection's message budget; see the module docstring for the policy."""

    def __init__(self, limits: StreamLimits, clock: Callable[[], float] = time.monotonic) -> None:
        self.limits = limits
        self._clock = clock
        self._bucket = (
            TokenBucket(limits.message_rate_per_s, limits.message_burst, clock)
            if limits.rate_limited
            else None
        )
        self._control = (
            TokenBucket(limits.control_rate_per_s, limits.control_burst, clock)
            if limits.control_rate_per_s > 0
            else None
        )
        self._window_start: float | None = None
        self._window_count = 0
        self._last_told: float | None = None
        #: Messages over the limit: dropped, or (an e-stop) carried out anyway.
        self.over_limit = 0
        self.dropped = 0

    def check(self, command: str = "") -> Verdict:
        """What to do with the next valid message, of type ``command``.

        ``ok``: carry it out. ``drop``: drop it silently (the client was told
        less than a second ago). ``drop_and_tell``: drop it and send one
        ``error``. ``close``: it persisted; drop it and close with
        :data:`CLOSE_RATE_LIMITED`. An e-stop is always ``ok`` (it still
        counts as a message, and over the limit towards closing). A
        :data:`CONTROL_COMMANDS` member draws on the control budget instead.
        """
        estop = command == "estop"
        bucket = self._control if command in CONTROL_COMMANDS else self._bucket
        if bucket is None or bucket.take():
            return "ok"
        self.over_limit += 1
        now = self._clock()
        lim = self.limits
        if self._window_start is None or now - self._window_start > lim.overflow_window_s:
            self._window_start, self._window_count = now, 0
        self._window_count += 1
        persisted = lim.overflow_close > 0 and self._window_count >= lim.overflow_close
        if estop:
            return "ok"
        self.dropped += 1
        if persisted:
            return "close"
        if self._last_told is None or now - self._last_told >= lim.overflow_error_interval_s:
            self._last_told = now
            return "drop_and_tell"
        return "drop"

    @property
    def persisted(self) -> bool:
        """The last message over the limit reached ``overflow_close`` in the window."""
        lim = self.limits
        return lim.overflow_close > 0 and self._window_count >= lim.overflow_close


# --------------------------------------------------------------- connections
class ConnectionRefused(Exception):
    """No slot: refuse the handshake with ``status`` (``reason`` for the log and body)."""

    def __init__(self, status: http.HTTPStatus, reason: str) -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason


def address_key(host: str | None) -> str:
    """The address a connection counts against: its IP, IPv4-mapped IPv6 as IPv4."""
    if not host:
        return "?"
    try:
        addr = ipaddress.ip_address(host.split("%", 1)[0])
    except ValueError:
        return host
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        return str(addr.ipv4_mapped)
    return str(addr)


class ConnectionRegistry:
    """Open connections by address, with the caps of :class:`StreamLimits`.

    A slot is taken at the handshake (:meth:`admit`, before the 101 is sent,
    so a hundred simultaneous handshakes cannot all slip through) and given
    back when the connection ends (:meth:`release`). A handshake that fails
    after being admitted never reaches the handler that would release it:
    ``is_closed`` tells the registry such a connection is gone, and slots of
    closed connections are reclaimed whenever a cap is reached.
    """

    def __init__(
        self,
        limits: StreamLimits,
        is_closed: Callable[[Any], bool] = lambda _conn: False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.limits = limits
        self._is_closed = is_closed
        self._clock = clock
        self._by_address: dict[str, set[Hashable]] = {}
        #: Address -> until when (clock) it is refused after a 4429 close.
        self._banned: dict[str, float] = {}
        self._count = 0
        self.refused_total = 0
        self.refused_per_address = 0
        self.refused_banned = 0

    def __len__(self) -> int:
        return self._count

    def count(self, address: str) -> int:
        return len(self._by_address.get(address, ()))

    def admit(self, conn: Hashable, host: str | None) -> str:
        """Take a slot for ``conn`` from ``host``; returns its address key.

        Raises :class:`ConnectionRefused` (503: the gateway has
        ``max_connections`` open; 429: this address has
        ``max_connections_per_address``).
        """
        key = address_key(host)
        lim = self.limits
        if self._banned:
            until = self._banned.get(key)
            now = self._clock()
            for addr, end in list(self._banned.items()):
                if end <= now:
                    del self._banned[addr]
            if until is not None and until > now:
                self.refused_banned += 1
                raise ConnectionRefused(
                    http.HTTPStatus.TOO_MANY_REQUESTS,
                    f"{key} was closed for sending too many messages; "
                    f"retry in {math.ceil(until - now)} s",
                )
        if self._full(key):
            self._reclaim()
        if lim.max_connections and self._count >= lim.max_connections:
            self.refused_total += 1
            raise ConnectionRefused(
                http.HTTPStatus.SERVICE_UNAVAILABLE,
                f"this gateway has {lim.max_connections} open connections, its limit",
            )
        if lim.max_connections_per_address and self.count(key) >= lim.max_connections_per_address:
            self.refused_per_address += 1
            raise ConnectionRefused(
                http.HTTPStatus.TOO_MANY_REQUESTS,
                f"{key} has {lim.max_connections_per_address} open connections, the limit "
                "per address",
            )
        conns = self._by_address.setdefault(key, set())
        if conn not in conns:
            conns.add(conn)
            self._count += 1
        return key

    def ban(self, key: str) -> None:
        """Refuse ``key`` for ``overflow_ban_s`` (it was closed with 4429)."""
        lim = self.limits
        if lim.max_connections_per_address and lim.overflow_ban_s > 0:
            self._banned[key] = self._clock() + lim.overflow_ban_s

    def release(self, conn: Hashable, key: str) -> None:
        """Give the slot back (idempotent)."""
        conns = self._by_address.get(key)
        if conns is None or conn not in conns:
            return
        conns.discard(conn)
        self._count -= 1
        if not conns:
            del self._by_address[key]

    def _full(self, key: str) -> bool:
        lim = self.limits
        return bool(
            (lim.max_connections and self._count >= lim.max_connections)
            or (
                lim.max_connections_per_address
                and self.count(key) >= lim.max_connections_per_address
            )
        )

    def _reclaim(self) -> None:
        for key, conns in list(self._by_address.items()):
            for conn in [c for c in conns if self._is_closed(c)]:
                self.release(conn, key)
