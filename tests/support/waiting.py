"""One way to wait in a test: poll a condition until it holds, or fail after a deadline.

Tests never sleep for a fixed time and never assert on wall-clock durations: a
busy machine makes a condition true later, not differently, so the deadline is
generous and only bounds how long a broken test takes to fail (pytest-timeout
bounds the whole test). The probe returns the value it waited for (any truthy
value), which ``eventually`` hands back.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from typing import TypeVar

T = TypeVar("T")

DEFAULT_TIMEOUT_S = 30.0


def eventually(
    probe: Callable[[], T | None],
    what: str,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    interval_s: float = 0.01,
    ignoring: tuple[type[BaseException], ...] = (),
    detail: Callable[[], str] | None = None,
) -> T:
    """The first truthy value ``probe()`` returns; AssertionError naming ``what`` after
    ``timeout_s``. Exceptions in ``ignoring`` count as "not yet" (e.g. OSError while a
    server starts); ``detail()`` is appended to the failure (a log, the last state).
    A probe may raise AssertionError itself to stop early (e.g. the process died)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            value = probe()
        except ignoring:
            value = None
        if value:
            return value
        if time.monotonic() >= deadline:
            extra = f"\n{detail()}" if detail is not None else ""
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}{extra}")
        time.sleep(interval_s)


async def eventually_async(
    probe: Callable[[], T | None] | Callable[[], Awaitable[T | None]],
    what: str,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    interval_s: float = 0.01,
) -> T:
    """:func:`eventually` for a running event loop: yields to it between probes, so
    the tasks that make the condition true keep running. ``probe`` may be async."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = probe()
        if asyncio.iscoroutine(value) or isinstance(value, asyncio.Future):
            value = await value
        if value:
            return value  # type: ignore[return-value]
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        await asyncio.sleep(interval_s)
