"""Real-time scheduling for the tick thread, when the process may have it."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

__all__ = ["RealtimeStatus", "try_realtime"]

log = logging.getLogger("gateway.loop")


@dataclass(frozen=True, slots=True)
class RealtimeStatus:
    fifo: bool
    priority: int
    cpus: tuple[int, ...] | None
    message: str


def try_realtime(priority: int = 50, cpu: int | None = None) -> RealtimeStatus:
    """Put the *calling thread* under SCHED_FIFO and pin it to ``cpu``.

    On Linux ``sched_setscheduler(0, ...)`` and ``sched_setaffinity(0, ...)``
    act on the calling thread, so call this from inside the tick thread.
    Never raises: if the process may not (no CAP_SYS_NICE, no RLIMIT_RTPRIO,
    container), logs one clear line and carries on at normal priority.
    """
    problems: list[str] = []
    fifo = False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        fifo = True
    except (AttributeError, PermissionError, OSError) as exc:
        problems.append(f"SCHED_FIFO refused ({exc.__class__.__name__}: {exc})")
    cpus: tuple[int, ...] | None = None
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
            cpus = (cpu,)
        except (AttributeError, PermissionError, OSError) as exc:
            problems.append(f"CPU affinity {cpu} refused ({exc.__class__.__name__}: {exc})")
    if problems:
        msg = (
            "tick thread runs without real-time guarantees: "
            + "; ".join(problems)
            + " — grant CAP_SYS_NICE / rtprio to enable; lateness will be higher"
        )
        log.warning(msg)
    else:
        msg = f"tick thread: SCHED_FIFO priority {priority}" + (f", CPU {cpu}" if cpus else "")
        log.info(msg)
    return RealtimeStatus(fifo=fifo, priority=priority if fifo else 0, cpus=cpus, message=msg)
