"""Range-of-motion check on the rig (issue 16 item 1), the asyncio side.

The therapist starts a check of one handle (``rom_check_start``); until it is
captured or cancelled this polls the tick ring (its own cursor, like the task
recorder: the tick thread never waits) and feeds the checked terminal's angles
and the fault column to the pure :class:`~gateway.control.rom_check.RomCheck`,
broadcasting a ``rom_check`` message when it starts, at most every
``publish_period_s`` while the extremes or the angle move, and when it ends.

How the rig holds the handles during a check (SPEC §4, unilateral pattern: one
limb on a handle, the other handle free): the mirroring loop is opened
(:data:`~gateway.engine.DriveMode.FREE`, relay open and bridge off), so moving
the checked handle drives nothing, and neither motor pushes against the person
moving it. That is the rig's one hold that needs no controller at all; the
controller is never asked to move a handle during a check. The rig's hard
position limits (settings ∩ firmware) are the supervisor's limits outside a
session and stay so; the check sets no limits of its own, and a handle pushed
past them latches the supervisor's position fault as always, which ends the
check ``faulted``.

On the simulator the browser's ``limb_input`` drives the checked handle
(:meth:`active_terminal`) with the other limb off its handle.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from typing import Protocol

from contracts.ws import ProtocolError, RomCheckMessage
from gateway.control.rom_check import RomCheck, RomCheckError, RomResult, RomState
from gateway.engine import DriveMode, SetDriveMode, TickEngine
from gateway.loop.ring import TickRing
from training.envelope import Envelope

__all__ = ["RomCheckControl"]

log = logging.getLogger("gateway.rom")


class _Outlet(Protocol):
    def broadcast(self, message: RomCheckMessage) -> None: ...

    def push_state(self) -> None: ...


class _Limb(Protocol):
    """The simulator's limbs (gateway.rig.sim.switch.DriverSwitch), when there are any."""

    def recast(self, mode: object, direction: object, pattern: object) -> None: ...


def _deg(x: float | None) -> float | None:
    return None if x is None else round(math.degrees(x), 3)


