"""Scheduling training sessions and following their status. Never commits."""

from __future__ import annotations

import logging
import uuid
from datetime import datetime, timedelta
from typing import NoReturn, cast

from sqlalchemy.orm import Session

from backend.db.models import Rig, SessionPhase, Subject, TrainingSession
from backend.db.repositories.audit import record_audit
from backend.db.repositories.sessions import RigRepository, SessionRepository
from backend.errors import Conflict, FieldValidationError, NotFound
from backend.schemas.sessions import PositionLimits, SessionAssignment, SessionCreate
from backend.services.difficulty import start_difficulty
from backend.services.subjects import ROM_TERMINALS, get_subject, rom_deg
from training.envelope import (
    DEFAULT_RIG_ENVELOPE,
    Envelope,
    EnvelopeError,
    angles_outside,
    intersect_deg,
    protocol_violations_deg,
)
from training.protocol import TEMPLATES
from training.schemas import ProtocolSpec

__all__ = [
    "assignment_for",
    "create_session",
    "get_session",
    "reported_rig_limits",
    "session_assignment",
    "session_envelope",
    "set_status",
]

log = logging.getLogger("backend.sessions")

_FINAL = ("completed", "aborted")
_LIMIT_KEYS = tuple(f"theta_{k}_{b}_deg" for k in (1, 2) for b in ("min", "max"))


def _require_rom(subject: Subject) -> NoReturn:
    missing = {
        f: "needed to set the rig's position limits"
        for f in ROM_TERMINALS
        if getattr(subject, f) is None
    }
    raise FieldValidationError(
        f"Subject {subject.code} has no complete range of motion on record: record it "
        "or pass position_limits",
        fields={"position_limits": "; ".join(sorted(missing)), **missing},
    )


def reported_rig_limits(rig: Rig) -> dict[str, float] | None:
    """The hard limits the rig's gateway last reported (heartbeat ``detail.position_limits_deg``:
    its settings ∩ its firmware's), or None if it has not (or sent something malformed)."""
    detail = (rig.last_status or {}).get("detail")
    raw = detail.get("position_limits_deg") if isinstance(detail, dict) else None
    if not isinstance(raw, dict):
        return None
    try:
        Envelope.from_deg(raw)  # every bound present, numeric, finite, ordered
    except EnvelopeError:
        return None
    return {k: float(raw[k]) for k in _LIMIT_KEYS}


def session_envelope(
    subject: Subject,
    requested: PositionLimits | None,
    rig_limits: Envelope | None = None,
    reported: dict[str, float] | None = None,
) -> dict[str, float]:
    """The session's envelope, ``theta_*_deg``: rig ∩ the subject's range of motion ∩
    ``requested`` (SPEC §3, §8).

    Only ever narrows (training.envelope); each bound is one of the given
    values exactly. 422 for requested limits the rig cannot do, for a subject
    with neither a complete range of motion nor requested limits, and for
    layers that share no range. ``reported``: the rig's own report of its hard
    limits (:func:`reported_rig_limits`), which narrows ``rig_limits`` further.
    """
    try:
        rig_deg = intersect_deg(
            [
                (
                    "rig limits (DUET_RIG_POSITION_*_DEG)",
                    (rig_limits or DEFAULT_RIG_ENVELOPE).to_deg(),
                ),
                ("the rig's reported hard limits", reported),
            ]
        )
    except EnvelopeError as exc:
        raise FieldValidationError(
            f"The rig cannot run sessions: {exc}", fields={"rig_id": str(exc)}
        ) from None
    rig = Envelope.from_deg(rig_deg)
    if requested is not None:
        values = requested.model_dump()
        errors = angles_outside(
            values,
            {k: 1 if k.startswith("theta_1_") else 2 for k in values},
            rig,
            "what the rig can do",
        )
        if errors:
            raise FieldValidationError(
                "Position limits outside what the rig can do: "
                + "; ".join(f"position_limits.{k}: {v}" for k, v in errors.items()),
                fields={f"position_limits.{k}": v for k, v in errors.items()},
            )
    subject_rom = rom_deg(subject)
    if requested is None and subject_rom is None:
        _require_rom(subject)
    try:
        return intersect_deg(
            [
                ("rig limits", rig_deg),
                ("subject range of motion", subject_rom),
                ("session limits", requested.model_dump() if requested else None),
            ]
        )
    except EnvelopeError as exc:
        raise FieldValidationError(
            f"No room to move: {exc}", fields={"position_limits": str(exc)}
        ) from None


def _check_peaks(protocol: ProtocolSpec, limits_deg: dict[str, float]) -> None:
    bad = protocol_violations_deg(protocol, limits_deg)
    if bad:
        raise FieldValidationError(
            "The protocol asks for motion outside the session's envelope (rig limits, "
            "the subject's range of motion and the session's limits): "
            + "; ".join(f"protocol.{k}: {v}" for k, v in bad.items()),
            fields={f"protocol.{k}": v for k, v in bad.items()},
        )


