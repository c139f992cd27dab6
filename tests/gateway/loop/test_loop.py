"""Scheduler, overrun accounting and ring buffer, all on an injected clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.loop import FakeClock, LoopMode, OverrunStats, Scheduler, TickRecord, TickRing

P = 1e-3


class Recorder:
    """Tick function that logs its start times and can stall on given ticks."""

    def __init__(self, clock: FakeClock, stalls: dict[int, float] | None = None) -> None:
        self.clock = clock
        self.stalls = stalls or {}
        self.starts: list[float] = []
        self.lateness: list[float] = []

    def __call__(self, lateness_s: float) -> None:
        n = len(self.starts)
        self.starts.append(self.clock.now())
        self.lateness.append(lateness_s)
        self.clock.advance(self.stalls.get(n, 10e-6))  # every tick "costs" 10 µs


def test_self_clocked_on_time_releases_every_period() -> None:
    clock = FakeClock(100.0)
    tick = Recorder(clock)
    stats = Scheduler(P, LoopMode.SELF_CLOCKED, clock).run(tick, max_ticks=50)
    assert stats.ticks == 50 and stats.overruns == 0 and stats.skipped == 0
    assert tick.starts == pytest.approx([100.0 + k * P for k in range(50)])
    assert max(tick.lateness) == pytest.approx(0.0, abs=1e-9)


def test_overrun_is_counted_and_skipped_not_replayed() -> None:
    clock = FakeClock()
    tick = Recorder(clock, stalls={10: 3.5e-3})  # tick 10 runs 3.5 ms
    stats = Scheduler(P, LoopMode.SELF_CLOCKED, clock).run(tick, max_ticks=20)
    assert stats.overruns == 1
    assert stats.skipped == 3  # releases at 11, 12, 13 ms passed during the stall
    # The next tick starts at the 14 ms release, on time: no catch-up burst.
    assert tick.starts[11] == pytest.approx(14e-3)
    gaps = np.diff(tick.starts)
    assert np.all(gaps >= P - 1e-9), "no two ticks closer than one period"
    assert tick.lateness[11] == pytest.approx(0.0, abs=1e-9)
    # 20 ticks executed over 23 periods of (fake) time.
    assert tick.starts[-1] == pytest.approx(22e-3)


def test_late_wakeup_recorded_as_lateness_then_skipped() -> None:
    class LateClock(FakeClock):
        def sleep_until(self, t_s: float) -> None:
            super().sleep_until(t_s)
            if self.sleeps == 5:
                self.t += 30e-3  # VM descheduled for 30 ms while sleeping

    clock = LateClock()
    tick = Recorder(clock)
    stats = Scheduler(P, LoopMode.SELF_CLOCKED, clock).run(tick, max_ticks=10)
    assert tick.lateness[4] == pytest.approx(30e-3)
    assert stats.skipped == 30 and stats.overruns == 1
    assert stats.max_lateness_s == pytest.approx(30e-3)
    assert stats.hist[-2] == 1  # the (10 ms, 50 ms] bin
    assert all(x == pytest.approx(0.0, abs=1e-9) for x in tick.lateness[5:])


def test_tick_ending_exactly_on_next_release_is_not_an_overrun() -> None:
    clock = FakeClock()
    tick = Recorder(clock, stalls={k: P for k in range(10)})
    stats = Scheduler(P, LoopMode.SELF_CLOCKED, clock).run(tick, max_ticks=10)
    assert stats.overruns == 0 and stats.skipped == 0


def test_fast_mode_never_touches_the_clock() -> None:
    clock = FakeClock()
    calls: list[float] = []
    stats = Scheduler(P, LoopMode.FAST, clock).run(calls.append, max_ticks=1000)
    assert len(calls) == 1000 and clock.sleeps == 0 and clock.t == 0.0
    assert stats.ticks == 1000


def test_device_clocked_lateness_is_cycle_jitter() -> None:
    clock = FakeClock()
    n = 0

    def tick(lateness: float) -> None:
        nonlocal n
        # read() blocks until the next frame: one period, once 2.5 periods.
        clock.advance(2.5 * P if n == 3 else P)
        n += 1

    stats = Scheduler(P, LoopMode.DEVICE_CLOCKED, clock).run(tick, max_ticks=8)
    assert clock.sleeps == 0
    assert stats.max_lateness_s == pytest.approx(1.5 * P)


def test_stop_event_ends_the_run() -> None:
    import threading

    stop = threading.Event()

    def tick(_: float) -> None:
        stop.set()

    stats = Scheduler(P, LoopMode.FAST).run(tick, stop=stop)
    assert stats.ticks == 1


def test_stats_percentiles_and_summary() -> None:
    stats = OverrunStats(recent_capacity=8)
    for k in range(20):
        stats.record(k * 1e-6)
    assert stats.recent().tolist() == pytest.approx([k * 1e-6 for k in range(12, 20)])
    d = stats.to_dict()
    assert d["ticks"] == 20 and sum(d["lateness_hist"].values()) == 20  # type: ignore[attr-defined]


def _rec(k: int) -> TickRecord:
    return TickRecord(
        tick=k, t_s=k * P, theta_1_rad=0.1 * k, theta_2_rad=0.1 * k, omega_1_rad_s=0.0,
        omega_2_rad_s=0.0, accel_1_rad_s2=0.0, accel_2_rad_s2=0.0, current_a=0.0, duty=0.0,
        e_sup_v=0.0, torque_1_nm=math.nan, torque_2_nm=math.nan, theta_ref_rad=math.nan,
        omega_ref_rad_s=math.nan, theta_upper_rad=math.nan, theta_lower_rad=math.nan,
        master=1, fault_code=0, status=3, flags=1, lateness_s=0.0,
    )  # fmt: skip


def test_ring_reads_new_rows_and_reports_drops() -> None:
    ring = TickRing(capacity=16)
    assert ring.latest() is None
    for k in range(10):
        ring.write(_rec(k))
    chunk = ring.read_since(0)
    assert (chunk.start, chunk.stop, chunk.dropped) == (0, 10, 0)
    assert chunk.columns["tick"].tolist() == list(range(10))
    for k in range(10, 40):
        ring.write(_rec(k))
    chunk = ring.read_since(chunk.stop)  # fell behind: the oldest rows are gone
    assert chunk.stop == 40 and chunk.dropped == chunk.start - 10 and chunk.dropped > 0
    assert chunk.columns["tick"].tolist() == list(range(chunk.start, 40))
    latest = ring.latest()
    assert latest is not None and latest.tick == 39 and latest.master == 1
    arr = TickRing.structured(ring.read_since(38))
    assert arr["theta_1_rad"].tolist() == pytest.approx([3.8, 3.9])
    assert len(ring.read_since(40)) == 0
