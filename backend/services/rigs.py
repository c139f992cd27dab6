"""Rig registration and heartbeats. Never commits."""

from __future__ import annotations

import secrets
from datetime import datetime, timedelta

from sqlalchemy.orm import Session

from backend.auth.tokens import token_digest
from backend.db.models import Rig
from backend.db.repositories.audit import record_audit
from backend.db.repositories.sessions import RigRepository
from backend.errors import Conflict
from backend.schemas.sessions import HeartbeatIn, RigOut

__all__ = ["ONLINE_WINDOW_S", "RIG_TOKEN_PREFIX", "heartbeat", "register_rig", "rig_out"]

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
    rig.last_status = body.model_dump()


def rig_out(rig: Rig, now: datetime) -> RigOut:
    out = RigOut.model_validate(rig)
    out.online = rig.last_seen_at is not None and now - rig.last_seen_at < timedelta(
        seconds=ONLINE_WINDOW_S
    )
    return out
