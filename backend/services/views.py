"""Read models: tasks and sessions as the API shows them."""

from __future__ import annotations

from sqlalchemy.orm import Session

from backend.db.models import TaskAttempt, TrainingSession
from backend.db.repositories.sessions import SessionRepository, SessionScore, TaskRepository
from backend.schemas.sessions import PhaseOut, SessionDetail, SessionOut, TaskMetricsOut, TaskOut

__all__ = ["session_detail", "session_list", "session_out", "task_out"]


def task_out(task: TaskAttempt) -> TaskOut:
    return TaskOut(
        id=task.id,
        session_id=task.session_id,
        phase_index=task.phase_index,
        task_index=task.task_index,
        attempt=task.attempt,
        kind=task.kind,
        status=task.status,
        fault_reason=task.fault_reason,
        mode=task.mode,
        direction=task.direction,
        pattern=task.pattern,
        measured_side=task.measured_side,
        parameters=task.parameters,
        started_at=task.started_at,
        duration_s=task.duration_s,
        sample_count=task.sample_count,
        passed=task.passed,
        metrics=TaskMetricsOut.model_validate(task, from_attributes=True),
        metrics_error=task.metrics_error,
        events=task.events,
        sha256=task.body_sha256,
    )


def session_out(training_session: TrainingSession, score: SessionScore) -> SessionOut:
    """A session as listed; its counts come from the repository's one score query."""
    out = SessionOut.model_validate(training_session)
    out.task_count, out.mean_score = score.task_count, score.mean_score
    return out


def session_list(session: Session, subject_id: int) -> list[SessionOut]:
    return [
        session_out(s, score)
        for s, score in SessionRepository(session).scored_for_subject(subject_id)
    ]


def session_detail(session: Session, training_session: TrainingSession) -> SessionDetail:
    tasks = TaskRepository(session).for_session(training_session.id)
    by_phase: dict[int, list[TaskOut]] = {}
    for task in tasks:
        by_phase.setdefault(task.phase_index, []).append(task_out(task))
    phases = [
        PhaseOut(
            phase_index=p.phase_index,
            name=p.name,
            mode=p.mode,
            direction=p.direction,
            pattern=p.pattern,
            task_count=p.task_count,
            tasks=by_phase.get(p.phase_index, []),
        )
        for p in SessionRepository(session).phases(training_session.id)
    ]
    score = SessionRepository(session).score(training_session.id)
    base = session_out(training_session, score).model_dump()
    return SessionDetail(**base, protocol=training_session.protocol_spec, phases=phases)
