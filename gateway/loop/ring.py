"""Preallocated single-writer ring of 1 kHz tick records (DESIGN §1).

The tick thread writes one row per tick into per-channel ``array.array``
buffers (item assignment of a Python float is the cheapest store available
without numpy scalar overhead) and then bumps ``count``. Readers on other
threads (websocket fan-out, task recorder) take zero-copy numpy views of the
same buffers and copy out the rows they have not seen yet; a seqlock-style
re-check of ``count`` after the copy discards rows the writer may have
overwritten meanwhile, so a slow reader loses old rows, never reads torn ones,
and never slows the writer (no lock is shared).
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, fields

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
    """Fixed-capacity ring; ``arrays[name][row % capacity]`` holds a channel."""

    def __init__(self, capacity: int = 1 << 16) -> None:
        if capacity < 2:
            raise ValueError(f"capacity must be >= 2, got {capacity}")
        self.capacity = capacity
        self.arrays: dict[str, array[float] | array[int]] = {}
        self._views: dict[str, np.ndarray] = {}
        for name, code in CHANNELS.items():
            buf = array(code, bytes(8 * capacity))
            self.arrays[name] = buf
            self._views[name] = np.frombuffer(buf, dtype=np.float64 if code == "d" else np.int64)
        #: Rows written so far (monotonic); the writer bumps it after a row is complete.
        self.count = 0

    # -- writer side (tick thread) ----------------------------------------
    def write(self, record: TickRecord) -> None:
        """Convenience writer (the engine writes the arrays directly for speed)."""
        i = self.count % self.capacity
        for name in CHANNELS:
            self.arrays[name][i] = getattr(record, name)
        self.count += 1

    # -- reader side (any thread) -----------------------------------------
    def read_since(self, cursor: int, max_rows: int | None = None) -> RingChunk:
        """Copy rows from ``cursor`` to the newest; pass ``chunk.stop`` next time."""
        cap = self.capacity
        end = self.count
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
        return TickRecord(**values)  # type: ignore[arg-type]

    @staticmethod
    def structured(chunk: RingChunk) -> np.ndarray:
        """A chunk as one numpy structured array (for recorders/exports)."""
        dtype = [(n, "<f8" if c == "d" else "<i8") for n, c in CHANNELS.items()]
        out = np.empty(len(chunk), dtype=dtype)
        for name in CHANNELS:
            out[name] = chunk.columns[name]
        return out
