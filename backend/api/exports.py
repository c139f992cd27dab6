"""Downloads for researchers: task samples, metrics tables, ZIPs per session and per subject."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, Request, Response
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session, sessionmaker
from starlette.concurrency import run_in_threadpool

from backend.api.deps import RecordingStoreDep, SessionDep, StaffUser
from backend.api.params import IdPath, KeyPath
from backend.db.models import User
from backend.db.repositories.sessions import TaskRepository
from backend.db.session import read_only_session
from backend.errors import NotFound
from backend.recordings.parquet import TaskRecording, parse_recording
from backend.recordings.store import RecordingStore, TaskRecordings
from backend.schemas.common import ErrorBody
from backend.services import audit, exports
from backend.services.sessions import get_session

router = APIRouter(tags=["exports"])
_ERRORS: dict[int | str, dict[str, Any]] = {404: {"model": ErrorBody}}

#: The media type of each download, as the OpenAPI schema states it (the body is a file,
#: not JSON): text for CSV, bytes for the others.
CSV, PARQUET, MAT, ZIP = (
    "text/csv",
    "application/vnd.apache.parquet",
    "application/x-matlab-data",
    "application/zip",
)


def _download(media_type: str, what: str) -> dict[int | str, dict[str, Any]]:
    schema = {"type": "string"} if media_type == CSV else {"type": "string", "format": "binary"}
    return {
        **_ERRORS,
        200: {
            "description": f"{what} (an attachment)",
            "content": {media_type: {"schema": schema}},
        },
    }


def _attachment(name: str) -> dict[str, str]:
    return {"Content-Disposition": f'attachment; filename="{name}"'}


def _recording(
    session: Session, store: RecordingStore, task_id: str, user: User, fmt: str
) -> TaskRecording:
    if TaskRepository(session).get(task_id) is None:
        raise NotFound(f"Task {task_id} not found")
    content = TaskRecordings(session, store).get(task_id)
    if content is None:
        raise NotFound(f"Task {task_id} has no recording")
    recording = parse_recording(content)
    _audit_export(session, user, "export.samples", "task", task_id, fmt)
    return recording


def _audit_export(
    session: Session, user: User, action: str, entity: str, entity_id: str | int, fmt: str
) -> None:
    """Every export is recorded (before its first byte is sent)."""
    audit.record(
        session,
        actor=user,
        action=action,
        entity=entity,
        entity_id=entity_id,
        detail={"format": fmt},
    )


@router.get(
    "/tasks/{task_id}/samples.csv",
    responses=_download(CSV, "The task's samples as CSV"),
    response_class=StreamingResponse,
)
async def task_samples_csv(
    task_id: KeyPath, session: SessionDep, store: RecordingStoreDep, user: StaffUser
) -> StreamingResponse:
    recording = await run_in_threadpool(_recording, session, store, task_id, user, "csv")
    return StreamingResponse(
        exports.samples_csv_chunks(recording),
        media_type=CSV,
        headers=_attachment(f"task-{task_id}.csv"),
    )


def _task_samples(fmt: str, codec: Callable[[TaskRecording], bytes]) -> Callable[..., Any]:
    async def endpoint(
        task_id: KeyPath, session: SessionDep, store: RecordingStoreDep, user: StaffUser
    ) -> Response:
        recording = await run_in_threadpool(_recording, session, store, task_id, user, fmt)
        body = await run_in_threadpool(codec, recording)
        headers = _attachment(f"task-{task_id}.{fmt}")
        return Response(body, media_type=_SAMPLE_MEDIA[fmt], headers=headers)

    return endpoint


_SAMPLE_MEDIA = {"parquet": PARQUET, "mat": MAT}

# GET /tasks/{id}/samples.parquet and .mat (whole bodies; the CSV above streams), named
# task_samples_parquet and task_samples_mat (the operationIds).
for _sample_fmt, _sample_codec, _sample_words in (
    ("parquet", exports.samples_parquet, "Parquet"),
    ("mat", exports.samples_mat, "a MATLAB file"),
):
    router.add_api_route(
        f"/tasks/{{task_id}}/samples.{_sample_fmt}",
        _task_samples(_sample_fmt, _sample_codec),
        methods=["GET"],
        name=f"task_samples_{_sample_fmt}",
        responses=_download(_SAMPLE_MEDIA[_sample_fmt], f"The task's samples as {_sample_words}"),
        response_class=Response,
    )


#: The metrics table's formats: codec, media type of the body and of the OpenAPI entry, and
#: the words for it (one table, three renderings; see docs/data-dictionary.md). Bodies are
#: whole (small), so Response sets Content-Length.
_METRICS_FORMATS: dict[str, tuple[Callable[[exports.MetricsTable], str | bytes], str, str, str]] = {
    "csv": (exports.metrics_csv, f"{CSV}; charset=utf-8", CSV, "CSV"),
    "parquet": (exports.metrics_parquet, PARQUET, PARQUET, "Parquet"),
    "mat": (exports.metrics_mat, MAT, MAT, "a MATLAB file"),
}


def _metrics_response(table: exports.MetricsTable, fmt: str, stem: str) -> Response:
    codec, media_type, _, _ = _METRICS_FORMATS[fmt]
    return Response(
        codec(table), media_type=media_type, headers=_attachment(f"{stem}-metrics.{fmt}")
    )


def _session_metrics(fmt: str) -> Callable[..., Response]:
    def endpoint(session_id: KeyPath, session: SessionDep, user: StaffUser) -> Response:
        table = exports.session_metrics_table(session, session_id)
        _audit_export(session, user, "export.metrics", "session", session_id, fmt)
        return _metrics_response(table, fmt, f"session-{session_id}")

    return endpoint


def _subject_metrics(fmt: str) -> Callable[..., Response]:
    def endpoint(subject_id: IdPath, session: SessionDep, user: StaffUser) -> Response:
        subject, table = exports.subject_metrics_table(session, subject_id)
        _audit_export(session, user, "export.metrics", "subject", subject_id, fmt)
        return _metrics_response(table, fmt, f"subject-{subject.code}")

    return endpoint


# GET /sessions/{id}/metrics.{csv,parquet,mat} and /subjects/{id}/metrics.{…}: one route per
# table and format, named session_metrics_csv … subject_metrics_mat (the operationIds).
for _fmt, (_codec, _media, _doc_media, _words) in _METRICS_FORMATS.items():
    for _name, _path, _make, _description in (
        (
            "session_metrics",
            "/sessions/{session_id}/metrics",
            _session_metrics,
            "The session's metrics table, one row per task attempt.",
        ),
        (
            "subject_metrics",
            "/subjects/{subject_id}/metrics",
            _subject_metrics,
            "Every task of every session of the subject, with session number and date.",
        ),
    ):
        router.add_api_route(
            f"{_path}.{_fmt}",
            _make(_fmt),
            methods=["GET"],
            name=f"{_name}_{_fmt}",
            description=_description,
            responses=_download(_doc_media, f"The metrics table as {_words}"),
            response_class=Response,
        )


@router.get("/sessions/{session_id}/metrics.json", responses=_ERRORS)
def session_metrics_json(session_id: KeyPath, session: SessionDep, user: StaffUser) -> Response:
    get_session(session, session_id)
    rows = exports.metrics_rows(TaskRepository(session).for_session(session_id))
    _audit_export(session, user, "export.metrics", "session", session_id, "json")
    return Response(
        json.dumps({"session_id": session_id, "tasks": rows}), media_type="application/json"
    )


def _recording_loader(
    factory: sessionmaker[Session], store: RecordingStore
) -> Callable[[str], bytes | None]:
    """Load one recording in its own short read-only transaction (closed before the stream
    yields again): a ZIP that streams for minutes, or a client that stops reading, holds no
    transaction and no lock."""

    def load(task_id: str) -> bytes | None:
        with read_only_session(factory) as reader:
            return TaskRecordings(reader, store).get(task_id)

    return load


def _zip_response(
    request: Request, store: RecordingStore, plan: exports.ZipPlan, filename: str
) -> StreamingResponse:
    factory: sessionmaker[Session] = request.app.state.session_factory
    return StreamingResponse(
        exports.stream_zip(exports.zip_entries(plan, _recording_loader(factory, store))),
        media_type=ZIP,
        headers=_attachment(filename),
    )


@router.get(
    "/sessions/{session_id}/export.zip",
    responses=_download(ZIP, "The session's recordings and metrics as a ZIP"),
    response_class=StreamingResponse,
)
def session_zip(
    session_id: KeyPath,
    request: Request,
    session: SessionDep,
    store: RecordingStoreDep,
    user: StaffUser,
) -> StreamingResponse:
    # Planned in the request's read transaction (one snapshot, 404 before any byte is sent),
    # which ends before the first byte is streamed (SessionDep's scope="function").
    plan = exports.session_zip_plan(session, session_id)
    _audit_export(session, user, "export.zip", "session", session_id, "zip")
    return _zip_response(request, store, plan, f"session-{session_id}.zip")


@router.get(
    "/subjects/{subject_id}/export.zip",
    responses=_download(ZIP, "The subject's sessions as a ZIP"),
    response_class=StreamingResponse,
)
def subject_zip(
    subject_id: IdPath,
    request: Request,
    session: SessionDep,
    store: RecordingStoreDep,
    user: StaffUser,
) -> StreamingResponse:
    subject, plan = exports.subject_zip_plan(session, subject_id)
    _audit_export(session, user, "export.zip", "subject", subject_id, "zip")
    return _zip_response(request, store, plan, f"subject-{subject.code}.zip")
