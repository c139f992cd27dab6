"""The audit trail as the API shows it (admins only)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from backend.schemas.common import Page

__all__ = ["AuditEventOut", "AuditPage"]


class AuditEventOut(BaseModel):
    """One event: who (id, and their email and role at the time), what, which record,
    when, from where; ``detail`` holds before/after values of a change."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    at: datetime
    user_id: int | None
    actor_email: str | None
    actor_role: str | None
    address: str | None
    action: str
    entity: str
    entity_id: str | None
    detail: dict[str, Any] | None = Field(
        description="What changed ({field: {from, to}}), or what was read or exported"
    )
    hash: str = Field(description="SHA-256 chained to the previous event (audit verify)")


class AuditPage(Page[AuditEventOut]):
    """One page of events, newest first, with the total count."""
