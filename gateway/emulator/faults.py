"""Fault injection on the emulator's serial link (seeded, so a run repeats).

Applied by the pty shell to the wire, never to the firmware logic, so the
host sees exactly what a noisy cable or a flaky USB hub would give it:

* ``garbage(n)`` — a burst of ``n`` random bytes before the next frame (it
  glues onto that frame, so the frame is lost and counted; zeros inside the
  burst make more rejected blocks);
* ``flip(n)`` — one random bit flipped in each of the next ``n`` SENSOR frames
  (delimiter included: a flipped delimiter glues two frames together);
* ``drop(n)`` — the next ``n`` SENSOR frames are not sent (their seq is used
  up, so the host counts a gap);
* ``rx_flip(n)`` — one random bit flipped in each of the next ``n`` chunks
  received from the host (the firmware's own rx counters and watchdog see it).
"""

from __future__ import annotations

import random

from gateway.rig.serial.codec import Frame, SensorFrame, encode

__all__ = ["FaultInjector"]


class FaultInjector:
    """Pending wire faults and what was injected so far (``stats``)."""

    def __init__(self, seed: int = 0) -> None:
        self._rng = random.Random(seed ^ 0x5EED)
        self._garbage: list[int] = []
        self._flip = 0
        self._drop = 0
        self._rx_flip = 0
        self.garbage_bursts = 0
        self.garbage_bytes = 0
        self.flipped_frames = 0
        self.dropped_frames = 0
        self.rx_flipped = 0

    def garbage(self, n: int) -> None:
        if n > 0:
            self._garbage.append(n)

    def flip(self, n: int) -> None:
        self._flip += max(0, n)

    def drop(self, n: int) -> None:
        self._drop += max(0, n)

    def rx_flip(self, n: int) -> None:
        self._rx_flip += max(0, n)

    def clear(self) -> None:
        """Cancel every pending fault."""
        self._garbage.clear()
        self._flip = self._drop = self._rx_flip = 0

    @property
    def idle(self) -> bool:
        return not (self._garbage or self._flip or self._drop or self._rx_flip)

    def stats(self) -> dict[str, int]:
        return {
            "garbage_bursts": self.garbage_bursts,
            "garbage_bytes": self.garbage_bytes,
            "flipped_frames": self.flipped_frames,
            "dropped_frames": self.dropped_frames,
            "rx_flipped": self.rx_flipped,
            "pending_drop": self._drop,
            "pending_flip": self._flip,
        }

    def tx(self, frames: list[Frame]) -> bytes:
        """Wire bytes of ``frames`` with the pending faults applied."""
        out = bytearray()
        rng = self._rng
        while self._garbage:
            n = self._garbage.pop(0)
            out += rng.randbytes(n)
            self.garbage_bursts += 1
            self.garbage_bytes += n
        for f in frames:
            wire = encode(f)
            if type(f) is SensorFrame:
                if self._drop:
                    self._drop -= 1
                    self.dropped_frames += 1
                    continue
                if self._flip:
                    self._flip -= 1
                    self.flipped_frames += 1
                    b = bytearray(wire)
                    b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
                    wire = bytes(b)
            out += wire
        return bytes(out)

    def rx(self, data: bytes) -> bytes:
        """Received bytes with a pending rx bit flip applied."""
        if not data or not self._rx_flip:
            return data
        self._rx_flip -= 1
        self.rx_flipped += 1
        b = bytearray(data)
        b[self._rng.randrange(len(b))] ^= 1 << self._rng.randrange(8)
        return bytes(b)
