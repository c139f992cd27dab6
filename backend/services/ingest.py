"""Ingest one finished task from a gateway: validate, score, store — all or nothing.

Idempotent on the task UUID (the upload's Idempotency-Key): the same key with
the same body returns the stored result; with a different body it is a
conflict. Metrics come from training/, the same code that scored the task live.
"""

from __future__ import annotations

import hashlib
import math
from datetime import datetime, timedelta
from typing import Any

import numpy as np
from pydantic import ValidationError
from sqlalchemy.orm import Session

from backend.db.models import Rig, TaskAttempt, TrainingSession
from backend.db.repositories.audit import record_audit
from backend.db.repositories.sessions import SessionRepository, TaskRepository
from backend.errors import Conflict, FieldValidationError, NotFound
from backend.recordings.parquet import (
    PARQUET_MEDIA_TYPE,
    RecordingError,
    TaskRecording,
    decode_recording,
    read_footer,
)
from backend.recordings.store import RecordingStore, TaskRecordings
from backend.schemas.common import NulFreeModel
from backend.schemas.sessions import TaskUploadResult
from contracts.recording import RECORDING_RATE_HZ
from contracts.recording import TaskMetadata as RecordingMetadata
from training import catalogue
from training.metrics import TorqueChannels, compute_task_metrics

__all__ = ["TaskMetadata", "ingest_task", "sha256_hex"]


class TaskMetadata(NulFreeModel, RecordingMetadata):
    """The contract's task metadata (contracts.recording, which the gateway checks
    before queuing), plus the backend's rule that no text anywhere holds NUL."""


def sha256_hex(content: bytes) -> str:
    return hashlib.sha256(content).hexdigest()


def _result(task: TaskAttempt, replayed: bool) -> TaskUploadResult:
    return TaskUploadResult(
        task_id=task.id,
        sha256=task.body_sha256,
        score=task.score,
        passed=task.passed,
        metrics_error=task.metrics_error,
        replayed=replayed,
    )


