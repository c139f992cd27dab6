"""Tick scheduling and overrun accounting (DESIGN §1 "who paces the loop").

Three ways to pace the same tick function:

* ``SELF_CLOCKED`` — the simulator: the gateway's clock releases tick k at
  t0 + k·period; each tick advances simulated time by exactly one period.
* ``DEVICE_CLOCKED`` — a real rig: the rig's frames pace the loop; the tick's
  ``read()`` blocks until a frame arrives, the scheduler never sleeps.
* ``FAST`` — un-paced, for tests and batch simulation.

Overruns (self-clocked): when a tick ends after the next release time, the
releases that have already passed are *skipped* and counted, and the loop
re-aligns to the original phase (as ros2_control Jazzy does). They are never
replayed as a catch-up burst: simulated time then simply runs behind wall time
by the skipped periods. Every tick's lateness (start − release) goes into a
histogram and a ring of recent values for percentiles.
"""

from __future__ import annotations

import enum
import math
import threading
from array import array
from bisect import bisect_right
from collections.abc import Callable

import numpy as np

from contracts.defaults import TICK_S
from gateway.loop.clock import Clock, WallClock

__all__ = ["LATENESS_BINS_US", "LoopMode", "OverrunStats", "Scheduler"]

#: Upper edges (µs) of the lateness histogram bins; the last bin is open.
LATENESS_BINS_US: tuple[float, ...] = (
    10.0,
    20.0,
    50.0,
    100.0,
    200.0,
    500.0,
    1000.0,
    2000.0,
    5000.0,
    10000.0,
    50000.0,
)


class LoopMode(enum.StrEnum):
    SELF_CLOCKED = "self-clocked"
    DEVICE_CLOCKED = "device-clocked"
    FAST = "fast"


class OverrunStats:
    """Counts, lateness histogram and a ring of recent lateness values.

    Written only by the tick thread; readers on other threads get slightly
    stale but consistent-enough numbers (plain ints and floats under the GIL).
    """

    __slots__ = (
        "_edges_s",
        "_recent",
        "_recent_n",
        "hist",
        "max_lateness_s",
        "overruns",
        "skipped",
        "ticks",
    )

    def __init__(self, recent_capacity: int = 1 << 16) -> None:
        self._edges_s = [e * 1e-6 for e in LATENESS_BINS_US]
        self.hist = [0] * (len(LATENESS_BINS_US) + 1)
        self._recent = array("d", bytes(8 * recent_capacity))
        self._recent_n = 0
        self.ticks = 0
        self.overruns = 0
        self.skipped = 0
        self.max_lateness_s = 0.0

    def reset(self) -> None:
        for k in range(len(self.hist)):
            self.hist[k] = 0
        self._recent_n = 0
        self.ticks = self.overruns = self.skipped = 0
        self.max_lateness_s = 0.0

    def record(self, lateness_s: float) -> None:
        self.ticks += 1
        self.hist[bisect_right(self._edges_s, lateness_s)] += 1
        if lateness_s > self.max_lateness_s:
            self.max_lateness_s = lateness_s
        rec = self._recent
        rec[self._recent_n % len(rec)] = lateness_s
        self._recent_n += 1

    def recent(self) -> np.ndarray:
        """Copy of the retained lateness values (s), oldest first."""
        cap = len(self._recent)
        n = self._recent_n
        buf = np.frombuffer(self._recent, dtype=np.float64)
        if n <= cap:
            return buf[:n].copy()
        i = n % cap
        return np.concatenate((buf[i:], buf[:i]))

    def percentile_s(self, q: float) -> float:
        r = self.recent()
        return float(np.percentile(r, q)) if r.size else 0.0

    def to_dict(self) -> dict[str, object]:
        """Summary for logs and JSON (µs at the edge)."""
        labels = [f"<={e:g}us" for e in LATENESS_BINS_US] + [f">{LATENESS_BINS_US[-1]:g}us"]
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "lateness_p50_us": self.percentile_s(50) * 1e6,
            "lateness_p99_us": self.percentile_s(99) * 1e6,
            "lateness_max_us": self.max_lateness_s * 1e6,
            "lateness_hist": dict(zip(labels, self.hist, strict=True)),
        }


TickFn = Callable[[float], object]


class Scheduler:
    """Runs ``tick(lateness_s)`` paced by ``mode``; see the module docstring."""

    def __init__(
        self,
        period_s: float = TICK_S,
        mode: LoopMode = LoopMode.FAST,
        clock: Clock | None = None,
        stats: OverrunStats | None = None,
    ) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_s = float(period_s)
        self.mode = LoopMode(mode)
        self.clock: Clock = clock if clock is not None else WallClock()
        self.stats = stats if stats is not None else OverrunStats()

    def run(
        self,
        tick: TickFn,
        *,
        max_ticks: int | None = None,
        stop: threading.Event | None = None,
    ) -> OverrunStats:
        """Run until ``max_ticks`` ticks have executed or ``stop`` is set."""
        limit = math.inf if max_ticks is None else max_ticks
        if self.mode is LoopMode.FAST:
            self._run_fast(tick, limit, stop)
        elif self.mode is LoopMode.SELF_CLOCKED:
            self._run_self(tick, limit, stop)
        else:
            self._run_device(tick, limit, stop)
        return self.stats

    def _run_fast(self, tick: TickFn, limit: float, stop: threading.Event | None) -> None:
        n = 0
        record = self.stats.record
        while n < limit:
            if stop is not None and stop.is_set():
                break
            tick(0.0)
            record(0.0)
            n += 1

    def _run_self(self, tick: TickFn, limit: float, stop: threading.Event | None) -> None:
        clock, period, stats = self.clock, self.period_s, self.stats
        now, sleep_until, record = clock.now, clock.sleep_until, stats.record
        t0 = now()
        k = 0  # release index: tick k is due at t0 + k·period
        n = 0
        while n < limit:
            if stop is not None and stop.is_set():
                break
            release = t0 + k * period
            sleep_until(release)
            start = now()
            lateness = start - release
            if lateness < 0.0:
                lateness = 0.0
            tick(lateness)
            record(lateness)
            n += 1
            end = now()
            # Overrun: the tick ended after the next release. Every release
            # that has passed is skipped (counted, never replayed) and the loop
            # re-aligns to the original phase. 1 ns of slack keeps a tick that
            # ends exactly on the next release (float rounding) on time.
            if end > t0 + (k + 1) * period + 1e-9:
                slot = int((end - 1e-9 - t0) / period)  # last release already past
                if slot <= k:
                    slot = k + 1
                stats.overruns += 1
                stats.skipped += slot - k
                k = slot + 1
            else:
                k += 1

    def _run_device(self, tick: TickFn, limit: float, stop: threading.Event | None) -> None:
        # The tick blocks in rig.read() until a frame; lateness here is the
        # host-side jitter: how much longer than one period the last cycle took.
        # Missed frames (sequence gaps) are counted by the engine in ``skipped``.
        clock, period, record = self.clock, self.period_s, self.stats.record
        prev = clock.now()
        n = 0
        while n < limit:
            if stop is not None and stop.is_set():
                break
            start = clock.now()
            lateness = start - prev - period
            if lateness < 0.0 or n == 0:
                lateness = 0.0
            prev = start
            tick(lateness)
            record(lateness)
            n += 1
