"""Rigs as staff see them (registry), and the gateway-facing endpoints (rig token)."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated, Any

from fastapi import APIRouter, Header, Request, Response, status
from starlette.concurrency import run_in_threadpool

from backend.api.deps import (
    AdminUser,
    ClockDep,
    CurrentRig,
    RecordingStoreDep,
    SessionDep,
    SettingsDep,
    StaffUser,
)
from backend.api.params import IdPath, KeyPath
from backend.db.repositories.sessions import RigRepository
from backend.errors import NotFound
from backend.schemas.common import ErrorBody
from backend.schemas.sessions import (
    HeartbeatIn,
    HeartbeatOut,
    RigCreate,
    RigCreated,
    RigOut,
    RigRejectedOut,
    RigSessionCreate,
    RigSubjectOut,
    RigTokenIssued,
    RigTokenOut,
    SessionAssignment,
    SessionCreate,
    SessionOut,
    SessionStatusIn,
    TaskUploadResult,
)
from backend.services import ingest, liveness, rigs, sessions

router = APIRouter()

_ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorBody},
    409: {"model": ErrorBody},
    413: {"model": ErrorBody},
    422: {"model": ErrorBody},
}


@router.get("/rigs", response_model=list[RigOut], tags=["rigs"])
def list_rigs(session: SessionDep, _user: StaffUser, clock: ClockDep) -> list[RigOut]:
    now = clock()
    return [rigs.rig_out(r, now) for r in RigRepository(session).list()]


@router.post(
    "/rigs",
    response_model=RigCreated,
    status_code=status.HTTP_201_CREATED,
    tags=["rigs"],
    responses=_ERRORS,
)
def create_rig(
    body: RigCreate, session: SessionDep, settings: SettingsDep, admin: AdminUser, clock: ClockDep
) -> RigCreated:
    rig, token = rigs.register_rig(session, settings.secret_key, body.name, admin.id)
    return RigCreated(**rigs.rig_out(rig, clock()).model_dump(), token=token)


@router.get(
    "/rigs/{rig_id}/rejected", response_model=RigRejectedOut, tags=["rigs"], responses=_ERRORS
)
def list_rejected_uploads(rig_id: IdPath, session: SessionDep, _user: StaffUser) -> RigRejectedOut:
    """Uploads the backend refused for good, as the rig's gateway last reported them.

    Each keeps the backend's reason; the gateway holds the files in
    outbox/rejected under a count and size cap (oldest evicted first).
    """
    return rigs.rejected_out(rigs.get_rig(session, rig_id))


@router.get("/rigs/tokens", response_model=list[RigTokenOut], tags=["rigs"])
def list_rig_tokens(session: SessionDep, _admin: AdminUser) -> list[RigTokenOut]:
    """Each registered rig's token: active or revoked, when issued, when last used."""
    return rigs.tokens_out(session)


@router.post(
    "/rigs/{rig_id}/token/rotate", response_model=RigTokenIssued, tags=["rigs"], responses=_ERRORS
)
def rotate_rig_token(
    rig_id: IdPath, session: SessionDep, settings: SettingsDep, admin: AdminUser, clock: ClockDep
) -> RigTokenIssued:
    """A new token for the rig, shown once; the old one stops working at once.

    Also re-activates a revoked rig. Configure its gateway with the new
    DUET_RIG_TOKEN and restart it."""
    rig = rigs.get_rig(session, rig_id)
    token = rigs.rotate_token(session, settings.secret_key, rig, admin.id, clock())
    assigned = RigRepository(session).assignment_counts().get(rig.id, 0)
    return RigTokenIssued(**rigs.token_out(rig, assigned).model_dump(), token=token)


@router.post(
    "/rigs/{rig_id}/token/revoke", response_model=RigTokenOut, tags=["rigs"], responses=_ERRORS
)
def revoke_rig_token(
    rig_id: IdPath, session: SessionDep, admin: AdminUser, clock: ClockDep
) -> RigTokenOut:
    """The rig's token stops working at once (its gateway gets 401); rotate to re-issue."""
    rig = rigs.get_rig(session, rig_id)
    rigs.revoke_token(session, rig, admin.id, clock())
    return rigs.token_out(rig, RigRepository(session).assignment_counts().get(rig.id, 0))


@router.get(
    "/rigs/{rig_id}/subjects",
    response_model=list[RigSubjectOut],
    tags=["rigs"],
    responses=_ERRORS,
)
def list_rig_subjects(rig_id: IdPath, session: SessionDep, _user: StaffUser) -> list[RigSubjectOut]:
    """Subjects this rig may open sessions for itself (batch runs, console starts naming them).

    Sessions staff schedule for the rig need no assignment."""
    return rigs.assigned_subjects(session, rigs.get_rig(session, rig_id))


