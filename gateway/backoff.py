"""Retry delays: exponential, capped, after the n-th failure in a row (pure; no sleeping).

One schedule for the three places that retry: the supervisor restarting a
gateway (gateway.supervise), the uploader (gateway.session.uploader) and the
serial rig's reconnect thread (gateway.rig.serial.driver). Each keeps its own
wait, because each must stop at once in its own way (an asyncio wake-up event,
a ``threading.Event``, the supervisor's signal); a retry library's decorator
(none is pinned in constraints.txt) would own that wait, so this only computes
how long it is.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Backoff"]


@dataclass(frozen=True)
class Backoff:
    """``initial_s · factor^(n-1)`` after the n-th failure in a row, at most ``max_s``."""

    initial_s: float = 0.5
    factor: float = 2.0
    max_s: float = 10.0

    def __post_init__(self) -> None:
        if not (self.initial_s > 0 and self.factor >= 1 and self.max_s >= self.initial_s):
            raise ValueError(f"inconsistent backoff policy: {self}")

    def delay_s(self, failures: int) -> float:
        """Seconds to wait after ``failures`` (≥ 1) failures in a row."""
        if failures < 1:
            raise ValueError("failures must be at least 1")
        delay = self.initial_s
        # Step until the cap rather than factor ** n: that overflows a float
        # (2.0 ** 1024) long after the cap applies; this loop is ≤ log2(max/initial).
        for _ in range(failures - 1):
            if delay >= self.max_s or self.factor == 1:
                break
            delay *= self.factor
        return float(min(self.max_s, delay))
