"""Frames between the gateway and its websocket process (sans-I/O framing).

One frame is ``<u32 head length><u32 body length><head><body>``: ``head`` is
a small JSON object with at least ``"op"``; ``body`` is opaque bytes (an
already-encoded websocket message, passed through without being parsed or
re-escaped, so a 150 kB reference band costs the gateway one ``write``).

Both ends are our own processes, but a frame is still checked: a bad length,
head or ``op`` raises :class:`IpcError` naming what is wrong, and the reader
treats that as the other side being broken (it closes the channel).
"""

from __future__ import annotations

import asyncio
import json
import struct
from typing import Any

__all__ = ["MAX_BODY_BYTES", "MAX_HEAD_BYTES", "IpcError", "encode_frame", "read_frame"]

_PREFIX = struct.Struct("<II")
MAX_HEAD_BYTES = 64 * 1024
#: Large enough for the biggest message we relay (a long task's reference band).
MAX_BODY_BYTES = 16 * 1024 * 1024


class IpcError(ValueError):
    """A frame from the other process that cannot be right."""


def encode_frame(op: str, head: dict[str, Any] | None = None, body: bytes = b"") -> bytes:
    fields = {"op": op} if head is None else {"op": op, **head}
    raw = json.dumps(fields, separators=(",", ":")).encode()
    if len(raw) > MAX_HEAD_BYTES:
        raise IpcError(f"frame head for {op!r} is {len(raw)} bytes (max {MAX_HEAD_BYTES})")
    if len(body) > MAX_BODY_BYTES:
        raise IpcError(f"frame body for {op!r} is {len(body)} bytes (max {MAX_BODY_BYTES})")
    return _PREFIX.pack(len(raw), len(body)) + raw + body


def decode_head(raw: bytes) -> dict[str, Any]:
    try:
        head = json.loads(raw)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise IpcError(f"frame head is not JSON: {exc}") from None
    if not isinstance(head, dict) or not isinstance(head.get("op"), str):
        raise IpcError("frame head must be an object with a string 'op'")
    return head


async def read_frame(reader: asyncio.StreamReader) -> tuple[dict[str, Any], bytes] | None:
    """The next frame, or None at a clean end of stream (the other side closed)."""
    try:
        prefix = await reader.readexactly(_PREFIX.size)
    except asyncio.IncompleteReadError as exc:
        if exc.partial:
            raise IpcError("stream ended inside a frame prefix") from None
        return None
    n_head, n_body = _PREFIX.unpack(prefix)
    if n_head > MAX_HEAD_BYTES or n_body > MAX_BODY_BYTES:
        raise IpcError(f"frame lengths out of range (head {n_head}, body {n_body})")
    try:
        raw = await reader.readexactly(n_head + n_body)
    except asyncio.IncompleteReadError:
        raise IpcError("stream ended inside a frame") from None
    return decode_head(raw[:n_head]), raw[n_head:]
