"""Ingest one finished task from a gateway: validate, score, store — all or nothing.

Idempotent on the task UUID (the upload's Idempotency-Key): the same key with
the same body returns the stored result; with a different body it is a
conflict. Metrics come from training/, the same code that scored the task live.
"""

from __future__ import annotations

import hashlib
import math
from datetime import datetime
from typing import Any

import numpy as np
from pydantic import BaseModel, Field, ValidationError
from sqlalchemy.orm import Session

from backend.db.models import Rig, TaskAttempt
from backend.db.repositories.audit import record_audit
from backend.db.repositories.sessions import SessionRepository, TaskRepository
from backend.errors import Conflict, FieldValidationError, NotFound
from backend.recordings.parquet import (
    PARQUET_MEDIA_TYPE,
    RecordingError,
    TaskRecording,
    parse_recording,
)
from backend.recordings.store import RecordingStore, TaskRecordings
from backend.schemas.sessions import TaskUploadResult
from training.metrics import TorqueChannels, compute_task_metrics
from training.schemas import ControlDirection, Mode, Pattern, TaskParameters

__all__ = ["TaskMetadata", "ingest_task", "sha256_hex"]

_METRIC_COLUMNS = (
    "score",
    "theta_bar_deg",
    "theta_sd_deg",
    "omega_sd_dps",
    "theta_md_deg",
    "omega_md_dps",
    "theta_rms_deg",
    "max_gap_deg",
    "max_gap_dps",
    "rom_deg",
    "travel_deg",
    "efficiency_index",
    "force_sensing_coefficient",
    "eta_e_pct",
    "eta_sys_pct",
)


class TaskEvent(BaseModel):
    t_s: float = Field(allow_inf_nan=False)
    kind: str = Field(max_length=32)
    detail: dict[str, Any] = Field(default_factory=dict)


class TaskMetadata(BaseModel):
    """The 'duet.task' JSON inside an uploaded recording (docs/upload-protocol.md)."""

    model_config = {"extra": "forbid"}

    schema_version: int
    task_id: str = Field(pattern=r"^[0-9a-f-]{36}$")
    session_id: str = Field(pattern=r"^[0-9a-f-]{36}$")
    phase_index: int = Field(ge=0)
    task_index: int = Field(ge=0)
    attempt: int = Field(ge=1)
    kind: str = Field(pattern="^(practice|task)$")
    status: str = Field(pattern="^(completed|aborted)$")
    fault_reason: str | None = Field(default=None, max_length=500)
    started_at: datetime
    mode: Mode
    direction: ControlDirection
    pattern: Pattern
    measured_side: int = Field(default=2, ge=1, le=2)
    parameters: TaskParameters
    retry_below_score: float = Field(default=60.0, ge=0, le=100)
    supply_v: float = Field(default=12.0, gt=0)
    emf_constant_v_s: float = Field(default=0.0199 * 66.0, gt=0)
    live_score: float | None = None
    events: list[TaskEvent] = Field(default_factory=list)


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
) -> TaskUploadResult:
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
        recording = parse_recording(content)
        meta = TaskMetadata.model_validate(recording.metadata)
    except RecordingError as exc:
        raise FieldValidationError(
            f"Invalid recording — {exc}", fields={exc.field: exc.message}
        ) from None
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
    if training_session is None:
        raise NotFound(
            f"Session {meta.session_id} not found",
            fields={"metadata.session_id": "unknown session"},
        )
    if training_session.rig_id != rig.id:
        raise FieldValidationError(
            "This session belongs to another rig",
            fields={"metadata.session_id": "assigned to another rig"},
        )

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
        **{name: metrics.get(name) for name in _METRIC_COLUMNS},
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
    return {
        k: (float(v) if isinstance(v, (int, float)) and v is not None else None)
        for k, v in values.items()
        if k in _METRIC_COLUMNS
    }, None