def ingest_task(
    session: Session,
    rig: Rig,
    *,
    idempotency_key: str,
    declared_sha256: str | None,
    content: bytes,
    now: datetime,
    recordings: RecordingStore,
    clock_skew_s: float = 300.0,
) -> TaskUploadResult:
    """Store one uploaded task, or refuse it whole (422 naming the field).

    Refused: a task that does not fit its session (a finished session it started
    after, a phase or task the protocol does not have, a start outside the session's
    lifetime ± ``clock_skew_s``), the same attempt again under a new id, and more
    samples than the task's duration allows (counted from the Parquet footer, before
    any column is decoded)."""
    digest = sha256_hex(content)
    if declared_sha256 is not None and declared_sha256.lower() != digest:
        raise FieldValidationError(
            "Checksum mismatch: the body's SHA-256 differs from the declared one",
            fields={"X-Content-SHA256": f"body hashes to {digest}"},
        )
    tasks = TaskRepository(session)
    existing = tasks.get(idempotency_key)
    if existing is not None:
        if existing.body_sha256 == digest:
            return _result(existing, replayed=True)
        raise Conflict(
            f"Task {idempotency_key} was already stored with a different body",
            fields={"Idempotency-Key": "already used with another body"},
        )
    try:
        footer = read_footer(content)  # the footer only: no column decoded yet
        meta = TaskMetadata.model_validate(footer.metadata)
    except RecordingError as exc:
        raise _invalid_recording(exc) from None
    except ValidationError as exc:
        err = exc.errors()[0]
        field = "metadata." + ".".join(str(p) for p in err["loc"])
        raise FieldValidationError(
            f"Invalid task metadata — {field}: {err['msg']}", fields={field: err["msg"]}
        ) from None
    if meta.task_id != idempotency_key:
        raise FieldValidationError(
            "Idempotency-Key must be the task's UUID",
            fields={"Idempotency-Key": f"expected {meta.task_id}"},
        )
    training_session = SessionRepository(session).get(meta.session_id)
    if training_session is None or training_session.rig_id != rig.id:
        # Another rig's session gets the answer an unknown id gets (no enumeration).
        raise NotFound(
            f"Session {meta.session_id} not found",
            fields={"metadata.session_id": "unknown session"},
        )
    _check_belongs(training_session, meta, now, timedelta(seconds=clock_skew_s))
    duplicate = tasks.same_attempt(
        meta.session_id,
        phase_index=meta.phase_index,
        task_index=meta.task_index,
        kind=meta.kind,
        attempt=meta.attempt,
        started_at=meta.started_at,
    )
    if duplicate is not None:
        raise FieldValidationError(
            f"Task {meta.task_id} duplicates stored task {duplicate.id}",
            fields={
                "metadata.task_id": f"same phase, task, attempt and started_at as {duplicate.id}"
            },
        )
    try:
        recording = decode_recording(footer, max_rows=_max_rows(training_session, meta))
    except RecordingError as exc:
        raise _invalid_recording(exc) from None

    metrics, metrics_error = _metrics(recording, meta)
    task = TaskAttempt(
        id=meta.task_id,
        session_id=meta.session_id,
        phase_index=meta.phase_index,
        task_index=meta.task_index,
        attempt=meta.attempt,
        kind=meta.kind,
        status=meta.status,
        fault_reason=meta.fault_reason,
        mode=str(meta.mode),
        direction=str(meta.direction),
        pattern=str(meta.pattern),
        measured_side=meta.measured_side,
        parameters=meta.parameters.model_dump(mode="json"),
        started_at=meta.started_at,
        duration_s=float(recording.columns["t_s"][-1] - recording.columns["t_s"][0])
        if recording.n_samples > 1
        else 0.0,
        sample_count=recording.n_samples,
        events=[e.model_dump() for e in meta.events],
        body_sha256=digest,
        received_at=now,
        metrics_error=metrics_error,
        **{key: metrics.get(key) for key in catalogue.metric_keys()},
    )
    task.passed = (
        None
        if task.score is None or meta.status != "completed"
        else task.score >= meta.retry_below_score
    )
    tasks.add(task)  # flushed, so the recording's FK finds it
    TaskRecordings(session, recordings).put(task.id, content, media_type=PARQUET_MEDIA_TYPE)
    record_audit(
        session,
        user_id=None,
        action="task.ingest",
        entity="task",
        entity_id=task.id,
        detail={
            "rig_id": rig.id,
            "session_id": meta.session_id,
            "sha256": digest,
            "samples": recording.n_samples,
        },
    )
    return _result(task, replayed=False)


def _invalid_recording(exc: RecordingError) -> FieldValidationError:
    return FieldValidationError(f"Invalid recording — {exc}", fields={exc.field: exc.message})


