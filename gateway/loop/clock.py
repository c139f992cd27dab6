"""Injectable clocks for the tick loop (DESIGN §1: "the gateway owns time").

``WallClock`` paces a real run; ``FakeClock`` lets tests drive time by hand so
timing logic is tested without ever asserting on wall-clock durations.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "FakeClock", "WallClock"]


@runtime_checkable
class Clock(Protocol):
    """Monotonic seconds and an absolute sleep."""

    def now(self) -> float: ...

    def sleep_until(self, t_s: float) -> None: ...


class WallClock:
    """``time.perf_counter`` (CLOCK_MONOTONIC on Linux) with an absolute sleep.

    ``spin_s``: the last part of each wait is spent polling instead of in
    ``time.sleep``, trading CPU for wake-up precision (default 0: on 2 shared
    cores a spinning tick thread would steal the other processes' time).
    """

    __slots__ = ("_spin",)

    def __init__(self, spin_s: float = 0.0) -> None:
        if spin_s < 0.0:
            raise ValueError(f"spin_s must be >= 0, got {spin_s}")
        self._spin = spin_s

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, t_s: float) -> None:
        remaining = t_s - time.perf_counter()
        if remaining > self._spin:
            time.sleep(remaining - self._spin)
        if self._spin > 0.0:
            while time.perf_counter() < t_s:
                pass


class FakeClock:
    """Manual clock: ``sleep_until`` jumps forward, ``advance`` simulates work or a stall."""

    __slots__ = ("sleeps", "t")

    def __init__(self, t0_s: float = 0.0) -> None:
        self.t = t0_s
        self.sleeps = 0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        self.sleeps += 1
        if t_s > self.t:
            self.t = t_s

    def advance(self, dt_s: float) -> None:
        if dt_s < 0.0:
            raise ValueError("a clock cannot go backwards")
        self.t += dt_s
