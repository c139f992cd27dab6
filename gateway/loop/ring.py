"""Preallocated single-writer ring of 1 kHz tick records (DESIGN §1).

The tick thread writes one row per tick into per-channel buffers (item
assignment of a Python float into a typed memoryview is the cheapest store
available without numpy scalar overhead) and then bumps ``count``. Readers
take zero-copy numpy views of the same buffers and copy out the rows they
have not seen yet; a seqlock-style re-check of ``count`` after the copy
discards rows the writer may have overwritten meanwhile, so a slow reader
loses old rows, never reads torn ones, and never slows the writer (no lock is
shared).

The buffers live in one shared memory file (``memfd``; header = ``count``,
then one block per channel), so a reader may also be another *process*: the
websocket fan-out runs in its own process (:mod:`gateway.stream.process`) and
attaches with :meth:`TickRing.attach`, read-only. The writer stores a row
before it stores ``count``; x86-64 keeps stores in order, and a reader in
another process additionally stays ``settle_rows`` behind the newest row so a
weakly ordered CPU (ARM) has long since made that row visible too.
"""

from __future__ import annotations

import mmap
import os
import weakref
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = ["CHANNELS", "RingChunk", "TickRecord", "TickRing"]


@dataclass(frozen=True, slots=True)
class TickRecord:
    """One tick as published (SI units; torques NaN when no channels fitted).

    ``duty`` / ``e_sup_v`` are what the supervisor let through and the rig
    applied (DESIGN §5, lerobot habit), not what the controller asked for.
    ``flags``: bit0 relay closed, bit1 bridge enabled (as applied), bit2 task
    running, bit3 motion (controller's onset detector), bit4 loop assisted.
    """

    tick: int
    t_s: float
    theta_1_rad: float
    theta_2_rad: float
    omega_1_rad_s: float
    omega_2_rad_s: float
    accel_1_rad_s2: float
    accel_2_rad_s2: float
    current_a: float
    duty: float
    e_sup_v: float
    torque_1_nm: float
    torque_2_nm: float
    theta_ref_rad: float
    omega_ref_rad_s: float
    theta_upper_rad: float
    theta_lower_rad: float
    master: int  # 0 none, 1, 2
    fault_code: int  # gateway.control.safety.FaultCode
    status: int  # rig StatusBits
    flags: int
    lateness_s: float
    #: When the tick read its sample, on the host's monotonic clock (s;
    #: ``time.perf_counter``, CLOCK_MONOTONIC on Linux, the clock liblsl's
    #: ``local_clock`` reads too): what gateway.lsl stamps samples and markers
    #: with. Not engine time: a simulator's ``t_s`` is tick·dt.
    host_t_s: float = 0.0


_INT_CHANNELS = {"tick", "master", "fault_code", "status", "flags"}
#: Channel name → array typecode ('d' float64, 'q' int64), in TickRecord order.
CHANNELS: dict[str, str] = {
    f.name: ("q" if f.name in _INT_CHANNELS else "d") for f in fields(TickRecord)
}

FLAG_RELAY = 1
FLAG_BRIDGE = 2
FLAG_TASK = 4
FLAG_MOVING = 8
FLAG_ASSISTED = 16


@dataclass(frozen=True, slots=True)
class RingChunk:
    """Rows [start, stop) in write order; ``dropped`` rows were lost to overwrite."""

    start: int
    stop: int
    dropped: int
    columns: dict[str, np.ndarray]

    def __len__(self) -> int:
        return self.stop - self.start