def create_session(
    session: Session,
    body: SessionCreate,
    actor_id: int | None,
    *,
    now: datetime | None = None,
    rig_limits: Envelope | None = None,
) -> TrainingSession:
    """Schedule a session; ``now`` is the request's injected clock (uploads are checked
    against the creation time, so it must be the same clock that judges them).

    ``rig_limits``: what the rig can do (``Settings.rig_envelope``; None: the
    defaults). The stored position_limits are the session's effective
    envelope: rig ∩ subject's range of motion ∩ the requested limits."""
    subject = get_subject(session, body.subject_id)
    if subject.archived_at is not None:
        raise Conflict(f"Subject {subject.code} is archived", fields={"subject_id": "archived"})
    rig = RigRepository(session).get(body.rig_id)
    if rig is None or rig.retired_at is not None:
        raise FieldValidationError(f"Rig {body.rig_id} not found", fields={"rig_id": "unknown rig"})
    if body.protocol is not None:
        protocol = body.protocol
    else:
        assert body.protocol_name is not None
        if body.protocol_name not in TEMPLATES:
            raise FieldValidationError(
                f"Unknown protocol template {body.protocol_name}",
                fields={"protocol_name": "one of " + ", ".join(sorted(TEMPLATES))},
            )
        protocol = TEMPLATES[body.protocol_name]
    envelope = session_envelope(subject, body.position_limits, rig_limits, reported_rig_limits(rig))
    _check_peaks(protocol, envelope)
    training_session = TrainingSession(
        id=str(uuid.uuid4()),
        subject_id=subject.id,
        rig_id=rig.id,
        protocol_name=protocol.name,
        protocol_spec=protocol.model_dump(mode="json"),
        position_limits=envelope,
        status="scheduled",
        created_by_id=actor_id,
        notes=body.notes,
    )
    if now is not None:
        training_session.created_at = now
    phases = [
        SessionPhase(
            session_id=training_session.id,
            phase_index=i,
            name=phase.name,
            mode=str(phase.mode),
            direction=str(phase.direction),
            pattern=str(phase.pattern),
            task_count=len(phase.tasks),
        )
        for i, phase in enumerate(protocol.phases)
    ]
    SessionRepository(session).add(training_session, phases)
    record_audit(
        session,
        user_id=actor_id,
        action="session.create",
        entity="session",
        entity_id=training_session.id,
        detail={
            "rig_id": rig.id,
            "subject_id": training_session.subject_id,
            "protocol": protocol.name,
            "position_limits": training_session.position_limits,
        },
    )
    return training_session


def get_session(session: Session, session_id: str) -> TrainingSession:
    found = SessionRepository(session).get(session_id)
    if found is None:
        raise NotFound(f"Session {session_id} not found")
    return found


def reported_time(
    training_session: TrainingSession, at: datetime | None, now: datetime, skew: timedelta
) -> datetime:
    """The time a rig gives for a status change, or ``now`` when it gives none.

    Held to the same window as an uploaded task's ``started_at``: from the
    session's creation to now, each widened by the clock skew, so a rig's clock
    cannot date a session into another year.
    """
    if at is None:
        return now
    earliest = training_session.created_at - skew
    latest = now + skew
    if not earliest <= at <= latest:
        raise FieldValidationError(
            f"at {at.isoformat()} is outside the session's lifetime",
            fields={
                "at": (
                    f"must lie between {earliest.isoformat()} (session created, less "
                    f"{skew.total_seconds():g} s clock skew) and {latest.isoformat()} (now, "
                    "plus the skew)"
                )
            },
        )
    return at


def set_status(
    session: Session,
    training_session: TrainingSession,
    status: str,
    now: datetime,
    *,
    actor_id: int | None,
    reason: str | None = None,
) -> TrainingSession:
    """Move a session to ``status`` at ``now`` (audited).

    completed and aborted are final. interrupted is not: it is the backend's
    conclusion from silence, and the gateway may still have the last word (its
    crash recovery reports "gateway restarted"; a gateway that was only cut off
    reports running, completed or aborted).
    """
    current = training_session.status
    if current in _FINAL:
        if current == status:
            return training_session  # repeated report: idempotent
        raise Conflict(
            f"Session is already {current}",
            fields={"status": f"session is {current}"},
        )
    if current == status == "interrupted" and reason in (None, training_session.status_reason):
        return training_session  # repeated report: idempotent
    if status in ("running", "paused") and training_session.started_at is None:
        training_session.started_at = now
    if status in _FINAL or status == "interrupted":
        training_session.ended_at = now
    elif current == "interrupted":
        training_session.ended_at = None  # heard again, still running it
    if status == "interrupted" and training_session.interrupted_at is None:
        training_session.interrupted_at = now
    if status in ("aborted", "interrupted") and reason:
        training_session.status_reason = reason[:500]
    training_session.status = status
    record_audit(
        session,
        user_id=actor_id,
        action=f"session.{status}",
        entity="session",
        entity_id=training_session.id,
        detail={"reason": reason, "previous": current} if reason else {"previous": current},
    )
    return training_session


def session_assignment(session: Session, training_session: TrainingSession) -> SessionAssignment:
    """What the rig gets to run ``training_session``: its id, protocol, envelope and
    where its adaptive phases start (backend.services.difficulty).

    The envelope is the stored one narrowed by the subject's range of motion as
    recorded now (a correction after scheduling applies at once). Raises
    EnvelopeError when the two share no range (the session cannot run safely).
    """
    subject = get_subject(session, training_session.subject_id)
    limits = intersect_deg(
        [
            ("session limits", cast("dict[str, float]", training_session.position_limits)),
            ("subject range of motion", rom_deg(subject)),
        ]
    )
    return SessionAssignment(
        session_id=training_session.id,
        protocol=training_session.protocol_spec,
        position_limits=limits,
        start_difficulty=start_difficulty(session, training_session),
    )


def assignment_for(session: Session, rig: Rig) -> SessionAssignment | None:
    """The session staff scheduled (or the rig opened) for ``rig``, if any, as the rig sees it.

    A session whose limits no longer overlap the subject's range of motion is not
    offered (logged): it cannot run safely until the session is rescheduled.
    """
    next_session = SessionRepository(session).next_for_rig(rig.id)
    if next_session is None:
        return None
    try:
        return session_assignment(session, next_session)
    except EnvelopeError as exc:
        log.warning("session %s not offered to rig %s: %s", next_session.id, rig.name, exc)
        return None