class RomCheckControl:
    """Runs one range-of-motion check at a time on ``engine`` within ``hard_envelope``."""

    def __init__(
        self,
        engine: TickEngine,
        outlet: _Outlet,
        hard_envelope: Envelope,
        *,
        limb: _Limb | None = None,
        poll_period_s: float = 0.02,
        publish_period_s: float = 0.1,
    ) -> None:
        self.engine = engine
        self.ring: TickRing = engine.ring
        self.outlet = outlet
        self.hard_envelope = hard_envelope
        self.limb = limb
        self.poll_period_s = poll_period_s
        self.publish_period_s = publish_period_s
        self.check = RomCheck()
        self._cursor = 0
        self._task: asyncio.Task[None] | None = None
        self._last_published = -math.inf
        self._dirty = False  # a change not yet published (throttled)
        #: Restored on the simulated limbs when the check ends (mode, direction, pattern).
        self._limb_roles: tuple[object, object, object] | None = None

    @property
    def running(self) -> bool:
        return self.check.running

    def active_terminal(self) -> int | None:
        """The handle the simulator's browser input drives during a check (None: no check)."""
        return self.check.terminal if self.check.running else None

    # ------------------------------------------------------------ commands
    def start(
        self,
        side: str,
        method: str,
        *,
        protocol_busy: bool,
        limb_roles: tuple[object, object, object],
    ) -> None:
        """Start a check (ProtocolError naming the field when refused; nothing starts)."""
        cmd = "rom_check_start"
        if protocol_busy:
            raise ProtocolError(
                "a protocol is running: stop it before a range-of-motion check", None, cmd
            )
        if self.engine.fault is not None:
            raise ProtocolError("a fault is latched: reset it first", None, cmd)
        terminal = 1 if side == "left" else 2
        lo, hi = self.hard_envelope.bounds_rad(terminal)
        try:
            self.check.start(side, method, lo, hi)
        except RomCheckError as exc:
            raise ProtocolError(exc.message, exc.field, cmd) from None
        # The mirroring loop open: neither handle is driven (see the module docstring).
        self.engine.submit(SetDriveMode(DriveMode.FREE))
        self._cursor = self.ring.count  # only what happens from now on counts
        if self.limb is not None:
            # The person at the browser moves the checked handle; the other arm rests on
            # its own handle, limp (passive-driven roles with the checked side active):
            # the simulator's model of "the other handle is not moved".
            self._limb_roles = limb_roles
            direction = "left-to-right" if terminal == 1 else "right-to-left"
            self.limb.recast("passive-driven", direction, "bimanual")
        log.info("range-of-motion check: %s handle, %s", side, method)
        self._publish(force=True)
        self.outlet.push_state()  # the websocket process learns which handle limb_input moves
        if self._task is None or self._task.done():
            self._task = asyncio.create_task(self._run(), name="rom-check")

    def capture(self) -> RomResult:
        self._poll()  # everything up to now counts
        if self.check.state is RomState.FAULTED:
            raise ProtocolError(self._fault_text(), None, "rom_check_capture")
        try:
            result = self.check.capture()
        except RomCheckError as exc:
            raise ProtocolError(exc.message, exc.field, "rom_check_capture") from None
        self._ended("captured")
        return result

    def cancel(self) -> None:
        try:
            self.check.cancel()
        except RomCheckError as exc:
            raise ProtocolError(exc.message, exc.field, "rom_check_cancel") from None
        self._ended("cancelled")

    async def close(self) -> None:
        if self.check.running:
            self.check.cancel()
            self._ended("cancelled: the gateway stopped")
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    # ------------------------------------------------------------ polling
    async def _run(self) -> None:
        while self.check.running:
            await asyncio.sleep(self.poll_period_s)
            if not self.check.running:
                break
            self._poll()

    def _poll(self) -> None:
        if not self.check.running:
            return
        chunk = self.ring.read_since(self._cursor)
        self._cursor = chunk.stop
        if not len(chunk):
            if self._dirty:
                self._publish()
            return
        theta = chunk.columns["theta_1_rad" if self.check.terminal == 1 else "theta_2_rad"]
        changed = self.check.feed(theta.tolist(), chunk.columns["fault_code"].tolist())
        if self.check.state is RomState.FAULTED:
            log.warning("range-of-motion check stopped by a fault: %s", self._fault_text())
            self._ended(self._fault_text())
        elif changed or self._dirty:
            self._dirty = True
            self._publish()

    def _fault_text(self) -> str:
        code = self.check.fault.label if self.check.fault is not None else "fault"
        fault = self.engine.fault
        why = f"{fault.reason} ({fault.detail})" if fault is not None and fault.detail else code
        return (
            f"the rig latched a {code} fault during the check: {why}. Both handles are free; "
            "nothing was captured. Reset the fault, then start the check again"
        )

    def _ended(self, message: str) -> None:
        if self.limb is not None and self._limb_roles is not None:
            mode, direction, pattern = self._limb_roles
            self.limb.recast(
                mode or "active-assisted", direction or "left-to-right", pattern or "bimanual"
            )
            self._limb_roles = None
        self._publish(force=True, message=message)
        self.outlet.push_state()

    def _publish(self, *, force: bool = False, message: str | None = None) -> None:
        now = self.engine.ticks * self.engine.dt_s
        if not force and now - self._last_published < self.publish_period_s:
            return
        self._last_published = now
        self._dirty = False
        c = self.check
        status = "running" if c.state is RomState.IDLE else c.state.value
        self.outlet.broadcast(
            RomCheckMessage(
                status=status,  # type: ignore[arg-type]
                side=c.side,  # type: ignore[arg-type]
                method=c.method,  # type: ignore[arg-type]
                t=now,
                angle_deg=_deg(c.angle_rad),
                min_deg=_deg(c.min_rad),
                max_deg=_deg(c.max_rad),
                limit_min_deg=round(math.degrees(c.limit_min_rad), 3),
                limit_max_deg=round(math.degrees(c.limit_max_rad), 3),
                fault_code=c.fault.label if c.fault is not None else None,
                message=message[:500] if message else None,
            )
        )
