"""Downloads for researchers: task samples, metrics tables, ZIPs per session and per subject."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

from fastapi import APIRouter, Response
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from backend.api.deps import RecordingStoreDep, SessionDep, StaffUser
from backend.api.params import IdPath, KeyPath
from backend.db.models import TaskAttempt
from backend.db.repositories.sessions import SessionRepository, TaskRepository
from backend.errors import NotFound
from backend.recordings.parquet import TaskRecording, parse_recording
from backend.recordings.store import RecordingStore, TaskRecordings
from backend.schemas.common import ErrorBody
from backend.services import exports
from backend.services.assessments import assessments_json
from backend.services.sessions import get_session
from backend.services.subjects import get_subject

router = APIRouter(tags=["exports"])
_ERRORS: dict[int | str, dict[str, Any]] = {404: {"model": ErrorBody}}


def _attachment(name: str) -> dict[str, str]:
    return {"Content-Disposition": f'attachment; filename="{name}"'}


def _recording(session: Session, store: RecordingStore, task_id: str) -> TaskRecording:
    if TaskRepository(session).get(task_id) is None:
        raise NotFound(f"Task {task_id} not found")
    content = TaskRecordings(session, store).get(task_id)
    if content is None:
        raise NotFound(f"Task {task_id} has no recording")
    return parse_recording(content)


@router.get("/tasks/{task_id}/samples.csv", responses=_ERRORS, response_class=StreamingResponse)
async def task_samples_csv(
    task_id: KeyPath, session: SessionDep, store: RecordingStoreDep, _user: StaffUser
) -> StreamingResponse:
    recording = await run_in_threadpool(_recording, session, store, task_id)
    return StreamingResponse(
        exports.samples_csv_chunks(recording),
        media_type="text/csv",
        headers=_attachment(f"task-{task_id}.csv"),
    )


@router.get("/tasks/{task_id}/samples.parquet", responses=_ERRORS)
async def task_samples_parquet(
    task_id: KeyPath, session: SessionDep, store: RecordingStoreDep, _user: StaffUser
) -> Response:
    recording = await run_in_threadpool(_recording, session, store, task_id)
    body = await run_in_threadpool(exports.samples_parquet, recording)
    return Response(
        body,
        media_type="application/vnd.apache.parquet",
        headers=_attachment(f"task-{task_id}.parquet"),
    )


@router.get("/tasks/{task_id}/samples.mat", responses=_ERRORS)
async def task_samples_mat(
    task_id: KeyPath, session: SessionDep, store: RecordingStoreDep, _user: StaffUser
) -> Response:
    recording = await run_in_threadpool(_recording, session, store, task_id)
    body = await run_in_threadpool(exports.samples_mat, recording)
    return Response(
        body, media_type="application/x-matlab-data", headers=_attachment(f"task-{task_id}.mat")
    )


@router.get("/sessions/{session_id}/metrics.csv", responses=_ERRORS)
def session_metrics_csv(session_id: KeyPath, session: SessionDep, _user: StaffUser) -> Response:
    get_session(session, session_id)
    body = exports.metrics_csv(TaskRepository(session).for_session(session_id))
    return Response(
        body, media_type="text/csv", headers=_attachment(f"session-{session_id}-metrics.csv")
    )


@router.get("/sessions/{session_id}/metrics.json", responses=_ERRORS)
def session_metrics_json(session_id: KeyPath, session: SessionDep, _user: StaffUser) -> Response:
    get_session(session, session_id)
    rows = exports.metrics_rows(TaskRepository(session).for_session(session_id))
    return Response(
        json.dumps({"session_id": session_id, "tasks": rows}), media_type="application/json"
    )


def _task_entries(
    factory: sessionmaker[Session], store: RecordingStore, prefix: str, tasks: list[TaskAttempt]
) -> Iterator[tuple[str, Iterator[bytes] | bytes]]:
    for task in tasks:
        # A fresh short transaction per task: one recording in memory at a time.
        with factory() as reader:
            content = TaskRecordings(reader, store).get(task.id)
        if content is None:
            continue
        recording = parse_recording(content)
        name = (
            f"{prefix}phase{task.phase_index}-{task.kind}{task.task_index}"
            f"-attempt{task.attempt}-{task.id[:8]}"
        )
        yield f"{name}.csv", exports.samples_csv_chunks(recording)


def _session_entries(
    session: Session,
    factory: sessionmaker[Session],
    store: RecordingStore,
    session_id: KeyPath,
    prefix: str,
) -> Iterator[tuple[str, Iterator[bytes] | bytes]]:
    training_session = get_session(session, session_id)
    subject = get_subject(session, training_session.subject_id)
    tasks = TaskRepository(session).for_session(session_id)
    yield f"{prefix}session.json", exports.session_manifest(subject, training_session)
    yield f"{prefix}metrics.csv", exports.metrics_csv(tasks).encode()
    yield from _task_entries(factory, store, f"{prefix}tasks/", tasks)


@router.get(
    "/sessions/{session_id}/export.zip", responses=_ERRORS, response_class=StreamingResponse
)
def session_zip(
    session_id: KeyPath, session: SessionDep, store: RecordingStoreDep, _user: StaffUser
) -> StreamingResponse:
    get_session(session, session_id)
    factory = sessionmaker(bind=session.get_bind(), expire_on_commit=False)

    def entries() -> Iterator[tuple[str, Iterator[bytes] | bytes]]:
        yield exports.dictionary_entry()
        with factory() as reader:
            yield from _session_entries(reader, factory, store, session_id, "")

    return StreamingResponse(
        exports.stream_zip(entries()),
        media_type="application/zip",
        headers=_attachment(f"session-{session_id}.zip"),
    )


@router.get(
    "/subjects/{subject_id}/export.zip", responses=_ERRORS, response_class=StreamingResponse
)
def subject_zip(
    subject_id: IdPath, session: SessionDep, store: RecordingStoreDep, _user: StaffUser
) -> StreamingResponse:
    subject = get_subject(session, subject_id)
    code = subject.code
    session_ids = [s.id for s, _n, _m in SessionRepository(session).for_subject(subject_id)]
    factory = sessionmaker(bind=session.get_bind(), expire_on_commit=False)

    def entries() -> Iterator[tuple[str, Iterator[bytes] | bytes]]:
        yield exports.dictionary_entry()
        with factory() as reader:
            subject_row = get_subject(reader, subject_id)
            yield (
                "subject.json",
                json.dumps(
                    {
                        k: getattr(subject_row, k)
                        for k in (
                            "code",
                            "year_of_birth",
                            "sex",
                            "height_cm",
                            "weight_kg",
                            "dominant_hand",
                            "impaired_side",
                            "diagnosis",
                            "group_label",
                            "rom_left_min_deg",
                            "rom_left_max_deg",
                            "rom_right_min_deg",
                            "rom_right_max_deg",
                        )
                    },
                    indent=2,
                ).encode(),
            )
            all_tasks = [t for sid in session_ids for t in TaskRepository(reader).for_session(sid)]
            yield "assessments.json", assessments_json(reader, subject_id)
            yield "metrics.csv", exports.metrics_csv(all_tasks).encode()
            for index, sid in enumerate(session_ids, start=1):
                yield from _session_entries(
                    reader, factory, store, sid, f"sessions/{index:03d}-{sid[:8]}/"
                )

    return StreamingResponse(
        exports.stream_zip(entries()),
        media_type="application/zip",
        headers=_attachment(f"subject-{code}.zip"),
    )
