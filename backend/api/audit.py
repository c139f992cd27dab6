"""The audit trail for admins: search it, export it. Reading it is audited too."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Response
from pydantic import BeforeValidator

from backend.api.deps import AdminUser, SessionDep
from backend.api.params import OptionalIdQuery, PageQuery, PageSizeQuery
from backend.errors import FieldValidationError
from backend.schemas.audit import AuditEventOut, AuditPage
from backend.schemas.common import ErrorBody, Text
from backend.services import audit as audit_service

router = APIRouter(tags=["audit"])
_ERRORS: dict[int | str, dict[str, Any]] = {403: {"model": ErrorBody}, 422: {"model": ErrorBody}}


_NUMBER = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*")


def _no_number(value: object) -> object:
    # Pydantic reads a bare number as seconds since 1970; the schema says date-time.
    if isinstance(value, str) and _NUMBER.fullmatch(value):
        raise ValueError("must be a date and time (ISO 8601, e.g. 2026-06-01T09:00:00Z)")
    return value


#: A date and time as ISO 8601 text (a number is refused, not read as a Unix time).
Instant = Annotated[datetime, BeforeValidator(_no_number)]


class AuditQuery:
    """The filters both audit endpoints take."""

    def __init__(
        self,
        user_id: Annotated[OptionalIdQuery, Query(description="The acting user's id")] = None,
        actor: Annotated[
            Text | None, Query(max_length=254, description="Part of the acting user's email")
        ] = None,
        action: Annotated[
            Text | None,
            Query(max_length=64, description="An action, or a prefix: 'export' for export.*"),
        ] = None,
        entity: Annotated[
            Text | None, Query(max_length=32, description="Record type: subject, session, …")
        ] = None,
        entity_id: Annotated[Text | None, Query(max_length=64, description="Record id")] = None,
        since: Annotated[Instant | None, Query(description="From (inclusive), ISO 8601")] = None,
        until: Annotated[Instant | None, Query(description="Until (exclusive), ISO 8601")] = None,
    ) -> None:
        since, until = _utc("since", since), _utc("until", until)
        if since is not None and until is not None and until <= since:
            raise FieldValidationError(
                "until must be after since", fields={"until": "must be after since"}
            )
        self.filters = audit_service.AuditFilters(
            user_id=user_id,
            actor=actor or None,
            action=action or None,
            entity=entity or None,
            entity_id=entity_id or None,
            since=since,
            until=until,
        )


def _utc(name: str, value: datetime | None) -> datetime | None:
    """An aware instant in UTC; 422 naming the field for a naive or unrepresentable one."""
    if value is None:
        return None
    if value.tzinfo is None:
        raise FieldValidationError(
            f"{name} needs a time zone (e.g. 2026-06-01T09:00:00Z)",
            fields={name: "needs a time zone offset or Z"},
        )
    try:
        return value.astimezone(UTC)
    except OverflowError:  # year 1 with a positive offset, year 9999 with a negative one
        raise FieldValidationError(
            f"{name} is out of range", fields={name: "out of the range of dates"}
        ) from None


@router.get("/audit", response_model=AuditPage, responses=_ERRORS)
def list_audit(
    session: SessionDep,
    admin: AdminUser,
    query: Annotated[AuditQuery, Depends()],
    page: PageQuery = 1,
    page_size: PageSizeQuery = 50,
) -> AuditPage:
    """Audit events, newest first, filtered by user, action, record and time range."""
    rows, total = audit_service.search(
        session, query.filters, offset=(page - 1) * page_size, limit=page_size
    )
    audit_service.record(
        session,
        actor=admin,
        action="audit.view",
        entity="audit",
        detail={**query.filters.as_detail(), "page": page, "total": total},
    )
    return AuditPage(
        items=[AuditEventOut.model_validate(r) for r in rows],
        total=total,
        page=page,
        page_size=page_size,
    )


@router.get(
    "/audit.csv",
    responses={**_ERRORS, 200: {"content": {"text/csv": {}}, "description": "CSV table"}},
    response_class=Response,
)
def export_audit(
    session: SessionDep, admin: AdminUser, query: Annotated[AuditQuery, Depends()]
) -> Response:
    """The matching events, oldest first, as CSV (with each row's hashes)."""
    body = audit_service.export_csv(session, query.filters)
    audit_service.record(
        session,
        actor=admin,
        action="audit.export",
        entity="audit",
        detail=query.filters.as_detail(),
    )
    return Response(
        body,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": 'attachment; filename="audit.csv"'},
    )
