from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, status

from backend.api.deps import ClockDep, SessionDep, SettingsDep, StaffUser
from backend.api.params import IdPath, PageQuery, PageSizeQuery
from backend.db.repositories.subjects import SubjectRepository
from backend.schemas.common import ErrorBody, Text
from backend.schemas.difficulty import DifficultyHistory, DifficultyReset
from backend.schemas.subjects import SubjectCreate, SubjectOut, SubjectPage, SubjectUpdate
from backend.services import audit
from backend.services import difficulty as difficulty_service
from backend.services import subjects as subject_service

router = APIRouter(tags=["subjects"])

_ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorBody},
    409: {"model": ErrorBody},
    422: {"model": ErrorBody},
}


@router.get("/subjects", response_model=SubjectPage)
def list_subjects(
    session: SessionDep,
    user: StaffUser,
    q: Annotated[Text | None, Query(max_length=64, description="Search code or group")] = None,
    group: Annotated[Text | None, Query(max_length=64)] = None,
    include_archived: bool = False,
    page: PageQuery = 1,
    page_size: PageSizeQuery = 25,
) -> SubjectPage:
    rows, total = SubjectRepository(session).search(
        query=q,
        group=group,
        include_archived=include_archived,
        offset=(page - 1) * page_size,
        limit=page_size,
    )
    audit.record(
        session,
        actor=user,
        action="subject.list",
        entity="subject",
        detail={
            "q": q,
            "group": group,
            "include_archived": include_archived,
            "page": page,
            "ids": [r.id for r in rows],
        },
    )
    return SubjectPage(
        items=[SubjectOut.model_validate(r) for r in rows],
        total=total,
        page=page,
        page_size=page_size,
    )


@router.post(
    "/subjects",
    response_model=SubjectOut,
    status_code=status.HTTP_201_CREATED,
    responses=_ERRORS,
)
def create_subject(
    body: SubjectCreate, session: SessionDep, user: StaffUser, settings: SettingsDep
) -> SubjectOut:
    """A range of motion outside what the rig can do (DUET_RIG_POSITION_*_DEG) is a 422."""
    return SubjectOut.model_validate(
        subject_service.create_subject(session, body, user.id, rig_limits=settings.rig_envelope)
    )


@router.get("/subjects/{subject_id}", response_model=SubjectOut, responses=_ERRORS)
def get_subject(subject_id: IdPath, session: SessionDep, user: StaffUser) -> SubjectOut:
    subject = subject_service.get_subject(session, subject_id)
    audit.record(session, actor=user, action="subject.view", entity="subject", entity_id=subject.id)
    return SubjectOut.model_validate(subject)


@router.patch("/subjects/{subject_id}", response_model=SubjectOut, responses=_ERRORS)
def update_subject(
    subject_id: IdPath,
    body: SubjectUpdate,
    session: SessionDep,
    user: StaffUser,
    settings: SettingsDep,
) -> SubjectOut:
    return SubjectOut.model_validate(
        subject_service.update_subject(
            session, subject_id, body, user.id, rig_limits=settings.rig_envelope
        )
    )


@router.post("/subjects/{subject_id}/archive", response_model=SubjectOut, responses=_ERRORS)
def archive_subject(
    subject_id: IdPath, session: SessionDep, user: StaffUser, clock: ClockDep
) -> SubjectOut:
    return SubjectOut.model_validate(
        subject_service.archive_subject(session, subject_id, user.id, clock())
    )


@router.post("/subjects/{subject_id}/restore", response_model=SubjectOut, responses=_ERRORS)
def restore_subject(subject_id: IdPath, session: SessionDep, user: StaffUser) -> SubjectOut:
    return SubjectOut.model_validate(subject_service.restore_subject(session, subject_id, user.id))


@router.get(
    "/subjects/{subject_id}/difficulty", response_model=DifficultyHistory, responses=_ERRORS
)
def get_difficulty_history(
    subject_id: IdPath, session: SessionDep, user: StaffUser
) -> DifficultyHistory:
    """Adaptive difficulty per task and per session beside the score (SPEC §8), and where
    the next session starts."""
    result = difficulty_service.history(session, subject_id)
    audit.record(
        session,
        actor=user,
        action="subject.difficulty_view",
        entity="subject",
        entity_id=subject_id,
    )
    return result


@router.post(
    "/subjects/{subject_id}/difficulty/reset", response_model=DifficultyReset, responses=_ERRORS
)
def reset_difficulty(
    subject_id: IdPath, session: SessionDep, user: StaffUser, clock: ClockDep
) -> DifficultyReset:
    """The next session starts from the protocol as written, not from the difficulty the
    subject reached (audited); later sessions carry over again."""
    return difficulty_service.reset(session, subject_id, user, clock())
