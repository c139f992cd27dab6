"""Rigs as staff see them (registry), and the gateway-facing endpoints (rig token)."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated, Any

from fastapi import APIRouter, Header, Request, status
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
from backend.errors import FieldValidationError, NotFound
from backend.schemas.common import ErrorBody
from backend.schemas.sessions import (
    HeartbeatIn,
    HeartbeatOut,
    RigCreate,
    RigCreated,
    RigOut,
    RigRejectedOut,
    RigSessionCreate,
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
    rig = RigRepository(session).get(rig_id)
    if rig is None or rig.retired_at is not None:
        raise NotFound(f"Rig {rig_id} not found")
    return rigs.rejected_out(rig)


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
    """Batch mode: a rig schedules a session for a subject by code (audited as the rig)."""
    from backend.db.repositories.subjects import SubjectRepository

    repo = SubjectRepository(session)
    if body.subject_id is not None:
        subject = repo.get(body.subject_id)
        if subject is None:
            raise FieldValidationError(
                f"No subject with id {body.subject_id}", fields={"subject_id": "unknown subject"}
            )
    else:
        subject = repo.by_code(str(body.subject_code))
        if subject is None:
            raise FieldValidationError(
                f"No subject with code {body.subject_code}",
                fields={"subject_code": "unknown subject"},
            )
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
    return SessionAssignment(
        session_id=created.id,
        subject_code=subject.code,
        protocol=created.protocol_spec,
        position_limits=created.position_limits,
        impaired_side=subject.impaired_side,
        subject_rom=sessions.subject_rom_deg(subject),
    )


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
        raise FieldValidationError(
            "This session belongs to another rig", fields={"session_id": "assigned to another rig"}
        )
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
