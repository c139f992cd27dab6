"""Engine events and rig status → websocket messages (no I/O: the app sends them).

The tick thread reports faults and resets as :class:`~gateway.engine.EngineEvent`
records; :class:`EventTranslator` turns each into the messages the browsers get
and keeps the faults reported since the last reset, which ``state`` repeats.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel

from contracts.ws import (
    CommsCounters,
    EventMessage,
    FaultInfo,
    FaultMessage,
    RigLifecycle,
)
from gateway.control.safety import MAX_FAULTS
from gateway.engine import EngineEvent
from gateway.rig.base import Rig, RigState

__all__ = ["EventTranslator", "Translated", "comms_counters", "rig_lifecycle"]


def rig_lifecycle(rig: Rig) -> RigLifecycle:
    """``state.rig_state``: the lifecycle, or "disconnected" while a configured
    rig's link is down (issue 12: a lost link still read "active")."""
    if rig.state in (RigState.ACTIVE, RigState.INACTIVE) and not rig.connected:
        return "disconnected"
    return rig.state.value


#: Our CommsCounters field ← the serial driver's counter name, where they differ.
_COMMS_ALIASES = {"frames_lost": "lost_frames"}


def comms_counters(found: Mapping[str, Any] | None) -> CommsCounters:
    """A rig's link counters (:meth:`Rig.link_counters`) as ``state.loop.comms``
    (all zero for a rig without a link: the simulator)."""
    if found is None:
        return CommsCounters()
    values: dict[str, int] = {}
    for name in CommsCounters.model_fields:
        raw = found.get(name, found.get(_COMMS_ALIASES.get(name, name)))
        if isinstance(raw, int) and not isinstance(raw, bool) and raw >= 0:
            values[name] = raw
    return CommsCounters(**values)


@dataclass
class Translated:
    """What one engine event becomes: messages to broadcast, and whether ``state`` changed."""

    messages: list[BaseModel] = field(default_factory=list)
    state_changed: bool = False
    #: A line for the gateway's log (level name, text), if the event deserves one.
    log: tuple[str, str] | None = None


class EventTranslator:
    """Engine events → messages; remembers the faults since the last reset."""

    def __init__(self, dt_s: float) -> None:
        self.dt_s = dt_s
        #: Engine time of the tick that latched the current fault (None: none latched).
        self.fault_t: float | None = None
        #: Every fault reported since the last reset, the latched one first.
        self.faults: list[FaultInfo] = []

    def translate(self, ev: EngineEvent) -> Translated:
        t = ev.tick * self.dt_s
        if ev.kind == "fault":
            d = ev.data
            later = bool(d.get("while_latched"))
            info = FaultInfo(
                reason=str(d.get("reason", "fault")),
                code=str(d.get("code", "unknown")),
                t=t,
                detail=str(d["detail"]) if d.get("detail") else None,
            )
            # Every fault is sent and kept, also one that comes while another is
            # latched (issue 12); the latched one stays the cause in state.fault.
            if later:
                if len(self.faults) < MAX_FAULTS:
                    self.faults.append(info)
            else:
                self.fault_t = t
                self.faults = [info]
            message = FaultMessage(
                reason=info.reason, code=info.code, t=t, detail=info.detail, while_latched=later
            )
            text = (
                f"FAULT {info.code}{' (while latched)' if later else ''}: "
                f"{info.reason} {info.detail or ''}"
            )
            return Translated([message], True, ("warning", text))
        if ev.kind == "reset_accepted":
            self.fault_t = None
            self.faults = []
            return Translated([EventMessage(event="reset", t=t, message="accepted")], True)
        if ev.kind == "reset_refused":
            reason = str(ev.data.get("reason") or "refused")
            return Translated(
                [EventMessage(event="reset", t=t, message=f"refused: {reason}"[:500])]
            )
        if ev.kind == "error":
            return Translated(log=("warning", f"engine: {ev.data}"))
        return Translated()

    def state_fault(self, reason: str, code: str, t_s: float, detail: str) -> FaultInfo:
        """``state.fault`` for the latched fault: engine time of the tick that latched
        it, as in the fault message (a device-clocked supervisor stamps host time)."""
        return FaultInfo(
            reason=reason,
            code=code,
            t=self.fault_t if self.fault_t is not None else t_s,
            detail=detail or None,
        )
