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
    """A session to run, as the backend hands it to this rig: no personal fields.

    ``position_limits_deg`` is the envelope to enforce (the session's limits ∩ the
    subject's range of motion as recorded now, computed by the backend); the
    gateway intersects it with its own hard limits (training.envelope), so it
    only ever narrows them.
    """

    session_id: str
    protocol: dict[str, Any]
    position_limits_deg: dict[str, float]
    #: Adaptive phases' start (issue 16): phase name → {band_width_deg, speed_dps,
    #: peak_scale}, the difficulty the subject's last session reached. As the backend
    #: sent it; SessionControl validates it when the session starts (None: absent).
    start_difficulty: Any = None

    @classmethod
    def from_backend(cls, raw: dict[str, Any]) -> Assignment:
        return cls(
            session_id=raw["session_id"],
            protocol=raw["protocol"],
            position_limits_deg=raw["position_limits"],
            start_difficulty=raw.get("start_difficulty"),
        )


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
        self.assignment = None if raw is None else Assignment.from_backend(raw)
        return self.assignment

    async def run(self) -> None:
        while True:
            await self.beat_once()
            await asyncio.sleep(self.interval_s)
