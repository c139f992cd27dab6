"""The tick loop: clocks, scheduling/overrun accounting, RT priority, ring buffer.

See ``gateway.engine.TickEngine`` for what one tick does.
"""

from gateway.loop.clock import Clock, FakeClock, WallClock
from gateway.loop.ring import CHANNELS, RingChunk, TickRecord, TickRing
from gateway.loop.rt import RealtimeStatus, try_realtime
from gateway.loop.scheduler import LATENESS_BINS_US, LoopMode, OverrunStats, Scheduler

__all__ = [
    "CHANNELS",
    "LATENESS_BINS_US",
    "Clock",
    "FakeClock",
    "LoopMode",
    "OverrunStats",
    "RealtimeStatus",
    "RingChunk",
    "Scheduler",
    "TickRecord",
    "TickRing",
    "WallClock",
    "try_realtime",
]
