"""Downloads for research tools: C3D (biomechanics) and BIDS-Motion (neuroscience datasets).

Separate from the session/subject ZIPs (backend/api/exports.py) but built the same
way: planned in the request's read transaction (404 before any byte, audited
before the first byte), then streamed with each recording loaded in its own short
read-only transaction.
"""

from __future__ import annotations

from collections.abc import Iterator

from fastapi import APIRouter, Request, Response
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from backend.api.deps import RecordingStoreDep, SessionDep, StaffUser
from backend.api.exports import (
    ZIP,
    _attachment,
    _audit_export,
    _download,
    _recording,
    _recording_loader,
)
from backend.api.params import IdPath, KeyPath
from backend.db.repositories.sessions import TaskRepository
from backend.errors import NotFound
from backend.recordings.parquet import parse_recording
from backend.recordings.store import RecordingStore
from backend.services import export_bids, exports
from backend.services.export_c3d import task_c3d
from backend.services.sessions import get_session
from backend.services.subjects import get_subject

router = APIRouter(tags=["exports"])
C3D = "application/octet-stream"


def _subject_code_of_task(session: Session, task_id: str) -> str:
    task = TaskRepository(session).get(task_id)
    if task is None:
        raise NotFound(f"Task {task_id} not found")
    training_session = get_session(session, task.session_id)
    return get_subject(session, training_session.subject_id).code


@router.get(
    "/tasks/{task_id}/samples.c3d",
    responses=_download(C3D, "The task as a C3D file (analog channels at 1 kHz, events)"),
    response_class=Response,
)
async def task_samples_c3d(
    task_id: KeyPath, session: SessionDep, store: RecordingStoreDep, user: StaffUser
) -> Response:
    code = await run_in_threadpool(_subject_code_of_task, session, task_id)
    recording = await run_in_threadpool(_recording, session, store, task_id, user, "c3d")
    body = await run_in_threadpool(task_c3d, recording, code)
    return Response(body, media_type=C3D, headers=_attachment(f"task-{task_id}.c3d"))


def _c3d_entries(
    names: list[tuple[str, str]], code: str, factory: sessionmaker[Session], store: RecordingStore
) -> Iterator[tuple[str, bytes]]:
    load = _recording_loader(factory, store)
    for name, task_id in names:
        content = load(task_id)
        if content is not None:  # a task without its recording is left out, as in export.zip
            yield name, task_c3d(parse_recording(content), code)


@router.get(
    "/sessions/{session_id}/export.c3d.zip",
    responses=_download(ZIP, "One C3D file per task of the session, as a ZIP"),
    response_class=StreamingResponse,
)
def session_c3d_zip(
    session_id: KeyPath,
    request: Request,
    session: SessionDep,
    store: RecordingStoreDep,
    user: StaffUser,
) -> StreamingResponse:
    training_session = get_session(session, session_id)
    code = get_subject(session, training_session.subject_id).code
    names = [
        (f"phase{t.phase_index}-{t.kind}{t.task_index}-attempt{t.attempt}-{t.id[:8]}.c3d", t.id)
        for t in TaskRepository(session).for_session(session_id)
    ]
    _audit_export(session, user, "export.c3d", "session", session_id, "c3d.zip")
    factory: sessionmaker[Session] = request.app.state.session_factory
    return StreamingResponse(
        exports.stream_zip(_c3d_entries(names, code, factory, store)),
        media_type=ZIP,
        headers=_attachment(f"session-{session_id}-c3d.zip"),
    )


def _bids_response(
    request: Request, store: RecordingStoreDep, plan: export_bids.BidsPlan, filename: str
) -> StreamingResponse:
    factory: sessionmaker[Session] = request.app.state.session_factory
    entries = export_bids.bids_entries(plan, _recording_loader(factory, store))
    return StreamingResponse(
        exports.stream_zip(entries), media_type=ZIP, headers=_attachment(filename)
    )


@router.get(
    "/sessions/{session_id}/export.bids.zip",
    responses=_download(ZIP, "The session as a BIDS-Motion dataset, as a ZIP"),
    response_class=StreamingResponse,
)
def session_bids_zip(
    session_id: KeyPath,
    request: Request,
    session: SessionDep,
    store: RecordingStoreDep,
    user: StaffUser,
) -> StreamingResponse:
    plan = export_bids.session_bids_plan(session, session_id)
    _audit_export(session, user, "export.bids", "session", session_id, "bids.zip")
    return _bids_response(request, store, plan, f"session-{session_id}-bids.zip")


@router.get(
    "/subjects/{subject_id}/export.bids.zip",
    responses=_download(ZIP, "Every session of the subject as a BIDS-Motion dataset, as a ZIP"),
    response_class=StreamingResponse,
)
def subject_bids_zip(
    subject_id: IdPath,
    request: Request,
    session: SessionDep,
    store: RecordingStoreDep,
    user: StaffUser,
) -> StreamingResponse:
    plan = export_bids.subject_bids_plan(session, subject_id)
    _audit_export(session, user, "export.bids", "subject", subject_id, "bids.zip")
    return _bids_response(request, store, plan, f"subject-{plan.subject_label}-bids.zip")
