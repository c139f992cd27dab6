"""Read queries behind the dashboards (progress, session report, cohorts) and assessments.

Only the columns the aggregates need are selected (never the events/parameters
JSON of thousands of attempts); the cohort query averages per session in SQL so
a cohort of 200 subjects × 24 sessions × 14 tasks returns 4 800 rows, not 67 200.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import ColumnElement, and_, func, select
from sqlalchemy import delete as sa_delete
from sqlalchemy.orm import Session

from backend.db.models import (
    Assessment,
    AssessmentVersion,
    Subject,
    TaskAttempt,
    TrainingSession,
)
from backend.db.repositories.sessions import SCORED_ATTEMPT, scored_count, scored_mean
from training import catalogue

__all__ = ["AssessmentRepository", "DashboardRepository"]


class DashboardRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def sessions_of(self, subject_id: int) -> Sequence[Any]:
        return self.session.execute(
            select(
                TrainingSession.id,
                TrainingSession.created_at,
                TrainingSession.started_at,
                TrainingSession.status,
                TrainingSession.protocol_name,
            )
            .where(TrainingSession.subject_id == subject_id)
            .order_by(TrainingSession.created_at, TrainingSession.id)
        ).all()

    def scored_attempts_of(self, subject_id: int) -> Sequence[Any]:
        """The subject's scored attempts (``SCORED_ATTEMPT``), session order."""
        return self._scored_attempts(TrainingSession.subject_id == subject_id)

    def scored_attempts_in(self, session_id: str) -> Sequence[Any]:
        """One session's scored attempts (``SCORED_ATTEMPT``), in protocol order."""
        return self._scored_attempts(TaskAttempt.session_id == session_id)

    def _scored_attempts(self, where: ColumnElement[bool]) -> Sequence[Any]:
        return self.session.execute(
            select(
                TaskAttempt.id,
                TaskAttempt.session_id,
                TaskAttempt.phase_index,
                TaskAttempt.task_index,
                TaskAttempt.attempt,
                TaskAttempt.started_at,
                TaskAttempt.mode,
                TaskAttempt.direction,
                TaskAttempt.pattern,
                TaskAttempt.passed,
                *(getattr(TaskAttempt, m) for m in catalogue.dashboard_keys()),
            )
            .join(TrainingSession, TrainingSession.id == TaskAttempt.session_id)
            .where(where, SCORED_ATTEMPT)
            .order_by(
                TrainingSession.created_at,
                TrainingSession.id,
                TaskAttempt.phase_index,
                TaskAttempt.started_at,
                TaskAttempt.task_index,
                TaskAttempt.attempt,
            )
        ).all()

    def session_means(
        self,
        subject_ids: Sequence[int],
        metrics: Sequence[str],
        *,
        mode: str | None = None,
        direction: str | None = None,
        pattern: str | None = None,
    ) -> Sequence[Any]:
        """Per (subject, session): the count of matching scored attempts and the mean of each
        metric over them (``scored_mean``: the one session mean, the session list's too).

        Every session with a scored attempt is returned (so sessions are numbered the same
        with and without filters); the filters only decide which attempts count.
        """
        conditions = [
            c
            for c, v in (
                (TaskAttempt.mode == mode, mode),
                (TaskAttempt.direction == direction, direction),
                (TaskAttempt.pattern == pattern, pattern),
            )
            if v is not None
        ]
        match = and_(*conditions) if conditions else None
        # Grouped by the session's primary key only (PostgreSQL allows ordering by its
        # other columns then), and no timestamp selected: nothing to convert per row.
        # Every column read here is in ix_task_attempts_scored_metrics (covering index).
        # Core execution on the session's connection: plain rows, no ORM loading overhead.
        return (
            self.session.connection()
            .execute(
                select(
                    TrainingSession.subject_id,
                    TrainingSession.id,
                    scored_count(match).label("n"),
                    *(scored_mean(getattr(TaskAttempt, m), match).label(m) for m in metrics),
                )
                .join(TaskAttempt, TaskAttempt.session_id == TrainingSession.id)
                .where(TrainingSession.subject_id.in_(list(subject_ids)), SCORED_ATTEMPT)
                .group_by(TrainingSession.id)
                .order_by(
                    TrainingSession.subject_id, TrainingSession.created_at, TrainingSession.id
                )
            )
            .all()
        )

    def subjects_by_group(self, label: str) -> list[Subject]:
        return list(
            self.session.scalars(
                select(Subject)
                .where(Subject.group_label == label, Subject.archived_at.is_(None))
                .order_by(Subject.code)
            )
        )

    def subjects_by_ids(self, ids: Sequence[int]) -> list[Subject]:
        return list(
            self.session.scalars(
                select(Subject).where(Subject.id.in_(list(ids))).order_by(Subject.code)
            )
        )

    def groups(self) -> Sequence[Any]:
        return self.session.execute(
            select(Subject.group_label, func.count(Subject.id))
            .where(Subject.group_label.is_not(None), Subject.archived_at.is_(None))
            .group_by(Subject.group_label)
            .order_by(Subject.group_label)
        ).all()


class AssessmentRepository:
    def __init__(self, session: Session) -> None:
        self.session = session

    def get(self, assessment_id: int) -> Assessment | None:
        return self.session.get(Assessment, assessment_id)

    def for_subject(self, subject_id: int) -> list[Assessment]:
        return list(
            self.session.scalars(
                select(Assessment)
                .where(Assessment.subject_id == subject_id)
                .order_by(Assessment.assessed_on, Assessment.id)
            )
        )

    def add(self, assessment: Assessment) -> Assessment:
        self.session.add(assessment)
        self.session.flush()
        return assessment

    def delete(self, assessment: Assessment) -> None:
        # Its earlier versions first (explicitly: SQLite enforces no ON DELETE CASCADE
        # unless foreign keys are switched on).
        self.session.execute(
            sa_delete(AssessmentVersion).where(AssessmentVersion.assessment_id == assessment.id)
        )
        self.session.delete(assessment)
        self.session.flush()

    def add_version(self, version: AssessmentVersion) -> AssessmentVersion:
        self.session.add(version)
        self.session.flush()
        return version

    def versions(self, assessment_id: int) -> list[AssessmentVersion]:
        """Earlier versions, newest first."""
        return list(
            self.session.scalars(
                select(AssessmentVersion)
                .where(AssessmentVersion.assessment_id == assessment_id)
                .order_by(AssessmentVersion.version.desc())
            )
        )
