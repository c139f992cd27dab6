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

from backend.db.models import Rig, TaskAdjustment, TaskAttempt, TrainingSession
from backend.db.repositories.adjustments import AdjustmentRepository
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
from training.adjustment import AdjustmentRecord
from training.difficulty import AdaptivePhase
from training.metrics import TorqueChannels, compute_task_metrics
from training.recompute import mismatches, recompute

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
    _check_adaptation(training_session, meta)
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
        difficulty_band_width_deg=meta.difficulty.band_width_deg if meta.difficulty else None,
        difficulty_speed_dps=meta.difficulty.speed_dps if meta.difficulty else None,
        difficulty_peak_scale=meta.difficulty.peak_scale if meta.difficulty else None,
        **{key: metrics.get(key) for key in catalogue.metric_keys()},
    )
    task.passed = (
        None
        if task.score is None or meta.status != "completed"
        else task.score >= meta.retry_below_score
    )
    tasks.add(task)  # flushed, so the recording's FK finds it
    if meta.adjustment is not None:
        # Same transaction as the task: a task is never stored without its step.
        AdjustmentRepository(session).add(adjustment_row(task.id, meta.adjustment))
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


def adjustment_row(task_id: str, record: AdjustmentRecord) -> TaskAdjustment:
    """The task_adjustments row of one record: its numbers in columns, itself as JSON."""
    return TaskAdjustment(
        task_id=task_id,
        record_version=record.version,
        band_error_rad=record.inputs.band_error_rad,
        velocity_error_rad_s=record.inputs.velocity_error_rad_s,
        input_score=record.inputs.score,
        indicator_band_error=record.indicators.band_error,
        indicator_velocity_error=record.indicators.velocity_error,
        indicator_score_deficit=record.indicators.score_deficit,
        contribution_band_error=record.contributions.band_error,
        contribution_velocity_error=record.contributions.velocity_error,
        contribution_score_deficit=record.contributions.score_deficit,
        delta_k=record.delta_k,
        direction=record.direction,
        before_band_width_deg=record.before.band_width_deg,
        before_speed_dps=record.before.speed_dps,
        before_peak_scale=record.before.peak_scale,
        after_band_width_deg=record.after.band_width_deg,
        after_speed_dps=record.after.speed_dps,
        after_peak_scale=record.after.peak_scale,
        clipped_at=dict(record.clipped_at),
        record=record.model_dump(mode="json"),
    )


#: The upload's difficulty must be the parameters it ran: same d and v, to this tolerance.
_SAME_DEG = 1e-9


def _reject(field: str, problem: str) -> FieldValidationError:
    return FieldValidationError(
        f"Invalid task metadata — {field}: {problem}", fields={field: problem}
    )


def _check_adaptation(training_session: TrainingSession, meta: TaskMetadata) -> None:
    """An adaptive task's difficulty and step fit its phase and re-compute (SPEC §8).

    Refused whole, naming the field: a difficulty or step in a phase the protocol
    does not make adaptive; a step without the difficulty its task ran at; a
    difficulty whose d or v is not the task's; a step that did not start from
    that difficulty, used other bounds or tuning than the phase's, or whose
    indicators, Δk, difficulty after or clipped limits do not follow from its
    inputs (training.recompute).
    """
    difficulty, record = meta.difficulty, meta.adjustment
    if difficulty is None and record is None:
        return
    phase = _protocol_phases(training_session)[meta.phase_index]
    raw_adaptive = phase.get("adaptive")
    if raw_adaptive is None:
        field = "metadata.difficulty" if difficulty is not None else "metadata.adjustment"
        raise _reject(field, f"phase {meta.phase_index} of the session's protocol is not adaptive")
    if difficulty is None:
        raise _reject(
            "metadata.difficulty", "required with an adjustment: the difficulty the task ran at"
        )
    params = meta.parameters
    for name, ran in (("band_width_deg", params.band_width_deg), ("speed_dps", params.speed_dps)):
        value = getattr(difficulty, name)
        if abs(value - ran) > _SAME_DEG:
            raise _reject(
                f"metadata.difficulty.{name}",
                f"{value:g} differs from the task's parameters.{name}={ran:g}",
            )
    if record is None:
        return
    if record.before != difficulty:
        raise _reject(
            "metadata.adjustment.before",
            "must be the difficulty the task ran at (metadata.difficulty)",
        )
    adaptive = AdaptivePhase.model_validate(raw_adaptive)
    if record.bounds != adaptive.bounds:
        raise _reject(
            "metadata.adjustment.bounds", f"differ from phase {meta.phase_index}'s adaptive bounds"
        )
    if record.config != adaptive.config:
        raise _reject(
            "metadata.adjustment.config", f"differs from phase {meta.phase_index}'s adaptive config"
        )
    wrong = mismatches(record, recompute(record))
    if wrong:
        path, (stored, again) = next(iter(wrong.items()))
        raise _reject(
            f"metadata.adjustment.{path}",
            f"{stored} does not follow from the record's inputs (re-computed: {again})",
        )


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
