"""The newest ``limb_input`` in shared memory: websocket process → tick thread.

Why: a browser driving the simulated limb sends ~50 inputs a second. Carried
to the gateway process over the IPC socket, each one was decoded, parsed and
handled on the gateway's event loop, which shares its GIL with the 1 kHz tick
thread; at that rate the tick's lateness p99 grew 2.4–2.7 × (issue 14,
bench/bench_ws_limits.py). Instead, the websocket process (its own GIL)
validates and authorizes the input and writes it here; the interactive limb
(:mod:`gateway.rig.sim.interactive`) reads the slot once per tick: one
``unpack_from`` and two sequence reads, no lock, no system call, never
blocking.

Layout (32 bytes, little-endian, offsets in bytes)::

    0   u64  seq     seqlock: odd while a write is in progress, even when stable
    8   u64  count   number of inputs written so far (0: none yet)
    16  u32  kind    1 = position (rad), 2 = velocity (rad/s)
    20  u32  (zero)
    24  f64  value   the angle (rad) or the angular velocity (rad/s)

One writer (the websocket process's event loop) and one reader (the tick
thread). The writer makes ``seq`` odd, writes the payload, makes ``seq``
even again; the reader reads ``seq``, the payload, ``seq`` again, and takes
the payload only when both reads are equal and even (else the writer was
inside a write: it retries a few times and otherwise keeps what it had —
the next tick reads again). x86-64 and ARM64 both keep aligned 8-byte stores
whole; CPython offers no memory fences, so on a weakly ordered CPU a torn
payload could in principle pass once (a tick's worth of one stale field of a
validated input, never an unvalidated one).
"""

from __future__ import annotations

import math
import mmap
import os
import struct
from typing import Final

__all__ = ["KIND_POSITION", "KIND_VELOCITY", "SLOT_BYTES", "LimbSlot"]

_SEQ: Final = struct.Struct("<Q")
_PAYLOAD: Final = struct.Struct("<QIId")  # count, kind, pad, value (offset 8)
SLOT_BYTES: Final = _SEQ.size + _PAYLOAD.size  # 32
KIND_POSITION: Final = 1
KIND_VELOCITY: Final = 2
#: Reads the tick tries before keeping the input it had (never a wait).
READ_TRIES: Final = 3


class LimbSlot:
    """A seqlocked slot over ``buf`` (any writable buffer of ≥ 32 bytes)."""

    def __init__(self, buf: mmap.mmap | bytearray | memoryview, *, fd: int | None = None) -> None:
        if len(buf) < SLOT_BYTES:
            raise ValueError(f"limb slot buffer is {len(buf)} bytes (needs {SLOT_BYTES})")
        self.buf = buf
        self.fd = fd
        self._count = 0  # writer side: inputs written by this writer

    # ------------------------------------------------------------ shared memory
    @classmethod
    def create(cls) -> LimbSlot:
        """A new slot in a ``memfd`` (inherited by the websocket process by fd)."""
        fd = os.memfd_create("duet-limb-slot", os.MFD_CLOEXEC)
        os.ftruncate(fd, mmap.PAGESIZE)
        return cls(mmap.mmap(fd, mmap.PAGESIZE), fd=fd)

    @classmethod
    def attach(cls, fd: int) -> LimbSlot:
        """Map the slot the gateway created (the websocket process's end)."""
        slot = cls(mmap.mmap(fd, mmap.PAGESIZE), fd=fd)
        slot._count = slot.read_count()
        return slot

    def close(self) -> None:
        if isinstance(self.buf, mmap.mmap):
            self.buf.close()
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    # ------------------------------------------------------------------- writer
    def write(self, kind: int, value: float) -> int:
        """Publish one input (single writer); returns its count."""
        if kind not in (KIND_POSITION, KIND_VELOCITY):
            raise ValueError(f"limb slot kind must be 1 or 2, got {kind}")
        if not math.isfinite(value):
            raise ValueError("limb slot value must be finite")
        buf = self.buf
        seq = _SEQ.unpack_from(buf, 0)[0]
        if seq & 1:  # a writer died mid-write: finish its odd phase
            seq += 1
        _SEQ.pack_into(buf, 0, seq + 1)
        self._count += 1
        _PAYLOAD.pack_into(buf, 8, self._count, kind, 0, float(value))
        _SEQ.pack_into(buf, 0, seq + 2)
        return self._count

    # ------------------------------------------------------------------- reader
    def read(self) -> tuple[int, int, float] | None:
        """(count, kind, value) of the newest input; None when every try met a
        write in progress (the caller keeps what it had). Never blocks."""
        buf = self.buf
        for _ in range(READ_TRIES):
            s1 = _SEQ.unpack_from(buf, 0)[0]
            if s1 & 1:
                continue
            count, kind, _pad, value = _PAYLOAD.unpack_from(buf, 8)
            if _SEQ.unpack_from(buf, 0)[0] == s1:
                return count, kind, value
        return None

    def read_count(self) -> int:
        """The count of the newest input (0 when there is none yet)."""
        got = self.read()
        return 0 if got is None else got[0]
