"""Range-of-motion check of one handle (SPEC §8, issue 16): a pure state machine.

``start(side, method, limits)`` → ``feed(theta, fault)`` with each new stretch of
the tick stream (the checked terminal's angles, rad, and the fault column) →
``capture()`` the extremes, or ``cancel()``. No I/O and no clock: the asyncio side
(:mod:`gateway.session.rom`) reads the tick ring and feeds it, so the tick thread
does nothing extra during a check and every sample since the start counts.

Safety is not this module's job and it never commands anything: the check runs
with the mirroring loop open (drive mode ``free``), inside the rig's hard limits,
with the supervisor checking every tick as always. What it does is notice, from
the ring's fault column, that the supervisor latched a fault while the check ran
(a handle pushed past a hard limit): the check then ends ``faulted`` and its
extremes cannot be captured.

Capture is refused (the check goes on, so the therapist can move further) when
the extremes span less than :data:`~contracts.defaults.ROM_CHECK_MIN_SPAN_DEG`
or lie outside the limits the check ran in; the error names the field.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from contracts.defaults import ROM_CHECK_MIN_SPAN_DEG
from gateway.control.safety import FaultCode

__all__ = ["RomCheck", "RomCheckError", "RomResult", "RomState", "terminal_of"]

_SIDES = {"left": 1, "right": 2}
_METHODS = ("passive", "active")


def terminal_of(side: str) -> int:
    """Terminal of a handle: left is terminal 1, right terminal 2 (as everywhere)."""
    try:
        return _SIDES[side]
    except KeyError:
        raise RomCheckError("side", f"side must be left or right, not {side!r}") from None


class RomState(enum.StrEnum):
    IDLE = "idle"
    RUNNING = "running"
    CAPTURED = "captured"
    CANCELLED = "cancelled"
    FAULTED = "faulted"


class RomCheckError(ValueError):
    """A request the check refuses; ``field`` names what is wrong (None: the request)."""

    def __init__(self, field: str | None, message: str) -> None:
        super().__init__(message if field is None else f"{field}: {message}")
        self.field = field
        self.message = message


@dataclass(frozen=True, slots=True)
class RomResult:
    """A captured range of motion of one handle (rad)."""

    side: str
    method: str
    min_rad: float
    max_rad: float

    @property
    def span_rad(self) -> float:
        return self.max_rad - self.min_rad


class RomCheck:
    """One check at a time; reusable (``start`` again after it ended)."""

    def __init__(self, min_span_rad: float = math.radians(ROM_CHECK_MIN_SPAN_DEG)) -> None:
        if not min_span_rad > 0.0:
            raise ValueError("min_span_rad must be > 0")
        self.min_span_rad = min_span_rad
        self.state = RomState.IDLE
        self.side = "left"
        self.method = "passive"
        self.limit_min_rad = -math.inf
        self.limit_max_rad = math.inf
        self.min_rad: float | None = None
        self.max_rad: float | None = None
        self.angle_rad: float | None = None
        self.fault: FaultCode | None = None
        self.result: RomResult | None = None

    @property
    def running(self) -> bool:
        return self.state is RomState.RUNNING

    @property
    def terminal(self) -> int:
        return _SIDES[self.side]

    def start(self, side: str, method: str, limit_min_rad: float, limit_max_rad: float) -> None:
        """Begin a check of ``side`` within the rig's hard limits [min, max] (rad)."""
        if self.running:
            raise RomCheckError(None, "a range-of-motion check is already running")
        terminal_of(side)
        if method not in _METHODS:
            raise RomCheckError("method", f"method must be passive or active, not {method!r}")
        if not (math.isfinite(limit_min_rad) and math.isfinite(limit_max_rad)):
            raise ValueError("the limits must be finite")
        if not limit_min_rad < limit_max_rad:
            raise ValueError("limit_min_rad must be below limit_max_rad")
        self.state = RomState.RUNNING
        self.side, self.method = side, method
        self.limit_min_rad, self.limit_max_rad = limit_min_rad, limit_max_rad
        self.min_rad = self.max_rad = self.angle_rad = None
        self.fault = None
        self.result = None

    def feed(self, theta_rad: Sequence[float], fault: Sequence[int] | None = None) -> bool:
        """The checked terminal's next angles (and the fault column beside them).

        Returns True when the extremes, the angle or the state changed. Samples
        that are not finite are skipped (a rig with no frame yet). From the first
        sample with a fault code the check is ``faulted``: the samples from that
        one on are not counted (the handles are free by then).
        """
        if not self.running:
            return False
        n = len(theta_rad)
        stop = n
        if fault is not None:
            for i, code in enumerate(fault):
                if code:
                    stop = i
                    self.fault = _fault_code(int(code))
                    break
        lo, hi = self.min_rad, self.max_rad
        last = self.angle_rad
        for i in range(stop):
            x = float(theta_rad[i])
            if not math.isfinite(x):
                continue
            last = x
            if lo is None or x < lo:
                lo = x
            if hi is None or x > hi:
                hi = x
        changed = (lo, hi, last) != (self.min_rad, self.max_rad, self.angle_rad)
        self.min_rad, self.max_rad, self.angle_rad = lo, hi, last
        if self.fault is not None:
            if stop < n:  # where the faulted stretch ends, the handle is now
                tail = float(theta_rad[n - 1])
                if math.isfinite(tail):
                    self.angle_rad = tail
            self.state = RomState.FAULTED
            return True
        return changed

    def capture(self) -> RomResult:
        """End the check with its extremes; RomCheckError (the check goes on) if unfit."""
        if not self.running:
            raise RomCheckError(None, "no range-of-motion check is running")
        lo, hi = self.min_rad, self.max_rad
        if lo is None or hi is None:
            raise RomCheckError(None, "no sample of the handle yet")
        span = hi - lo
        if span < self.min_span_rad:
            raise RomCheckError(
                "range_deg",
                f"the handle moved through {math.degrees(span):.1f}°, less than the "
                f"{math.degrees(self.min_span_rad):.0f}° a range of motion needs: move it "
                "to each end, then capture",
            )
        if lo < self.limit_min_rad:
            raise RomCheckError(
                "min_deg",
                f"{math.degrees(lo):.1f}° is below the rig's limit "
                f"{math.degrees(self.limit_min_rad):.1f}°",
            )
        if hi > self.limit_max_rad:
            raise RomCheckError(
                "max_deg",
                f"{math.degrees(hi):.1f}° is above the rig's limit "
                f"{math.degrees(self.limit_max_rad):.1f}°",
            )
        self.result = RomResult(self.side, self.method, lo, hi)
        self.state = RomState.CAPTURED
        return self.result

    def cancel(self) -> None:
        if not self.running:
            raise RomCheckError(None, "no range-of-motion check is running")
        self.state = RomState.CANCELLED


def _fault_code(code: int) -> FaultCode:
    try:
        return FaultCode(code)
    except ValueError:
        return FaultCode.FIRMWARE  # an unknown code from the record: a fault all the same