class TickRing:
    """Fixed-capacity ring; ``arrays[name][row % capacity]`` holds a channel.

    ``TickRing(capacity)`` creates the shared buffers (the writer's side);
    :meth:`attach` maps them read-only in another process from :attr:`fd`.
    """

    _HEADER_BYTES = 64  # count (int64), then padding to a cache line

    def __init__(self, capacity: int = 1 << 16, *, _attach_fd: int | None = None) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.capacity = capacity
        size = self.size_bytes(capacity)
        if _attach_fd is None:
            fd = os.memfd_create("duet-tick-ring", os.MFD_CLOEXEC)
            os.ftruncate(fd, size)  # zero-filled
            self._mm = mmap.mmap(fd, size)
        else:
            fd = _attach_fd
            self._mm = mmap.mmap(fd, size, access=mmap.ACCESS_READ)
        # Fault every page in now (zeros in the writer, a read in a reader):
        # the ring's memory is then resident from the start, so a process's
        # RSS stays flat while the ring fills instead of growing by 11 MiB
        # over its first minute, and no tick pays a page fault.
        pages = np.frombuffer(self._mm, dtype=np.uint8)[:: mmap.PAGESIZE]
        if _attach_fd is None:
            pages[:] = 0
        else:
            int(pages.sum())
        del pages
        #: File descriptor of the shared buffers (for :meth:`attach` in a child
        #: process); closed when this ring is garbage-collected.
        self.fd = fd
        weakref.finalize(self, os.close, fd)
        buf = memoryview(self._mm)
        self._count_cell = buf[: self._HEADER_BYTES].cast("q")
        self.arrays: dict[str, Any] = {}
        self._views: dict[str, np.ndarray] = {}
        offset = self._HEADER_BYTES
        for name, code in CHANNELS.items():
            block = buf[offset : offset + 8 * capacity]
            self.arrays[name] = block.cast("d") if code == "d" else block.cast("q")
            self._views[name] = np.frombuffer(block, dtype=np.float64 if code == "d" else np.int64)
            offset += 8 * capacity

    @classmethod
    def size_bytes(cls, capacity: int) -> int:
        return cls._HEADER_BYTES + 8 * capacity * len(CHANNELS)

    @classmethod
    def attach(cls, fd: int, capacity: int) -> TickRing:
        """Map a ring another process created (read-only; ``write`` raises)."""
        return cls(capacity, _attach_fd=fd)

    @property
    def count(self) -> int:
        """Rows written so far (monotonic); the writer bumps it after a row is complete."""
        return int(self._count_cell[0])

    @count.setter
    def count(self, value: int) -> None:
        self._count_cell[0] = value

    @property
    def count_cell(self) -> memoryview:
        """The shared ``count`` as a one-item int64 view (the engine's fast path)."""
        return self._count_cell

    # -- writer side (tick thread) ----------------------------------------
    def write(self, record: TickRecord) -> None:
        """Convenience writer (the engine writes the arrays directly for speed)."""
        i = self.count % self.capacity
        for name in CHANNELS:
            self.arrays[name][i] = getattr(record, name)
        self.count += 1

    # -- reader side (any thread) -----------------------------------------
    def read_since(
        self, cursor: int, max_rows: int | None = None, settle_rows: int = 0
    ) -> RingChunk:
        """Copy rows from ``cursor`` to the newest; pass ``chunk.stop`` next time.

        ``settle_rows``: leave the newest rows for the next read (a reader in
        another process; see the module docstring).
        """
        cap = self.capacity
        end = max(0, self.count - settle_rows)
        start = max(cursor, end - cap + 1)
        if max_rows is not None and end - start > max_rows:
            end = start + max_rows
        cols: dict[str, np.ndarray] = {}
        if end > start:
            a, b = start % cap, end % cap
            for name, view in self._views.items():
                cols[name] = view[a:b].copy() if a < b else np.concatenate((view[a:], view[:b]))
        # Seqlock re-check: rows the writer reached while we copied (and the
        # one it may be writing now) are no longer trustworthy.
        oldest_valid = self.count - cap + 1
        if start < oldest_valid:
            cut = min(oldest_valid, end) - start
            cols = {k: v[cut:] for k, v in cols.items()}
            start += cut
        if not cols:
            cols = {n: self._views[n][:0].copy() for n in self._views}
        return RingChunk(
            start=start, stop=max(start, end), dropped=max(0, start - cursor), columns=cols
        )

    def latest(self) -> TickRecord | None:
        """The newest complete row, or None before the first tick."""
        n = self.count
        if n == 0:
            return None
        i = (n - 1) % self.capacity
        values = {name: self.arrays[name][i] for name in CHANNELS}
        return TickRecord(**values)

    @staticmethod
    def structured(chunk: RingChunk) -> np.ndarray:
        """A chunk as one numpy structured array (for recorders/exports)."""
        dtype = [(n, "<f8" if c == "d" else "<i8") for n, c in CHANNELS.items()]
        out = np.empty(len(chunk), dtype=dtype)
        for name in CHANNELS:
            out[name] = chunk.columns[name]
        return out