def _check_belongs(
    training_session: TrainingSession, meta: TaskMetadata, now: datetime, skew: timedelta
) -> None:
    """The task fits its session: time, state and place in the protocol."""
    started = meta.started_at
    earliest = training_session.created_at - skew
    latest = now + skew
    if not earliest <= started <= latest:
        # A start in the year 9999 (or 1) would be stored and break every report after.
        raise FieldValidationError(
            f"started_at {started.isoformat()} is outside the session's lifetime",
            fields={
                "metadata.started_at": (
                    f"must lie between {earliest.isoformat()} (session created, less "
                    f"{skew.total_seconds():g} s clock skew) and {latest.isoformat()} (now, "
                    "plus the skew)"
                )
            },
        )
    ended = training_session.ended_at
    # The gateway reports the end before its outbox has drained, so tasks it ran
    # before the end still arrive afterwards; a task started later is not this session's.
    if (
        training_session.status in ("completed", "aborted")
        and ended is not None
        and started > ended + skew
    ):
        raise FieldValidationError(
            f"Session {training_session.id} is {training_session.status}",
            fields={
                "metadata.session_id": (
                    f"session {training_session.status} at {ended.isoformat()}; "
                    "this task started after it ended"
                )
            },
        )
    phases = _protocol_phases(training_session)
    if meta.phase_index >= len(phases):
        raise FieldValidationError(
            f"Phase {meta.phase_index} is not in the session's protocol",
            fields={"metadata.phase_index": f"the protocol has {len(phases)} phase(s)"},
        )
    phase = phases[meta.phase_index]
    n_tasks = len(phase.get("tasks") or ())
    if meta.task_index >= n_tasks:
        raise FieldValidationError(
            f"Task {meta.task_index} is not in phase {meta.phase_index} of the protocol",
            fields={"metadata.task_index": f"phase {meta.phase_index} has {n_tasks} task(s)"},
        )
    if meta.kind == "practice" and (phase.get("practice_runs", 3) == 0 or meta.task_index != 0):
        raise FieldValidationError(
            f"Phase {meta.phase_index} has no such practice run",
            fields={
                "metadata.kind": "practice runs use the phase's first task (task_index 0), "
                "in phases that have practice runs"
            },
        )


def _protocol_phases(training_session: TrainingSession) -> list[dict[str, Any]]:
    phases = training_session.protocol_spec.get("phases")
    return [p for p in phases if isinstance(p, dict)] if isinstance(phases, list) else []


#: Rows a recording may have beyond duration × rate: the recorder stops on the
#: asyncio side, a poll after the task's last tick.
_ROW_MARGIN_FRACTION = 0.01
_ROW_MARGIN = 1000


def _max_rows(training_session: TrainingSession, meta: TaskMetadata) -> int:
    """Samples the task may have: its protocol duration × 1 kHz, plus a small margin."""
    phase = _protocol_phases(training_session)[meta.phase_index]
    task = phase["tasks"][meta.task_index]
    duration_s = meta.parameters.duration_s
    if isinstance(task, dict) and isinstance(task.get("duration_s"), (int, float)):
        # The protocol's, not the upload's: adaptation never changes a task's duration.
        duration_s = float(task["duration_s"])
    return math.ceil(duration_s * RECORDING_RATE_HZ * (1 + _ROW_MARGIN_FRACTION)) + _ROW_MARGIN


def _metrics(
    recording: TaskRecording, meta: TaskMetadata
) -> tuple[dict[str, float | None], str | None]:
    """Metrics in degree units; a task too short to score keeps an explanation instead."""
    c = recording.columns
    torques = None
    side = meta.measured_side
    other = 1 if side == 2 else 2
    t_in, t_out = c.get(f"torque_{other}_nm"), c.get(f"torque_{side}_nm")
    if (
        t_in is not None
        and t_out is not None
        and np.isfinite(t_in).all()
        and np.isfinite(t_out).all()
    ):
        torques = TorqueChannels(
            torque_in_nm=t_in,
            torque_out_nm=t_out,
            current_a=c["loop_current_a"],
            duty=c["duty"],
            supply_v=meta.supply_v,
            emf_constant_v_s=meta.emf_constant_v_s,
        )
    try:
        result = compute_task_metrics(
            c["t_s"],
            c["theta_ref_rad"],
            c["omega_ref_rad_s"],
            c["theta_1_rad"],
            c["theta_2_rad"],
            c["omega_1_rad_s"],
            c["omega_2_rad_s"],
            band_width_rad=math.radians(meta.parameters.band_width_deg),
            measured_side=side,
            torques=torques,
        )
    except ValueError as exc:
        return {}, str(exc)
    values = result.to_dict()
    # The catalogue's metrics are the task_attempts columns (training/catalogue.py).
    return {
        k: None if (v := values[k]) is None else float(v)
        for k in catalogue.metric_keys()
        if k in values
    }, None
