"""Clinical assessments of a subject (Fugl-Meyer UE, Modified Ashworth, measures, ROM)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, status

from backend.api.deps import ClockDep, SessionDep, SettingsDep, StaffUser
from backend.api.params import IdPath, OptionalIdQuery
from backend.schemas.assessments import (
    AssessmentCreate,
    AssessmentList,
    AssessmentOut,
    AssessmentVersionList,
)
from backend.schemas.common import ErrorBody
from backend.services import assessments as service
from backend.services import audit

router = APIRouter(tags=["assessments"])
_ERRORS: dict[int | str, dict[str, Any]] = {404: {"model": ErrorBody}, 422: {"model": ErrorBody}}


@router.get("/subjects/{subject_id}/assessments", response_model=AssessmentList, responses=_ERRORS)
def list_assessments(
    subject_id: IdPath,
    session: SessionDep,
    user: StaffUser,
    pre_id: Annotated[OptionalIdQuery, Query(description="Defaults to the earliest")] = None,
    post_id: Annotated[OptionalIdQuery, Query(description="Defaults to the latest")] = None,
) -> AssessmentList:
    """All assessments (oldest first), the pre/post comparison ([KIM] Table III) and the
    ROM history. A ``pre_id`` or ``post_id`` that is not one of this subject's
    assessments is a 422 naming it."""
    result = service.list_assessments(session, subject_id, pre_id, post_id)
    audit.record(
        session, actor=user, action="assessment.list", entity="subject", entity_id=subject_id
    )
    return result


@router.post(
    "/subjects/{subject_id}/assessments",
    response_model=AssessmentOut,
    status_code=status.HTTP_201_CREATED,
    responses=_ERRORS,
)
def create_assessment(
    subject_id: IdPath,
    body: AssessmentCreate,
    session: SessionDep,
    user: StaffUser,
    clock: ClockDep,
    settings: SettingsDep,
    apply_rom: Annotated[
        bool, Query(description="Also set the subject's current ROM (the rig's limits)")
    ] = False,
) -> AssessmentOut:
    return AssessmentOut.model_validate(
        service.create_assessment(
            session,
            subject_id,
            body,
            user.id,
            apply_rom=apply_rom,
            today=clock().date(),
            rig_limits=settings.rig_envelope,
        )
    )


@router.get(
    "/subjects/{subject_id}/assessments/{assessment_id}",
    response_model=AssessmentOut,
    responses=_ERRORS,
)
def get_assessment(
    subject_id: IdPath, assessment_id: IdPath, session: SessionDep, user: StaffUser
) -> AssessmentOut:
    """The current version of one assessment."""
    found = service.get_assessment(session, subject_id, assessment_id)
    audit.record(
        session, actor=user, action="assessment.read", entity="assessment", entity_id=found.id
    )
    return AssessmentOut.model_validate(found)


@router.put(
    "/subjects/{subject_id}/assessments/{assessment_id}",
    response_model=AssessmentOut,
    responses=_ERRORS,
)
def update_assessment(
    subject_id: IdPath,
    assessment_id: IdPath,
    body: AssessmentCreate,
    session: SessionDep,
    user: StaffUser,
    clock: ClockDep,
    settings: SettingsDep,
    apply_rom: Annotated[
        bool, Query(description="Also set the subject's current ROM (the rig's limits)")
    ] = False,
) -> AssessmentOut:
    """Replace the assessment's content (the same rules as recording it). The version it
    replaces is kept (``GET …/versions``) and the edit is in the audit trail."""
    return AssessmentOut.model_validate(
        service.update_assessment(
            session,
            subject_id,
            assessment_id,
            body,
            user.id,
            apply_rom=apply_rom,
            today=clock().date(),
            rig_limits=settings.rig_envelope,
        )
    )


@router.get(
    "/subjects/{subject_id}/assessments/{assessment_id}/versions",
    response_model=AssessmentVersionList,
    responses=_ERRORS,
)
def list_assessment_versions(
    subject_id: IdPath, assessment_id: IdPath, session: SessionDep, user: StaffUser
) -> AssessmentVersionList:
    """The earlier versions of an assessment, newest first (the current one is GET …/{id})."""
    result = service.list_versions(session, subject_id, assessment_id)
    audit.record(
        session,
        actor=user,
        action="assessment.versions",
        entity="assessment",
        entity_id=assessment_id,
    )
    return result


@router.delete(
    "/subjects/{subject_id}/assessments/{assessment_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=_ERRORS,
)
def delete_assessment(
    subject_id: IdPath, assessment_id: IdPath, session: SessionDep, user: StaffUser
) -> None:
    """Remove an assessment entered by mistake (its content is kept in the audit log)."""
    service.delete_assessment(session, subject_id, assessment_id, user.id)
