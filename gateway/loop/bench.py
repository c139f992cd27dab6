"""Tick benchmark (DESIGN §4 budgets): ``python -m gateway bench --json``.

Figures, all from one run:

* ``ticks_per_second`` — un-paced (fast mode) ticks per wall-clock second of
  the full chain: simulator + virtual subject (running a task) + estimator +
  controller + supervisor + ring publish. Goal ≥ 20,000 (20× real time).
* ``tick_cpu_p50_us`` / ``tick_cpu_p99_us`` — per-tick CPU time measured with
  ``time.thread_time_ns`` around each tick, so time the VM spends running
  someone else does not count. Goal p99 ≤ 50 µs.
* ``lateness_ratio`` — p99 lateness of the self-clocked scheduler driving the
  engine divided by the same scheduler driving an empty tick, in alternating
  blocks of the same run so both see the same machine noise. Goal ≤ 1.2.
"""

from __future__ import annotations

import gc
import os
import threading
import time
from typing import Any

import numpy as np

from gateway.engine import DriveMode, LoadReference, PreparedReference, StartTask
from gateway.loop.clock import Clock, WallClock
from gateway.loop.rt import try_realtime
from gateway.loop.scheduler import LoopMode, OverrunStats, Scheduler

__all__ = ["SimSetup", "make_sim_engine", "run_bench"]


class SimSetup:
    """Simulator + virtual subject + engine, with a task that restarts when it ends."""

    def __init__(
        self,
        *,
        seed: int = 0,
        mode: LoopMode = LoopMode.FAST,
        clock: Clock | None = None,
        drive: DriveMode = DriveMode.ASSISTED,
        task_duration_s: float = 70.0,
    ) -> None:
        # Imported here so the loop package does not depend on the simulator.
        from gateway.compose import build_engine, build_sim
        from training.reference import generate_reference
        from training.schemas import TaskParameters

        parts = build_sim(seed)  # the gateway's simulator, virtual subject driving
        assert parts.switch is not None
        self.subject = parts.switch.subject
        self.rig = parts.rig
        self.reference = generate_reference(TaskParameters(duration_s=task_duration_s))
        self.prepared = PreparedReference.from_reference(self.reference, name="demo")
        self.engine = build_engine(self.rig, mode=mode, clock=clock, drive_mode=drive)
        self.engine.open()
        self.tasks_started = 0
        self.start_task()

    def start_task(self) -> None:
        """Start (or restart) the demo task on the subject and the engine together."""
        if self.tasks_started:
            self.subject.end_task()
        self.subject.set_task(
            self.reference,
            "active-assisted",
            "left-to-right",
            "bimanual",
            t_start_s=self.engine.ticks * self.engine.dt_s,
        )
        self.engine.submit(LoadReference(self.prepared))
        self.engine.submit(StartTask())
        self.tasks_started += 1


def make_sim_engine(**kwargs: Any) -> SimSetup:
    return SimSetup(**kwargs)


def _pcts(x: np.ndarray) -> tuple[float, float]:
    return float(np.percentile(x, 50)), float(np.percentile(x, 99))


def run_bench(
    ticks: int = 20_000,
    lateness_ticks: int = 20_000,
    blocks: int | None = None,
    realtime: bool = True,
) -> dict[str, Any]:
    """Measure the three DESIGN §4 figures; see the module docstring.

    ``blocks`` (default: one per 1000 paced ticks, i.e. 1 s blocks): the
    machine's noise drifts over seconds, so short alternating blocks and a
    p99 over 20,000 ticks per side (200 ticks above it) keep the ratio from
    comparing two moments instead of two loops.
    """
    if blocks is None:
        blocks = max(1, lateness_ticks // 200)
    # 1. Un-paced throughput of the full chain.
    setup = SimSetup(mode=LoopMode.FAST)
    eng = setup.engine
    eng.run(max_ticks=1_000)  # warm-up: caches, first-call paths
    gc.collect()
    eng.freeze_heap()  # what TickEngine.start() does for the RT thread
    t0 = time.perf_counter()
    c0 = time.thread_time_ns()
    eng.run(max_ticks=ticks)
    wall = time.perf_counter() - t0
    cpu_total = (time.thread_time_ns() - c0) * 1e-9

    # 2. Per-tick CPU, one sample per tick.
    cpu = np.empty(ticks, dtype=np.int64)
    tick = eng.tick
    tt = time.thread_time_ns
    for k in range(ticks):
        a = tt()
        tick()
        cpu[k] = tt() - a
    p50, p99 = _pcts(cpu * 1e-3)

    # 3. Scheduler lateness, engine vs bare tick, alternating blocks, in a
    # thread of its own so SCHED_FIFO (when granted) covers only the paced part.
    paced = SimSetup(mode=LoopMode.SELF_CLOCKED, clock=WallClock())
    gc.collect()
    paced.engine.freeze_heap()
    bare_stats, eng_stats = OverrunStats(), OverrunStats()
    per_block = max(1, lateness_ticks // blocks)
    rt_msg = ["real-time scheduling not requested"]

    def bare(_: float) -> None:
        return None

    def paced_part() -> None:
        if realtime:
            rt_msg[0] = try_realtime().message
        for _ in range(blocks):
            Scheduler(1e-3, LoopMode.SELF_CLOCKED, WallClock(), bare_stats).run(
                bare, max_ticks=per_block
            )
            Scheduler(1e-3, LoopMode.SELF_CLOCKED, WallClock(), eng_stats).run(
                paced.engine.tick, max_ticks=per_block
            )

    worker = threading.Thread(target=paced_part, name="bench-paced")
    worker.start()
    worker.join()
    bare_p99 = bare_stats.percentile_s(99)
    eng_p99 = eng_stats.percentile_s(99)
    fault = eng.fault or paced.engine.fault
    return {
        "ticks_per_second": round(ticks / wall, 1),
        "tick_cpu_p50_us": round(p50, 2),
        "tick_cpu_p99_us": round(p99, 2),
        "lateness_ratio": round(eng_p99 / bare_p99, 3) if bare_p99 > 0 else None,
        "detail": {
            "ticks": ticks,
            "ticks_per_cpu_second": round(ticks / cpu_total, 1),
            "tick_cpu_max_us": round(float(cpu.max()) * 1e-3, 2),
            "lateness_p99_us_engine": round(eng_p99 * 1e6, 1),
            "lateness_p99_us_bare": round(bare_p99 * 1e6, 1),
            "lateness_p50_us_engine": round(eng_stats.percentile_s(50) * 1e6, 1),
            "lateness_p50_us_bare": round(bare_stats.percentile_s(50) * 1e6, 1),
            "lateness_ticks_each": per_block * blocks,
            "overruns_engine": eng_stats.overruns,
            "overruns_bare": bare_stats.overruns,
            "realtime": rt_msg[0],
            # Context: the figures are only comparable on a quiet machine.
            "loadavg_1min": round(os.getloadavg()[0], 2),
            "cpus": os.cpu_count(),
            "fault": None if fault is None else fault.reason,
        },
        "goals": {
            "ticks_per_second": ">= 20000",
            "tick_cpu_p99_us": "<= 50",
            "lateness_ratio": "<= 1.2",
        },
    }
