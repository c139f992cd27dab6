"""Subject records: create, update, archive. Never commits; never hard-deletes."""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

from backend.db.models import Subject
from backend.db.repositories.audit import record_audit
from backend.db.repositories.subjects import SubjectRepository
from backend.errors import Conflict, FieldValidationError, NotFound
from backend.schemas.subjects import SubjectCreate, SubjectUpdate, check_rom_order
from training.envelope import DEFAULT_RIG_ENVELOPE, Envelope, angles_outside

__all__ = [
    "ROM_TERMINALS",
    "archive_subject",
    "create_subject",
    "get_subject",
    "restore_subject",
    "rom_deg",
    "rom_envelope",
    "update_subject",
]

_ROM_FIELDS = ("rom_left_min_deg", "rom_left_max_deg", "rom_right_min_deg", "rom_right_max_deg")
#: ROM field → rig terminal (terminal 1 is the left handle, SPEC §1 frame).
ROM_TERMINALS = {f: 1 if "_left_" in f else 2 for f in _ROM_FIELDS}


def rom_deg(subject: Subject) -> dict[str, float] | None:
    """The subject's range of motion as ``theta_{1,2}_{min,max}_deg`` (an envelope layer,
    degrees as recorded); None unless all four are recorded."""
    values = {f: getattr(subject, f) for f in _ROM_FIELDS}
    if any(v is None for v in values.values()):
        return None
    return {
        f"theta_{ROM_TERMINALS[f]}_{'min' if f.endswith('_min_deg') else 'max'}_deg": float(v)
        for f, v in values.items()
    }


def rom_envelope(subject: Subject) -> Envelope | None:
    """The subject's range of motion as an envelope layer; None unless all four are recorded."""
    values = rom_deg(subject)
    return None if values is None else Envelope.from_deg(values)


def _check_rom(
    values: dict[str, Any], rig_limits: Envelope | None, changed: Iterable[str] | None = None
) -> None:
    """422 for ROM fields the rig cannot do (only ``changed`` ones, when given: a
    record from before this rule stays editable), then for min ≥ max."""
    # Refused here, not silently clipped later: the record is what therapists
    # read and sessions are built from (the gateway clamps whatever gets through).
    keys = set(_ROM_FIELDS if changed is None else changed)
    errors = angles_outside(
        values,
        {f: t for f, t in ROM_TERMINALS.items() if f in keys},
        rig_limits or DEFAULT_RIG_ENVELOPE,
        "what the rig can do",
    )
    if errors:
        raise FieldValidationError(
            "Range of motion outside what the rig can do: "
            + "; ".join(f"{k}: {v}" for k, v in errors.items()),
            fields=errors,
        )
    errors = check_rom_order(values)
    if errors:
        raise FieldValidationError(
            "Range of motion: the minimum must be below the maximum", fields=errors
        )


def _check_code_free(repo: SubjectRepository, code: str, own_id: int | None = None) -> None:
    existing = repo.by_code(code)
    if existing is not None and existing.id != own_id:
        raise Conflict(
            f"Subject code {code} is already in use",
            fields={"code": f"the code {code} is already in use"},
        )


def get_subject(session: Session, subject_id: int) -> Subject:
    subject = SubjectRepository(session).get(subject_id)
    if subject is None:
        raise NotFound(f"Subject {subject_id} not found")
    return subject


def create_subject(
    session: Session, body: SubjectCreate, actor_id: int, *, rig_limits: Envelope | None = None
) -> Subject:
    """``rig_limits``: what the rig can do (``Settings.rig_envelope``; None: the defaults)."""
    repo = SubjectRepository(session)
    values = body.model_dump()
    _check_rom(values, rig_limits)
    _check_code_free(repo, body.code)
    subject = repo.add(Subject(**values, created_by_id=actor_id))
    record_audit(
        session,
        user_id=actor_id,
        action="subject.create",
        entity="subject",
        entity_id=subject.id,
        detail={"values": values},
    )
    return subject


def update_subject(
    session: Session,
    subject_id: int,
    body: SubjectUpdate,
    actor_id: int,
    *,
    rig_limits: Envelope | None = None,
) -> Subject:
    repo = SubjectRepository(session)
    subject = get_subject(session, subject_id)
    changes = body.model_dump(exclude_unset=True)
    if "code" in changes:
        if changes["code"] is None:
            raise FieldValidationError("The code cannot be removed", fields={"code": "required"})
        _check_code_free(repo, changes["code"], own_id=subject.id)
    merged = {f: changes.get(f, getattr(subject, f)) for f in _ROM_FIELDS}
    _check_rom(merged, rig_limits, changed=changes)
    # Before and after of each changed field: a range of motion sets the rig's limits
    # for this subject, so the trail must say what it was and what it became.
    diff = {
        field: {"from": getattr(subject, field), "to": value}
        for field, value in changes.items()
        if getattr(subject, field) != value
    }
    for field, value in changes.items():
        setattr(subject, field, value)
    session.flush()
    record_audit(
        session,
        user_id=actor_id,
        action="subject.update",
        entity="subject",
        entity_id=subject.id,
        detail={"fields": sorted(changes), "changes": diff},
    )
    return subject


def archive_subject(session: Session, subject_id: int, actor_id: int, now: datetime) -> Subject:
    subject = get_subject(session, subject_id)
    if subject.archived_at is None:
        subject.archived_at = now
        record_audit(
            session,
            user_id=actor_id,
            action="subject.archive",
            entity="subject",
            entity_id=subject.id,
        )
    session.flush()
    return subject


def restore_subject(session: Session, subject_id: int, actor_id: int) -> Subject:
    subject = get_subject(session, subject_id)
    if subject.archived_at is not None:
        subject.archived_at = None
        record_audit(
            session,
            user_id=actor_id,
            action="subject.restore",
            entity="subject",
            entity_id=subject.id,
        )
    session.flush()
    return subject
