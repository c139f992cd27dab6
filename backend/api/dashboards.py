"""Dashboards: subject progress, session report, cohort comparison (SPEC §7, issue 8)."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Query, Response
from pydantic import Field
from sqlalchemy.orm import Session

from backend.api.deps import SessionDep, StaffUser
from backend.api.liveness import FreshSessions
from backend.api.params import IdPath, KeyPath
from backend.db.repositories.dashboards import DashboardRepository
from backend.schemas.common import ErrorBody, Id, Text
from backend.schemas.dashboards import (
    CohortComparison,
    CohortGroups,
    MetricKey,
    ProgressFilters,
    SessionReport,
    SubjectProgress,
)
from backend.services import audit
from backend.services import dashboards as service

router = APIRouter(tags=["dashboards"])
_ERRORS: dict[int | str, dict[str, Any]] = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}

Filter = Annotated[Text | None, Query(max_length=32)]


@router.get(
    "/subjects/{subject_id}/progress",
    response_model=SubjectProgress,
    responses=_ERRORS,
    dependencies=[FreshSessions],
)
def subject_progress(
    subject_id: IdPath,
    session: SessionDep,
    user: StaffUser,
    mode: Filter = None,
    direction: Filter = None,
    pattern: Filter = None,
) -> SubjectProgress:
    """Per-task and per-session trends, the trend line (first-order fit) and relative
    improvement I ([KIM] Eq. 15), and first vs last task per phase ([LI] Table VI).
    Practice runs and aborted attempts are excluded from every aggregate."""
    filters = ProgressFilters(
        mode=mode or None, direction=direction or None, pattern=pattern or None
    )
    result = service.subject_progress(session, subject_id, filters)
    audit.record(
        session,
        actor=user,
        action="dashboard.view",
        entity="subject",
        entity_id=subject_id,
        detail={"mode": mode, "direction": direction, "pattern": pattern},
    )
    return result


@router.get(
    "/sessions/{session_id}/report",
    response_model=SessionReport,
    responses=_ERRORS,
    dependencies=[FreshSessions],
)
def session_report(session_id: KeyPath, session: SessionDep, user: StaffUser) -> SessionReport:
    """Phases, every attempt with its metrics and pass/fail, phase effects, and the
    fault/event timeline. Trajectories: GET /tasks/{task_id}/samples."""
    report = service.session_report(session, session_id)
    audit.record(
        session, actor=user, action="session.report", entity="session", entity_id=session_id
    )
    return report


@router.get("/cohorts/groups", response_model=CohortGroups)
def cohort_groups(session: SessionDep, _user: StaffUser) -> CohortGroups:
    """Group labels in use (active subjects) with their subject counts."""
    return CohortGroups(
        groups=[
            {"label": label, "n_subjects": int(n)}
            for label, n in DashboardRepository(session).groups()
        ]
    )


GroupLabel = Annotated[Text | None, Query(max_length=64, description="Group label")]
GroupIds = Annotated[
    list[Id] | None, Query(max_length=500, description="Explicit subject ids (repeat)")
]
SubjectCodeParam = Annotated[Text, Field(min_length=1, max_length=32)]
GroupCodes = Annotated[
    list[SubjectCodeParam] | None,
    Query(
        max_length=500,
        description="Explicit subject codes (repeat); an unknown code is a 422 naming it",
    ),
]
Basis = Annotated[
    Literal["improvement", "last"],
    Query(description="Compare each subject's relative improvement I, or last-session value"),
]


class CohortQuery:
    """The query both cohort endpoints take: two groups, a metric, a basis, filters."""

    def __init__(
        self,
        metric: MetricKey = "score",
        basis: Basis = "improvement",
        a_group: GroupLabel = None,
        a_ids: GroupIds = None,
        a_codes: GroupCodes = None,
        b_group: GroupLabel = None,
        b_ids: GroupIds = None,
        b_codes: GroupCodes = None,
        mode: Filter = None,
        direction: Filter = None,
        pattern: Filter = None,
    ) -> None:
        self.metric, self.basis = metric, basis
        self.a_group, self.a_ids, self.b_group, self.b_ids = a_group, a_ids, b_group, b_ids
        self.a_codes, self.b_codes = a_codes, b_codes
        self.filters = ProgressFilters(
            mode=mode or None, direction=direction or None, pattern=pattern or None
        )

    def describe(self) -> dict[str, object]:
        """The query as the audit trail records it."""
        return {
            "metric": self.metric,
            "basis": self.basis,
            "a": {"group": self.a_group, "ids": self.a_ids, "codes": self.a_codes},
            "b": {"group": self.b_group, "ids": self.b_ids, "codes": self.b_codes},
        }

    def run(self, session: Session) -> CohortComparison:
        return service.cohort_comparison(
            session,
            a_label=self.a_group or None,
            a_ids=self.a_ids,
            b_label=self.b_group or None,
            b_ids=self.b_ids,
            a_codes=self.a_codes,
            b_codes=self.b_codes,
            metric=self.metric,
            basis=self.basis,
            filters=self.filters,
        )


@router.get("/cohorts/compare", response_model=CohortComparison, responses=_ERRORS)
def cohort_compare(
    session: SessionDep,
    user: StaffUser,
    query: Annotated[CohortQuery, Depends()],
) -> CohortComparison:
    """Two groups (by label, or explicit subject codes or ids): distributions, exact
    rank-sum between the groups, paired first-vs-last per group, Hotelling's T² on
    (θ̄, θ_SD, ω_SD). A test that cannot be computed has pvalue null and a note.

    Each group needs a label (``a_group``), subject codes (``a_codes``) or subject ids
    (``a_ids``); given several, codes win over ids and ids over the label, which then
    only names the group. A group given none, a code or id that names no subject, and a
    subject in both groups are each a 422 naming the field."""
    result = query.run(session)
    audit.record(
        session, actor=user, action="cohort.view", entity="cohort", detail=query.describe()
    )
    return result


@router.get(
    "/cohorts/compare.csv",
    responses={**_ERRORS, 200: {"content": {"text/csv": {}}, "description": "CSV table"}},
    response_class=Response,
)
def cohort_compare_csv(
    session: SessionDep,
    user: StaffUser,
    query: Annotated[CohortQuery, Depends()],
) -> Response:
    """The per-subject table of the comparison as CSV."""
    result = query.run(session)
    audit.record(
        session,
        actor=user,
        action="export.cohort",
        entity="cohort",
        detail={**query.describe(), "format": "csv"},
    )
    return Response(
        service.cohort_csv(result),
        media_type="text/csv",
        headers={
            "Content-Disposition": f'attachment; filename="cohort-{query.metric}-{query.basis}.csv"'
        },
    )
