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

Layout (32 bytes, four aligned 8-byte cells, native byte order — the two
processes are on one machine)::

    0   u64  seq     seqlock: odd while a write is in progress, even when stable
    8   u64  count   number of inputs written so far (0: none yet)
    16  u64  kind    1 = position (rad), 2 = velocity (rad/s)
    24  f64  value   the angle (rad) or the angular velocity (rad/s)

One writer (the websocket process's event loop) and one reader (the tick
thread). The writer makes ``seq`` odd, writes the payload, makes ``seq``
even again; the reader reads ``seq``, the payload, ``seq`` again, and takes
the payload only when both reads are equal and even (else the writer was
inside a write: it retries a few times and otherwise keeps what it had —
the next tick reads again). Every cell is read and written through a
``memoryview`` cast to ``Q``/``d``: one aligned 8-byte load or store each,
which x86-64 and ARM64 keep whole. Not ``struct.pack_into``: it clears the
field and then writes it byte by byte, so a reader could see ``seq`` pass
through 0 (even) in the middle of a write — a torn read the test in
tests/gateway/stream/test_limb_slot.py caught. CPython offers no memory fences; x86
keeps stores in order and loads in order, so the seqlock holds there; on a
weakly ordered CPU a torn payload could in principle pass once (a tick's
worth of a mix of two validated inputs, never an unvalidated one).
"""

from __future__ import annotations

import math
import mmap
import os
from typing import Any, Final

__all__ = ["KIND_POSITION", "KIND_VELOCITY", "SLOT_BYTES", "LimbSlot"]

SLOT_BYTES: Final = 32
KIND_POSITION: Final = 1
KIND_VELOCITY: Final = 2
#: Reads the tick tries before keeping the input it had (never a wait).
READ_TRIES: Final = 3


class LimbSlot:
    """A seqlocked slot over ``buf`` (any writable buffer of ≥ 32 bytes)."""

    def __init__(self, buf: mmap.mmap | bytearray, *, fd: int | None = None) -> None:
        if len(buf) < SLOT_BYTES:
            raise ValueError(f"limb slot buffer is {len(buf)} bytes (needs {SLOT_BYTES})")
        self.buf = buf
        self.fd = fd
        self._mv = memoryview(buf)[:SLOT_BYTES]
        self._q: Any = self._mv.cast("Q")  # seq, count, kind, (value's bits)
        self._d: Any = self._mv.cast("d")  # [3] = value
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
        for view in (self._q, self._d, self._mv):
            view.release()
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
        q = self._q
        seq = q[0]
        if seq & 1:  # a writer died mid-write: finish its odd phase
            seq += 1
        q[0] = seq + 1
        self._count += 1
        q[1] = self._count
        q[2] = kind
        self._d[3] = float(value)
        q[0] = seq + 2
        return self._count

    # ------------------------------------------------------------------- reader
    def read(self) -> tuple[int, int, float] | None:
        """(count, kind, value) of the newest input; None when every try met a
        write in progress (the caller keeps what it had). Never blocks."""
        q, d = self._q, self._d
        for _ in range(READ_TRIES):
            s1 = q[0]
            if s1 & 1:
                continue
            count, kind, value = q[1], q[2], d[3]
            if q[0] == s1:
                return count, kind, value
        return None

    def read_count(self) -> int:
        """The count of the newest input (0 when there is none yet)."""
        got = self.read()
        return 0 if got is None else got[0]
