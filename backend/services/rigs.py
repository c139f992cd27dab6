"""Rig registration and heartbeats. Never commits."""

from __future__ import annotations

import secrets
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy.orm import Session

from backend.auth.tokens import token_digest
from backend.db.base import utcnow
from backend.db.models import Rig, RigSubject, Subject
from backend.db.repositories.audit import record_audit
from backend.db.repositories.sessions import RigRepository
from backend.db.repositories.subjects import SubjectRepository
from backend.errors import Conflict, NotFound
from backend.schemas.sessions import (
    HeartbeatIn,
    RejectedUpload,
    RigOut,
    RigRejectedOut,
    RigSubjectOut,
    RigTokenOut,
)

__all__ = [
    "LAST_USED_EVERY_S",
    "ONLINE_WINDOW_S",
    "RIG_TOKEN_PREFIX",
    "UNKNOWN_SUBJECT",
    "assign_subject",
    "assigned_subjects",
    "get_rig",
    "heartbeat",
    "register_rig",
    "rejected_out",
    "revoke_token",
    "rig_out",
    "rotate_token",
    "subject_for_rig",
    "token_out",
    "tokens_out",
    "touch_token",
    "unassign_subject",
]

RIG_TOKEN_PREFIX = "rig_"
#: A rig counts as online when its last heartbeat is this recent (gateways beat every 5 s).
ONLINE_WINDOW_S = 20.0
#: A token's last use is written at most this often (a gateway calls every 5 s).
LAST_USED_EVERY_S = 60.0
#: The one answer a rig gets for a subject it may not open sessions for, whether the
#: subject exists or not (no enumeration of codes or ids through the rig token).
UNKNOWN_SUBJECT = "not a subject assigned to this rig"


def _new_token() -> str:
    return RIG_TOKEN_PREFIX + secrets.token_urlsafe(32)


def register_rig(
    session: Session,
    secret_key: str,
    name: str,
    actor_id: int | None,
    *,
    now: datetime | None = None,
) -> tuple[Rig, str]:
    repo = RigRepository(session)
    if repo.by_name(name) is not None:
        raise Conflict(f"A rig named {name} already exists", fields={"name": "already registered"})
    token = _new_token()
    rig = repo.add(
        Rig(
            name=name,
            token_hash=token_digest(secret_key, token),
            token_issued_at=now or utcnow(),
        )
    )
    record_audit(session, user_id=actor_id, action="rig.register", entity="rig", entity_id=rig.id)
    return rig, token


def get_rig(session: Session, rig_id: int) -> Rig:
    rig = RigRepository(session).get(rig_id)
    if rig is None or rig.retired_at is not None:
        raise NotFound(f"Rig {rig_id} not found")
    return rig


def rotate_token(
    session: Session, secret_key: str, rig: Rig, actor_id: int | None, now: datetime
) -> str:
    """Issue a new token for ``rig`` (shown once); the old one stops working at once.

    Also how a revoked rig gets back into service."""
    token = _new_token()
    rig.token_hash = token_digest(secret_key, token)
    rig.token_issued_at = now
    rig.token_revoked_at = None
    rig.token_last_used_at = None
    session.flush()
    record_audit(
        session, user_id=actor_id, action="rig.token_rotate", entity="rig", entity_id=rig.id
    )
    return token


def revoke_token(session: Session, rig: Rig, actor_id: int | None, now: datetime) -> None:
    """The rig's token stops working at once (every request looks the token up)."""
    if rig.token_revoked_at is None:
        rig.token_revoked_at = now
        session.flush()
        record_audit(
            session, user_id=actor_id, action="rig.token_revoke", entity="rig", entity_id=rig.id
        )


def touch_token(rig: Rig, now: datetime) -> bool:
    """Record that the token authenticated a request, at most once per LAST_USED_EVERY_S.

    Returns whether it wrote (the caller's unit of work commits it)."""
    last = rig.token_last_used_at
    if last is not None and timedelta(0) <= now - last < timedelta(seconds=LAST_USED_EVERY_S):
        return False
    rig.token_last_used_at = now
    return True


def token_out(rig: Rig, assigned: int = 0) -> RigTokenOut:
    return RigTokenOut(
        rig_id=rig.id,
        rig_name=rig.name,
        active=rig.token_revoked_at is None,
        issued_at=rig.token_issued_at,
        last_used_at=rig.token_last_used_at,
        revoked_at=rig.token_revoked_at,
        assigned_subjects=assigned,
    )


def tokens_out(session: Session) -> list[RigTokenOut]:
    repo = RigRepository(session)
    counts = repo.assignment_counts()
    return [token_out(rig, counts.get(rig.id, 0)) for rig in repo.list()]


def _subject_out(link: RigSubject, subject: Subject) -> RigSubjectOut:
    return RigSubjectOut(
        rig_id=link.rig_id,
        subject_id=subject.id,
        subject_code=subject.code,
        assigned_at=link.assigned_at,
    )


def assigned_subjects(session: Session, rig: Rig) -> list[RigSubjectOut]:
    return [_subject_out(link, s) for link, s in RigRepository(session).assigned_subjects(rig.id)]


def assign_subject(
    session: Session, rig: Rig, subject_id: int, actor_id: int | None, now: datetime
) -> tuple[RigSubjectOut, bool]:
    """Let ``rig`` open sessions for this subject itself; (the link, whether it is new)."""
    subject = SubjectRepository(session).get(subject_id)
    if subject is None:
        raise NotFound(f"Subject {subject_id} not found")
    if subject.archived_at is not None:
        raise Conflict(f"Subject {subject.code} is archived", fields={"subject_id": "archived"})
    repo = RigRepository(session)
    link = repo.assigned_subject(rig.id, subject.id)
    if link is not None:
        return _subject_out(link, subject), False
    link = repo.assign(RigSubject(rig_id=rig.id, subject_id=subject.id, assigned_at=now))
    record_audit(
        session,
        user_id=actor_id,
        action="rig.assign_subject",
        entity="rig",
        entity_id=rig.id,
        detail={"subject_id": subject.id},
    )
    return _subject_out(link, subject), True


def unassign_subject(session: Session, rig: Rig, subject_id: int, actor_id: int | None) -> None:
    repo = RigRepository(session)
    link = repo.assigned_subject(rig.id, subject_id)
    if link is None:
        raise NotFound(f"Subject {subject_id} is not assigned to rig {rig.name}")
    repo.unassign(link)
    record_audit(
        session,
        user_id=actor_id,
        action="rig.unassign_subject",
        entity="rig",
        entity_id=rig.id,
        detail={"subject_id": subject_id},
    )


def subject_for_rig(
    session: Session, rig: Rig, *, code: str | None = None, subject_id: int | None = None
) -> Subject:
    """The subject a rig names when it opens a session itself: assigned to it, not archived.

    Anything else (no such subject, another rig's, archived) gets the one same
    404, so a rig token cannot tell which codes or ids exist (404, not 422: the
    request is well formed; the subject is not found among this rig's)."""
    repo = SubjectRepository(session)
    subject = repo.get(subject_id) if subject_id is not None else repo.by_code(str(code))
    field = "subject_id" if subject_id is not None else "subject_code"
    if (
        subject is None
        or subject.archived_at is not None
        or RigRepository(session).assigned_subject(rig.id, subject.id) is None
    ):
        raise NotFound(
            "This rig may open sessions only for the subjects assigned to it (ask staff to "
            "assign the subject to this rig, or to schedule the session for it)",
            fields={field: UNKNOWN_SUBJECT},
        )
    return subject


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
