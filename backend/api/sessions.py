"""Training sessions and their tasks."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, status
from starlette.concurrency import run_in_threadpool

from backend.api.deps import ClockDep, RecordingStoreDep, SessionDep, SettingsDep, StaffUser
from backend.api.liveness import FreshSessions
from backend.api.params import IdPath, KeyPath
from backend.db.repositories.sessions import TaskRepository
from backend.errors import Conflict, NotFound
from backend.recordings.parquet import parse_recording
from backend.recordings.store import TaskRecordings
from backend.schemas.common import ErrorBody
from backend.schemas.sessions import SessionCreate, SessionDetail, SessionOut, TaskOut
from backend.services import audit
from backend.services import sessions as session_service
from backend.services.subjects import get_subject
from backend.services.views import session_detail, session_list, task_out
from contracts.recording import CHANNELS

router = APIRouter(tags=["sessions"])
_ERRORS: dict[int | str, dict[str, Any]] = {
    404: {"model": ErrorBody},
    409: {"model": ErrorBody},
    422: {"model": ErrorBody},
}


@router.post(
    "/sessions", response_model=SessionOut, status_code=status.HTTP_201_CREATED, responses=_ERRORS
)
def create_session(
    body: SessionCreate,
    session: SessionDep,
    user: StaffUser,
    clock: ClockDep,
    settings: SettingsDep,
) -> SessionOut:
    """Schedule a session on a rig; the rig's gateway picks it up with its next heartbeat.

    Its position limits are the intersection of the rig's, the subject's range
    of motion and ``position_limits`` (422 outside what the rig can do)."""
    return SessionOut.model_validate(
        session_service.create_session(
            session, body, user.id, now=clock(), rig_limits=settings.rig_envelope
        )
    )


@router.get(
    "/subjects/{subject_id}/sessions",
    response_model=list[SessionOut],
    responses=_ERRORS,
    dependencies=[FreshSessions],
)
def list_subject_sessions(
    subject_id: IdPath, session: SessionDep, user: StaffUser
) -> list[SessionOut]:
    get_subject(session, subject_id)
    sessions = session_list(session, subject_id)
    audit.record(session, actor=user, action="session.list", entity="subject", entity_id=subject_id)
    return sessions


@router.get(
    "/sessions/{session_id}",
    response_model=SessionDetail,
    responses=_ERRORS,
    dependencies=[FreshSessions],
)
def get_session(session_id: KeyPath, session: SessionDep, user: StaffUser) -> SessionDetail:
    detail = session_detail(session, session_service.get_session(session, session_id))
    audit.record(session, actor=user, action="session.view", entity="session", entity_id=session_id)
    return detail


@router.post("/sessions/{session_id}/abort", response_model=SessionOut, responses=_ERRORS)
def abort_session(
    session_id: KeyPath, session: SessionDep, user: StaffUser, clock: ClockDep
) -> SessionOut:
    training_session = session_service.get_session(session, session_id)
    if training_session.status in ("completed", "aborted"):
        raise Conflict(f"Session is already {training_session.status}")
    session_service.set_status(
        session,
        training_session,
        "aborted",
        clock(),
        actor_id=user.id,
        reason="aborted by therapist",
    )
    return SessionOut.model_validate(training_session)


@router.get("/tasks/{task_id}", response_model=TaskOut, responses=_ERRORS)
def get_task(task_id: KeyPath, session: SessionDep, user: StaffUser) -> TaskOut:
    task = TaskRepository(session).get(task_id)
    if task is None:
        raise NotFound(f"Task {task_id} not found")
    audit.record(
        session,
        actor=user,
        action="task.view",
        entity="task",
        entity_id=task_id,
        detail={"session_id": task.session_id},
    )
    return task_out(task)


@router.get("/tasks/{task_id}/samples", responses=_ERRORS)
async def get_task_samples(
    task_id: KeyPath,
    session: SessionDep,
    store: RecordingStoreDep,
    user: StaffUser,
    max_points: Annotated[
        int | None, Query(ge=10, le=200_000, description="Downsample for charts")
    ] = None,
    start_s: Annotated[float | None, Query(ge=0, allow_inf_nan=False)] = None,
    end_s: Annotated[float | None, Query(ge=0, allow_inf_nan=False)] = None,
) -> dict[str, object]:
    """Columns in degrees (export names). With max_points, each bucket keeps its min and max
    of the measured terminals so peaks survive downsampling; zoom with start_s/end_s."""
    from backend.services.exports import downsample_columns

    content = await run_in_threadpool(TaskRecordings(session, store).get, task_id)
    if content is None:
        raise NotFound(f"Task {task_id} has no recording")
    recording = await run_in_threadpool(parse_recording, content)
    columns = await run_in_threadpool(downsample_columns, recording, max_points, start_s, end_s)
    await run_in_threadpool(
        audit.record,
        session,
        actor=user,
        action="recording.view",
        entity="task",
        entity_id=task_id,
        detail={"max_points": max_points, "start_s": start_s, "end_s": end_s},
    )
    units = {c.export_name or c.name: c.unit.replace("rad", "deg") for c in CHANNELS}
    return {
        "task_id": task_id,
        "n": len(columns["t_s"]),
        "units": units,
        "columns": {k: v.tolist() for k, v in columns.items()},
    }
