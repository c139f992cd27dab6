"""Scheduling training sessions and following their status. Never commits."""

from __future__ import annotations

import uuid
from datetime import datetime

from sqlalchemy.orm import Session

from backend.db.models import Rig, SessionPhase, Subject, TrainingSession
from backend.db.repositories.audit import record_audit
from backend.db.repositories.sessions import RigRepository, SessionRepository
from backend.errors import Conflict, FieldValidationError, NotFound
from backend.schemas.sessions import PositionLimits, SessionAssignment, SessionCreate
from backend.services.subjects import get_subject
from training.protocol import TEMPLATES
from training.schemas import ProtocolSpec

__all__ = ["assignment_for", "create_session", "get_session", "position_limits_for", "set_status"]

_TERMINAL = {1: "left", 2: "right"}  # terminal 1 is the left handle (SPEC §1 frame)
_FINAL = ("completed", "aborted")


def position_limits_for(subject: Subject) -> PositionLimits:
    """The subject's range of motion per side becomes the rig's position limits (SPEC §3, §8)."""
    values: dict[str, float] = {}
    missing: dict[str, str] = {}
    for terminal, side in _TERMINAL.items():
        for bound in ("min", "max"):
            value = getattr(subject, f"rom_{side}_{bound}_deg")
            if value is None:
                missing[f"rom_{side}_{bound}_deg"] = "needed to set the rig's position limits"
            else:
                values[f"theta_{terminal}_{bound}_deg"] = value
    if missing:
        raise FieldValidationError(
            f"Subject {subject.code} has no complete range of motion on record: record it "
            "or pass position_limits",
            fields={"position_limits": "; ".join(sorted(missing)), **missing},
        )
    return PositionLimits(**values)


def _check_peaks(protocol: ProtocolSpec, limits: PositionLimits) -> None:
    # Mirror motion: both terminals follow one reference, so every angle must fit both sides.
    low = max(limits.theta_1_min_deg, limits.theta_2_min_deg)
    high = min(limits.theta_1_max_deg, limits.theta_2_max_deg)
    fields: dict[str, str] = {}
    for p, phase in enumerate(protocol.phases):
        for t, task in enumerate(phase.tasks):
            if not low < high:
                bad = ["the two sides' ranges do not overlap"]
            else:
                bad = task.rom_violations(low, high)
            if bad:
                fields[f"protocol.phases.{p}.tasks.{t}"] = (
                    f"outside the range of motion [{low:g}, {high:g}]°: {', '.join(bad)}"
                )
    if fields:
        raise FieldValidationError(
            "The protocol asks for motion outside the subject's range of motion", fields=fields
        )


def create_session(session: Session, body: SessionCreate, actor_id: int | None) -> TrainingSession:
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
    limits = body.position_limits or position_limits_for(subject)
    _check_peaks(protocol, limits)
    training_session = TrainingSession(
        id=str(uuid.uuid4()),
        subject_id=subject.id,
        rig_id=rig.id,
        protocol_name=protocol.name,
        protocol_spec=protocol.model_dump(mode="json"),
        position_limits=limits.model_dump(),
        status="scheduled",
        created_by_id=actor_id,
        notes=body.notes,
    )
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
        detail={"rig_id": rig.id, "protocol": protocol.name},
    )
    return training_session


def get_session(session: Session, session_id: str) -> TrainingSession:
    found = SessionRepository(session).get(session_id)
    if found is None:
        raise NotFound(f"Session {session_id} not found")
    return found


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


def assignment_for(session: Session, rig: Rig) -> SessionAssignment | None:
    next_session = SessionRepository(session).next_for_rig(rig.id)
    if next_session is None:
        return None
    subject = get_subject(session, next_session.subject_id)
    return SessionAssignment(
        session_id=next_session.id,
        subject_code=subject.code,
        protocol=next_session.protocol_spec,
        position_limits=next_session.position_limits,
        impaired_side=subject.impaired_side,
    )
