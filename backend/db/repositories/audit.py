"""Kept for the services that record through it: ``record_audit`` is
``backend.services.audit.record`` (the one writer of audit rows) under its old name."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

__all__ = ["record_audit"]


def record_audit(
    session: Session,
    *,
    user_id: int | None,
    action: str,
    entity: str,
    entity_id: str | int | None,
    detail: dict[str, Any] | None = None,
) -> None:
    from backend.services.audit import record

    record(session, actor=user_id, action=action, entity=entity, entity_id=entity_id, detail=detail)
