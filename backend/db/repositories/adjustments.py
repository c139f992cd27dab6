"""Queries about adaptive difficulty: each task's adjustment, a subject's history (SPEC §8)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import SessionPhase, TaskAdjustment, TaskAttempt, TrainingSession

__all__ = ["AdjustmentRepository", "HistoryRow"]


@dataclass(frozen=True)
class HistoryRow:
    """One adaptive task of a subject: the task, its session and phase name, its step if any."""

    task: TaskAttempt
    session: TrainingSession
    phase_name: str
    adjustment: TaskAdjustment | None


class AdjustmentRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def add(self, adjustment: TaskAdjustment) -> None:
        self.session.add(adjustment)
        self.session.flush()

    def for_tasks(self, task_ids: list[str]) -> dict[str, TaskAdjustment]:
        """The adjustments of these tasks, by task id (tasks without one are absent)."""
        if not task_ids:
            return {}
        rows = self.session.scalars(
            select(TaskAdjustment).where(TaskAdjustment.task_id.in_(task_ids))
        )
        return {row.task_id: row for row in rows}

    def subject_history(self, subject_id: int) -> list[HistoryRow]:
        """Every task of the subject that ran at an adapted difficulty, oldest session
        first, tasks in the order they started, each with its phase's name and step."""
        rows = self.session.execute(
            select(TaskAttempt, TrainingSession, SessionPhase.name, TaskAdjustment)
            .join(TrainingSession, TrainingSession.id == TaskAttempt.session_id)
            .join(
                SessionPhase,
                (SessionPhase.session_id == TaskAttempt.session_id)
                & (SessionPhase.phase_index == TaskAttempt.phase_index),
            )
            .outerjoin(TaskAdjustment, TaskAdjustment.task_id == TaskAttempt.id)
            .where(
                TrainingSession.subject_id == subject_id,
                TaskAttempt.difficulty_band_width_deg.is_not(None),
            )
            .order_by(
                TrainingSession.created_at,
                TrainingSession.id,
                TaskAttempt.started_at,
                TaskAttempt.phase_index,
                TaskAttempt.task_index,
                TaskAttempt.attempt,
            )
        )
        return [HistoryRow(t, s, name, adj) for t, s, name, adj in rows]

    def reached_by_phase(
        self, subject_id: int, *, started_after: datetime | None
    ) -> dict[str, TaskAdjustment]:
        """Per phase name, the last step of the subject's completed sessions (those that
        started after ``started_after``, when given): where the next session starts."""
        query = (
            select(SessionPhase.name, TaskAdjustment)
            .join(TaskAttempt, TaskAttempt.id == TaskAdjustment.task_id)
            .join(TrainingSession, TrainingSession.id == TaskAttempt.session_id)
            .join(
                SessionPhase,
                (SessionPhase.session_id == TaskAttempt.session_id)
                & (SessionPhase.phase_index == TaskAttempt.phase_index),
            )
            .where(TrainingSession.subject_id == subject_id, TrainingSession.status == "completed")
            .order_by(
                TrainingSession.created_at,
                TrainingSession.id,
                TaskAttempt.started_at,
                TaskAttempt.phase_index,
                TaskAttempt.task_index,
                TaskAttempt.attempt,
            )
        )
        if started_after is not None:
            began = func.coalesce(TrainingSession.started_at, TrainingSession.created_at)
            query = query.where(began > started_after)
        reached: dict[str, TaskAdjustment] = {}
        for name, adjustment in self.session.execute(query):
            reached[name] = adjustment  # later rows win: the last step per phase name
        return reached