@router.put(
    "/rigs/{rig_id}/subjects/{subject_id}",
    response_model=RigSubjectOut,
    tags=["rigs"],
    responses={**_ERRORS, 201: {"model": RigSubjectOut, "description": "Newly assigned"}},
)
def assign_rig_subject(
    rig_id: IdPath,
    subject_id: IdPath,
    response: Response,
    session: SessionDep,
    user: StaffUser,
    clock: ClockDep,
) -> RigSubjectOut:
    """Assign a subject to the rig (201; 200 when it already was)."""
    link, created = rigs.assign_subject(
        session, rigs.get_rig(session, rig_id), subject_id, user.id, clock()
    )
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return link


@router.delete(
    "/rigs/{rig_id}/subjects/{subject_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    tags=["rigs"],
    responses=_ERRORS,
)
def unassign_rig_subject(
    rig_id: IdPath, subject_id: IdPath, session: SessionDep, user: StaffUser
) -> Response:
    rigs.unassign_subject(session, rigs.get_rig(session, rig_id), subject_id, user.id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/rig/heartbeat", response_model=HeartbeatOut, tags=["gateway"])
def heartbeat(
    body: HeartbeatIn, rig: CurrentRig, session: SessionDep, clock: ClockDep
) -> HeartbeatOut:
    """Gateways call this every few seconds; the answer carries the session to run, if any."""
    now = clock()
    rigs.heartbeat(rig, body, now)
    liveness.heard_again(session, rig.id, body.active_session_id, now)
    return HeartbeatOut(server_time=now, assignment=sessions.assignment_for(session, rig))


@router.post(
    "/rig/sessions",
    response_model=SessionAssignment,
    status_code=status.HTTP_201_CREATED,
    tags=["gateway"],
    responses=_ERRORS,
)
def create_rig_session(
    body: RigSessionCreate,
    rig: CurrentRig,
    session: SessionDep,
    clock: ClockDep,
    settings: SettingsDep,
) -> SessionAssignment:
    """A rig opens a session itself, for a subject assigned to it (audited as the rig).

    Batch runs name the subject by code, console starts by id. Any other subject,
    existing or not, gets the same 404 (no enumeration through the rig token);
    sessions for other subjects are scheduled by staff and reach the rig with its
    heartbeat. The answer carries only what the controller needs."""
    subject = rigs.subject_for_rig(session, rig, code=body.subject_code, subject_id=body.subject_id)
    created = sessions.create_session(
        session,
        SessionCreate(
            subject_id=subject.id,
            rig_id=rig.id,
            protocol_name=body.protocol_name,
            protocol=body.protocol,
            notes=body.notes,
        ),
        actor_id=None,
        now=clock(),
        rig_limits=settings.rig_envelope,
    )
    return sessions.session_assignment(session, created)


@router.post(
    "/rig/sessions/{session_id}/status",
    response_model=SessionOut,
    tags=["gateway"],
    responses=_ERRORS,
)
def report_session_status(
    session_id: KeyPath,
    body: SessionStatusIn,
    rig: CurrentRig,
    session: SessionDep,
    clock: ClockDep,
    settings: SettingsDep,
) -> SessionOut:
    training_session = sessions.get_session(session, session_id)
    if training_session.rig_id != rig.id:
        # The same answer as for an unknown id: a rig learns nothing of other rigs' sessions.
        raise NotFound(f"Session {session_id} not found")
    now = clock()
    when = sessions.reported_time(
        training_session, body.at, now, timedelta(seconds=settings.upload_clock_skew_s)
    )
    sessions.set_status(
        session, training_session, body.status, when, actor_id=None, reason=body.reason
    )
    return SessionOut.model_validate(training_session)


@router.post(
    "/rig/tasks",
    response_model=TaskUploadResult,
    tags=["gateway"],
    responses=_ERRORS,
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "application/vnd.apache.parquet": {"schema": {"type": "string", "format": "binary"}}
            },
        }
    },
)
async def upload_task(
    request: Request,
    rig: CurrentRig,
    session: SessionDep,
    clock: ClockDep,
    settings: SettingsDep,
    store: RecordingStoreDep,
    idempotency_key: Annotated[
        str, Header(alias="Idempotency-Key", pattern=r"^[0-9A-Fa-f-]{36}$", description="Task UUID")
    ],
    content_sha256: Annotated[str | None, Header(alias="X-Content-SHA256", max_length=64)] = None,
) -> TaskUploadResult:
    """One finished task: a Parquet recording with its metadata (docs/upload-protocol.md).

    The body is bounded by DUET_MAX_UPLOAD_BYTES before it gets here (backend.api.guard),
    and read only after the rig token was checked."""
    content = b"".join([chunk async for chunk in request.stream()])
    result = await run_in_threadpool(
        ingest.ingest_task,
        session,
        rig,
        idempotency_key=idempotency_key.lower(),
        declared_sha256=content_sha256,
        content=content,
        now=clock(),
        recordings=store,
        clock_skew_s=settings.upload_clock_skew_s,
    )
    return result
