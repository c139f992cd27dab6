"""Heartbeats to the backend: report rig state and outbox, learn which session to run (pull).

The backend never pushes to a gateway (gateways may sit behind NAT in a
clinic). Every ``interval_s`` the gateway posts its state; the answer carries
the session the therapist scheduled for this rig, if any. The session is only
*offered*: it starts when the therapist presses Start in the console (a
``start_protocol`` websocket command naming the session), never by itself.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import httpx

from gateway.session.backend_client import BackendClient

__all__ = ["Assignment", "BackendSync"]

log = logging.getLogger("gateway.sync")


@dataclass(frozen=True)
class Assignment:
    session_id: str
    subject_code: str
    protocol: dict[str, Any]
    position_limits_deg: dict[str, float]
    impaired_side: str | None
    #: The subject's range of motion as the backend holds it now (``theta_*_deg``);
    #: None when not on record. The gateway intersects it with the rig's and
    #: the session's limits (training.envelope): it only ever narrows them.
    subject_rom_deg: dict[str, float] | None = None


class BackendSync:
    def __init__(
        self, client: BackendClient, state: Callable[[], dict[str, Any]], *, interval_s: float = 5.0
    ) -> None:
        self.client = client
        self.state = state
        self.interval_s = interval_s
        self.assignment: Assignment | None = None
        self.connected = False
        self.last_error: str | None = None

    async def beat_once(self) -> Assignment | None:
        try:
            answer = await self.client.heartbeat(self.state())
        except (httpx.HTTPError, ValueError) as exc:
            if self.connected or self.last_error is None:
                log.warning("backend unreachable: %s", exc)
            self.connected = False
            self.last_error = str(exc)
            return self.assignment
        self.connected = True
        self.last_error = None
        raw = answer.get("assignment")
        log.debug("heartbeat ok (assignment %s)", None if raw is None else raw.get("session_id"))
        self.assignment = (
            None
            if raw is None
            else Assignment(
                session_id=raw["session_id"],
                subject_code=raw["subject_code"],
                protocol=raw["protocol"],
                position_limits_deg=raw["position_limits"],
                impaired_side=raw.get("impaired_side"),
                subject_rom_deg=raw.get("subject_rom"),
            )
        )
        return self.assignment

    async def run(self) -> None:
        while True:
            await self.beat_once()
            await asyncio.sleep(self.interval_s)
