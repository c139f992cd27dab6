"""Rig registration and heartbeats. Never commits."""

from __future__ import annotations

import secrets
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy.orm import Session

from backend.auth.tokens import token_digest
from backend.db.models import Rig
from backend.db.repositories.audit import record_audit
from backend.db.repositories.sessions import RigRepository
from backend.errors import Conflict
from backend.schemas.sessions import HeartbeatIn, RejectedUpload, RigOut, RigRejectedOut

__all__ = [
    "ONLINE_WINDOW_S",
    "RIG_TOKEN_PREFIX",
    "heartbeat",
    "register_rig",
    "rejected_out",
    "rig_out",
]

RIG_TOKEN_PREFIX = "rig_"
#: A rig counts as online when its last heartbeat is this recent (gateways beat every 5 s).
ONLINE_WINDOW_S = 20.0


def register_rig(
    session: Session, secret_key: str, name: str, actor_id: int | None
) -> tuple[Rig, str]:
    repo = RigRepository(session)
    if repo.by_name(name) is not None:
        raise Conflict(f"A rig named {name} already exists", fields={"name": "already registered"})
    token = RIG_TOKEN_PREFIX + secrets.token_urlsafe(32)
    rig = repo.add(Rig(name=name, token_hash=token_digest(secret_key, token)))
    record_audit(session, user_id=actor_id, action="rig.register", entity="rig", entity_id=rig.id)
    return rig, token


def heartbeat(rig: Rig, body: HeartbeatIn, now: datetime) -> None:
    rig.last_seen_at = now
    # The rejected list lives on the gateway's disk (outbox/rejected, with each
    # reason), so it survives a gateway restart; keeping its last report here
    # lets staff see it while the gateway is offline and after a backend restart.
    rig.last_status = body.model_dump(mode="json")


def rejected_out(rig: Rig) -> RigRejectedOut:
    status: dict[str, Any] = dict(rig.last_status or {})
    items = []
    for raw in status.get("rejected") or []:
        try:
            items.append(RejectedUpload.model_validate(raw))
        except ValueError:  # a report from an older gateway: skip what does not fit
            continue

    def count(key: str, default: int = 0) -> int:
        value = status.get(key)
        return value if isinstance(value, int) and value >= 0 else default

    return RigRejectedOut(
        rig_id=rig.id,
        rig_name=rig.name,
        reported_at=rig.last_seen_at,
        count=count("rejected_count", len(items)),
        bytes=count("rejected_bytes"),
        evicted=count("rejected_evicted"),
        items=items,
    )


def rig_out(rig: Rig, now: datetime) -> RigOut:
    out = RigOut.model_validate(rig)
    out.online = rig.last_seen_at is not None and now - rig.last_seen_at < timedelta(
        seconds=ONLINE_WINDOW_S
    )
    return out
